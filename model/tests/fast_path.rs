//! The fast image layers against burn's reference layers: forward values, input and
//! parameter gradients (Table-I sizes), and whole training runs.
#![allow(clippy::unwrap_used)]

use dpl_model::Kernels;
use dpl_model::attention::{ConvStackConfig, ImageDecoderConfig};
use dpl_model::burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use dpl_model::burn::prelude::*;
use dpl_model::burn::tensor::Gradients;
use dpl_model::data::NoiseConfig;
use dpl_model::synthetic::moving_blob_sequences;
use dpl_model::{DplConfig, TrainConfig, Trainer, Variant};

/// Largest |a − b| relative to the largest |b| (1 when b is all zero).
fn rel_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-12);
    a.iter()
        .zip(b)
        .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

fn vec4(t: Tensor<4>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

/// A deterministic input in [0, 1].
fn input(shape: [usize; 4], seed: usize, device: &Device) -> Tensor<4> {
    let n: usize = shape.iter().product();
    let v: Vec<f32> = (0..n)
        .map(|i| (((i + seed) * 2_654_435_761) % 1000) as f32 / 1000.0)
        .collect();
    Tensor::<1>::from_floats(v.as_slice(), device).reshape(shape)
}

struct ParamGrads<'a> {
    grads: &'a Gradients,
    out: Vec<Vec<f32>>,
}

impl ModuleVisitor for ParamGrads<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let g = param
            .val()
            .grad(self.grads)
            .expect("every parameter has a gradient");
        self.out.push(g.into_data().try_to_vec::<f32>().unwrap());
    }
}

fn param_grads<M: Module>(m: &M, grads: &Gradients) -> Vec<Vec<f32>> {
    let mut v = ParamGrads {
        grads,
        out: Vec::new(),
    };
    m.visit(&mut v);
    v.out
}

/// Replaces every parameter by a deterministic pattern in ±√(6 / fans) (biases ±0.1), so
/// that a test's floats are the same in every run on a CPU family (burn's initialisers
/// draw from an unseeded generator).
struct Deterministic(usize);

impl ModuleMapper for Deterministic {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        self.0 += 1;
        let (id, tensor, mapper) = param.consume();
        let dims = tensor.dims();
        let bound = if D >= 2 {
            let fans = (dims[0] + dims[1]) * dims[2..].iter().product::<usize>();
            (6.0 / fans as f32).sqrt()
        } else {
            0.1
        };
        let n: usize = dims.iter().product();
        let values: Vec<f32> = (0..n)
            .map(|i| ((((i + 7 * self.0) * 2_654_435_761) % 1999) as f32 / 999.0 - 1.0) * bound)
            .collect();
        let tensor = Tensor::<1>::from_floats(values.as_slice(), &tensor.device())
            .reshape(dims)
            .set_require_grad(tensor.is_require_grad());
        Param::from_mapped_value(id, tensor, mapper)
    }
}

fn deterministic<M: Module>(m: M) -> M {
    m.map(&mut Deterministic(0))
}

/// `|dp_fast − dp_ref|` allowed for each point coordinate of the decoder. The decoder's
/// features enter only through `heatmap · features`, so for both paths
/// `dp = Σᵢ dfᵢ · fᵢ · 2 (gᵢ − p) / s` over the point's map (`g` the pixel's grid
/// coordinate, `s` the heatmap spread): the point gradient's difference is bounded by the
/// features gradients' difference (checked on its own) carried through those weights,
/// `Σᵢ |Δdfᵢ| · |fᵢ| · 2 |gᵢ − p| / s`, whatever the pattern of that difference. Where it
/// cancels (a sum of thousands of signed terms, far pixels weighted most) a max-relative
/// bound does not hold: a CI run on another machine, with burn's unseeded weights, saw the
/// points' gradients 2.5e-3 of their largest apart while the features' passed at 1e-4 (a
/// LeakyReLU input within rounding of zero taking the other slope on the other path would
/// do that; here, 50 random weight sets gave 3.2e-6 at most). Twice the carried bound plus
/// the forward's relative rounding is allowed (measured: the difference is 0.2 of the
/// carried bound at most).
fn point_grad_tolerance(
    points: &[f32],
    features: &[f32],
    (df_fast, df_ref): (&[f32], &[f32]),
    (side, spread): (usize, f32),
    dp_scale: f32,
) -> Vec<f32> {
    let grid = |i: usize| i as f32 / (side - 1) as f32;
    let plane = side * side;
    points
        .iter()
        .enumerate()
        .map(|(n, &p)| {
            let (map, axis) = (n / 2, n % 2);
            let carried: f32 = (0..plane)
                .map(|q| {
                    let i = map * plane + q;
                    let g = if axis == 0 {
                        grid(q % side)
                    } else {
                        grid(q / side)
                    };
                    (df_fast[i] - df_ref[i]).abs() * features[i].abs() * 2.0 * (g - p).abs()
                        / spread
                })
                .sum();
            2.0 * carried + FORWARD_TOL * dp_scale
        })
        .collect()
}

