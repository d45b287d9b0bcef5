//! The fast path of the attention layers: the spatial soft argmax and the decoder's
//! heatmaps × features, each one differentiable burn operation whose forward and backward
//! run host loops on burn-flex buffers (f32).
//!
//! burn's composition of these layers ([`SpatialSoftmax`](crate::attention::SpatialSoftmax),
//! [`InverseSpatialSoftmax`](crate::attention::InverseSpatialSoftmax) times the features)
//! makes ten to twenty passes over `[b, k, h, w]` tensors forward and back: ~12 % of a
//! Table-I training step. Here each map is one task that stays in cache: the soft argmax
//! runs three loops over it forward (max; exp and sum; normalisation and moments) and
//! recomputes them in its backward before two more (no probabilities kept between the
//! two), and the heatmap is separable, `exp(−(gx − x)²/s) · exp(−(gy − y)²/s)`, so it
//! needs `h + w` exponentials per map instead of `h · w`. The results agree
//! with burn's composition to float precision (tested); they are not the same bits. Other
//! backends and [`Kernels::Reference`](crate::fastconv::Kernels::Reference) use burn's
//! composition.

use crate::fastconv::{dims, tensor, values};
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Dispatch, Flex, backend_extension};
use burn::prelude::*;
use rayon::prelude::*;

/// Floor of the soft argmax's exponent (as in [`crate::attention`]).
const LOGIT_FLOOR: f32 = 70.0;

/// The backend extension: the two fused layers.
#[backend_extension(Flex, Autodiff)]
pub trait AttentionOps: burn::backend::Backend {
    /// Spatial soft argmax at `temperature`: `[b, k, h, w]` → `[b, k, 2]` (x, y in [0, 1]).
    fn soft_argmax(features: FloatTensor<Self>, temperature: f32) -> FloatTensor<Self>;
    /// Gaussian heatmaps of spread `size` at `points` `[b, k, 2]` times `features` `[b, k,
    /// h, w]` → `[b, k, h, w]`.
    fn heatmap_features(
        points: FloatTensor<Self>,
        features: FloatTensor<Self>,
        size: f32,
    ) -> FloatTensor<Self>;
}

/// The backward halves, on concrete backends only.
pub trait AttentionBackward: burn::backend::Backend {
    /// The features' gradient from the features, the point gradient `[b, k, 2]`.
    fn soft_argmax_backward(
        features: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        temperature: f32,
    ) -> FloatTensor<Self>;
    /// `(dpoints, dfeatures)` from the points, the features and the output gradient.
    fn heatmap_features_backward(
        points: FloatTensor<Self>,
        features: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        size: f32,
    ) -> (FloatTensor<Self>, FloatTensor<Self>);
}

/// `i / (n − 1)` for `i` in `0..n` (0 where n is 1), burn's `linspace` of the layers.
fn grid(n: usize) -> Vec<f32> {
    let step = if n > 1 { 1.0 / (n - 1) as f32 } else { 0.0 };
    (0..n).map(|i| i as f32 * step).collect()
}

/// One map's softmax probabilities into `p` (the exponent floored at −70, as burn's
/// composition), its expected coordinates `(x, y)` and the largest logit.
fn softmax_moments(x: &[f32], (h, w): (usize, usize), t: f32, p: &mut [f32]) -> ([f32; 2], f32) {
    let max = x.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v / t));
    let mut sum = 0.0f32;
    for (p, &v) in p.iter_mut().zip(x) {
        *p = (v / t - max).max(-LOGIT_FLOOR).exp();
        sum += *p;
    }
    let (gx, gy) = (grid(w), grid(h));
    let (mut mx, mut my) = (0.0f32, 0.0f32);
    for (i, row) in p.chunks_mut(w).enumerate() {
        let mut row_sum = 0.0f32;
        for (p, g) in row.iter_mut().zip(&gx) {
            *p /= sum;
            mx += *p * g;
            row_sum += *p;
        }
        my += row_sum * gy[i];
    }
    ([mx, my], max)
}

