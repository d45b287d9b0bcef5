//! The evaluation protocol of `dpl reproduce`: three disjoint families of placement seeds,
//! so that no reported number comes from placements anybody looked at while choosing a
//! setting (docs/evaluation.md).
//!
//! | family | seeds | for |
//! |---|---|---|
//! | selection | 500 + k | choosing a run's checkpoint by closed-loop trials |
//! | test | 20,000 + k | the numbers `report.md` reports, nothing else |
//! | development | every other seed (`dpl eval`'s default 0, 1000 + k, …) | anything looked at while choosing settings |
//!
//! k is the training seed (at most [`MAX_SEEDS`]).

use serde::{Deserialize, Serialize};

/// The protocol's version, recorded in an output directory's stamp: a directory begun under
/// another protocol is refused rather than mixed. Version 1 (until session 9) evaluated at
/// 1000 + k, the placements the quick profile had been tuned on; version 2 made those
/// development placements and moved the test family.
pub const PROTOCOL_VERSION: u32 = 2;

/// The most training seeds a reproduction may have (the selection family's width).
pub const MAX_SEEDS: usize = 500;

/// A family of placement seeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Family {
    /// Anything looked at while choosing settings.
    Development,
    /// Checkpoint selection.
    Selection,
    /// Reported numbers only.
    Test,
}

const SELECTION_BASE: u64 = 500;
const TEST_BASE: u64 = 20_000;

impl Family {
    /// The placement seed of training seed `k` (< [`MAX_SEEDS`]) in this family. For
    /// development, the first seed of the 1000 + k block earlier protocols evaluated at.
    pub fn seed(self, k: usize) -> u64 {
        let k = k.min(MAX_SEEDS - 1) as u64;
        match self {
            Self::Selection => SELECTION_BASE + k,
            Self::Test => TEST_BASE + k,
            Self::Development => 1000 + k,
        }
    }

    /// The family a placement seed belongs to.
    pub fn of(seed: u64) -> Self {
        let width = MAX_SEEDS as u64;
        if (SELECTION_BASE..SELECTION_BASE + width).contains(&seed) {
            Self::Selection
        } else if (TEST_BASE..TEST_BASE + width).contains(&seed) {
            Self::Test
        } else {
            Self::Development
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeSet;

    #[test]
    fn the_families_never_overlap_for_any_seed_count() {
        for seeds in [1, 3, 10, MAX_SEEDS] {
            let family = |f: Family| -> BTreeSet<u64> { (0..seeds).map(|k| f.seed(k)).collect() };
            let (dev, sel, test) = (
                family(Family::Development),
                family(Family::Selection),
                family(Family::Test),
            );
            assert!(dev.is_disjoint(&sel) && dev.is_disjoint(&test) && sel.is_disjoint(&test));
            for (f, set) in [
                (Family::Development, &dev),
                (Family::Selection, &sel),
                (Family::Test, &test),
            ] {
                assert_eq!(set.len(), seeds, "{f:?}: one seed per training seed");
                assert!(set.iter().all(|&s| Family::of(s) == f), "{f:?}");
            }
        }
        // `dpl eval`'s default seed is a development seed.
        assert_eq!(Family::of(0), Family::Development);
    }

    #[test]
    fn no_placement_of_one_family_recurs_in_another_for_any_task() {
        for task in dpl_tasks::tasks() {
            let set = task.placements().unwrap();
            let draw = |f: Family, k: usize| -> Vec<[u64; 2]> {
                set.evaluation(36, f.seed(k), 1.0)
                    .iter()
                    .map(|p| [p.dx.to_bits(), p.dy.to_bits()])
                    .collect()
            };
            let mut seen = BTreeSet::new();
            for k in 0..3 {
                for f in [Family::Development, Family::Selection, Family::Test] {
                    for p in draw(f, k) {
                        assert!(seen.insert(p), "{}: a placement recurs", task.name());
                    }
                }
            }
        }
    }
}
