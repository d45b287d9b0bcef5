//! The AVX-512 forms of the inner loops of [`super::direct`] and [`super::winograd`]:
//! sixteen lanes where those loops run eight, on CPUs with AVX-512 F.
//!
//! Each lane still computes one output by itself, with the same fused multiply-adds in
//! the same order as in the eight-lane loop (a product is rounded once per lane, whatever
//! the vector's width), so the results are the eight-lane kernels' **bits**. Where the
//! lanes are independent outputs (the correlation's positions, the Winograd products'
//! output channels) a vector simply holds sixteen of them; the direct weight gradient,
//! whose eight lanes are summed across at the end, holds two rows' eight-lane vectors
//! side by side instead (sixteen positions of one row would change that sum's order).

// The module is the intrinsics: each unsafe block says why it is sound.
#![allow(unsafe_code)]

use super::direct::Frame;
use super::winograd::Operand;
use std::arch::x86_64::{
    __m256, __m512, _mm256_castpd_ps, _mm256_castps_pd, _mm256_loadu_ps, _mm512_broadcast_f64x4,
    _mm512_castpd_ps, _mm512_castpd256_pd512, _mm512_castps_pd, _mm512_extractf64x4_pd,
    _mm512_fmadd_ps, _mm512_insertf64x4, _mm512_loadu_ps, _mm512_set1_ps, _mm512_setzero_ps,
    _mm512_storeu_ps,
};
use std::sync::OnceLock;

/// Whether this CPU runs the sixteen-lane loops (AVX2, FMA and AVX-512 F).
pub(super) fn supported() -> bool {
    super::direct::available() && is_x86_feature_detected!("avx512f")
}

/// Checks that this CPU runs `lanes`.
///
/// # Panics
/// For sixteen lanes on a CPU without AVX-512 F.
pub(super) fn assert_runs(lanes: super::Lanes) {
    assert!(
        lanes == super::Lanes::Eight || supported(),
        "sixteen lanes on a CPU without AVX-512 F"
    );
}

/// Whether the kernels take the sixteen-lane loops: [`supported`], and `DPL_AVX512` not
/// set to `0` (to time the eight-lane loops on the same machine; the results are the
/// same bits either way). The variable is read once per process.
pub(super) fn chosen() -> bool {
    static ON: OnceLock<bool> = OnceLock::new();
    *ON.get_or_init(|| {
        let off = std::env::var("DPL_AVX512").is_ok_and(|v| v.trim() == "0");
        !off && supported()
    })
}

/// [`super::direct`]'s correlation for `V` vectors of sixteen positions from `q` and `R`
/// output channels: every tap of every input channel accumulated in registers, then
/// stored into the wide `out` `[R, (h − 2) · w]`.
///
/// # Safety
/// AVX-512 F must be present; `q + 16 · V + 2 ≤ len = (h − 2) · w`, `wt` `[R, 9 · nb]`,
/// `out` `[R, len]` and the frame `[nb, h, w]` in size.
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn correlate_vectors<const R: usize, const V: usize>(
    f: &Frame<'_>,
    wt: &[f32],
    out: &mut [f32],
    q: usize,
) {
    let (h, w) = (f.h, f.w);
    let len = (h - 2) * w;
    let taps = 9 * f.nb;
    let mut acc = [[_mm512_setzero_ps(); V]; R];
    for ch in 0..f.nb {
        let base = f.x.as_ptr().wrapping_add(ch * h * w + q);
        for k in 0..9 {
            let shift = (k / 3) * w + k % 3;
            // SAFETY: ch · h · w + q + shift + 16 · V ≤ ch · h · w + len + 2 · w
            // = (ch + 1) · h · w (contract).
            let xs: [__m512; V] =
                std::array::from_fn(|v| unsafe { _mm512_loadu_ps(base.add(shift + 16 * v)) });
            for (r, acc) in acc.iter_mut().enumerate() {
                // SAFETY: r · taps + ch · 9 + k < R · taps ≤ wt.len() (contract).
                let wv = _mm512_set1_ps(unsafe { *wt.get_unchecked(r * taps + ch * 9 + k) });
                for (a, x) in acc.iter_mut().zip(xs) {
                    *a = _mm512_fmadd_ps(wv, x, *a);
                }
            }
        }
    }
    for (r, acc) in acc.iter().enumerate() {
        for (v, a) in acc.iter().enumerate() {
            // SAFETY: r · len + q + 16 · (v + 1) ≤ R · len ≤ out.len() (contract).
            unsafe { _mm512_storeu_ps(out.as_mut_ptr().add(r * len + q + 16 * v), *a) };
        }
    }
}

