//! Synthetic observations of a solved rod: what a camera, a shape sensor or a tracker and its
//! extraction step deliver. The only place that draws random numbers; every draw comes from a
//! ChaCha8 generator seeded with [`ObservationSpec::seed`], which is recorded in the outputs.
//!
//! ```text
//! h      = L / (N_p − 1)                              nominal spacing of the whole rod
//! [s_a, s_b] = [a L, (1 − b) L]                       observed span (missing base a, tip b)
//! n      = N_p, or ⌊(s_b − s_a)/h⌋ + 1 with a part missing (the same spacing, fewer points)
//! h_k    = h (r = 1), else h̄ · 2/(1 + r) · (1 + (r − 1) k/(n − 2)),  h̄ = (s_b − s_a)/(n − 1):
//!          the spacings k = 0..n−2, r = `density_ratio` = h_{n−2}/h_0
//! s_i*   = s_a + Σ_{k<i} h_k                          nominal arc lengths (the last is s_b when
//!                                                     the spacing fits the span)
//! s_i    = clamp(s_i* + U(−j w_i, j w_i), s_a, s_b)   true arc lengths, w_i = min(h_{i−1}, h_i)
//! d_i    = T(p0 + (1 + e)(p(s_i) − p0)) + ε_i + c_i + o_i   observed points
//! ε_i    ~ N(0, σ² I), plus N(0, σ_out² I) with probability `outlier_fraction`
//! c_i    = ρ_i c_{i−1} + √(1 − ρ_i²) σ_c z_i,  ρ_i = exp(−(s_i − s_{i−1})/ℓ),  c_0 = σ_c z_0
//!          (z_i ~ N(0, I)): the exponential (Ornstein–Uhlenbeck) kernel σ_c² exp(−|Δs|/ℓ),
//!          sampled exactly at the true arc lengths, stationary from the first point
//! o_i    = δ u_i at k distinct points i ≥ 1 (`outlier_count`, `outlier_size_m`), u_i a random
//!          unit vector normal to the local tangent (in the camera plane when one is set)
//! T      = misregistration: rotation R(θ) about the base point p0, then translation Δ;
//!          e = `scale_error_fraction` (a calibration scale about p0)
//! ```
//! ε_i and c_i are projected onto the camera plane when `in_plane_normal` is set.
//!
//! Draw order (fixed, so a seed reproduces the same points): on ChaCha8 stream 0, all jitters,
//! then all noise vectors (x, y, z per point), then per point an outlier coin and, for
//! outliers, a vector — exactly as before the error models below existed. The correlated error
//! draws from stream [`STREAM_CORRELATED`] and the outlier count from [`STREAM_OUTLIERS`] of
//! the same seed, and only when they are on: with their defaults a seed gives the very same
//! points as it always did, and turning one on changes no other draw. (A missing part or an
//! uneven density moves the arc lengths themselves, so every point with them.)

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Uniform};

use crate::math::so3;

/// The ChaCha8 stream of the correlated error c_i (stream 0 holds the original draws).
pub const STREAM_CORRELATED: u64 = 1;
/// The ChaCha8 stream of the `outlier_count` outliers: their points, then their directions.
pub const STREAM_OUTLIERS: u64 = 2;

