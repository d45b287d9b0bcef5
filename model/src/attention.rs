//! The image side of the model (paper Fig. 2, Table I): the attention encoder with its
//! spatial soft argmax, the image-feature encoder, the inverse soft argmax (heatmaps at
//! points) and the transposed-convolution decoder.

use crate::fastattention::{fused_heatmap_features, fused_soft_argmax};
use crate::fastconv::{Kernels, conv3x3, fast_path_applies};
use burn::nn::PaddingConfig2d;
use burn::nn::conv::{Conv2d, Conv2dConfig, ConvTranspose2d, ConvTranspose2dConfig};
use burn::prelude::*;
use burn::tensor::activation::leaky_relu;

/// Floor of the spatial softmax's exponent: `exp(−70) ≈ 4e-31` keeps every probability a
/// normal float (f32 subnormals start below 1.2e-38) for up to 1e7 pixels.
const LOGIT_FLOOR: f64 = 70.0;

/// Negative slope of every LeakyReLU (eipl's 0.3).
pub const LEAKY_SLOPE: f64 = 0.3;

/// A grid of `n` coordinates from 0 to 1 inclusive.
fn linspace(n: usize, device: &Device) -> Tensor<1> {
    let step = if n > 1 { 1.0 / (n - 1) as f32 } else { 0.0 };
    let values: Vec<f32> = (0..n).map(|i| i as f32 * step).collect();
    Tensor::from_floats(values.as_slice(), device)
}

/// Spatial soft argmax: the expected image coordinates of each channel's softmax over the
/// pixels, `softmax(x / temperature)`, with x to the right and y down, both in [0, 1].
///
/// `forward`: `[batch, k, h, w]` → `[batch, k, 2]` (x, y).
#[derive(Module, Debug)]
pub struct SpatialSoftmax {
    temperature: f64,
    #[module(skip)]
    kernels: Kernels,
}

/// Configuration of [`SpatialSoftmax`].
#[derive(Config, Debug)]
pub struct SpatialSoftmaxConfig {
    /// Softmax temperature (eipl: 1e-4; small values approach a hard argmax).
    #[config(default = 1e-4)]
    pub temperature: f64,
}

impl SpatialSoftmaxConfig {
    /// Builds the layer.
    pub fn init(&self) -> SpatialSoftmax {
        SpatialSoftmax {
            temperature: self.temperature,
            kernels: Kernels::default(),
        }
    }
}

impl SpatialSoftmax {
    /// Chooses the implementation: [`Kernels::Fast`] fuses the layer into one operation
    /// on burn-flex ([`crate::fastattention`]); the same results to float precision.
    pub fn set_kernels(&mut self, kernels: Kernels) {
        self.kernels = kernels;
    }

    /// Expected coordinates of each feature map.
    pub fn forward(&self, features: Tensor<4>) -> Tensor<3> {
        if self.kernels == Kernels::Fast && fast_path_applies(&features) {
            return fused_soft_argmax(features, self.temperature);
        }
        let [b, k, h, w] = features.dims();
        let device = features.device();
        // [b, k, h*w]
        let flat = features.reshape([b, k, h * w]).div_scalar(self.temperature);
        // softmax over the pixels, with the exponent floored at −LOGIT_FLOOR: at this
        // temperature most pixels would otherwise land in exp's subnormal range, and
        // subnormal floats run ~100× slower through every later product (measured: single
        // training steps 8× slower). Pixels below the floor weigh < 1e-30 either way.
        let z = flat.clone() - flat.max_dim(2).detach();
        let e = z.clamp_min(-LOGIT_FLOOR).exp(); // [b, k, h*w]
        let p = (e.clone() / e.sum_dim(2)).reshape([b, k, h, w]);
        // Marginals: [b, k, w] over columns, [b, k, h] over rows.
        let px = p.clone().sum_dim(2).reshape([b, k, w]);
        let py = p.sum_dim(3).reshape([b, k, h]);
        let gx = linspace(w, &device).reshape([1, 1, w]);
        let gy = linspace(h, &device).reshape([1, 1, h]);
        // [b, k, 1] each
        let x = (px * gx).sum_dim(2);
        let y = (py * gy).sum_dim(2);
        Tensor::cat(vec![x, y], 2) // [b, k, 2]
    }
}

