//! Linear systems on a fixed sparsity pattern with Dirichlet unknowns
//! removed. Every matrix entry is a recipe (`Source`) that reads the block
//! arrays assembled on the node-graph pattern, so a new numeric matrix is
//! one pass over the values and the symbolic LU is computed once.

use std::sync::{Arc, Mutex};

use faer::sparse::SymbolicSparseColMat;
use tfsi_mesh::lu::{LuAnalysis, LuFactors};

use crate::space::Space;

/// Where the value of one matrix entry comes from.
#[derive(Debug, Clone, Copy)]
pub enum Source {
    /// Velocity-velocity (or temperature-temperature) entry at a pattern
    /// position; `diag` is the node when the entry is on the diagonal (so the
    /// lumped penalty is added there), `u32::MAX` otherwise.
    Node { pos: u32, diag: u32 },
    /// The same entry in the velocity block of component `comp` under the
    /// Newton linearisation, which adds that component's own reaction term
    /// rho int w_a w_b d u_comp / d x_comp.
    NewtonNode { comp: u8, pos: u32, diag: u32 },
    /// Newton's coupling of the components: the entry of row component
    /// `row` and column component 1 - `row`, rho int w_a w_b d u_row / d x_(1-row).
    NewtonCross { row: u8, pos: u32 },
    /// Divergence entry -int psi_q d w_j / d x_c, stored at the pattern
    /// position of (pressure node, velocity node).
    Div { comp: u8, pos: u32 },
    /// Pressure-gradient entry of momentum row (component `comp`, node a)
    /// and pressure column q: the divergence's transpose (read at
    /// `div_pos`, the position of (q, a)) plus, with momentum SUPG, the
    /// streamline test function's int tau (u . grad w_a) d psi_q / d x_c
    /// (read at `pos`, the position of (a, q)).
    Grad { comp: u8, div_pos: u32, pos: u32 },
}

