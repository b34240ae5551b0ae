//! `rodload track`: read frames as they arrive, estimate each with the tracker
//! ([`crate::estimate::Tracker`]: warm from the last frame, cold when its tests say so), and
//! write `track.csv`, `track.jsonl` and the timeline as it goes (stdout: one JSON line per
//! frame, flushed, for a live pipe).

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;

use crate::cli::TrackArgs;
use crate::estimate::TrackedFrame;
use crate::frames::{FrameError, FrameReader};
use crate::metrics::{PointForce, Score, score_point_forces};
use crate::output;
use crate::report::track_plot::{self, TimelineLoad};
use crate::scenario::Scenario;

/// The files under `--out`, written as frames arrive.
struct Files {
    dir: PathBuf,
    csv: BufWriter<File>,
    jsonl: BufWriter<File>,
}

impl Files {
    fn create(dir: &Path) -> anyhow::Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let open = |name: &str| -> anyhow::Result<BufWriter<File>> {
            let p = dir.join(name);
            Ok(BufWriter::new(File::create(&p).with_context(|| format!("writing {}", p.display()))?))
        };
        let mut csv = open("track.csv")?;
        writeln!(csv, "{}", output::TRACK_CSV_HEADER)?;
        Ok(Self { dir: dir.to_path_buf(), csv, jsonl: open("track.jsonl")? })
    }

    fn frame(&mut self, rows: &[String], json: &str) -> anyhow::Result<()> {
        for r in rows {
            writeln!(self.csv, "{r}")?;
        }
        writeln!(self.jsonl, "{json}")?;
        self.csv.flush()?;
        self.jsonl.flush().with_context(|| format!("writing {}", self.dir.display()))
    }
}

/// What the summary reports.
#[derive(Default)]
struct Tally {
    warm_s: Vec<f64>,
    cold_s: Vec<f64>,
    reasons: std::collections::BTreeMap<&'static str, usize>,
    refused: usize,
    timeline: Vec<TimelineLoad>,
    /// Per frame with a truth: (frame, true count, estimated count, score).
    scored: Vec<(u64, usize, usize, Score)>,
}

/// How the tracked frames compare with `--truth`.
#[derive(serde::Serialize)]
struct TruthSummary {
    frames: usize,
    count_right: usize,
    location_err_mean_m: Option<f64>,
    magnitude_rel_mean: Option<f64>,
    /// Each frame at which the true count changes, and how many frames later the estimate's
    /// count first equals it (None: never).
    count_changes: Vec<(u64, Option<u64>)>,
}

/// `track_summary.json`.
#[derive(serde::Serialize)]
struct RunSummary<'a> {
    frames: usize,
    warm: usize,
    cold: usize,
    cold_reasons: &'a std::collections::BTreeMap<&'static str, usize>,
    refused: usize,
    median_warm_s: Option<f64>,
    median_cold_s: Option<f64>,
    median_s: Option<f64>,
    truth: Option<TruthSummary>,
}

impl RunSummary<'_> {
    /// `track_summary.csv`: a header and one row (empty fields: not known).
    fn csv(&self) -> String {
        let o = |x: Option<f64>| x.map(|v| format!("{v:e}")).unwrap_or_default();
        let t = self.truth.as_ref();
        let delays: Vec<String> = t
            .map(|t| t.count_changes.iter().map(|(_, d)| d.map_or("never".into(), |d| d.to_string())).collect())
            .unwrap_or_default();
        format!(
            "frames,warm,cold,refused,median_warm_s,median_cold_s,median_s,truth_frames,count_right,location_err_mean_m,magnitude_rel_mean,count_change_delays\n{},{},{},{},{},{},{},{},{},{},{},{}\n",
            self.frames,
            self.warm,
            self.cold,
            self.refused,
            o(self.median_warm_s),
            o(self.median_cold_s),
            o(self.median_s),
            t.map(|t| t.frames.to_string()).unwrap_or_default(),
            t.map(|t| t.count_right.to_string()).unwrap_or_default(),
            o(t.and_then(|t| t.location_err_mean_m)),
            o(t.and_then(|t| t.magnitude_rel_mean)),
            delays.join(" ")
        )
    }
}