/// Inverse spatial soft argmax: a Gaussian heatmap `exp(−‖grid − p‖² / size)` at each point,
/// in [0, 1] image coordinates.
///
/// `forward`: `[batch, k, 2]` → `[batch, k, h, w]`.
#[derive(Module, Debug)]
pub struct InverseSpatialSoftmax {
    height: usize,
    width: usize,
    heatmap_size: f64,
}

/// Configuration of [`InverseSpatialSoftmax`].
#[derive(Config, Debug)]
pub struct InverseSpatialSoftmaxConfig {
    /// Heatmap height (pixels).
    pub height: usize,
    /// Heatmap width (pixels).
    pub width: usize,
    /// Spread of the Gaussian in [0, 1]² units (eipl: 0.1).
    #[config(default = 0.1)]
    pub heatmap_size: f64,
}

impl InverseSpatialSoftmaxConfig {
    /// Builds the layer.
    pub fn init(&self) -> InverseSpatialSoftmax {
        InverseSpatialSoftmax {
            height: self.height,
            width: self.width,
            heatmap_size: self.heatmap_size,
        }
    }
}

impl InverseSpatialSoftmax {
    /// Heatmaps centred at `points`.
    pub fn forward(&self, points: Tensor<3>) -> Tensor<4> {
        let [b, k, _] = points.dims();
        let (h, w) = (self.height, self.width);
        let device = points.device();
        let x = points.clone().narrow(2, 0, 1).reshape([b, k, 1, 1]);
        let y = points.narrow(2, 1, 1).reshape([b, k, 1, 1]);
        let gx = linspace(w, &device).reshape([1, 1, 1, w]);
        let gy = linspace(h, &device).reshape([1, 1, h, 1]);
        let dx = (gx - x).powi_scalar(2); // [b, k, 1, w]
        let dy = (gy - y).powi_scalar(2); // [b, k, h, 1]
        (dx + dy).div_scalar(-self.heatmap_size).exp() // [b, k, h, w]
    }
}

/// Three 3×3 stride-1 valid convolutions with LeakyReLU: `[b, 3, 64, 64]` → `[b, k, 58, 58]`.
#[derive(Module, Debug)]
pub struct ConvStack {
    conv1: Conv2d,
    conv2: Conv2d,
    conv3: Conv2d,
    #[module(skip)]
    kernels: Kernels,
}

/// One convolution + LeakyReLU on the fast path (bias always present in our layers).
pub(crate) fn fast_conv(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    let bias = conv.bias.as_ref().map_or_else(
        || Tensor::zeros([conv.weight.dims()[0]], &x.device()),
        |b| b.val(),
    );
    conv3x3(x, conv.weight.val(), bias, false, LEAKY_SLOPE as f32)
}

/// One transposed convolution + LeakyReLU on the fast path.
pub(crate) fn fast_deconv(conv: &ConvTranspose2d, x: Tensor<4>) -> Tensor<4> {
    let bias = conv.bias.as_ref().map_or_else(
        || Tensor::zeros([conv.weight.dims()[1]], &x.device()),
        |b| b.val(),
    );
    conv3x3(x, conv.weight.val(), bias, true, LEAKY_SLOPE as f32)
}

/// Whether a convolution is one the fast kernels implement: 3×3, stride 1, no padding,
/// dilation 1, one group.
fn plain_3x3(kernel: [usize; 2], stride: [usize; 2], dilation: [usize; 2], groups: usize) -> bool {
    kernel == [3, 3] && stride == [1, 1] && dilation == [1, 1] && groups == 1
}

/// Configuration of [`ConvStack`] (Table I: 3→16→32→K).
#[derive(Config, Debug)]
pub struct ConvStackConfig {
    /// Output channels (the number of attention points K).
    pub channels: usize,
    /// Hidden channels.
    #[config(default = "[16, 32]")]
    pub hidden: [usize; 2],
}

impl ConvStackConfig {
    /// Builds the stack on `device`.
    pub fn init(&self, device: &Device) -> ConvStack {
        let conv = |i, o| Conv2dConfig::new([i, o], [3, 3]).init(device);
        ConvStack {
            conv1: conv(3, self.hidden[0]),
            conv2: conv(self.hidden[0], self.hidden[1]),
            conv3: conv(self.hidden[1], self.channels),
            kernels: Kernels::default(),
        }
    }
}

