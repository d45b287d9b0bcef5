//! `dpl stress` and `dpl stress replay`.

use super::select_tasks;
use anyhow::Context;
use clap::{Args, Subcommand};
use dpl_model::Checkpoint;
use dpl_tasks::{FailureKind, StressRanges};
use dpl_testbed::closed_loop::stress::{
    EpisodeResult, StressOptions, StressPolicy, StressReport, TaskStress, replay, stress,
};
use dpl_testbed::run::files::{refuse_existing, write_new};
use dpl_testbed::run::load_run;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Randomised-placement stress runs: many episodes, a failure taxonomy, replayable seeds.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct StressArgs {
    #[command(subcommand)]
    command: Option<StressCommand>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Debug, Subcommand)]
enum StressCommand {
    /// Replay one episode of a stress run exactly (same task, policy and ranges) and write
    /// its GIF.
    Replay(ReplayArgs),
}

/// What drives the robot and what episodes are drawn from (shared by run and replay).
#[derive(Debug, Args)]
struct EpisodeArgs {
    /// `scripted` (the demonstrator) or a run directory / checkpoint of a trained model.
    #[arg(long, default_value = "scripted")]
    policy: String,
    /// Placement square scale: 1 = the training square.
    #[arg(long, default_value_t = 1.0)]
    range_scale: f64,
    /// Largest prop yaw away from nominal (degrees), drawn uniformly in ±yaw.
    #[arg(long, default_value_t = 5.0, allow_hyphen_values = true)]
    yaw: f64,
    /// Friction factor range LO,HI (contact and joint friction of the props).
    #[arg(long, value_delimiter = ',', default_values_t = [0.8, 1.2], allow_hyphen_values = true)]
    friction: Vec<f64>,
    /// Mass factor range LO,HI of the props.
    #[arg(long, value_delimiter = ',', default_values_t = [0.8, 1.25], allow_hyphen_values = true)]
    mass: Vec<f64>,
}

impl EpisodeArgs {
    fn ranges(&self) -> anyhow::Result<StressRanges> {
        let pair = |v: &[f64], name: &str| -> anyhow::Result<[f64; 2]> {
            match v {
                [a, b] => Ok([*a, *b]),
                _ => anyhow::bail!("--{name} takes two values LO,HI"),
            }
        };
        let ranges = StressRanges {
            range_scale: self.range_scale,
            yaw: self.yaw.to_radians(),
            friction: pair(&self.friction, "friction")?,
            mass: pair(&self.mass, "mass")?,
        };
        ranges.validate()?;
        Ok(ranges)
    }

    fn checkpoint(&self) -> anyhow::Result<Option<Checkpoint>> {
        if self.policy == "scripted" {
            Ok(None)
        } else {
            let path = PathBuf::from(&self.policy);
            anyhow::ensure!(
                path.exists(),
                "--policy {}: neither `scripted` nor an existing run directory or checkpoint",
                self.policy
            );
            Ok(Some(load_run(&path)?))
        }
    }
}

fn policy(ckpt: &Option<Checkpoint>) -> StressPolicy<'_> {
    ckpt.as_ref()
        .map_or(StressPolicy::Scripted, StressPolicy::Model)
}

#[derive(Debug, Args)]
struct RunArgs {
    /// Task name, or `all` (the scripted policy only: a model runs on its own task).
    #[arg(long, default_value = "all")]
    task: String,
    #[command(flatten)]
    episode: EpisodeArgs,
    /// Episodes per task.
    #[arg(long, default_value_t = 100)]
    episodes: usize,
    /// The run's seed (each episode's own seed is derived from it).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Write the report as JSON here: totals, `failures: {class: [seeds]}`, per task.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write a success-vs-offset heat map per task here (`stress_<task>.png`).
    #[arg(long, value_name = "DIR")]
    heatmap: Option<PathBuf>,
    /// Replace existing report files.
    #[arg(long)]
    force: bool,
}

#[derive(Debug, Args)]
struct ReplayArgs {
    /// The task of the episode.
    #[arg(long)]
    task: String,
    /// The episode's seed, as listed in the stress report.
    #[arg(long)]
    seed: u64,
    #[command(flatten)]
    episode: EpisodeArgs,
    /// Write the episode's GIF here.
    #[arg(long, value_name = "FILE.gif")]
    gif: Option<PathBuf>,
    /// Replace an existing GIF.
    #[arg(long)]
    force: bool,
}

/// The progress of a stress run: a bar on a terminal; otherwise (a log, a pipe) a line
/// `stress: N/M episodes, F failed` on stderr after the first episode and then at most
/// once a second.
struct Progress {
    bar: ProgressBar,
    total: u64,
    done: AtomicUsize,
    failed: AtomicUsize,
    /// When a line was last printed (without a terminal).
    last_line: std::sync::Mutex<Option<std::time::Instant>>,
}

