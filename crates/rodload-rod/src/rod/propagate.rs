//! The tangent integration by step propagators: with RK4 steps, every tangent column goes
//! through one step by the same 12 × 12 matrix, plus the sources of the columns that have one
//! (the Fourier coefficients', the tendons' tension scale's).
//!
//! The tangent columns obey δy' = A(s) δy + S(s), with S nonzero only for the Fourier
//! coefficients (∂n'/∂a = −λ R e_dir φ_b(s), [`RodOde::tangent_derivative_with`], and the
//! tendons' response to it) and the tension scale φ = ln κ (T13); tendons without friction
//! enter A (T6, [`RodOde::stage_tangent`]). RK4 with the stage matrices A_1..A_4 (at the stage
//! states) maps a column over one step h by
//!
//! ```text
//! K_1 = A_1,  K_2 = A_2 (I + h/2 K_1),  K_3 = A_3 (I + h/2 K_2),  K_4 = A_4 (I + h K_3)
//! δy⁺ = M δy + Σ_st g_st φ_b(s_st),     M = I + h/6 (K_1 + 2 K_2 + 2 K_3 + K_4)
//! ```
//! where g_st is the step's response to the unit source b_st (the stage's source per unit φ_b)
//! at stage st alone: with k_r = 0 before stage st, k_st = b_st and the later k_r = A_r (δ + c_r
//! k_{r−1}), g_st = h/6 (k_1 + 2 k_2 + 2 k_3 + k_4). Stages 2 and 3 share s + h/2 and φ there.
//! The tension scale's source has no basis factor: its response is Σ_st g_st. The point loads'
//! columns (and the contacts') have no source between breakpoints; their jumps apply as in
//! the generic integrator. That is the same discrete map as taking every column through the
//! four stages ([`super::integrate`] with [`super::integrate::DynTangent`]), so the
//! derivatives are exactly those of the discrete solution (to rounding), at the cost of nine
//! columns through the stage equations and one 12 × 9 by 9 × k product per step instead of k
//! columns through the stages. The state is integrated with the same operations as there, so
//! the two give the same shape.

use nalgebra::{Const, Dyn, OMatrix};

use super::equations::{INPUT_ROW, RodOde, StageLoads, StageTangent};
use super::integrate::{DynTangent, OdeState, check_outputs, rk4_steps};
use super::state::{self, TDIM, Y};
use crate::error::SolveError;

/// From this many tangent columns on, the step propagator is cheaper than the stage-by-stage
/// integration: the fit's Jacobian of three or more point forces and the candidate scans (about
/// 190 columns). Measured by callgrind over whole estimates (docs/performance.md): 11 and 14
/// columns (one and two forces) cost less stage by stage, 17 (three) less by the propagator.
pub const MIN_COLUMNS: usize = 17;

/// Whether [`integrate`] is worth it for `columns` tangent columns, and applies: the Fourier
/// coefficients have tangent columns, or there are at least [`MIN_COLUMNS`]; and no tendon has
/// friction (its carried tensions, T10, are not in the step matrices).
pub fn applies(ode: &RodOde, columns: usize) -> bool {
    let series = ode.series_columns.is_some() && ode.loads.series().is_some();
    ode.loads.friction_count() == 0 && (series || columns >= MIN_COLUMNS)
}

