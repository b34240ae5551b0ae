//! Issue 25, part 2: two views on the command line, and the camera in the harness.
//!
//! References: the truth the renderer drew (the solved centreline, 2001 rows); the issue's
//! two-view target (3D centreline RMS ≤ 0.15 mm); closed forms of a pinhole camera told a
//! wrong focal length or position (a fronto-parallel plane: the points scale by 1/(1 + e)
//! about the principal ray's foot, or shift by the position error); the grid rules of the
//! sweep's other axes (a cell per value, ids unchanged without the axes).

use std::path::{Path, PathBuf};
use std::process::Command;

use nalgebra::{Matrix3, Vector2, Vector3};
use rodload::camera::{self, CameraFile};
use rodload::render::{self, CalibrationError, RenderSpec};
use rodload::scenario::Scenario;
use rodload::sweep::grid::{CameraMethod, CameraVariant, SweepSpec};

#[path = "support/scratch.rs"]
mod scratch;
use scratch::Scratch;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn rodload(args: &[&std::ffi::OsStr]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rodload")).args(args).output().expect("run rodload")
}

#[path = "support/polyline.rs"]
mod polyline;
use polyline::distance;

fn rms_to(truth: &[Vector3<f64>], points: &[Vector3<f64>]) -> (f64, f64) {
    let d: Vec<f64> = points.iter().map(|p| distance(truth, p)).collect();
    ((d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt(), d.iter().copied().fold(0.0, f64::max))
}

fn read_points(path: &Path) -> Vec<Vector3<f64>> {
    std::fs::read_to_string(path)
        .expect("points.csv")
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().expect("number")).collect();
            Vector3::new(v[0], v[1], v[2])
        })
        .collect()
}

