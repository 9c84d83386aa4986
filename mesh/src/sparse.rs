//! Sparse assembly (triplets to faer's compressed formats), Dirichlet
//! elimination that keeps symmetry, and a factorisation that is computed
//! once and reused for many right-hand sides.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, LdltRef, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::linalg::solvers::{Llt, Lu};
pub use faer::sparse::Triplet;
use faer::sparse::{SparseColMat, SparseRowMat, SymbolicSparseRowMat};
use faer::{MatMut, Side};
use rayon::prelude::*;

use crate::MeshError;

pub type Csr = SparseRowMat<usize, f64>;
pub type Csc = SparseColMat<usize, f64>;

/// Matrix entries in coordinate form; duplicates are summed on conversion.
#[derive(Debug, Clone, Default)]
pub struct Triplets {
    pub nrows: usize,
    pub ncols: usize,
    pub entries: Vec<Triplet<usize, usize, f64>>,
}

impl Triplets {
    pub fn new(nrows: usize, ncols: usize) -> Self {
        Triplets {
            nrows,
            ncols,
            entries: Vec::new(),
        }
    }

    #[inline]
    pub fn push(&mut self, row: usize, col: usize, val: f64) {
        self.entries.push(Triplet::new(row, col, val));
    }

    /// Add a dense local matrix (row-major, `rows.len() x cols.len()`).
    pub fn add_block(&mut self, rows: &[usize], cols: &[usize], local: &[f64]) {
        let nc = cols.len();
        for (a, &r) in rows.iter().enumerate() {
            for (b, &c) in cols.iter().enumerate() {
                let v = local[a * nc + b];
                if v != 0.0 {
                    self.push(r, c, v);
                }
            }
        }
    }

    /// Add `scale * A` (or its transpose) with its (0, 0) entry placed at
    /// (`row_offset`, `col_offset`): builds block systems from assembled parts.
    pub fn add_matrix(
        &mut self,
        a: &Csr,
        row_offset: usize,
        col_offset: usize,
        scale: f64,
        transpose: bool,
    ) {
        if scale == 0.0 {
            return;
        }
        let a = a.as_ref();
        let (ptr, idx, val) = (a.symbolic().row_ptr(), a.symbolic().col_idx(), a.val());
        for r in 0..a.nrows() {
            for k in ptr[r]..ptr[r + 1] {
                let (i, j) = if transpose { (idx[k], r) } else { (r, idx[k]) };
                self.push(row_offset + i, col_offset + j, scale * val[k]);
            }
        }
    }

    pub fn into_csr(mut self) -> Csr {
        csr_from_triplets(self.nrows, self.ncols, &mut self.entries)
            .expect("triplet indices are checked on insertion by the assemblers")
    }

    pub fn to_csc(&self) -> Csc {
        SparseColMat::try_new_from_triplets(self.nrows, self.ncols, &self.entries)
            .expect("triplet indices are checked on insertion by the assemblers")
    }
}

/// `n` zeros, written: the start of arrays that assembly scatters into.
/// `vec![0.0; n]` comes from calloc's lazily zeroed pages, and a scatter
/// reads each page before it writes it: two page faults and, in a threaded
/// process, a TLB flush of the other cores per page (a fifth of the fluid's
/// set-up at 4.6e5 momentum unknowns, measured with perf).
pub fn zeros_written(n: usize) -> Vec<f64> {
    let mut v = Vec::with_capacity(n);
    v.resize(n, 0.0);
    v
}

