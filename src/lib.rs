//! rodload: estimate the loads along a thin elastic rod from its observed shape.
//!
//! Data flows one way:
//!
//! ```text
//! scenario (TOML) ─→ rod (Cosserat model, shooting) + contact (pegs) ─→ truth
//!                 ─→ observe (seeded noise) ─→ estimate (Dirac, Fourier; never sees truth)
//!                 ─→ metrics (the only place truth meets estimate) ─→ trial ─→ run / sweep
//!                 ─→ output / report (CSV, JSON, plots) ─→ regress
//! ```
//!
//! Units: SI everywhere (m, N, N·m, Pa, kg/m³, rad); names that reach files carry a unit suffix.
//! Frames: `global` vectors are in the world frame; `local` vectors are in the material frame
//! R(s), whose third column is the rod tangent (the undeformed rod runs along local +z).
//! Signs follow the paper's eq. (3): n' = −f, m' = −p' × n; a point load F at σ gives
//! n(σ⁺) = n(σ⁻) − F; for a free tip n(L) = m(L) = 0, so n(0), m(0) equal the applied loads
//! and their moment about the base.
#![warn(missing_docs)]
#![deny(clippy::float_cmp)]

// The library crates under the module names they had in the single crate, so that
// `rodload::rod::…`, `crate::estimate::…` etc. in the app, tests, benches and examples stay.
// rodload-rod: the rod model (math, rod); rodload-contact: pegs; rodload-estimate: the
// estimator, which depends on the rod model only (docs/ARCHITECTURE.md); rodload-camera: the
// camera model and the extraction of points from photographs (no truth).
pub use rodload_camera as camera;
pub use rodload_contact as contact;
pub use rodload_estimate as estimate;
pub use rodload_rod::{math, rod};

pub mod api;
pub mod cli;
pub mod commands;
pub mod engine;
pub mod error;
pub mod frames;
pub mod limits;
pub mod metrics;
pub mod observe;
pub mod output;
pub mod paper;
pub mod regress;
pub mod render;
pub mod report;
pub mod run;
pub mod scenario;
pub mod sweep;
pub mod trial;
pub mod truth;
