//! `rodload estimate`: read the rod and the points, estimate through [`crate::api`] (the code
//! path of the Python bindings too), and write the JSON, the plot and the stderr summary.

use std::path::Path;

use anyhow::Context;

use crate::cli::EstimateArgs;
use crate::estimate::{
    Adequacy, CountRule, DiracEstimate, FitProblem, FittedModel, FourierCandidate, ObservedPoints, z_two_sided,
};
use crate::report::{plot, summary_text};
use crate::{api, output, scenario::Scenario};

/// Write the JSON to `out`, or print it.
pub fn emit_json(json: String, out: Option<&Path>) -> anyhow::Result<()> {
    match out {
        Some(p) => std::fs::write(p, json + "\n").with_context(|| format!("writing {}", p.display())),
        None => {
            println!("{json}");
            Ok(())
        }
    }
}

/// Print the adequacy warning when the fit does not explain the data.
fn warn_if_inadequate(a: &Adequacy) {
    if !a.consistent {
        eprintln!(
            "{} (RMS {:.2} x the noise, chi2 p = {:.1e}, runs p = {:.1e})",
            summary_text::INADEQUATE_WARNING,
            a.rms_over_noise,
            a.p_value,
            a.runs_p_value
        );
    }
}

/// Run `rodload estimate`; Ok(false): the chosen fit did not converge (JSON written).
pub fn run(args: &EstimateArgs) -> anyhow::Result<bool> {
    let t0 = std::time::Instant::now();
    let o = api::EstimateOptions::from(args);
    api::check_options(&o)?;
    let scenario = Scenario::from_path(&args.rod)?;
    let observed = ObservedPoints::from_csv(&args.points, scenario.rod.length_m)?;
    let problem = api::problem(&scenario, observed, &args.points.display().to_string(), &o)?;
    let (request, notes) = api::request(&o, &problem)?;
    let prior = api::disc_prior(&scenario, &problem, &o)?;
    for n in notes {
        eprintln!("{n}");
    }
    if !args.quiet {
        let o = &problem.observed;
        eprint!("{}", summary_text::observed_note(o.dropped(), o.covered_m(), problem.rod.length_m));
        let origin = args.points.display();
        if let Some(plane) = o.plane_assumed() {
            eprintln!(
                "note: {origin} has two coordinate columns: the points are taken in {}, as the rod's bending plane",
                plane.describe()
            );
        }
        if let Some(arc) = o.given_s_m() {
            eprintln!(
                "note: {origin}'s s_m column places the points from {:.1} to {:.1} mm along the {:.1} mm rod (their \
                 measured arc lengths from the clamp)",
                arc[0] * 1e3,
                arc[arc.len() - 1] * 1e3,
                problem.rod.length_m * 1e3
            );
        }
        if let Some(sigma) = o.sigma_m() {
            let (lo, hi) = sigma.iter().fold((f64::INFINITY, 0.0_f64), |(a, b), &s| (a.min(s), b.max(s)));
            eprintln!(
                "note: sigma_m from {lo:.2e} to {hi:.2e} m: each point weighted by median(sigma_m)/sigma_m (relative \
                 weights; the noise level is still estimated from the data, and rms_m is the weighted RMS)"
            );
        }
    }
    let est = api::solve_at(problem, &request, prior.as_ref(), &o)?;
    let elapsed_s = t0.elapsed().as_secs_f64();
    let json = est.json(elapsed_s)?;
    let prof = profile(args, &est)?;
    let (problem, outcome, noise_rms_m) = (&est.problem, &est.outcome, est.noise_rms_m);
    let converged = outcome.estimate.converged();
    if let Some(s) = &outcome.selection
        && !args.quiet
    {
        let c = &s.candidates[s.chosen_candidate];
        eprintln!(
            "chose {} ({} terms{}) by BIC among {} candidates",
            c.model,
            c.terms,
            c.variant.map(|v| format!(", {}", v.name())).unwrap_or_default(),
            s.candidates.len()
        );
        if let Some(a) = s.base_force_averaged {
            eprintln!(
                "base force |n(0)| averaged over the {} candidates by their BIC weights: {:.4} ± {:.4} N (the spread between models included; ± {:.4} N with their biases)",
                a.candidates, a.magnitude_n, a.magnitude_sd_n, a.magnitude_sd_total_n
            );
        }
    }
    match &outcome.estimate {
        FittedModel::Fourier(f) => write_fourier(args, problem, f, json, noise_rms_m, prof)?,
        FittedModel::Dirac(d) => write_dirac(args, problem, d, json, noise_rms_m, prof)?,
    }
    warn_if_inadequate(outcome.estimate.adequacy());
    Ok(converged)
}

