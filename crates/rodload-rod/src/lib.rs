//! rodload-rod: the forward Cosserat rod model of rodload, without I/O.
//!
//! - [`math`]: rotations (SO(3)), the damped Newton method, dot products and SIMD helpers;
//! - [`rod`]: section and stiffness, loads, the rod ODE and its tangent, the integrators and
//!   the cantilever shooting solve;
//! - [`error`]: [`RodError`] (an invalid rod or load description) and [`SolveError`] (a failed
//!   integration or shooting solve).
//!
//! It depends on no other rodload crate: contact (rodload-contact), the estimator
//! (rodload-estimate) and the app (rodload) build on it.
//!
//! Units: SI everywhere (m, N, N·m, Pa, kg/m³, rad). Frames: `global` vectors are in the world
//! frame; `local` vectors are in the material frame R(s), whose third column is the rod tangent
//! (the undeformed rod runs along local +z). Signs follow the paper's eq. (3): n' = −f,
//! m' = −p' × n; a point load F at σ gives n(σ⁺) = n(σ⁻) − F.
//!
//! A small tip load on a spring-steel cantilever bends it as Euler–Bernoulli says,
//! δ = P L³ / (3 E I):
//!
//! ```
//! use nalgebra::Vector3;
//! use rodload_rod::rod::{self, BasePose, Frame, LoadSet, PointLoad, Rod, ShootingOptions, TipWrench};
//!
//! let rod = Rod::spring_steel_wire(0.2);
//! let p = 1e-4; // N, along x at the tip
//! let load = PointLoad { s_m: 0.2, force_n: Vector3::new(p, 0.0, 0.0), moment_nm: Vector3::zeros(), frame: Frame::Global };
//! let loads = LoadSet::new(rod.length_m, vec![load], vec![], TipWrench::default())?;
//! let opts = ShootingOptions::new(&rod);
//! let base = BasePose::default();
//! let sol = rod::solve_cantilever(&rod, &base, &loads, &opts)?;
//! let tip = rod::shooting::sample(&rod, &loads, opts.method, &sol.initial_state(&base), &[rod.length_m])?[0];
//! let euler_bernoulli = p * 0.2_f64.powi(3) / (3.0 * rod.stiffness().k_bt.x);
//! assert!((tip.p_m.x - euler_bernoulli).abs() < 1e-3 * euler_bernoulli);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![warn(missing_docs)]
#![deny(clippy::float_cmp)]

pub mod error;
pub mod math;
pub mod rod;

pub use error::{RodError, SolveError};