/// Forward: 1e-5 relative; gradients: 1e-4 relative (sums over thousands of pixels in a
/// different order).
const FORWARD_TOL: f32 = 1e-5;
const GRAD_TOL: f32 = 1e-4;

#[test]
fn encoder_matches_burn_layers_forward_and_backward() {
    let d = Device::flex().autodiff();
    let mut stack = deterministic(ConvStackConfig::new(8).init(&d));
    let x = input([3, 3, 64, 64], 1, &d);
    let r = input([3, 8, 58, 58], 2, &d).sub_scalar(0.5);
    let mut run = |k: Kernels| {
        stack.set_kernels(k);
        let x = x.clone().require_grad();
        let y = stack.forward(x.clone());
        let grads = (y.clone() * r.clone()).sum().backward();
        let dx = vec4(x.grad(&grads).unwrap());
        (vec4(y.inner()), dx, param_grads(&stack, &grads))
    };
    let (y_ref, dx_ref, p_ref) = run(Kernels::Reference);
    let (y_fast, dx_fast, p_fast) = run(Kernels::Fast);
    assert!(
        rel_diff(&y_fast, &y_ref) < FORWARD_TOL,
        "{}",
        rel_diff(&y_fast, &y_ref)
    );
    assert!(
        rel_diff(&dx_fast, &dx_ref) < GRAD_TOL,
        "dx {}",
        rel_diff(&dx_fast, &dx_ref)
    );
    assert_eq!(p_ref.len(), 6);
    for (i, (a, b)) in p_fast.iter().zip(&p_ref).enumerate() {
        assert!(
            rel_diff(a, b) < GRAD_TOL,
            "parameter {i}: {}",
            rel_diff(a, b)
        );
    }
}

