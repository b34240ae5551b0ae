//! The external loads as they act on a solved shape: world-frame force vectors (follower loads
//! rotated by R(s)), application points, and their moments about the base.
//!
//! Independent of how n(s) and m(s) were integrated, so comparing these resultants with the
//! base reaction n(0), m(0) checks the static balance of the solution:
//!
//! ```text
//! n(0) = Σ F_k + ∫ f ds + F_tip
//! m(0) = Σ [(p_k − p0) × F_k + M_k] + ∫ (p − p0) × f ds + (p_L − p0) × F_tip + M_tip
//! ```
//! Distributed loads are integrated with 3-point Gauss–Legendre quadrature on about 64 panels per
//! load, split at every breakpoint.

use nalgebra::{Matrix3, Vector3};

use super::integrate::Method;
use super::loads::{Frame, LoadSet};
use super::section::Rod;
use super::shooting;
use super::state::{RodState, Y};
use crate::error::SolveError;

/// A point load (or the tip wrench) on the solved shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AppliedPoint {
    /// Arc length \[m\].
    pub s_m: f64,
    /// Where it acts \[m\].
    pub position_m: Vector3<f64>,
    /// World-frame force \[N\].
    pub force_n: Vector3<f64>,
    /// World-frame moment [N·m].
    pub moment_nm: Vector3<f64>,
}

/// A distributed load on the solved shape, reduced to its resultant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AppliedDistributed {
    /// Start of the loaded interval \[m\].
    pub start_m: f64,
    /// End \[m\].
    pub end_m: f64,
    /// ∫ f ds, world frame \[N\].
    pub force_n: Vector3<f64>,
    /// ∫ (p − p0) × f ds [N·m].
    pub moment_about_base_nm: Vector3<f64>,
}

/// All external loads on a solved shape.
#[derive(Debug, Clone, PartialEq)]
pub struct AppliedLoads {
    /// Point loads in the order of [`LoadSet::point_loads`].
    pub points: Vec<AppliedPoint>,
    /// Contact forces in the order of [`LoadSet::contacts`].
    pub contacts: Vec<AppliedPoint>,
    /// Distributed loads in the order of [`LoadSet::distributed_loads`].
    pub distributed: Vec<AppliedDistributed>,
    /// The tip wrench at s = L.
    pub tip: AppliedPoint,
}

impl AppliedLoads {
    /// Σ of all external forces \[N\].
    pub fn total_force_n(&self) -> Vector3<f64> {
        self.points.iter().chain(&self.contacts).map(|p| p.force_n).sum::<Vector3<f64>>()
            + self.distributed.iter().map(|d| d.force_n).sum::<Vector3<f64>>()
            + self.tip.force_n
    }

    /// Σ of all external moments about the base point `p0` [N·m].
    pub fn total_moment_about_nm(&self, p0: &Vector3<f64>) -> Vector3<f64> {
        let pt = |a: &AppliedPoint| (a.position_m - p0).cross(&a.force_n) + a.moment_nm;
        self.points.iter().chain(&self.contacts).map(pt).sum::<Vector3<f64>>()
            + self.distributed.iter().map(|d| d.moment_about_base_nm).sum::<Vector3<f64>>()
            + pt(&self.tip)
    }
}

const PANELS: usize = 64;
// Gauss–Legendre nodes and weights on [−1, 1].
const GL_X: [f64; 3] = [-0.774_596_669_241_483_4, 0.0, 0.774_596_669_241_483_4];
const GL_W: [f64; 3] = [5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0];

