//! Winograd F(2×2, 3×3) on AVX2 + FMA for the correlations whose channel counts are both
//! multiples of eight and at least 16: of Table I's image path, conv2 (16 → 32) and
//! deconv2 (32 → 16), forward, input gradient and weight gradient: two thirds of the
//! image path's multiply-adds in model (iii) (two encoders, one decoder). The others stay on [`super::direct`]: the image's 3 channels
//! (conv1, deconv3), and the 8 attention maps (conv3, deconv1), where the transforms of
//! the wide side cost what the products save (measured: no faster at 32 px).
//!
//! A 2×2 block of outputs of one channel pair costs 36 multiply-adds directly and 16 in
//! the transformed domain: each 4×4 input window `d` (stride 2) becomes `V = Bᵀ d B`, each
//! 3×3 filter `g` becomes `U = G g Gᵀ`, and the outputs are `Aᵀ (Σ_c U ⊙ V) A`. The sum
//! over input channels is, for each of the 16 transformed positions, one matrix product
//! `[tiles, c] · [c, co]`, run by a register-blocked kernel with the output channels in
//! the vector lanes. The weight gradient is the same algebra's adjoint:
//! `dW = G ᵀ (Σ_tiles (A dZ Aᵀ) ⊙ V) G`, so its products reduce over tiles.
//!
//! Tiles are taken in blocks of [`TILE_BLOCK`] so that a block's transformed inputs and
//! products stay in L2. Every output sums its terms in one fixed order (input channels
//! in order, then the fixed transforms; for the weight gradient the tiles in order), so
//! the results depend neither on the thread count nor on the register blocking; they
//! differ from the direct kernel's in the last bits (the transforms round differently;
//! the tests hold them within 1e-5 of the largest value). With AVX-512 F the products run
//! sixteen channels per vector (`super::wide`), the same bits.

// The module is the intrinsics: each unsafe block says why it is sound.
#![allow(unsafe_code)]

use super::{Epilogue, Lanes};
use std::arch::x86_64::{
    __m256, _CMP_GE_OQ, _CMP_LT_OQ, _mm256_add_ps, _mm256_blendv_ps, _mm256_broadcast_ss,
    _mm256_cmp_ps, _mm256_fmadd_ps, _mm256_loadu_ps, _mm256_mul_ps, _mm256_permute2f128_ps,
    _mm256_set1_ps, _mm256_setr_ps, _mm256_setzero_ps, _mm256_shuffle_ps, _mm256_storeu_ps,
    _mm256_sub_ps, _mm256_unpackhi_ps, _mm256_unpacklo_ps,
};

/// Tiles per block: a multiple of both row blocks of the products (6 and 12).
const TILE_BLOCK: usize = 48;

/// Whether a correlation from `channels` into `co` channels takes this path: both
/// multiples of eight and at least 16, on a CPU with AVX2 and FMA.
pub(super) fn applies(channels: usize, co: usize) -> bool {
    channels.min(co) >= 16
        && channels.is_multiple_of(8)
        && co.is_multiple_of(8)
        && super::direct::available()
}

/// The 2×2 output tiles of a frame whose valid outputs are `oh × ow`.
#[derive(Debug, Clone, Copy)]
struct Tiles {
    /// Tiles per row.
    across: usize,
    /// All tiles.
    count: usize,
}

impl Tiles {
    fn new(oh: usize, ow: usize) -> Self {
        let across = ow.div_ceil(2);
        Self {
            across,
            count: oh.div_ceil(2) * across,
        }
    }

    /// The rows and columns of the tiles' input windows (4×4 at stride 2): the frame
    /// padded with zeros at the bottom and the right.
    fn window_extent(self) -> (usize, usize) {
        (2 * (self.count / self.across) + 2, 2 * self.across + 2)
    }

    /// The top-left output (and input) position of tile `t`.
    fn origin(self, t: usize) -> (usize, usize) {
        (2 * (t / self.across), 2 * (t % self.across))
    }
}

/// The transformed filters `U` `[16, c, co]` of row-major weights `wt` `[co, 9c]`, for
/// [`correlate`].
///
/// # Panics
/// If `wt` is shorter than `[co, 9c]`.
pub(super) fn filters(wt: &[f32], c: usize, co: usize) -> Vec<f32> {
    let mut u = vec![0.0; 16 * c * co];
    transform_filters(&wt[..co * 9 * c], c, co, &mut u);
    u
}

