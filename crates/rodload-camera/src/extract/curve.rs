//! Polylines: arc lengths, even resampling and the distance to a point.

use nalgebra::{Vector2, Vector3};

/// Arc lengths along a polyline, from chords between every `m`-th point (and the last),
/// interpolated by index in between.
pub(super) fn arc_lengths(p: &[Vector3<f64>], m: usize) -> Vec<f64> {
    let n = p.len();
    let mut s = vec![0.0; n];
    if n < 2 {
        return s;
    }
    let m = m.clamp(1, n - 1);
    let mut knots: Vec<usize> = (0..n).step_by(m).collect();
    if knots.last() != Some(&(n - 1)) {
        knots.push(n - 1);
    }
    let mut acc = 0.0;
    for k in knots.windows(2) {
        let (a, b) = (k[0], k[1]);
        let chord = (p[b] - p[a]).norm();
        for (i, si) in s.iter_mut().enumerate().take(b + 1).skip(a + 1) {
            *si = acc + chord * (i - a) as f64 / (b - a) as f64;
        }
        acc += chord;
    }
    s
}

/// The arc lengths of [`resample`]'s `count` points over an arc `total` \[m\].
pub(super) fn even_arc_lengths(total: f64, count: usize) -> Vec<f64> {
    (0..count).map(|k| if k + 1 == count { total } else { total * k as f64 / (count - 1).max(1) as f64 }).collect()
}

/// `count` points evenly spaced in arc length from the polyline's start to its end (linear
/// between its vertices, whose arc lengths are `s`).
pub(super) fn resample(p: &[Vector3<f64>], s: &[f64], count: usize) -> Vec<Vector3<f64>> {
    let total = s.last().copied().unwrap_or(0.0);
    if p.len() < 2 || total <= 0.0 {
        return p.to_vec();
    }
    let mut out = Vec::with_capacity(count);
    let mut j = 0;
    for k in 0..count {
        let target = total * k as f64 / (count - 1) as f64;
        while j + 2 < s.len() && s[j + 1] < target {
            j += 1;
        }
        let f = if s[j + 1] > s[j] { (target - s[j]) / (s[j + 1] - s[j]) } else { 0.0 };
        out.push(p[j] + (p[j + 1] - p[j]) * f.clamp(0.0, 1.0));
    }
    out
}

/// Distance from `q` to a polyline.
pub fn polyline_distance(line: &[Vector2<f64>], q: Vector2<f64>) -> f64 {
    if line.len() == 1 {
        return (line[0] - q).norm();
    }
    line.windows(2)
        .map(|s| {
            let (a, b) = (s[0], s[1]);
            let ab = b - a;
            let l2 = ab.norm_squared();
            let t = if l2 > 0.0 { ((q - a).dot(&ab) / l2).clamp(0.0, 1.0) } else { 0.0 };
            (a + ab * t - q).norm()
        })
        .fold(f64::INFINITY, f64::min)
}
