//! External loads on the rod, composable: point forces and moments (exact jumps), piecewise
//! linear distributed forces, gravity, and a known tip wrench.
//!
//! Frames: a `Global` load is a dead load (fixed direction in the world). A `Local` load is a
//! follower load given in the material frame R(s): its world value is `R(s) c` (paper eq. 6).

use nalgebra::Vector3;

use super::tendon::Tendon;
use crate::error::RodError;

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

/// A distributed follower force over the whole rod as truncated Fourier series in the local
/// x and y directions (paper eqs. 6, 7):
///
/// ```text
/// f_x(s) = a_x0 + Σ_k a_xk sin(kπs/L) + b_xk cos(kπs/L)      (same for y),   f = R(s) (f_x, f_y, 0)
/// ```
/// Coefficients are stored as in eq. (9): `[a_x0..a_xN, a_y0..a_yN, b_x1..b_xN, b_y1..b_yN]`.
#[derive(Debug, Clone, PartialEq)]
pub struct FourierSeries {
    /// Order N.
    pub order: usize,
    /// Rod length L \[m\].
    pub length_m: f64,
    /// The 4N + 2 coefficients [N/m].
    pub coefficients: Vec<f64>,
}

impl FourierSeries {
    /// Number of coefficients, 4N + 2.
    pub fn len_for(order: usize) -> usize {
        4 * order + 2
    }

    /// Basis values at s, in coefficient order for one direction: [1, sin(kπs/L) (k = 1..N),
    /// cos(kπs/L) (k = 1..N)] written into `out` (length 2N + 1).
    #[inline]
    pub fn basis(&self, s: f64, out: &mut [f64]) {
        let n = self.order;
        let (head, rest) = out[..2 * n + 1].split_at_mut(1);
        head[0] = 1.0;
        let (sines, cosines) = rest.split_at_mut(n);
        harmonics(std::f64::consts::PI * s / self.length_m, n, |k, sk, ck| {
            sines[k - 1] = sk;
            cosines[k - 1] = ck;
        });
    }

    /// The basis of [`FourierSeries::basis`] at s with its first two derivatives in s:
    /// `[φ, φ', φ'']`, each of length 2N + 1, with ω_k = kπ/L:
    ///
    /// ```text
    /// φ = [1, sin ω_k s, cos ω_k s],  φ' = [0, ω_k cos ω_k s, −ω_k sin ω_k s],  φ'' = −ω_k² φ (k ≥ 1)
    /// ```
    /// Each harmonic by its own `sin_cos` (not the angle-addition recurrence of `basis`, which is
    /// the integrator's hot path): a few evaluations per fit, at the peaks.
    pub fn basis_with_derivatives(order: usize, length_m: f64, s: f64) -> [Vec<f64>; 3] {
        let w = std::f64::consts::PI / length_m;
        let mut out = [vec![0.0; 2 * order + 1], vec![0.0; 2 * order + 1], vec![0.0; 2 * order + 1]];
        out[0][0] = 1.0;
        for k in 1..=order {
            let kw = k as f64 * w;
            let (sn, cs) = (kw * s).sin_cos();
            out[0][k] = sn;
            out[1][k] = kw * cs;
            out[2][k] = -kw * kw * sn;
            out[0][order + k] = cs;
            out[1][order + k] = -kw * sn;
            out[2][order + k] = -kw * kw * cs;
        }
        out
    }

    /// Index of the coefficient multiplying basis function `b` (0..=2N) in direction `dir`
    /// (0 = x, 1 = y).
    #[inline]
    pub fn coefficient_index(&self, dir: usize, b: usize) -> usize {
        Self::index_of(self.order, dir, b)
    }

    /// [`FourierSeries::coefficient_index`] of a series of order `order`: the cosines and the
    /// constant of x, then of y (N + 1 each), then the sines of x, then of y (N each).
    #[inline]
    pub fn index_of(order: usize, dir: usize, b: usize) -> usize {
        let n = order;
        if b <= n { dir * (n + 1) + b } else { 2 * (n + 1) + dir * n + (b - n - 1) }
    }

    /// (f_x, f_y) at s [N/m].
    #[inline]
    pub fn value(&self, s: f64) -> (f64, f64) {
        let n = self.order;
        let c = &self.coefficients[..4 * n + 2];
        let (ax, rest) = c.split_at(n + 1);
        let (ay, rest) = rest.split_at(n + 1);
        let (bx, by) = rest.split_at(n);
        // Four partial sums (one per residue of k mod 4) keep the additions independent.
        let mut acc = [[0.0; 2]; 4];
        harmonics(std::f64::consts::PI * s / self.length_m, n, |k, sk, ck| {
            let a = &mut acc[k % 4];
            a[0] += ax[k] * sk + bx[k - 1] * ck;
            a[1] += ay[k] * sk + by[k - 1] * ck;
        });
        let fx = ax[0] + ((acc[0][0] + acc[1][0]) + (acc[2][0] + acc[3][0]));
        let fy = ay[0] + ((acc[0][1] + acc[1][1]) + (acc[2][1] + acc[3][1]));
        (fx, fy)
    }

