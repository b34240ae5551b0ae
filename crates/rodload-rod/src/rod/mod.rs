//! The forward Cosserat rod model: section and stiffness, loads, the ODE, integrators and
//! the cantilever shooting solve. Knows neither scenario files nor output formats.

pub mod equations;
pub mod integrate;
pub mod loads;
pub mod propagate;
pub mod resultant;
pub mod route_table;
pub mod section;
pub mod shooting;
pub mod state;
pub mod tangents;
pub mod tendon;
pub mod tension;

pub use integrate::{IntegrationStats, Method};
pub use loads::{ContactLoad, DistributedLoad, FourierSeries, Frame, LoadSet, PointLoad, TipWrench};
pub use route_table::RouteTable;
pub use section::{Material, Rod, Section, Stiffness};
pub use shooting::{BasePose, BaseWrench, CantileverSolution, ShootingOptions, solve_cantilever};
pub use state::RodState;
pub use tendon::Tendon;
