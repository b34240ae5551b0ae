//! The starts of the removal refits of [`super::sequential_test`]: a fit with forces left out,
//! and near-coincident opposing pairs merged.

use super::super::{DiracFit, ForceGuess, guess_of};
use crate::problem::FitProblem;

/// Starts for `fit.forces.len() − removed` forces: `fit` with each choice of `removed` (1 or 2)
/// of its forces left out, and (one removed) each near-coincident opposing pair merged.
///
/// A pair of opposing forces within [`PAIR_SPAN`] × L of each other, each many times their
/// sum, is how a fit short of one load's true location makes up for it: their couple moves
/// the net force (`fig5_three_loads`: 2.9 N and 3.1 N at 211 and 219 mm for 0.5 N at
/// 240 mm). Merged, the pair starts as its net force at the point where it has the pair's
/// moment about the clamp (σ* = Σ c_k σ_k / Σ c_k, kept within [`PAIR_SPAN`] × L of the pair and
/// within [keep-out, L]), from which the fit with one force fewer finds that location.
pub(super) fn removal_starts(problem: &FitProblem, fit: &DiracFit, removed: usize) -> Vec<Vec<ForceGuess>> {
    let all: Vec<ForceGuess> = fit.forces.iter().map(|f| guess_of(problem, f)).collect();
    let n = all.len();
    let keep = |skip: &[usize]| all.iter().enumerate().filter(|(i, _)| !skip.contains(i)).map(|(_, f)| *f).collect();
    match removed {
        1 => {
            let mut starts: Vec<Vec<ForceGuess>> = (0..n).map(|i| keep(&[i])).collect();
            let l = problem.rod.length_m;
            for i in 1..n {
                let (a, b) = (all[i - 1], all[i]);
                let (ca, cb) = (nalgebra::Vector2::new(a.1, a.2), nalgebra::Vector2::new(b.1, b.2));
                let net = ca + cb;
                if b.0 - a.0 > PAIR_SPAN * l || ca.dot(&cb) >= 0.0 {
                    continue;
                }
                let along = |c: nalgebra::Vector2<f64>| c.dot(&net) / net.norm().max(1e-300);
                let moment = along(ca) * a.0 + along(cb) * b.0;
                let s = if net.norm() > 0.0 { moment / net.norm() } else { 0.5 * (a.0 + b.0) };
                let mut merged: Vec<ForceGuess> = keep(&[i - 1, i]);
                let span = PAIR_SPAN * l;
                let s = s.clamp((a.0 - span).max(problem.keep_out_m), (b.0 + span).min(l));
                merged.push((s, net.x, net.y));
                merged.sort_by(|x, y| x.0.total_cmp(&y.0));
                starts.push(merged);
            }
            starts
        }
        _ => (0..n).flat_map(|i| (i + 1..n).map(move |j| (i, j))).map(|(i, j)| keep(&[i, j])).collect(),
    }
}

/// Two opposing forces closer than this fraction of L are merged into one start of the removal
/// refit ([`removal_starts`]).
pub const PAIR_SPAN: f64 = 0.1;