impl ConvStack {
    /// Chooses the implementation of the layers (same parameters, same results within
    /// float tolerance).
    pub fn set_kernels(&mut self, kernels: Kernels) {
        self.kernels = kernels;
    }

    fn fast(&self, x: &Tensor<4>) -> bool {
        self.kernels == Kernels::Fast
            && fast_path_applies(x)
            && [&self.conv1, &self.conv2, &self.conv3].iter().all(|c| {
                c.padding == PaddingConfig2d::Valid
                    && plain_3x3(c.kernel_size, c.stride, c.dilation, c.groups)
            })
    }

    /// `[b, 3, h, w]` → `[b, k, h − 6, w − 6]`.
    pub fn forward(&self, images: Tensor<4>) -> Tensor<4> {
        if self.fast(&images) {
            let x = fast_conv(&self.conv1, images); // [b, 16, h-2, w-2]
            let x = fast_conv(&self.conv2, x); // [b, 32, h-4, w-4]
            return fast_conv(&self.conv3, x); // [b, k, h-6, w-6]
        }
        let x = leaky_relu(self.conv1.forward(images), LEAKY_SLOPE);
        let x = leaky_relu(self.conv2.forward(x), LEAKY_SLOPE);
        leaky_relu(self.conv3.forward(x), LEAKY_SLOPE)
    }
}

/// The image decoder: heatmaps at the predicted points times the image features, then
/// transposed convolutions K→32→16→3 with LeakyReLU (also after the last, as in eipl).
///
/// `forward`: points `[b, k, 2]`, features `[b, k, 58, 58]` → image `[b, 3, 64, 64]`.
#[derive(Module, Debug)]
pub struct ImageDecoder {
    heatmap: InverseSpatialSoftmax,
    deconv1: ConvTranspose2d,
    deconv2: ConvTranspose2d,
    deconv3: ConvTranspose2d,
    #[module(skip)]
    kernels: Kernels,
}

/// Configuration of [`ImageDecoder`].
#[derive(Config, Debug)]
pub struct ImageDecoderConfig {
    /// Number of attention points K.
    pub points: usize,
    /// Side of the feature maps (58 for 64×64 images).
    #[config(default = 58)]
    pub feature_size: usize,
    /// Heatmap spread.
    #[config(default = 0.1)]
    pub heatmap_size: f64,
}

impl ImageDecoderConfig {
    /// Builds the decoder on `device`.
    pub fn init(&self, device: &Device) -> ImageDecoder {
        let deconv = |i, o| ConvTranspose2dConfig::new([i, o], [3, 3]).init(device);
        ImageDecoder {
            heatmap: InverseSpatialSoftmaxConfig::new(self.feature_size, self.feature_size)
                .with_heatmap_size(self.heatmap_size)
                .init(),
            deconv1: deconv(self.points, 32),
            deconv2: deconv(32, 16),
            deconv3: deconv(16, 3),
            kernels: Kernels::default(),
        }
    }
}

impl ImageDecoder {
    /// Chooses the implementation of the layers.
    pub fn set_kernels(&mut self, kernels: Kernels) {
        self.kernels = kernels;
    }

    fn fast(&self, x: &Tensor<4>) -> bool {
        self.kernels == Kernels::Fast
            && fast_path_applies(x)
            && [&self.deconv1, &self.deconv2, &self.deconv3]
                .iter()
                .all(|c| {
                    c.padding == [0, 0]
                        && c.padding_out == [0, 0]
                        && plain_3x3(c.kernel_size, c.stride, c.dilation, c.groups)
                })
    }

    /// Reconstructs an image from points and features.
    pub fn forward(&self, points: Tensor<3>, features: Tensor<4>) -> Tensor<4> {
        // [b, k, 58, 58]
        let x = if self.kernels == Kernels::Fast && fast_path_applies(&features) {
            fused_heatmap_features(points, features, self.heatmap.heatmap_size)
        } else {
            self.heatmap.forward(points) * features
        };
        if self.fast(&x) {
            let x = fast_deconv(&self.deconv1, x); // [b, 32, 60, 60]
            let x = fast_deconv(&self.deconv2, x); // [b, 16, 62, 62]
            return fast_deconv(&self.deconv3, x); // [b, 3, 64, 64]
        }
        let x = leaky_relu(self.deconv1.forward(x), LEAKY_SLOPE); // [b, 32, 60, 60]
        let x = leaky_relu(self.deconv2.forward(x), LEAKY_SLOPE); // [b, 16, 62, 62]
        leaky_relu(self.deconv3.forward(x), LEAKY_SLOPE) // [b, 3, 64, 64]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn device() -> Device {
        Device::default()
    }

