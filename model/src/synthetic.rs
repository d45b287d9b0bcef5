//! Synthetic sequences for tests and benchmarks: a bright square blob moving across the
//! image and joints following sinusoids.

use crate::model::SequenceBatch;
use burn::prelude::*;

/// `b` sequences of `t` steps of `size` × `size` images: a bright blob moving across the
/// image, joints following sinusoids (commands, joints and torques share them).
pub fn moving_blob_batch(device: &Device, b: usize, t: usize, size: usize) -> SequenceBatch {
    let mut img = vec![0.1f32; b * t * 3 * size * size];
    let mut joints = vec![0.0f32; b * t * 8];
    for i in 0..b {
        for s in 0..t {
            let cx = (2 + s * (size - 4) / t.max(1)) as isize;
            let cy = (size / 2) as isize + i as isize;
            for c in 0..3 {
                for y in 0..size as isize {
                    for x in 0..size as isize {
                        if (x - cx).abs() <= 2 && (y - cy).abs() <= 2 {
                            img[(((i * t + s) * 3 + c) * size + y as usize) * size + x as usize] =
                                0.9;
                        }
                    }
                }
            }
            for d in 0..8 {
                joints[(i * t + s) * 8 + d] =
                    0.5 + 0.3 * ((s as f32) * 0.4 + d as f32 + i as f32).sin();
            }
        }
    }
    let images = Tensor::<1>::from_floats(img.as_slice(), device).reshape([b, t, 3, size, size]);
    let j = Tensor::<1>::from_floats(joints.as_slice(), device).reshape([b, t, 8]);
    SequenceBatch {
        images,
        commands: j.clone(),
        joints: j.clone(),
        torques: j,
        lengths: vec![t; b],
    }
}
