//! The automatic choices by BIC (issue 15 items 3 and 4): `--model auto` and `--terms auto`,
//! against the true load class of forward-model scenarios (point loads of the paper's tables,
//! distributed loads of scenarios/stress) and the true base force.

use std::path::Path;
use std::process::Command;

use rodload::estimate::auto::FourierVariant;
use rodload::estimate::problem::FourierPenalty;
use rodload::estimate::selection::DEFAULT_ALPHA;
use rodload::scenario::Scenario;
use rodload::trial::{self, Trial, TrialModel};
use rodload::truth;

fn scenario(rel: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(rel);
    Scenario::from_path(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

const AUTO: TrialModel =
    TrialModel::Auto { alpha: DEFAULT_ALPHA, max_forces: 6, order: 21, penalty: FourierPenalty::DEFAULT };

/// One trial of `model` on noise draw `seed` of `sc`.
fn trial(sc: &Scenario, seed: u64, model: &TrialModel) -> Trial {
    let gt = truth::solve(sc).expect("solves");
    let mut spec = sc.observation;
    spec.seed = seed;
    let obs = truth::observe(sc, &gt, &spec).expect("observes");
    trial::run(sc, &gt, &obs, model).expect("estimates")
}

/// Issue 15 target: `--model auto` picks point forces on one and two point loads (the paper's
/// 24 cases, one noise draw each; ≥ 95 %, as for the count of the sequential procedure).
#[test]
fn auto_picks_point_forces_on_the_paper_loads() {
    let mut cases: Vec<String> = (1..=18).map(|t| format!("paper/table1_test{t:02}.toml")).collect();
    cases.extend((1..=6).map(|t| format!("paper/table2_test{t}.toml")));
    let mut fourier = Vec::new();
    for c in &cases {
        let t = trial(&scenario(c), 1, &AUTO);
        let s = t.selection.as_ref().expect("auto reports its selection");
        assert_eq!(s.candidates[0].model, "dirac");
        assert!(s.candidates.len() >= 2);
        if s.chosen != "dirac" {
            fourier.push(c.clone());
        }
    }
    assert!(fourier.len() as f64 <= 0.05 * cases.len() as f64, "auto chose Fourier on {fourier:?}");
}

/// Issue 15 target: `--model auto` picks the distributed model on distributed loads. With the
/// clamp's pose known (the paper's calibrated fixture), also the base force within 5 % on the
/// uniform, ramp and smooth-bump loads. (With a fitted base the base force of a distributed load
/// is not determined to 5 %: docs/model-selection.md.)
#[test]
fn auto_picks_the_distributed_model_on_distributed_loads() {
    for (case, known_base) in [
        ("stress/stress09_uniform.toml", false),
        ("stress/stress11_ramp.toml", false),
        ("stress/stress09_uniform.toml", true),
        ("stress/stress11_ramp.toml", true),
        ("stress/stress13_bump.toml", true),
    ] {
        let mut sc = scenario(case);
        sc.base_known = known_base;
        let gt = truth::solve(&sc).expect("solves");
        let true_n = gt.solution.base_force_n.norm();
        for seed in 1..=2 {
            let t = trial(&sc, seed, &AUTO);
            let s = t.selection.as_ref().expect("selection");
            assert_eq!(s.chosen, "fourier", "{case} (known base {known_base}) seed {seed}: {:?}", s.candidates);
            if known_base {
                let rel = t.base_force_n() / true_n - 1.0;
                assert!(rel.abs() <= 0.05, "{case} seed {seed}: base force {:+.1}%", 100.0 * rel);
            }
        }
    }
}

/// `--terms auto` keeps the sparse order-21 fit on point loads: the same fit as `--terms 21`
/// (the smooth candidates need positive evidence, ΔBIC ≥ 2, to displace it).
#[test]
fn terms_auto_keeps_the_sparse_fit_on_point_loads() {
    for c in ["paper/table1_test01.toml", "paper/table1_test10.toml", "paper/table2_test3.toml"] {
        let sc = scenario(c);
        let penalty = FourierPenalty::DEFAULT;
        let fixed = trial(&sc, 1, &TrialModel::Fourier { order: 21, penalty });
        let auto = trial(&sc, 1, &TrialModel::FourierAuto { order: 21, penalty });
        let s = auto.selection.as_ref().expect("selection");
        let chosen = &s.candidates[s.chosen_candidate];
        assert_eq!((chosen.terms, chosen.variant), (21, Some(FourierVariant::Sparse)), "{c}");
        assert_eq!(fixed.resultant_n, auto.resultant_n, "{c}: the same fit");
        assert_eq!(fixed.rms_m, auto.rms_m, "{c}");
    }
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rodload"))
}

/// The CLI contract: `--model auto` writes the chosen model's JSON with `model` set to the
/// choice and `selection` = {chosen, criterion, candidates: [{model, terms, score, rms_m}]};
/// `--terms auto` is accepted; `--model auto --terms K` is refused with its reason.
#[test]
fn cli_auto_writes_its_selection() {
    let dir = std::env::temp_dir().join(format!("rodload-model-choice-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    let sc = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/stress/stress11_ramp.toml");
    let o = bin().args(["simulate"]).arg(&sc).arg("--out").arg(&dir).output().expect("simulate");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let points = dir.join("points.csv");
    let estimate = |extra: &[&str]| {
        bin()
            .args(["estimate", "--quiet", "--rod"])
            .arg(&sc)
            .arg("--points")
            .arg(&points)
            .args(extra)
            .output()
            .expect("runs")
    };
    let o = estimate(&["--model", "auto"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    let sel = &v["selection"];
    assert_eq!(sel["criterion"], "bic");
    assert_eq!(v["model"], sel["chosen"]);
    let candidates = sel["candidates"].as_array().expect("candidates");
    assert!(candidates.iter().any(|c| c["model"] == "dirac") && candidates.iter().any(|c| c["model"] == "fourier"));
    for c in candidates {
        for key in ["model", "terms", "score", "rms_m"] {
            assert!(!c[key].is_null(), "candidate lacks {key}: {c}");
        }
    }
    let chosen = &candidates[sel["chosen_candidate"].as_u64().expect("index") as usize];
    assert_eq!(chosen["terms"], v["terms"]);
    let o = estimate(&["--model", "fourier", "--terms", "auto"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    assert_eq!(v["model"], "fourier");
    assert!(v["selection"]["candidates"].as_array().is_some_and(|c| c.len() > 1));
    let o = estimate(&["--model", "fourier", "--terms", "21"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    assert!(v.get("selection").is_none() && v["terms"] == 21, "an explicit order is kept");
    let o = estimate(&["--model", "auto", "--terms", "2"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("chooses both"));
    let o = estimate(&["--model", "fourier", "--terms", "many"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("neither `auto` nor a count"));
    let _ = std::fs::remove_dir_all(&dir);
}