/// Host forward of the soft argmax over `maps` maps of `h × w`: the points `[maps, 2]`.
pub fn soft_argmax(x: &[f32], (maps, h, w): (usize, usize, usize), t: f32) -> Vec<f32> {
    let mut points = vec![0.0f32; maps * 2];
    points
        .par_chunks_mut(2)
        .zip(x.par_chunks(h * w))
        .for_each_init(Vec::new, |p, (pt, x)| {
            p.resize(h * w, 0.0);
            pt.copy_from_slice(&softmax_moments(x, (h, w), t, p).0);
        });
    points
}

/// Host backward of [`soft_argmax`]: the maps' gradient from the point gradient `[maps, 2]`.
/// Pixels below the exponent's floor get none (the floor is constant there).
pub fn soft_argmax_backward(
    x: &[f32],
    grad: &[f32],
    (maps, h, w): (usize, usize, usize),
    t: f32,
) -> Vec<f32> {
    let mut dx = vec![0.0f32; maps * h * w];
    dx.par_chunks_mut(h * w)
        .zip(x.par_chunks(h * w))
        .zip(grad.par_chunks(2))
        .for_each(|((dx, x), g)| {
            // dx holds the probabilities first.
            let (_, max) = softmax_moments(x, (h, w), t, dx);
            let (gx, gy) = (grid(w), grid(h));
            let dp = |i: usize, j: usize| gx[j] * g[0] + gy[i] * g[1];
            let mut mean = 0.0f32;
            for (i, row) in dx.chunks(w).enumerate() {
                for (j, p) in row.iter().enumerate() {
                    mean += p * dp(i, j);
                }
            }
            for (i, (row, xrow)) in dx.chunks_mut(w).zip(x.chunks(w)).enumerate() {
                for (j, (d, &v)) in row.iter_mut().zip(xrow).enumerate() {
                    let live = v / t - max >= -LOGIT_FLOOR;
                    *d = if live {
                        *d * (dp(i, j) - mean) / t
                    } else {
                        0.0
                    };
                }
            }
        });
    dx
}

/// The separable heatmap of one point: `(ex[w], ey[h])` with `H[i, j] = ey[i] · ex[j]`.
fn heatmap_factors(pt: &[f32], (h, w): (usize, usize), size: f32) -> (Vec<f32>, Vec<f32>) {
    let factor = |g: &[f32], c: f32| -> Vec<f32> {
        g.iter()
            .map(|&v| (-(v - c) * (v - c) / size).exp())
            .collect()
    };
    (factor(&grid(w), pt[0]), factor(&grid(h), pt[1]))
}

/// Host forward of heatmaps × features: `[maps, h, w]`.
pub fn heatmap_features(
    points: &[f32],
    features: &[f32],
    (maps, h, w): (usize, usize, usize),
    size: f32,
) -> Vec<f32> {
    let mut y = vec![0.0f32; maps * h * w];
    y.par_chunks_mut(h * w)
        .zip(features.par_chunks(h * w))
        .zip(points.par_chunks(2))
        .for_each(|((y, f), pt)| {
            let (ex, ey) = heatmap_factors(pt, (h, w), size);
            for ((yrow, frow), e) in y.chunks_mut(w).zip(f.chunks(w)).zip(&ey) {
                for ((y, f), x) in yrow.iter_mut().zip(frow).zip(&ex) {
                    *y = f * (e * x);
                }
            }
        });
    y
}

/// Host backward of [`heatmap_features`]: `(dpoints [maps, 2], dfeatures [maps, h, w])`.
pub fn heatmap_features_backward(
    points: &[f32],
    features: &[f32],
    grad: &[f32],
    (maps, h, w): (usize, usize, usize),
    size: f32,
) -> (Vec<f32>, Vec<f32>) {
    let mut dpoints = vec![0.0f32; maps * 2];
    let mut dfeatures = vec![0.0f32; maps * h * w];
    let (gx, gy) = (grid(w), grid(h));
    dfeatures
        .par_chunks_mut(h * w)
        .zip(dpoints.par_chunks_mut(2))
        .zip(features.par_chunks(h * w))
        .zip(grad.par_chunks(h * w))
        .zip(points.par_chunks(2))
        .for_each(|((((df, dpt), f), g), pt)| {
            let (ex, ey) = heatmap_factors(pt, (h, w), size);
            let (mut sx, mut sy) = (0.0f32, 0.0f32);
            for (i, ((dfrow, frow), grow)) in df
                .chunks_mut(w)
                .zip(f.chunks(w))
                .zip(g.chunks(w))
                .enumerate()
            {
                let mut row = 0.0f32;
                for j in 0..w {
                    let heat = ey[i] * ex[j];
                    dfrow[j] = grow[j] * heat;
                    let dh = grow[j] * frow[j] * heat;
                    sx += dh * (gx[j] - pt[0]);
                    row += dh;
                }
                sy += row * (gy[i] - pt[1]);
            }
            dpt[0] = 2.0 * sx / size;
            dpt[1] = 2.0 * sy / size;
        });
    (dpoints, dfeatures)
}

