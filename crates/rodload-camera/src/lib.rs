//! rodload-camera: photographs in, points out. The user's input path from a camera: it knows
//! the camera and the rod's clamp, never the truth, the scenario or the estimator.
//!
//! - [`model`]: the pinhole camera with OpenCV's distortion (k1, k2, p1, p2, k3) and pose
//!   `x_cam = R x_world + t`; projection, the iterative undistortion, rays and planes;
//! - [`file`](mod@file): its files (rodload's TOML `[camera]`, OpenCV's `calibrateCamera` YAML / JSON);
//! - [`segment`]: the rod's colour (an HSV box, and a linear chroma weight for sub-pixel work);
//! - [`extract`](mod@extract): one photograph → the rod's ordered centreline in metres (the paper's sliding
//!   window, or sub-pixel centres across the local normal), on the rod's plane;
//! - [`twoview`]: two views' image centrelines → the 3D centreline (epipolar matching).
//!
//! Units: metres in the world, pixels as `_px`; pixel (0, 0) is the centre of the top-left
//! pixel (OpenCV's convention). docs/camera.md has the conventions and the measured accuracy.
//!
//! A point seen through a distorted lens comes back onto its plane:
//!
//! ```
//! use nalgebra::{Matrix3, Vector3};
//! use rodload_camera::model::{Camera, Distortion, Plane};
//!
//! let camera = Camera {
//!     image_size_px: [1920, 1080],
//!     focal_px: [2000.0, 2003.0],
//!     principal_point_px: [962.5, 537.0],
//!     distortion: Distortion::from_array([-0.12, 0.05, 5e-4, -3e-4, 0.0]),
//!     rotation: Matrix3::identity(),
//!     translation_m: Vector3::new(0.0, 0.0, 0.5),
//! };
//! camera.validate()?;
//! let board = Plane { point_m: Vector3::zeros(), normal: Vector3::z() };
//! let x = Vector3::new(0.11, -0.06, 0.0);
//! let px = camera.project(&x).expect("in front of the camera");
//! let back = camera.back_project(px, &board).expect("the ray meets the board");
//! assert!((back - x).norm() < 1e-12);
//! # Ok::<(), rodload_camera::CameraError>(())
//! ```
#![warn(missing_docs)]
#![deny(clippy::float_cmp)]

pub mod error;
pub mod extract;
pub mod file;
pub mod model;
pub mod segment;
pub mod twoview;

pub use error::CameraError;
pub use extract::{ExtractOptions, Extraction, Method, RodGeometry, extract, extract_two_views};
pub use file::CameraFile;
pub use model::{Camera, Distortion, Plane, Ray};
pub use segment::ColourRange;
