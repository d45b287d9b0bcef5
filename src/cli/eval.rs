//! `dpl eval`.

use clap::Args;
use dpl_testbed::closed_loop::eval::{Batching, EvalOptions, EvalReport, evaluate, trials_csv};
use dpl_testbed::closed_loop::interpolation::Interpolation;
use dpl_testbed::closed_loop::rollout::GripperInput;
use dpl_testbed::run::files::{create_dir, refuse_existing, refuse_nonempty_dir, write_new};
use dpl_testbed::run::{load_run, run_checkpoint};
use std::path::PathBuf;

/// Evaluate a trained model in closed loop.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Run directory (its selected.ckpt when `dpl select` chose one, else model.ckpt) or a
    /// checkpoint file.
    #[arg(long)]
    run: PathBuf,
    /// Task (must be the one the model was trained on).
    #[arg(long)]
    task: String,
    /// Number of trials at random placements.
    #[arg(long, default_value_t = 36)]
    trials: usize,
    /// Seed of the placements.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Trials stepped in lockstep per batch: their task cameras rendered as the tiles of
    /// one pass, their policies and physics in parallel (0: all trials in one batch). The
    /// trials are the same, bit for bit, for any batch size.
    #[arg(long, default_value_t = 0)]
    batch: usize,
    /// Run each trial alone on a worker instead (the loop before batching; the same
    /// trials).
    #[arg(long, conflicts_with = "batch")]
    sequential: bool,
    /// Input mixing α: x = α·observed + (1−α)·predicted (joint modalities).
    #[arg(long, default_value_t = 1.0)]
    alpha: f64,
    /// How the 10 Hz joint targets are interpolated between model steps: cubic (velocity
    /// continuous) or linear (first-order hold).
    #[arg(long, value_enum, default_value_t = Interpolation::Cubic)]
    interpolation: Interpolation,
    /// What the model observes as the gripper entry of its last command: predicted (its
    /// own previous gripper prediction, continuous, as in the demonstrations) or sent (the
    /// width after the hysteresis: open or closed).
    #[arg(long, value_enum, default_value_t = GripperInput::Predicted)]
    gripper_input: GripperInput,
    /// Blend the first STEPS commands in from the measured pose: command k moves (k + 1) /
    /// (STEPS + 1) of the way from the measured joints to the model's target (the 10 Hz
    /// replay's too), so a first prediction far from the start pose is approached over
    /// STEPS periods; 0: off (`dpl reproduce`'s profiles use 5).
    #[arg(long, value_name = "STEPS", default_value_t = 0)]
    blend_in: usize,
    /// Hold the first STEPS commands at the start pose (the joints measured at the first
    /// step) before the blend-in, the 10 Hz replay's too: the model steps on while the arm
    /// stays still, so its recurrent state settles before its first target is sent; 0: off
    /// (the profiles' setting; measured at development placements in docs/evaluation.md).
    #[arg(long, value_name = "STEPS", default_value_t = 0)]
    hold: usize,
    /// Write the report as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write one GIF per trial (task view with attention points | bird's-eye view) here.
    #[arg(long)]
    gif: Option<PathBuf>,
    /// With --gif, the first N trials' GIFs only (N ≥ 1; default: every trial's; the trials
    /// are the same).
    #[arg(long, value_name = "N", requires = "gif", value_parser = clap::value_parser!(u32).range(1..))]
    gif_trials: Option<u32>,
    /// Write the PCA of trial 0's hidden states here.
    #[arg(long)]
    pca: Option<PathBuf>,
    /// Write the per-trial CSV here.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Write one per-step CSV per trial here (measured joints and commands at 10 Hz).
    #[arg(long)]
    trace: Option<PathBuf>,
    /// Replace existing output files (and write into output directories that hold files).
    #[arg(long)]
    force: bool,
}