/// Settings of the observation model (`[observation]` in a scenario).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObservationSpec {
    /// RNG seed.
    pub seed: u64,
    /// Number of points N_p over the whole rod (fewer are observed when a part is missing).
    pub points: usize,
    /// Noise standard deviation per coordinate σ \[m\] (default 0.08 mm).
    pub noise_sd_m: f64,
    /// Arc-length jitter half-width as a fraction j of the spacing h (default 0.25).
    pub arc_jitter_fraction: f64,
    /// Normal of the camera plane: noise (iid and correlated) is confined to the plane when set.
    pub in_plane_normal: Option<Vector3<f64>>,
    /// Base misregistration: translation Δ \[m\].
    pub base_offset_m: Vector3<f64>,
    /// Base misregistration: XYZ Euler angles θ of a rotation about the base point \[rad\].
    pub base_rotation_rad: Vector3<f64>,
    /// Probability that a point is an outlier.
    pub outlier_fraction: f64,
    /// Standard deviation of the extra outlier displacement per coordinate \[m\].
    pub outlier_sd_m: f64,
    /// RMS per coordinate σ_c of the error correlated along the arc \[m\] (default 0: off).
    pub correlated_sd_m: f64,
    /// Correlation length ℓ of that error, in arc length \[m\] (needed when σ_c > 0).
    pub correlation_length_m: f64,
    /// Exactly this many outliers k, at distinct points other than the first (default 0).
    pub outlier_count: usize,
    /// Displacement δ of each of those outliers \[m\] (default 1 mm).
    pub outlier_size_m: f64,
    /// Fraction b of the arc not observed at the tip (default 0).
    pub missing_tip_fraction: f64,
    /// Fraction a of the arc not observed at the base (default 0).
    pub missing_base_fraction: f64,
    /// Ratio r of the last spacing (tip end) to the first (base end); the spacing varies
    /// linearly in between (default 1: even). r > 1: denser towards the base.
    pub density_ratio: f64,
    /// Calibration scale error e: the points are scaled by 1 + e about the base (default 0).
    pub scale_error_fraction: f64,
}

impl ObservationSpec {
    /// The paper's defaults: 98 points on 0.2 m, 134 on 0.3 m (otherwise the 0.3 m spacing),
    /// σ = 0.08 mm, jitter ±h/4, no misregistration, no outliers, no correlated error, the
    /// whole rod at an even density, no scale error.
    pub fn defaults_for(length_m: f64, seed: u64) -> Self {
        Self {
            seed,
            points: default_points(length_m),
            noise_sd_m: 0.08e-3,
            arc_jitter_fraction: 0.25,
            in_plane_normal: None,
            base_offset_m: Vector3::zeros(),
            base_rotation_rad: Vector3::zeros(),
            outlier_fraction: 0.0,
            outlier_sd_m: 2e-3,
            correlated_sd_m: 0.0,
            correlation_length_m: 0.0,
            outlier_count: 0,
            outlier_size_m: 1e-3,
            missing_tip_fraction: 0.0,
            missing_base_fraction: 0.0,
            density_ratio: 1.0,
            scale_error_fraction: 0.0,
        }
    }

    /// The observed span [s_a, s_b] = [a L, (1 − b) L] \[m\].
    pub fn span_m(&self, length_m: f64) -> (f64, f64) {
        (self.missing_base_fraction * length_m, (1.0 - self.missing_tip_fraction) * length_m)
    }

    /// Whether the density is even (r exactly 1: the original layout, bit for bit).
    fn even(&self) -> bool {
        self.density_ratio.to_bits() == 1f64.to_bits()
    }

    /// Whether a part of the rod is not observed.
    fn partial(&self) -> bool {
        self.missing_base_fraction > 0.0 || self.missing_tip_fraction > 0.0
    }

    /// The number of observed points n: N_p, or ⌊(s_b − s_a)/h⌋ + 1 at the whole rod's spacing
    /// h = L/(N_p − 1) when a part is missing.
    pub fn observed_points(&self) -> usize {
        if !self.partial() {
            return self.points;
        }
        let fraction = 1.0 - self.missing_base_fraction - self.missing_tip_fraction;
        let gaps = fraction * (self.points.max(2) - 1) as f64;
        // Round-off must not lose a point that lands on s_b (0.96 × 133 = 127.68; 0.5 × 98 …).
        (gaps * (1.0 + 1e-12)).floor().max(0.0) as usize + 1
    }

