//! `rodload extract`: a photograph + its camera + the rod (length, diameter, clamp) → the rod's
//! ordered points (points.csv), with a stderr summary and an optional debug overlay.

use std::path::Path;

use anyhow::Context;
use image::{Rgb, RgbImage};
use nalgebra::{Vector2, Vector3};

use crate::camera::{self, CameraFile, ColourRange, ExtractOptions, Extraction, Method, RodGeometry};
use crate::cli::{ExtractArgs, MethodArg};
use crate::scenario::Scenario;

/// Parse `x,y,z`.
fn parse_vec3(flag: &str, s: &str) -> anyhow::Result<Vector3<f64>> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| anyhow::anyhow!("invalid `--{flag}` = {s}: {e} (give x,y,z)"))?;
    anyhow::ensure!(v.len() == 3, "invalid `--{flag}` = {s}: give three numbers x,y,z");
    Ok(Vector3::new(v[0], v[1], v[2]))
}

/// What extraction knows of the rod in a scenario file: length, diameter, clamp.
pub fn rod_geometry(scenario: &Scenario) -> RodGeometry {
    RodGeometry {
        length_m: scenario.rod.length_m,
        diameter_m: crate::render::seen_diameter_m(&scenario.rod),
        base_m: scenario.base.position_m,
        base_tangent: scenario.base.rotation.column(2).into_owned(),
    }
}

/// Read an image as 8-bit RGB.
pub fn read_image(path: &Path) -> anyhow::Result<RgbImage> {
    let img = image::open(path).map_err(|e| camera::CameraError::Image {
        path: path.to_path_buf(),
        reason: format!("{e}: give a PNG or JPEG photograph"),
    })?;
    Ok(img.to_rgb8())
}

/// The extraction options of the flags (and the camera file's `[segment]`).
pub fn options(args: &ExtractArgs, file: &CameraFile) -> anyhow::Result<ExtractOptions> {
    let colour = match &args.colour {
        Some(s) => ColourRange::parse(s)?,
        None => file.segment.unwrap_or_default(),
    };
    let plane_normal = args.plane_normal.as_deref().map(|s| parse_vec3("plane-normal", s)).transpose()?;
    if let Some(n) = args.points {
        anyhow::ensure!(
            (3..=crate::limits::MAX_POINTS).contains(&n),
            "invalid `--points` = {n}: must be 3-{}",
            crate::limits::MAX_POINTS
        );
    }
    if let Some(g) = args.max_gap_px {
        anyhow::ensure!(g.is_finite() && g >= 0.0, "invalid `--max-gap-px` = {g}: must be ≥ 0");
    }
    Ok(ExtractOptions {
        method: match args.method {
            MethodArg::Normal => Method::Normal,
            MethodArg::Window => Method::Window,
        },
        colour,
        plane_normal,
        points: args.points,
        max_gap_px: args.max_gap_px,
    })
}

/// The debug overlay: the rod's pixels tinted magenta, the search path blue, the points red.
pub fn overlay(img: &RgbImage, ex: &Extraction, camera: &camera::Camera) -> RgbImage {
    let mut out = img.clone();
    let w = img.width();
    for &i in &ex.component {
        let (x, y) = (i % w, i / w);
        let p = out.get_pixel_mut(x, y);
        *p = Rgb([p[0] / 2 + 120, p[1] / 3, p[2] / 2 + 120]);
    }
    let mut dot = |p: Vector2<f64>, c: [u8; 3], r: i64| {
        for dy in -r..=r {
            for dx in -r..=r {
                let (x, y) = (p.x.round() as i64 + dx, p.y.round() as i64 + dy);
                if x >= 0 && y >= 0 && (x as u32) < out.width() && (y as u32) < out.height() {
                    out.put_pixel(x as u32, y as u32, Rgb(c));
                }
            }
        }
    };
    for p in &ex.window_path_px {
        dot(*p, [40, 80, 255], 0);
    }
    for p in &ex.points_m {
        if let Some(q) = camera.project(p) {
            dot(q, [255, 30, 30], 1);
        }
    }
    out
}

