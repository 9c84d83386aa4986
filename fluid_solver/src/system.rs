//! Linear systems on a fixed sparsity pattern with Dirichlet unknowns
//! removed. Every matrix entry is a recipe (`Source`) that reads the block
//! arrays assembled on the node-graph pattern, so a new numeric matrix is
//! one pass over the values and the symbolic LU is computed once.

use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Lu, SymbolicLu};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::MatMut;

use crate::space::Space;

/// Where the value of one matrix entry comes from.
#[derive(Debug, Clone, Copy)]
pub enum Source {
    /// Velocity-velocity (or temperature-temperature) entry at a pattern
    /// position; `diag` is the node when the entry is on the diagonal (so the
    /// lumped penalty is added there), `u32::MAX` otherwise.
    Node { pos: u32, diag: u32 },
    /// Divergence entry -int psi_q d w_j / d x_c, stored at the pattern
    /// position of (pressure node, velocity node).
    Div { comp: u8, pos: u32 },
}

/// The arrays a `Source` reads.
pub struct Blocks<'a> {
    pub node: &'a [f64],
    pub diag: &'a [f64],
    pub div: [&'a [f64]; 2],
}

impl Source {
    #[inline]
    fn eval(self, b: &Blocks) -> f64 {
        match self {
            Source::Node { pos, diag } => {
                let v = b.node[pos as usize];
                if diag != u32::MAX {
                    v + b.diag[diag as usize]
                } else {
                    v
                }
            }
            Source::Div { comp, pos } => b.div[comp as usize][pos as usize],
        }
    }
}

/// A system over the free unknowns, factorised by sparse LU whose symbolic
/// analysis is done once.
pub struct ReducedSystem {
    /// Free index of each global unknown (`usize::MAX` if prescribed).
    pub free_index: Vec<usize>,
    /// Global unknown of each free index.
    pub free: Vec<usize>,
    /// Global unknown of each prescribed index.
    pub fixed: Vec<usize>,
    symbolic_matrix: SymbolicSparseColMat<usize>,
    sources: Vec<Source>,
    /// (free row, source, fixed index): A_free,fixed entries moved to the
    /// right-hand side.
    lift: Vec<(usize, Source, usize)>,
    symbolic_lu: SymbolicLu<usize>,
}

/// The numeric factorisation of the current matrix.
pub struct Factored {
    lu: Lu<usize, f64>,
}

impl ReducedSystem {
    /// `columns[j]` lists the (row, source) entries of global column j in
    /// increasing row order; `fixed` are the prescribed unknowns.
    pub fn new(
        n: usize,
        columns: &[Vec<(usize, Source)>],
        fixed: &[usize],
    ) -> Result<Self, String> {
        let mut is_fixed = vec![false; n];
        for &d in fixed {
            is_fixed[d] = true;
        }
        let mut free_index = vec![usize::MAX; n];
        let mut free = Vec::new();
        let mut fixed_list = Vec::new();
        let mut fixed_index = vec![usize::MAX; n];
        for d in 0..n {
            if is_fixed[d] {
                fixed_index[d] = fixed_list.len();
                fixed_list.push(d);
            } else {
                free_index[d] = free.len();
                free.push(d);
            }
        }
        let mut col_ptr = Vec::with_capacity(free.len() + 1);
        col_ptr.push(0usize);
        let mut row_idx = Vec::new();
        let mut sources = Vec::new();
        let mut lift = Vec::new();
        for (j, col) in columns.iter().enumerate() {
            if is_fixed[j] {
                for &(r, s) in col {
                    if !is_fixed[r] {
                        lift.push((free_index[r], s, fixed_index[j]));
                    }
                }
            } else {
                for &(r, s) in col {
                    if !is_fixed[r] {
                        row_idx.push(free_index[r]);
                        sources.push(s);
                    }
                }
                col_ptr.push(row_idx.len());
            }
        }
        let nf = free.len();
        let symbolic_matrix = SymbolicSparseColMat::new_checked(nf, nf, col_ptr, None, row_idx);
        let symbolic_lu = SymbolicLu::try_new(symbolic_matrix.as_ref())
            .map_err(|e| format!("symbolic LU analysis failed: {e:?}"))?;
        Ok(ReducedSystem {
            free_index,
            free,
            fixed: fixed_list,
            symbolic_matrix,
            sources,
            lift,
            symbolic_lu,
        })
    }

    pub fn n_free(&self) -> usize {
        self.free.len()
    }

    pub fn nnz(&self) -> usize {
        self.sources.len()
    }

