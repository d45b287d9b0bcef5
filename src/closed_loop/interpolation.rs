//! How the 10 Hz joint targets become a continuous servo setpoint: each control period is
//! one segment from the last target to the new one, reached at the period's end, so
//! neither interpolation adds delay. Without one, the servo's rate limiter turns every
//! 10 Hz step into bang-bang acceleration and the jerk is dominated by that artefact.

use serde::{Deserialize, Serialize};

/// How the model-rate joint targets are interpolated over each control period. Either way
/// the new target is reached at the end of the period, so neither adds delay.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Interpolation {
    /// Linear (first-order hold): the velocity jumps at every model step.
    Linear,
    /// Cubic Hermite: starts with the velocity the previous period ended with and ends
    /// with this period's mean velocity, so the target's velocity is continuous.
    #[default]
    Cubic,
}

/// One control period of the joint target: a cubic Hermite segment.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Segment {
    from: [f64; 7],
    to: [f64; 7],
    v0: [f64; 7],
    v1: [f64; 7],
}

impl Segment {
    /// Holding still at `q`.
    pub(crate) fn hold(q: [f64; 7]) -> Self {
        Self {
            from: q,
            to: q,
            v0: [0.0; 7],
            v1: [0.0; 7],
        }
    }

    /// The segment from this one's end to `target` over `period`.
    pub(crate) fn next(&self, target: [f64; 7], period: f64, interpolation: Interpolation) -> Self {
        let mean: [f64; 7] = std::array::from_fn(|i| (target[i] - self.to[i]) / period);
        Self {
            from: self.to,
            to: target,
            v0: match interpolation {
                Interpolation::Linear => mean,
                Interpolation::Cubic => self.v1,
            },
            v1: mean,
        }
    }

    /// The target `t` seconds into the segment (held at its end after `period`), within
    /// `limits`.
    pub(crate) fn at(&self, t: f64, period: f64, limits: &[(f64, f64)]) -> [f64; 7] {
        let s = (t / period).clamp(0.0, 1.0);
        let (s2, s3) = (s * s, s * s * s);
        let (h00, h10, h01, h11) = (
            2.0 * s3 - 3.0 * s2 + 1.0,
            s3 - 2.0 * s2 + s,
            -2.0 * s3 + 3.0 * s2,
            s3 - s2,
        );
        std::array::from_fn(|i| {
            let q = h00 * self.from[i]
                + h10 * period * self.v0[i]
                + h01 * self.to[i]
                + h11 * period * self.v1[i];
            q.clamp(limits[i].0, limits[i].1)
        })
    }
}

/// The command sent at control step `step` (0-based) of an episode that holds its first
/// `hold` commands at `start` (the arm joints measured at the first step) and then blends
/// the next `blend` in from the `measured` pose ([`blend_in`], counted from the first step
/// after the hold): while the arm is held, the controller keeps observing a still scene,
/// so a recurrent model's state settles before its first target is sent. The gripper
/// entry (index 7) is the controller's throughout.
///
/// ```
/// use dpl_testbed::closed_loop::interpolation::start_command;
/// let (target, measured, start) = ([0.4; 8], [0.0; 8], [0.01; 7]);
/// assert_eq!(start_command(target, &measured, &start, 0, 2, 3)[0], 0.01);
/// assert_eq!(start_command(target, &measured, &start, 1, 2, 3)[7], 0.4);
/// assert_eq!(start_command(target, &measured, &start, 2, 2, 3)[0], 0.1);
/// assert_eq!(start_command(target, &measured, &start, 5, 2, 3), target);
/// ```
pub fn start_command(
    target: [f32; 8],
    measured: &[f32; 8],
    start: &[f32; 7],
    step: usize,
    hold: usize,
    blend: usize,
) -> [f32; 8] {
    match step.checked_sub(hold) {
        Some(after) => blend_in(target, measured, after, blend),
        None => std::array::from_fn(|i| if i < 7 { start[i] } else { target[i] }),
    }
}

