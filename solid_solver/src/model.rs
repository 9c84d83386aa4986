//! Assembly of the thermo-elastic operators on the reference configuration.
//!
//! Unknowns: displacement d (node i, component a at dof `i * dim + a`) and
//! temperature T (node i at dof `dim * n + i`). The weak form is
//!
//!   ∫ rho d''·v + ∫ C eps(d) : eps(v) + ∫ beta (T - T0) div v = ∫ rho b·v + ∫_Γ t·v + F_ext·v
//!   ∫ rho c T' w + ∫ k ∇T·∇w - ∫ T0 beta div(d') w           = ∫_Γ q w + Q_ext·w
//!
//! giving the matrices below; plane strain in 2D (eps_zz = 0).

use tfsi_mesh::fe::CellValues;
use tfsi_mesh::sparse::{assemble_parallel_with, Csr, Triplet};
use tfsi_mesh::{CellKind, Expr, Mesh};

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
    /// Heat capacity rho c N_i N_j: n x n.
    pub heat_capacity: Csr,
    /// Conduction k ∇N_i·∇N_j: n x n.
    pub conduction: Csr,
}

/// Quadrature degree for products of two basis functions on `kind` (one
/// extra for the non-affine maps of quads and hexes).
pub fn mass_degree(kind: CellKind) -> usize {
    2 * kind.degree() + usize::from(!kind.is_simplex())
}

struct Scratch {
    values: Vec<(CellKind, CellValues)>,
    coords: Vec<[f64; 3]>,
    local: Vec<f64>,
    dofs: Vec<usize>,
    tdofs: Vec<usize>,
}

impl Scratch {
    fn new(mesh: &Mesh) -> Self {
        Scratch {
            values: mesh
                .cells
                .iter()
                .map(|b| (b.kind, CellValues::with_degree(b.kind, mass_degree(b.kind))))
                .collect(),
            coords: Vec::new(),
            local: Vec::new(),
            dofs: Vec::new(),
            tdofs: Vec::new(),
        }
    }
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

impl Operators {
    pub fn assemble(mesh: &Mesh, k: &Coefficients) -> Self {
        let dim = mesh.dim;
        let n = mesh.n_points();
        let nc = mesh.n_cells();
        let nd = dim * n;
        let cell = |s: &mut Scratch, c: usize| -> usize {
            let (b, l) = locate(mesh, c);
            let nodes = mesh.cells[b].nodes(l);
            mesh.gather(nodes, &mut s.coords);
            let cv = &mut s.values[b].1;
            // Meshes are validated on load; a degenerate cell here is a bug.
            cv.reinit(&s.coords, dim)
                .expect("mesh validated before assembly");
            s.dofs.clear();
            s.tdofs.clear();
            for &p in nodes {
                for a in 0..dim {
                    s.dofs.push(p * dim + a);
                }
                s.tdofs.push(p);
            }
            b
        };

        let mass = assemble_parallel_with(
            nc,
            nd,
            nd,
            || Scratch::new(mesh),
            |s, c, out| {
                let b = cell(s, c);
                let cv = &s.values[b].1;
                let nn = cv.n_nodes;
                for q in 0..cv.n_points() {
                    let w = cv.jxw[q] * k.inertial_density;
                    for i in 0..nn {
                        for j in 0..nn {
                            let m = w * cv.n(q, i) * cv.n(q, j);
                            for a in 0..dim {
                                out.push(faer_triplet(s.dofs[i * dim + a], s.dofs[j * dim + a], m));
                            }
                        }
                    }
                }
            },
        )
        .to_csr();

        let stiffness = assemble_parallel_with(
            nc,
            nd,
            nd,
            || Scratch::new(mesh),
            |s, c, out| {
                let b = cell(s, c);
                let cv = &s.values[b].1;
                let nn = cv.n_nodes;
                let m = nn * dim;
                s.local.clear();
                s.local.resize(m * m, 0.0);
                for q in 0..cv.n_points() {
                    let w = cv.jxw[q];
                    for i in 0..nn {
                        let gi = cv.dn(q, i);
                        for j in 0..nn {
                            let gj = cv.dn(q, j);
                            let dot: f64 = (0..dim).map(|d| gi[d] * gj[d]).sum();
                            for a in 0..dim {
                                for bb in 0..dim {
                                    // eps(N_i e_a) : C : eps(N_j e_b)
                                    let mut v = k.lambda * gi[a] * gj[bb] + k.mu * gi[bb] * gj[a];
                                    if a == bb {
                                        v += k.mu * dot;
                                    }
                                    s.local[(i * dim + a) * m + j * dim + bb] += w * v;
                                }
                            }
                        }
                    }
                }
                push_block(out, &s.dofs, &s.dofs, &s.local);
            },
        )
        .to_csr();

        let thermal_stress = assemble_parallel_with(
            nc,
            nd,
            n,
            || Scratch::new(mesh),
            |s, c, out| {
                let b = cell(s, c);
                let cv = &s.values[b].1;
                let nn = cv.n_nodes;
                s.local.clear();
                s.local.resize(nn * dim * nn, 0.0);
                for q in 0..cv.n_points() {
                    let w = cv.jxw[q] * k.beta;
                    for i in 0..nn {
                        let gi = cv.dn(q, i);
                        for j in 0..nn {
                            let nj = cv.n(q, j);
                            for a in 0..dim {
                                s.local[(i * dim + a) * nn + j] += w * nj * gi[a];
                            }
                        }
                    }
                }
                push_block(out, &s.dofs, &s.tdofs, &s.local);
            },
        )
        .to_csr();

        let (heat_capacity, conduction) = {
            let cap = assemble_parallel_with(
                nc,
                n,
                n,
                || Scratch::new(mesh),
                |s, c, out| {
                    let b = cell(s, c);
                    let cv = &s.values[b].1;
                    let nn = cv.n_nodes;
                    for q in 0..cv.n_points() {
                        let w = cv.jxw[q] * k.heat_capacity;
                        for i in 0..nn {
                            for j in 0..nn {
                                out.push(faer_triplet(
                                    s.tdofs[i],
                                    s.tdofs[j],
                                    w * cv.n(q, i) * cv.n(q, j),
                                ));
                            }
                        }
                    }
                },
            );
            let cond = assemble_parallel_with(
                nc,
                n,
                n,
                || Scratch::new(mesh),
                |s, c, out| {
                    let b = cell(s, c);
                    let cv = &s.values[b].1;
                    let nn = cv.n_nodes;
                    for q in 0..cv.n_points() {
                        let w = cv.jxw[q] * k.conductivity;
                        for i in 0..nn {
                            let gi = cv.dn(q, i);
                            for j in 0..nn {
                                let gj = cv.dn(q, j);
                                let dot: f64 = (0..dim).map(|d| gi[d] * gj[d]).sum();
                                out.push(faer_triplet(s.tdofs[i], s.tdofs[j], w * dot));
                            }
                        }
                    }
                },
            );
            (cap.to_csr(), cond.to_csr())
        };

        Operators {
            mass,
            stiffness,
            thermal_stress,
            heat_capacity,
            conduction,
        }
    }
}

fn faer_triplet(r: usize, c: usize, v: f64) -> Triplet<usize, usize, f64> {
    Triplet::new(r, c, v)
}

fn push_block(
    out: &mut Vec<Triplet<usize, usize, f64>>,
    rows: &[usize],
    cols: &[usize],
    local: &[f64],
) {
    let nc = cols.len();
    for (a, &r) in rows.iter().enumerate() {
        for (b, &c) in cols.iter().enumerate() {
            out.push(faer_triplet(r, c, local[a * nc + b]));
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
