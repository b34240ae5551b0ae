//! `rodload simulate`: solve a scenario (peg contact included) and write its truth, its
//! observation and its picture.

use std::path::Path;

use anyhow::Context;

use crate::cli::EngineArg;
use crate::engine::EngineKind;
use crate::report::{self, plot};
use crate::{output, scenario::Scenario};

/// Run `rodload simulate`.
pub fn run(
    scenario_path: &Path,
    out: &Path,
    seed: Option<u64>,
    gravity: bool,
    plot: bool,
    engine: Option<EngineArg>,
    strict: bool,
) -> anyhow::Result<()> {
    let mut scenario = Scenario::from_path(scenario_path)?;
    match engine {
        Some(EngineArg::Cosserat) => scenario = scenario.with_engine(EngineKind::Cosserat),
        Some(EngineArg::Rapier) => scenario = scenario.with_engine(EngineKind::Rapier),
        None => {}
    }
    if gravity {
        scenario = scenario.with_gravity(true);
    }
    if let Some(seed) = seed {
        scenario.observation.seed = seed;
    }
    // A sequence's usual files are those of its frame 0.
    let sequence = scenario.motion.as_ref().map(|m| (scenario.clone(), m.frames));
    if sequence.is_some() {
        let name = std::mem::take(&mut scenario.name);
        scenario = scenario.at_frame(0)?;
        scenario.name = name;
    }
    let (gt, idle) = crate::api::simulate(&scenario, &scenario_path.display().to_string())?;
    anyhow::ensure!(!strict || idle.is_empty(), "{} (--strict makes this an error; nothing written)", idle.join("; "));
    for w in &idle {
        eprintln!("warning: {}: {w}", scenario.name);
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating output directory {}", out.display()))?;
    output::write_shape_csv(&out.join("shape.csv"), &gt.shape)?;
    output::write_truth_json(&out.join("truth.json"), &scenario, &gt)?;
    output::write_points_csv(&out.join("points.csv"), &gt.observation)?;
    output::write_points_truth_csv(&out.join("points_truth.csv"), &gt.observation)?;
    if plot {
        plot::shape_png(&out.join("shape.png"), &report::pictures::shape_picture(&scenario, &gt))?;
    }
    let tip = gt.shape.last().map(|s| s.p_m).unwrap_or_default();
    eprintln!(
        "{}: base force |n0| = {:.4} N, {} contacts, tip at ({:.2}, {:.2}, {:.2}) mm, {} engine, {} {}, {:.1} ms -> {}",
        scenario.name,
        gt.solution.base_force_n.norm(),
        gt.contacts.len(),
        tip.x * 1e3,
        tip.y * 1e3,
        tip.z * 1e3,
        gt.engine.kind,
        gt.engine.steps,
        match gt.engine.kind {
            EngineKind::Cosserat => "Newton iterations",
            EngineKind::Rapier => "time steps",
        },
        gt.elapsed_s * 1e3,
        out.display()
    );
    if let Some((moving, frames)) = &sequence {
        write_sequence(moving, *frames, out)?;
    }
    Ok(())
}

/// The frames of a scenario with `[motion]`: each solved and observed with its own seed,
/// written to frames.csv and frames_truth.csv as it is done.
fn write_sequence(scenario: &Scenario, frames: usize, out: &Path) -> anyhow::Result<()> {
    let t0 = std::time::Instant::now();
    let mut w = output::SequenceWriter::create(out)?;
    let mut warned = std::collections::BTreeSet::new();
    for f in 0..frames {
        let sc = scenario.at_frame(f)?;
        let (gt, idle) = crate::api::simulate(&sc, &format!("frame {f} of {}", scenario.name))?;
        for w in idle {
            // A peg's gap changes from frame to frame: each peg is named once.
            let peg = w.split(" touches").next().unwrap_or_default().to_string();
            if warned.insert(peg) {
                eprintln!("warning: {} frame {f}: {w}", scenario.name);
            }
        }
        let loads: Vec<_> = crate::trial::truth_forces(&gt).iter().map(|p| (p.s_m, p.force_n)).collect();
        w.frame(f, &gt.observation.points_m, &loads)
            .with_context(|| format!("writing {}/frames.csv", out.display()))?;
    }
    eprintln!(
        "{}: {frames} frames (seeds {}..={}) in {:.1} s -> {}/frames.csv, frames_truth.csv",
        scenario.name,
        scenario.observation.seed,
        scenario.observation.seed.wrapping_add(frames as u64 - 1),
        t0.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(())
}
