//! The fast path of the image layers: one differentiable burn operation per 3×3 layer
//! (convolution or transposed convolution, bias, fused LeakyReLU) whose forward and
//! backward run the host [`kernels`](crate::kernels) on burn-flex buffers.
//!
//! burn's generic backward of these layers (the default `conv2d_weight_backward` and
//! `conv_transpose2d_*_backward`, which flex does not override) is what made training
//! slow; here the backward is our own, registered with burn's autodiff through a backend
//! extension. On other backends (ndarray, wgpu, cuda) and for other dtypes the layers use
//! burn's own modules: [`Kernels::Reference`] everywhere, [`Kernels::Fast`] only where it
//! applies (see [`fast_path_applies`]).

use crate::kernels::{Conv3x3, ConvKind};
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Dispatch, Flex, backend_extension};
use burn::prelude::*;
use burn::tensor::{DType, TensorData};
use serde::{Deserialize, Serialize};

/// Which implementation the image layers use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Kernels {
    /// burn's `Conv2d` / `ConvTranspose2d` and `leaky_relu` (any backend).
    Reference,
    /// The host kernels with their own backward where the backend is burn-flex and the
    /// dtype f32; burn's modules elsewhere.
    #[default]
    Fast,
}

impl Kernels {
    /// Name in configs and reports.
    pub fn name(self) -> &'static str {
        match self {
            Kernels::Reference => "reference",
            Kernels::Fast => "fast",
        }
    }
}

impl std::fmt::Display for Kernels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Whether the fast path can run a tensor: burn-flex (with or without autodiff), f32.
pub fn fast_path_applies<const D: usize>(x: &Tensor<D>) -> bool {
    x.dtype() == DType::F32 && x.device().inner() == Device::flex()
}

/// The backend extension: one fused 3×3 layer.
#[backend_extension(Flex, Autodiff)]
pub trait Conv3x3Ops: burn::backend::Backend {
    /// `leaky(conv(x, weight) + bias)` (or the transposed convolution); `slope` 1 is no
    /// activation. `[n, ci, h, w]` → `[n, co, h ∓ 2, w ∓ 2]`.
    fn conv3x3(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        transposed: bool,
        slope: f32,
    ) -> FloatTensor<Self>;
}

/// The backward half, on concrete backends only (autodiff calls it from its graph).
pub trait Conv3x3Backward: burn::backend::Backend {
    /// Gradients `(dx, dweight, dbias)` from the operands (input, weight, activated output,
    /// output gradient); `dx` only with `input_grad` (an untracked input, the image, needs
    /// none).
    fn conv3x3_backward(
        operands: (
            FloatTensor<Self>,
            FloatTensor<Self>,
            FloatTensor<Self>,
            FloatTensor<Self>,
        ),
        transposed: bool,
        slope: f32,
        input_grad: bool,
    ) -> (
        Option<FloatTensor<Self>>,
        FloatTensor<Self>,
        FloatTensor<Self>,
    );
}

/// The layer described by the operands' shapes.
fn layer(x: &[usize], weight: &[usize], transposed: bool, slope: f32) -> (usize, Conv3x3) {
    let (ci, co) = if transposed {
        (weight[0], weight[1])
    } else {
        (weight[1], weight[0])
    };
    assert_eq!(x[1], ci, "input channels vs weight");
    assert_eq!(&weight[2..], &[3, 3], "3×3 kernels only");
    (
        x[0],
        Conv3x3 {
            kind: if transposed {
                ConvKind::Transposed
            } else {
                ConvKind::Conv
            },
            channels_in: ci,
            channels_out: co,
            height: x[2],
            width: x[3],
            slope: (slope != 1.0).then_some(slope),
        },
    )
}

/// The tensor's values as a contiguous f32 buffer.
pub(crate) fn values(t: &FlexTensor) -> std::borrow::Cow<'_, [f32]> {
    match t.as_slice::<f32>() {
        Some(s) if t.is_contiguous() => std::borrow::Cow::Borrowed(s),
        _ => std::borrow::Cow::Owned(
            t.to_contiguous()
                .as_slice::<f32>()
                .map(<[f32]>::to_vec)
                .unwrap_or_else(|| panic!("fast 3×3 layers take f32 tensors, got {:?}", t.dtype())),
        ),
    }
}

