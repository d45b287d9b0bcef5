//! The plan of `dpl reproduce`: its stages as jobs with dependencies, written to
//! `DIR/plan.json` so that any process that shares `DIR` — a worker of the local launcher,
//! a Slurm array element, a Kubernetes pod, a person at a shell — can run one job by its id
//! (`dpl reproduce --out DIR --job train/3`).
//!
//! | stage | jobs | waits for |
//! |---|---|---|
//! | `demos` | one per task | — |
//! | `train` | one per task × model × seed | its task's `demos` |
//! | `select` | one per run (profiles that select checkpoints) | the run's `train` (same index) |
//! | `eval` | one per run | the run's `select` (or `train`), same index |
//! | `report` | one | every `eval` |
//!
//! Runs are numbered task by task, then model by model, then seed by seed, so `train/r`,
//! `select/r` and `eval/r` are the same run: a launcher maps a stage's array element to the
//! next stage's element one to one (Slurm's `aftercorr`).
//!
//! ```
//! use dpl_testbed::pipeline::reproduce::{Profile, plan::{Plan, Stage}};
//! use dpl_model::Variant;
//! let plan = Plan::new(Profile::Smoke, &["drawer".into(), "door".into()], &[Variant::Single], 2);
//! assert_eq!(plan.stage_len(Stage::Train), 4);
//! let eval = plan.job("eval/3").unwrap();
//! assert_eq!(eval.name, "door/i/seed1");
//! assert_eq!(eval.after, ["select/3"]);
//! assert!(plan.job("train/4").is_err());
//! ```

use super::profile::{Condition, Profile, ProfileSettings};
use crate::Error;
use crate::run::files::{read_json_if_exists, write_json};
use dpl_model::Variant;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The plan's file in an output directory.
pub const PLAN_FILE: &str = "plan.json";

/// The version of the plan's layout (job numbering), recorded in `plan.json`.
pub const PLAN_VERSION: u32 = 1;

/// A stage of the pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    /// A task's demonstrations.
    Demos,
    /// A run's training.
    Train,
    /// A run's checkpoint selection.
    Select,
    /// A run's evaluation at the test placements (development ones in a study) and, for
    /// seed 0, its figures.
    Eval,
    /// `report.md` and `results.json` from every evaluation.
    Report,
}

impl Stage {
    /// Every stage, in the order they run.
    pub const ALL: [Stage; 5] = [
        Self::Demos,
        Self::Train,
        Self::Select,
        Self::Eval,
        Self::Report,
    ];

    /// The stage's name in job ids.
    pub fn name(self) -> &'static str {
        match self {
            Self::Demos => "demos",
            Self::Train => "train",
            Self::Select => "select",
            Self::Eval => "eval",
            Self::Report => "report",
        }
    }

    fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// One job of the plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Job {
    /// `stage/index`, e.g. `train/3`.
    pub id: String,
    /// Its stage.
    pub stage: Stage,
    /// Its index within the stage (a Slurm array element, a Kubernetes completion index).
    pub index: usize,
    /// What it is about: `drawer`, `drawer/iii/seed0` or `report`.
    pub name: String,
    /// Its task (all but the report).
    pub task: Option<String>,
    /// Its model (runs' jobs).
    pub model: Option<Variant>,
    /// Its training seed (runs' jobs).
    pub seed: Option<usize>,
    /// Its point of the sweep axes (an index of [`Plan::conditions`]; 0 for the report).
    pub condition: usize,
    /// The jobs that must have finished first.
    pub after: Vec<String>,
}

/// A stage of the plan as a launcher sees it: how many jobs, after which stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StagePlan {
    /// The stage.
    pub stage: Stage,
    /// Its jobs, indices `0 .. jobs`.
    pub jobs: usize,
    /// The stage it waits for.
    pub after: Option<Stage>,
    /// Whether job `r` waits for job `r` of `after` only (else for all of `after`).
    pub one_to_one: bool,
}

