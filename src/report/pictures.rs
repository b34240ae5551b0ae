//! Picture builders: the [`ShapePicture`](crate::report::plot::ShapePicture) of a solved
//! scenario (`shape.png`) and of a fitted estimate (the estimate panels), and the `run`
//! case's Fig. 4 picture. They gather what to draw; `plot` draws it.

use nalgebra::Vector3;

use crate::estimate::dirac::Sequential;
use crate::estimate::fourier::FourierFit;
use crate::report::plot::{EstimatePicture, ForceMark, PegMark, ShapePicture};
use crate::scenario::Scenario;
use crate::trial::Trial;
use crate::truth::GroundTruth;

/// The picture of a solved scenario: rod, pegs at their final positions, contact forces (or the
/// point loads when there are no pegs), observed points.
pub fn shape_picture(scenario: &Scenario, truth: &GroundTruth) -> ShapePicture {
    let pegs =
        scenario.pegs.iter().map(|p| PegMark { center_m: p.center_m, axis: p.axis, radius_m: p.radius_m }).collect();
    let forces = truth
        .applied
        .contacts
        .iter()
        .chain(&truth.applied.points)
        .chain((truth.applied.tip.force_n != Vector3::zeros()).then_some(&truth.applied.tip))
        .map(|a| ForceMark { at_m: a.position_m, force_n: a.force_n })
        .collect();
    let title = match &scenario.description {
        Some(d) => format!("{}: {d}", scenario.name),
        None => scenario.name.clone(),
    };
    // Distributed loads (gravity included) as their resultant, at the middle of their interval.
    let at =
        |s: f64| truth.shape.iter().min_by(|a, b| (a.s_m - s).abs().total_cmp(&(b.s_m - s).abs())).map(|st| st.p_m);
    let distributed = truth
        .applied
        .distributed
        .iter()
        .enumerate()
        .filter(|(_, d)| d.force_n.norm() > 0.0)
        .filter_map(|(i, d)| {
            let kind = if i < scenario.user_distributed_loads { "distributed load" } else { "gravity" };
            let mark = ForceMark { at_m: at(0.5 * (d.start_m + d.end_m))?, force_n: d.force_n };
            Some((mark, format!("{kind} (resultant)")))
        })
        .collect();
    ShapePicture {
        title,
        centreline_m: truth.shape.iter().map(|s| s.p_m).collect(),
        pegs,
        forces,
        points_m: truth.observation.points_m.clone(),
        curve_label: None,
        distributed,
    }
}

/// The fitted shape, data and forces of an evaluation, for `shape.png`-style panels: `forces`
/// are (σ, global force) drawn at the model point nearest σ.
pub fn fitted_picture(
    problem: &crate::estimate::problem::FitProblem,
    params: &crate::estimate::problem::FitParams,
    ev: &crate::estimate::problem::Evaluation,
    forces: &[(f64, Vector3<f64>)],
) -> ShapePicture {
    let l = problem.rod.length_m;
    let h = problem.observed.spacing_m(l);
    let s: Vec<f64> = problem
        .observed
        .nominal_s_m(l)
        .iter()
        .zip(params.alpha.iter())
        .map(|(n, a)| crate::estimate::layout::s_of_alpha(*n, *a, h, l).0)
        .collect();
    let at = |sigma: f64| {
        let i = (0..s.len()).min_by(|&a, &b| (s[a] - sigma).abs().total_cmp(&(s[b] - sigma).abs())).unwrap_or(0);
        ev.model_points[i]
    };
    ShapePicture {
        title: String::new(),
        centreline_m: ev.model_points.clone(),
        pegs: Vec::new(),
        forces: forces.iter().map(|(sigma, f)| ForceMark { at_m: at(*sigma), force_n: *f }).collect(),
        points_m: problem.observed.points_m.clone(),
        curve_label: Some("fitted shape".into()),
        distributed: Vec::new(),
    }
}

/// The picture of one `rodload run` case (the paper's Fig. 4): the Dirac trial `d` (its
/// sequential fit `seq`) and the Fourier fit `ff` of scenario `sc` observed with `seed`.
pub fn run_picture(sc: &Scenario, seed: u64, d: &Trial, seq: &Sequential, ff: &FourierFit) -> EstimatePicture {
    let forces: Vec<(f64, Vector3<f64>)> = seq.fit.forces.iter().map(|f| (f.s_m, f.force_n)).collect();
    let mut shape = fitted_picture(&d.problem, &seq.fit.params, &seq.fit.report.evaluation, &forces);
    shape.curve_label = Some("fitted shape (Dirac)".into());
    EstimatePicture {
        title: format!("{} (seed {seed}): sliding Dirac and Fourier N = {} estimates", sc.name, ff.layout.order()),
        shape,
        dirac: seq.fit.forces.iter().map(|f| (f.s_m, f.force_n.norm())).collect(),
        fourier: ff.distribution.iter().map(|(s, f)| (*s, f.norm())).collect(),
        truth: d.truth.iter().map(|f| (f.s_m, f.force_n.norm())).collect(),
        length_m: sc.rod.length_m,
    }
}
