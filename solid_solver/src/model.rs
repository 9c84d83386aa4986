//! Assembly of the thermo-elastic operators on the reference configuration.
//!
//! Unknowns: displacement d (node i, component a at dof `i * dim + a`) and
//! temperature T (node i at dof `dim * n + i`). The weak form is
//!
//!   ∫ rho d''·v + ∫ C eps(d) : eps(v) + ∫ beta (T - T0) div v = ∫ rho b·v + ∫_Γ t·v + F_ext·v
//!   ∫ rho c T' w + ∫ k ∇T·∇w - ∫ T0 beta div(d') w           = ∫_Γ q w + Q_ext·w
//!
//! giving the matrices below; plane strain in 2D (eps_zz = 0).

use rayon::prelude::*;
use tfsi_mesh::fe::CellValues;
use tfsi_mesh::sparse::{csr_from_parts, zeros_written, Csr};
use tfsi_mesh::{CellKind, Expr, Mesh};

use crate::config::HeatCapacity;
use crate::material::Material;

/// Effective material coefficients after the optional overlap correction.
#[derive(Debug, Clone, Copy)]
pub struct Coefficients {
    /// rho used for inertia and body force (kg/m^3)
    pub inertial_density: f64,
    /// rho c used for heat storage (J/(m^3 K))
    pub heat_capacity: f64,
    /// k used for conduction (W/(m K))
    pub conductivity: f64,
    pub lambda: f64,
    pub mu: f64,
    /// beta = -(3 lambda + 2 mu) alpha (Pa/K)
    pub beta: f64,
    pub reference_temperature: f64,
}

impl Coefficients {
    pub fn from_material(m: &Material) -> Self {
        Coefficients {
            inertial_density: m.density,
            heat_capacity: m.density * m.specific_heat,
            conductivity: m.thermal_conductivity,
            lambda: m.lambda(),
            mu: m.mu(),
            beta: m.stress_temperature_modulus(),
            reference_temperature: m.reference_temperature,
        }
    }
}

/// The assembled operators (all on the full dof sets, before Dirichlet).
pub struct Operators {
    /// Consistent mass, rho N_i N_j delta_ab: (dim n) x (dim n).
    pub mass: Csr,
    /// Elastic stiffness: (dim n) x (dim n).
    pub stiffness: Csr,
    /// Thermal stress coupling G_{(i,a), j} = ∫ beta N_j dN_i/dx_a: (dim n) x n.
    pub thermal_stress: Csr,
    /// Heat capacity rho c N_i N_j: n x n (diagonal when lumped, on the
    /// same pattern as the conduction matrix).
    pub heat_capacity: Csr,
    /// Conduction k ∇N_i·∇N_j: n x n.
    pub conduction: Csr,
}

/// Quadrature degree for products of two basis functions on `kind` (one
/// extra for the non-affine maps of quads and hexes).
pub fn mass_degree(kind: CellKind) -> usize {
    2 * kind.degree() + usize::from(!kind.is_simplex())
}

/// Node-to-node adjacency (each node with itself and every node it shares a
/// cell with, sorted): the sparsity pattern shared by all five operators.
struct NodeGraph {
    ptr: Vec<usize>,
    adj: Vec<usize>,
}

impl NodeGraph {
    fn new(mesh: &Mesh) -> Self {
        let n = mesh.n_points();
        // Node -> incident cells (counting sort), then each node's neighbour
        // list from its few cells: linear in the mesh size.
        let mut count = vec![0usize; n + 1];
        for block in &mesh.cells {
            for &p in &block.connectivity {
                count[p + 1] += 1;
            }
        }
        for p in 0..n {
            count[p + 1] += count[p];
        }
        let mut fill = count.clone();
        let mut incident = vec![(0usize, 0usize); count[n]];
        for (b, block) in mesh.cells.iter().enumerate() {
            for l in 0..block.len() {
                for &p in block.nodes(l) {
                    incident[fill[p]] = (b, l);
                    fill[p] += 1;
                }
            }
        }
        let lists: Vec<Vec<usize>> = (0..n)
            .into_par_iter()
            .map(|p| {
                let mut v: Vec<usize> = incident[count[p]..count[p + 1]]
                    .iter()
                    .flat_map(|&(b, l)| mesh.cells[b].nodes(l).iter().copied())
                    .collect();
                v.push(p);
                v.sort_unstable();
                v.dedup();
                v
            })
            .collect();
        let mut ptr = Vec::with_capacity(n + 1);
        ptr.push(0);
        for l in &lists {
            ptr.push(ptr.last().copied().unwrap_or(0) + l.len());
        }
        let mut adj = Vec::with_capacity(ptr[n]);
        for l in lists {
            adj.extend(l);
        }
        NodeGraph { ptr, adj }
    }

