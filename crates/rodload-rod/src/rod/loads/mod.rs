//! External loads on the rod, composable: point forces and moments (exact jumps), piecewise
//! linear distributed forces, gravity, and a known tip wrench.
//!
//! Frames: a `Global` load is a dead load (fixed direction in the world). A `Local` load is a
//! follower load given in the material frame R(s): its world value is `R(s) c` (paper eq. 6).

mod fourier;

use nalgebra::Vector3;

use super::tendon::Tendon;
use crate::error::RodError;

pub use self::fourier::{FourierSeries, MAX_FOURIER_ORDER};
/// Frame in which a load vector is given.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Frame {
    /// Dead load: fixed in the global frame.
    #[default]
    Global,
    /// Follower load: given in the material frame R(s) and rotating with the rod.
    Local,
}

/// A point force and moment at arc length `s_m`, applied as a jump of the internal wrench:
///
/// ```text
/// n(σ⁺) = n(σ⁻) − F,   m(σ⁺) = m(σ⁻) − M        (paper §II-C2; F = R(σ) c for a local load)
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointLoad {
    /// Arc length σ \[m\], in [0, L].
    pub s_m: f64,
    /// Force \[N\] in `frame`.
    pub force_n: Vector3<f64>,
    /// Moment [N·m] in `frame`.
    pub moment_nm: Vector3<f64>,
    /// Frame of `force_n` and `moment_nm`.
    pub frame: Frame,
}

/// A distributed force per unit length, linear in s on `[start_m, end_m]` and zero elsewhere:
///
/// ```text
/// f(s) = f_start + (f_end − f_start) (s − start) / (end − start),   start ≤ s < end
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DistributedLoad {
    /// Start of the loaded interval \[m\].
    pub start_m: f64,
    /// End of the loaded interval \[m\].
    pub end_m: f64,
    /// Force per length at `start_m` [N/m] in `frame`.
    pub force_start_n_per_m: Vector3<f64>,
    /// Force per length at `end_m` [N/m] in `frame`.
    pub force_end_n_per_m: Vector3<f64>,
    /// Frame of the force vectors.
    pub frame: Frame,
}

impl DistributedLoad {
    /// A uniform load over `[start_m, end_m]`.
    pub fn uniform(start_m: f64, end_m: f64, force_n_per_m: Vector3<f64>, frame: Frame) -> Self {
        Self { start_m, end_m, force_start_n_per_m: force_n_per_m, force_end_n_per_m: force_n_per_m, frame }
    }

    /// The load vector at `s` (in `frame`), by the linear law above; meaningful on [start, end].
    #[inline]
    pub fn force_at(&self, s: f64) -> Vector3<f64> {
        let t = (s - self.start_m) / (self.end_m - self.start_m);
        self.force_start_n_per_m + (self.force_end_n_per_m - self.force_start_n_per_m) * t
    }
}

/// Known force and moment applied at the tip, s = L (paper eq. 5: `n(L) = F`, `m(L) = M`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TipWrench {
    /// Force \[N\] in `frame`.
    pub force_n: Vector3<f64>,
    /// Moment [N·m] in `frame`.
    pub moment_nm: Vector3<f64>,
    /// Frame of both vectors (`Local` means R(L)).
    pub frame: Frame,
}

/// A frictionless contact force of magnitude λ ≥ 0 at arc length σ from a rigid cylinder (a
/// peg) whose axis passes through `axis_point_m` along the unit vector `axis`. Its direction
/// depends on where the rod is: the unit vector from the peg axis to the centreline,
/// perpendicular to the axis (the peg pushes the rod away from itself):
///
/// ```text
/// w = (I − a aᵀ)(p(σ) − c),   ν = w / |w|,   F = λ ν,   n(σ⁺) = n(σ⁻) − F
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactLoad {
    /// Arc length σ of the contact \[m\].
    pub s_m: f64,
    /// Force magnitude λ \[N\].
    pub magnitude_n: f64,
    /// A point on the peg axis \[m\].
    pub axis_point_m: Vector3<f64>,
    /// Unit direction of the peg axis.
    pub axis: Vector3<f64>,
}

impl ContactLoad {
    /// `(ν, |w|)`: the push direction at centreline point `p` and the distance of `p` from the axis.
    #[inline]
    pub fn direction(&self, p: &Vector3<f64>) -> (Vector3<f64>, f64) {
        let d = p - self.axis_point_m;
        let w = d - self.axis * self.axis.dot(&d);
        let r = w.norm();
        (w / r, r)
    }