/// A CSR matrix from triplets, duplicates summed in the order given, the
/// sort done on the rayon pool (faer's `try_new_from_triplets` sorts on one
/// core: a fifth of the coordinator's transfer build at 1e5 cell pairs).
/// The sort is stable, so the sums are those of a sequential pass.
pub fn csr_from_triplets(
    nrows: usize,
    ncols: usize,
    entries: &mut [Triplet<usize, usize, f64>],
) -> Result<Csr, MeshError> {
    if let Some(e) = entries.iter().find(|e| e.row >= nrows || e.col >= ncols) {
        return Err(MeshError::Solve(format!(
            "entry ({}, {}) outside a {nrows} x {ncols} matrix",
            e.row, e.col
        )));
    }
    entries.par_sort_by_key(|e| (e.row, e.col));
    let mut row_ptr = vec![0usize; nrows + 1];
    let mut col_idx = Vec::with_capacity(entries.len());
    let mut values: Vec<f64> = Vec::with_capacity(entries.len());
    let mut last = None;
    for e in entries.iter() {
        if last == Some((e.row, e.col)) {
            *values.last_mut().expect("a previous entry") += e.val;
        } else {
            row_ptr[e.row + 1] += 1;
            col_idx.push(e.col);
            values.push(e.val);
            last = Some((e.row, e.col));
        }
    }
    for i in 0..nrows {
        row_ptr[i + 1] += row_ptr[i];
    }
    Ok(csr_from_parts(nrows, ncols, row_ptr, col_idx, values))
}

/// Assemble in parallel: `local(item, out)` appends the triplets of one item
/// (usually a cell); items are processed in chunks on the rayon pool.
pub fn assemble_parallel<F>(n_items: usize, nrows: usize, ncols: usize, local: F) -> Triplets
where
    F: Fn(usize, &mut Vec<Triplet<usize, usize, f64>>) + Sync,
{
    assemble_parallel_with(n_items, nrows, ncols, || (), |_, i, out| local(i, out))
}

/// Like [`assemble_parallel`], with per-thread scratch state made by `init`
/// (finite-element values, local matrices) so the hot loop does not allocate.
pub fn assemble_parallel_with<S, I, F>(
    n_items: usize,
    nrows: usize,
    ncols: usize,
    init: I,
    local: F,
) -> Triplets
where
    S: Send,
    I: Fn() -> S + Sync,
    F: Fn(&mut S, usize, &mut Vec<Triplet<usize, usize, f64>>) + Sync,
{
    let chunks: Vec<Vec<Triplet<usize, usize, f64>>> = (0..n_items)
        .into_par_iter()
        .fold(
            || (init(), Vec::new()),
            |(mut state, mut acc), i| {
                local(&mut state, i, &mut acc);
                (state, acc)
            },
        )
        .map(|(_, acc)| acc)
        .collect();
    let mut t = Triplets::new(nrows, ncols);
    t.entries.reserve(chunks.iter().map(Vec::len).sum());
    for c in chunks {
        t.entries.extend(c);
    }
    t
}

/// A CSR matrix from its arrays: `row_ptr` (nrows + 1 offsets), `col_idx`
/// (sorted, unique within each row) and `values`. Panics if the arrays do not
/// describe such a matrix: they are built by code, not read from input.
pub fn csr_from_parts(
    nrows: usize,
    ncols: usize,
    row_ptr: Vec<usize>,
    col_idx: Vec<usize>,
    values: Vec<f64>,
) -> Csr {
    assert_eq!(col_idx.len(), values.len(), "one value per column index");
    let symbolic = SymbolicSparseRowMat::new_checked(nrows, ncols, row_ptr, None, col_idx);
    SparseRowMat::new(symbolic, values)
}

/// y = A x for a CSR matrix.
pub fn csr_mul(a: &Csr, x: &[f64], y: &mut [f64]) {
    let a = a.as_ref();
    let (ptr, idx, val) = (a.symbolic().row_ptr(), a.symbolic().col_idx(), a.val());
    y.par_iter_mut().enumerate().for_each(|(r, yr)| {
        let mut s = 0.0;
        for k in ptr[r]..ptr[r + 1] {
            s += val[k] * x[idx[k]];
        }
        *yr = s;
    });
}

/// y = A^T x for a CSR matrix (serial scatter; used for conservative transfer).
pub fn csr_mul_transpose(a: &Csr, x: &[f64], y: &mut [f64]) {
    let a = a.as_ref();
    let (ptr, idx, val) = (a.symbolic().row_ptr(), a.symbolic().col_idx(), a.val());
    y.iter_mut().for_each(|v| *v = 0.0);
    for r in 0..a.nrows() {
        for k in ptr[r]..ptr[r + 1] {
            y[idx[k]] += val[k] * x[r];
        }
    }
}

