//! Figures drawn with plotters from data already computed; nothing here recomputes physics.
//! Text uses the bundled DejaVu Sans (ab_glyph), so PNGs render on machines without fonts.
//! Coordinates are stored in metres and drawn in millimetres.

use std::path::Path;
use std::sync::Once;

use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{FontStyle, register_font};

use crate::error::OutputError;

static FONT: &[u8] = include_bytes!("fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

pub(crate) fn ensure_font() {
    REGISTER.call_once(|| {
        // The bundled font is valid; a failure would only lose text, never the plot.
        let _ = register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// A peg in the picture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PegMark {
    /// Centre \[m\].
    pub center_m: Vector3<f64>,
    /// Unit axis.
    pub axis: Vector3<f64>,
    /// Radius \[m\].
    pub radius_m: f64,
}

/// A force arrow: where it acts and the force vector \[N\].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceMark {
    /// Point of application \[m\].
    pub at_m: Vector3<f64>,
    /// Force \[N\].
    pub force_n: Vector3<f64>,
}

/// Everything `shape.png` shows.
#[derive(Debug, Clone, Default)]
pub struct ShapePicture {
    /// Title line.
    pub title: String,
    /// Rod centreline \[m\].
    pub centreline_m: Vec<Vector3<f64>>,
    /// Pegs.
    pub pegs: Vec<PegMark>,
    /// Contact (or point-load) force arrows.
    pub forces: Vec<ForceMark>,
    /// Observed points \[m\].
    pub points_m: Vec<Vector3<f64>>,
    /// Legend of the centreline (default "rod (truth)").
    pub curve_label: Option<String>,
    /// Distributed loads (gravity included), each as its resultant at the middle of its
    /// interval, with a label such as "gravity (resultant)".
    pub distributed: Vec<(ForceMark, String)>,
}

/// A force for a label: three significant digits (a 5 mN force is "0.00500 N", not "0.01 N").
pub fn force_label(f_n: f64) -> String {
    if !(f_n.is_finite() && f_n > 0.0) {
        return "0 N".into();
    }
    let d = (2 - f_n.log10().floor() as i32).clamp(0, 12) as usize;
    format!("{f_n:.d$} N")
}

/// How many of `pts` lie in the legend box at `corner`, for a legend `box_frac` (width,
/// height) of the ranges.
fn corner_count(
    pts: &[(f64, f64)],
    x: (f64, f64),
    y: (f64, f64),
    box_frac: (f64, f64),
    corner: &SeriesLabelPosition,
) -> usize {
    let (wx, wy) = ((x.1 - x.0) * box_frac.0.clamp(0.1, 0.9), (y.1 - y.0) * box_frac.1.clamp(0.05, 0.9));
    let (left, upper) = match corner {
        SeriesLabelPosition::UpperLeft => (true, true),
        SeriesLabelPosition::UpperRight => (false, true),
        SeriesLabelPosition::LowerLeft => (true, false),
        _ => (false, false),
    };
    pts.iter()
        .filter(|p| {
            let in_x = if left { p.0 <= x.0 + wx } else { p.0 >= x.1 - wx };
            let in_y = if upper { p.1 >= y.1 - wy } else { p.1 <= y.0 + wy };
            in_x && in_y
        })
        .count()
}

/// The legend corner holding the fewest of `pts` (the first of the emptiest in the order
/// upper left, upper right, lower left, lower right).
fn emptiest_corner(pts: &[(f64, f64)], x: (f64, f64), y: (f64, f64), box_frac: (f64, f64)) -> SeriesLabelPosition {
    let corners = [
        SeriesLabelPosition::UpperLeft,
        SeriesLabelPosition::UpperRight,
        SeriesLabelPosition::LowerLeft,
        SeriesLabelPosition::LowerRight,
    ];
    let counts: Vec<usize> = corners.iter().map(|c| corner_count(pts, x, y, box_frac, c)).collect();
    let best = counts.iter().copied().min().unwrap_or(0);
    let i = counts.iter().position(|&c| c == best).unwrap_or(0);
    corners.into_iter().nth(i).unwrap_or(SeriesLabelPosition::UpperLeft)
}

/// The size of a legend with these entries as fractions of a panel's plotting area (14 px
/// text, about 7 px a character, 40 px for the marker and padding, 19 px a line).
fn legend_fraction<DB: DrawingBackend>(texts: &[String], area: &DrawingArea<DB, plotters::coord::Shift>) -> (f64, f64) {
    let (w, h) = area.dim_in_pixel();
    let chars = texts.iter().map(|t| t.chars().count()).max().unwrap_or(0) as f64;
    let (lw, lh) = (7.0 * chars + 40.0, 19.0 * texts.len() as f64 + 14.0);
    (lw / (w as f64 - 90.0).max(1.0), lh / (h as f64 - 90.0).max(1.0))
}

/// A force arrow ready to draw: the mark, its vector in the view \[mm\], the length it would
/// have in the view's plane \[mm\], and its label.
struct Arrow<'a> {
    mark: &'a ForceMark,
    d: (f64, f64),
    full_mm: f64,
    text: String,
    distributed: bool,
}

/// The arrows of a panel: point forces scaled together (the largest 0.18 of the view), the
/// resultants of distributed loads scaled on their own (the largest 0.12 of the view; they are
/// of another kind, often far smaller than the contact forces).
fn arrow_marks<'a>(pic: &'a ShapePicture, h: &Vector3<f64>, v: &Vector3<f64>, span: f64) -> Vec<Arrow<'a>> {
    let fmax = pic.forces.iter().map(|f| f.force_n.norm()).fold(0.0, f64::max);
    let dmax = pic.distributed.iter().map(|d| d.0.force_n.norm()).fold(0.0, f64::max);
    let mut out = Vec::new();
    let mut push = |mark: &'a ForceMark, scale: f64, text: String, distributed: bool| {
        let d = (scale * h.dot(&mark.force_n), scale * v.dot(&mark.force_n));
        out.push(Arrow { mark, d, full_mm: scale * mark.force_n.norm(), text, distributed });
    };
    if fmax > 0.0 {
        for f in &pic.forces {
            push(f, 0.18 * span / fmax, force_label(f.force_n.norm()), false);
        }
    }
    if dmax > 0.0 {
        for (f, what) in &pic.distributed {
            push(f, 0.12 * span / dmax, format!("{what} {}", force_label(f.force_n.norm())), true);
        }
    }
    out
}