fn median(v: &[f64]) -> Option<f64> {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied()
}

fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (n, sum) = v.fold((0usize, 0.0), |a, x| (a.0 + 1, a.1 + x));
    (n > 0).then(|| sum / n as f64)
}

impl Tally {
    fn add(&mut self, frame: u64, f: &TrackedFrame, elapsed_s: f64) {
        match f.cold {
            None => self.warm_s.push(elapsed_s),
            Some(r) => {
                self.cold_s.push(elapsed_s);
                *self.reasons.entry(r.name()).or_default() += 1;
            }
        }
        let smoothed = f.smoothed.as_deref().filter(|s| s.len() == f.estimate.loads.len());
        self.timeline.extend(f.estimate.loads.iter().enumerate().map(|(k, l)| TimelineLoad {
            frame,
            s_m: (l.s_m, l.s_sd_m),
            magnitude_n: (l.magnitude_n, l.magnitude_sd_n),
            cold: f.cold.is_some(),
            smoothed: smoothed.map(|s| ((s[k].s_m, s[k].s_sd_m), (s[k].magnitude_n, s[k].magnitude_sd_n))),
        }));
    }

    /// Score frame `frame` against its true loads.
    fn score(&mut self, frame: u64, f: &TrackedFrame, truth: &[Truth]) {
        let t: Vec<PointForce> =
            truth.iter().filter(|t| t.0 == frame).map(|t| PointForce { s_m: t.1, force_n: t.2 }).collect();
        let e: Vec<PointForce> =
            f.estimate.loads.iter().map(|l| PointForce { s_m: l.s_m, force_n: l.force_n }).collect();
        self.scored.push((frame, t.len(), e.len(), score_point_forces(&t, &e)));
    }

    fn truth_summary(&self) -> Option<TruthSummary> {
        if self.scored.is_empty() {
            return None;
        }
        let all = |f: fn(&Score) -> &Vec<Option<f64>>| {
            self.scored.iter().flat_map(move |s| f(&s.3).iter().flatten().copied())
        };
        let mut count_changes = Vec::new();
        for (i, w) in self.scored.windows(2).enumerate() {
            if w[1].1 != w[0].1 {
                let (at, want) = (w[1].0, w[1].1);
                let found = self.scored[i + 1..].iter().find(|s| s.2 == want && s.1 == want).map(|s| s.0 - at);
                count_changes.push((at, found));
            }
        }
        Some(TruthSummary {
            frames: self.scored.len(),
            count_right: self.scored.iter().filter(|s| s.3.count_correct).count(),
            location_err_mean_m: mean(all(|s| &s.location_err_m)),
            magnitude_rel_mean: mean(all(|s| &s.magnitude_rel)),
            count_changes,
        })
    }

    fn summary(&self) -> RunSummary<'_> {
        let all: Vec<f64> = self.warm_s.iter().chain(&self.cold_s).copied().collect();
        RunSummary {
            frames: all.len(),
            warm: self.warm_s.len(),
            cold: self.cold_s.len(),
            cold_reasons: &self.reasons,
            refused: self.refused,
            median_warm_s: median(&self.warm_s),
            median_cold_s: median(&self.cold_s),
            median_s: median(&all),
            truth: self.truth_summary(),
        }
    }

    fn text(&self) -> String {
        let ms = |v: &[f64]| median(v).map_or("–".into(), |m| format!("{:.2} ms", m * 1e3));
        let reasons: Vec<String> = self.reasons.iter().map(|(r, n)| format!("{n} {r}")).collect();
        let mut text = format!(
            "tracked {} frames: {} warm (median {} a frame), {} cold ({}; median {}); {} refused\n",
            self.warm_s.len() + self.cold_s.len(),
            self.warm_s.len(),
            ms(&self.warm_s),
            self.cold_s.len(),
            if reasons.is_empty() { "none".into() } else { reasons.join(", ") },
            ms(&self.cold_s),
            self.refused
        );
        if let Some(t) = self.truth_summary() {
            let opt =
                |x: Option<f64>, scale: f64, unit: &str| x.map_or("–".into(), |v| format!("{:.3} {unit}", v * scale));
            text += &format!(
                "against the truth: count right on {}/{} frames, mean location error {}, magnitude error {}\n",
                t.count_right,
                t.frames,
                opt(t.location_err_mean_m, 1e3, "mm"),
                opt(t.magnitude_rel_mean, 100.0, "%")
            );
            for (at, found) in &t.count_changes {
                let when = found.map_or("never followed".into(), |d| format!("followed {d} frames later"));
                text += &format!("  the true count changes at frame {at}: {when}\n");
            }
        }
        text
    }
}

