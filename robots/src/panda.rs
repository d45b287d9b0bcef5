//! The Franka Emika Panda: the embedded URDF, servo defaults and 50 Hz sensing.
//!
//! Sensing follows the paper's four modalities besides the image: measured joint angles
//! (7 arm joints + gripper width), commanded joint angles (7 + commanded width) and joint
//! torques (7 + grip force), sampled at the world clock's sensor instants, and the wrist
//! force/torque sensor's 6-axis wrench ([`crate::wrist`]). Torques and the wrench are
//! averaged over the sensor period (a box anti-aliasing filter over the physics steps).

use crate::wrist::{WRENCH_DOF, WristSensor};
use crate::{
    Chain, InsertOptions, JointServo, KinematicsError, RobotHandle, ServoGains, UrdfError,
    UrdfModel,
};
use dpl_sim::rapier3d::prelude::PhysicsWorld;
use dpl_sim::{Controller, Tick, World};
use nalgebra::Isometry3;
use std::path::Path;
use thiserror::Error;

/// The Panda URDF shipped with the testbed (`assets/panda/panda.urdf`), embedded so the
/// binary runs anywhere.
pub const URDF: &str = include_str!("../../assets/panda/panda.urdf");

/// The seven arm joints, base to wrist.
pub const ARM_JOINTS: [&str; 7] = [
    "panda_joint1",
    "panda_joint2",
    "panda_joint3",
    "panda_joint4",
    "panda_joint5",
    "panda_joint6",
    "panda_joint7",
];

/// The two finger joints (left, right); each opens 0 … 0.04 m.
pub const FINGER_JOINTS: [&str; 2] = ["panda_finger_joint1", "panda_finger_joint2"];

/// The tool centre point between the fingertips.
pub const TCP_FRAME: &str = "panda_tcp";

/// The hand frame (also the wrist force/torque sensor's frame).
pub const HAND_FRAME: &str = "panda_hand";

/// The links beyond the wrist sensor, whose contacts it reads.
pub const SENSED_LINKS: [&str; 3] = ["panda_hand", "panda_leftfinger", "panda_rightfinger"];

/// The common "ready" pose: (0, −π/4, 0, −3π/4, 0, π/2, π/4).
pub const READY: [f64; 7] = [
    0.0,
    -std::f64::consts::FRAC_PI_4,
    0.0,
    -3.0 * std::f64::consts::FRAC_PI_4,
    0.0,
    std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_4,
];

/// Largest gripper opening (m).
pub const MAX_WIDTH: f64 = 0.08;

/// Number of values in each sensed modality (7 joints + gripper).
pub const DOF: usize = 8;

/// The scene the physics benchmarks time (`dpl bench physics`, `cargo bench -p
/// dpl-robots`): a world with physics step `dt`, the table, a 5 cm, 0.1 kg cube at
/// (0.45, 0, 0.025) m and the Panda at the ready pose, gripper open.
pub fn benchmark_scene(dt: f64) -> Result<(World, Panda), PandaError> {
    benchmark_scene_with(dt, dpl_sim::PhysicsSettings::default())
}

/// [`benchmark_scene`] with other Rapier settings (to measure what a setting costs).
pub fn benchmark_scene_with(
    dt: f64,
    physics: dpl_sim::PhysicsSettings,
) -> Result<(World, Panda), PandaError> {
    let mut world = dpl_sim::WorldBuilder::new()
        .dt(dt)
        .physics(physics)
        .build()?;
    dpl_sim::scene::TableBuilder::new().build(&mut world);
    dpl_sim::scene::BoxBuilder::cube(0.05, 0.1)
        .position([0.45, 0.0, 0.025])
        .build(&mut world);
    let robot = Panda::spawn(
        &mut world,
        &model()?,
        &PandaConfig::default(),
        &READY,
        MAX_WIDTH,
    )?;
    Ok((world, robot))
}

