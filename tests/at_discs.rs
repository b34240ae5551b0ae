//! Issue 28 part 4: point forces at the discs of a tendon robot (`estimate --at-discs`). The
//! references: a noise-free shape made with the force at a disc in the material frame (so the
//! point-force model of eq. 8 holds exactly), the brute force over every pair of discs, and the
//! CLI's refusals and JSON keys.

use std::path::Path;
use std::process::Command;

use rodload::scenario::Scenario;
use rodload::truth;
use rodload_estimate::dirac::discs::{DiscPrior, brute_force, select_at_discs};
use rodload_estimate::pipeline::{DiracCount, dirac_at_discs};
use rodload_estimate::{CountRule, FitProblem, LmOptions};

#[path = "support/scratch.rs"]
mod scratch;
use scratch::Scratch;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// one_straight.toml with `discs` discs and `loads` (TOML `[[point_load]]` tables) in place of
/// its own force, observed at 11 points with `noise_m` of noise.
fn robot(discs: usize, loads: &str, noise_m: f64) -> Scenario {
    let path = root().join("scenarios/tendon/one_straight.toml");
    let text = std::fs::read_to_string(&path).expect("reads");
    let head = text.split("[[point_load]]").next().expect("has a point load");
    let text = head.replace("count = 10", &format!("count = {discs}"))
        + loads
        + &format!("\n[observation]\nseed = 1\npoints = 11\nnoise_sd_m = {noise_m:e}\n");
    Scenario::from_toml_str(&text, &path).expect("parses")
}

/// The fit problem of `sc`'s observation at `seed` (as a sweep's trial sees it).
fn problem(sc: &Scenario, gt: &truth::GroundTruth, seed: u64) -> FitProblem {
    let mut spec = sc.observation;
    spec.seed = seed;
    let obs = truth::observe(sc, gt, &spec).expect("observes");
    rodload::trial::fit_problem(sc, &obs).expect("problem")
}

fn prior(sc: &Scenario, p: &FitProblem) -> DiscPrior {
    let discs = sc.discs.expect("discs").arc_lengths_m(sc.rod.length_m);
    DiscPrior::new(p, &discs).expect("prior")
}

/// Noise-free points of a force at disc 7 (0.189 m) given in the material frame, normal to
/// the rod (what eq. 8 models): the search finds disc 7 and the components to 1e-3 of |F| (the
/// fit's RK4 of 100 steps against the simulation's own), with the most weight; the F-test
/// selects one force.
#[test]
fn a_noise_free_force_at_a_disc_is_recovered() {
    let (cx, cy): (f64, f64) = (0.08, -0.05);
    let load = format!("[[point_load]]\ns_m = 0.189\nforce_n = [{cx}, {cy}, 0.0]\nframe = \"local\"\n");
    let sc = robot(10, &load, 0.0);
    let gt = truth::solve(&sc).expect("solves");
    let p = problem(&sc, &gt, 1);
    let pr = prior(&sc, &p);
    let opts = LmOptions::default();
    let d = dirac_at_discs(&p, DiracCount::Fixed(1), &pr, &opts).expect("fits");
    let f = &d.seq.fit.forces[0];
    let choice = d.discs.as_ref().expect("the choice");
    eprintln!(
        "s {:.6} local ({:.6}, {:.6}) RMS {:.2e} m, weight {:.6}, fits {}",
        f.s_m,
        f.local_n.x,
        f.local_n.y,
        d.seq.fit.rms_m(),
        choice.forces[0].weight,
        choice.fits
    );
    assert_eq!(choice.forces[0].disc, 7);
    assert!((f.s_m - 0.189).abs() < 1e-12, "{}", f.s_m);
    let mag = cx.hypot(cy);
    assert!((f.local_n.x - cx).abs() < 1e-3 * mag && (f.local_n.y - cy).abs() < 1e-3 * mag, "{:?}", f.local_n);
    // The weights measure Δχ² against the noise estimate, which on noise-free points is the
    // shape's own fourth differences at 11 points: the chosen disc carries the most weight.
    let w = choice.forces[0].weight;
    assert!(choice.forces[0].alternatives.iter().all(|a| a.disc == 7 || a.weight < w) && w > 0.5, "{w}");
    // No location σ; the components' σ from the held fit.
    let u = d.uncertainty.as_ref().expect("σ");
    assert!(u.loads[0].s_sd_m.is_none() && u.loads[0].magnitude_sd_n.is_finite());
    let rule = DiracCount::Select { rule: CountRule::FTest { alpha: 0.01 }, max_forces: 3 };
    let sel = dirac_at_discs(&p, rule, &pr, &opts).expect("fits");
    assert_eq!(sel.seq.fit.forces.len(), 1, "stages {:?}", sel.seq.stages);
}

