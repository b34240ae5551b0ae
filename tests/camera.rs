//! Photographs in, points out (issue 25): render → extract returns the known centreline, and
//! every bad input is refused with the fix named.
//!
//! The references are the truth the renderer drew (the solved centreline, 2001 rows) and the
//! issue's targets, which are the thresholds: on the paper's 1920×1080 setup (0.28 mm/px)
//! the centreline RMS ≤ 0.03 mm (about 0.1 px) and the worst point ≤ 0.1 mm, the arc covered
//! within 2 mm of the tip (and the last point within one rod width of it), a distractor never
//! taken. The paper's sliding window is held to its own rule: its binary-mask centroids err by
//! under half a pixel RMS (0.14 mm) and one pixel at worst across the rod (quantisation, and a
//! window of ~4 mm cutting a bend of ~30 mm radius off-centre by ℓ²/12R ≈ 0.04 mm).

use std::path::{Path, PathBuf};
use std::process::Command;

use nalgebra::Vector3;
use rodload::camera::{self, CameraFile, ColourRange, ExtractOptions, Method};
use rodload::commands::extract::rod_geometry;
use rodload::render::{self, RenderSpec};
use rodload::scenario::Scenario;

#[path = "support/scratch.rs"]
mod scratch;
use scratch::Scratch;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn camera(name: &str) -> CameraFile {
    CameraFile::from_path(&root().join("scenarios/cameras").join(name)).expect("camera file")
}

fn scenario(name: &str) -> Scenario {
    Scenario::from_path(&root().join("scenarios/paper").join(name)).expect("scenario")
}

#[path = "support/polyline.rs"]
mod polyline;
use polyline::distance;

struct Score {
    rms_m: f64,
    worst_m: f64,
    tip_m: f64,
    arc_err_m: f64,
}

fn score(truth: &[Vector3<f64>], ex: &camera::Extraction, length_m: f64) -> Score {
    let d: Vec<f64> = ex.points_m.iter().map(|p| distance(truth, p)).collect();
    let tip = truth.last().expect("truth");
    Score {
        rms_m: (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt(),
        worst_m: d.iter().copied().fold(0.0, f64::max),
        tip_m: (ex.points_m.last().expect("points") - tip).norm(),
        arc_err_m: ex.arc_m - length_m,
    }
}

#[test]
fn render_then_extract_returns_the_known_centreline() {
    let cam = camera("paper_1080p.toml");
    let spec = RenderSpec { distractor: true, ..RenderSpec::default() };
    // Single and double loads, both rod lengths, bends either way.
    for case in ["table1_test01.toml", "table1_test14.toml", "table2_test3.toml", "table2_test6.toml"] {
        let sc = scenario(case);
        let (img, truth) = render::render_scenario(&sc, &cam.camera, &spec).expect("render");
        let rod = rod_geometry(&sc);
        let ex = camera::extract(&img, &cam.camera, &rod, &ExtractOptions::default()).expect("extract");
        let s = score(&truth, &ex, rod.length_m);
        eprintln!(
            "{case}: {} points, RMS {:.4} mm, worst {:.4} mm, last point {:.3} mm from the tip, arc {:+.3} mm",
            ex.points_m.len(),
            s.rms_m * 1e3,
            s.worst_m * 1e3,
            s.tip_m * 1e3,
            s.arc_err_m * 1e3
        );
        assert_eq!(ex.points_m.len(), rodload::camera::extract::default_points(rod.length_m), "{case}");
        assert!(s.rms_m <= 0.03e-3, "{case}: RMS {:.4} mm", s.rms_m * 1e3);
        // The worst point also shows that the distractor (60 mm off the rod) was not taken.
        assert!(s.worst_m <= 0.1e-3, "{case}: worst {:.4} mm", s.worst_m * 1e3);
        assert!(s.arc_err_m.abs() <= 2e-3, "{case}: arc {:+.3} mm", s.arc_err_m * 1e3);
        assert!(s.tip_m <= rod.diameter_m, "{case}: tip {:.3} mm", s.tip_m * 1e3);
        assert!((ex.points_m[0] - rod.base_m).norm() <= 0.1e-3, "{case}: the first point is the clamp");
        assert_eq!(ex.gaps_bridged, 0);

        let w =
            camera::extract(&img, &cam.camera, &rod, &ExtractOptions { method: Method::Window, ..Default::default() })
                .expect("window");
        let sw = score(&truth, &w, rod.length_m);
        eprintln!(
            "  window: {} points, RMS {:.4} mm, worst {:.4} mm",
            w.points_m.len(),
            sw.rms_m * 1e3,
            sw.worst_m * 1e3
        );
        let px = cam.camera.metres_per_px(&rod.base_m);
        assert!(
            sw.rms_m <= 0.5 * px && sw.worst_m <= px,
            "{case}: window RMS {:.4}, worst {:.4} mm",
            sw.rms_m * 1e3,
            sw.worst_m * 1e3
        );
        assert!(sw.arc_err_m.abs() <= 2e-3, "{case}: window arc {:+.3} mm", sw.arc_err_m * 1e3);
    }
}

#[test]
fn jpeg_and_a_peg_shadow_gap() {
    let cam = camera("paper_1080p.toml");
    let sc = scenario("table1_test14.toml");
    let (img, truth) = render::render_scenario(&sc, &cam.camera, &RenderSpec::default()).expect("render");
    let rod = rod_geometry(&sc);
    // JPEG at quality 90 (8×8 blocks, chroma subsampled): the target still holds.
    let mut buf = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut buf, 90).encode_image(&img).expect("jpeg");
    let jpeg = image::load_from_memory(&buf).expect("decode").to_rgb8();
    let ex = camera::extract(&jpeg, &cam.camera, &rod, &ExtractOptions::default()).expect("extract");
    let s = score(&truth, &ex, rod.length_m);
    eprintln!("jpeg: RMS {:.4} mm, worst {:.4} mm", s.rms_m * 1e3, s.worst_m * 1e3);
    assert!(s.rms_m <= 0.03e-3 && s.worst_m <= 0.1e-3);
    // A 6 px grey gap across the rod at mid-length (a shadow, glare) is bridged.
    let mut gapped = img.clone();
    let mid = cam.camera.project(&truth[1000]).expect("mid");
    for y in 0..gapped.height() {
        for x in 0..gapped.width() {
            if (x as f64 - mid.x).abs() < 3.0 && (y as f64 - mid.y).abs() < 12.0 {
                gapped.put_pixel(x, y, image::Rgb([205, 200, 195]));
            }
        }
    }
    let ex = camera::extract(&gapped, &cam.camera, &rod, &ExtractOptions::default()).expect("extract");
    assert_eq!(ex.gaps_bridged, 1);
    let s = score(&truth, &ex, rod.length_m);
    assert!(
        s.arc_err_m.abs() <= 2e-3 && s.worst_m <= 0.1e-3,
        "arc {:+.3} mm, worst {:.4} mm",
        s.arc_err_m * 1e3,
        s.worst_m * 1e3
    );
}