    #[test]
    fn soft_argmax_of_a_one_hot_map_is_that_pixel() {
        let d = device();
        let (h, w) = (9usize, 12usize);
        let mut data = vec![0.0f32; 2 * h * w];
        data[3 * w + 7] = 1.0; // channel 0: row 3, column 7
        data[h * w + 8 * w] = 1.0; // channel 1: row 8, column 0
        let maps = Tensor::<1>::from_floats(data.as_slice(), &d).reshape([1, 2, h, w]);
        let points = SpatialSoftmaxConfig::new().init().forward(maps);
        let v: Vec<f32> = points.into_data().try_to_vec::<f32>().unwrap();
        let expect = [7.0 / 11.0, 3.0 / 8.0, 0.0, 1.0];
        for (a, b) in v.iter().zip(expect) {
            assert!((a - b).abs() < 1e-4, "{v:?}");
        }
    }

    #[test]
    fn heatmap_peaks_at_its_point() {
        let d = device();
        let points =
            Tensor::<1>::from_floats([0.25f32, 0.75, 1.0, 0.0].as_slice(), &d).reshape([1, 2, 2]);
        let maps = InverseSpatialSoftmaxConfig::new(21, 21)
            .init()
            .forward(points);
        assert_eq!(maps.dims(), [1, 2, 21, 21]);
        let v: Vec<f32> = maps.into_data().try_to_vec::<f32>().unwrap();
        let argmax = |c: usize| {
            let s = &v[c * 441..(c + 1) * 441];
            let i = s
                .iter()
                .enumerate()
                .fold(0, |m, (i, x)| if *x > s[m] { i } else { m });
            (i % 21, i / 21)
        };
        assert_eq!(argmax(0), (5, 15)); // x 0.25 → column 5, y 0.75 → row 15
        assert_eq!(argmax(1), (20, 0));
        assert!((v[15 * 21 + 5] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn encoder_and_decoder_shapes() {
        let d = device();
        let images = Tensor::<4>::zeros([2, 3, 64, 64], &d);
        let att = ConvStackConfig::new(8).init(&d);
        let feat = ConvStackConfig::new(8).init(&d);
        let maps = att.forward(images.clone());
        assert_eq!(maps.dims(), [2, 8, 58, 58]);
        let points = SpatialSoftmaxConfig::new().init().forward(maps);
        assert_eq!(points.dims(), [2, 8, 2]);
        let features = feat.forward(images);
        let out = ImageDecoderConfig::new(8)
            .init(&d)
            .forward(points, features);
        assert_eq!(out.dims(), [2, 3, 64, 64]);
    }

    /// Every parameter of the two encoders and the decoder receives a gradient from an
    /// image reconstruction loss through the points and heatmaps.
    #[test]
    fn image_path_parameters_get_gradients() {
        use crate::recurrent::gradient_tests::ZeroGrads;
        let d = Device::default().autodiff();
        let values: Vec<f32> = (0..3 * 64 * 64)
            .map(|i| ((i * 37) % 101) as f32 / 101.0)
            .collect();
        let images = Tensor::<1>::from_floats(values.as_slice(), &d).reshape([1, 3, 64, 64]);
        let att = ConvStackConfig::new(4).init(&d);
        let feat = ConvStackConfig::new(4).init(&d);
        let dec = ImageDecoderConfig::new(4).init(&d);
        // A softer temperature keeps the softmax differentiable at random initialisation.
        let points = SpatialSoftmaxConfig::new()
            .with_temperature(1.0)
            .init()
            .forward(att.forward(images.clone()));
        let out = dec.forward(points, feat.forward(images.clone()));
        let loss = (out - images).powi_scalar(2).mean();
        let grads = loss.backward();
        let mut check = ZeroGrads {
            grads: &grads,
            total: 0,
            zero: 0,
        };
        att.visit(&mut check);
        feat.visit(&mut check);
        dec.visit(&mut check);
        assert!(check.total >= 18, "{} parameters", check.total);
        assert_eq!(
            check.zero, 0,
            "{} of {} parameters without gradient",
            check.zero, check.total
        );
    }
}
