//! The paper's rollout metrics (section IV), defined precisely:
//!
//! - **jerk** ([`jerk_sum`]): Σₖ ‖j⃗ₖ‖² over an episode, where j⃗ₖ = (p⃗ₖ₊₃ − 3p⃗ₖ₊₂ + 3p⃗ₖ₊₁ −
//!   p⃗ₖ) / Δt³ is the third finite difference of the TCP position p⃗ (m) sampled at the sensor
//!   rate (50 Hz, Δt = 0.02 s). Unit: m²/s⁶ (a sum of squared jerks, as Table III; the paper
//!   writes m/s³).
//! - **RMS jerk** ([`rms_jerk`]): √(mean of ‖j⃗ₖ‖²) over a window, in m/s³ — the paper's
//!   unit, and independent of how long the window is.
//! - **attention time-varying rate** ([`attention_rate`]): the mean over points and model
//!   steps of ‖Δp⃗‖ / Δt for the encoder's attention points in normalised image coordinates
//!   ([0, 1]²) at the model rate (10 Hz, Δt = 0.1 s). Unit: 1/s (Table IV's [-/s]).
//! - **PCA of hidden states** ([`pca`]): the projection of a trajectory of hidden states onto
//!   its first principal components, and the jerk of that projected trajectory
//!   (Σ‖third difference / Δt³‖², unit 1/s⁶ as the states are unitless).

use nalgebra::DMatrix;

/// Sum of squared third finite differences / Δt³ of a trajectory of points (any
/// dimension: `[f64; 3]` positions, `Vec<f64>` projected states…).
pub fn jerk_sum<P: AsRef<[f64]>>(points: &[P], dt: f64) -> f64 {
    if points.len() < 4 || dt <= 0.0 {
        return 0.0;
    }
    let dt3 = dt * dt * dt;
    points
        .windows(4)
        .map(|w| {
            let [a, b, c, d] = [0, 1, 2, 3].map(|i| w[i].as_ref());
            (0..a.len())
                .map(|i| {
                    let j = (d[i] - 3.0 * c[i] + 3.0 * b[i] - a[i]) / dt3;
                    j * j
                })
                .sum::<f64>()
        })
        .sum()
}

/// RMS jerk of a trajectory sampled every `dt`: √(mean over its third finite differences
/// of ‖Δ³p / Δt³‖²), in m/s³ for positions in m. Unlike [`jerk_sum`] it does not grow with
/// the trajectory's length: a motion of constant jerk J has RMS jerk |J| over any window.
/// NaN for fewer than four samples.
pub fn rms_jerk<P: AsRef<[f64]>>(points: &[P], dt: f64) -> f64 {
    if points.len() < 4 || dt <= 0.0 {
        return f64::NAN;
    }
    (jerk_sum(points, dt) / (points.len() - 3) as f64).sqrt()
}

/// Mean over points and steps of ‖Δp‖ / Δt; `steps[t][k]` is point k at step t.
pub fn attention_rate(steps: &[Vec<[f32; 2]>], dt: f64) -> f64 {
    if steps.len() < 2 || dt <= 0.0 {
        return 0.0;
    }
    let mut sum = 0.0;
    let mut n = 0usize;
    for w in steps.windows(2) {
        for (a, b) in w[0].iter().zip(&w[1]) {
            let dx = (b[0] - a[0]) as f64;
            let dy = (b[1] - a[1]) as f64;
            sum += (dx * dx + dy * dy).sqrt() / dt;
            n += 1;
        }
    }
    if n == 0 { 0.0 } else { sum / n as f64 }
}

