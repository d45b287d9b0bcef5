//! Closed-loop rollouts: a trained policy drives the simulated Panda.
//!
//! Physics runs at its fixed step, the sensors at 50 Hz and the model at 10 Hz: at every
//! control instant the task camera is rendered and the model observes (image, measured
//! joints, torques, the last command — the same signals the demonstrations recorded), and
//! its predicted command becomes the joint target, reached by linear interpolation from the
//! previous target over one control period (a first-order hold, as a real arm's controller
//! interpolates 10 Hz commands; without it the servo's rate limiter turns every 10 Hz step
//! into bang-bang acceleration and the jerk is dominated by that artefact). The
//! gripper follows the predicted gripper command through a hysteresis: it closes when the
//! normalised command falls below 0.3 and opens when it rises above 0.7 (eipl's
//! thresholds). An episode ends at success, at the task's time limit, at a physics blow-up
//! or when the model produces a non-finite value. An episode that reaches the time limit is
//! classified by the task's [`EpisodeMonitor`] (missed grasp, handle miss, slip/drop,
//! joint-limit hit, timeout).

use crate::Error;
use crate::metrics::{attention_rate, jerk_sum};
use crate::predict::{draw_points, upscale};
use crate::scene::CameraKind;
use dpl_model::{Policy, RawObservation};
use dpl_robots::panda;
use dpl_sim::render::Renderer;
use dpl_tasks::{EpisodeMonitor, FailureKind, Placement, PropVariation, Task};
use image::RgbImage;
use serde::Serialize;

/// Normalised gripper command below which the gripper closes.
pub const GRIPPER_CLOSE: f32 = 0.3;
/// Normalised gripper command above which the gripper opens.
pub const GRIPPER_OPEN: f32 = 0.7;

/// Options of a rollout.
#[derive(Debug, Clone, Copy)]
pub struct RolloutOptions {
    /// Record the side-by-side frames (task view with attention points | bird's-eye view).
    pub frames: bool,
    /// Keep every hidden state (for PCA).
    pub hidden: bool,
    /// Input mixing α (1 = fully observed).
    pub alpha: f64,
    /// Physical variation of the props.
    pub variation: PropVariation,
}

impl Trial {
    /// An episode that ended on an error or a panic: failed, its metrics NaN.
    pub fn faulted(
        index: usize,
        seed: u64,
        placement: &Placement,
        failure: FailureKind,
        message: String,
    ) -> Self {
        Self {
            index,
            seed,
            offset: [placement.dx, placement.dy],
            success: false,
            progress: f64::NAN,
            duration: f64::NAN,
            failure: Some(failure),
            error: Some(message),
            jerk: f64::NAN,
            attention_rate: f64::NAN,
            model_steps: 0,
            tracking_error: f64::NAN,
            joints: Vec::new(),
            hidden: Vec::new(),
            frames: Vec::new(),
        }
    }
}

/// Runs one episode so that a fault ends only that episode: an error becomes a
/// [`FailureKind::Error`] trial and a panic a [`FailureKind::Panic`] trial, each with its message.
pub fn guarded(
    index: usize,
    seed: u64,
    placement: &Placement,
    episode: impl FnOnce() -> Result<Trial, crate::Error>,
) -> Trial {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(episode)) {
        Ok(Ok(trial)) => trial,
        Ok(Err(e)) => Trial::faulted(index, seed, placement, FailureKind::Error, e.to_string()),
        Err(panic) => Trial::faulted(
            index,
            seed,
            placement,
            FailureKind::Panic,
            panic_message(panic.as_ref()),
        ),
    }
}

/// The message of a caught panic.
pub fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| panic.downcast_ref::<&str>().map(|s| (*s).to_string()))
        .unwrap_or_else(|| "panic without a message".into())
}

impl Default for RolloutOptions {
    fn default() -> Self {
        Self {
            frames: false,
            hidden: false,
            alpha: 1.0,
            variation: PropVariation::default(),
        }
    }
}

