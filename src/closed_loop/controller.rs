//! What drives the arm in a closed-loop episode: a [`Controller`] observes once per control
//! step and answers with the next command. Two are built in: the trained [`Policy`], and a
//! [`CommandReplay`] of a scripted demonstration's commands sampled at the model rate,
//! which runs through the same 10 Hz loop, interpolation and gripper hysteresis as the
//! model — the success and jerk a perfect imitation of the demonstrations would reach
//! (robomimic's "playback with actions").

use crate::Error;
use dpl_model::policy::PolicyError;
use dpl_model::{Decode, Policy, PolicyOutput, RawObservation};
use dpl_tasks::Modality;

/// One control step's answer of a [`Controller`].
#[derive(Debug, Clone, PartialEq)]
pub struct Control {
    /// The next joint targets (7 arm joints, rad) and gripper width (m), raw units.
    pub commands: [f32; 8],
    /// The gripper command normalised to the training range ([0.1, 0.9]: closed … open),
    /// compared with [`super::rollout::GRIPPER_CLOSE`] / [`super::rollout::GRIPPER_OPEN`].
    pub gripper: f32,
    /// Attention points encoded from the image (empty for a controller without attention).
    pub points_encoded: Vec<[f32; 2]>,
    /// Attention points predicted for the next step.
    pub points_predicted: Vec<[f32; 2]>,
    /// Hidden state per recurrent cell (empty without).
    pub hidden: Vec<Vec<f32>>,
}

/// What a [`Controller`] answers: a command, or the fault of a non-finite output.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    /// The next command.
    Command(Control),
    /// The controller produced a non-finite value (the episode fails as `nan-output`).
    NonFinite,
}

/// Drives the arm in a closed-loop episode: observes once per control step and answers
/// with the next command.
pub trait Controller {
    /// Starts a new episode.
    fn reset(&mut self);
    /// Side of the task-camera image it observes (0: it does not look).
    fn image_size(&self) -> usize;
    /// Gripper widths (m) sent when closed and when open.
    fn gripper_widths(&self) -> (f64, f64);
    /// Sets the input mixing α (1 = fully observed).
    fn set_mixing(&mut self, alpha: f64) -> Result<(), Error>;
    /// What it observes as the other modality m ([`RawObservation::torques`]); the default:
    /// the joint torques and grip force.
    fn modality(&self) -> Result<Modality, Error> {
        Ok(Modality::Torques)
    }
    /// One control step.
    fn step(&mut self, observation: &RawObservation<'_>) -> Result<Step, Error>;
    /// One control step of several controllers, controller k observing
    /// `observations[k]`, each answering what its own [`Controller::step`] answers. The
    /// default steps them one by one; a trained [`Policy`] steps its replicas as one batch.
    fn step_all(
        controllers: &mut [&mut Self],
        observations: &[RawObservation<'_>],
    ) -> Vec<Result<Step, Error>>
    where
        Self: Sized,
    {
        controllers
            .iter_mut()
            .zip(observations)
            .map(|(c, o)| c.step(o))
            .collect()
    }
}

/// A policy's answer as a control step: a non-finite output is the episode's fault, not
/// an error.
fn policy_step(out: Result<PolicyOutput, PolicyError>) -> Result<Step, Error> {
    let out = match out {
        Ok(o) => o,
        Err(PolicyError::NonFiniteOutput(_)) => return Ok(Step::NonFinite),
        Err(e) => return Err(e.into()),
    };
    let commands = std::array::from_fn(|i| out.commands.get(i).copied().unwrap_or(f32::NAN));
    Ok(Step::Command(Control {
        commands,
        gripper: out.commands_normalized.get(7).copied().unwrap_or(f32::NAN),
        points_encoded: out.points_encoded,
        points_predicted: out.points_predicted,
        hidden: out.hidden,
    }))
}

impl Controller for Policy {
    fn reset(&mut self) {
        Policy::reset(self);
    }

    fn image_size(&self) -> usize {
        Policy::image_size(self)
    }

    fn gripper_widths(&self) -> (f64, f64) {
        let grip = &self.normalization().commands;
        (grip.min[7], grip.max[7])
    }

    fn set_mixing(&mut self, alpha: f64) -> Result<(), Error> {
        Ok(Policy::set_mixing(self, alpha)?)
    }

    /// The modality its checkpoint was trained on.
    fn modality(&self) -> Result<Modality, Error> {
        crate::run::checkpoint_modality(Policy::modality(self))
    }

    /// The step without the image decoder: nothing in the closed loop reads the predicted
    /// image.
    fn step(&mut self, observation: &RawObservation<'_>) -> Result<Step, Error> {
        policy_step(Policy::step_with(self, observation, Decode::Skip))
    }

    /// One batched model step for the replicas of each model ([`Policy::step_batch`]).
    fn step_all(
        controllers: &mut [&mut Self],
        observations: &[RawObservation<'_>],
    ) -> Vec<Result<Step, Error>> {
        Policy::step_batch(controllers, observations, Decode::Skip)
            .into_iter()
            .map(policy_step)
            .collect()
    }
}

/// Replays a recorded command sequence at the model rate: at control step k it answers
/// with sample k + 1 (the command the model is trained to predict there), holding the last
/// one after the recording ends. The gripper command is normalised with the recording's
/// own width range.
#[derive(Debug, Clone)]
pub struct CommandReplay {
    commands: Vec<[f32; 8]>,
    widths: (f64, f64),
    next: usize,
}

impl CommandReplay {
    /// A replay of `commands`, sampled at the model rate (e.g. a demonstration's
    /// `Recording::downsample(5).commands`).
    pub fn new(commands: Vec<[f32; 8]>) -> Result<Self, Error> {
        if commands.is_empty() {
            return Err(Error::Run(
                "a command replay needs at least one command".into(),
            ));
        }
        let (lo, hi) = commands
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), c| {
                (l.min(c[7]), h.max(c[7]))
            });
        Ok(Self {
            commands,
            widths: (lo as f64, hi as f64),
            next: 0,
        })
    }
}

impl Controller for CommandReplay {
    fn reset(&mut self) {
        self.next = 0;
    }