    /// The rotation angle of the misregistration R(θ) \[rad\] (|θ| for a rotation about one axis).
    pub fn base_rotation_angle_rad(&self) -> f64 {
        // θ = atan2(sin θ, cos θ): sin θ from the axial vector of R − Rᵀ (exact for small angles).
        let r = so3::euler_xyz_to_matrix(&self.base_rotation_rad);
        let axial = Vector3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]) / 2.0;
        axial.norm().atan2((r.trace() - 1.0) / 2.0)
    }

    /// Check the error-model settings (the keys after `outlier_sd_m`) on a rod of `length_m`:
    /// the first bad one, its value and the rule.
    pub fn check_error_models(&self, length_m: f64) -> Result<(), InvalidSetting> {
        let bad = |key: &'static str, value: String, rule: String| Err(InvalidSetting { key, value, rule });
        let metres = |key: &'static str, v: f64, most: f64| -> Result<(), InvalidSetting> {
            if !(v.is_finite() && v >= 0.0) {
                return bad(key, v.to_string(), "must be finite and ≥ 0".into());
            }
            if v > most * length_m {
                let pct = most * 100.0;
                return bad(
                    key,
                    v.to_string(),
                    format!("is more than {pct}% of the rod length: keys are in metres (0.03 mm is 3e-5)"),
                );
            }
            Ok(())
        };
        metres("correlated_sd_m", self.correlated_sd_m, 0.05)?;
        let ell = self.correlation_length_m;
        if !(ell.is_finite() && ell >= 0.0) {
            return bad("correlation_length_m", ell.to_string(), "must be finite and ≥ 0".into());
        }
        if self.correlated_sd_m > 0.0 && ell <= 0.0 {
            return bad(
                "correlation_length_m",
                ell.to_string(),
                format!(
                    "must be > 0 with correlated_sd_m = {}: an arc length in metres (e.g. 0.01 for 10 mm)",
                    self.correlated_sd_m
                ),
            );
        }
        metres("outlier_size_m", self.outlier_size_m, 0.1)?;
        for (key, f) in
            [("missing_tip_fraction", self.missing_tip_fraction), ("missing_base_fraction", self.missing_base_fraction)]
        {
            if !(f.is_finite() && (0.0..1.0).contains(&f)) {
                return bad(key, f.to_string(), "must lie in [0, 1): the fraction of the arc not observed".into());
            }
        }
        let (a, b) = (self.missing_base_fraction, self.missing_tip_fraction);
        let n = self.observed_points();
        if a + b >= 1.0 || n < 3 {
            return bad(
                if b > 0.0 { "missing_tip_fraction" } else { "missing_base_fraction" },
                (if b > 0.0 { b } else { a }).to_string(),
                format!("leaves {n} of {} points observed (missing base {a}, tip {b}): need at least 3", self.points),
            );
        }
        if self.outlier_count >= n {
            return bad(
                "outlier_count",
                self.outlier_count.to_string(),
                format!("must be less than the {n} observed points (the first point is never an outlier)"),
            );
        }
        let r = self.density_ratio;
        if !(r.is_finite() && (0.1..=10.0).contains(&r)) {
            return bad(
                "density_ratio",
                r.to_string(),
                "must lie in [0.1, 10]: the tip-end spacing over the base-end spacing".into(),
            );
        }
        let e = self.scale_error_fraction;
        if !(e.is_finite() && e.abs() < 0.5) {
            return bad(
                "scale_error_fraction",
                e.to_string(),
                "must lie in (−0.5, 0.5): a fraction (1 % is 0.01)".into(),
            );
        }
        Ok(())
    }
}

/// A bad error-model setting (see [`ObservationSpec::check_error_models`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InvalidSetting {
    /// The `[observation]` key.
    pub key: &'static str,
    /// Its value.
    pub value: String,
    /// The rule it breaks.
    pub rule: String,
}

impl std::fmt::Display for InvalidSetting {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "invalid `{}` = {}: {}", self.key, self.value, self.rule)
    }
}

impl std::error::Error for InvalidSetting {}

