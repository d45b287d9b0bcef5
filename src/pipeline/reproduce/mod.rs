//! `dpl reproduce`: the paper's experiment end to end for tasks × models × seeds —
//! demonstrations → training → closed-loop evaluation — resumable (a finished stage is
//! skipped, an interrupted training resumes from its last checkpoint), ending in
//! `report.md` (Tables II–IV laid out as in the paper, ours beside the paper's),
//! `results.json`, per-trial CSVs and figures.
//!
//! ```text
//! OUT/data/<task>/                       datasets
//! OUT/runs/<task>/<model>/seed<k>/       training runs (see crate::run), with the
//!                                        checkpoint selection (crate::closed_loop::select)
//! OUT/eval/<task>_<model>_seed<k>.json   evaluation reports (+ .csv per trial)
//! OUT/figures/                           loss curves, predicted images, attention GIFs, PCA
//!                                        (shown inline in report.md)
//! OUT/report.md, OUT/results.json
//! OUT/reproduce.json                     the profile and settings the directory was begun with
//! OUT/plan.json                          the jobs and their dependencies (crate::pipeline::reproduce::plan)
//! OUT/jobs/<stage>/<name>.json           when each job ran and for how long
//! OUT/logs/, OUT/slurm/, OUT/k8s/        a cluster launcher's logs, scripts, manifests
//! ```
//!
//! With a profile that selects checkpoints (quick, paper), each run keeps a snapshot every
//! few epochs and the one evaluated is chosen by closed-loop trials at placements of their
//! own; selection and evaluation draw from disjoint seed families ([`protocol`]).
//!
//! A directory is resumed only with the settings it was begun with: another profile (or a
//! profile whose settings changed since) is refused with [`Error::OutputMismatch`] before
//! anything is written, since a finished stage would be reused under the new name.
//!
//! The stages are a [`plan`] of jobs (`DIR/plan.json`), each idempotent and runnable in
//! any process that shares `DIR` ([`run_job`]); a [`Launcher`] runs them: this process's
//! workers (`local`), Slurm job arrays ([`slurm`]), Kubernetes Indexed Jobs ([`k8s`]), or
//! nobody (`plan`). What a profile sets is in [`profile`], the placement seeds in
//! [`protocol`], the jobs' work in `jobs`, `report.md` in `report`, the jobs' times and
//! critical path in [`timing`]. docs/clusters.md is the user's guide.

mod jobs;
pub mod k8s;
mod local;
pub mod plan;
pub mod profile;
pub mod protocol;
mod report;
pub mod slurm;
pub mod timing;

pub use profile::{Profile, ProfileSettings};
pub use report::Cell;

use crate::Error;
use crate::parallel::catch_panic;
use crate::run::files::{create_dir, write_json};
use dpl_model::Variant;
use jobs::Pipeline;
use plan::Plan;
use protocol::Family;
use std::path::{Path, PathBuf};

/// Where the plan's jobs run.
#[derive(Debug, Clone)]
pub enum Launcher {
    /// On `workers` local workers (at least 1), each taking the job of the earliest stage
    /// that is ready. One 32-px training does not keep two cores busy (its recurrent part
    /// is sequential), so trainings side by side finish sooner than one after another.
    Local {
        /// Workers.
        workers: usize,
        /// The `dpl` executable that runs each unfinished training as its own process
        /// (`EXE reproduce --out DIR --job ID`; what `dpl reproduce` does, and why: the
        /// `local` module); the other jobs, and every job where this is `None`, run on a
        /// thread of this process in the worker's own pool. Same results either way.
        exe: Option<PathBuf>,
    },
    /// Nowhere: `plan.json` is written for jobs started by hand or by another launcher
    /// (`dpl reproduce --out DIR --job ID`).
    Plan,
    /// One Slurm job array per stage ([`slurm`]).
    Slurm(slurm::SlurmOptions),
    /// Kubernetes manifests, one Indexed Job per stage ([`k8s`]).
    Kubernetes(k8s::K8sOptions),
}

/// Options of [`reproduce`].
pub struct ReproduceOptions {
    /// Profile.
    pub profile: Profile,
    /// Tasks (empty: the profile's).
    pub tasks: Vec<String>,
    /// Models.
    pub models: Vec<Variant>,
    /// Training seeds.
    pub seeds: usize,
    /// Sweep axis: demonstrations per task (empty: the profile's), each point at equal
    /// compute ([`ProfileSettings::at`]).
    pub demos: Vec<usize>,
    /// Sweep axis: image sides (empty: the profile's).
    pub image_sizes: Vec<u32>,
    /// Changes to the profile's settings (`key=value`, [`ProfileSettings::with_changes`]),
    /// for a study at development placements; empty for the profile as it is.
    pub changes: Vec<String>,
    /// Where the evaluation's placements come from: [`Family::Test`] for results,
    /// [`Family::Development`] for choosing settings.
    pub placements: Family,
    /// Output directory.
    pub out: PathBuf,
    /// Where the jobs run.
    pub launcher: Launcher,
    /// Progress lines (called from the workers' threads).
    pub log: Box<dyn Fn(&str) + Send + Sync>,
}