/// The same sums as [`super::direct::correlate`] (`S[o, i, j] = Σ_{c, ki, kj} wt[o, (c, ki,
/// kj)] · x[c, i + ki, j + kj]` for `x` `[c, h, w]`, `wt` `[co, 9c]`, into `out` `[co,
/// h − 2, w − 2]` as `epilogue` says) from the transformed filters `u` ([`filters`] of
/// `wt`); `scratch` is reused between calls. With [`Lanes::Sixteen`] the products run
/// sixteen output channels at a time where `co` is a multiple of 16 ([`super::wide`]),
/// the same bits.
///
/// # Panics
/// If a buffer is shorter than those shapes, the frame is smaller than 3×3, [`applies`]
/// does not hold, or sixteen lanes are asked for on a CPU without AVX-512 F.
pub(super) fn correlate(
    (x, c, h, w): (&[f32], usize, usize, usize),
    (u, co): (&[f32], usize),
    out: &mut [f32],
    scratch: &mut Vec<f32>,
    (epilogue, lanes): (Epilogue<'_>, Lanes),
) {
    assert!(h >= 3 && w >= 3, "3×3 window over {h}×{w}");
    assert!(applies(c, co), "Winograd for {c} → {co} channels");
    super::wide::assert_runs(lanes);
    let (oh, ow) = (h - 2, w - 2);
    assert!(x.len() >= c * h * w, "x size");
    assert!(u.len() >= 16 * c * co, "transformed filters' size");
    assert!(out.len() >= co * oh * ow, "out size");
    let tiles = Tiles::new(oh, ow);
    let grid = 4 * tiles.count * co;
    let (hp, wp) = tiles.window_extent();
    let sizes = [c * hp * wp, 16 * TILE_BLOCK * c, 16 * TILE_BLOCK * co, grid];
    let [xt, v, m, yt] = carve(scratch, sizes);
    // SAFETY (all): AVX2 and FMA are present (`applies`), and the buffers have the sizes
    // carved above.
    unsafe { interleave(&x[..c * h * w], (c, h, w), (xt, wp)) };
    for t0 in (0..tiles.count).step_by(TILE_BLOCK) {
        let n = TILE_BLOCK.min(tiles.count - t0);
        let block = (tiles, t0, n);
        unsafe {
            transform_inputs((xt, c, wp), block, v);
            products(v, u, (n, c, co), m, lanes);
            transform_outputs(m, co, block, yt);
        }
    }
    let out = &mut out[..co * oh * ow];
    unsafe { finish(yt, (tiles, co), (out, oh, ow), epilogue) };
}

/// `dw[a, b, (ki, kj)] += Σᵢⱼ g[a, i, j] · x[b, i + ki, j + kj]` for `g` `[na, h − 2,
/// w − 2]`, `x` `[nb, h, w]` and `dw` `[na, nb, 3, 3]` (what
/// [`super::direct::weight_grad`] computes); `scratch` is reused between calls. With
/// [`Lanes::Sixteen`] the products run sixteen of `x`'s channels at a time where `nb` is a
/// multiple of 16, the same bits.
///
/// # Panics
/// If a buffer is shorter than those shapes, the frame is smaller than 3×3, [`applies`]
/// does not hold for `(nb, na)`, or sixteen lanes are asked for on a CPU without AVX-512 F.
pub(super) fn weight_grad(
    (g, na): (&[f32], usize),
    (x, nb, h, w): (&[f32], usize, usize, usize),
    dw: &mut [f32],
    (scratch, lanes): (&mut Vec<f32>, Lanes),
) {
    assert!(h >= 3 && w >= 3, "3×3 window over {h}×{w}");
    assert!(applies(nb, na), "Winograd for {nb} → {na} channels");
    super::wide::assert_runs(lanes);
    let (oh, ow) = (h - 2, w - 2);
    assert!(g.len() >= na * oh * ow, "g size");
    assert!(x.len() >= nb * h * w, "x size");
    assert!(dw.len() >= na * nb * 9, "dw size");
    let tiles = Tiles::new(oh, ow);
    let (hp, wp) = tiles.window_extent();
    let sizes = [
        nb * hp * wp,
        4 * tiles.count * na,
        16 * TILE_BLOCK * nb,
        16 * TILE_BLOCK * na,
        16 * na * nb,
    ];
    let [xt, gt, v, gv, p] = carve(scratch, sizes);
    // SAFETY: AVX2 and FMA are present (`applies`).
    unsafe {
        interleave(&x[..nb * h * w], (nb, h, w), (xt, wp));
        interleave(&g[..na * oh * ow], (na, oh, ow), (gt, 2 * tiles.across));
    }
    p.fill(0.0);
    for t0 in (0..tiles.count).step_by(TILE_BLOCK) {
        let n = TILE_BLOCK.min(tiles.count - t0);
        let block = (tiles, t0, n);
        // SAFETY (all three): AVX2 and FMA are present (`applies`), and the buffers have
        // the sizes carved above.
        unsafe {
            transform_inputs((xt, nb, wp), block, v);
            transform_gradients((gt, na, 2 * tiles.across), block, gv);
            gradient_products(gv, v, (n, na, nb), p, lanes);
        }
    }
    add_filter_gradients(p, na, nb, &mut dw[..na * nb * 9]);
}

/// `N` disjoint pieces of `scratch` of the given sizes (grown where it is shorter; the
/// callers write every value they read).
fn carve<const N: usize>(scratch: &mut Vec<f32>, sizes: [usize; N]) -> [&mut [f32]; N] {
    let total = sizes.iter().sum();
    if scratch.len() < total {
        scratch.resize(total, 0.0);
    }
    let mut rest = &mut scratch[..total];
    sizes.map(|n| {
        let (piece, tail) = std::mem::take(&mut rest).split_at_mut(n);
        rest = tail;
        piece
    })
}

/// Planes `[c, h, w]` into interleaved rows `out` `[·, wide, c]` (the channels of a
/// position side by side; `wide ≥ w`), zeros beyond the planes' rows and columns up to
/// `out`'s end; eight channels × eight positions at a time (a row's last eight overlap
/// the eight before where `w` is not a multiple of 8), `c` a multiple of 8.
#[target_feature(enable = "avx2,fma")]
fn interleave(planes: &[f32], (c, h, w): (usize, usize, usize), (out, wide): (&mut [f32], usize)) {
    for i in 0..h {
        out[(i * wide + w) * c..(i + 1) * wide * c].fill(0.0);
    }
    out[h * wide * c..].fill(0.0);
    let starts = (0..w.saturating_sub(7))
        .step_by(8)
        .chain((w >= 8 && !w.is_multiple_of(8)).then(|| w - 8));
    for k0 in (0..c).step_by(8) {
        for i in 0..h {
            let at = |k: usize, j: usize| (k * h + i) * w + j;
            for j0 in starts.clone() {
                let rows = std::array::from_fn(|r| load(planes, at(k0 + r, j0)));
                for (l, column) in transpose(rows).into_iter().enumerate() {
                    store(out, (i * wide + j0 + l) * c + k0, column);
                }
            }
            if w < 8 {
                for j in 0..w {
                    for k in k0..k0 + 8 {
                        out[(i * wide + j) * c + k] = planes[at(k, j)];
                    }
                }
            }
        }
    }
}

/// An 8×8 block of floats transposed: lane `j` of row `i` becomes lane `i` of row `j`.
#[target_feature(enable = "avx2,fma")]
fn transpose(r: [__m256; 8]) -> [__m256; 8] {
    let t: [__m256; 8] = [
        _mm256_unpacklo_ps(r[0], r[1]),
        _mm256_unpackhi_ps(r[0], r[1]),
        _mm256_unpacklo_ps(r[2], r[3]),
        _mm256_unpackhi_ps(r[2], r[3]),
        _mm256_unpacklo_ps(r[4], r[5]),
        _mm256_unpackhi_ps(r[4], r[5]),
        _mm256_unpacklo_ps(r[6], r[7]),
        _mm256_unpackhi_ps(r[6], r[7]),
    ];
    let q: [__m256; 8] = [
        _mm256_shuffle_ps::<0x44>(t[0], t[2]),
        _mm256_shuffle_ps::<0xEE>(t[0], t[2]),
        _mm256_shuffle_ps::<0x44>(t[1], t[3]),
        _mm256_shuffle_ps::<0xEE>(t[1], t[3]),
        _mm256_shuffle_ps::<0x44>(t[4], t[6]),
        _mm256_shuffle_ps::<0xEE>(t[4], t[6]),
        _mm256_shuffle_ps::<0x44>(t[5], t[7]),
        _mm256_shuffle_ps::<0xEE>(t[5], t[7]),
    ];
    [
        _mm256_permute2f128_ps::<0x20>(q[0], q[4]),
        _mm256_permute2f128_ps::<0x20>(q[1], q[5]),
        _mm256_permute2f128_ps::<0x20>(q[2], q[6]),
        _mm256_permute2f128_ps::<0x20>(q[3], q[7]),
        _mm256_permute2f128_ps::<0x31>(q[0], q[4]),
        _mm256_permute2f128_ps::<0x31>(q[1], q[5]),
        _mm256_permute2f128_ps::<0x31>(q[2], q[6]),
        _mm256_permute2f128_ps::<0x31>(q[3], q[7]),
    ]
}

/// `U[ξ, k, o] = (G g G ᵀ)[ξ]` for each filter `g = wt[o, k]` (3×3), `G = [1 0 0; ½ ½ ½;
/// ½ −½ ½; 0 0 1]`.
fn transform_filters(wt: &[f32], c: usize, co: usize, u: &mut [f32]) {
    let expand = |g: [f32; 3]| {
        [
            g[0],
            0.5 * (g[0] + g[1] + g[2]),
            0.5 * (g[0] - g[1] + g[2]),
            g[2],
        ]
    };
    for (o, filters) in wt.chunks(9 * c).enumerate() {
        for (k, g) in filters.chunks(9).enumerate() {
            let columns: [[f32; 4]; 3] =
                std::array::from_fn(|j| expand([g[j], g[3 + j], g[6 + j]]));
            for a in 0..4 {
                let row = expand([columns[0][a], columns[1][a], columns[2][a]]);
                for (b, value) in row.into_iter().enumerate() {
                    u[((a * 4 + b) * c + k) * co + o] = value;
                }
            }
        }
    }
}

/// The columns of `R` rows of `C` vectors: `out[j][i] = rows[i][j]`.
#[target_feature(enable = "avx2,fma")]
fn columns_of<const R: usize, const C: usize>(rows: [[__m256; C]; R]) -> [[__m256; R]; C] {
    std::array::from_fn(|j| std::array::from_fn(|i| rows[i][j]))
}

/// `Bᵀ d B` along both axes for four vectors `d` (rows or columns of a window):
/// `(d₀ − d₂, d₁ + d₂, d₂ − d₁, d₁ − d₃)`.
#[target_feature(enable = "avx2,fma")]
fn input_line(d: [__m256; 4]) -> [__m256; 4] {
    [
        _mm256_sub_ps(d[0], d[2]),
        _mm256_add_ps(d[1], d[2]),
        _mm256_sub_ps(d[2], d[1]),
        _mm256_sub_ps(d[1], d[3]),
    ]
}

/// `A u` for the two values of a gradient tile's row or column: `(u₀, u₀ + u₁, u₀ − u₁,
/// −u₁)`.
#[target_feature(enable = "avx2,fma")]
fn gradient_line(u: [__m256; 2]) -> [__m256; 4] {
    [
        u[0],
        _mm256_add_ps(u[0], u[1]),
        _mm256_sub_ps(u[0], u[1]),
        _mm256_sub_ps(_mm256_setzero_ps(), u[1]),
    ]
}

/// `Aᵀ m` for four values of a product's row or column: `(m₀ + m₁ + m₂, m₁ − m₂ − m₃)`.
#[target_feature(enable = "avx2,fma")]
fn output_line(m: [__m256; 4]) -> [__m256; 2] {
    [
        _mm256_add_ps(_mm256_add_ps(m[0], m[1]), m[2]),
        _mm256_sub_ps(_mm256_sub_ps(m[1], m[2]), m[3]),
    ]
}

/// Eight floats of `s` from `i`.
///
/// # Panics
/// If `i + 8 > s.len()`.
#[target_feature(enable = "avx2,fma")]
fn load(s: &[f32], i: usize) -> __m256 {
    let s = &s[i..i + 8];
    // SAFETY: `s` holds eight floats.
    unsafe { _mm256_loadu_ps(s.as_ptr()) }
}

/// Eight floats into `s` from `i`.
///
/// # Panics
/// If `i + 8 > s.len()`.
#[target_feature(enable = "avx2,fma")]
fn store(s: &mut [f32], i: usize, v: __m256) {
    let s = &mut s[i..i + 8];
    // SAFETY: `s` holds eight floats.
    unsafe { _mm256_storeu_ps(s.as_mut_ptr(), v) }
}

/// `V[ξ, r, k] = (Bᵀ d B)[ξ]` for the `n` tiles of the block from `t0`, `d` each tile's
/// 4×4 window of the interleaved, zero-padded `xt` `[·, wide, c]` (see [`interleave`]).
///
/// # Safety
/// AVX2 and FMA must be present; `xt` must hold every tile's window (`Tiles::window_extent`
/// rows of `wide` positions) and `v` `[16, TILE_BLOCK, c]`, `c` a multiple of 8.
#[target_feature(enable = "avx2,fma")]
unsafe fn transform_inputs(
    (xt, c, wide): (&[f32], usize, usize),
    (tiles, t0, n): (Tiles, usize, usize),
    v: &mut [f32],
) {
    let (hp, _) = tiles.window_extent();
    assert!(xt.len() >= hp * wide * c && v.len() >= 16 * TILE_BLOCK * c && n <= TILE_BLOCK);
    for r in 0..n {
        let (i0, j0) = tiles.origin(t0 + r);
        assert!(i0 + 4 <= hp && j0 + 4 <= wide);
        for k in (0..c).step_by(8) {
            let base = xt.as_ptr().wrapping_add((i0 * wide + j0) * c + k);
            let mut rows = [[_mm256_setzero_ps(); 4]; 4];
            for (a, row) in rows.iter_mut().enumerate() {
                let mut d = [_mm256_setzero_ps(); 4];
                for (b, d) in d.iter_mut().enumerate() {
                    // SAFETY: position (i0 + a, j0 + b) is inside xt's rows (asserted).
                    *d = unsafe { _mm256_loadu_ps(base.add((a * wide + b) * c)) };
                }
                *row = input_line(d);
            }
            let out = v.as_mut_ptr().wrapping_add(r * c + k);
            for (b, column) in columns_of(rows).into_iter().enumerate() {
                let column = input_line(column);
                for (a, value) in column.into_iter().enumerate() {
                    // SAFETY: ((a · 4 + b) · TILE_BLOCK + r) · c + k + 8 ≤ v.len().
                    unsafe { _mm256_storeu_ps(out.add((a * 4 + b) * TILE_BLOCK * c), value) };
                }
            }
        }
    }
}

/// `Gv[ξ, r, a] = (A u Aᵀ)[ξ]` for the `n` tiles of the block from `t0`, `u` each tile's
/// 2×2 block of the interleaved, zero-padded gradient `gt` `[·, wide, na]`.
#[target_feature(enable = "avx2,fma")]
fn transform_gradients(
    (gt, na, wide): (&[f32], usize, usize),
    (tiles, t0, n): (Tiles, usize, usize),
    gv: &mut [f32],
) {
    for r in 0..n {
        let (i0, j0) = tiles.origin(t0 + r);
        for k in (0..na).step_by(8) {
            let at = |a: usize, b: usize| ((i0 + a) * wide + j0 + b) * na + k;
            let rows = [0, 1].map(|a| gradient_line([load(gt, at(a, 0)), load(gt, at(a, 1))]));
            for (b, column) in columns_of(rows).into_iter().enumerate() {
                let column = gradient_line(column);
                for (a, value) in column.into_iter().enumerate() {
                    store(gv, ((a * 4 + b) * TILE_BLOCK + r) * na + k, value);
                }
            }
        }
    }
}

/// `M[ξ, r, o] = Σ_k V[ξ, r, k] · U[ξ, k, o]` for the block's `n` tiles (rows past `n`
/// up to the row block are computed from whatever `v` holds there and never read).
///
/// # Safety
/// AVX2 and FMA must be present, and AVX-512 F for sixteen lanes; `v` `[16, TILE_BLOCK,
/// c]`, `u` `[16, c, co]` and `m` `[16, TILE_BLOCK, co]` in size, `co` a multiple of 8.
#[target_feature(enable = "avx2,fma")]
unsafe fn products(
    v: &[f32],
    u: &[f32],
    (n, c, co): (usize, usize, usize),
    m: &mut [f32],
    lanes: Lanes,
) {
    assert!(v.len() >= 16 * TILE_BLOCK * c && u.len() >= 16 * c * co);
    assert!(m.len() >= 16 * TILE_BLOCK * co && co.is_multiple_of(8));
    for xi in 0..16 {
        let v = &v[xi * TILE_BLOCK * c..];
        let u = &u[xi * c * co..];
        let m = &mut m[xi * TILE_BLOCK * co..];
        // SAFETY: AVX2 and FMA are present and the sizes hold (this function's contract).
        unsafe {
            if lanes == Lanes::Sixteen && co.is_multiple_of(32) {
                position_products::<12, 2, 16>(v, u, (n, c, co), m);
            } else if lanes == Lanes::Sixteen && co.is_multiple_of(16) {
                position_products::<12, 1, 16>(v, u, (n, c, co), m);
            } else if co.is_multiple_of(16) {
                position_products::<6, 2, 8>(v, u, (n, c, co), m);
            } else {
                position_products::<12, 1, 8>(v, u, (n, c, co), m);
            }
        }
    }
}

/// [`products`] at one transformed position, in blocks of `R` tiles × `L · V` channels
/// (`R` dividing `TILE_BLOCK`, `L · V` dividing `co`), `L` lanes (8, or 16 in
/// [`super::wide`]).
///
/// # Safety
/// AVX2 and FMA must be present, and AVX-512 F for 16 lanes; `v` `[TILE_BLOCK, c]`, `u`
/// `[c, co]` and `m` `[TILE_BLOCK, co]` in size.
#[target_feature(enable = "avx2,fma")]
unsafe fn position_products<const R: usize, const V: usize, const L: usize>(
    v: &[f32],
    u: &[f32],
    (n, c, co): (usize, usize, usize),
    m: &mut [f32],
) {
    for r0 in (0..n).step_by(R) {
        for o0 in (0..co).step_by(L * V) {
            let a = Operand {
                data: &v[r0 * c..],
                row: c,
                step: 1,
            };
            let b = Operand {
                data: &u[o0..],
                row: 0,
                step: co,
            };
            let m = (&mut m[r0 * co + o0..], co);
            // SAFETY: rows r0..r0 + R ≤ TILE_BLOCK of v and m, columns o0..o0 + L · V ≤
            // co of u and m, c steps of each (the contract's sizes).
            unsafe { block_of::<R, V, L>(a, b, c, m, false) };
        }
    }
}

/// `P[ξ, a, b] += Σ_{r < n} Gv[ξ, r, a] · V[ξ, r, b]`: the block's tiles in order.
///
/// # Safety
/// AVX2 and FMA must be present, and AVX-512 F for sixteen lanes; `gv` `[16, TILE_BLOCK,
/// na]`, `v` `[16, TILE_BLOCK, nb]` and `p` `[16, na, nb]` in size, `na` and `nb`
/// multiples of 8, `n ≤ TILE_BLOCK`.
#[target_feature(enable = "avx2,fma")]
unsafe fn gradient_products(
    gv: &[f32],
    v: &[f32],
    (n, na, nb): (usize, usize, usize),
    p: &mut [f32],
    lanes: Lanes,
) {
    assert!(gv.len() >= 16 * TILE_BLOCK * na && v.len() >= 16 * TILE_BLOCK * nb);
    assert!(p.len() >= 16 * na * nb && na.is_multiple_of(8) && nb.is_multiple_of(8));
    assert!(n <= TILE_BLOCK);
    for xi in 0..16 {
        let gv = &gv[xi * TILE_BLOCK * na..];
        let v = &v[xi * TILE_BLOCK * nb..];
        let p = &mut p[xi * na * nb..];
        // SAFETY: AVX2 and FMA are present and the sizes hold (this function's contract).
        unsafe {
            if lanes == Lanes::Sixteen && nb.is_multiple_of(32) {
                position_gradient_products::<8, 2, 16>(gv, v, (n, na, nb), p);
            } else if lanes == Lanes::Sixteen && nb.is_multiple_of(16) {
                position_gradient_products::<8, 1, 16>(gv, v, (n, na, nb), p);
            } else if nb.is_multiple_of(16) {
                position_gradient_products::<4, 2, 8>(gv, v, (n, na, nb), p);
            } else {
                position_gradient_products::<4, 1, 8>(gv, v, (n, na, nb), p);
            }
        }
    }
}

/// [`gradient_products`] at one transformed position, in blocks of `R` rows × `L · V`
/// columns (`R` dividing `na`, `L · V` dividing `nb`), `L` lanes (8, or 16 in
/// [`super::wide`]).
///
/// # Safety
/// AVX2 and FMA must be present, and AVX-512 F for 16 lanes; `gv` `[TILE_BLOCK, na]`, `v`
/// `[TILE_BLOCK, nb]` and `p` `[na, nb]` in size, `n ≤ TILE_BLOCK`.
#[target_feature(enable = "avx2,fma")]
unsafe fn position_gradient_products<const R: usize, const V: usize, const L: usize>(
    gv: &[f32],
    v: &[f32],
    (n, na, nb): (usize, usize, usize),
    p: &mut [f32],
) {
    for a0 in (0..na).step_by(R) {
        let a = Operand {
            data: &gv[a0..],
            row: 1,
            step: na,
        };
        for b0 in (0..nb).step_by(L * V) {
            let b = Operand {
                data: &v[b0..],
                row: 0,
                step: nb,
            };
            let p = (&mut p[a0 * nb + b0..], nb);
            // SAFETY: rows a0..a0 + R ≤ na, columns b0..b0 + L · V ≤ nb, n steps (the
            // contract's sizes).
            unsafe { block_of::<R, V, L>(a, b, n, p, true) };
        }
    }
}

/// [`block`] with `L` lanes: eight, or sixteen ([`super::wide::block`]).
///
/// # Safety
/// As [`block`] for `L · V` columns; AVX-512 F must be present for 16 lanes.
#[target_feature(enable = "avx2,fma")]
unsafe fn block_of<const R: usize, const V: usize, const L: usize>(
    a: Operand<'_>,
    b: Operand<'_>,
    steps: usize,
    c: (&mut [f32], usize),
    accumulate: bool,
) {
    // SAFETY: the contract.
    unsafe {
        if L == 16 {
            super::wide::block::<R, V>(a, b, steps, c, accumulate);
        } else {
            block::<R, V>(a, b, steps, c, accumulate);
        }
    }
}

/// One side of a product: element `(r, k)` at `data[r · row + k · step]`.
#[derive(Clone, Copy)]
pub(super) struct Operand<'a> {
    pub(super) data: &'a [f32],
    pub(super) row: usize,
    pub(super) step: usize,
}

