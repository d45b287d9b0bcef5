//! Host kernels for the model's 3×3, stride-1, unpadded convolutions and transposed
//! convolutions with a fused LeakyReLU: forward and backward on whole `f32` buffers.
//!
//! Every layer of the image path (two encoder routes 3→16→32→K, decoder K→32→16→3) is such
//! a layer. Each of the three products is a valid 3×3 correlation:
//!
//! | layer | forward | dX | dW |
//! |---|---|---|---|
//! | conv `[co, ci, 3, 3]` | `W · im2col(X)` | `W̃ · im2col(pad₂ dZ)` | `dZ · im2col(X)ᵀ` |
//! | transposed `[ci, co, 3, 3]` | `W̃ · im2col(pad₂ X)` | `W · im2col(dZ)` | `X · im2col(dZ)ᵀ` |
//!
//! (W̃: W flipped and with its two channel axes swapped; pad₂: a border of two zeros).
//! On CPUs with AVX2 and FMA those with both channel counts multiples of 8 and at least 16
//! (conv2, deconv2) run Winograd's F(2×2, 3×3) (`winograd`: 16 multiply-adds per 2×2
//! outputs instead of 36), the others the direct kernels of `direct` (shifted rows of the
//! frame itself, no im2col matrix); both fuse the forward's bias and LeakyReLU into their
//! last pass. Where the CPU also has AVX-512 F their inner loops run sixteen lanes wide
//! (`wide`) and give the eight-lane loops' bits (`DPL_AVX512=0` keeps them at eight). Elsewhere each is im2col and one matrix product (`gemm`, the crate
//! burn-flex uses, single-threaded inside each frame task) per row tile small enough to
//! stay in L2; where the padded input has more channels than the output (conv dX with
//! co > ci, transposed forward with ci > co) the adjoint form `col2im(Wᵀ · ·)` is used
//! there instead, so the im2col matrix is always the smaller one. A layer whose input
//! needs no gradient (the image) skips its input gradient. `dZ = dY ⊙ LeakyReLU′` is
//! computed from the activated output (the slope is positive, so the output's sign is the
//! pre-activation's). Frames run in parallel on rayon; the weight and bias gradients are
//! summed over fixed chunks of frames and then over the chunks in order, so results are
//! bit-identical for any number of threads.
//!
//! Layout: NCHW, contiguous.

use rayon::prelude::*;

#[cfg(target_arch = "x86_64")]
mod direct;
#[cfg(target_arch = "x86_64")]
mod wide;
#[cfg(target_arch = "x86_64")]
mod winograd;

/// Frames whose weight gradients are accumulated together before the ordered sum over
/// chunks (fixed, so the summation order never depends on the thread count).
const CHUNK_FRAMES: usize = 4;

/// Which of the two layer kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConvKind {
    /// Convolution, weights `[co, ci, 3, 3]`, `[h, w]` → `[h − 2, w − 2]`.
    Conv,
    /// Transposed convolution, weights `[ci, co, 3, 3]`, `[h, w]` → `[h + 2, w + 2]`.
    Transposed,
}

/// One 3×3 stride-1 unpadded layer: kind, channels and the input's spatial size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conv3x3 {
    /// Convolution or transposed convolution.
    pub kind: ConvKind,
    /// Input channels.
    pub channels_in: usize,
    /// Output channels.
    pub channels_out: usize,
    /// Input height.
    pub height: usize,
    /// Input width.
    pub width: usize,
    /// LeakyReLU negative slope applied to the output (`None`: no activation).
    pub slope: Option<f32>,
}

/// Gradients of one layer.
#[derive(Debug, Clone, PartialEq)]
pub struct Conv3x3Grads {
    /// Input gradient, the input's shape (empty where it was not asked for).
    pub input: Vec<f32>,
    /// Weight gradient, the weight's shape.
    pub weight: Vec<f32>,
    /// Bias gradient `[co]`.
    pub bias: Vec<f32>,
}

impl Conv3x3 {
    /// Output height.
    pub fn out_height(&self) -> usize {
        match self.kind {
            ConvKind::Conv => self.height - 2,
            ConvKind::Transposed => self.height + 2,
        }
    }

    /// Output width.
    pub fn out_width(&self) -> usize {
        match self.kind {
            ConvKind::Conv => self.width - 2,
            ConvKind::Transposed => self.width + 2,
        }
    }

    /// Values per input frame.
    pub fn in_len(&self) -> usize {
        self.channels_in * self.height * self.width
    }

    /// Values per output frame.
    pub fn out_len(&self) -> usize {
        self.channels_out * self.out_height() * self.out_width()
    }

    /// Number of weights.
    pub fn weight_len(&self) -> usize {
        self.channels_in * self.channels_out * 9
    }

    fn check(&self, frames: usize, x: &[f32], w: &[f32], b: &[f32]) {
        assert!(
            self.height >= 3 || self.kind == ConvKind::Transposed,
            "3×3 convolution of a {}×{} input",
            self.height,
            self.width
        );
        assert!(
            self.width >= 3 || self.kind == ConvKind::Transposed,
            "3×3 convolution of a {}×{} input",
            self.height,
            self.width
        );
        assert_eq!(x.len(), frames * self.in_len(), "input size");
        assert_eq!(w.len(), self.weight_len(), "weight size");
        assert_eq!(b.len(), self.channels_out, "bias size");
    }

    /// Forward over `frames` frames: `[n, ci, h, w]` → `[n, co, h′, w′]`.
    ///
    /// # Panics
    /// If a buffer's length does not match the layer and `frames`.
    pub fn forward(&self, frames: usize, x: &[f32], w: &[f32], b: &[f32]) -> Vec<f32> {
        self.forward_on(frames, (x, w, b), Path::best())
    }

    /// [`Self::forward`] on `path`.
    fn forward_on(
        &self,
        frames: usize,
        (x, w, b): (&[f32], &[f32], &[f32]),
        path: Path,
    ) -> Vec<f32> {
        self.check(frames, x, w, b);
        let (ci, co, h, wd) = (self.channels_in, self.channels_out, self.height, self.width);
        let (oh, ow) = (self.out_height(), self.out_width());
        // A convolution correlates x with W; a transposed one correlates x padded by 2
        // with W flipped and transposed.
        let gather = self.kind == ConvKind::Conv || ci <= co || path != Path::Im2col;
        let w_gather = match self.kind {
            ConvKind::Conv => w.to_vec(),
            ConvKind::Transposed if gather => flip_transpose(w, ci, co),
            ConvKind::Transposed => Vec::new(),
        };
        let transformed = winograd_filters(&w_gather, (ci, co), path);
        let mut y = vec![0.0f32; frames * self.out_len()];
        y.par_chunks_mut(self.out_len())
            .zip(x.par_chunks(self.in_len()))
            .for_each_init(Scratch::default, |scratch, (y, x)| {
                let wm = (Mat::rows(&w_gather, co, 9 * ci), transformed.as_deref());
                let epilogue = Epilogue::BiasLeaky(b, self.slope);
                match self.kind {
                    ConvKind::Conv => {
                        correlate((x, ci, h, wd), wm, y, &mut scratch.cols, (epilogue, path));
                    }
                    ConvKind::Transposed if gather => {
                        let padded = (pad2(x, ci, h, wd, &mut scratch.padded), ci, h + 4, wd + 4);
                        correlate(padded, wm, y, &mut scratch.cols, (epilogue, path));
                    }
                    ConvKind::Transposed => {
                        for (o, plane) in y.chunks_mut(oh * ow).enumerate() {
                            plane.fill(b[o]);
                        }
                        let wt = Mat::rows(w, ci, 9 * co).t();
                        scatter(x, h, wd, wt, co, y, &mut scratch.cols);
                        leaky(y, self.slope);
                    }
                }
            });
        y
    }

