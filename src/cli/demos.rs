//! `dpl demos` (generate datasets) and `dpl demos check` (success rate of the scripted
//! demonstrator on random placements).

use super::select_tasks;
use anyhow::Context;
use clap::{Args, Subcommand};
use dpl_sim::render::{Renderer, RendererConfig};
use dpl_testbed::pipeline::datasets::{
    CheckReport, DemoSet, Format, check_demonstrator, write_demo_gifs,
};
use dpl_testbed::run::files::refuse_existing;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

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
    /// Layout: `npy` (eipl-style arrays per split) or `lerobot` (LeRobotDataset v3.0, with
    /// the 50 Hz streams as a second dataset in `sensor_50hz/`).
    #[arg(long, value_enum, default_value_t = FormatArg::Npy)]
    format: FormatArg,
    /// Replace an existing dataset.
    #[arg(long)]
    force: bool,
}

/// `--format`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub(super) enum FormatArg {
    /// eipl-style `.npy` arrays.
    Npy,
    /// LeRobotDataset v3.0.
    Lerobot,
}

impl From<FormatArg> for Format {
    fn from(f: FormatArg) -> Self {
        match f {
            FormatArg::Npy => Format::Npy,
            FormatArg::Lerobot => Format::LeRobot,
        }
    }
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
        refuse_existing(&dir, args.force)?;
        let pb = bar(args.num, task.name());
        let set = DemoSet::record(
            task.as_ref(),
            args.num,
            args.seed,
            args.image_size,
            &mut renderer,
            |i| pb.set_position(i as u64),
        )?;
        set.write(&dir, args.format.into(), args.force)?;
        pb.finish();
        if args.gif {
            write_demo_gifs(&dir.join("gifs"), &set.demos, args.image_size)?;
        }
        eprintln!(
            "{}: {} demonstrations written to {}",
            task.name(),
            set.demos.len(),
            dir.display()
        );
    }
    Ok(())
}

fn print_check(r: &CheckReport) {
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
            let mut reports = Vec::new();
            for t in &select_tasks(&task)? {
                let pb = bar(trials, t.name());
                reports.push(check_demonstrator(t.as_ref(), trials, seed, |i| {
                    pb.set_position(i as u64);
                })?);
                pb.finish_and_clear();
            }
            match (json, reports.as_slice()) {
                (true, [one]) => println!("{}", serde_json::to_string_pretty(one)?),
                (true, _) => println!("{}", serde_json::to_string_pretty(&reports)?),
                (false, _) => reports.iter().for_each(print_check),
            }
            Ok(())
        }
    }
}
