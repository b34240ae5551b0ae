//! The shape of the points: the arc they cover and the turning at their two ends (the tip-first
//! check of [`ObservedPoints::check_shape`]).

use nalgebra::Vector3;

use super::ObservedPoints;
use crate::error::EstimateError;
use crate::noise::NoiseEstimate;

impl ObservedPoints {
    /// Checks of the shape before a fit, each in O(N_p): an exactly straight (unbent,
    /// noise-free) rod, which carries no transverse load to estimate (skipped with
    /// `straight_ok`), and, for a rod that is straight at rest with a free tip
    /// (`free_straight_rod`), points given tip first.
    ///
    /// Tip first: a clamped rod with a free tip has m(L) = 0, and the moment at s is that of
    /// the loads beyond s, whose lever arms are at most L − s, so the rod bends least near the
    /// tip: over the bundled cases the last two joints of [`end_turns_rad`] turn by at most
    /// 0.07 rad, the first two by up to 0.56. A single load at the tip (curvature ∝ L − s)
    /// gives T = 5.7 T'. The check refuses T' > 1.5 T + margin, so it errs towards accepting:
    /// it misses reversed points whose clamp end barely bends (e.g. the paper's Fig. 5, whose
    /// three loads nearly cancel at the clamp).
    pub fn check_shape(
        &self,
        origin: &str,
        length_m: f64,
        free_straight_rod: bool,
        straight_ok: bool,
    ) -> Result<(), EstimateError> {
        let p = &self.points_m;
        let n = p.len();
        let bad = |reason: String| EstimateError::BadPoints { origin: origin.to_string(), reason };
        let (first, last) = (p[0], p[n - 1]);
        let axis = last - first;
        let deviation = if axis.norm() > 0.0 {
            let u = axis.normalize();
            p.iter().map(|q| (q - first - u * (q - first).dot(&u)).norm()).fold(0.0, f64::max)
        } else {
            f64::INFINITY
        };
        if !straight_ok && deviation <= 1e-9 * length_m {
            return Err(EstimateError::NoiseFreeStraight { origin: origin.to_string(), deviation_m: deviation });
        }
        if !free_straight_rod || n < 2 * TURN_CHORDS + 1 {
            return Ok(());
        }
        let (base_turn, tip_turn, margin) = end_turns_rad(p);
        if tip_turn > 1.5 * base_turn + margin {
            return Err(bad(format!(
                "the points look tip-first: reverse them. The rod turns by {tip_turn:.3} rad near the last points \
                 but {base_turn:.3} rad near the first, and a clamped rod with a free tip bends most \
                 near the clamp; the first row must be the point at the clamp"
            )));
        }
        Ok(())
    }
}

/// The arc length through the points \[m\]: [`super::arc_span_m`]'s chords, each lengthened by the arc
/// of the circle that turns by the mean angle φ at its two ends, c (1 + φ²/24) (the chord of an
/// arc of curvature κ is short by κ²c³/24, φ ≈ κ c), so that a short span means a missing tip
/// and not a bent rod.
pub fn covered_arc_m(points_m: &[Vector3<f64>]) -> f64 {
    let n = points_m.len();
    if n < 2 {
        return 0.0;
    }
    let chords = (n - 1).min(20);
    let idx = |k: usize| (k * (n - 1) + chords / 2) / chords;
    let c: Vec<Vector3<f64>> = (0..chords).map(|k| points_m[idx(k + 1)] - points_m[idx(k)]).collect();
    let turn = |a: usize, b: usize| c[a].angle(&c[b]);
    (0..chords)
        .map(|k| {
            let ends: Vec<f64> = [k.checked_sub(1).map(|a| turn(a, k)), (k + 1 < chords).then(|| turn(k, k + 1))]
                .into_iter()
                .flatten()
                .collect();
            let phi = if ends.is_empty() { 0.0 } else { ends.iter().sum::<f64>() / ends.len() as f64 };
            c[k].norm() * (1.0 + phi * phi / 24.0)
        })
        .sum()
}

/// Chords of the turning test of [`ObservedPoints::check_shape`].
const TURN_CHORDS: usize = 10;

/// The turning of the rod at its two ends: the points are cut by index into 10 chords
/// (c ≈ L/10 each), and T sums the angles between consecutive chords at the two joints
/// nearest the first point (s ≈ 0.1 L and 0.2 L), T' at the two nearest the last (0.8 L,
/// 0.9 L). Returns (T, T', margin): a joint's angle has a noise floor of about 2.5 σ/c, so
/// T' − 1.5 T of pure noise is about −2.5 ± 3 σ/c; the margin is 8 σ/c. σ is the noise sd
/// per coordinate normal to the rod from [`NoiseEstimate::from_points`], rms/√2 = ((v_1 +
/// v_2)/2)^½: a joint's angle moves with both normal components, so their mean variance
/// (the quantity the 2.5 σ/c floor was measured with), not the larger one, which would widen
/// the margin by up to √2 for noise in the bending plane only.
pub fn end_turns_rad(p: &[Vector3<f64>]) -> (f64, f64, f64) {
    let j = joint_angles_rad(p);
    let Some(&c) = chord_lengths_m(p).iter().min_by(|a, b| a.total_cmp(b)) else { return (0.0, 0.0, 0.0) };
    let k = j.len();
    let sigma = NoiseEstimate::from_points(p).rms_m() / std::f64::consts::SQRT_2;
    (j[0] + j[1], j[k - 2] + j[k - 1], 8.0 * sigma / c)
}

/// The angles between consecutive chords of the turning test, base to tip \[rad\] (empty
/// under 21 points).
pub fn joint_angles_rad(p: &[Vector3<f64>]) -> Vec<f64> {
    let n = p.len();
    if n < 2 * TURN_CHORDS + 1 {
        return Vec::new();
    }
    let idx = |k: usize| (k * (n - 1) + TURN_CHORDS / 2) / TURN_CHORDS;
    let chord = |k: usize| p[idx(k + 1)] - p[idx(k)];
    (0..TURN_CHORDS - 1).map(|j| chord(j).angle(&chord(j + 1))).collect()
}

/// The chord lengths of the turning test \[m\].
fn chord_lengths_m(p: &[Vector3<f64>]) -> Vec<f64> {
    let n = p.len();
    if n < 2 * TURN_CHORDS + 1 {
        return Vec::new();
    }
    let idx = |k: usize| (k * (n - 1) + TURN_CHORDS / 2) / TURN_CHORDS;
    (0..TURN_CHORDS).map(|k| (p[idx(k + 1)] - p[idx(k)]).norm()).collect()
}
