//! Direct 3×3 kernels on AVX2 + FMA, without the im2col matrix: the valid correlation
//! `out[o, i, j] += Σ_{c, ki, kj} W[o, (c, ki, kj)] · x[c, i + ki, j + kj]` (every
//! forward and input gradient of the model's layers is one, see the parent module) and
//! its weight gradient `dw[a, b, (ki, kj)] += Σᵢⱼ g[a, i, j] · x[b, i + ki, j + kj]`.
//!
//! The im2col form (one `gemm` over a 9·c-row matrix) uses each element of that matrix
//! only as often as the other side has channels: with 3 or 8 channels on one side (conv1's
//! image, conv3's and deconv1's 8 maps, deconv3's 3) it is bound by writing and packing
//! the matrix, at a third to a half of the other layers' rate. Here both products read
//! shifted rows of `x` straight from the frame: a `w`-wide layout (two padding columns
//! per row) makes each tap one sweep over `(h − 2) · w` consecutive positions, eight at a
//! time, with up to 12 accumulators in registers: the correlation holds up to 6 output
//! channels × 2 vectors (with 4 × 3, the 12 sums, 3 shifted loads and a weight took all 16
//! registers and the compiler spilled to the stack: conv2's forward took 1.3× as long),
//! the weight gradient 4 rows × 3 taps. Every output sums its terms in one fixed order
//! whatever the block, so the results do not depend on the blocking or the thread count;
//! they differ from the `gemm` form's in the last bits (another order). With AVX-512 F
//! the loops take sixteen lanes (`super::wide`: sixteen positions, or two rows' eight for
//! the weight gradient), the same bits.

// The module is the intrinsics: each unsafe block says why it is sound.
#![allow(unsafe_code)]

use super::{Epilogue, Lanes};
use std::arch::x86_64::{
    __m256, _mm_add_ps, _mm_cvtss_f32, _mm_hadd_ps, _mm256_broadcast_ss, _mm256_castps256_ps128,
    _mm256_extractf128_ps, _mm256_fmadd_ps, _mm256_loadu_ps, _mm256_setzero_ps, _mm256_storeu_ps,
};

/// Whether this CPU runs the kernel (AVX2 and FMA; checked once, then cached by std).
pub(super) fn available() -> bool {
    is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")
}

/// `dw[a, b, (ki, kj)] += Σᵢⱼ g[a, i, j] · x[b, i + ki, j + kj]` for `g` `[na, h − 2,
/// w − 2]`, `x` `[nb, h, w]` and `dw` `[na, nb, 3, 3]`; `wide` is scratch space.
///
/// `g` is first laid out `w` wide (zeros in its last two columns), so that each tap is one
/// sweep over `(h − 2) · w` consecutive positions of `x`'s plane: no row ends inside the
/// loop. The padded columns meet `x`'s wrapped-around values times zero. With
/// [`Lanes::Sixteen`] two rows of `g` share a vector ([`super::wide::weight_block`]), the
/// same bits.
///
/// # Panics
/// If a buffer is shorter than those shapes, the frame is smaller than 3×3, or the CPU
/// lacks AVX2 or FMA (or AVX-512 F, for sixteen lanes).
pub(super) fn weight_grad(
    (g, na): (&[f32], usize),
    (x, nb, h, w): (&[f32], usize, usize, usize),
    dw: &mut [f32],
    (wide, lanes): (&mut Vec<f32>, Lanes),
) {
    assert!(h >= 3 && w >= 3, "3×3 window over {h}×{w}");
    let (oh, ow) = (h - 2, w - 2);
    assert!(g.len() >= na * oh * ow, "g size");
    assert!(x.len() >= nb * h * w, "x size");
    assert!(dw.len() >= na * nb * 9, "dw size");
    assert!(
        available(),
        "the AVX2 weight gradient on a CPU without AVX2 and FMA"
    );
    super::wide::assert_runs(lanes);
    let len = oh * w;
    let wide = grown(wide, na * len);
    for (dst, src) in wide.chunks_mut(w).zip(g[..na * oh * ow].chunks(ow)) {
        dst[..ow].copy_from_slice(src);
        dst[ow..].fill(0.0);
    }
    let frame = Frame { x, nb, h, w };
    let widest = if lanes == Lanes::Sixteen { 8 } else { 4 };
    for (a0, rows) in even_blocks(na, widest) {
        let g = &wide[a0 * len..(a0 + rows) * len];
        let dw = &mut dw[a0 * nb * 9..(a0 + rows) * nb * 9];
        // SAFETY: AVX2 and FMA are present, and AVX-512 F for sixteen lanes (asserted
        // above); the blocks' sizes are their rows'.
        unsafe {
            match (lanes, rows) {
                (Lanes::Sixteen, _) => sixteen_lane_block(g, &frame, dw, rows),
                (_, 4) => block::<4>(g, &frame, dw),
                (_, 3) => block::<3>(g, &frame, dw),
                (_, 2) => block::<2>(g, &frame, dw),
                _ => block::<1>(g, &frame, dw),
            }
        }
    }
}