    /// (f_x, f_y) at s from the basis values `phi` there (as written by [`FourierSeries::basis`]).
    #[inline]
    pub fn value_from_basis(&self, phi: &[f64]) -> (f64, f64) {
        let n = self.order;
        let c = &self.coefficients[..4 * n + 2];
        let (ax, rest) = c.split_at(n + 1);
        let (ay, rest) = rest.split_at(n + 1);
        let (bx, by) = rest.split_at(n);
        let phi = &phi[..2 * n + 1];
        let (sines, cosines) = phi[1..].split_at(n);
        let mut acc = [[0.0; 2]; 4];
        for k in 0..n {
            let a = &mut acc[k % 4];
            a[0] += ax[k + 1] * sines[k] + bx[k] * cosines[k];
            a[1] += ay[k + 1] * sines[k] + by[k] * cosines[k];
        }
        let fx = ax[0] + ((acc[0][0] + acc[1][0]) + (acc[2][0] + acc[3][0]));
        let fy = ay[0] + ((acc[0][1] + acc[1][1]) + (acc[2][1] + acc[3][1]));
        (fx, fy)
    }
}

/// Calls `f(k, sin kx, cos kx)` for k = 1..=n, in increasing k. Four interleaved recurrences
/// (each stepping k by 4 through the angle addition formulas) keep the dependency chains short.
#[inline(always)]
fn harmonics(x: f64, n: usize, mut f: impl FnMut(usize, f64, f64)) {
    if n == 0 {
        return;
    }
    let (s1, c1) = x.sin_cos();
    let (s2, c2) = (2.0 * s1 * c1, (c1 - s1) * (c1 + s1));
    let (s3, c3) = (s2 * c1 + c2 * s1, c2 * c1 - s2 * s1);
    let (s4, c4) = (2.0 * s2 * c2, (c2 - s2) * (c2 + s2));
    let mut sk = [s1, s2, s3, s4];
    let mut ck = [c1, c2, c3, c4];
    let mut k = 1;
    while k + 3 <= n {
        for l in 0..4 {
            f(k + l, sk[l], ck[l]);
        }
        for l in 0..4 {
            let (sn, cn) = (sk[l] * c4 + ck[l] * s4, ck[l] * c4 - sk[l] * s4);
            sk[l] = sn;
            ck[l] = cn;
        }
        k += 4;
    }
    for l in 0..(n + 1 - k) {
        f(k + l, sk[l], ck[l]);
    }
}

/// Largest Fourier order supported (basis values live on the stack).
pub const MAX_FOURIER_ORDER: usize = 64;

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
    /// Sorted, unique arc lengths where the integrator must stop: point loads, the ends of
    /// distributed loads and the tendons' terminations.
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
        Ok(Self {
            point,
            distributed,
            contacts,
            series: None,
            tip,
            tendons,
            tendon_breakpoint,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fourier_basis_and_value_match_direct_sums() {
        for order in [1usize, 2, 3, 4, 5, 7, 21, 64] {
            let coefficients: Vec<f64> = (0..FourierSeries::len_for(order)).map(|i| (i as f64 * 0.37).sin()).collect();
            let series = FourierSeries { order, length_m: 0.3, coefficients };
            let mut phi = vec![0.0; 2 * order + 1];
            for j in 0..=50 {
                let s = 0.3 * j as f64 / 50.0;
                series.basis(s, &mut phi);
                let (mut fx, mut fy) = (0.0, 0.0);
                for (b, p) in phi.iter().enumerate() {
                    let k = if b == 0 {
                        0
                    } else if b <= order {
                        b
                    } else {
                        b - order
                    } as f64;
                    let x = k * std::f64::consts::PI * s / 0.3;
                    let exact = if b == 0 {
                        1.0
                    } else if b <= order {
                        x.sin()
                    } else {
                        x.cos()
                    };
                    assert!((p - exact).abs() < 1e-13, "order {order}, s {s}, b {b}: {p} vs {exact}");
                    fx += series.coefficients[series.coefficient_index(0, b)] * exact;
                    fy += series.coefficients[series.coefficient_index(1, b)] * exact;
                }
                let (vx, vy) = series.value(s);
                let (wx, wy) = series.value_from_basis(&phi);
                for v in [vx - fx, vy - fy, wx - fx, wy - fy] {
                    assert!(v.abs() < 1e-12, "order {order}, s {s}: {v}");
                }
            }
        }
    }
}
