//! `dpl demos` (generate datasets) and `dpl demos check` (success rate of the scripted
//! demonstrator on random placements).

use anyhow::Context;
use clap::{Args, Subcommand};
use dpl_sim::render::{Renderer, RendererConfig, save_gif};
use dpl_tasks::{DemoOptions, Task, demos, run_demo};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct DemosArgs {
    #[command(subcommand)]
    command: Option<DemosCommand>,
    #[command(flatten)]
    generate: GenerateArgs,
}

#[derive(Debug, Args)]
struct GenerateArgs {
    /// Task: picking, drawer, door or all.
    #[arg(long, default_value = "all")]
    task: String,
    /// Output directory (with `all`, one subdirectory per task).
    #[arg(long, required = true)]
    out: Option<PathBuf>,
    /// Demonstrations per task (the paper: 24 = 4 per teaching position + 1 per validation position).
    #[arg(long, default_value_t = 24)]
    num: usize,
    /// Seed of the demonstrator's variability.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Task-camera image side (pixels).
    #[arg(long, default_value_t = 64)]
    image_size: u32,
    /// Also write an animated GIF of each demonstration (task camera) under OUT/gifs/.
    #[arg(long)]
    gif: bool,
    /// Replace an existing dataset.
    #[arg(long)]
    force: bool,
}

#[derive(Debug, Subcommand)]
enum DemosCommand {
    /// Run the scripted demonstrator on random evaluation placements and print its success rate.
    Check {
        /// Task: picking, drawer, door or all.
        #[arg(long, default_value = "all")]
        task: String,
        /// Number of random placements.
        #[arg(long, default_value_t = 36)]
        trials: usize,
        /// Seed of the placements and of the demonstrator.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Print JSON: {"task", "trials", "successes", "success_rate", "per_trial"}.
        #[arg(long)]
        json: bool,
    },
}

/// The tasks named by `--task`.
pub fn select_tasks(name: &str) -> anyhow::Result<Vec<Box<dyn Task>>> {
    if name == "all" {
        Ok(dpl_tasks::tasks())
    } else {
        Ok(vec![dpl_tasks::task(name)?])
    }
}

fn bar(len: usize, label: &str) -> ProgressBar {
    let pb = ProgressBar::new(len as u64);
    pb.set_style(
        ProgressStyle::with_template(
            "{prefix:>8} [{bar:30}] {pos}/{len} {elapsed_precise} ETA {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    pb.set_prefix(label.to_string());
    pb
}

fn generate(args: &GenerateArgs) -> anyhow::Result<()> {
    let out = args.out.clone().context("--out is required")?;
    anyhow::ensure!(args.num > 0, "--num must be > 0");
    let tasks = select_tasks(&args.task)?;
    let mut renderer = Renderer::new(RendererConfig::default())?;
    for task in &tasks {
        let dir = if args.task == "all" {
            out.join(task.name())
        } else {
            out.clone()
        };
        dpl_testbed::refuse_existing(&dir, args.force)?;
        let pb = bar(args.num, task.name());
        let demos = dpl_testbed::datasets::generate_dataset(
            task.as_ref(),
            args.num,
            args.seed,
            args.image_size,
            &mut renderer,
            &dir,
            args.force,
            |i| pb.set_position(i as u64),
        )?;
        pb.finish();
        if args.gif {
            write_gifs(&dir.join("gifs"), &demos, args.image_size)?;
        }
        eprintln!(
            "{}: {} demonstrations written to {}",
            task.name(),
            demos.len(),
            dir.display()
        );
    }
    Ok(())
}

fn write_gifs(dir: &Path, demos: &[dpl_tasks::dataset::Demo], size: u32) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let frame = (size * size * 3) as usize;
    for (i, d) in demos.iter().enumerate() {
        let low = d.recording.downsample(d.recording.image_stride.max(1));
        let frames: Vec<image::RgbImage> = low
            .images
            .chunks_exact(frame)
            .filter_map(|f| image::RgbImage::from_raw(size, size, f.to_vec()))
            .collect();
        save_gif(&frames, 100, dir.join(format!("demo_{i:02}.gif")))?;
    }
    Ok(())
}

#[derive(Debug, Serialize)]
struct Trial {
    index: usize,
    dx: f64,
    dy: f64,
    success: bool,
    progress: f64,
    failure: Option<String>,
}

#[derive(Debug, Serialize)]
struct CheckReport {
    task: String,
    trials: usize,
    successes: usize,
    success_rate: f64,
    per_trial: Vec<Trial>,
}

fn check(task: &dyn Task, trials: usize, seed: u64) -> anyhow::Result<CheckReport> {
    let placements = task.placements()?.evaluation(trials, seed, 1.0);
    let pb = bar(trials, task.name());
    let mut per_trial = Vec::with_capacity(trials);
    for (index, p) in placements.iter().enumerate() {
        let (o, _, _) = run_demo(
            task,
            p,
            demos::demo_seed(seed, index, 0),
            DemoOptions::default(),
        )?;
        per_trial.push(Trial {
            index,
            dx: p.dx,
            dy: p.dy,
            success: o.success,
            progress: o.progress,
            failure: o.failure.map(|f| f.to_string()),
        });
        pb.inc(1);
    }
    pb.finish_and_clear();
    let successes = per_trial.iter().filter(|t| t.success).count();
    Ok(CheckReport {
        task: task.name().to_string(),
        trials,
        successes,
        success_rate: successes as f64 / trials.max(1) as f64,
        per_trial,
    })
}

/// Runs a `dpl demos` command.
pub fn run(args: DemosArgs) -> anyhow::Result<()> {
    match args.command {
        None => generate(&args.generate),
        Some(DemosCommand::Check {
            task,
            trials,
            seed,
            json,
        }) => {
            anyhow::ensure!(trials > 0, "--trials must be > 0");
            let tasks = select_tasks(&task)?;
            let mut reports = Vec::new();
            for t in &tasks {
                reports.push(check(t.as_ref(), trials, seed)?);
            }
            if json {
                if reports.len() == 1 {
                    println!("{}", serde_json::to_string_pretty(&reports[0])?);
                } else {
                    println!("{}", serde_json::to_string_pretty(&reports)?);
                }
            } else {
                for r in &reports {
                    println!(
                        "{:<8} {:>3}/{:<3} success ({:.1} %)",
                        r.task,
                        r.successes,
                        r.trials,
                        100.0 * r.success_rate
                    );
                    for t in r.per_trial.iter().filter(|t| !t.success) {
                        println!(
                            "  trial {:>2} at ({:+.3}, {:+.3}) failed: {} (progress {:.3})",
                            t.index,
                            t.dx,
                            t.dy,
                            t.failure.as_deref().unwrap_or("?"),
                            t.progress
                        );
                    }
                }
            }
            Ok(())
        }
    }
}