/// `rows` (at most 8) rows of the wide `g` against every channel of `x`, into `dw`, with
/// sixteen lanes: two rows per vector ([`super::wide::weight_block`]), an odd last row
/// with eight lanes ([`block`]).
///
/// # Safety
/// AVX-512 F must be present; `g` `[rows, (h − 2) · w]` and `dw` `[rows, nb, 9]` in size.
#[target_feature(enable = "avx512f")]
unsafe fn sixteen_lane_block(g: &[f32], f: &Frame<'_>, dw: &mut [f32], rows: usize) {
    let (paired, len) = (rows / 2 * 2, (f.h - 2) * f.w);
    let (g, g_last) = g.split_at(paired * len);
    let (dw, dw_last) = dw.split_at_mut(paired * f.nb * 9);
    // SAFETY: AVX-512 F is present (contract), the pieces are `paired` rows and one row.
    unsafe {
        match paired / 2 {
            4 => super::wide::weight_block::<4>(g, f, dw),
            3 => super::wide::weight_block::<3>(g, f, dw),
            2 => super::wide::weight_block::<2>(g, f, dw),
            1 => super::wide::weight_block::<1>(g, f, dw),
            _ => {}
        }
        if rows % 2 == 1 {
            block::<1>(g_last, f, dw_last);
        }
    }
}

/// The first `n` floats of `buffer`, grown (with zeros) where it is shorter: the kernels
/// write every value they read back, so it is not cleared between frames.
fn grown(buffer: &mut Vec<f32>, n: usize) -> &mut [f32] {
    if buffer.len() < n {
        buffer.resize(n, 0.0);
    }
    &mut buffer[..n]
}

/// `n` channels in the fewest blocks of at most `widest`, as even as they go (8 → 4 + 4,
/// 16 → 5 + 5 + 6, not 6 + 2 or 6 + 6 + 4: a narrow block has fewer sums per load).
fn even_blocks(n: usize, widest: usize) -> impl Iterator<Item = (usize, usize)> {
    let count = n.div_ceil(widest);
    (0..count).map(move |i| {
        let first = i * n / count;
        (first, (i + 1) * n / count - first)
    })
}

/// The shifted operand: `[nb, h, w]`.
pub(super) struct Frame<'a> {
    pub(super) x: &'a [f32],
    pub(super) nb: usize,
    pub(super) h: usize,
    pub(super) w: usize,
}

/// `R` rows of the wide `g` (`[R, (h − 2) · w]`) against every channel of `x`, into
/// `dw` `[R, nb, 9]`.
///
/// # Safety
/// AVX2 and FMA must be present. The vector loop reads `g[r · len + q .. + 8]` and
/// `x[b · h · w + ki · w + kj + q .. + 8]` for `q + 10 ≤ len = (h − 2) · w`, so the
/// highest index read is below `b · h · w + (ki + h − 2) · w ≤ (b + 1) · h · w` and
/// `R · len`: in bounds by the caller's size checks.
#[target_feature(enable = "avx2,fma")]
unsafe fn block<const R: usize>(g: &[f32], f: &Frame<'_>, dw: &mut [f32]) {
    let (h, w) = (f.h, f.w);
    let len = (h - 2) * w;
    let vector_end = len.saturating_sub(2) / 8 * 8;
    assert!(g.len() >= R * len && dw.len() >= R * f.nb * 9 && f.x.len() >= f.nb * h * w);
    for b in 0..f.nb {
        for ki in 0..3 {
            let xs = &f.x[b * h * w + ki * w..][..len];
            let mut acc = [[_mm256_setzero_ps(); 3]; R];
            let mut q = 0;
            while q < vector_end {
                // SAFETY: q + 8 + 2 ≤ len = xs.len() (see above).
                let xv = unsafe {
                    [
                        _mm256_loadu_ps(xs.as_ptr().add(q)),
                        _mm256_loadu_ps(xs.as_ptr().add(q + 1)),
                        _mm256_loadu_ps(xs.as_ptr().add(q + 2)),
                    ]
                };
                for (r, acc) in acc.iter_mut().enumerate() {
                    // SAFETY: r · len + q + 8 ≤ R · len ≤ g.len().
                    let gv = unsafe { _mm256_loadu_ps(g.as_ptr().add(r * len + q)) };
                    for (a, x) in acc.iter_mut().zip(xv) {
                        *a = _mm256_fmadd_ps(gv, x, *a);
                    }
                }
                q += 8;
            }
            for (r, acc) in acc.iter().enumerate() {
                let gr = &g[r * len..(r + 1) * len];
                for (kj, a) in acc.iter().enumerate() {
                    let mut sum = lane_sum(*a);
                    // The last two positions are padding (g is zero there).
                    for q in vector_end..len - 2 {
                        sum = gr[q].mul_add(xs[q + kj], sum);
                    }
                    dw[(r * f.nb + b) * 9 + ki * 3 + kj] += sum;
                }
            }
        }
    }
}