/// A flex tensor of `shape` owning `values`.
pub(crate) fn tensor(values: Vec<f32>, shape: Vec<usize>) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, shape))
}

/// The tensor's shape.
pub(crate) fn dims(t: &FlexTensor) -> Vec<usize> {
    use burn::backend::TensorMetadata;
    t.shape().to_vec()
}

impl Conv3x3Ops for Flex {
    fn conv3x3(
        x: FlexTensor,
        weight: FlexTensor,
        bias: FlexTensor,
        transposed: bool,
        slope: f32,
    ) -> FlexTensor {
        let (frames, layer) = layer(&dims(&x), &dims(&weight), transposed, slope);
        let y = layer.forward(frames, &values(&x), &values(&weight), &values(&bias));
        tensor(
            y,
            vec![
                frames,
                layer.channels_out,
                layer.out_height(),
                layer.out_width(),
            ],
        )
    }
}

impl Conv3x3Backward for Flex {
    fn conv3x3_backward(
        (x, weight, output, grad): (FlexTensor, FlexTensor, FlexTensor, FlexTensor),
        transposed: bool,
        slope: f32,
        input_grad: bool,
    ) -> (Option<FlexTensor>, FlexTensor, FlexTensor) {
        let (x_dims, w_dims) = (dims(&x), dims(&weight));
        let (frames, layer) = layer(&x_dims, &w_dims, transposed, slope);
        let g = layer.backward(
            frames,
            (
                &values(&x),
                &values(&weight),
                &values(&output),
                &values(&grad),
            ),
            input_grad,
        );
        (
            input_grad.then(|| tensor(g.input, x_dims)),
            tensor(g.weight, w_dims),
            tensor(g.bias, vec![layer.channels_out]),
        )
    }
}

#[derive(Debug)]
struct Conv3x3Step;

impl<B: Conv3x3Backward> Backward<B, 3> for Conv3x3Step {
    /// Input, weight, activated output, transposed, slope.
    type State = (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, bool, f32);

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x, node_w, node_b] = ops.parents;
        let grad = grads.consume::<B>(&ops.node);
        let (x, weight, output, transposed, slope) = ops.state;
        let input_grad = node_x.is_some();
        let (dx, dw, db) =
            B::conv3x3_backward((x, weight, output, grad), transposed, slope, input_grad);
        if let (Some(node), Some(dx)) = (node_x, dx) {
            grads.register::<B>(node.id, dx);
        }
        if let Some(node) = node_w {
            grads.register::<B>(node.id, dw);
        }
        if let Some(node) = node_b {
            grads.register::<B>(node.id, db);
        }
    }
}

impl<B: Conv3x3Ops + Conv3x3Backward, C: CheckpointStrategy> Conv3x3Ops for Autodiff<B, C> {
    fn conv3x3(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        transposed: bool,
        slope: f32,
    ) -> FloatTensor<Self> {
        let nodes = [x.node(), weight.node(), bias.node()];
        let (x, weight, bias) = (
            x.into_primitive(),
            weight.into_primitive(),
            bias.into_primitive(),
        );
        match Conv3x3Step.prepare::<C>(nodes).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let y = B::conv3x3(x.clone(), weight.clone(), bias, transposed, slope);
                prep.finish((x, weight, y.clone(), transposed, slope), y)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::conv3x3(x, weight, bias, transposed, slope)),
        }
    }
}

/// The fused layer on burn tensors (fast path; call only where [`fast_path_applies`]).
pub fn conv3x3(
    x: Tensor<4>,
    weight: Tensor<4>,
    bias: Tensor<1>,
    transposed: bool,
    slope: f32,
) -> Tensor<4> {
    Tensor::from_dispatch(<Dispatch as Conv3x3Ops>::conv3x3(
        x.into_dispatch(),
        weight.into_dispatch(),
        bias.into_dispatch(),
        transposed,
        slope,
    ))
}
