//! Scoring an estimate against the truth: the only place where the two meet.
//!
//! Point forces are matched to true loads by arc length (the assignment minimising the sum of
//! location errors, by exhaustive search over the few loads involved). Unmatched true loads
//! (too few estimated forces) count as missed.

use nalgebra::Vector3;

/// A true or estimated point load: arc length and global force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointForce {
    /// Arc length \[m\].
    pub s_m: f64,
    /// Global force \[N\].
    pub force_n: Vector3<f64>,
}

/// Errors of one estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct Score {
    /// Per true load (in the truth's order): |σ_est − σ_true| \[m\], None when unmatched.
    pub location_err_m: Vec<Option<f64>>,
    /// Per true load: | |F_est| − |F_true| | \[N\].
    pub magnitude_err_n: Vec<Option<f64>>,
    /// Per true load: magnitude error relative to |F_true|.
    pub magnitude_rel: Vec<Option<f64>>,
    /// | |Σ F_est| − |Σ F_true| | \[N\]: the paper's base-force comparison.
    pub resultant_err_n: f64,
    /// Resultant error relative to |Σ F_true|.
    pub resultant_rel: f64,
    /// Whether the number of estimated forces equals the number of true loads.
    pub count_correct: bool,
    /// Per true load: the index of the estimate matched to it, None when unmatched.
    pub matched: Vec<Option<usize>>,
}

fn permutations(n: usize, k: usize) -> Vec<Vec<usize>> {
    // All injective maps from k items into n slots (k ≤ n), small n only.
    fn rec(n: usize, k: usize, cur: &mut Vec<usize>, out: &mut Vec<Vec<usize>>) {
        if cur.len() == k {
            out.push(cur.clone());
            return;
        }
        for i in 0..n {
            if !cur.contains(&i) {
                cur.push(i);
                rec(n, k, cur, out);
                cur.pop();
            }
        }
    }
    let mut out = Vec::new();
    rec(n, k, &mut Vec::new(), &mut out);
    out
}

/// Score estimated point forces against the true ones.
pub fn score_point_forces(truth: &[PointForce], estimate: &[PointForce]) -> Score {
    let total = |v: &[PointForce]| v.iter().map(|f| f.force_n).sum::<Vector3<f64>>();
    let (rt, re) = (total(truth).norm(), total(estimate).norm());
    let mut location_err_m = vec![None; truth.len()];
    let mut magnitude_err_n = vec![None; truth.len()];
    let mut magnitude_rel = vec![None; truth.len()];
    let mut matched = vec![None; truth.len()];
    // Match min(#truth, #estimate) pairs minimising the summed location error.
    let k = truth.len().min(estimate.len());
    let (small, large, truth_small) =
        if truth.len() <= estimate.len() { (truth, estimate, true) } else { (estimate, truth, false) };
    let best = permutations(large.len(), k)
        .into_iter()
        .min_by(|a, b| {
            let cost =
                |p: &Vec<usize>| p.iter().enumerate().map(|(i, &j)| (small[i].s_m - large[j].s_m).abs()).sum::<f64>();
            cost(a).total_cmp(&cost(b))
        })
        .unwrap_or_default();
    for (i, &j) in best.iter().enumerate() {
        let (t, e) = if truth_small { (i, j) } else { (j, i) };
        let (ft, fe) = (&truth[t], &estimate[e]);
        matched[t] = Some(e);
        location_err_m[t] = Some((ft.s_m - fe.s_m).abs());
        let dm = (fe.force_n.norm() - ft.force_n.norm()).abs();
        magnitude_err_n[t] = Some(dm);
        magnitude_rel[t] = Some(dm / ft.force_n.norm().max(1e-300));
    }
    Score {
        location_err_m,
        magnitude_err_n,
        magnitude_rel,
        resultant_err_n: (re - rt).abs(),
        resultant_rel: (re - rt).abs() / rt.max(1e-300),
        count_correct: truth.len() == estimate.len(),
        matched,
    }
}

/// Score a Fourier estimate as the paper does: `peaks` are the highest peaks of |f| (as many
/// as true loads) with their lobe integrals, matched by arc length; a single load's magnitude
/// is compared with the integral of f over the whole rod, `resultant_n`, and the resultant error
/// always uses it.
pub fn score_fourier(truth: &[PointForce], peaks: &[PointForce], resultant_n: &Vector3<f64>) -> Score {
    let mut score = score_point_forces(truth, peaks);
    if let [only] = truth {
        let dm = (resultant_n.norm() - only.force_n.norm()).abs();
        score.magnitude_err_n[0] = Some(dm);
        score.magnitude_rel[0] = Some(dm / only.force_n.norm().max(1e-300));
    }
    let total_true = truth.iter().map(|f| f.force_n).sum::<Vector3<f64>>().norm();
    score.resultant_err_n = (resultant_n.norm() - total_true).abs();
    score.resultant_rel = score.resultant_err_n / total_true.max(1e-300);
    score
}

impl Score {
    /// The resultant error against `true_n`, the resultant of every unknown true load
    /// (distributed ones included), for an estimated resultant `estimated_n` \[N\].
    pub fn with_true_resultant(mut self, estimated_n: &Vector3<f64>, true_n: &Vector3<f64>) -> Self {
        self.resultant_err_n = (estimated_n.norm() - true_n.norm()).abs();
        self.resultant_rel = self.resultant_err_n / true_n.norm().max(1e-300);
        self
    }
}

/// RMS curve-to-curve distance of the fitted points from the noise-free (registered) truth:
/// the part of (fitted − true) normal to the fitted rod at each point, since a point sliding
/// along the curve is not a shape error \[m\].
pub fn shape_err_m(fitted_m: &[Vector3<f64>], clean_m: &[Vector3<f64>]) -> f64 {
    if fitted_m.len() < 2 {
        return f64::NAN;
    }
    let tangents: Vec<Vector3<f64>> = fitted_m.windows(2).map(|w| (w[1] - w[0]).normalize()).collect();
    let sum: f64 = fitted_m
        .iter()
        .zip(clean_m)
        .enumerate()
        .map(|(i, (a, b))| {
            let t = tangents[i.min(tangents.len() - 1)];
            let d = a - b;
            (d - t * t.dot(&d)).norm_squared()
        })
        .sum();
    (sum / fitted_m.len() as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn f(s_m: f64, x: f64) -> PointForce {
        PointForce { s_m, force_n: Vector3::new(x, 0.0, 0.0) }
    }

    #[test]
    fn matching_is_by_arc_length_not_order() {
        let truth = [f(0.05, 2.0), f(0.15, -1.0)];
        let est = [f(0.151, -1.1), f(0.049, 2.2)];
        let s = score_point_forces(&truth, &est);
        assert!((s.location_err_m[0].unwrap() - 0.001).abs() < 1e-12);
        assert!((s.location_err_m[1].unwrap() - 0.001).abs() < 1e-12);
        assert!((s.magnitude_err_n[0].unwrap() - 0.2).abs() < 1e-12);
        assert!(s.count_correct);
        assert!((s.resultant_err_n - 0.1).abs() < 1e-12);
    }

    #[test]
    fn missing_loads_are_unmatched() {
        let s = score_point_forces(&[f(0.05, 2.0), f(0.15, -1.0)], &[f(0.06, 1.0)]);
        assert_eq!(s.location_err_m.iter().filter(|e| e.is_some()).count(), 1);
        assert!(!s.count_correct);
    }
}
