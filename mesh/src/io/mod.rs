//! Mesh input and output: Gmsh MSH 4.1 in, VTU/PVD and OpenFOAM polyMesh out.

pub mod gmsh;
pub mod polymesh;
pub mod pvd;
pub mod vtu;

pub use gmsh::read_msh;
pub use polymesh::PolyMesh;
pub use pvd::PvdWriter;
pub use vtu::{write_vtu, Field, Location};
