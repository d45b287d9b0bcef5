//! The jobs of `dpl reproduce` ([`super::plan`]): each stage's work for one task or run,
//! the same whichever launcher runs it. Every job is idempotent: it first looks for its
//! outputs (a dataset's manifest, a finished training, a selection with the profile's
//! options, an evaluation of the chosen epoch with its CSV) and does nothing when they are
//! there; otherwise it (re)does its work, each file written atomically and the file that
//! marks the stage done written last, so a job killed half-way is redone.

use super::plan::{Job, Plan, Stage, record_path};
use super::profile::ProfileSettings;
use super::protocol::Family;
use super::report::{Cell, ReportInput, render_report};
use crate::Error;
use crate::closed_loop::eval::{
    EvalOptions, EvalReport, References, evaluate, references, trials_csv,
};
use crate::closed_loop::select::select;
use crate::machine::{Machine, hostname, tally};
use crate::pipeline::datasets::generate_dataset;
use crate::pipeline::predict::predict;
use crate::pipeline::training::{self, TrainOptions};
use crate::run::config::ConfigSources;
use crate::run::files::{
    create_dir, read_json_if_exists, temporary_beside, write_file, write_json,
};
use crate::run::selection::{SelectOptions, Selection};
use crate::run::{LAST_FILE, LOSS_PLOT, MODEL_FILE, SELECTED_FILE, load_run};
use dpl_model::{Checkpoint, Variant};
use dpl_sim::render::{Renderer, RendererConfig};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, PoisonError};

/// How many stages an invocation found finished by an earlier one.
#[derive(Debug, Default)]
pub(super) struct Reused {
    pub datasets: AtomicUsize,
    pub trainings: AtomicUsize,
    pub selections: AtomicUsize,
    pub evaluations: AtomicUsize,
}

impl Reused {
    fn count(&self, stage: Stage) {
        let counter = match stage {
            Stage::Demos => &self.datasets,
            Stage::Train => &self.trainings,
            Stage::Select => &self.selections,
            Stage::Eval => &self.evaluations,
            Stage::Report => return,
        };
        counter.fetch_add(1, Ordering::Relaxed);
    }

    /// "" when nothing was reused, else what was, of how many.
    pub(super) fn describe(&self, tasks: usize, runs: usize, selecting: bool) -> String {
        let [d, t, s, e] = [
            &self.datasets,
            &self.trainings,
            &self.selections,
            &self.evaluations,
        ]
        .map(|c| c.load(Ordering::Relaxed));
        if d + t + s + e == 0 {
            return String::new();
        }
        let selections = if selecting {
            format!(", {s} of {runs} checkpoint selection(s)")
        } else {
            String::new()
        };
        format!(
            " in this invocation, which reused from earlier ones {d} of {tasks} dataset(s), {t} of {runs} training(s){selections} and {e} of {runs} evaluation(s)"
        )
    }
}

/// A task × sweep point × model × seed: its data, its settings, where its run lives and how
/// its log lines begin.
struct Run {
    /// Its index in the run stages (`train/<index>`, …).
    index: usize,
    task: usize,
    /// Its demos job (task × point).
    demos: usize,
    /// The name of its data (`drawer`, `drawer-d96`).
    dataset: String,
    settings: ProfileSettings,
    /// Whether its point fills Tables II–IV (and draws the figures).
    main: bool,
    variant: Variant,
    seed: usize,
    dir: PathBuf,
    tag: String,
}

/// What the jobs of one plan share: the output directory, the plan's runs, the log, and
/// (within one process) the demonstrator references each task's evaluations at a seed's
/// placements have in common.
pub(super) struct Pipeline<'a> {
    pub plan: &'a Plan,
    pub out: PathBuf,
    pub log: &'a (dyn Fn(&str) + Send + Sync),
    pub reused: Reused,
    runs: Vec<Run>,
    references: Mutex<BTreeMap<(usize, usize), Arc<References>>>,
}

