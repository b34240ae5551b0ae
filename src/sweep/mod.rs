//! `rodload sweep` and `rodload merge`: trials over a grid of cells × scenarios × seeds, run in
//! parallel (rayon), appended to `rows.csv` as each finishes, resumable, shardable, and
//! summarised into `summary.csv` and `choose_n.csv`.
//!
//! A work item is (scenario, cell, seed), numbered in grid order (scenario, then cell, then
//! seed). Each (scenario, truth variant) is solved once (the engine, peg friction and rapier
//! segments of [`grid::TruthVariant`]), before the trials that observe it. `--shard K/M` runs the items with number ≡ K − 1 (mod M). After the last item the
//! rows are rewritten in grid order, so a finished sweep's `rows.csv` does not depend on
//! thread timing or on interruptions (apart from the `elapsed_s` column).

pub mod grid;
pub mod lock;
pub mod rows;
pub mod summary;

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::Context;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::engine::EngineKind;
use crate::scenario::Scenario;
use crate::trial;
use crate::truth::{self, GroundTruth};
use grid::{Cell, Shard, SweepSpec, TruthVariant};
use rows::{Row, Status};

/// `DIR/sweep.json`: what produced the rows, checked on resume and by `merge`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The grid.
    pub spec: SweepSpec,
    /// Scenario names, in grid order.
    pub scenarios: Vec<String>,
    /// The shard of this directory (None: all items).
    pub shard: Option<Shard>,
}

/// How to run a sweep.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// Output directory.
    pub out: PathBuf,
    /// Run only this shard.
    pub shard: Option<Shard>,
    /// Worker threads (None: one per core).
    pub jobs: Option<usize>,
    /// Show a progress bar on stderr.
    pub progress: bool,
}

/// What a sweep did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SweepReport {
    /// Items of this shard.
    pub items: usize,
    /// Items found finished in `rows.csv` and skipped.
    pub resumed: usize,
    /// Items run now.
    pub ran: usize,
    /// Rows with status `failed`.
    pub failed: usize,
    /// The Fourier order recommendations (text).
    pub recommendation: String,
}

/// The scenarios of a spec, loaded.
fn load_scenarios(spec: &SweepSpec) -> anyhow::Result<Vec<(PathBuf, Scenario)>> {
    let files = crate::run::scenario_files(&spec.scenarios)?;
    anyhow::ensure!(!files.is_empty(), "no scenario files given (pass files or directories of *.toml)");
    let mut out = Vec::new();
    let mut names = HashSet::new();
    for f in files {
        let sc = Scenario::from_path(&f)?;
        anyhow::ensure!(
            !sc.name.chars().any(char::is_control),
            "the scenario name {:?} of {} holds a line break or another control character; rows.csv keys its rows \
             by name: give the file a `name = \"...\"` on one line",
            sc.name,
            f.display()
        );
        anyhow::ensure!(
            names.insert(sc.name.clone()),
            "two scenarios are named `{}`; rows are keyed by scenario name",
            sc.name
        );
        out.push((f, sc));
    }
    Ok(out)
}

/// The grid-order number of every (scenario, cell, seed).
fn grid_order(manifest: &Manifest) -> HashMap<(String, String, u64), usize> {
    let cells = manifest.spec.cells();
    let mut m = HashMap::new();
    for s in &manifest.scenarios {
        for c in &cells {
            for seed in 1..=manifest.spec.seeds {
                let n = m.len();
                m.insert((s.clone(), c.id(), seed), n);
            }
        }
    }
    m
}

/// Sort rows into grid order (rows outside the grid last, by key).
fn sort_rows(manifest: &Manifest, rows: &mut [Row]) {
    let order = grid_order(manifest);
    rows.sort_by_key(|r| (order.get(&r.key()).copied().unwrap_or(usize::MAX), r.key()));
}

/// Write `summary.csv` and `choose_n.csv` next to `rows.csv`; returns the recommendation text.
pub fn write_summaries(dir: &Path, rows: &[Row]) -> anyhow::Result<String> {
    let s = summary::summarise(rows);
    summary::write(&dir.join("summary.csv"), &s)?;
    let lines = summary::choose_order(&s);
    if lines.is_empty() {
        return Ok(String::new());
    }
    summary::write_choose_order(&dir.join("choose_n.csv"), &lines)
}

fn read_manifest(dir: &Path) -> anyhow::Result<Option<Manifest>> {
    let p = dir.join("sweep.json");
    if !p.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
    Ok(Some(serde_json::from_str(&text).with_context(|| format!("{} is not a sweep manifest", p.display()))?))
}

