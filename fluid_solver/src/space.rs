//! The Taylor-Hood Q2/Q1 discretisation: velocity and temperature on the
//! Quad9 nodes, pressure on the vertices, the node-graph sparsity pattern
//! and precomputed geometry at the quadrature points of every cell.

use rayon::prelude::*;
use tfsi_mesh::{CellKind, Mesh};

use crate::FluidError;

/// Gauss points per direction (3x3 is exact for the Q2 mass matrix and the
/// Q2 x Q2 x grad-Q2 convection term on parallelograms).
pub const NQ1: usize = 3;
/// Quadrature points per cell.
pub const NQ: usize = NQ1 * NQ1;

/// Geometry of one cell at its quadrature points.
#[derive(Debug, Clone)]
pub struct CellGeometry {
    /// Quadrature weight times Jacobian determinant.
    pub jxw: [f64; NQ],
    /// Physical gradients of the nine Q2 functions, `[q][a]`.
    pub grad: [[[f64; 2]; 9]; NQ],
    /// Physical Laplacians of the Q2 functions, `[q][a]` (the map's own
    /// second derivatives are neglected: exact on parallelograms).
    pub lap: [[f64; 9]; NQ],
    /// Physical coordinates of the quadrature points.
    pub x: [[f64; 2]; NQ],
    /// Inverse Jacobian at the cell centre (row k = d xi_k / d x), for the
    /// element length along the flow direction.
    pub jinv_centre: [[f64; 2]; 2],
}

impl CellGeometry {
    /// Length of the cell along the unit direction `s` (2 / |J^-1 s|, the
    /// reference cell being 2 wide).
    pub fn length_along(&self, s: [f64; 2]) -> f64 {
        let j = &self.jinv_centre;
        let a = j[0][0] * s[0] + j[0][1] * s[1];
        let b = j[1][0] * s[0] + j[1][1] * s[1];
        2.0 / (a * a + b * b).sqrt()
    }

    /// The smallest cell length over the two reference directions.
    pub fn min_length(&self) -> f64 {
        let j = &self.jinv_centre;
        let a = (j[0][0] * j[0][0] + j[0][1] * j[0][1]).sqrt();
        let b = (j[1][0] * j[1][0] + j[1][1] * j[1][1]).sqrt();
        2.0 / a.max(b)
    }
}

/// Compressed-column pattern of the node graph (nodes sharing a cell).
#[derive(Debug, Clone)]
pub struct Pattern {
    pub n: usize,
    pub col_ptr: Vec<usize>,
    pub row_idx: Vec<usize>,
}

impl Pattern {
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// Position of entry (row, col).
    pub fn position(&self, row: usize, col: usize) -> Option<usize> {
        let range = self.col_ptr[col]..self.col_ptr[col + 1];
        self.row_idx[range.clone()]
            .binary_search(&row)
            .ok()
            .map(|k| range.start + k)
    }
}

/// Reference values of the Q2 and Q1 bases at the quadrature points.
#[derive(Debug, Clone)]
pub struct Reference {
    pub points: [[f64; 2]; NQ],
    pub weights: [f64; NQ],
    /// Q2 values `[q][a]`.
    pub shape: [[f64; 9]; NQ],
    /// Q1 (pressure) values `[q][a]`.
    pub pshape: [[f64; 4]; NQ],
}

/// 1D quadratic Lagrange functions on [-1, 1] with nodes -1, 0, 1, selected
/// by the node's reference coordinate `s`: value, derivative, second derivative.
fn lagrange_1d(s: f64, x: f64) -> (f64, f64, f64) {
    if s < -0.5 {
        (0.5 * x * (x - 1.0), x - 0.5, 1.0)
    } else if s > 0.5 {
        (0.5 * x * (x + 1.0), x + 0.5, 1.0)
    } else {
        (1.0 - x * x, -2.0 * x, -2.0)
    }
}

