//! Statistics of a fit: the noise of the data, the test that decides how many point forces
//! the data support, and the adequacy test of a finished fit.
//!
//! Noise model. The observed points are d_i = p(s_i) + ε_i with independent noise. The
//! arc-length offsets α_i absorb each point's tangential component, so a point carries two
//! residual components, along two normals e_1 (in the overall bending plane) and e_2 = t × e_1,
//! with variances v_1, v_2. They are estimated from fourth differences of the data
//! (`NoiseEstimate::from_points`), independently of any fit. A correct model with p
//! (effective) parameters leaves, by Satterthwaite's approximation,
//!
//! ```text
//! RSS ≈ c χ²_ν,   c = (v_1² + v_2²)/(v_1 + v_2),   ν = k N_p − p,   k = (v_1 + v_2)²/(v_1² + v_2²)
//! ```
//! (k = 2 for isotropic noise, 1 for noise confined to the bending plane).
//!
//! Adding a force (q = 3 parameters: c_x, c_y, σ) to a model that already explains the data
//! lowers RSS by about v χ²_q; the test statistic is
//!
//! ```text
//! F = (RSS_{K−1} − RSS_K) / (q v̂_max)  ~  F(q, ν̂)      under "K − 1 forces suffice"
//! ```
//! with v̂_max = max(v̂_1, v̂_2) (exact for isotropic noise, conservative otherwise) and ν̂ the
//! degrees of freedom of the noise estimate. The denominator comes from the data, not from
//! the larger fit's residual, so a fit still short of forces (whose residual holds misfit) does
//! not dilute the test. The force's location is searched over, which makes the true
//! false-alarm rate higher than the nominal α (the look-elsewhere effect); it is measured in
//! `docs/method.md` on single-load cases.

use nalgebra::Vector3;
use serde::Serialize;
use statrs::distribution::{ChiSquared, ContinuousCDF, FisherSnedecor, Normal};

pub use crate::noise::{NoiseEstimate, noise_floor_var_m2, noise_rms_m, normal_frames};

/// Parameters of one point force: c_x, c_y and its location σ.
pub const PARAMS_PER_FORCE: usize = 3;

/// Default false-alarm rate of the force-count test (`estimate --alpha`).
pub const DEFAULT_ALPHA: f64 = 0.01;

/// False-alarm rate of the adequacy test (the χ² and runs tests at half of it each).
pub const ADEQUACY_ALPHA: f64 = 0.01;

/// The relative cost tolerance of an LM fit that stops once a step lowers the cost by less
/// than `units` χ² units σ̂² (σ̂ the noise RMS per component): a relative decrease of
/// units / (3 N_p) of a cost at its expected 3 N_p σ̂² (for `points` = N_p observed points).
pub fn chi2_cost_tolerance(units: f64, points: usize) -> f64 {
    units / (3.0 * points.max(1) as f64)
}

/// Upper tail P(F(d1, d2) > x); NaN when a dof is not positive.
pub fn f_upper_tail(x: f64, d1: f64, d2: f64) -> f64 {
    if !(x.is_finite() && d1 > 0.0 && d2 > 0.0) {
        return if x == f64::INFINITY { 0.0 } else { f64::NAN };
    }
    if d2.is_infinite() {
        // A known noise (NoiseEstimate::known): F(d1, ∞) is χ²_d1 / d1.
        return ChiSquared::new(d1).map_or(f64::NAN, |c| c.sf(d1 * x.max(0.0)));
    }
    match FisherSnedecor::new(d1, d2) {
        Ok(f) => f.sf(x.max(0.0)),
        Err(_) => f64::NAN,
    }
}

/// The critical value of F(d1, d2) at upper-tail probability `alpha`.
pub fn f_critical(alpha: f64, d1: f64, d2: f64) -> f64 {
    if d2.is_infinite() {
        return ChiSquared::new(d1).map_or(f64::INFINITY, |c| c.inverse_cdf(1.0 - alpha) / d1);
    }
    match FisherSnedecor::new(d1, d2) {
        Ok(f) => f.inverse_cdf(1.0 - alpha),
        Err(_) => f64::INFINITY,
    }
}

/// z_{α/2}: the two-sided standard normal quantile at false-alarm rate `alpha`.
pub fn z_two_sided(alpha: f64) -> f64 {
    Normal::standard().inverse_cdf(1.0 - 0.5 * alpha)
}

