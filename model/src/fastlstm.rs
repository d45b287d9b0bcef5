//! The fast path of the LSTM cell's gates: from the gate pre-activations and the cell
//! state to the new hidden and cell state in one differentiable burn operation, whose
//! forward and backward are host loops on burn-flex buffers (f32).
//!
//! burn's composition ([`LstmCell`](crate::recurrent::LstmCell) on another backend or
//! with [`Kernels::Reference`](crate::fastconv::Kernels::Reference)) is fourteen
//! operations per cell and step — four slices, three sigmoids, two tanh, four products
//! and a sum — each a node of the autodiff graph over a `[b, n]` tensor of a few hundred
//! floats, so the recurrent part's time goes to bookkeeping, not arithmetic (about a
//! fifth of a 32-px training step of (iii) on one thread, whose five cells run 80 steps:
//! 77 of 415 ms). Here it is one node; the backward recomputes the activations from the
//! pre-activations it keeps. The results agree with burn's composition to float
//! precision (tested); they are not the same bits.

use crate::fastconv::{dims, tensor, values};
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Dispatch, Flex, backend_extension};
use burn::prelude::*;

/// The backend extension: the fused gates.
#[backend_extension(Flex, Autodiff)]
pub trait LstmOps: burn::backend::Backend {
    /// Gate pre-activations `[b, 4n]` (input, forget, cell, output) and the cell state
    /// `[b, n]` → `[b, 2n]`: the new hidden state, then the new cell state.
    fn lstm_gates(gates: FloatTensor<Self>, c: FloatTensor<Self>) -> FloatTensor<Self>;
}

/// The backward half, on concrete backends only.
pub trait LstmBackward: burn::backend::Backend {
    /// `(dgates [b, 4n], dc [b, n])` from the pre-activations, the cell state and the
    /// gradient of the output `[b, 2n]`.
    fn lstm_gates_backward(
        gates: FloatTensor<Self>,
        c: FloatTensor<Self>,
        grad: FloatTensor<Self>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>);
}

fn sigmoid(v: f32) -> f32 {
    1.0 / (1.0 + (-v).exp())
}

/// One unit's activations `(i, f, g, o)` from the row's pre-activations.
fn activations(row: &[f32], n: usize, j: usize) -> [f32; 4] {
    [
        sigmoid(row[j]),
        sigmoid(row[n + j]),
        row[2 * n + j].tanh(),
        sigmoid(row[3 * n + j]),
    ]
}

/// Host forward: `c′ = f·c + i·g`, `h′ = o·tanh(c′)` per unit, into `[b, 2n]` (h′, c′).
pub fn lstm_gates(gates: &[f32], c: &[f32], n: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; 2 * c.len()];
    for ((out, row), c) in out
        .chunks_mut(2 * n)
        .zip(gates.chunks(4 * n))
        .zip(c.chunks(n))
    {
        for j in 0..n {
            let [i, f, g, o] = activations(row, n, j);
            let cell = f * c[j] + i * g;
            out[j] = o * cell.tanh();
            out[n + j] = cell;
        }
    }
    out
}

/// Host backward of [`lstm_gates`]: `(dgates [b, 4n], dc [b, n])` from the output
/// gradient `[b, 2n]` (`dh′`, `dc′`).
pub fn lstm_gates_backward(
    gates: &[f32],
    c: &[f32],
    grad: &[f32],
    n: usize,
) -> (Vec<f32>, Vec<f32>) {
    let mut dgates = vec![0.0f32; gates.len()];
    let mut dc = vec![0.0f32; c.len()];
    let rows = dgates
        .chunks_mut(4 * n)
        .zip(dc.chunks_mut(n))
        .zip(gates.chunks(4 * n).zip(c.chunks(n)).zip(grad.chunks(2 * n)));
    for ((dg, dc), ((row, c), grad)) in rows {
        for j in 0..n {
            let [i, f, g, o] = activations(row, n, j);
            let t = (f * c[j] + i * g).tanh();
            let dh = grad[j];
            let dcell = grad[n + j] + dh * o * (1.0 - t * t);
            dg[j] = dcell * g * i * (1.0 - i);
            dg[n + j] = dcell * c[j] * f * (1.0 - f);
            dg[2 * n + j] = dcell * i * (1.0 - g * g);
            dg[3 * n + j] = dh * t * o * (1.0 - o);
            dc[j] = dcell * f;
        }
    }
    (dgates, dc)
}

/// The hidden size of a `[b, 4n]` pre-activation tensor.
fn hidden(gates: &[usize]) -> usize {
    gates[1] / 4
}

