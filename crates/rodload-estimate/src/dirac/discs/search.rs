//! The discrete search for the discs of k forces given the fit of k − 1 ([`search`]), and the
//! brute force over all sets of discs that tests check it against ([`brute_force`]).
//!
//! ```text
//! greedy:     the k − 1 forces held at their discs D, a new force at every free disc d:
//!             D ← D ∪ {argmin_d RSS(D ∪ {d})}
//! re-choice:  for each force i in turn: refit without it (the others at their discs), then
//!             add it back at every disc the others leave free, as in the greedy step;
//!             move it to argmin_d RSS if that lowers the RSS; sweep until a whole sweep moves
//!             no force (a fixed point: no single force has a better disc given the others),
//!             at most MAX_SWEEPS sweeps
//! ```
//! Each RSS is a nonlinear fit of the components, the registration and the offsets (the
//! locations held: [`fit_held`]); an added force starts from zero and the others from the fit
//! it extends (a force moved with its old components starts far off when it trades against
//! another). Two forces never share a disc (they would be one force). The RSS of every disc for
//! every force at the fixed point is kept: how sure the choice is.

use super::fit::{HeldFit, fit_held, unloaded};
use crate::error::EstimateError;
use crate::problem::FitProblem;
use crate::solver::LmOptions;

/// Most re-choice sweeps of [`search`]. A sweep that moves no force ends the search; each move
/// lowers the RSS, so the search cannot cycle, and the bound only caps the cost.
pub const MAX_SWEEPS: usize = 8;

/// A move must lower the RSS by more than this fraction of it (rounding and the fits'
/// tolerance, not a better disc).
const MOVE_GAIN: f64 = 1e-6;

/// The outcome of [`search`]: the fit, and per force (layout order) the RSS \[m²\] and that
/// force's magnitude with it at each candidate disc and the others held (None: a disc another
/// force holds, or a fit that failed).
#[derive(Debug, Clone)]
pub struct Searched {
    /// The best fit found.
    pub fit: HeldFit,
    /// `rss_m2[i][d]`: force i at candidate d.
    pub rss_m2: Vec<Vec<Option<f64>>>,
    /// `magnitude_n[i][d]`: |c| of force i at candidate d \[N\].
    pub magnitude_n: Vec<Vec<Option<f64>>>,
    /// Held fits run.
    pub fits: usize,
    /// Re-choice sweeps run.
    pub sweeps: usize,
}

/// The discs of one force more than `from` (greedy, then coordinate re-choice to a fixed
/// point; module docs), among the candidates `cands` \[m\]. Err when no disc is free or no fit
/// of one more force succeeded.
pub fn search(
    problem: &FitProblem,
    cands: &[f64],
    from: &HeldFit,
    opts: &LmOptions,
) -> Result<Searched, EstimateError> {
    let k = from.discs.len() + 1;
    let mut fits = 0;
    let (best, new_row) = add_one(problem, cands, from, opts, &mut fits)?;
    let mut best = best.ok_or(EstimateError::NoStart { forces: k })?;
    let mut rows = vec![vec![None; cands.len()]; k];
    rows[k - 1] = new_row;
    let mut sweeps = 0;
    // The first sweep skips the new force: its row is the greedy step's, against the same others.
    let mut skip = Some(k - 1);
    while k > 1 && sweeps < MAX_SWEEPS {
        sweeps += 1;
        let mut moved = false;
        let mut i = 0;
        while i < k {
            if Some(i) == skip {
                i += 1;
                continue;
            }
            let (better, row) = rechoose(problem, cands, &best, i, opts, &mut fits)?;
            match better.filter(|b| b.rss_m2() < best.rss_m2() * (1.0 - MOVE_GAIN)) {
                // Force i moved (it is now the last): the rows are recomputed by the next sweep.
                Some(b) => {
                    best = b;
                    moved = true;
                }
                None => rows[i] = row,
            }
            i += 1;
        }
        skip = None;
        if !moved {
            break;
        }
    }
    // The RSS and magnitude at each force's own disc are the fit's.
    let own = best.components();
    for (i, &d) in best.discs.iter().enumerate() {
        rows[i][d] = Some((best.rss_m2(), own[i].0.hypot(own[i].1)));
    }
    let column = |pick: fn(&(f64, f64)) -> f64| -> Vec<Vec<Option<f64>>> {
        rows.iter().map(|row| row.iter().map(|x| x.as_ref().map(pick)).collect()).collect()
    };
    Ok(Searched { rss_m2: column(|x| x.0), magnitude_n: column(|x| x.1), fit: best, fits, sweeps })
}