/// Q2 values, reference gradients and reference Hessians in Gmsh Quad9 order.
pub fn q2_reference(xi: [f64; 2]) -> ([f64; 9], [[f64; 2]; 9], [[f64; 3]; 9]) {
    let nodes = CellKind::Quad9.reference_nodes();
    let mut n = [0.0; 9];
    let mut g = [[0.0; 2]; 9];
    let mut h = [[0.0; 3]; 9];
    for a in 0..9 {
        let (lx, dx, ddx) = lagrange_1d(nodes[a][0], xi[0]);
        let (ly, dy, ddy) = lagrange_1d(nodes[a][1], xi[1]);
        n[a] = lx * ly;
        g[a] = [dx * ly, lx * dy];
        // (d2/dxi2, d2/dxi deta, d2/deta2)
        h[a] = [ddx * ly, dx * dy, lx * ddy];
    }
    (n, g, h)
}

/// Q1 values in Quad4 order (the first four Quad9 nodes).
pub fn q1_reference(xi: [f64; 2]) -> [f64; 4] {
    const S: [[f64; 2]; 4] = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]];
    let mut n = [0.0; 4];
    for (a, s) in S.iter().enumerate() {
        n[a] = 0.25 * (1.0 + s[0] * xi[0]) * (1.0 + s[1] * xi[1]);
    }
    n
}

impl Reference {
    pub fn new() -> Self {
        let (x, w) = gauss3();
        let mut r = Reference {
            points: [[0.0; 2]; NQ],
            weights: [0.0; NQ],
            shape: [[0.0; 9]; NQ],
            pshape: [[0.0; 4]; NQ],
        };
        for j in 0..NQ1 {
            for i in 0..NQ1 {
                let q = j * NQ1 + i;
                r.points[q] = [x[i], x[j]];
                r.weights[q] = w[i] * w[j];
                r.shape[q] = q2_reference(r.points[q]).0;
                r.pshape[q] = q1_reference(r.points[q]);
            }
        }
        r
    }
}

impl Default for Reference {
    fn default() -> Self {
        Self::new()
    }
}

fn gauss3() -> ([f64; 3], [f64; 3]) {
    let a = (3.0f64 / 5.0).sqrt();
    ([-a, 0.0, a], [5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0])
}

/// The discrete spaces on one quadrilateral mesh.
///
/// Unknowns live on "dofs": the Quad9 nodes, with the nodes of a periodic
/// boundary merged into their images on the opposite boundary. Without
/// periodicity dof i is node i.
#[derive(Debug, Clone)]
pub struct Space {
    /// The Quad9 mesh whose nodes carry velocity and temperature.
    pub mesh: Mesh,
    /// Mesh nodes of each cell (geometry).
    pub cell_nodes: Vec<[usize; 9]>,
    /// Dofs of each cell (unknowns).
    pub cells: Vec<[usize; 9]>,
    /// Number of velocity/temperature dofs (per component).
    pub n_dofs: usize,
    /// Dof of each mesh node.
    pub dof_of_node: Vec<usize>,
    /// A mesh node of each dof (its coordinates are the dof's).
    pub node_of_dof: Vec<usize>,
    /// Pressure index of each dof (`usize::MAX` for non-vertex dofs).
    pub pressure_index: Vec<usize>,
    /// The dof of each pressure unknown.
    pub pressure_nodes: Vec<usize>,
    pub pattern: Pattern,
    /// Pattern position of (row `cells[c][a]`, column `cells[c][b]`) at `[c][a * 9 + b]`.
    pub cell_positions: Vec<[usize; 81]>,
    /// Position of the transposed entry.
    pub transpose: Vec<usize>,
    pub geometry: Vec<CellGeometry>,
    pub reference: Reference,
    /// Integral of each dof's Q2 basis function over the domain (> 0 on Q2).
    pub node_integral: Vec<f64>,
    /// Integral over the domain of each mesh node's basis function (the two
    /// halves of a periodic dof counted separately).
    pub point_integral: Vec<f64>,
}

