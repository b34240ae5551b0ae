//! Work started ahead on another core ([`Ahead`]): a pure computation that a later step may
//! need, run speculatively while the current step runs, and either taken when needed or
//! cancelled when not.
//!
//! The result never depends on the timing: the consumer either receives the value the
//! computation returned uncancelled or, when it has not started yet, runs the same
//! computation itself. A cancelled run is discarded; it is cancelled only once it is known
//! not to be wanted. So a run on one thread, on two, or with the pool busy gives the same
//! numbers, bit for bit.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Condvar, Mutex, PoisonError};

/// Estimates running in this process ([`Alone`]).
static RUNNING: AtomicUsize = AtomicUsize::new(0);

/// Held while an estimate runs. Work runs ahead only in an estimate that started alone (and on
/// a pool of more than one thread), so that it takes a core nobody else wants; it gives up
/// once another estimate starts ([`Alone::contended`]): concurrent estimates (a sweep, Python
/// threads, a caller's threads) then each keep one core. This decides scheduling only, never
/// the numbers.
pub struct Alone {
    /// Whether this estimate may run work ahead.
    pub alone: bool,
}

impl Alone {
    /// Count this estimate in.
    pub fn enter() -> Self {
        let before = RUNNING.fetch_add(1, Ordering::AcqRel);
        Self { alone: before == 0 && rayon::current_num_threads() > 1 }
    }

    /// Whether another estimate is running too.
    pub fn contended() -> bool {
        RUNNING.load(Ordering::Acquire) > 1
    }
}

impl Drop for Alone {
    fn drop(&mut self) {
        RUNNING.fetch_sub(1, Ordering::AcqRel);
    }
}

/// A computation that may run ahead (see the module documentation). Spawn [`Ahead::run`] on a
/// [`rayon::Scope`]; later call [`Ahead::take`] when it is wanted or [`Ahead::cancel`] as
/// soon as it is known not to be (idempotent, and a no-op once taken). Always cancel before
/// the scope ends, so that a run no longer wanted stops at its next check instead of holding
/// the scope.
pub struct Ahead<T> {
    state: Mutex<State<T>>,
    done: Condvar,
    cancelled: AtomicBool,
}

enum State<T> {
    /// Not started: whoever claims it first runs it.
    Pending,
    /// Running on another thread.
    Running,
    /// Finished uncancelled, not yet taken.
    Done(T),
    /// Taken, or cancelled before it started.
    Closed,
    /// Ran but gave up or was cancelled: whoever takes it computes it.
    Abandoned,
}

impl<T> Default for Ahead<T> {
    fn default() -> Self {
        Self { state: Mutex::new(State::Pending), done: Condvar::new(), cancelled: AtomicBool::new(false) }
    }
}

impl<T> Ahead<T> {
    /// Run `work` ahead, unless it was already claimed (taken inline or cancelled). `work`
    /// receives the cancellation flag, to check at its natural steps: once set, its result is
    /// discarded, so it may return anything. It returns None when it gave up by itself; the
    /// value is then computed where it is taken.
    pub fn run(&self, work: impl FnOnce(&AtomicBool) -> Option<T>) {
        {
            let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
            if !matches!(*s, State::Pending) {
                return;
            }
            *s = State::Running;
        }
        let value = work(&self.cancelled);
        let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        *s = match value {
            _ if self.cancelled.load(Ordering::Acquire) => State::Closed,
            Some(v) => State::Done(v),
            None => State::Abandoned,
        };
        self.done.notify_all();
    }

    /// The result: the run ahead's if it finished, waiting for it while it runs on another
    /// thread; else (not started, or given up) `work` run here, never cancelled. None if
    /// already taken or cancelled (the caller then computes the value itself).
    pub fn take(&self, work: impl FnOnce(&AtomicBool) -> T) -> Option<T> {
        let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        loop {
            match std::mem::replace(&mut *s, State::Closed) {
                State::Pending | State::Abandoned => {
                    drop(s);
                    return Some(work(&AtomicBool::new(false)));
                }
                State::Running => {
                    *s = State::Running;
                    s = self.done.wait(s).unwrap_or_else(PoisonError::into_inner);
                }
                State::Done(value) => return Some(value),
                State::Closed => return None,
            }
        }
    }

    /// Not wanted: a run not yet started never starts, a running one is told to stop, a
    /// finished one is dropped. A no-op once taken.
    pub fn cancel(&self) {
        let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        match *s {
            State::Pending | State::Done(_) | State::Abandoned => *s = State::Closed,
            State::Running => self.cancelled.store(true, Ordering::Release),
            State::Closed => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn taken_before_it_starts_it_runs_inline_and_never_again() {
        let a = Ahead::default();
        assert_eq!(a.take(|_| 7), Some(7));
        let mut ran = false;
        a.run(|_| {
            ran = true;
            Some(9)
        });
        assert!(!ran);
        assert_eq!(a.take(|_| 8), None);
    }

    #[test]
    fn a_run_on_another_thread_is_waited_for_and_its_value_taken() {
        let a = Ahead::default();
        let got = rayon::scope(|s| {
            s.spawn(|_| {
                a.run(|_| {
                    std::thread::sleep(std::time::Duration::from_millis(20));
                    Some(41)
                })
            });
            // Whichever thread runs it, the value is the computation's.
            a.take(|_| 41)
        });
        assert_eq!(got, Some(41));
    }

    #[test]
    fn a_run_that_gives_up_is_computed_where_it_is_taken() {
        let a = Ahead::default();
        a.run(|_| None);
        assert_eq!(a.take(|_| 5), Some(5));
    }

    #[test]
    fn a_cancelled_run_stops_at_its_check_and_is_discarded() {
        let a = Ahead::<u32>::default();
        let started = AtomicBool::new(false);
        rayon::scope(|s| {
            s.spawn(|_| {
                a.run(|cancel| {
                    started.store(true, Ordering::Release);
                    while !cancel.load(Ordering::Acquire) {
                        std::thread::yield_now();
                    }
                    Some(1)
                })
            });
            // Cancel while it runs (if it started on another thread) or before it starts.
            while rayon::current_num_threads() > 1 && !started.load(Ordering::Acquire) {
                std::thread::yield_now();
            }
            a.cancel();
        });
        assert_eq!(a.take(|_| 2), None);
    }
}