/// Force `i` of `at` re-chosen: `at` refitted without it, then the force added back at every
/// disc the others leave free but its own ([`add_one`]). The best such fit, in `at`'s order
/// of forces but force i last, and each disc's RSS and the force's magnitude there.
fn rechoose(
    problem: &FitProblem,
    cands: &[f64],
    at: &HeldFit,
    i: usize,
    opts: &LmOptions,
    fits: &mut usize,
) -> Result<(Option<HeldFit>, Row), EstimateError> {
    let mut discs = at.discs.clone();
    let own = discs.remove(i);
    let mut components = at.components();
    components.remove(i);
    *fits += 1;
    let without = match fit_held(problem, cands, &discs, (at, &components), opts) {
        Ok(f) => f,
        Err(EstimateError::Solve(_)) => return Ok((None, vec![None; cands.len()])),
        Err(e) => return Err(e),
    };
    let mut excluded = without.clone();
    excluded.discs.push(own);
    let (best, row) = add_among(problem, cands, &without, &excluded.discs, opts, fits)?;
    Ok((best, row))
}

/// Per candidate disc, (RSS \[m²\], the added force's |c| \[N\]) of the fit with the force there.
type Row = Vec<Option<(f64, f64)>>;

/// A new force at every disc `from` leaves free: the best fit (None if every fit failed) and
/// each disc's RSS and magnitude.
fn add_one(
    problem: &FitProblem,
    cands: &[f64],
    from: &HeldFit,
    opts: &LmOptions,
    fits: &mut usize,
) -> Result<(Option<HeldFit>, Row), EstimateError> {
    add_among(problem, cands, from, &from.discs, opts, fits)
}

/// A new force added to `from` at every disc not in `taken`, from zero (the others from
/// `from`'s components): the best fit and each disc's RSS and the new force's magnitude.
fn add_among(
    problem: &FitProblem,
    cands: &[f64],
    from: &HeldFit,
    taken: &[usize],
    opts: &LmOptions,
    fits: &mut usize,
) -> Result<(Option<HeldFit>, Row), EstimateError> {
    let mut row = vec![None; cands.len()];
    let mut best: Option<HeldFit> = None;
    let components = from.components();
    // Two forces at one disc are one force.
    for d in (0..cands.len()).filter(|d| !taken.contains(d)) {
        let mut discs = from.discs.clone();
        discs.push(d);
        *fits += 1;
        let fit = match fit_held(problem, cands, &discs, (from, &components), opts) {
            Ok(f) => f,
            Err(EstimateError::Solve(_)) => continue,
            Err(e) => return Err(e),
        };
        let added = fit.components().last().map_or(0.0, |c| c.0.hypot(c.1));
        row[d] = Some((fit.rss_m2(), added));
        if best.as_ref().is_none_or(|b| fit.rss_m2() < b.rss_m2()) {
            best = Some(fit);
        }
    }
    Ok((best, row))
}

/// The reference for tests: every set of `k` distinct candidate discs fitted from the unloaded
/// fit (zero components), the least RSS kept. C(D, k) fits: for small cases only.
pub fn brute_force(problem: &FitProblem, cands: &[f64], k: usize, opts: &LmOptions) -> Result<HeldFit, EstimateError> {
    if k == 0 || k > cands.len() {
        return Err(EstimateError::NoStart { forces: k });
    }
    let start = unloaded(problem, opts)?;
    let mut best: Option<HeldFit> = None;
    let mut set: Vec<usize> = (0..k).collect();
    loop {
        if let Ok(fit) = fit_held(problem, cands, &set, (&start, &[]), opts)
            && best.as_ref().is_none_or(|b| fit.rss_m2() < b.rss_m2())
        {
            best = Some(fit);
        }
        // The next k-subset in lexicographic order.
        let Some(j) = (0..k).rev().find(|&j| set[j] < cands.len() - k + j) else { break };
        set[j] += 1;
        for m in j + 1..k {
            set[m] = set[m - 1] + 1;
        }
    }
    best.ok_or(EstimateError::NoStart { forces: k })
}
