//! Mesh input and output: Gmsh MSH 4.1 in, VTU/PVD out.

pub mod gmsh;
pub mod pvd;
pub mod vtu;

pub use gmsh::read_msh;
pub use pvd::PvdWriter;
pub use vtu::{write_vtu, Field, Location};