/// When a job ran and for how long: `DIR/jobs/<stage>/<name>.json`, written after its work.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct JobRecord {
    /// The job's id in the plan that ran it.
    pub id: String,
    /// Its name (task, run or `report`).
    pub name: String,
    /// The host it ran on.
    pub host: String,
    /// Start, seconds since the Unix epoch.
    pub started: f64,
    /// Wall time of its work in this sitting.
    pub seconds: f64,
    /// Work of earlier sittings that this one continued: a training resumed after a stop
    /// counts the epochs it kept (their times in its `loss.csv`); 0 for a job done in one
    /// sitting. Absent in records written before it existed, which read 0.
    #[serde(default)]
    pub earlier_seconds: f64,
    /// The machine it ran on (CPU, SIMD, threads, device, renderer); absent in records
    /// written before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub machine: Option<Machine>,
}

impl JobRecord {
    /// The job's work over all its sittings (s): what a stop lost after the last
    /// checkpoint is in none.
    pub fn work(&self) -> f64 {
        self.seconds + self.earlier_seconds
    }
}

impl<'a> Pipeline<'a> {
    /// The jobs of `plan` writing into `out`.
    pub(super) fn new(plan: &'a Plan, out: &Path, log: &'a (dyn Fn(&str) + Send + Sync)) -> Self {
        let points = plan.conditions.len().max(1);
        let runs = plan
            .jobs
            .iter()
            .filter(|j| j.stage == Stage::Train)
            .map(|j| {
                let task = j.task.clone().unwrap_or_default();
                let t = plan.tasks.iter().position(|x| *x == task).unwrap_or(0);
                let (variant, seed) = (j.model.unwrap_or(Variant::Single), j.seed.unwrap_or(0));
                let dataset = plan.dataset(t, j.condition);
                Run {
                    index: j.index,
                    task: t,
                    demos: t * points + j.condition,
                    settings: plan.settings_at(j.condition),
                    main: j.condition == plan.main_condition(),
                    dir: run_dir(out, &dataset, variant, seed),
                    tag: format!("[{dataset} ({}) seed {seed}]", variant.name()),
                    dataset,
                    variant,
                    seed,
                }
            })
            .collect();
        Self {
            plan,
            out: out.to_path_buf(),
            log,
            reused: Reused::default(),
            runs,
            references: Mutex::default(),
        }
    }

    fn selecting(&self) -> bool {
        self.plan.settings.select_every > 0
    }

    fn data(&self, dataset: &str) -> PathBuf {
        self.out.join("data").join(dataset)
    }

