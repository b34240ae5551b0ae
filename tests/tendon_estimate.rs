//! Issue 28: tendons as known loads in the estimator. A tendon robot (scenarios/tendon/,
//! one straight tendon at 1.5 N, ten discs, one external force of 0.15 N at 0.17 m) observed at
//! 11 points with 1 mm noise: with the tendon known, the fit finds one force where it is, as
//! large as it is (within 3 of its own σ); estimated as if the tendon were not there, the same
//! shapes are explained by a force elsewhere and a clamp turned by degrees.

use std::path::Path;

use rodload::rod::LoadSet;
use rodload::scenario::Scenario;
use rodload::trial::{normal_parts, truth_forces};
use rodload::truth;
use rodload_estimate::{Estimator, Model};

fn scenario(rel: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(rel);
    Scenario::from_path(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn known_tendon_recovers_the_external_force() {
    let sc = scenario("tendon/one_straight.toml");
    let gt = truth::solve(&sc).expect("solves");
    let truth_loads = truth_forces(&gt);
    // The disc weights are known loads, not among the true unknowns.
    assert_eq!(truth_loads.len(), 1);
    let s_true = truth_loads[0].s_m;
    // The point-force model fits forces normal to the rod: compare with the true force's part
    // normal to the rod there.
    let f_true = normal_parts(&sc, &gt, &truth_loads)[0].expect("the true rod sampled");
    let setup = sc.fit_setup(false).expect("setup");
    assert_eq!(setup.known.tendons().len(), 1);
    assert_eq!(setup.known.point_loads().len(), 10, "the discs' weights are known");
    let mut right = 0;
    let seeds = 1..=6u64;
    let mut without_tendon_tilt = f64::INFINITY;
    for seed in seeds.clone() {
        let mut spec = sc.observation;
        spec.seed = seed;
        let obs = truth::observe(&sc, &gt, &spec).expect("observes");
        let e = Estimator::from_setup(setup.clone()).estimate(&obs.points_m, &Model::dirac()).expect("estimates");
        assert!(e.converged, "seed {seed}");
        if e.terms == 1 {
            let l = &e.loads[0];
            let (s_sd, f_sd) = (l.s_sd_m.expect("σ_s"), l.magnitude_sd_n.expect("σ_F"));
            eprintln!(
                "seed {seed}: s = {:.1} ± {:.1} mm (true {:.1}), |F| = {:.3} ± {:.3} N (true normal part {f_true:.3}), RMS {:.2} mm",
                1e3 * l.s_m,
                1e3 * s_sd,
                1e3 * s_true,
                l.magnitude_n,
                f_sd,
                1e3 * e.rms_m
            );
            assert!((l.s_m - s_true).abs() < 3.0 * s_sd, "seed {seed}: s {} vs {s_true}", l.s_m);
            assert!((l.magnitude_n - f_true).abs() < 3.0 * f_sd, "seed {seed}: |F| {} vs {f_true}", l.magnitude_n);
            right += 1;
        } else {
            eprintln!("seed {seed}: {} forces", e.terms);
        }
        // The contrast: the same points with the tendon unknown (only gravity and the discs).
        let mut blind = setup.clone();
        blind.known = LoadSet::new(
            sc.rod.length_m,
            setup.known.point_loads().to_vec(),
            setup.known.distributed_loads().to_vec(),
            *setup.known.tip(),
        )
        .expect("loads");
        let b = Estimator::from_setup(blind).estimate(&obs.points_m, &Model::dirac()).expect("estimates");
        let tilt = b.base.rotation.column(2).angle(&nalgebra::Vector3::z()).to_degrees();
        let off = b.loads.iter().map(|l| (l.s_m - s_true).abs()).fold(f64::INFINITY, f64::min);
        eprintln!(
            "seed {seed} without the tendon: {} forces, nearest {:.0} mm off, base tilted {tilt:.1}°, RMS {:.2} mm ({:.1} × the fit with it)",
            b.terms,
            1e3 * off,
            1e3 * b.rms_m,
            b.rms_m / e.rms_m
        );
        // Visibly wrong: the wrong count, a force far from the true one, or a much worse fit;
        // and the clamp's registration turned to absorb the tendon's bend.
        assert!(b.terms != 1 || off > 0.05 || b.rms_m > 1.5 * e.rms_m, "seed {seed}: {b:?}");
        without_tendon_tilt = without_tendon_tilt.min(tilt);
    }
    assert!(right >= 5, "{right} of 6 seeds found one force");
    assert!(without_tendon_tilt > 3.0, "{without_tendon_tilt}°");
}

/// The harness's other tendon robots (scenarios/tendon/): a helical tendon with a force at a
/// disc (15 points, 2 mm), two tendons, one ending mid-rod, with a force between discs (21
/// points, 0.5 mm). The point-force model fits forces normal to the rod, so the magnitude is
/// compared with the true force's part normal to the rod there.
#[test]
fn tendon_scenarios_are_estimated_at_their_loads() {
    for rel in ["tendon/one_helical.toml", "tendon/two_tendons.toml"] {
        let sc = scenario(rel);
        let gt = truth::solve(&sc).expect("solves");
        let t = truth_forces(&gt);
        assert_eq!(t.len(), 1, "{rel}");
        let normal = normal_parts(&sc, &gt, &t)[0].expect("the true rod sampled");
        let e = Estimator::from_setup(sc.fit_setup(false).expect("setup"))
            .estimate(&gt.observation.points_m, &Model::dirac())
            .expect("estimates");
        assert_eq!(e.terms, 1, "{rel}: {e:?}");
        let l = &e.loads[0];
        let (s_sd, f_sd) = (l.s_sd_m.expect("σ_s"), l.magnitude_sd_n.expect("σ_F"));
        eprintln!(
            "{rel}: s = {:.1} ± {:.1} mm (true {:.1}), |F| = {:.3} ± {:.3} N (true normal part {normal:.3})",
            1e3 * l.s_m,
            1e3 * s_sd,
            1e3 * t[0].s_m,
            l.magnitude_n,
            f_sd
        );
        assert!((l.s_m - t[0].s_m).abs() < 3.0 * s_sd, "{rel}");
        assert!((l.magnitude_n - normal).abs() < 3.0 * f_sd, "{rel}");
    }
}

/// A tabulated routing as a known load: `one_helical.toml`'s helix given as a `route` table of
/// 55 rows (every 5 mm) estimates the same force from the same points as the helix itself. The
/// table's shape differs from the helix's by the spline's error (tests/tendon_route.rs: 5e-7 L
/// at 33 rows and 2e-8 L at 65 for a full turn, so about 1e-8 m here), against 2 mm of noise: the
/// fits differ by about 1e-8/2e-3 = 5e-6 of their σ, asserted below 1e-4 σ (measured 5e-7 σ).
#[test]
fn tabulated_routing_is_a_known_load() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/tendon/one_helical.toml");
    let text = std::fs::read_to_string(&path).expect("read");
    let sc = scenario("tendon/one_helical.toml");
    let helix = sc.loads.tendons()[0].clone();
    let l = sc.rod.length_m;
    let rows: Vec<String> = (0..55)
        .map(|i| {
            let s = l * i as f64 / 54.0;
            let r = helix.route(s).r;
            format!("[{s:e}, {:e}, {:e}]", r.x, r.y)
        })
        .collect();
    let table_text = text
        .replace("offset_m = 0.008\n", &format!("route = [{}]\n", rows.join(", ")))
        .replace("angle_deg = 30.0\n", "")
        .replace("angle_rate_deg_per_m = 1333.3\n", "");
    let tab = Scenario::from_toml_str(&table_text, &path).expect("the tabulated scenario");
    assert!(tab.loads.tendons()[0].table.is_some());
    let gt = truth::solve(&sc).expect("solves");
    let points = &gt.observation.points_m;
    let fit = |s: &Scenario| {
        let e = Estimator::from_setup(s.fit_setup(false).expect("setup"))
            .estimate(points, &Model::dirac())
            .expect("estimates");
        assert_eq!(e.terms, 1);
        e
    };
    let (a, b) = (fit(&sc), fit(&tab));
    let (la, lb) = (&a.loads[0], &b.loads[0]);
    let (s_sd, f_sd) = (la.s_sd_m.expect("σ_s"), la.magnitude_sd_n.expect("σ_F"));
    eprintln!(
        "helix: {:.2} mm, {:.4} N; table of 55 rows: {:.2} mm, {:.4} N (differences {:.1e} σ_s, {:.1e} σ_F); RMS {:.4} vs {:.4} mm",
        1e3 * la.s_m,
        la.magnitude_n,
        1e3 * lb.s_m,
        lb.magnitude_n,
        (la.s_m - lb.s_m).abs() / s_sd,
        (la.magnitude_n - lb.magnitude_n).abs() / f_sd,
        1e3 * a.rms_m,
        1e3 * b.rms_m
    );
    assert!((la.s_m - lb.s_m).abs() < 1e-4 * s_sd);
    assert!((la.magnitude_n - lb.magnitude_n).abs() < 1e-4 * f_sd);
}