/// `C[r, 8v..8v + 8] (+)= Σ_{k < steps} A(r, k) · B(k, 8v..8v + 8)` for `R` rows and `V`
/// vectors, in registers, the steps in order; `C`'s rows `stride` apart, accumulated onto
/// with `accumulate`.
///
/// # Safety
/// AVX2 and FMA must be present; `a.data` must hold `(R − 1) · a.row + (steps − 1) ·
/// a.step + 1` floats, `b.data` `(steps − 1) · b.step + 8 · V` and `c` `(R − 1) · stride +
/// 8 · V`.
#[target_feature(enable = "avx2,fma")]
unsafe fn block<const R: usize, const V: usize>(
    a: Operand<'_>,
    b: Operand<'_>,
    steps: usize,
    (c, stride): (&mut [f32], usize),
    accumulate: bool,
) {
    let mut acc = [[_mm256_setzero_ps(); V]; R];
    if accumulate {
        for (r, acc) in acc.iter_mut().enumerate() {
            for (j, acc) in acc.iter_mut().enumerate() {
                // SAFETY: r · stride + 8 · j + 8 ≤ c.len() (contract).
                *acc = unsafe { _mm256_loadu_ps(c.as_ptr().add(r * stride + 8 * j)) };
            }
        }
    }
    let (ap, bp) = (a.data.as_ptr(), b.data.as_ptr());
    for k in 0..steps {
        // SAFETY: k · b.step + 8 · j + 8 ≤ b.data.len() (contract).
        let bv: [__m256; V] =
            std::array::from_fn(|j| unsafe { _mm256_loadu_ps(bp.add(k * b.step + 8 * j)) });
        for (r, acc) in acc.iter_mut().enumerate() {
            // SAFETY: r · a.row + k · a.step < a.data.len() (contract).
            let av = unsafe { _mm256_broadcast_ss(&*ap.add(r * a.row + k * a.step)) };
            for (acc, bv) in acc.iter_mut().zip(bv) {
                *acc = _mm256_fmadd_ps(av, bv, *acc);
            }
        }
    }
    for (r, acc) in acc.iter().enumerate() {
        for (j, acc) in acc.iter().enumerate() {
            // SAFETY: as the loads above.
            unsafe { _mm256_storeu_ps(c.as_mut_ptr().add(r * stride + 8 * j), *acc) };
        }
    }
}