/// One closed-loop trial.
#[derive(Debug, Clone, Serialize)]
pub struct Trial {
    /// Trial index.
    pub index: usize,
    /// Seed of the scene.
    pub seed: u64,
    /// Prop offset in the placement square (m).
    pub offset: [f64; 2],
    /// Whether the task succeeded.
    pub success: bool,
    /// The task's progress measure at the end (0 … 1).
    pub progress: f64,
    /// Simulated seconds.
    pub duration: f64,
    /// Why it failed.
    pub failure: Option<FailureKind>,
    /// The error or panic message of a [`FailureKind::Error`] / [`FailureKind::Panic`] episode.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Jerk sum of the TCP at 50 Hz (m²/s⁶).
    pub jerk: f64,
    /// Attention time-varying rate (1/s).
    pub attention_rate: f64,
    /// Model steps taken.
    pub model_steps: usize,
    /// Mean joint-space distance (rad) at the model steps to the scripted demonstration at
    /// the same placement and time (filled in by the evaluation; NaN when not computed).
    pub tracking_error: f64,
    /// Measured arm joints at each model step.
    #[serde(skip)]
    pub joints: Vec<[f32; 7]>,
    /// Hidden states per model step, per cell (only with [`RolloutOptions::hidden`]).
    #[serde(skip)]
    pub hidden: Vec<Vec<Vec<f32>>>,
    /// Recorded frames (only with [`RolloutOptions::frames`]).
    #[serde(skip)]
    pub frames: Vec<RgbImage>,
}

/// Runs one closed-loop trial of `policy` on `task` at `placement`.
pub fn rollout(
    task: &dyn Task,
    placement: &Placement,
    index: usize,
    seed: u64,
    policy: &mut Policy,
    renderer: &mut Renderer,
    options: RolloutOptions,
) -> Result<Trial, Error> {
    let mut scene = task.build(placement, seed)?;
    options.variation.apply(&mut scene)?;
    let mut monitor = EpisodeMonitor::default();
    monitor.observe(task, &scene);
    policy.reset();
    policy.set_mixing(options.alpha)?;
    let size = policy.image_size() as u32;
    let camera = task.camera(size);
    let birdseye = CameraKind::Birdseye.camera_for(Some(task), 192);
    let chain = scene
        .panda
        .tree()
        .chain_to(panda::TCP_FRAME)
        .map_err(|e| Error::Run(format!("panda: {e}")))?;
    let limits: Vec<(f64, f64)> = chain
        .movable
        .iter()
        .map(|&j| {
            let l = scene.panda.tree().joints[j].limits;
            (l.lower + 1e-4, l.upper - 1e-4)
        })
        .collect();
    let sensor_dt = scene.world.dt() * scene.world.clock().steps_per_sensor() as f64;
    let control_dt = sensor_dt * scene.world.clock().sensors_per_control() as f64;
    let grip = &policy.normalization().commands;
    let (closed_width, open_width) = (grip.min[7], grip.max[7]);
    let mut gripper_open = true;
    let mut tcp: Vec<[f64; 3]> = Vec::new();
    let mut points: Vec<Vec<[f32; 2]>> = Vec::new();
    let mut hidden = Vec::new();
    let mut joints = Vec::new();
    let mut frames = Vec::new();
    let mut failure = None;
    let mut success = false;
    let push_tcp = |scene: &dpl_tasks::TaskScene, tcp: &mut Vec<[f64; 3]>| {
        let p = scene.panda.tcp_pose().translation.vector;
        tcp.push([p.x, p.y, p.z]);
    };
    push_tcp(&scene, &mut tcp);
    let mut control_due = true;
    let mut target_from = {
        let c = scene.panda.commanded();
        std::array::from_fn::<f64, 7, _>(|i| c[i])
    };
    let mut target_to = target_from;
    let mut since_command = 0.0f64;
    loop {
        if control_due {
            if task.success(&scene) {
                success = true;
                break;
            }
            if scene.world.time() >= task.time_limit() - 1e-9 {
                failure = Some(monitor.classify(task));
                break;
            }
            let (m, c, t) = match scene.panda.sensors() {
                Some(s) => (s.measured, s.commanded, s.torques),
                None => (
                    scene.panda.measured(),
                    scene.panda.commanded(),
                    scene.panda.step_torques(),
                ),
            };
            let f = |v: [f64; 8]| v.map(|x| x as f32);
            let (m, c, t) = (f(m), f(c), f(t));
            let frame = renderer.render(&scene.world, &camera)?;
            let out = match policy.step(&RawObservation {
                image: frame.as_raw(),
                commands: &c,
                joints: &m,
                torques: &t,
            }) {
                Ok(o) => o,
                Err(dpl_model::policy::PolicyError::NonFiniteOutput(_)) => {
                    failure = Some(FailureKind::NanOutput);
                    break;
                }
                Err(e) => return Err(e.into()),
            };
            points.push(out.points_encoded.clone());
            joints.push(std::array::from_fn(|i| m[i]));
            if options.hidden {
                hidden.push(out.hidden.clone());
            }
            if options.frames {
                let scale = 192 / size.max(1);
                let mut view = upscale(frame.as_raw(), size as usize, scale.max(1));
                draw_points(&mut view, &out.points_encoded, false);
                draw_points(&mut view, &out.points_predicted, true);
                let bird = renderer.render(&scene.world, &birdseye)?.to_image();
                let mut pair = RgbImage::new(
                    view.width() + bird.width(),
                    bird.height().max(view.height()),
                );
                image::imageops::replace(&mut pair, &view, 0, 0);
                image::imageops::replace(&mut pair, &bird, view.width() as i64, 0);
                frames.push(pair);
            }
            target_from = target_to;
            for (i, v) in target_to.iter_mut().enumerate() {
                *v = (out.commands[i] as f64).clamp(limits[i].0, limits[i].1);
            }
            since_command = 0.0;
            let g = out.commands_normalized[7];
            if gripper_open && g < GRIPPER_CLOSE {
                gripper_open = false;
            } else if !gripper_open && g > GRIPPER_OPEN {
                gripper_open = true;
            }
            let width = if gripper_open {
                open_width
            } else {
                closed_width
            };
            scene
                .panda
                .command_gripper(width)
                .map_err(|e| Error::Run(format!("gripper command: {e}")))?;
        }
        since_command += scene.world.dt();
        let f = (since_command / control_dt).min(1.0);
        let q: [f64; 7] =
            std::array::from_fn(|i| target_from[i] + (target_to[i] - target_from[i]) * f);
        scene
            .panda
            .command_joints(&q)
            .map_err(|e| Error::Run(format!("joint command: {e}")))?;
        let tick = scene.world.step_with(&mut scene.panda);
        if tick.sensor {
            push_tcp(&scene, &mut tcp);
            monitor.observe(task, &scene);
            if scene.world.find_blow_up(50.0).is_some()
                || tcp.last().is_some_and(|p| p.iter().any(|v| !v.is_finite()))
            {
                failure = Some(FailureKind::BlowUp);
                break;
            }
        }
        control_due = tick.control;
    }
    Ok(Trial {
        index,
        seed,
        offset: [placement.dx, placement.dy],
        error: None,
        success,
        progress: task.progress(&scene),
        duration: scene.world.time(),
        failure,
        jerk: jerk_sum(&tcp, sensor_dt),
        attention_rate: attention_rate(&points, control_dt),
        model_steps: points.len(),
        tracking_error: f64::NAN,
        joints,
        hidden,
        frames,
    })
}

