//! Randomised episodes: the physical variation of a task's props (friction, mass), and the
//! ranges a stress run draws placements and variations from, each episode seeded so it can
//! be replayed exactly.

use crate::{Placement, Split, Task, TaskError, TaskScene};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Physical variation of a task's props: factors on their contact friction, joint friction
/// and mass (1 = as in the URDF).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PropVariation {
    /// Factor on the props' contact friction coefficients and joint dry friction.
    pub friction: f64,
    /// Factor on the props' link masses and inertias.
    pub mass: f64,
}

impl Default for PropVariation {
    fn default() -> Self {
        Self {
            friction: 1.0,
            mass: 1.0,
        }
    }
}

impl PropVariation {
    /// Whether this is the nominal scene.
    pub fn is_nominal(&self) -> bool {
        *self == Self::default()
    }

    /// Applies the variation to a freshly built scene (before its first step).
    pub fn apply(&self, scene: &mut TaskScene) -> Result<(), TaskError> {
        if self.is_nominal() {
            return Ok(());
        }
        let bad = |v: f64, min: f64| !v.is_finite() || v < min;
        if bad(self.friction, 0.0) || bad(self.mass, f64::MIN_POSITIVE) {
            return Err(TaskError::BadVariation(format!(
                "friction factor {} must be finite and >= 0, mass factor {} finite and > 0",
                self.friction, self.mass
            )));
        }
        let physics = scene.world.physics_mut();
        for robot in scene.props.all() {
            robot.scale_contact_friction(physics, self.friction);
            robot.scale_mass(physics, self.mass);
            for j in &robot.joints {
                let f = j.friction(physics);
                if f.is_finite() {
                    j.set_friction(physics, f * self.friction);
                }
            }
        }
        Ok(())
    }
}

/// The ranges a stress run draws its episodes from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StressRanges {
    /// Placement square scale: 1 = the training square, 2 = twice its side.
    pub range_scale: f64,
    /// Largest prop yaw away from nominal (rad), drawn uniformly in ±`yaw`.
    pub yaw: f64,
    /// Friction factor range (uniform).
    pub friction: [f64; 2],
    /// Mass factor range (uniform).
    pub mass: [f64; 2],
}

impl Default for StressRanges {
    /// The training square, yaw ±5°, friction ×0.8–1.2, mass ×0.8–1.25.
    fn default() -> Self {
        Self {
            range_scale: 1.0,
            yaw: 5f64.to_radians(),
            friction: [0.8, 1.2],
            mass: [0.8, 1.25],
        }
    }
}

/// One randomised episode: everything needed to run it again is derived from `seed`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSpec {
    /// The episode's seed (scene, script and draws).
    pub seed: u64,
    /// Where the props are (offset and yaw).
    pub placement: Placement,
    /// Their physical variation.
    pub variation: PropVariation,
}

impl StressRanges {
    /// Checks that every range is finite and ordered, the factors positive.
    pub fn validate(&self) -> Result<(), TaskError> {
        let ordered = |r: [f64; 2], name: &str, min: f64| {
            if r.iter().all(|v| v.is_finite() && *v >= min) && r[0] <= r[1] {
                Ok(())
            } else {
                Err(TaskError::BadVariation(format!(
                    "{name} range {}..{} must be finite, ordered and >= {min}",
                    r[0], r[1]
                )))
            }
        };
        if !(self.range_scale.is_finite() && self.range_scale >= 0.0) {
            return Err(TaskError::BadVariation(format!(
                "range scale {} must be finite and >= 0",
                self.range_scale
            )));
        }
        if !(self.yaw.is_finite() && (0.0..=std::f64::consts::FRAC_PI_2).contains(&self.yaw)) {
            return Err(TaskError::BadVariation(format!(
                "yaw range ±{} rad must be within 0 … π/2",
                self.yaw
            )));
        }
        ordered(self.friction, "friction", 0.0)?;
        ordered(self.mass, "mass", 1e-3)
    }