impl std::fmt::Debug for ReproduceOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ReproduceOptions")
            .field("profile", &self.profile)
            .field("tasks", &self.tasks)
            .field("models", &self.models)
            .field("seeds", &self.seeds)
            .field("demos", &self.demos)
            .field("image_sizes", &self.image_sizes)
            .field("changes", &self.changes)
            .field("placements", &self.placements)
            .field("out", &self.out)
            .field("launcher", &self.launcher)
            .finish_non_exhaustive()
    }
}

impl ReproduceOptions {
    /// The profile's settings with the options' changes and placement family (refused:
    /// the selection family, which only checkpoint selection draws from).
    pub fn settings(&self) -> Result<ProfileSettings, Error> {
        if self.placements == Family::Selection {
            return Err(Error::Run(
                "--placements selection: the selection placements are for checkpoint selection only; evaluate at test (results) or development (choosing settings)".into(),
            ));
        }
        let mut settings = self.profile.settings().with_changes(&self.changes)?;
        settings.placements = self.placements;
        Ok(settings)
    }
}

/// The file recording what an output directory was begun with.
pub const STAMP_FILE: &str = "reproduce.json";

/// The file a planning command (`dpl reproduce --out DIR` with any launcher) locks in DIR
/// while it runs: a second one on the same directory is refused instead of running the
/// same jobs into the same files. The lock goes with the process, however it ends.
pub const LOCK_FILE: &str = "reproduce.lock";

/// An exclusive lock on `path` (created if absent), held until the returned file is
/// dropped or the process ends; `what` names the holder's work in the refusal.
fn hold_lock(path: &Path, what: &str) -> Result<std::fs::File, Error> {
    use crate::WithPath;
    if let Some(dir) = path.parent() {
        create_dir(dir)?;
    }
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(path)
        .with_path(path)?;
    match file.try_lock() {
        Ok(()) => Ok(file),
        Err(std::fs::TryLockError::WouldBlock) => Err(Error::Run(format!(
            "{what} is running in another process ({} is locked): wait for it to end or stop it, then run this again",
            path.display()
        ))),
        Err(std::fs::TryLockError::Error(e)) => Err(e).with_path(path),
    }
}

/// Refuses an output directory begun with other settings, and records the settings in a
/// new one. A directory from before the stamp existed is judged by its `results.json`.
fn claim_output(out: &Path, profile: Profile, settings: &ProfileSettings) -> Result<(), Error> {
    let stamp = out.join(STAMP_FILE);
    let now = serde_json::to_value(settings)?;
    let recorded = [stamp.clone(), out.join("results.json")]
        .into_iter()
        .find_map(|path| std::fs::read_to_string(&path).ok().map(|text| (path, text)))
        .map(|(path, text)| {
            serde_json::from_str::<serde_json::Value>(&text).map_err(|e| Error::Config {
                path,
                message: format!("not a reproduction record: {e}"),
            })
        })
        .transpose()?;
    if let Some(then) = recorded {
        // Read through the settings' own defaults where the record parses, so a field added
        // since (`placements`, absent = test) is compared as its default, not as missing.
        let old = serde_json::from_value::<ProfileSettings>(then["settings"].clone())
            .ok()
            .and_then(|s| serde_json::to_value(s).ok())
            .unwrap_or_else(|| then["settings"].clone());
        let differences: Vec<String> = now
            .as_object()
            .into_iter()
            .flatten()
            .filter_map(|(key, value)| match old.get(key.as_str()) {
                Some(old) if old == value => None,
                Some(old) => Some(format!("{key} {old} → {value}")),
                None => Some(format!("{key} not recorded → {value}")),
            })
            .collect();
        if !differences.is_empty() {
            return Err(Error::OutputMismatch {
                dir: out.to_path_buf(),
                made_with: then["profile"].as_str().unwrap_or("unknown").to_string(),
                asked: profile.name(),
                differences: differences.join(", "),
            });
        }
    }
    create_dir(out)?;
    if !stamp.exists() {
        let json = serde_json::json!({ "profile": profile.name(), "settings": now });
        write_json(&stamp, &json)?;
    }
    Ok(())
}

