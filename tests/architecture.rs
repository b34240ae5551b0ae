//! The crate graph is the architecture (docs/ARCHITECTURE.md): the estimator depends on the rod
//! model only, so the compiler keeps it from seeing truth, contact, observation settings or
//! scenarios; the rod model depends on no other rodload crate. These tests read the manifests
//! and fail when a dependency crosses that line, in any dependency table: `[dependencies]`,
//! `[dev-dependencies]`, `[build-dependencies]` and their `[target.'cfg(..)'.*]` forms, by
//! key, by `package = "…"` rename, or by a `path` into a forbidden package.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

const TABLES: [&str; 3] = ["dependencies", "dev-dependencies", "build-dependencies"];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn manifest(dir: &Path) -> toml::Table {
    let path = dir.join("Cargo.toml");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    text.parse::<toml::Table>().unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The package name of a directory's manifest.
fn package_name(dir: &Path) -> Option<String> {
    let text = std::fs::read_to_string(dir.join("Cargo.toml")).ok()?;
    let table = text.parse::<toml::Table>().ok()?;
    table.get("package")?.get("name")?.as_str().map(str::to_string)
}

/// Every dependency of the manifest in `dir`, each named as the package it really is: its key,
/// or its `package = "…"`, or the package at its `path`, all three when they differ.
fn dependencies(dir: &Path) -> BTreeSet<String> {
    let m = manifest(dir);
    let mut tables: Vec<(&str, &toml::Table)> = Vec::new();
    for name in TABLES {
        if let Some(t) = m.get(name).and_then(toml::Value::as_table) {
            tables.push((name, t));
        }
    }
    if let Some(targets) = m.get("target").and_then(toml::Value::as_table) {
        for (cfg, target) in targets {
            for name in TABLES {
                if let Some(t) = target.get(name).and_then(toml::Value::as_table) {
                    tables.push((cfg.as_str(), t));
                }
            }
        }
    }
    // Any other key spelled like a dependency table (e.g. `dev_dependencies`, which cargo
    // accepts) would escape the check: refuse it outright.
    for key in m.keys() {
        assert!(
            !key.contains("dependencies") || TABLES.contains(&key.as_str()),
            "{}: unexpected table `{key}`",
            dir.display()
        );
    }
    let mut out = BTreeSet::new();
    for (_, table) in tables {
        for (key, spec) in table {
            out.insert(key.clone());
            if let Some(package) = spec.get("package").and_then(toml::Value::as_str) {
                out.insert(package.to_string());
            }
            if let Some(path) = spec.get("path").and_then(toml::Value::as_str)
                && let Some(name) = package_name(&dir.join(path))
            {
                out.insert(name);
            }
        }
    }
    out
}

fn assert_none_of(krate: &str, forbidden: &[&str]) {
    let dir = root().join("crates").join(krate);
    let deps = dependencies(&dir);
    let crossing: Vec<&&str> = forbidden.iter().filter(|f| deps.contains(**f)).collect();
    assert!(
        crossing.is_empty(),
        "{krate} must not depend on {crossing:?} (docs/ARCHITECTURE.md); it depends on {deps:?}"
    );
}

#[test]
fn the_estimator_depends_on_the_rod_model_only() {
    assert_none_of("rodload-estimate", &["rodload", "rodload-contact", "parry3d-f64", "rapier3d-f64"]);
    let deps = dependencies(&root().join("crates/rodload-estimate"));
    assert!(deps.contains("rodload-rod"), "the estimator builds on the rod model: {deps:?}");
}

#[test]
fn the_rod_model_depends_on_no_other_rodload_crate() {
    assert_none_of("rodload-rod", &["rodload", "rodload-contact", "rodload-estimate", "parry3d-f64", "rapier3d-f64"]);
}

#[test]
fn contact_depends_on_neither_the_estimator_nor_the_app() {
    assert_none_of("rodload-contact", &["rodload", "rodload-estimate", "rapier3d-f64"]);
}

/// The camera and extraction are the user's input path from photographs: no truth (the app,
/// contact, the engines), no estimator; the rod model's math at most.
#[test]
fn the_camera_sees_no_truth_and_no_estimator() {
    assert_none_of(
        "rodload-camera",
        &["rodload", "rodload-contact", "rodload-estimate", "parry3d-f64", "rapier3d-f64"],
    );
}

/// The Python bindings (crates/rodload-py, docs/python.md) sit on top of the app, as the CLI
/// does: no package depends on them, and they are not published.
#[test]
fn the_python_bindings_sit_on_top() {
    for krate in ["rodload-rod", "rodload-contact", "rodload-estimate", "rodload-camera"] {
        assert_none_of(krate, &["rodload-py"]);
    }
    assert!(!dependencies(&root()).contains("rodload-py"), "the app must not depend on the Python bindings");
    let m = manifest(&root().join("crates/rodload-py"));
    let publish = m.get("package").and_then(|p| p.get("publish")).and_then(toml::Value::as_bool);
    assert_eq!(publish, Some(false), "crates/rodload-py is built by maturin, never published to crates.io");
}

/// Every package under crates/ is checked above; a new one has to be placed in the graph here.
#[test]
fn every_library_crate_has_its_rule() {
    let mut names: Vec<String> = std::fs::read_dir(root().join("crates"))
        .expect("crates/")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        ["rodload-camera", "rodload-contact", "rodload-estimate", "rodload-py", "rodload-rod"],
        "add the new crate's rule to this file"
    );
}

/// The check sees through the spellings cargo accepts (a rename, a path, a target table).
#[test]
fn the_check_catches_a_crossing_however_it_is_spelled() {
    let dir = std::env::temp_dir().join(format!("rodload-architecture-{}", std::process::id()));
    let krate = dir.join("crates/fake");
    std::fs::create_dir_all(&krate).unwrap();
    std::fs::write(dir.join("Cargo.toml"), "[package]\nname = \"rodload\"\n").unwrap();
    for (spelling, expect) in [
        ("[dependencies]\nrodload-contact = { workspace = true }\n", "rodload-contact"),
        ("[dev-dependencies]\ncontact = { package = \"rodload-contact\", version = \"0.1\" }\n", "rodload-contact"),
        ("[target.'cfg(unix)'.build-dependencies]\nparry3d-f64 = \"0.31\"\n", "parry3d-f64"),
        ("[dependencies]\napp = { path = \"../..\" }\n", "rodload"),
    ] {
        std::fs::write(krate.join("Cargo.toml"), format!("[package]\nname = \"fake\"\n\n{spelling}")).unwrap();
        let deps = dependencies(&krate);
        assert!(deps.contains(expect), "{spelling}: {deps:?}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