/// A true load of `--truth`: frame, s \[m\], F \[N\].
type Truth = (u64, f64, nalgebra::Vector3<f64>);

/// The true loads of `--truth`.
fn read_truth(path: &Path) -> anyhow::Result<Vec<Truth>> {
    #[derive(serde::Deserialize)]
    struct Row {
        frame: u64,
        s_m: f64,
        force_x_n: f64,
        force_y_n: f64,
        force_z_n: f64,
    }
    let mut r = csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
    r.deserialize::<Row>()
        .map(|row| {
            let row = row.with_context(|| format!("reading {}", path.display()))?;
            let f = nalgebra::Vector3::new(row.force_x_n, row.force_y_n, row.force_z_n);
            Ok((row.frame, row.s_m, f))
        })
        .collect()
}

/// The frames of `--frames` (a file, or stdin as it arrives) or `--images`, and the name
/// of their source.
type Frames = Box<dyn Iterator<Item = Result<crate::frames::FramePoints, FrameError>>>;

/// The photographs of `--images` in sorted order, extracted one at a time as frames 0, 1, …
/// (`rodload extract`'s options: `--camera`, `--method`, `--colour`).
fn image_frames(scenario: &Scenario, args: &TrackArgs, pattern: &str) -> anyhow::Result<Frames> {
    let camera = args.camera.as_deref().context("`--images` needs `--camera`")?;
    let mut paths: Vec<PathBuf> = glob::glob(pattern)
        .with_context(|| format!("invalid `--images` pattern `{pattern}`"))?
        .collect::<Result<_, _>>()
        .with_context(|| format!("listing `--images` `{pattern}`"))?;
    paths.sort();
    anyhow::ensure!(!paths.is_empty(), "`--images` `{pattern}` matches no file");
    let file = crate::camera::CameraFile::from_path(camera)?;
    let ex_args = crate::cli::ExtractArgs {
        image: vec![],
        camera: vec![camera.to_path_buf()],
        rod: args.rod.clone(),
        out: PathBuf::new(),
        method: args.method,
        colour: args.colour.clone(),
        plane_normal: None,
        points: None,
        max_gap_px: None,
        debug: None,
    };
    let opts = super::extract::options(&ex_args, &file)?;
    let rod = super::extract::rod_geometry(scenario);
    Ok(Box::new(paths.into_iter().enumerate().map(move |(k, path)| {
        let frame = k as u64;
        let bad = |e: anyhow::Error| FrameError::BadImage {
            path: path.clone(),
            frame,
            message: crate::error::cli_message(&e),
        };
        let image = super::extract::read_image(&path).map_err(bad)?;
        let ex = crate::camera::extract(&image, &file.camera, &rod, &opts).map_err(|e| bad(e.into()))?;
        Ok(crate::frames::FramePoints { frame, points_m: ex.points_m, s_m: Some(ex.s_m), line: 0 })
    })))
}

