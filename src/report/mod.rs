//! Figures and tables drawn from computed results (never recomputing physics).
/// Picture builders (what `shape.png` and the estimate panels show).
pub mod pictures;
pub mod plot;
/// The tables of `rodload run` (table1.csv, table2.csv, loads.csv, summary.md).
pub mod run_tables;
pub mod summary_text;
/// The sweep's plots, from its summary CSV.
pub mod sweep_plots;
pub mod track_plot;
