//! Peg contact: rigid cylinders pressing on the rod, and the frictionless contact equilibrium.
pub mod peg;
pub mod solve;

pub use peg::Peg;
pub use solve::{ContactOptions, ContactSolution, SolvedContact, solve_contact};
