//! `rodload estimate`: read the rod and the points, check them, run the estimate pipeline
//! ([`crate::estimate::pipeline`]), and write the JSON, the plot and the stderr summary.

use std::path::Path;

use anyhow::Context;

use crate::cli::{EstimateArgs, ModelArg, Terms};
use crate::estimate::auto::{FourierCandidate, Selection};
use crate::estimate::observed::ObservedPoints;
use crate::estimate::pipeline::{self, DiracEstimate, FittedModel};
use crate::estimate::problem::FitProblem;
use crate::estimate::selection::Adequacy;
use crate::estimate::{DiracCount, Estimator, FourierOrder, FourierPenalty, Model, dirac, fourier, solver::LmOptions};
use crate::report::{plot, summary_text};
use crate::{output, scenario::Scenario};

/// Fourier peaks that get uncertainties in the JSON.
const REPORTED_PEAKS: usize = crate::estimate::estimator::REPORTED_PEAKS;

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

/// The model request of the flags, after checking them.
fn request(args: &EstimateArgs, problem: &FitProblem) -> anyhow::Result<Model> {
    let penalty = FourierPenalty { tau: args.roughness_tau, rho: args.sparsity, prune_z: args.prune_z };
    let count = args.terms.and_then(Terms::count);
    let fourier_order = || -> anyhow::Result<FourierOrder> {
        if args.tol_m.is_some() && args.model == ModelArg::Fourier {
            anyhow::bail!("`--tol-m` applies to the sequential Dirac procedure only");
        }
        // The estimator's check names the penalties; the pruning threshold is not one.
        if !(penalty.prune_z.is_finite() && penalty.prune_z >= 0.0) {
            anyhow::bail!("invalid `--prune-z` = {}: must be ≥ 0 (0 prunes no lobe)", penalty.prune_z);
        }
        penalty.check()?;
        if args.model == ModelArg::Fourier
            && let Some(n) = count
        {
            return Ok(FourierOrder::Fixed(n));
        }
        let n = fourier::default_order(problem);
        if (1..crate::run::FOURIER_ORDER).contains(&n) {
            eprintln!(
                "note: {} points support Fourier order {n} at most (of the default {}): the sparse candidate has N = {n}",
                problem.observed.len(),
                crate::run::FOURIER_ORDER
            );
        }
        Ok(FourierOrder::Auto(n))
    };
    let dirac_count = || -> anyhow::Result<DiracCount> {
        if count.is_some() && args.tol_m.is_some() {
            anyhow::bail!("`--tol-m` applies to the sequential procedure only: omit `--terms`, or drop `--tol-m`");
        }
        let ftest =
            DiracCount::Select { rule: dirac::CountRule::FTest { alpha: args.alpha }, max_forces: args.max_terms };
        ftest.check()?;
        if let Some(n) = count {
            return Ok(DiracCount::Fixed(n));
        }
        let rule = match args.tol_m {
            Some(t) => dirac::CountRule::Tolerance { rms_m: t },
            None => dirac::CountRule::FTest { alpha: args.alpha },
        };
        rule.check()?;
        Ok(DiracCount::Select { rule, max_forces: args.max_terms })
    };
    Ok(match args.model {
        ModelArg::Dirac => Model::Dirac(dirac_count()?),
        ModelArg::Fourier => Model::Fourier(fourier_order()?, penalty),
        ModelArg::Auto => {
            if count.is_some() {
                anyhow::bail!(
                    "`--terms` fixes one model's size; `--model auto` chooses both: use --model dirac or fourier with --terms"
                );
            }
            Model::Auto { dirac: dirac_count()?, fourier: fourier_order()?, penalty }
        }
    })
}