    /// Backward over `frames` frames, from the input `x`, the activated output `y` (what
    /// [`Self::forward`] returned) and the output gradient `dy`. The input gradient is
    /// computed only with `input_grad` (a first layer's input, the image, needs none: it
    /// would be a third of that layer's backward); without it `input` is empty and the
    /// weight and bias gradients are the same bits.
    ///
    /// # Panics
    /// If a buffer's length does not match the layer and `frames`.
    pub fn backward(
        &self,
        frames: usize,
        operands: (&[f32], &[f32], &[f32], &[f32]),
        input_grad: bool,
    ) -> Conv3x3Grads {
        self.backward_on(frames, operands, input_grad, Path::best())
    }

    /// [`Self::backward`] on `path`.
    fn backward_on(
        &self,
        frames: usize,
        (x, w, y, dy): (&[f32], &[f32], &[f32], &[f32]),
        input_grad: bool,
        path: Path,
    ) -> Conv3x3Grads {
        self.check(frames, x, w, &vec![0.0; self.channels_out]);
        assert_eq!(y.len(), frames * self.out_len(), "output size");
        assert_eq!(dy.len(), frames * self.out_len(), "output gradient size");
        let (ci, co, h, wd) = (self.channels_in, self.channels_out, self.height, self.width);
        let (oh, ow) = (self.out_height(), self.out_width());
        let (in_len, out_len) = (self.in_len(), self.out_len());
        // dX: a convolution's is dZ padded by 2 correlated with W flipped and transposed,
        // a transposed convolution's is dZ correlated with W as stored.
        let w_gather = match self.kind {
            ConvKind::Conv if self.gather_input_grad(path) => flip_transpose(w, co, ci),
            ConvKind::Conv => Vec::new(),
            ConvKind::Transposed => w.to_vec(),
        };
        let transformed = if input_grad {
            winograd_filters(&w_gather, (co, ci), path)
        } else {
            None
        };
        let mut dx = vec![0.0f32; if input_grad { frames * in_len } else { 0 }];
        let dx_chunks: Vec<Option<&mut [f32]>> = if input_grad {
            dx.chunks_mut(CHUNK_FRAMES * in_len).map(Some).collect()
        } else {
            (0..frames.div_ceil(CHUNK_FRAMES)).map(|_| None).collect()
        };
        let partials: Vec<(Vec<f32>, Vec<f32>)> = dx_chunks
            .into_par_iter()
            .zip(x.par_chunks(CHUNK_FRAMES * in_len))
            .zip(y.par_chunks(CHUNK_FRAMES * out_len))
            .zip(dy.par_chunks(CHUNK_FRAMES * out_len))
            .map(|(((mut dx, x), y), dy)| {
                let mut dw = vec![0.0f32; self.weight_len()];
                let mut db = vec![0.0f32; co];
                let mut dz = vec![0.0f32; out_len];
                let mut scratch = Scratch::default();
                let wm = (Mat::rows(&w_gather, ci, 9 * co), transformed.as_deref());
                for f in 0..x.len() / in_len {
                    let x = &x[f * in_len..(f + 1) * in_len];
                    let y = &y[f * out_len..(f + 1) * out_len];
                    let dy = &dy[f * out_len..(f + 1) * out_len];
                    activation_grad(dy, y, self.slope, &mut dz);
                    add_plane_sums(&dz, oh * ow, &mut db);
                    match self.kind {
                        // dW[co, 9ci] += dZ[co, P] · im2col(x)ᵀ
                        ConvKind::Conv => {
                            let x = (x, ci, h, wd);
                            correlate_weight_grad(x, &dz, &mut dw, &mut scratch.cols, path);
                        }
                        // dW[ci, 9co] += X[ci, P] · im2col(dZ)ᵀ
                        ConvKind::Transposed => {
                            let dz = (&dz[..], co, oh, ow);
                            correlate_weight_grad(dz, x, &mut dw, &mut scratch.cols, path);
                        }
                    }
                    if let Some(dx) = dx.as_deref_mut() {
                        let dx = &mut dx[f * in_len..(f + 1) * in_len];
                        self.input_grad_frame(&dz, (w, wm), dx, &mut scratch, path);
                    }
                }
                (dw, db)
            })
            .collect();
        let mut weight = vec![0.0f32; self.weight_len()];
        let mut bias = vec![0.0f32; co];
        for (dw, db) in &partials {
            for (a, b) in weight.iter_mut().zip(dw) {
                *a += b;
            }
            for (a, b) in bias.iter_mut().zip(db) {
                *a += b;
            }
        }
        Conv3x3Grads {
            input: dx,
            weight,
            bias,
        }
    }
}

impl Conv3x3 {
    /// Whether the input gradient takes the gather form (always on the direct path; with
    /// im2col where the padded `dz` has no more channels than `dx`).
    fn gather_input_grad(&self, path: Path) -> bool {
        self.kind == ConvKind::Transposed
            || self.channels_out <= self.channels_in
            || path != Path::Im2col
    }

