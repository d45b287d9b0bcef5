//! `dpl train` and `dpl predict`.

use anyhow::Context;
use clap::Args;
use dpl_model::Variant;
use dpl_model::burn::prelude::Device;
use dpl_tasks::placement::Split;
use dpl_testbed::pipeline::predict::predict;
use dpl_testbed::pipeline::training::{self, TrainOptions};
use dpl_testbed::run::config::ConfigSources;
use dpl_testbed::run::files::refuse_nonempty_dir;
use dpl_testbed::run::load_run;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

/// Train a DPL model on a dataset of demonstrations.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Dataset directory of one task (written by `dpl demos`).
    #[arg(long)]
    data: PathBuf,
    /// Recurrent part: i (one LSTM), ii (separate RNNs), iii (sensory + union RNNs).
    #[arg(long, value_enum)]
    model: Option<Variant>,
    /// Run directory (config.toml, loss.csv, loss.png, model.ckpt, last.ckpt).
    #[arg(long)]
    out: PathBuf,
    /// Number of epochs (default: the configuration's, 300).
    #[arg(long)]
    epochs: Option<usize>,
    /// The model's other modality m: torques (joint torques + grip force), wrench (the
    /// wrist F/T sensor) or torques+wrench (default: the task's — wrench for insertion,
    /// torques for the others; same as `--set data.modality=…`).
    #[arg(long, value_name = "M")]
    modality: Option<dpl_tasks::Modality>,
    /// A TOML file with `[model]` and `[train]` settings (see RUN/config.toml of any run).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override one setting, e.g. `--set train.learning_rate=3e-4` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Continue the run in --out from its last.ckpt.
    #[arg(long)]
    resume: bool,
    /// Also keep the model of every N-th epoch as RUN/epoch_NNNN.ckpt (for `dpl eval
    /// --run RUN/epoch_NNNN.ckpt`).
    #[arg(long, value_name = "N", default_value_t = 0)]
    save_every: usize,
}

/// Write open-loop predictions of a trained model on recorded sequences.
#[derive(Debug, Args)]
pub struct PredictArgs {
    /// Run directory (or a checkpoint file).
    #[arg(long)]
    run: PathBuf,
    /// Dataset directory.
    #[arg(long)]
    data: PathBuf,
    /// Output directory for strips, GIFs and joint plots.
    #[arg(long)]
    out: PathBuf,
    /// Which split.
    #[arg(long, value_enum, default_value_t = SplitArg::Validation)]
    split: SplitArg,
    /// At most this many sequences.
    #[arg(long, default_value_t = 4)]
    num: usize,
    /// Write into an output directory that already holds files.
    #[arg(long)]
    force: bool,
}

/// A dataset split on the command line.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum SplitArg {
    /// The teaching placements.
    Train,
    /// The validation placements.
    Validation,
}

impl From<SplitArg> for Split {
    fn from(s: SplitArg) -> Self {
        match s {
            SplitArg::Train => Split::Train,
            SplitArg::Validation => Split::Validation,
        }
    }
}

/// The compute device: burn's default (flex on CPU); `BURN_DEVICE` selects another
/// compiled backend.
pub fn device() -> Device {
    Device::default()
}

/// Runs `dpl train`.
pub fn run_train(args: TrainArgs) -> anyhow::Result<()> {
    if args.resume
        && (args.model.is_some()
            || args.modality.is_some()
            || args.config.is_some()
            || !args.set.is_empty())
    {
        anyhow::bail!(
            "--resume continues a run with its own configuration; only --epochs may change"
        );
    }
    let options = TrainOptions {
        data: args.data.clone(),
        out: args.out.clone(),
        sources: ConfigSources {
            file: args.config.clone(),
            variant: args.model,
            epochs: args.epochs,
            modality: args.modality,
            set: args.set.clone(),
        },
        resume: args.resume,
        save_every: args.save_every,
    };
    let device = device().autodiff();
    let pb = ProgressBar::new(0);
    pb.set_style(
        ProgressStyle::with_template(
            "epoch {pos}/{len} [{bar:25}] {msg} {elapsed_precise} ETA {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    let summary = training::train(&options, &device, |p| {
        pb.set_length(p.epochs as u64);
        pb.set_position(p.log.epoch as u64);
        let t = p.log.train;
        let val = p
            .log
            .validation
            .map_or(String::new(), |v| format!(" val {:.4}", v.total));
        pb.set_message(format!(
            "loss {:.4} (img {:.4} att {:.4} cmd {:.4} joint {:.4} torque {:.4}){val}",
            t.total, t.image, t.attention, t.commands, t.joints, t.torques
        ));
    })
    .with_context(|| format!("training {}", args.out.display()))?;
    pb.finish();
    println!(
        "trained {} epochs; best loss {:.5} at epoch {}; {:.1} frames/s; run in {}",
        summary.epochs,
        summary.best.0,
        summary.best.1,
        summary.frames_per_second,
        summary.dir.display()
    );
    Ok(())
}

/// Runs `dpl predict`.
pub fn run_predict(args: PredictArgs) -> anyhow::Result<()> {
    let ckpt = load_run(&args.run)?;
    refuse_nonempty_dir(&args.out, args.force)?;
    let mse = predict(&ckpt, &args.data, args.split.into(), args.num, &args.out)?;
    println!(
        "open-loop command MSE (normalised) {mse:.5}; predictions in {}",
        args.out.display()
    );
    Ok(())
}