    fn degree(&self, p: usize) -> usize {
        self.ptr[p + 1] - self.ptr[p]
    }

    /// Position of `q` in the neighbour list of `p`.
    fn position(&self, p: usize, q: usize) -> usize {
        self.adj[self.ptr[p]..self.ptr[p + 1]]
            .binary_search(&q)
            .expect("nodes sharing a cell are neighbours")
    }

    /// CSR pattern of a matrix with `rows_per_node` rows and
    /// `cols_per_node` columns per node, dof (p, a) at p * per_node + a.
    fn block_pattern(
        &self,
        rows_per_node: usize,
        cols_per_node: usize,
    ) -> (Vec<usize>, Vec<usize>) {
        let n = self.ptr.len() - 1;
        let mut row_ptr = Vec::with_capacity(n * rows_per_node + 1);
        let mut col_idx = Vec::with_capacity(self.adj.len() * rows_per_node * cols_per_node);
        row_ptr.push(0);
        for p in 0..n {
            let neighbours = &self.adj[self.ptr[p]..self.ptr[p + 1]];
            for _ in 0..rows_per_node {
                for &q in neighbours {
                    col_idx.extend((0..cols_per_node).map(|b| q * cols_per_node + b));
                }
                row_ptr.push(col_idx.len());
            }
        }
        (row_ptr, col_idx)
    }

    /// Start of row (p, a) in a [`Self::block_pattern`] value array.
    #[inline]
    fn row_start(&self, p: usize, a: usize, rows_per_node: usize, cols_per_node: usize) -> usize {
        (self.ptr[p] * rows_per_node + a * self.degree(p)) * cols_per_node
    }
}

fn csr(nrows: usize, ncols: usize, pattern: (Vec<usize>, Vec<usize>), values: Vec<f64>) -> Csr {
    csr_from_parts(nrows, ncols, pattern.0, pattern.1, values)
}

/// Per-thread finite-element values, one per cell kind of the mesh.
struct Scratch {
    values: Vec<CellValues>,
    coords: Vec<[f64; 3]>,
}

/// The local matrices of one cell, stored one after the other: stiffness
/// (nn dim)^2, mass nn^2 (per component), thermal stress (nn dim) x nn,
/// heat capacity nn^2, conduction nn^2.
fn local_size(nn: usize, dim: usize) -> usize {
    let m = nn * dim;
    m * m + 3 * nn * nn + m * nn
}

/// Map a global cell index to (block, local index).
fn locate(mesh: &Mesh, cell: usize) -> (usize, usize) {
    let mut c = cell;
    for (b, block) in mesh.cells.iter().enumerate() {
        if c < block.len() {
            return (b, c);
        }
        c -= block.len();
    }
    unreachable!("cell index below n_cells")
}

/// All five local matrices of one cell in one pass over its quadrature points.
/// The symmetric ones are computed on one triangle and mirrored, so the
/// assembled operators are symmetric to the last bit.
fn local_matrices(
    cv: &CellValues,
    dim: usize,
    k: &Coefficients,
    heat_capacity: HeatCapacity,
    out: &mut [f64],
) {
    let nn = cv.n_nodes;
    let m = nn * dim;
    out.iter_mut().for_each(|v| *v = 0.0);
    let (stiff, rest) = out.split_at_mut(m * m);
    let (mass, rest) = rest.split_at_mut(nn * nn);
    let (coupling, rest) = rest.split_at_mut(m * nn);
    let (cap, cond) = rest.split_at_mut(nn * nn);
    for q in 0..cv.n_points() {
        let w = cv.jxw[q];
        for i in 0..nn {
            let gi = cv.dn(q, i);
            let ni = cv.n(q, i);
            for j in i..nn {
                let gj = cv.dn(q, j);
                let nij = w * ni * cv.n(q, j);
                let dot: f64 = (0..dim).map(|d| gi[d] * gj[d]).sum();
                mass[i * nn + j] += k.inertial_density * nij;
                cap[i * nn + j] += k.heat_capacity * nij;
                cond[i * nn + j] += k.conductivity * w * dot;
                for a in 0..dim {
                    for bb in 0..dim {
                        // eps(N_i e_a) : C : eps(N_j e_b)
                        let mut v = k.lambda * gi[a] * gj[bb] + k.mu * gi[bb] * gj[a];
                        if a == bb {
                            v += k.mu * dot;
                        }
                        stiff[(i * dim + a) * m + j * dim + bb] += w * v;
                    }
                }
            }
            for j in 0..nn {
                let wn = w * k.beta * cv.n(q, j);
                for a in 0..dim {
                    coupling[(i * dim + a) * nn + j] += wn * gi[a];
                }
            }
        }
    }
    for i in 0..nn {
        for j in 0..i {
            mass[i * nn + j] = mass[j * nn + i];
            cap[i * nn + j] = cap[j * nn + i];
            cond[i * nn + j] = cond[j * nn + i];
        }
    }
    if heat_capacity == HeatCapacity::Lumped {
        lump(cap, nn);
    }
    // Stiffness: node blocks (i, j >= i) were computed in full; the lower
    // triangle is their mirror (also inside the diagonal blocks).
    for r in 0..m {
        for c in 0..r {
            stiff[r * m + c] = stiff[c * m + r];
        }
    }
}