/// `rodload extract` and `estimate --image` with two image/camera pairs: the paper camera and
/// the one 40° round the rod (scenarios/cameras/paper_1080p_side40.toml). The triangulated
/// centreline meets the issue's target (RMS ≤ 0.15 mm); the camera files swapped (each
/// photograph with the other's camera) are refused as disagreeing views; so are a count of
/// cameras that differs from the images' and the window method with two views.
#[test]
fn two_views_on_the_command_line() {
    let dir = Scratch::in_suite("camera_views", "cli");
    let sc_path = root().join("scenarios/paper/table2_test3.toml");
    let sc = Scenario::from_path(&sc_path).expect("scenario");
    let front = root().join("scenarios/cameras/paper_1080p.toml");
    let side = root().join("scenarios/cameras/paper_1080p_side40.toml");
    let mut truth = Vec::new();
    for (k, (cam, name)) in [(&front, "a.png"), (&side, "b.png")].into_iter().enumerate() {
        let c = CameraFile::from_path(cam).expect("camera").camera;
        let spec = RenderSpec { seed: 1 + k as u64, ..RenderSpec::default() };
        let (img, line) = render::render_scenario(&sc, &c, &spec).expect("render");
        img.save(dir.path(name)).expect("png");
        truth = line;
    }
    let (a, b, out) = (dir.path("a.png"), dir.path("b.png"), dir.path("points.csv"));
    let extract = |cams: &[&Path], extra: &[&str]| {
        let mut args: Vec<&std::ffi::OsStr> = vec!["extract".as_ref(), "--image".as_ref(), a.as_os_str()];
        args.extend(["--image".as_ref(), b.as_os_str()]);
        for c in cams {
            args.extend(["--camera".as_ref(), c.as_os_str()]);
        }
        args.extend(["--rod".as_ref(), sc_path.as_os_str(), "--out".as_ref(), out.as_os_str()]);
        args.extend(extra.iter().map(std::ffi::OsStr::new));
        rodload(&args)
    };
    let o = extract(&[&front, &side], &[]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(stderr.contains("two views triangulated") && stderr.contains("98 points"), "{stderr}");
    let points = read_points(&out);
    let (rms, worst) = rms_to(&truth, &points);
    eprintln!("two views on the CLI: RMS {:.4} mm, worst {:.4} mm", rms * 1e3, worst * 1e3);
    assert!(rms <= 0.15e-3, "RMS {:.4} mm", rms * 1e3);
    assert!((points[0] - sc.base.position_m).norm() <= 1e-3, "the first point is at the clamp");
    // The side camera told 1 mm off across the rod (its centre moved along world x): accepted
    // (within the clamp's tolerance), and the curve comes out shifted, not kinked at the clamp:
    // no spacing is more than 10 % over L/(N − 1).
    let side_cam = CameraFile::from_path(&side).expect("camera").camera;
    let off = CalibrationError { position_m: Vector3::new(1e-3, 0.0, 0.0), ..Default::default() }.told(&side_cam);
    let off_path = dir.write("side_off.toml", &off.to_toml());
    let o = extract(&[&front, &off_path], &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let shifted = read_points(&out);
    let h = sc.rod.length_m / (shifted.len() - 1) as f64;
    let widest = shifted.windows(2).map(|w| (w[1] - w[0]).norm()).fold(0.0, f64::max);
    assert!(widest <= 1.1 * h, "a spacing of {:.3} mm against h = {:.3} mm", widest * 1e3, h * 1e3);
    let (rms_off, _) = rms_to(&truth, &shifted);
    assert!(rms_off > 0.5e-3, "the pose error shows as a shift ({:.3} mm)", rms_off * 1e3);
    // Two photographs of different rods (the second view of Table II test 6, of Table I test 1):
    // the tips do not correspond, or the curve comes out longer than the rod.
    for (other, needle) in [("table2_test6", "match nothing"), ("table1_test01", "more than the rod's length_m")] {
        let sc = Scenario::from_path(&root().join(format!("scenarios/paper/{other}.toml"))).expect("scenario");
        let c = CameraFile::from_path(&side).expect("camera").camera;
        let (img, _) = render::render_scenario(&sc, &c, &RenderSpec::default()).expect("render");
        img.save(&b).expect("png");
        let o = extract(&[&front, &side], &[]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && stderr.contains("the two views disagree") && stderr.contains(needle),
            "{stderr}"
        );
    }
    let o = extract(&[&front], &[]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && stderr.contains("2 `--image` but 1 `--camera`"), "{stderr}");
    let o = extract(&[&front, &side], &["--method", "window"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && stderr.contains("two views") && !stderr.contains("panicked"), "{stderr}");
    let c = CameraFile::from_path(&side).expect("camera").camera;
    let (img, _) = render::render_scenario(&sc, &c, &RenderSpec { seed: 2, ..RenderSpec::default() }).expect("render");
    img.save(&b).expect("png");
    // extract, then estimate, in one command.
    let o = rodload(&[
        "estimate".as_ref(),
        "--rod".as_ref(),
        sc_path.as_os_str(),
        "--model".as_ref(),
        "dirac".as_ref(),
        "--image".as_ref(),
        a.as_os_str(),
        "--image".as_ref(),
        b.as_os_str(),
        "--camera".as_ref(),
        front.as_os_str(),
        "--camera".as_ref(),
        side.as_os_str(),
        "--points".as_ref(),
        dir.path("p2.csv").as_os_str(),
        "--quiet".as_ref(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(read_points(&dir.path("p2.csv")).len(), 98);
}

/// A camera looking square-on at the plane z = 0 from 0.5 m, without distortion.
fn square_on() -> camera::Camera {
    camera::Camera {
        image_size_px: [1920, 1080],
        focal_px: [2000.0, 2000.0],
        principal_point_px: [959.5, 539.5],
        distortion: camera::Distortion::default(),
        rotation: Matrix3::identity(),
        translation_m: Vector3::new(0.0, 0.0, 0.5),
    }
}

/// The calibration error told to the extractor, against the pinhole's closed forms on a
/// fronto-parallel plane: a focal length told (1 + e) times too long puts every point at
/// 1/(1 + e) of its distance from the principal ray's foot; a centre told Δ off (parallel to
/// the plane) moves every point by Δ.
#[test]
fn a_told_calibration_error_moves_the_points_as_the_pinhole_says() {
    let cam = square_on();
    let plane = camera::Plane { point_m: Vector3::zeros(), normal: Vector3::z() };
    let xs = [Vector3::new(0.1, -0.05, 0.0), Vector3::new(-0.12, 0.08, 0.0), Vector3::new(0.02, 0.1, 0.0)];
    let e = 0.01;
    let told = CalibrationError { focal_fraction: e, ..Default::default() }.told(&cam);
    let delta = Vector3::new(0.003, -0.002, 0.0);
    let moved = CalibrationError { position_m: delta, ..Default::default() }.told(&cam);
    assert!(CalibrationError::default().told(&cam) == cam);
    for x in xs {
        let px: Vector2<f64> = cam.project(&x).expect("in front");
        let p = told.back_project(px, &plane).expect("on the plane");
        assert!((p - x / (1.0 + e)).norm() < 1e-12, "{p} against {}", x / (1.0 + e));
        let q = moved.back_project(px, &plane).expect("on the plane");
        assert!((q - (x + delta)).norm() < 1e-12, "{q} against {}", x + delta);
    }
}

/// A photographed scenario is observed through its camera: its points lie on the true
/// centreline (the extraction's accuracy, ≤ 0.1 mm), the count is the scenario's, the clean
/// points are the truth at the extraction's arc lengths; the same scenario through the sweep's `views = 0`
/// cell is noise on points again.
#[test]
fn a_photographed_scenario_is_observed_through_its_camera() {
    let path = root().join("scenarios/paper/photographed/table1_test01.toml");
    let sc = Scenario::from_path(&path).expect("photographed scenario");
    assert_eq!(sc.cameras.len(), 1);
    assert!(sc.cameras[0].distractor);
    let gt = rodload::truth::solve(&sc).expect("solve");
    let obs = render::observe_scenario(&sc, &gt, &sc.observation).expect("photographed");
    assert_eq!(obs.points_m.len(), sc.observation.points);
    let dense: Vec<f64> = (0..2001).map(|i| sc.rod.length_m * i as f64 / 2000.0).collect();
    let truth = gt.positions(&sc, &dense).expect("truth");
    let (rms, worst) = rms_to(&truth, &obs.points_m);
    assert!(rms <= 0.03e-3 && worst <= 0.1e-3, "RMS {:.4} mm, worst {:.4} mm", rms * 1e3, worst * 1e3);
    // The clean points are the truth at the arc lengths the extraction measured (told to the
    // estimator), which lie within 0.1 mm of the even slots i L/(N − 1) the normal method
    // resamples at.
    let measured = obs.measured_s_m.as_ref().expect("a photograph's arc lengths");
    let i = obs.points_m.len() / 2;
    let s_i = sc.rod.length_m * i as f64 / (obs.points_m.len() - 1) as f64;
    assert!((measured[i] - s_i).abs() < 1e-4, "{} against {s_i}", measured[i]);
    assert!((obs.clean_m[i] - gt.positions(&sc, &[measured[i]]).expect("truth")[0]).norm() < 1e-12);
    // Another seed draws other sensor noise, so other points.
    let other = rodload::observe::ObservationSpec { seed: 2, ..sc.observation };
    assert!(render::observe_scenario(&sc, &gt, &other).expect("seed 2").points_m != obs.points_m);
    let points = CameraVariant { views: Some(0), ..Default::default() }.apply(&sc).expect("points");
    assert!(points.cameras.is_empty());
    let noisy = render::observe_scenario(&points, &gt, &sc.observation).expect("points");
    assert!(noisy == rodload::truth::observe(&sc, &gt, &sc.observation).expect("points"));
}

fn scenario_with(camera: &str) -> Result<Scenario, String> {
    let text = std::fs::read_to_string(root().join("scenarios/paper/table1_test01.toml")).expect("scenario");
    let path = root().join("scenarios/paper/photographed/test.toml");
    Scenario::from_toml_str(&format!("{text}\n{camera}"), &path).map_err(|e| e.to_string())
}

/// Bad `[camera]` tables are refused with the key and the fix named (no file is read but the
/// camera file, which is found relative to the scenario).
#[test]
fn bad_camera_tables_are_refused() {
    let ok = "[camera]\nfile = \"../../cameras/paper_1080p.toml\"\n";
    let sc = scenario_with(ok).expect("valid");
    assert_eq!(
        (sc.cameras[0].blur_px, sc.cameras[0].noise_dn, sc.cameras[0].method),
        (0.7, 2.0, camera::Method::Normal)
    );
    let two = "[[camera]]\nfile = \"../../cameras/paper_1080p.toml\"\n[[camera]]\nfile = \"../../cameras/paper_1080p_side40.toml\"\n";
    assert_eq!(scenario_with(two).expect("two views").cameras.len(), 2);
    for (table, needle) in [
        ("[camera]\nfile = \"nowhere.toml\"\n", "camera.file"),
        ("[camera]\nfile = \"../../cameras/paper_1080p.toml\"\nblur = 1\n", "unknown field `blur`"),
        ("[camera]\nfile = \"../../cameras/paper_1080p.toml\"\nmethod = \"skeleton\"\n", "\"normal\" or \"window\""),
        ("[camera]\nfile = \"../../cameras/paper_1080p.toml\"\nnoise_dn = -1\n", "camera.noise_dn"),
        ("[camera]\nfile = \"../../cameras/paper_1080p.toml\"\nposition_error_m = [5, 0, 0]\n", "in metres"),
        (&format!("{two}method = \"window\"\n"), "normal"),
        (&format!("{two}[[camera]]\nfile = \"../../cameras/paper_1080p.toml\"\n"), "3 tables"),
    ] {
        let e = scenario_with(table).expect_err(table);
        assert!(e.contains(needle), "{table}: {e}");
    }
    // Noise on points and a camera: one of them would be ignored.
    let text = std::fs::read_to_string(root().join("scenarios/paper/table1_test01.toml")).expect("scenario");
    let noisy = text.replace("seed = 1", "seed = 1\nnoise_sd_m = 5e-5");
    let e = Scenario::from_toml_str(&format!("{noisy}\n{ok}"), &root().join("scenarios/paper/photographed/t.toml"))
        .expect_err("noise and camera")
        .to_string();
    assert!(e.contains("observation.noise_sd_m") && e.contains("[camera]"), "{e}");
}

/// The camera axes expand into cells like the sweep's other axes: one cell per value, crossed
/// with the `cameras` entries; `views = 0` (no camera) is one cell whatever else is crossed;
/// a key set both as an axis and in an entry, and out-of-range values, are refused; the ids of
/// sweeps without camera axes are unchanged.
#[test]
fn camera_axes_expand_into_cells() {
    let plain = SweepSpec { model: rodload::sweep::grid::SweepModel::Dirac, ..Default::default() };
    assert_eq!(plain.cells()[0].id(), "dirac;tol_factor=1.3e0;noise_m=scenario;points=scenario");
    let spec = SweepSpec {
        camera_views: vec![0, 1, 2],
        camera_method: vec![CameraMethod::Normal, CameraMethod::Window],
        camera_blur_px: vec![0.7, 2.0],
        ..plain.clone()
    };
    spec.validate().expect("valid");
    let ids: Vec<String> = spec.cells().iter().map(|c| c.id()).collect();
    assert_eq!(ids.len(), 1 + 2 * 2 * 2, "{ids:?}");
    assert!(ids[0].ends_with(";camera_views=0"), "{}", ids[0]);
    assert!(ids.iter().any(|i| i.ends_with(";camera_views=2;camera_blur_px=2e0;camera_method=window")));
    let text = r#"
        [sweep]
        model = "dirac"
        camera_noise_dn = [2.0, 8.0]
        [[sweep.cameras]]
        focal_error_fraction = 0.01
        [[sweep.cameras]]
        resolution_scale = 0.5
    "#;
    let file: toml::Value = toml::from_str(text).expect("toml");
    let spec: SweepSpec = file["sweep"].clone().try_into().expect("sweep");
    assert_eq!(spec.cells().len(), 4);
    let bad = SweepSpec { camera_resolution_scale: vec![0.25], ..spec.clone() };
    assert!(bad.validate().unwrap_err().to_string().contains("set both"));
    let bad = SweepSpec { camera_views: vec![3], ..plain.clone() };
    assert!(bad.validate().unwrap_err().to_string().contains("camera_views"));
    let bad = SweepSpec { camera_blur_px: vec![-1.0], ..plain };
    assert!(bad.validate().unwrap_err().to_string().contains("blur_px"));
    // A camera cell needs a photographed scenario.
    let sc = Scenario::from_path(&root().join("scenarios/paper/table1_test01.toml")).expect("scenario");
    let e = CameraVariant { blur_px: Some(1.0), ..Default::default() }.apply(&sc).expect_err("no camera");
    assert!(e.to_string().contains("[camera]"), "{e}");
    // Two views from one camera: the second turned 40° round the base axis.
    let photo = Scenario::from_path(&root().join("scenarios/paper/photographed/table1_test01.toml")).expect("photo");
    let two = CameraVariant { views: Some(2), ..Default::default() }.apply(&photo).expect("two views");
    assert_eq!(two.cameras.len(), 2);
    let (c0, c1) = (two.cameras[0].camera.centre_m(), two.cameras[1].camera.centre_m());
    let angle = (c0.x.atan2(-c0.y) - c1.x.atan2(-c1.y)).abs();
    assert!((angle - 40f64.to_radians()).abs() < 1e-12, "{angle}");
}

/// A sweep over a photographed case: the camera cell and the `views = 0` (points) cell run on
/// the same truth and seed; the camera rows have no point noise (`noise_m` empty); a camera cell
/// on a scenario without `[camera]`, and a noise cell on a photographed one, are refused before
/// anything runs.
#[test]
fn a_camera_sweep_runs_and_refuses_cells_that_cannot_apply() {
    use rodload::sweep::{self, SweepOptions};
    let dir = Scratch::in_suite("camera_views", "sweep");
    let photo = root().join("scenarios/paper/photographed/table1_test14.toml");
    let spec = SweepSpec {
        scenarios: vec![photo.clone()],
        model: rodload::sweep::grid::SweepModel::Dirac,
        dirac_rule: vec![rodload::sweep::grid::DiracRule::Ftest],
        camera_views: vec![0, 1],
        ..Default::default()
    };
    let opts = SweepOptions { out: dir.path("out"), shard: None, jobs: Some(1), progress: false };
    let report = sweep::run(&spec, &opts).expect("sweep");
    assert_eq!((report.items, report.failed), (2, 0));
    let rows = rodload::sweep::rows::read(&dir.path("out/rows.csv")).expect("rows");
    let camera = rows.iter().find(|r| r.cell.ends_with(";camera_views=1")).expect("camera row");
    let points = rows.iter().find(|r| r.cell.ends_with(";camera_views=0")).expect("points row");
    assert_eq!(camera.noise_m, None);
    assert_eq!(points.noise_m, Some(8e-5));
    let plain = root().join("scenarios/paper/table1_test14.toml");
    let no_camera = SweepSpec { scenarios: vec![plain], camera_views: vec![1], ..spec.clone() };
    let e = sweep::run(&no_camera, &SweepOptions { out: dir.path("a"), ..opts.clone() }).expect_err("no camera");
    assert!(format!("{e:#}").contains("no [camera] table"), "{e:#}");
    let noisy = SweepSpec { noise_m: vec![4e-5], camera_views: vec![1], ..spec };
    let e = sweep::run(&noisy, &SweepOptions { out: dir.path("b"), ..opts }).expect_err("noise on a photograph");
    assert!(format!("{e:#}").contains("photographed"), "{e:#}");
}
