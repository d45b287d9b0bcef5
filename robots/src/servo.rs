//! A joint position servo on Rapier's force-based multibody motors, with torque sensing.
//!
//! ## How joint torque is obtained
//! Rapier multibodies do not write back the impulses of their motors, so the torque is
//! reconstructed from the state, using the implicit law the solver enforces for a
//! force-based motor with stiffness `kp`, damping `kd`, position target `q*` and velocity
//! target `v*` over a step `dt`:
//!
//! `τ = kp·(q* − q) + (kd + dt·kp)·(v* − v⁺)`, clamped to `±max_force`,
//!
//! where `q` is the joint position at the start of the step and `v⁺` the velocity after it.
//! At rest this is the torque that balances gravity and contacts; the tests check it
//! against the gravity torques computed independently from the kinematic tree.

use crate::JointHandle;
use dpl_sim::rapier3d::prelude::*;
use dpl_sim::{Controller, Tick};

/// Gains and limits of one servoed joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoGains {
    /// Stiffness (N·m/rad or N/m).
    pub kp: f64,
    /// Damping (N·m·s/rad or N·s/m).
    pub kd: f64,
    /// Largest torque or force the motor applies.
    pub max_force: f64,
    /// Largest setpoint speed (rad/s or m/s); the setpoint moves towards the target no
    /// faster than this. 0 means unlimited (the setpoint jumps to the target).
    pub max_velocity: f64,
    /// Largest setpoint acceleration (rad/s² or m/s²); 0 means unlimited. With both limits
    /// the setpoint follows a trapezoidal profile that stops on the target.
    pub max_acceleration: f64,
    /// Reflected rotor inertia added to the joint (kg·m² or kg).
    pub armature: f64,
}

/// One torque reading.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TorqueSample {
    /// Joint position after the step.
    pub position: f64,
    /// Joint velocity after the step.
    pub velocity: f64,
    /// Motor torque (force) applied during the step.
    pub torque: f64,
}

#[derive(Debug, Clone)]
struct ServoJoint {
    joint: JointHandle,
    gains: ServoGains,
    target: f64,
    setpoint: f64,
    setpoint_velocity: f64,
    q_before: f64,
    sample: TorqueSample,
}

/// Position servo of a set of joints; a [`Controller`] for [`dpl_sim::World::step_with`].
#[derive(Debug, Clone)]
pub struct JointServo {
    joints: Vec<ServoJoint>,
}

impl JointServo {
    /// Servos `joints` with their gains, holding their current positions. Sets the
    /// armature of each joint in the multibody.
    pub fn new(physics: &mut PhysicsWorld, joints: Vec<(JointHandle, ServoGains)>) -> Self {
        let joints = joints
            .into_iter()
            .map(|(joint, gains)| {
                let (q, v) = joint.state(physics);
                if let Some((mb, id)) = physics.multibody_joints.get_mut(joint.handle)
                    && let Some(dof) = mb.link(id).map(|l| l.assembly_id())
                {
                    mb.armature_mut()[dof] = gains.armature as Real;
                }
                ServoJoint {
                    joint,
                    gains,
                    target: q,
                    setpoint: q,
                    setpoint_velocity: 0.0,
                    q_before: q,
                    sample: TorqueSample {
                        position: q,
                        velocity: v,
                        torque: 0.0,
                    },
                }
            })
            .collect();
        Self { joints }
    }

    /// Number of servoed joints.
    pub fn len(&self) -> usize {
        self.joints.len()
    }

    /// Whether no joint is servoed.
    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }

    /// Sets the target of joint `i` (clamped into its limits).
    pub fn set_target(&mut self, i: usize, value: f64) {
        if let Some(j) = self.joints.get_mut(i) {
            j.target = j.joint.limits.clamp(value);
        }
    }

    /// Resets targets and setpoints of all joints to their current positions (after a
    /// teleport of the robot, so it does not jump back).
    pub fn hold_current(&mut self, physics: &PhysicsWorld) {
        for j in &mut self.joints {
            let (q, v) = j.joint.state(physics);
            j.target = q;
            j.setpoint = q;
            j.setpoint_velocity = 0.0;
            j.q_before = q;
            j.sample = TorqueSample {
                position: q,
                velocity: v,
                torque: 0.0,
            };
        }
    }

    /// The current target of joint `i`.
    pub fn target(&self, i: usize) -> f64 {
        self.joints.get(i).map_or(f64::NAN, |j| j.target)
    }

    /// The rate-limited setpoint the motor of joint `i` tracks now.
    pub fn setpoint(&self, i: usize) -> f64 {
        self.joints.get(i).map_or(f64::NAN, |j| j.setpoint)
    }

    /// The reading of joint `i` after the last step.
    pub fn sample(&self, i: usize) -> TorqueSample {
        self.joints
            .get(i)
            .map_or_else(TorqueSample::default, |j| j.sample)
    }

    /// The gains of joint `i`.
    pub fn gains(&self, i: usize) -> Option<&ServoGains> {
        self.joints.get(i).map(|j| &j.gains)
    }
}

/// The setpoint velocity for the next step: towards the target at no more than the speed
/// limit, changing by no more than the acceleration limit, slowing so as to stop on the
/// target, never stepping past it.
fn rate_limited_velocity(error: f64, velocity: f64, gains: &ServoGains, dt: f64) -> f64 {
    if gains.max_velocity <= 0.0 {
        return error / dt;
    }
    let vmax = gains.max_velocity;
    let desired = if gains.max_acceleration > 0.0 {
        error.signum() * vmax.min((2.0 * gains.max_acceleration * error.abs()).sqrt())
    } else {
        error.signum() * vmax
    };
    let mut v = if gains.max_acceleration > 0.0 {
        let dv = gains.max_acceleration * dt;
        velocity + (desired - velocity).clamp(-dv, dv)
    } else {
        desired
    };
    v = v.clamp(-vmax, vmax);
    if (error - v * dt) * error < 0.0 || error == 0.0 {
        v = error / dt;
    }
    v
}

impl Controller for JointServo {
    fn pre_step(&mut self, physics: &mut PhysicsWorld, dt: f64) {
        for j in &mut self.joints {
            let (q, _) = j.joint.state(physics);
            j.q_before = q;
            let velocity =
                rate_limited_velocity(j.target - j.setpoint, j.setpoint_velocity, &j.gains, dt);
            j.setpoint += velocity * dt;
            j.setpoint_velocity = velocity;
            let axis = j.joint.axis();
            if let Some((mb, id)) = physics.multibody_joints.get_mut(j.joint.handle)
                && let Some(link) = mb.link_mut(id)
            {
                link.joint
                    .data
                    .set_motor_model(axis, MotorModel::ForceBased)
                    .set_motor(
                        axis,
                        j.setpoint as Real,
                        j.setpoint_velocity as Real,
                        j.gains.kp as Real,
                        j.gains.kd as Real,
                    )
                    .set_motor_max_force(axis, j.gains.max_force as Real);
            }
        }
    }

    fn post_step(&mut self, physics: &PhysicsWorld, dt: f64, _tick: Tick) {
        for j in &mut self.joints {
            let (q, v) = j.joint.state(physics);
            let g = &j.gains;
            let tau =
                g.kp * (j.setpoint - j.q_before) + (g.kd + dt * g.kp) * (j.setpoint_velocity - v);
            j.sample = TorqueSample {
                position: q,
                velocity: v,
                torque: tau.clamp(-g.max_force, g.max_force),
            };
        }
    }
}
