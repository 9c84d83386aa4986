//! `tfsi-mesh`: the ground the solvers and the coordinator share.
//!
//! - [`cell`]: element kinds and their topology;
//! - [`mesh`]: points, tagged cell and facet blocks;
//! - [`generate`]: structured rectangles and boxes;
//! - [`element`], [`quadrature`], [`fe`]: Lagrange reference elements,
//!   Gauss rules and per-cell finite-element values;
//! - [`lu`]: sparse LU with a chosen column ordering, analysed once;
//! - [`sparse`]: assembly into faer matrices, Dirichlet elimination and
//!   reusable factorisations;
//! - [`expr`]: expressions of x, y, z, t used in configs;
//! - [`io`]: Gmsh input, VTU/PVD output;
//! - [`geometry`]: convex clipping and spatial search for the transfer.

pub mod cell;
pub mod element;
pub mod expr;
pub mod fe;
pub mod generate;
pub mod geometry;
pub mod io;
pub mod lu;
pub mod mesh;
pub mod quadrature;
pub mod sparse;
pub mod spec;

pub use cell::CellKind;
pub use expr::Expr;
pub use mesh::{CellBlock, Mesh};

/// Errors of mesh construction, validation, I/O and linear solves.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    #[error("invalid mesh: {0}")]
    Invalid(String),
    #[error("unknown {what} tag `{name}`; the mesh has: {}", if known.is_empty() { "no named tags".to_string() } else { known.join(", ") })]
    UnknownTag {
        what: &'static str,
        name: String,
        known: Vec<String>,
    },
    #[error(
        "cell {cell} ({kind}) is inverted or degenerate (Jacobian determinant {jacobian:.3e})"
    )]
    BadElement {
        cell: usize,
        kind: &'static str,
        jacobian: f64,
    },
    #[error("{path}: {reason}")]
    Io { path: String, reason: String },
    #[error("linear solve: {0}")]
    Solve(String),
}