/// Refuses unknown or repeated tasks, repeated models, no model, and a seed count outside
/// 1 ..= [`protocol::MAX_SEEDS`].
fn check_choices(tasks: &[String], options: &ReproduceOptions) -> Result<(), Error> {
    for (i, t) in tasks.iter().enumerate() {
        dpl_tasks::task(t)?;
        if tasks[..i].contains(t) {
            return Err(Error::Run(format!("--tasks names `{t}` twice")));
        }
    }
    for (i, m) in options.models.iter().enumerate() {
        if options.models[..i].contains(m) {
            return Err(Error::Run(format!("--models names ({}) twice", m.name())));
        }
    }
    if options.models.is_empty() || !(1..=protocol::MAX_SEEDS).contains(&options.seeds) {
        return Err(Error::Run(format!(
            "reproduce needs at least one model and 1 to {} seeds",
            protocol::MAX_SEEDS
        )));
    }
    Ok(())
}

/// The sweep's points: every demonstration count × image side asked for (the profile's
/// where an axis is not swept). Refuses repeated values, fewer than
/// [`profile::MIN_DEMOS`] demonstrations and image sides outside 8 ..= 256.
fn sweep_points(
    options: &ReproduceOptions,
    own: &ProfileSettings,
) -> Result<Vec<profile::Condition>, Error> {
    let demos = if options.demos.is_empty() {
        vec![own.demos]
    } else {
        options.demos.clone()
    };
    let sizes = if options.image_sizes.is_empty() {
        vec![own.image_size]
    } else {
        options.image_sizes.clone()
    };
    for (i, &n) in demos.iter().enumerate() {
        if !(profile::MIN_DEMOS..=100_000).contains(&n) || demos[..i].contains(&n) {
            return Err(Error::Run(format!(
                "--demos {n}: each count must be {} to 100000 and named once",
                profile::MIN_DEMOS
            )));
        }
    }
    for (i, &px) in sizes.iter().enumerate() {
        if !profile::IMAGE_SIDES.contains(&px) || sizes[..i].contains(&px) {
            return Err(Error::Run(format!(
                "--image-size {px}: each side must be 8 to 256 px and named once"
            )));
        }
    }
    Ok(demos
        .iter()
        .flat_map(|&d| {
            sizes.iter().map(move |&px| profile::Condition {
                demos: d,
                image_size: px,
            })
        })
        .collect())
}

/// Plans the pipeline and launches it; returns a one-line summary (the report's path for
/// the local launcher and for Slurm with `wait`).
pub fn reproduce(options: &ReproduceOptions) -> Result<String, Error> {
    let tasks = if options.tasks.is_empty() {
        options.profile.default_tasks()
    } else {
        options.tasks.clone()
    };
    check_choices(&tasks, options)?;
    let out = &options.out;
    let settings = options.settings()?;
    let plan = Plan::sweep(
        options.profile,
        settings,
        &tasks,
        &options.models,
        options.seeds,
        &sweep_points(options, &settings)?,
    );
    if let Launcher::Slurm(s) = &options.launcher {
        slurm::check_installed(s)?;
    }
    claim_output(out, options.profile, &plan.settings)?;
    let what = format!("a `dpl reproduce` on {}", out.display());
    let _lock = hold_lock(&out.join(LOCK_FILE), &what)?;
    plan.write(out)?;
    match &options.launcher {
        Launcher::Local { workers, exe } => launch_local(&plan, options, *workers, exe.as_deref()),
        Launcher::Plan => Ok(format!(
            "plan of {} jobs in {} ({}); run each with `dpl reproduce --out {} --job ID`",
            plan.jobs.len(),
            out.join(plan::PLAN_FILE).display(),
            plan.summary(),
            out.display()
        )),
        Launcher::Slurm(s) => slurm::launch(&plan, out, s, options.log.as_ref()),
        Launcher::Kubernetes(k) => k8s::write(&plan, out, k),
    }
}

/// Runs the plan on local workers (jobs as processes of `exe`, or on threads), then writes
/// the report.
fn launch_local(
    plan: &Plan,
    options: &ReproduceOptions,
    workers: usize,
    exe: Option<&Path>,
) -> Result<String, Error> {
    let started = std::time::Instant::now();
    let pipeline = Pipeline::new(plan, &options.out, options.log.as_ref());
    let failures = local::run_local(&pipeline, workers, exe)?;
    if !failures.is_empty() {
        let out = options.out.display();
        let listed: Vec<String> = failures
            .iter()
            .map(|(id, e)| format!("{id}: {e} (rerun: `dpl reproduce --out {out} --job {id}`)"))
            .collect();
        return Err(Error::Run(format!(
            "{} job(s) failed, the others finished: {}; running this command again resumes",
            failures.len(),
            listed.join("; ")
        )));
    }
    let runs = plan.stage_len(plan::Stage::Train);
    let wall = format!(
        "Wall time {:.0} s{}.",
        started.elapsed().as_secs_f64(),
        pipeline
            .reused
            .describe(plan.tasks.len(), runs, plan.settings.select_every > 0)
    );
    let path = pipeline.report(Some(&wall))?;
    Ok(format!(
        "report in {} ({:.0} s)",
        path.display(),
        started.elapsed().as_secs_f64()
    ))
}