    /// One frame's input gradient from its `dz`: a convolution's is `dz` padded by 2
    /// correlated with W flipped and transposed (`w_gather`; or the adjoint form, see
    /// [`Self::gather_input_grad`]), a transposed convolution's is `dz` correlated with W
    /// as stored.
    fn input_grad_frame(
        &self,
        dz: &[f32],
        (w, w_gather): (&[f32], (Mat<'_>, Option<&[f32]>)),
        dx: &mut [f32],
        scratch: &mut Scratch,
        path: Path,
    ) {
        let (ci, co) = (self.channels_in, self.channels_out);
        let (oh, ow) = (self.out_height(), self.out_width());
        match self.kind {
            ConvKind::Conv if self.gather_input_grad(path) => {
                let border = pad2(dz, co, oh, ow, &mut scratch.padded);
                let padded = (border, co, oh + 4, ow + 4);
                let finish = (Epilogue::Accumulate, path);
                correlate(padded, w_gather, dx, &mut scratch.cols, finish);
            }
            ConvKind::Conv => {
                let wt = Mat::rows(w, co, 9 * ci).t();
                scatter(dz, oh, ow, wt, ci, dx, &mut scratch.cols);
            }
            ConvKind::Transposed => {
                let dz = (dz, co, oh, ow);
                correlate(
                    dz,
                    w_gather,
                    dx,
                    &mut scratch.cols,
                    (Epilogue::Accumulate, path),
                );
            }
        }
    }
}

/// `dz` = `dy` through the activation: times `slope` where the output `y` ≤ 0 (leaky
/// ReLU), `dy` itself without one.
fn activation_grad(dy: &[f32], y: &[f32], slope: Option<f32>, dz: &mut [f32]) {
    match slope {
        Some(slope) => {
            for ((z, &g), &v) in dz.iter_mut().zip(dy).zip(y) {
                *z = if v > 0.0 { g } else { g * slope };
            }
        }
        None => dz.copy_from_slice(dy),
    }
}

/// Adds the sum of each `plane`-long plane of `values` to its entry of `sums` (the bias
/// gradient from `dz`). Each plane is summed from its first value to its last, as one
/// running sum would (the same bits), but eight planes side by side: one running sum is a
/// chain of dependent additions, and that chain was ~7 % of a 64-px training step.
fn add_plane_sums(values: &[f32], plane: usize, sums: &mut [f32]) {
    for (group, sums) in values.chunks(8 * plane).zip(sums.chunks_mut(8)) {
        let mut lanes = [-0.0f32; 8];
        for p in 0..plane {
            for (l, lane) in lanes.iter_mut().enumerate().take(sums.len()) {
                *lane += group[l * plane + p];
            }
        }
        for (s, lane) in sums.iter_mut().zip(lanes) {
            *s += lane;
        }
    }
}

/// Reusable buffers of one worker.
#[derive(Debug, Default)]
struct Scratch {
    cols: Vec<f32>,
    padded: Padded,
}

/// A frame with a border of two zeros, and the `[c, h, w]` it was laid out for: the
/// border is written once per shape, each frame then fills the inside only.
#[derive(Debug, Default)]
struct Padded {
    shape: (usize, usize, usize),
    data: Vec<f32>,
}

/// Floats in one tile's im2col buffer (~768 KB, within a core's L2 cache).
const TILE_FLOATS: usize = 192 * 1024;

/// Output rows per tile of a correlation over `channels` input channels, `ow` wide.
fn tile_rows(channels: usize, oh: usize, ow: usize) -> usize {
    (TILE_FLOATS / (9 * channels * ow).max(1)).clamp(1, oh.max(1))
}

/// `W′[b, (a, ki, kj)] = W[a, b, 2 − ki, 2 − kj]` for `W` of shape `[na, nb, 3, 3]`.
fn flip_transpose(w: &[f32], na: usize, nb: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; w.len()];
    for a in 0..na {
        for b in 0..nb {
            for k in 0..9 {
                out[(b * na + a) * 9 + k] = w[(a * nb + b) * 9 + (8 - k)];
            }
        }
    }
    out
}

/// `x` `[c, h, w]` with a border of two zeros: `[c, h + 4, w + 4]` into `out`.
fn pad2<'a>(x: &[f32], channels: usize, h: usize, w: usize, out: &'a mut Padded) -> &'a [f32] {
    let (ph, pw) = (h + 4, w + 4);
    if out.shape != (channels, h, w) {
        out.shape = (channels, h, w);
        out.data.clear();
        out.data.resize(channels * ph * pw, 0.0);
    }
    for c in 0..channels {
        for i in 0..h {
            let src = &x[(c * h + i) * w..][..w];
            out.data[(c * ph + i + 2) * pw + 2..][..w].copy_from_slice(src);
        }
    }
    &out.data
}

/// Calls `f(i0, n, cols)` for each row tile of the valid 3×3 window over `x` `[c, h, w]`:
/// output rows from `i0`, `n` output positions, `cols` = im2col of that tile `[9c, n]`.
fn for_each_im2col_tile(
    x: &[f32],
    channels: usize,
    h: usize,
    w: usize,
    cols: &mut Vec<f32>,
    mut f: impl FnMut(usize, usize, &[f32]),
) {
    let (oh, ow) = (h - 2, w - 2);
    let rows = tile_rows(channels, oh, ow);
    cols.resize(9 * channels * rows * ow, 0.0);
    for i0 in (0..oh).step_by(rows) {
        let n = rows.min(oh - i0) * ow;
        let cols = &mut cols[..9 * channels * n];
        im2col(x, channels, h, w, i0, n / ow, cols);
        f(i0, n, cols);
    }
}

/// Which implementation a layer's products take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Path {
    /// The direct kernels of [`direct`] (AVX2 + FMA). They read the frame itself, so every
    /// correlation takes the gather form (over the input padded by 2); the adjoint form
    /// only saves im2col work.
    /// (Only the tests take it alone, to compare Winograd's layers with it.)
    #[cfg_attr(any(not(target_arch = "x86_64"), not(test)), allow(dead_code))]
    Direct(Lanes),
    /// Winograd F(2×2, 3×3) ([`winograd`]) where both channel counts are multiples of
    /// eight and at least 16, the direct kernels otherwise (AVX2 + FMA).
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    Winograd(Lanes),
    /// im2col + `gemm`.
    Im2col,
}

/// How many lanes the x86 kernels' independent sums run in: eight (AVX2), or sixteen
/// (AVX-512 F, `wide`) in the loops whose lanes are separate outputs. Both give the same
/// bits: each output's fused multiply-adds are the same and in the same order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
enum Lanes {
    /// AVX2's eight.
    Eight,
    /// AVX-512's sixteen.
    Sixteen,
}

impl Path {
    /// Winograd and the direct kernels where the CPU runs them (sixteen lanes wide where
    /// it has AVX-512 F, unless `DPL_AVX512=0`), im2col elsewhere.
    fn best() -> Self {
        #[cfg(target_arch = "x86_64")]
        if direct::available() {
            return Path::Winograd(if wide::chosen() {
                Lanes::Sixteen
            } else {
                Lanes::Eight
            });
        }
        Path::Im2col
    }
}

/// What a correlation does with its sums `S` in `out` `[co, P]`.
#[derive(Debug, Clone, Copy)]
enum Epilogue<'a> {
    /// `out += S`.
    Accumulate,
    /// `out = LeakyReLU(bias[o] + S)` (the slope, if any): a layer's forward.
    BiasLeaky(&'a [f32], Option<f32>),
}

/// The Winograd transform of a correlation's row-major weights `[co, 9 · channels]`,
/// once per layer call, where `path` takes that form for these channel counts.
fn winograd_filters(w: &[f32], (channels, co): (usize, usize), path: Path) -> Option<Vec<f32>> {
    #[cfg(target_arch = "x86_64")]
    if matches!(path, Path::Winograd(_)) && !w.is_empty() && winograd::applies(channels, co) {
        return Some(winograd::filters(w, channels, co));
    }
    let _ = (w, channels, co, path);
    None
}

/// LeakyReLU in place (`None`: identity).
fn leaky(values: &mut [f32], slope: Option<f32>) {
    if let Some(slope) = slope {
        for v in values.iter_mut() {
            if *v < 0.0 {
                *v *= slope;
            }
        }
    }
}

