//! The pegs checked (sizes, axes, clear of the clamp and of each other), and where each starts
//! its travel and which way it travels.

use nalgebra::Vector3;

use crate::error::ContactError;
use crate::peg::Peg;
use crate::rod::integrate::Method;
use crate::rod::shooting::{self, BasePose};
use crate::rod::{LoadSet, Rod};

/// Bad-input checks: peg geometry, pegs intersecting the clamp, overlapping pegs.
/// Check the pegs: positive sizes, unit axes, clear of the clamp and of each other.
pub fn validate_pegs(rod: &Rod, base: &BasePose, pegs: &[Peg], rod_radius_m: f64) -> Result<(), ContactError> {
    for (k, p) in pegs.iter().enumerate() {
        let bad = |reason: String| ContactError::BadPeg { peg: k, reason };
        if !(p.radius_m.is_finite() && p.radius_m > 0.0) {
            return Err(bad(format!("radius_m = {} must be positive", p.radius_m)));
        }
        if !(p.half_length_m.is_finite() && p.half_length_m > 0.0) {
            return Err(bad(format!("half_length_m = {} must be positive", p.half_length_m)));
        }
        if (p.axis.norm() - 1.0).abs() > 1e-9 {
            return Err(bad("axis must be a unit vector".into()));
        }
        let gap = p.ball_gap_m(&p.center_m, &base.position_m, rod_radius_m.max(1e-3 * rod.length_m));
        if gap <= 0.0 {
            return Err(ContactError::IntersectsClamp { peg: k, gap_m: gap });
        }
        for (j, q) in pegs.iter().enumerate().skip(k + 1) {
            let gap = p.peg_gap_m(q);
            if gap <= 0.0 {
                return Err(ContactError::Overlap { a: k, b: j, gap_m: gap });
            }
        }
    }
    Ok(())
}

/// Where each peg starts its travel, and the unit direction it travels in.
pub struct PegPaths {
    /// Start of each peg's travel \[m\].
    pub starts: Vec<Vector3<f64>>,
    /// Unit travel direction of each peg (the direction it pushes).
    pub approach: Vec<Vector3<f64>>,
}

/// Start of each peg's travel: behind its final position along the travel direction
/// (perpendicular to the peg axis and to the unloaded rod, on the side `approach` names), the
/// first point (in steps of a tenth of the contact distance) from which the peg is clear of
/// the unloaded rod by `margin` with the rod ahead of it. Also returns the travel directions.
pub fn peg_paths(rod: &Rod, base: &BasePose, pegs: &[Peg], rod_radius_m: f64) -> Result<PegPaths, ContactError> {
    let l = rod.length_m;
    let n = 400;
    let s: Vec<f64> = (0..=n).map(|i| l * i as f64 / n as f64).collect();
    let unloaded = LoadSet::none();
    let y0 = base.initial_state(&Vector3::zeros(), &Vector3::zeros());
    let reference = shooting::sample(rod, &unloaded, Method::rk4_steps(l, n), &y0, &s)?;
    let margin = 0.5e-3_f64.max(rod_radius_m);
    // (distance from the peg axis through c, the nearest unloaded-rod point, its tangent)
    let nearest = |p: &Peg, c: &Vector3<f64>| {
        reference
            .iter()
            .map(|st| (p.axis_offset(c, &st.p_m).0, st.p_m, st.r.column(2).into_owned()))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap_or((f64::INFINITY, base.position_m, Vector3::z()))
    };
    let mut starts = Vec::with_capacity(pegs.len());
    let mut approaches = Vec::with_capacity(pegs.len());
    for (k, p) in pegs.iter().enumerate() {
        // Travel perpendicular to the peg axis and to the unloaded rod where the peg meets it,
        // from the side `approach` names (default: the side the peg centre is on).
        let (_, near, tangent) = nearest(p, &p.center_m);
        if p.axis.dot(&tangent).abs() > 0.95 {
            return Err(ContactError::BadPeg {
                peg: k,
                reason: "its axis runs along the rod (within 18°): pegs must cross the rod, as in a pegboard".into(),
            });
        }
        let side = p.approach.unwrap_or(near - p.center_m);
        let perp = |v: Vector3<f64>| {
            let v = v - p.axis * p.axis.dot(&v);
            let t = (tangent - p.axis * p.axis.dot(&tangent)).try_normalize(1e-12).unwrap_or(tangent);
            v - t * t.dot(&v)
        };
        let approach =
            if perp(side).norm() > 1e-9 * side.norm() { perp(side) } else { side - p.axis * p.axis.dot(&side) };
        if approach.norm() < 1e-12 {
            return Err(ContactError::BadPeg {
                peg: k,
                reason: "its approach direction is undefined (parallel to the axis, or the centre lies on the rod): \
                         give `approach`"
                    .into(),
            });
        }
        let a = approach.normalize();
        let clear = p.radius_m + rod_radius_m + margin;
        let step = 0.1 * (p.radius_m + rod_radius_m);
        let mut travel = 0.0;
        loop {
            let c = p.center_m - travel * a;
            let (dist, near, _) = nearest(p, &c);
            if dist > clear && (near - c).dot(&a) > 0.0 {
                break;
            }
            travel += step;
            if travel > 10.0 * l {
                return Err(ContactError::BadPeg {
                    peg: k,
                    reason: "no start position clear of the rod along its approach direction".into(),
                });
            }
        }
        starts.push(p.center_m - travel * a);
        approaches.push(a);
    }
    Ok(PegPaths { starts, approach: approaches })
}
