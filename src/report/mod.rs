//! Figures and tables drawn from computed results (never recomputing physics).
/// Picture builders (what `shape.png` and the estimate panels show).
pub mod pictures;
pub mod plot;
pub mod summary_text;
/// The sweep's plots, from its summary CSV.
pub mod sweep_plots;
