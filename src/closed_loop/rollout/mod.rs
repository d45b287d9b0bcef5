//! Closed-loop rollouts: a [`Controller`] drives the simulated Panda.
//!
//! Physics runs at its fixed step, the sensors at 50 Hz and the model at 10 Hz: at every
//! control instant the task camera is rendered and the controller observes (image,
//! measured joints, torques, the last command — the same signals the demonstrations
//! recorded), and its command becomes the joint target, reached by the end of the control
//! period along an interpolated path ([`Interpolation`]: cubic Hermite by default, so the
//! target's velocity is continuous across model steps, or linear, a first-order hold whose
//! velocity jumps at every step).
//!
//! The gripper follows the predicted gripper command through a hysteresis: it closes when
//! the normalised command falls below [`GRIPPER_CLOSE`] and opens when it rises above
//! [`GRIPPER_OPEN`] (eipl's thresholds). What the model observes as the gripper entry of
//! its last command is, by default, its own previous gripper prediction
//! ([`GripperInput::Predicted`]): the demonstrations record a commanded gripper that ramps
//! from open to closed over several model steps, and a model fed back the thresholded
//! width — still fully open until its prediction crosses 0.3 — sees the ramp never start
//! and keeps predicting its first step. [`GripperInput::Sent`] feeds the thresholded width
//! instead.
//!
//! An episode ends at success, at the task's time limit, at a physics blow-up or when the
//! controller produces a non-finite value. An episode that reaches the time limit is
//! classified by the task's [`EpisodeMonitor`] (missed grasp, handle miss, slip/drop,
//! joint-limit hit, timeout).
//!
//! [`rollout`] runs one episode; [`rollout_batch`] runs many in lockstep (their task
//! cameras rendered as the tiles of one pass, their controllers and physics stepped in
//! parallel), each trial byte for byte what [`rollout`] gives for it alone.
//!
//! [`env`] turns the loop inside out for gymnasium-style callers: an environment returns
//! each observation and takes each action, one control period per call.

mod batch;
pub mod env;
mod episode;
mod phases;
mod trial;

pub use batch::{BatchTrial, Fault, model_workers, rollout_batch, step_controllers};
pub use episode::{GRIPPER_CLOSE, GRIPPER_OPEN};
pub use phases::{PhaseTimes, phase_times, reset_phase_times};
pub use trial::{GripperInput, RolloutOptions, Trial, TrialPlan};

use crate::Error;
use crate::closed_loop::controller::Controller;
use crate::parallel::catch_panic;
use dpl_sim::render::Renderer;
use dpl_tasks::{FailureKind, Placement, Task};
use episode::Episode;

/// Runs one episode so that a fault ends only that episode: an error becomes a
/// [`FailureKind::Error`] trial and a panic a [`FailureKind::Panic`] trial, each with its
/// message.
pub fn guarded(
    index: usize,
    seed: u64,
    placement: &Placement,
    episode: impl FnOnce() -> Result<Trial, Error>,
) -> Trial {
    let fault = |kind, message| Trial::faulted(index, seed, placement, kind, message);
    match catch_panic(episode) {
        Ok(Ok(trial)) => trial,
        Ok(Err(e)) => fault(FailureKind::Error, e.to_string()),
        Err(message) => fault(FailureKind::Panic, message),
    }
}

