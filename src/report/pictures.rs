//! Picture builders: the [`ShapePicture`](crate::report::plot::ShapePicture) of a solved
//! scenario (`shape.png`) and of a fitted estimate (the estimate panels), and the `run`
//! case's Fig. 4 picture. They gather what to draw; `plot` draws it.

use nalgebra::Vector3;

use crate::contact::Peg;
use crate::estimate::{FourierFit, LoadUncertainty, Sequential};
use crate::report::plot::{EstimatePicture, ForceComponents, ForceMark, PegMark, ShapePicture, count_noun};
use crate::scenario::Scenario;
use crate::trial::Trial;
use crate::truth::GroundTruth;

/// The picture of a solved scenario: rod, pegs at their final positions, contact forces (or the
/// point loads when there are no pegs), observed points.
pub fn shape_picture(scenario: &Scenario, truth: &GroundTruth) -> ShapePicture {
    let pegs = peg_marks(&scenario.pegs);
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
    problem: &crate::estimate::FitProblem,
    params: &crate::estimate::FitParams,
    ev: &crate::estimate::Evaluation,
    forces: &[(f64, Vector3<f64>)],
) -> ShapePicture {
    let l = problem.rod.length_m;
    let h = problem.observed.spacing_m(l);
    let s: Vec<f64> = problem
        .observed
        .nominal_s_m(l)
        .iter()
        .zip(params.alpha.iter())
        .map(|(n, a)| crate::estimate::s_of_alpha(*n, *a, h, l).0)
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

/// The pegs as drawn.
pub fn peg_marks(pegs: &[Peg]) -> Vec<PegMark> {
    pegs.iter().map(|p| PegMark { center_m: p.center_m, axis: p.axis, radius_m: p.radius_m }).collect()
}

/// The 1-σ of the load at `s` among `sd` (matched by arc length within 1e-9 m).
fn sd_at(sd: &[LoadUncertainty], s: f64) -> (Option<f64>, Option<f64>) {
    sd.iter().find(|u| (u.s_m - s).abs() <= 1e-9).map_or((None, None), |u| (u.s_sd_m, Some(u.magnitude_sd_n)))
}

/// A sliding-Dirac fit's forces in the rod's frame with their 1-σ.
fn dirac_components(fit: &crate::estimate::DiracFit, sd: &[LoadUncertainty]) -> Vec<ForceComponents> {
    fit.forces
        .iter()
        .map(|f| {
            let (s_sd_m, magnitude_sd_n) = sd_at(sd, f.s_m);
            ForceComponents { s_m: f.s_m, local_n: (f.local_n.x, f.local_n.y), s_sd_m, magnitude_sd_n }
        })
        .collect()
}

/// A Fourier fit's distribution in the rod's frame: (s, f·d1, f·d2).
fn fourier_components(ff: &FourierFit) -> Vec<(f64, f64, f64)> {
    ff.distribution
        .iter()
        .zip(&ff.frames)
        .map(|((s, f), r)| {
            let local = r.transpose() * f;
            (*s, local.x, local.y)
        })
        .collect()
}

/// The picture of `estimate --model dirac --plot`: the fitted shape, its forces (with their
/// 1-σ) and the pegs of the rod file, if it has any (drawn, never seen by the fit).
pub fn dirac_estimate_picture(
    problem: &crate::estimate::FitProblem,
    fit: &crate::estimate::DiracFit,
    sd: &[LoadUncertainty],
    pegs: &[Peg],
    points: &str,
) -> EstimatePicture {
    let forces: Vec<_> = fit.forces.iter().map(|f| (f.s_m, f.force_n)).collect();
    let mut shape = fitted_picture(problem, &fit.params, &fit.report.evaluation, &forces);
    shape.pegs = peg_marks(pegs);
    EstimatePicture {
        title: format!("sliding Dirac, {}: {points}", count_noun(fit.forces.len(), "force")),
        shape,
        dirac: dirac_components(fit, sd),
        length_m: problem.rod.length_m,
        ..Default::default()
    }
}

/// The picture of `estimate --model fourier --plot`: the fitted shape, the significant lobes
/// `forces` (σ, global force) and the distribution in the rod's frame.
pub fn fourier_estimate_picture(
    problem: &crate::estimate::FitProblem,
    fit: &FourierFit,
    forces: &[(f64, Vector3<f64>)],
    pegs: &[Peg],
    points: &str,
) -> EstimatePicture {
    let mut shape = fitted_picture(problem, &fit.params, &fit.report.evaluation, forces);
    shape.pegs = peg_marks(pegs);
    EstimatePicture {
        title: format!("Fourier N = {}: {points}", fit.layout.order()),
        shape,
        fourier: fourier_components(fit),
        length_m: problem.rod.length_m,
        ..Default::default()
    }
}

/// The picture of one `rodload run` case (the paper's Fig. 4): the Dirac trial `d` (its
/// sequential fit `seq`) and the Fourier fit `ff` of scenario `sc` observed with `seed`; the
/// scenario's pegs drawn, the true loads in the fitted rod's frame (the Fourier fit's frames,
/// nearest in arc length).
pub fn run_picture(sc: &Scenario, seed: u64, d: &Trial, seq: &Sequential, ff: &FourierFit) -> EstimatePicture {
    let forces: Vec<(f64, Vector3<f64>)> = seq.fit.forces.iter().map(|f| (f.s_m, f.force_n)).collect();
    let mut shape = fitted_picture(&d.problem, &seq.fit.params, &seq.fit.report.evaluation, &forces);
    shape.curve_label = Some("fitted shape (Dirac)".into());
    shape.pegs = peg_marks(&sc.pegs);
    let frame_at = |s: f64| {
        ff.distribution
            .iter()
            .zip(&ff.frames)
            .min_by(|a, b| (a.0.0 - s).abs().total_cmp(&(b.0.0 - s).abs()))
            .map(|(_, r)| *r)
            .unwrap_or_else(nalgebra::Matrix3::identity)
    };
    let truth = d
        .truth
        .iter()
        .map(|f| {
            let local = frame_at(f.s_m).transpose() * f.force_n;
            ForceComponents { s_m: f.s_m, local_n: (local.x, local.y), ..Default::default() }
        })
        .collect();
    EstimatePicture {
        title: format!("{} (seed {seed}): sliding Dirac and Fourier N = {} estimates", sc.name, ff.layout.order()),
        shape,
        dirac: dirac_components(&seq.fit, &d.uncertainties),
        fourier: fourier_components(ff),
        truth,
        length_m: sc.rod.length_m,
    }
}
