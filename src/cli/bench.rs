//! `dpl bench …`: argument parsing and printing; the measurements are
//! [`dpl_testbed::bench`]'s.

use clap::Subcommand;
use clap::builder::TypedValueParser as _;
use dpl_model::Kernels;
use dpl_testbed::bench::{self, Backend, TrainBenchOptions};

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Simulated seconds per wall-clock second of an evaluation's closed-loop trials
    /// (physics, rendering and the Table-I model at 64×64, untrained weights): each trial
    /// alone on one core and on all cores, then all trials in lockstep batches.
    Rollout {
        /// Task.
        #[arg(long, default_value = "drawer")]
        task: String,
        /// Trials of each evaluation (36: a Table-II evaluation).
        #[arg(long, default_value_t = 36)]
        trials: usize,
        /// Print JSON: {"results": [{"task", "loop", "threads", "realtime_factor",
        /// "wall_seconds", "trials", "phases"}]}; the batched loop's phases {"render",
        /// "control", "controllers"} in wall seconds.
        #[arg(long)]
        json: bool,
    },
    /// Physics steps per second, single thread: the Panda tracking a slow joint-space
    /// sinusoid above a 5 cm cube on the table (grasp-capable Rapier settings).
    Physics {
        /// Physics step in seconds.
        #[arg(long, default_value_t = 0.002)]
        dt: f64,
        /// Number of physics steps to time.
        #[arg(long, default_value_t = 5000)]
        steps: usize,
        /// Rapier solver iterations per step (the testbed's grasps are validated at 4;
        /// other values measure what the setting costs).
        #[arg(long, default_value_t = 4)]
        solver_iterations: usize,
        /// Lever: collision groups that drop every pair of two robot colliders (not the
        /// testbed's setting; measures what the narrow phase's self-pairs cost).
        #[arg(long)]
        drop_self_pairs: bool,
        /// Lever: let the props sleep (not the testbed's setting; measures what an awake
        /// prop at rest costs).
        #[arg(long)]
        sleeping_props: bool,
        /// Also time each part of a step (servo, Rapier's broad phase, narrow phase,
        /// islands, solver, sensing) and count the narrow phase's collider pairs by kind.
        #[arg(long)]
        breakdown: bool,
        /// Print JSON: {"steps_per_second", "dt", "steps", "solver_iterations", "levers",
        /// "breakdown": {"parts": [{"part",
        /// "microseconds", "share"}], "pairs"}}.
        #[arg(long)]
        json: bool,
    },
    /// Scripted demonstrations per minute per task, physics and task-camera rendering at
    /// 10 Hz included.
    Demos {
        /// Demonstrations per task.
        #[arg(long, default_value_t = 6)]
        num: usize,
        /// Print JSON: {"results": [{"task", "demos_per_minute", "demos"}], "backend"}.
        #[arg(long)]
        json: bool,
    },
    /// Training throughput of the Table-I model (K = 8, 64×64): frames per second of
    /// forward + backward + Adam over batches of sequences, per recurrent variant and
    /// backend.
    Train {
        /// Backends, comma-separated: `default` (burn's dispatch default, which
        /// BURN_DEVICE overrides), `flex`, `ndarray` (slow: minutes per variant).
        #[arg(long, value_enum, value_delimiter = ',', default_value = "default")]
        backends: Vec<Backend>,
        /// Image-layer implementations, comma-separated: `reference` (burn's layers),
        /// `fast` (the host kernels with their own backward, on flex).
        #[arg(
            long,
            value_enum,
            value_delimiter = ',',
            default_value = "reference,fast"
        )]
        kernels: Vec<Kernels>,
        /// Sequences per batch.
        #[arg(long, default_value_t = 8)]
        batch: usize,
        /// Steps per sequence.
        #[arg(long, default_value_t = 20)]
        steps: usize,
        /// Timed optimisation steps per variant (after two warm-up steps).
        #[arg(long, default_value_t = 3)]
        iterations: usize,
        /// Image side in pixels (64: Table I; the quick profile trains at 32).
        #[arg(long, default_value_t = 64)]
        image_size: usize,
        /// Also time each part of the step (per layer forward and backward, recurrent
        /// part, optimizer, data) and print the breakdown.
        #[arg(long)]
        breakdown: bool,
        /// Print JSON: {"results": [{"backend", "kernels", "variant", "frames_per_second"}],
        /// "breakdown": [...]}.
        #[arg(long)]
        json: bool,
    },
    /// Whole training epochs on a real dataset as `dpl train` runs them (mini-batch
    /// assembly, steps, validation, checkpoint writes), each part timed.
    Epoch {
        /// Dataset directory (written by `dpl demos`).
        #[arg(long)]
        data: std::path::PathBuf,
        /// Recurrent part.
        #[arg(long, value_enum, default_value = "iii")]
        model: dpl_model::Variant,
        /// Epochs to time.
        #[arg(long, default_value_t = 2)]
        epochs: usize,
        /// Sequences per mini-batch (Table I: 5).
        #[arg(long, default_value_t = 5)]
        batch: usize,
        /// Print JSON: {"results": [{"epoch", "seconds", "batches", "steps", "validation",
        /// "checkpoints", "computed_frames", "true_frames", "frames_per_second"}], …}.
        #[arg(long)]
        json: bool,
    },
    /// Frames per second of the off-screen renderer: the Panda, the table and a cube,
    /// task camera, readback included (the arm moves between frames; only rendering is
    /// timed).
    Render {
        /// Image side in pixels.
        #[arg(long, default_value_t = 64)]
        size: u32,
        /// Renders (submissions) to time.
        #[arg(long, default_value_t = 2000)]
        frames: usize,
        /// Scenes rendered together as the tiles of one submission (one readback).
        #[arg(long, default_value_t = 1)]
        tiles: usize,
        /// Multisample count: 4 (the testbed's frames) or 1 (to measure what MSAA costs).
        #[arg(long, default_value_t = 4, value_parser = clap::builder::PossibleValuesParser::new(["1", "4"]).map(|s| s.parse::<u32>().unwrap_or(4)))]
        msaa: u32,
        /// Side of the shadow map in texels (256: the testbed's frames; others measure
        /// what the shadow pass costs).
        #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(1..=4096))]
        shadow_map: u32,
        /// Print JSON: {"fps", "tiles_per_second", "tiles", "size", "backend", "adapter",
        /// "msaa", "frames"}.
        #[arg(long)]
        json: bool,
    },
}

