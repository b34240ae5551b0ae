//! Issue 17 ("first contact"): the checks of a user's points before a fit never refuse the
//! observations of a bundled scenario (any seed, noise level or point count), and do catch
//! the same points reversed (tip first) or with the wrong rod length.

use std::path::{Path, PathBuf};

use rodload::estimate::observed::ObservedPoints;
use rodload::scenario::Scenario;
use rodload::truth;

fn bundled() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut files = Vec::new();
    for dir in [root.clone(), root.join("paper"), root.join("tuning")] {
        let mut here: Vec<PathBuf> = std::fs::read_dir(&dir)
            .expect("read scenarios")
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        here.sort();
        files.extend(here);
    }
    assert!(files.len() >= 30, "found {} scenarios", files.len());
    files
}

#[test]
fn issue_17_preflight_accepts_bundled_observations_and_catches_them_reversed() {
    let mut reversed_caught = 0;
    let mut reversed_tried = 0;
    for f in bundled() {
        let sc = Scenario::from_path(&f).expect("scenario");
        let l = sc.rod.length_m;
        let gt = truth::solve(&sc).expect("solve");
        let straight_at_rest = sc.rod.precurvature_rad_per_m.norm() == 0.0;
        // The sweeps' noise levels and point counts, a few seeds.
        for (noise, points, seed) in [(None, None, 1), (Some(4e-5), Some(50), 2), (Some(1.6e-4), Some(134), 3)] {
            let mut spec = sc.observation;
            spec.seed = seed;
            if let Some(n) = noise {
                spec.noise_sd_m = n;
            }
            if let Some(p) = points {
                spec.points = p;
            }
            let obs = truth::observe(&sc, &gt, &spec).expect("observe");
            let name = format!("{} (noise {:?}, {:?} points, seed {seed})", sc.name, noise, points);
            let ok =
                ObservedPoints::new(obs.points_m.clone(), l, &name).unwrap_or_else(|e| panic!("{name}: refused: {e}"));
            ok.check_shape(&name, l, straight_at_rest, false).unwrap_or_else(|e| panic!("{name}: refused: {e}"));
            // The clean shape tells whether the rod bends at all (a reversed straight rod is fine).
            let clean = &obs.clean_m;
            let axis = (clean[clean.len() - 1] - clean[0]).normalize();
            let bend =
                clean.iter().map(|q| (q - clean[0] - axis * (q - clean[0]).dot(&axis)).norm()).fold(0.0, f64::max);
            // Expected to be caught: the clamp end turns well beyond 1.5 × the tip end + margin.
            let (t_base, t_tip, margin) = rodload::estimate::observed::end_turns_rad(&obs.points_m);
            let clear = t_base > 1.5 * t_tip + 2.0 * margin;
            if straight_at_rest && bend > 0.02 * l {
                reversed_tried += 1;
                let mut rev = obs.points_m.clone();
                rev.reverse();
                let rev = ObservedPoints::new(rev, l, &name).expect("reversed points pass the span checks");
                match rev.check_shape(&name, l, true, false) {
                    Err(e) => {
                        assert!(e.to_string().contains("tip-first: reverse them"), "{name}: {e}");
                        reversed_caught += 1;
                    }
                    Ok(()) if clear => panic!("{name}: reversed points with a clear signature not caught"),
                    Ok(()) => eprintln!(
                        "{name}: reversed points not recognised as tip-first: {:?}",
                        rodload::estimate::observed::end_turns_rad(&rev.points_m)
                    ),
                }
            }
            // The wrong length: 1.0, 0.25 and 150 (millimetres) for 0.2 m of points.
            for wrong in [5.0 * l, 1.25 * l, 750.0 * l] {
                let e = ObservedPoints::new(obs.points_m.clone(), wrong, &name).expect_err("wrong length refused");
                assert!(e.to_string().contains("length_m"), "{name}, L = {wrong}: {e}");
            }
        }
    }
    // Misses (printed above) are point sets whose clamp end barely bends.
    eprintln!("{reversed_caught} of {reversed_tried} reversed point sets caught");
    assert!(
        reversed_caught * 10 >= reversed_tried * 8,
        "{reversed_caught} of {reversed_tried} reversed point sets caught"
    );
}