    /// The matrix values (in the reduced pattern's order) from the blocks.
    pub fn values(&self, blocks: &Blocks) -> Vec<f64> {
        self.sources.iter().map(|s| s.eval(blocks)).collect()
    }

    /// Free part of the right-hand side: b_f - A_fc g, with `g` the
    /// prescribed values in `fixed` order.
    pub fn reduced_rhs(&self, blocks: &Blocks, b: &[f64], g: &[f64]) -> Vec<f64> {
        let mut r: Vec<f64> = self.free.iter().map(|&d| b[d]).collect();
        for &(row, s, k) in &self.lift {
            r[row] -= s.eval(blocks) * g[k];
        }
        r
    }

    /// r = rhs - A x on the free unknowns.
    pub fn residual(&self, values: &[f64], rhs: &[f64], x_free: &[f64]) -> Vec<f64> {
        let mut r = rhs.to_vec();
        let m = self.symbolic_matrix.as_ref();
        let (cp, ri) = (m.col_ptr(), m.row_idx());
        for j in 0..self.n_free() {
            let xj = x_free[j];
            if xj != 0.0 {
                for k in cp[j]..cp[j + 1] {
                    r[ri[k]] -= values[k] * xj;
                }
            }
        }
        r
    }

    /// Numeric LU of the current values (the symbolic analysis is reused).
    pub fn factor(&self, values: &[f64]) -> Result<Factored, String> {
        let m = SparseColMatRef::new(self.symbolic_matrix.as_ref(), values);
        Lu::try_new_with_symbolic(self.symbolic_lu.clone(), m)
            .map(|lu| Factored { lu })
            .map_err(|e| format!("numeric LU factorisation failed: {e:?}"))
    }

    /// Scatter free values and prescribed values into a global vector.
    pub fn expand(&self, x_free: &[f64], g: &[f64], out: &mut [f64]) {
        for (&d, &v) in self.free.iter().zip(x_free) {
            out[d] = v;
        }
        for (&d, &v) in self.fixed.iter().zip(g) {
            out[d] = v;
        }
    }

    /// The free part of a global vector.
    pub fn restrict(&self, x: &[f64]) -> Vec<f64> {
        self.free.iter().map(|&d| x[d]).collect()
    }
}

impl Factored {
    pub fn solve_in_place(&self, rhs: &mut [f64]) {
        let n = rhs.len();
        self.lu
            .solve_in_place(MatMut::from_column_major_slice_mut(rhs, n, 1));
    }
}

/// Columns of the momentum-continuity matrix over the unknowns
/// [u_x (nodes), u_y (nodes), p (vertices)].
pub fn momentum_columns(space: &Space) -> Vec<Vec<(usize, Source)>> {
    let n = space.n_dofs;
    let np = space.n_pressure();
    let pat = &space.pattern;
    let mut cols = Vec::with_capacity(2 * n + np);
    for c in 0..2u8 {
        for j in 0..n {
            let mut col = Vec::new();
            let range = pat.col_ptr[j]..pat.col_ptr[j + 1];
            for k in range.clone() {
                let i = pat.row_idx[k];
                let diag = if i == j { j as u32 } else { u32::MAX };
                col.push((
                    c as usize * n + i,
                    Source::Node {
                        pos: k as u32,
                        diag,
                    },
                ));
            }
            // Continuity rows: pressure test functions at vertex nodes i.
            for k in range {
                let i = pat.row_idx[k];
                let q = space.pressure_index[i];
                if q != usize::MAX {
                    col.push((
                        2 * n + q,
                        Source::Div {
                            comp: c,
                            pos: k as u32,
                        },
                    ));
                }
            }
            cols.push(col);
        }
    }
    for &v in &space.pressure_nodes {
        let mut col = Vec::new();
        for c in 0..2u8 {
            for k in pat.col_ptr[v]..pat.col_ptr[v + 1] {
                let i = pat.row_idx[k];
                col.push((
                    c as usize * n + i,
                    Source::Div {
                        comp: c,
                        pos: space.transpose[k] as u32,
                    },
                ));
            }
        }
        cols.push(col);
    }
    cols
}

/// Columns of a scalar (temperature) matrix over the nodes.
pub fn scalar_columns(space: &Space) -> Vec<Vec<(usize, Source)>> {
    let pat = &space.pattern;
    (0..space.n_dofs)
        .map(|j| {
            (pat.col_ptr[j]..pat.col_ptr[j + 1])
                .map(|k| {
                    let i = pat.row_idx[k];
                    let diag = if i == j { j as u32 } else { u32::MAX };
                    (
                        i,
                        Source::Node {
                            pos: k as u32,
                            diag,
                        },
                    )
                })
                .collect()
        })
        .collect()
}
