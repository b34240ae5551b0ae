//! The named layout of the fit unknowns x (paper eqs. 9, 10) and the maps that keep arc
//! lengths in range. No other code indexes the parameter vectors by hand.
//!
//! ```text
//! globals g = [ p0 (3) | θx θy (2) | model parameters q ]     (g = q when the base is known)
//!     Dirac (eq. 10):   q = [ c_x (N) | c_y (N) | β (N) ]      σ_k = s_lo + (L − s_lo)(1 + sin β_k)/2
//!     Fourier (eq. 9):  q = [ a_x0..a_xN | a_y0..a_yN | b_x1..b_xN | b_y1..b_yN ]   (4N + 2)
//! with `--fit-tension` one more global at the end: φ = ln κ, κ > 0 a common scale of the tendons'
//! tensions (τ_i = κ τ_i,file; T13 of docs/tendons.md), start φ = 0 (κ = 1, the command)
//!     Directed:         q = [ a (N) | β (N) ]                 F_k = a_k d  (world frame, d known)
//! offsets α = [ α_1 … α_Np ],  s_i = s_i* + (h/2) sin α_i,  clamped to [0, L]
//! ```
//! Gauge fixing (two exactly flat directions): the base roll θz about the rod axis is held at
//! its nominal value (rolling the base while the local load directions roll back changes
//! nothing for a circular section), and the first arc-length offset α_1 is held at 0 (sliding
//! the clamp along the curve while every arc length shifts back changes nothing beyond the
//! last load). n0, m0 are not unknowns of the outer fit: for every iterate they are solved from
//! the tip conditions (eq. 5) by shooting, so the constraints hold exactly along the way.

use std::ops::Range;

use nalgebra::DVector;

/// Which load model the fit uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelKind {
    /// `forces` sliding point forces in the local x, y directions (eq. 8).
    Dirac {
        /// Number of point forces N.
        forces: usize,
    },
    /// Fourier series of order N in the local x, y directions (eq. 7).
    Fourier {
        /// Order N.
        order: usize,
    },
    /// `forces` sliding point forces along one known world direction d (a rope, a hung
    /// weight: `--direction`): F_k = a_k d with a signed magnitude a_k, 2 unknowns per force.
    /// The direction is the problem's ([`crate::problem::FitProblem::direction`]).
    Directed {
        /// Number of point forces N.
        forces: usize,
    },
}

/// Whether the base pose is an unknown of the fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BaseParams {
    /// p0 and θx, θy are fitted (the paper's registration).
    Fitted,
    /// The clamp's pose is known (a calibrated fixture): no base parameters, g = q.
    Known,
}

impl BaseParams {
    /// `Known` when the clamp's pose is known, else `Fitted`.
    pub fn of(known: bool) -> Self {
        if known { Self::Known } else { Self::Fitted }
    }
    /// Number of base parameters: 5 (p0, θx, θy) when fitted, else 0.
    #[allow(clippy::len_without_is_empty)]
    pub fn len(self) -> usize {
        match self {
            Self::Fitted => 5,
            Self::Known => 0,
        }
    }
}

/// The columns of the forward model's tangent integration (`FitProblem::evaluate`): the base
/// tilt θx, θy, the shooting's base wrench z = (n0, m0), then the model's unknowns, per point
/// force (c_x, c_y, σ), per directed force (a, σ), or the Fourier coefficients in the layout's
/// order. Folding the tip conditions into the rows removes the wrench's six:
/// [`TangentColumns::folded`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TangentColumns {
    model_len: usize,
    tension: bool,
}

impl TangentColumns {
    /// θx, θy.
    pub const TILT: Range<usize> = 0..2;
    /// n0 (three columns), then m0 (three).
    pub const WRENCH: Range<usize> = 2..8;

    /// Number of columns.
    pub fn count(&self) -> usize {
        Self::WRENCH.end + self.model_len + usize::from(self.tension)
    }
    /// The model's columns.
    pub fn model(&self) -> Range<usize> {
        Self::WRENCH.end..Self::WRENCH.end + self.model_len
    }
    /// The column of the tension scale φ = ln κ (after the model's), if fitted.
    pub fn tension_scale(&self) -> Option<usize> {
        self.tension.then_some(Self::WRENCH.end + self.model_len)
    }
    /// Point force k's (c_x, c_y, σ) columns.
    pub fn force(&self, k: usize) -> [usize; 3] {
        let c = Self::WRENCH.end + 3 * k;
        [c, c + 1, c + 2]
    }
    /// Directed force k's (a, σ) columns ([`ModelKind::Directed`]).
    pub fn directed(&self, k: usize) -> [usize; 2] {
        let c = Self::WRENCH.end + 2 * k;
        [c, c + 1]
    }
    /// The index of a column other than the wrench's once those are folded out (the tilt, then
    /// the model).
    pub fn folded(&self, column: usize) -> usize {
        if column < Self::WRENCH.start { column } else { column - Self::WRENCH.len() }
    }
}