/// The command sent at control step `step` (0-based) of an episode that blends its first
/// `steps` commands in from the measured pose: each arm joint moves `(step + 1) / (steps +
/// 1)` of the way from `measured` to the controller's `target`, so a first target far
/// from the start pose is approached over `steps` periods instead of one; from step
/// `steps` on (and with `steps` = 0) the target itself. The gripper entry (index 7) is
/// never blended.
///
/// ```
/// use dpl_testbed::closed_loop::interpolation::blend_in;
/// let (target, measured) = ([0.4; 8], [0.0; 8]);
/// assert_eq!(blend_in(target, &measured, 0, 3)[0], 0.1);
/// assert_eq!(blend_in(target, &measured, 0, 3)[7], 0.4);
/// assert_eq!(blend_in(target, &measured, 3, 3), target);
/// assert_eq!(blend_in(target, &measured, 0, 0), target);
/// ```
pub fn blend_in(target: [f32; 8], measured: &[f32; 8], step: usize, steps: usize) -> [f32; 8] {
    if step >= steps {
        return target;
    }
    let w = (step + 1) as f32 / (steps + 1) as f32;
    std::array::from_fn(|i| {
        if i < 7 {
            measured[i] + w * (target[i] - measured[i])
        } else {
            target[i]
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blending_in_moves_each_step_its_share_of_the_way_then_stops() {
        let (measured, target) = ([0.0, 1.0, -1.0, 0.5, 0.0, 0.0, 2.0, 0.04], [1.0; 8]);
        for k in 0..5 {
            let sent = blend_in(target, &measured, k, 4);
            for i in 0..7 {
                let share = (k + 1) as f32 / 5.0;
                let expected = measured[i] + share * (target[i] - measured[i]);
                assert!((sent[i] - expected).abs() < 1e-6, "step {k} joint {i}");
            }
            // The gripper follows the controller from the first step.
            assert_eq!(sent[7], target[7]);
        }
        // The fifth step would be the whole way; past the blend the target is sent as is.
        assert_eq!(blend_in(target, &measured, 4, 4), target);
        assert_eq!(blend_in(target, &measured, 9, 4), target);
    }

    const T: f64 = 0.1;
    const FREE: [(f64, f64); 7] = [(-10.0, 10.0); 7];

    /// Central-difference velocity of the segment at `t`.
    fn velocity(s: &Segment, t: f64) -> [f64; 7] {
        let h = 1e-6;
        let (a, b) = (s.at(t + h, T, &FREE), s.at(t - h, T, &FREE));
        std::array::from_fn(|i| (a[i] - b[i]) / (2.0 * h))
    }

    #[test]
    fn both_interpolations_reach_each_target_at_the_end_of_the_period() {
        for interpolation in [Interpolation::Linear, Interpolation::Cubic] {
            let mut s = Segment::hold([0.0; 7]);
            for target in [[0.1; 7], [0.3; 7], [0.25; 7], [0.25; 7]] {
                s = s.next(target, T, interpolation);
                let end = s.at(T, T, &FREE);
                assert!(end.iter().zip(&target).all(|(a, b)| (a - b).abs() < 1e-12));
                // Held after the period when the next command is late.
                assert_eq!(s.at(2.0 * T, T, &FREE), end);
            }
        }
    }

    #[test]
    fn the_linear_hold_is_a_straight_line_and_the_cubic_keeps_velocity_continuous() {
        let targets = [[0.1; 7], [0.4; 7], [0.45; 7]];
        let (mut lin, mut cub) = (Segment::hold([0.0; 7]), Segment::hold([0.0; 7]));
        let mut previous_end_velocity = [0.0; 7];
        for (k, target) in targets.iter().enumerate() {
            lin = lin.next(*target, T, Interpolation::Linear);
            cub = cub.next(*target, T, Interpolation::Cubic);
            let mid = lin.at(0.5 * T, T, &FREE);
            assert!((mid[0] - 0.5 * (lin.from[0] + target[0])).abs() < 1e-12);
            // The cubic starts with the velocity the previous period ended with.
            let v0 = velocity(&cub, 1e-5);
            assert!(
                (v0[0] - previous_end_velocity[0]).abs() < 1e-2,
                "period {k}: starts at {} rad/s, the last ended at {}",
                v0[0],
                previous_end_velocity[0]
            );
            previous_end_velocity = velocity(&cub, T - 1e-5);
            let mean = (target[0] - cub.from[0]) / T;
            assert!((previous_end_velocity[0] - mean).abs() < 1e-2);
        }
    }

    #[test]
    fn the_target_stays_within_the_joint_limits() {
        let limits = [(-0.2, 0.2); 7];
        let s = Segment::hold([0.0; 7]).next([0.2; 7], T, Interpolation::Cubic);
        let s = s.next([-0.2; 7], T, Interpolation::Cubic);
        for k in 0..=20 {
            let q = s.at(k as f64 * T / 20.0, T, &limits);
            assert!(q.iter().all(|v| (-0.2..=0.2).contains(v)), "{q:?}");
        }
    }
}
