//! Synthetic observations of a solved rod: what a camera and a shape-extraction step deliver.
//! The only place that draws random numbers; every draw comes from a ChaCha8 generator seeded
//! with [`ObservationSpec::seed`], which is recorded in the outputs.
//!
//! ```text
//! h      = L / (N_p − 1)                               nominal spacing
//! s_i*   = i h,  s_i = clamp(s_i* + U(−j h, j h), 0, L)  jittered true arc lengths
//! d_i    = T (p(s_i) − p0) + p0 + ε_i                  observed points
//! ε_i    ~ N(0, σ² I), projected onto the camera plane when `in_plane_normal` is set,
//!          plus N(0, σ_out² I) with probability `outlier_fraction`
//! T      = misregistration: rotation R(θ) about the base point, then translation Δ
//! ```
//! Draw order (fixed, so a seed reproduces the same points): all jitters, then all noise
//! vectors (x, y, z per point), then per point an outlier coin and, for outliers, a vector.

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Uniform};

use crate::math::so3;

/// Settings of the observation model (`[observation]` in a scenario).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObservationSpec {
    /// RNG seed.
    pub seed: u64,
    /// Number of points N_p.
    pub points: usize,
    /// Noise standard deviation per coordinate σ \[m\] (default 0.08 mm).
    pub noise_sd_m: f64,
    /// Arc-length jitter half-width as a fraction j of the spacing h (default 0.25).
    pub arc_jitter_fraction: f64,
    /// Normal of the camera plane: noise is confined to the plane when set.
    pub in_plane_normal: Option<Vector3<f64>>,
    /// Base misregistration: translation Δ \[m\].
    pub base_offset_m: Vector3<f64>,
    /// Base misregistration: XYZ Euler angles θ of a rotation about the base point \[rad\].
    pub base_rotation_rad: Vector3<f64>,
    /// Probability that a point is an outlier.
    pub outlier_fraction: f64,
    /// Standard deviation of the extra outlier displacement per coordinate \[m\].
    pub outlier_sd_m: f64,
}

impl ObservationSpec {
    /// The paper's defaults: 98 points on 0.2 m, 134 on 0.3 m (otherwise the 0.3 m spacing),
    /// σ = 0.08 mm, jitter ±h/4, no misregistration, no outliers.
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
        }
    }
}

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
    /// Noise-free positions p(s_i) \[m\] (before misregistration).
    pub clean_m: Vec<Vector3<f64>>,
    /// Which points are outliers.
    pub outlier: Vec<bool>,
}

/// The true arc lengths s_i for `spec` on a rod of length `length_m` (the first RNG draws).
fn jittered_arc_lengths(spec: &ObservationSpec, length_m: f64, rng: &mut ChaCha8Rng) -> (Vec<f64>, Vec<f64>) {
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

impl Observation {
    /// The noise-free points carried through the observation's misregistration (base offset
    /// and rotation about p(0) = `base_m`): what a perfect fit would reproduce \[m\].
    pub fn clean_registered_m(&self, base_m: &Vector3<f64>) -> Vec<Vector3<f64>> {
        let rot = so3::euler_xyz_to_matrix(&self.spec.base_rotation_rad);
        self.clean_m.iter().map(|p| rot * (p - base_m) + base_m + self.spec.base_offset_m).collect()
    }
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
    let noise = Normal::new(0.0, spec.noise_sd_m.max(0.0)).unwrap_or_else(|_| Normal::new(0.0, 0.0).expect("sd 0"));
    let outlier_noise =
        Normal::new(0.0, spec.outlier_sd_m.max(0.0)).unwrap_or_else(|_| Normal::new(0.0, 0.0).expect("sd 0"));
    let rot = so3::euler_xyz_to_matrix(&spec.base_rotation_rad);
    let plane = spec.in_plane_normal.and_then(|n| n.try_normalize(1e-12));
    let mut points_m: Vec<Vector3<f64>> = clean_m
        .iter()
        .map(|p| {
            let mut e = Vector3::new(noise.sample(&mut rng), noise.sample(&mut rng), noise.sample(&mut rng));
            if let Some(nrm) = plane {
                e -= nrm * nrm.dot(&e);
            }
            rot * (p - base_m) + base_m + spec.base_offset_m + e
        })
        .collect();
    let mut outlier = vec![false; points_m.len()];
    if spec.outlier_fraction > 0.0 {
        for (p, o) in points_m.iter_mut().zip(outlier.iter_mut()) {
            if rng.random::<f64>() < spec.outlier_fraction {
                *o = true;
                *p += Vector3::new(
                    outlier_noise.sample(&mut rng),
                    outlier_noise.sample(&mut rng),
                    outlier_noise.sample(&mut rng),
                );
            }
        }
    }
    Ok(Observation { spec: *spec, points_m, nominal_s_m, true_s_m, clean_m, outlier })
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