/// The jobs of a reproduction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// [`PLAN_VERSION`].
    pub version: u32,
    /// The profile.
    pub profile: Profile,
    /// Its settings.
    pub settings: ProfileSettings,
    /// Tasks, in report order.
    pub tasks: Vec<String>,
    /// Models, in report order.
    pub models: Vec<Variant>,
    /// Training seeds per task × model.
    pub seeds: usize,
    /// The points of the sweep axes (demonstrations × image side), the profile's own
    /// alone without a sweep.
    pub conditions: Vec<Condition>,
    /// The stages, in order.
    pub stages: Vec<StagePlan>,
    /// Every job, stage by stage.
    pub jobs: Vec<Job>,
}

impl Plan {
    /// The plan of `profile` for `tasks` × `models` × `seeds` (checked by the caller).
    pub fn new(profile: Profile, tasks: &[String], models: &[Variant], seeds: usize) -> Self {
        Self::with_settings(profile, profile.settings(), tasks, models, seeds)
    }

    /// The plan of `settings` (a profile's, or changed by a test).
    pub fn with_settings(
        profile: Profile,
        settings: ProfileSettings,
        tasks: &[String],
        models: &[Variant],
        seeds: usize,
    ) -> Self {
        Self::sweep(
            profile,
            settings,
            tasks,
            models,
            seeds,
            &[settings.condition()],
        )
    }

    /// The plan of a sweep over `conditions` (each task's data and runs once per point).
    pub fn sweep(
        profile: Profile,
        settings: ProfileSettings,
        tasks: &[String],
        models: &[Variant],
        seeds: usize,
        conditions: &[Condition],
    ) -> Self {
        let mut plan = Self {
            version: PLAN_VERSION,
            profile,
            settings,
            tasks: tasks.to_vec(),
            models: models.to_vec(),
            seeds,
            conditions: conditions.to_vec(),
            stages: vec![],
            jobs: vec![],
        };
        let datasets: Vec<(usize, usize)> = (0..tasks.len())
            .flat_map(|t| (0..conditions.len()).map(move |c| (t, c)))
            .collect();
        for (d, &(t, c)) in datasets.iter().enumerate() {
            let mut j = job(
                Stage::Demos,
                d,
                plan.dataset(t, c),
                Some(&tasks[t]),
                None,
                vec![],
            );
            j.condition = c;
            plan.jobs.push(j);
        }
        let runs: Vec<(usize, Variant, usize)> = (0..datasets.len())
            .flat_map(|d| {
                models
                    .iter()
                    .flat_map(move |&m| (0..seeds).map(move |s| (d, m, s)))
            })
            .collect();
        let mut run_stages = vec![Stage::Train];
        if settings.select_every > 0 {
            run_stages.push(Stage::Select);
        }
        run_stages.push(Stage::Eval);
        for (k, &stage) in run_stages.iter().enumerate() {
            for (r, &(d, model, seed)) in runs.iter().enumerate() {
                let after = match k {
                    0 => vec![format!("demos/{d}")],
                    _ => vec![format!("{}/{r}", run_stages[k - 1].name())],
                };
                let (t, c) = datasets[d];
                let name = format!("{}/{}/seed{seed}", plan.dataset(t, c), model.name());
                let mut j = job(stage, r, name, Some(&tasks[t]), Some(model), after);
                (j.seed, j.condition) = (Some(seed), c);
                plan.jobs.push(j);
            }
        }
        let evals = (0..runs.len()).map(|r| format!("eval/{r}")).collect();
        plan.jobs
            .push(job(Stage::Report, 0, "report".into(), None, None, evals));
        plan.stages
            .push(stage(Stage::Demos, datasets.len(), None, false));
        let mut previous = Stage::Demos;
        for &s in &run_stages {
            plan.stages
                .push(stage(s, runs.len(), Some(previous), s != Stage::Train));
            previous = s;
        }
        plan.stages
            .push(stage(Stage::Report, 1, Some(Stage::Eval), false));
        plan
    }

