//! The tension scale κ of `--fit-tension` (T13 of docs/tendons.md): its value, its 1-σ and its
//! correlations with the estimated point forces and the base force, by first-order propagation
//! of the globals' covariance C (the fit's unknown is φ = ln κ):
//!
//! ```text
//! σ_κ = κ σ_φ,   corr(κ, q) = e_φᵀ C ∇q / (C_φφ ∇qᵀ C ∇q)^½     (∇q: the load quantity's gradient)
//! ```
//! σ_φ is the loads' σ (the sandwich under correlated residuals, σ̂ or the known noise); the
//! correlations are those of the white covariance C (a ratio: the noise level cancels).

use nalgebra::DVector;
use serde::Serialize;

use super::FitUncertainty;
use crate::layout::{self, ParamLayout};
use crate::problem::{Evaluation, FitParams, FitProblem};

/// κ's correlations with one point force (the loads in the order they are listed, by arc length).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LoadCorrelation {
    /// The force's arc length \[m\] (which load this is).
    pub s_m: f64,
    /// With its location σ.
    pub location: f64,
    /// With its magnitude |c|.
    pub magnitude: f64,
    /// With its local x component c_x (a directed force: its signed magnitude a).
    pub local_x: f64,
    /// With its local y component c_y (None for a directed force, which has one component).
    pub local_y: Option<f64>,
}

/// The fitted tension scale and its uncertainty.
#[derive(Debug, Clone, PartialEq)]
pub struct TensionScale {
    /// κ = e^φ: the fitted tensions are κ times the command (the file's `tension_n`).
    pub value: f64,
    /// 1-σ of κ (None where the fit has no uncertainty).
    pub sd: Option<f64>,
    /// Correlation with the base force |n(0)| (None where not computed).
    pub base_force: Option<f64>,
    /// Correlations with the point forces, by arc length (empty for the Fourier model).
    pub loads: Vec<LoadCorrelation>,
}

/// The tension scale of a fit with `layout` at `params` (None unless the layout fits it), with
/// the correlations of its uncertainty `unc` (point forces: the loads too).
pub fn tension_scale(
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &FitParams,
    ev: &Evaluation,
    unc: Option<&FitUncertainty>,
) -> Option<TensionScale> {
    let j = layout.tension_scale()?;
    let g = &params.globals;
    let value = g[j].exp();
    let Some(u) = unc else { return Some(TensionScale { value, sd: None, base_force: None, loads: Vec::new() }) };
    let c = &u.conditioning.covariance;
    let corr = |q: &DVector<f64>| {
        let cq = c * q;
        let d = c[(j, j)] * q.dot(&cq);
        if d > 0.0 { cq[j] / d.sqrt() } else { f64::NAN }
    };
    let unit = |k: usize| super::report::unit(g.len(), k);
    let l = problem.rod.length_m;
    let mut loads: Vec<LoadCorrelation> = (0..layout.forces())
        .map(|k| {
            let ((jx, jy), jb) = (layout.component_columns(k), layout.beta().start + k);
            let (s_m, dsig) = layout::sigma_of_beta(g[jb], problem.keep_out_m, l);
            LoadCorrelation {
                s_m,
                location: corr(&(unit(jb) * dsig)),
                magnitude: corr(&super::report::magnitude_gradient(layout, g, k)),
                local_x: corr(&unit(jx)),
                local_y: jy.map(|j| corr(&unit(j))),
            }
        })
        .collect();
    loads.sort_by(|a, b| a.s_m.total_cmp(&b.s_m));
    let base_force = super::report::resultant_gradient(ev).map(|(_, q)| corr(&q));
    Some(TensionScale { value, sd: u.tension_scale_sd.map(|s| value * s), base_force, loads })
}