/// The arrays a `Source` reads.
pub struct Blocks<'a> {
    pub node: &'a [f64],
    pub diag: &'a [f64],
    pub div: [&'a [f64]; 2],
    /// Newton's reaction blocks rho int w_a w_b d u_c / d x_d, indexed
    /// `[c][d]`, on the node pattern; `None` gives Picard's matrix (the
    /// Newton sources then read zero).
    pub reaction: Option<[[&'a [f64]; 2]; 2]>,
    /// Momentum SUPG's pressure-gradient blocks int tau (u . grad w_a)
    /// d psi_q / d x_c at the position of (a, q), per component; `None`
    /// without momentum SUPG.
    pub streamline_grad: Option<[&'a [f64]; 2]>,
    /// Grad-div blocks gamma int d w_a / d x_c d w_b / d x_d, indexed
    /// `[c][d]` as `reaction` (on the Newton pattern); `None` without it.
    pub grad_div: Option<[[&'a [f64]; 2]; 2]>,
}

impl Source {
    #[inline]
    fn eval(self, b: &Blocks) -> f64 {
        let with_diag = |v: f64, diag: u32| {
            if diag != u32::MAX {
                v + b.diag[diag as usize]
            } else {
                v
            }
        };
        match self {
            Source::Node { pos, diag } => with_diag(b.node[pos as usize], diag),
            Source::NewtonNode { comp, pos, diag } => {
                let (c, p) = (comp as usize, pos as usize);
                let reaction = b.reaction.map_or(0.0, |r| r[c][c][p]);
                let grad_div = b.grad_div.map_or(0.0, |g| g[c][c][p]);
                with_diag(b.node[p] + reaction + grad_div, diag)
            }
            Source::NewtonCross { row, pos } => {
                let (r, p) = (row as usize, pos as usize);
                b.reaction.map_or(0.0, |blocks| blocks[r][1 - r][p])
                    + b.grad_div.map_or(0.0, |g| g[r][1 - r][p])
            }
            Source::Div { comp, pos } => b.div[comp as usize][pos as usize],
            Source::Grad { comp, div_pos, pos } => {
                let c = comp as usize;
                b.div[c][div_pos as usize] + b.streamline_grad.map_or(0.0, |g| g[c][pos as usize])
            }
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
    sources: Vec<Source>,
    /// (free row, source, fixed index): A_free,fixed entries moved to the
    /// right-hand side.
    lift: Vec<(usize, Source, usize)>,
    analysis: LuAnalysis,
}

/// The numeric factorisation of the current matrix.
pub struct Factored {
    lu: LuFactors,
}

/// Factors no longer used, kept for their storage: the next factorisation
/// of the system writes into it ([`LuAnalysis::factor_reusing`]) instead of
/// into fresh pages that the kernel maps and zeroes on first touch (a
/// tenth of the fluid's time at 4.6e5 momentum unknowns). Behind a mutex
/// because the solves borrow the solver immutably.
#[derive(Default)]
pub struct RetiredFactors(Mutex<Option<Factored>>);

impl RetiredFactors {
    fn slot(&self) -> std::sync::MutexGuard<'_, Option<Factored>> {
        // A panic elsewhere cannot leave the slot half-written.
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub fn take(&self) -> Option<Factored> {
        self.slot().take()
    }

    pub fn put(&self, factors: Factored) {
        *self.slot() = Some(factors);
    }

    /// Keep the storage of `factors` if nothing else refers to them.
    pub fn retire(&self, factors: Option<Arc<Factored>>) {
        if let Some(factors) = factors.and_then(|f| Arc::try_unwrap(f).ok()) {
            self.put(factors);
        }
    }
}

impl ReducedSystem {
    /// `columns` lists the (row, source) entries of each global column in
    /// increasing row order; `fixed` are the prescribed unknowns; `node[j]`,
    /// if given, is the mesh node of unknown j: the LU ordering then keeps
    /// each node's unknowns together (see `LuAnalysis::with_groups`).
    pub fn new(
        columns: &impl Columns,
        fixed: &[usize],
        node: Option<&[usize]>,
    ) -> Result<Self, String> {
        let n = columns.n_columns();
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
        row_idx.reserve_exact(columns.n_entries());
        sources.reserve_exact(columns.n_entries());
        let mut col = Vec::new();
        for j in 0..n {
            col.clear();
            columns.column(j, &mut col);
            if is_fixed[j] {
                for &(r, s) in &col {
                    if !is_fixed[r] {
                        lift.push((free_index[r], s, fixed_index[j]));
                    }
                }
            } else {
                for &(r, s) in &col {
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
        let analysis = match node {
            Some(node) => {
                let groups: Vec<usize> = free.iter().map(|&d| node[d]).collect();
                LuAnalysis::with_groups(symbolic_matrix, &groups)
            }
            None => LuAnalysis::new(symbolic_matrix),
        }
        .map_err(|e| e.to_string())?;
        Ok(ReducedSystem {
            free_index,
            free,
            fixed: fixed_list,
            sources,
            lift,
            analysis,
        })
    }

    pub fn n_free(&self) -> usize {
        self.free.len()
    }

    /// The symbolic LU analysis (its ordering and structure timings).
    pub fn analysis(&self) -> &LuAnalysis {
        &self.analysis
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
        let m = self.analysis.pattern();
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

    /// Numeric LU of the current values (the symbolic analysis is reused),
    /// in the storage of `retired` factors if given.
    pub fn factor(&self, values: &[f64], retired: Option<Factored>) -> Result<Factored, String> {
        self.analysis
            .factor_reusing(values, retired.map(|f| f.lu))
            .map(|lu| Factored { lu })
            .map_err(|e| e.to_string())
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
        self.lu.solve_in_place(rhs);
    }
}

/// The entry recipes of a global matrix, one column at a time: the
/// momentum matrix has ~1e7 entries over ~5e5 columns, and building them
/// all before reducing them was a large part of the set-up (memory written
/// twice, page faults).
pub trait Columns {
    fn n_columns(&self) -> usize;
    /// The number of entries (to reserve the arrays once).
    fn n_entries(&self) -> usize;
    /// Append column j's (row, source) entries, rows increasing.
    fn column(&self, j: usize, out: &mut Vec<(usize, Source)>);
}

/// Columns of the momentum-continuity matrix over the unknowns
/// [u_x (nodes), u_y (nodes), p (vertices)]. With `newton` the velocity
/// components are coupled (the Jacobian of the convection term); Picard's
/// matrix has no x-y blocks and a sparser factorisation.
pub struct MomentumColumns<'a> {
    pub space: &'a Space,
    /// Whether the velocity components are coupled (Newton's reaction,
    /// grad-div): all four velocity blocks, each component's own.
    pub newton: bool,
}

impl Columns for MomentumColumns<'_> {
    fn n_columns(&self) -> usize {
        2 * self.space.n_dofs + self.space.n_pressure()
    }

    fn n_entries(&self) -> usize {
        let space = self.space;
        let divergence = space
            .pattern
            .row_idx
            .iter()
            .filter(|&&i| space.pressure_index[i] != usize::MAX)
            .count();
        let velocity_blocks = if self.newton { 4 } else { 2 };
        // The velocity blocks, the divergence below them and its transpose.
        velocity_blocks * space.pattern.row_idx.len() + 4 * divergence
    }

    fn column(&self, j: usize, out: &mut Vec<(usize, Source)>) {
        let space = self.space;
        let n = space.n_dofs;
        let pat = &space.pattern;
        if j < 2 * n {
            let (c, node) = ((j / n) as u8, j % n);
            let range = pat.col_ptr[node]..pat.col_ptr[node + 1];
            // Rows in increasing order: the u_x block's, then the u_y block's.
            for row in 0..2u8 {
                if row != c && !self.newton {
                    continue;
                }
                for k in range.clone() {
                    let i = pat.row_idx[k];
                    let diag = if i == node { node as u32 } else { u32::MAX };
                    let pos = k as u32;
                    let source = match (self.newton, row == c) {
                        (false, _) => Source::Node { pos, diag },
                        (true, true) => Source::NewtonNode { comp: c, pos, diag },
                        (true, false) => Source::NewtonCross { row, pos },
                    };
                    out.push((row as usize * n + i, source));
                }
            }
            // Continuity rows: pressure test functions at vertex nodes i.
            for k in range {
                let i = pat.row_idx[k];
                let q = space.pressure_index[i];
                if q != usize::MAX {
                    out.push((
                        2 * n + q,
                        Source::Div {
                            comp: c,
                            pos: k as u32,
                        },
                    ));
                }
            }
        } else {
            let v = space.pressure_nodes[j - 2 * n];
            for c in 0..2u8 {
                for k in pat.col_ptr[v]..pat.col_ptr[v + 1] {
                    let i = pat.row_idx[k];
                    out.push((
                        c as usize * n + i,
                        Source::Grad {
                            comp: c,
                            div_pos: space.transpose[k] as u32,
                            pos: k as u32,
                        },
                    ));
                }
            }
        }
    }
}

/// The mesh node of each momentum-continuity unknown (the order of
/// [`MomentumColumns`]).
pub fn momentum_nodes(space: &Space) -> Vec<usize> {
    let n = space.n_dofs;
    let mut node: Vec<usize> = (0..n).chain(0..n).collect();
    node.extend_from_slice(&space.pressure_nodes);
    node
}

/// Columns of a scalar (temperature) matrix over the nodes.
pub struct ScalarColumns<'a>(pub &'a Space);

impl Columns for ScalarColumns<'_> {
    fn n_columns(&self) -> usize {
        self.0.n_dofs
    }

    fn n_entries(&self) -> usize {
        self.0.pattern.row_idx.len()
    }

    fn column(&self, j: usize, out: &mut Vec<(usize, Source)>) {
        let pat = &self.0.pattern;
        for k in pat.col_ptr[j]..pat.col_ptr[j + 1] {
            let i = pat.row_idx[k];
            let diag = if i == j { j as u32 } else { u32::MAX };
            out.push((
                i,
                Source::Node {
                    pos: k as u32,
                    diag,
                },
            ));
        }
    }
}