    /// The name of task `t`'s data at point `c`: the task's name at the profile's own
    /// point (so a directory without a sweep keeps its layout), with `-d<demos>` and
    /// `-px<side>` where the point differs from the profile.
    pub fn dataset(&self, t: usize, c: usize) -> String {
        let (point, own) = (self.conditions[c], self.settings.condition());
        let mut name = self.tasks[t].clone();
        if point.demos != own.demos {
            name += &format!("-d{}", point.demos);
        }
        if point.image_size != own.image_size {
            name += &format!("-px{}", point.image_size);
        }
        name
    }

    /// The profile's settings at point `c` ([`ProfileSettings::at`]: equal compute).
    pub fn settings_at(&self, c: usize) -> ProfileSettings {
        self.settings.at(self.conditions[c])
    }

    /// The point whose runs fill Tables II–IV: the profile's own when the sweep has it,
    /// else the first.
    pub fn main_condition(&self) -> usize {
        let own = self.settings.condition();
        self.conditions.iter().position(|c| *c == own).unwrap_or(0)
    }

    /// How many jobs `stage` has (0 when the plan has no such stage).
    pub fn stage_len(&self, stage: Stage) -> usize {
        self.stages
            .iter()
            .find(|s| s.stage == stage)
            .map_or(0, |s| s.jobs)
    }

    /// The job `id` (`stage/index`), or an error naming it and the plan's jobs.
    pub fn job(&self, id: &str) -> Result<&Job, Error> {
        self.jobs.iter().find(|j| j.id == id).ok_or_else(|| {
            Error::Run(format!(
                "`{id}` is not a job of this plan ({})",
                self.summary()
            ))
        })
    }

    /// The plan's jobs in a line: `demos/0–2, train/0–8, …, report/0`.
    pub fn summary(&self) -> String {
        let ranges: Vec<String> = self
            .stages
            .iter()
            .map(|s| match s.jobs {
                1 => format!("{}/0", s.stage.name()),
                n => format!("{}/0–{}", s.stage.name(), n - 1),
            })
            .collect();
        format!("its jobs: {}", ranges.join(", "))
    }

    /// The plan in `out`, if it has one.
    pub fn read(out: &Path) -> Result<Option<Self>, Error> {
        let what = format!("a plan of dpl reproduce (version {PLAN_VERSION})");
        read_json_if_exists(&out.join(PLAN_FILE), &what)
    }

    /// Writes the plan to `out/plan.json` (atomically).
    pub fn write(&self, out: &Path) -> Result<(), Error> {
        write_json(&out.join(PLAN_FILE), self)
    }

    /// The shell command that runs `job` in `out` (with `dpl` on the PATH).
    pub fn command(out: &Path, job: &Job) -> String {
        format!("dpl reproduce --out {} --job {}", out.display(), job.id)
    }
}

/// Where a job's timing record goes: `out/jobs/<stage>/<name with / as ->.json`.
pub fn record_path(out: &Path, job: &Job) -> PathBuf {
    out.join("jobs")
        .join(job.stage.name())
        .join(format!("{}.json", job.name.replace('/', "-")))
}

/// The lock a job's process holds while it runs (`dpl reproduce --out DIR --job ID`): the
/// same job started twice (a second launcher, a requeued array element) is refused.
/// Beside its timing record: `out/jobs/<stage>/<name with / as ->.lock`.
pub fn lock_path(out: &Path, job: &Job) -> PathBuf {
    record_path(out, job).with_extension("lock")
}

fn job(
    stage: Stage,
    index: usize,
    name: String,
    task: Option<&String>,
    model: Option<Variant>,
    after: Vec<String>,
) -> Job {
    Job {
        id: format!("{}/{index}", stage.name()),
        stage,
        index,
        name,
        task: task.cloned(),
        model,
        seed: None,
        condition: 0,
        after,
    }
}

fn stage(stage: Stage, jobs: usize, after: Option<Stage>, one_to_one: bool) -> StagePlan {
    StagePlan {
        stage,
        jobs,
        after,
        one_to_one,
    }
}