/// `dpl bench render` with `(msaa, shadow map side)`.
fn render(
    size: u32,
    frames: usize,
    tiles: usize,
    (msaa, shadow_map): (u32, u32),
    json: bool,
) -> anyhow::Result<()> {
    let config = dpl_sim::render::RendererConfig {
        msaa,
        shadow_map_size: shadow_map,
        ..Default::default()
    };
    let r = bench::render(size, frames, tiles, config)?;
    emit(json, &r, || {
        println!(
            "render: {:.0} tiles/s at {size}x{size}, {tiles} per submission ({:.1} submissions/s; {} on {}, MSAA {}x, shadow map {}², readback included)",
            r.tiles_per_second, r.fps, r.adapter, r.backend, r.msaa, r.shadow_map
        );
    })
}

/// Prints `value` as one line of JSON, or `text` otherwise.
fn emit(json: bool, value: &impl serde::Serialize, text: impl FnOnce()) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string(value)?);
    } else {
        text();
    }
    Ok(())
}

/// Runs a `dpl bench` command.
pub fn run(command: BenchCommand) -> anyhow::Result<()> {
    match command {
        BenchCommand::Rollout { task, trials, json } => rollout(&task, trials, json),
        BenchCommand::Train {
            backends,
            kernels,
            batch,
            steps,
            iterations,
            image_size,
            breakdown,
            json,
        } => {
            let options = TrainBenchOptions {
                backends,
                kernels,
                batch,
                steps,
                iterations,
                image_size,
                breakdown,
            };
            let r = bench::train(&options, |x| {
                if !json {
                    println!(
                        "train: model ({}) {:.1} frames/s ({} kernels, {batch} sequences × {steps} steps, {image_size}×{image_size} px, {})",
                        x.variant, x.frames_per_second, x.kernels, x.backend
                    );
                }
            })?;
            emit(json, &r, || print_breakdown(&r))
        }
        BenchCommand::Epoch {
            data,
            model,
            epochs,
            batch,
            json,
        } => {
            let options = bench::EpochBenchOptions {
                data,
                variant: model,
                epochs,
                batch,
            };
            let r = bench::epoch(&options)?;
            emit(json, &r, || print_epochs(&r))
        }
        BenchCommand::Demos { num, json } => {
            let r = bench::demos(num)?;
            emit(json, &r, || {
                for x in &r.results {
                    println!(
                        "demos: {:<8} {:.1} demonstrations/min ({} in {:.1} s)",
                        x.task, x.demos_per_minute, x.demos, x.seconds
                    );
                }
            })
        }
        BenchCommand::Render {
            size,
            frames,
            tiles,
            msaa,
            shadow_map,
            json,
        } => render(size, frames, tiles, (msaa, shadow_map), json),
        BenchCommand::Physics {
            dt,
            steps,
            solver_iterations,
            drop_self_pairs,
            sleeping_props,
            breakdown,
            json,
        } => {
            let levers = bench::Levers {
                drop_self_pairs,
                sleeping_props,
            };
            let r = bench::physics(dt, steps, solver_iterations, levers, breakdown)?;
            emit(json, &r, || {
                println!(
                    "physics: {:.0} steps/s ({:.1}x real time at dt = {dt} s, {steps} steps, {solver_iterations} solver iterations, 1 thread)",
                    r.steps_per_second,
                    r.steps_per_second * dt
                );
                if drop_self_pairs || sleeping_props {
                    println!(
                        "levers (not the testbed's settings): drop self-pairs {drop_self_pairs}, sleeping props {sleeping_props}"
                    );
                }
                if let Some(b) = &r.breakdown {
                    print_physics_breakdown(b);
                }
            })
        }
    }
}

