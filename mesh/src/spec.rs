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
//! grading = [1.0, [[1, 1, 0.05], [1, 1, 20]]]  # optional, per axis (generate::Grading):
//!                                          # uniform in x; in y fine in the middle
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
        /// Per axis; empty: uniform.
        #[serde(default)]
        grading: Vec<generate::Grading>,
        /// Degrees, counter-clockwise about the box's centre (rectangles
        /// only): a grid oblique to the axes, e.g. to cut a solid's faces
        /// at an angle. The boundary names stay with their sides.
        #[serde(default)]
        rotation: f64,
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
                grading,
                rotation,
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
                if !grading.is_empty() && grading.len() != n {
                    return Err(MeshError::Invalid(format!(
                        "mesh generator `{generator:?}`: `grading` needs {n} entries (one per axis), got {}",
                        grading.len()
                    )));
                }
                generate::check_box(lower, upper, cells)?;
                let mut lines = Vec::with_capacity(n);
                for d in 0..n {
                    let g = grading.get(d).cloned().unwrap_or_default();
                    lines.push(g.lines(lower[d], upper[d], cells[d])?);
                }
                if !rotation.is_finite() || (*rotation != 0.0 && n != 2) {
                    return Err(MeshError::Invalid(format!(
                        "mesh generator `{generator:?}`: `rotation` must be a finite angle in degrees, and rotates rectangles only (got {rotation})"
                    )));
                }
                let mut mesh = match generator {
                    Generator::Rectangle => {
                        generate::rectangle_on_lines(&lines[0], &lines[1], *shape)?
                    }
                    Generator::Box => {
                        generate::cuboid_on_lines([&lines[0], &lines[1], &lines[2]], *shape)?
                    }
                };
                if *rotation != 0.0 {
                    let (sin, cos) = rotation.to_radians().sin_cos();
                    let centre = [0.5 * (lower[0] + upper[0]), 0.5 * (lower[1] + upper[1])];
                    for p in &mut mesh.points {
                        let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
                        p[0] = centre[0] + cos * dx - sin * dy;
                        p[1] = centre[1] + sin * dx + cos * dy;
                    }
                }
                mesh
            }
        };
        mesh.validate()?;
        Ok(mesh)
    }
}
