//! Where the time of one training step goes: each image layer's forward and backward,
//! the spatial soft argmax, the heatmaps, the recurrent part, the loss, Adam, and the
//! mini-batch assembly — each timed on its own at the sizes of a real step, and the whole
//! step for comparison. `dpl bench train --breakdown` prints it; `docs/performance.md`
//! publishes it.

use crate::TrainConfig;
use crate::attention::{InverseSpatialSoftmaxConfig, LEAKY_SLOPE, SpatialSoftmaxConfig};
use crate::attention::{fast_conv, fast_deconv};
use crate::data::{NoiseConfig, rng};
use crate::fastconv::{Kernels, fast_path_applies};
use crate::loss::LossWeightsConfig;
use crate::model::{DplConfig, SequenceBatch};
use crate::recurrent::Variant;
use crate::synthetic::moving_blob_sequences;
use crate::train::{init_model, optimizer};
use burn::nn::conv::{Conv2d, Conv2dConfig, ConvTranspose2d, ConvTranspose2dConfig};
use burn::optim::GradientsParams;
use burn::prelude::*;
use burn::tensor::activation::leaky_relu;
use std::time::Instant;

/// What to profile.
#[derive(Debug, Clone)]
pub struct ProfileConfig {
    /// Recurrent part.
    pub variant: Variant,
    /// Image-layer implementation.
    pub kernels: Kernels,
    /// Sequences per batch.
    pub batch: usize,
    /// Steps per sequence.
    pub steps: usize,
    /// Timed repetitions of each part (after one warm-up).
    pub iterations: usize,
    /// Attention points K.
    pub points: usize,
    /// Image side.
    pub image_size: usize,
}

/// One part's mean time per training batch.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileRow {
    /// Part of the step.
    pub part: String,
    /// How many times the model runs it per step (the two encoder routes: 2).
    pub count: usize,
    /// Forward time, ms.
    pub forward_ms: f64,
    /// Backward time, ms ((forward + backward) − forward; 0 where there is none).
    pub backward_ms: f64,
}

fn sync(device: &Device) {
    // Eager CPU backends are synchronous; GPU backends queue work.
    let _ = device.sync();
}

/// Mean ms of `f` over `iterations` runs after one warm-up.
fn time<T>(iterations: usize, device: &Device, mut f: impl FnMut() -> T) -> f64 {
    drop(f());
    sync(device);
    let start = Instant::now();
    for _ in 0..iterations {
        drop(f());
    }
    sync(device);
    start.elapsed().as_secs_f64() * 1e3 / iterations.max(1) as f64
}

/// A deterministic tensor in [−0.5, 0.5).
fn filler<const D: usize>(shape: [usize; D], device: &Device) -> Tensor<D> {
    let n: usize = shape.iter().product();
    let v: Vec<f32> = (0..n)
        .map(|i| ((i.wrapping_mul(2_654_435_761)) % 1000) as f32 / 1000.0 - 0.5)
        .collect();
    Tensor::<1>::from_floats(v.as_slice(), device).reshape(shape)
}

/// Forward time of `infer` (the layer without autodiff, on the inner device) and the
/// backward time: forward + backward of `Σ train(x) ⊙ r` with autodiff, minus the forward.
/// (A forward with autodiff and no backward would leave its graph to the next backward,
/// which would then be charged for it.)
fn layer_times<const D: usize, const E: usize>(
    iterations: usize,
    device: &Device,
    x: &Tensor<D>,
    infer: impl Fn(Tensor<D>) -> Tensor<E>,
    train: impl Fn(Tensor<D>) -> Tensor<E>,
) -> (f64, f64) {
    let inner = x.clone().inner();
    let forward = time(iterations, device, || infer(inner.clone()));
    let r = filler(infer(inner.clone()).dims(), device);
    let both = time(iterations, device, || {
        (train(x.clone().require_grad()) * r.clone())
            .sum()
            .backward()
    });
    (forward, (both - forward).max(0.0))
}