/// Default N_p: the paper's 98 (0.2 m) and 134 (0.3 m), else the 0.3 m spacing.
pub fn default_points(length_m: f64) -> usize {
    if (length_m - 0.2).abs() < 1e-9 {
        98
    } else if (length_m - 0.3).abs() < 1e-9 {
        134
    } else {
        ((length_m / (0.3 / 133.0)).round() as usize + 1).max(3)
    }
}

/// One synthetic observation and the truth behind it.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// The settings used (seed included).
    pub spec: ObservationSpec,
    /// Observed points d_i \[m\], ordered base to tip.
    pub points_m: Vec<Vector3<f64>>,
    /// Nominal arc lengths s_i* \[m\].
    pub nominal_s_m: Vec<f64>,
    /// True (jittered) arc lengths s_i \[m\].
    pub true_s_m: Vec<f64>,
    /// Noise-free positions p(s_i) \[m\] (before misregistration and scale).
    pub clean_m: Vec<Vector3<f64>>,
    /// Which points are outliers (of `outlier_fraction` or of `outlier_count`).
    pub outlier: Vec<bool>,
    /// The arc lengths the sensor reports with the points \[m\] (a photograph's extraction,
    /// [`crate::render::observe_photographed`]), told to the estimator; None for noise on
    /// points (the estimator assumes even slots).
    pub measured_s_m: Option<Vec<f64>>,
}

/// The true arc lengths s_i for `spec` on a rod of length `length_m` (the first RNG draws).
fn jittered_arc_lengths(spec: &ObservationSpec, length_m: f64, rng: &mut ChaCha8Rng) -> (Vec<f64>, Vec<f64>) {
    if spec.partial() || !spec.even() {
        return laid_out_arc_lengths(spec, length_m, rng);
    }
    let n = spec.points;
    let h = length_m / (n - 1) as f64;
    let nominal: Vec<f64> = (0..n).map(|i| if i + 1 == n { length_m } else { i as f64 * h }).collect();
    let j = spec.arc_jitter_fraction * h;
    let jitter = Uniform::new_inclusive(-j, j).ok();
    let true_s = nominal
        .iter()
        .map(|&s| {
            let d = jitter.as_ref().map_or(0.0, |u| u.sample(rng));
            (s + d).clamp(0.0, length_m)
        })
        .collect();
    (nominal, true_s)
}

/// [`jittered_arc_lengths`] with a part missing or an uneven density (the module's s_i*, s_i).
fn laid_out_arc_lengths(spec: &ObservationSpec, length_m: f64, rng: &mut ChaCha8Rng) -> (Vec<f64>, Vec<f64>) {
    let n = spec.observed_points().max(2);
    let (sa, sb) = spec.span_m(length_m);
    let h_full = length_m / (spec.points.max(2) - 1) as f64;
    // The spacings h_k, k = 0..n−2.
    let r = spec.density_ratio;
    let spacing: Vec<f64> = if spec.even() {
        vec![h_full; n - 1]
    } else {
        let mean = (sb - sa) / (n - 1) as f64;
        let ramp = |k: usize| if n > 2 { k as f64 / (n - 2) as f64 } else { 0.0 };
        (0..n - 1).map(|k| mean * 2.0 / (1.0 + r) * (1.0 + (r - 1.0) * ramp(k))).collect()
    };
    let mut nominal = Vec::with_capacity(n);
    let mut s = sa;
    nominal.push(s);
    for h in &spacing {
        s += h;
        nominal.push(s.min(sb));
    }
    // The last point lands on s_b when the spacing fits the span (always, for r ≠ 1).
    if let Some(last) = nominal.last_mut()
        && (sb - *last).abs() < 1e-9 * h_full
    {
        *last = sb;
    }
    let true_s = (0..n)
        .map(|i| {
            let w = match (i.checked_sub(1).map(|k| spacing[k]), spacing.get(i)) {
                (Some(a), Some(&b)) => a.min(b),
                (Some(a), None) => a,
                (None, Some(&b)) => b,
                (None, None) => 0.0,
            };
            let j = spec.arc_jitter_fraction * w;
            let d = Uniform::new_inclusive(-j, j).ok().map_or(0.0, |u| u.sample(rng));
            (nominal[i] + d).clamp(sa, sb)
        })
        .collect();
    (nominal, true_s)
}