/// The test of one more force: F statistic and p-value of lowering the RSS from `rss_before`
/// to `rss_after` with `added` more parameters (module doc).
pub fn added_force_test(noise: &NoiseEstimate, rss_before_m2: f64, rss_after_m2: f64, added: usize) -> (f64, f64) {
    added_force_test_against(noise.max_var_m2(), noise.dof, rss_before_m2, rss_after_m2, added)
}

/// [`added_force_test`] against a noise variance `var_m2` with `dof` degrees of freedom (e.g.
/// the variance along the change of a fit under correlated noise, [`CorrelatedNoise`]).
pub fn added_force_test_against(
    var_m2: f64,
    dof: f64,
    rss_before_m2: f64,
    rss_after_m2: f64,
    added: usize,
) -> (f64, f64) {
    if var_m2 <= 0.0 {
        return (f64::INFINITY, 0.0);
    }
    let stat = (rss_before_m2 - rss_after_m2).max(0.0) / (added as f64 * var_m2);
    (stat, f_upper_tail(stat, added as f64, dof.max(1.0)))
}

/// False-alarm rate of the test for residuals correlated along the rod
/// ([`CorrelatedNoise::from_residuals`]): one-sided on the lag-1 autocorrelation of each normal
/// component, Bonferroni over the two.
pub const CORRELATION_ALPHA: f64 = 0.01;

/// Lags (in points) of the variogram that [`CorrelatedNoise::from_residuals`] fits.
pub const VARIOGRAM_LAGS: usize = 12;

/// Largest correlation between neighbouring points of the correlated part (a correlation
/// length of about 20 points): an error smoother than that is a shape, not noise.
pub const MAX_RHO: f64 = 0.95;

/// Residual noise that may be correlated along the rod (issue 24): per normal component
/// c ∈ {1, 2} (the frames of [`normal_frames`]),
///
/// ```text
/// Cov(ε_{c,i}, ε_{c,j}) = w_c δ_ij + g_c ρ^|i−j|        (white + AR(1) in the point index)
/// ```
///
/// The fourth differences of [`NoiseEstimate`] cancel a smooth error (they see w_c only), so a
/// count test against them buys significance for every force that fits a little of it. The
/// correlated part is estimated from a fit's residuals by their variogram
/// V_c(k) = ½ E(r_{c,i+k} − r_{c,i})² = w_c + g_c (1 − ρ^k), k = 1 … [`VARIOGRAM_LAGS`]:
/// at short lags a fit's smooth columns (base pose, forces) remove almost nothing from it,
/// unlike the residuals' variance or their sum of autocovariances, which the fit's smooth
/// columns absorb. The force-count test then measures an added force against the noise
/// variance along the change it makes to the fitted shape u (a smooth vector):
/// u'Σu / u'u = w_c + g_c Σ_ij u_i u_j ρ^|i−j| / Σ u_i², up to (1 + ρ)/(1 − ρ) times g_c.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CorrelatedNoise {
    /// White variance w_c per normal component \[m²\].
    pub white_var_m2: [f64; 2],
    /// Correlated variance g_c per normal component \[m²\] (zero when not detected).
    pub correlated_var_m2: [f64; 2],
    /// Correlation ρ between neighbouring points of the correlated part.
    pub rho: f64,
    /// The detection statistic: the larger of √N r₁ over the two components (r₁ the lag-1
    /// autocorrelation of the residuals), N(0, 1) for white residuals.
    pub lag1_z: f64,
    /// Whether the residuals are correlated at [`CORRELATION_ALPHA`].
    pub detected: bool,
    /// Degrees of freedom of the correlated estimate: k N (1 − ρ)/(1 + ρ), the number of
    /// effectively independent residual components.
    pub dof: f64,
}

