//! What fills the model's "other modality" m (the paper's fourth input beside the image,
//! the commands and the joints): the joint torques and grip force of the three simulated
//! tasks, the wrist wrench of the force-guided insertion, or both side by side.

use std::fmt;
use std::str::FromStr;

/// Values of the joint torques and grip force.
pub const TORQUE_DOF: usize = 8;

/// The source of the model's other modality m.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Modality {
    /// The 7 joint torques (N·m) and the grip force (N): 8 values.
    Torques,
    /// The wrist force/torque sensor's wrench (N, N·m, hand frame): 6 values.
    Wrench,
    /// The torques, then the wrench: 14 values.
    TorquesAndWrench,
}

impl Modality {
    /// Every modality, in the order of [`Self::name`]'s list.
    pub const ALL: [Self; 3] = [Self::Torques, Self::Wrench, Self::TorquesAndWrench];

    /// Its name in configurations and checkpoints: `torques`, `wrench`, `torques+wrench`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Torques => "torques",
            Self::Wrench => "wrench",
            Self::TorquesAndWrench => "torques+wrench",
        }
    }

    /// Values per step.
    pub fn width(self) -> usize {
        let wrench = dpl_robots::wrist::WRENCH_DOF;
        match self {
            Self::Torques => TORQUE_DOF,
            Self::Wrench => wrench,
            Self::TorquesAndWrench => TORQUE_DOF + wrench,
        }
    }

    /// Whether it holds the torques, the wrench.
    fn parts(self) -> (bool, bool) {
        match self {
            Self::Torques => (true, false),
            Self::Wrench => (false, true),
            Self::TorquesAndWrench => (true, true),
        }
    }

    /// m for `steps` rows of `torques` ([`TORQUE_DOF`] each) and `wrench`
    /// ([`dpl_robots::wrist::WRENCH_DOF`] each): `steps` rows of [`Self::width`] values,
    /// torques first. `None` when either array is shorter than `steps` rows it is needed
    /// for.
    pub fn rows(self, torques: &[f32], wrench: &[f32], steps: usize) -> Option<Vec<f32>> {
        let wd = dpl_robots::wrist::WRENCH_DOF;
        let (t, w) = self.parts();
        if (t && torques.len() < steps * TORQUE_DOF) || (w && wrench.len() < steps * wd) {
            return None;
        }
        let mut out = Vec::with_capacity(steps * self.width());
        for s in 0..steps {
            if t {
                out.extend_from_slice(&torques[s * TORQUE_DOF..][..TORQUE_DOF]);
            }
            if w {
                out.extend_from_slice(&wrench[s * wd..][..wd]);
            }
        }
        Some(out)
    }
}

impl fmt::Display for Modality {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is not a [`Modality`]'s.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown modality `{0}`; the modalities are: torques, wrench, torques+wrench")]
pub struct UnknownModality(pub String);

impl FromStr for Modality {
    type Err = UnknownModality;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == s.trim())
            .ok_or_else(|| UnknownModality(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_names_list_the_modalities() {
        for m in Modality::ALL {
            assert_eq!(m.name().parse::<Modality>(), Ok(m));
        }
        let err = "force".parse::<Modality>().unwrap_err().to_string();
        assert!(
            err.contains("`force`") && err.contains("torques+wrench"),
            "{err}"
        );
    }

    #[test]
    fn rows_put_the_torques_before_the_wrench_step_by_step() {
        let torques: Vec<f32> = (0..16).map(|i| i as f32).collect(); // 2 steps
        let wrench: Vec<f32> = (0..12).map(|i| 100.0 + i as f32).collect();
        let both = Modality::TorquesAndWrench
            .rows(&torques, &wrench, 2)
            .unwrap();
        assert_eq!(both.len(), 28);
        assert_eq!(&both[..8], &torques[..8]);
        assert_eq!(&both[8..14], &wrench[..6]);
        assert_eq!(&both[14..22], &torques[8..]);
        assert_eq!(&both[22..], &wrench[6..]);
        assert_eq!(Modality::Wrench.rows(&[], &wrench, 2).unwrap(), wrench);
        assert_eq!(Modality::Torques.rows(&torques, &[], 2).unwrap(), torques);
        assert_eq!(Modality::Wrench.rows(&torques, &wrench[..6], 2), None);
    }
}