/// The embedded Panda model.
pub fn model() -> Result<UrdfModel, UrdfError> {
    UrdfModel::from_str_at(
        URDF,
        Path::new("assets/panda/panda.urdf (embedded)"),
        Path::new("."),
        &crate::PackagePath::default(),
    )
}

/// Errors of spawning and commanding a Panda.
#[derive(Debug, Error)]
pub enum PandaError {
    /// The URDF could not be loaded.
    #[error(transparent)]
    Urdf(#[from] UrdfError),
    /// A joint command or kinematic query was invalid.
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
    /// The model lacks a joint the Panda needs.
    #[error("the robot model has no movable joint `{0}`: it is not a Panda-like robot")]
    MissingJoint(String),
    /// A gripper width that is not finite.
    #[error("gripper width {0} is not a finite number")]
    BadWidth(f64),
    /// The physics world refused a setting.
    #[error(transparent)]
    Sim(#[from] dpl_sim::SimError),
}

/// Servo settings of the Panda.
#[derive(Debug, Clone, PartialEq)]
pub struct PandaConfig {
    /// Gains of the seven arm joints. Defaults: kp 4500/4500/3500/3500/2000/2000/2000
    /// N·m/rad, kd = kp/10, torque limits 87/12 N·m and speed limits from the URDF,
    /// acceleration limits 15/7.5/10/12.5/15/20/20 rad/s² (Franka's datasheet), armature
    /// 0.1 kg·m².
    pub arm: [ServoGains; 7],
    /// Gains of each finger (independent motors, not a hard coupling, so a grasp is a
    /// compliant squeeze). Defaults: kp 800 N/m, kd 80 N·s/m, 70 N, 0.2 m/s.
    pub finger: ServoGains,
    /// Placement and collision options.
    pub insert: InsertOptions,
}

impl Default for PandaConfig {
    fn default() -> Self {
        let kp = [4500.0, 4500.0, 3500.0, 3500.0, 2000.0, 2000.0, 2000.0];
        let effort = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0];
        let velocity = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61];
        let acceleration = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0];
        Self {
            arm: std::array::from_fn(|i| ServoGains {
                kp: kp[i],
                kd: kp[i] / 10.0,
                max_force: effort[i],
                max_velocity: velocity[i],
                max_acceleration: acceleration[i],
                armature: 0.1,
            }),
            finger: ServoGains {
                kp: 800.0,
                kd: 80.0,
                max_force: 70.0,
                max_velocity: 0.2,
                max_acceleration: 0.0,
                armature: 0.0,
            },
            insert: InsertOptions::default(),
        }
    }
}

/// One 50 Hz sample of the Panda's senses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PandaSensors {
    /// Simulated time of the sample (s).
    pub time: f64,
    /// Measured joint angles (rad) and gripper width (m).
    pub measured: [f64; DOF],
    /// Commanded joint angles (rad) and commanded gripper width (m).
    pub commanded: [f64; DOF],
    /// Joint torques (N·m), averaged over the sensor period, and grip force (N, positive
    /// when squeezing: the mean closing force of the two fingers).
    pub torques: [f64; DOF],
    /// The wrist force/torque sensor's wrench (fx fy fz N, tx ty tz N·m, in the hand
    /// frame; see [`crate::wrist`]), averaged over the sensor period.
    pub wrench: [f64; WRENCH_DOF],
}

/// A Panda in a world, servoed in joint space.
#[derive(Debug, Clone)]
pub struct Panda {
    robot: RobotHandle,
    servo: JointServo,
    base_pose: Isometry3<f64>,
    tcp_chain: Chain,
    tree: crate::KinematicTree,
    width_command: f64,
    torque_sum: [f64; DOF],
    torque_steps: u32,
    wrist: WristSensor,
    hand_chain: Chain,
    step_wrench: [f64; WRENCH_DOF],
    wrench_sum: [f64; WRENCH_DOF],
    latest: Option<PandaSensors>,
}