/// Two forces on a robot with five discs: the greedy search with coordinate re-choice ends at
/// the pair the brute force over all C(5, 2) = 10 pairs finds, at its RSS (to 1e-6: the two
/// fits of that pair start from different places), for forces at discs and between them.
#[test]
fn the_search_equals_brute_force_for_two_forces() {
    let cases = [("at discs 2 and 4", "0.108", "0.216"), ("between discs, opposed", "0.09", "0.2")];
    let opts = LmOptions::default();
    for (name, a, b) in cases {
        let loads = format!(
            "[[point_load]]\ns_m = {a}\nforce_n = [0.0, 0.1, 0.0]\nframe = \"global\"\n\n\
             [[point_load]]\ns_m = {b}\nforce_n = [0.0, -0.08, 0.05]\nframe = \"global\"\n"
        );
        let sc = robot(5, &loads, 1e-3);
        let gt = truth::solve(&sc).expect("solves");
        for seed in 1..=2u64 {
            let p = problem(&sc, &gt, seed);
            let pr = prior(&sc, &p);
            let cands = pr.candidates_s_m();
            let at = select_at_discs(&p, &pr, (None, 2), &opts).expect("searches");
            let brute = brute_force(&p, &cands, 2, &opts).expect("brute force");
            let mut got = at.held.discs.clone();
            let mut want = brute.discs.clone();
            got.sort_unstable();
            want.sort_unstable();
            let (r_got, r_want) = (at.held.rss_m2(), brute.rss_m2());
            eprintln!("{name}, seed {seed}: search {got:?} {r_got:.6e}, brute force {want:?} {r_want:.6e}");
            assert_eq!(got, want, "{name}, seed {seed}");
            assert!((r_got - r_want).abs() <= 1e-6 * r_want, "{name}, seed {seed}: {r_got} vs {r_want}");
        }
    }
}

fn rodload() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rodload"))
}