/// Integrate the state `t.y` and its tangent columns `t.d` from `s0` to `s1` with RK4 steps of
/// at most `max_step_m` between the sorted `outputs` and the loads' breakpoints, calling
/// `observe(i, outputs[i], &y, &d)` at the outputs and applying the jumps with their tangents
/// ([`RodOde::apply_jump_with_tangent`]) at the breakpoints: the steps of
/// [`super::integrate::integrate`] with `Method::Rk4`.
pub fn integrate<F>(
    ode: &RodOde,
    (max_step_m, split): (f64, usize),
    t: &mut DynTangent,
    s0: f64,
    s1: f64,
    outputs: &[f64],
    mut observe: F,
) -> Result<(), SolveError>
where
    F: FnMut(usize, f64, &Y, &OMatrix<f64, Const<TDIM>, Dyn>),
{
    let DynTangent { y, d } = t;
    check_outputs(outputs, s0, s1)?;
    if max_step_m.is_nan() || max_step_m <= 0.0 {
        return Err(SolveError::BadStep { step_m: max_step_m });
    }
    let sources = column_sources(ode, d.ncols());
    let bps = ode.loads.breakpoints();
    let mut ib = bps.partition_point(|&b| b < s0);
    let mut io = 0;
    let mut s = s0;
    // The loads at s, carried over from the last stage of the previous segment; dropped at a
    // jump (as in the generic integrator).
    let mut start: Option<StageLoads> = None;
    loop {
        while io < outputs.len() && outputs[io] <= s {
            observe(io, outputs[io], y, d);
            io += 1;
        }
        while ib < bps.len() && bps[ib] <= s {
            ode.apply_jump_with_tangent(ib, y, d, &mut super::tension::Tensions::default());
            start = None;
            ib += 1;
        }
        if s >= s1 {
            return Ok(());
        }
        let mut target = s1;
        if ib < bps.len() && bps[ib] < target {
            target = bps[ib];
        }
        if io < outputs.len() && outputs[io] < target {
            target = outputs[io];
        }
        if target > s {
            let mid = 0.5 * (s + target);
            let mut p0 = start.take().unwrap_or_else(|| ode.stage_loads(s, mid));
            for (si, end, h) in rk4_steps(s, target, max_step_m, split) {
                p0 = step(ode, y, d, &sources, RkStep { si, end, h, mid }, p0);
            }
            start = Some(p0);
        }
        s = target;
    }
}

/// The 12 × 9 matrices of the step (column c acts on the tangent's row 3 + c: δθ, δn, δm;
/// δp enters nowhere), column-major.
type Cols9 = [[f64; TDIM]; 9];

/// First tangent row that the tangent equations read.
const IN: usize = INPUT_ROW;

/// out = A (I + c K) restricted to the nine inputs: column j is A (e_j + c K[IN.., j]).
#[inline]
fn mul_shifted(a: &Cols9, k: &Cols9, c: f64, out: &mut Cols9) {
    for (j, oj) in out.iter_mut().enumerate() {
        *oj = a[j];
        for (i, ai) in a.iter().enumerate() {
            let f = c * k[j][IN + i];
            for r in 0..TDIM {
                oj[r] += f * ai[r];
            }
        }
    }
}

/// A v (v a full tangent vector; its δp rows do not enter).
#[inline]
fn mul_vec(a: &Cols9, v: &[f64; TDIM]) -> [f64; TDIM] {
    let mut out = [0.0; TDIM];
    for (i, ai) in a.iter().enumerate() {
        let f = v[IN + i];
        for r in 0..TDIM {
            out[r] += f * ai[r];
        }
    }
    out
}

/// The step's response to the unit source `b` at stage `st` (0-based) alone.
#[inline]
fn source_response(a: &[Cols9; 4], h: f64, st: usize, b: &[f64; TDIM]) -> [f64; TDIM] {
    const WEIGHTS: [f64; 4] = [1.0, 2.0, 2.0, 1.0];
    let into = [0.5 * h, 0.5 * h, h];
    let mut k = *b;
    let mut sum = [0.0; TDIM];
    for r in 0..TDIM {
        sum[r] = WEIGHTS[st] * k[r];
    }
    for st_r in st + 1..4 {
        let mut scaled = [0.0; TDIM];
        for r in 0..TDIM {
            scaled[r] = into[st_r - 1] * k[r];
        }
        k = mul_vec(&a[st_r], &scaled);
        for r in 0..TDIM {
            sum[r] += WEIGHTS[st_r] * k[r];
        }
    }
    for x in &mut sum {
        *x *= h / 6.0;
    }
    sum
}

/// The source a tangent column carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Source {
    /// None (the base, the point loads, the contacts).
    None,
    /// The Fourier coefficient (direction, basis function).
    Series(usize, usize),
    /// The tendons' tension scale φ = ln κ (T13).
    Tension,
}

/// The source of each tangent column, and which kinds occur.
struct ColumnSources {
    of: Vec<Source>,
    /// Some column is a Fourier coefficient's.
    series: bool,
    /// Some column is the tension scale's.
    tension: bool,
}