    /// Runs `job` (of this plan); a job whose outputs are there already does nothing.
    /// After work, its timing record is written.
    pub(super) fn run(&self, job: &Job) -> Result<(), Error> {
        // Held to the end of the job: the same job started elsewhere meanwhile is refused.
        let what = format!("job {} of {}", job.id, self.out.display());
        let _lock = super::hold_lock(&super::plan::lock_path(&self.out, job), &what)?;
        let started = std::time::SystemTime::now();
        let clock = std::time::Instant::now();
        let one_sitting = |worked: bool| worked.then_some(0.0);
        let earlier = match job.stage {
            Stage::Demos => one_sitting(self.demos(job)?),
            Stage::Train => self.train(&self.runs[job.index])?,
            Stage::Select => one_sitting(self.select(&self.runs[job.index])?.1),
            Stage::Eval => one_sitting(self.eval(&self.runs[job.index])?),
            Stage::Report => {
                self.report(None)?;
                Some(0.0)
            }
        };
        let Some(earlier_seconds) = earlier else {
            self.reused.count(job.stage);
            return Ok(());
        };
        let record = JobRecord {
            id: job.id.clone(),
            name: job.name.clone(),
            host: hostname(),
            started: started
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0.0, |d| d.as_secs_f64()),
            seconds: clock.elapsed().as_secs_f64(),
            earlier_seconds,
            machine: Some(Machine::current()),
        };
        let path = record_path(&self.out, job);
        create_dir(path.parent().unwrap_or(&self.out))?;
        write_json(&path, &record)
    }

    /// The demonstrations of a demos job (a task at a sweep point), generated into a
    /// directory of this process's own and moved into place once complete; `false` when
    /// they were there.
    fn demos(&self, job: &Job) -> Result<bool, Error> {
        let name = &job.name;
        let data = self.data(name);
        if self.has_demos(name) {
            (self.log)(&format!("[{name}] demos: done ({})", data.display()));
            return Ok(false);
        }
        let settings = self.plan.settings_at(job.condition);
        (self.log)(&format!("[{name}] demos: generating {}", settings.demos));
        let task = dpl_tasks::task(job.task.as_deref().unwrap_or_default())?;
        let mut renderer = Renderer::new(RendererConfig::default())?;
        let partial = temporary_beside(&data);
        let _ = std::fs::remove_dir_all(&partial);
        let (n, size) = (settings.demos, settings.image_size);
        let written = generate_dataset(
            task.as_ref(),
            n,
            0,
            size,
            &mut renderer,
            &partial,
            false,
            |_| {},
        )
        .map(|_| ())
        .and_then(|()| {
            // A half-written dataset of an earlier, killed job (no manifest) goes.
            let _ = std::fs::remove_dir_all(&data);
            std::fs::rename(&partial, &data)
                .map_err(|e| Error::Run(format!("{}: {e}", data.display())))
        });
        if written.is_err() {
            let _ = std::fs::remove_dir_all(&partial);
        }
        written.map(|()| true)
    }

    /// Trains (or resumes) a run to the profile's epochs: the seconds of the epochs an
    /// earlier sitting had trained (0 for a fresh run), `None` when it was finished.
    fn train(&self, run: &Run) -> Result<Option<f64>, Error> {
        let (tag, settings, log) = (&run.tag, &run.settings, self.log);
        if finished(&run.dir, settings.epochs) {
            log(&format!("{tag} train: done"));
            return Ok(None);
        }
        self.require(run, Stage::Demos, self.has_demos(&run.dataset))?;
        let resume = run.dir.join(LAST_FILE).exists();
        let resuming = if resume { " (resuming)" } else { "" };
        log(&format!(
            "{tag} train: {} epochs{resuming}",
            settings.epochs
        ));
        let options = TrainOptions {
            data: self.data(&run.dataset),
            out: run.dir.clone(),
            sources: ConfigSources {
                file: None,
                variant: (!resume).then_some(run.variant),
                epochs: Some(settings.epochs),
                modality: None,
                set: if resume {
                    vec![]
                } else {
                    settings.overrides(run.seed)
                },
            },
            resume,
            save_every: settings.select_every,
        };
        let device = dpl_model::burn::prelude::Device::default().autodiff();
        let summary = training::train(&options, &device, |p| {
            let validation = p
                .log
                .validation
                .map_or(String::new(), |v| format!(", validation {:.4}", v.total));
            log(&format!(
                "{tag} epoch {}/{}: loss {:.4}{validation} ({:.1} s)",
                p.log.epoch, p.epochs, p.log.train.total, p.seconds
            ));
        })?;
        log(&format!(
            "{tag} train: {:.1} frames/s",
            summary.frames_per_second
        ));
        Ok(Some(summary.earlier_seconds))
    }

    /// Whether `job` is a training whose run has all its epochs already (a launcher runs
    /// it here, where finding it done is counted as reused, instead of starting a process).
    pub(super) fn is_finished_training(&self, job: &Job) -> bool {
        job.stage == Stage::Train && {
            let run = &self.runs[job.index];
            finished(&run.dir, run.settings.epochs)
        }
    }

    fn select_options(run: &Run) -> SelectOptions {
        let s = &run.settings;
        SelectOptions {
            trials: s.select_trials,
            seed: Family::Selection.seed(run.seed),
            from_epoch: s.select_from,
            blend_in: s.blend_in,
            // No profile holds (`dpl eval --hold`, docs/evaluation.md).
            hold: 0,
            threads: None,
        }
    }

    /// The run's selection made with the profile's options, if it has one.
    fn selection_done(&self, run: &Run) -> Result<Option<Selection>, Error> {
        Ok(Selection::read(&run.dir)?.filter(|done| {
            done.options == Self::select_options(run) && run.dir.join(SELECTED_FILE).exists()
        }))
    }

    /// The checkpoint selection of a finished run, read back or made; and whether it was
    /// made now.
    fn select(&self, run: &Run) -> Result<(Selection, bool), Error> {
        let (tag, log) = (&run.tag, self.log);
        if let Some(done) = self.selection_done(run)? {
            log(&format!("{tag} select: done (epoch {})", done.best().epoch));
            return Ok((done, false));
        }
        self.require(run, Stage::Train, finished(&run.dir, run.settings.epochs))?;
        let s = &run.settings;
        log(&format!(
            "{tag} select: {} trials per checkpoint from epoch {}",
            s.select_trials, s.select_from
        ));
        let task = &self.plan.tasks[run.task];
        let selection = select(&run.dir, task, &Self::select_options(run), |c| {
            log(&format!(
                "{tag} select: epoch {}: {} of {} successes, progress {:.3}",
                c.epoch, c.successes, s.select_trials, c.progress
            ));
        })?;
        log(&format!(
            "{tag} select: chose epoch {}",
            selection.best().epoch
        ));
        Ok((selection, true))
    }

    /// An error naming the job of `stage` that must run before `run`'s next one.
    fn require(&self, run: &Run, stage: Stage, done: bool) -> Result<(), Error> {
        if done {
            return Ok(());
        }
        let index = match stage {
            Stage::Demos => run.demos,
            _ => run.index,
        };
        Err(Error::Run(format!(
            "{} {} has not finished: run `dpl reproduce --out {} --job {}/{index}` first",
            run.tag,
            stage.name(),
            self.out.display(),
            stage.name()
        )))
    }

    fn has_demos(&self, dataset: &str) -> bool {
        self.data(dataset).join("manifest.json").exists()
    }

    fn eval_stem(run: &Run) -> String {
        format!("{}_{}_seed{}", run.dataset, run.variant.name(), run.seed)
    }

    /// The run's finished evaluation: its report, of the selected epoch, with its CSV.
    fn evaluation_done(&self, run: &Run, selection: Option<&Selection>) -> Option<EvalReport> {
        let eval_dir = self.out.join("eval");
        let stem = Self::eval_stem(run);
        let report = cached_report(&eval_dir.join(format!("{stem}.json")), selection)?;
        eval_dir
            .join(format!("{stem}.csv"))
            .exists()
            .then_some(report)
    }

    /// The selection the run's evaluation is of (none when the profile does not select).
    fn chosen(&self, run: &Run) -> Result<Option<Selection>, Error> {
        if !self.selecting() {
            self.require(run, Stage::Train, finished(&run.dir, run.settings.epochs))?;
            return Ok(None);
        }
        let done = self.selection_done(run)?;
        self.require(run, Stage::Select, done.is_some())?;
        Ok(done)
    }

    /// Evaluates a run at its settings' placement family (test; development in a study)
    /// and draws the first seed's figures; `false` when its evaluation was there. The
    /// report JSON, which marks it done, is written last.
    fn eval(&self, run: &Run) -> Result<bool, Error> {
        let (tag, seed, log) = (&run.tag, run.seed, self.log);
        let selection = self.chosen(run)?;
        if self.evaluation_done(run, selection.as_ref()).is_some() {
            log(&format!("{tag} eval: done"));
            return Ok(false);
        }
        let settings = &run.settings;
        log(&format!("{tag} eval: {} trials", settings.trials));
        let ckpt = load_run(&run.dir)?;
        let task = &self.plan.tasks[run.task];
        let placements = EvalOptions {
            trials: settings.trials,
            seed: settings.placements.seed(seed),
            blend_in: settings.blend_in,
            ..EvalOptions::default()
        };
        let shared = self.shared_references(run, &placements, ckpt.meta.task.control_hz)?;
        let first = seed == 0 && run.main;
        let figures = self.out.join("figures");
        create_dir(&figures)?;
        let stem = Self::eval_stem(run);
        // The first seed's figures: the PCA and the GIF of the first trial, recorded as it
        // runs with the others.
        let gif = figures.join(format!("{stem}_trials"));
        if first {
            create_dir(&gif)?;
        }
        let report = evaluate(
            &ckpt,
            task,
            &EvalOptions {
                pca_dir: first.then(|| figures.clone()),
                gif_dir: first.then_some(gif),
                gif_trials: Some(1),
                references: Some(shared),
                ..placements
            },
        )?;
        if first {
            self.first_seed_figures(run, &ckpt, &stem)?;
        }
        let eval_dir = self.out.join("eval");
        create_dir(&eval_dir)?;
        write_file(
            &eval_dir.join(format!("{stem}.csv")),
            trials_csv(&report).as_bytes(),
        )?;
        write_json(&eval_dir.join(format!("{stem}.json")), &report)?;
        log(&format!(
            "{tag} eval: success {:.1}%, jerk {:.1}, attention {:.3}",
            100.0 * report.success_rate,
            report.jerk.mean,
            report.attention_rate.mean
        ));
        Ok(true)
    }

    /// The demonstrator references at `placements`, shared by every model of the task in
    /// this process (computed again, to the same values, by another process).
    fn shared_references(
        &self,
        run: &Run,
        placements: &EvalOptions,
        control_hz: f64,
    ) -> Result<Arc<References>, Error> {
        let mut map = self
            .references
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        let key = (run.task, run.seed);
        if let Some(r) = map.get(&key) {
            return Ok(Arc::clone(r));
        }
        let task = &self.plan.tasks[run.task];
        let r = Arc::new(references(task, placements, control_hz)?);
        map.insert(key, Arc::clone(&r));
        Ok(r)
    }

    /// The figures of a task × model's first seed besides its evaluation's (the PCA and
    /// the first trial's GIF): its loss curve and open-loop predictions on one validation
    /// sequence.
    fn first_seed_figures(&self, run: &Run, ckpt: &Checkpoint, stem: &str) -> Result<(), Error> {
        let figures = self.out.join("figures");
        let _ = std::fs::copy(
            run.dir.join(LOSS_PLOT),
            figures.join(format!("{stem}_loss.png")),
        );
        let predictions = figures.join(format!("{stem}_predictions"));
        predict(
            ckpt,
            &self.data(&run.dataset),
            dpl_tasks::Split::Validation,
            1,
            &predictions,
        )?;
        Ok(())
    }

    /// The job of `run`'s chain that has not finished (`None`: its evaluation is there),
    /// or the evaluation.
    fn evaluated(&self, r: usize) -> Result<(EvalReport, Option<Selection>), String> {
        let run = &self.runs[r];
        let missing = |stage: Stage| format!("{}/{r}", stage.name());
        if !self.has_demos(&run.dataset) {
            return Err(format!("demos/{}", run.demos));
        }
        if !finished(&run.dir, run.settings.epochs) {
            return Err(missing(Stage::Train));
        }
        let selection = if self.selecting() {
            let done = self.selection_done(run).ok().flatten();
            Some(done.ok_or_else(|| missing(Stage::Select))?)
        } else {
            None
        };
        let report = self
            .evaluation_done(run, selection.as_ref())
            .ok_or_else(|| missing(Stage::Eval))?;
        Ok((report, selection))
    }

    /// Writes `report.md` and `results.json` from every run's evaluation on disk, with
    /// `wall` (this invocation's wall-time sentence) or, without it, the jobs' records;
    /// returns the report's path. A run whose chain has not finished is an error naming
    /// the job to run and its log.
    pub(super) fn report(&self, wall: Option<&str>) -> Result<PathBuf, Error> {
        let (mut cells, mut missing, mut main) = (Vec::new(), Vec::new(), Vec::new());
        let per_cell = self.plan.seeds;
        for chunk in (0..self.runs.len()).collect::<Vec<_>>().chunks(per_cell) {
            let mut runs = Vec::new();
            for &r in chunk {
                match self.evaluated(r) {
                    Ok(e) => runs.push(e),
                    Err(job) if !missing.contains(&job) => missing.push(job),
                    Err(_) => {}
                }
            }
            let first = &self.runs[chunk[0]];
            let cell = cell_of(&self.plan.tasks[first.task], first, runs);
            if first.main {
                main.push(cell.clone());
            }
            cells.push(cell);
        }
        if !missing.is_empty() {
            return Err(self.unfinished(&missing));
        }
        let records = self.records();
        let timing = super::timing::summarise(self.plan, &records);
        let wall = wall.map_or_else(|| timing.sentence(), ToString::to_string);
        let machine = Machine::current();
        let machines = tally(
            records.iter().filter_map(|(_, r)| r.machine.as_ref()),
            machine.clone(),
        );
        let report = render_report(&ReportInput {
            machines: &machines,
            profile: self.plan.profile,
            models: &self.plan.models,
            seeds: self.plan.seeds,
            settings: &self.plan.settings,
            tasks: &self.plan.tasks,
            cells: &main,
            sweep: &cells,
            wall: &wall,
            jobs: &timing,
        });
        let path = self.out.join("report.md");
        write_file(&path, report.as_bytes())?;
        let json = serde_json::json!({
            "profile": self.plan.profile.name(),
            "settings": self.plan.settings,
            "conditions": self.plan.conditions,
            "machine": machine,
            "machines": machines
                .iter()
                .map(|(m, jobs)| serde_json::json!({"machine": m, "jobs": jobs}))
                .collect::<Vec<_>>(),
            "jobs": timing,
            "cells": cells,
        });
        write_json(&self.out.join("results.json"), &json)?;
        Ok(path)
    }

    /// The error of a report whose `missing` jobs (ids) have not finished.
    fn unfinished(&self, missing: &[String]) -> Error {
        let out = self.out.display();
        let jobs: Vec<String> = missing
            .iter()
            .map(|id| {
                let job = self.plan.job(id).map_or(String::new(), |j| j.name.clone());
                let log = self
                    .out
                    .join("logs")
                    .join(format!("{}.out", id.replace('/', "-")));
                let log = if log.exists() {
                    format!(", log {}", log.display())
                } else {
                    String::new()
                };
                format!("{id} ({job}{log}): `dpl reproduce --out {out} --job {id}`")
            })
            .collect();
        Error::Run(format!(
            "{} run(s) have not finished, so there is no report yet; rerun {}; or run the launching command again, which resumes",
            missing.len(),
            jobs.join("; ")
        ))
    }

    /// Every job record in `DIR/jobs/` of this plan's jobs.
    fn records(&self) -> Vec<(String, JobRecord)> {
        self.plan
            .jobs
            .iter()
            .filter_map(|job| {
                let record = read_json_if_exists(&record_path(&self.out, job), "a job record");
                Some((job.id.clone(), record.ok().flatten()?))
            })
            .collect()
    }
}