/// [`layer_times`] of one image layer: the forward on a copy without autodiff, each timed
/// backward on freshly made parameters, as after an optimizer step.
fn image_layer_times<M: burn::module::Module>(
    iterations: usize,
    device: &Device,
    x: &Tensor<4>,
    make: impl Fn() -> M,
    run: impl Fn(&M, Tensor<4>) -> Tensor<4>,
) -> (f64, f64) {
    let infer = make().valid();
    layer_times(
        iterations,
        device,
        x,
        |x| run(&infer, x),
        |x| run(&make(), x),
    )
}

/// Profiles one training step of the configured model on `device` (an autodiff device).
pub fn profile_step(c: &ProfileConfig, device: &Device) -> Vec<ProfileRow> {
    let mut rows = Vec::new();
    image_layers(c, device, &mut rows);
    rows.push(recurrent_part(c, device));
    rows.extend(batch_and_step(c, device));
    rows
}

fn row(part: String, count: usize, (forward_ms, backward_ms): (f64, f64)) -> ProfileRow {
    ProfileRow {
        part,
        count,
        forward_ms,
        backward_ms,
    }
}

/// The image layers at their sizes in the model, the soft argmax and the heatmaps.
fn image_layers(c: &ProfileConfig, device: &Device, rows: &mut Vec<ProfileRow>) {
    let (n, it, k, s) = (c.batch * c.steps, c.iterations, c.points, c.image_size);
    let fast =
        c.kernels == Kernels::Fast && fast_path_applies(&Tensor::<4>::zeros([1, 1, 1, 1], device));
    let path = if fast { "fast" } else { "reference" };
    let enc = [(3, 16, s), (16, 32, s - 2), (32, k, s - 4)];
    for (i, &(ci, co, side)) in enc.iter().enumerate() {
        let config = Conv2dConfig::new([ci, co], [3, 3]);
        let x = filler([n, ci, side, side], device);
        let t = image_layer_times(
            it,
            device,
            &x,
            || config.init(device),
            |conv: &Conv2d, x| {
                if fast {
                    fast_conv(conv, x)
                } else {
                    leaky_relu(conv.forward(x), LEAKY_SLOPE)
                }
            },
        );
        let part = format!("encoder conv{} {ci}→{co} @{side}² ({path})", i + 1);
        rows.push(row(part, 2, t));
    }
    let f = s - 6;
    let softmax = SpatialSoftmaxConfig::new().init();
    let x = filler([n, k, f, f], device);
    let t = layer_times(
        it,
        device,
        &x,
        |x| softmax.forward(x),
        |x| softmax.forward(x),
    );
    rows.push(row(
        format!("spatial soft argmax [{n}, {k}, {f}, {f}]"),
        1,
        t,
    ));
    let heat = InverseSpatialSoftmaxConfig::new(f, f).init();
    let points = filler([n, k, 2], device).add_scalar(0.5);
    let features = filler([n, k, f, f], device);
    let t = layer_times(
        it,
        device,
        &points,
        |p| heat.forward(p) * features.clone().inner(),
        |p| heat.forward(p) * features.clone(),
    );
    rows.push(row("heatmaps × features".into(), 1, t));
    let dec = [(k, 32, f), (32, 16, f + 2), (16, 3, f + 4)];
    for (i, &(ci, co, side)) in dec.iter().enumerate() {
        let config = ConvTranspose2dConfig::new([ci, co], [3, 3]);
        let x = filler([n, ci, side, side], device);
        let t = image_layer_times(
            it,
            device,
            &x,
            || config.init(device),
            |conv: &ConvTranspose2d, x| {
                if fast {
                    fast_deconv(conv, x)
                } else {
                    leaky_relu(conv.forward(x), LEAKY_SLOPE)
                }
            },
        );
        let part = format!("decoder deconv{} {ci}→{co} @{side}² ({path})", i + 1);
        rows.push(row(part, 1, t));
    }
}

