//! `dpl bench physics`.

use clap::Subcommand;
use dpl_robots::panda::{self, Panda, PandaConfig};
use dpl_sim::WorldBuilder;
use dpl_sim::render::{Renderer, RendererConfig};
use dpl_sim::scene::{BoxBuilder, TableBuilder};
use dpl_testbed::scene::CameraKind;
use std::time::Instant;

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Simulated seconds per wall-clock second of full closed-loop trials (physics,
    /// rendering and the Table-I model, untrained weights) on one core and on all cores.
    Rollout {
        /// Task.
        #[arg(long, default_value = "drawer")]
        task: String,
        /// Trials per thread count.
        #[arg(long, default_value_t = 4)]
        trials: usize,
        /// Print JSON: {"results": [{"threads", "realtime_factor", "wall_seconds"}]}.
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
        /// Print JSON: {"steps_per_second", "dt"}.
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
        #[arg(long, value_delimiter = ',', default_value = "default")]
        backends: Vec<String>,
        /// Image-layer implementations, comma-separated: `reference` (burn's layers),
        /// `fast` (the host kernels with their own backward, on flex).
        #[arg(long, value_delimiter = ',', default_value = "reference,fast")]
        kernels: Vec<String>,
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
    /// Frames per second of the off-screen renderer: the Panda, the table and a cube,
    /// task camera, readback included (the arm moves between frames; only rendering is
    /// timed).
    Render {
        /// Image side in pixels.
        #[arg(long, default_value_t = 64)]
        size: u32,
        /// Frames to time.
        #[arg(long, default_value_t = 2000)]
        frames: usize,
        /// Print JSON: {"fps", "size", "backend", "adapter"}.
        #[arg(long)]
        json: bool,
    },
}

fn bench_render(size: u32, frames: usize, json: bool) -> anyhow::Result<()> {
    anyhow::ensure!(frames > 0, "--frames must be > 0");
    let (mut world, mut robot) = dpl_testbed::scene::panda_on_table(&panda::READY)?;
    let (_, cube) = BoxBuilder::cube(0.05, 0.1)
        .position([0.45, 0.0, 0.025])
        .build(&mut world);
    world
        .visuals_mut()
        .set_material(cube, dpl_sim::Material::solid(0.8, 0.05, 0.05));
    let camera = CameraKind::Task.camera(size);
    camera.validate()?;
    let mut renderer = Renderer::new(RendererConfig::default())?;
    for _ in 0..20 {
        renderer.render(&world, &camera)?;
    }
    let mut busy = std::time::Duration::ZERO;
    for k in 0..frames {
        let mut q = panda::READY;
        q[0] = 0.3 * (k as f64 * 0.02).sin();
        robot.command_joints(&q)?;
        for _ in 0..world.clock().steps_per_sensor() {
            world.step_with(&mut robot);
        }
        let start = Instant::now();
        let frame = renderer.render(&world, &camera)?;
        busy += start.elapsed();
        std::hint::black_box(frame);
    }
    let fps = frames as f64 / busy.as_secs_f64();
    let adapter = renderer.adapter();
    if json {
        println!(
            "{}",
            serde_json::json!({
                "fps": fps, "size": size, "backend": adapter.backend, "adapter": adapter.name,
                "frames": frames
            })
        );
    } else {
        println!(
            "render: {fps:.0} frames/s at {size}x{size} ({} on {}, MSAA {}x, shadows, readback included)",
            adapter.name,
            adapter.backend,
            renderer.config().msaa
        );
    }
    Ok(())
}

fn bench_demos(num: usize, json: bool) -> anyhow::Result<()> {
    anyhow::ensure!(num > 0, "--num must be > 0");
    let mut renderer = Renderer::new(RendererConfig::default())?;
    let mut results = Vec::new();
    for task in dpl_tasks::tasks() {
        let start = Instant::now();
        let demos = dpl_tasks::demos::generate(task.as_ref(), num, 0, &mut renderer, 64, |_| {})?;
        let minutes = start.elapsed().as_secs_f64() / 60.0;
        let rate = demos.len() as f64 / minutes;
        if !json {
            println!(
                "demos: {:<8} {rate:.1} demonstrations/min ({} in {:.1} s)",
                task.name(),
                demos.len(),
                minutes * 60.0
            );
        }
        results.push(serde_json::json!({ "task": task.name(), "demos_per_minute": rate, "demos": demos.len() }));
    }
    if json {
        println!(
            "{}",
            serde_json::json!({ "results": results, "backend": renderer.adapter().backend, "adapter": renderer.adapter().name })
        );
    }
    Ok(())
}

fn bench_train(
    backends: &[String],
    kernels: &[String],
    shape: (usize, usize, usize, usize),
    breakdown: bool,
    json: bool,
) -> anyhow::Result<()> {
    use dpl_model::Kernels;
    use dpl_model::burn::optim::{AdamConfig, GradientsParams};
    use dpl_model::burn::prelude::Device;
    use dpl_model::loss::LossWeightsConfig;
    use dpl_model::model::DplConfig;
    use dpl_model::profile::{ProfileConfig, profile_step};
    use dpl_model::recurrent::Variant;
    use dpl_model::synthetic::moving_blob_batch;
    let (batch, steps, iterations, image_size) = shape;
    anyhow::ensure!(
        batch > 0 && steps > 1 && iterations > 0,
        "--batch, --steps (> 1) and --iterations must be positive"
    );
    anyhow::ensure!(
        (8..=256).contains(&image_size),
        "--image-size must be in 8..=256 pixels, not {image_size}"
    );
    let kernels: Vec<Kernels> = kernels
        .iter()
        .map(|k| {
            k.parse()
                .map_err(|e: String| anyhow::anyhow!("--kernels: {e}"))
        })
        .collect::<anyhow::Result<_>>()?;
    let weights = LossWeightsConfig::new().init();
    let mut results = Vec::new();
    let mut profiles = Vec::new();
    for backend_name in backends {
        let base = match backend_name.as_str() {
            "default" => Device::default(),
            "flex" => Device::flex(),
            // Deprecated upstream, still measured as the reference CPU backend.
            #[allow(deprecated)]
            "ndarray" => Device::ndarray(),
            other => {
                anyhow::bail!("--backends: unknown backend `{other}` (default, flex, ndarray)")
            }
        };
        let device = base.autodiff();
        let backend = format!("{backend_name} ({device:?})");
        let data = moving_blob_batch(&device, batch, steps, image_size);
        for &k in &kernels {
            for variant in Variant::ALL {
                let mut model = DplConfig::new(variant, 8)
                    .with_image_size(image_size)
                    .init(&device);
                model.set_kernels(k);
                let mut optim = AdamConfig::new().init();
                let mut elapsed = std::time::Duration::ZERO;
                let mut steps_s = Vec::with_capacity(iterations);
                // Two warm-up steps (allocator and thread pool), then the timed ones.
                for i in 0..iterations + 2 {
                    let start = Instant::now();
                    let loss = model.sequence_loss(&data, &data, &weights).total;
                    let grads = GradientsParams::from_grads(loss.backward(), &model);
                    model = optim.step(1e-3, model, grads);
                    if i >= 2 {
                        elapsed += start.elapsed();
                        steps_s.push(start.elapsed().as_secs_f64());
                    }
                }
                let fps = (batch * steps * iterations) as f64 / elapsed.as_secs_f64();
                if !json {
                    println!(
                        "train: model {variant} {fps:.1} frames/s ({k} kernels, {batch} sequences × {steps} steps, {image_size}×{image_size} px, {backend})"
                    );
                }
                results.push(serde_json::json!({
                    "backend": backend, "kernels": k.name(), "variant": variant.name(),
                    "frames_per_second": fps, "step_seconds": steps_s,
                }));
                if breakdown {
                    let rows = profile_step(
                        &ProfileConfig {
                            variant,
                            kernels: k,
                            batch,
                            steps,
                            iterations,
                            points: 8,
                            image_size,
                        },
                        &device,
                    );
                    if !json {
                        println!(
                            "  {:<58} {:>5} {:>12} {:>12}",
                            "part", "×", "forward ms", "backward ms"
                        );
                        for r in &rows {
                            println!(
                                "  {:<58} {:>5} {:>12.1} {:>12.1}",
                                r.part, r.count, r.forward_ms, r.backward_ms
                            );
                        }
                    }
                    profiles.push(serde_json::json!({
                        "backend": backend, "kernels": k.name(), "variant": variant.name(),
                        "rows": rows.iter().map(|r| serde_json::json!({
                            "part": r.part, "count": r.count,
                            "forward_ms": r.forward_ms, "backward_ms": r.backward_ms,
                        })).collect::<Vec<_>>(),
                    }));
                }
            }
        }
    }
    if json {
        println!(
            "{}",
            serde_json::json!({ "results": results, "breakdown": profiles })
        );
    }
    Ok(())
}

fn bench_rollout(task_name: &str, trials: usize, json: bool) -> anyhow::Result<()> {
    use dpl_model::burn::prelude::Device;
    use dpl_model::{Checkpoint, DplConfig, Normalization, TaskMetadata, TrainConfig, Trainer};
    use dpl_testbed::eval::{EvalOptions, evaluate};
    anyhow::ensure!(trials > 0, "--trials must be > 0");
    let task = dpl_tasks::task(task_name)?;
    // Bounds from one scripted demonstration: the weights are untrained, only speed counts.
    let placement = task.placements()?.teaching()[0];
    let (_, rec, _) = dpl_tasks::run_demo(task.as_ref(), &placement, 0, Default::default())?;
    let bounds = |v: &[[f32; 8]]| {
        let rows: Vec<Vec<f64>> = v
            .iter()
            .map(|r| r.iter().map(|&x| x as f64).collect())
            .collect();
        dpl_model::Bounds::from_rows(&rows)
    };
    let norm = Normalization {
        commands: bounds(&rec.commands)?,
        joints: bounds(&rec.joints)?,
        torques: bounds(&rec.torques)?,
    };
    let trainer = Trainer::new(
        DplConfig::new(dpl_model::Variant::SensoryUnion, task.attention_points()),
        TrainConfig::new(),
        norm,
        &Device::default().autodiff(),
    )?;
    let ckpt = Checkpoint::from_trainer(
        &trainer,
        &TaskMetadata {
            name: task.name().into(),
            control_hz: 10.0,
            dataset: "bench".into(),
        },
        false,
    )?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut results = Vec::new();
    let mut counts = vec![1];
    if cores > 1 {
        counts.push(cores);
    }
    for threads in counts {
        let r = evaluate(
            &ckpt,
            task.name(),
            &EvalOptions {
                trials: trials * threads,
                threads: Some(threads),
                ..EvalOptions::default()
            },
        )?;
        if !json {
            println!(
                "rollout: {} on {threads} thread(s): {:.2} simulated s per wall s ({} trials, {:.1} s wall)",
                task.name(),
                r.realtime_factor,
                r.trials.len(),
                r.wall_seconds
            );
        }
        results.push(serde_json::json!({
            "task": task.name(), "threads": threads,
            "realtime_factor": r.realtime_factor, "wall_seconds": r.wall_seconds,
        }));
    }
    if json {
        println!("{}", serde_json::json!({ "results": results }));
    }
    Ok(())
}

/// Runs a `dpl bench` command.
pub fn run(command: BenchCommand) -> anyhow::Result<()> {
    match command {
        BenchCommand::Rollout { task, trials, json } => bench_rollout(&task, trials, json)?,
        BenchCommand::Train {
            backends,
            kernels,
            batch,
            steps,
            iterations,
            image_size,
            breakdown,
            json,
        } => bench_train(
            &backends,
            &kernels,
            (batch, steps, iterations, image_size),
            breakdown,
            json,
        )?,
        BenchCommand::Demos { num, json } => bench_demos(num, json)?,
        BenchCommand::Render { size, frames, json } => bench_render(size, frames, json)?,
        BenchCommand::Physics { dt, steps, json } => {
            anyhow::ensure!(steps > 0, "--steps must be > 0");
            let mut world = WorldBuilder::new().dt(dt).build()?;
            TableBuilder::new().build(&mut world);
            BoxBuilder::cube(0.05, 0.1)
                .position([0.45, 0.0, 0.025])
                .build(&mut world);
            let model = panda::model()?;
            let mut robot = Panda::spawn(
                &mut world,
                &model,
                &PandaConfig::default(),
                &panda::READY,
                0.08,
            )?;
            let command = |t: f64| -> [f64; 7] {
                let mut q = panda::READY;
                q[0] += 0.3 * (t * 1.5).sin();
                q[1] += 0.15 * (t * 2.0).sin();
                q[3] += 0.15 * (t * 2.0).cos() - 0.15;
                q
            };
            // Warm-up: contacts and caches reach their steady state.
            for _ in 0..200 {
                robot.command_joints(&command(world.time()))?;
                world.step_with(&mut robot);
            }
            let start = Instant::now();
            for _ in 0..steps {
                robot.command_joints(&command(world.time()))?;
                world.step_with(&mut robot);
            }
            let elapsed = start.elapsed().as_secs_f64();
            let sps = steps as f64 / elapsed;
            if json {
                println!(
                    "{}",
                    serde_json::json!({ "steps_per_second": sps, "dt": dt, "steps": steps })
                );
            } else {
                println!(
                    "physics: {sps:.0} steps/s ({:.1}x real time at dt = {dt} s, {steps} steps, 1 thread)",
                    sps * dt
                );
            }
        }
    }
    Ok(())
}
