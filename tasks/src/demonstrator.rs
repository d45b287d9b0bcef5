//! Demonstrators: what commands the robot while a demonstration runs. Most tasks play a
//! scripted trajectory planned before the first step ([`Replay`]); a task whose teacher
//! must react to what it feels (insertion's force-guided search) steps its own
//! [`Demonstrator`] with the physics.

use crate::{TaskError, TaskScene, Trajectory};

/// Commands the Panda during a demonstration, one physics step at a time.
pub trait Demonstrator: Send {
    /// The command for the physics step that starts now (the scene as it is, its latest
    /// 50 Hz sensor sample included): arm joints (rad) and gripper opening (m).
    fn command(&mut self, scene: &TaskScene) -> Result<([f64; 7], f64), TaskError>;
    /// When the demonstration ended (s), once it has: the episode then settles and is
    /// judged. `None` while it goes on (the time limit ends it then).
    fn finished_at(&self) -> Option<f64>;
}

/// A trajectory planned before the first step, played open loop.
#[derive(Debug, Clone, PartialEq)]
pub struct Replay(pub Trajectory);

impl Demonstrator for Replay {
    fn command(&mut self, scene: &TaskScene) -> Result<([f64; 7], f64), TaskError> {
        Ok(self.0.at(scene.world.time()))
    }

    fn finished_at(&self) -> Option<f64> {
        Some(self.0.duration())
    }
}