/// The sum of a vector's eight lanes, in a fixed order.
#[target_feature(enable = "avx2,fma")]
pub(super) fn lane_sum(v: __m256) -> f32 {
    let s = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
    let s = _mm_hadd_ps(s, s);
    _mm_cvtss_f32(_mm_hadd_ps(s, s))
}

/// The sums `S[o, i, j] = Σ_{c, ki, kj} wt[o, (c, ki, kj)] · x[c, i + ki, j + kj]` for `x`
/// `[c, h, w]`, `wt` `[co, 9c]` (row-major), into `out` `[co, h − 2, w − 2]` as
/// `epilogue` says; `wide` is scratch. With [`Lanes::Sixteen`] the positions run sixteen
/// at a time ([`super::wide`]), the same bits.
///
/// # Panics
/// If a buffer is shorter than those shapes, the frame is smaller than 3×3, or the CPU
/// lacks AVX2 or FMA (or AVX-512 F, for sixteen lanes).
pub(super) fn correlate(
    (x, channels, h, w): (&[f32], usize, usize, usize),
    (wt, co): (&[f32], usize),
    out: &mut [f32],
    wide: &mut Vec<f32>,
    (epilogue, lanes): (Epilogue<'_>, Lanes),
) {
    assert!(h >= 3 && w >= 3, "3×3 window over {h}×{w}");
    let (oh, ow) = (h - 2, w - 2);
    assert!(x.len() >= channels * h * w, "x size");
    assert!(wt.len() >= co * 9 * channels, "weight size");
    assert!(out.len() >= co * oh * ow, "out size");
    assert!(
        available(),
        "the AVX2 correlation on a CPU without AVX2 and FMA"
    );
    super::wide::assert_runs(lanes);
    let len = oh * w;
    // Every position the epilogue reads is written first (see `correlate_block`).
    let wide = grown(wide, co * len);
    let frame = Frame {
        x,
        nb: channels,
        h,
        w,
    };
    for (o0, rows) in even_blocks(co, 6) {
        let wt = &wt[o0 * 9 * channels..(o0 + rows) * 9 * channels];
        let wide = &mut wide[o0 * len..(o0 + rows) * len];
        // SAFETY: AVX2 and FMA are present, and AVX-512 F for sixteen lanes (asserted
        // above).
        unsafe {
            match rows {
                6 => correlate_block::<6, 2>(&frame, wt, wide, lanes),
                5 => correlate_block::<5, 2>(&frame, wt, wide, lanes),
                4 => correlate_block::<4, 2>(&frame, wt, wide, lanes),
                3 => correlate_block::<3, 3>(&frame, wt, wide, lanes),
                2 => correlate_block::<2, 4>(&frame, wt, wide, lanes),
                _ => correlate_block::<1, 4>(&frame, wt, wide, lanes),
            }
        }
    }
    // SAFETY: AVX2 and FMA are present (asserted above).
    unsafe { finish(&mut out[..co * oh * ow], (wide, oh, w), epilogue) };
}

/// The wide sums `S` `[co, oh, w]` into `out` `[co, oh, w − 2]` as `epilogue` says
/// (compiled for AVX2, so the loops run eight lanes wide).
#[target_feature(enable = "avx2,fma")]
fn finish(out: &mut [f32], (wide, oh, w): (&[f32], usize, usize), epilogue: Epilogue<'_>) {
    let rows = out.chunks_mut(w - 2).zip(wide.chunks(w));
    match epilogue {
        Epilogue::Accumulate => {
            for (dst, src) in rows {
                for (d, s) in dst.iter_mut().zip(src) {
                    *d += s;
                }
            }
        }
        Epilogue::BiasLeaky(bias, slope) => {
            let slope = slope.unwrap_or(1.0);
            for (r, (dst, src)) in rows.enumerate() {
                let b = bias[r / oh];
                for (d, s) in dst.iter_mut().zip(src) {
                    let v = b + s;
                    *d = if v < 0.0 { v * slope } else { v };
                }
            }
        }
    }
}

/// `R` output channels of [`correlate`] into the wide `out` `[R, (h − 2) · w]`: with
/// sixteen lanes, `V` vectors of sixteen positions at a time while they fit, then eight
/// at a time as with eight lanes (each position's sum is the same either way).
///
/// # Safety
/// AVX2 and FMA must be present, and AVX-512 F for sixteen lanes. The vector loops read
/// eight (or sixteen) floats from
/// `x[c · h · w + ki · w + kj + q]` for `q + 8 + 2 ≤ len = (h − 2) · w` (so below
/// `(c + 1) · h · w`) and write as many to `out[r · len + q]` for `q + 8 ≤ len`: in
/// bounds by the caller's size checks.
#[target_feature(enable = "avx2,fma")]
unsafe fn correlate_block<const R: usize, const V: usize>(
    f: &Frame<'_>,
    wt: &[f32],
    out: &mut [f32],
    lanes: Lanes,
) {
    let (h, w, c) = (f.h, f.w, f.nb);
    let len = (h - 2) * w;
    let taps = 9 * c;
    assert!(wt.len() >= R * taps && out.len() >= R * len && f.x.len() >= c * h * w);
    let vector_end = len.saturating_sub(2) / 8 * 8;
    let mut q = 0;
    // SAFETY (all three loops): the bounds in the function's contract.
    if lanes == Lanes::Sixteen {
        while q + 16 * V <= vector_end {
            unsafe { super::wide::correlate_vectors::<R, V>(f, wt, out, q) };
            q += 16 * V;
        }
    }
    while q + 8 * V <= vector_end {
        unsafe { correlate_vectors::<R, V>(f, wt, out, q) };
        q += 8 * V;
    }
    while q < vector_end {
        unsafe { correlate_vectors::<R, 1>(f, wt, out, q) };
        q += 8;
    }
    // The last positions (at most nine, in the padding columns of the last row but two).
    for q in vector_end..len - 2 {
        for r in 0..R {
            let mut sum = 0.0f32;
            for ch in 0..c {
                let plane = &f.x[ch * h * w..][..h * w];
                for k in 0..9 {
                    let v = plane[q + (k / 3) * w + k % 3];
                    sum = wt[r * taps + ch * 9 + k].mul_add(v, sum);
                }
            }
            out[r * len + q] = sum;
        }
    }
}

/// `V` vectors of positions from `q` for `R` output channels: every tap of every input
/// channel accumulated in registers, then stored.
///
/// # Safety
/// As [`correlate_block`], for `q + 8 · V + 2 ≤ len`.
#[target_feature(enable = "avx2,fma")]
unsafe fn correlate_vectors<const R: usize, const V: usize>(
    f: &Frame<'_>,
    wt: &[f32],
    out: &mut [f32],
    q: usize,
) {
    let (h, w) = (f.h, f.w);
    let len = (h - 2) * w;
    let taps = 9 * f.nb;
    let mut acc = [[_mm256_setzero_ps(); V]; R];
    for ch in 0..f.nb {
        let base = f.x.as_ptr().wrapping_add(ch * h * w + q);
        for k in 0..9 {
            let shift = (k / 3) * w + k % 3;
            // SAFETY: ch · h · w + q + shift + 8 · V ≤ ch · h · w + len + 2 · w
            // = (ch + 1) · h · w (contract).
            let xs: [__m256; V] =
                std::array::from_fn(|v| unsafe { _mm256_loadu_ps(base.add(shift + 8 * v)) });
            for (r, acc) in acc.iter_mut().enumerate() {
                // SAFETY: r · taps + ch · 9 + k < R · taps ≤ wt.len().
                let wv = unsafe { _mm256_broadcast_ss(wt.get_unchecked(r * taps + ch * 9 + k)) };
                for (a, x) in acc.iter_mut().zip(xs) {
                    *a = _mm256_fmadd_ps(wv, x, *a);
                }
            }
        }
    }
    for (r, acc) in acc.iter().enumerate() {
        for (v, a) in acc.iter().enumerate() {
            // SAFETY: r · len + q + 8 · (v + 1) ≤ R · len ≤ out.len() (contract).
            unsafe { _mm256_storeu_ps(out.as_mut_ptr().add(r * len + q + 8 * v), *a) };
        }
    }
}