impl Panda {
    /// Inserts the robot of `model` (the Panda or a robot with the same joint names) into
    /// `world` at joint positions `q0` and gripper opening `width`, and servos it there.
    pub fn spawn(
        world: &mut World,
        model: &UrdfModel,
        config: &PandaConfig,
        q0: &[f64; 7],
        width: f64,
    ) -> Result<Self, PandaError> {
        let tree = model.tree().clone();
        let tcp_chain = tree.chain_to(TCP_FRAME)?;
        let hand_chain = tree.chain_to(HAND_FRAME)?;
        tree.check_chain_q(&tcp_chain, q0)?;
        if !width.is_finite() {
            return Err(PandaError::BadWidth(width));
        }
        let width = width.clamp(0.0, MAX_WIDTH);
        let robot = model.insert(world, &config.insert)?;
        let find = |name: &str| {
            robot
                .joints
                .iter()
                .position(|j| j.name == name)
                .ok_or_else(|| PandaError::MissingJoint(name.to_string()))
        };
        let mut order = Vec::with_capacity(9);
        for name in ARM_JOINTS.iter().chain(FINGER_JOINTS.iter()) {
            order.push(find(name)?);
        }
        let mut values: Vec<(usize, f64)> =
            order[..7].iter().copied().zip(q0.iter().copied()).collect();
        values.push((order[7], width / 2.0));
        values.push((order[8], width / 2.0));
        robot.set_positions(world.physics_mut(), &values);
        let servoed = order
            .iter()
            .enumerate()
            .map(|(k, &i)| {
                let gains = if k < 7 { config.arm[k] } else { config.finger };
                (robot.joints[i].clone(), gains)
            })
            .collect();
        let servo = JointServo::new(world.physics_mut(), servoed);
        let wrist = WristSensor::new(&robot, &SENSED_LINKS);
        Ok(Self {
            robot,
            servo,
            base_pose: config.insert.base_pose,
            tcp_chain,
            tree,
            width_command: width,
            torque_sum: [0.0; DOF],
            torque_steps: 0,
            wrist,
            hand_chain,
            step_wrench: [0.0; WRENCH_DOF],
            wrench_sum: [0.0; WRENCH_DOF],
            latest: None,
        })
    }

    /// The robot's handles in the world.
    pub fn robot(&self) -> &RobotHandle {
        &self.robot
    }

    /// The servo (targets, setpoints, per-step torque readings; arm joints 0–6, fingers 7–8).
    pub fn servo(&self) -> &JointServo {
        &self.servo
    }

    /// The kinematic tree of the model it was spawned from.
    pub fn tree(&self) -> &crate::KinematicTree {
        &self.tree
    }

    /// Commands the seven arm joints (rad). Values must be finite and within the limits.
    pub fn command_joints(&mut self, q: &[f64; 7]) -> Result<(), KinematicsError> {
        self.tree.check_chain_q(&self.tcp_chain, q)?;
        for (i, &v) in q.iter().enumerate() {
            self.servo.set_target(i, v);
        }
        Ok(())
    }

    /// Commands the gripper opening (m), clamped to 0 … [`MAX_WIDTH`]. Closing on an object
    /// squeezes it with the fingers' spring force.
    pub fn command_gripper(&mut self, width: f64) -> Result<(), PandaError> {
        if !width.is_finite() {
            return Err(PandaError::BadWidth(width));
        }
        self.width_command = width.clamp(0.0, MAX_WIDTH);
        self.servo.set_target(7, self.width_command / 2.0);
        self.servo.set_target(8, self.width_command / 2.0);
        Ok(())
    }

    /// The commanded arm joints and width.
    pub fn commanded(&self) -> [f64; DOF] {
        let mut c = [0.0; DOF];
        for (i, v) in c.iter_mut().take(7).enumerate() {
            *v = self.servo.target(i);
        }
        c[7] = self.width_command;
        c
    }