impl Observation {
    /// The noise-free points carried through the observation's deterministic map (scale about
    /// and rotation about p(0) = `base_m`, then the base offset): what a perfect fit would
    /// reproduce \[m\].
    pub fn clean_registered_m(&self, base_m: &Vector3<f64>) -> Vec<Vector3<f64>> {
        let map = registration(&self.spec, base_m);
        self.clean_m.iter().map(map).collect()
    }
}

/// x ↦ R(θ)((1 + e)(x − p0)) + p0 + Δ (e = 0: no scaling, bit for bit as before it existed).
fn registration(spec: &ObservationSpec, base_m: &Vector3<f64>) -> impl Fn(&Vector3<f64>) -> Vector3<f64> {
    let rot = so3::euler_xyz_to_matrix(&spec.base_rotation_rad);
    let (base, offset, e) = (*base_m, spec.base_offset_m, spec.scale_error_fraction);
    move |p| {
        let v = if e == 0.0 { p - base } else { (p - base) * (1.0 + e) };
        rot * v + base + offset
    }
}

fn normal(sd: f64) -> Normal<f64> {
    Normal::new(0.0, sd.max(0.0)).unwrap_or_else(|_| Normal::new(0.0, 0.0).expect("sd 0"))
}

fn gaussian3(d: &Normal<f64>, rng: &mut ChaCha8Rng) -> Vector3<f64> {
    Vector3::new(d.sample(rng), d.sample(rng), d.sample(rng))
}

fn stream(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// The correlated error c_i at the true arc lengths `s` (the module's AR(1) recursion).
fn correlated_error(spec: &ObservationSpec, s: &[f64]) -> Vec<Vector3<f64>> {
    let mut rng = stream(spec.seed, STREAM_CORRELATED);
    let (sd, ell) = (spec.correlated_sd_m, spec.correlation_length_m);
    let z = normal(1.0);
    let mut out: Vec<Vector3<f64>> = Vec::with_capacity(s.len());
    for (i, &si) in s.iter().enumerate() {
        let zi = gaussian3(&z, &mut rng);
        let c = match i.checked_sub(1) {
            None => zi * sd,
            Some(k) => {
                let rho = (-(si - s[k]).max(0.0) / ell).exp();
                out[k] * rho + zi * (sd * (1.0 - rho * rho).max(0.0).sqrt())
            }
        };
        out.push(c);
    }
    out
}

/// The unit tangents of a polyline (central differences; one-sided at the ends).
fn tangents(p: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
    let n = p.len();
    (0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            (p[b] - p[a]).try_normalize(1e-300).unwrap_or_else(Vector3::z)
        })
        .collect()
}

/// The `outlier_count` outliers: k distinct indices in 1..n (a partial Fisher–Yates shuffle)
/// and for each a displacement δ u, u a random unit vector normal to the tangent `t_i` (in
/// the camera plane: ±(n̂ × t_i)/|n̂ × t_i|).
fn counted_outliers(
    spec: &ObservationSpec,
    t: &[Vector3<f64>],
    plane: Option<Vector3<f64>>,
) -> Vec<(usize, Vector3<f64>)> {
    let mut rng = stream(spec.seed, STREAM_OUTLIERS);
    let mut pool: Vec<usize> = (1..t.len()).collect();
    let k = spec.outlier_count.min(pool.len());
    for i in 0..k {
        let j = rng.random_range(i..pool.len());
        pool.swap(i, j);
    }
    pool[..k]
        .iter()
        .map(|&i| {
            let ti = t[i];
            let in_plane = plane.and_then(|n| n.cross(&ti).try_normalize(1e-9));
            let u = match in_plane {
                Some(u) => {
                    if rng.random::<bool>() {
                        u
                    } else {
                        -u
                    }
                }
                None => {
                    let seed_axis = if ti.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
                    let e1 = ti.cross(&seed_axis).normalize();
                    let e2 = ti.cross(&e1);
                    let phi = rng.random::<f64>() * std::f64::consts::TAU;
                    e1 * phi.cos() + e2 * phi.sin()
                }
            };
            (i, u * spec.outlier_size_m)
        })
        .collect()
}

