//! `tfsi-openfoam-bridge`: the Rust half of the OpenFOAM fluid backend.
//!
//! Linked as a static library into `libtfsiFoam.so` (with the C++ fvOption
//! `tfsiPenalty` and functionObject `tfsiCoupling`), it serves the TFSI
//! protocol from inside `buoyantBoussinesqPimpleFoam`:
//! - [`cells`]: OpenFOAM's one-cell-thick cells as a 2D `tfsi_mesh::Mesh`;
//! - [`bridge`]: the [`tfsi_protocol::Participant`] on a background thread
//!   that hands each request to the OpenFOAM thread and waits for its answer;
//! - [`output`]: the fluid's ParaView series (`fluid.pvd`), as the built-in fluid writes it;
//! - [`ffi`]: the C ABI the functionObject calls.

pub mod bridge;
pub mod cells;
pub mod ffi;
pub mod output;

pub use bridge::{AdvanceInputs, AdvanceOutputs, Bridge, Reply, Request, DIM, READS, WRITES};
pub use cells::{from_polygons, FoamCells};
pub use output::{CellState, FluidOutput, OutputSettings, ENV_OUTPUT};

#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error("OpenFOAM cell {cell} has {vertices} vertices on its bottom face; only quadrilateral (hex) and triangular (prism) cells of a one-cell-thick 2D mesh can be coupled")]
    UnsupportedCell { cell: usize, vertices: usize },
    #[error("OpenFOAM cell {cell} has a zero or invalid area ({area}) in the xy plane")]
    DegenerateCell { cell: usize, area: f64 },
    #[error("invalid cell data from OpenFOAM: {0}")]
    InvalidInput(String),
    #[error("coupling session: {0}")]
    Session(String),
    #[error("fluid output (fluid.pvd): {0}")]
    Output(String),
    #[error("bridge used out of order: {0}")]
    Usage(String),
}