/// Run `rodload track`; Ok(false): some frame was refused (and reported).
pub fn run(args: &TrackArgs) -> anyhow::Result<bool> {
    let scenario = Scenario::from_path(&args.rod)?;
    // The tracker of the flags, as `rodload.Tracker` in Python.
    let mut tracker = crate::api::tracker(&scenario, &crate::api::TrackerOptions::from(args))?;
    let truth = args.truth.as_deref().map(read_truth).transpose()?;
    let frames_path = args.frames.as_deref().unwrap_or(Path::new("-"));
    let stream = args.images.is_none() && frames_path.as_os_str() == "-";
    let (frames, name): (Frames, String) = if let Some(pattern) = &args.images {
        (image_frames(&scenario, args, pattern)?, pattern.clone())
    } else if stream {
        let input: Box<dyn BufRead> = Box::new(std::io::stdin().lock());
        (Box::new(FrameReader::new(input, "stdin")), "stdin".into())
    } else {
        let f = File::open(frames_path).with_context(|| format!("reading {}", frames_path.display()))?;
        let name = frames_path.display().to_string();
        let input: Box<dyn BufRead> = Box::new(BufReader::new(f));
        (Box::new(FrameReader::new(input, name.clone())), name)
    };
    let mut files = args.out.as_deref().map(Files::create).transpose()?;
    let to_stdout = stream || files.is_none();
    let mut stdout = std::io::stdout().lock();
    let mut tally = Tally::default();
    let refuse = |tally: &mut Tally, message: String| -> anyhow::Result<()> {
        if args.strict {
            anyhow::bail!("{message} (--strict)");
        }
        eprintln!("error: {message}; skipped");
        tally.refused += 1;
        Ok(())
    };
    for item in frames {
        let fp = match item {
            Ok(fp) if fp.frame % args.every != 0 => continue,
            Ok(fp) => fp,
            Err(e @ FrameError::Fatal { .. }) => return Err(e.into()),
            Err(e) => {
                refuse(&mut tally, e.to_string())?;
                continue;
            }
        };
        let t0 = Instant::now();
        let length_m = scenario.rod.length_m;
        let observed = crate::api::observed_points(fp.points_m, fp.s_m.as_deref(), length_m, "points")
            .and_then(|o| crate::api::with_known_noise(o, args.noise_sd_m, length_m, "points"));
        let f = match observed.and_then(|o| Ok(tracker.update_observed(o)?)) {
            Ok(f) => f,
            Err(e) => {
                let why = crate::error::cli_message(&e);
                let at = if args.images.is_some() { String::new() } else { format!(":{}", fp.line) };
                refuse(&mut tally, format!("{name}{at}: frame {}: {why}", fp.frame))?;
                continue;
            }
        };
        let elapsed_s = t0.elapsed().as_secs_f64();
        let json = output::track_json_line(fp.frame, &f, elapsed_s)?;
        if let Some(files) = files.as_mut() {
            files.frame(&output::track_csv_rows(fp.frame, &f, elapsed_s), &json)?;
        }
        if to_stdout {
            writeln!(stdout, "{json}")?;
            stdout.flush()?;
        }
        tally.add(fp.frame, &f, elapsed_s);
        if let Some(t) = &truth {
            tally.score(fp.frame, &f, t);
        }
    }
    if let Some(files) = &files
        && !tally.timeline.is_empty()
    {
        let title = format!("rodload track: {name}");
        let true_loads: Vec<_> = truth.iter().flatten().map(|t| (t.0, t.1, t.2.norm())).collect();
        track_plot::timeline_png(&files.dir.join("track.png"), &tally.timeline, &true_loads, &title)?;
    }
    if let Some(files) = &files {
        let p = files.dir.join("track_summary.json");
        let summary = tally.summary();
        let json = serde_json::to_string_pretty(&summary)?;
        std::fs::write(&p, json + "\n").with_context(|| format!("writing {}", p.display()))?;
        let p = files.dir.join("track_summary.csv");
        std::fs::write(&p, summary.csv()).with_context(|| format!("writing {}", p.display()))?;
    }
    if !args.quiet {
        eprint!("{}", tally.text());
        if let Some(files) = &files {
            eprintln!(
                "wrote {}/track.csv, track.jsonl, track.png, track_summary.json, track_summary.csv",
                files.dir.display()
            );
        }
    }
    Ok(tally.refused == 0)
}
