//! `dpl export --format lerobot DATASET OUT` and `dpl export --check DIR`.

use anyhow::Context;
use clap::Args;
use dpl_tasks::lerobot::{self, RootReport};
use dpl_testbed::pipeline::datasets::export_lerobot;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The npy dataset to convert (`dpl demos` writes one).
    #[arg(required_unless_present = "check", conflicts_with = "check")]
    dataset: Option<PathBuf>,
    /// Where the converted dataset goes.
    #[arg(required_unless_present = "check", conflicts_with = "check")]
    out: Option<PathBuf>,
    /// Target layout (LeRobotDataset v3.0 is the one there is).
    #[arg(long, value_enum, default_value_t = Target::Lerobot)]
    format: Target,
    /// Validate the LeRobot dataset at DIR instead: every metadata file, the counts of
    /// info.json against the tables, episode ranges against the data, every image decoded.
    #[arg(long, value_name = "DIR")]
    check: Option<PathBuf>,
    /// With --check: print the summary as JSON.
    #[arg(long, requires = "check")]
    json: bool,
    /// Replace an existing OUT.
    #[arg(long)]
    force: bool,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Target {
    /// LeRobotDataset v3.0.
    Lerobot,
}

fn print_report(r: &RootReport) {
    println!(
        "{}: LeRobot v3.0, {} episodes, {} frames at {} fps, tasks {:?}",
        r.root.display(),
        r.episodes,
        r.frames,
        r.fps,
        r.tasks
    );
    println!("  features: {}", r.features.join(", "));
}

/// Runs `dpl export`.
pub fn run(args: &ExportArgs) -> anyhow::Result<()> {
    if let Some(dir) = &args.check {
        let reports = lerobot::check(dir)?;
        if args.json {
            println!("{}", serde_json::to_string_pretty(&reports)?);
        } else {
            reports.iter().for_each(print_report);
            println!("ok");
        }
        return Ok(());
    }
    let Target::Lerobot = args.format;
    let dataset = args.dataset.as_ref().context("DATASET is required")?;
    let out = args.out.as_ref().context("OUT is required")?;
    export_lerobot(dataset, out, args.force)?;
    eprintln!(
        "{} written as LeRobot v3.0 to {}",
        dataset.display(),
        out.display()
    );
    Ok(())
}