/// Replace a symmetric nn x nn cell matrix by its row-sum diagonal, or, when
/// a row sum is not positive (the vertex rows of a 6-node triangle sum to
/// zero), by its diagonal scaled to the cell's total (HRZ). The total is
/// kept either way, so the lumped matrix stores the same heat.
fn lump(m: &mut [f64], nn: usize) {
    let rows: Vec<f64> = (0..nn)
        .map(|i| m[i * nn..(i + 1) * nn].iter().sum())
        .collect();
    let total: f64 = rows.iter().sum();
    let diag: Vec<f64> = if rows.iter().all(|&r| r > 1e-12 * total) {
        rows
    } else {
        let trace: f64 = (0..nn).map(|i| m[i * nn + i]).sum();
        (0..nn).map(|i| m[i * nn + i] * total / trace).collect()
    };
    m.iter_mut().for_each(|v| *v = 0.0);
    for (i, d) in diag.into_iter().enumerate() {
        m[i * nn + i] = d;
    }
}

/// Cells per batch: local matrices of one batch are computed in parallel,
/// then added into the operators (memory stays bounded on big meshes).
const BATCH: usize = 4096;

impl Operators {
    /// One pass over the cells computing all five local matrices, added into
    /// value arrays laid out on the node graph's pattern (no triplets, no
    /// sort); the local work runs on the rayon pool.
    pub fn assemble(mesh: &Mesh, k: &Coefficients) -> Self {
        Self::assemble_with(mesh, k, HeatCapacity::Consistent)
    }