/// Observe a rod: `shape_at(s)` returns the true centreline positions at the ascending arc
/// lengths `s` (the solved rod), `base_m` is p(0).
pub fn observe<E>(
    spec: &ObservationSpec,
    length_m: f64,
    base_m: &Vector3<f64>,
    shape_at: impl FnOnce(&[f64]) -> Result<Vec<Vector3<f64>>, E>,
) -> Result<Observation, E> {
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let (nominal_s_m, true_s_m) = jittered_arc_lengths(spec, length_m, &mut rng);
    let clean_m = shape_at(&true_s_m)?;
    let noise = normal(spec.noise_sd_m);
    let outlier_noise = normal(spec.outlier_sd_m);
    let map = registration(spec, base_m);
    let plane = spec.in_plane_normal.and_then(|n| n.try_normalize(1e-12));
    let flatten = |e: Vector3<f64>| plane.map_or(e, |nrm| e - nrm * nrm.dot(&e));
    let registered: Vec<Vector3<f64>> = clean_m.iter().map(&map).collect();
    let mut points_m: Vec<Vector3<f64>> = registered.iter().map(|p| p + flatten(gaussian3(&noise, &mut rng))).collect();
    let mut outlier = vec![false; points_m.len()];
    if spec.outlier_fraction > 0.0 {
        for (p, o) in points_m.iter_mut().zip(outlier.iter_mut()) {
            if rng.random::<f64>() < spec.outlier_fraction {
                *o = true;
                *p += gaussian3(&outlier_noise, &mut rng);
            }
        }
    }
    if spec.correlated_sd_m > 0.0 && spec.correlation_length_m > 0.0 {
        for (p, c) in points_m.iter_mut().zip(correlated_error(spec, &true_s_m)) {
            *p += flatten(c);
        }
    }
    if spec.outlier_count > 0 {
        for (i, d) in counted_outliers(spec, &tangents(&registered), plane) {
            outlier[i] = true;
            points_m[i] += d;
        }
    }
    Ok(Observation { spec: *spec, points_m, nominal_s_m, true_s_m, clean_m, outlier, measured_s_m: None })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn straight(s: &[f64]) -> Result<Vec<Vector3<f64>>, ()> {
        Ok(s.iter().map(|&s| Vector3::new(0.0, 0.0, s)).collect())
    }

    #[test]
    fn default_point_counts_follow_the_paper() {
        assert_eq!(default_points(0.2), 98);
        assert_eq!(default_points(0.3), 134);
    }

    #[test]
    fn jitter_keeps_points_ordered_and_inside() {
        let spec = ObservationSpec::defaults_for(0.2, 7);
        let o = observe(&spec, 0.2, &Vector3::zeros(), straight).unwrap();
        let h = 0.2 / 97.0;
        for (i, (s, s0)) in o.true_s_m.iter().zip(&o.nominal_s_m).enumerate() {
            assert!((s - s0).abs() <= 0.25 * h + 1e-15);
            assert!((0.0..=0.2).contains(s));
            if i > 0 {
                assert!(*s > o.true_s_m[i - 1]);
            }
        }
    }

    #[test]
    fn in_plane_noise_has_no_normal_component() {
        let mut spec = ObservationSpec::defaults_for(0.2, 3);
        spec.in_plane_normal = Some(Vector3::y());
        let o = observe(&spec, 0.2, &Vector3::zeros(), straight).unwrap();
        assert!(o.points_m.iter().all(|p| p.y.abs() < 1e-18));
    }
}
