//! The subcommands that are more than a call: their flags checked, the library run, the
//! results written.

/// `rodload estimate`.
pub mod estimate;

/// `rodload extract`.
pub mod extract;

/// `rodload render`.
pub mod render;

/// `rodload estimate --image … --camera …` (extract, then estimate).
pub mod photo;

/// `rodload paper-scenarios`.
pub mod paper_scenarios;

/// `rodload run`.
pub mod run;

/// `rodload simulate`.
pub mod simulate;

/// `rodload sweep` and `rodload plot`.
pub mod sweep;

/// `rodload track`.
pub mod track;
