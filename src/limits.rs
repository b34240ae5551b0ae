//! Budget guards: sizes past which a run would take hours or exhaust memory, refused up front
//! with the limit and its reason, before any work starts.
//!
//! Each limit is set by what it costs, measured on the paper's Table I test 1 (98 points,
//! one load; release build, one core of a 2-core VM, 2026-12-18):
//!
//! ```text
//! limit               value      reason
//! MAX_POINT_FORCES    16         time: a fixed-N sliding-Dirac fit costs about N⁴
//!                                (N = 1: 0.02 s, 4: 1 s, 8: 15 s, so 16: about 4 min)
//! MAX_STEPS           100 000    time: RK4 cost is linear in the steps (10 000 steps: 0.4 s
//!                                for one force), and 100 steps already put the model error
//!                                far below any camera's noise
//! MAX_POINTS          20 000     memory: the Jacobian has 3 rows per point and up to
//!                                4·64 + 2 + 6 columns (Fourier order 64), 8 bytes each:
//!                                20 000 points → 127 MB
//! MAX_SEEDS           100 000    time: a seed is one simulation and two fits per scenario
//!                                (0.1–1 s), so 100 000 seeds of one scenario are hours
//! MAX_SWEEP_ITEMS     1 000 000  memory and time: the sweep keys every item in memory
//!                                (~100 B) and writes a ~300 B row per item; 10⁶ items at
//!                                0.1 s are a day on one core
//! MAX_JOBS            256        memory: every worker thread holds a fit's workspace, and
//!                                threads beyond the core count add nothing
//! MAX_OUTPUT_POINTS   100 000    memory and disk: shape.csv has 14 columns of ~20 bytes per
//!                                row (100 000 rows: 28 MB); 401 rows resolve any shape
//! MAX_SEGMENTS        200        time: the rapier chain's multibody mass matrix is O(N³) per
//!                                step (40 segments: 3.3 ms a step, 80: 26 ms, 160: 190 ms;
//!                                Table I test 1 settles in about 250 steps: 0.8 s, 6 s, 50 s)
//! MAX_ENGINE_STEPS    100 000    time: rapier's `max_steps` and `press_steps` (100 000 steps
//!                                of the default 40-segment chain: 5.5 min)
//! MAX_COORDINATE_M    1 000 m    numbers: base positions and peg centres farther than 1 km
//!                                from the origin are a units mistake (keys are in metres),
//!                                and at 1e308 m the shape overflows to infinity
//! ```
//!
//! `[solver] steps` (the truth's RK4 steps) shares `MAX_STEPS` with `--steps`.
//!
//! The Fourier order has its own limit, [`crate::rod::loads::MAX_FOURIER_ORDER`] (the size of
//! the fixed basis arrays of the rod equations).

/// Most point forces of a sliding-Dirac fit (`--terms`, `--max-terms`, sweep `max_forces`).
pub const MAX_POINT_FORCES: usize = 16;
/// Most RK4 steps of the fit's forward model (`--steps`).
pub const MAX_STEPS: usize = 100_000;
/// Most observed points (rows of a points CSV, `[observation] points`, sweep `points`); it lives
/// with the estimator, which refuses larger point sets itself.
pub use crate::estimate::MAX_POINTS;
/// Most noise draws (`run --seeds`, `sweep --seeds`).
pub const MAX_SEEDS: u64 = 100_000;
/// Most work items (scenarios × cells × seeds) of one sweep.
pub const MAX_SWEEP_ITEMS: usize = 1_000_000;
/// Most worker threads (`sweep --jobs`).
pub const MAX_JOBS: usize = 256;

/// Most rows of shape.csv (`[solver] output_points`).
pub const MAX_OUTPUT_POINTS: usize = 100_000;
/// Most rigid segments of the rapier chain (`[engine] segments`, sweep `segments`).
pub const MAX_SEGMENTS: usize = 200;
/// Most time steps of the rapier engine (`[engine] max_steps`, `press_steps`).
pub const MAX_ENGINE_STEPS: usize = 100_000;
/// Largest distance of a base position or a peg centre from the origin \[m\].
pub const MAX_COORDINATE_M: f64 = 1e3;

/// Why a size is refused: the flag, the value, the limit and its reason.
fn refuse(flag: &str, value: impl std::fmt::Display, limit: impl std::fmt::Display, reason: &str) -> anyhow::Error {
    anyhow::anyhow!("`{flag}` = {value} exceeds the limit of {limit}: {reason}")
}

/// The point-force count of a sliding-Dirac fit.
pub fn check_point_forces(flag: &str, n: usize) -> anyhow::Result<()> {
    if n > MAX_POINT_FORCES {
        return Err(refuse(
            flag,
            n,
            MAX_POINT_FORCES,
            "a fit's cost grows as about N⁴ (8 forces take 15 s, 16 about 4 min); the paper's cases have at most 3 loads",
        ));
    }
    Ok(())
}