/// Named slices of the global parameter vector and of the offsets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParamLayout {
    /// Number of observed points N_p.
    pub points: usize,
    /// The load model.
    pub model: ModelKind,
    /// Whether the base pose is fitted.
    pub base: BaseParams,
    /// Whether the tendons' tension scale φ = ln κ is fitted (`--fit-tension`; the last global).
    pub tension: bool,
}

impl ParamLayout {
    /// A layout with the base pose fitted.
    pub fn fitted_base(points: usize, model: ModelKind) -> Self {
        Self { points, model, base: BaseParams::Fitted, tension: false }
    }
    /// Number of base parameters: 5 (p0, θx, θy) when fitted, else 0.
    pub fn base_len(&self) -> usize {
        self.base.len()
    }
    /// Whether the base pose is fitted.
    pub fn fits_base(&self) -> bool {
        self.base == BaseParams::Fitted
    }
    /// Base position p0 \[m\] (empty when the base is known).
    pub fn p0(&self) -> Range<usize> {
        if self.fits_base() { 0..3 } else { 0..0 }
    }
    /// Base tilt θx, θy \[rad\] (θz, the roll, is held; empty when the base is known).
    pub fn theta(&self) -> Range<usize> {
        if self.fits_base() { 3..5 } else { 0..0 }
    }
    /// All model parameters q.
    pub fn model(&self) -> Range<usize> {
        let b = self.base_len();
        b..b + self.model_len()
    }
    /// The global column of the Fourier coefficient of basis function `b` (0..=2N) in direction
    /// `dir` (0 = x, 1 = y): the series' own order
    /// ([`FourierSeries::coefficient_index`](crate::rod::FourierSeries::coefficient_index)) from
    /// the start of [`ParamLayout::model`]. None for point forces.
    pub fn fourier_column(&self, dir: usize, b: usize) -> Option<usize> {
        match self.model {
            ModelKind::Fourier { order } => {
                Some(self.model().start + crate::rod::FourierSeries::index_of(order, dir, b))
            }
            ModelKind::Dirac { .. } | ModelKind::Directed { .. } => None,
        }
    }
    /// The columns of the tangent integration for this model.
    pub fn tangent_columns(&self) -> TangentColumns {
        TangentColumns { model_len: self.model_len(), tension: self.tension }
    }
    /// Number of model parameters.
    pub fn model_len(&self) -> usize {
        match self.model {
            ModelKind::Dirac { forces } => 3 * forces,
            ModelKind::Fourier { order } => 4 * order + 2,
            ModelKind::Directed { forces } => 2 * forces,
        }
    }
    /// Length of the global vector.
    pub fn globals_len(&self) -> usize {
        self.base_len() + self.model_len() + usize::from(self.tension)
    }
    /// The global of the tension scale φ = ln κ (κ = e^φ multiplies every tendon's file
    /// tension, T13), after the model's; `None` unless fitted.
    pub fn tension_scale(&self) -> Option<usize> {
        self.tension.then_some(self.base_len() + self.model_len())
    }
    /// Number of point forces (0 for the Fourier model).
    pub fn forces(&self) -> usize {
        match self.model {
            ModelKind::Dirac { forces } | ModelKind::Directed { forces } => forces,
            ModelKind::Fourier { .. } => 0,
        }
    }
    /// Dirac: local x components c_x \[N\] (empty for directed forces).
    pub fn cx(&self) -> Range<usize> {
        let b = self.base_len();
        if self.directed() { b..b } else { b..b + self.forces() }
    }
    /// Dirac: local y components c_y \[N\] (empty for directed forces).
    pub fn cy(&self) -> Range<usize> {
        let b = self.base_len();
        if self.directed() { b..b } else { b + self.forces()..b + 2 * self.forces() }
    }
    /// Dirac and directed forces: location parameters β \[rad\].
    pub fn beta(&self) -> Range<usize> {
        let (b, n) = (self.base_len(), self.forces());
        if self.directed() { b + n..b + 2 * n } else { b + 2 * n..b + 3 * n }
    }
    /// Directed forces: the signed magnitudes a along the known direction \[N\] (empty
    /// otherwise).
    pub fn magnitude(&self) -> Range<usize> {
        let b = self.base_len();
        if self.directed() { b..b + self.forces() } else { b..b }
    }
    /// Whether the point forces are directed ([`ModelKind::Directed`]).
    pub fn directed(&self) -> bool {
        matches!(self.model, ModelKind::Directed { .. })
    }
    /// The columns of point force k's components: (c_x, Some(c_y)), or (a, None) for a
    /// directed force.
    pub fn component_columns(&self, k: usize) -> (usize, Option<usize>) {
        if self.directed() {
            (self.magnitude().start + k, None)
        } else {
            (self.cx().start + k, Some(self.cy().start + k))
        }
    }
    /// Point force k's components in `g`: (c_x, c_y), or (a, 0) for a directed force.
    pub fn components(&self, g: &nalgebra::DVector<f64>, k: usize) -> (f64, f64) {
        let (first, second) = self.component_columns(k);
        (g[first], second.map_or(0.0, |j| g[j]))
    }
    /// Fourier: the constant and sine coefficients a (2N + 2) [N/m].
    pub fn a(&self) -> Range<usize> {
        let (n, b) = (self.order(), self.base_len());
        b..b + 2 * n + 2
    }
    /// Fourier: the cosine coefficients b (2N) [N/m].
    pub fn b(&self) -> Range<usize> {
        let (n, b) = (self.order(), self.base_len());
        b + 2 * n + 2..b + 4 * n + 2
    }
    /// Fourier order (0 for the Dirac model).
    pub fn order(&self) -> usize {
        match self.model {
            ModelKind::Fourier { order } => order,
            ModelKind::Dirac { .. } | ModelKind::Directed { .. } => 0,
        }
    }
    /// Offsets that are free (all but the first, the slide gauge).
    pub fn free_alpha(&self) -> Range<usize> {
        1..self.points
    }
    /// Copy the tension scale φ of `from` (a fit of another model, its globals `from_g`) into
    /// `g` when both fit it: a refit starts from the scale found (κ = 1 otherwise).
    pub fn carry_tension(&self, from: &ParamLayout, from_g: &DVector<f64>, g: &mut DVector<f64>) {
        if let (Some(j), Some(k)) = (self.tension_scale(), from.tension_scale()) {
            g[j] = from_g[k];
        }
    }
    /// Per point, whether its offset is free ([`ParamLayout::free_alpha`]).
    pub fn free_offsets(&self) -> Vec<bool> {
        (0..self.points).map(|i| self.free_alpha().contains(&i)).collect()
    }
}

