//! Object placements in an L × L square (paper Fig. 3(d)): the 4 corners and the centre
//! teach, the 4 edge midpoints validate, and evaluation draws uniformly from the square.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Which split a placement belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Demonstrations the model is trained on.
    Train,
    /// Demonstrations held out for the validation loss.
    Validation,
    /// Random evaluation placements (closed-loop trials).
    Evaluation,
}

/// One object position: an offset (m) from the square's centre in the task frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    /// Offset along x (m).
    pub dx: f64,
    /// Offset along y (m).
    pub dy: f64,
    /// Yaw of the props away from their nominal orientation (rad, about world z; 0 in the
    /// paper's placements, drawn by stress runs).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub yaw: f64,
    /// The split.
    pub split: Split,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Placement {
    /// The centre of the square, nominal yaw (an evaluation placement).
    pub fn centre() -> Self {
        Self {
            dx: 0.0,
            dy: 0.0,
            yaw: 0.0,
            split: Split::Evaluation,
        }
    }
}

/// Errors of placement generation.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum PlacementError {
    /// The square side is not a positive finite length.
    #[error("placement square side L = {0} m is invalid: it must be finite and > 0")]
    BadSide(f64),
}

/// The placements of one task: a square of side `side` metres.
///
/// ```
/// use dpl_tasks::{PlacementSet, Split};
/// let set = PlacementSet::new(0.08).unwrap();
/// let demos = set.demonstrations(4, 1);
/// assert_eq!(demos.len(), 24);
/// assert_eq!(demos.iter().filter(|p| p.split == Split::Validation).count(), 4);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlacementSet {
    side: f64,
}

impl PlacementSet {
    /// A square of side `side` m (the paper: 0.08, 0.08, 0.05 for picking, drawer, door).
    pub fn new(side: f64) -> Result<Self, PlacementError> {
        if side.is_finite() && side > 0.0 {
            Ok(Self { side })
        } else {
            Err(PlacementError::BadSide(side))
        }
    }

    /// The side length (m).
    pub fn side(&self) -> f64 {
        self.side
    }

    /// The teaching positions: 4 corners, then the centre.
    pub fn teaching(&self) -> [Placement; 5] {
        let h = self.side / 2.0;
        let p = |dx, dy| Placement {
            dx,
            dy,
            yaw: 0.0,
            split: Split::Train,
        };
        [p(-h, -h), p(h, -h), p(h, h), p(-h, h), p(0.0, 0.0)]
    }

    /// The validation positions: the 4 edge midpoints.
    pub fn validation(&self) -> [Placement; 4] {
        let h = self.side / 2.0;
        let p = |dx, dy| Placement {
            dx,
            dy,
            yaw: 0.0,
            split: Split::Validation,
        };
        [p(0.0, -h), p(h, 0.0), p(0.0, h), p(-h, 0.0)]
    }

    /// The demonstration placements: each teaching position `per_teaching` times, then
    /// each validation position `per_validation` times (the paper: 4 and 1, 24 in all).
    pub fn demonstrations(&self, per_teaching: usize, per_validation: usize) -> Vec<Placement> {
        let mut out = Vec::with_capacity(5 * per_teaching + 4 * per_validation);
        for p in self.teaching() {
            out.extend(std::iter::repeat_n(p, per_teaching));
        }
        for p in self.validation() {
            out.extend(std::iter::repeat_n(p, per_validation));
        }
        out
    }

    /// `n` evaluation placements drawn uniformly in the square scaled by `range_scale`
    /// (1 = the training square), from `seed`.
    pub fn evaluation(&self, n: usize, seed: u64, range_scale: f64) -> Vec<Placement> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let h = self.side / 2.0 * range_scale.abs();
        (0..n)
            .map(|_| Placement {
                dx: if h > 0.0 {
                    rng.random_range(-h..=h)
                } else {
                    0.0
                },
                dy: if h > 0.0 {
                    rng.random_range(-h..=h)
                } else {
                    0.0
                },
                yaw: 0.0,
                split: Split::Evaluation,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_matches_the_paper() {
        let set = PlacementSet::new(0.08).unwrap();
        let t = set.teaching();
        assert!(
            t[..4]
                .iter()
                .all(|p| p.dx.abs() == 0.04 && p.dy.abs() == 0.04)
        );
        assert_eq!((t[4].dx, t[4].dy), (0.0, 0.0));
        let v = set.validation();
        assert!(
            v.iter()
                .all(|p| (p.dx.abs() == 0.04) != (p.dy.abs() == 0.04))
        );
        let d = set.demonstrations(4, 1);
        assert_eq!(d.len(), 24);
        assert_eq!(d.iter().filter(|p| p.split == Split::Train).count(), 20);
    }

    #[test]
    fn evaluation_is_seeded_and_inside_the_square() {
        let set = PlacementSet::new(0.05).unwrap();
        let a = set.evaluation(36, 1, 1.0);
        assert_eq!(a, set.evaluation(36, 1, 1.0));
        assert_ne!(a, set.evaluation(36, 2, 1.0));
        assert!(a.iter().all(|p| p.dx.abs() <= 0.025 && p.dy.abs() <= 0.025));
        let wide = set.evaluation(200, 1, 2.0);
        assert!(wide.iter().any(|p| p.dx.abs() > 0.025));
    }

    #[test]
    fn bad_side_is_rejected() {
        assert!(PlacementSet::new(0.0).is_err());
        assert!(
            PlacementSet::new(f64::NAN)
                .unwrap_err()
                .to_string()
                .contains("L = NaN")
        );
    }
}
