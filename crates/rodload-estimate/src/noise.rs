//! The noise of the observed points from their fourth differences, independent of any fit
//! (the noise model of [`crate::selection`]): per normal component, in the frames of
//! [`crate::noise::normal_frames`], trimmed.

use nalgebra::Vector3;

/// Efficiency of the mean of squared fourth differences as a variance estimate: N values carry
/// the information of 0.38 N independent squares (Σ_k γ_k² of the MA(4) weights
/// (1, −4, 6, −4, 1): γ_0² / Σ γ_k² = 4900 / 12870), times 0.95 for the trimming.
const FOURTH_DIFFERENCE_EFFICIENCY: f64 = 0.38 * 0.95;

/// The noise of the observed points, estimated from their fourth differences.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseEstimate {
    /// Variances of the two normal components: along the bending plane's normal (out of the
    /// plane), and in the plane \[m²\].
    pub var_m2: [f64; 2],
    /// Degrees of freedom of the estimate of v_1 + v_2.
    pub dof: f64,
    /// Number of points N_p.
    pub points: usize,
}

/// A fixed normal frame along a curve: e_1 the projection of the overall bending-plane normal
/// normal to the local tangent (out of the plane), e_2 = t × e_1 (in the plane). The plane normal comes from the chord and the
/// points' offsets from it, so in-plane and out-of-plane components stay apart.
pub fn normal_frames(points: &[Vector3<f64>]) -> Vec<[Vector3<f64>; 2]> {
    let n = points.len();
    if n < 3 {
        return Vec::new();
    }
    let chord = (points[n - 1] - points[0]).try_normalize(1e-300).unwrap_or_else(Vector3::z);
    let mut plane_n = Vector3::zeros();
    for p in &points[1..n - 1] {
        let w = (p - points[0]).cross(&chord);
        plane_n += if w.dot(&plane_n) < 0.0 { -w } else { w };
    }
    let fallback = chord.cross(&Vector3::y()).try_normalize(1e-300).unwrap_or_else(|| chord.cross(&Vector3::x()));
    let plane_n = plane_n.try_normalize(1e-300).unwrap_or(fallback);
    (0..n)
        .map(|i| {
            let (a, b) = (points[i.saturating_sub(1)], points[(i + 1).min(n - 1)]);
            let t = (b - a).try_normalize(1e-300).unwrap_or(chord);
            let e1 = (plane_n - t * t.dot(&plane_n)).try_normalize(1e-300).unwrap_or(plane_n);
            [e1, t.cross(&e1)]
        })
        .collect()
}

impl NoiseEstimate {
    /// Each normal component of Δ⁴d has variance 70 v for independent noise. The estimate per
    /// component is the mean square of the smallest 95% (the largest sit at outliers), divided
    /// by 0.759, the mean square of a standard normal truncated at its 95% quantile. A point
    /// load's kink adds only h³ P/(E I) to one difference (about 1 µm for 4 N on the paper's
    /// wire at h = 2.3 mm, against the noise's √70 × 80 µm), so the estimate is unaffected by
    /// the loads. Fewer than 7 points: zero variance and dof.
    pub fn from_points(points: &[Vector3<f64>]) -> Self {
        let n = points.len();
        if n < 7 {
            return Self { var_m2: [0.0; 2], dof: 0.0, points: n };
        }
        let frames = normal_frames(points);
        let mut comps: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
        for i in 2..n - 2 {
            let d4 = points[i - 2] - 4.0 * points[i - 1] + 6.0 * points[i] - 4.0 * points[i + 1] + points[i + 2];
            for (c, e) in comps.iter_mut().zip(&frames[i]) {
                c.push(d4.dot(e).powi(2));
            }
        }
        let count = comps[0].len();
        let trimmed = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            let keep = ((v.len() as f64) * 0.95).round().max(1.0) as usize;
            v[..keep].iter().sum::<f64>() / keep as f64 / 0.759 / 70.0
        };
        let var_m2 = [trimmed(&mut comps[0]), trimmed(&mut comps[1])];
        // Satterthwaite: each component's estimate has ν_c = efficiency × count dof.
        let nu_c = FOURTH_DIFFERENCE_EFFICIENCY * count as f64;
        let (a, b) = (var_m2[0], var_m2[1]);
        let dof = if a + b > 0.0 { (a + b).powi(2) / ((a * a + b * b) / nu_c) } else { 0.0 };
        Self { var_m2, dof, points: n }
    }

    /// A known noise (a sensor's specification, `estimate --noise-sd-m`): every coordinate
    /// N(0, sd²) independently, so each normal component has variance sd², or only the
    /// in-plane one for `planar` points (v_1 = 0). Its dof are infinite: the F tests against
    /// it become χ² tests ([`crate::selection::f_upper_tail`]). With few points (10–20 discs
    /// of a robot) the fourth differences carry a handful of dof and, at a spacing of a tenth
    /// of the rod, the shape's own fourth differences as well; a known noise has neither.
    pub fn known(sd_m: f64, planar: bool, points: usize) -> Self {
        let v = sd_m * sd_m;
        Self { var_m2: [if planar { 0.0 } else { v }, v], dof: f64::INFINITY, points }
    }

    /// Whether the noise is known ([`NoiseEstimate::known`]) rather than estimated.
    pub fn is_known(&self) -> bool {
        self.dof.is_infinite()
    }

    /// Expected RMS residual of a correct model, √(v_1 + v_2) \[m\].
    pub fn rms_m(&self) -> f64 {
        (self.var_m2[0] + self.var_m2[1]).sqrt()
    }

    /// The larger component variance \[m²\].
    pub fn max_var_m2(&self) -> f64 {
        self.var_m2[0].max(self.var_m2[1])
    }

    /// Satterthwaite scale c of RSS ≈ c χ²_ν \[m²\].
    pub fn scale_m2(&self) -> f64 {
        let (a, b) = (self.var_m2[0], self.var_m2[1]);
        if a + b > 0.0 { (a * a + b * b) / (a + b) } else { 0.0 }
    }

    /// Noisy residual components per point, k (2 isotropic, 1 planar).
    pub fn components_per_point(&self) -> f64 {
        let (a, b) = (self.var_m2[0], self.var_m2[1]);
        if a + b > 0.0 { (a + b).powi(2) / (a * a + b * b) } else { 2.0 }
    }

    /// Residual degrees of freedom ν = k N_p − p of a fit with `parameters` (effective)
    /// parameters (at least 1).
    pub fn residual_dof(&self, parameters: f64) -> f64 {
        (self.components_per_point() * self.points as f64 - parameters).max(1.0)
    }

    /// The estimate with each component variance at least [`noise_floor_var_m2`] for a rod of
    /// length `length_m`: what the force-count test uses.
    pub fn floored(&self, length_m: f64) -> Self {
        let floor = noise_floor_var_m2(length_m);
        let mut out = *self;
        for v in &mut out.var_m2 {
            *v = v.max(floor);
        }
        out
    }

    /// Whether the estimate can carry a test (positive variance and dof).
    pub fn usable(&self) -> bool {
        self.scale_m2() > 0.0 && self.dof >= 1.0
    }
}