/// The source of each tangent column.
fn column_sources(ode: &RodOde, columns: usize) -> ColumnSources {
    let mut out = vec![Source::None; columns];
    if let (Some(first), Some(series)) = (ode.series_columns, ode.loads.series()) {
        for dir in 0..2 {
            for b in 0..2 * series.order + 1 {
                if let Some(slot) = out.get_mut(first + series.coefficient_index(dir, b)) {
                    *slot = Source::Series(dir, b);
                }
            }
        }
    }
    if let Some(slot) = ode.tension_column.and_then(|j| out.get_mut(j)) {
        *slot = Source::Tension;
    }
    let series = out.iter().any(|s| matches!(s, Source::Series(..)));
    let tension = out.contains(&Source::Tension);
    ColumnSources { of: out, series, tension }
}

/// The sources' responses of one step: `g[dir]` = (g_1, g_2 + g_3, g_4) and the basis at
/// the step's three arc lengths; the tension scale's Σ_st g_st.
struct Sources<'p> {
    g: [[[f64; TDIM]; 3]; 2],
    phi: [&'p [f64]; 3],
    tension: [f64; TDIM],
}

impl Sources<'_> {
    /// The source term of a column.
    #[inline(always)]
    fn of(&self, source: &Source) -> [f64; TDIM] {
        match *source {
            Source::None => [0.0; TDIM],
            Source::Series(dir, b) => {
                let gd = &self.g[dir];
                let (f1, f2, f4) = (self.phi[0][b], self.phi[1][b], self.phi[2][b]);
                let mut out = [0.0; TDIM];
                for r in 0..TDIM {
                    out[r] = gd[0][r] * f1 + gd[1][r] * f2 + gd[2][r] * f4;
                }
                out
            }
            Source::Tension => self.tension,
        }
    }
}

/// d_j ← d_j + N d_j[IN..] + (its source) for every column, two columns at a time,
/// with `f64::mul_add`.
#[inline(always)]
fn update_columns(d: &mut [f64], n: &Cols9, columns: &[Source], src: &Sources) {
    let start = |c: &Source| src.of(c);
    let mut pairs = d.chunks_exact_mut(2 * TDIM);
    let mut cols = columns.chunks_exact(2);
    for (pair, which) in (&mut pairs).zip(&mut cols) {
        let (c0, c1) = pair.split_at_mut(TDIM);
        let (mut a0, mut a1) = (start(&which[0]), start(&which[1]));
        for (i, ni) in n.iter().enumerate() {
            let (x0, x1) = (c0[IN + i], c1[IN + i]);
            for r in 0..TDIM {
                a0[r] = ni[r].mul_add(x0, a0[r]);
                a1[r] = ni[r].mul_add(x1, a1[r]);
            }
        }
        for r in 0..TDIM {
            c0[r] += a0[r];
            c1[r] += a1[r];
        }
    }
    let (last, which) = (pairs.into_remainder(), cols.remainder());
    if let (Some(w), false) = (which.first(), last.is_empty()) {
        let mut a0 = start(w);
        for (i, ni) in n.iter().enumerate() {
            let x0 = last[IN + i];
            for r in 0..TDIM {
                a0[r] = ni[r].mul_add(x0, a0[r]);
            }
        }
        for r in 0..TDIM {
            last[r] += a0[r];
        }
    }
}

/// [`update_columns`] compiled for AVX2 and FMA (the same bits).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn update_columns_fma(d: &mut [f64], n: &Cols9, columns: &[Source], src: &Sources) {
    update_columns(d, n, columns, src);
}

/// Where one RK4 step lies: from `si` to `end` (= si + h, or the segment's end exactly), in a
/// segment with midpoint `mid` (the `s_mid` of [`RodOde::stage_loads`]).
#[derive(Debug, Clone, Copy)]
struct RkStep {
    /// Start \[m\].
    si: f64,
    /// End \[m\].
    end: f64,
    /// Step \[m\].
    h: f64,
    /// Midpoint of the segment \[m\].
    mid: f64,
}