impl Space {
    /// Build from a mesh of Quad4 or Quad9 cells; `periodic` = (master,
    /// slave) boundary names whose nodes are identified by a translation.
    pub fn new(mesh: &Mesh, periodic: Option<(&str, &str)>) -> Result<Space, FluidError> {
        if mesh.dim != 2 {
            return Err(FluidError::UnsupportedMesh(format!(
                "the built-in fluid solver is 2D; the mesh is {}D",
                mesh.dim
            )));
        }
        for b in &mesh.cells {
            if !matches!(b.kind, CellKind::Quad4 | CellKind::Quad9) {
                return Err(FluidError::UnsupportedMesh(format!(
                    "{} cells are not supported: the Taylor-Hood Q2/Q1 pair needs quadrilaterals \
                     (generate the grid with shape = \"quad\" or recombine it in Gmsh)",
                    b.kind.name()
                )));
            }
        }
        if mesh.n_cells() == 0 {
            return Err(FluidError::UnsupportedMesh("the mesh has no cells".into()));
        }
        let quadratic = mesh.to_quadratic()?;
        let cell_nodes: Vec<[usize; 9]> = quadratic
            .cells
            .iter()
            .flat_map(|b| b.connectivity.chunks_exact(9))
            .map(|c| c.try_into().expect("Quad9 cells have nine nodes"))
            .collect();
        let n_points = quadratic.n_points();

        // Periodic images: slave node -> master node, then compact numbering.
        let mut image: Vec<usize> = (0..n_points).collect();
        if let Some((master, slave)) = periodic {
            let m = quadratic.boundary_nodes(master)?;
            let sl = quadratic.boundary_nodes(slave)?;
            periodic_images(&quadratic, master, &m, slave, &sl, &mut image)?;
        }
        let mut dof_of_node = vec![usize::MAX; n_points];
        let mut node_of_dof = Vec::new();
        for i in 0..n_points {
            let root = image[i];
            if dof_of_node[root] == usize::MAX {
                dof_of_node[root] = node_of_dof.len();
                node_of_dof.push(root);
            }
            dof_of_node[i] = dof_of_node[root];
        }
        let n_dofs = node_of_dof.len();
        let cells: Vec<[usize; 9]> = cell_nodes
            .iter()
            .map(|c| c.map(|v| dof_of_node[v]))
            .collect();

        // Pressure on the vertices, numbered in dof order.
        let mut is_vertex = vec![false; n_dofs];
        for c in &cells {
            for &v in &c[..4] {
                is_vertex[v] = true;
            }
        }
        let mut pressure_index = vec![usize::MAX; n_dofs];
        let mut pressure_nodes = Vec::new();
        for (i, &v) in is_vertex.iter().enumerate() {
            if v {
                pressure_index[i] = pressure_nodes.len();
                pressure_nodes.push(i);
            }
        }

        let pattern = build_pattern(n_dofs, &cells);
        let cell_positions: Vec<[usize; 81]> = cells
            .par_iter()
            .map(|c| {
                let mut p = [0usize; 81];
                for a in 0..9 {
                    for b in 0..9 {
                        p[a * 9 + b] = pattern
                            .position(c[a], c[b])
                            .expect("nodes of one cell are neighbours in the pattern");
                    }
                }
                p
            })
            .collect();
        let mut transpose = vec![0usize; pattern.nnz()];
        for col in 0..n_dofs {
            for k in pattern.col_ptr[col]..pattern.col_ptr[col + 1] {
                let row = pattern.row_idx[k];
                transpose[k] = pattern
                    .position(col, row)
                    .expect("the node graph is symmetric");
            }
        }

        let reference = Reference::new();
        let geometry: Vec<Result<CellGeometry, FluidError>> = cell_nodes
            .par_iter()
            .enumerate()
            .map(|(ci, c)| {
                let coords: Vec<[f64; 2]> = c
                    .iter()
                    .map(|&n| [quadratic.points[n][0], quadratic.points[n][1]])
                    .collect();
                cell_geometry(ci, &coords, &reference)
            })
            .collect();
        let geometry: Vec<CellGeometry> = geometry.into_iter().collect::<Result<_, _>>()?;

        let mut point_integral = vec![0.0; n_points];
        for (c, g) in cell_nodes.iter().zip(&geometry) {
            for q in 0..NQ {
                for a in 0..9 {
                    point_integral[c[a]] += reference.shape[q][a] * g.jxw[q];
                }
            }
        }
        let mut node_integral = vec![0.0; n_dofs];
        for (i, w) in point_integral.iter().enumerate() {
            node_integral[dof_of_node[i]] += w;
        }

        Ok(Space {
            mesh: quadratic,
            cell_nodes,
            cells,
            n_dofs,
            dof_of_node,
            node_of_dof,
            pressure_index,
            pressure_nodes,
            pattern,
            cell_positions,
            transpose,
            geometry,
            reference,
            node_integral,
            point_integral,
        })
    }

