//! The Taylor-Hood discretisation, Q2/Q1 on quadrilaterals and P2/P1 on
//! triangles (mixed meshes too: both pairs are conforming across a shared
//! edge): velocity and temperature on the second-order nodes, pressure on
//! the vertices, the node-graph sparsity pattern and precomputed geometry at
//! the quadrature points of every cell.
//!
//! Per-cell arrays are sized for the largest element (Quad9: 9 nodes, 4
//! vertices, 9 points); a Tri6 cell uses the first 6 / 3 / 7 entries.

use rayon::prelude::*;
use tfsi_mesh::{CellKind, Mesh};

use crate::FluidError;

/// Most velocity nodes of a cell (Quad9).
pub const NN: usize = 9;
/// Most quadrature points of a cell (3x3 Gauss on quads; 7 on triangles).
pub const NQ: usize = 9;
/// Most pressure nodes (vertices) of a cell.
pub const NP: usize = 4;

/// Geometry of one cell at its quadrature points.
#[derive(Debug, Clone)]
pub struct CellGeometry {
    /// Quadrature weight times Jacobian determinant.
    pub jxw: [f64; NQ],
    /// Physical gradients of the second-order functions, `[q][a]`.
    pub grad: [[[f64; 2]; NN]; NQ],
    /// Physical Laplacians of the second-order functions, `[q][a]` (the
    /// map's own second derivatives are neglected: exact on parallelograms
    /// and straight-sided triangles).
    pub lap: [[f64; NN]; NQ],
    /// Physical coordinates of the quadrature points.
    pub x: [[f64; 2]; NQ],
    /// Inverse Jacobian at the cell centre (row k = d xi_k / d x), scaled to
    /// a reference cell 2 wide (triangles: twice the inverse), for the
    /// element length along the flow direction.
    pub jinv_centre: [[f64; 2]; 2],
}

impl CellGeometry {
    /// The SUPG intrinsic time of a second-order element for transport by
    /// `velocity` with `diffusivity` (m^2/s) and time-derivative rate `rate`
    /// (a0 / dt, 1/s; 0 when steady): tau = ((2 rate)^2 + (2|u|/h)^2 +
    /// 9 (4 diffusivity / h^2)^2)^(-1/2) (Shakib, Hughes & Johan 1991), with
    /// h half the cell length along the flow (a second-order element has
    /// two node spacings per cell). Zero where the velocity is.
    pub fn streamline_time(&self, velocity: [f64; 2], rate: f64, diffusivity: f64) -> f64 {
        let speed = (velocity[0] * velocity[0] + velocity[1] * velocity[1]).sqrt();
        if speed == 0.0 {
            return 0.0;
        }
        let h = 0.5 * self.length_along([velocity[0] / speed, velocity[1] / speed]);
        let diffusion = 4.0 * diffusivity / (h * h);
        1.0 / ((2.0 * rate).powi(2) + (2.0 * speed / h).powi(2) + 9.0 * diffusion * diffusion)
            .sqrt()
    }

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

/// One integration point of a cell outside its own quadrature rule (the
/// part of a cut cell a solid covers, an interface point): the weight and
/// the second-order functions there.
#[derive(Debug, Clone, Copy)]
pub struct PointGeometry {
    /// Integration weight in physical units (m^2 for a volume point, m for
    /// an interface point); negative for a point that is taken away.
    pub jxw: f64,
    pub x: [f64; 2],
    pub shape: [f64; NN],
    pub grad: [[f64; 2]; NN],
    pub lap: [f64; NN],
}

/// A point of a cell's integration, from its rule or from a cut.
#[derive(Debug, Clone, Copy)]
pub struct Point<'a> {
    pub jxw: f64,
    pub shape: &'a [f64; NN],
    pub grad: &'a [[f64; 2]; NN],
    pub lap: &'a [f64; NN],
}