/// Valid 3×3 correlation of `x` `[c, h, w]` into `out` `[co, (h − 2)(w − 2)]`: the sums
/// `W[co, 9c] · im2col(x)` for row-major weights (and their Winograd transform, where
/// the caller made it once for its frames), finished as `epilogue` says; on AVX2 + FMA
/// Winograd's kernel where [`winograd::applies`] and the direct kernel ([`direct`])
/// elsewhere, the epilogue fused into their last pass; on other CPUs im2col + `gemm`.
fn correlate(
    (x, channels, h, w): (&[f32], usize, usize, usize),
    (weights, transformed): (Mat<'_>, Option<&[f32]>),
    out: &mut [f32],
    cols: &mut Vec<f32>,
    (epilogue, path): (Epilogue<'_>, Path),
) {
    assert!(
        weights.col_stride == 1 && weights.row_stride == weights.cols,
        "row-major weights"
    );
    #[cfg(not(target_arch = "x86_64"))]
    let _ = transformed;
    #[cfg(target_arch = "x86_64")]
    if let Path::Winograd(lanes) | Path::Direct(lanes) = path {
        let (input, co) = ((x, channels, h, w), weights.rows);
        if path == Path::Winograd(lanes) && winograd::applies(channels, co) {
            let own;
            let u = match transformed {
                Some(u) => u,
                None => {
                    own = winograd::filters(weights.data, channels, co);
                    &own
                }
            };
            winograd::correlate(input, (u, co), out, cols, (epilogue, lanes));
        } else {
            direct::correlate(input, (weights.data, co), out, cols, (epilogue, lanes));
        }
        return;
    }
    let plane = (h - 2) * (w - 2);
    if let Epilogue::BiasLeaky(bias, _) = epilogue {
        for (o, p) in out.chunks_mut(plane).enumerate() {
            p.fill(bias[o]);
        }
    }
    correlate_im2col(x, channels, h, w, weights, out, cols);
    if let Epilogue::BiasLeaky(_, slope) = epilogue {
        leaky(out, slope);
    }
}

/// [`correlate`] as im2col + `gemm`, row tile by row tile (CPUs without AVX2 and FMA).
fn correlate_im2col(
    x: &[f32],
    channels: usize,
    h: usize,
    w: usize,
    weights: Mat<'_>,
    out: &mut [f32],
    cols: &mut Vec<f32>,
) {
    let (oh, ow) = (h - 2, w - 2);
    for_each_im2col_tile(x, channels, h, w, cols, |i0, n, cols| {
        let cols = Mat::rows(cols, 9 * channels, n);
        matmul(&mut out[i0 * ow..], oh * ow, weights, cols, true);
    });
}

/// The weight gradient of [`correlate`]: `dw[co, 9c] += g[co, P] · im2col(x)ᵀ`, where `g`
/// is the gradient at the `(h − 2)(w − 2)` output positions. On AVX2 + FMA Winograd's
/// kernel where [`winograd::applies`] and the direct one ([`direct`]) elsewhere, on
/// other CPUs im2col + `gemm`.
fn correlate_weight_grad(
    (x, channels, h, w): (&[f32], usize, usize, usize),
    g: &[f32],
    dw: &mut [f32],
    cols: &mut Vec<f32>,
    path: Path,
) {
    #[cfg(target_arch = "x86_64")]
    if let Path::Winograd(lanes) | Path::Direct(lanes) = path {
        let co = g.len() / ((h - 2) * (w - 2));
        if path == Path::Winograd(lanes) && winograd::applies(channels, co) {
            winograd::weight_grad((g, co), (x, channels, h, w), dw, (cols, lanes));
        } else {
            direct::weight_grad((g, co), (x, channels, h, w), dw, (cols, lanes));
        }
        return;
    }
    weight_grad_im2col(x, channels, h, w, g, dw, cols);
}

/// [`correlate_weight_grad`] as im2col + `gemm` (CPUs without AVX2 and FMA).
fn weight_grad_im2col(
    x: &[f32],
    channels: usize,
    h: usize,
    w: usize,
    g: &[f32],
    dw: &mut [f32],
    cols: &mut Vec<f32>,
) {
    let (ow, p) = (w - 2, (h - 2) * (w - 2));
    let co = g.len() / p;
    for_each_im2col_tile(x, channels, h, w, cols, |i0, n, cols| {
        let g = Mat::strided(&g[i0 * ow..], co, n, p);
        matmul(
            dw,
            9 * channels,
            g,
            Mat::rows(cols, 9 * channels, n).t(),
            true,
        );
    });
}

/// The adjoint form of a valid correlation, accumulated into `out` `[co, h + 2, w + 2]`:
/// `out += col2im(Wᵀ[9co, c] · x)` for `x` `[c, h·w]`, row tile by row tile. Cheaper than
/// [`correlate`] on the padded input when the output has fewer channels than `x`.
fn scatter(
    x: &[f32],
    h: usize,
    w: usize,
    weights_t: Mat<'_>,
    co: usize,
    out: &mut [f32],
    cols: &mut Vec<f32>,
) {
    let c = weights_t.cols;
    let p = h * w;
    let rows = tile_rows(co, h, w);
    cols.resize(9 * co * rows * w, 0.0);
    for i0 in (0..h).step_by(rows) {
        let r = rows.min(h - i0);
        let n = r * w;
        let cols = &mut cols[..9 * co * n];
        matmul(
            cols,
            n,
            weights_t,
            Mat::strided(&x[i0 * w..], c, n, p),
            false,
        );
        col2im(cols, co, h + 2, w + 2, i0, r, out);
    }
}

/// The adjoint of [`im2col`]: `x[c, i + ki, j + kj] += cols[(c, ki, kj), (i − i0, j)]`.
fn col2im(
    cols: &[f32],
    channels: usize,
    h: usize,
    w: usize,
    i0: usize,
    rows: usize,
    x: &mut [f32],
) {
    let ow = w - 2;
    let p = rows * ow;
    for c in 0..channels {
        let plane = &mut x[c * h * w..(c + 1) * h * w];
        for ki in 0..3 {
            for kj in 0..3 {
                let row = &cols[((c * 3 + ki) * 3 + kj) * p..][..p];
                for i in 0..rows {
                    let dst = &mut plane[(i0 + i + ki) * w + kj..][..ow];
                    for (d, s) in dst.iter_mut().zip(&row[i * ow..(i + 1) * ow]) {
                        *d += s;
                    }
                }
            }
        }
    }
}

/// `cols[(c, ki, kj), (i − i0, j)] = x[c, i + ki, j + kj]` for the output rows
/// `i0 .. i0 + rows` of a 3×3 window over a `[c, h, w]` frame.
fn im2col(
    x: &[f32],
    channels: usize,
    h: usize,
    w: usize,
    i0: usize,
    rows: usize,
    cols: &mut [f32],
) {
    let ow = w - 2;
    let p = rows * ow;
    for c in 0..channels {
        let plane = &x[c * h * w..(c + 1) * h * w];
        for ki in 0..3 {
            for kj in 0..3 {
                let row = &mut cols[((c * 3 + ki) * 3 + kj) * p..][..p];
                for i in 0..rows {
                    let src = &plane[(i0 + i + ki) * w + kj..][..ow];
                    row[i * ow..(i + 1) * ow].copy_from_slice(src);
                }
            }
        }
    }
}

/// A matrix view over a slice: `rows × cols` with explicit strides.
#[derive(Debug, Clone, Copy)]
struct Mat<'a> {
    data: &'a [f32],
    rows: usize,
    cols: usize,
    row_stride: usize,
    col_stride: usize,
}

impl<'a> Mat<'a> {
    /// A row-major `rows × cols` matrix.
    fn rows(data: &'a [f32], rows: usize, cols: usize) -> Self {
        Self {
            data,
            rows,
            cols,
            row_stride: cols,
            col_stride: 1,
        }
    }

    /// A `rows × cols` matrix whose rows start `row_stride` apart.
    fn strided(data: &'a [f32], rows: usize, cols: usize, row_stride: usize) -> Self {
        Self {
            data,
            rows,
            cols,
            row_stride,
            col_stride: 1,
        }
    }

    /// The transpose (a view).
    fn t(self) -> Self {
        Self {
            data: self.data,
            rows: self.cols,
            cols: self.rows,
            row_stride: self.col_stride,
            col_stride: self.row_stride,
        }
    }

    /// Every element the view can address lies in `data`.
    fn in_bounds(&self) -> bool {
        self.rows == 0
            || self.cols == 0
            || (self.rows - 1) * self.row_stride + (self.cols - 1) * self.col_stride
                < self.data.len()
    }
}

/// `dst = lhs · rhs` (or `dst += lhs · rhs` with `accumulate`), `dst` row-major with rows
/// `dst_stride` apart.
fn matmul(dst: &mut [f32], dst_stride: usize, lhs: Mat<'_>, rhs: Mat<'_>, accumulate: bool) {
    let (m, k, n) = (lhs.rows, lhs.cols, rhs.cols);
    assert_eq!(rhs.rows, k, "inner dimensions");
    assert!(dst_stride >= n, "destination stride");
    assert!(
        lhs.in_bounds() && rhs.in_bounds(),
        "matrix views out of bounds: {}×{} (stride {}, {}) of {}, {}×{} (stride {}, {}) of {}",
        lhs.rows,
        lhs.cols,
        lhs.row_stride,
        lhs.col_stride,
        lhs.data.len(),
        rhs.rows,
        rhs.cols,
        rhs.row_stride,
        rhs.col_stride,
        rhs.data.len()
    );
    if m == 0 || n == 0 {
        return;
    }
    assert!((m - 1) * dst_stride + n <= dst.len(), "destination size");
    if k == 0 {
        if !accumulate {
            for row in dst.chunks_mut(dst_stride).take(m) {
                row[..n].fill(0.0);
            }
        }
        return;
    }
    gemm_call(dst, dst_stride, (m, n, k), lhs, rhs, accumulate);
}

#[allow(unsafe_code)]
fn gemm_call(
    dst: &mut [f32],
    dst_stride: usize,
    (m, n, k): (usize, usize, usize),
    lhs: Mat<'_>,
    rhs: Mat<'_>,
    accumulate: bool,
) {
    let s = |v: usize| v as isize;
    // SAFETY: `matmul` checked that every element addressed by the views (rows × cols with
    // their strides) lies inside `lhs.data` / `rhs.data`, and that `dst` holds the m × n
    // result with rows `dst_stride` apart; the three slices are distinct borrows, so
    // nothing aliases.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            s(dst_stride),
            accumulate,
            lhs.data.as_ptr(),
            s(lhs.col_stride),
            s(lhs.row_stride),
            rhs.data.as_ptr(),
            s(rhs.col_stride),
            s(rhs.row_stride),
            1.0f32,
            1.0f32,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Direct (loop) convolution, the definition.
    fn direct(layer: &Conv3x3, frames: usize, x: &[f32], w: &[f32], b: &[f32]) -> Vec<f32> {
        let (ci, co, h, wd) = (
            layer.channels_in,
            layer.channels_out,
            layer.height,
            layer.width,
        );
        let (oh, ow) = (layer.out_height(), layer.out_width());
        let mut y = vec![0.0f32; frames * layer.out_len()];
        for f in 0..frames {
            for o in 0..co {
                for i in 0..oh {
                    for j in 0..ow {
                        let mut acc = b[o] as f64;
                        for c in 0..ci {
                            for ki in 0..3 {
                                for kj in 0..3 {
                                    let (xi, xj, wv) = match layer.kind {
                                        ConvKind::Conv => (
                                            i as isize + ki as isize,
                                            j as isize + kj as isize,
                                            w[((o * ci + c) * 3 + ki) * 3 + kj],
                                        ),
                                        ConvKind::Transposed => (
                                            i as isize - ki as isize,
                                            j as isize - kj as isize,
                                            w[((c * co + o) * 3 + ki) * 3 + kj],
                                        ),
                                    };
                                    if xi < 0 || xj < 0 || xi >= h as isize || xj >= wd as isize {
                                        continue;
                                    }
                                    let xv = x[((f * ci + c) * h + xi as usize) * wd + xj as usize];
                                    acc += (xv * wv) as f64;
                                }
                            }
                        }
                        let mut v = acc as f32;
                        if let Some(s) = layer.slope
                            && v < 0.0
                        {
                            v *= s;
                        }
                        y[((f * co + o) * oh + i) * ow + j] = v;
                    }
                }
            }
        }
        y
    }

    fn values(n: usize, seed: u32) -> Vec<f32> {
        (0..n)
            .map(|i| {
                let v = (i as u32).wrapping_mul(2_654_435_761).wrapping_add(seed) >> 8;
                (v % 2000) as f32 / 1000.0 - 1.0
            })
            .collect()
    }

    /// The lane counts this CPU runs: eight, and sixteen where it has AVX-512 F.
    #[cfg(target_arch = "x86_64")]
    fn all_lanes() -> Vec<Lanes> {
        if super::wide::supported() {
            vec![Lanes::Eight, Lanes::Sixteen]
        } else {
            vec![Lanes::Eight]
        }
    }

    /// Each layer on every path: Winograd's and the direct kernels where the CPU runs
    /// them (eight lanes, and sixteen where it has AVX-512 F), and im2col + `gemm`, the
    /// other CPUs' path.
    fn with_paths(layers: impl IntoIterator<Item = Conv3x3>) -> Vec<(Conv3x3, Path)> {
        let mut paths = vec![Path::Im2col];
        #[cfg(target_arch = "x86_64")]
        if super::direct::available() {
            for lanes in all_lanes() {
                paths.extend([Path::Winograd(lanes), Path::Direct(lanes)]);
            }
        }
        layers
            .into_iter()
            .flat_map(|l| paths.iter().map(move |&p| (l, p)))
            .collect()
    }

    fn layers() -> Vec<Conv3x3> {
        let mut out = Vec::new();
        for kind in [ConvKind::Conv, ConvKind::Transposed] {
            for slope in [None, Some(0.3)] {
                out.push(Conv3x3 {
                    kind,
                    channels_in: 3,
                    channels_out: 5,
                    height: 7,
                    width: 9,
                    slope,
                });
            }
        }
        out
    }

    #[test]
    fn forward_matches_the_direct_definition() {
        // Many channels and wide rows: several row tiles, the last one partial.
        let tiled = [ConvKind::Conv, ConvKind::Transposed].map(|kind| Conv3x3 {
            kind,
            channels_in: 40,
            channels_out: 40,
            height: 70,
            width: 80,
            slope: Some(0.3),
        });
        assert!(
            tiled
                .iter()
                .all(|l| tile_rows(40, l.height, l.width) < l.height - 2)
        );
        for (layer, path) in with_paths(layers().into_iter().chain(tiled)) {
            let frames = 6;
            let x = values(frames * layer.in_len(), 1);
            let w = values(layer.weight_len(), 2);
            let b = values(layer.channels_out, 3);
            let fast = layer.forward_on(frames, (&x, &w, &b), path);
            let slow = direct(&layer, frames, &x, &w, &b);
            for (a, e) in fast.iter().zip(&slow) {
                assert!((a - e).abs() < 1e-4, "{layer:?}: {a} vs {e}");
            }
        }
    }

    /// Gradients of the linear layers against central finite differences of L = Σ y ⊙ r
    /// (the LeakyReLU's kink would spoil differences; it is checked separately below).
    #[test]
    fn backward_matches_finite_differences() {
        for (layer, path) in with_paths(layers().into_iter().filter(|l| l.slope.is_none())) {
            let frames = 5; // crosses a chunk boundary
            let x = values(frames * layer.in_len(), 4);
            let w = values(layer.weight_len(), 5);
            let b = values(layer.channels_out, 6);
            let r = values(frames * layer.out_len(), 7);
            let loss = |x: &[f32], w: &[f32], b: &[f32]| -> f64 {
                direct(&layer, frames, x, w, b)
                    .iter()
                    .zip(&r)
                    .map(|(y, r)| (*y as f64) * (*r as f64))
                    .sum()
            };
            let y = layer.forward_on(frames, (&x, &w, &b), path);
            let g = layer.backward_on(frames, (&x, &w, &y, &r), true, path);
            let eps = 1e-2f32;
            let numeric = |which: usize, i: usize| {
                let (mut xp, mut wp, mut bp) = (x.clone(), w.clone(), b.clone());
                let (mut xm, mut wm, mut bm) = (x.clone(), w.clone(), b.clone());
                match which {
                    0 => {
                        xp[i] += eps;
                        xm[i] -= eps;
                    }
                    1 => {
                        wp[i] += eps;
                        wm[i] -= eps;
                    }
                    _ => {
                        bp[i] += eps;
                        bm[i] -= eps;
                    }
                }
                (loss(&xp, &wp, &bp) - loss(&xm, &wm, &bm)) / (2.0 * eps as f64)
            };
            for i in (0..x.len()).step_by(7) {
                let n = numeric(0, i);
                assert!(
                    (g.input[i] as f64 - n).abs() < 2e-2,
                    "{layer:?} dx[{i}] {} vs {n}",
                    g.input[i]
                );
            }
            for i in 0..w.len() {
                let n = numeric(1, i);
                assert!((g.weight[i] as f64 - n).abs() < 5e-2, "{layer:?} dw[{i}]");
            }
            for i in 0..b.len() {
                let n = numeric(2, i);
                assert!((g.bias[i] as f64 - n).abs() < 5e-2, "{layer:?} db[{i}]");
            }
        }
    }

    /// With the activation, the gradients are the linear layer's for dY ⊙ LeakyReLU′(Y).
    #[test]
    fn activation_gradient_is_the_masked_linear_gradient() {
        for (layer, path) in with_paths(layers().into_iter().filter(|l| l.slope.is_some())) {
            let linear = Conv3x3 {
                slope: None,
                ..layer
            };
            let frames = 5;
            let x = values(frames * layer.in_len(), 12);
            let w = values(layer.weight_len(), 13);
            let b = values(layer.channels_out, 14);
            let dy = values(frames * layer.out_len(), 15);
            let y = layer.forward_on(frames, (&x, &w, &b), path);
            let z = linear.forward_on(frames, (&x, &w, &b), path);
            for (a, z) in y.iter().zip(&z) {
                let expect = if *z < 0.0 { 0.3 * z } else { *z };
                assert!((a - expect).abs() < 1e-6);
            }
            let masked: Vec<f32> = dy
                .iter()
                .zip(&y)
                .map(|(g, y)| if *y > 0.0 { *g } else { 0.3 * g })
                .collect();
            let g = layer.backward_on(frames, (&x, &w, &y, &dy), true, path);
            let e = linear.backward_on(frames, (&x, &w, &z, &masked), true, path);
            assert_eq!(g, e, "{layer:?}");
        }
    }

    /// A valid correlation's output `(o, i, j)` by its definition, in f64: `Σ_{ch, k}
    /// wt[o, ch, k] · x[ch, i + k / 3, j + k % 3]` for `x` `[c, h, w]`, `wt` `[co, c, 9]`.
    #[cfg(target_arch = "x86_64")]
    fn correlation_at(
        x: &[f32],
        wt: &[f32],
        (c, h, w): (usize, usize, usize),
        (o, i, j): (usize, usize, usize),
    ) -> f64 {
        let mut e = 0.0f64;
        for ch in 0..c {
            for k in 0..9 {
                let xv = x[(ch * h + i + k / 3) * w + j + k % 3] as f64;
                e += wt[(o * c + ch) * 9 + k] as f64 * xv;
            }
        }
        e
    }

    /// A weight gradient's `(a, b, k)` by its definition, in f64: `Σᵢⱼ g[a, i, j] · x[b,
    /// i + k / 3, j + k % 3]` for `x` `[·, h, w]` and `g` `[·, h − 2, w − 2]`.
    #[cfg(target_arch = "x86_64")]
    fn weight_grad_at(
        g: &[f32],
        x: &[f32],
        (h, w): (usize, usize),
        (a, b, k): (usize, usize, usize),
    ) -> f64 {
        let (oh, ow) = (h - 2, w - 2);
        let mut e = 0.0f64;
        for i in 0..oh {
            for j in 0..ow {
                let gv = g[(a * oh + i) * ow + j] as f64;
                e += gv * x[(b * h + i + k / 3) * w + j + k % 3] as f64;
            }
        }
        e
    }

    /// Shapes for the direct kernels: rows that end inside and at a vector of eight, one,
    /// two and three vectors of 24 per row, channel blocks of four and a remainder, and a
    /// 3×3 frame (no vector at all).
    /// Channel counts that make every block width of the kernels (1 to 6 rows), and a
    /// larger frame (38 · 40 positions).
    const DIRECT_SHAPES: [(usize, usize, usize, usize); 9] = [
        (8, 3, 12, 20),
        (7, 3, 9, 12),
        (5, 4, 9, 21),
        (3, 2, 3, 3),
        (16, 7, 11, 10),
        (4, 16, 8, 66),
        (1, 2, 5, 7),
        (2, 3, 6, 9),
        (6, 2, 40, 40),
    ];

    /// The direct AVX2 correlation against the im2col + `gemm` form and the definition.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn direct_correlation_matches_im2col_and_the_definition() {
        if !super::direct::available() {
            return;
        }
        let shapes = DIRECT_SHAPES
            .iter()
            .flat_map(|&s| all_lanes().into_iter().map(move |l| (s, l)));
        for ((co, c, h, w), lanes) in shapes {
            let (oh, ow) = (h - 2, w - 2);
            let x = values(c * h * w, 23);
            let wt = values(co * 9 * c, 24);
            let start = values(co * oh * ow, 25);
            let mut direct = start.clone();
            let (input, weights) = ((&x[..], c, h, w), (&wt[..], co));
            let accumulate = (Epilogue::Accumulate, lanes);
            super::direct::correlate(input, weights, &mut direct, &mut Vec::new(), accumulate);
            let mut gemm = start.clone();
            let weights = Mat::rows(&wt, co, 9 * c);
            correlate_im2col(&x, c, h, w, weights, &mut gemm, &mut Vec::new());
            for o in 0..co {
                for p in 0..oh * ow {
                    let (i, j) = (p / ow, p % ow);
                    let e = start[o * oh * ow + p] as f64
                        + correlation_at(&x, &wt, (c, h, w), (o, i, j));
                    let idx = o * oh * ow + p;
                    let tol = 1e-4 * (1.0 + e.abs());
                    assert!(
                        (direct[idx] as f64 - e).abs() < tol,
                        "{co} {c} {h}×{w} [{idx}]"
                    );
                    assert!(
                        (gemm[idx] as f64 - e).abs() < tol,
                        "{co} {c} {h}×{w} [{idx}]"
                    );
                }
            }
        }
    }

    /// The direct AVX2 weight gradient against the im2col + `gemm` form and the
    /// definition.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn direct_weight_gradient_matches_im2col_and_the_definition() {
        if !super::direct::available() {
            return;
        }
        let shapes = DIRECT_SHAPES
            .iter()
            .flat_map(|&s| all_lanes().into_iter().map(move |l| (s, l)));
        for ((na, nb, h, w), lanes) in shapes {
            let (oh, ow) = (h - 2, w - 2);
            let g = values(na * oh * ow, 20);
            let x = values(nb * h * w, 21);
            let start = values(na * nb * 9, 22);
            let mut direct = start.clone();
            let scratch = (&mut Vec::new(), lanes);
            super::direct::weight_grad((&g, na), (&x, nb, h, w), &mut direct, scratch);
            let mut gemm = start.clone();
            weight_grad_im2col(&x, nb, h, w, &g, &mut gemm, &mut Vec::new());
            for a in 0..na {
                for b in 0..nb {
                    for k in 0..9 {
                        let e = start[(a * nb + b) * 9 + k] as f64
                            + weight_grad_at(&g, &x, (h, w), (a, b, k));
                        let idx = (a * nb + b) * 9 + k;
                        let tol = 1e-4 * (1.0 + e.abs());
                        assert!(
                            (direct[idx] as f64 - e).abs() < tol,
                            "{na} {nb} {h}×{w} [{idx}]"
                        );
                        assert!(
                            (gemm[idx] as f64 - e).abs() < tol,
                            "{na} {nb} {h}×{w} [{idx}]"
                        );
                    }
                }
            }
        }
    }

    /// The kernels' channel blocks do not change a value: each output channel (each row
    /// of the weight gradient) computed alone with eight lanes gives the same bits as in
    /// its block, with eight lanes and with sixteen.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_channel_blocks_do_not_change_the_bits() {
        if !super::direct::available() {
            return;
        }
        let shapes = DIRECT_SHAPES
            .iter()
            .flat_map(|&s| all_lanes().into_iter().map(move |l| (s, l)));
        for ((n, c, h, w), lanes) in shapes {
            let (oh, ow) = (h - 2, w - 2);
            let plane = oh * ow;
            let x = values(c * h * w, 26);
            let wt = values(n * 9 * c, 27);
            let mut together = vec![0.0; n * plane];
            let input = (&x[..], c, h, w);
            let add = (Epilogue::Accumulate, lanes);
            super::direct::correlate(input, (&wt, n), &mut together, &mut Vec::new(), add);
            let g = values(n * plane, 28);
            let mut dw = vec![0.0; n * c * 9];
            super::direct::weight_grad((&g, n), input, &mut dw, (&mut Vec::new(), lanes));
            let (add, eight) = ((Epilogue::Accumulate, Lanes::Eight), Lanes::Eight);
            for o in 0..n {
                let mut alone = vec![0.0; plane];
                let row = &wt[o * 9 * c..(o + 1) * 9 * c];
                super::direct::correlate(input, (row, 1), &mut alone, &mut Vec::new(), add);
                let at = format!("{n} {c} {h}×{w} {lanes:?}");
                assert_eq!(alone, together[o * plane..(o + 1) * plane], "{at}");
                let mut dw_row = vec![0.0; c * 9];
                let g_row = &g[o * plane..(o + 1) * plane];
                let scratch = (&mut Vec::new(), eight);
                super::direct::weight_grad((g_row, 1), input, &mut dw_row, scratch);
                assert_eq!(dw_row, dw[o * c * 9..(o + 1) * c * 9], "{at}");
            }
        }
    }

    /// Whole layers of the model's channel counts (the image path of Table I at 20 px and
    /// an odd width), forward and backward: sixteen lanes give the eight lanes' bits.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn sixteen_lanes_give_the_eight_lanes_bits() {
        if !super::wide::supported() {
            eprintln!("no AVX-512 F on this CPU: only the eight-lane kernels run here");
            return;
        }
        let conv = |(ci, co): (usize, usize), side: usize| Conv3x3 {
            kind: ConvKind::Conv,
            channels_in: ci,
            channels_out: co,
            height: side,
            width: side + 1,
            slope: Some(0.3),
        };
        let deconv = |channels, side| Conv3x3 {
            kind: ConvKind::Transposed,
            ..conv(channels, side)
        };
        let layers = [
            conv((3, 16), 20),
            conv((16, 32), 18),
            conv((32, 8), 16),
            deconv((8, 32), 14),
            deconv((32, 16), 16),
            deconv((16, 3), 18),
        ];
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for (i, layer) in layers.iter().enumerate() {
            let frames = 5;
            let seed = 50 + 4 * i as u32;
            let x = values(frames * layer.in_len(), seed);
            let w = values(layer.weight_len(), seed + 1);
            let b = values(layer.channels_out, seed + 2);
            let dy = values(frames * layer.out_len(), seed + 3);
            let run = |lanes| {
                let path = Path::Winograd(lanes);
                let y = layer.forward_on(frames, (&x, &w, &b), path);
                let g = layer.backward_on(frames, (&x, &w, &y, &dy), true, path);
                (y, g)
            };
            let ((y8, g8), (y16, g16)) = (run(Lanes::Eight), run(Lanes::Sixteen));
            assert_eq!(bits(&y8), bits(&y16), "{layer:?} y");
            assert_eq!(bits(&g8.input), bits(&g16.input), "{layer:?} dx");
            assert_eq!(bits(&g8.weight), bits(&g16.weight), "{layer:?} dw");
            assert_eq!(bits(&g8.bias), bits(&g16.bias), "{layer:?} db");
        }
    }

    /// The bias gradient's plane sums, eight planes side by side, are the bits of one
    /// running sum per plane (for any count of planes, a partial group of eight included).
    #[test]
    fn plane_sums_are_the_running_sums() {
        for (planes, plane) in [(1, 7), (3, 5), (8, 9), (13, 4), (32, 33)] {
            let terms = values(planes * plane, 29);
            let mut sums = values(planes, 30);
            let expected: Vec<f32> = sums
                .iter()
                .zip(terms.chunks(plane))
                .map(|(s, p)| s + p.iter().sum::<f32>())
                .collect();
            add_plane_sums(&terms, plane, &mut sums);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&sums), bits(&expected), "{planes} planes of {plane}");
        }
    }

    /// Without the input gradient the weight and bias gradients are the same bits.
    #[test]
    fn skipping_the_input_gradient_leaves_the_parameter_gradients() {
        for (layer, path) in with_paths(layers()) {
            let frames = 6;
            let x = values(frames * layer.in_len(), 16);
            let w = values(layer.weight_len(), 17);
            let b = values(layer.channels_out, 18);
            let dy = values(frames * layer.out_len(), 19);
            let y = layer.forward_on(frames, (&x, &w, &b), path);
            let all = layer.backward_on(frames, (&x, &w, &y, &dy), true, path);
            let params = layer.backward_on(frames, (&x, &w, &y, &dy), false, path);
            assert!(params.input.is_empty(), "{layer:?}");
            assert_eq!(all.input.len(), x.len(), "{layer:?}");
            assert_eq!(params.weight, all.weight, "{layer:?}");
            assert_eq!(params.bias, all.bias, "{layer:?}");
        }
    }

    /// For the direct kernels (4 → 6 channels) and Winograd's (16 → 24, both kinds).
    #[test]
    fn results_do_not_depend_on_the_thread_count() {
        let layer = |kind, channels_in, channels_out| Conv3x3 {
            kind,
            channels_in,
            channels_out,
            height: 12,
            width: 10,
            slope: Some(0.3),
        };
        let layers = [
            layer(ConvKind::Conv, 4, 6),
            layer(ConvKind::Conv, 16, 24),
            layer(ConvKind::Transposed, 16, 24),
        ];
        for layer in layers {
            thread_count_leaves_the_bits(layer);
        }
    }

    fn thread_count_leaves_the_bits(layer: Conv3x3) {
        let frames = 11;
        let x = values(frames * layer.in_len(), 8);
        let w = values(layer.weight_len(), 9);
        let b = values(layer.channels_out, 10);
        let dy = values(frames * layer.out_len(), 11);
        let run = |threads: usize, path: Path| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .map(|pool| {
                    pool.install(|| {
                        let y = layer.forward_on(frames, (&x, &w, &b), path);
                        let g = layer.backward_on(frames, (&x, &w, &y, &dy), true, path);
                        (y, g)
                    })
                })
        };
        for path in [Path::best(), Path::Im2col] {
            let (Ok(one), Ok(three)) = (run(1, path), run(3, path)) else {
                panic!("thread pools");
            };
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&one.0), bits(&three.0), "{layer:?}");
            assert_eq!(bits(&one.1.input), bits(&three.1.input), "{layer:?}");
            assert_eq!(bits(&one.1.weight), bits(&three.1.weight), "{layer:?}");
            assert_eq!(bits(&one.1.bias), bits(&three.1.bias), "{layer:?}");
        }
    }

    /// Shapes for Winograd's kernels `(co, c, h, w)`: one tile with three of its four
    /// outputs past the edge, odd outputs, rows narrower than a vector, exactly one vector
    /// and a vector and a part, both product blocks (co 16 and 24), more tiles than a block.
    #[cfg(target_arch = "x86_64")]
    const WINOGRAD_SHAPES: [(usize, usize, usize, usize); 6] = [
        (16, 16, 3, 3),
        (24, 16, 7, 9),
        (16, 24, 7, 7),
        (16, 32, 12, 10),
        (24, 16, 9, 14),
        (32, 16, 20, 21),
    ];

    /// Winograd's correlation (onto a start, and with the bias and LeakyReLU) and weight
    /// gradient against the definition, in f64.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn winograd_matches_the_definition() {
        if !super::direct::available() {
            return;
        }
        let shapes = WINOGRAD_SHAPES
            .iter()
            .flat_map(|&s| all_lanes().into_iter().map(move |l| (s, l)));
        for ((co, c, h, w), lanes) in shapes {
            let (oh, ow) = (h - 2, w - 2);
            let x = values(c * h * w, 31);
            let wt = values(co * 9 * c, 32);
            let start = values(co * oh * ow, 33);
            let bias = values(co, 34);
            let u = super::winograd::filters(&wt, c, co);
            let (mut sums, mut activated) = (start.clone(), vec![f32::NAN; co * oh * ow]);
            let input = (&x[..], c, h, w);
            let scratch = &mut Vec::new();
            let add = (Epilogue::Accumulate, lanes);
            super::winograd::correlate(input, (&u, co), &mut sums, scratch, add);
            let leaky = (Epilogue::BiasLeaky(&bias, Some(0.3)), lanes);
            super::winograd::correlate(input, (&u, co), &mut activated, scratch, leaky);
            for (o, b) in bias.iter().enumerate() {
                for p in 0..oh * ow {
                    let (i, j) = (p / ow, p % ow);
                    let e = correlation_at(&x, &wt, (c, h, w), (o, i, j));
                    let idx = o * oh * ow + p;
                    let tol = 1e-4 * (1.0 + e.abs());
                    let accumulated = start[idx] as f64 + e;
                    assert!(
                        (sums[idx] as f64 - accumulated).abs() < tol,
                        "{co} {c} {h}×{w}"
                    );
                    let z = *b as f64 + e;
                    let expected = if z < 0.0 { 0.3 * z } else { z };
                    let got = activated[idx] as f64;
                    assert!((got - expected).abs() < tol, "{co} {c} {h}×{w} [{idx}]");
                }
            }
            // The weight gradient: g `[co, oh, ow]` against x `[c, h, w]`.
            let g = values(co * oh * ow, 35);
            let dw_start = values(co * c * 9, 36);
            let mut dw = dw_start.clone();
            super::winograd::weight_grad((&g, co), input, &mut dw, (scratch, lanes));
            for (idx, got) in dw.iter().enumerate() {
                let (a, b, k) = (idx / (9 * c), idx / 9 % c, idx % 9);
                let e = dw_start[idx] as f64 + weight_grad_at(&g, &x, (h, w), (a, b, k));
                let tol = 1e-4 * (1.0 + e.abs());
                assert!((*got as f64 - e).abs() < tol, "dw {co} {c} {h}×{w} [{idx}]");
            }
        }
    }

    /// Winograd's register blocks do not change a value: the first output channels of a
    /// wider correlation (another product block) and the first rows and columns of a
    /// wider weight gradient are the bits of the narrower ones.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn winograd_blocks_do_not_change_the_bits() {
        if !super::direct::available() {
            return;
        }
        let (c, h, w) = (16, 11, 13);
        let plane = (h - 2) * (w - 2);
        let x = values(c * h * w, 37);
        let wt = values(48 * 9 * c, 38);
        let input = (&x[..], c, h, w);
        let run = |co: usize| {
            let mut out = vec![0.0; co * plane];
            let u = super::winograd::filters(&wt[..co * 9 * c], c, co);
            let add = (Epilogue::Accumulate, Lanes::Eight);
            super::winograd::correlate(input, (&u, co), &mut out, &mut Vec::new(), add);
            out
        };
        // 24 channels take the 12 × 8 block, 48 the 6 × 16 one.
        assert_eq!(run(24), run(48)[..24 * plane]);
        let xs = values(24 * h * w, 39);
        let g = values(32 * plane, 40);
        let grad = |na: usize, nb: usize| {
            let mut dw = vec![0.0; na * nb * 9];
            let frame = (&xs[..nb * h * w], nb, h, w);
            let scratch = (&mut Vec::new(), Lanes::Eight);
            super::winograd::weight_grad((&g[..na * plane], na), frame, &mut dw, scratch);
            dw
        };
        let (narrow, wide) = (grad(16, 16), grad(32, 24));
        for a in 0..16 {
            for b in 0..16 {
                let (n, v) = ((a * 16 + b) * 9, (a * 24 + b) * 9);
                assert_eq!(narrow[n..n + 9], wide[v..v + 9], "dw[{a}, {b}]");
            }
        }
    }

    /// Layers whose correlations take Winograd's form give the direct kernels' values
    /// (forward and every gradient, both kinds, within float rounding).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn winograd_layers_agree_with_the_direct_kernels() {
        if !super::direct::available() {
            return;
        }
        for kind in [ConvKind::Conv, ConvKind::Transposed] {
            let layer = Conv3x3 {
                kind,
                channels_in: 16,
                channels_out: 24,
                height: 10,
                width: 11,
                slope: Some(0.3),
            };
            let frames = 5;
            let x = values(frames * layer.in_len(), 41);
            let w = values(layer.weight_len(), 42);
            let b = values(layer.channels_out, 43);
            let dy = values(frames * layer.out_len(), 44);
            let run = |path| {
                let y = layer.forward_on(frames, (&x, &w, &b), path);
                let g = layer.backward_on(frames, (&x, &w, &y, &dy), true, path);
                (y, g)
            };
            let eight = (Path::Winograd(Lanes::Eight), Path::Direct(Lanes::Eight));
            let ((y, g), (ye, ge)) = (run(eight.0), run(eight.1));
            let close = |a: &[f32], e: &[f32], what: &str| {
                let scale = e.iter().fold(0.0f32, |m, v| m.max(v.abs()));
                for (a, e) in a.iter().zip(e) {
                    assert!((a - e).abs() <= 1e-5 * scale, "{kind:?} {what}: {a} vs {e}");
                }
            };
            close(&y, &ye, "y");
            close(&g.input, &ge.input, "dx");
            close(&g.weight, &ge.weight, "dw");
            close(&g.bias, &ge.bias, "db");
        }
    }
}
