//! The multi-start's basin merge: a start of a point-force fit that runs into the basin of the
//! best solution so far stops there ([`Incumbent`], the solver's [`Merge`] hook).

use crate::layout::{self, ParamLayout};
use crate::problem::{FitParams, FitProblem};
use crate::solver::Merge;

/// An earlier solution of the same point-force model, from another start of a multi-start
/// search: a later start whose iterate has every force within [`MERGE_LOCATION`] × L and
/// [`MERGE_MAGNITUDE`] × (|c| + E I/L²) of this solution's (forces paired in arc-length order),
/// at a cost still above its, has entered its basin and stops ([`Termination::Merged`](crate::solver::Termination::Merged)):
/// LM from there ends at this solution, a third of all LM iterations of the sequential
/// procedure on the tuning set (before this rule).
#[derive(Debug, Clone, Copy)]
pub struct Incumbent<'a> {
    /// The problem both fits solve.
    pub problem: &'a FitProblem,
    /// The layout of the model both fits have (the same count of forces).
    pub layout: &'a ParamLayout,
    /// Its parameters.
    pub params: &'a FitParams,
    /// Its Σ|r_i|² \[m²\].
    pub rss_m2: f64,
}

/// Locations within this fraction of L count as the same force ([`Incumbent`]).
pub const MERGE_LOCATION: f64 = 0.005;
/// Force components within this fraction of (|c| + E I/L²) count as the same ([`Incumbent`]).
pub const MERGE_MAGNITUDE: f64 = 0.02;

impl Incumbent<'_> {
    /// The forces (σ \[m\], c_x, c_y \[N\]) of `params`, in arc-length order.
    fn forces(&self, params: &FitParams) -> Vec<(f64, f64, f64)> {
        let (lay, g, l) = (self.layout, &params.globals, self.problem.rod.length_m);
        let mut f: Vec<(f64, f64, f64)> = (0..lay.forces())
            .map(|k| {
                let (s, _) = layout::sigma_of_beta(g[lay.beta().start + k], self.problem.keep_out_m, l);
                let (c1, c2) = lay.components(g, k);
                (s, c1, c2)
            })
            .collect();
        f.sort_by(|a, b| a.0.total_cmp(&b.0));
        f
    }
}

impl Merge for Incumbent<'_> {
    fn merged(&self, params: &FitParams, rss_m2: f64) -> bool {
        if rss_m2 <= self.rss_m2 || self.layout.forces() == 0 || self.params.globals.len() != params.globals.len() {
            return false;
        }
        let (l, scale) = (self.problem.rod.length_m, self.problem.rod.force_scale_n());
        self.forces(params).iter().zip(self.forces(self.params)).all(|(a, b)| {
            let tol = MERGE_MAGNITUDE * (b.1.hypot(b.2) + scale);
            (a.0 - b.0).abs() <= MERGE_LOCATION * l && (a.1 - b.1).abs() <= tol && (a.2 - b.2).abs() <= tol
        })
    }
}