fn write_manifest(dir: &Path, m: &Manifest) -> anyhow::Result<()> {
    let p = dir.join("sweep.json");
    std::fs::write(&p, serde_json::to_string_pretty(m)? + "\n").with_context(|| format!("writing {}", p.display()))
}

/// The `engine`, `friction` and `segments` columns of a row whose truth `sc` (the scenario as
/// its cell's truth variant solves it) made.
fn truth_columns(sc: &Scenario) -> (String, Option<f64>, Option<usize>) {
    let friction = sc.pegs.iter().map(|p| p.friction).reduce(f64::max);
    let segments = (sc.engine.kind == EngineKind::Rapier).then_some(sc.engine.rapier.segments);
    (sc.engine.kind.name().to_string(), friction, segments)
}

/// The largest tangential/normal ratio over the contacts of a truth (None without contacts).
fn tangential_ratio(gt: &GroundTruth) -> Option<f64> {
    gt.contacts.iter().filter(|c| c.normal_n > 0.0).map(|c| c.tangential_n / c.normal_n).reduce(f64::max)
}

/// Fill the truth columns of rows read from a rows.csv of before them (empty `engine`): their
/// cells have no truth axes, so their truth was each scenario's own. The same for the rule and
/// choice columns ([`Row::fill_choice_columns`]), and `model_correct` of the `auto` rows of
/// before it (from the row's true point loads and its scenario's distributed loads, which no
/// truth axis changes).
fn fill_truth_columns(rows: &mut [Row], scenarios: &[(PathBuf, Scenario)]) {
    rows.iter_mut().for_each(Row::fill_choice_columns);
    let scenario = |name: &str| scenarios.iter().find(|(_, s)| s.name == name).map(|(_, s)| s);
    for r in rows.iter_mut().filter(|r| r.engine.is_empty()) {
        if let Some(sc) = scenario(&r.scenario) {
            (r.engine, r.friction, r.segments) = truth_columns(sc);
        }
    }
    for r in rows.iter_mut().filter(|r| r.density_ratio.is_none()) {
        if let Some(sc) = scenario(&r.scenario) {
            r.set_observation(&sc.observation);
        }
    }
    for r in rows.iter_mut().filter(|r| r.model_correct.is_none()) {
        if let Some(sc) = scenario(&r.scenario) {
            r.model_correct = rows::model_correct(r, sc.user_distributed_loads);
        }
    }
}

/// Refuse a friction or segments cell that would reach a cosserat truth (the engine is
/// frictionless and refuses μ > 0; it has no segments), naming the scenario and the fix, before
/// anything runs.
fn check_friction_engines(cells: &[Cell], scenarios: &[(PathBuf, Scenario)]) -> anyhow::Result<()> {
    for c in cells {
        for (f, sc) in scenarios {
            let solved = c.truth.apply(sc)?;
            if solved.engine.kind != EngineKind::Cosserat {
                continue;
            }
            if let Some(mu) = c.truth.friction.filter(|mu| *mu > 0.0) {
                anyhow::ensure!(
                    solved.pegs.is_empty(),
                    "`friction` {mu} reaches {} ({}), whose engine is cosserat: the cosserat engine is frictionless; \
                     add `engine = [\"rapier\"]` to the sweep (or `--engine rapier`)",
                    sc.name,
                    f.display()
                );
            }
            if let Some(n) = c.truth.segments {
                anyhow::bail!(
                    "`segments` {n} reaches {} ({}), whose engine is cosserat: segments apply to the rapier chain; \
                     add `engine = [\"rapier\"]` to the sweep (or `--engine rapier`)",
                    sc.name,
                    f.display()
                );
            }
        }
    }
    Ok(())
}

/// Refuse a cell whose error model does not fit a scenario (e.g. more outliers than observed
/// points, a missing part that leaves fewer than 3), naming the cell, the scenario and the rule,
/// before anything runs.
fn check_error_models(cells: &[Cell], scenarios: &[(PathBuf, Scenario)]) -> anyhow::Result<()> {
    for c in cells {
        for (f, sc) in scenarios {
            let mut o = sc.observation;
            if let Some(p) = c.points {
                o.points = p;
            }
            c.observation.apply(&mut o);
            if let Err(e) = o.check_error_models(sc.rod.length_m) {
                anyhow::bail!("the cell {} on {} ({}): {e}", c.id(), sc.name, f.display());
            }
        }
    }
    Ok(())
}