/// The CLI: refused without `[discs]` and with a model other than `dirac`; with them, the
/// JSON says the prior was used (`prior`: the discs, each force's disc and the weights of every
/// disc it could sit at, summing to 1, and the spreads of the location and the magnitude over
/// them), has no location σ and a magnitude σ at least that spread, and stderr says so. Without the
/// flag there is no `prior`.
#[test]
fn the_cli_refuses_and_reports() {
    let scratch = Scratch::in_suite("at_discs", "cli");
    let paper = root().join("scenarios/paper/table1_test01.toml");
    let tendon = root().join("scenarios/tendon/one_helical.toml");
    let dir = |n: &str| scratch.path(n).display().to_string();
    for (sc, out) in [(&paper, "paper"), (&tendon, "tendon")] {
        let st = rodload().args(["simulate"]).arg(sc).args(["--out", &dir(out)]).output().expect("runs");
        assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    }
    let est = |rod: &Path, pts: &str, extra: &[&str]| {
        rodload()
            .arg("estimate")
            .arg("--rod")
            .arg(rod)
            .args(["--points", &format!("{}/points.csv", dir(pts))])
            .args(extra)
            .output()
            .expect("runs")
    };
    let no_discs = est(&paper, "paper", &["--model", "dirac", "--at-discs"]);
    let e = String::from_utf8_lossy(&no_discs.stderr);
    assert!(!no_discs.status.success() && e.contains("[discs]") && e.contains("--at-discs"), "{e}");
    let auto = est(&tendon, "tendon", &["--model", "auto", "--at-discs"]);
    let e = String::from_utf8_lossy(&auto.stderr);
    assert!(!auto.status.success() && e.contains("--model dirac"), "{e}");
    let json = dir("at.json");
    let ok = est(&tendon, "tendon", &["--model", "dirac", "--at-discs", "--out", &json]);
    let e = String::from_utf8_lossy(&ok.stderr);
    assert!(ok.status.success(), "{e}");
    assert!(e.contains("prior: every force at a disc") && e.contains("at disc"), "{e}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).expect("reads")).expect("JSON");
    let prior = &v["prior"];
    assert_eq!(prior["at_discs"], true);
    assert_eq!(prior["discs_s_m"].as_array().expect("discs").len(), 10);
    let forces = prior["forces"].as_array().expect("forces");
    assert_eq!(forces.len(), v["loads"].as_array().expect("loads").len());
    for (f, l) in forces.iter().zip(v["loads"].as_array().expect("loads")) {
        let s = f["s_m"].as_f64().expect("s");
        assert!((s - l["s_m"].as_f64().expect("s")).abs() < 1e-12);
        let alts = f["alternatives"].as_array().expect("alternatives");
        let total: f64 = alts.iter().map(|a| a["weight"].as_f64().expect("weight")).sum();
        assert!((total - 1.0).abs() < 1e-12, "{total}");
        for k in ["disc", "s_m", "rss_m2", "delta_chi2", "weight", "magnitude_n"] {
            assert!(alts.iter().all(|a| !a[k].is_null()), "{k}");
        }
        // The spreads over the discs, Σ w_d (x_d − x)² / Σ w_d about the chosen disc's s and |c| …
        let own = alts.iter().find(|a| a["disc"] == f["disc"]).expect("its own disc");
        // … over the discs within the location's 95 % profile-likelihood set (Δχ² ≤ 3.84).
        let set: Vec<&serde_json::Value> =
            alts.iter().filter(|a| a["delta_chi2"].as_f64().unwrap_or(f64::INFINITY) <= 3.8415).collect();
        let mass: f64 = set.iter().map(|a| a["weight"].as_f64().unwrap_or(0.0)).sum();
        let spread = |k: &str, at: f64| {
            (set.iter()
                .map(|a| a["weight"].as_f64().unwrap_or(0.0) * (a[k].as_f64().unwrap_or(0.0) - at).powi(2))
                .sum::<f64>()
                / mass)
                .sqrt()
        };
        let m = own["magnitude_n"].as_f64().expect("|c|");
        assert!((m - l["magnitude_n"].as_f64().expect("|F|")).abs() <= 1e-9 * m, "the own disc's |c| is the load's");
        let ms = f["magnitude_spread_n"].as_f64().expect("spread");
        assert!((spread("magnitude_n", m) - ms).abs() <= 1e-12 + 1e-9 * ms);
        assert!((spread("s_m", s) - f["s_spread_m"].as_f64().expect("s spread")).abs() <= 1e-12);
    }
    // The magnitude's σ is the held one widened by the spread over the discs: at least the
    // spread; the location has none (a choice).
    for (l, f) in v["conditioning"]["loads"].as_array().expect("σ").iter().zip(forces) {
        let sd = l["magnitude_sd_n"].as_f64().expect("σ");
        assert!(l["s_sd_m"].is_null() && sd >= f["magnitude_spread_n"].as_f64().expect("spread"), "{sd}");
    }
    let plain = dir("plain.json");
    let ok = est(&tendon, "tendon", &["--model", "dirac", "--out", &plain]);
    assert!(ok.status.success());
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&plain).expect("reads")).expect("JSON");
    assert!(v.get("prior").is_none());
}

/// The prior's own checks, by name.
#[test]
fn the_prior_checks_its_discs() {
    let sc = robot(10, "", 1e-3);
    let gt = truth::solve(&sc).expect("solves");
    let p = problem(&sc, &gt, 1);
    let msg = |d: &[f64]| DiscPrior::new(&p, d).unwrap_err().to_string();
    assert!(msg(&[]).contains("[discs]"));
    assert!(msg(&[0.1, 0.5]).contains("(0, 0.27]"));
    assert!(msg(&[0.1, 0.1]).contains("distinct"));
    assert!(msg(&[0.005]).contains("keep-out"));
    let pr = DiscPrior::new(&p, &[0.005, 0.1, 0.2]).expect("prior");
    assert_eq!(pr.candidates_s_m(), vec![0.1, 0.2], "the disc within the keep-out is not a candidate");
}

