//! Holding a robot still at a configuration under gravity and reading the settled torques:
//! what `dpl robot gravity` prints.

use crate::panda::{self, PandaConfig};
use crate::{Chain, InsertOptions, JointServo, KinematicsError, ServoGains, UrdfError, UrdfModel};
use dpl_sim::{ClockConfig, World, WorldBuilder};
use thiserror::Error;

/// Errors of [`hold_pose`].
#[derive(Debug, Error)]
pub enum HoldError {
    /// The model could not be inserted.
    #[error(transparent)]
    Urdf(#[from] UrdfError),
    /// Bad joint values or frame.
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
    /// The world could not be built.
    #[error(transparent)]
    Sim(#[from] dpl_sim::SimError),
}

/// Result of holding a pose (what `dpl robot gravity --json` prints).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct HoldResult {
    /// Names of the chain's movable joints.
    pub joints: Vec<String>,
    /// The commanded positions.
    pub q: Vec<f64>,
    /// Measured motor torques, averaged over the last [`HoldOptions::average_window`].
    pub torques: Vec<f64>,
    /// Measured minus commanded position at the end.
    pub joint_error: Vec<f64>,
    /// Simulated seconds until the robot settled.
    pub settle_time: f64,
    /// Whether the speed fell under the threshold before the time limit.
    pub settled: bool,
}

/// Settling criteria.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoldOptions {
    /// Largest joint speed (rad/s) counted as still.
    pub still_speed: f64,
    /// How long the robot must stay still (s), also the torque averaging window.
    pub average_window: f64,
    /// Minimum simulated time (s).
    pub min_time: f64,
    /// Time limit (s).
    pub max_time: f64,
}

impl Default for HoldOptions {
    fn default() -> Self {
        Self {
            still_speed: 1e-3,
            average_window: 0.2,
            min_time: 0.5,
            max_time: 10.0,
        }
    }
}

/// Gains for joints of a robot without a preset: stiffness proportional to the effort limit
/// (50 N·m/rad per N·m, the Panda's ratio), damping kp/10, speed limit from the URDF.
pub fn generic_gains(effort: f64, velocity: f64) -> ServoGains {
    let kp = if effort > 0.0 { 50.0 * effort } else { 1000.0 };
    ServoGains {
        kp,
        kd: kp / 10.0,
        max_force: if effort > 0.0 { effort } else { f64::MAX },
        max_velocity: velocity.max(0.0),
        max_acceleration: 0.0,
        armature: 0.1,
    }
}

/// Inserts `model` into a fresh world (default clock, robot floating in free space),
/// servos every movable joint — the chain's at `q`, the others at their current value —
/// and steps until it is still. The Panda uses its presets; other robots
/// [`generic_gains`].
pub fn hold_pose(
    model: &UrdfModel,
    chain: &Chain,
    q: &[f64],
    options: &HoldOptions,
) -> Result<HoldResult, HoldError> {
    let tree = model.tree();
    tree.check_chain_q(chain, q)?;
    let mut world: World = WorldBuilder::new().clock(ClockConfig::default()).build()?;
    let robot = model.insert(&mut world, &InsertOptions::default())?;
    let chain_joints: Vec<usize> = chain
        .movable
        .iter()
        .filter_map(|&tj| robot.joints.iter().position(|j| j.tree_index == tj))
        .collect();
    let values: Vec<(usize, f64)> = chain_joints
        .iter()
        .copied()
        .zip(q.iter().copied())
        .collect();
    robot.set_positions(world.physics_mut(), &values);
    let preset = PandaConfig::default();
    let gains: Vec<(crate::JointHandle, ServoGains)> = robot
        .joints
        .iter()
        .map(|j| {
            let g = panda::ARM_JOINTS
                .iter()
                .position(|n| *n == j.name)
                .map(|i| preset.arm[i])
                .or_else(|| {
                    panda::FINGER_JOINTS
                        .contains(&j.name.as_str())
                        .then_some(preset.finger)
                })
                .unwrap_or_else(|| generic_gains(j.limits.effort, j.limits.velocity));
            (j.clone(), g)
        })
        .collect();
    let mut servo = JointServo::new(world.physics_mut(), gains);
    for (&i, &v) in chain_joints.iter().zip(q) {
        servo.set_target(i, v);
    }
    let dt = world.dt();
    let window = ((options.average_window / dt).round() as usize).max(1);
    let mut history: std::collections::VecDeque<Vec<f64>> =
        std::collections::VecDeque::with_capacity(window);
    let mut still_steps = 0usize;
    let mut settled = false;
    while world.time() < options.max_time {
        world.step_with(&mut servo);
        let taus: Vec<f64> = chain_joints
            .iter()
            .map(|&i| servo.sample(i).torque)
            .collect();
        if history.len() == window {
            history.pop_front();
        }
        history.push_back(taus);
        let moving = (0..servo.len()).any(|i| servo.sample(i).velocity.abs() > options.still_speed);
        still_steps = if moving { 0 } else { still_steps + 1 };
        if still_steps >= window && world.time() >= options.min_time {
            settled = true;
            break;
        }
    }
    let n = history.len().max(1) as f64;
    let torques = (0..chain_joints.len())
        .map(|k| history.iter().map(|h| h[k]).sum::<f64>() / n)
        .collect();
    let joint_error = chain_joints
        .iter()
        .zip(q)
        .map(|(&i, &v)| servo.sample(i).position - v)
        .collect();
    Ok(HoldResult {
        joints: chain
            .movable
            .iter()
            .map(|&j| tree.joints[j].name.clone())
            .collect(),
        q: q.to_vec(),
        torques,
        joint_error,
        settle_time: world.time(),
        settled,
    })
}