/// `(b · k, h, w)` of a `[b, k, h, w]` shape.
fn maps_of(d: &[usize]) -> (usize, usize, usize) {
    (d[0] * d[1], d[2], d[3])
}

impl AttentionOps for Flex {
    fn soft_argmax(features: FlexTensor, temperature: f32) -> FlexTensor {
        let d = dims(&features);
        let points = soft_argmax(&values(&features), maps_of(&d), temperature);
        tensor(points, vec![d[0], d[1], 2])
    }

    fn heatmap_features(points: FlexTensor, features: FlexTensor, size: f32) -> FlexTensor {
        let d = dims(&features);
        let y = heatmap_features(&values(&points), &values(&features), maps_of(&d), size);
        tensor(y, d)
    }
}

impl AttentionBackward for Flex {
    fn soft_argmax_backward(
        features: FlexTensor,
        grad: FlexTensor,
        temperature: f32,
    ) -> FlexTensor {
        let d = dims(&features);
        let dx = soft_argmax_backward(&values(&features), &values(&grad), maps_of(&d), temperature);
        tensor(dx, d)
    }

    fn heatmap_features_backward(
        points: FlexTensor,
        features: FlexTensor,
        grad: FlexTensor,
        size: f32,
    ) -> (FlexTensor, FlexTensor) {
        let (pd, d) = (dims(&points), dims(&features));
        let (dp, df) = heatmap_features_backward(
            &values(&points),
            &values(&features),
            &values(&grad),
            maps_of(&d),
            size,
        );
        (tensor(dp, pd), tensor(df, d))
    }
}

#[derive(Debug)]
struct SoftArgmaxStep;

impl<B: AttentionBackward> Backward<B, 1> for SoftArgmaxStep {
    /// Features, temperature.
    type State = (FloatTensor<B>, f32);

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node] = ops.parents;
        let grad = grads.consume::<B>(&ops.node);
        let (features, temperature) = ops.state;
        if let Some(node) = node {
            grads.register::<B>(
                node.id,
                B::soft_argmax_backward(features, grad, temperature),
            );
        }
    }
}

#[derive(Debug)]
struct HeatmapStep;

impl<B: AttentionBackward> Backward<B, 2> for HeatmapStep {
    /// Points, features, heatmap size.
    type State = (FloatTensor<B>, FloatTensor<B>, f32);

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_points, node_features] = ops.parents;
        let grad = grads.consume::<B>(&ops.node);
        let (points, features, size) = ops.state;
        let (dp, df) = B::heatmap_features_backward(points, features, grad, size);
        if let Some(node) = node_points {
            grads.register::<B>(node.id, dp);
        }
        if let Some(node) = node_features {
            grads.register::<B>(node.id, df);
        }
    }
}

impl<B: AttentionOps + AttentionBackward, C: CheckpointStrategy> AttentionOps for Autodiff<B, C> {
    fn soft_argmax(features: FloatTensor<Self>, temperature: f32) -> FloatTensor<Self> {
        let nodes = [features.node()];
        let features = features.into_primitive();
        match SoftArgmaxStep
            .prepare::<C>(nodes)
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let y = B::soft_argmax(features.clone(), temperature);
                prep.finish((features, temperature), y)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::soft_argmax(features, temperature)),
        }
    }

    fn heatmap_features(
        points: FloatTensor<Self>,
        features: FloatTensor<Self>,
        size: f32,
    ) -> FloatTensor<Self> {
        let nodes = [points.node(), features.node()];
        let (points, features) = (points.into_primitive(), features.into_primitive());
        match HeatmapStep.prepare::<C>(nodes).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let y = B::heatmap_features(points.clone(), features.clone(), size);
                prep.finish((points, features, size), y)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::heatmap_features(points, features, size)),
        }
    }
}

