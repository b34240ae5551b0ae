//! Ordering the rod's pixels into an image centreline from the base (module docs of
//! [`super`], step 3): [`super::Method::Normal`] and [`super::Method::Window`].

use nalgebra::Vector2;

use super::pixels::{Img, Weights};
use crate::error::CameraError;
use crate::segment::ColourRange;

/// An image centreline traced from the base: its centres, the windows searched, whether it
/// ran out of the image, and the gaps bridged.
pub(super) struct Trace {
    pub(super) centre: Vec<Vector2<f64>>,
    pub(super) windows: Vec<Vector2<f64>>,
    pub(super) left_image: bool,
    pub(super) gaps: usize,
}

/// Sub-pixel centres across the normal, every pixel along the rod; the tip at half chroma.
pub(super) fn trace_normal(
    img: &Img,
    colour: &ColourRange,
    base: Vector2<f64>,
    d0: Vector2<f64>,
    width_px: f64,
    length_px: f64,
    max_gap: f64,
) -> Result<Trace, CameraError> {
    let wts = colour.chroma_weights().map(|x| x as f32);
    let rod_chroma = clamp_chroma(&Weights { img, w: wts, floor: 0.0 }, base, d0, width_px)?;
    // The floor: a tenth of the rod's chroma (removes the grey background and its noise, the
    // same at both edges, so the centre stays unbiased).
    let weights = Weights { img, w: wts, floor: (0.1 * rod_chroma) as f32 };
    let (mut trace, c, d) = follow_normal(&weights, (base, d0), width_px, length_px, max_gap, rod_chroma);
    if (trace.centre.len() as f64) < 2.0 * width_px {
        return Err(CameraError::Extract(format!(
            "no rod pixels leave the clamp at ({:.1}, {:.1}) px along the base tangent: check the rod file's [base] \
             and the camera pose",
            base.x, base.y
        )));
    }
    if !trace.left_image
        && let Some(tip) = tip_at_half_chroma(&weights, c, d, width_px)
    {
        trace.centre.push(tip);
    }
    Ok(trace)
}

/// Half the width of the window across the rod \[px\].
fn half_window(width_px: f64) -> f64 {
    0.5 * width_px + 3.0
}

/// The rod's chroma: the brightest weight (`probe`, unfloored) just out of the clamp. The
/// clamp hides the rod behind its base: rod chroma there means the base is placed wrongly
/// (the pose or [base] is off along the rod), refused.
fn clamp_chroma(probe: &Weights, base: Vector2<f64>, d0: Vector2<f64>, width_px: f64) -> Result<f64, CameraError> {
    let img = probe.img;
    let mut rod_chroma = 0.0f64;
    for k in 1..=4 {
        for o in -2..=2 {
            let p = base + d0 * (k as f64) + Vector2::new(-d0.y, d0.x) * (o as f64 * 0.25 * width_px);
            if img.inside(p, 1.0) {
                rod_chroma = rod_chroma.max(f64::from(probe.at(p.x.round() as usize, p.y.round() as usize)));
            }
        }
    }
    let mut behind = 0.0f64;
    for k in 3..=6 {
        for o in -2..=2 {
            let p = base - d0 * (k as f64) + Vector2::new(-d0.y, d0.x) * (o as f64 * 0.25 * width_px);
            if img.inside(p, 1.0) {
                behind = behind.max(f64::from(probe.at(p.x.round() as usize, p.y.round() as usize)));
            }
        }
    }
    if rod_chroma > 0.0 && behind > 0.5 * rod_chroma {
        return Err(CameraError::Extract(format!(
            "the rod goes on behind where its base projects, ({:.1}, {:.1}) px, instead of leaving a clamp there: the \
             camera's rotation / translation_m or the rod file's [base] is off along the rod",
            base.x, base.y
        )));
    }
    Ok(rod_chroma)
}

