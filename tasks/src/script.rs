//! Scripted demonstrations: task-space via-points joined by minimum-jerk segments, solved
//! to joint space with the IK of dpl-robots, sampled at the sensor rate.

use crate::TaskError;
use dpl_robots::panda::{self, MAX_WIDTH};
use dpl_robots::{Chain, IkSolver, KinematicTree};
use nalgebra::{Isometry3, Translation3};

/// Minimum-jerk time scaling: s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ for τ in [0, 1].
pub fn min_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
}

/// One segment of a script.
#[derive(Debug, Clone, PartialEq)]
pub enum Segment {
    /// Move the TCP along a polyline of poses (the first is where the previous segment
    /// ended) with minimum-jerk timing over the whole path.
    Path {
        /// Name for error messages (`approach`, `lift`, …).
        name: String,
        /// Poses to pass through, in the robot base frame.
        poses: Vec<Isometry3<f64>>,
        /// Duration (s).
        duration: f64,
    },
    /// Change the gripper opening with minimum-jerk timing, the arm still.
    Gripper {
        /// Target opening (m).
        width: f64,
        /// Duration (s).
        duration: f64,
    },
    /// Hold still.
    Pause {
        /// Duration (s).
        duration: f64,
    },
}

/// A scripted demonstration: start configuration and segments.
#[derive(Debug, Clone, PartialEq)]
pub struct Script {
    /// Arm configuration at t = 0.
    pub q0: [f64; 7],
    /// Gripper opening at t = 0.
    pub width0: f64,
    /// Segments in order.
    pub segments: Vec<Segment>,
}

/// The script sampled at a fixed rate: arm joint and gripper commands.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Sample period (s).
    pub dt: f64,
    /// Arm commands, one per sample.
    pub q: Vec<[f64; 7]>,
    /// Gripper commands (m), one per sample.
    pub width: Vec<f64>,
}

impl Trajectory {
    /// Duration (s).
    pub fn duration(&self) -> f64 {
        self.q.len().saturating_sub(1) as f64 * self.dt
    }

    /// The command at time `t`, linearly interpolated between samples (held after the end).
    pub fn at(&self, t: f64) -> ([f64; 7], f64) {
        let n = self.q.len();
        if n == 0 {
            return (panda::READY, MAX_WIDTH);
        }
        let x = (t / self.dt).max(0.0);
        let i = (x.floor() as usize).min(n - 1);
        let j = (i + 1).min(n - 1);
        let a = x - i as f64;
        let a = if i == j { 0.0 } else { a.clamp(0.0, 1.0) };
        let q = std::array::from_fn(|k| self.q[i][k] * (1.0 - a) + self.q[j][k] * a);
        (q, self.width[i] * (1.0 - a) + self.width[j] * a)
    }
}

fn interpolate(poses: &[Isometry3<f64>], s: f64) -> Isometry3<f64> {
    if poses.len() == 1 {
        return poses[0];
    }
    let lengths: Vec<f64> = poses
        .windows(2)
        .map(|w| {
            (w[1].translation.vector - w[0].translation.vector).norm()
                + 0.05 * w[0].rotation.angle_to(&w[1].rotation)
        })
        .collect();
    let total: f64 = lengths.iter().sum();
    if total <= 1e-12 {
        return poses[poses.len() - 1];
    }
    let mut target = s.clamp(0.0, 1.0) * total;
    for (k, l) in lengths.iter().enumerate() {
        if target <= *l || k == lengths.len() - 1 {
            let a = if *l > 0.0 {
                (target / l).clamp(0.0, 1.0)
            } else {
                1.0
            };
            let (p, q) = (&poses[k], &poses[k + 1]);
            let t = p.translation.vector.lerp(&q.translation.vector, a);
            let r = p.rotation.slerp(&q.rotation, a);
            return Isometry3::from_parts(Translation3::from(t), r);
        }
        target -= l;
    }
    poses[poses.len() - 1]
}

impl Script {
    /// Samples the script every `dt` seconds, solving IK at each sample (seeded by the
    /// previous solution, so the arm moves continuously).
    pub fn sample(
        &self,
        task: &'static str,
        tree: &KinematicTree,
        chain: &Chain,
        dt: f64,
    ) -> Result<Trajectory, TaskError> {
        let solver = IkSolver {
            restarts: 4,
            ..IkSolver::default()
        };
        let mut q = self.q0;
        let mut width = self.width0;
        let mut pose = tree.chain_fk(chain, &q);
        let mut out = Trajectory {
            dt,
            q: vec![q],
            width: vec![width],
        };
        for seg in &self.segments {
            match seg {
                Segment::Path {
                    name,
                    poses,
                    duration,
                } => {
                    let mut path = Vec::with_capacity(poses.len() + 1);
                    path.push(pose);
                    path.extend(poses.iter().copied());
                    let n = (duration / dt).round().max(1.0) as usize;
                    for k in 1..=n {
                        let target = interpolate(&path, min_jerk(k as f64 / n as f64));
                        let sol = solver.solve(tree, chain, &target, &q).map_err(|source| {
                            TaskError::Unreachable {
                                task,
                                via: name.clone(),
                                source,
                            }
                        })?;
                        q.copy_from_slice(&sol.q);
                        out.q.push(q);
                        out.width.push(width);
                    }
                    pose = *path.last().unwrap_or(&pose);
                }
                Segment::Gripper { width: w, duration } => {
                    let n = (duration / dt).round().max(1.0) as usize;
                    let from = width;
                    for k in 1..=n {
                        let s = min_jerk(k as f64 / n as f64);
                        out.q.push(q);
                        out.width.push(from + (w - from) * s);
                    }
                    width = *w;
                }
                Segment::Pause { duration } => {
                    let n = (duration / dt).round() as usize;
                    for _ in 0..n {
                        out.q.push(q);
                        out.width.push(width);
                    }
                }
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::down_pose;
    use nalgebra::Vector3;

    #[test]
    fn min_jerk_profile() {
        assert_eq!(min_jerk(0.0), 0.0);
        assert_eq!(min_jerk(1.0), 1.0);
        assert!((min_jerk(0.5) - 0.5).abs() < 1e-12);
        // zero velocity at both ends
        let h = 1e-6;
        assert!(min_jerk(h) / h < 1e-6);
        assert!((1.0 - min_jerk(1.0 - h)) / h < 1e-6);
    }

    #[test]
    fn sampled_script_reaches_its_via_points() {
        let model = panda::model().unwrap();
        let tree = model.tree();
        let chain = tree.chain_to(panda::TCP_FRAME).unwrap();
        let goal = down_pose(Vector3::new(0.45, 0.05, 0.1), 0.3);
        let script = Script {
            q0: panda::READY,
            width0: 0.08,
            segments: vec![
                Segment::Path {
                    name: "move".into(),
                    poses: vec![goal],
                    duration: 1.0,
                },
                Segment::Gripper {
                    width: 0.0,
                    duration: 0.5,
                },
                Segment::Pause { duration: 0.2 },
            ],
        };
        let traj = script.sample("test", tree, &chain, 0.02).unwrap();
        assert_eq!(traj.q.len(), 1 + 50 + 25 + 10);
        let end = tree.chain_fk(&chain, traj.q.last().unwrap());
        assert!((end.translation.vector - goal.translation.vector).norm() < 1e-3);
        assert_eq!(*traj.width.last().unwrap(), 0.0);
        let (_, w) = traj.at(1.0 + 0.25);
        assert!(w > 0.0 && w < 0.08);
    }
}