#[test]
fn bad_input_is_refused_with_the_fix_named() {
    let cam = camera("paper_1080p.toml");
    let sc = scenario("table1_test14.toml");
    let (img, _) = render::render_scenario(&sc, &cam.camera, &RenderSpec::default()).expect("render");
    let rod = rod_geometry(&sc);
    let opts = ExtractOptions::default();
    let err = |img: &image::RgbImage, c: &camera::Camera, r: &camera::RodGeometry, o: &ExtractOptions| {
        camera::extract(img, c, r, o).expect_err("refused").to_string()
    };
    // The image size differs from the camera file.
    let small = image::imageops::resize(&img, 960, 540, image::imageops::FilterType::Triangle);
    let e = err(&small, &cam.camera, &rod, &opts);
    assert!(e.contains("960×540") && e.contains("1920×1080") && e.contains("focal_px"), "{e}");
    // The base projects outside the image.
    let far = camera::RodGeometry { base_m: Vector3::new(0.0, 0.0, -0.4), ..rod };
    let e = err(&img, &cam.camera, &far, &opts);
    assert!(e.contains("outside") && e.contains("[base]"), "{e}");
    // No rod pixels at the base (the base 30 mm off the clamp).
    let off = camera::RodGeometry { base_m: Vector3::new(0.03, 0.0, 0.0), ..rod };
    let e = err(&img, &cam.camera, &off, &opts);
    assert!(e.contains("no rod pixels at the base") && e.contains("[base]"), "{e}");
    // A colour range that finds nothing (blue).
    let blue = ExtractOptions { colour: ColourRange::parse("200-260").expect("valid"), ..opts };
    let e = err(&img, &cam.camera, &rod, &blue);
    assert!(e.contains("finds no pixel") && e.contains("--colour"), "{e}");
    // The rod leaves the image before the tip.
    let wide = scenario("table2_test1.toml");
    let (img1, _) = render::render_scenario(&wide, &cam.camera, &RenderSpec::default()).expect("render");
    let e = err(&img1, &cam.camera, &rod_geometry(&wide), &opts);
    assert!(e.contains("leaves the image") && e.contains("move the camera back"), "{e}");
    // ... and a camera further back sees it whole.
    let back = camera("paper_1080p_wide.toml");
    let (img2, truth2) = render::render_scenario(&wide, &back.camera, &RenderSpec::default()).expect("render");
    let ex = camera::extract(&img2, &back.camera, &rod_geometry(&wide), &opts).expect("in view");
    assert!(score(&truth2, &ex, wide.rod.length_m).rms_m <= 0.03e-3);
    // A plane seen edge-on.
    let edge = ExtractOptions { plane_normal: Some(Vector3::x()), ..opts };
    let e = err(&img, &cam.camera, &rod, &edge);
    assert!(e.contains("--plane-normal"), "{e}");
}