/// The recurrent part over the sequence (inputs of the real sizes).
fn recurrent_part(c: &ProfileConfig, device: &Device) -> ProfileRow {
    let it = c.iterations;
    let config = DplConfig::new(c.variant, c.points).with_image_size(c.image_size);
    let recurrent = config.recurrent().init(device);
    let dims = config.recurrent().modality_dims();
    let inputs: Vec<Tensor<3>> = dims
        .iter()
        .map(|&d| filler([c.batch, c.steps, d], device).add_scalar(0.5))
        .collect();
    let recurrent_v = recurrent.valid();
    let inputs_v: Vec<Tensor<3>> = inputs.iter().map(|t| t.clone().inner()).collect();
    let inner = device.clone().inner();
    let run =
        |recurrent: &crate::recurrent::RecurrentPart, inputs: &[Tensor<3>], device: &Device| {
            let mut state = recurrent.zero_state(c.batch, device);
            let mut total = Tensor::<1>::zeros([1], device);
            for t in 0..c.steps {
                let x: Vec<Tensor<2>> = inputs.iter().map(|i| crate::model::at(i, t)).collect();
                let (out, next) = recurrent.step(&x, &state);
                for o in out {
                    total = total + o.sum();
                }
                state = next;
            }
            total
        };
    let forward = time(it, device, || run(&recurrent_v, &inputs_v, &inner));
    let fresh = || config.recurrent().init(device);
    let init_ms = time(it, device, fresh);
    let both = time(it, device, || run(&fresh(), &inputs, device).backward()) - init_ms;
    let part = format!("recurrent part ({}) over {} steps", c.variant, c.steps);
    row(part, 1, (forward, (both - forward).max(0.0)))
}

/// The mini-batch assembly from raw sequences (u8 HWC images, noise on), and the whole
/// step: its loss forward, its backward with Adam, and all of it.
fn batch_and_step(c: &ProfileConfig, device: &Device) -> [ProfileRow; 3] {
    let it = c.iterations;
    let config = DplConfig::new(c.variant, c.points).with_image_size(c.image_size);
    let inner = device.clone().inner();
    let data = moving_blob_sequences(c.batch, c.steps, c.image_size);
    let norm = data.bounds().expect("synthetic bounds");
    let idx: Vec<usize> = (0..c.batch).collect();
    let noise = NoiseConfig::new();
    let mut r = rng(0, 0);
    let batch_ms = time(it, device, || {
        data.batch(&idx, &norm, Some((&noise, &mut r)), device)
            .expect("synthetic batch")
    });
    let mut model = init_model(&config, 0, device);
    model.set_kernels(c.kernels);
    let (inputs, targets): (SequenceBatch, SequenceBatch) = data
        .batch(&idx, &norm, None, device)
        .expect("synthetic batch");
    let weights = LossWeightsConfig::new().init();
    let (inputs_v, targets_v) = data
        .batch(&idx, &norm, None, &inner)
        .expect("synthetic batch");
    let forward = {
        let model_v = model.valid();
        time(it, device, || {
            model_v.sequence_loss(&inputs_v, &targets_v, &weights).total
        })
    };
    let mut optim = optimizer(&TrainConfig::new());
    let full = time(it, device, || {
        let loss = model.sequence_loss(&inputs, &targets, &weights).total;
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(1e-3, model.clone(), grads);
    });
    // The whole step's backward is not timed apart: timed on its own it came out slower
    // than the whole step (allocator and graph bookkeeping), so it is reported with Adam.
    [
        row(
            "mini-batch (u8 → normalised tensors, noise)".into(),
            1,
            (batch_ms, 0.0),
        ),
        row(
            "whole model: loss forward / backward + Adam".into(),
            1,
            (forward, (full - forward).max(0.0)),
        ),
        row("whole training step".into(), 1, (full, 0.0)),
    ]
}
