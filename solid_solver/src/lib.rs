//! `tfsi-solid`: linear thermo-elasticity by the finite-element method.
//!
//! Small strain, isotropic material, plane strain in 2D, P1/Q1 (and P2/Q2)
//! Lagrange elements. Momentum by Newmark (beta 1/4, gamma 1/2), heat by
//! implicit Euler, solved monolithically each step (see [`solver`]).
//! Standalone use: `tfsi-solid run solid.toml`.

pub mod config;
pub mod material;
pub mod model;
pub mod output;
pub mod participant;
pub mod solver;
pub mod standalone;
pub mod wellposed;

pub use config::{HeatCapacity, SolidConfig};
pub use solver::{ExternalLoads, SolidSolver, State, StepFactorization};

#[derive(Debug, thiserror::Error)]
pub enum SolidError {
    #[error("config: {0}")]
    Config(String),
    #[error("{path}: {reason}")]
    Io { path: String, reason: String },
    #[error(transparent)]
    Mesh(#[from] tfsi_mesh::MeshError),
    #[error("linear solve: {0}")]
    Solve(String),
    #[error("solid diverged at step {step} (t = {time:.6e} s): non-finite {field}; {hint}")]
    Diverged {
        step: usize,
        time: f64,
        field: &'static str,
        hint: &'static str,
    },
    #[error("protocol: {0}")]
    Protocol(String),
}