/// The loads of `loads` acting on the shape integrated from `y0` with `method`.
pub fn applied_loads(rod: &Rod, loads: &LoadSet, method: Method, y0: &Y) -> Result<AppliedLoads, SolveError> {
    let l = rod.length_m;
    // Every arc length where a state is needed.
    let requests: Vec<f64> =
        loads.point_loads().iter().map(|p| p.s_m).chain(loads.contacts().iter().map(|c| c.s_m)).chain([l]).collect();
    let (nodes, counts) = quadrature_nodes(loads);
    let mut s_all: Vec<f64> = requests.iter().copied().chain(nodes.iter().map(|n| n.0)).collect();
    s_all.sort_by(f64::total_cmp);
    let states = shooting::sample(rod, loads, method, y0, &s_all)?;
    let shape = Sampled { s: &s_all, states: &states };

    let p0 = super::state::p(y0);
    let points = loads
        .point_loads()
        .iter()
        .map(|pl| {
            let st = shape.at(pl.s_m);
            AppliedPoint {
                s_m: pl.s_m,
                position_m: st.p_m,
                force_n: world(pl.frame, &st.r, &pl.force_n),
                moment_nm: world(pl.frame, &st.r, &pl.moment_nm),
            }
        })
        .collect();
    let distributed = distributed_resultants(loads, &nodes, &counts, &shape, &p0);
    let tip_state = shape.at(l);
    let t = loads.tip();
    let tip = AppliedPoint {
        s_m: l,
        position_m: tip_state.p_m,
        force_n: world(t.frame, &tip_state.r, &t.force_n),
        moment_nm: world(t.frame, &tip_state.r, &t.moment_nm),
    };
    let contacts = loads
        .contacts()
        .iter()
        .map(|c| {
            let st = shape.at(c.s_m);
            AppliedPoint {
                s_m: c.s_m,
                position_m: st.p_m,
                force_n: c.magnitude_n * c.direction(&st.p_m).0,
                moment_nm: Vector3::zeros(),
            }
        })
        .collect();
    Ok(AppliedLoads { points, contacts, distributed, tip })
}

/// A load vector in world coordinates at a section of rotation `r`.
fn world(frame: Frame, r: &Matrix3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    match frame {
        Frame::Global => *v,
        Frame::Local => r * v,
    }
}

/// The states sampled at the sorted arc lengths `s`.
struct Sampled<'a> {
    s: &'a [f64],
    states: &'a [RodState],
}

impl Sampled<'_> {
    /// The first sampled state at or beyond `s` (the last one past the end).
    fn at(&self, s: f64) -> &RodState {
        &self.states[self.s.partition_point(|&x| x < s).min(self.states.len() - 1)]
    }
}

/// The Gauss–Legendre nodes (s, weight) of every distributed load, in order, and the number of
/// nodes of each: [`PANELS`] panels over a load (at least 4 between breakpoints), which never
/// straddle a breakpoint (R(s) has a curvature kink at every point load).
fn quadrature_nodes(loads: &LoadSet) -> (Vec<(f64, f64)>, Vec<usize>) {
    let mut nodes = Vec::new();
    let mut counts = Vec::with_capacity(loads.distributed_loads().len());
    for d in loads.distributed_loads() {
        let before = nodes.len();
        let mut edges = vec![d.start_m];
        edges.extend(loads.breakpoints().iter().copied().filter(|&b| b > d.start_m && b < d.end_m));
        edges.push(d.end_m);
        for w in edges.windows(2) {
            let panels = ((PANELS as f64 * (w[1] - w[0]) / (d.end_m - d.start_m)).ceil() as usize).max(4);
            let h = (w[1] - w[0]) / panels as f64;
            for k in 0..panels {
                let mid = w[0] + (k as f64 + 0.5) * h;
                for (x, wt) in GL_X.iter().zip(GL_W) {
                    nodes.push((mid + 0.5 * h * x, 0.5 * h * wt));
                }
            }
        }
        counts.push(nodes.len() - before);
    }
    (nodes, counts)
}

/// Each distributed load's force and moment about the base `p0`, by its quadrature nodes
/// ([`quadrature_nodes`]) on the sampled shape.
fn distributed_resultants(
    loads: &LoadSet,
    nodes: &[(f64, f64)],
    counts: &[usize],
    shape: &Sampled,
    p0: &Vector3<f64>,
) -> Vec<AppliedDistributed> {
    let mut distributed = Vec::with_capacity(loads.distributed_loads().len());
    let mut node = nodes.iter();
    for (d, &count) in loads.distributed_loads().iter().zip(counts) {
        let (mut f_sum, mut m_sum) = (Vector3::zeros(), Vector3::zeros());
        for _ in 0..count {
            let Some(&(s, w)) = node.next() else { break };
            let st = shape.at(s);
            let f = world(d.frame, &st.r, &d.force_at(s));
            f_sum += w * f;
            m_sum += w * (st.p_m - p0).cross(&f);
        }
        distributed.push(AppliedDistributed {
            start_m: d.start_m,
            end_m: d.end_m,
            force_n: f_sum,
            moment_about_base_nm: m_sum,
        });
    }
    distributed
}
