//! One participant's cells prepared for intersection: basis, dofs,
//! geometry (polygon or polyhedron), inverse map, bounding box and the
//! quadrature degree its basis needs.

use tfsi_mesh::element::shape;
use tfsi_mesh::geometry::polyhedron::Faces;
use tfsi_mesh::geometry::{
    polygon_area, polygon_extent, Aabb, ConvexPolyhedron, InverseMap, Plane, Point2,
};
use tfsi_mesh::{CellKind, Mesh};

use rayon::prelude::*;

use super::TransferError;

/// Extra quadrature degree for cells whose reference map is not affine:
/// their basis functions are rational in x, so no rule is exact. Measured
/// on Q1 quads with nodes perturbed by 20 % of h: max |chi - 1| on fully
/// covered dofs is 4.7e-4 with +1, 6.5e-5 with +2, 3e-5 with +3, 4e-6
/// with +5; +2 keeps the cost moderate (affine cells, e.g. structured
/// grids, are exact).
const NON_AFFINE_MARGIN: usize = 2;

/// The basis living on one cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Basis {
    /// One dof per cell, w = 1 on the cell.
    Constant,
    /// Nodal Lagrange basis of this kind.
    Lagrange(CellKind),
}

/// Geometry of all cells: polygons (2D) or polyhedra (3D), flattened.
#[derive(Debug, Clone)]
pub(crate) enum Shapes {
    Polygons {
        points: Vec<Point2>,
        start: Vec<usize>,
    },
    Polyhedra {
        faces: Vec<Faces>,
        planes: Vec<Plane>,
        plane_start: Vec<usize>,
    },
}

#[derive(Debug, Clone)]
pub(crate) struct CellSet {
    pub label: String,
    pub dim: usize,
    pub n_dofs: usize,
    pub basis: Vec<Basis>,
    dofs: Vec<usize>,
    dof_start: Vec<usize>,
    /// Inverse maps (Lagrange cells only).
    pub maps: Vec<Option<InverseMap>>,
    pub boxes: Vec<Aabb>,
    pub shapes: Shapes,
    /// Area or volume of each cell's polygon/polyhedron.
    pub measure: Vec<f64>,
    /// Polynomial degree of the basis on the intersection pieces (total
    /// degree, plus `NON_AFFINE_MARGIN` when the map is not affine).
    pub degree: Vec<usize>,
}

/// One mesh cell's part of a [`CellSet`], computed on its own.
struct PreparedCell {
    map: Option<InverseMap>,
    degree: usize,
    bbox: Aabb,
    shape: PreparedShape,
}

enum PreparedShape {
    Polygon(Vec<Point2>),
    Polyhedron(ConvexPolyhedron),
}

impl PreparedCell {
    fn new(
        mesh: &Mesh,
        c: usize,
        kind: CellKind,
        nodes: &[usize],
        nodal: bool,
        label: &str,
    ) -> Result<PreparedCell, TransferError> {
        let dim = mesh.dim;
        let coords: Vec<[f64; 3]> = nodes.iter().map(|&n| mesh.points[n]).collect();
        let geo = kind.linear();
        let nv = kind.n_vertices();
        let (map, degree) = if nodal {
            // Straight-sided geometry: the map of the vertices, consistent
            // with the polygon/polyhedron that the clipping sees.
            let map = InverseMap::new(geo, &coords[..nv]).ok_or_else(|| TransferError::Cell {
                participant: label.to_string(),
                cell: c,
                reason: format!("{} cell has a singular reference map", kind.name()),
            })?;
            let total = if kind.is_simplex() {
                kind.degree()
            } else {
                dim * kind.degree()
            };
            let margin = NON_AFFINE_MARGIN * usize::from(matches!(map, InverseMap::Newton { .. }));
            (Some(map), total + margin)
        } else {
            (None, 0)
        };
        let shape = if dim == 2 {
            PreparedShape::Polygon(coords[..nv].iter().map(|p| [p[0], p[1]]).collect())
        } else {
            PreparedShape::Polyhedron(ConvexPolyhedron::from_cell(geo, &coords))
        };
        Ok(PreparedCell {
            map,
            degree,
            bbox: Aabb::from_points(&coords[..nv]),
            shape,
        })
    }
}