    pub fn n_points(&self) -> usize {
        self.mesh.n_points()
    }

    /// Coordinates of a dof.
    pub fn dof_point(&self, dof: usize) -> [f64; 3] {
        self.mesh.points[self.node_of_dof[dof]]
    }

    /// Per-dof values (stride components) expanded to every mesh node.
    pub fn expand(&self, dof_values: &[f64], stride: usize) -> Vec<f64> {
        let mut out = vec![0.0; self.n_points() * stride];
        for (i, &d) in self.dof_of_node.iter().enumerate() {
            out[i * stride..(i + 1) * stride]
                .copy_from_slice(&dof_values[d * stride..(d + 1) * stride]);
        }
        out
    }

    pub fn n_pressure(&self) -> usize {
        self.pressure_nodes.len()
    }

    /// Interpolate a field from `nodal` values at reference point `xi` of cell `c`.
    pub fn interpolate(&self, c: usize, xi: [f64; 2], nodal: &[f64], stride: usize) -> Vec<f64> {
        let (n, _, _) = q2_reference(xi);
        let mut out = vec![0.0; stride];
        for a in 0..9 {
            for (k, o) in out.iter_mut().enumerate() {
                *o += n[a] * nodal[self.cells[c][a] * stride + k];
            }
        }
        out
    }

    /// Find the cell containing `p` and the reference coordinates there.
    pub fn locate(&self, p: [f64; 2]) -> Option<(usize, [f64; 2])> {
        let pts = &self.mesh.points;
        for (ci, c) in self.cell_nodes.iter().enumerate() {
            let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
            for &v in &c[..4] {
                for d in 0..2 {
                    lo[d] = lo[d].min(pts[v][d]);
                    hi[d] = hi[d].max(pts[v][d]);
                }
            }
            let tol = 1e-10 * ((hi[0] - lo[0]) + (hi[1] - lo[1]));
            if p[0] < lo[0] - tol || p[0] > hi[0] + tol || p[1] < lo[1] - tol || p[1] > hi[1] + tol
            {
                continue;
            }
            // Newton on the bilinear map of the vertices (edges are straight).
            let v: Vec<[f64; 2]> = c[..4].iter().map(|&n| [pts[n][0], pts[n][1]]).collect();
            let mut xi = [0.0f64; 2];
            for _ in 0..30 {
                let n = q1_reference(xi);
                let s = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]];
                let mut x = [0.0; 2];
                let mut j = [[0.0; 2]; 2];
                for a in 0..4 {
                    let dn = [
                        0.25 * s[a][0] * (1.0 + s[a][1] * xi[1]),
                        0.25 * s[a][1] * (1.0 + s[a][0] * xi[0]),
                    ];
                    for d in 0..2 {
                        x[d] += n[a] * v[a][d];
                        for k in 0..2 {
                            j[d][k] += v[a][d] * dn[k];
                        }
                    }
                }
                let r = [p[0] - x[0], p[1] - x[1]];
                let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
                let dxi = [
                    (j[1][1] * r[0] - j[0][1] * r[1]) / det,
                    (-j[1][0] * r[0] + j[0][0] * r[1]) / det,
                ];
                xi[0] += dxi[0];
                xi[1] += dxi[1];
                if dxi[0].abs() + dxi[1].abs() < 1e-13 {
                    break;
                }
            }
            if xi[0].abs() <= 1.0 + 1e-9 && xi[1].abs() <= 1.0 + 1e-9 {
                return Some((ci, [xi[0].clamp(-1.0, 1.0), xi[1].clamp(-1.0, 1.0)]));
            }
        }
        None
    }
}

