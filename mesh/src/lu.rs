//! Sparse LU with partial pivoting, analysed once and refactorised for many
//! values, whose column ordering may be computed on groups of unknowns.
//!
//! faer's `SymbolicLu` orders every column with COLAMD. On the fluid's
//! momentum-continuity system (~5e5 unknowns, velocity components and
//! pressure at the same mesh nodes) that ordering was the largest part of
//! the set-up. Ordering the mesh nodes instead (COLAMD on the pattern
//! between nodes, a quarter of the entries) and keeping each node's
//! unknowns together costs a third as much and fills no more (measured:
//! docs/performance.md). This module runs faer's supernodal LU below its
//! `SymbolicLu` entry point (column elimination tree, column counts of
//! AᵀA, supernodal symbolic and numeric factorisation) with that ordering.
//!
//! Approximate minimum degree on A + Aᵀ, the usual cheaper choice for
//! symmetric patterns, is not offered: on the saddle-point system its
//! ordering filled the AᵀA bound that partial pivoting needs past 24 GB.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::perm::PermRef;
use faer::sparse::linalg::lu::supernodal::{
    factorize_supernodal_numeric_lu, factorize_supernodal_numeric_lu_scratch,
    factorize_supernodal_symbolic_lu, factorize_supernodal_symbolic_lu_scratch,
    solve_in_place_scratch, SupernodalLu, SymbolicSupernodalLu,
};
use faer::sparse::linalg::{colamd, qr};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat, SymbolicSparseColMatRef};
use faer::{Conj, MatMut};

use crate::MeshError;

/// The symbolic analysis of one sparsity pattern: column ordering, the
/// supernodal structure, and the transpose's pattern with the map from
/// each entry of A to its place in Aᵀ (the numeric factorisation needs both).
pub struct LuAnalysis {
    col_perm_fwd: Vec<usize>,
    col_perm_inv: Vec<usize>,
    symbolic: SymbolicSupernodalLu<usize>,
    pattern: SymbolicSparseColMat<usize>,
    transpose: SymbolicSparseColMat<usize>,
    /// `transpose_position[k]`: where entry k of A sits in Aᵀ's values.
    transpose_position: Vec<usize>,
    /// Wall time of the ordering and of the rest of the analysis, for the
    /// callers' set-up reports.
    pub ordering_seconds: f64,
    pub structure_seconds: f64,
    /// Entries of the Cholesky factor of AᵀA under the ordering: the bound
    /// on L's (and U's) size that the supernodal structure reserves, so the
    /// measure of an ordering's fill.
    pub fill_bound: usize,
}

/// The numeric factors of one set of values on an analysed pattern.
pub struct LuFactors {
    lu: SupernodalLu<usize, f64>,
    row_perm_fwd: Vec<usize>,
    row_perm_inv: Vec<usize>,
    // The analysis's column ordering, so that the factors solve on their own.
    col_perm_fwd: Vec<usize>,
    col_perm_inv: Vec<usize>,
}

fn solve_error(what: &str, e: impl std::fmt::Debug) -> MeshError {
    MeshError::Solve(format!("{what} failed: {e:?}"))
}

fn workspace(req: StackReq, what: &str) -> Result<MemBuffer, MeshError> {
    MemBuffer::try_new(req).map_err(|_| {
        MeshError::Solve(format!(
            "{what}: out of memory for a {} MB workspace",
            req.size_bytes() >> 20
        ))
    })
}

impl LuAnalysis {
    /// Analyse the square pattern `a` (column-major, rows sorted within each
    /// column, no duplicates).
    pub fn new(a: SymbolicSparseColMat<usize>) -> Result<Self, MeshError> {
        Self::analyse(a, None)
    }

