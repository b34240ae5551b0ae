//! The timeline of `rodload track` (`track.png`): each load's location and magnitude against
//! the frame, with ±2σ bars; warm frames filled, cold frames open; the loads smoothed over
//! time (with `--smooth-*`) in orange beside them; the true loads, where known, as black
//! crosses.

use std::path::Path;

use plotters::prelude::*;

use crate::error::OutputError;

/// A value and its 1-σ, where computed.
pub type WithSd = (f64, Option<f64>);

/// One estimated load of a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimelineLoad {
    /// Frame number.
    pub frame: u64,
    /// Location \[m\] and its 1-σ.
    pub s_m: WithSd,
    /// Magnitude \[N\] and its 1-σ.
    pub magnitude_n: WithSd,
    /// Whether its frame was estimated cold.
    pub cold: bool,
    /// Its smoothed location and magnitude with their 1-σ (with smoothing).
    pub smoothed: Option<(WithSd, WithSd)>,
}

/// A true load of a frame: (frame, s \[m\], |F| \[N\]).
pub type TrueLoad = (u64, f64, f64);

/// One panel: its axis label, the scale from SI to it, and what it plots of a load (its own
/// estimate, and its smoothed one).
struct Panel {
    label: &'static str,
    scale: f64,
    pick: fn(&TimelineLoad) -> WithSd,
    smoothed: fn(&TimelineLoad) -> Option<WithSd>,
    truth_of: fn(&TrueLoad) -> f64,
}

/// Draw the timeline to `path` (PNG).
pub fn timeline_png(path: &Path, loads: &[TimelineLoad], truth: &[TrueLoad], title: &str) -> Result<(), OutputError> {
    super::plot::ensure_font();
    draw(path, loads, truth, title).map_err(|e| OutputError::Plot { path: path.to_path_buf(), message: e.to_string() })
}

fn draw(
    path: &Path,
    loads: &[TimelineLoad],
    truth: &[TrueLoad],
    title: &str,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::new(path, (1000, 760)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 20))?;
    let (top, bottom) = root.split_vertically(370);
    let frames = loads.iter().map(|l| l.frame).chain(truth.iter().map(|t| t.0));
    let (f0, f1) = frames.fold((u64::MAX, 0), |a, f| (a.0.min(f), a.1.max(f)));
    let (f0, f1) = if f0 > f1 { (0.0, 1.0) } else { (f0 as f64 - 0.5, f1 as f64 + 0.5) };
    let panels = [
        (
            &top,
            Panel {
                label: "location s [mm]",
                scale: 1e3,
                pick: |l| l.s_m,
                smoothed: |l| l.smoothed.map(|s| s.0),
                truth_of: |t| t.1,
            },
        ),
        (
            &bottom,
            Panel {
                label: "magnitude |F| [N]",
                scale: 1.0,
                pick: |l| l.magnitude_n,
                smoothed: |l| l.smoothed.map(|s| s.1),
                truth_of: |t| t.2,
            },
        ),
    ];
    for (area, Panel { label, scale, pick, smoothed, truth_of }) in panels {
        let ys = loads
            .iter()
            .flat_map(|l| {
                let (v, sd) = pick(l);
                let d = 2.0 * sd.unwrap_or(0.0);
                [v - d, v + d]
            })
            .chain(truth.iter().map(truth_of))
            .filter(|y| y.is_finite())
            .map(|y| y * scale);
        let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |a, y| (a.0.min(y), a.1.max(y)));
        let (lo, hi) = if lo > hi { (0.0, 1.0) } else { (lo.min(0.0), hi + 0.08 * (hi - lo).max(1e-9)) };
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(f0..f1, lo..hi)?;
        chart
            .configure_mesh()
            .x_desc("frame")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_desc(label)
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 17))
            .draw()?;
        let drawn: Vec<(f64, f64)> = loads
            .iter()
            .map(|l| (l.frame as f64, pick(l).0 * scale))
            .chain(truth.iter().map(|t| (t.0 as f64, truth_of(t) * scale)))
            .collect();
        let legend = super::plot::emptiest_corner(&drawn, (f0, f1), (lo, hi), (0.22, 0.3));
        let blue = RGBColor(31, 119, 180);
        let bars = loads.iter().filter_map(|l| {
            let (v, sd) = pick(l);
            let d = 2.0 * sd?;
            let x = l.frame as f64;
            Some(PathElement::new(vec![(x, (v - d) * scale), (x, (v + d) * scale)], blue.mix(0.5).stroke_width(2)))
        });
        chart.draw_series(bars)?;
        let warm = loads
            .iter()
            .filter(|l| !l.cold)
            .map(|l| Circle::new((l.frame as f64, pick(l).0 * scale), 3, blue.filled()));
        chart
            .draw_series(warm)?
            .label("warm frame (±2σ)")
            .legend(move |(x, y)| Circle::new((x + 9, y), 3, blue.filled()));
        let red = RGBColor(214, 39, 40);
        let cold = loads
            .iter()
            .filter(|l| l.cold)
            .map(|l| Circle::new((l.frame as f64, pick(l).0 * scale), 4, red.stroke_width(2)));
        chart
            .draw_series(cold)?
            .label("cold frame")
            .legend(move |(x, y)| Circle::new((x + 9, y), 4, red.stroke_width(2)));
        // The smoothed loads, a quarter frame to the right so that both bars show.
        let orange = RGBColor(255, 127, 14);
        let shifted: Vec<(f64, WithSd)> =
            loads.iter().filter_map(|l| Some((l.frame as f64 + 0.25, smoothed(l)?))).collect();
        if !shifted.is_empty() {
            let bars = shifted.iter().filter_map(|&(x, (v, sd))| {
                let d = 2.0 * sd?;
                Some(PathElement::new(
                    vec![(x, (v - d) * scale), (x, (v + d) * scale)],
                    orange.mix(0.7).stroke_width(1),
                ))
            });
            chart.draw_series(bars)?;
            let dots = shifted.iter().map(|&(x, (v, _))| Circle::new((x, v * scale), 2, orange.filled()));
            chart
                .draw_series(dots)?
                .label("smoothed (±2σ)")
                .legend(move |(x, y)| Circle::new((x + 9, y), 2, orange.filled()));
        }
        if !truth.is_empty() {
            let t = truth.iter().map(|t| Cross::new((t.0 as f64, truth_of(t) * scale), 4, BLACK.stroke_width(1)));
            chart.draw_series(t)?.label("true").legend(|(x, y)| Cross::new((x + 9, y), 4, BLACK.stroke_width(1)));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .position(legend)
            .draw()?;
    }
    root.present()?;
    Ok(())
}
