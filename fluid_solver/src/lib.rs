//! `tfsi-fluid`: the built-in incompressible thermal fluid of the
//! co-simulation, on a fixed (Eulerian) grid of quadrilaterals and/or
//! triangles that also covers the solid (fictitious domain).
//!
//! - Taylor-Hood Q2/Q1 on quadrilaterals, P2/P1 on triangles, for
//!   velocity/pressure, second order for temperature (the velocity nodes),
//!   on `mesh.to_quadratic()` of a Quad4/Tri3 (or Quad9/Tri6) mesh;
//! - implicit Euler, BDF2 or steady; Picard (Oseen) iterations;
//! - energy with convection (SUPG), conduction and viscous dissipation;
//! - penalty rho w_i/eps (u_i - u~_i) and rho c w_i/eps (T_i - T~_i),
//!   lumped per node and implicit ([`PenaltyData`]);
//! - checkpoint/restore so the coupling can repeat a step.
//!
//! ```no_run
//! # use tfsi_fluid::{FluidSolver, FluidConfig, PenaltyData};
//! # fn f(config: FluidConfig, mesh: tfsi_mesh::Mesh) -> Result<(), tfsi_fluid::FluidError> {
//! let mut fluid = FluidSolver::new(config, &mesh)?;
//! fluid.checkpoint();
//! let report = fluid.advance(1e-3, &PenaltyData::none(fluid.n_nodes()))?;
//! # Ok(()) }
//! ```

// The element kernels index small fixed arrays by node and component;
// iterator chains would hide the index algebra the comments refer to.
#![allow(clippy::needless_range_loop)]

pub mod config;
pub mod cut;
pub mod error;
pub mod obstacle;
pub mod participant;
pub mod run;
pub mod solver;
pub mod space;
pub mod system;

/// Log to stderr, filtered by `RUST_LOG` or else `default_filter` (the
/// participant binary and the bench).
pub fn init_logging(default_filter: &str) {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_filter)),
        )
        .with_writer(std::io::stderr)
        .init();
}

pub use config::FluidConfig;
pub use error::FluidError;
pub use run::RunConfig;
pub use solver::{FluidSolver, PenaltyData, Sample, StepReport};