/// The Wilson score interval at 95 % (z = 1.96) of a success rate: `successes` out of
/// `trials` Bernoulli trials → (low, high) in [0, 1]; (0, 1) for no trials. Unlike the
/// normal approximation it stays inside [0, 1] and is not empty at 0 or all successes:
/// 0 of 36 gives (0, 0.096), 18 of 36 gives (0.345, 0.655).
///
/// ```
/// let (lo, hi) = dpl_testbed::closed_loop::metrics::wilson_interval(5, 10);
/// assert!((lo - 0.2366).abs() < 1e-4 && (hi - 0.7634).abs() < 1e-4);
/// ```
pub fn wilson_interval(successes: usize, trials: usize) -> (f64, f64) {
    if trials == 0 {
        return (0.0, 1.0);
    }
    let z: f64 = 1.959_964;
    let n = trials as f64;
    let p = successes.min(trials) as f64 / n;
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// Fisher's exact test, two-sided, of `a` successes in `n` trials against `b` in `m`: the
/// probability, with the margins fixed, of a table at most as likely as the observed one
/// (the convention of R's `fisher.test` and SciPy's `fisher_exact`, with the same relative
/// tolerance of 1e-7 for ties). 1 when there is nothing to compare.
///
/// ```
/// let p = dpl_testbed::closed_loop::metrics::fisher_exact(30, 36, 10, 36);
/// assert!((p - 3.7335e-6).abs() < 1e-9);
/// ```
pub fn fisher_exact(a: usize, n: usize, b: usize, m: usize) -> f64 {
    let (a, b) = (a.min(n), b.min(m));
    let successes = a + b;
    let total = n + m;
    if n == 0 || m == 0 || successes == 0 || successes == total {
        return 1.0;
    }
    // ln C(k, j) from ln Γ via a running sum of logarithms (exact enough for any trial
    // count this testbed runs).
    let ln_fact: Vec<f64> = std::iter::once(0.0)
        .chain((1..=total).scan(0.0, |acc, k| {
            *acc += (k as f64).ln();
            Some(*acc)
        }))
        .collect();
    let ln_choose = |k: usize, j: usize| ln_fact[k] - ln_fact[j] - ln_fact[k - j];
    // The probability of x successes in the first group, the margins fixed.
    let ln_p =
        |x: usize| ln_choose(n, x) + ln_choose(m, successes - x) - ln_choose(total, successes);
    let lo = successes.saturating_sub(m);
    let hi = successes.min(n);
    let observed = ln_p(a);
    let p: f64 = (lo..=hi)
        .map(ln_p)
        .filter(|&l| l <= observed + (1.0 + 1e-7f64).ln())
        .map(f64::exp)
        .sum();
    p.min(1.0)
}

/// Holm's step-down adjustment of `p` for testing them together: the i-th smallest
/// becomes the largest of `(m − j + 1)·p₍ⱼ₎` over j ≤ i (at most 1), in `p`'s order (R's
/// `p.adjust(p, "holm")`). Rejecting where the adjusted value is below α keeps the chance
/// of any false rejection among the `m` tests at most α, whatever their dependence.
///
/// ```
/// let adjusted = dpl_testbed::closed_loop::metrics::holm(&[0.01, 0.04, 0.03, 0.005]);
/// let expected = [0.03, 0.06, 0.06, 0.02];
/// assert!(adjusted.iter().zip(expected).all(|(a, e)| (a - e).abs() < 1e-12));
/// ```
pub fn holm(p: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..p.len()).collect();
    order.sort_by(|&i, &j| p[i].total_cmp(&p[j]));
    let m = p.len();
    let mut adjusted = vec![0.0; m];
    let mut running = 0.0f64;
    for (rank, &i) in order.iter().enumerate() {
        running = running.max(((m - rank) as f64 * p[i]).min(1.0));
        adjusted[i] = running;
    }
    adjusted
}