impl CorrelatedNoise {
    /// The noise model of a fit's `residuals` at its `model_points` (module doc). Fewer than
    /// 4 × [`VARIOGRAM_LAGS`] points: white, not detected.
    pub fn from_residuals(residuals: &[Vector3<f64>], model_points: &[Vector3<f64>]) -> Self {
        let n = residuals.len();
        let white = |v: [f64; 2]| Self {
            white_var_m2: v,
            correlated_var_m2: [0.0; 2],
            rho: 0.0,
            lag1_z: 0.0,
            detected: false,
            dof: 2.0 * n as f64,
        };
        let frames = normal_frames(model_points);
        if n < 4 * VARIOGRAM_LAGS || frames.len() != n {
            return white([0.0; 2]);
        }
        let comps: [Vec<f64>; 2] =
            std::array::from_fn(|c| residuals.iter().zip(&frames).map(|(r, e)| r.dot(&e[c])).collect());
        let sq = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>();
        let var0 = [sq(&comps[0]) / n as f64, sq(&comps[1]) / n as f64];
        let big = var0[0].max(var0[1]);
        // A component with under 1% of the other's variance (noise confined to a plane) is
        // left out of the detection and the fit.
        let active = [var0[0] > 1e-2 * big, var0[1] > 1e-2 * big];
        let lag1_z = (0..2)
            .filter(|&c| active[c])
            .map(|c| {
                let a = &comps[c];
                let r1 = a.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / sq(a);
                r1 * (n as f64).sqrt()
            })
            .fold(f64::NEG_INFINITY, f64::max);
        let normal = Normal::standard();
        let z_crit = normal.inverse_cdf(1.0 - 0.5 * CORRELATION_ALPHA);
        if !(big > 0.0 && lag1_z > z_crit) {
            return Self { lag1_z: if lag1_z.is_finite() { lag1_z } else { 0.0 }, ..white(var0) };
        }
        let vario: [Vec<f64>; 2] = std::array::from_fn(|c| {
            let a = &comps[c];
            (1..=VARIOGRAM_LAGS)
                .map(|k| a.windows(k + 1).map(|w| (w[k] - w[0]).powi(2)).sum::<f64>() / (2.0 * (n - k) as f64))
                .collect()
        });
        // For each ρ on a grid, (w_c, g_c) ≥ 0 by least squares; the ρ of the smallest
        // squared misfit, each component's relative to its own level.
        let mut best = (f64::INFINITY, 0.0, [[0.0; 2]; 2]);
        for step in 1..=((MAX_RHO * 100.0).round() as usize) {
            let rho = step as f64 / 100.0;
            let x: Vec<f64> = (1..=VARIOGRAM_LAGS).map(|k| 1.0 - rho.powi(k as i32)).collect();
            let mut cost = 0.0;
            let mut wg = [[0.0; 2]; 2];
            for c in (0..2).filter(|&c| active[c]) {
                let (w, g) = nonnegative_line_fit(&x, &vario[c]);
                let scale = var0[c].max(1e-300);
                cost += x.iter().zip(&vario[c]).map(|(xi, v)| ((w + g * xi - v) / scale).powi(2)).sum::<f64>();
                wg[c] = [w, g];
            }
            if cost < best.0 {
                best = (cost, rho, wg);
            }
        }
        let (_, rho, wg) = best;
        let k = active.iter().filter(|a| **a).count() as f64;
        Self {
            white_var_m2: [wg[0][0], wg[1][0]],
            correlated_var_m2: [wg[0][1], wg[1][1]],
            rho,
            lag1_z,
            detected: true,
            dof: (k * n as f64 * (1.0 - rho) / (1.0 + rho)).max(1.0),
        }
    }

    /// The noise variance along a change `change` of the fitted shape (per point, e.g. the
    /// difference of two fits' model points), in the normal frames of `model_points`: the larger
    /// over the two components of (w_c Σu_i² + g_c Σ_ij u_i u_j ρ^|i−j|) / Σu_i² \[m²\]; the white
    /// variance when the change is zero.
    pub fn var_along_m2(&self, change: &[Vector3<f64>], model_points: &[Vector3<f64>]) -> f64 {
        let frames = normal_frames(model_points);
        (0..2)
            .map(|c| {
                let u: Vec<f64> = change.iter().zip(&frames).map(|(d, e)| d.dot(&e[c])).collect();
                let uu: f64 = u.iter().map(|x| x * x).sum();
                if uu <= 0.0 {
                    return self.white_var_m2[c] + self.correlated_var_m2[c];
                }
                self.white_var_m2[c] + self.correlated_var_m2[c] * ar_sum(&u, self.rho) / uu
            })
            .fold(0.0, f64::max)
    }

    /// uᵀΣu for a vector given by its two normal components per point, `u[c][i]` \[m²\] times
    /// the square of u's unit: Σ_c (w_c Σ_i u_ci² + g_c Σ_ij u_ci u_cj ρ^|i−j|).
    pub fn quadratic_form_m2(&self, u: &[Vec<f64>; 2]) -> f64 {
        (0..2)
            .map(|c| {
                let uu: f64 = u[c].iter().map(|x| x * x).sum();
                self.white_var_m2[c] * uu + self.correlated_var_m2[c] * ar_sum(&u[c], self.rho)
            })
            .sum()
    }

