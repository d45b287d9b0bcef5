//! The speed benchmarks behind `dpl bench`: physics steps, rendered frames, scripted
//! demonstrations, training steps, whole training epochs on a dataset and closed-loop
//! trials per second. Each returns its
//! measurement as a serialisable record (what `--json` prints); tests never time anything,
//! they only run each benchmark once at a tiny size.

mod epoch;
mod physics;
mod train;

pub use epoch::{EpochBench, EpochBenchOptions, EpochResult, epoch};
pub use physics::{Levers, PairCounts, PhysicsBench, PhysicsBreakdown, PhysicsPart, physics};
pub use train::{
    Backend, Breakdown, BreakdownRow, TrainBench, TrainBenchOptions, TrainResult, train,
};

use crate::Error;
use crate::closed_loop::eval::{Batching, EvalOptions, evaluate};
use crate::scene::{CameraKind, panda_on_table};
use dpl_model::burn::prelude::Device;
use dpl_model::{Checkpoint, DplConfig, Normalization, TaskMetadata, TrainConfig, Trainer};
use dpl_robots::panda;
use dpl_sim::render::{Renderer, RendererConfig};
use dpl_sim::scene::BoxBuilder;
use serde::Serialize;
use std::time::Instant;

/// `dpl bench render`.
#[derive(Debug, Clone, Serialize)]
pub struct RenderBench {
    /// Tiled renders (submissions) per second, readback included.
    pub fps: f64,
    /// Tiles per second: `fps` × `tiles`.
    pub tiles_per_second: f64,
    /// Tiles per submission (scenes rendered together).
    pub tiles: usize,
    /// Image side.
    pub size: u32,
    /// wgpu backend.
    pub backend: String,
    /// Adapter name.
    pub adapter: String,
    /// MSAA samples.
    pub msaa: u32,
    /// Side of the shadow map (texels).
    pub shadow_map: u32,
    /// Submissions timed.
    pub frames: usize,
}

/// The most tiles `dpl bench render` takes.
const MAX_BENCH_TILES: usize = 1024;

/// The Panda, the table and a red cube; scene `k`'s cube sits `k` cm further along y.
fn render_scene(k: usize) -> Result<(dpl_sim::World, dpl_robots::panda::Panda), Error> {
    let (mut world, robot) = panda_on_table(&panda::READY)?;
    let y = 0.01 * (k % 10) as f64 - 0.05;
    let (_, cube) = BoxBuilder::cube(0.05, 0.1)
        .position([0.45, y, 0.025])
        .build(&mut world);
    world
        .visuals_mut()
        .set_material(cube, dpl_sim::Material::solid(0.8, 0.05, 0.05));
    Ok((world, robot))
}

/// Frames per second of the off-screen renderer: `tiles` scenes (the Panda, the table and
/// a cube, each arm on its own phase of a slow sweep) from the task camera, rendered as the
/// tiles of one submission with one readback (the arms move between renders; only
/// rendering is timed), after a warm-up.
pub fn render(
    size: u32,
    frames: usize,
    tiles: usize,
    config: RendererConfig,
) -> Result<RenderBench, Error> {
    if frames == 0 {
        return Err(Error::Run("--frames must be > 0".into()));
    }
    if tiles == 0 || tiles > MAX_BENCH_TILES {
        return Err(Error::Run(format!(
            "--tiles {tiles} is invalid: it must be between 1 and {MAX_BENCH_TILES}"
        )));
    }
    let mut scenes = (0..tiles)
        .map(render_scene)
        .collect::<Result<Vec<_>, _>>()?;
    let camera = CameraKind::Task.camera(size);
    camera.validate()?;
    let mut renderer = Renderer::new(config)?;
    let warm_up = if tiles == 1 { 20 } else { 3 };
    let mut busy = std::time::Duration::ZERO;
    for k in 0..warm_up + frames {
        for (i, (world, robot)) in scenes.iter_mut().enumerate() {
            let mut q = panda::READY;
            q[0] = 0.3 * ((k + 7 * i) as f64 * 0.02).sin();
            robot.command_joints(&q)?;
            for _ in 0..world.clock().steps_per_sensor() {
                world.step_with(robot);
            }
        }
        let views: Vec<_> = scenes.iter().map(|(w, _)| (w, &camera)).collect();
        let start = Instant::now();
        std::hint::black_box(renderer.render_tiles(&views)?);
        if k >= warm_up {
            busy += start.elapsed();
        }
    }
    let adapter = renderer.adapter();
    let fps = frames as f64 / busy.as_secs_f64();
    Ok(RenderBench {
        fps,
        tiles_per_second: fps * tiles as f64,
        tiles,
        size,
        backend: adapter.backend.clone(),
        adapter: adapter.name.clone(),
        msaa: renderer.config().msaa,
        shadow_map: renderer.config().shadow_map_size,
        frames,
    })
}

/// One task of `dpl bench demos`.
#[derive(Debug, Clone, Serialize)]
pub struct DemosResult {
    /// Task.
    pub task: String,
    /// Demonstrations per wall minute, rendering included, one thread.
    pub demos_per_minute: f64,
    /// Demonstrations generated.
    pub demos: usize,
    /// Wall seconds.
    pub seconds: f64,
}