    /// Measured arm joints and gripper width after the last step.
    pub fn measured(&self) -> [f64; DOF] {
        let mut m = [0.0; DOF];
        for (i, v) in m.iter_mut().take(7).enumerate() {
            *v = self.servo.sample(i).position;
        }
        m[7] = self.servo.sample(7).position + self.servo.sample(8).position;
        m
    }

    /// Arm joint velocities after the last step (rad/s).
    pub fn velocities(&self) -> [f64; 7] {
        std::array::from_fn(|i| self.servo.sample(i).velocity)
    }

    /// Torques of the last physics step (not averaged); grip force as in [`PandaSensors`].
    pub fn step_torques(&self) -> [f64; DOF] {
        let mut t = [0.0; DOF];
        for (i, v) in t.iter_mut().take(7).enumerate() {
            *v = self.servo.sample(i).torque;
        }
        t[7] = -(self.servo.sample(7).torque + self.servo.sample(8).torque) / 2.0;
        t
    }

    /// The wrist wrench of the last physics step (not averaged), as in [`PandaSensors`].
    pub fn step_wrench(&self) -> [f64; WRENCH_DOF] {
        self.step_wrench
    }

    /// Pose of the wrist sensor's frame (the hand frame) in the world, from the measured
    /// joints.
    pub fn sensor_pose(&self) -> Isometry3<f64> {
        let m = self.measured();
        self.base_pose * self.tree.chain_fk(&self.hand_chain, &m[..7])
    }

    /// The latest 50 Hz sensor sample (`None` before the first sensor instant).
    pub fn sensors(&self) -> Option<&PandaSensors> {
        self.latest.as_ref()
    }

    /// TCP pose in the world from the measured joints.
    pub fn tcp_pose(&self) -> Isometry3<f64> {
        let m = self.measured();
        self.base_pose * self.tree.chain_fk(&self.tcp_chain, &m[..7])
    }

    /// Moves the robot instantly to `q` (and `width`), zero velocity, and holds it there.
    pub fn teleport(
        &mut self,
        physics: &mut PhysicsWorld,
        q: &[f64; 7],
        width: f64,
    ) -> Result<(), PandaError> {
        self.tree.check_chain_q(&self.tcp_chain, q)?;
        if !width.is_finite() {
            return Err(PandaError::BadWidth(width));
        }
        let width = width.clamp(0.0, MAX_WIDTH);
        let mut values: Vec<(usize, f64)> = Vec::with_capacity(9);
        for (k, name) in ARM_JOINTS.iter().chain(FINGER_JOINTS.iter()).enumerate() {
            if let Some(i) = self.robot.joints.iter().position(|j| j.name == *name) {
                values.push((i, if k < 7 { q[k] } else { width / 2.0 }));
            }
        }
        self.robot.set_positions(physics, &values);
        self.servo.hold_current(physics);
        self.width_command = width;
        Ok(())
    }
}

impl Controller for Panda {
    fn pre_step(&mut self, physics: &mut PhysicsWorld, dt: f64) {
        self.servo.pre_step(physics, dt);
    }

    fn post_step(&mut self, physics: &PhysicsWorld, dt: f64, tick: Tick) {
        self.servo.post_step(physics, dt, tick);
        let t = self.step_torques();
        for (s, v) in self.torque_sum.iter_mut().zip(t) {
            *s += v;
        }
        self.step_wrench = self.wrist.read(physics, &self.sensor_pose(), dt);
        for (s, v) in self.wrench_sum.iter_mut().zip(self.step_wrench) {
            *s += v;
        }
        self.torque_steps += 1;
        if tick.sensor {
            let n = f64::from(self.torque_steps.max(1));
            self.latest = Some(PandaSensors {
                time: tick.step as f64 * dt,
                measured: self.measured(),
                commanded: self.commanded(),
                torques: self.torque_sum.map(|s| s / n),
                wrench: self.wrench_sum.map(|s| s / n),
            });
            self.torque_sum = [0.0; DOF];
            self.wrench_sum = [0.0; WRENCH_DOF];
            self.torque_steps = 0;
        }
    }
}