/// The smallest per-component noise variance the force-count test uses, (10⁻⁶ L)² for a rod of
/// length L \[m²\]: below any camera's resolution and above the forward model's
/// discretisation, so that exact synthetic data do not make every change of the RSS significant.
pub fn noise_floor_var_m2(length_m: f64) -> f64 {
    (1e-6 * length_m).powi(2)
}

/// Noise level of the data: the expected RMS residual of a correct model, √(v_1 + v_2) \[m\],
/// from the fourth differences of the points ([`NoiseEstimate::from_points`]).
pub fn noise_rms_m(points: &[Vector3<f64>]) -> f64 {
    NoiseEstimate::from_points(points).rms_m()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_distr::StandardNormal;

    pub(crate) fn noisy_arc(n: usize, sd: [f64; 2], seed: u64) -> Vec<Vector3<f64>> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|i| {
                let s = 0.3 * i as f64 / (n - 1) as f64;
                let (x, z) = (0.2 * (1.0 - (s / 0.2).cos()), 0.2 * (s / 0.2).sin());
                let t = Vector3::new((s / 0.2).sin(), 0.0, (s / 0.2).cos());
                let e1 = Vector3::new(t.z, 0.0, -t.x);
                let a: f64 = rng.sample(StandardNormal);
                let b: f64 = rng.sample(StandardNormal);
                Vector3::new(x, 0.0, z) + e1 * (sd[0] * a) + Vector3::y() * (sd[1] * b)
            })
            .collect()
    }

    /// The fourth-difference estimate recovers the two component variances of a noisy circular
    /// arc (within its own sampling error, from 20 draws of 134 points).
    #[test]
    fn noise_estimate_recovers_component_variances() {
        for sd in [[8e-5, 8e-5], [8e-5, 0.0]] {
            let mut sums = [0.0; 2];
            for seed in 0..80 {
                let e = NoiseEstimate::from_points(&noisy_arc(134, sd, seed));
                sums[0] += e.var_m2[0] / 80.0;
                sums[1] += e.var_m2[1] / 80.0;
            }
            for k in 0..2 {
                // Component 0 lies along the bending-plane normal (y here), 1 in the plane.
                let v = sd[1 - k] * sd[1 - k];
                // 10%: about 4 × the sampling sd the estimate's dof predict for 80 × 134 points.
                assert!((sums[k] - v).abs() <= 0.10 * (sd[0] * sd[0]), "component {k}: {} vs {v}", sums[k]);
            }
        }
        let e = NoiseEstimate::from_points(&noisy_arc(134, [8e-5, 0.0], 1));
        assert!((e.components_per_point() - 1.0).abs() < 0.1, "{}", e.components_per_point());
    }
}