/// A plot file's directory must exist (plotters would report only `ImageError(IoError(…))`).
fn check_parent(path: &Path) -> Result<(), OutputError> {
    match path.parent().filter(|p| !p.as_os_str().is_empty()) {
        Some(dir) if !dir.is_dir() => Err(OutputError::Plot {
            path: path.to_path_buf(),
            message: format!("the directory {} does not exist (create it first)", dir.display()),
        }),
        _ => Ok(()),
    }
}

/// A view direction and its axis label.
#[derive(Debug, Clone)]
struct Axis {
    dir: Vector3<f64>,
    label: String,
}

/// View axes of the centreline: e1 along the clamp tangent (base to tip); e2 the direction of
/// the largest deflection away from that line, e3 = e1 × e2. When the clamp tangent is a world
/// axis, e2 and e3 are world axes too (labelled x, y, z); otherwise principal directions.
/// Also returns the spread of the deflection along e3 (zero for a planar rod) \[m\].
fn view_axes(pts: &[Vector3<f64>]) -> (Axis, Axis, Axis, f64) {
    let world = [("x", Vector3::x()), ("y", Vector3::y()), ("z", Vector3::z())];
    let (Some(p0), Some(p1)) = (pts.first(), pts.get(1)) else {
        let ax = |i: usize| Axis { dir: world[i].1, label: format!("{} [mm]", world[i].0) };
        return (ax(2), ax(0), ax(1), 0.0);
    };
    let chord = (p1 - p0).try_normalize(1e-300).unwrap_or(Vector3::z());
    // Snap a clamp tangent within 0.05 rad of a world axis onto it (the first chord is tilted by
    // half the first segment's bending angle).
    let e1 = world.iter().map(|(_, w)| w * w.dot(&chord).signum()).find(|w| w.dot(&chord) > 0.99875).unwrap_or(chord);
    let dev: Vec<Vector3<f64>> = pts.iter().map(|p| (p - p0) - e1 * e1.dot(&(p - p0))).collect();
    let spread = |d: &Vector3<f64>| dev.iter().map(|v| d.dot(v).abs()).fold(0.0, f64::max);
    let named = |d: &Vector3<f64>| {
        world.iter().find(|(_, w)| w.dot(d).abs() > 1.0 - 1e-9).map(|(n, w)| (n.to_string(), w.dot(d).signum()))
    };
    let mut e2 = match world
        .iter()
        .filter(|(_, w)| w.dot(&e1).abs() < 1e-9)
        .max_by(|a, b| spread(&a.1).total_cmp(&spread(&b.1)))
    {
        Some((_, w)) if named(&e1).is_some() => *w,
        _ => {
            let cov = dev.iter().map(|d| d * d.transpose()).sum::<Matrix3<f64>>() / pts.len() as f64;
            let eig = SymmetricEigen::new(cov);
            let i = (0..3).max_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b])).unwrap_or(0);
            let v = eig.eigenvectors.column(i).into_owned();
            (v - e1 * e1.dot(&v)).try_normalize(1e-300).unwrap_or_else(|| e1.cross(&Vector3::y()).normalize())
        }
    };
    if dev.iter().map(|d| e2.dot(d)).sum::<f64>() < 0.0 {
        e2 = -e2;
    }
    let e3 = e1.cross(&e2);
    let label = |d: &Vector3<f64>, fallback: &str| match named(d) {
        Some((n, sign)) => format!("{}{n} [mm]", if sign < 0.0 { "-" } else { "" }),
        None => format!("{fallback} [mm]"),
    };
    let spread3 = spread(&e3);
    (
        Axis { dir: e1, label: label(&e1, "along the clamp axis") },
        Axis { dir: e2, label: label(&e2, "deflection") },
        Axis { dir: e3, label: label(&e3, "out of plane") },
        spread3,
    )
}