    /// Whether the residuals are smoother than any noise model: correlated, with ρ at
    /// [`MAX_RHO`]. They hold a shape the fit misses (a variogram still rising at
    /// [`VARIOGRAM_LAGS`]), not noise.
    pub fn saturated(&self) -> bool {
        self.detected && self.rho >= MAX_RHO - 1e-9
    }

    /// RMS of the correlated part per point, √(g_1 + g_2) \[m\].
    pub fn correlated_rms_m(&self) -> f64 {
        (self.correlated_var_m2[0] + self.correlated_var_m2[1]).sqrt()
    }

    /// Correlation length of the correlated part in points, −1/ln ρ (0 when white).
    pub fn correlation_points(&self) -> f64 {
        if self.rho > 0.0 { -1.0 / self.rho.ln() } else { 0.0 }
    }
}

/// Σ_ij u_i u_j ρ^|i−j| = 2 Σ_i u_i f_i − Σ u_i², f_i = u_i + ρ f_{i−1}, in O(N).
fn ar_sum(u: &[f64], rho: f64) -> f64 {
    let mut f = 0.0;
    let mut cross = 0.0;
    let mut uu = 0.0;
    for &x in u {
        f = x + rho * f;
        cross += x * f;
        uu += x * x;
    }
    2.0 * cross - uu
}

/// Least squares of y ≈ w + g x with w, g ≥ 0.
fn nonnegative_line_fit(x: &[f64], y: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxx: f64 = x.iter().map(|xi| (xi - mx).powi(2)).sum();
    let sxy: f64 = x.iter().zip(y).map(|(xi, yi)| (xi - mx) * (yi - my)).sum();
    let g = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    let w = my - g * mx;
    if g < 0.0 {
        (my.max(0.0), 0.0)
    } else if w < 0.0 {
        let sx2: f64 = x.iter().map(|xi| xi * xi).sum();
        (0.0, if sx2 > 0.0 { (x.iter().zip(y).map(|(a, b)| a * b).sum::<f64>() / sx2).max(0.0) } else { 0.0 })
    } else {
        (w, g)
    }
}

/// Whether a fit explains the data: its residual against the noise, and the order of the
/// residuals' signs along the rod.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Adequacy {
    /// RSS / c (module doc) — a χ² with `dof` degrees of freedom for a correct model.
    pub chi2: f64,
    /// ν = k N_p − p_eff.
    pub dof: f64,
    /// P(F(ν, ν̂) > χ²/ν): the residual is this likely or larger under a correct model (ν̂: the
    /// noise estimate's dof).
    pub p_value: f64,
    /// The smaller p-value of the two runs tests (in-plane and out-of-plane normal residual
    /// signs along s; too few runs = systematic misfit), times 2 (Bonferroni).
    pub runs_p_value: f64,
    /// RMS of the fit over the noise RMS.
    pub rms_over_noise: f64,
    /// Both p-values at least [`ADEQUACY_ALPHA`] / 2.
    pub consistent: bool,
}

/// A residual component whose RMS is at most this fraction of the noise is not runs-tested
/// ([`adequacy`]): its signs are rounding (the out-of-plane residuals of planar points).
pub const RUNS_FLOOR: f64 = 1e-6;

/// One-sided Wald–Wolfowitz runs test: P(runs ≤ observed) for the signs of `v` (zeros skipped),
/// normal approximation with continuity correction. 1 when there are too few signs.
pub fn runs_test_p_value(v: &[f64]) -> f64 {
    let signs: Vec<bool> = v.iter().filter(|x| **x != 0.0 && x.is_finite()).map(|x| *x > 0.0).collect();
    let n1 = signs.iter().filter(|s| **s).count() as f64;
    let n2 = signs.len() as f64 - n1;
    let n = n1 + n2;
    if n1 < 2.0 || n2 < 2.0 {
        return 1.0;
    }
    let runs = 1.0 + signs.windows(2).filter(|w| w[0] != w[1]).count() as f64;
    let mean = 2.0 * n1 * n2 / n + 1.0;
    let var = 2.0 * n1 * n2 * (2.0 * n1 * n2 - n) / (n * n * (n - 1.0));
    if var <= 0.0 {
        return 1.0;
    }
    let z = (runs + 0.5 - mean) / var.sqrt();
    Normal::standard().cdf(z)
}