    /// Derivative of ν with respect to p, applied to `dp`: `(I − ν νᵀ)(I − a aᵀ) dp / |w|`.
    #[inline]
    pub fn direction_derivative(&self, nu: &Vector3<f64>, r: f64, dp: &Vector3<f64>) -> Vector3<f64> {
        let q = dp - self.axis * self.axis.dot(dp);
        (q - nu * nu.dot(&q)) / r
    }
}

/// The sum of all point loads at one breakpoint, split by frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Jump {
    /// Dead force \[N\].
    pub force_global_n: Vector3<f64>,
    /// Follower force \[N\], material frame.
    pub force_local_n: Vector3<f64>,
    /// Dead moment [N·m].
    pub moment_global_nm: Vector3<f64>,
    /// Follower moment [N·m], material frame.
    pub moment_local_nm: Vector3<f64>,
    /// The contact load acting here, as an index into [`LoadSet::contacts`].
    pub contact: Option<usize>,
}

/// Distributed force at one arc length, split by frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LineForce {
    /// Dead part [N/m].
    pub global_n_per_m: Vector3<f64>,
    /// Follower part [N/m], material frame.
    pub local_n_per_m: Vector3<f64>,
    /// Where the tendons' loads are to be evaluated: (s, s_mid) of the stage; `None` on a rod
    /// without tendons (their loads depend on the state, [`super::tendon`]).
    pub tendon_at: Option<(f64, f64)>,
}

/// All loads on one rod. Built once; the integrators only read it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LoadSet {
    point: Vec<PointLoad>,
    distributed: Vec<DistributedLoad>,
    contacts: Vec<ContactLoad>,
    series: Option<FourierSeries>,
    tip: TipWrench,
    /// Tendons (known actuation), [`super::tendon`].
    tendons: Vec<Tendon>,
    /// Breakpoint index of each tendon's termination.
    tendon_breakpoint: Vec<usize>,
    /// Each tendon's slot in the tension state (T10) if it has friction; empty when none has.
    friction_slot: Vec<Option<usize>>,
    /// Sorted, unique arc lengths where the integrator must stop: point loads, the ends of
    /// distributed loads, the tendons' terminations and the rows of tabulated routings.
    breakpoints: Vec<f64>,
    /// Summed point loads at each breakpoint (zero where only a distributed load starts or ends).
    jumps: Vec<Jump>,
    /// Breakpoint index of each point load.
    point_breakpoint: Vec<usize>,
}