/// `dpl bench demos`.
#[derive(Debug, Clone, Serialize)]
pub struct DemosBench {
    /// Per task.
    pub results: Vec<DemosResult>,
    /// wgpu backend of the task camera.
    pub backend: String,
    /// Adapter name.
    pub adapter: String,
}

/// Scripted demonstrations per minute per task at 64×64, physics and task-camera rendering
/// at 10 Hz included.
pub fn demos(num: usize) -> Result<DemosBench, Error> {
    if num == 0 {
        return Err(Error::Run("--num must be > 0".into()));
    }
    let mut renderer = Renderer::new(RendererConfig::default())?;
    let mut results = Vec::new();
    for task in dpl_tasks::tasks() {
        let start = Instant::now();
        let demos = dpl_tasks::demos::generate(task.as_ref(), num, 0, &mut renderer, 64, |_| {})?;
        let seconds = start.elapsed().as_secs_f64();
        results.push(DemosResult {
            task: task.name().into(),
            demos_per_minute: demos.len() as f64 / (seconds / 60.0),
            demos: demos.len(),
            seconds,
        });
    }
    Ok(DemosBench {
        results,
        backend: renderer.adapter().backend.clone(),
        adapter: renderer.adapter().name.clone(),
    })
}

/// One loop and thread count of `dpl bench rollout`.
#[derive(Debug, Clone, Serialize)]
pub struct RolloutResult {
    /// Task.
    pub task: String,
    /// `sequential` (each trial alone on a worker) or `batched` (all trials in lockstep).
    #[serde(rename = "loop")]
    pub stepping: String,
    /// Worker threads.
    pub threads: usize,
    /// Simulated seconds per wall second over all trials.
    pub realtime_factor: f64,
    /// Wall seconds.
    pub wall_seconds: f64,
    /// Trials run.
    pub trials: usize,
    /// Where the batched loop's wall time went (`null` for the sequential loop).
    pub phases: Option<crate::closed_loop::rollout::PhaseTimes>,
}

/// `dpl bench rollout`.
#[derive(Debug, Clone, Serialize)]
pub struct RolloutBench {
    /// One thread, then all cores.
    pub results: Vec<RolloutResult>,
}

/// Simulated seconds per wall second of a `trials`-trial evaluation (physics, rendering
/// and the Table-I model (iii) at 64×64 with untrained weights): each trial alone on one
/// thread and on all cores, then all trials in lockstep on all cores, with the lockstep
/// loop's phases (rendering, the batched model steps, the rest of the control periods).
/// Only the trials are timed (not the demonstrator's references).
pub fn rollout(task_name: &str, trials: usize) -> Result<RolloutBench, Error> {
    if trials == 0 {
        return Err(Error::Run("--trials must be > 0".into()));
    }
    let task = dpl_tasks::task(task_name)?;
    let ckpt = untrained_checkpoint(task.as_ref())?;
    let cores = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    let mut rows = vec![(Batching::Sequential, 1)];
    if cores > 1 {
        rows.push((Batching::Sequential, cores));
    }
    rows.push((Batching::All, cores));
    let references = std::sync::Arc::new(crate::closed_loop::eval::references(
        task.name(),
        &EvalOptions {
            trials,
            ..EvalOptions::default()
        },
        ckpt.meta.task.control_hz,
    )?);
    let mut results = Vec::new();
    for (batching, threads) in rows {
        let options = EvalOptions {
            trials,
            threads: Some(threads),
            batching,
            references: Some(std::sync::Arc::clone(&references)),
            ..EvalOptions::default()
        };
        crate::closed_loop::rollout::reset_phase_times();
        let r = evaluate(&ckpt, task.name(), &options)?;
        let batched = batching != Batching::Sequential;
        results.push(RolloutResult {
            phases: batched.then(crate::closed_loop::rollout::phase_times),
            task: task.name().into(),
            stepping: if batched { "batched" } else { "sequential" }.into(),
            threads,
            realtime_factor: r.realtime_factor,
            wall_seconds: r.wall_seconds,
            trials: r.trials.len(),
        });
    }
    Ok(RolloutBench { results })
}

/// The Table-I model (iii) with freshly initialised weights, its normalisation from one
/// scripted demonstration (only speed counts).
fn untrained_checkpoint(task: &dyn dpl_tasks::Task) -> Result<Checkpoint, Error> {
    let placement = task.placements()?.teaching()[0];
    let (_, rec, _) = dpl_tasks::run_demo(task, &placement, 0, Default::default())?;
    let bounds = |v: &[[f32; 8]]| {
        let rows: Vec<Vec<f64>> = v
            .iter()
            .map(|r| r.iter().map(|&x| f64::from(x)).collect())
            .collect();
        dpl_model::Bounds::from_rows(&rows).map_err(|e| Error::Run(format!("normalisation: {e}")))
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
    let meta = TaskMetadata {
        name: task.name().into(),
        control_hz: 10.0,
        dataset: "bench".into(),
        modality: dpl_tasks::Modality::Torques.name().into(),
        camera: Some(dpl_tasks::camera_description(task)),
    };
    Ok(Checkpoint::from_trainer(&trainer, &meta, false)?)
}