/// The adequacy of a fit with residuals `residuals` at model points `model_points`, and
/// `parameters` effective parameters, against the noise estimate.
pub fn adequacy(
    noise: &NoiseEstimate,
    residuals: &[Vector3<f64>],
    model_points: &[Vector3<f64>],
    parameters: f64,
) -> Adequacy {
    let rss: f64 = residuals.iter().map(|r| r.norm_squared()).sum();
    let rms = (rss / residuals.len().max(1) as f64).sqrt();
    let dof = noise.residual_dof(parameters);
    let c = noise.scale_m2();
    let chi2 = if c > 0.0 { rss / c } else { f64::INFINITY };
    let p_value = if noise.usable() { f_upper_tail(chi2 / dof, dof, noise.dof) } else { f64::NAN };
    let frames = normal_frames(model_points);
    let runs_p_value = if frames.len() == residuals.len() {
        // A component at the rounding level of the noise (planar points: the residuals out of
        // their plane are the model's rounding) has signs without meaning: not tested.
        let floor = RUNS_FLOOR * noise.rms_m();
        let p = |k: usize| {
            let v: Vec<f64> = residuals.iter().zip(&frames).map(|(r, e)| r.dot(&e[k])).collect();
            let rms = (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt();
            if rms <= floor { 1.0 } else { runs_test_p_value(&v) }
        };
        (2.0 * p(0).min(p(1))).min(1.0)
    } else {
        1.0
    };
    let half = 0.5 * ADEQUACY_ALPHA;
    Adequacy {
        chi2,
        dof,
        p_value,
        runs_p_value,
        rms_over_noise: if noise.rms_m() > 0.0 { rms / noise.rms_m() } else { f64::INFINITY },
        consistent: p_value >= half && runs_p_value >= half,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_distr::StandardNormal;

    use crate::noise::tests::noisy_arc;

    /// Residuals on a circular arc of 134 points: white noise of sd `w` per normal component
    /// plus an AR(1) part of sd `g` and neighbour correlation `rho` (stationary start), and the
    /// arc's clean points as the model points.
    fn correlated_residuals(w: f64, g: f64, rho: f64, seed: u64) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let clean = noisy_arc(134, [0.0, 0.0], 0);
        let frames = normal_frames(&clean);
        let mut ar = [0.0f64; 2];
        let mut res = Vec::new();
        for (i, e) in frames.iter().enumerate() {
            let mut r = Vector3::zeros();
            for c in 0..2 {
                let z: f64 = rng.sample(StandardNormal);
                ar[c] = if i == 0 { g * z } else { rho * ar[c] + (1.0 - rho * rho).sqrt() * g * z };
                let white: f64 = rng.sample(StandardNormal);
                r += e[c] * (ar[c] + w * white);
            }
            res.push(r);
        }
        (res, clean)
    }

    /// A known noise's infinite dof: F(d1, ∞) is χ²_d1/d1, the limit of F(d1, d2) (within
    /// 1e-4 at d2 = 1e7), and the critical value inverts the tail.
    #[test]
    fn f_with_infinite_denominator_dof_is_chi_square() {
        for d1 in [1.0, 3.0, 19.0] {
            for x in [0.2, 1.0, 2.5, 6.0] {
                let exact = ChiSquared::new(d1).unwrap().sf(d1 * x);
                assert!((f_upper_tail(x, d1, f64::INFINITY) - exact).abs() < 1e-14);
                assert!((f_upper_tail(x, d1, 1e7) - exact).abs() < 1e-4, "d1 {d1}, x {x}");
            }
            let c = f_critical(0.01, d1, f64::INFINITY);
            assert!((f_upper_tail(c, d1, f64::INFINITY) - 0.01).abs() < 1e-10);
        }
        let known = NoiseEstimate::known(1e-3, false, 11);
        assert!(known.is_known() && known.usable());
        assert!((known.components_per_point() - 2.0).abs() < 1e-15);
        assert!((known.rms_m() - 1e-3 * 2f64.sqrt()).abs() < 1e-18);
        assert!((NoiseEstimate::known(1e-3, true, 11).components_per_point() - 1.0).abs() < 1e-15);
    }

    /// White residuals are flagged at about the nominal 1 % (at most 8 of 300 draws: the
    /// binomial tail at 1e-4 is 9), and an AR(1) error is detected every time, with its ρ and
    /// correlated sd recovered within 4 × the spread of their mean over the draws.
    #[test]
    fn correlated_noise_is_detected_and_recovered() {
        let flagged = (0..300)
            .filter(|&seed| {
                let (r, m) = correlated_residuals(8e-5, 0.0, 0.0, seed);
                CorrelatedNoise::from_residuals(&r, &m).detected
            })
            .count();
        assert!(flagged <= 8, "{flagged} of 300 white draws flagged");
        let fits: Vec<CorrelatedNoise> = (0..60)
            .map(|seed| {
                let (r, m) = correlated_residuals(1e-5, 3e-5, 0.8, 1000 + seed);
                CorrelatedNoise::from_residuals(&r, &m)
            })
            .collect();
        assert!(fits.iter().all(|f| f.detected), "an AR(1) error of 3x the white noise went undetected");
        let mean_sd = |v: &[f64]| {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt();
            (m, sd / (v.len() as f64).sqrt())
        };
        let (rho, rho_se) = mean_sd(&fits.iter().map(|f| f.rho).collect::<Vec<_>>());
        let (g, g_se) = mean_sd(
            &fits.iter().map(|f| (0.5 * (f.correlated_var_m2[0] + f.correlated_var_m2[1])).sqrt()).collect::<Vec<_>>(),
        );
        println!("rho {rho:.3} ± {rho_se:.3}, g {g:.3e} ± {g_se:.1e}");
        // The mean of 60 fits to 134 points: a bias of at most 0.05 in ρ and 15 % in the sd
        // (the variogram's smallest lags sit where ρ^k is still large), beyond 4 standard errors.
        assert!((rho - 0.8).abs() < 0.05 + 4.0 * rho_se, "rho {rho} ± {rho_se}");
        assert!((g - 3e-5).abs() < 0.15 * 3e-5 + 4.0 * g_se, "g {g} ± {g_se}");
    }

    /// The noise along a change against the double sum Σ_ij u_i u_j Σ_ij written out.
    #[test]
    fn variance_along_a_change_is_the_quadratic_form() {
        let (r, m) = correlated_residuals(1e-5, 3e-5, 0.8, 7);
        let c = CorrelatedNoise::from_residuals(&r, &m);
        assert!(c.detected);
        let frames = normal_frames(&m);
        let change: Vec<Vector3<f64>> = (0..m.len())
            .map(|i| frames[i][1] * (i as f64 / 40.0).sin() + frames[i][0] * 0.3 * (i as f64 / 25.0).cos())
            .collect();
        let mut best = 0.0f64;
        for k in 0..2 {
            let u: Vec<f64> = change.iter().zip(&frames).map(|(d, e)| d.dot(&e[k])).collect();
            let uu: f64 = u.iter().map(|x| x * x).sum();
            let mut q = 0.0;
            for i in 0..u.len() {
                for j in 0..u.len() {
                    let cov = c.correlated_var_m2[k] * c.rho.powi((i as i32 - j as i32).abs())
                        + if i == j { c.white_var_m2[k] } else { 0.0 };
                    q += u[i] * u[j] * cov;
                }
            }
            best = best.max(q / uu);
        }
        let v = c.var_along_m2(&change, &m);
        assert!((v - best).abs() <= 1e-12 * best, "{v} vs {best}");
    }

    /// The normal quantiles against the tables: z_{0.025} = 1.959964, z_{0.005} = 2.575829.
    #[test]
    fn two_sided_normal_quantiles() {
        assert!((z_two_sided(0.05) - 1.959_964).abs() < 1e-6);
        assert!((z_two_sided(0.01) - 2.575_829).abs() < 1e-6);
    }

    /// The F tail against a closed form: F(2, d2) has P(F > x) = (1 + 2x/d2)^(−d2/2).
    #[test]
    fn f_tail_matches_closed_form() {
        for (x, d2) in [(0.5f64, 10.0f64), (3.0, 50.0), (7.0, 120.0)] {
            let exact = (1.0 + 2.0 * x / d2).powf(-d2 / 2.0);
            assert!((f_upper_tail(x, 2.0, d2) - exact).abs() < 1e-10);
        }
    }

    /// Runs test: alternating signs are not flagged, two long runs are.
    #[test]
    fn runs_test_flags_long_runs_only() {
        let alternating: Vec<f64> = (0..60).map(|i| if i % 2 == 0 { 1.0 } else { -1.0 }).collect();
        assert!(runs_test_p_value(&alternating) > 0.99);
        let blocks: Vec<f64> = (0..60).map(|i| if i < 30 { 1.0 } else { -1.0 }).collect();
        assert!(runs_test_p_value(&blocks) < 1e-6);
    }
}
