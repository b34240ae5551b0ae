//! `rodload track` end to end (issue 29): a moving scenario simulated by the independent
//! forward solver and tracked against its true loads; the live pipe on stdin (a JSON line per
//! frame as soon as the frame is complete, a partial last frame); bad frames reported and
//! skipped, or ending the run with `--strict`.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

#[path = "support/scratch.rs"]
mod scratch;
use scratch::Scratch;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rodload"))
}

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/tracking").join(name)
}

fn run(cmd: &mut Command) -> Output {
    let o = cmd.output().expect("runs rodload");
    eprintln!("{}", String::from_utf8_lossy(&o.stderr));
    o
}

/// Simulate `name` into `dir`: frames.csv, frames_truth.csv.
fn simulate(name: &str, dir: &Path) {
    let o = run(bin().arg("simulate").arg(scenario(name)).arg("--out").arg(dir).arg("--no-plot"));
    assert!(o.status.success());
}

#[test]
fn a_sliding_peg_is_tracked_warm_with_every_count_right() {
    let s = Scratch::in_suite("track_cli", "sliding");
    simulate("sliding_peg.toml", &s.path("sim"));
    let o = run(bin()
        .args(["track", "--quiet", "--rod"])
        .arg(scenario("sliding_peg.toml"))
        .arg("--frames")
        .arg(s.path("sim/frames.csv"))
        .arg("--truth")
        .arg(s.path("sim/frames_truth.csv"))
        .arg("--out")
        .arg(s.path("track")));
    assert!(o.status.success() && o.stdout.is_empty(), "with --out, nothing on stdout");
    let csv = std::fs::read_to_string(s.path("track/track.csv")).expect("track.csv");
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(rodload::output::TRACK_CSV_HEADER));
    assert_eq!(lines.count(), 30, "one row per frame and load");
    let jsonl = std::fs::read_to_string(s.path("track/track.jsonl")).expect("track.jsonl");
    let frames: Vec<serde_json::Value> = jsonl.lines().map(|l| serde_json::from_str(l).expect("JSON")).collect();
    assert_eq!(frames.len(), 30);
    assert_eq!(frames[0]["start"], "cold_first");
    assert!(frames[1..].iter().filter(|f| f["start"] == "warm").count() >= 25, "mostly warm");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(s.path("track/track_summary.json")).expect("summary"))
            .expect("JSON");
    // The true contact of each frame (the contact solver's), within 2 mm and 3 %.
    assert_eq!(summary["truth"]["count_right"], 30, "{summary}");
    assert!(summary["truth"]["location_err_mean_m"].as_f64().expect("error") < 2e-3, "{summary}");
    assert!(summary["truth"]["magnitude_rel_mean"].as_f64().expect("error") < 0.03, "{summary}");
    assert!(std::fs::metadata(s.path("track/track.png")).expect("track.png").len() > 10_000);
}

/// The rows of frames 0..n of `frames.csv`, each frame followed by an empty line.
fn frames_text(frames_csv: &Path, n: u64) -> (String, Vec<String>) {
    let text = std::fs::read_to_string(frames_csv).expect("frames.csv");
    let mut lines = text.lines();
    let header = lines.next().expect("header").to_string();
    let mut out = Vec::new();
    let rows: Vec<&str> = lines.collect();
    for f in 0..n {
        let prefix = format!("{f},");
        let frame: Vec<&str> = rows.iter().copied().filter(|r| r.starts_with(&prefix)).collect();
        out.push(frame.join("\n") + "\n\n");
    }
    (header + "\n", out)
}

