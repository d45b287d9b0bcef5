//! Damped-least-squares inverse kinematics with joint limits.

use crate::{Chain, KinematicTree, KinematicsError};
use nalgebra::{DVector, Isometry3, Matrix6, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A solution of [`IkSolver::solve`].
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    /// Joint positions of the chain, within limits.
    pub q: Vec<f64>,
    /// Remaining position error (m).
    pub position_error: f64,
    /// Remaining rotation error (rad).
    pub rotation_error: f64,
    /// Iterations of the successful attempt.
    pub iterations: usize,
    /// Restarts used before it (0: the seed converged).
    pub restarts: usize,
}

/// Damped-least-squares IK: `Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e`, where `e` stacks the position error
/// and the rotation error (axis–angle, root frame), steps limited to `max_step` rad and
/// clamped to the joint limits after each step. When an attempt stalls, it restarts from
/// a random configuration drawn from `seed` (deterministic).
///
/// ```
/// use dpl_robots::{IkSolver, panda};
/// let model = panda::model().unwrap();
/// let tree = model.tree();
/// let chain = tree.chain_to(panda::TCP_FRAME).unwrap();
/// let mut target = tree.chain_fk(&chain, &panda::READY);
/// target.translation.vector.y += 0.1;
/// let sol = IkSolver::default().solve(tree, &chain, &target, &panda::READY).unwrap();
/// assert!(sol.position_error < 1e-4);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolver {
    /// Damping λ.
    pub damping: f64,
    /// Iterations per attempt.
    pub max_iterations: usize,
    /// Random restarts after the first attempt.
    pub restarts: usize,
    /// Position tolerance (m).
    pub position_tolerance: f64,
    /// Rotation tolerance (rad).
    pub rotation_tolerance: f64,
    /// Largest joint change per iteration (rad or m).
    pub max_step: f64,
    /// Weight of the rotation error against the position error (m per rad).
    pub rotation_weight: f64,
    /// Seed of the restarts.
    pub seed: u64,
}

impl Default for IkSolver {
    fn default() -> Self {
        Self {
            damping: 0.02,
            max_iterations: 150,
            restarts: 20,
            position_tolerance: 1e-5,
            rotation_tolerance: 1e-4,
            max_step: 0.2,
            rotation_weight: 0.3,
            seed: 0,
        }
    }
}

/// Position and rotation error of `current` towards `target`, in the root frame.
pub fn pose_error(
    current: &Isometry3<f64>,
    target: &Isometry3<f64>,
) -> (nalgebra::Vector3<f64>, nalgebra::Vector3<f64>) {
    let dp = target.translation.vector - current.translation.vector;
    let dr = (target.rotation * current.rotation.inverse()).scaled_axis();
    (dp, dr)
}

impl IkSolver {
    /// Solves for the chain's tip to reach `target` (root frame), starting from `seed_q`.
    pub fn solve(
        &self,
        tree: &KinematicTree,
        chain: &Chain,
        target: &Isometry3<f64>,
        seed_q: &[f64],
    ) -> Result<IkSolution, KinematicsError> {
        if chain.dof() == 0 {
            return Err(KinematicsError::NoMovableJoint {
                frame: chain.tip_name.clone(),
            });
        }
        tree.check_chain_q(chain, seed_q)?;
        let limits: Vec<_> = chain
            .movable
            .iter()
            .map(|&j| tree.joints[j].limits)
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let mut best: Option<(f64, f64, f64, usize)> = None;
        for attempt in 0..=self.restarts {
            let mut q: Vec<f64> = if attempt == 0 {
                seed_q.to_vec()
            } else {
                limits
                    .iter()
                    .map(|l| {
                        let (lo, hi) = if l.lower.is_finite() && l.upper.is_finite() {
                            (l.lower, l.upper)
                        } else {
                            (-std::f64::consts::PI, std::f64::consts::PI)
                        };
                        rng.random_range(lo..=hi)
                    })
                    .collect()
            };
            for it in 0..self.max_iterations {
                let pose = tree.chain_fk(chain, &q);
                let (dp, dr) = pose_error(&pose, target);
                let (ep, er) = (dp.norm(), dr.norm());
                if ep <= self.position_tolerance && er <= self.rotation_tolerance {
                    return Ok(IkSolution {
                        q,
                        position_error: ep,
                        rotation_error: er,
                        iterations: it,
                        restarts: attempt,
                    });
                }
                let score = ep + self.rotation_weight * er;
                if best.is_none_or(|b| score < b.0) {
                    best = Some((score, ep, er, it));
                }
                let w = self.rotation_weight;
                let e = Vector6::new(dp.x, dp.y, dp.z, w * dr.x, w * dr.y, w * dr.z);
                let mut jac = tree.chain_jacobian(chain, &q);
                for r in 3..6 {
                    jac.row_mut(r).scale_mut(w);
                }
                let jjt: Matrix6<f64> =
                    &jac * jac.transpose() + Matrix6::identity() * (self.damping * self.damping);
                let Some(y) = jjt.lu().solve(&e) else { break };
                let mut dq: DVector<f64> = jac.transpose() * y;
                let largest = dq.amax();
                if largest > self.max_step {
                    dq *= self.max_step / largest;
                }
                for ((qi, d), l) in q.iter_mut().zip(dq.iter()).zip(&limits) {
                    *qi = l.clamp(*qi + d);
                }
            }
        }
        let (_, ep, er, it) = best.unwrap_or((f64::INFINITY, f64::INFINITY, f64::INFINITY, 0));
        Err(KinematicsError::IkFailed {
            frame: chain.tip_name.clone(),
            position_error: ep,
            rotation_error: er,
            iterations: it,
            restarts: self.restarts,
        })
    }
}