/// Runs one job of the plan in `out` (`dpl reproduce --out DIR --job ID`), in this
/// process: what a Slurm array element or a Kubernetes pod runs. `profile`, when given,
/// must be the plan's. A directory whose stamp is not its plan's is refused.
pub fn run_job(
    out: &Path,
    id: &str,
    profile: Option<Profile>,
    log: &(dyn Fn(&str) + Send + Sync),
) -> Result<String, Error> {
    let plan = Plan::read(out)?.ok_or_else(|| {
        Error::Run(format!(
            "{} holds no {}: plan it first with `dpl reproduce --out {} --launcher plan` (or any launcher)",
            out.display(),
            plan::PLAN_FILE,
            out.display()
        ))
    })?;
    if let Some(p) = profile.filter(|&p| p != plan.profile) {
        return Err(Error::Run(format!(
            "{} is planned with the {} profile, not {}",
            out.join(plan::PLAN_FILE).display(),
            plan.profile.name(),
            p.name()
        )));
    }
    claim_output(out, plan.profile, &plan.settings)?;
    let job = plan.job(id)?;
    let pipeline = Pipeline::new(&plan, out, log);
    let started = std::time::Instant::now();
    // On the calling thread, not in a pool's: glibc serves other threads from arenas of
    // 64 MB heaps, so a 64-px training's larger tensors were mapped and unmapped at every
    // step there (docs/performance.md); the job's parallel loops use rayon's global pool.
    catch_panic(|| pipeline.run(job))
        .unwrap_or_else(|_| Err(Error::Run(format!("{id} panicked"))))?;
    Ok(format!(
        "{id} ({}) done ({:.0} s)",
        job.name,
        started.elapsed().as_secs_f64()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Stamps `dir` as `profile`'s with `settings` less `field` (a record from before the
    /// field existed), then claims it for `profile` with `settings`.
    fn claim_stamped_without(
        dir: &Path,
        profile: Profile,
        settings: &ProfileSettings,
        field: &str,
    ) -> Result<(), Error> {
        let mut old = serde_json::to_value(settings).unwrap();
        old.as_object_mut().unwrap().remove(field);
        let stamp = serde_json::json!({ "profile": profile.name(), "settings": old });
        std::fs::write(dir.join(STAMP_FILE), stamp.to_string()).unwrap();
        claim_output(dir, profile, settings)
    }

    /// Regression: a directory stamped before `placements` existed (so at the test
    /// placements) is resumed by the same profile, and still refused by a study.
    #[test]
    fn a_stamp_from_before_the_placements_field_is_read_as_test() {
        let dir = tempfile::tempdir().unwrap();
        let settings = Profile::Smoke.settings();
        claim_stamped_without(dir.path(), Profile::Smoke, &settings, "placements").unwrap();
        let study = ProfileSettings {
            placements: Family::Development,
            ..settings
        };
        let refused = claim_output(dir.path(), Profile::Smoke, &study)
            .unwrap_err()
            .to_string();
        assert!(
            refused.contains("placements \"test\" → \"development\""),
            "{refused}"
        );
        // A field the old record lacks and whose default differs is still a difference.
        let refused = claim_stamped_without(dir.path(), Profile::Smoke, &settings, "blend_in")
            .unwrap_err()
            .to_string();
        assert!(refused.contains("blend_in 0 → 5"), "{refused}");
        // A quick directory from before the validation cadence validated every epoch;
        // smoke still does, so its old directories are taken as they are.
        let quick = Profile::Quick.settings();
        let refused = claim_stamped_without(dir.path(), Profile::Quick, &quick, "validate_every")
            .unwrap_err()
            .to_string();
        assert!(refused.contains("validate_every 1 → 5"), "{refused}");
        claim_stamped_without(dir.path(), Profile::Smoke, &settings, "validate_every").unwrap();
        // Every profile refuses a directory from before the scenes were recorded: its
        // picking images came from the shared front camera.
        for profile in [Profile::Smoke, Profile::Quick] {
            let refused = claim_stamped_without(dir.path(), profile, &profile.settings(), "scenes")
                .unwrap_err()
                .to_string();
            assert!(refused.contains("scenes 1 → 2"), "{refused}");
        }
    }
}