/// The fitted rod's n(s), m(s) and bending stress (the JSON's `profile`), written to
/// `--profile` when asked. A failed integration is a warning, or an error with `--profile`.
fn profile<'a>(args: &EstimateArgs, est: &'a api::EstimateRun) -> anyhow::Result<Option<&'a output::Profile>> {
    match (&est.profile, &args.profile) {
        (Ok(p), Some(path)) => {
            p.write_csv(path)?;
            Ok(Some(p))
        }
        (Ok(p), None) => Ok(Some(p)),
        (Err(e), Some(_)) => Err(anyhow::anyhow!("integrating the fitted rod for `--profile`: {e}")),
        (Err(e), None) => {
            eprintln!("warning: no `profile` in the JSON: integrating the fitted rod failed: {e}");
            Ok(None)
        }
    }
}

/// The JSON, plot and summary of a Fourier estimate.
fn write_fourier(
    args: &EstimateArgs,
    problem: &FitProblem,
    c: &FourierCandidate,
    json: String,
    noise_rms_m: f64,
    prof: Option<&output::Profile>,
) -> anyhow::Result<()> {
    let (fit, unc) = (&c.fit, c.uncertainty.as_ref());
    if let Some(p) = &args.plot {
        let forces: Vec<_> =
            output::significant_lobes(fit, unc).into_iter().map(|i| (fit.peaks[i].s_m, fit.peaks[i].force_n)).collect();
        let pegs = Scenario::from_path(&args.rod).map(|s| s.pegs).unwrap_or_default();
        let points = args.points.display().to_string();
        let pic = crate::report::pictures::fourier_estimate_picture(problem, fit, &forces, &pegs, &points);
        plot::estimate_png(p, &pic)?;
    }
    emit_json(json, args.out.as_deref())?;
    let converged = c.candidate.converged;
    if !args.quiet {
        eprint!(
            "{}",
            summary_text::estimate_text(&summary_text::EstimateText {
                model: &format!("Fourier N = {}", fit.layout.order()),
                loads: &output::fourier_load_lines(fit, unc),
                rms_m: fit.report.evaluation.rms_m(),
                noise_rms_m,
                noise_known: problem.observed.known_noise_sd_m().is_some(),
                converged,
                adequate: Some(c.adequacy.consistent),
            })
        );
        eprint!("{}", tension_note(problem, (&fit.layout, &fit.params), &fit.report.evaluation, unc));
        if let Some(p) = prof {
            eprint!("{}", p.most_stressed_note(problem.rod.length_m));
        }
        if let Some(u) = unc
            && let (Some(sd), Some(total)) = (u.resultant_sd_n, u.resultant_sd_total_n())
        {
            let n0 = crate::rod::BaseWrench::from_z(&fit.report.evaluation.z).force_n.norm();
            eprintln!(
                "  base force |n(0)| = {n0:.4} ± {sd:.4} N (noise); ± {total:.4} N with the bias of the penalties ({:+.4} N) and of the order ({:.4} N)",
                u.resultant_bias_n.unwrap_or(0.0),
                u.resultant_model_bias_n.unwrap_or(0.0)
            );
            if u.resultant_model_bias_n.is_some_and(|b| b > 2.0 * sd) {
                eprintln!(
                    "  the data fix this base force only through the assumed order and clamp prior: a richer series disagrees beyond the noise (docs/model-selection.md)"
                );
            }
        }
    }
    if !converged {
        eprintln!(
            "error: the Fourier fit did not converge ({:?}); the JSON has \"converged\": false",
            fit.report.termination
        );
    }
    Ok(())
}

/// The summary's line on the fitted tension scale (`--fit-tension`; empty without).
fn tension_note(
    problem: &FitProblem,
    (layout, params): (&crate::estimate::ParamLayout, &crate::estimate::problem::FitParams),
    ev: &crate::estimate::Evaluation,
    unc: Option<&crate::estimate::FitUncertainty>,
) -> String {
    let Some(t) = crate::estimate::conditioning::tension_scale(problem, layout, params, ev, unc) else {
        return String::new();
    };
    format!(
        "  tension scale κ = {}: the tendons pull with κ × their command (JSON `tension_scale`; correlation with the base force {:.2})\n",
        summary_text::plus_minus(t.value, t.sd),
        t.base_force.unwrap_or(f64::NAN)
    )
}

