//! Rigid cylindrical pegs and the rod–peg geometry. The only module that talks to parry.
//!
//! Sign convention (as parry's `Contact::dist`): the **gap** between rod surface and peg
//! surface is positive when separated, zero when touching, negative when penetrating (its
//! absolute value is then the penetration depth). The contact force on the rod points from
//! the peg axis to the rod centreline, perpendicular to the axis: it pushes the rod away.

use nalgebra::Vector3;
use parry3d_f64::math::{Pose, Rot3, Vector as GVec};
use parry3d_f64::query;
use parry3d_f64::shape::{Ball, Capsule, Cylinder};

use crate::rod::ContactLoad;
use crate::rod::RodState;

/// A rigid cylinder: the peg of a pegboard.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peg {
    /// Centre of the cylinder \[m\].
    pub center_m: Vector3<f64>,
    /// Unit axis direction.
    pub axis: Vector3<f64>,
    /// Radius \[m\] (default 3 mm).
    pub radius_m: f64,
    /// Half of the cylinder's length along its axis \[m\].
    pub half_length_m: f64,
    /// Unit direction in which the peg moves while being pressed into the rod (the direction
    /// it pushes), perpendicular to the axis. `None`: from the peg centre towards the straight rod.
    pub approach: Option<Vector3<f64>>,
    /// Coulomb friction coefficient μ ≥ 0 between peg and rod (default 0). Only the rapier
    /// engine models friction; the Cosserat engine refuses μ > 0.
    pub friction: f64,
}

fn g(v: &Vector3<f64>) -> GVec {
    GVec::new(v.x, v.y, v.z)
}

impl Peg {
    /// Pose of the parry cylinder (whose own axis is local +Y) centred at `center_m`.
    fn pose(&self, center_m: &Vector3<f64>) -> Pose {
        Pose::from_parts(g(center_m), Rot3::from_rotation_arc(GVec::Y, g(&self.axis)))
    }

    fn shape(&self) -> Cylinder {
        Cylinder::new(self.half_length_m, self.radius_m)
    }

    /// The contact law of a peg at `center_m` acting at arc length `s_m` with magnitude `magnitude_n`.
    pub fn contact_load(&self, center_m: &Vector3<f64>, s_m: f64, magnitude_n: f64) -> ContactLoad {
        ContactLoad { s_m, magnitude_n, axis_point_m: *center_m, axis: self.axis }
    }

    /// Signed gap between the peg (centred at `center_m`) and the rod segment from `a` to `b` of
    /// radius `rod_radius_m` \[m\], from parry's capsule–cylinder contact query. `None` when the
    /// gap exceeds `horizon_m`.
    pub fn segment_gap_m(
        &self,
        center_m: &Vector3<f64>,
        a: &Vector3<f64>,
        b: &Vector3<f64>,
        rod_radius_m: f64,
        horizon_m: f64,
    ) -> Option<f64> {
        let capsule = Capsule::new(g(a), g(b), rod_radius_m);
        let c = query::contact(&Pose::IDENTITY, &capsule, &self.pose(center_m), &self.shape(), horizon_m).ok()??;
        Some(c.dist)
    }

    /// Signed gap between this peg and a ball of radius `radius_m` at `point_m` (the clamp).
    pub fn ball_gap_m(&self, center_m: &Vector3<f64>, point_m: &Vector3<f64>, radius_m: f64) -> f64 {
        let ball = Ball::new(radius_m);
        match query::contact(&Pose::from_translation(g(point_m)), &ball, &self.pose(center_m), &self.shape(), 1.0) {
            Ok(Some(c)) => c.dist,
            _ => f64::INFINITY,
        }
    }

    /// Signed gap between two pegs at their centres.
    pub fn peg_gap_m(&self, other: &Peg) -> f64 {
        match query::contact(
            &self.pose(&self.center_m),
            &self.shape(),
            &other.pose(&other.center_m),
            &other.shape(),
            1.0,
        ) {
            Ok(Some(c)) => c.dist,
            _ => f64::INFINITY,
        }
    }