/// Which dofs are prescribed (Dirichlet) and which are free.
#[derive(Debug, Clone)]
pub struct DofPartition {
    /// For each global dof: its index among the free dofs, or `None`.
    free_index: Vec<Option<usize>>,
    /// For each global dof: its index among the constrained dofs, or `None`.
    fixed_index: Vec<Option<usize>>,
    pub free: Vec<usize>,
    pub fixed: Vec<usize>,
}

impl DofPartition {
    /// `fixed` may contain duplicates; they are merged.
    pub fn new(n: usize, fixed: &[usize]) -> Self {
        let mut is_fixed = vec![false; n];
        for &d in fixed {
            is_fixed[d] = true;
        }
        let (mut free, mut fixed) = (Vec::new(), Vec::new());
        let mut free_index = vec![None; n];
        let mut fixed_index = vec![None; n];
        for d in 0..n {
            if is_fixed[d] {
                fixed_index[d] = Some(fixed.len());
                fixed.push(d);
            } else {
                free_index[d] = Some(free.len());
                free.push(d);
            }
        }
        DofPartition {
            free_index,
            fixed_index,
            free,
            fixed,
        }
    }

    pub fn n_total(&self) -> usize {
        self.free_index.len()
    }

    pub fn fixed_position(&self, dof: usize) -> Option<usize> {
        self.fixed_index[dof]
    }

    /// Split A into the free-free block (CSC, for factorisation) and the
    /// free-fixed block (CSR, to move prescribed values to the right-hand side).
    pub fn split(&self, a: &Csr) -> (Csc, Csr) {
        let a = a.as_ref();
        let (ptr, idx, val) = (a.symbolic().row_ptr(), a.symbolic().col_idx(), a.val());
        // Rows are filtered in order and the free/fixed numberings increase
        // with the dof, so the column indices stay sorted: no sort needed.
        let (mut ff_ptr, mut ff_idx, mut ff_val) = (vec![0], Vec::new(), Vec::new());
        let (mut fc_ptr, mut fc_idx, mut fc_val) = (vec![0], Vec::new(), Vec::new());
        for &r in &self.free {
            for k in ptr[r]..ptr[r + 1] {
                let c = idx[k];
                match (self.free_index[c], self.fixed_index[c]) {
                    (Some(fcol), _) => {
                        ff_idx.push(fcol);
                        ff_val.push(val[k]);
                    }
                    (None, Some(ccol)) => {
                        fc_idx.push(ccol);
                        fc_val.push(val[k]);
                    }
                    _ => unreachable!("every dof is free or fixed"),
                }
            }
            ff_ptr.push(ff_idx.len());
            fc_ptr.push(fc_idx.len());
        }
        let (nf, nc) = (self.free.len(), self.fixed.len());
        let ff = csr_from_parts(nf, nf, ff_ptr, ff_idx, ff_val)
            .to_col_major()
            .expect("memory for the free block");
        (ff, csr_from_parts(nf, nc, fc_ptr, fc_idx, fc_val))
    }
}

/// A factorised matrix: Cholesky for symmetric positive definite systems,
/// LDLᵀ without pivoting for symmetric quasi-definite ones, LU with partial
/// pivoting otherwise.
pub enum Factorization {
    Cholesky(Box<Llt<usize, f64>>),
    Ldlt(Box<Ldlt>),
    Lu(Box<Lu<usize, f64>>),
}

/// Which factorisation a [`ConstrainedSystem`] uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FactorKind {
    /// LLᵀ: the free block must be symmetric positive definite.
    Cholesky,
    /// LDLᵀ with a fill-reducing (AMD) symmetric permutation and no pivoting.
    /// Exists for every symmetric quasi-definite matrix [[A, B], [Bᵀ, -C]]
    /// with A, C positive definite, whatever the permutation (Vanderbei 1995).
    Ldlt,
    /// LU with partial pivoting: any non-singular matrix.
    Lu,
}

