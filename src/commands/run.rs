//! `rodload run`: the main job on scenario files or directories: simulate, estimate, score,
//! and write the tables and pictures.

use std::path::Path;

use anyhow::Context;

use crate::cli::EngineArg;
use crate::engine::EngineKind;
use crate::report::{self};

/// The engine an `--engine` value names.
pub fn engine_kind(e: EngineArg) -> EngineKind {
    match e {
        EngineArg::Cosserat => EngineKind::Cosserat,
        EngineArg::Rapier => EngineKind::Rapier,
    }
}

/// Run `rodload run`.
pub fn run(paths: &[std::path::PathBuf], seeds: u64, out: &Path, engine: Option<EngineArg>) -> anyhow::Result<()> {
    let paths = if paths.is_empty() { vec![std::path::PathBuf::from("scenarios/paper")] } else { paths.to_vec() };
    let files = crate::run::scenario_files(&paths)?;
    anyhow::ensure!(
        !files.is_empty(),
        "no scenario files in {}: pass scenario files, or directories holding *.toml",
        paths.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
    );
    anyhow::ensure!(seeds >= 1, "invalid `--seeds` = 0: need at least one noise draw");
    crate::limits::check_seeds("--seeds", seeds)?;
    let total = files.len() as u64 * seeds;
    let mut results = Vec::new();
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} estimates, {per_sec}, ETA {eta} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    for f in &files {
        for seed in 1..=seeds {
            bar.set_message(format!("{} seed {seed}", f.file_stem().map(|x| x.to_string_lossy()).unwrap_or_default()));
            let stem = f.file_stem().map(|x| x.to_string_lossy().into_owned()).unwrap_or_default();
            let figure = (seed == 1).then(|| out.join("fig4").join(format!("{stem}.png")));
            if let Some(fig) = &figure {
                std::fs::create_dir_all(fig.parent().unwrap_or(out))
                    .with_context(|| format!("creating {}", fig.display()))?;
            }
            if let Some(r) = crate::run::run_case(f, seed, figure.as_deref(), engine.map(engine_kind))? {
                let loc: Vec<String> = r
                    .score
                    .location_err_m
                    .iter()
                    .map(|e| e.map(|x| format!("{:.2}", x * 1e3)).unwrap_or("-".into()))
                    .collect();
                let line = format!(
                    "{} seed {seed}: {} of {} loads, location errors [{}] mm, resultant error {:.3} N, {:.0} ms",
                    r.name,
                    r.estimate.len(),
                    r.truth.len(),
                    loc.join(", "),
                    r.score.resultant_err_n,
                    r.elapsed_s * 1e3
                );
                // Without a terminal the bar is hidden: keep the per-case lines in the log.
                let say = |line: String| if bar.is_hidden() { eprintln!("{line}") } else { bar.println(line) };
                // A peg that touches nothing (issue 26 item 4), once per scenario: the truth is
                // the same for every seed.
                if seed == 1 {
                    r.idle_pegs.iter().for_each(|w| say(format!("warning: {}: {w}", r.name)));
                }
                say(line);
                results.push(r);
            }
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    let written = report::run_tables::write_tables(out, &results)?;
    print!("{}", report::run_tables::summary(&results));
    let paper = if written.len() > 2 { ", table1.csv and table2.csv: the paper's Tables I and II" } else { "" };
    eprintln!("wrote {}/{} (loads.csv: every load of every scenario{paper})", out.display(), written.join(", "));
    Ok(())
}
