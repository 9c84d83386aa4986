//! The LU analysed here solves what faer's own sparse LU solves: a
//! non-symmetric saddle-point system with zero pivots on the diagonal (the
//! fluid's momentum-continuity structure), with the columns ordered one by
//! one or in groups.

use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, Triplet};
use faer::Mat;
use tfsi_mesh::lu::LuAnalysis;

/// [[K, Dᵀ], [D, 0]] on an nx x ny grid: K = -Laplacian + upwind
/// convection (non-symmetric, positive definite symmetric part), D a
/// difference of node pairs (full row rank), so the matrix is regular but
/// every pressure row has a zero diagonal: partial pivoting is required.
fn saddle_point(nx: usize, ny: usize) -> SparseColMat<usize, f64> {
    let n = nx * ny;
    let node = |i: usize, j: usize| i + nx * j;
    let mut t = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let a = node(i, j);
            t.push(Triplet::new(a, a, 4.0 + 0.7));
            let mut link = |b: usize, w: f64| t.push(Triplet::new(a, b, w));
            if i > 0 {
                link(node(i - 1, j), -1.0 - 0.7); // upwind in x
            }
            if i + 1 < nx {
                link(node(i + 1, j), -1.0);
            }
            if j > 0 {
                link(node(i, j - 1), -1.0);
            }
            if j + 1 < ny {
                link(node(i, j + 1), -1.0);
            }
        }
    }
    let np = n / 2;
    for q in 0..np {
        let (a, b) = (2 * q, 2 * q + 1);
        for (v, w) in [(a, 1.0), (b, -1.0)] {
            t.push(Triplet::new(n + q, v, w));
            t.push(Triplet::new(v, n + q, w));
        }
    }
    SparseColMat::try_new_from_triplets(n + np, n + np, &t).unwrap()
}

#[test]
fn both_orderings_solve_a_saddle_point_system_like_faers_own_lu() {
    let a = saddle_point(23, 17);
    let dim = a.nrows();
    let b: Vec<f64> = (0..dim)
        .map(|k| ((k * 7919) % 101) as f64 / 101.0 - 0.4)
        .collect();

    let reference = a.sp_lu().unwrap();
    let mut x_ref = Mat::from_fn(dim, 1, |i, _| b[i]);
    reference.solve_in_place(x_ref.as_mut());

    // Groups as the fluid's: a "node" holds two velocity unknowns and, for
    // half of them, a pressure (rows n.. of the saddle point).
    let n = 23 * 17;
    let groups: Vec<usize> = (0..n).map(|v| v / 2).chain(0..n / 2).collect();
    let pattern = || a.symbolic().to_owned().unwrap();
    let analyses = [
        ("columns", LuAnalysis::new(pattern()).unwrap()),
        (
            "groups",
            LuAnalysis::with_groups(pattern(), &groups).unwrap(),
        ),
    ];
    for (ordering, analysis) in analyses {
        let factors = analysis.factor(a.val()).unwrap();
        let mut x = b.clone();
        factors.solve_in_place(&mut x);
        // Residual of A x = b, relative to |b|.
        let mut r = b.clone();
        let (cp, ri, v) = (a.col_ptr(), a.row_idx(), a.val());
        for j in 0..dim {
            for k in cp[j]..cp[j + 1] {
                r[ri[k]] -= v[k] * x[j];
            }
        }
        let norm = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(
            norm(&r) < 1e-12 * norm(&b),
            "{ordering}: residual {:.3e}",
            norm(&r)
        );
        let diff = (0..dim)
            .map(|i| (x[i] - x_ref[(i, 0)]).abs())
            .fold(0.0, f64::max);
        assert!(
            diff < 1e-10 * norm(&x),
            "{ordering}: differs from faer's LU by {diff:.3e}"
        );
    }
}

#[test]
fn refactorising_new_values_on_the_same_pattern_uses_them() {
    let a = saddle_point(9, 8);
    let analysis = LuAnalysis::new(a.symbolic().to_owned().unwrap()).unwrap();
    // Doubling every value halves the solution.
    let doubled: Vec<f64> = a.val().iter().map(|v| 2.0 * v).collect();
    let b: Vec<f64> = (0..a.nrows()).map(|k| (k % 5) as f64 - 2.0).collect();
    let (mut x1, mut x2) = (b.clone(), b.clone());
    analysis.factor(a.val()).unwrap().solve_in_place(&mut x1);
    analysis.factor(&doubled).unwrap().solve_in_place(&mut x2);
    for (u, v) in x1.iter().zip(&x2) {
        assert!((u - 2.0 * v).abs() < 1e-12 * (1.0 + u.abs()));
    }
}

#[test]
fn factors_in_retired_storage_are_bitwise_the_fresh_ones() {
    // Storage from a smaller and from a larger system, and from the same
    // pattern with other values: every supernode block is cleared before
    // it is assembled, so nothing of the old factors may leak in.
    let a = saddle_point(9, 8);
    let analysis = LuAnalysis::new(a.symbolic().to_owned().unwrap()).unwrap();
    let values: Vec<f64> = a.val().iter().map(|v| 1.5 * v).collect();
    let b: Vec<f64> = (0..a.nrows()).map(|k| (k % 7) as f64 - 3.0).collect();
    let mut fresh = b.clone();
    analysis.factor(&values).unwrap().solve_in_place(&mut fresh);
    for other in [saddle_point(4, 4), saddle_point(12, 11), a.clone()] {
        let other_analysis = LuAnalysis::new(other.symbolic().to_owned().unwrap()).unwrap();
        let retired = other_analysis.factor(other.val()).unwrap();
        let factors = analysis.factor_reusing(&values, Some(retired)).unwrap();
        assert_eq!(factors.dim(), a.nrows());
        let mut x = b.clone();
        factors.solve_in_place(&mut x);
        assert!(
            x.iter()
                .zip(&fresh)
                .all(|(u, v)| u.to_bits() == v.to_bits()),
            "storage of a {} x {} system changed the solution",
            other.nrows(),
            other.ncols()
        );
    }
}

#[test]
fn wrong_sizes_are_errors_not_panics() {
    let a = saddle_point(4, 4);
    let analysis = LuAnalysis::new(a.symbolic().to_owned().unwrap()).unwrap();
    let err = analysis
        .factor(&a.val()[1..])
        .err()
        .expect("too few values must fail");
    assert!(err.to_string().contains("values for a pattern of"), "{err}");
}

#[test]
fn grouped_ordering_keeps_each_group_together_in_its_order() {
    let a = saddle_point(6, 5);
    let n = 30;
    let groups: Vec<usize> = (0..n).map(|v| v / 2).chain(0..n / 2).collect();
    let analysis = LuAnalysis::with_groups(a.symbolic().to_owned().unwrap(), &groups).unwrap();
    let order = analysis.column_order();
    // Each group's columns are consecutive and increasing.
    let mut seen = vec![false; n / 2];
    let mut k = 0;
    while k < order.len() {
        let g = groups[order[k]];
        assert!(!seen[g], "group {g} appears twice in {order:?}");
        seen[g] = true;
        let mut last = order[k];
        k += 1;
        while k < order.len() && groups[order[k]] == g {
            assert!(order[k] > last);
            last = order[k];
            k += 1;
        }
    }
    assert!(seen.iter().all(|&s| s));
    let err = LuAnalysis::with_groups(a.symbolic().to_owned().unwrap(), &groups[1..]).err();
    assert!(err
        .expect("a group per column")
        .to_string()
        .contains("column groups for"));
}