impl CellSet {
    pub fn n_cells(&self) -> usize {
        self.basis.len()
    }

    pub fn dofs(&self, c: usize) -> &[usize] {
        &self.dofs[self.dof_start[c]..self.dof_start[c + 1]]
    }

    pub fn polygon(&self, c: usize) -> &[Point2] {
        match &self.shapes {
            Shapes::Polygons { points, start } => &points[start[c]..start[c + 1]],
            Shapes::Polyhedra { .. } => &[],
        }
    }

    pub fn faces(&self, c: usize) -> &Faces {
        match &self.shapes {
            Shapes::Polyhedra { faces, .. } => &faces[c],
            Shapes::Polygons { .. } => unreachable!("faces are asked for 3D cell sets only"),
        }
    }

    pub fn planes(&self, c: usize) -> &[Plane] {
        match &self.shapes {
            Shapes::Polyhedra {
                planes,
                plane_start,
                ..
            } => &planes[plane_start[c]..plane_start[c + 1]],
            Shapes::Polygons { .. } => &[],
        }
    }

    /// Basis values of cell `c` at the physical point `x` into `out`
    /// (one per dof of the cell). `false` if the inverse map failed.
    #[inline]
    pub fn eval(&self, c: usize, x: [f64; 3], out: &mut [f64], grad: &mut [[f64; 3]]) -> bool {
        match self.basis[c] {
            Basis::Constant => {
                out[0] = 1.0;
                true
            }
            Basis::Lagrange(kind) => {
                let map = self.maps[c].as_ref().expect("Lagrange cells carry a map");
                match map.apply(x) {
                    Some(xi) => {
                        let n = kind.n_nodes();
                        shape(kind, xi, &mut out[..n], &mut grad[..n]);
                        true
                    }
                    None => false,
                }
            }
        }
    }

    /// Cells of a mesh with nodal Lagrange (`nodal`) or cell-constant dofs.
    /// The mesh is validated first; errors name `label` and the cell.
    pub fn from_mesh(mesh: &Mesh, nodal: bool, label: &str) -> Result<CellSet, TransferError> {
        mesh.validate().map_err(|source| TransferError::Mesh {
            participant: label.to_string(),
            source,
        })?;
        let dim = mesh.dim;
        let n = mesh.n_cells();
        // Each cell's map, box and shape are independent of the others: in
        // parallel (the coupling mesh of a fine fluid has ~1e5-1e6 cells and
        // the coordinator builds this before the first exchange), then
        // appended in cell order.
        let cells: Vec<(usize, CellKind, &[usize], i32)> = mesh.iter_cells().collect();
        let prepared: Vec<Result<PreparedCell, TransferError>> = cells
            .par_iter()
            .with_min_len(256)
            .map(|&(c, kind, nodes, _)| PreparedCell::new(mesh, c, kind, nodes, nodal, label))
            .collect();
        let mut set = CellSet::empty(label, dim, if nodal { mesh.n_points() } else { n });
        for (cell, &(c, kind, nodes, _)) in prepared.into_iter().zip(&cells) {
            let cell = cell?;
            if nodal {
                set.basis.push(Basis::Lagrange(kind));
                set.dofs.extend_from_slice(nodes);
            } else {
                set.basis.push(Basis::Constant);
                set.dofs.push(c);
            }
            set.degree.push(cell.degree);
            set.maps.push(cell.map);
            set.dof_start.push(set.dofs.len());
            set.boxes.push(cell.bbox);
            match cell.shape {
                PreparedShape::Polygon(poly) => set.push_polygon(&poly),
                PreparedShape::Polyhedron(p) => set.push_polyhedron(&p),
            }
        }
        Ok(set)
    }