    /// [`Self::assemble`] with the heat capacity matrix consistent or lumped.
    pub fn assemble_with(mesh: &Mesh, k: &Coefficients, heat_capacity: HeatCapacity) -> Self {
        let dim = mesh.dim;
        let n = mesh.n_points();
        let nc = mesh.n_cells();
        let nd = dim * n;
        let graph = NodeGraph::new(mesh);
        let nnz = graph.adj.len();
        let mut mass = zeros_written(nnz * dim * dim);
        let mut stiff = zeros_written(nnz * dim * dim);
        let mut coupling = zeros_written(nnz * dim);
        let mut cap = zeros_written(nnz);
        let mut cond = zeros_written(nnz);
        let stride = mesh
            .cells
            .iter()
            .map(|b| local_size(b.kind.n_nodes(), dim))
            .max()
            .unwrap_or(0);
        let mut buf = vec![0.0; stride * BATCH.min(nc.max(1))];
        let mut positions = Vec::new();
        for first in (0..nc).step_by(BATCH) {
            let count = BATCH.min(nc - first);
            buf[..count * stride]
                .par_chunks_mut(stride)
                .enumerate()
                .for_each_init(
                    || Scratch {
                        values: mesh
                            .cells
                            .iter()
                            .map(|b| CellValues::with_degree(b.kind, mass_degree(b.kind)))
                            .collect(),
                        coords: Vec::new(),
                    },
                    |s, (i, out)| {
                        let (b, l) = locate(mesh, first + i);
                        let nodes = mesh.cells[b].nodes(l);
                        mesh.gather(nodes, &mut s.coords);
                        let cv = &mut s.values[b];
                        // Meshes are validated on load; a degenerate cell here is a bug.
                        cv.reinit(&s.coords, dim)
                            .expect("mesh validated before assembly");
                        local_matrices(cv, dim, k, heat_capacity, out);
                    },
                );
            for i in 0..count {
                let (b, l) = locate(mesh, first + i);
                let nodes = mesh.cells[b].nodes(l);
                let nn = nodes.len();
                let m = nn * dim;
                let local = &buf[i * stride..];
                let (ls, rest) = local.split_at(m * m);
                let (lm, rest) = rest.split_at(nn * nn);
                let (lg, rest) = rest.split_at(m * nn);
                let (lc, lk) = rest.split_at(nn * nn);
                positions.clear();
                for &p in nodes {
                    positions.extend(nodes.iter().map(|&q| graph.position(p, q)));
                }
                for (i, &p) in nodes.iter().enumerate() {
                    let scalar = graph.ptr[p];
                    for (j, &pos) in positions[i * nn..(i + 1) * nn].iter().enumerate() {
                        cap[scalar + pos] += lc[i * nn + j];
                        cond[scalar + pos] += lk[i * nn + j];
                    }
                    for a in 0..dim {
                        let vec_row = graph.row_start(p, a, dim, dim);
                        let g_row = graph.row_start(p, a, dim, 1);
                        let r = i * dim + a;
                        for (j, &pos) in positions[i * nn..(i + 1) * nn].iter().enumerate() {
                            mass[vec_row + pos * dim + a] += lm[i * nn + j];
                            for bb in 0..dim {
                                stiff[vec_row + pos * dim + bb] += ls[r * m + j * dim + bb];
                            }
                            coupling[g_row + pos] += lg[r * nn + j];
                        }
                    }
                }
            }
        }
        let vec_pattern = graph.block_pattern(dim, dim);
        Operators {
            mass: csr(nd, nd, vec_pattern.clone(), mass),
            stiffness: csr(nd, nd, vec_pattern, stiff),
            thermal_stress: csr(nd, n, graph.block_pattern(dim, 1), coupling),
            heat_capacity: csr(n, n, graph.block_pattern(1, 1), cap),
            conduction: csr(n, n, graph.block_pattern(1, 1), cond),
        }
    }
}

/// ∫ rho b·N_i over the cells, b given per component (m/s^2) at time t.
pub fn body_force_vector(mesh: &Mesh, density: f64, b: &[Expr], t: f64, out: &mut [f64]) {
    let dim = mesh.dim;
    let mut coords = Vec::new();
    for block in &mesh.cells {
        let mut cv = CellValues::with_degree(block.kind, mass_degree(block.kind));
        for (nodes, _) in block.iter() {
            mesh.gather(nodes, &mut coords);
            cv.reinit(&coords, dim)
                .expect("mesh validated before assembly");
            for q in 0..cv.n_points() {
                for (a, e) in b.iter().enumerate().take(dim) {
                    let f = density * e.eval(cv.x[q], t) * cv.jxw[q];
                    for (i, &p) in nodes.iter().enumerate() {
                        out[p * dim + a] += f * cv.n(q, i);
                    }
                }
            }
        }
    }
}

/// ∫_Γ g N_i ds over boundary facets for `components` expressions; entry
/// (node p, component a) lands at `out[p * stride + offset + a]`.
pub fn boundary_vector(
    mesh: &Mesh,
    facets: &[(CellKind, &[usize])],
    values: &[Expr],
    t: f64,
    stride: usize,
    offset: usize,
    out: &mut [f64],
) {
    let mut coords = Vec::new();
    let mut cache: Vec<(CellKind, CellValues)> = Vec::new();
    for &(kind, nodes) in facets {
        let pos = match cache.iter().position(|(k, _)| *k == kind) {
            Some(p) => p,
            None => {
                cache.push((kind, CellValues::with_degree(kind, mass_degree(kind) + 2)));
                cache.len() - 1
            }
        };
        let cv = &mut cache[pos].1;
        mesh.gather(nodes, &mut coords);
        cv.reinit(&coords, mesh.dim)
            .expect("boundary facets of a validated mesh are not degenerate");
        for q in 0..cv.n_points() {
            for (a, e) in values.iter().enumerate() {
                let g = e.eval(cv.x[q], t) * cv.jxw[q];
                for (i, &p) in nodes.iter().enumerate() {
                    out[p * stride + offset + a] += g * cv.n(q, i);
                }
            }
        }
    }
}
