//! Generating the demonstration set of a task: the paper's 24 demonstrations (4 per
//! teaching position, 1 per validation position), each scripted from its own seed and
//! checked for success.

use crate::dataset::Demo;
use crate::{DemoOptions, Placement, Task, TaskError, run_demo};
use dpl_sim::render::Renderer;

/// Demonstrations retried with a fresh seed before giving up on a placement.
pub const RETRIES: u64 = 3;

/// The placements of `num` demonstrations: rounds over the teaching positions, the first
/// round also over the validation positions, so the paper's 24 are 4 × 5 teaching + 4
/// validation and any `num` >= 9 holds both splits.
pub fn demo_placements(task: &dyn Task, num: usize) -> Result<Vec<Placement>, TaskError> {
    let set = task.placements()?;
    let mut out = Vec::with_capacity(num);
    let mut round = 0;
    while out.len() < num {
        out.extend(set.teaching());
        if round == 0 {
            out.extend(set.validation());
        }
        round += 1;
    }
    out.truncate(num);
    Ok(out)
}

/// The seed of demonstration `index` (attempt `attempt`) of a run seeded with `seed`.
pub fn demo_seed(seed: u64, index: usize, attempt: u64) -> u64 {
    // SplitMix64 of the combined value: nearby indices get unrelated seeds.
    let mut z = seed
        .wrapping_add((index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15))
        .wrapping_add(attempt.wrapping_mul(0xD1B5_4A32_D192_ED03));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Records `num` successful demonstrations of `task` with images from `renderer`.
/// `progress(i)` is called after each demonstration.
pub fn generate(
    task: &dyn Task,
    num: usize,
    seed: u64,
    renderer: &mut Renderer,
    image_size: u32,
    mut progress: impl FnMut(usize),
) -> Result<Vec<Demo>, TaskError> {
    let placements = demo_placements(task, num)?;
    let mut demos = Vec::with_capacity(num);
    for (i, placement) in placements.iter().enumerate() {
        let mut last = None;
        for attempt in 0..=RETRIES {
            let s = demo_seed(seed, i, attempt);
            let options = DemoOptions {
                renderer: Some(&mut *renderer),
                image_size,
                ..DemoOptions::default()
            };
            let (outcome, recording, _) = run_demo(task, placement, s, options)?;
            if outcome.success {
                demos.push(Demo {
                    placement: *placement,
                    seed: s,
                    success: true,
                    recording,
                });
                last = None;
                break;
            }
            last = Some(outcome);
        }
        if let Some(outcome) = last {
            return Err(TaskError::DemoFailed {
                task: task.name(),
                index: i,
                attempts: RETRIES + 1,
                reason: outcome.failure.map(|f| f.to_string()).unwrap_or_default(),
                progress: outcome.progress,
            });
        }
        progress(i + 1);
    }
    Ok(demos)
}