    /// Like [`LuAnalysis::new`], with the columns in groups (`groups[j]` is
    /// column j's group, e.g. the mesh node a velocity or pressure unknown
    /// belongs to): the ordering is computed on the pattern between groups,
    /// several times smaller, and each group's columns stay together in
    /// their original order. Unknowns of one node couple to the same
    /// neighbours, so little fill is lost, and the saddle point's
    /// zero-diagonal pressure columns are eliminated next to their
    /// velocities.
    pub fn with_groups(
        a: SymbolicSparseColMat<usize>,
        groups: &[usize],
    ) -> Result<Self, MeshError> {
        if groups.len() != a.ncols() {
            return Err(MeshError::Solve(format!(
                "LU analysis: {} column groups for {} columns",
                groups.len(),
                a.ncols()
            )));
        }
        Self::analyse(a, Some(groups))
    }

    fn analyse(
        pattern: SymbolicSparseColMat<usize>,
        groups: Option<&[usize]>,
    ) -> Result<Self, MeshError> {
        let a = pattern.as_ref();
        let n = a.nrows();
        if a.ncols() != n {
            return Err(MeshError::Solve(format!(
                "LU analysis of a {n} x {} matrix: it must be square",
                a.ncols()
            )));
        }
        // The ordering and Aᵀ (for the column counts and every numeric
        // factorisation) are independent: side by side.
        let ((ordered, ordering_seconds), (transpose, transpose_position)) = rayon::join(
            || {
                let started = std::time::Instant::now();
                let ordered = match groups {
                    None => colamd_order(a),
                    Some(groups) => order_grouped(a, groups),
                };
                (ordered, started.elapsed().as_secs_f64())
            },
            || transpose_pattern(a),
        );
        let (col_perm_fwd, col_perm_inv) = ordered?;
        let col_perm = PermRef::new_checked(&col_perm_fwd, &col_perm_inv, n);
        let structure_started = std::time::Instant::now();

        // Column elimination tree (= elimination tree of AᵀA), its postorder,
        // and the column counts of AᵀA's Cholesky factor: the structure that
        // holds L and U whatever rows partial pivoting picks.
        let mut etree = vec![0usize; n];
        let mut post = vec![0usize; n];
        let mut col_counts = vec![0usize; n];
        let mut min_col = vec![0usize; n];
        let mut mem = workspace(
            StackReq::any_of(&[
                qr::col_etree_scratch::<usize>(n, n),
                qr::postorder_scratch::<usize>(n),
                StackReq::new::<usize>(5 * n + n),
                factorize_supernodal_symbolic_lu_scratch::<usize>(n, n),
            ]),
            "LU analysis",
        )?;
        let etree = qr::col_etree(a, Some(col_perm), &mut etree, MemStack::new(&mut mem));
        qr::postorder(&mut post, etree, MemStack::new(&mut mem));
        qr::column_counts_ata(
            &mut col_counts,
            &mut min_col,
            transpose.as_ref(),
            Some(col_perm),
            etree,
            &post,
            MemStack::new(&mut mem),
        );
        let symbolic = factorize_supernodal_symbolic_lu(
            a,
            Some(col_perm),
            &min_col,
            etree,
            &col_counts,
            MemStack::new(&mut mem),
            Default::default(),
        )
        .map_err(|e| solve_error("supernodal LU analysis", e))?;

        Ok(LuAnalysis {
            col_perm_fwd,
            col_perm_inv,
            symbolic,
            pattern,
            transpose,
            transpose_position,
            ordering_seconds,
            structure_seconds: structure_started.elapsed().as_secs_f64(),
            fill_bound: col_counts.iter().sum(),
        })
    }

    pub fn dim(&self) -> usize {
        self.pattern.nrows()
    }

    /// The columns in elimination order.
    pub fn column_order(&self) -> &[usize] {
        &self.col_perm_fwd
    }