/// Parses `stage/index` (for error messages that name the stage).
pub fn parse_id(id: &str) -> Option<(Stage, usize)> {
    let (stage, index) = id.split_once('/')?;
    Some((Stage::parse(stage)?, index.parse().ok()?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_keep_their_index_across_stages_and_wait_for_their_own_stage() {
        let tasks = ["picking".to_string(), "door".to_string()];
        let plan = Plan::new(Profile::Quick, &tasks, &Variant::ALL, 2);
        assert_eq!(plan.stage_len(Stage::Demos), 2);
        for stage in [Stage::Train, Stage::Select, Stage::Eval] {
            assert_eq!(plan.stage_len(stage), 12);
        }
        // Run 7: door, (i), seed 1 (task, then model, then seed).
        for stage in ["train", "select", "eval"] {
            let j = plan.job(&format!("{stage}/7")).unwrap();
            assert_eq!(j.name, "door/i/seed1");
            assert_eq!((j.model, j.seed), (Some(Variant::Single), Some(1)));
        }
        assert_eq!(plan.job("train/7").unwrap().after, ["demos/1"]);
        assert_eq!(plan.job("eval/7").unwrap().after, ["select/7"]);
        assert_eq!(plan.job("report/0").unwrap().after.len(), 12);
        // Every dependency is a job of the plan, of an earlier stage.
        for j in &plan.jobs {
            for a in &j.after {
                assert!(plan.job(a).unwrap().stage < j.stage, "{} after {a}", j.id);
            }
        }
        let message = plan.job("train/12").unwrap_err().to_string();
        assert!(message.contains("train/0–11"), "{message}");
        assert_eq!(parse_id("select/3"), Some((Stage::Select, 3)));
        assert_eq!(parse_id("fit/3"), None);
    }

    #[test]
    fn a_sweep_names_each_point_and_keeps_the_profiles_own_layout() {
        let settings = Profile::Quick.settings();
        let points = [
            settings.condition(),
            Condition {
                demos: 96,
                image_size: 64,
            },
        ];
        let tasks = ["drawer".to_string(), "door".to_string()];
        let plan = Plan::sweep(
            Profile::Quick,
            settings,
            &tasks,
            &[Variant::Single],
            1,
            &points,
        );
        let names: Vec<&str> = plan
            .jobs
            .iter()
            .filter(|j| j.stage == Stage::Demos)
            .map(|j| j.name.as_str())
            .collect();
        assert_eq!(
            names,
            ["drawer", "drawer-d96-px64", "door", "door-d96-px64"]
        );
        let train = plan.job("train/1").unwrap();
        assert_eq!(
            (train.name.as_str(), train.condition),
            ("drawer-d96-px64/i/seed0", 1)
        );
        assert_eq!(train.after, ["demos/1"]);
        assert_eq!(plan.job("eval/2").unwrap().name, "door/i/seed0");
        assert_eq!(plan.settings_at(1).epochs, 11);
        assert_eq!(plan.main_condition(), 0);
        // Without the profile's own point, the first point fills the paper's tables.
        let other = Plan::sweep(
            Profile::Quick,
            settings,
            &tasks,
            &[Variant::Single],
            1,
            &points[1..],
        );
        assert_eq!(
            (other.main_condition(), other.dataset(0, 0).as_str()),
            (0, "drawer-d96-px64")
        );
    }

    #[test]
    fn settings_without_selection_evaluate_after_training() {
        let settings = ProfileSettings {
            select_every: 0,
            ..Profile::Quick.settings()
        };
        let tasks = ["drawer".to_string()];
        let plan = Plan::with_settings(Profile::Quick, settings, &tasks, &[Variant::Single], 1);
        assert_eq!(plan.stage_len(Stage::Select), 0);
        assert_eq!(plan.job("eval/0").unwrap().after, ["train/0"]);
        let stages: Vec<_> = plan.stages.iter().map(|s| (s.stage, s.after)).collect();
        assert_eq!(
            stages,
            [
                (Stage::Demos, None),
                (Stage::Train, Some(Stage::Demos)),
                (Stage::Eval, Some(Stage::Train)),
                (Stage::Report, Some(Stage::Eval)),
            ]
        );
        let json = serde_json::to_string(&plan).unwrap();
        assert_eq!(serde_json::from_str::<Plan>(&json).unwrap(), plan);
    }
}