/// Match every slave boundary node with the master node it maps to under
/// the translation between the two boundaries (their lowest corners).
fn periodic_images(
    mesh: &Mesh,
    master: &str,
    m: &[usize],
    slave: &str,
    sl: &[usize],
    image: &mut [usize],
) -> Result<(), FluidError> {
    let corner = |nodes: &[usize]| {
        let mut lo = [f64::INFINITY; 2];
        for &v in nodes {
            lo[0] = lo[0].min(mesh.points[v][0]);
            lo[1] = lo[1].min(mesh.points[v][1]);
        }
        lo
    };
    let (cm, cs) = (corner(m), corner(sl));
    let shift = [cs[0] - cm[0], cs[1] - cm[1]];
    let (lo, hi) = mesh.bounding_box();
    let tol = 1e-8 * ((hi[0] - lo[0]) + (hi[1] - lo[1]));
    if m.len() != sl.len() {
        return Err(FluidError::Config(format!(
            "periodic boundaries `{master}` and `{slave}` have {} and {} nodes: they must match node for node",
            m.len(),
            sl.len()
        )));
    }
    for &s in sl {
        let target = [mesh.points[s][0] - shift[0], mesh.points[s][1] - shift[1]];
        let found = m.iter().copied().find(|&v| {
            (mesh.points[v][0] - target[0]).abs() < tol
                && (mesh.points[v][1] - target[1]).abs() < tol
        });
        match found {
            Some(v) if v != s => image[s] = image[v],
            Some(_) => {}
            None => {
                return Err(FluidError::Config(format!(
                    "periodic boundary `{slave}`: node at ({:.6}, {:.6}) has no image on `{master}` (shift {shift:?})",
                    mesh.points[s][0], mesh.points[s][1]
                )))
            }
        }
    }
    Ok(())
}

fn build_pattern(n: usize, cells: &[[usize; 9]]) -> Pattern {
    // Cells around each node, then the union of their nodes per column.
    let mut count = vec![0usize; n + 1];
    for c in cells {
        for &v in c {
            count[v + 1] += 1;
        }
    }
    for i in 0..n {
        count[i + 1] += count[i];
    }
    let mut node_cells = vec![0usize; count[n]];
    let mut fill = count.clone();
    for (ci, c) in cells.iter().enumerate() {
        for &v in c {
            node_cells[fill[v]] = ci;
            fill[v] += 1;
        }
    }
    let columns: Vec<Vec<usize>> = (0..n)
        .into_par_iter()
        .map(|j| {
            let mut rows: Vec<usize> = node_cells[count[j]..count[j + 1]]
                .iter()
                .flat_map(|&ci| cells[ci].iter().copied())
                .collect();
            rows.sort_unstable();
            rows.dedup();
            rows
        })
        .collect();
    let mut col_ptr = Vec::with_capacity(n + 1);
    col_ptr.push(0);
    let mut row_idx = Vec::with_capacity(columns.iter().map(Vec::len).sum());
    for c in columns {
        row_idx.extend_from_slice(&c);
        col_ptr.push(row_idx.len());
    }
    Pattern {
        n,
        col_ptr,
        row_idx,
    }
}

