//! `rodload render`: a scenario's truth → a photograph (PNG or JPEG), its settings and seed in
//! a sidecar `<stem>.render.json`.

use std::path::Path;

use anyhow::Context;
use image::RgbImage;

use crate::camera::CameraFile;
use crate::cli::RenderArgs;
use crate::render::{self, RenderSpec};
use crate::scenario::Scenario;

/// Write `img` as PNG, or as JPEG (`quality`) for a `.jpg` / `.jpeg` path.
pub fn write_image(img: &RgbImage, path: &Path, quality: u8) -> anyhow::Result<()> {
    let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    let file = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    match ext.as_str() {
        "jpg" | "jpeg" => image::codecs::jpeg::JpegEncoder::new_with_quality(&mut w, quality)
            .encode_image(img)
            .with_context(|| format!("writing {}", path.display())),
        "png" => {
            img.write_to(&mut w, image::ImageOutputFormat::Png).with_context(|| format!("writing {}", path.display()))
        }
        _ => anyhow::bail!("`{}`: the output must end in .png, .jpg or .jpeg", path.display()),
    }
}

/// Run `rodload render`.
pub fn run(args: &RenderArgs) -> anyhow::Result<()> {
    for (flag, v) in [("blur-px", args.blur_px), ("noise-dn", args.noise_dn)] {
        anyhow::ensure!(v.is_finite() && (0.0..=50.0).contains(&v), "invalid `--{flag}` = {v}: must be 0-50");
    }
    anyhow::ensure!(
        (1..=100).contains(&args.jpeg_quality),
        "invalid `--jpeg-quality` = {}: must be 1-100",
        args.jpeg_quality
    );
    let scenario = Scenario::from_path(&args.scenario)?;
    let cam = CameraFile::from_path(&args.camera)?;
    let [w, h] = cam.camera.image_size_px;
    anyhow::ensure!(
        u64::from(w) * u64::from(h) <= 100_000_000,
        "{}: a {w}×{h} px image is over the renderer's 100 Mpx (it holds 12 bytes a pixel)",
        args.camera.display()
    );
    let spec =
        RenderSpec { blur_px: args.blur_px, noise_dn: args.noise_dn, seed: args.seed, distractor: args.distractor };
    let t0 = std::time::Instant::now();
    let (img, centreline) = render::render_scenario(&scenario, &cam.camera, &spec)
        .with_context(|| format!("solving scenario {}", args.scenario.display()))?;
    let elapsed = t0.elapsed().as_secs_f64();
    write_image(&img, &args.out, args.jpeg_quality)?;
    let sidecar = args.out.with_extension("render.json");
    let json = serde_json::json!({
        "scenario": args.scenario.display().to_string(),
        "camera": args.camera.display().to_string(),
        "image": args.out.display().to_string(),
        "seed": spec.seed,
        "rng": "ChaCha8",
        "blur_px": spec.blur_px,
        "noise_dn": spec.noise_dn,
        "distractor": spec.distractor,
        "jpeg_quality": args.out.extension().is_some_and(|e| e != "png").then_some(args.jpeg_quality),
    });
    std::fs::write(&sidecar, format!("{json:#}\n")).with_context(|| format!("writing {}", sidecar.display()))?;
    if let Some(p) = &args.truth_out {
        crate::output::write_xyz_csv(p, &centreline)?;
    }
    let mpp = cam.camera.metres_per_px(&scenario.base.position_m);
    eprintln!(
        "{}: {}×{} px, {:.3} mm/px at the clamp, blur σ {} px, noise σ {} DN (seed {}), {:.0} ms (truth solve + drawing) -> {}",
        scenario.name,
        cam.camera.image_size_px[0],
        cam.camera.image_size_px[1],
        mpp * 1e3,
        spec.blur_px,
        spec.noise_dn,
        spec.seed,
        elapsed * 1e3,
        args.out.display()
    );
    Ok(())
}