    /// The analysed pattern.
    pub fn pattern(&self) -> SymbolicSparseColMatRef<'_, usize> {
        self.pattern.as_ref()
    }

    fn col_perm(&self) -> PermRef<'_, usize> {
        PermRef::new_checked(&self.col_perm_fwd, &self.col_perm_inv, self.dim())
    }

    /// LU with partial pivoting of the matrix with this pattern and
    /// `values` (in the pattern's order).
    pub fn factor(&self, values: &[f64]) -> Result<LuFactors, MeshError> {
        self.factor_reusing(values, None)
    }

    /// As [`LuAnalysis::factor`], into the storage of `retired`: factors no
    /// longer needed (of this pattern or another). Fresh factors are new
    /// pages that the kernel maps and zeroes on first touch, a page fault
    /// per 4 KB; at 4.6e5 unknowns (5 GB of factors) that was a tenth of the
    /// fluid's time. The values are the same either way: every supernode's
    /// block is cleared before it is assembled.
    pub fn factor_reusing(
        &self,
        values: &[f64],
        retired: Option<LuFactors>,
    ) -> Result<LuFactors, MeshError> {
        if values.len() != self.transpose_position.len() {
            return Err(MeshError::Solve(format!(
                "LU factorisation: {} values for a pattern of {} entries",
                values.len(),
                self.transpose_position.len()
            )));
        }
        let mut t_values = vec![0.0; values.len()];
        for (&v, &k) in values.iter().zip(&self.transpose_position) {
            t_values[k] = v;
        }
        let a = SparseColMatRef::new(self.pattern.as_ref(), values);
        let at = SparseColMatRef::new(self.transpose.as_ref(), &t_values);
        let mut factors = match retired {
            Some(mut f) => {
                f.row_perm_fwd.resize(self.dim(), 0);
                f.row_perm_inv.resize(self.dim(), 0);
                f.col_perm_fwd.clone_from(&self.col_perm_fwd);
                f.col_perm_inv.clone_from(&self.col_perm_inv);
                f
            }
            None => LuFactors {
                lu: SupernodalLu::new(),
                row_perm_fwd: vec![0; self.dim()],
                row_perm_inv: vec![0; self.dim()],
                col_perm_fwd: self.col_perm_fwd.clone(),
                col_perm_inv: self.col_perm_inv.clone(),
            },
        };
        let mut mem = workspace(
            factorize_supernodal_numeric_lu_scratch::<usize, f64>(
                &self.symbolic,
                Default::default(),
            ),
            "LU factorisation",
        )?;
        factorize_supernodal_numeric_lu(
            &mut factors.row_perm_fwd,
            &mut factors.row_perm_inv,
            &mut factors.lu,
            a,
            at,
            self.col_perm(),
            &self.symbolic,
            faer::get_global_parallelism(),
            MemStack::new(&mut mem),
            Default::default(),
        )
        .map_err(|e| solve_error("LU factorisation", e))?;
        Ok(factors)
    }
}

/// Where each bucket starts when `keys` (each < `n_buckets`) are sorted by
/// counting: `n_buckets + 1` offsets.
fn bucket_starts(keys: impl Iterator<Item = usize>, n_buckets: usize) -> Vec<usize> {
    let mut start = vec![0usize; n_buckets + 1];
    for k in keys {
        start[k + 1] += 1;
    }
    for b in 0..n_buckets {
        start[b + 1] += start[b];
    }
    start
}

/// Aᵀ's pattern by counting sort, and where each entry of A lands in it.
fn transpose_pattern(
    a: SymbolicSparseColMatRef<'_, usize>,
) -> (SymbolicSparseColMat<usize>, Vec<usize>) {
    let (n, nnz) = (a.nrows(), a.compute_nnz());
    let (col_ptr, row_idx) = (a.col_ptr(), a.row_idx());
    let t_ptr = bucket_starts(row_idx.iter().copied(), n);
    let mut next = t_ptr[..n].to_vec();
    let mut t_idx = vec![0usize; nnz];
    let mut position = vec![0usize; nnz];
    for j in 0..a.ncols() {
        for k in col_ptr[j]..col_ptr[j + 1] {
            let i = row_idx[k];
            t_idx[next[i]] = j;
            position[k] = next[i];
            next[i] += 1;
        }
    }
    (
        SymbolicSparseColMat::new_checked(n, a.ncols(), t_ptr, None, t_idx),
        position,
    )
}