/// Refuse a camera cell that reaches a scenario without a camera, and a noise or error-model
/// cell that reaches a photographed one (its camera replaces the noise on points), naming the
/// cell, the scenario and the fix, before anything runs (issue 25).
fn check_cameras(cells: &[Cell], scenarios: &[(PathBuf, Scenario)]) -> anyhow::Result<()> {
    for c in cells {
        for (f, sc) in scenarios {
            let seen = c.camera.apply(sc).with_context(|| format!("the cell {} on {}", c.id(), f.display()))?;
            if !seen.cameras.is_empty() && (c.noise_m.is_some() || c.observation != grid::ErrorModel::default()) {
                anyhow::bail!(
                    "the cell {} on {} ({}): noise and error models act on points, but this scenario is photographed \
                     ([camera]): drop them, or add `camera_views = [0]` (points) to compare",
                    c.id(),
                    sc.name,
                    f.display()
                );
            }
        }
    }
    Ok(())
}

/// The work of one truth: (scenario index, truth variant index) and its (cell index, seed)s.
type TruthGroup = ((usize, usize), Vec<(usize, u64)>);

/// One work item's row (`sc`: the scenario as its cell's truth variant solves it).
fn run_item(sc: &Scenario, gt: &Result<GroundTruth, String>, cell: &Cell, spec: &SweepSpec, seed: u64) -> Row {
    let mut obs_spec = sc.observation;
    obs_spec.seed = seed;
    if let Some(n) = cell.noise_m {
        obs_spec.noise_sd_m = n;
    }
    if let Some(p) = cell.points {
        obs_spec.points = p;
    }
    cell.observation.apply(&mut obs_spec);
    let mut row = Row::start(&sc.name, cell, seed, obs_spec.noise_sd_m, obs_spec.points);
    row.set_observation(&obs_spec);
    (row.engine, row.friction, row.segments) = truth_columns(sc);
    let gt = match gt {
        Ok(gt) => gt,
        Err(e) => return row.failed(format!("simulating the scenario failed: {e}")),
    };
    row.loads_true = Some(trial::truth_forces(gt).len());
    row.truth_tangential_ratio = tangential_ratio(gt);
    if cell.camera.photographs() && !sc.cameras.is_empty() {
        // Photographed (issue 25): the camera's errors replace the noise on points.
        row.noise_m = None;
    }
    let outcome = (|| -> anyhow::Result<trial::Trial> {
        let sc = &cell.camera.apply(sc)?;
        let obs = crate::render::observe_scenario(sc, gt, &obs_spec)?;
        // The sparse Fourier candidate of the automatic models: the default order, lowered to
        // what the observed points support (as `rodload run` and `estimate --terms auto`).
        let base_len = crate::estimate::BaseParams::of(sc.base_known).len();
        let sparse_order = crate::estimate::default_fourier_order_for(obs.points_m.len(), base_len).max(1);
        let model = cell.trial_model(spec, sparse_order, || crate::estimate::noise_rms_m(&obs.points_m));
        trial::run_told(sc, gt, &obs, &model, cell.told)
    })();
    match outcome {
        Ok(t) => {
            let mut row = row.with_trial(&t);
            row.model_correct = rows::model_correct(&row, sc.user_distributed_loads);
            row
        }
        Err(e) => row.failed(trial::failure_reason(&e)),
    }
}