    /// Cell-constant dofs on convex polygons (counter-clockwise or clockwise).
    pub fn from_polygons(polys: &[Vec<Point2>], label: &str) -> Result<CellSet, TransferError> {
        let mut set = CellSet::empty(label, 2, polys.len());
        for (c, p) in polys.iter().enumerate() {
            let bad = |reason: String| TransferError::Cell {
                participant: label.to_string(),
                cell: c,
                reason,
            };
            if p.len() < 3 || p.iter().flatten().any(|v| !v.is_finite()) {
                return Err(bad(format!(
                    "polygon needs 3 or more finite vertices, has {}",
                    p.len()
                )));
            }
            let mut p = p.clone();
            if polygon_area(&p) < 0.0 {
                p.reverse();
            }
            let size = polygon_extent(&p);
            let area = polygon_area(&p);
            if area.is_nan() || area <= 1e-12 * size * size {
                return Err(bad(format!("degenerate polygon (area {area:.3e})")));
            }
            let n = p.len();
            for i in 0..n {
                let (a, b, q) = (p[i], p[(i + 1) % n], p[(i + 2) % n]);
                let turn = (b[0] - a[0]) * (q[1] - b[1]) - (b[1] - a[1]) * (q[0] - b[0]);
                if turn < -1e-12 * size * size {
                    return Err(bad(format!(
                        "polygon is not convex at vertex {}",
                        (i + 1) % n
                    )));
                }
            }
            set.basis.push(Basis::Constant);
            set.dofs.push(c);
            set.dof_start.push(set.dofs.len());
            set.degree.push(0);
            set.maps.push(None);
            set.boxes.push(Aabb::from_points(
                p.iter()
                    .map(|q| [q[0], q[1], 0.0])
                    .collect::<Vec<_>>()
                    .iter(),
            ));
            set.push_polygon(&p);
        }
        Ok(set)
    }

    /// Cell-constant dofs on convex polyhedra (OpenFOAM cells).
    pub fn from_polyhedra(
        polys: &[ConvexPolyhedron],
        label: &str,
    ) -> Result<CellSet, TransferError> {
        let mut set = CellSet::empty(label, 3, polys.len());
        for (c, p) in polys.iter().enumerate() {
            p.validate().map_err(|reason| TransferError::Cell {
                participant: label.to_string(),
                cell: c,
                reason: format!("polyhedron {reason}"),
            })?;
            set.basis.push(Basis::Constant);
            set.dofs.push(c);
            set.dof_start.push(set.dofs.len());
            set.degree.push(0);
            set.maps.push(None);
            set.boxes.push(Aabb::from_points(&p.vertices));
            set.push_polyhedron(p);
        }
        Ok(set)
    }

    fn empty(label: &str, dim: usize, n_dofs: usize) -> CellSet {
        CellSet {
            label: label.to_string(),
            dim,
            n_dofs,
            basis: Vec::new(),
            dofs: Vec::new(),
            dof_start: vec![0],
            maps: Vec::new(),
            boxes: Vec::new(),
            shapes: if dim == 2 {
                Shapes::Polygons {
                    points: Vec::new(),
                    start: vec![0],
                }
            } else {
                Shapes::Polyhedra {
                    faces: Vec::new(),
                    planes: Vec::new(),
                    plane_start: vec![0],
                }
            },
            measure: Vec::new(),
            degree: Vec::new(),
        }
    }

    fn push_polygon(&mut self, p: &[Point2]) {
        self.measure.push(polygon_area(p));
        if let Shapes::Polygons { points, start } = &mut self.shapes {
            points.extend_from_slice(p);
            start.push(points.len());
        }
    }

    fn push_polyhedron(&mut self, p: &ConvexPolyhedron) {
        let f = p.to_faces();
        self.measure.push(f.volume());
        if let Shapes::Polyhedra {
            faces,
            planes,
            plane_start,
        } = &mut self.shapes
        {
            faces.push(f);
            planes.extend(p.planes());
            plane_start.push(planes.len());
        }
    }

    /// Largest number of dofs on one cell.
    pub fn max_dofs(&self) -> usize {
        (0..self.n_cells())
            .map(|c| self.dofs(c).len())
            .max()
            .unwrap_or(1)
    }
}