type Panel<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// The chart of one panel, in millimetres.
type PanelChart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// What a panel shows: the centre and size of the view \[mm\], the legend's corner, the span
/// that sets the arrow lengths, and the arrows.
struct PanelView<'a> {
    cx: f64,
    cy: f64,
    xr: f64,
    yr: f64,
    corner: SeriesLabelPosition,
    span: f64,
    arrows: Vec<Arrow<'a>>,
}

/// Draw one projection (horizontal `h`, vertical `v`) of the picture.
fn draw_panel(
    area: &Panel,
    pic: &ShapePicture,
    h: &Vector3<f64>,
    v: &Vector3<f64>,
    origin: &Vector3<f64>,
    labels: (&str, &str),
    caption: &str,
) -> Result<(), Box<dyn std::error::Error>> {
    let mm = |p: &Vector3<f64>| (1e3 * h.dot(&(p - origin)), 1e3 * v.dot(&(p - origin)));
    let PanelView { cx, cy, xr, yr, corner, span, arrows } = panel_view(area, pic, &mm, h, v);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d((cx - 0.5 * xr)..(cx + 0.5 * xr), (cy - 0.5 * yr)..(cy + 0.5 * yr))?;
    chart.configure_mesh().x_desc(labels.0).y_desc(labels.1).light_line_style(WHITE.mix(0.0)).draw()?;
    for p in &pic.pegs {
        let (x, y) = mm(&p.center_m);
        let r = 1e3 * p.radius_m;
        let circle: Vec<(f64, f64)> = (0..=48)
            .map(|i| {
                let t = std::f64::consts::TAU * i as f64 / 48.0;
                (x + r * t.cos(), y + r * t.sin())
            })
            .collect();
        chart.draw_series(std::iter::once(Polygon::new(circle, RGBColor(200, 200, 200).filled())))?;
    }
    // The points first, the curve over them (else a good fit hides under the data).
    if !pic.points_m.is_empty() {
        chart
            .draw_series(pic.points_m.iter().map(|p| Circle::new(mm(p), 2, RGBColor(20, 60, 200).mix(0.6).filled())))?
            .label("observed points")
            .legend(|(x, y)| Circle::new((x + 9, y), 3, RGBColor(20, 60, 200).filled()));
    }
    chart
        .draw_series(LineSeries::new(pic.centreline_m.iter().map(mm), RGBColor(30, 120, 40).stroke_width(2)))?
        .label(pic.curve_label.clone().unwrap_or_else(|| "rod (truth)".into()))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], RGBColor(30, 120, 40).stroke_width(2)));
    for a in &arrows {
        draw_arrow(&mut chart, a, mm(&a.mark.at_m), span, cx, xr)?;
    }
    chart.configure_series_labels().position(corner).background_style(WHITE.mix(0.85)).border_style(BLACK).draw()?;
    Ok(())
}