    /// The episode of seed `seed` for `task`: a uniform offset in the (scaled) placement
    /// square, a uniform yaw, friction and mass factor.
    pub fn episode(&self, task: &dyn Task, seed: u64) -> Result<EpisodeSpec, TaskError> {
        self.validate()?;
        let h = task.placements()?.side() / 2.0 * self.range_scale;
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_57E5_5000_0000);
        let mut uniform = |lo: f64, hi: f64| {
            if hi > lo {
                rng.random_range(lo..=hi)
            } else {
                lo
            }
        };
        let placement = Placement {
            dx: uniform(-h, h),
            dy: uniform(-h, h),
            yaw: uniform(-self.yaw, self.yaw),
            split: Split::Evaluation,
        };
        let variation = PropVariation {
            friction: uniform(self.friction[0], self.friction[1]),
            mass: uniform(self.mass[0], self.mass[1]),
        };
        Ok(EpisodeSpec {
            seed,
            placement,
            variation,
        })
    }
}

/// The seed of episode `index` of a stress run seeded with `seed` on the task at
/// `task_index` (SplitMix64: nearby indices get unrelated seeds; tasks get distinct ones).
pub fn episode_seed(seed: u64, task_index: usize, index: usize) -> u64 {
    crate::demos::demo_seed(
        seed ^ (task_index as u64).wrapping_mul(0xA076_1D64_78BD_642F),
        index,
        0,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn episodes_are_seeded_and_inside_their_ranges() {
        let task = crate::task("drawer").unwrap();
        let ranges = StressRanges {
            range_scale: 2.0,
            ..StressRanges::default()
        };
        let a = ranges.episode(task.as_ref(), 7).unwrap();
        assert_eq!(a, ranges.episode(task.as_ref(), 7).unwrap());
        assert_ne!(a, ranges.episode(task.as_ref(), 8).unwrap());
        for s in 0..200 {
            let e = ranges.episode(task.as_ref(), s).unwrap();
            assert!(e.placement.dx.abs() <= 0.08 && e.placement.dy.abs() <= 0.08);
            assert!(e.placement.yaw.abs() <= ranges.yaw);
            assert!((0.8..=1.2).contains(&e.variation.friction));
            assert!((0.8..=1.25).contains(&e.variation.mass));
        }
        assert_ne!(episode_seed(1, 0, 0), episode_seed(1, 1, 0));
        assert_ne!(episode_seed(1, 0, 0), episode_seed(1, 0, 1));
    }

    #[test]
    fn bad_ranges_are_refused() {
        let task = crate::task("picking").unwrap();
        for r in [
            StressRanges {
                friction: [1.2, 0.8],
                ..StressRanges::default()
            },
            StressRanges {
                mass: [0.0, 1.0],
                ..StressRanges::default()
            },
            StressRanges {
                range_scale: f64::NAN,
                ..StressRanges::default()
            },
            StressRanges {
                yaw: 3.0,
                ..StressRanges::default()
            },
        ] {
            let e = r.episode(task.as_ref(), 1).unwrap_err().to_string();
            assert!(e.contains("range") || e.contains("yaw"), "{e}");
        }
    }

    #[test]
    fn variation_scales_the_props() {
        let task = crate::task("drawer").unwrap();
        let mut scene = task.build(&Placement::centre(), 1).unwrap();
        // Mass properties are computed at the first step.
        scene.world.step_with(&mut scene.panda);
        let physics = scene.world.physics();
        let link = scene
            .props
            .robot
            .link("drawer")
            .and_then(|l| l.body)
            .unwrap();
        let mass0 = physics.bodies[link].mass();
        assert!((mass0 - 1.5).abs() < 1e-3, "{mass0}");
        let joint = scene.props.joint.clone().unwrap();
        let friction0 = joint.friction(physics);
        PropVariation {
            friction: 1.5,
            mass: 2.0,
        }
        .apply(&mut scene)
        .unwrap();
        let physics = scene.world.physics();
        assert!((physics.bodies[link].mass() - 2.0 * mass0).abs() < 1e-4 * mass0.max(1.0));
        assert!((joint.friction(physics) - 1.5 * friction0).abs() < 1e-6);
        let bad = PropVariation {
            friction: -1.0,
            mass: 1.0,
        };
        assert!(bad.apply(&mut scene).is_err());
    }
}