/// Mean and (population) standard deviation; (NaN, NaN) for no values.
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// Projects `states` (rows: time, columns: units) onto their first `components`
/// principal components (fewer when there are fewer units or steps); returns the projected
/// trajectory and the fraction of the variance each component explains.
///
/// The components are the right singular vectors of the mean-centred states (nalgebra's
/// SVD), each signed so that its largest loading is positive (reproducible plots).
pub fn pca(states: &[Vec<f32>], components: usize) -> (Vec<Vec<f64>>, Vec<f64>) {
    let t = states.len();
    let d = states.first().map_or(0, Vec::len);
    if t < 2 || d == 0 {
        return (vec![vec![0.0; d.min(components)]; t], vec![]);
    }
    let mut x = DMatrix::<f64>::from_fn(t, d, |i, j| f64::from(states[i][j]));
    let mean = x.row_mean();
    for mut row in x.row_iter_mut() {
        row -= &mean;
    }
    let svd = x.clone().svd(false, true);
    let Some(v_t) = svd.v_t else {
        return (vec![vec![0.0; d.min(components)]; t], vec![]);
    };
    let variance: Vec<f64> = svd.singular_values.iter().map(|s| s * s).collect();
    let total: f64 = variance.iter().sum();
    let mut order: Vec<usize> = (0..variance.len()).collect();
    order.sort_by(|&a, &b| variance[b].total_cmp(&variance[a]));
    order.truncate(components.min(d));
    let axes: Vec<Vec<f64>> = order
        .iter()
        .map(|&c| {
            let v: Vec<f64> = v_t.row(c).iter().copied().collect();
            let largest = v
                .iter()
                .fold(0.0f64, |m, x| if x.abs() > m.abs() { *x } else { m });
            let sign = if largest < 0.0 { -1.0 } else { 1.0 };
            v.into_iter().map(|x| sign * x).collect()
        })
        .collect();
    let projected = x
        .row_iter()
        .map(|row| {
            axes.iter()
                .map(|a| row.iter().zip(a).map(|(p, q)| p * q).sum())
                .collect()
        })
        .collect();
    let explained = order
        .iter()
        .map(|&c| {
            if total > 0.0 {
                variance[c] / total
            } else {
                0.0
            }
        })
        .collect();
    (projected, explained)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_interval_matches_known_values_and_stays_in_the_unit_interval() {
        let close = |(a, b): (f64, f64), (c, d): (f64, f64)| {
            assert!(
                (a - c).abs() < 1e-3 && (b - d).abs() < 1e-3,
                "{a}, {b} vs {c}, {d}"
            );
        };
        // Reference values: Wilson (1927) score interval, z = 1.96.
        close(wilson_interval(0, 10), (0.0, 0.2775));
        close(wilson_interval(10, 10), (0.7225, 1.0));
        close(wilson_interval(5, 10), (0.2366, 0.7634));
        close(wilson_interval(0, 36), (0.0, 0.0964));
        close(wilson_interval(18, 36), (0.3449, 0.6551));
        assert_eq!(wilson_interval(0, 0), (0.0, 1.0));
        // More trials, narrower interval around the same rate.
        let (a, b) = wilson_interval(9, 36);
        let (c, d) = wilson_interval(90, 360);
        assert!(c > a && d < b && c < 0.25 && d > 0.25);
    }

    #[test]
    fn fishers_exact_test_matches_published_values() {
        // Reference values: scipy.stats.fisher_exact([[a, n - a], [b, m - b]],
        // alternative="two-sided") (SciPy 1.x), which follows R's fisher.test.
        for ((a, n, b, m), expected) in [
            ((30, 36, 10, 36), 3.733_530_833_208_897_7e-6),
            ((21, 36, 8, 36), 3.579_887_621_580_204_3e-3),
            ((21, 36, 1, 36), 2.280_436_901_398_3e-7),
            ((36, 36, 0, 36), 4.519_645_926_302_555e-21),
            ((3, 4, 1, 4), 0.485_714_285_714_285_65),
        ] {
            let p = fisher_exact(a, n, b, m);
            assert!(
                (p - expected).abs() <= 1e-9 * expected.max(1e-12),
                "{a}/{n} vs {b}/{m}: {p} vs {expected}"
            );
        }
        // Nothing to tell apart: every table is at most as likely as the observed one.
        for (a, n, b, m) in [(5, 36, 5, 36), (1, 2, 1, 2), (0, 36, 0, 36), (3, 0, 2, 5)] {
            let p = fisher_exact(a, n, b, m);
            assert!((p - 1.0).abs() < 1e-12, "{a}/{n} vs {b}/{m}: {p}");
        }
    }

    #[test]
    fn holms_adjustment_matches_r() {
        // R: p.adjust(p, method = "holm").
        for (p, expected) in [
            (
                vec![0.02, 0.001, 0.5, 0.04, 0.03],
                vec![0.08, 0.005, 0.5, 0.09, 0.09],
            ),
            (vec![0.4, 0.6], vec![0.8, 0.8]),
            (vec![0.7, 0.9], vec![1.0, 1.0]),
            (vec![0.01, 0.01, 0.01], vec![0.03, 0.03, 0.03]),
            (vec![0.05], vec![0.05]),
            (vec![], vec![]),
        ] {
            let got = holm(&p);
            assert_eq!(got.len(), expected.len());
            for (g, e) in got.iter().zip(&expected) {
                assert!((g - e).abs() < 1e-12, "{p:?}: {got:?} vs {expected:?}");
            }
        }
    }

    #[test]
    fn a_cubic_has_constant_jerk() {
        // p(t) = a t³ → jerk 6a everywhere; finite differences are exact for cubics.
        let (a, dt) = (0.5, 0.02);
        let p: Vec<[f64; 3]> = (0..51)
            .map(|k| {
                let t = k as f64 * dt;
                [a * t * t * t, 0.0, -2.0 * a * t * t * t]
            })
            .collect();
        let expect = 48.0 * (36.0 * a * a + 36.0 * 4.0 * a * a);
        let got = jerk_sum(&p, dt);
        assert!((got - expect).abs() < 1e-6 * expect, "{got} vs {expect}");
    }

    /// x = D (10τ³ − 15τ⁴ + 6τ⁵), τ = t / T, sampled every `dt`.
    fn minimum_jerk_move(d: f64, t_total: f64, dt: f64) -> Vec<[f64; 1]> {
        let n = (t_total / dt) as usize;
        (0..=n)
            .map(|k| {
                let tau = k as f64 * dt / t_total;
                [d * (10.0 * tau.powi(3) - 15.0 * tau.powi(4) + 6.0 * tau.powi(5))]
            })
            .collect()
    }

    #[test]
    fn rms_jerk_of_a_cubic_is_its_jerk_whatever_the_window() {
        // p(t) = a t³ along x: jerk 6a at every instant, so the RMS over any window is 6a.
        let (a, dt) = (0.25, 0.02);
        let cubic = |n: usize| -> Vec<[f64; 3]> {
            (0..n)
                .map(|k| {
                    let t = k as f64 * dt;
                    [a * t * t * t, 0.0, 0.0]
                })
                .collect()
        };
        for n in [4, 50, 500] {
            let r = rms_jerk(&cubic(n), dt);
            assert!((r - 1.5).abs() < 1e-6, "{n} samples: {r}");
        }
        // A minimum-jerk move of D in T: ∫ jerk² dt = 720 D² / T⁵, so the RMS over the move
        // is √(720 D² / T⁶).
        let (d, t_total, dt) = (0.2, 1.5, 0.001);
        let p = minimum_jerk_move(d, t_total, dt);
        let expect = (720.0 * d * d / t_total.powi(6)).sqrt();
        let r = rms_jerk(&p, dt);
        assert!((r - expect).abs() < 0.01 * expect, "{r} vs {expect}");
        assert!(rms_jerk(&p[..3], dt).is_nan());
    }

    #[test]
    fn minimum_jerk_segment_matches_its_closed_form() {
        // x = D (10τ³ − 15τ⁴ + 6τ⁵): ∫ jerk² dt = 720 D² / T⁵.
        let (d, t_total, dt) = (0.3, 2.0, 0.001);
        let p = minimum_jerk_move(d, t_total, dt);
        let integral = jerk_sum(&p, dt) * dt;
        let expect = 720.0 * d * d / t_total.powi(5);
        assert!(
            (integral - expect).abs() < 0.01 * expect,
            "{integral} vs {expect}"
        );
        assert_eq!(jerk_sum(&p[..3], dt), 0.0);
    }

    #[test]
    fn attention_rate_of_constructed_points() {
        // Point 0 moves 0.03 right per step, point 1 stands still: mean (0.3 + 0) / 2 /s.
        let steps: Vec<Vec<[f32; 2]>> = (0..11)
            .map(|t| vec![[0.1 + 0.03 * t as f32, 0.5], [0.7, 0.7]])
            .collect();
        let r = attention_rate(&steps, 0.1);
        assert!((r - 0.15).abs() < 1e-5, "{r}");
        assert_eq!(attention_rate(&steps[..1], 0.1), 0.0);
    }

    #[test]
    fn pca_finds_the_dominant_direction() {
        let states: Vec<Vec<f32>> = (0..50)
            .map(|t| {
                let s = t as f32 / 10.0;
                vec![s, 2.0 * s, 0.01 * (t % 2) as f32, 0.0]
            })
            .collect();
        let (proj, explained) = pca(&states, 3);
        assert_eq!(proj.len(), 50);
        assert_eq!(proj[0].len(), 3);
        assert!(explained[0] > 0.99, "{explained:?}");
        // The first component is the unit direction (1, 2, 0, 0) / √5: its projection is
        // √5 · (s − mean s), increasing with time (largest loading positive).
        let s = |t: usize| t as f64 / 10.0;
        let mean_s = (0..50).map(s).sum::<f64>() / 50.0;
        for t in [0, 17, 49] {
            let expected = 5f64.sqrt() * (s(t) - mean_s);
            assert!(
                (proj[t][0] - expected).abs() < 1e-3,
                "{} vs {expected}",
                proj[t][0]
            );
        }
        let (m, s) = mean_std(&[1.0, 3.0]);
        assert_eq!((m, s), (2.0, 1.0));
    }
}