impl Progress {
    fn new(total: u64) -> Self {
        let bar = ProgressBar::new(total);
        bar.set_style(
            ProgressStyle::with_template(
                "stress [{bar:30}] {pos}/{len} {elapsed_precise} ETA {eta} {msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        if !std::io::stderr().is_terminal() {
            bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
        }
        Self {
            bar,
            total,
            done: AtomicUsize::new(0),
            failed: AtomicUsize::new(0),
            last_line: std::sync::Mutex::new(None),
        }
    }

    fn episode(&self, success: bool) {
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        let failed = self
            .failed
            .fetch_add(usize::from(!success), Ordering::Relaxed)
            + usize::from(!success);
        if !success {
            self.bar.set_message(format!("{failed} failed"));
        }
        self.bar.inc(1);
        if self.bar.is_hidden() {
            let mut last = self
                .last_line
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            if last.is_none_or(|t| t.elapsed().as_secs_f64() >= 1.0) {
                eprintln!("stress: {done}/{} episodes, {failed} failed", self.total);
                *last = Some(std::time::Instant::now());
            }
        }
    }
}

/// Runs `dpl stress`.
pub fn run(args: StressArgs) -> anyhow::Result<()> {
    match args.command {
        Some(StressCommand::Replay(r)) => run_replay(r),
        None => run_stress(args.run),
    }
}

fn print_episode(r: &EpisodeResult) {
    let p = &r.spec.placement;
    println!(
        "seed {}: {} at ({:+.4}, {:+.4}) m, yaw {:+.2}°, friction ×{:.3}, mass ×{:.3}: progress {:.3} after {:.2} s",
        r.spec.seed,
        r.failure.map_or("success", FailureKind::name),
        p.dx,
        p.dy,
        p.yaw.to_degrees(),
        r.spec.variation.friction,
        r.spec.variation.mass,
        r.progress,
        r.duration
    );
    if let Some(e) = &r.error {
        println!("  {e}");
    }
}

fn print_report(report: &StressReport, episode: &EpisodeArgs) {
    for t in &report.tasks {
        println!(
            "{:>8}: {}/{} succeeded ({:.2} %), {} panics, {} NaN, {:.1} s",
            t.task,
            t.successes,
            t.episodes,
            100.0 * t.success_rate,
            t.panics,
            t.nan,
            t.wall_seconds
        );
        for (class, seeds) in &t.failures {
            let shown: Vec<String> = seeds.iter().take(5).map(u64::to_string).collect();
            println!(
                "          {class}: {} (seeds {}{})",
                seeds.len(),
                shown.join(", "),
                if seeds.len() > 5 { ", …" } else { "" }
            );
        }
        if let Some(seed) = t.failures.values().flatten().next() {
            println!(
                "          replay: dpl stress replay --task {} --seed {seed} --policy {} --range-scale {} --yaw {} --friction {},{} --mass {},{} --gif episode.gif",
                t.task,
                episode.policy,
                episode.range_scale,
                episode.yaw,
                episode.friction[0],
                episode.friction[1],
                episode.mass[0],
                episode.mass[1]
            );
        }
    }
    if report.interrupted {
        println!("interrupted: the report covers the episodes that ran");
    }
}

fn run_stress(args: RunArgs) -> anyhow::Result<()> {
    let ranges = args.episode.ranges()?;
    anyhow::ensure!(args.episodes > 0, "--episodes must be at least 1");
    let ckpt = args.episode.checkpoint()?;
    let tasks = match (&ckpt, args.task.as_str()) {
        (Some(c), "all") => vec![dpl_tasks::task(&c.meta.task.name)?],
        _ => select_tasks(&args.task)?,
    };
    // Refuse to replace earlier reports before anything runs.
    let mut outputs: Vec<PathBuf> = args.json.iter().cloned().collect();
    if let Some(dir) = &args.heatmap {
        outputs.extend(
            tasks
                .iter()
                .map(|t| dir.join(format!("stress_{}.png", t.name()))),
        );
    }
    for p in &outputs {
        refuse_existing(p, args.force)?;
    }
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || {
            if stop.swap(true, Ordering::SeqCst) {
                // A second Ctrl-C: leave at once.
                super::exit(130);
            }
            eprintln!(
                "\nstopping: the running episodes finish, then the partial report is written"
            );
        })
        .context("installing the Ctrl-C handler")?;
    }
    let tracker = Progress::new((args.episodes * tasks.len()) as u64);
    let progress = |r: &EpisodeResult| tracker.episode(r.success);
    let report = stress(
        &tasks,
        policy(&ckpt),
        &StressOptions {
            episodes: args.episodes,
            seed: args.seed,
            ranges,
            threads: args.threads,
            stop: Some(&stop),
            progress: &progress,
        },
    )?;
    tracker.bar.finish_and_clear();
    print_report(&report, &args.episode);
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&report.to_json())?;
        write_new(path, text.as_bytes(), args.force)?;
        println!("report: {}", path.display());
    }
    if let Some(dir) = &args.heatmap {
        for t in &report.tasks {
            let path = dir.join(format!("stress_{}.png", t.task));
            write_new(&path, &heatmap_png(t, ranges.range_scale)?, args.force)?;
            println!("heat map: {}", path.display());
        }
    }
    if report.interrupted {
        super::exit(130);
    }
    Ok(())
}

/// The success heat map of one task's episodes, as PNG bytes.
fn heatmap_png(t: &TaskStress, range_scale: f64) -> anyhow::Result<Vec<u8>> {
    let img = t.heatmap(range_scale)?;
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )?;
    Ok(bytes)
}

fn run_replay(args: ReplayArgs) -> anyhow::Result<()> {
    let ranges = args.episode.ranges()?;
    let ckpt = args.episode.checkpoint()?;
    let task = dpl_tasks::task(&args.task)?;
    if let Some(path) = &args.gif {
        refuse_existing(path, args.force)?;
    }
    let (result, frames) = replay(task.as_ref(), policy(&ckpt), &ranges, args.seed)?;
    print_episode(&result);
    if let Some(path) = &args.gif {
        anyhow::ensure!(!frames.is_empty(), "the episode recorded no frames");
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        dpl_sim::render::save_gif(&frames, 100, path)?;
        println!("GIF: {} ({} frames)", path.display(), frames.len());
    }
    Ok(())
}