    /// Distance of `p` from the peg axis through `center_m`, and the unit push direction there.
    pub fn axis_offset(&self, center_m: &Vector3<f64>, p: &Vector3<f64>) -> (f64, Vector3<f64>) {
        let (nu, r) = self.contact_load(center_m, 0.0, 0.0).direction(p);
        (r, nu)
    }
}

/// Smallest signed gap between a peg and a sampled rod (consecutive samples joined by capsules),
/// with the arc length where it occurs. Segments whose centreline is farther than `horizon_m`
/// from the peg surface are skipped by an exact line-distance pre-check.
pub fn min_gap_along(
    peg: &Peg,
    center_m: &Vector3<f64>,
    shape: &[RodState],
    rod_radius_m: f64,
    horizon_m: f64,
) -> Option<(f64, f64)> {
    let mut best: Option<(f64, f64)> = None;
    for w in shape.windows(2) {
        let (a, b) = (&w[0].p_m, &w[1].p_m);
        // Cheap bound: the segment is at least (axis distance of its midpoint − half length) away.
        let mid = 0.5 * (a + b);
        let (r_mid, _) = peg.axis_offset(center_m, &mid);
        let half = 0.5 * (b - a).norm();
        if r_mid - half - peg.radius_m - rod_radius_m > horizon_m {
            continue;
        }
        if let Some(gap) = peg.segment_gap_m(center_m, a, b, rod_radius_m, horizon_m) {
            // Locate the closest point on the segment to the axis (for the arc length).
            let t = closest_parameter_to_axis(peg, center_m, a, b);
            let s = w[0].s_m + t * (w[1].s_m - w[0].s_m);
            if best.is_none_or(|(g0, _)| gap < g0) {
                best = Some((gap, s));
            }
        }
    }
    best
}

/// Parameter t ∈ [0, 1] of the point of segment a–b closest to the peg axis.
fn closest_parameter_to_axis(peg: &Peg, center_m: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let perp = |v: Vector3<f64>| v - peg.axis * peg.axis.dot(&v);
    let d = perp(b - a);
    let w0 = perp(a - center_m);
    let dd = d.norm_squared();
    if dd <= 0.0 { 0.0 } else { (-w0.dot(&d) / dd).clamp(0.0, 1.0) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn peg() -> Peg {
        Peg {
            center_m: Vector3::new(0.0, 0.0, 0.1),
            axis: Vector3::y(),
            radius_m: 3e-3,
            half_length_m: 0.02,
            approach: None,
            friction: 0.0,
        }
    }

    #[test]
    fn gap_sign_convention_matches_analytic_distance() {
        let p = peg();
        let r = 0.7e-3;
        // Rod segment along z at x = 5 mm: gap = 5 − 3 − 0.7 = 1.3 mm (separated, positive).
        let a = Vector3::new(5e-3, 0.0, 0.09);
        let b = Vector3::new(5e-3, 0.0, 0.11);
        let gap = p.segment_gap_m(&p.center_m, &a, &b, r, 0.01).unwrap();
        assert!((gap - 1.3e-3).abs() < 1e-10, "{gap}");
        // At x = 3.5 mm it penetrates by 0.2 mm (negative).
        let a = Vector3::new(3.5e-3, 0.0, 0.09);
        let b = Vector3::new(3.5e-3, 0.0, 0.11);
        let gap = p.segment_gap_m(&p.center_m, &a, &b, r, 0.01).unwrap();
        assert!((gap + 0.2e-3).abs() < 1e-12, "{gap}");
        // The push direction points from the axis to the rod.
        let (dist, nu) = p.axis_offset(&p.center_m, &Vector3::new(3.5e-3, 0.0, 0.1));
        assert!((dist - 3.5e-3).abs() < 1e-15 && (nu - Vector3::x()).norm() < 1e-15);
    }

    #[test]
    fn overlapping_pegs_have_negative_gap() {
        let a = peg();
        let mut b = peg();
        b.center_m.x += 5e-3;
        assert!(a.peg_gap_m(&b) < 0.0);
        b.center_m.x += 2e-3;
        assert!((a.peg_gap_m(&b) - 1e-3).abs() < 1e-9);
    }
}