/// The view of one panel: the data's extent at equal scales, grown to hold the arrows and
/// their labels, and (when the emptiest corner still holds data) the legend.
fn panel_view<'a>(
    area: &Panel,
    pic: &'a ShapePicture,
    mm: &dyn Fn(&Vector3<f64>) -> (f64, f64),
    h: &Vector3<f64>,
    v: &Vector3<f64>,
) -> PanelView<'a> {
    let all: Vec<(f64, f64)> = pic
        .centreline_m
        .iter()
        .chain(&pic.points_m)
        .map(mm)
        .chain(pic.pegs.iter().flat_map(|p| {
            let (x, y) = mm(&p.center_m);
            let r = 1e3 * p.radius_m;
            [(x - r, y - r), (x + r, y + r)]
        }))
        .collect();
    let (mut x0, mut x1, mut y0, mut y1) = all
        .iter()
        .fold((f64::MAX, f64::MIN, f64::MAX, f64::MIN), |a, &(x, y)| (a.0.min(x), a.1.max(x), a.2.min(y), a.3.max(y)));
    if !(x0.is_finite() && x1.is_finite()) {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    // Equal scales on both axes (so curvature and peg circles look right): the x range covers
    // the data, the y range is x range × the panel's aspect ratio, whichever is binding.
    let (w, hgt) = area.dim_in_pixel();
    let aspect = (hgt as f64 - 60.0).max(1.0) / (w as f64 - 70.0).max(1.0);
    let span_of = |x0: f64, x1: f64, y0: f64, y1: f64| {
        let xr = (x1 - x0).max((y1 - y0) / aspect).max(1.0) * 1.08;
        xr.max(xr * aspect)
    };
    // Arrow lengths are set by the data's extent; the view then grows to hold the arrows'
    // tails and their labels.
    let span = span_of(x0, x1, y0, y1);
    let arrows = arrow_marks(pic, h, v, span);
    for a in &arrows {
        let (tx, ty) = mm(&a.mark.at_m);
        for (px, py) in [(tx - a.d.0 * 1.25, ty - a.d.1 * 1.25), (tx, ty)] {
            (x0, x1, y0, y1) = (x0.min(px), x1.max(px), y0.min(py), y1.max(py));
        }
    }
    let (cx, mut cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let mut xr = (x1 - x0).max((y1 - y0) / aspect).max(1.0) * 1.08;
    let mut yr = xr * aspect;
    // The legend goes to the emptiest corner; when even that one holds data, the view grows
    // at that side by the legend's height, so the legend covers nothing.
    let mut occupied: Vec<(f64, f64)> = all.clone();
    let mut legend_texts: Vec<String> =
        vec![pic.curve_label.clone().unwrap_or_else(|| "rod (truth)".into()), "observed points".into()];
    for a in &arrows {
        let (tx, ty) = mm(&a.mark.at_m);
        if (a.d.0 * a.d.0 + a.d.1 * a.d.1).sqrt() < 0.25 * a.full_mm {
            legend_texts.push(format!("{}, normal to this view", a.text));
        } else {
            let tail = (tx - a.d.0, ty - a.d.1);
            occupied.extend((0..=10).map(|k| (tail.0 + a.d.0 * k as f64 / 10.0, tail.1 + a.d.1 * k as f64 / 10.0)));
            occupied.extend(std::iter::repeat_n((tail.0 - 0.1 * a.d.0, tail.1 - 0.1 * a.d.1), 40));
        }
    }
    let frac = legend_fraction(&legend_texts, area);
    let range = |cx: f64, cy: f64, xr: f64, yr: f64| ((cx - 0.5 * xr, cx + 0.5 * xr), (cy - 0.5 * yr, cy + 0.5 * yr));
    let (xr0, yr0) = range(cx, cy, xr, yr);
    let corner = emptiest_corner(&occupied, xr0, yr0, frac);
    if corner_count(&occupied, xr0, yr0, frac, &corner) > 0 {
        let grow = frac.1.clamp(0.05, 0.9) * yr * 1.15;
        let (lo, hi) = match corner {
            SeriesLabelPosition::UpperLeft | SeriesLabelPosition::UpperRight => (yr0.0, yr0.1 + grow),
            _ => (yr0.0 - grow, yr0.1),
        };
        yr = hi - lo;
        xr = xr.max(yr / aspect);
        yr = xr * aspect;
        // Keep the grown side's edge: shift so the data stay clear of the legend.
        cy = match corner {
            SeriesLabelPosition::UpperLeft | SeriesLabelPosition::UpperRight => lo + 0.5 * yr,
            _ => hi - 0.5 * yr,
        };
    }
    PanelView { cx, cy, xr, yr, corner, span, arrows }
}

/// Draw one force arrow with its head at `(tx, ty)` \[mm\] and its label beyond the tail (or,
/// nearly normal to this view, only its legend entry). `cx` and `xr` are the view's centre and
/// width.
fn draw_arrow(
    chart: &mut PanelChart,
    a: &Arrow,
    (tx, ty): (f64, f64),
    span: f64,
    cx: f64,
    xr: f64,
) -> Result<(), Box<dyn std::error::Error>> {
    let colour = if a.distributed { MAGENTA } else { RED };
    let len = (a.d.0 * a.d.0 + a.d.1 * a.d.1).sqrt();
    if len < 0.25 * a.full_mm {
        // Nearly normal to this view: named in the legend instead of a stub of an arrow.
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
            .label(format!("{}, normal to this view", a.text))
            .legend(move |(x, y)| Circle::new((x + 9, y), 4, colour.filled()));
        return Ok(());
    }
    let tail = (tx - a.d.0, ty - a.d.1);
    chart.draw_series(std::iter::once(PathElement::new(vec![tail, (tx, ty)], colour.stroke_width(2))))?;
    let (ux, uy) = (a.d.0 / len.max(1e-12), a.d.1 / len.max(1e-12));
    let head = 0.03 * span;
    let wing = |s: f64| (tx - head * ux + s * 0.5 * head * uy, ty - head * uy - s * 0.5 * head * ux);
    chart.draw_series(std::iter::once(Polygon::new(vec![(tx, ty), wing(1.0), wing(-1.0)], colour.filled())))?;
    // The label just beyond the tail, on the far side from the shaft, so the text never
    // crosses it: above or below the tail for a steep shaft (then shifted left or right to
    // stay inside the panel), beside it for a flat one.
    let gap = 0.015 * span;
    let at = (tail.0 - ux * gap, tail.1 - uy * gap);
    let vpos = if uy > 0.3 {
        VPos::Top
    } else if uy < -0.3 {
        VPos::Bottom
    } else {
        VPos::Center
    };
    let hpos = match vpos {
        VPos::Center if ux > 0.0 => HPos::Right,
        VPos::Center => HPos::Left,
        _ if at.0 > cx + 0.25 * xr => HPos::Right,
        _ if at.0 < cx - 0.25 * xr => HPos::Left,
        _ => HPos::Center,
    };
    let style = ("sans-serif", 14).into_font().color(&colour).pos(Pos::new(hpos, vpos));
    chart.draw_series(std::iter::once(Text::new(a.text.clone(), at, style)))?;
    Ok(())
}

/// `shape.png`: the rod, pegs, force arrows and observed points, in the rod's bending plane
/// (and a second, out-of-plane view when the shape is not planar).
pub fn shape_png(path: &Path, pic: &ShapePicture) -> Result<(), OutputError> {
    ensure_font();
    check_parent(path)?;
    let draw = || -> Result<(), Box<dyn std::error::Error>> {
        let (e1, e2, e3, spread3) = view_axes(&pic.centreline_m);
        let origin = pic.centreline_m.first().copied().unwrap_or_default();
        let three_d = spread3 > 1e-2 * pic.centreline_m.iter().map(|p| (p - origin).norm()).fold(0.0, f64::max);
        let size = if three_d { (1400, 700) } else { (1000, 600) };
        let root = BitMapBackend::new(path, size).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(&pic.title, ("sans-serif", 18))?;
        if three_d {
            let panels = root.split_evenly((1, 2));
            draw_panel(&panels[0], pic, &e1.dir, &e2.dir, &origin, (&e1.label, &e2.label), "main deflection")?;
            draw_panel(&panels[1], pic, &e1.dir, &e3.dir, &origin, (&e1.label, &e3.label), "second view")?;
        } else {
            draw_panel(&root, pic, &e1.dir, &e2.dir, &origin, (&e1.label, &e2.label), "")?;
        }
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| OutputError::Plot { path: path.to_path_buf(), message: e.to_string() })
}

/// Everything an estimate picture (the paper's Fig. 4) shows.
#[derive(Debug, Clone, Default)]
pub struct EstimatePicture {
    /// Title line.
    pub title: String,
    /// The fitted shape and the data, as in `shape.png` (forces: the estimated point forces).
    pub shape: ShapePicture,
    /// Estimated point forces: (σ \[m\], |F| \[N\]).
    pub dirac: Vec<(f64, f64)>,
    /// Estimated distribution: (s \[m\], |f(s)| [N/m]).
    pub fourier: Vec<(f64, f64)>,
    /// True load locations and magnitudes, when known: (s \[m\], |F| \[N\]).
    pub truth: Vec<(f64, f64)>,
    /// Rod length \[m\].
    pub length_m: f64,
}

/// The estimate picture: the data points and fitted shape above, the estimated loads along
/// the rod below (point forces as stems \[N\], the Fourier distribution as a curve [N/m] on
/// the right axis, true locations as dashed lines).
pub fn estimate_png(path: &Path, pic: &EstimatePicture) -> Result<(), OutputError> {
    ensure_font();
    check_parent(path)?;
    let draw = || -> Result<(), Box<dyn std::error::Error>> {
        let root = BitMapBackend::new(path, (1000, 900)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(&pic.title, ("sans-serif", 18))?;
        let (top, bottom) = root.split_vertically(520);
        let (e1, e2, _, _) = view_axes(&pic.shape.centreline_m);
        let origin = pic.shape.centreline_m.first().copied().unwrap_or_default();
        draw_panel(&top, &pic.shape, &e1.dir, &e2.dir, &origin, (&e1.label, &e2.label), "data and fitted shape")?;
        let l_mm = 1e3 * pic.length_m;
        let qmax = pic.fourier.iter().map(|d| d.1).fold(0.0, f64::max).max(1e-9) * 1.15;
        // Without point forces the distribution takes the left axis too.
        let forces_shown = !(pic.dirac.is_empty() && pic.truth.is_empty());
        let fmax = if forces_shown {
            pic.dirac.iter().chain(&pic.truth).map(|d| d.1).fold(0.0, f64::max).max(1e-9) * 1.15
        } else {
            qmax
        };
        let mut chart = ChartBuilder::on(&bottom)
            .caption(
                if pic.truth.is_empty() {
                    "estimated loads along the rod"
                } else {
                    "true and estimated loads along the rod"
                },
                ("sans-serif", 18),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .right_y_label_area_size(if pic.fourier.is_empty() || pic.dirac.is_empty() && pic.truth.is_empty() {
                0
            } else {
                60
            })
            .build_cartesian_2d(0.0..l_mm, 0.0..fmax)?
            .set_secondary_coord(0.0..l_mm, 0.0..qmax);
        let left = if forces_shown { "point force |F| [N]" } else { "distributed |f(s)| [N/m]" };
        chart.configure_mesh().x_desc("arc length s [mm]").y_desc(left).light_line_style(WHITE.mix(0.0)).draw()?;
        if !pic.fourier.is_empty() {
            let curve =
                LineSeries::new(pic.fourier.iter().map(|(s, f)| (1e3 * s, *f)), RGBColor(200, 120, 0).stroke_width(2));
            let drawn = if forces_shown {
                chart.configure_secondary_axes().y_desc("distributed |f(s)| [N/m]").draw()?;
                chart.draw_secondary_series(curve)?
            } else {
                chart.draw_series(curve)?
            };
            drawn
                .label("Fourier |f(s)|")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], RGBColor(200, 120, 0).stroke_width(2)));
        }
        for (s, f) in &pic.truth {
            let x = 1e3 * s;
            chart.draw_series(DashedLineSeries::new(vec![(x, 0.0), (x, fmax)], 6, 4, BLACK.stroke_width(1)))?;
            chart.draw_series(std::iter::once(Cross::new((x, *f), 6, BLACK.stroke_width(2))))?;
        }
        if !pic.truth.is_empty() {
            chart
                .draw_series(std::iter::empty::<Cross<(f64, f64), i32>>())?
                .label("truth (location, |F|)")
                .legend(|(x, y)| Cross::new((x + 9, y), 5, BLACK.stroke_width(2)));
        }
        for (s, f) in &pic.dirac {
            let x = 1e3 * s;
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(x, 0.0), (x, *f)],
                RGBColor(20, 60, 200).stroke_width(3),
            )))?;
        }
        if !pic.dirac.is_empty() {
            chart
                .draw_series(
                    pic.dirac.iter().map(|(s, f)| Circle::new((1e3 * s, *f), 5, RGBColor(20, 60, 200).filled())),
                )?
                .label("sliding Dirac |F|")
                .legend(|(x, y)| Circle::new((x + 9, y), 4, RGBColor(20, 60, 200).filled()));
        }
        // Everything drawn, in the left axis's units (the distribution rescaled to it).
        let mut drawn: Vec<(f64, f64)> = pic.fourier.iter().map(|(s, f)| (1e3 * s, f * fmax / qmax)).collect();
        for (s, f) in pic.dirac.iter().chain(&pic.truth) {
            drawn.extend((0..=10).map(|k| (1e3 * s, f * k as f64 / 10.0)));
        }
        chart
            .configure_series_labels()
            .position(emptiest_corner(&drawn, (0.0, l_mm), (0.0, fmax), (0.3, 0.3)))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| OutputError::Plot { path: path.to_path_buf(), message: e.to_string() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn force_labels_keep_three_significant_digits() {
        assert_eq!(force_label(0.005), "0.00500 N");
        assert_eq!(force_label(4.17), "4.17 N");
        assert_eq!(force_label(12.345), "12.3 N");
        assert_eq!(force_label(0.0), "0 N");
    }

    #[test]
    fn the_legend_goes_to_an_empty_corner() {
        // Data along the top edge and in the lower left: the lower right is free.
        let mut pts: Vec<(f64, f64)> = (0..=100).map(|i| (i as f64, 100.0)).collect();
        pts.push((1.0, 1.0));
        let c = emptiest_corner(&pts, (0.0, 100.0), (0.0, 100.0), (0.3, 0.2));
        assert!(matches!(c, SeriesLabelPosition::LowerRight), "{c:?}");
    }

    #[test]
    fn a_plot_into_a_missing_directory_names_it() {
        let p = std::env::temp_dir().join("rodload-no-such-dir-17").join("x.png");
        let e = shape_png(&p, &ShapePicture::default()).unwrap_err().to_string();
        assert!(e.contains("rodload-no-such-dir-17") && e.contains("does not exist"), "{e}");
    }
}