/// Prints the aggregate table of a report.
pub fn print_report(r: &EvalReport) {
    println!(
        "trial  seed        dx      dy  success  progress  jerk[m²/s⁶]  attention[1/s]  failure"
    );
    for t in &r.trials {
        println!(
            "{:>5}  {:>6}  {:>+7.3} {:>+7.3}  {:>7}  {:>8.3}  {:>11.1}  {:>14.3}  {}",
            t.index,
            t.seed,
            t.offset[0],
            t.offset[1],
            if t.success { "yes" } else { "no" },
            t.progress,
            t.jerk,
            t.attention_rate,
            t.failure.map_or("", |f| f.name())
        );
    }
    let (lo, hi) = dpl_testbed::closed_loop::metrics::wilson_interval(r.successes, r.trial_count);
    println!(
        "{} model ({}): success {:.1}% ({}/{}, 95 % interval {:.0}–{:.0} %), jerk {:.1} ± {:.1} m²/s⁶ (demonstrations {:.1} ± {:.1}), RMS jerk {:.2} ± {:.2} m/s³ over the demonstrations' durations (demonstrations {:.2}), attention rate {:.3} ± {:.3} /s, tracking error {:.3} ± {:.3} rad; {:.1} s wall, {:.1}× real time",
        r.task,
        r.model,
        100.0 * r.success_rate,
        r.successes,
        r.trial_count,
        100.0 * lo,
        100.0 * hi,
        r.jerk.mean,
        r.jerk.std,
        r.demo_jerk.mean,
        r.demo_jerk.std,
        r.rms_jerk.mean,
        r.rms_jerk.std,
        r.demo_rms_jerk.mean,
        r.attention_rate.mean,
        r.attention_rate.std,
        r.tracking_error.mean,
        r.tracking_error.std,
        r.wall_seconds,
        r.realtime_factor
    );
    println!(
        "  reference: the scripted commands replayed at the model rate through the same loop: success {:.1}%, jerk {:.1} ± {:.1} m²/s⁶, RMS jerk {:.2} m/s³{}",
        100.0 * r.replay.success_rate,
        r.replay.jerk.mean,
        r.replay.jerk.std,
        r.replay.rms_jerk.mean,
        if r.replay.failures.is_empty() {
            String::new()
        } else {
            format!(", failures {:?}", r.replay.failures)
        }
    );
    for p in &r.pca {
        println!(
            "  PCA h[{}]: jerk {:.2} /s⁶, explained {:?}",
            p.cell, p.jerk, p.explained
        );
    }
}

/// Runs `dpl eval`. Every output is checked before a trial runs: an existing `--json` or
/// `--csv` file, or a `--gif`/`--pca`/`--trace` directory that holds files, is refused
/// without `--force`.
pub fn run_eval(args: EvalArgs) -> anyhow::Result<()> {
    for file in [&args.json, &args.csv].into_iter().flatten() {
        refuse_existing(file, args.force)?;
    }
    for dir in [&args.gif, &args.pca, &args.trace].into_iter().flatten() {
        refuse_nonempty_dir(dir, args.force)?;
    }
    let ckpt = load_run(&args.run)?;
    println!(
        "{} (epoch {})",
        run_checkpoint(&args.run).display(),
        ckpt.meta.epoch
    );
    for dir in [&args.gif, &args.pca, &args.trace].into_iter().flatten() {
        create_dir(dir)?;
    }
    let report = evaluate(
        &ckpt,
        &args.task,
        &EvalOptions {
            trials: args.trials,
            seed: args.seed,
            threads: args.threads,
            gif_dir: args.gif.clone(),
            gif_trials: args.gif_trials.map(|n| n as usize),
            pca_dir: args.pca.clone(),
            trace_dir: args.trace.clone(),
            alpha: args.alpha,
            interpolation: args.interpolation,
            gripper_input: args.gripper_input,
            blend_in: args.blend_in,
            hold: args.hold,
            range_scale: 1.0,
            references: None,
            batching: batching(args.batch, args.sequential),
        },
    )?;
    print_report(&report);
    if let Some(path) = &args.json {
        write_new(
            path,
            serde_json::to_string_pretty(&report)?.as_bytes(),
            args.force,
        )?;
    }
    if let Some(path) = &args.csv {
        write_new(path, trials_csv(&report).as_bytes(), args.force)?;
    }
    Ok(())
}

/// The batching `--batch N` and `--sequential` ask for.
pub(crate) fn batching(batch: usize, sequential: bool) -> Batching {
    match (sequential, batch) {
        (true, _) => Batching::Sequential,
        (false, 0) => Batching::All,
        (false, n) => Batching::Of(n),
    }
}