/// The fused soft argmax on burn tensors (call only where
/// [`fast_path_applies`](crate::fastconv::fast_path_applies)): `[b, k, h, w]` → `[b, k, 2]`.
pub fn fused_soft_argmax(features: Tensor<4>, temperature: f64) -> Tensor<3> {
    Tensor::from_dispatch(<Dispatch as AttentionOps>::soft_argmax(
        features.into_dispatch(),
        temperature as f32,
    ))
}

/// The fused heatmaps × features on burn tensors (fast path only): points `[b, k, 2]`,
/// features `[b, k, h, w]` → `[b, k, h, w]`.
pub fn fused_heatmap_features(points: Tensor<3>, features: Tensor<4>, size: f64) -> Tensor<4> {
    Tensor::from_dispatch(<Dispatch as AttentionOps>::heatmap_features(
        points.into_dispatch(),
        features.into_dispatch(),
        size as f32,
    ))
}

#[cfg(test)]
mod tests {
    use crate::attention::{InverseSpatialSoftmaxConfig, SpatialSoftmaxConfig};
    use crate::fastattention::fused_heatmap_features;
    use crate::fastconv::Kernels;
    use crate::test_tensors::{close, tensor, vec};
    use burn::prelude::*;

    /// The fused soft argmax against burn's composition, forward and gradient, at a soft
    /// temperature and at Table I's (where most pixels sit below the exponent's floor).
    #[test]
    fn soft_argmax_matches_the_composition() {
        let d = Device::flex().autodiff();
        let (b, k, h, w) = (2, 3, 9, 13);
        for (temperature, scale) in [(0.5, 1.0), (1e-4, 0.01)] {
            let maps = tensor([b, k, h, w], 1, &d).mul_scalar(scale);
            let r = tensor([b, k, 2], 2, &d);
            let run = |kernels: Kernels| {
                let x = maps.clone().require_grad();
                let mut layer = SpatialSoftmaxConfig::new()
                    .with_temperature(temperature)
                    .init();
                layer.set_kernels(kernels);
                let points = layer.forward(x.clone());
                let grads = (points.clone() * r.clone()).sum().backward();
                (vec(Some(points.inner())), vec(x.grad(&grads)))
            };
            let (fast, dfast) = run(Kernels::Fast);
            let (reference, dref) = run(Kernels::Reference);
            close(&fast, &reference, 1e-5, "points");
            close(&dfast, &dref, 1e-4, "dmaps");
        }
    }

    /// The fused heatmaps × features against burn's composition, forward and both
    /// gradients.
    #[test]
    fn heatmap_features_match_the_composition() {
        let d = Device::flex().autodiff();
        let (b, k, h, w) = (2, 3, 11, 7);
        let points = tensor([b, k, 2], 3, &d).mul_scalar(0.5).add_scalar(0.5);
        let features = tensor([b, k, h, w], 4, &d);
        let r = tensor([b, k, h, w], 5, &d);
        let run = |fast: bool| {
            let p = points.clone().require_grad();
            let f = features.clone().require_grad();
            let y = if fast {
                fused_heatmap_features(p.clone(), f.clone(), 0.1)
            } else {
                InverseSpatialSoftmaxConfig::new(h, w)
                    .with_heatmap_size(0.1)
                    .init()
                    .forward(p.clone())
                    * f.clone()
            };
            let grads = (y.clone() * r.clone()).sum().backward();
            (
                vec(Some(y.inner())),
                vec(p.grad(&grads)),
                vec(f.grad(&grads)),
            )
        };
        let (y, dp, df) = run(true);
        let (ye, dpe, dfe) = run(false);
        close(&y, &ye, 1e-5, "y");
        close(&dp, &dpe, 1e-4, "dpoints");
        close(&df, &dfe, 1e-5, "dfeatures");
    }
}