    fn image_size(&self) -> usize {
        0
    }

    fn gripper_widths(&self) -> (f64, f64) {
        self.widths
    }

    fn set_mixing(&mut self, _alpha: f64) -> Result<(), Error> {
        Ok(())
    }

    fn step(&mut self, _observation: &RawObservation<'_>) -> Result<Step, Error> {
        self.next = (self.next + 1).min(self.commands.len() - 1);
        Ok(Step::Command(Control::of_commands(
            self.commands[self.next],
            self.widths,
        )))
    }
}

impl Control {
    /// The control of a controller without attention or hidden state that sends `commands`
    /// (raw units), its gripper width normalised over `widths` (closed, open) as the model's
    /// training normalises it.
    pub fn of_commands(commands: [f32; 8], widths: (f64, f64)) -> Self {
        let (lo, hi) = widths;
        let span = (hi - lo).max(1e-9);
        let (low, high) = (dpl_model::Bounds::LOW, dpl_model::Bounds::HIGH);
        let gripper = (low + (high - low) * ((commands[7] as f64 - lo) / span)) as f32;
        Self {
            commands,
            gripper,
            points_encoded: Vec::new(),
            points_predicted: Vec::new(),
            hidden: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_command_replay_answers_the_next_sample_and_holds_the_last() {
        let commands: Vec<[f32; 8]> = (0..3)
            .map(|k| {
                let mut c = [k as f32; 8];
                c[7] = if k < 2 { 0.08 } else { 0.0 };
                c
            })
            .collect();
        let mut replay = CommandReplay::new(commands).unwrap();
        assert_eq!(replay.gripper_widths(), (0.0, 0.08f32 as f64));
        let obs = RawObservation {
            image: &[],
            commands: &[],
            joints: &[],
            torques: &[],
        };
        let mut answers = Vec::new();
        for _ in 0..4 {
            match replay.step(&obs).unwrap() {
                Step::Command(c) => answers.push((c.commands[0], c.gripper)),
                Step::NonFinite => panic!("a finite replay answered non-finite"),
            }
        }
        assert_eq!(
            answers.iter().map(|a| a.0).collect::<Vec<_>>(),
            [1.0, 2.0, 2.0, 2.0]
        );
        assert!((answers[0].1 - 0.9).abs() < 1e-6 && (answers[1].1 - 0.1).abs() < 1e-6);
        replay.reset();
        assert!(matches!(replay.step(&obs).unwrap(), Step::Command(c) if c.commands[0] == 1.0));
        assert!(CommandReplay::new(Vec::new()).is_err());
    }
}