/// The false-alarm rate on load-free shapes (a tendon, the discs and gravity, no external
/// force; 11 points, 1 mm, the noise told so that the count test is the χ² test): every force
/// found is a false alarm. The test is at α = 1 % per step; taking the best of the ten discs is
/// a selection, whose rate the Bonferroni bound D α = 10 % caps whatever the discs'
/// correlation. On 50 fresh seeds (101–150; the study's are 1–100) at most 5 false alarms (the
/// bound's mean): the study measured 1 in 400.
#[test]
fn the_false_alarm_rate_on_load_free_shapes_is_bounded() {
    let path = root().join("scenarios/sweeps/at_discs/unloaded_straight.toml");
    let sc = Scenario::from_path(&path).expect("scenario");
    let gt = truth::solve(&sc).expect("solves");
    let model = rodload::trial::TrialModel::Dirac { rule: CountRule::FTest { alpha: 0.01 }, max_forces: 6 };
    let told = rodload::trial::Told { noise: true, base: None, at_discs: true };
    let mut alarms = 0;
    for seed in 101..=150u64 {
        let mut spec = sc.observation;
        spec.seed = seed;
        let obs = truth::observe(&sc, &gt, &spec).expect("observes");
        let t = rodload::trial::run_told(&sc, &gt, &obs, &model, told).expect("estimates");
        if !t.estimate.is_empty() {
            alarms += 1;
            eprintln!("seed {seed}: {} forces", t.estimate.len());
        }
    }
    eprintln!("{alarms} false alarms in 50");
    assert!(alarms <= 5, "{alarms} false alarms in 50 load-free shapes");
}

/// The magnitude's σ at discs includes the doubt about the disc (`DiscChoice::averaged`). Where
/// the prior is false (`one_straight`: the force between discs 6 and 7, 11 points at 1 mm, the
/// noise estimated), the force goes to a disc and its magnitude moves to keep the moment: the
/// held σ (the location held) covered 13 % of the study's seeds. If σ² is the second moment of
/// the error about the estimate, Chebyshev bounds the coverage of ±2σ below by 75 %; on 10
/// fresh seeds (101–110; the study's are 1–30) a binomial test of that bound at a 1 % false
/// alarm rate refuses at 3 covered or fewer (P = 0.35 %).
#[test]
fn the_magnitude_sigma_covers_the_doubt_about_the_disc() {
    let sc = Scenario::from_path(&root().join("scenarios/tendon/one_straight.toml")).expect("scenario");
    let gt = truth::solve(&sc).expect("solves");
    let model = rodload::trial::TrialModel::Dirac { rule: CountRule::FTest { alpha: 0.01 }, max_forces: 6 };
    let told = rodload::trial::Told { noise: false, base: None, at_discs: true };
    let (mut covered, mut matched) = (0, 0);
    for seed in 101..=110u64 {
        let mut spec = sc.observation;
        spec.seed = seed;
        let obs = truth::observe(&sc, &gt, &spec).expect("observes");
        let t = rodload::trial::run_told(&sc, &gt, &obs, &model, told).expect("estimates");
        let (Some(Some(e)), Some(Some(normal))) = (t.score.matched.first(), t.truth_normal_n.first()) else {
            continue;
        };
        matched += 1;
        let (err, sd) = ((t.estimate[*e].force_n.norm() - normal).abs(), t.uncertainties[*e].magnitude_sd_n);
        eprintln!("seed {seed}: |F̂| − F_n = {:.1} mN, σ = {:.1} mN", err * 1e3, sd * 1e3);
        covered += usize::from(err <= 2.0 * sd);
    }
    eprintln!("{covered} of {matched} within 2σ");
    assert!(matched >= 8, "the force was matched on {matched} of 10 seeds");
    assert!(covered > 3, "{covered} of {matched} within 2σ");
}
