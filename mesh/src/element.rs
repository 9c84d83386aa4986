//! Lagrange reference elements: shape functions and their reference
//! gradients for every `CellKind`, in the node order of `cell.rs`.

use crate::cell::CellKind;

/// Evaluate the shape functions `n` and their reference gradients `dn`
/// (d/dxi, d/deta, d/dzeta) at reference point `xi`. Both slices must have
/// `kind.n_nodes()` entries.
pub fn shape(kind: CellKind, xi: [f64; 3], n: &mut [f64], dn: &mut [[f64; 3]]) {
    let [x, y, z] = xi;
    match kind {
        CellKind::Point1 => {
            n[0] = 1.0;
            dn[0] = [0.0; 3];
        }
        CellKind::Line2 => {
            n[0] = 0.5 * (1.0 - x);
            n[1] = 0.5 * (1.0 + x);
            dn[0] = [-0.5, 0.0, 0.0];
            dn[1] = [0.5, 0.0, 0.0];
        }
        CellKind::Line3 => {
            let (l, dl) = lagrange3(x);
            n.copy_from_slice(&l);
            for i in 0..3 {
                dn[i] = [dl[i], 0.0, 0.0];
            }
        }
        CellKind::Tri3 => {
            n[0] = 1.0 - x - y;
            n[1] = x;
            n[2] = y;
            dn[0] = [-1.0, -1.0, 0.0];
            dn[1] = [1.0, 0.0, 0.0];
            dn[2] = [0.0, 1.0, 0.0];
        }
        CellKind::Tri6 => {
            let l = [1.0 - x - y, x, y];
            let dl = [[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]];
            for i in 0..3 {
                n[i] = l[i] * (2.0 * l[i] - 1.0);
                let f = 4.0 * l[i] - 1.0;
                dn[i] = [f * dl[i][0], f * dl[i][1], 0.0];
            }
            for (k, (a, b)) in [(0, 1), (1, 2), (2, 0)].into_iter().enumerate() {
                n[3 + k] = 4.0 * l[a] * l[b];
                dn[3 + k] = [
                    4.0 * (dl[a][0] * l[b] + l[a] * dl[b][0]),
                    4.0 * (dl[a][1] * l[b] + l[a] * dl[b][1]),
                    0.0,
                ];
            }
        }
        CellKind::Quad4 => {
            const S: [[f64; 2]; 4] = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]];
            for (i, s) in S.iter().enumerate() {
                n[i] = 0.25 * (1.0 + s[0] * x) * (1.0 + s[1] * y);
                dn[i] = [
                    0.25 * s[0] * (1.0 + s[1] * y),
                    0.25 * s[1] * (1.0 + s[0] * x),
                    0.0,
                ];
            }
        }
        CellKind::Quad9 => {
            // Tensor product of 1D quadratics; (ix, iy) index into nodes -1, 1, 0.
            const IJ: [(usize, usize); 9] = [
                (0, 0),
                (1, 0),
                (1, 1),
                (0, 1),
                (2, 0),
                (1, 2),
                (2, 1),
                (0, 2),
                (2, 2),
            ];
            let (lx, dlx) = lagrange3(x);
            let (ly, dly) = lagrange3(y);
            for (k, &(i, j)) in IJ.iter().enumerate() {
                n[k] = lx[i] * ly[j];
                dn[k] = [dlx[i] * ly[j], lx[i] * dly[j], 0.0];
            }
        }
        CellKind::Tet4 => {
            n[0] = 1.0 - x - y - z;
            n[1] = x;
            n[2] = y;
            n[3] = z;
            dn[0] = [-1.0, -1.0, -1.0];
            dn[1] = [1.0, 0.0, 0.0];
            dn[2] = [0.0, 1.0, 0.0];
            dn[3] = [0.0, 0.0, 1.0];
        }
        CellKind::Hex8 => {
            for (i, s) in kind.reference_nodes().iter().enumerate() {
                let (a, b, c) = (1.0 + s[0] * x, 1.0 + s[1] * y, 1.0 + s[2] * z);
                n[i] = 0.125 * a * b * c;
                dn[i] = [
                    0.125 * s[0] * b * c,
                    0.125 * s[1] * a * c,
                    0.125 * s[2] * a * b,
                ];
            }
        }
    }
}

/// 1D quadratic Lagrange polynomials on nodes -1, 1, 0 and their derivatives.
fn lagrange3(x: f64) -> ([f64; 3], [f64; 3]) {
    (
        [0.5 * x * (x - 1.0), 0.5 * x * (x + 1.0), 1.0 - x * x],
        [x - 0.5, x + 0.5, -2.0 * x],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every kind with a reference cell of positive dimension.
    fn kinds() -> impl Iterator<Item = CellKind> {
        CellKind::ALL.into_iter().filter(|k| *k != CellKind::Point1)
    }

    #[test]
    fn kronecker_property_at_nodes() {
        for k in kinds() {
            let nn = k.n_nodes();
            let (mut n, mut dn) = (vec![0.0; nn], vec![[0.0; 3]; nn]);
            for (i, &p) in k.reference_nodes().iter().enumerate() {
                shape(k, p, &mut n, &mut dn);
                for (j, &v) in n.iter().enumerate() {
                    let expect = if i == j { 1.0 } else { 0.0 };
                    assert!((v - expect).abs() < 1e-14, "{k:?} N{j}({i}) = {v}");
                }
            }
        }
    }

    #[test]
    fn gradients_match_finite_differences_and_partition_of_unity() {
        let xi = [0.21, 0.17, 0.13];
        let h = 1e-6;
        for k in kinds() {
            let nn = k.n_nodes();
            let (mut n, mut dn) = (vec![0.0; nn], vec![[0.0; 3]; nn]);
            let (mut np, mut nm, mut scratch) = (vec![0.0; nn], vec![0.0; nn], vec![[0.0; 3]; nn]);
            shape(k, xi, &mut n, &mut dn);
            assert!((n.iter().sum::<f64>() - 1.0).abs() < 1e-14);
            for d in 0..k.dim() {
                let (mut a, mut b) = (xi, xi);
                a[d] += h;
                b[d] -= h;
                shape(k, a, &mut np, &mut scratch);
                shape(k, b, &mut nm, &mut scratch);
                for i in 0..nn {
                    let fd = (np[i] - nm[i]) / (2.0 * h);
                    assert!((fd - dn[i][d]).abs() < 1e-8, "{k:?} dN{i}/dx{d}");
                }
            }
        }
    }
}
