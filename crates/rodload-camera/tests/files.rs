//! Camera files: the TOML of the issue, its refusals (each naming the key), and OpenCV's
//! FileStorage YAML / JSON giving the same camera; the colour ranges.

use std::path::Path;

use nalgebra::Vector3;
use rodload_camera::file::CameraFile;
use rodload_camera::model::rodrigues;
use rodload_camera::segment::{ColourRange, hsv};
use rodload_camera::{Camera, CameraError};

const ISSUE: &str = r#"
[camera]
image_size_px = [1920, 1080]        # width, height
focal_px = [2000.0, 2003.0]         # fx, fy
principal_point_px = [962.5, 537.0] # cx, cy
distortion = [-0.12, 0.05, 5e-4, -3e-4, 0.0]   # k1, k2, p1, p2, k3 (optional: zeros)
rotation = [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
translation_m = [-0.15, 0.0, 0.56]
"#;

fn parse(text: &str) -> Result<CameraFile, CameraError> {
    CameraFile::from_toml_str(text, Path::new("camera.toml"))
}

fn err(text: &str) -> String {
    match parse(text) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn the_issue_s_file_reads_and_writes_back() {
    let f = parse(ISSUE).expect("valid");
    let c = &f.camera;
    assert_eq!(c.image_size_px, [1920, 1080]);
    assert_eq!(c.focal_px, [2000.0, 2003.0]);
    assert_eq!(c.distortion.to_array(), [-0.12, 0.05, 5e-4, -3e-4, 0.0]);
    assert!((c.centre_m() - Vector3::new(0.0, -0.56, 0.15)).norm() < 1e-15);
    let again = parse(&c.to_toml()).expect("its own output reads");
    assert_eq!(&again.camera, c);
    // Distortion is optional (zeros); so is [segment].
    let no_dist = ISSUE.replace("distortion = [-0.12, 0.05, 5e-4, -3e-4, 0.0]", "");
    assert!(parse(&no_dist).expect("valid").camera.distortion.is_zero());
    assert!(f.segment.is_none());
}

#[test]
fn bad_files_are_refused_naming_the_key() {
    let cases = [
        // Not orthonormal: a row scaled by 1.01.
        (ISSUE.replace("[0.0, 0.0, 1.0], [1.0", "[0.0, 0.0, 1.01], [1.0"), "camera.rotation"),
        // A reflection.
        (ISSUE.replace("[0.0, 1.0, 0.0]]", "[0.0, -1.0, 0.0]]"), "camera.rotation"),
        (ISSUE.replace("focal_px = [2000.0, 2003.0]", "focal_px = [nan, 2003.0]"), "camera.focal_px"),
        (ISSUE.replace("focal_px = [2000.0, 2003.0]", "focal_px = [-2000.0, 2003.0]"), "camera.focal_px"),
        (ISSUE.replace("[962.5, 537.0]", "[962.5, 5370.0]"), "camera.principal_point_px"),
        (ISSUE.replace("[1920, 1080]", "[0, 1080]"), "camera.image_size_px"),
        (ISSUE.replace("[-0.15, 0.0, 0.56]", "[-0.15, inf, 0.56]"), "camera.translation_m"),
        (ISSUE.replace("5e-4, -3e-4, 0.0]", "5e-4]"), "camera.distortion"),
        (ISSUE.replace("5e-4, -3e-4, 0.0]", "5e-4, -3e-4, 0.0, 0.1, 0.0, 0.0]"), "camera.distortion"),
        // A distortion that folds inside the image.
        (ISSUE.replace("[-0.12, 0.05,", "[-3.0, 0.05,"), "camera.distortion"),
        // Wrong sizes and unknown keys: the parser names them.
        (ISSUE.replace("focal_px = [2000.0, 2003.0]", "focal_px = [2000.0, 2003.0, 1.0]"), "focal_px"),
        (ISSUE.replace("translation_m", "translation_mm"), "translation_mm"),
    ];
    for (text, key) in cases {
        let e = err(&text);
        assert!(e.contains(key), "expected `{key}` in: {e}");
    }
    // The reflection and the non-orthonormal R say what to do.
    assert!(err(&cases_first()).contains("orthonormal"));
}

fn cases_first() -> String {
    ISSUE.replace("[0.0, 0.0, 1.0], [1.0", "[0.0, 0.0, 1.01], [1.0")
}

/// The same camera as OpenCV's FileStorage writes it (YAML and JSON), the pose as rvec / tvec.
fn opencv_pose() -> (Vector3<f64>, Camera) {
    let rvec = Vector3::new(1.2091995761561452, 1.2091995761561452, 1.2091995761561452);
    let mut cam = parse(ISSUE).expect("valid").camera;
    cam.rotation = rodrigues(rvec);
    (rvec, cam)
}

#[test]
fn opencv_yaml_and_json_give_the_same_camera() {
    let (rvec, expected) = opencv_pose();
    // The issue's R is a rotation of 120° about (1, 1, 1): rvec = 2π/3 / √3 (1, 1, 1).
    assert!((expected.rotation - parse(ISSUE).expect("valid").camera.rotation).abs().max() < 1e-12);
    let yaml = format!(
        "%YAML:1.0\n---\ncalibration_time: \"Thu 24 Dec 2026\"\nimage_width: 1920\nimage_height: 1080\n\
         camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 2000., 0., 962.5, 0.,\n       2003., 537., 0., 0., 1. ]\n\
         distortion_coefficients: !!opencv-matrix\n   rows: 5\n   cols: 1\n   dt: d\n   data: [ -0.12, 0.05, 5.0e-04, -3.0e-04, 0. ]\n\
         avg_reprojection_error: 0.21\n\
         rvec: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ {r}, {r}, {r} ]\n\
         tvec: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -0.15, 0., 0.56 ]\n",
        r = rvec.x
    );
    let json = format!(
        r#"{{"image_width": 1920, "image_height": 1080,
            "camera_matrix": {{"type_id": "opencv-matrix", "rows": 3, "cols": 3, "dt": "d",
                               "data": [2000.0, 0.0, 962.5, 0.0, 2003.0, 537.0, 0.0, 0.0, 1.0]}},
            "distortion_coefficients": [[-0.12, 0.05, 0.0005, -0.0003, 0.0]],
            "rvec": [{r}, {r}, {r}], "tvec": [-0.15, 0.0, 0.56]}}"#,
        r = rvec.x
    );
    let dir = std::env::temp_dir().join(format!("rodload-camera-files-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    for (name, text) in [("calib.yml", yaml), ("calib.json", json)] {
        let path = dir.join(name);
        std::fs::write(&path, text).expect("write");
        let cam = CameraFile::from_path(&path).unwrap_or_else(|e| panic!("{name}: {e}")).camera;
        assert_eq!(cam.image_size_px, expected.image_size_px, "{name}");
        assert_eq!(cam.focal_px, expected.focal_px, "{name}");
        assert_eq!(cam.principal_point_px, expected.principal_point_px, "{name}");
        assert_eq!(cam.distortion, expected.distortion, "{name}");
        assert!((cam.rotation - expected.rotation).abs().max() < 1e-15, "{name}");
        assert_eq!(cam.translation_m, expected.translation_m, "{name}");
    }
    // No pose: refused with the fix.
    let path = dir.join("nopose.json");
    std::fs::write(&path, r#"{"image_width": 1920, "image_height": 1080, "camera_matrix": [[2000, 0, 962.5], [0, 2003, 537], [0, 0, 1]], "distortion_coefficients": [0, 0, 0, 0, 0]}"#).expect("write");
    let e = CameraFile::from_path(&path).expect_err("no pose").to_string();
    assert!(e.contains("rvec") && e.contains("tvec"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn colour_ranges() {
    assert_eq!(hsv([0, 255, 0]), (120.0, 1.0, 1.0));
    assert_eq!(hsv([255, 0, 0]).0, 0.0);
    assert_eq!(hsv([0, 0, 255]).0, 240.0);
    assert_eq!(hsv([128, 128, 128]).1, 0.0);
    let green = ColourRange::default();
    assert!(green.contains([51, 158, 61]), "the renderer's paint");
    for grey in [[209, 204, 196], [26, 23, 23], [245, 245, 242], [25, 25, 28]] {
        assert!(!green.contains(grey), "{grey:?}: board, hole, peg, clamp");
    }
    // A grey pixel has zero chroma along any hue; a green one is positive.
    let w = green.chroma_weights().map(|x| x as f32);
    assert!(ColourRange::weight(&w, [200, 200, 200], 0.0).abs() < 1e-3);
    assert!(ColourRange::weight(&w, [51, 158, 61], 0.0) > 90.0);
    let red = ColourRange::parse("340-20,0.3-1,0.1-1").expect("valid");
    assert!(red.contains([220, 30, 40]) && !red.contains([30, 220, 40]));
    for bad in ["green", "80-400", "80-160,0-1,0-1", "80-160,0.5-0.2,0-1", "80-160,0.3-1"] {
        assert!(ColourRange::parse(bad).is_err(), "{bad}");
    }
}