/// The state derivative at one stage and the stage's tangent equations ([`StageTangent`]): one
/// solve of the tendons' stage system (T5) serves both, as in the generic integrator.
#[inline]
fn stage(ode: &RodOde, lf: &super::loads::LineForce, y: &Y, dy: &mut Y) -> StageTangent {
    match lf.tendon_at {
        Some(at) => {
            let (kin, tendons) = ode.derivative_with_tendon_stage(at, lf, y, &[], dy, None);
            ode.stage_tangent(y, &kin, tendons.as_ref())
        }
        None => {
            let kin = ode.derivative_with(lf, y, dy);
            ode.stage_tangent(y, &kin, None)
        }
    }
}

/// One RK4 step of the state and the tangent over `at` (loads `p0` at its start); returns the
/// loads at its end.
#[inline]
fn step(
    ode: &RodOde,
    y: &mut Y,
    d: &mut OMatrix<f64, Const<TDIM>, Dyn>,
    sources: &ColumnSources,
    at: RkStep,
    p0: StageLoads,
) -> StageLoads {
    let RkStep { si, end, h, mid } = at;
    // The state, as RK4 over `OdeState` does it.
    let (mut k1, mut k2, mut k3, mut k4) = (Y::zeros(), Y::zeros(), Y::zeros(), Y::zeros());
    let (mut y2, mut y3, mut y4, mut next) = (Y::zeros(), Y::zeros(), Y::zeros(), Y::zeros());
    let t1 = stage(ode, &p0.line, y, &mut k1);
    let ph = ode.stage_loads(si + 0.5 * h, mid);
    y2.set_lincomb(y, &[(0.5 * h, &k1)]);
    let t2 = stage(ode, &ph.line, &y2, &mut k2);
    y3.set_lincomb(y, &[(0.5 * h, &k2)]);
    let t3 = stage(ode, &ph.line, &y3, &mut k3);
    let p_end = ode.stage_loads(end, mid);
    y4.set_lincomb(y, &[(h, &k3)]);
    let t4 = stage(ode, &p_end.line, &y4, &mut k4);
    next.set_lincomb(y, &[(h / 6.0, &k1), (h / 3.0, &k2), (h / 3.0, &k3), (h / 6.0, &k4)]);
    // The propagator's M − I and the source responses.
    let stages = [&t1, &t2, &t3, &t4];
    let a = [t1.a, t2.a, t3.a, t4.a];
    let mut k = [[[0.0; TDIM]; 9]; 4];
    k[0] = a[0];
    for (st, c) in [(1, 0.5 * h), (2, 0.5 * h), (3, h)] {
        let (done, rest) = k.split_at_mut(st);
        mul_shifted(&a[st], &done[st - 1], c, &mut rest[0]);
    }
    let mut n = [[0.0; TDIM]; 9];
    for (j, nj) in n.iter_mut().enumerate() {
        for r in 0..TDIM {
            nj[r] = (h / 6.0) * (k[0][j][r] + 2.0 * k[1][j][r] + 2.0 * k[2][j][r] + k[3][j][r]);
        }
    }
    let ColumnSources { of: sources, series, tension } = sources;
    let mut g = [[[0.0; TDIM]; 3]; 2];
    if *series {
        for (dir, gd) in g.iter_mut().enumerate() {
            let resp: [[f64; TDIM]; 4] = std::array::from_fn(|st| source_response(&a, h, st, &stages[st].series[dir]));
            gd[0] = resp[0];
            for r in 0..TDIM {
                gd[1][r] = resp[1][r] + resp[2][r];
            }
            gd[2] = resp[3];
        }
    }
    let mut scale = [0.0; TDIM];
    if *tension {
        for (st, t) in stages.iter().enumerate() {
            let resp = source_response(&a, h, st, &t.tension);
            for r in 0..TDIM {
                scale[r] += resp[r];
            }
        }
    }
    let src = Sources { g, phi: [&p0.phi, &ph.phi, &p_end.phi], tension: scale };
    let slice = d.as_mut_slice();
    #[cfg(target_arch = "x86_64")]
    if crate::math::simd::has_avx2_fma() {
        // SAFETY: the CPU has the features `update_columns_fma` is compiled for.
        unsafe { update_columns_fma(slice, &n, sources, &src) };
    } else {
        update_columns(slice, &n, sources, &src);
    }
    #[cfg(not(target_arch = "x86_64"))]
    update_columns(slice, &n, sources, &src);
    *y = next;
    state::normalize(y);
    p_end
}