/// Run (or resume) a sweep.
pub fn run(spec: &SweepSpec, opts: &SweepOptions) -> anyhow::Result<SweepReport> {
    spec.validate()?;
    let spec = &spec.normalized();
    if let Some(j) = opts.jobs {
        crate::limits::check_jobs("--jobs", j)?;
    }
    let scenarios = load_scenarios(spec)?;
    crate::limits::check_sweep_items(scenarios.len(), spec.cells().len(), spec.seeds)?;
    check_friction_engines(&spec.cells(), &scenarios)?;
    check_error_models(&spec.cells(), &scenarios)?;
    check_cameras(&spec.cells(), &scenarios)?;
    let manifest = Manifest {
        spec: spec.clone(),
        scenarios: scenarios.iter().map(|(_, s)| s.name.clone()).collect(),
        shard: opts.shard,
    };
    std::fs::create_dir_all(&opts.out).with_context(|| format!("creating {}", opts.out.display()))?;
    let _lock = lock::DirLock::acquire(&opts.out)?;
    if let Some(old) = read_manifest(&opts.out)? {
        anyhow::ensure!(
            old == manifest,
            "{} holds a sweep with other arguments (see its sweep.json); rerun with the same arguments to \
             resume, or choose another --out",
            opts.out.display()
        );
    }
    let rows_path = opts.out.join("rows.csv");
    let mut done = if rows_path.exists() { rows::read(&rows_path)? } else { Vec::new() };
    fill_truth_columns(&mut done, &scenarios);
    // Rewrite what was complete (drops a partial last line; an older format becomes this
    // one), then append.
    rows::write_all(&rows_path, &done)?;
    write_manifest(&opts.out, &manifest)?;
    let finished: HashSet<(String, String, u64)> = done.iter().map(Row::key).collect();
    let cells = spec.cells();
    let mut items = Vec::new();
    let mut n = 0;
    for (si, (_, sc)) in scenarios.iter().enumerate() {
        for (ci, cell) in cells.iter().enumerate() {
            for seed in 1..=spec.seeds {
                if opts.shard.is_none_or(|s| s.owns(n)) {
                    items.push((si, ci, seed, finished.contains(&(sc.name.clone(), cell.id(), seed))));
                }
                n += 1;
            }
        }
    }
    let total = items.len();
    let todo: Vec<(usize, usize, u64)> = items.iter().filter(|i| !i.3).map(|&(s, c, seed, _)| (s, c, seed)).collect();
    let resumed = total - todo.len();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(opts.jobs.unwrap_or(0)).build()?;
    // Work grouped by truth: each needed (scenario, truth variant) is solved once, by the
    // worker that then runs its trials, so rows are appended as soon as their truth exists
    // (a sweep of slow rapier truths writes as it goes, and an interruption keeps them) and a
    // truth is dropped after its last trial.
    let variants: Vec<TruthVariant> = spec.truth_variants();
    let variant_of: Vec<usize> =
        cells.iter().map(|c| variants.iter().position(|v| v.id() == c.truth.id()).unwrap_or(0)).collect();
    let mut groups: Vec<TruthGroup> = Vec::new();
    for &(si, ci, seed) in &todo {
        let key = (si, variant_of[ci]);
        match groups.iter_mut().find(|g| g.0 == key) {
            Some(g) => g.1.push((ci, seed)),
            None => groups.push((key, vec![(ci, seed)])),
        }
    }
    let rapier = groups
        .iter()
        .filter(|((si, vi), _)| {
            variants[*vi].apply(&scenarios[*si].1).is_ok_and(|sc| sc.engine.kind == EngineKind::Rapier)
        })
        .count();
    if opts.progress && rapier > 0 {
        eprintln!("sweep: {} truths to solve, {rapier} of them by the rapier engine (seconds each)", groups.len());
    }
    let bar =
        if opts.progress { indicatif::ProgressBar::new(todo.len() as u64) } else { indicatif::ProgressBar::hidden() };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} trials, {per_sec}, ETA {eta} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let appender = Mutex::new(rows::Appender::open(&rows_path)?);
    // Each idle-peg warning once per scenario (its variants share the pegs).
    let warned = Mutex::new(std::collections::BTreeSet::new());
    let written: anyhow::Result<()> = pool.install(|| {
        groups.par_iter().try_for_each(|&((si, vi), ref items)| {
            let (sc, gt) = match variants[vi].apply(&scenarios[si].1) {
                Ok(sc) => {
                    let gt = truth::solve(&sc).map_err(|e| e.to_string());
                    (sc, gt)
                }
                Err(e) => (scenarios[si].1.clone(), Err(format!("making the truth variant: {e}"))),
            };
            if let Ok(gt) = &gt {
                for w in crate::engine::idle_pegs(&sc, gt) {
                    let line = format!("warning: {}: {w}", sc.name);
                    if warned.lock().map(|mut set| set.insert(line.clone())).unwrap_or(false) {
                        bar.suspend(|| eprintln!("{line}"));
                    }
                }
            }
            items.par_iter().try_for_each(|&(ci, seed)| {
                let row = run_item(&sc, &gt, &cells[ci], spec, seed);
                appender.lock().map_err(|_| anyhow::anyhow!("a worker panicked while writing"))?.append(&row)?;
                bar.inc(1);
                Ok(())
            })
        })
    });
    bar.finish_and_clear();
    written?;
    drop(appender);
    done = rows::read(&rows_path)?;
    sort_rows(&manifest, &mut done);
    rows::write_all(&rows_path, &done)?;
    let recommendation = write_summaries(&opts.out, &done)?;
    let failed = done.iter().filter(|r| r.status != Status::Ok).count();
    Ok(SweepReport { items: total, resumed, ran: todo.len(), failed, recommendation })
}

