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

/// `n` raw sequences of `t` steps (images `size` × `size`, u8 HWC): a bright blob moving
/// across a dark image, commands/joints/torques following sinusoids in raw units (radians,
/// N·m), lengths from `t − n + 1` to `t` so that padding is exercised.
pub fn moving_blob_sequences(n: usize, t: usize, size: usize) -> crate::data::Sequences {
    moving_blob_sequences_with(n, t, size, 8)
}

/// [`moving_blob_sequences`] with an other modality `m` values wide (8 there; e.g. 6 for a
/// wrench), following the same kind of sinusoids.
pub fn moving_blob_sequences_with(
    n: usize,
    t: usize,
    size: usize,
    m: usize,
) -> crate::data::Sequences {
    let d = 8;
    let mut images = vec![20u8; n * t * size * size * 3];
    let mut commands = vec![0.0f32; n * t * d];
    let mut joints = vec![0.0f32; n * t * d];
    let mut torques = vec![0.0f32; n * t * m];
    let lengths: Vec<usize> = (0..n).map(|i| t - i.min(t - 1)).collect();
    for i in 0..n {
        for s in 0..lengths[i] {
            let phase = s as f32 / t as f32;
            let cx = 2 + ((size - 5) as f32 * phase) as usize;
            let cy = 2 + (i * 3) % (size - 4);
            for y in cy.saturating_sub(2)..(cy + 3).min(size) {
                for x in cx.saturating_sub(2)..(cx + 3).min(size) {
                    let p = (((i * t + s) * size + y) * size + x) * 3;
                    images[p..p + 3].copy_from_slice(&[230, 200, 40]);
                }
            }
            let wave =
                |j: usize| (std::f32::consts::TAU * phase + j as f32 * 0.7 + i as f32 * 0.3).sin();
            for j in 0..d {
                commands[(i * t + s) * d + j] = 0.8 * wave(j);
                joints[(i * t + s) * d + j] = 0.8 * wave(j) - 0.02;
            }
            for j in 0..m {
                torques[(i * t + s) * m + j] = 5.0 * wave(j) + j as f32;
            }
        }
    }
    crate::data::Sequences::new(crate::data::SequenceArrays {
        image_size: size,
        joint_dim: d,
        other_dim: m,
        steps: t,
        images,
        commands,
        joints,
        torques,
        lengths,
    })
    .expect("synthetic sequences are consistent")
}
