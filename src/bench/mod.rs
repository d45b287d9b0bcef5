//! The speed benchmarks behind `dpl bench`: physics steps, rendered frames, scripted
//! demonstrations, training steps, whole training epochs on a dataset and closed-loop
//! trials per second. Each returns its
//! measurement as a serialisable record (what `--json` prints); tests never time anything,
//! they only run each benchmark once at a tiny size.

mod epoch;
mod physics;
mod train;

pub use epoch::{EpochBench, EpochBenchOptions, EpochResult, epoch};
pub use physics::{PairCounts, PhysicsBench, PhysicsBreakdown, PhysicsPart, physics};
pub use train::{
    Backend, Breakdown, BreakdownRow, TrainBench, TrainBenchOptions, TrainResult, train,
};

use crate::Error;
use crate::closed_loop::eval::{EvalOptions, evaluate};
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
    /// Frames per second, readback included.
    pub fps: f64,
    /// Image side.
    pub size: u32,
    /// wgpu backend.
    pub backend: String,
    /// Adapter name.
    pub adapter: String,
    /// MSAA samples.
    pub msaa: u32,
    /// Frames timed.
    pub frames: usize,
}

/// Frames per second of the off-screen renderer: the Panda, the table and a cube from the
/// task camera, readback included (the arm moves between frames; only rendering is timed),
/// after 20 warm-up frames.
pub fn render(size: u32, frames: usize) -> Result<RenderBench, Error> {
    if frames == 0 {
        return Err(Error::Run("--frames must be > 0".into()));
    }
    let (mut world, mut robot) = panda_on_table(&panda::READY)?;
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
        std::hint::black_box(renderer.render(&world, &camera)?);
        busy += start.elapsed();
    }
    let adapter = renderer.adapter();
    Ok(RenderBench {
        fps: frames as f64 / busy.as_secs_f64(),
        size,
        backend: adapter.backend.clone(),
        adapter: adapter.name.clone(),
        msaa: renderer.config().msaa,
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

/// One thread count of `dpl bench rollout`.
#[derive(Debug, Clone, Serialize)]
pub struct RolloutResult {
    /// Task.
    pub task: String,
    /// Worker threads.
    pub threads: usize,
    /// Simulated seconds per wall second over all trials.
    pub realtime_factor: f64,
    /// Wall seconds.
    pub wall_seconds: f64,
    /// Trials run.
    pub trials: usize,
}

/// `dpl bench rollout`.
#[derive(Debug, Clone, Serialize)]
pub struct RolloutBench {
    /// One thread, then all cores.
    pub results: Vec<RolloutResult>,
}

/// Simulated seconds per wall second of full closed-loop trials (physics, rendering and
/// the Table-I model (iii) with untrained weights) on one thread and on all cores:
/// `trials` trials per thread.
pub fn rollout(task_name: &str, trials: usize) -> Result<RolloutBench, Error> {
    if trials == 0 {
        return Err(Error::Run("--trials must be > 0".into()));
    }
    let task = dpl_tasks::task(task_name)?;
    let ckpt = untrained_checkpoint(task.as_ref())?;
    let cores = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    let mut counts = vec![1];
    if cores > 1 {
        counts.push(cores);
    }
    let mut results = Vec::new();
    for threads in counts {
        let options = EvalOptions {
            trials: trials * threads,
            threads: Some(threads),
            ..EvalOptions::default()
        };
        let r = evaluate(&ckpt, task.name(), &options)?;
        results.push(RolloutResult {
            task: task.name().into(),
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
    };
    Ok(Checkpoint::from_trainer(&trainer, &meta, false)?)
}