#[test]
fn decoder_matches_burn_layers_forward_and_backward() {
    let d = Device::flex().autodiff();
    let config = ImageDecoderConfig::new(8);
    let mut dec = deterministic(config.init(&d));
    let points = Tensor::<1>::from_floats(
        [
            0.1f32, 0.2, 0.5, 0.5, 0.9, 0.3, 0.4, 0.8, 0.6, 0.1, 0.2, 0.7, 0.3, 0.3, 0.8, 0.9,
        ]
        .repeat(2)
        .as_slice(),
        &d,
    )
    .reshape([2, 8, 2]);
    let features = input([2, 8, 58, 58], 3, &d);
    let r = input([2, 3, 64, 64], 4, &d).sub_scalar(0.5);
    let mut run = |k: Kernels| {
        dec.set_kernels(k);
        let p = points.clone().require_grad();
        let f = features.clone().require_grad();
        let y = dec.forward(p.clone(), f.clone());
        let grads = (y.clone() * r.clone()).sum().backward();
        let dp: Vec<f32> = p.grad(&grads).unwrap().into_data().try_to_vec().unwrap();
        let df = vec4(f.grad(&grads).unwrap());
        (vec4(y.inner()), dp, df, param_grads(&dec, &grads))
    };
    let (y_ref, dp_ref, df_ref, p_ref) = run(Kernels::Reference);
    let (y_fast, dp_fast, df_fast, p_fast) = run(Kernels::Fast);
    assert!(
        rel_diff(&y_fast, &y_ref) < FORWARD_TOL,
        "{}",
        rel_diff(&y_fast, &y_ref)
    );
    assert!(
        rel_diff(&df_fast, &df_ref) < GRAD_TOL,
        "features {}",
        rel_diff(&df_fast, &df_ref)
    );
    let dp_scale = dp_ref.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let tolerance = point_grad_tolerance(
        &points
            .clone()
            .inner()
            .into_data()
            .try_to_vec::<f32>()
            .unwrap(),
        &vec4(features.clone().inner()),
        (&df_fast, &df_ref),
        (config.feature_size, config.heatmap_size as f32),
        dp_scale,
    );
    for (n, ((a, b), t)) in dp_fast.iter().zip(&dp_ref).zip(&tolerance).enumerate() {
        assert!(
            (a - b).abs() <= *t,
            "point coordinate {n}: {a} vs {b} (allowed {t})"
        );
    }
    assert_eq!(p_ref.len(), 6);
    for (i, (a, b)) in p_fast.iter().zip(&p_ref).enumerate() {
        assert!(
            rel_diff(a, b) < GRAD_TOL,
            "parameter {i}: {}",
            rel_diff(a, b)
        );
    }
}

/// Without autodiff (the rollout policy) the fast layers give the same images.
#[test]
fn inference_matches_without_autodiff() {
    let d = Device::flex();
    let mut stack = deterministic(ConvStackConfig::new(4).init(&d));
    let x = input([2, 3, 32, 32], 5, &d);
    stack.set_kernels(Kernels::Reference);
    let a = vec4(stack.forward(x.clone()));
    stack.set_kernels(Kernels::Fast);
    let b = vec4(stack.forward(x));
    assert!(rel_diff(&b, &a) < FORWARD_TOL);
}

/// The same seeded run with either path: the loss curves agree over 200 Adam steps, and
/// both learn. At the Table-I temperature (1e-4) the soft argmax is nearly a hard argmax:
/// float-level differences (another summation order) move a point by a pixel after a few
/// steps and the two runs part onto different, equally good trajectories. With a smooth
/// soft argmax (temperature 0.05) the runs stay close: within 1 % over the first 20 steps
/// and within 15 % at every epoch of 200 steps (measured: 11 % at most, late, where the
/// loss is small; the per-layer gradients agree to ~1e-6, tested above).
#[test]
fn loss_curves_of_both_paths_agree_over_200_steps() {
    let size = 16;
    let data = moving_blob_sequences(4, 8, size);
    let curve = |k: Kernels| {
        let config = TrainConfig::new()
            .with_epochs(100)
            .with_batch_size(2)
            .with_learning_rate(3e-3)
            .with_seed(3)
            .with_kernels(k)
            .with_noise(
                NoiseConfig::new()
                    .with_joint_noise(0.0)
                    .with_image_noise(0.0)
                    .with_brightness(0.0),
            );
        let model = DplConfig::new(Variant::SensoryUnion, 2)
            .with_image_size(size)
            .with_temperature(0.05);
        let mut t = Trainer::new(
            model,
            config,
            data.bounds().unwrap(),
            &Device::flex().autodiff(),
        )
        .unwrap();
        let mut losses = Vec::new();
        while !t.finished() {
            losses.push(t.run_epoch(&data, None).unwrap().train.total);
        }
        assert_eq!(t.steps(), 200);
        losses
    };
    let reference = curve(Kernels::Reference);
    let fast = curve(Kernels::Fast);
    for (epoch, (f, r)) in fast.iter().zip(&reference).enumerate() {
        let limit = if epoch < 10 { 0.01 } else { 0.15 };
        assert!(
            (f - r).abs() <= limit * r,
            "epoch {epoch}: fast {f} vs reference {r}"
        );
    }
    for losses in [&reference, &fast] {
        assert!(losses[99] < 0.1 * losses[0], "{losses:?}");
    }
}
