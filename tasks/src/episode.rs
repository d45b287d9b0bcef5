//! Running a scripted demonstration through the physics, and recording it at the sensor
//! rate: the task-camera image, the Panda's three joint modalities, the wrist wrench, the
//! TCP pose and the prop state, all sampled at the same instants.

use crate::demonstrator::{Demonstrator, Replay};
use crate::{
    EpisodeMonitor, FailureKind, Placement, PropVariation, Task, TaskError, TaskScene, Trajectory,
};
use dpl_robots::panda;
use dpl_sim::render::Renderer;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// One demonstration recorded at the sensor rate (50 Hz by default).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Recording {
    /// Sample period (s).
    pub dt: f64,
    /// Image side (pixels); 0 when no images were rendered.
    pub image_size: u32,
    /// Samples per image: images are rendered at every `image_stride`-th sample (the model
    /// rate), starting with the first.
    pub image_stride: usize,
    /// Images, `[ceil(T / image_stride), H, W, 3]` u8, row-major.
    pub images: Vec<u8>,
    /// Measured joints (7) and gripper width, per sample.
    pub joints: Vec<[f32; 8]>,
    /// Commanded joints and width.
    pub commands: Vec<[f32; 8]>,
    /// Joint torques and grip force.
    pub torques: Vec<[f32; 8]>,
    /// The wrist force/torque sensor's wrench: fx fy fz (N), tx ty tz (N·m) in the hand
    /// frame ([`dpl_robots::wrist`]).
    pub wrench: Vec<[f32; 6]>,
    /// TCP pose: x, y, z, qw, qx, qy, qz.
    pub tcp: Vec<[f32; 7]>,
    /// Prop state ([`Task::prop_state`]).
    pub props: Vec<Vec<f32>>,
}

impl Recording {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.joints.len()
    }

    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }

    /// The image of sample `i`, if one was rendered there.
    pub fn image(&self, i: usize) -> Option<&[u8]> {
        let frame = (self.image_size as usize).pow(2) * 3;
        if frame == 0 || self.image_stride == 0 || !i.is_multiple_of(self.image_stride) {
            return None;
        }
        let k = i / self.image_stride;
        self.images.get(k * frame..(k + 1) * frame)
    }

    /// Every `factor`-th sample (the first included): 50 Hz → 10 Hz with factor 5. Images
    /// are kept where the kept samples have one.
    pub fn downsample(&self, factor: usize) -> Recording {
        let factor = factor.max(1);
        let keep: Vec<usize> = (0..self.len()).step_by(factor).collect();
        let pick = |v: &Vec<[f32; 8]>| keep.iter().map(|&i| v[i]).collect::<Vec<_>>();
        let images: Vec<u8> = keep
            .iter()
            .filter_map(|&i| self.image(i))
            .flatten()
            .copied()
            .collect();
        let all_images = !images.is_empty() && keep.iter().all(|&i| self.image(i).is_some());
        Recording {
            dt: self.dt * factor as f64,
            image_size: if all_images { self.image_size } else { 0 },
            image_stride: usize::from(all_images),
            images: if all_images { images } else { Vec::new() },
            joints: pick(&self.joints),
            commands: pick(&self.commands),
            torques: pick(&self.torques),
            wrench: keep.iter().map(|&i| self.wrench[i]).collect(),
            tcp: keep.iter().map(|&i| self.tcp[i]).collect(),
            props: keep.iter().map(|&i| self.props[i].clone()).collect(),
        }
    }
}

/// How an episode ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// The task's success predicate at the end.
    pub success: bool,
    /// The task's progress measure at the end.
    pub progress: f64,
    /// Simulated duration (s).
    pub duration: f64,
    /// Why it failed, when it did.
    pub failure: Option<FailureKind>,
    /// What the episode's monitor saw (engagement, joint limits, peak progress).
    pub monitor: EpisodeMonitor,
}

/// Options of [`run_demo`].
#[derive(Debug)]
pub struct DemoOptions<'a> {
    /// Renderer for task-camera images (`None`: no images).
    pub renderer: Option<&'a mut Renderer>,
    /// Image side (pixels).
    pub image_size: u32,
    /// Simulated time after the script ends before success is judged (s).
    pub settle: f64,
    /// Physical variation applied to the props after the scene is built.
    pub variation: PropVariation,
    /// Whether a demonstrator that reacts to the wrist force sensor may use it (insertion);
    /// off, it plays its plan open loop. Scripted tasks ignore it.
    pub force_feedback: bool,
}

impl Default for DemoOptions<'_> {
    fn default() -> Self {
        Self {
            renderer: None,
            image_size: 64,
            settle: 0.3,
            variation: PropVariation::default(),
            force_feedback: true,
        }
    }
}

