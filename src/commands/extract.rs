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

/// Run `rodload extract`.
pub fn run(args: &ExtractArgs) -> anyhow::Result<()> {
    let scenario = Scenario::from_path(&args.rod)?;
    let file = CameraFile::from_path(&args.camera)?;
    let opts = options(args, &file)?;
    let img = read_image(&args.image)?;
    let rod = rod_geometry(&scenario);
    let t0 = std::time::Instant::now();
    let ex = camera::extract(&img, &file.camera, &rod, &opts)
        .map_err(|e| match e {
            camera::CameraError::Image { reason, .. } => {
                camera::CameraError::Image { path: args.image.clone(), reason }
            }
            e => e,
        })
        .with_context(|| format!("extracting the rod from {}", args.image.display()))?;
    let elapsed = t0.elapsed().as_secs_f64();
    crate::output::write_xyz_csv(&args.out, &ex.points_m)?;
    if let Some(p) = &args.debug {
        crate::commands::render::write_image(&overlay(&img, &ex, &file.camera), p, 90)?;
    }
    eprintln!(
        "{}: {} points ({} method), arc covered {:.1} mm of length_m {:.1} mm ({:+.2} mm), rod {:.1} px wide, {} rod \
         pixels, {} gaps bridged, reprojection RMS {:.3} px, {:.1} ms -> {}",
        args.image.display(),
        ex.points_m.len(),
        opts.method,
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
