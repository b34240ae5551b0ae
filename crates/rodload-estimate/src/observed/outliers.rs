//! Outliers: each point against the cubic through its neighbours ([`ObservedPoints::drop_outliers`]).

use nalgebra::Vector3;

use super::{MAX_OUTLIER_FRACTION, OUTLIER_ALPHA, OUTLIER_FLOOR, ObservedPoints, arc_span_m};

impl ObservedPoints {
    /// The outlier test: each point against the cubic through its six nearest neighbours (by
    /// index), normal to the local tangent, with the noise of [`NoiseEstimate::from_points`]
    /// (trimmed, so the outliers barely move it). Under white noise the deviation e_i has
    /// per-component variance v_c (1 + c_i), c_i = x_0ᵀ(XᵀX)⁻¹x_0 the cubic's prediction
    /// variance at the point (0.5 in the interior), so Σ_c e_c²/(v_c (1 + c_i)) ~ χ²₂, and a
    /// point is an outlier above χ²₂'s quantile at [`OUTLIER_ALPHA`] / N_p (Bonferroni over the
    /// points). The worst is dropped and the test repeated, at most [`MAX_OUTLIER_FRACTION`]
    /// of the points; of the points above the threshold near the worst, the one whose removal
    /// lowers the statistics around it most (an outlier moves its neighbours' cubics too);
    /// never the first point (the clamp's). A smooth error is predicted by the neighbours' cubic, and a point
    /// load's kink moves the cubic by about h³ P/(E I) (a micrometre on the paper's wire), so
    /// neither is taken for an outlier.
    pub(super) fn drop_outliers(&mut self) {
        let n = self.points_m.len();
        let max_drop = (MAX_OUTLIER_FRACTION * n as f64).floor() as usize;
        let noise = crate::noise::NoiseEstimate::from_points(&self.points_m);
        let scale = noise.var_m2[0].max(noise.var_m2[1]);
        if n < 2 * CUBIC_NEIGHBOURS {
            return;
        }
        // Floor each component at 1% of the other (noise confined to a plane), and at
        // (OUTLIER_FLOOR L)² (noise-free data: the rod's own curvature and kinks leave the
        // cubic by a micrometre or so).
        let floor = (OUTLIER_FLOOR * arc_span_m(&self.points_m)).powi(2);
        let var = noise.var_m2.map(|v| v.max(1e-2 * scale).max(floor));
        let threshold = -2.0 * (OUTLIER_ALPHA / n as f64).ln();
        let frames = crate::noise::normal_frames(&self.points_m);
        // The statistic of point j of a kept list of `len` points (`at(j)`: its index into the
        // input) against the cubic through its kept neighbours; only the few near j are read.
        let stat = |len: usize, at: &dyn Fn(usize) -> usize, j: usize| -> Option<f64> {
            let (e, c) = cubic_deviation(len, |i| self.points_m[at(i)], |i| self.slot[at(i)] as f64, j)?;
            Some((0..2).map(|k| e.dot(&frames[at(j)][k]).powi(2) / (var[k] * (1.0 + c))).sum())
        };
        // The clamp's point scores 0: it is never dropped. It registers the base (without it
        // a free base and a load by the clamp trade against each other).
        let score = |keep: &[usize], j: usize| {
            if keep[j] == 0 { 0.0 } else { stat(keep.len(), &|i| keep[i], j).unwrap_or(0.0) }
        };
        let mut keep: Vec<usize> = (0..n).collect();
        let mut stats: Vec<f64> = (0..n).map(|j| score(&keep, j)).collect();
        while self.dropped.len() < max_drop && keep.len() > 2 * CUBIC_NEIGHBOURS {
            let Some((j, &top)) = stats.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)) else { break };
            if top <= threshold {
                break;
            }
            // An outlier also moves its neighbours' cubics, and near an end (where the cubic
            // extrapolates) a neighbour can score higher than the outlier itself. Of the
            // points above the threshold within a window of the worst, drop the one whose
            // removal leaves the smallest sum of the statistics of the window's other points.
            let lo = j.saturating_sub(CUBIC_NEIGHBOURS + 1);
            let hi = (j + CUBIC_NEIGHBOURS + 1).min(keep.len() - 1);
            let drop = (lo..=hi)
                .filter(|&k| stats[k] > threshold)
                .map(|k| {
                    // `keep` without its entry k, read in place.
                    let rest = |m: usize| if m < k { keep[m] } else { keep[m + 1] };
                    let sum: f64 =
                        (lo..hi).filter(|&m| rest(m) != 0).filter_map(|m| stat(keep.len() - 1, &rest, m)).sum();
                    (sum, k)
                })
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .map_or(j, |(_, k)| k);
            self.dropped.push(keep[drop]);
            keep.remove(drop);
            // Only the statistics whose cubic read the removed point change: those within
            // CUBIC_NEIGHBOURS of it (the end windows included), recomputed with a margin.
            stats.remove(drop);
            let from = drop.saturating_sub(CUBIC_NEIGHBOURS + 2);
            let to = (drop + CUBIC_NEIGHBOURS + 2).min(keep.len());
            for (m, st) in stats.iter_mut().enumerate().take(to).skip(from) {
                *st = score(&keep, m);
            }
        }
        if self.dropped.is_empty() {
            return;
        }
        self.dropped.sort_unstable();
        self.points_m = keep.iter().map(|&i| self.points_m[i]).collect();
        self.slot = keep.iter().map(|&i| self.slot[i]).collect();
    }
}

/// Neighbours of each point in the outlier test's cubic.
const CUBIC_NEIGHBOURS: usize = 6;

/// The deviation of point j from the cubic (in the slot index) through its
/// [`CUBIC_NEIGHBOURS`] nearest neighbours, and the cubic's prediction variance factor c_j at
/// it (module doc of [`ObservedPoints::drop_outliers`]). None when the fit is singular.
/// `n` points, read through `pt` and `slot` by index (only the few around j are read).
fn cubic_deviation(
    n: usize,
    pt: impl Fn(usize) -> Vector3<f64>,
    slot: impl Fn(usize) -> f64,
    j: usize,
) -> Option<(Vector3<f64>, f64)> {
    let lo = j.saturating_sub(CUBIC_NEIGHBOURS / 2).min(n - CUBIC_NEIGHBOURS - 1);
    let mut xtx = nalgebra::Matrix4::<f64>::zeros();
    let mut xty = nalgebra::Matrix4x3::<f64>::zeros();
    let sj = slot(j);
    for i in (lo..=lo + CUBIC_NEIGHBOURS).filter(|&i| i != j) {
        let t = (slot(i) - sj) / CUBIC_NEIGHBOURS as f64;
        let x = nalgebra::Vector4::new(1.0, t, t * t, t * t * t);
        xtx += x * x.transpose();
        xty += x * pt(i).transpose();
    }
    let inv = xtx.try_inverse()?;
    let coef = inv * xty;
    let predicted = Vector3::new(coef[(0, 0)], coef[(0, 1)], coef[(0, 2)]);
    Some((pt(j) - predicted, inv[(0, 0)]))
}