/// A run's directory: `out/runs/<task>/<model>/seed<k>`.
fn run_dir(out: &Path, task: &str, variant: Variant, seed: usize) -> PathBuf {
    out.join("runs")
        .join(task)
        .join(variant.name())
        .join(format!("seed{seed}"))
}

fn finished(run: &Path, epochs: usize) -> bool {
    Checkpoint::load(&run.join(LAST_FILE)).is_ok_and(|c| c.meta.epoch >= epochs)
        && run.join(MODEL_FILE).exists()
}

/// The evaluation report saved by an earlier invocation, if it is of `selection`'s epoch.
fn cached_report(path: &Path, selection: Option<&Selection>) -> Option<EvalReport> {
    let text = std::fs::read_to_string(path).ok()?;
    let report: EvalReport = serde_json::from_str(&text).ok()?;
    selection
        .is_none_or(|s| s.best().epoch == report.epochs)
        .then_some(report)
}

/// The table cell of a task × sweep point × model from its runs' evaluations (in seed
/// order); `run` is the first of them.
fn cell_of(task: &str, run: &Run, runs: Vec<(EvalReport, Option<Selection>)>) -> Cell {
    let mut cell = Cell {
        task: task.into(),
        dataset: run.dataset.clone(),
        demos: run.settings.demos,
        image_size: run.settings.image_size,
        model: run.variant.name().into(),
        modality: runs
            .first()
            .map_or_else(String::new, |(r, _)| r.modality.clone()),
        success: vec![],
        successes: vec![],
        trials: vec![],
        jerk: vec![],
        rms_jerk: vec![],
        attention: vec![],
        demo_jerk: vec![],
        replay_success: vec![],
        replay_jerk: vec![],
        demo_rms_jerk: vec![],
        replay_rms_jerk: vec![],
        epochs: run.settings.epochs,
        evaluated_epoch: vec![],
        selections: vec![],
    };
    for (report, selection) in runs {
        cell.success.push(100.0 * report.success_rate);
        cell.successes.push(report.successes);
        cell.trials.push(report.trial_count);
        cell.jerk.push(report.jerk.mean);
        cell.rms_jerk.push(report.rms_jerk.mean);
        cell.demo_rms_jerk.push(report.demo_rms_jerk.mean);
        cell.replay_rms_jerk.push(report.replay.rms_jerk.mean);
        cell.attention.push(report.attention_rate.mean);
        cell.demo_jerk.push(report.demo_jerk.mean);
        cell.replay_success.push(100.0 * report.replay.success_rate);
        cell.replay_jerk.push(report.replay.jerk.mean);
        cell.evaluated_epoch.push(report.epochs);
        cell.selections.extend(selection);
    }
    cell
}