/// Which settings of two sweeps differ, for `merge`'s refusal: "model: \"dirac\" vs
/// \"both\"; seeds: 5 vs 3" (at most four, each value cut to 60 characters).
fn manifest_difference(a: &Manifest, b: &Manifest) -> String {
    let (va, vb) = (serde_json::to_value(a).unwrap_or_default(), serde_json::to_value(b).unwrap_or_default());
    let flat = |v: &serde_json::Value| -> Vec<(String, String)> {
        let mut out = Vec::new();
        if let Some(o) = v.as_object() {
            for (k, x) in o {
                match x.as_object() {
                    Some(inner) => out.extend(inner.iter().map(|(k2, y)| (k2.clone(), y.to_string()))),
                    // The manifest's own `scenarios` are the names (the spec's are the paths).
                    None if k == "scenarios" => out.push(("scenario names".into(), x.to_string())),
                    None => out.push((k.clone(), x.to_string())),
                }
            }
        }
        out
    };
    let (fa, fb) = (flat(&va), flat(&vb));
    let cut = |s: &str| {
        if s.chars().count() > 60 { format!("{}…", s.chars().take(60).collect::<String>()) } else { s.to_string() }
    };
    let mut diffs: Vec<String> = Vec::new();
    for (k, x) in &fa {
        let y = fb.iter().find(|(k2, _)| k2 == k).map(|(_, y)| y.as_str()).unwrap_or("(absent)");
        if x != y {
            diffs.push(format!("{k}: {} vs {}", cut(x), cut(y)));
        }
    }
    for (k, y) in &fb {
        if !fa.iter().any(|(k2, _)| k2 == k) {
            diffs.push(format!("{k}: (absent) vs {}", cut(y)));
        }
    }
    let n = diffs.len();
    diffs.truncate(4);
    if n > 4 {
        diffs.push(format!("and {} more", n - 4));
    }
    if diffs.is_empty() { "their sweep.json differ".into() } else { diffs.join("; ") }
}

/// `rodload merge`: join shard directories (same grid; shards of different sweeps are refused, naming what differs) into `out`. Returns (rows, missing items,
/// duplicates dropped).
pub fn merge(dirs: &[PathBuf], out: &Path) -> anyhow::Result<(usize, usize, usize)> {
    anyhow::ensure!(!dirs.is_empty(), "no shard directories given");
    let mut manifest: Option<Manifest> = None;
    let mut counts: Vec<(PathBuf, usize, usize)> = Vec::new();
    let mut all: Vec<Row> = Vec::new();
    for d in dirs {
        let m = read_manifest(d)?
            .ok_or_else(|| anyhow::anyhow!("{} has no sweep.json: not a sweep directory", d.display()))?;
        if let (Some(a), Some(b)) = (counts.first(), m.shard) {
            anyhow::ensure!(
                a.1 == b.count,
                "{} is shard {}/{} but {} is shard {}/{}: shards of one sweep share M; rerun with the same --shard \
                 K/M count",
                d.display(),
                b.index,
                b.count,
                a.0.display(),
                a.2,
                a.1
            );
        }
        if let Some(sh) = m.shard {
            counts.push((d.clone(), sh.count, sh.index));
        }
        let m = Manifest { shard: None, ..m };
        if let Some(first) = &manifest {
            if *first != m {
                anyhow::bail!(
                    "{} and {} are shards of different sweeps: {}. Merge only the shards of one sweep (the same \
                     scenarios, --config and flags; each shard's DIR/sweep.json records them)",
                    dirs[0].display(),
                    d.display(),
                    manifest_difference(first, &m)
                );
            }
        } else {
            manifest = Some(m);
        }
        all.extend(rows::read(&d.join("rows.csv"))?);
    }
    all.iter_mut().for_each(Row::fill_choice_columns);
    let manifest = manifest.expect("at least one directory");
    let mut seen = HashSet::new();
    let before = all.len();
    all.retain(|r| seen.insert(r.key()));
    let duplicates = before - all.len();
    sort_rows(&manifest, &mut all);
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let _lock = lock::DirLock::acquire(out)?;
    rows::write_all(&out.join("rows.csv"), &all)?;
    write_manifest(out, &manifest)?;
    write_summaries(out, &all)?;
    let expected = grid_order(&manifest).len();
    Ok((all.len(), expected.saturating_sub(all.len()), duplicates))
}