/// Sparse LDLᵀ factors: the symbolic analysis (ordering, elimination tree,
/// supernodes) and the numerical values of L and D.
pub struct Ldlt {
    symbolic: SymbolicCholesky<usize>,
    values: Vec<f64>,
}

impl Ldlt {
    /// Factorise the symmetric matrix `a` (its lower triangle is read).
    pub fn new(a: &Csc) -> Result<Self, MeshError> {
        let symbolic = factorize_symbolic_cholesky(
            a.symbolic(),
            Side::Lower,
            SymmetricOrdering::Amd,
            Default::default(),
        )
        .map_err(|e| MeshError::Solve(format!("LDLᵀ symbolic analysis failed: {e:?}")))?;
        let mut values = Vec::new();
        values.try_reserve_exact(symbolic.len_val()).map_err(|_| {
            MeshError::Solve(format!(
                "LDLᵀ: out of memory for {} factor entries",
                symbolic.len_val()
            ))
        })?;
        values.resize(symbolic.len_val(), 0.0);
        let par = faer::get_global_parallelism();
        let mut mem = MemBuffer::try_new(
            symbolic.factorize_numeric_ldlt_scratch::<f64>(par, Default::default()),
        )
        .map_err(|_| MeshError::Solve("LDLᵀ: out of memory for the workspace".into()))?;
        symbolic
            .factorize_numeric_ldlt(
                &mut values,
                a.as_ref(),
                Side::Lower,
                LdltRegularization::default(),
                par,
                MemStack::new(&mut mem),
                Default::default(),
            )
            .map_err(|e| MeshError::Solve(format!("LDLᵀ factorisation failed: {e:?}")))?;
        Ok(Ldlt { symbolic, values })
    }

    /// Number of stored entries of the factor L (fill-in included).
    pub fn factor_entries(&self) -> usize {
        self.values.len()
    }

    fn solve_in_place(&self, rhs: MatMut<'_, f64>) {
        let par = faer::get_global_parallelism();
        let mut mem = MemBuffer::new(
            self.symbolic
                .solve_in_place_scratch::<f64>(rhs.ncols(), par),
        );
        LdltRef::new(&self.symbolic, &self.values).solve_in_place_with_conj(
            faer::Conj::No,
            rhs,
            par,
            MemStack::new(&mut mem),
        );
    }
}

impl Factorization {
    pub fn cholesky(a: &Csc) -> Result<Self, MeshError> {
        a.sp_cholesky(Side::Lower)
            .map(|f| Factorization::Cholesky(Box::new(f)))
            .map_err(|e| MeshError::Solve(format!("Cholesky factorisation failed: {e:?}")))
    }

    /// LDLᵀ of a symmetric matrix (see [`FactorKind::Ldlt`]); fails on a
    /// zero pivot.
    pub fn ldlt(a: &Csc) -> Result<Self, MeshError> {
        Ldlt::new(a).map(|f| Factorization::Ldlt(Box::new(f)))
    }

    pub fn lu(a: &Csc) -> Result<Self, MeshError> {
        a.sp_lu()
            .map(|f| Factorization::Lu(Box::new(f)))
            .map_err(|e| MeshError::Solve(format!("LU factorisation failed: {e:?}")))
    }

    pub fn new(a: &Csc, kind: FactorKind) -> Result<Self, MeshError> {
        match kind {
            FactorKind::Cholesky => Self::cholesky(a),
            FactorKind::Ldlt => Self::ldlt(a),
            FactorKind::Lu => Self::lu(a),
        }
    }

    pub fn kind(&self) -> FactorKind {
        match self {
            Factorization::Cholesky(_) => FactorKind::Cholesky,
            Factorization::Ldlt(_) => FactorKind::Ldlt,
            Factorization::Lu(_) => FactorKind::Lu,
        }
    }