/// The most global unknowns a fit of `points` observed points may have: 90% of its 2 N_p normal
/// residual components (the tangential ones go to the offsets α_i), so that at least a tenth
/// remain degrees of freedom. Beyond 2 N_p the fit is not a least-squares problem at all; the
/// margin keeps the penalised high orders of the order study (N = 40 on 98 points) possible.
pub fn max_globals(points: usize) -> usize {
    (2 * points * 9) / 10
}

/// The highest Fourier order whose 4N + 2 coefficients, with `base_len` base parameters, stay
/// within [`max_globals`] (0 when even N = 1 does not).
pub fn max_fourier_order(points: usize, base_len: usize) -> usize {
    max_globals(points).saturating_sub(base_len + 2) / 4
}

/// The most point forces (`per_force` unknowns each: 3, or 2 along a known direction) within
/// [`max_globals`].
pub fn max_forces(points: usize, base_len: usize, per_force: usize) -> usize {
    max_globals(points).saturating_sub(base_len) / per_force.max(1)
}

/// σ(β) on [s_lo, L] and dσ/dβ (paper §II-C2 with a keep-out s_lo near the clamp).
pub fn sigma_of_beta(beta: f64, s_lo: f64, length_m: f64) -> (f64, f64) {
    let half = 0.5 * (length_m - s_lo);
    (s_lo + half * (1.0 + beta.sin()), half * beta.cos())
}

/// The β that gives σ (clamped into range).
pub fn beta_of_sigma(sigma: f64, s_lo: f64, length_m: f64) -> f64 {
    let half = 0.5 * (length_m - s_lo);
    ((sigma - s_lo) / half - 1.0).clamp(-1.0, 1.0).asin()
}

/// s_i = s_i* + (h/2) sin α_i clamped to [0, L], and ds_i/dα_i (zero only strictly outside,
/// so a point sitting exactly on an end, like the last one at α = 0, can still move inwards).
pub fn s_of_alpha(nominal: f64, alpha: f64, h: f64, length_m: f64) -> (f64, f64) {
    crate::least_squares::offset_s(nominal, alpha, h, (0.0, length_m))
}

/// The α nearest to `alpha` whose s_i lies in [0, L] (a step that pushes a point past an end
/// is projected back onto it, keeping its derivative alive).
pub fn clamp_alpha(nominal: f64, alpha: f64, h: f64, length_m: f64) -> f64 {
    let s = nominal + 0.5 * h * alpha.sin();
    if s > length_m {
        ((length_m - nominal) / (0.5 * h)).clamp(-1.0, 1.0).asin()
    } else if s < 0.0 {
        ((0.0 - nominal) / (0.5 * h)).clamp(-1.0, 1.0).asin()
    } else {
        alpha
    }
}
