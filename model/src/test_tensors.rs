//! Test helpers shared by the fused operations' tests: fixed test tensors and an
//! elementwise comparison.

use burn::prelude::*;

/// A `[..]`-shaped tensor of fixed pseudo-random values in [−1, 1).
pub(crate) fn tensor<const D: usize>(shape: [usize; D], seed: u32, d: &Device) -> Tensor<D> {
    let n: usize = shape.iter().product();
    let v: Vec<f32> = (0..n)
        .map(|i| {
            let h = (i as u32).wrapping_mul(2_654_435_761).wrapping_add(seed) >> 8;
            (h % 2000) as f32 / 1000.0 - 1.0
        })
        .collect();
    Tensor::<1>::from_floats(v.as_slice(), d).reshape(shape)
}

/// A tensor's values (empty where there is none, e.g. a gradient never computed).
pub(crate) fn vec<const D: usize>(t: Option<Tensor<D>>) -> Vec<f32> {
    t.and_then(|t| t.into_data().try_to_vec::<f32>().ok())
        .unwrap_or_default()
}

/// `|a − b| ≤ tol · max |b|` elementwise, and the same length (not empty).
pub(crate) fn close(a: &[f32], b: &[f32], tol: f32, what: &str) {
    assert!(
        !b.is_empty() && a.len() == b.len(),
        "{what}: {} vs {}",
        a.len(),
        b.len()
    );
    let scale = b.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-12);
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= tol * scale,
            "{what}[{i}]: {x} vs {y} (scale {scale})"
        );
    }
}