/// The demonstrator of a built scene: the task's own reactive one where it has one (and
/// `force_feedback` lets it sense), else its script sampled at the sensor rate.
pub fn demonstrator(
    task: &dyn Task,
    scene: &TaskScene,
    rng: &mut ChaCha8Rng,
    force_feedback: bool,
) -> Result<Box<dyn Demonstrator>, TaskError> {
    if force_feedback && let Some(d) = task.reactive(scene, rng)? {
        return Ok(d);
    }
    let script = task.script(scene, rng)?;
    let tree = scene.panda.tree();
    let chain = tree
        .chain_to(panda::TCP_FRAME)
        .map_err(|source| TaskError::Unreachable {
            task: task.name(),
            via: "tcp chain".into(),
            source,
        })?;
    let dt = scene.world.dt() * scene.world.clock().steps_per_sensor() as f64;
    let traj: Trajectory = script.sample(task.name(), tree, &chain, dt)?;
    Ok(Box::new(Replay(traj)))
}

/// Builds the task at `placement`, scripts a demonstration from `seed`, plays it through
/// the physics and records it at the sensor rate.
pub fn run_demo(
    task: &dyn Task,
    placement: &Placement,
    seed: u64,
    mut options: DemoOptions<'_>,
) -> Result<(Outcome, Recording, TaskScene), TaskError> {
    let mut scene = task.build(placement, seed)?;
    options.variation.apply(&mut scene)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let sensor_dt = scene.world.dt() * scene.world.clock().steps_per_sensor() as f64;
    let mut demonstrator = demonstrator(task, &scene, &mut rng, options.force_feedback)?;
    let camera = task.camera(options.image_size);
    // Images at the model rate (control instants), the other modalities at the sensor rate.
    let image_stride = scene.world.clock().sensors_per_control() as usize;
    let mut rec = Recording {
        dt: sensor_dt,
        image_size: if options.renderer.is_some() {
            options.image_size
        } else {
            0
        },
        image_stride,
        ..Recording::default()
    };
    let mut failure = None;
    let mut monitor = EpisodeMonitor::default();
    let record = |scene: &TaskScene,
                  rec: &mut Recording,
                  renderer: &mut Option<&mut Renderer>|
     -> Result<(), TaskError> {
        let s = scene.panda.sensors().copied();
        let (m, c, t, w) = match s {
            Some(s) => (s.measured, s.commanded, s.torques, s.wrench),
            None => (
                scene.panda.measured(),
                scene.panda.commanded(),
                scene.panda.step_torques(),
                scene.panda.step_wrench(),
            ),
        };
        rec.joints.push(m.map(|v| v as f32));
        rec.commands.push(c.map(|v| v as f32));
        rec.torques.push(t.map(|v| v as f32));
        rec.wrench.push(w.map(|v| v as f32));
        let p = scene.panda.tcp_pose();
        let (tt, q) = (p.translation.vector, p.rotation);
        rec.tcp
            .push([tt.x, tt.y, tt.z, q.w, q.i, q.j, q.k].map(|v| v as f32));
        rec.props.push(
            task.prop_state(scene)
                .into_iter()
                .map(|v| v as f32)
                .collect(),
        );
        if let Some(r) = renderer.as_deref_mut()
            && (rec.joints.len() - 1).is_multiple_of(rec.image_stride.max(1))
        {
            let frame = r.render(&scene.world, &camera)?;
            rec.images.extend_from_slice(frame.as_raw());
        }
        Ok(())
    };
    record(&scene, &mut rec, &mut options.renderer)?;
    monitor.observe(task, &scene);
    let end = |d: &dyn Demonstrator| {
        d.finished_at().map_or(task.time_limit(), |t| {
            (t + options.settle).min(task.time_limit())
        })
    };
    while scene.world.time() < end(demonstrator.as_ref()) - 1e-9 {
        let (q, w) = demonstrator.command(&scene)?;
        scene
            .panda
            .command_joints(&q)
            .map_err(|source| TaskError::Unreachable {
                task: task.name(),
                via: "trajectory".into(),
                source,
            })?;
        scene.panda.command_gripper(w)?;
        let tick = scene.world.step_with(&mut scene.panda);
        if tick.sensor {
            if scene.world.find_blow_up(50.0).is_some() {
                failure = Some(FailureKind::BlowUp);
                break;
            }
            record(&scene, &mut rec, &mut options.renderer)?;
            monitor.observe(task, &scene);
            if monitor.over_force(task) {
                failure = Some(monitor.classify(task));
                break;
            }
        }
    }
    let success = failure.is_none() && task.success(&scene);
    if !success && failure.is_none() {
        failure = Some(monitor.classify(task));
    }
    let outcome = Outcome {
        success,
        progress: task.progress(&scene),
        duration: scene.world.time(),
        failure,
        monitor,
    };
    Ok((outcome, rec, scene))
}