    /// Overwrite `rhs` with the solution.
    pub fn solve_in_place(&self, rhs: &mut [f64]) {
        let n = rhs.len();
        let m = MatMut::from_column_major_slice_mut(rhs, n, 1);
        match self {
            Factorization::Cholesky(f) => f.solve_in_place(m),
            Factorization::Ldlt(f) => f.solve_in_place(m),
            Factorization::Lu(f) => f.solve_in_place(m),
        }
    }
}

/// A linear system A x = b with prescribed values on some dofs, eliminated
/// symmetrically (A_ff x_f = b_f - A_fc g) and factorised once.
pub struct ConstrainedSystem {
    pub partition: DofPartition,
    factor: Factorization,
    free_fixed: Csr,
}

impl ConstrainedSystem {
    /// Factorise the free block of `a` with Cholesky if `symmetric`, else LU.
    pub fn new(a: &Csr, partition: DofPartition, symmetric: bool) -> Result<Self, MeshError> {
        let kind = if symmetric {
            FactorKind::Cholesky
        } else {
            FactorKind::Lu
        };
        Self::with_kind(a, partition, kind)
    }

    /// Factorise the free block of `a` with the given factorisation.
    pub fn with_kind(
        a: &Csr,
        partition: DofPartition,
        kind: FactorKind,
    ) -> Result<Self, MeshError> {
        let (ff, fc) = partition.split(a);
        Ok(ConstrainedSystem {
            partition,
            factor: Factorization::new(&ff, kind)?,
            free_fixed: fc,
        })
    }

    /// Factorise the free block of the symmetric `a` by LDLᵀ and, if that
    /// meets a zero pivot (the matrix was not quasi-definite after all), by
    /// LU instead. [`Self::kind`] tells which one was used.
    pub fn symmetric_indefinite(a: &Csr, partition: DofPartition) -> Result<Self, MeshError> {
        let (ff, fc) = partition.split(a);
        let factor = match Factorization::ldlt(&ff) {
            Ok(f) => f,
            Err(ldlt) => Factorization::lu(&ff).map_err(|lu| {
                MeshError::Solve(format!("{ldlt}; the LU fallback failed too: {lu}"))
            })?,
        };
        Ok(ConstrainedSystem {
            partition,
            factor,
            free_fixed: fc,
        })
    }

    /// The factorisation in use.
    pub fn kind(&self) -> FactorKind {
        self.factor.kind()
    }