#[cfg(test)]
mod fault_tests {
    use super::*;
    use dpl_tasks::placement::Split;

    fn placement() -> Placement {
        Placement {
            dx: 0.01,
            dy: -0.02,
            yaw: 0.0,
            split: Split::Evaluation,
        }
    }

    #[test]
    fn an_error_or_a_panic_fails_only_that_episode() {
        let p = placement();
        let ok = guarded(0, 1, &p, || {
            Ok(Trial::faulted(0, 1, &p, FailureKind::Timeout, "x".into()))
        });
        assert_eq!(ok.failure, Some(FailureKind::Timeout));
        let err = guarded(3, 7, &p, || Err(crate::Error::Run("servo refused".into())));
        assert_eq!(err.failure, Some(FailureKind::Error));
        assert_eq!((err.index, err.seed, err.offset), (3, 7, [0.01, -0.02]));
        assert!(
            err.error
                .as_deref()
                .is_some_and(|m| m.contains("servo refused"))
        );
        assert!(!err.success && err.jerk.is_nan());
        let panicked = guarded(4, 8, &p, || -> Result<Trial, crate::Error> {
            panic!("index out of bounds in episode {}", 4)
        });
        assert_eq!(panicked.failure, Some(FailureKind::Panic));
        assert!(
            panicked
                .error
                .as_deref()
                .is_some_and(|m| m.contains("episode 4"))
        );
    }
}