/// The centres across the normal from the base (`start` = (base, d0)), one per pixel along the
/// rod, bridging gaps up to `max_gap`: the trace (without the tip), the last centre and the
/// direction there.
fn follow_normal(
    weights: &Weights,
    start: (Vector2<f64>, Vector2<f64>),
    width_px: f64,
    length_px: f64,
    max_gap: f64,
    rod_chroma: f64,
) -> (Trace, Vector2<f64>, Vector2<f64>) {
    let img = weights.img;
    let half_w = half_window(width_px);
    let half_len = 1.5;
    let step = 1.0;
    let full = (0.9 * rod_chroma * width_px * 2.0 * half_len).max(1e-9);
    let lost = 0.3 * full;
    let mut centre = Vec::new();
    let mut windows = Vec::new();
    let (mut c, mut d) = start;
    let mut gaps = 0;
    let mut left_image = false;
    let max_steps = (3.0 * length_px) as usize + 100;
    // The first centre is the base itself, measured across.
    let mut pred = c;
    let mut gap_run = 0.0;
    let mut in_gap = false;
    let mut typical = 0.0f64;
    for _ in 0..max_steps {
        // The window may be clipped by the border (a rod close to the edge is still measured);
        // a centre within a pixel of it means the rod runs out of the picture.
        // (During a gap the search has passed the last rod pixel: the border ends it there.)
        if !img.inside(pred, 1.0) {
            left_image = !in_gap;
            break;
        }
        windows.push(pred);
        let (mut off, mut sw) = weights.across(pred, d, half_len, half_w);
        let mut q = pred + Vector2::new(-d.y, d.x) * off;
        if sw > lost {
            // Re-centre once: the window was placed on the prediction.
            (off, sw) = weights.across(q, d, half_len, half_w);
            q += Vector2::new(-d.y, d.x) * off;
        }
        // A window with clearly less chroma than the rod's usual is cut by something (a shadow,
        // glare, the tip): its centroid would lean to the side left in view, so it counts as a
        // gap (the tip's half-chroma search finds the end). The first centres, by the clamp,
        // set the usual.
        let whole = centre.len() < 3 || sw >= 0.75 * typical;
        if sw > lost && whole {
            typical = if centre.len() < 3 { typical.max(sw) } else { 0.9 * typical + 0.1 * sw };
            if in_gap {
                gaps += 1;
                in_gap = false;
            }
            gap_run = 0.0;
            centre.push(q);
            c = q;
            // The tangent from the centre about 4 rod widths back (smooths the noise).
            let back = (4.0 * width_px).max(6.0) as usize;
            if centre.len() > back {
                let t = q - centre[centre.len() - 1 - back];
                if t.norm() > 0.0 {
                    d = t.normalize();
                }
            }
            pred = c + d * step;
        } else {
            if centre.is_empty() && gap_run > 2.0 * width_px {
                break;
            }
            gap_run += step;
            in_gap = true;
            if gap_run > max_gap {
                break;
            }
            pred += d * step;
        }
    }
    (Trace { centre, windows, left_image, gaps }, c, d)
}

/// The tip: where the chroma summed across the rod falls to half, along `d` from the last
/// centre `c` (None if that is not beyond `c`).
fn tip_at_half_chroma(weights: &Weights, c: Vector2<f64>, d: Vector2<f64>, width_px: f64) -> Option<Vector2<f64>> {
    let half_w = half_window(width_px);
    let n = Vector2::new(-d.y, d.x);
    let across = |t: f64| -> f64 {
        let mut s = 0.0;
        let mut o = -half_w;
        while o <= half_w {
            s += weights.sample(c + d * t + n * o);
            o += 0.5;
        }
        s
    };
    let reference = (across(-3.0) + across(-2.0)) / 2.0;
    let mut t = -2.0;
    let mut prev = across(t);
    while t < 2.0 * width_px + 4.0 {
        let next = across(t + 0.25);
        if next < 0.5 * reference {
            let f = if prev > next { (prev - 0.5 * reference) / (prev - next) } else { 0.0 };
            let tip_t = t + 0.25 * f;
            return (tip_t > 0.0).then(|| c + d * tip_t);
        }
        prev = next;
        t += 0.25;
    }
    None
}

/// The paper's sliding window: the centroid of the rod's pixels in a square window, then a
/// fixed step on in the direction from the previous centroid.
#[allow(clippy::too_many_arguments)]
pub(super) fn trace_window(
    img: &Img,
    in_component: &[bool],
    base: Vector2<f64>,
    d0: Vector2<f64>,
    width_px: f64,
    step_px: f64,
    length_px: f64,
    max_gap: f64,
) -> Trace {
    let half = (width_px + 2.0).max(step_px * 0.5).ceil();
    let min_pixels = (0.25 * width_px * half).max(2.0);
    let mut centre: Vec<Vector2<f64>> = Vec::new();
    let mut windows = Vec::new();
    let (mut c, mut d) = (base + d0 * half, d0);
    let mut prev = base;
    let mut gaps = 0;
    let mut gap_run = 0.0;
    let mut left_image = false;
    let max_steps = (3.0 * length_px / step_px.max(1.0)) as usize + 100;
    for _ in 0..max_steps {
        if !img.inside(c, 1.0) {
            left_image = gap_run <= 0.0;
            break;
        }
        windows.push(c);
        let (x0, x1) = ((c.x - half).round().max(0.0) as usize, ((c.x + half).round() as usize).min(img.w - 1));
        let (y0, y1) = ((c.y - half).round().max(0.0) as usize, ((c.y + half).round() as usize).min(img.h - 1));
        let (mut n, mut sx, mut sy) = (0.0, 0.0, 0.0);
        for y in y0..=y1 {
            for x in x0..=x1 {
                if in_component[y * img.w + x] {
                    n += 1.0;
                    sx += x as f64;
                    sy += y as f64;
                }
            }
        }
        if n >= min_pixels {
            if gap_run > 0.0 {
                gaps += 1;
            }
            gap_run = 0.0;
            let m = Vector2::new(sx / n, sy / n);
            let t = m - prev;
            // At the tip the centroid stops advancing (or falls back): the end, not a turn.
            if !centre.is_empty() && t.dot(&d) < 0.25 * step_px {
                break;
            }
            if t.norm() > 1e-9 {
                d = t.normalize();
            }
            centre.push(m);
            prev = m;
            c = m + d * step_px;
        } else {
            gap_run += step_px;
            if gap_run > max_gap {
                break;
            }
            c += d * step_px;
        }
    }
    Trace { centre, windows, left_image, gaps }
}
