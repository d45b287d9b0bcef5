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
//! The stages live in [`profile`] (what a profile sets), `jobs` (training, selection and
//! evaluation of a task's runs on parallel workers) and `report` (`report.md`).

mod jobs;
pub mod profile;
pub mod protocol;
mod report;

pub use profile::{Profile, ProfileSettings};
pub use report::Cell;

use crate::Error;
use crate::machine::Machine;
use crate::pipeline::datasets::generate_dataset;
use crate::run::files::{create_dir, write_file, write_json};
use dpl_model::Variant;
use dpl_sim::render::{Renderer, RendererConfig};
use jobs::{Evaluated, Reused, TaskContext, TrainJob, run_jobs};
use report::{ReportInput, render_report};
use std::path::{Path, PathBuf};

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
    /// Output directory.
    pub out: PathBuf,
    /// Workers (at least 1), each with its own thread pool, each taking a training before
    /// an evaluation. One 32-px training does not keep two cores busy (its recurrent part
    /// is sequential), so trainings side by side finish sooner than one after another, and
    /// with fewer workers than runs the first models are evaluated while the last trains.
    pub train_jobs: usize,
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
            .field("out", &self.out)
            .field("train_jobs", &self.train_jobs)
            .finish_non_exhaustive()
    }
}

/// The file recording what an output directory was begun with.
pub const STAMP_FILE: &str = "reproduce.json";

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
        let differences: Vec<String> = now
            .as_object()
            .into_iter()
            .flatten()
            .filter_map(|(key, value)| match then["settings"].get(key.as_str()) {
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

/// Runs the pipeline; returns the report's path and a one-line summary.
pub fn reproduce(options: &ReproduceOptions) -> Result<String, Error> {
    let settings = options.profile.settings();
    let tasks = if options.tasks.is_empty() {
        options.profile.default_tasks()
    } else {
        options.tasks.clone()
    };
    check_choices(&tasks, options)?;
    let out = &options.out;
    claim_output(out, options.profile, &settings)?;
    let reused = Reused::default();
    for dir in ["figures", "eval"] {
        create_dir(&out.join(dir))?;
    }
    let started = std::time::Instant::now();
    let cells = reproduce_tasks(options, &settings, &tasks, &reused)?;
    let wall = format!(
        "Wall time {:.0} s{}.",
        started.elapsed().as_secs_f64(),
        reused.describe(
            tasks.len(),
            cells.len() * options.seeds,
            settings.select_every > 0
        )
    );
    let machine = Machine::current();
    let report = render_report(&ReportInput {
        machine: &machine,
        profile: options.profile,
        models: &options.models,
        seeds: options.seeds,
        settings: &settings,
        tasks: &tasks,
        cells: &cells,
        wall: &wall,
    });
    let path = out.join("report.md");
    write_file(&path, report.as_bytes())?;
    let json = serde_json::json!({
        "profile": options.profile.name(),
        "settings": settings,
        "machine": machine,
        "cells": cells,
    });
    write_json(&out.join("results.json"), &json)?;
    Ok(format!(
        "report in {} ({:.0} s)",
        path.display(),
        started.elapsed().as_secs_f64()
    ))
}

/// The demonstrations of `task`, generated unless an earlier invocation wrote them;
/// returns their directory.
fn task_dataset(
    options: &ReproduceOptions,
    settings: &ProfileSettings,
    task: &dyn dpl_tasks::Task,
    reused: &Reused,
) -> Result<PathBuf, Error> {
    let (name, log) = (task.name(), &options.log);
    let data = options.out.join("data").join(name);
    if data.join("manifest.json").exists() {
        log(&format!("[{name}] demos: done ({})", data.display()));
        Reused::count(&reused.datasets);
        return Ok(data);
    }
    log(&format!("[{name}] demos: generating {}", settings.demos));
    let mut renderer = Renderer::new(RendererConfig::default())?;
    let (n, size) = (settings.demos, settings.image_size);
    generate_dataset(task, n, 0, size, &mut renderer, &data, false, |_| {})?;
    Ok(data)
}

/// The training runs of task number `index`: every model × seed, in model order, then seed
/// order.
fn task_jobs(options: &ReproduceOptions, index: usize, task: &str) -> Vec<TrainJob> {
    options
        .models
        .iter()
        .flat_map(|&variant| (0..options.seeds).map(move |seed| (variant, seed)))
        .map(|(variant, seed)| TrainJob {
            task: index,
            run: options
                .out
                .join("runs")
                .join(task)
                .join(variant.name())
                .join(format!("seed{seed}")),
            tag: format!("[{task} ({}) seed {seed}]", variant.name()),
            variant,
            seed,
        })
        .collect()
}

/// Every task's demonstrations, then every task × model × seed trained, selected and
/// evaluated on one pool of workers: the table cells, task by task in `tasks` order.
fn reproduce_tasks(
    options: &ReproduceOptions,
    settings: &ProfileSettings,
    tasks: &[String],
    reused: &Reused,
) -> Result<Vec<Cell>, Error> {
    let mut contexts = Vec::new();
    let mut jobs = Vec::new();
    for (index, task_name) in tasks.iter().enumerate() {
        let task = dpl_tasks::task(task_name)?;
        let data = task_dataset(options, settings, task.as_ref(), reused)?;
        jobs.extend(task_jobs(options, index, task.name()));
        contexts.push(TaskContext {
            task: task.name(),
            data,
            figures: options.out.join("figures"),
            eval_dir: options.out.join("eval"),
            settings: *settings,
            log: options.log.as_ref(),
            reused,
            references: Default::default(),
        });
    }
    let mut reports = run_jobs(&jobs, &contexts, options.train_jobs)?.into_iter();
    // Jobs are in task order, then model order, then seed order.
    Ok(contexts
        .iter()
        .flat_map(|ctx| {
            options
                .models
                .iter()
                .map(move |&variant| (ctx.task, variant))
        })
        .map(|(task, variant)| {
            let runs: Vec<Evaluated> = reports.by_ref().take(options.seeds).collect();
            cell_of(task, variant, settings.epochs, runs)
        })
        .collect())
}

/// The table cell of a task × model from its runs' evaluations (in seed order).
fn cell_of(task: &str, variant: Variant, epochs: usize, runs: Vec<Evaluated>) -> Cell {
    let mut cell = Cell {
        task: task.into(),
        model: variant.name().into(),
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
        epochs,
        evaluated_epoch: vec![],
        selections: vec![],
    };
    for Evaluated { report, selection } in runs {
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