/// The sums of the block's `n` tiles from `m` `[16, TILE_BLOCK, co]`: `Aᵀ M A` per tile
/// and eight channels, into the interleaved `yt` `[2 · rows of tiles, 2 · tiles per row,
/// co]` (every tile's four positions, those past the frame's edge too).
#[target_feature(enable = "avx2,fma")]
fn transform_outputs(m: &[f32], co: usize, (tiles, t0, n): (Tiles, usize, usize), yt: &mut [f32]) {
    let across = 2 * tiles.across;
    for r in 0..n {
        let (i0, j0) = tiles.origin(t0 + r);
        for o in (0..co).step_by(8) {
            let at = |a: usize, b: usize| ((a * 4 + b) * TILE_BLOCK + r) * co + o;
            // Aᵀ along the rows (a), then along the columns (b).
            let columns: [[__m256; 2]; 4] =
                std::array::from_fn(|b| output_line([0, 1, 2, 3].map(|a| load(m, at(a, b)))));
            for (di, row) in columns_of(columns).into_iter().enumerate() {
                let row = output_line(row);
                for (dj, value) in row.into_iter().enumerate() {
                    store(yt, ((i0 + di) * across + j0 + dj) * co + o, value);
                }
            }
        }
    }
}

/// The interleaved sums `yt` (see [`transform_outputs`]) into the planes `out` `[co, oh,
/// ow]` as `epilogue` says, eight positions × eight channels at a time.
#[target_feature(enable = "avx2,fma")]
fn finish(
    yt: &[f32],
    (tiles, co): (Tiles, usize),
    (out, oh, ow): (&mut [f32], usize, usize),
    epilogue: Epilogue<'_>,
) {
    let (across, plane, vectors) = (2 * tiles.across, oh * ow, ow / 8 * 8);
    // A row's last eight positions where `ow` is not a multiple of 8: they overlap the
    // eight before, whose lanes keep the values already finished.
    let tail = (ow >= 8 && vectors < ow).then(|| {
        let first = _mm256_set1_ps((vectors - (ow - 8)) as f32);
        let lanes = _mm256_setr_ps(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0);
        (ow - 8, _mm256_cmp_ps::<_CMP_GE_OQ>(lanes, first))
    });
    let starts = (0..vectors)
        .step_by(8)
        .map(|j0| (j0, None))
        .chain(tail.map(|(j0, m)| (j0, Some(m))));
    for o0 in (0..co).step_by(8) {
        for i in 0..oh {
            let row = |j: usize| (i * across + j) * co + o0;
            for (j0, mask) in starts.clone() {
                let sums = transpose(std::array::from_fn(|l| load(yt, row(j0 + l))));
                for (r, s) in sums.into_iter().enumerate() {
                    let at = (o0 + r) * plane + i * ow + j0;
                    // The bias epilogue overwrites: the outputs are read only to be kept
                    // (the tail's lanes before `ow − 8`) or accumulated onto.
                    let reads = mask.is_some() || matches!(epilogue, Epilogue::Accumulate);
                    let previous = if reads {
                        load(out, at)
                    } else {
                        _mm256_setzero_ps()
                    };
                    let value = finished_vector(previous, s, o0 + r, epilogue);
                    let value = mask.map_or(value, |m| _mm256_blendv_ps(previous, value, m));
                    store(out, at, value);
                }
            }
            if ow < 8 {
                for j in 0..ow {
                    for r in 0..8 {
                        let at = &mut out[(o0 + r) * plane + i * ow + j];
                        *at = finished(*at, yt[row(j) + r], o0 + r, epilogue);
                    }
                }
            }
        }
    }
}