/// Runs one closed-loop trial of `controller` on `task` at `placement`. The renderer is
/// needed when the controller looks at the image or frames are recorded.
pub fn rollout(
    task: &dyn Task,
    placement: &Placement,
    index: usize,
    seed: u64,
    controller: &mut dyn Controller,
    renderer: Option<&mut Renderer>,
    options: RolloutOptions,
) -> Result<Trial, Error> {
    let mut episode = Episode::start(task, placement, seed, controller, options)?;
    if episode.renders() && renderer.is_none() {
        return Err(Error::Run(
            "this rollout renders images but was given no renderer".into(),
        ));
    }
    let end = episode.run(controller, renderer)?;
    Ok(episode.finish(index, seed, placement, end))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::closed_loop::controller::{CommandReplay, Control, Step};
    use dpl_model::RawObservation;
    use dpl_robots::panda;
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

    #[test]
    fn a_faulted_trial_reads_back_from_its_json_with_nan_metrics() {
        let t = Trial::faulted(2, 9, &placement(), FailureKind::Panic, "boom".into());
        let json = serde_json::to_string(&t).unwrap();
        assert!(json.contains("\"jerk\":null"), "{json}");
        let back: Trial = serde_json::from_str(&json).unwrap();
        assert!(back.jerk.is_nan() && back.progress.is_nan());
        assert_eq!((back.index, back.failure), (2, Some(FailureKind::Panic)));
        assert_eq!(back.error.as_deref(), Some("boom"));
    }

    /// Sends the same command every step, recording the gripper entry of every command it
    /// observes; non-finite after `limit` steps.
    struct FixedCommand {
        commands: [f32; 8],
        limit: usize,
        observed: Vec<f32>,
    }

    impl FixedCommand {
        /// The ready pose with `offset` added to joint 1, and the gripper width `width`.
        fn ready(offset: f32, width: f32, limit: usize) -> Self {
            let mut commands = [0.0f32; 8];
            for (c, q) in commands.iter_mut().zip(panda::READY) {
                *c = q as f32;
            }
            commands[0] += offset;
            commands[7] = width;
            Self {
                commands,
                limit,
                observed: Vec::new(),
            }
        }
    }

    impl Controller for FixedCommand {
        fn reset(&mut self) {
            self.observed.clear();
        }
        fn image_size(&self) -> usize {
            0
        }
        fn gripper_widths(&self) -> (f64, f64) {
            (0.0, 0.08)
        }
        fn set_mixing(&mut self, _alpha: f64) -> Result<(), Error> {
            Ok(())
        }
        fn step(&mut self, observation: &RawObservation<'_>) -> Result<Step, Error> {
            self.observed.push(observation.commands[7]);
            if self.observed.len() > self.limit {
                return Ok(Step::NonFinite);
            }
            Ok(Step::Command(Control {
                commands: self.commands,
                gripper: 0.5,
                points_encoded: Vec::new(),
                points_predicted: Vec::new(),
                hidden: Vec::new(),
            }))
        }
    }

    #[test]
    fn the_model_observes_its_own_gripper_prediction_unless_told_to_observe_the_sent_width() {
        let task = dpl_tasks::task("drawer").unwrap();
        let placement = Placement {
            dx: 0.0,
            dy: 0.0,
            yaw: 0.0,
            split: dpl_tasks::Split::Evaluation,
        };
        for (input, expected) in [
            (GripperInput::Predicted, 0.05f32),
            (GripperInput::Sent, 0.08),
        ] {
            // A width inside the hysteresis band: the sent width stays open.
            let mut controller = FixedCommand::ready(0.0, 0.05, 4);
            let options = RolloutOptions {
                gripper_input: input,
                ..RolloutOptions::default()
            };
            let trial = rollout(&*task, &placement, 0, 7, &mut controller, None, options).unwrap();
            assert_eq!(trial.failure, Some(FailureKind::NanOutput));
            // The first observation is the robot's initial (open) command either way.
            assert!((controller.observed[0] - 0.08).abs() < 1e-6, "{input}");
            for &g in &controller.observed[1..] {
                assert!((g - expected).abs() < 1e-6, "{input}: observed {g}");
            }
        }
    }

    const OFFSET: f32 = 0.3;

    /// With `blend_in` the first commands sent (and recorded) approach a far target from
    /// the start pose, and the arm moves less in the first period; without, the target is
    /// sent at once.
    #[test]
    fn blending_in_approaches_a_far_first_target_over_its_steps() {
        let task = dpl_tasks::task("drawer").unwrap();
        let run = |blend_in| {
            let mut controller = FixedCommand::ready(OFFSET, 0.08, 6);
            let options = RolloutOptions {
                blend_in,
                ..RolloutOptions::default()
            };
            rollout(&*task, &placement(), 0, 7, &mut controller, None, options).unwrap()
        };
        let (plain, blended) = (run(0), run(4));
        let target = panda::READY[0] as f32 + OFFSET;
        let start = plain.joints[0][0];
        assert!((start - panda::READY[0] as f32).abs() < 1e-4);
        assert_eq!(plain.commands[0][0], target);
        // A fifth of the way from the start pose at the first step, the whole way at the
        // fifth, the controller's own command after it.
        assert!((blended.commands[0][0] - (start + OFFSET / 5.0)).abs() < 1e-4);
        assert_eq!(blended.commands[4][0], target);
        assert_eq!(blended.commands[5][0], target);
        let moved = |t: &Trial| (t.joints[1][0] - t.joints[0][0]).abs();
        assert!(
            moved(&blended) < 0.8 * moved(&plain),
            "first period: {} rad blended against {} rad",
            moved(&blended),
            moved(&plain)
        );
    }

    /// With `hold` the first commands sent are the pose measured at the first step — the
    /// arm moves as under a controller that commands its start pose, while the controller
    /// keeps stepping — and the blend-in starts after them, from the pose measured then.
    #[test]
    fn holding_keeps_the_start_pose_then_blends_in() {
        let task = dpl_tasks::task("drawer").unwrap();
        let run = |offset, hold, blend_in| {
            let mut controller = FixedCommand::ready(offset, 0.08, 8);
            let options = RolloutOptions {
                hold,
                blend_in,
                ..RolloutOptions::default()
            };
            let trial = rollout(&*task, &placement(), 0, 7, &mut controller, None, options);
            (trial.unwrap(), controller.observed.len())
        };
        let ((held, asked), (still, _)) = (run(OFFSET, 3, 4), run(0.0, 0, 0));
        // The controller was asked at every step, the held ones included.
        assert_eq!(asked, 9);
        let start = held.joints[0];
        for k in 0..3 {
            assert_eq!(held.commands[k][..7], start, "held command {k}");
            assert_eq!(held.commands[k][7], 0.08, "the gripper is the controller's");
            let apart = (0..7).map(|i| (held.joints[k + 1][i] - still.joints[k + 1][i]).abs());
            let apart = apart.fold(0.0, f32::max);
            assert!(
                apart < 1e-4,
                "held arm {apart} rad from a still one after step {k}"
            );
        }
        // The blend-in's first step: a fifth of the way from the pose measured then.
        let (now, target) = (held.joints[3][0], panda::READY[0] as f32 + OFFSET);
        assert!((held.commands[3][0] - (now + (target - now) / 5.0)).abs() < 1e-4);
        assert_eq!(held.commands[7][0], target);
    }

    /// Records the other modality m it observes as `modality` while `inner` drives.
    struct Sensing {
        inner: CommandReplay,
        modality: dpl_tasks::Modality,
        seen: Vec<Vec<f32>>,
    }

    impl Controller for Sensing {
        fn reset(&mut self) {
            self.inner.reset();
            self.seen.clear();
        }
        fn image_size(&self) -> usize {
            0
        }
        fn gripper_widths(&self) -> (f64, f64) {
            self.inner.gripper_widths()
        }
        fn set_mixing(&mut self, _alpha: f64) -> Result<(), Error> {
            Ok(())
        }
        fn modality(&self) -> Result<dpl_tasks::Modality, Error> {
            Ok(self.modality)
        }
        fn step(&mut self, observation: &RawObservation<'_>) -> Result<Step, Error> {
            self.seen.push(observation.torques.to_vec());
            self.inner.step(observation)
        }
    }

    /// The closed loop feeds a controller the m it asks for: 8 torques, the wrist's 6
    /// wrench values (which feel the peg pushed into the jig), or both side by side — the
    /// same signals of the same episode.
    #[test]
    fn the_controller_observes_its_own_modality() {
        use dpl_tasks::Modality;
        let task = dpl_tasks::task("insertion").unwrap();
        let p = placement();
        let (_, rec, _) =
            dpl_tasks::run_demo(&*task, &p, 3, dpl_tasks::DemoOptions::default()).unwrap();
        let commands = rec.downsample(5).commands;
        let run = |modality| {
            let mut c = Sensing {
                inner: CommandReplay::new(commands.clone()).unwrap(),
                modality,
                seen: Vec::new(),
            };
            let options = RolloutOptions::default();
            let trial = rollout(&*task, &p, 0, 3, &mut c, None, options).unwrap();
            (trial.success, c.seen)
        };
        let (ok_t, torques) = run(Modality::Torques);
        let (ok_w, wrench) = run(Modality::Wrench);
        let (ok_b, both) = run(Modality::TorquesAndWrench);
        assert_eq!(
            (ok_t, ok_w),
            (ok_b, ok_b),
            "the observation does not steer a replay"
        );
        assert!(!torques.is_empty() && torques.len() == wrench.len() && both.len() == wrench.len());
        for ((t, w), b) in torques.iter().zip(&wrench).zip(&both) {
            assert_eq!((t.len(), w.len(), b.len()), (8, 6, 14));
            assert_eq!(&b[..8], &t[..]);
            assert_eq!(&b[8..], &w[..]);
        }
        let push = wrench.iter().map(|w| w[2].abs()).fold(0.0f32, f32::max);
        assert!(wrench[0].iter().all(|v| v.abs() < 0.5), "{:?}", wrench[0]);
        assert!(
            push > 1.0,
            "the wrist never felt the jig: max |fz| {push} N"
        );
    }

    /// The scripted demonstrations' commands replayed: each trial alone, in one lockstep
    /// batch, in a batch in reverse order, and on one thread, are the same trials bit for
    /// bit; the recording trial's frames (task view and bird's-eye view, rendered as tiles
    /// in the batch) are the same images.
    #[test]
    fn a_batch_of_replays_is_its_trials_run_alone() {
        let task = dpl_tasks::task("drawer").unwrap();
        let placements: Vec<Placement> = task.placements().unwrap().evaluation(3, 11, 1.0);
        let replay = |p: &Placement, seed| {
            let (_, rec, _) =
                dpl_tasks::run_demo(&*task, p, seed, dpl_tasks::DemoOptions::default()).unwrap();
            CommandReplay::new(rec.downsample(5).commands).unwrap()
        };
        let specs: Vec<BatchTrial<'_>> = placements
            .iter()
            .enumerate()
            .map(|(i, p)| BatchTrial {
                index: i,
                seed: 40 + i as u64,
                placement: p,
                options: RolloutOptions {
                    frames: i == 1,
                    jerk_window: 2.0,
                    ..RolloutOptions::default()
                },
            })
            .collect();
        let mut renderer = Renderer::new(dpl_sim::render::RendererConfig::default()).unwrap();
        let alone: Vec<Trial> = specs
            .iter()
            .map(|t| {
                let mut c = replay(t.placement, t.seed);
                let r = Some(&mut renderer);
                rollout(&*task, t.placement, t.index, t.seed, &mut c, r, t.options).unwrap()
            })
            .collect();
        assert!(alone.iter().any(|t| t.success), "the replays succeed");
        assert!(!alone[1].frames.is_empty() && alone[0].frames.is_empty());
        let mut renderers = vec![renderer];
        let mut batch = |specs: &[BatchTrial<'_>], threads: usize| {
            let mut controllers: Vec<CommandReplay> =
                specs.iter().map(|t| replay(t.placement, t.seed)).collect();
            if renderers.len() < threads {
                renderers.push(Renderer::new(dpl_sim::render::RendererConfig::default()).unwrap());
            }
            crate::parallel::thread_pool(Some(threads))
                .unwrap()
                .install(|| {
                    rollout_batch(&*task, specs, &mut controllers, &mut renderers[..threads])
                })
                .unwrap()
        };
        let reversed: Vec<BatchTrial<'_>> = specs.iter().rev().copied().collect();
        let mut runs = vec![batch(&specs, 1), batch(&specs, 2), batch(&reversed, 2)];
        runs[2].reverse();
        let json = |t: &[Trial]| serde_json::to_string(t).unwrap();
        for run in &runs {
            assert_eq!(json(run), json(&alone));
            for (a, b) in run.iter().zip(&alone) {
                assert!(a.frames == b.frames && a.joints == b.joints && a.commands == b.commands);
            }
        }
        let mut none: [CommandReplay; 0] = [];
        assert!(
            rollout_batch(&*task, &[], &mut none, &mut [])
                .unwrap()
                .is_empty()
        );
        let mut one = [replay(&placements[0], 40)];
        assert!(rollout_batch(&*task, &specs[..1], &mut none, &mut []).is_err());
        assert!(rollout_batch(&*task, &specs[..1], &mut one, &mut []).is_err());
    }
}