/// The Fourier order.
pub fn check_fourier_order(flag: &str, n: usize) -> anyhow::Result<()> {
    let max = crate::rod::loads::MAX_FOURIER_ORDER;
    if n == 0 || n > max {
        return Err(anyhow::anyhow!(
            "`{flag}` = {n} is outside 1..={max}: the Fourier order is limited to {max} (the size of the rod \
             equations' basis arrays); the paper uses 21"
        ));
    }
    Ok(())
}

/// The RK4 steps of the forward model.
pub fn check_steps(flag: &str, n: usize) -> anyhow::Result<()> {
    if n > MAX_STEPS {
        return Err(refuse(
            flag,
            n,
            MAX_STEPS,
            "the fit's time is linear in the steps (10 000 steps: 0.4 s for one force), and the default `auto` \
             already keeps the model error within 1 % of the noise",
        ));
    }
    Ok(())
}

/// The number of observed points ([`crate::estimate::check_points`]).
pub fn check_points(what: &str, n: usize) -> anyhow::Result<()> {
    crate::estimate::check_points(what, n).map_err(anyhow::Error::from)
}

/// The number of noise draws.
pub fn check_seeds(flag: &str, n: u64) -> anyhow::Result<()> {
    if n > MAX_SEEDS {
        return Err(refuse(
            flag,
            n,
            MAX_SEEDS,
            "each seed is a simulation and a fit per scenario (0.1–1 s), so this would run for days",
        ));
    }
    Ok(())
}

/// The work items of a sweep: `scenarios × cells × seeds`, without overflow.
pub fn check_sweep_items(scenarios: usize, cells: usize, seeds: u64) -> anyhow::Result<usize> {
    let items = (scenarios as u128) * (cells as u128) * u128::from(seeds);
    if items > MAX_SWEEP_ITEMS as u128 {
        return Err(anyhow::anyhow!(
            "the sweep has {scenarios} scenarios × {cells} cells × {seeds} seeds = {items} work items, over the limit \
             of {MAX_SWEEP_ITEMS}: each item keeps a key in memory and a row in rows.csv, and at 0.1 s an item 10⁶ \
             items are a day on one core; split the grid or use fewer seeds"
        ));
    }
    Ok(items as usize)
}

/// The worker threads of a sweep.
pub fn check_jobs(flag: &str, n: usize) -> anyhow::Result<()> {
    if n > MAX_JOBS {
        return Err(refuse(
            flag,
            n,
            MAX_JOBS,
            "each worker holds a fit's workspace, and threads beyond the core count only add memory",
        ));
    }
    Ok(())
}

/// Observed points within [`MAX_COORDINATE_M`] of the origin: farther ones are a units
/// mistake, and at 1e308 m the fit's squares overflow and a Fourier fit ran past 30 s.
pub fn check_coordinates(what: &str, points_m: &[nalgebra::Vector3<f64>]) -> anyhow::Result<()> {
    if let Some(p) = points_m.iter().find(|p| p.iter().any(|c| c.abs() > MAX_COORDINATE_M)) {
        return Err(anyhow::anyhow!(
            "{what}: a point at ({:e}, {:e}, {:e}) m lies beyond ±{MAX_COORDINATE_M} m of the origin: coordinates \
             are in metres (a 0.2 m rod clamped at the origin spans at most 0.2 m)",
            p.x,
            p.y,
            p.z
        ));
    }
    Ok(())
}

/// The size flags of `rodload estimate`, checked before anything is read.
pub fn check_estimate(
    fourier: bool,
    terms: Option<usize>,
    max_terms: usize,
    steps: Option<usize>,
) -> anyhow::Result<()> {
    match (fourier, terms) {
        (true, Some(n)) => check_fourier_order("--terms", n)?,
        (false, Some(n)) => check_point_forces("--terms", n)?,
        _ => {}
    }
    if !fourier {
        check_point_forces("--max-terms", max_terms)?;
    }
    steps.map_or(Ok(()), |n| check_steps("--steps", n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_refuse_with_the_limit_stated() {
        let e = check_point_forces("--terms", 200).unwrap_err().to_string();
        assert!(e.contains("--terms") && e.contains("200") && e.contains("16"), "{e}");
        assert!(check_point_forces("--terms", 16).is_ok());
        assert!(check_steps("--steps", 10_000_000).unwrap_err().to_string().contains("100000"));
        assert!(check_sweep_items(usize::MAX, usize::MAX, u64::MAX).is_err());
        assert_eq!(check_sweep_items(26, 40, 10).unwrap(), 10_400);
        assert!(check_fourier_order("--terms", 0).is_err());
        assert!(check_fourier_order("--terms", 65).is_err());
        assert!(check_jobs("--jobs", 100_000).is_err());
        assert!(check_seeds("--seeds", u64::MAX).is_err());
        assert!(check_points("points", 1_000_000_000).is_err());
    }
}
