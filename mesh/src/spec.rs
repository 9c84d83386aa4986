//! Mesh specifications in configs: a Gmsh file or a structured generator.
//!
//! ```toml
//! [mesh]
//! file = "solid.msh"                       # relative to the config file
//! untagged_boundary = "wetted"             # optional: names the facets no tag covers
//! # or
//! [mesh]
//! generator = "rectangle"                  # or "box"
//! lower = [0.0, 0.0]
//! upper = [0.1, 0.05]
//! cells = [40, 20]
//! shape = "quad"                           # triangle | quad | tetrahedron | hexahedron
//! ```

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::generate::{self, Shape};
use crate::{Mesh, MeshError};

#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum MeshSpec {
    File {
        file: PathBuf,
        /// A name for the exterior facets the file tags with no boundary
        /// (Mesh::name_untagged_boundary).
        #[serde(default)]
        untagged_boundary: Option<String>,
    },
    Generated {
        generator: Generator,
        lower: Vec<f64>,
        upper: Vec<f64>,
        cells: Vec<usize>,
        shape: Shape,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Generator {
    Rectangle,
    Box,
}

impl MeshSpec {
    /// Build or read the mesh; relative file paths are taken from `base_dir`.
    pub fn load(&self, base_dir: &Path) -> Result<Mesh, MeshError> {
        let mesh = match self {
            MeshSpec::File {
                file,
                untagged_boundary,
            } => {
                let path = if file.is_absolute() {
                    file.clone()
                } else {
                    base_dir.join(file)
                };
                let mut mesh = crate::io::read_msh(&path)?;
                if let Some(name) = untagged_boundary {
                    mesh.name_untagged_boundary(name)?;
                }
                mesh
            }
            MeshSpec::Generated {
                generator,
                lower,
                upper,
                cells,
                shape,
            } => {
                let n = match generator {
                    Generator::Rectangle => 2,
                    Generator::Box => 3,
                };
                if lower.len() != n || upper.len() != n || cells.len() != n {
                    return Err(MeshError::Invalid(format!(
                        "mesh generator `{generator:?}` needs `lower`, `upper` and `cells` with {n} entries each"
                    )));
                }
                match generator {
                    Generator::Rectangle => generate::rectangle(
                        [lower[0], lower[1]],
                        [upper[0], upper[1]],
                        cells[0],
                        cells[1],
                        *shape,
                    )?,
                    Generator::Box => generate::cuboid(
                        [lower[0], lower[1], lower[2]],
                        [upper[0], upper[1], upper[2]],
                        [cells[0], cells[1], cells[2]],
                        *shape,
                    )?,
                }
            }
        };
        mesh.validate()?;
        Ok(mesh)
    }
}
