//! Errors of the fluid solver, written for the person running it: each
//! names the cause and where it happened (key, tag, step, time, field).

use tfsi_mesh::MeshError;

#[derive(Debug, thiserror::Error)]
pub enum FluidError {
    #[error("fluid config: {0}")]
    Config(String),
    #[error("fluid config: boundary `{name}` is not a boundary of the mesh; the mesh has: {}", if known.is_empty() { "no named boundaries".to_string() } else { known.join(", ") })]
    UnknownBoundary { name: String, known: Vec<String> },
    #[error("fluid mesh: {0}")]
    Mesh(#[from] MeshError),
    #[error("fluid mesh: {0}")]
    UnsupportedMesh(String),
    #[error("fluid mesh: cell {cell} is inverted or degenerate (Jacobian determinant {jacobian:.3e} at a quadrature point)")]
    BadCell { cell: usize, jacobian: f64 },
    #[error("penalty data: `{field}` has {got} entries, expected {expected} ({what})")]
    PenaltyLength {
        field: &'static str,
        got: usize,
        expected: usize,
        what: &'static str,
    },
    #[error("penalty data: `{field}` at node {node} is {value} (weights must be finite and >= 0, targets finite)")]
    PenaltyValue {
        field: &'static str,
        node: usize,
        value: f64,
    },
    #[error("time step must be positive and finite, got dt = {0}")]
    TimeStep(f64),
    #[error("step {step} (t = {time:.6e} s): {field} {reason}")]
    Diverged {
        step: u64,
        time: f64,
        field: &'static str,
        reason: String,
    },
    #[error("step {step} (t = {time:.6e} s): {field}: no convergence in {iterations} Picard iterations (residual {residual:.3e} > tolerance {tolerance:.3e} relative to the right-hand side); raise `solver.max_nonlinear_iterations` or reduce dt")]
    NotConverged {
        step: u64,
        time: f64,
        field: &'static str,
        iterations: usize,
        residual: f64,
        tolerance: f64,
    },
    #[error("step {step} (t = {time:.6e} s): {field}: linear solve failed: {reason}")]
    Solve {
        step: u64,
        time: f64,
        field: &'static str,
        reason: String,
    },
    #[error("restore: no checkpoint has been taken")]
    NoCheckpoint,
}
