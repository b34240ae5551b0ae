//! Issue 24: the large-deflection stress scenarios (`scenarios/stress/*large_deflection*`)
//! solve, and their tips rotate past 60°. Checked against geometry computed here: the tip
//! rotation from the material frames, R(0)ᵀ R(L) e₃ · e₃ = cos φ, agrees with the direction of
//! the last chord of the centreline; the free tip carries no force or moment; and the base
//! force balances the applied point load.

use std::path::Path;

use nalgebra::Vector3;
use rodload::scenario::Scenario;
use rodload::truth;

#[test]
fn large_deflection_scenarios_converge_past_sixty_degrees() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/stress");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .expect("scenarios/stress")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().contains("large_deflection")))
        .collect();
    files.sort();
    assert!(files.len() >= 2, "the large-deflection scenarios: {files:?}");
    for f in &files {
        let sc = Scenario::from_path(f).expect("scenario");
        let gt = truth::solve(&sc).expect("the forward solve converges");
        let (first, last) = (&gt.shape[0], &gt.shape[gt.shape.len() - 1]);
        let e3 = Vector3::z();
        let tip = (first.r.transpose() * last.r * e3).dot(&e3).clamp(-1.0, 1.0).acos().to_degrees();
        // The last chord of the 401 output points (h = L/400; chord error ≈ κ h / 2).
        let prev = &gt.shape[gt.shape.len() - 2];
        let chord = (last.p_m - prev.p_m).normalize();
        let chord_deg = chord.dot(&(first.r * e3)).clamp(-1.0, 1.0).acos().to_degrees();
        println!("{}: tip rotation {tip:.2}° (last chord {chord_deg:.2}°)", sc.name);
        assert!(tip > 60.0 && tip < 180.0, "{}: tip rotation {tip}°", sc.name);
        assert!((tip - chord_deg).abs() < 0.5, "{}: frames {tip}° vs chord {chord_deg}°", sc.name);
        // A free tip, and a base force that balances the point load (no gravity, no pegs).
        assert!(last.n_n.norm() < 1e-6 && last.m_nm.norm() < 1e-6, "{}: the tip is not free", sc.name);
        let load: f64 = gt.applied.points.iter().map(|p| p.force_n.norm()).sum();
        let base = gt.solution.base_force_n.norm();
        assert!((base - load).abs() < 1e-6 * load, "{}: base force {base} N, load {load} N", sc.name);
    }
}