/// COLAMD's fill-reducing permutation (forward, inverse) of `a`'s columns.
fn colamd_order(
    a: SymbolicSparseColMatRef<'_, usize>,
) -> Result<(Vec<usize>, Vec<usize>), MeshError> {
    let n = a.ncols();
    let mut fwd = vec![0usize; n];
    let mut inv = vec![0usize; n];
    let scratch = colamd::order_scratch::<usize>(a.nrows(), n, a.compute_nnz());
    let mut mem = workspace(scratch, "COLAMD")?;
    colamd::order(
        &mut fwd,
        &mut inv,
        a,
        Default::default(),
        MemStack::new(&mut mem),
    )
    .map_err(|e| solve_error("COLAMD ordering", e))?;
    Ok((fwd, inv))
}

/// Order the pattern between groups of columns (and of rows: row i belongs
/// to group `groups[i]`, the matrix being square over the same unknowns),
/// then list each group's columns in turn.
fn order_grouped(
    a: SymbolicSparseColMatRef<'_, usize>,
    groups: &[usize],
) -> Result<(Vec<usize>, Vec<usize>), MeshError> {
    let n = a.ncols();
    let n_groups = groups.iter().max().map_or(0, |&g| g + 1);
    // Columns of each group (counting sort keeps them in original order).
    let members_ptr = bucket_starts(groups.iter().copied(), n_groups);
    let mut next = members_ptr[..n_groups].to_vec();
    let mut members = vec![0usize; n];
    for (j, &g) in groups.iter().enumerate() {
        members[next[g]] = j;
        next[g] += 1;
    }
    // The quotient pattern: group rows of each group column, sorted, unique.
    let (col_ptr, row_idx) = (a.col_ptr(), a.row_idx());
    let mut q_ptr = Vec::with_capacity(n_groups + 1);
    q_ptr.push(0usize);
    let mut q_idx = Vec::new();
    let mut mark = vec![usize::MAX; n_groups];
    let mut column = Vec::new();
    for g in 0..n_groups {
        column.clear();
        for &j in &members[members_ptr[g]..members_ptr[g + 1]] {
            for &i in &row_idx[col_ptr[j]..col_ptr[j + 1]] {
                let h = groups[i];
                if mark[h] != g {
                    mark[h] = g;
                    column.push(h);
                }
            }
        }
        column.sort_unstable();
        q_idx.extend_from_slice(&column);
        q_ptr.push(q_idx.len());
    }
    let quotient = SymbolicSparseColMat::new_checked(n_groups, n_groups, q_ptr, None, q_idx);
    let (group_fwd, _) = colamd_order(quotient.as_ref())?;
    let mut fwd = Vec::with_capacity(n);
    for &g in &group_fwd {
        fwd.extend_from_slice(&members[members_ptr[g]..members_ptr[g + 1]]);
    }
    let mut inv = vec![0usize; n];
    for (k, &j) in fwd.iter().enumerate() {
        inv[j] = k;
    }
    Ok((fwd, inv))
}

impl LuFactors {
    pub fn dim(&self) -> usize {
        self.row_perm_fwd.len()
    }

    /// Overwrite `rhs` with the solution of A x = rhs.
    pub fn solve_in_place(&self, rhs: &mut [f64]) {
        let n = self.dim();
        assert_eq!(rhs.len(), n, "LU solve: right-hand side of the wrong size");
        let par = faer::get_global_parallelism();
        let row_perm = PermRef::new_checked(&self.row_perm_fwd, &self.row_perm_inv, n);
        let col_perm = PermRef::new_checked(&self.col_perm_fwd, &self.col_perm_inv, n);
        let mut mem = MemBuffer::new(solve_in_place_scratch::<usize, f64>(n, 1, par));
        self.lu.solve_in_place_with_conj(
            row_perm,
            col_perm,
            Conj::No,
            MatMut::from_column_major_slice_mut(rhs, n, 1),
            par,
            MemStack::new(&mut mem),
        );
    }
}