/// Run `rodload estimate`; Ok(false): the chosen fit did not converge (JSON written).
pub fn run(args: &EstimateArgs) -> anyhow::Result<bool> {
    let t0 = std::time::Instant::now();
    let fixed = args.terms.and_then(Terms::count);
    crate::limits::check_estimate(args.model == ModelArg::Fourier, fixed, args.max_terms, args.steps)?;
    // Checked for every model, as every flag is (Fourier ignores it, but 7 is a typo either way).
    crate::trial::check_alpha("`--alpha`", args.alpha)?;
    let scenario = Scenario::from_path(&args.rod)?;
    let l = scenario.rod.length_m;
    let observed = ObservedPoints::from_csv(&args.points, l)?;
    crate::limits::check_coordinates(&args.points.display().to_string(), &observed.points_m)?;
    // Known loads: gravity when the file enables it, the tip wrench on request; never the
    // file's point loads, distributed loads or pegs (those are what is being estimated).
    let setup = scenario.fit_setup(args.known_tip)?;
    let known_base = setup.base_known || args.known_base;
    let estimator = Estimator::from_setup(setup).known_base(known_base);
    let origin = args.points.display().to_string();
    observed.check_shape(&origin, l, estimator.free_straight_rod(), args.tol_m.is_some())?;
    let mut estimator = estimator.steps(args.steps)?;
    if let Some(k) = args.keep_out_m {
        estimator = estimator.keep_out_m(k)?;
    }
    let problem = estimator.problem(observed)?;
    let request = request(args, &problem)?;
    let opts = LmOptions::default();
    let noise_rms_m = crate::estimate::selection::noise_rms_m(&problem.observed.points_m);
    if !args.quiet {
        let o = &problem.observed;
        eprint!("{}", summary_text::observed_note(o.dropped(), o.covered_m(), problem.rod.length_m));
        if let Some(plane) = o.plane_assumed() {
            eprintln!(
                "note: {origin} has two coordinate columns: the points are taken in {}, as the rod's bending plane",
                plane.describe()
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
    let outcome = pipeline::estimate(&problem, &request, &opts, REPORTED_PEAKS)?;
    let elapsed_s = t0.elapsed().as_secs_f64();
    let converged = outcome.estimate.converged();
    if let Some(s) = &outcome.selection
        && !args.quiet
    {
        let c = &s.candidates[s.chosen_candidate];
        eprintln!(
            "chose {} ({} terms{}) by BIC among {} candidates",
            c.model,
            c.terms,
            c.variant.map(|v| format!(", {}", crate::estimate::auto::variant_name(v))).unwrap_or_default(),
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
        FittedModel::Fourier(f) => {
            write_fourier(args, &problem, f, outcome.selection.as_ref(), noise_rms_m, elapsed_s)?
        }
        FittedModel::Dirac(d) => {
            write_dirac(args, &problem, d, outcome.selection.as_ref(), noise_rms_m, elapsed_s, &opts)?
        }
    }
    warn_if_inadequate(outcome.estimate.adequacy());
    Ok(converged)
}

/// The fitted rod's n(s), m(s) and bending stress (the JSON's `profile`), written to
/// `--profile` when asked. A failed integration is a warning, or an error with `--profile`.
fn profile(
    args: &EstimateArgs,
    problem: &FitProblem,
    layout: &crate::estimate::layout::ParamLayout,
    params: &crate::estimate::problem::FitParams,
    ev: &crate::estimate::problem::Evaluation,
) -> anyhow::Result<Option<output::Profile>> {
    match (output::Profile::of_fit(problem, layout, params, ev), &args.profile) {
        (Ok(p), Some(path)) => {
            p.write_csv(path)?;
            Ok(Some(p))
        }
        (Ok(p), None) => Ok(Some(p)),
        (Err(e), Some(_)) => Err(anyhow::Error::from(e).context("integrating the fitted rod for `--profile`")),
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
    selection: Option<&Selection>,
    noise_rms_m: f64,
    elapsed_s: f64,
) -> anyhow::Result<()> {
    let (fit, unc) = (&c.fit, c.uncertainty.as_ref());
    let prof = profile(args, problem, &fit.layout, &fit.params, &fit.report.evaluation)?;
    let json = output::fourier_json(&output::FourierSummary {
        problem,
        chosen: c,
        selection,
        noise_rms_m,
        elapsed_s,
        profile: prof.as_ref(),
    })?;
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
                converged,
                adequate: Some(c.adequacy.consistent),
            })
        );
        if let Some(p) = &prof {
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

/// The JSON, plot and summary of a point-force estimate.
fn write_dirac(
    args: &EstimateArgs,
    problem: &FitProblem,
    d: &DiracEstimate,
    selection: Option<&Selection>,
    noise_rms_m: f64,
    elapsed_s: f64,
    opts: &LmOptions,
) -> anyhow::Result<()> {
    let fit = &d.seq.fit;
    let probe = args.probe.then(|| {
        let tol = d.seq.tolerance_m.unwrap_or_else(|| dirac::default_tolerance_m(&problem.observed.points_m));
        dirac::probe(problem, fit, tol, opts)
    });
    let prof = profile(args, problem, &fit.layout, &fit.params, &fit.report.evaluation)?;
    let summary = output::EstimateSummary {
        fit,
        problem,
        tolerance_m: d.seq.tolerance_m,
        rms_by_terms_m: d.seq.rms_by_terms_m.clone(),
        stages: &d.seq.stages,
        rule: d.rule(),
        adequacy: Some(d.adequacy),
        noise_rms_m,
        converged: d.converged,
        elapsed_s,
        uncertainty: d.uncertainty.as_ref(),
        probe: probe.as_ref(),
        selection,
        noise_correlation: d.seq.noise_correlation.as_ref(),
        profile: prof.as_ref(),
    };
    let json = output::estimate_json(&summary)?;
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
                converged: d.converged,
                adequate: Some(d.adequacy.consistent),
            })
        );
        if let Some(p) = &prof {
            eprint!("{}", p.most_stressed_note(problem.rod.length_m));
        }
        // z_{α/2} of the count test's rule (1 % for a fixed count).
        let alpha = match d.rule() {
            Some(dirac::CountRule::FTest { alpha }) => alpha,
            _ => crate::estimate::selection::DEFAULT_ALPHA,
        };
        let z = crate::estimate::selection::z_two_sided(alpha);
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