    /// Solve with the full right-hand side `b` and the prescribed values `g`
    /// (one per fixed dof, in `partition.fixed` order). Returns the full solution.
    pub fn solve(&self, b: &[f64], g: &[f64]) -> Vec<f64> {
        let p = &self.partition;
        let mut rhs: Vec<f64> = p.free.iter().map(|&d| b[d]).collect();
        let mut lift = vec![0.0; p.free.len()];
        csr_mul(&self.free_fixed, g, &mut lift);
        for (r, l) in rhs.iter_mut().zip(&lift) {
            *r -= l;
        }
        self.factor.solve_in_place(&mut rhs);
        let mut x = vec![0.0; p.n_total()];
        for (&d, &v) in p.free.iter().zip(&rhs) {
            x[d] = v;
        }
        for (&d, &v) in p.fixed.iter().zip(g) {
            x[d] = v;
        }
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 1D Laplacian with u(0) = 1, u(1) = 3: the discrete solution is linear.
    fn laplace_1d(n: usize) -> Csr {
        let mut t = Triplets::new(n + 1, n + 1);
        for e in 0..n {
            t.add_block(&[e, e + 1], &[e, e + 1], &[1.0, -1.0, -1.0, 1.0]);
        }
        t.into_csr()
    }

    #[test]
    fn dirichlet_elimination_reproduces_linear_solution() {
        let n = 10;
        let a = laplace_1d(n);
        for symmetric in [true, false] {
            let sys = ConstrainedSystem::new(&a, DofPartition::new(n + 1, &[0, n, 0]), symmetric)
                .unwrap();
            let x = sys.solve(&vec![0.0; n + 1], &[1.0, 3.0]);
            for (i, v) in x.iter().enumerate() {
                assert!((v - (1.0 + 2.0 * i as f64 / n as f64)).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn free_block_stays_symmetric() {
        let a = laplace_1d(6);
        let p = DofPartition::new(7, &[0, 3]);
        let (ff, _) = p.split(&a);
        let dense = ff.to_dense();
        for i in 0..dense.nrows() {
            for j in 0..dense.ncols() {
                assert_eq!(dense[(i, j)], dense[(j, i)]);
            }
        }
    }

    #[test]
    fn parallel_assembly_equals_serial_and_transpose_product() {
        let n = 50;
        let t = assemble_parallel(n, n + 1, n + 1, |e, out| {
            for (r, c, v) in [
                (e, e, 1.0),
                (e, e + 1, -2.0),
                (e + 1, e, -1.5),
                (e + 1, e + 1, 1.0),
            ] {
                out.push(Triplet::new(r, c, v));
            }
        });
        let a = t.into_csr();
        let x: Vec<f64> = (0..=n).map(|i| (i as f64).sin()).collect();
        let mut y = vec![0.0; n + 1];
        let mut yt = vec![0.0; n + 1];
        csr_mul(&a, &x, &mut y);
        csr_mul_transpose(&a, &x, &mut yt);
        let dense = a.to_dense();
        for i in 0..=n {
            let (mut s, mut st) = (0.0, 0.0);
            for j in 0..=n {
                s += dense[(i, j)] * x[j];
                st += dense[(j, i)] * x[j];
            }
            assert!((s - y[i]).abs() < 1e-12 && (st - yt[i]).abs() < 1e-12);
        }
    }

    /// [[A, B], [Bᵀ, -C]] from a 1D Laplacian A (Dirichlet ends, SPD), a
    /// mass-like C and a coupling B: LDLᵀ must reproduce a chosen solution.
    #[test]
    fn ldlt_solves_a_quasi_definite_system() {
        let n = 12;
        let mut t = Triplets::new(2 * n, 2 * n);
        for i in 0..n {
            t.push(i, i, 2.0);
            t.push(n + i, n + i, -0.5);
            if i + 1 < n {
                t.push(i, i + 1, -1.0);
                t.push(i + 1, i, -1.0);
                t.push(n + i, n + i + 1, -0.1);
                t.push(n + i + 1, n + i, -0.1);
            }
            // coupling between unknown i and unknown n + (i + 3) % n
            let j = n + (i + 3) % n;
            t.push(i, j, 0.7);
            t.push(j, i, 0.7);
        }
        let a = t.into_csr();
        let x: Vec<f64> = (0..2 * n).map(|i| (0.3 * i as f64).cos() + 0.1).collect();
        let mut b = vec![0.0; 2 * n];
        csr_mul(&a, &x, &mut b);
        let sys =
            ConstrainedSystem::symmetric_indefinite(&a, DofPartition::new(2 * n, &[])).unwrap();
        assert_eq!(sys.kind(), FactorKind::Ldlt);
        let y = sys.solve(&b, &[]);
        for (u, v) in x.iter().zip(&y) {
            assert!((u - v).abs() < 1e-12, "{u} vs {v}");
        }
    }

    /// [[0, 1], [1, 0]] has no LDLᵀ without pivoting: the LU fallback solves it.
    #[test]
    fn ldlt_zero_pivot_falls_back_to_lu() {
        let mut t = Triplets::new(2, 2);
        t.push(0, 1, 1.0);
        t.push(1, 0, 1.0);
        let a = t.into_csr();
        assert!(Factorization::ldlt(&DofPartition::new(2, &[]).split(&a).0).is_err());
        let sys = ConstrainedSystem::symmetric_indefinite(&a, DofPartition::new(2, &[])).unwrap();
        assert_eq!(sys.kind(), FactorKind::Lu);
        let y = sys.solve(&[3.0, 5.0], &[]);
        assert!((y[0] - 5.0).abs() < 1e-14 && (y[1] - 3.0).abs() < 1e-14);
    }
}