impl LoadSet {
    /// Validate and assemble loads on a rod of length `length_m`. Point loads keep their given
    /// order in [`LoadSet::point_loads`]; only the jump table is sorted by arc length.
    pub fn new(
        length_m: f64,
        point: Vec<PointLoad>,
        distributed: Vec<DistributedLoad>,
        tip: TipWrench,
    ) -> Result<Self, RodError> {
        let in_rod = |name: &'static str, s: f64| {
            if s.is_finite() && (0.0..=length_m).contains(&s) {
                Ok(())
            } else {
                Err(RodError::OutsideRod { name, value: s, length_m })
            }
        };
        let finite = |name: &'static str, v: &Vector3<f64>| {
            if v.iter().all(|c| c.is_finite()) { Ok(()) } else { Err(RodError::NotFinite { name }) }
        };
        for pl in &point {
            in_rod("point_load.s_m", pl.s_m)?;
            finite("point_load.force_n", &pl.force_n)?;
            finite("point_load.moment_nm", &pl.moment_nm)?;
        }
        for d in &distributed {
            in_rod("distributed_load.start_m", d.start_m)?;
            in_rod("distributed_load.end_m", d.end_m)?;
            if d.end_m <= d.start_m {
                return Err(RodError::EmptyInterval { start_m: d.start_m, end_m: d.end_m });
            }
            finite("distributed_load.force_n_per_m", &d.force_start_n_per_m)?;
            finite("distributed_load.force_end_n_per_m", &d.force_end_n_per_m)?;
        }
        finite("tip.force_n", &tip.force_n)?;
        finite("tip.moment_nm", &tip.moment_nm)?;
        Self::assemble(point, distributed, Vec::new(), tip, Vec::new())
    }

    /// A copy with tendons (replacing any earlier ones), each checked ([`Tendon::check`]); at
    /// most [`super::tendon::MAX_TENDONS`].
    pub fn with_tendons(&self, length_m: f64, tendons: Vec<Tendon>) -> Result<Self, RodError> {
        if tendons.len() > super::tendon::MAX_TENDONS {
            return Err(RodError::NotPositive { name: "tendon count (at most 16)", value: tendons.len() as f64 });
        }
        for t in &tendons {
            t.check(length_m)?;
        }
        let mut out =
            Self::assemble(self.point.clone(), self.distributed.clone(), self.contacts.clone(), self.tip, tendons)?;
        out.series = self.series.clone();
        Ok(out)
    }

    /// The tendons, in the order given to [`LoadSet::with_tendons`].
    pub fn tendons(&self) -> &[Tendon] {
        &self.tendons
    }

    /// Tendon `i`'s slot in the tension state carried beside the rod state (T10): `Some` for
    /// a tendon with friction (μ > 0), numbered in tendon order.
    #[inline]
    pub fn friction_slot(&self, i: usize) -> Option<usize> {
        self.friction_slot.get(i).copied().flatten()
    }

    /// The tendons' slots ([`LoadSet::friction_slot`]); empty when no tendon has friction.
    #[inline]
    pub fn friction_slots(&self) -> &[Option<usize>] {
        &self.friction_slot
    }

    /// How many tendons have friction: the length of the tension state (T10).
    #[inline]
    pub fn friction_count(&self) -> usize {
        self.friction_slot.iter().flatten().count()
    }

    /// Breakpoint index of tendon `i`'s termination.
    #[inline]
    pub fn tendon_breakpoint(&self, i: usize) -> usize {
        self.tendon_breakpoint[i]
    }

    /// A copy with contact loads (replacing any earlier ones). Two contacts may not share an
    /// arc length.
    pub fn with_contacts(&self, length_m: f64, contacts: Vec<ContactLoad>) -> Result<Self, RodError> {
        for c in &contacts {
            if !(c.s_m.is_finite() && (0.0..=length_m).contains(&c.s_m)) {
                return Err(RodError::OutsideRod { name: "contact.s_m", value: c.s_m, length_m });
            }
            if !c.magnitude_n.is_finite() {
                return Err(RodError::NotFinite { name: "contact.magnitude_n" });
            }
        }
        Self::assemble(self.point.clone(), self.distributed.clone(), contacts, self.tip, self.tendons.clone())
    }

    fn assemble(
        point: Vec<PointLoad>,
        distributed: Vec<DistributedLoad>,
        contacts: Vec<ContactLoad>,
        tip: TipWrench,
        tendons: Vec<Tendon>,
    ) -> Result<Self, RodError> {
        let mut breakpoints: Vec<f64> = point.iter().map(|p| p.s_m).collect();
        breakpoints.extend(contacts.iter().map(|c| c.s_m));
        breakpoints.extend(tendons.iter().map(|t| t.end_s_m));
        // A tabulated routing's rows: r‴ jumps there (the spline is a cubic between rows), so
        // the steps stop at them to keep RK4's order (docs/tendons.md).
        for t in &tendons {
            if let Some(table) = &t.table {
                breakpoints.extend(table.rows().iter().map(|r| r[0]).filter(|&s| s > 0.0 && s < t.end_s_m));
            }
        }
        for d in &distributed {
            breakpoints.push(d.start_m);
            breakpoints.push(d.end_m);
        }
        breakpoints.sort_by(f64::total_cmp);
        breakpoints.dedup();
        let mut jumps = vec![Jump::default(); breakpoints.len()];
        let mut point_breakpoint = Vec::with_capacity(point.len());
        for pl in &point {
            let k = breakpoints.partition_point(|&b| b < pl.s_m);
            point_breakpoint.push(k);
            let j = &mut jumps[k];
            match pl.frame {
                Frame::Global => {
                    j.force_global_n += pl.force_n;
                    j.moment_global_nm += pl.moment_nm;
                }
                Frame::Local => {
                    j.force_local_n += pl.force_n;
                    j.moment_local_nm += pl.moment_nm;
                }
            }
        }
        for (i, c) in contacts.iter().enumerate() {
            let k = breakpoints.partition_point(|&b| b < c.s_m);
            if jumps[k].contact.replace(i).is_some() {
                return Err(RodError::CoincidentContacts { s_m: c.s_m });
            }
        }
        let tendon_breakpoint = tendons.iter().map(|t| breakpoints.partition_point(|&b| b < t.end_s_m)).collect();
        let mut friction_slot = Vec::new();
        if tendons.iter().any(|t| t.friction > 0.0) {
            let mut next = 0;
            for t in &tendons {
                friction_slot.push((t.friction > 0.0).then(|| {
                    next += 1;
                    next - 1
                }));
            }
        }
        Ok(Self {
            point,
            distributed,
            contacts,
            series: None,
            tip,
            tendons,
            tendon_breakpoint,
            friction_slot,
            breakpoints,
            jumps,
            point_breakpoint,
        })
    }

    /// No loads at all.
    pub fn none() -> Self {
        Self::default()
    }

    /// Point loads in the order they were given.
    pub fn point_loads(&self) -> &[PointLoad] {
        &self.point
    }
    /// Distributed loads in the order they were given.
    pub fn distributed_loads(&self) -> &[DistributedLoad] {
        &self.distributed
    }
    /// A copy with a Fourier-series follower load over the whole rod (replacing any earlier one).
    pub fn with_series(&self, series: FourierSeries) -> Result<Self, RodError> {
        if series.order > MAX_FOURIER_ORDER {
            return Err(RodError::NotPositive { name: "fourier order (at most 64)", value: series.order as f64 });
        }
        if series.coefficients.len() != FourierSeries::len_for(series.order)
            || !series.coefficients.iter().all(|c| c.is_finite())
        {
            return Err(RodError::NotFinite { name: "fourier coefficients" });
        }
        let mut out = self.clone();
        out.series = Some(series);
        Ok(out)
    }
    /// The Fourier-series load, if any.
    pub fn series(&self) -> Option<&FourierSeries> {
        self.series.as_ref()
    }
    /// Contact loads (peg forces), in the order given to [`LoadSet::with_contacts`].
    pub fn contacts(&self) -> &[ContactLoad] {
        &self.contacts
    }
    /// The tip wrench.
    pub fn tip(&self) -> &TipWrench {
        &self.tip
    }
    /// Sorted arc lengths at which the integrators stop \[m\].
    pub fn breakpoints(&self) -> &[f64] {
        &self.breakpoints
    }
    /// Breakpoint index of point load `i`.
    #[inline]
    pub fn point_breakpoint(&self, i: usize) -> usize {
        self.point_breakpoint[i]
    }
    /// Summed point loads at breakpoint `k`.
    #[inline]
    pub fn jump(&self, k: usize) -> &Jump {
        &self.jumps[k]
    }

    /// Distributed force at `s`, for a step whose interval contains `s_mid` strictly inside
    /// (so a discontinuity at a breakpoint is attributed to the correct side).
    #[inline]
    pub fn line_force(&self, s: f64, s_mid: f64) -> LineForce {
        let mut out = LineForce::default();
        if let Some(f) = &self.series {
            let (fx, fy) = f.value(s);
            out.local_n_per_m.x += fx;
            out.local_n_per_m.y += fy;
        }
        self.add_distributed(s, s_mid, &mut out);
        if !self.tendons.is_empty() {
            out.tendon_at = Some((s, s_mid));
        }
        out
    }

    /// [`LoadSet::line_force`], also writing the Fourier basis at `s` into `phi` (length at
    /// least 2N + 1; untouched without a series) so that callers can reuse it.
    #[inline]
    pub fn line_force_with_basis(&self, s: f64, s_mid: f64, phi: &mut [f64]) -> LineForce {
        let mut out = LineForce::default();
        if let Some(f) = &self.series {
            f.basis(s, phi);
            let (fx, fy) = f.value_from_basis(phi);
            out.local_n_per_m.x += fx;
            out.local_n_per_m.y += fy;
        }
        self.add_distributed(s, s_mid, &mut out);
        if !self.tendons.is_empty() {
            out.tendon_at = Some((s, s_mid));
        }
        out
    }

    #[inline]
    fn add_distributed(&self, s: f64, s_mid: f64, out: &mut LineForce) {
        for d in &self.distributed {
            if d.start_m <= s_mid && s_mid < d.end_m {
                let f = d.force_at(s);
                match d.frame {
                    Frame::Global => out.global_n_per_m += f,
                    Frame::Local => out.local_n_per_m += f,
                }
            }
        }
    }

    /// A copy with gravity added as a uniform dead load `ρ A g` over the whole rod.
    pub fn with_gravity(mut self, length_m: f64, weight_n_per_m: Vector3<f64>) -> Result<Self, RodError> {
        self.distributed.push(DistributedLoad::uniform(0.0, length_m, weight_n_per_m, Frame::Global));
        Self::assemble(self.point, self.distributed, self.contacts, self.tip, self.tendons)
    }
}