#[test]
fn the_live_pipe_answers_each_frame_before_the_next_arrives() {
    let s = Scratch::in_suite("track_cli", "pipe");
    simulate("out_of_plane.toml", &s.path("sim"));
    let (header, frames) = frames_text(&s.path("sim/frames.csv"), 3);
    let mut child = bin()
        .args(["track", "--quiet", "--frames", "-", "--rod"])
        .arg(scenario("out_of_plane.toml"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawns");
    let mut stdin = child.stdin.take().expect("stdin");
    let mut stdout = BufReader::new(child.stdout.take().expect("stdout"));
    stdin.write_all(header.as_bytes()).expect("writes");
    for (f, frame) in frames.iter().enumerate() {
        stdin.write_all(frame.as_bytes()).expect("writes");
        stdin.flush().expect("flushes");
        // The frame's line comes while stdin is still open: the pipe does not wait for more.
        let mut line = String::new();
        stdout.read_line(&mut line).expect("reads a line");
        let v: serde_json::Value = serde_json::from_str(&line).expect("one JSON object per line");
        assert_eq!(v["frame"], f as u64, "{line}");
        assert_eq!(v["loads"].as_array().expect("loads").len(), 1, "{line}");
    }
    // A partial last frame: its row is cut short. Reported, skipped, and the exit says so.
    stdin.write_all(b"3,0.001,0.0").expect("writes");
    drop(stdin);
    let o = child.wait_with_output().expect("ends");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("stdin:") && err.contains("frame 3") && err.contains("partial row"), "{err}");
}

#[test]
fn bad_frames_are_reported_and_skipped_or_end_the_run_with_strict() {
    let s = Scratch::in_suite("track_cli", "bad");
    simulate("sliding_peg.toml", &s.path("sim"));
    let (header, frames) = frames_text(&s.path("sim/frames.csv"), 5);
    // Frame 1 holds a NaN, frame 2 has five points, frame 0 comes again after frame 3.
    let nan: String = frames[1]
        .lines()
        .enumerate()
        .map(|(i, l)| {
            let mut f: Vec<&str> = l.split(',').collect();
            if i == 40 {
                f[2] = "NaN";
            }
            f.join(",") + "\n"
        })
        .collect();
    let few: String = frames[2].lines().take(5).map(|l| format!("{l}\n")).collect::<String>() + "\n";
    let text = [header, frames[0].clone(), nan, few, frames[3].clone(), frames[0].clone(), frames[4].clone()].concat();
    let path = s.write("bad.csv", &text);
    let track = |strict: bool| {
        let mut c = bin();
        c.args(["track", "--rod"]).arg(scenario("sliding_peg.toml")).arg("--frames").arg(&path);
        if strict {
            c.arg("--strict");
        }
        run(&mut c)
    };
    let o = track(false);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    let out = String::from_utf8_lossy(&o.stdout);
    let done: Vec<u64> = out
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).expect("JSON")["frame"].as_u64().expect("frame"))
        .collect();
    assert_eq!(done, [0, 3, 4], "{err}");
    assert!(err.contains("frame 1") && err.contains("not finite"), "{err}");
    assert!(err.contains("frame 2") && err.contains("points"), "{err}");
    assert!(err.contains("frames out of order: frame 0 after frame 3"), "{err}");
    assert!(err.contains("3 refused"), "{err}");
    let o = track(true);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), 1, "--strict stops at the first bad frame");
    assert!(err.contains("--strict"), "{err}");
}