fn print_physics_breakdown(b: &bench::PhysicsBreakdown) {
    println!("where a step goes (Rapier's counters on):");
    for p in &b.parts {
        println!(
            "  {:<62} {:>8.1} µs {:>5.1} %",
            p.part,
            p.microseconds,
            100.0 * p.share
        );
    }
    let c = &b.pairs;
    println!(
        "collider pairs in the narrow phase per step: robot–robot {:.1}, robot–other {:.1}, other–other {:.1}; with contact points {:.1}; solver constraints {:.1}",
        c.robot_robot, c.robot_other, c.other_other, c.touching, c.constraints
    );
}

fn print_epochs(r: &bench::EpochBench) {
    println!(
        "epoch: {} model ({}), {} training sequences at {} px, batch {}",
        r.task, r.variant, r.sequences, r.image_size, r.batch
    );
    for e in &r.results {
        println!(
            "  epoch {}: {:.2} s — batches {:.2}, steps {:.2}, validation {:.2}, checkpoints {:.2}; {} of {} computed frames real ({:.0} %), {:.1} frames/s",
            e.epoch,
            e.seconds,
            e.batches,
            e.steps,
            e.validation,
            e.checkpoints,
            e.true_frames,
            e.computed_frames,
            100.0 * e.true_frames as f64 / e.computed_frames.max(1) as f64,
            e.frames_per_second
        );
    }
}

fn print_breakdown(r: &bench::TrainBench) {
    for b in &r.breakdown {
        println!(
            "breakdown of model ({}), {} kernels, {}:",
            b.variant, b.kernels, b.backend
        );
        println!(
            "  {:<58} {:>5} {:>12} {:>12}",
            "part", "×", "forward ms", "backward ms"
        );
        for row in &b.rows {
            println!(
                "  {:<58} {:>5} {:>12.1} {:>12.1}",
                row.part, row.count, row.forward_ms, row.backward_ms
            );
        }
    }
}

/// `dpl bench rollout`.
fn rollout(task: &str, trials: usize, json: bool) -> anyhow::Result<()> {
    let r = bench::rollout(task, trials)?;
    emit(json, &r, || {
        for x in &r.results {
            println!(
                "rollout: {} {} on {} thread(s): {:.2} simulated s per wall s ({} trials, {:.1} s wall)",
                x.task, x.stepping, x.threads, x.realtime_factor, x.trials, x.wall_seconds
            );
            if let Some(p) = &x.phases {
                println!(
                    "  rendering {:.1} s, control periods {:.1} s (of them the controllers' steps {:.1} s, physics and the rest {:.1} s)",
                    p.render,
                    p.control,
                    p.controllers,
                    p.control - p.controllers
                );
            }
        }
    })
}
