//! Argument parsing and dispatch: each command's arguments, printed results and exit
//! codes. What a command does is a call into the `dpl_testbed` library.

mod bench;
mod demos;
mod eval;
mod export;
mod render;
mod reproduce;
mod robot;
mod select;
mod stress;
mod train;

use clap::{Parser, Subcommand};

/// Deep predictive learning testbed: a Franka Panda in Rapier, off-screen rendering,
/// scripted demonstrations and DPL models.
#[derive(Debug, Parser)]
#[command(name = "dpl", version, about, long_about = None, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Inspect a robot: links, joints, forward kinematics, gravity torques.
    Robot {
        #[command(subcommand)]
        command: robot::RobotCommand,
    },
    /// Generate scripted demonstrations as a dataset, or check the demonstrator (`demos check`).
    Demos(demos::DemosArgs),
    /// Convert an npy dataset to LeRobotDataset v3.0, or validate one (`export --check DIR`).
    Export(export::ExportArgs),
    /// Render one camera frame of a task scene (or the Panda on its table) to a PNG.
    Render(render::RenderArgs),
    /// Train a DPL model on a dataset (`--model i|ii|iii`).
    Train(train::TrainArgs),
    /// Open-loop predictions of a trained model: image strips, GIFs, joint plots.
    Predict(train::PredictArgs),
    /// Choose a run's checkpoint (`train --save-every N`) by closed-loop trials.
    Select(select::SelectArgs),
    /// Evaluate a trained model in closed loop (success, jerk, attention rate, PCA).
    Eval(eval::EvalArgs),
    /// The whole pipeline for tasks × models: demos → train → select → eval → report.md,
    /// as a plan of jobs run locally, on Slurm or on Kubernetes.
    Reproduce(reproduce::ReproduceArgs),
    /// Randomised-placement stress runs (`stress replay` replays one episode).
    Stress(stress::StressArgs),
    /// Benchmarks (speed figures; tests never time anything).
    Bench {
        #[command(subcommand)]
        command: bench::BenchCommand,
    },
}

/// Runs the parsed command.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Robot { command } => robot::run(command),
        Command::Demos(args) => demos::run(args),
        Command::Export(args) => export::run(&args),
        Command::Render(args) => render::run(args),
        Command::Train(args) => train::run_train(args),
        Command::Predict(args) => train::run_predict(args),
        Command::Select(args) => select::run(args),
        Command::Eval(args) => eval::run_eval(args),
        Command::Reproduce(args) => reproduce::run(args),
        Command::Stress(args) => stress::run(args),
        Command::Bench { command } => bench::run(command),
    }
}

/// Ends the process with `code` once what `dpl` printed is flushed, without the C
/// libraries' exit-time teardown.
///
/// Mesa's software drivers (llvmpipe, lavapipe) keep threads that outlive the renderer's
/// devices. A normal exit runs the libraries' static destructors (LLVM's, libz3's) while
/// those threads still run, and 3 of 73 `dpl eval` processes on the 2-core machine (0 of
/// 100 with this exit; docs/simulation.md) died with `free(): invalid pointer` or
/// `corrupted size vs. prev_size in fastbins` (status 134) after writing all their
/// results — a core dump showed the main
/// thread in `_dl_fini` and a thread freeing its malloc cache; a Slurm or Kubernetes job
/// ending so counts as failed. Every file `dpl` writes is closed before its command
/// returns, so all that is left to do is flush stdout and stderr; `_exit` then ends every
/// thread at once.
pub fn exit(code: u8) -> ! {
    use std::io::Write;
    // Nothing can be reported if the streams are gone: exit regardless.
    let _ = std::io::stdout().flush();
    let _ = std::io::stderr().flush();
    exit_now(code)
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[allow(unsafe_code)]
fn exit_now(code: u8) -> ! {
    // SAFETY: `_exit` takes no pointers and never returns; the process ends here.
    unsafe { libc::_exit(code.into()) }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn exit_now(code: u8) -> ! {
    std::process::exit(code.into())
}

/// The tasks named by `--task`: one task, or `all`.
fn select_tasks(name: &str) -> anyhow::Result<Vec<Box<dyn dpl_tasks::Task>>> {
    if name == "all" {
        Ok(dpl_tasks::tasks())
    } else {
        Ok(vec![dpl_tasks::task(name)?])
    }
}
