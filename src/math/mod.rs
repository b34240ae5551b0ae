//! Small geometric helpers shared by the rod model and its users.
pub mod simd;
pub mod so3;