fn cell_geometry(
    cell: usize,
    coords: &[[f64; 2]],
    r: &Reference,
) -> Result<CellGeometry, FluidError> {
    let mut g = CellGeometry {
        jxw: [0.0; NQ],
        grad: [[[0.0; 2]; 9]; NQ],
        lap: [[0.0; 9]; NQ],
        x: [[0.0; 2]; NQ],
        jinv_centre: [[0.0; 2]; 2],
    };
    let jacobian = |gref: &[[f64; 2]; 9]| {
        let mut j = [[0.0; 2]; 2];
        for a in 0..9 {
            for d in 0..2 {
                for k in 0..2 {
                    j[d][k] += coords[a][d] * gref[a][k];
                }
            }
        }
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        // inv[k][d] = d xi_k / d x_d
        let inv = [
            [j[1][1] / det, -j[0][1] / det],
            [-j[1][0] / det, j[0][0] / det],
        ];
        (det, inv)
    };
    for q in 0..NQ {
        let (n, gref, href) = q2_reference(r.points[q]);
        let (det, inv) = jacobian(&gref);
        if det.is_nan() || det <= 0.0 {
            return Err(FluidError::BadCell {
                cell,
                jacobian: det,
            });
        }
        g.jxw[q] = r.weights[q] * det;
        let mut x = [0.0; 2];
        for a in 0..9 {
            x[0] += n[a] * coords[a][0];
            x[1] += n[a] * coords[a][1];
            let gr = gref[a];
            g.grad[q][a] = [
                inv[0][0] * gr[0] + inv[1][0] * gr[1],
                inv[0][1] * gr[0] + inv[1][1] * gr[1],
            ];
            // Laplacian = sum_d sum_kl inv[k][d] H_kl inv[l][d].
            let h = [[href[a][0], href[a][1]], [href[a][1], href[a][2]]];
            let mut lap = 0.0;
            for d in 0..2 {
                for k in 0..2 {
                    for l in 0..2 {
                        lap += inv[k][d] * h[k][l] * inv[l][d];
                    }
                }
            }
            g.lap[q][a] = lap;
        }
        g.x[q] = x;
    }
    let (det, inv) = jacobian(&q2_reference([0.0, 0.0]).1);
    if det.is_nan() || det <= 0.0 {
        return Err(FluidError::BadCell {
            cell,
            jacobian: det,
        });
    }
    g.jinv_centre = inv;
    Ok(g)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tfsi_mesh::generate::{rectangle, Shape};

    #[test]
    fn integrals_gradients_and_laplacians_are_exact_on_quadratics() {
        let mesh = rectangle([0.0, 0.0], [2.0, 1.0], 3, 2, Shape::Quad).unwrap();
        let s = Space::new(&mesh, None).unwrap();
        let total: f64 = s.node_integral.iter().sum();
        assert!((total - 2.0).abs() < 1e-13);
        assert!(s.node_integral.iter().all(|&w| w > 0.0));
        // f = x^2 + 3xy: grad = (2x + 3y, 3x), laplacian = 2.
        let f: Vec<f64> = s
            .mesh
            .points
            .iter()
            .map(|p| p[0] * p[0] + 3.0 * p[0] * p[1])
            .collect();
        for (c, g) in s.cells.iter().zip(&s.geometry) {
            for q in 0..NQ {
                let (mut gx, mut gy, mut lap) = (0.0, 0.0, 0.0);
                for a in 0..9 {
                    gx += g.grad[q][a][0] * f[c[a]];
                    gy += g.grad[q][a][1] * f[c[a]];
                    lap += g.lap[q][a] * f[c[a]];
                }
                let [x, y] = g.x[q];
                assert!((gx - (2.0 * x + 3.0 * y)).abs() < 1e-12);
                assert!((gy - 3.0 * x).abs() < 1e-12);
                assert!((lap - 2.0).abs() < 1e-11);
            }
        }
        assert_eq!(s.n_pressure(), 4 * 3);
        let (c, xi) = s.locate([1.1, 0.3]).unwrap();
        let v = s.interpolate(c, xi, &f, 1)[0];
        assert!((v - (1.21 + 3.0 * 1.1 * 0.3)).abs() < 1e-12);
    }

    #[test]
    fn triangles_are_rejected_with_the_reason() {
        let mesh = rectangle([0.0, 0.0], [1.0, 1.0], 2, 2, Shape::Triangle).unwrap();
        let e = Space::new(&mesh, None).unwrap_err().to_string();
        assert!(e.contains("tri3") && e.contains("quadrilaterals"), "{e}");
    }
}