/// The JSON, plot and summary of a point-force estimate.
fn write_dirac(
    args: &EstimateArgs,
    problem: &FitProblem,
    d: &DiracEstimate,
    json: String,
    noise_rms_m: f64,
    prof: Option<&output::Profile>,
) -> anyhow::Result<()> {
    let fit = &d.seq.fit;
    if let Some(p) = &args.plot {
        let sd = d.uncertainty.as_ref().map(|u| u.loads.as_slice()).unwrap_or_default();
        let pegs = Scenario::from_path(&args.rod).map(|s| s.pegs).unwrap_or_default();
        let points = args.points.display().to_string();
        let pic = crate::report::pictures::dirac_estimate_picture(problem, fit, sd, &pegs, &points);
        plot::estimate_png(p, &pic)?;
    }
    emit_json(json, args.out.as_deref())?;
    if !args.quiet {
        eprint!(
            "{}",
            summary_text::estimate_text(&summary_text::EstimateText {
                model: "sliding Dirac",
                loads: &output::dirac_load_lines(fit, d.uncertainty.as_ref()),
                rms_m: fit.rms_m(),
                noise_rms_m,
                noise_known: problem.observed.known_noise_sd_m().is_some(),
                converged: d.converged,
                adequate: Some(d.adequacy.consistent),
            })
        );
        eprint!(
            "{}",
            tension_note(problem, (&fit.layout, &fit.params), &fit.report.evaluation, d.uncertainty.as_ref())
        );
        if let Some(c) = &d.discs {
            eprint!("{}", discs_note(c, problem.keep_out_m));
        }
        eprint!("{}", priors_note(problem, &fit.forces));
        if let Some(p) = prof {
            eprint!("{}", p.most_stressed_note(problem.rod.length_m));
        }
        // z_{α/2} of the count test's rule (1 % for a fixed count).
        let alpha = match d.rule() {
            Some(CountRule::FTest { alpha }) => alpha,
            _ => crate::estimate::DEFAULT_ALPHA,
        };
        let z = z_two_sided(alpha);
        let lines = output::dirac_load_lines(fit, d.uncertainty.as_ref());
        eprint!("{}", summary_text::undetermined_note(&lines, z, problem.rod.length_m));
        if let Some(c) = d.seq.noise_correlation.filter(|c| c.detected) {
            let h = problem.observed.spacing_m(problem.rod.length_m);
            eprint!("{}", summary_text::correlated_note(c.correlated_rms_m(), c.correlation_points() * h));
        }
    }
    if !d.converged {
        eprintln!(
            "error: the fit did not converge ({:?}{}); the JSON above has \"converged\": false",
            fit.report.termination,
            if d.seq.reached {
                ""
            } else {
                ", the sequential procedure reached --max-terms with the last force still significant, or did not reach its tolerance"
            }
        );
    }
    Ok(())
}

/// The stderr lines of `--direction` and `--max-force-n` (nothing without them): the direction
/// told, and how many forces sit on the bound (the same test as the JSON's `at_bound`).
fn priors_note(problem: &FitProblem, forces: &[crate::estimate::dirac::EstimatedForce]) -> String {
    let mut s = String::new();
    if let Some(d) = problem.direction {
        s += &format!(
            "  prior: every force along ({:.3}, {:.3}, {:.3}) (--direction): F = a d with a signed a, 2 unknowns a \
             force (each load's `along_n`)\n",
            d.x, d.y, d.z
        );
    }
    if let Some(b) = problem.max_force_n {
        let at = forces.iter().filter(|f| output::at_bound(b, &f.force_n)).count();
        s += &format!(
            "  bound: every |F| ≤ {b} N (--max-force-n): {at} of {} forces at the bound (their magnitude held \
             there: σ 0)\n",
            forces.len()
        );
    }
    s
}

/// The stderr lines of `--at-discs`: the prior, and per force its disc, that disc's weight and
/// the next best disc.
fn discs_note(c: &crate::estimate::dirac::discs::DiscChoice, keep_out_m: f64) -> String {
    use std::fmt::Write;
    let mut s = format!(
        "  prior: every force at a disc (--at-discs): {} of the {} discs are candidates (beyond the keep-out of {:.1} \
         mm); a location is chosen, not fitted (no σ), {} held fits\n",
        c.candidates_s_m.len(),
        c.discs_s_m.len(),
        keep_out_m * 1e3,
        c.fits
    );
    for (i, f) in c.forces.iter().enumerate() {
        let next =
            f.alternatives.iter().filter(|a| a.disc != f.disc).min_by(|a, b| a.delta_chi2.total_cmp(&b.delta_chi2));
        let _ = write!(s, "  load {} at disc {} ({:.1} mm): weight {:.2}", i + 1, f.disc, f.s_m * 1e3, f.weight);
        match next {
            Some(a) => {
                let _ = writeln!(s, "; next disc {} ({:.1} mm) at Δχ² = {:.1}", a.disc, a.s_m * 1e3, a.delta_chi2);
            }
            None => s.push('\n'),
        }
    }
    s
}