impl LstmOps for Flex {
    fn lstm_gates(gates: FlexTensor, c: FlexTensor) -> FlexTensor {
        let d = dims(&gates);
        let out = lstm_gates(&values(&gates), &values(&c), hidden(&d));
        tensor(out, vec![d[0], 2 * hidden(&d)])
    }
}

impl LstmBackward for Flex {
    fn lstm_gates_backward(
        gates: FlexTensor,
        c: FlexTensor,
        grad: FlexTensor,
    ) -> (FlexTensor, FlexTensor) {
        let (d, dc_dims) = (dims(&gates), dims(&c));
        let n = hidden(&d);
        let (dg, dc) = lstm_gates_backward(&values(&gates), &values(&c), &values(&grad), n);
        (tensor(dg, d), tensor(dc, dc_dims))
    }
}

#[derive(Debug)]
struct GatesStep;

impl<B: LstmBackward> Backward<B, 2> for GatesStep {
    /// Pre-activations, cell state.
    type State = (FloatTensor<B>, FloatTensor<B>);

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_gates, node_c] = ops.parents;
        let grad = grads.consume::<B>(&ops.node);
        let (gates, c) = ops.state;
        let (dg, dc) = B::lstm_gates_backward(gates, c, grad);
        if let Some(node) = node_gates {
            grads.register::<B>(node.id, dg);
        }
        if let Some(node) = node_c {
            grads.register::<B>(node.id, dc);
        }
    }
}

impl<B: LstmOps + LstmBackward, C: CheckpointStrategy> LstmOps for Autodiff<B, C> {
    fn lstm_gates(gates: FloatTensor<Self>, c: FloatTensor<Self>) -> FloatTensor<Self> {
        let nodes = [gates.node(), c.node()];
        let (gates, c) = (gates.into_primitive(), c.into_primitive());
        match GatesStep.prepare::<C>(nodes).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let y = B::lstm_gates(gates.clone(), c.clone());
                prep.finish((gates, c), y)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::lstm_gates(gates, c)),
        }
    }
}

/// The fused gates on burn tensors (call only where
/// [`fast_path_applies`](crate::fastconv::fast_path_applies)): pre-activations `[b, 4n]`
/// and cell state `[b, n]` → `(h′, c′)`, `[b, n]` each.
pub fn fused_lstm_gates(gates: Tensor<2>, c: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
    let n = c.dims()[1];
    let out: Tensor<2> = Tensor::from_dispatch(<Dispatch as LstmOps>::lstm_gates(
        gates.into_dispatch(),
        c.into_dispatch(),
    ));
    (out.clone().narrow(1, 0, n), out.narrow(1, n, n))
}

#[cfg(test)]
mod tests {
    use crate::fastconv::Kernels;
    use crate::recurrent::{CellState, LstmCellConfig};
    use crate::test_tensors::{close, tensor, vec};
    use burn::prelude::*;

    /// Two steps of a cell with the fused gates against burn's composition: the states
    /// and the gradients of the input, the first state and a weight, to float precision.
    #[test]
    fn the_fused_cell_matches_the_composition() {
        let d = Device::flex().autodiff();
        let (b, d_in, n) = (3, 5, 7);
        let cell = LstmCellConfig::new(d_in, n).init(&d);
        let run = |kernels: Kernels| {
            let mut cell = cell.clone();
            cell.set_kernels(kernels);
            let x = tensor([b, d_in], 1, &d).mul_scalar(2.0).require_grad();
            let h0 = tensor([b, n], 2, &d).mul_scalar(2.0).require_grad();
            let c0 = tensor([b, n], 3, &d).mul_scalar(2.0).require_grad();
            let s1 = cell.forward(
                x.clone(),
                &CellState {
                    h: h0.clone(),
                    c: c0.clone(),
                },
            );
            let s2 = cell.forward(x.clone().mul_scalar(-0.5), &s1);
            let (r1, r2) = (tensor([b, n], 4, &d), tensor([b, n], 5, &d));
            let loss = (s2.h.clone() * r1).sum() + (s2.c.clone() * r2).sum();
            let grads = loss.backward();
            let weight = cell.input_weight();
            [
                vec(Some(s2.h.inner())),
                vec(Some(s2.c.inner())),
                vec(x.grad(&grads)),
                vec(h0.grad(&grads)),
                vec(c0.grad(&grads)),
                vec(weight.grad(&grads)),
            ]
        };
        let (fast, reference) = (run(Kernels::Fast), run(Kernels::Reference));
        for (k, (a, b)) in fast.iter().zip(&reference).enumerate() {
            close(a, b, 1e-5, &format!("output {k}"));
        }
    }
}
