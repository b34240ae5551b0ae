//! Issue 28 item 4: a bound on every point force's magnitude (`estimate --max-force-n F`),
//! a constraint of the Levenberg–Marquardt fit. References: the noise-free shape of two hung
//! weights (the bound inactive: the truth; active: |F| = F_max exactly, `at_bound`), the
//! conditional variance against the inverse of the reduced information matrix, and the CLI's
//! refusals.

use std::path::Path;
use std::process::Command;

use nalgebra::{DMatrix, DVector, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rodload::scenario::Scenario;
use rodload::truth;
use rodload_estimate::conditioning::held_sd;
use rodload_estimate::layout::ModelKind;
use rodload_estimate::pipeline::{DiracCount, dirac};
use rodload_estimate::{FitProblem, LmOptions};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The noise-free two hung weights (0.1 N at 0.1 m, 0.05 N at 0.22 m) at 11 points, the clamp
/// known, every force at most `bound` N, along (0, 0, −1) if `directed`.
fn hung_weights(bound: Option<f64>, directed: bool) -> FitProblem {
    let path = root().join("scenarios/tendon/slack_two_weights.toml");
    let text = std::fs::read_to_string(&path).expect("reads").replace("noise_sd_m = 1e-3", "noise_sd_m = 0.0");
    let sc = Scenario::from_toml_str(&text, &path).expect("parses");
    let gt = truth::solve(&sc).expect("solves");
    let obs = truth::observe(&sc, &gt, &sc.observation).expect("observes");
    let mut p = rodload::trial::fit_problem(&sc, &obs).expect("problem");
    p.base_known = true;
    p.max_force_n = bound;
    p.direction = directed.then(|| Vector3::new(0.0, 0.0, -1.0));
    p
}

/// A bound above both weights (0.2 N, 2 × the larger) changes nothing: the noise-free fit
/// recovers them to 1e-5 (the point forces' model holds exactly; with the local components the
/// axial part of each weight is left to the registration-free fit's shape, so sliding forces
/// are compared with their own unbounded fit instead).
#[test]
fn an_inactive_bound_leaves_the_fit_alone() {
    let opts = LmOptions::default();
    for directed in [true, false] {
        let free = dirac(&hung_weights(None, directed), DiracCount::Fixed(2), &opts).expect("fits");
        let bounded = dirac(&hung_weights(Some(0.2), directed), DiracCount::Fixed(2), &opts).expect("fits");
        for (a, b) in free.seq.fit.forces.iter().zip(&bounded.seq.fit.forces) {
            let rel = (a.force_n - b.force_n).norm() / a.force_n.norm();
            eprintln!(
                "directed {directed}: s {:.6} m, |F| {:.6} N: bounded against free {rel:.1e}",
                b.s_m,
                b.force_n.norm()
            );
            assert!(rel < 1e-5 && (a.s_m - b.s_m).abs() < 1e-5, "{a:?} {b:?}");
        }
        if directed {
            let f = &bounded.seq.fit.forces;
            assert!((f[0].force_n.z + 0.1).abs() < 1e-6 && (f[1].force_n.z + 0.05).abs() < 1e-6, "{f:?}");
        }
    }
}

/// A bound below both weights (0.06 N): both forces end on it, |F| = F_max to 1e-12, the fit
/// converged, its RMS above the unbounded fit's (the bound is false here), each force's
/// magnitude σ zero (held) and its location σ finite and positive (the free directions).
#[test]
fn an_active_bound_holds_the_forces_on_it() {
    let opts = LmOptions::default();
    for directed in [true, false] {
        let p = hung_weights(Some(0.06), directed);
        let d = dirac(&p, DiracCount::Fixed(2), &opts).expect("fits");
        let free = dirac(&hung_weights(None, directed), DiracCount::Fixed(2), &opts).expect("fits");
        let fit = &d.seq.fit;
        eprintln!(
            "directed {directed}: {:?}, RMS {:.3e} m (unbounded {:.3e} m), {:?}",
            fit.forces.iter().map(|f| (f.s_m, f.force_n.norm())).collect::<Vec<_>>(),
            fit.rms_m(),
            free.seq.fit.rms_m(),
            fit.report.termination
        );
        assert!(d.converged, "{:?}", fit.report.termination);
        assert!(fit.rms_m() > 10.0 * free.seq.fit.rms_m().max(1e-7));
        for k in 0..2 {
            assert!(p.at_force_bound(&fit.layout, &fit.params.globals, k));
        }
        for f in &fit.forces {
            assert!((f.force_n.norm() - 0.06).abs() < 1e-12, "{f:?}");
        }
        let unc = d.uncertainty.as_ref().expect("σ");
        for l in &unc.loads {
            assert!(l.magnitude_sd_n == 0.0, "{l:?}");
            assert!(l.s_sd_m.is_some_and(|s| s > 0.0 && s.is_finite()), "{l:?}");
        }
    }
}

/// The projection: (c_x, c_y) onto the disc of radius F_max (direction kept), a directed
/// force's a onto [−F_max, F_max]; feasible parameters are left alone (None).
#[test]
fn forces_are_projected_onto_the_bound() {
    for directed in [false, true] {
        let p = hung_weights(Some(0.5), directed);
        let lay = p.layout(ModelKind::Dirac { forces: 2 });
        let mut g = DVector::zeros(lay.globals_len());
        let (first, second) = lay.component_columns(0);
        g[first] = 0.6;
        if let Some(j) = second {
            g[j] = -0.8;
        }
        g[lay.component_columns(1).0] = -0.3;
        let q = p.project_forces(&lay, &g).expect("outside");
        let (c1, c2) = lay.components(&q, 0);
        assert!((c1.hypot(c2) - 0.5).abs() < 1e-15 && (c1 * g[first].signum()) > 0.0, "{q:?}");
        if directed {
            assert_eq!(c1, 0.5);
        } else {
            assert!((c1 - 0.3).abs() < 1e-15 && (c2 + 0.4).abs() < 1e-15);
        }
        assert_eq!(lay.components(&q, 1), lay.components(&g, 1));
        assert!(p.project_forces(&lay, &q).is_none());
    }
}

/// [`held_sd`] (the conditional σ by polarisation of a σ function) against the inverse of the
/// information matrix F with the held coordinate's row and column removed: for Σ = F⁻¹ and a
/// held coordinate u = e_j, the σ of vᵀx (v_j = 0) with x_j fixed is (vᵀ (F_{−j})⁻¹ v)^½.
#[test]
fn held_sigma_is_the_reduced_information_inverse() {
    let mut rng = ChaCha8Rng::seed_from_u64(28);
    for _ in 0..20 {
        let n = rng.random_range(3..8);
        let a = DMatrix::from_fn(n + 3, n, |_, _| rng.random_range(-1.0..1.0));
        let info = a.transpose() * &a + DMatrix::identity(n, n) * 0.1;
        let cov = info.clone().try_inverse().expect("SPD");
        let sd = |v: &DVector<f64>| v.dot(&(&cov * v)).sqrt();
        let j = rng.random_range(0..n);
        let mut v = DVector::from_fn(n, |_, _| rng.random_range(-1.0..1.0));
        v[j] = 0.0;
        let held = held_sd(&sd, &v, &[DVector::from_fn(n, |i, _| if i == j { 1.0 } else { 0.0 })]);
        let keep: Vec<usize> = (0..n).filter(|&i| i != j).collect();
        let reduced = DMatrix::from_fn(n - 1, n - 1, |r, c| info[(keep[r], keep[c])]);
        let vr = DVector::from_fn(n - 1, |r, _| v[keep[r]]);
        let reference = vr.dot(&(reduced.try_inverse().expect("SPD") * &vr)).sqrt();
        assert!((held - reference).abs() < 1e-9 * reference, "{held} against {reference}");
        assert!(held <= sd(&v) * (1.0 + 1e-12));
    }
}

/// Bad bounds and unsupported combinations are refused, each message naming `--max-force-n`.
#[test]
fn bad_bounds_and_combinations_are_refused() {
    let rod = root().join("scenarios/tendon/slack_two_weights.toml");
    // Refused before the points are read.
    let points = root().join("examples/nitinol/points.csv");
    let cases: [(&[&str], &str); 5] = [
        (&["--model", "dirac", "--max-force-n", "0"], "> 0"),
        (&["--model", "dirac", "--max-force-n=-1"], "> 0"),
        (&["--model", "dirac", "--max-force-n", "nan"], "finite"),
        (&["--model", "fourier", "--max-force-n", "1"], "--model dirac"),
        (&["--model", "dirac", "--at-discs", "--max-force-n", "1"], "--at-discs"),
    ];
    for (args, needle) in cases {
        let out = Command::new(env!("CARGO_BIN_EXE_rodload"))
            .args(["estimate", "--rod"])
            .arg(&rod)
            .arg("--points")
            .arg(&points)
            .args(args)
            .arg("--quiet")
            .output()
            .expect("runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} accepted");
        assert!(err.contains("--max-force-n") && err.contains(needle), "{args:?}: {err}");
    }
}