/// `track --images`: photographs of the paper's Table I test 5 with its peg moved 5 mm a frame
/// (rendered by `rodload render` from the truth of the independent forward solve), extracted
/// and tracked: each frame's load where `simulate` of that frame's scenario puts the contact,
/// within issue 24's targets for photographs (2.5 mm, 2.5 %). A file that is no photograph is
/// reported and skipped (exit 1 at the end); a pattern that matches nothing is refused.
#[test]
fn photographs_in_sequence_are_tracked() {
    let s = Scratch::in_suite("track_cli", "images");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let base = std::fs::read_to_string(root.join("scenarios/paper/table1_test05.toml")).expect("scenario");
    let camera = root.join("scenarios/cameras/paper_1080p.toml");
    let z0 = "1.181542691247e-1";
    assert!(base.contains(z0), "the peg's centre z");
    std::fs::create_dir_all(s.path("photos")).expect("dir");
    let mut truth = Vec::new();
    for k in 0..3 {
        let z = 0.1181542691247 + 0.005 * k as f64;
        let sc = s.write(&format!("frame{k}.toml"), &base.replace(z0, &format!("{z:.12e}")));
        let o = run(bin().arg("simulate").arg(&sc).arg("--out").arg(s.path(&format!("sim{k}"))).arg("--no-plot"));
        assert!(o.status.success());
        let t: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(s.path(&format!("sim{k}/truth.json"))).expect("truth"))
                .expect("JSON");
        let c = &t["contacts"][0];
        truth.push((c["s_m"].as_f64().expect("s"), c["magnitude_n"].as_f64().expect("|F|")));
        let png = s.path(&format!("photos/frame_{k}.png"));
        let o = run(bin()
            .arg("render")
            .arg(&sc)
            .arg("--camera")
            .arg(&camera)
            .arg("--out")
            .arg(&png)
            .args(["--seed", &format!("{}", k + 1)]));
        assert!(o.status.success());
    }
    let pattern = format!("{}/frame_*.png", s.path("photos").display());
    let track = |out: &str| {
        run(bin()
            .args(["track", "--quiet", "--rod"])
            .arg(root.join("scenarios/paper/table1_test05.toml"))
            .args(["--images", &pattern])
            .arg("--camera")
            .arg(&camera)
            .arg("--out")
            .arg(s.path(out)))
    };
    let o = track("track");
    assert!(o.status.success());
    let jsonl = std::fs::read_to_string(s.path("track/track.jsonl")).expect("track.jsonl");
    let frames: Vec<serde_json::Value> = jsonl.lines().map(|l| serde_json::from_str(l).expect("JSON")).collect();
    assert_eq!(frames.len(), 3);
    for (f, (s_true, f_true)) in frames.iter().zip(&truth) {
        let loads = f["loads"].as_array().expect("loads");
        assert_eq!(loads.len(), 1, "{f}");
        let (s_est, m_est) = (loads[0]["s_m"].as_f64().expect("s"), loads[0]["magnitude_n"].as_f64().expect("|F|"));
        assert!((s_est - s_true).abs() <= 2.5e-3, "frame {}: at {s_est} m, true {s_true} m", f["frame"]);
        assert!((m_est - f_true).abs() <= 0.025 * f_true, "frame {}: {m_est} N, true {f_true} N", f["frame"]);
    }
    // A file that is no photograph: reported by name and skipped, the others tracked.
    std::fs::write(s.path("photos/frame_3.png"), "not a png").expect("write");
    let o = track("track_bad");
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("frame_3.png: frame 3:") && err.contains("skipped"), "{err}");
    let jsonl = std::fs::read_to_string(s.path("track_bad/track.jsonl")).expect("track.jsonl");
    assert_eq!(jsonl.lines().count(), 3);
    // Nothing matches.
    let o = run(bin()
        .args(["track", "--rod"])
        .arg(root.join("scenarios/paper/table1_test05.toml"))
        .args(["--images", &format!("{}/none_*.png", s.path("photos").display())])
        .arg("--camera")
        .arg(&camera));
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("matches no file"));
}

