//! Times the host kernels of the Table-I image layers (forward, backward) at 64×64, or at
//! another image side (the quick profile trains at 32):
//! `cargo run --release -p dpl-model --example kernels [frames] [layer prefix|all] [side]`.
use dpl_model::kernels::{Conv3x3, ConvKind};
use std::time::Instant;

fn main() {
    // The `dpl` binary's allocator settings: without them every call pays page faults on
    // its fresh output buffers (a third of conv2's time at 32 px), which training does not.
    dpl_model::host::tune_allocator();
    let frames: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(64);
    let side: usize = std::env::args()
        .nth(3)
        .and_then(|a| a.parse().ok())
        .unwrap_or(64)
        .max(9);
    let layers = [
        ("conv1 3→16", ConvKind::Conv, 3, 16, side),
        ("conv2 16→32", ConvKind::Conv, 16, 32, side - 2),
        ("conv3 32→8", ConvKind::Conv, 32, 8, side - 4),
        ("deconv1 8→32", ConvKind::Transposed, 8, 32, side - 6),
        ("deconv2 32→16", ConvKind::Transposed, 32, 16, side - 4),
        ("deconv3 16→3", ConvKind::Transposed, 16, 3, side - 2),
    ];
    let only = std::env::args().nth(2).filter(|o| o != "all");
    println!(
        "{frames} frames at {side}×{side}, {} threads",
        rayon::current_num_threads()
    );
    // Two passes over the layers, the first untimed: the heap and the caches warm up.
    for (pass, (name, kind, ci, co, side)) in (0..2).flat_map(|p| layers.map(|l| (p, l))) {
        if only.as_deref().is_some_and(|o| !name.starts_with(o)) {
            continue;
        }
        let l = Conv3x3 {
            kind,
            channels_in: ci,
            channels_out: co,
            height: side,
            width: side,
            slope: Some(0.3),
        };
        let x: Vec<f32> = (0..frames * l.in_len())
            .map(|i| (i % 7) as f32 * 0.1)
            .collect();
        let w: Vec<f32> = (0..l.weight_len())
            .map(|i| (i % 5) as f32 * 0.01 - 0.02)
            .collect();
        let b = vec![0.01; co];
        let y = l.forward(frames, &x, &w, &b);
        let t = Instant::now();
        let y2 = l.forward(frames, &x, &w, &b);
        let fwd = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        // The first layer's input is the image: the model asks for no input gradient.
        let input_grad = ci != 3;
        let g = l.backward(frames, (&x, &w, &y, &y2), input_grad);
        let bwd = t.elapsed().as_secs_f64() * 1e3;
        let flop = 2.0
            * (l.out_height().min(l.height) * l.out_width().min(l.width) * 9 * ci * co) as f64
            * frames as f64;
        if pass == 0 {
            continue;
        }
        println!(
            "{name:<14} fwd {fwd:7.1} ms ({:5.1} GFLOP/s)  bwd {bwd:7.1} ms ({:5.1} GFLOP/s) {}",
            flop / fwd / 1e6,
            if input_grad { 2.0 } else { 1.0 } * flop / bwd / 1e6,
            g.bias[0]
        );
    }
}
