//! Two starts of a multi-start at once: the next start runs on the other core beside the
//! current one ([`Beside`]), and is kept only where the starts in turn would have run it the
//! same way.
//!
//! In turn, start k + 1 runs with the best fit after start k as its incumbent (a start that
//! enters the incumbent's basin stops there: [`Incumbent`]). Beside start k, it can only run
//! with the incumbent before start k. The two runs are the same unless one of them stops by
//! its merge test where the other does not, and the merge test is the only way the incumbent
//! enters a start's solve. So start k + 1's iterates are recorded until start k ends
//! ([`Resolution`]), then checked against the new incumbent, which is checked from then on:
//! - start k reached the RSS wanted: in turn, start k + 1 never runs (it is dropped);
//! - the best did not change: the run is the one in turn;
//! - start k became the best: if an iterate enters its basin, in turn the start would have
//!   stopped there, at an RSS above the best's (the merge test requires it), so it changes
//!   nothing; else, if the run stopped in the old basin, it is run again in turn; else it is
//!   the run in turn.
//!
//! The numbers are those of the starts in turn, bit for bit, on any number of threads
//! (tests/parallel.rs). Start k + 1 runs beside only when another thread takes it
//! ([`rayon::join_context`]); else it runs after start k in turn.

use std::sync::{Mutex, PoisonError};

use super::Incumbent;
use crate::ahead::Alone;
use crate::layout::ParamLayout;
use crate::problem::{FitParams, FitProblem};
use crate::solver::Merge;

/// A basin: the parameters and Σ|r_i|² \[m²\] of a converged best fit.
pub(super) struct Basin {
    pub(super) params: FitParams,
    pub(super) rss_m2: f64,
}

/// How start k ended, for start k + 1.
pub(super) enum Resolution {
    /// It reached the RSS wanted: start k + 1 is not run in turn.
    Reached,
    /// The best fit did not change.
    Same,
    /// It became the best: its basin (None when it is not converged, so no incumbent).
    New(Option<Basin>),
}

/// What to do with start k + 1's run beside start k.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Verdict {
    /// Keep it: it is the run in turn.
    Keep,
    /// In turn it would have stopped in the new best's basin: it changes nothing.
    Merged,
    /// Run it again, in turn (it did not run beside, gave up, or stopped in the old basin).
    Again,
}

#[derive(Default)]
struct State {
    resolution: Option<Resolution>,
    /// The iterates (parameters, Σ|r_i|²) merge-tested before the resolution.
    points: Vec<(FitParams, f64)>,
    /// The points were checked against the new basin.
    replayed: bool,
    /// Stopped in the new basin.
    merged_new: bool,
    /// Stopped in the old basin before the resolution.
    merged_old: bool,
    /// Gave up: not wanted, or another estimate started ([`Alone::contended`]).
    abandoned: bool,
}

/// Start k + 1 run beside start k: its merge hook.
pub(super) struct Beside<'a> {
    problem: &'a FitProblem,
    layout: &'a ParamLayout,
    /// The incumbent before start k.
    old: Option<Incumbent<'a>>,
    state: Mutex<State>,
}

impl<'a> Beside<'a> {
    pub(super) fn new(problem: &'a FitProblem, layout: &'a ParamLayout, old: Option<Incumbent<'a>>) -> Self {
        Self { problem, layout, old, state: Mutex::default() }
    }

    fn state(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Start k ended so.
    pub(super) fn resolve(&self, resolution: Resolution) {
        self.state().resolution = Some(resolution);
    }

    /// Whether start k + 1 is no longer wanted (start k reached the RSS wanted).
    pub(super) fn unwanted(&self) -> bool {
        matches!(self.state().resolution, Some(Resolution::Reached))
    }

    fn in_old(&self, params: &FitParams, rss_m2: f64) -> bool {
        self.old.as_ref().is_some_and(|i| i.merged(params, rss_m2))
    }

    fn in_new(&self, basin: Option<&Basin>, params: &FitParams, rss_m2: f64) -> bool {
        basin.is_some_and(|b| {
            let i = Incumbent { problem: self.problem, layout: self.layout, params: &b.params, rss_m2: b.rss_m2 };
            i.merged(params, rss_m2)
        })
    }

    /// The verdict on the run, after start k ended (`ran`: whether it ran beside at all).
    pub(super) fn verdict(&self, ran: bool) -> Verdict {
        let st = self.state();
        if !ran || st.abandoned {
            return Verdict::Again;
        }
        match &st.resolution {
            Some(Resolution::Same) => Verdict::Keep,
            Some(Resolution::New(basin)) => {
                if st.merged_new || (!st.replayed && st.points.iter().any(|(p, r)| self.in_new(basin.as_ref(), p, *r)))
                {
                    Verdict::Merged
                } else if st.merged_old {
                    Verdict::Again
                } else {
                    Verdict::Keep
                }
            }
            Some(Resolution::Reached) | None => Verdict::Again,
        }
    }
}

impl Merge for Beside<'_> {
    fn merged(&self, params: &FitParams, rss_m2: f64) -> bool {
        let mut st = self.state();
        if Alone::contended() {
            st.abandoned = true;
            return true;
        }
        let st = &mut *st;
        match &st.resolution {
            None => {
                st.points.push((params.clone(), rss_m2));
                st.merged_old = self.in_old(params, rss_m2);
                st.merged_old
            }
            Some(Resolution::Reached) => {
                st.abandoned = true;
                true
            }
            Some(Resolution::Same) => self.in_old(params, rss_m2),
            Some(Resolution::New(basin)) => {
                let basin = basin.as_ref();
                if !st.replayed {
                    st.replayed = true;
                    st.merged_new = st.points.iter().any(|(p, r)| self.in_new(basin, p, *r));
                }
                st.merged_new = st.merged_new || self.in_new(basin, params, rss_m2);
                st.merged_new
            }
        }
    }
}