fn rodload(args: &[&std::ffi::OsStr]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rodload")).args(args).output().expect("run rodload")
}

#[test]
fn the_verbs_render_and_extract_and_refuse() {
    let dir = Scratch::in_suite("camera", "verbs");
    let sc = root().join("scenarios/paper/table1_test01.toml");
    let cam = root().join("scenarios/cameras/paper_1080p.toml");
    let photo = dir.path("photo.png");
    let o = rodload(&[
        "render".as_ref(),
        sc.as_os_str(),
        "--camera".as_ref(),
        cam.as_os_str(),
        "--out".as_ref(),
        photo.as_os_str(),
        "--seed".as_ref(),
        "7".as_ref(),
        "--distractor".as_ref(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let sidecar: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path("photo.render.json")).expect("sidecar")).expect("json");
    assert_eq!(sidecar["seed"], 7);
    let points = dir.path("points.csv");
    let overlay = dir.path("overlay.png");
    let extract = |camera: &Path, image: &Path| {
        rodload(&[
            "extract".as_ref(),
            "--image".as_ref(),
            image.as_os_str(),
            "--camera".as_ref(),
            camera.as_os_str(),
            "--rod".as_ref(),
            sc.as_os_str(),
            "--out".as_ref(),
            points.as_os_str(),
            "--debug".as_ref(),
            overlay.as_os_str(),
        ])
    };
    let o = extract(&cam, &photo);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stderr.contains("98 points") && stderr.contains("arc covered") && stderr.contains("reprojection RMS"),
        "{stderr}"
    );
    let text = std::fs::read_to_string(&points).expect("points.csv");
    assert!(text.starts_with("x_m,y_m,z_m,s_m\n"));
    assert_eq!(text.lines().count(), 99);
    assert!(image::open(&overlay).is_ok());
    // The points feed `estimate` as they are.
    let o = rodload(&[
        "estimate".as_ref(),
        "--rod".as_ref(),
        sc.as_os_str(),
        "--points".as_ref(),
        points.as_os_str(),
        "--model".as_ref(),
        "dirac".as_ref(),
        "--quiet".as_ref(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // A non-orthonormal R, a missing image: non-zero exit, the key named, no panic.
    let bad = dir.write(
        "bad.toml",
        &std::fs::read_to_string(&cam).expect("camera").replace("[0.0, 0.0, 1.0], [1.0", "[0.0, 0.1, 1.0], [1.0"),
    );
    for (c, img, needle) in [(&bad, &photo, "camera.rotation"), (&cam, &dir.path("none.png"), "none.png")] {
        let o = extract(c, img);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && stderr.contains(needle) && !stderr.contains("panicked"), "{stderr}");
    }
}

/// The sensor noise: reproducible from its seed, different across seeds, and of the σ asked
/// for. Two seeds' pictures of one scene differ by two independent draws of the noise, each
/// plus its 8-bit rounding: the difference has mean 0 and sd √(2 (σ² + 1/12)), to 2 % (over
/// 6.2 M values the estimate's own error is 0.03 %; the margin is for the 2¹⁶-bin table and
/// the rounding's approximation). (Against the noise-free picture the mean would not be 0: its
/// rounding of the flat board, 209.1 → 209, is shared by every pixel.)
#[test]
fn the_noise_is_seeded_and_of_the_sd_asked_for() {
    let cam = camera("paper_1080p.toml");
    let sc = scenario("table1_test01.toml");
    let spec = RenderSpec { blur_px: 0.7, noise_dn: 2.0, seed: 3, distractor: false };
    let (a, truth) = render::render_scenario(&sc, &cam.camera, &spec).expect("render");
    let scene = render::scene(&sc, &cam.camera, &truth);
    let again = render::render(&cam.camera, &scene, &spec);
    assert!(a == again, "the same seed draws the same picture");
    let other = render::render(&cam.camera, &scene, &RenderSpec { seed: 4, ..spec });
    assert!(a != other, "another seed draws other noise");
    let (mut n, mut s, mut ss) = (0.0, 0.0, 0.0);
    for (x, y) in a.as_raw().iter().zip(other.as_raw()) {
        let d = f64::from(*x) - f64::from(*y);
        n += 1.0;
        s += d;
        ss += d * d;
    }
    let mean = s / n;
    let sd = (ss / n - mean * mean).sqrt();
    let expected = (2.0 * (4.0f64 + 1.0 / 12.0)).sqrt();
    assert!(mean.abs() < 0.01, "mean {mean}");
    assert!((sd / expected - 1.0).abs() < 0.02, "sd {sd} against {expected}");
    let clean = render::render(&cam.camera, &scene, &RenderSpec { noise_dn: 0.0, ..spec });
    assert!(clean == render::render(&cam.camera, &scene, &RenderSpec { noise_dn: 0.0, seed: 9, ..spec }));
}

/// The paper camera turned 40° about the rod's axis (world z), still 0.56 m from the axis
/// through (0, 0, 0.15) m and looking at it: a second view of the board.
fn oblique(front: &camera::Camera) -> camera::Camera {
    let (s, c) = 40f64.to_radians().sin_cos();
    let r = nalgebra::Matrix3::new(0.0, 0.0, 1.0, c, s, 0.0, -s, c, 0.0);
    let centre = Vector3::new(0.56 * s, -0.56 * c, 0.15);
    camera::Camera { rotation: r, translation_m: -(r * centre), ..front.clone() }
}

/// Two views (the front camera and one 40° round the rod) give the 3D centreline without the
/// plane assumption: the target is RMS ≤ 0.15 mm. A camera told a pose 5 mm off along
/// the rod is refused: where it expects the clamp, its picture shows the rod going on.
#[test]
fn two_photographs_give_the_3d_centreline() {
    let front = camera("paper_1080p.toml").camera;
    let side = oblique(&front);
    side.validate().expect("valid");
    let sc = scenario("table1_test14.toml");
    let (img_a, truth) = render::render_scenario(&sc, &front, &RenderSpec::default()).expect("render");
    let (img_b, _) =
        render::render_scenario(&sc, &side, &RenderSpec { seed: 2, ..RenderSpec::default() }).expect("render");
    let rod = rod_geometry(&sc);
    let ex = camera::extract_two_views([&img_a, &img_b], [&front, &side], &rod, &ExtractOptions::default())
        .expect("two views");
    let s = score(&truth, &ex, rod.length_m);
    eprintln!(
        "two views: {} points, RMS {:.4} mm, worst {:.4} mm, tip {:.3} mm, arc {:+.3} mm, reprojection {:.3} px",
        ex.points_m.len(),
        s.rms_m * 1e3,
        s.worst_m * 1e3,
        s.tip_m * 1e3,
        s.arc_err_m * 1e3,
        ex.reprojection_rms_px
    );
    assert!(s.rms_m <= 0.15e-3 && s.arc_err_m.abs() <= 2e-3, "RMS {:.4} mm", s.rms_m * 1e3);
    // The side camera believed 5 mm back along the rod's axis: its picture of the clamp is
    // taken for a point 5 mm along the rod.
    let told = camera::Camera {
        translation_m: side.translation_m - side.rotation * Vector3::new(0.0, 0.0, -0.005),
        ..side.clone()
    };
    let e = match camera::extract_two_views([&img_a, &img_b], [&front, &told], &rod, &ExtractOptions::default()) {
        Ok(ex) => panic!("accepted, first point {:?} m", ex.points_m[0].as_slice()),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("view 2") && e.contains("goes on behind") && e.contains("translation_m"), "{e}");
    // The two camera files swapped: both see the clamp at the same pixel (one camera is the
    // other turned round the base axis), but the first view's tip matches the middle of the
    // second's curve (issue 25: two views that disagree).
    let e = match camera::extract_two_views([&img_a, &img_b], [&side, &front], &rod, &ExtractOptions::default()) {
        Ok(ex) => panic!("accepted, {} points", ex.points_m.len()),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("the two views disagree") && e.contains("match nothing"), "{e}");
}