/// [`finished`] for eight outputs of one channel.
#[target_feature(enable = "avx2,fma")]
fn finished_vector(previous: __m256, s: __m256, channel: usize, epilogue: Epilogue<'_>) -> __m256 {
    match epilogue {
        Epilogue::Accumulate => _mm256_add_ps(previous, s),
        Epilogue::BiasLeaky(bias, slope) => {
            let v = _mm256_add_ps(_mm256_set1_ps(bias[channel]), s);
            match slope {
                Some(slope) => {
                    let negative = _mm256_cmp_ps::<_CMP_LT_OQ>(v, _mm256_setzero_ps());
                    _mm256_blendv_ps(v, _mm256_mul_ps(v, _mm256_set1_ps(slope)), negative)
                }
                None => v,
            }
        }
    }
}

/// An output from its previous value and its sum `s`, as `epilogue` says.
fn finished(previous: f32, s: f32, channel: usize, epilogue: Epilogue<'_>) -> f32 {
    match epilogue {
        Epilogue::Accumulate => previous + s,
        Epilogue::BiasLeaky(bias, slope) => {
            let v = bias[channel] + s;
            match slope {
                Some(slope) if v < 0.0 => v * slope,
                _ => v,
            }
        }
    }
}

/// `dw[a, b] += G ᵀ P[·, a, b] G` for every channel pair (`G ᵀ = [1 ½ ½ 0; 0 ½ −½ 0; 0 ½ ½
/// 1]`).
fn add_filter_gradients(p: &[f32], na: usize, nb: usize, dw: &mut [f32]) {
    let reduce = |q: [f32; 4]| {
        [
            q[0] + 0.5 * (q[1] + q[2]),
            0.5 * (q[1] - q[2]),
            0.5 * (q[1] + q[2]) + q[3],
        ]
    };
    for a in 0..na {
        for b in 0..nb {
            let at = |xi: usize| p[(xi * na + a) * nb + b];
            let rows: [[f32; 3]; 4] =
                std::array::from_fn(|i| reduce([0, 1, 2, 3].map(|j| at(i * 4 + j))));
            let filter = &mut dw[(a * nb + b) * 9..][..9];
            for kj in 0..3 {
                let column = reduce([rows[0][kj], rows[1][kj], rows[2][kj], rows[3][kj]]);
                for (ki, value) in column.into_iter().enumerate() {
                    filter[ki * 3 + kj] += value;
                }
            }
        }
    }
}