/// The views of the command line: each `--image` with its `--camera`, one or two of them.
fn views(args: &ExtractArgs) -> anyhow::Result<Vec<(&std::path::Path, &std::path::Path)>> {
    anyhow::ensure!(
        args.image.len() == args.camera.len(),
        "{} `--image` but {} `--camera`: give one camera file per photograph, in the same order",
        args.image.len(),
        args.camera.len()
    );
    anyhow::ensure!(
        (1..=2).contains(&args.image.len()),
        "{} `--image`: give one photograph (a rod bending in a plane) or two views of it (3D)",
        args.image.len()
    );
    if args.image.len() == 2 {
        anyhow::ensure!(
            args.method == MethodArg::Normal,
            "`--method window` with two views: the views are triangulated from the sub-pixel centres of the `normal` \
             method; drop `--method`"
        );
        anyhow::ensure!(
            args.plane_normal.is_none(),
            "`--plane-normal` with two views: two views need no plane (the 3D centreline is triangulated); drop it"
        );
    }
    Ok(args.image.iter().map(|p| p.as_path()).zip(args.camera.iter().map(|p| p.as_path())).collect())
}

/// Name the image in an image error (the library's has no path).
fn with_path(e: camera::CameraError, image: &Path) -> camera::CameraError {
    match e {
        camera::CameraError::Image { reason, .. } => camera::CameraError::Image { path: image.to_path_buf(), reason },
        e => e,
    }
}

/// Run `rodload extract`.
pub fn run(args: &ExtractArgs) -> anyhow::Result<()> {
    let views = views(args)?;
    let scenario = Scenario::from_path(&args.rod)?;
    let files: Vec<CameraFile> = views.iter().map(|(_, c)| CameraFile::from_path(c)).collect::<Result<_, _>>()?;
    let opts = options(args, &files[0])?;
    let images: Vec<RgbImage> = views.iter().map(|(i, _)| read_image(i)).collect::<anyhow::Result<_>>()?;
    let rod = rod_geometry(&scenario);
    let t0 = std::time::Instant::now();
    let names = args.image.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(" + ");
    let ex = if images.len() == 2 {
        if let Some(e) = images.iter().zip(&files).zip(&args.image).find_map(|((img, f), p)| {
            let [w, h] = f.camera.image_size_px;
            (img.dimensions() != (w, h)).then(|| {
                with_path(
                    camera::CameraError::Image {
                        path: Default::default(),
                        reason: format!(
                            "it is {}×{} px but its camera file {} says {w}×{h}: use the calibration made at this \
                             resolution (for a resized image scale focal_px and principal_point_px by the same factor)",
                            img.width(),
                            img.height(),
                            f.path.display()
                        ),
                    },
                    p,
                )
            })
        }) {
            return Err(e.into());
        }
        camera::extract_two_views([&images[0], &images[1]], [&files[0].camera, &files[1].camera], &rod, &opts)
    } else {
        camera::extract(&images[0], &files[0].camera, &rod, &opts).map_err(|e| with_path(e, &args.image[0]))
    }
    .with_context(|| format!("extracting the rod from {names}"))?;
    let elapsed = t0.elapsed().as_secs_f64();
    crate::output::write_points_with_arc_csv(&args.out, &ex.points_m, &ex.s_m)?;
    if let Some(p) = &args.debug {
        crate::commands::render::write_image(&overlay(&images[0], &ex, &files[0].camera), p, 90)?;
    }
    let method =
        if images.len() == 2 { "normal method, two views triangulated".to_string() } else { opts.method.to_string() };
    eprintln!(
        "{names}: {} points ({method}), arc covered {:.1} mm of length_m {:.1} mm ({:+.2} mm), rod {:.1} px wide, {} \
         rod pixels, {} gaps bridged, reprojection RMS {:.3} px, {:.1} ms -> {}",
        ex.points_m.len(),
        ex.arc_m * 1e3,
        rod.length_m * 1e3,
        (ex.arc_m - rod.length_m) * 1e3,
        ex.rod_width_px,
        ex.component.len(),
        ex.gaps_bridged,
        ex.reprojection_rms_px,
        elapsed * 1e3,
        args.out.display()
    );
    if ex.arc_m < 0.9 * rod.length_m {
        eprintln!(
            "warning: the arc covered is {:.0} % of the rod's length: the tip may be hidden, or a gap longer than \
             --max-gap-px ended the search",
            100.0 * ex.arc_m / rod.length_m
        );
    }
    Ok(())
}