/// `--smooth-*`: every row of track.csv and every JSON line carries the smoothed load (here
/// the constant-velocity model on the sliding peg, within 2 mm and 3 % of the contact solver's
/// force like the frames' own); without the flags the columns are empty and the key absent;
/// a negative process noise is refused by its flag's name.
#[test]
fn smoothing_adds_the_smoothed_loads_and_refuses_a_bad_process_noise() {
    let s = Scratch::in_suite("track_cli", "smoothing");
    simulate("sliding_peg.toml", &s.path("sim"));
    let track = |extra: &[&str], out: &str| {
        run(bin()
            .args(["track", "--quiet", "--rod"])
            .arg(scenario("sliding_peg.toml"))
            .arg("--frames")
            .arg(s.path("sim/frames.csv"))
            .args(extra)
            .arg("--out")
            .arg(s.path(out)))
    };
    let o = track(
        &["--smooth-motion", "constant-velocity", "--smooth-location-m", "5e-5", "--smooth-force-n", "2e-3"],
        "on",
    );
    assert!(o.status.success());
    let truth = std::fs::read_to_string(s.path("sim/frames_truth.csv")).expect("truth");
    let truth: Vec<Vec<f64>> =
        truth.lines().skip(1).map(|l| l.split(',').map(|x| x.parse().expect("number")).collect()).collect();
    let csv = std::fs::read_to_string(s.path("on/track.csv")).expect("track.csv");
    let header: Vec<&str> = csv.lines().next().expect("header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let (s_col, m_col) = (col("smoothed_s_m"), col("smoothed_magnitude_n"));
    for (row, t) in csv.lines().skip(1).zip(&truth) {
        let v: Vec<&str> = row.split(',').collect();
        let (s_m, mag): (f64, f64) = (v[s_col].parse().expect("smoothed s"), v[m_col].parse().expect("smoothed |F|"));
        let true_mag = t[3..6].iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!((s_m - t[2]).abs() < 2e-3, "{row}");
        assert!((mag - true_mag).abs() < 0.03 * true_mag, "{row}");
    }
    let jsonl = std::fs::read_to_string(s.path("on/track.jsonl")).expect("track.jsonl");
    assert!(jsonl.lines().all(|l| l.contains("\"smoothed\":[")), "every frame has its smoothed loads");
    assert!(track(&[], "off").status.success());
    let csv = std::fs::read_to_string(s.path("off/track.csv")).expect("track.csv");
    assert!(csv.lines().skip(1).all(|l| l.ends_with(",,,,,,")), "no smoothing: empty columns");
    assert!(!std::fs::read_to_string(s.path("off/track.jsonl")).expect("jsonl").contains("smoothed"));
    let o = track(&["--smooth-location-m", "-0.001"], "bad");
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--smooth-location-m") && err.contains("at least 0"), "{err}");
}

/// A frames file with the `s_m` column: the sliding peg's frames without their first 30 mm
/// (a sensor that starts past the clamp), each point at its nominal arc length. With the
/// column every frame's contact (the contact solver's) is found within 4 σ; the
/// same points without it are refused frame by frame (they span 85 % of the rod), not
/// estimated as if they began at the clamp.
#[test]
fn frames_with_measured_arc_lengths_cover_part_of_the_rod() {
    let s = Scratch::in_suite("track_cli", "arc_lengths");
    simulate("sliding_peg.toml", &s.path("sim"));
    let text = std::fs::read_to_string(s.path("sim/frames.csv")).expect("frames.csv");
    let rows: Vec<Vec<&str>> = text.lines().skip(1).map(|l| l.split(',').collect()).collect();
    let per_frame = rows.iter().filter(|r| r[0] == "0").count();
    let (mut with, mut without) = ("frame,x_m,y_m,z_m,s_m\n".to_string(), "frame,x_m,y_m,z_m\n".to_string());
    for (i, r) in rows.iter().enumerate() {
        let s_m = 0.2 * (i % per_frame) as f64 / (per_frame - 1) as f64;
        if s_m >= 0.03 {
            with += &format!("{},{s_m:e}\n", r.join(","));
            without += &format!("{}\n", r.join(","));
        }
    }
    std::fs::write(s.path("with.csv"), with).expect("write");
    std::fs::write(s.path("without.csv"), without).expect("write");
    let truth = std::fs::read_to_string(s.path("sim/frames_truth.csv")).expect("truth");
    let truth: Vec<Vec<f64>> =
        truth.lines().skip(1).map(|l| l.split(',').map(|x| x.parse().expect("number")).collect()).collect();
    let track = |frames: &str| {
        run(bin()
            .args(["track", "--quiet", "--rod"])
            .arg(scenario("sliding_peg.toml"))
            .arg("--frames")
            .arg(s.path(frames)))
    };
    let o = track("with.csv");
    assert!(o.status.success());
    let good: Vec<serde_json::Value> =
        String::from_utf8_lossy(&o.stdout).lines().map(|l| serde_json::from_str(l).expect("JSON")).collect();
    assert_eq!(good.len(), 30);
    for (g, t) in good.iter().zip(&truth) {
        let true_mag = t[3..6].iter().map(|x| x * x).sum::<f64>().sqrt();
        let l = &g["loads"][0];
        let f = |k: &str| l[k].as_f64().expect(k);
        assert!((f("s_m") - t[2]).abs() < 4.0 * f("s_sd_m"), "{g}");
        assert!((f("magnitude_n") - true_mag).abs() < 4.0 * f("magnitude_sd_n"), "{g}");
    }
    let o = track("without.csv");
    assert!(!o.status.success() && o.stdout.is_empty(), "every frame refused");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.matches("the points span").count(), 30, "{err}");
}
