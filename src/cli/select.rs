//! `dpl select`.

use clap::Args;
use dpl_testbed::closed_loop::select::select;
use dpl_testbed::run::selection::SelectOptions;
use dpl_testbed::run::{SELECTED_FILE, SELECTION_FILE};
use std::path::PathBuf;

/// Choose a run's checkpoint by closed-loop trials.
#[derive(Debug, Args)]
pub struct SelectArgs {
    /// Run directory trained with `--save-every N`.
    #[arg(long)]
    run: PathBuf,
    /// Task (must be the one the model was trained on).
    #[arg(long)]
    task: String,
    /// Trials per candidate checkpoint.
    #[arg(long, default_value_t = SelectOptions::default().trials)]
    trials: usize,
    /// Seed of the selection placements (`dpl reproduce` selects at 500 + training seed and
    /// reports at 20000 + training seed: keep this apart from the seed you report).
    #[arg(long, default_value_t = SelectOptions::default().seed)]
    seed: u64,
    /// Leave out snapshots of earlier epochs (model.ckpt is always a candidate).
    #[arg(long, default_value_t = 0)]
    from_epoch: usize,
    /// Blend each trial's first STEPS commands in from the measured pose (as `dpl eval
    /// --blend-in`; 0: off; `dpl reproduce`'s profiles use 5).
    #[arg(long, value_name = "STEPS", default_value_t = 0)]
    blend_in: usize,
    /// Hold each trial's first STEPS commands at the start pose before the blend-in (as
    /// `dpl eval --hold`; 0: off).
    #[arg(long, value_name = "STEPS", default_value_t = 0)]
    hold: usize,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
}

/// Runs `dpl select`.
pub fn run(args: SelectArgs) -> anyhow::Result<()> {
    println!("candidate          epoch  successes  progress  failures");
    let trials = args.trials;
    let selection = select(
        &args.run,
        &args.task,
        &SelectOptions {
            trials,
            seed: args.seed,
            from_epoch: args.from_epoch,
            blend_in: args.blend_in,
            hold: args.hold,
            threads: args.threads,
        },
        |c| {
            let failures: Vec<String> =
                c.failures.iter().map(|(k, n)| format!("{k} {n}")).collect();
            println!(
                "{:<17}  {:>5}  {:>4} / {:<3}  {:>8.3}  {}",
                c.file,
                c.epoch,
                c.successes,
                trials,
                c.progress,
                failures.join(", ")
            );
        },
    )?;
    let best = selection.best();
    println!(
        "chose {} (epoch {}: {} of {trials} successes, mean progress {:.3}); copied to {} and recorded in {}",
        best.file,
        best.epoch,
        best.successes,
        best.progress,
        args.run.join(SELECTED_FILE).display(),
        args.run.join(SELECTION_FILE).display()
    );
    Ok(())
}