impl<'a> From<&'a PointGeometry> for Point<'a> {
    fn from(p: &'a PointGeometry) -> Self {
        Point {
            jxw: p.jxw,
            shape: &p.shape,
            grad: &p.grad,
            lap: &p.lap,
        }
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

/// One Taylor-Hood element on its reference cell: the second-order basis
/// (velocity, temperature) and the first-order one (pressure) at the
/// quadrature points.
#[derive(Debug, Clone)]
pub struct Reference {
    /// Quad9 or Tri6.
    pub kind: CellKind,
    /// Velocity nodes (9 or 6).
    pub n_nodes: usize,
    /// Pressure nodes = vertices (4 or 3).
    pub n_pressure: usize,
    /// Quadrature points (9 or 7).
    pub n_points: usize,
    pub points: [[f64; 2]; NQ],
    pub weights: [f64; NQ],
    /// Second-order values `[q][a]`.
    pub shape: [[f64; NN]; NQ],
    /// First-order (pressure) values `[q][a]`.
    pub pshape: [[f64; NP]; NQ],
    /// Pressure function v at velocity node a, `[v][a]`: the first-order
    /// space is inside the second-order one on the same map, so a pressure
    /// gradient is `sum_a pnodal[v][a] grad w_a`.
    pub pnodal: [[f64; NN]; NP],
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

/// Values, reference gradients and reference Hessians
/// (d2/dxi2, d2/dxi deta, d2/deta2) of a second-order basis.
pub type SecondOrder = ([f64; NN], [[f64; 2]; NN], [[f64; 3]; NN]);

/// Q2 values, reference gradients and reference Hessians in Gmsh Quad9 order.
pub fn q2_reference(xi: [f64; 2]) -> SecondOrder {
    let nodes = CellKind::Quad9.reference_nodes();
    let mut n = [0.0; NN];
    let mut g = [[0.0; 2]; NN];
    let mut h = [[0.0; 3]; NN];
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
pub fn q1_reference(xi: [f64; 2]) -> [f64; NP] {
    const S: [[f64; 2]; 4] = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]];
    let mut n = [0.0; NP];
    for (a, s) in S.iter().enumerate() {
        n[a] = 0.25 * (1.0 + s[0] * xi[0]) * (1.0 + s[1] * xi[1]);
    }
    n
}

/// Barycentric coordinates of the reference triangle (0,0), (1,0), (0,1)
/// and their (constant) reference gradients.
fn barycentric(xi: [f64; 2]) -> ([f64; 3], [[f64; 2]; 3]) {
    (
        [1.0 - xi[0] - xi[1], xi[0], xi[1]],
        [[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]],
    )
}

/// P2 values, reference gradients and reference Hessians in Gmsh Tri6 order
/// (vertices, then edges 01, 12, 20); entries 6.. are zero.
pub fn p2_reference(xi: [f64; 2]) -> SecondOrder {
    let (l, dl) = barycentric(xi);
    let mut n = [0.0; NN];
    let mut g = [[0.0; 2]; NN];
    let mut h = [[0.0; 3]; NN];
    // d2(f g) = df dg^T + dg df^T for the linear barycentric functions.
    let hess = |a: usize, b: usize| {
        [
            dl[a][0] * dl[b][0] + dl[b][0] * dl[a][0],
            dl[a][0] * dl[b][1] + dl[b][0] * dl[a][1],
            dl[a][1] * dl[b][1] + dl[b][1] * dl[a][1],
        ]
    };
    for i in 0..3 {
        // l (2 l - 1)
        n[i] = l[i] * (2.0 * l[i] - 1.0);
        let f = 4.0 * l[i] - 1.0;
        g[i] = [f * dl[i][0], f * dl[i][1]];
        h[i] = hess(i, i).map(|v| 2.0 * v);
    }
    for (k, (a, b)) in [(0, 1), (1, 2), (2, 0)].into_iter().enumerate() {
        n[3 + k] = 4.0 * l[a] * l[b];
        g[3 + k] = [
            4.0 * (dl[a][0] * l[b] + l[a] * dl[b][0]),
            4.0 * (dl[a][1] * l[b] + l[a] * dl[b][1]),
        ];
        h[3 + k] = hess(a, b).map(|v| 4.0 * v);
    }
    (n, g, h)
}

/// P1 values in Tri3 order (the first three Tri6 nodes).
pub fn p1_reference(xi: [f64; 2]) -> [f64; NP] {
    let (l, _) = barycentric(xi);
    [l[0], l[1], l[2], 0.0]
}

/// The pressure functions at the second-order element's reference nodes.
fn pressure_at_nodes(kind: CellKind, pressure: fn([f64; 2]) -> [f64; NP]) -> [[f64; NN]; NP] {
    let mut out = [[0.0; NN]; NP];
    for (a, node) in kind.reference_nodes().iter().enumerate() {
        for (v, value) in pressure([node[0], node[1]]).into_iter().enumerate() {
            out[v][a] = value;
        }
    }
    out
}

/// The symmetric 7-point rule of degree 5 on the reference triangle
/// (Radon): exact for the P2 mass matrix (degree 4) and the P2 x P2 x
/// grad-P2 convection term (degree 5) on straight-sided triangles.
fn triangle7() -> ([[f64; 2]; 7], [f64; 7]) {
    let r = 15.0f64.sqrt();
    let (a1, b1) = ((6.0 - r) / 21.0, (9.0 + 2.0 * r) / 21.0);
    let (a2, b2) = ((6.0 + r) / 21.0, (9.0 - 2.0 * r) / 21.0);
    let (w1, w2) = ((155.0 - r) / 2400.0, (155.0 + r) / 2400.0);
    (
        [
            [1.0 / 3.0, 1.0 / 3.0],
            [a1, a1],
            [b1, a1],
            [a1, b1],
            [a2, a2],
            [b2, a2],
            [a2, b2],
        ],
        [9.0 / 80.0, w1, w1, w1, w2, w2, w2],
    )
}

impl Reference {
    /// Q2/Q1 on the quadrilateral [-1, 1]^2 with 3x3 Gauss points.
    pub fn quad() -> Self {
        let (x, w) = gauss3();
        let mut r = Reference {
            kind: CellKind::Quad9,
            n_nodes: 9,
            n_pressure: 4,
            n_points: NQ1 * NQ1,
            points: [[0.0; 2]; NQ],
            weights: [0.0; NQ],
            shape: [[0.0; NN]; NQ],
            pshape: [[0.0; NP]; NQ],
            pnodal: pressure_at_nodes(CellKind::Quad9, q1_reference),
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

    /// P2/P1 on the reference triangle with the 7-point rule.
    pub fn triangle() -> Self {
        let (x, w) = triangle7();
        let mut r = Reference {
            kind: CellKind::Tri6,
            n_nodes: 6,
            n_pressure: 3,
            n_points: 7,
            points: [[0.0; 2]; NQ],
            weights: [0.0; NQ],
            shape: [[0.0; NN]; NQ],
            pshape: [[0.0; NP]; NQ],
            pnodal: pressure_at_nodes(CellKind::Tri6, p1_reference),
        };
        for q in 0..7 {
            r.points[q] = x[q];
            r.weights[q] = w[q];
            r.shape[q] = p2_reference(x[q]).0;
            r.pshape[q] = p1_reference(x[q]);
        }
        r
    }

    /// Second-order values, gradients and Hessians at reference point `xi`.
    pub fn values(&self, xi: [f64; 2]) -> SecondOrder {
        match self.kind {
            CellKind::Tri6 => p2_reference(xi),
            _ => q2_reference(xi),
        }
    }

    /// Pressure values at reference point `xi`.
    pub fn pressure_values(&self, xi: [f64; 2]) -> [f64; NP] {
        match self.kind {
            CellKind::Tri6 => p1_reference(xi),
            _ => q1_reference(xi),
        }
    }

    /// Centre of the reference cell.
    pub fn centre(&self) -> [f64; 2] {
        match self.kind {
            CellKind::Tri6 => [1.0 / 3.0, 1.0 / 3.0],
            _ => [0.0, 0.0],
        }
    }

    /// Width of the reference cell along its axes (2 for [-1, 1]^2, 1 for
    /// the unit triangle).
    pub fn width(&self) -> f64 {
        match self.kind {
            CellKind::Tri6 => 1.0,
            _ => 2.0,
        }
    }
}

/// Gauss points per direction on quads (3x3 is exact for the Q2 mass
/// matrix and the Q2 x Q2 x grad-Q2 convection term on parallelograms).
const NQ1: usize = 3;

fn gauss3() -> ([f64; 3], [f64; 3]) {
    let a = (3.0f64 / 5.0).sqrt();
    ([-a, 0.0, a], [5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0])
}

/// The discrete spaces on one mesh of quadrilaterals and/or triangles.
///
/// Unknowns live on "dofs": the second-order nodes, with the nodes of a
/// periodic boundary merged into their images on the opposite boundary.
/// Without periodicity dof i is node i.
#[derive(Debug, Clone)]
pub struct Space {
    /// The second-order (Quad9/Tri6) mesh whose nodes carry velocity and
    /// temperature.
    pub mesh: Mesh,
    /// Mesh nodes of each cell (geometry); entries past the element's node
    /// count are unused.
    pub cell_nodes: Vec<[usize; NN]>,
    /// Dofs of each cell (unknowns).
    pub cells: Vec<[usize; NN]>,
    /// Element of each cell: index into `references` (0 quad, 1 triangle).
    pub cell_element: Vec<u8>,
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
    /// Pattern position of (row `cells[c][a]`, column `cells[c][b]`) at `[c][a * NN + b]`.
    pub cell_positions: Vec<[usize; NN * NN]>,
    /// Position of the transposed entry.
    pub transpose: Vec<usize>,
    pub geometry: Vec<CellGeometry>,
    /// The quadrilateral (Q2/Q1) and triangular (P2/P1) elements.
    pub references: [Reference; 2],
    /// Integral of each dof's second-order basis function over the domain
    /// (> 0 for Q2; a P2 vertex function integrates to zero on a triangle,
    /// so on triangle meshes vertex dofs have zero integral).
    pub node_integral: Vec<f64>,
    /// Lumping measure of each mesh node (the two halves of a periodic dof
    /// counted separately), > 0: on quads the integral of the Q2 function,
    /// on triangles that of the hat function of the node on the four
    /// sub-triangles of its Tri6 cells (P2 vertex functions integrate to
    /// zero there). The penalty weights of a full solid equal it.
    pub point_integral: Vec<f64>,
}

impl Space {
    /// `B` matrices on the node pattern from per-cell blocks: `local(c)` is
    /// cell c's `B` element matrices (row a, column b at `a * NN + b`),
    /// computed for all cells in parallel, then summed into place.
    pub fn assemble_blocks<const B: usize>(
        &self,
        local: impl Fn(usize) -> [[f64; NN * NN]; B] + Sync + Send,
    ) -> [Vec<f64>; B] {
        let locals: Vec<[[f64; NN * NN]; B]> =
            (0..self.cells.len()).into_par_iter().map(local).collect();
        let nnz = self.pattern.nnz();
        let mut out: [Vec<f64>; B] = std::array::from_fn(|_| vec![0.0; nnz]);
        for (ci, (pos, blocks)) in self.cell_positions.iter().zip(&locals).enumerate() {
            let nn = self.reference(ci).n_nodes;
            for (target, k) in out.iter_mut().zip(blocks) {
                for a in 0..nn {
                    for b in 0..nn {
                        target[pos[a * NN + b]] += k[a * NN + b];
                    }
                }
            }
        }
        out
    }

    /// Build from a mesh of Quad4/Quad9 and/or Tri3/Tri6 cells; `periodic`
    /// = (master, slave) boundary names whose nodes are identified by a
    /// translation.
    pub fn new(mesh: &Mesh, periodic: Option<(&str, &str)>) -> Result<Space, FluidError> {
        if mesh.dim != 2 {
            return Err(FluidError::UnsupportedMesh(format!(
                "the built-in fluid solver is 2D; the mesh is {}D",
                mesh.dim
            )));
        }
        for b in &mesh.cells {
            if !matches!(
                b.kind,
                CellKind::Quad4 | CellKind::Quad9 | CellKind::Tri3 | CellKind::Tri6
            ) {
                return Err(FluidError::UnsupportedMesh(format!(
                    "{} cells are not supported: the Taylor-Hood pairs are Q2/Q1 on \
                     quadrilaterals and P2/P1 on triangles",
                    b.kind.name()
                )));
            }
        }
        if mesh.n_cells() == 0 {
            return Err(FluidError::UnsupportedMesh("the mesh has no cells".into()));
        }
        let quadratic = mesh.to_quadratic()?;
        let references = [Reference::quad(), Reference::triangle()];
        let mut cell_nodes: Vec<[usize; NN]> = Vec::with_capacity(quadratic.n_cells());
        let mut cell_element: Vec<u8> = Vec::with_capacity(quadratic.n_cells());
        for b in &quadratic.cells {
            let (e, nn) = match b.kind {
                CellKind::Quad9 => (0u8, 9),
                CellKind::Tri6 => (1u8, 6),
                k => {
                    return Err(FluidError::UnsupportedMesh(format!(
                        "{} cells after the second-order upgrade (expected quad9 or tri6)",
                        k.name()
                    )))
                }
            };
            for c in b.connectivity.chunks_exact(nn) {
                let mut nodes = [0usize; NN];
                nodes[..nn].copy_from_slice(c);
                // Unused slots repeat the first node so that index maps stay
                // in range; no loop reads past the element's node count.
                for v in nodes.iter_mut().skip(nn) {
                    *v = c[0];
                }
                cell_nodes.push(nodes);
                cell_element.push(e);
            }
        }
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
        let cells: Vec<[usize; NN]> = cell_nodes
            .iter()
            .map(|c| c.map(|v| dof_of_node[v]))
            .collect();

        // Pressure on the vertices, numbered in dof order.
        let mut is_vertex = vec![false; n_dofs];
        for (c, &e) in cells.iter().zip(&cell_element) {
            for &v in &c[..references[e as usize].n_pressure] {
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

        let sizes: Vec<usize> = cell_element
            .iter()
            .map(|&e| references[e as usize].n_nodes)
            .collect();
        let pattern = build_pattern(n_dofs, &cells, &sizes);
        let cell_positions: Vec<[usize; NN * NN]> = cells
            .par_iter()
            .zip(&sizes)
            .map(|(c, &nn)| {
                let mut p = [0usize; NN * NN];
                for a in 0..nn {
                    for b in 0..nn {
                        p[a * NN + b] = pattern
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

        let geometry: Vec<Result<CellGeometry, FluidError>> = cell_nodes
            .par_iter()
            .zip(&cell_element)
            .enumerate()
            .map(|(ci, (c, &e))| {
                let r = &references[e as usize];
                let coords: Vec<[f64; 2]> = c[..r.n_nodes]
                    .iter()
                    .map(|&n| [quadratic.points[n][0], quadratic.points[n][1]])
                    .collect();
                cell_geometry(ci, &coords, r)
            })
            .collect();
        let geometry: Vec<CellGeometry> = geometry.into_iter().collect::<Result<_, _>>()?;

        let mut point_integral = vec![0.0; n_points];
        let mut node_integral = vec![0.0; n_dofs];
        for ((c, g), &e) in cell_nodes.iter().zip(&geometry).zip(&cell_element) {
            let r = &references[e as usize];
            let mut area = 0.0;
            for q in 0..r.n_points {
                area += g.jxw[q];
                for a in 0..r.n_nodes {
                    node_integral[dof_of_node[c[a]]] += r.shape[q][a] * g.jxw[q];
                    if r.kind == CellKind::Quad9 {
                        point_integral[c[a]] += r.shape[q][a] * g.jxw[q];
                    }
                }
            }
            if r.kind == CellKind::Tri6 {
                // Hat functions of the four sub-triangles: a vertex lies in
                // one (area/4 * 1/3), an edge node in three.
                for a in 0..3 {
                    point_integral[c[a]] += area / 12.0;
                    point_integral[c[3 + a]] += area / 4.0;
                }
            }
        }

        Ok(Space {
            mesh: quadratic,
            cell_nodes,
            cells,
            cell_element,
            n_dofs,
            dof_of_node,
            node_of_dof,
            pressure_index,
            pressure_nodes,
            pattern,
            cell_positions,
            transpose,
            geometry,
            references,
            node_integral,
            point_integral,
        })
    }

    /// The element of cell `c`.
    #[inline]
    pub fn reference(&self, c: usize) -> &Reference {
        &self.references[self.cell_element[c] as usize]
    }

    /// Whether any cell is a triangle.
    pub fn has_triangles(&self) -> bool {
        self.cell_element.contains(&1)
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

    /// The points of cell `c`'s own quadrature rule.
    pub fn rule_points(&self, c: usize) -> impl Iterator<Item = Point<'_>> {
        let (r, g) = (self.reference(c), &self.geometry[c]);
        (0..r.n_points).map(move |q| Point {
            jxw: g.jxw[q],
            shape: &r.shape[q],
            grad: &g.grad[q],
            lap: &g.lap[q],
        })
    }

    /// The functions of cell `c` at its reference point `xi`, with weight
    /// `jxw`.
    pub fn point_geometry(&self, c: usize, xi: [f64; 2], jxw: f64) -> PointGeometry {
        let r = self.reference(c);
        let coords: Vec<[f64; 2]> = self.cell_nodes[c][..r.n_nodes]
            .iter()
            .map(|&n| [self.mesh.points[n][0], self.mesh.points[n][1]])
            .collect();
        let e = evaluate(&coords, r, xi);
        PointGeometry {
            jxw,
            x: e.x,
            shape: e.shape,
            grad: e.grad,
            lap: e.lap,
        }
    }

    /// The Jacobian determinant of cell `c`'s map at reference point `xi`.
    pub fn jacobian(&self, c: usize, xi: [f64; 2]) -> f64 {
        let r = self.reference(c);
        let coords: Vec<[f64; 2]> = self.cell_nodes[c][..r.n_nodes]
            .iter()
            .map(|&n| [self.mesh.points[n][0], self.mesh.points[n][1]])
            .collect();
        evaluate(&coords, r, xi).det
    }

    /// Interpolate a field from `nodal` values at reference point `xi` of cell `c`.
    pub fn interpolate(&self, c: usize, xi: [f64; 2], nodal: &[f64], stride: usize) -> Vec<f64> {
        let r = self.reference(c);
        let (n, _, _) = r.values(xi);
        let mut out = vec![0.0; stride];
        for a in 0..r.n_nodes {
            for (k, o) in out.iter_mut().enumerate() {
                *o += n[a] * nodal[self.cells[c][a] * stride + k];
            }
        }
        out
    }

    /// Find the cell containing `p` and the reference coordinates there
    /// (cell edges are taken as straight).
    pub fn locate(&self, p: [f64; 2]) -> Option<(usize, [f64; 2])> {
        let pts = &self.mesh.points;
        for (ci, c) in self.cell_nodes.iter().enumerate() {
            let nv = self.reference(ci).n_pressure;
            let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
            for &v in &c[..nv] {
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
            let xi = self.reference_point(ci, p);
            let e = 1e-9;
            let inside = if nv == 3 {
                xi[0] >= -e && xi[1] >= -e && xi[0] + xi[1] <= 1.0 + e
            } else {
                xi[0].abs() <= 1.0 + e && xi[1].abs() <= 1.0 + e
            };
            if inside {
                let xi = if nv == 3 {
                    let x0 = xi[0].clamp(0.0, 1.0);
                    [x0, xi[1].clamp(0.0, 1.0 - x0)]
                } else {
                    [xi[0].clamp(-1.0, 1.0), xi[1].clamp(-1.0, 1.0)]
                };
                return Some((ci, xi));
            }
        }
        None
    }

    /// The reference coordinates of physical point `p` under cell `ci`'s
    /// map of its vertices (affine on triangles, bilinear on quads, solved
    /// by Newton's method; edges taken as straight). Outside the reference
    /// cell when `p` is outside the cell.
    pub fn reference_point(&self, ci: usize, p: [f64; 2]) -> [f64; 2] {
        let pts = &self.mesh.points;
        let nv = self.reference(ci).n_pressure;
        let v: Vec<[f64; 2]> = self.cell_nodes[ci][..nv]
            .iter()
            .map(|&n| [pts[n][0], pts[n][1]])
            .collect();
        if nv == 3 {
            let j = [
                [v[1][0] - v[0][0], v[2][0] - v[0][0]],
                [v[1][1] - v[0][1], v[2][1] - v[0][1]],
            ];
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            let r = [p[0] - v[0][0], p[1] - v[0][1]];
            return [
                (j[1][1] * r[0] - j[0][1] * r[1]) / det,
                (-j[1][0] * r[0] + j[0][0] * r[1]) / det,
            ];
        }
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
        xi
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

fn build_pattern(n: usize, cells: &[[usize; NN]], sizes: &[usize]) -> Pattern {
    // Cells around each node, then the union of their nodes per column.
    let mut count = vec![0usize; n + 1];
    for (c, &nn) in cells.iter().zip(sizes) {
        for &v in &c[..nn] {
            count[v + 1] += 1;
        }
    }
    for i in 0..n {
        count[i + 1] += count[i];
    }
    let mut node_cells = vec![0usize; count[n]];
    let mut fill = count.clone();
    for (ci, (c, &nn)) in cells.iter().zip(sizes).enumerate() {
        for &v in &c[..nn] {
            node_cells[fill[v]] = ci;
            fill[v] += 1;
        }
    }
    let columns: Vec<Vec<usize>> = (0..n)
        .into_par_iter()
        .map(|j| {
            let mut rows: Vec<usize> = node_cells[count[j]..count[j + 1]]
                .iter()
                .flat_map(|&ci| cells[ci][..sizes[ci]].iter().copied())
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

/// The map and the second-order functions at one reference point.
struct Evaluated {
    det: f64,
    x: [f64; 2],
    shape: [f64; NN],
    grad: [[f64; 2]; NN],
    lap: [f64; NN],
}

/// Evaluate the element `r` on the cell with node coordinates `coords` at
/// reference point `xi`: physical position, gradients and Laplacians (the
/// map's own second derivatives neglected: exact on parallelograms and
/// straight-sided triangles).
fn evaluate(coords: &[[f64; 2]], r: &Reference, xi: [f64; 2]) -> Evaluated {
    let nn = r.n_nodes;
    let (n, gref, href) = r.values(xi);
    let mut j = [[0.0; 2]; 2];
    for a in 0..nn {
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
    let mut e = Evaluated {
        det,
        x: [0.0; 2],
        shape: n,
        grad: [[0.0; 2]; NN],
        lap: [0.0; NN],
    };
    for a in 0..nn {
        e.x[0] += n[a] * coords[a][0];
        e.x[1] += n[a] * coords[a][1];
        let gr = gref[a];
        e.grad[a] = [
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
        e.lap[a] = lap;
    }
    e
}

fn cell_geometry(
    cell: usize,
    coords: &[[f64; 2]],
    r: &Reference,
) -> Result<CellGeometry, FluidError> {
    let mut g = CellGeometry {
        jxw: [0.0; NQ],
        grad: [[[0.0; 2]; NN]; NQ],
        lap: [[0.0; NN]; NQ],
        x: [[0.0; 2]; NQ],
        jinv_centre: [[0.0; 2]; 2],
    };
    let bad = |det: f64| det.is_nan() || det <= 0.0;
    for q in 0..r.n_points {
        let e = evaluate(coords, r, r.points[q]);
        if bad(e.det) {
            return Err(FluidError::BadCell {
                cell,
                jacobian: e.det,
            });
        }
        g.jxw[q] = r.weights[q] * e.det;
        g.grad[q] = e.grad;
        g.lap[q] = e.lap;
        g.x[q] = e.x;
    }
    // The inverse Jacobian at the centre, d xi_k / d x_d.
    let (_, gref, _) = r.values(r.centre());
    let mut j = [[0.0; 2]; 2];
    for a in 0..r.n_nodes {
        for d in 0..2 {
            for k in 0..2 {
                j[d][k] += coords[a][d] * gref[a][k];
            }
        }
    }
    let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
    if bad(det) {
        return Err(FluidError::BadCell {
            cell,
            jacobian: det,
        });
    }
    let inv = [
        [j[1][1] / det, -j[0][1] / det],
        [-j[1][0] / det, j[0][0] / det],
    ];
    // Scale to a reference cell 2 wide so `length_along` serves both kinds.
    let scale = 2.0 / r.width();
    g.jinv_centre = inv.map(|row| row.map(|v| v * scale));
    Ok(g)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tfsi_mesh::generate::{rectangle, Shape};

    /// f = x^2 + 3xy: grad = (2x + 3y, 3x), laplacian = 2, reproduced
    /// exactly by Q2 and P2 on straight cells.
    fn check_quadratic_calculus(s: &Space) {
        let f: Vec<f64> = s
            .mesh
            .points
            .iter()
            .map(|p| p[0] * p[0] + 3.0 * p[0] * p[1])
            .collect();
        for (ci, (c, g)) in s.cell_nodes.iter().zip(&s.geometry).enumerate() {
            let r = s.reference(ci);
            for q in 0..r.n_points {
                let (mut gx, mut gy, mut lap) = (0.0, 0.0, 0.0);
                for a in 0..r.n_nodes {
                    gx += g.grad[q][a][0] * f[c[a]];
                    gy += g.grad[q][a][1] * f[c[a]];
                    lap += g.lap[q][a] * f[c[a]];
                }
                let [x, y] = g.x[q];
                assert!((gx - (2.0 * x + 3.0 * y)).abs() < 1e-12);
                assert!((gy - 3.0 * x).abs() < 1e-12);
                assert!((lap - 2.0).abs() < 1e-10, "{lap}");
            }
        }
        let (c, xi) = s.locate([1.1, 0.3]).unwrap();
        let v = s.interpolate(c, xi, &f, 1)[0];
        assert!((v - (1.21 + 3.0 * 1.1 * 0.3)).abs() < 1e-12);
    }

    /// The pressure functions written in the second-order basis
    /// (`pnodal`) are the pressure functions: the same values at every
    /// quadrature point, so their gradients are too.
    #[test]
    fn pressure_functions_are_in_the_velocity_space() {
        for r in [Reference::quad(), Reference::triangle()] {
            for q in 0..r.n_points {
                for v in 0..r.n_pressure {
                    let in_velocity_basis: f64 =
                        (0..r.n_nodes).map(|a| r.pnodal[v][a] * r.shape[q][a]).sum();
                    assert!(
                        (in_velocity_basis - r.pshape[q][v]).abs() < 1e-14,
                        "{:?} point {q} function {v}: {in_velocity_basis} vs {}",
                        r.kind,
                        r.pshape[q][v]
                    );
                }
            }
        }
    }

    #[test]
    fn integrals_gradients_and_laplacians_are_exact_on_quadratics() {
        let mesh = rectangle([0.0, 0.0], [2.0, 1.0], 3, 2, Shape::Quad).unwrap();
        let s = Space::new(&mesh, None).unwrap();
        let total: f64 = s.node_integral.iter().sum();
        assert!((total - 2.0).abs() < 1e-13);
        assert!(s.node_integral.iter().all(|&w| w > 0.0));
        check_quadratic_calculus(&s);
        assert_eq!(s.n_pressure(), 4 * 3);
    }

    #[test]
    fn p2_on_triangles_integrates_and_differentiates_quadratics() {
        let mesh = rectangle([0.0, 0.0], [2.0, 1.0], 3, 2, Shape::Triangle).unwrap();
        let s = Space::new(&mesh, None).unwrap();
        assert!(s.has_triangles());
        // Consistent integrals: the area; P2 vertex functions integrate to
        // zero on each triangle, edge functions to area / 3.
        let total: f64 = s.node_integral.iter().sum();
        assert!((total - 2.0).abs() < 1e-13);
        for &v in &s.pressure_nodes {
            assert!(s.node_integral[v].abs() < 1e-14, "{}", s.node_integral[v]);
        }
        // Lumping measure: positive, sums to the area.
        assert!(s.point_integral.iter().all(|&w| w > 0.0));
        let lumped: f64 = s.point_integral.iter().sum();
        assert!((lumped - 2.0).abs() < 1e-13);
        // The 7-point rule integrates x^4 y (degree 5) exactly: 2^5/5 * 1/2.
        let mut m = 0.0;
        for (ci, g) in s.geometry.iter().enumerate() {
            for q in 0..s.reference(ci).n_points {
                m += g.jxw[q] * g.x[q][0].powi(4) * g.x[q][1];
            }
        }
        assert!((m - 32.0 / 10.0).abs() < 1e-12, "{m}");
        check_quadratic_calculus(&s);
        assert_eq!(s.n_pressure(), 4 * 3);
    }

    #[test]
    fn mixed_triangles_and_quads_share_edge_nodes() {
        // Left half quads, right half triangles: one conforming node set.
        let q = rectangle([0.0, 0.0], [1.0, 1.0], 2, 2, Shape::Quad).unwrap();
        let t = rectangle([0.0, 0.0], [1.0, 1.0], 2, 2, Shape::Triangle).unwrap();
        let mut mesh = q.clone();
        let mut quads = tfsi_mesh::CellBlock::new(CellKind::Quad4);
        let mut tris = tfsi_mesh::CellBlock::new(CellKind::Tri3);
        for (nodes, tag) in q.cells[0].iter() {
            if tfsi_mesh::mesh::centroid(&q.points, nodes)[0] < 0.5 {
                quads.push(nodes, tag);
            }
        }
        for (nodes, tag) in t.cells[0].iter() {
            if tfsi_mesh::mesh::centroid(&t.points, nodes)[0] > 0.5 {
                tris.push(nodes, tag);
            }
        }
        mesh.cells = vec![quads, tris];
        let s = Space::new(&mesh, None).unwrap();
        // 9 vertices, 12 grid-edge midpoints, 2 diagonal midpoints (the
        // triangles), 2 quad centres.
        assert_eq!(s.n_dofs, 9 + 12 + 2 + 2);
        assert_eq!(s.n_pressure(), 9);
        let total: f64 = s.node_integral.iter().sum();
        assert!((total - 1.0).abs() < 1e-13);
    }

    #[test]
    fn other_cells_are_rejected_with_the_reason() {
        let mesh =
            tfsi_mesh::generate::cuboid([0.0; 3], [1.0; 3], [1, 1, 1], Shape::Hexahedron).unwrap();
        let e = Space::new(&mesh, None).unwrap_err().to_string();
        assert!(e.contains("2D"), "{e}");
    }
}