/// [`super::winograd`]'s block product with sixteen lanes: `C[r, 16v..16v + 16] (+)=
/// Σ_{k < steps} A(r, k) · B(k, 16v..16v + 16)` for `R` rows and `V` vectors, in
/// registers, the steps in order; `C`'s rows `stride` apart, accumulated onto with
/// `accumulate`.
///
/// # Safety
/// AVX-512 F must be present; `a.data` must hold `(R − 1) · a.row + (steps − 1) · a.step +
/// 1` floats, `b.data` `(steps − 1) · b.step + 16 · V` and `c` `(R − 1) · stride + 16 · V`.
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn block<const R: usize, const V: usize>(
    a: Operand<'_>,
    b: Operand<'_>,
    steps: usize,
    (c, stride): (&mut [f32], usize),
    accumulate: bool,
) {
    let mut acc = [[_mm512_setzero_ps(); V]; R];
    if accumulate {
        for (r, acc) in acc.iter_mut().enumerate() {
            for (j, acc) in acc.iter_mut().enumerate() {
                // SAFETY: r · stride + 16 · j + 16 ≤ c.len() (contract).
                *acc = unsafe { _mm512_loadu_ps(c.as_ptr().add(r * stride + 16 * j)) };
            }
        }
    }
    let (ap, bp) = (a.data.as_ptr(), b.data.as_ptr());
    for k in 0..steps {
        // SAFETY: k · b.step + 16 · j + 16 ≤ b.data.len() (contract).
        let bv: [__m512; V] =
            std::array::from_fn(|j| unsafe { _mm512_loadu_ps(bp.add(k * b.step + 16 * j)) });
        for (r, acc) in acc.iter_mut().enumerate() {
            // SAFETY: r · a.row + k · a.step < a.data.len() (contract).
            let av = _mm512_set1_ps(unsafe { *ap.add(r * a.row + k * a.step) });
            for (acc, bv) in acc.iter_mut().zip(bv) {
                *acc = _mm512_fmadd_ps(av, bv, *acc);
            }
        }
    }
    for (r, acc) in acc.iter().enumerate() {
        for (j, acc) in acc.iter().enumerate() {
            // SAFETY: as the loads above.
            unsafe { _mm512_storeu_ps(c.as_mut_ptr().add(r * stride + 16 * j), *acc) };
        }
    }
}

/// [`super::direct`]'s weight-gradient block with two rows of `g` per vector: `2 · P`
/// rows of the wide `g` (`[2 · P, (h − 2) · w]`) against every channel of `x`, into `dw`
/// `[2 · P, nb, 9]`. A vector holds eight positions of row `2p` in its low half and the
/// same eight of row `2p + 1` in its high half, against the shifted `x` in both halves, so
/// each half accumulates what the eight-lane loop's vector of that row does, and is summed
/// across in the same order: the same bits.
///
/// # Safety
/// AVX-512 F must be present. The vector loop reads `g[r · len + q .. + 8]` and
/// `x[b · h · w + ki · w + kj + q .. + 8]` for `q + 10 ≤ len = (h − 2) · w`, in bounds for
/// `g` `[2 · P, len]`, `x` `[nb, h, w]` and `dw` `[2 · P, nb, 9]`.
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn weight_block<const P: usize>(g: &[f32], f: &Frame<'_>, dw: &mut [f32]) {
    let (h, w) = (f.h, f.w);
    let len = (h - 2) * w;
    let vector_end = len.saturating_sub(2) / 8 * 8;
    assert!(g.len() >= 2 * P * len && dw.len() >= 2 * P * f.nb * 9 && f.x.len() >= f.nb * h * w);
    for b in 0..f.nb {
        for ki in 0..3 {
            let xs = &f.x[b * h * w + ki * w..][..len];
            let mut acc = [[_mm512_setzero_ps(); 3]; P];
            let mut q = 0;
            while q < vector_end {
                // SAFETY: q + 8 + 2 ≤ len = xs.len() (see above).
                let xv: [__m512; 3] = std::array::from_fn(|kj| unsafe { both(xs, q + kj) });
                for (p, acc) in acc.iter_mut().enumerate() {
                    // SAFETY: (2p + 1) · len + q + 8 ≤ 2 · P · len ≤ g.len().
                    let gv = unsafe { pair(g, 2 * p * len + q, len) };
                    for (a, x) in acc.iter_mut().zip(xv) {
                        *a = _mm512_fmadd_ps(gv, x, *a);
                    }
                }
                q += 8;
            }
            for (p, acc) in acc.iter().enumerate() {
                for (half, r) in [2 * p, 2 * p + 1].into_iter().enumerate() {
                    let gr = &g[r * len..(r + 1) * len];
                    for (kj, a) in acc.iter().enumerate() {
                        let mut sum = super::direct::lane_sum(half_of(*a, half));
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
}

/// The eight floats at `s[i..]` in both halves of a vector.
///
/// # Safety
/// AVX-512 F must be present and `i + 8 ≤ s.len()`.
#[target_feature(enable = "avx512f")]
unsafe fn both(s: &[f32], i: usize) -> __m512 {
    // SAFETY: i + 8 ≤ s.len() (contract).
    let v = unsafe { _mm256_loadu_ps(s.as_ptr().add(i)) };
    _mm512_castpd_ps(_mm512_broadcast_f64x4(_mm256_castps_pd(v)))
}

/// The eight floats at `s[i..]` in the low half and those at `s[i + apart..]` in the high.
///
/// # Safety
/// AVX-512 F must be present and `i + apart + 8 ≤ s.len()`.
#[target_feature(enable = "avx512f")]
unsafe fn pair(s: &[f32], i: usize, apart: usize) -> __m512 {
    // SAFETY: i + 8 ≤ i + apart + 8 ≤ s.len() (contract).
    let (lo, hi) = unsafe {
        (
            _mm256_loadu_ps(s.as_ptr().add(i)),
            _mm256_loadu_ps(s.as_ptr().add(i + apart)),
        )
    };
    let lo = _mm512_castpd256_pd512(_mm256_castps_pd(lo));
    _mm512_castpd_ps(_mm512_insertf64x4::<1>(lo, _mm256_castps_pd(hi)))
}

/// The low (`half` 0) or high (1) eight lanes of `v`.
#[target_feature(enable = "avx512f")]
fn half_of(v: __m512, half: usize) -> __m256 {
    let v = _mm512_castps_pd(v);
    _mm256_castpd_ps(if half == 0 {
        _mm512_extractf64x4_pd::<0>(v)
    } else {
        _mm512_extractf64x4_pd::<1>(v)
    })
}
