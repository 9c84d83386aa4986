//! Physical-to-reference maps: one linear solve for affine cells
//! (simplices, parallelograms, parallelepipeds), Newton's method for
//! bilinear/trilinear and curved cells.

use crate::cell::CellKind;
use crate::element::shape;

/// The inverse of a cell's reference map, prepared once per cell.
#[derive(Debug, Clone)]
pub enum InverseMap {
    /// xi = inv * (x - origin) (+ the reference offset of tensor cells).
    Affine {
        origin: [f64; 3],
        inv: [[f64; 3]; 3],
        /// Reference coordinates of `origin` (0 for simplices, -1 for tensor cells).
        shift: f64,
        dim: usize,
    },
    /// Newton on the isoparametric map of `kind`.
    Newton {
        kind: CellKind,
        coords: Vec<[f64; 3]>,
    },
}

/// Reference coordinates of the physical point `x` in the cell of `kind`
/// with node coordinates `coords`. `None` if the cell is degenerate or
/// Newton's method does not converge (far outside a strongly distorted
/// cell). Points outside the cell get their (extrapolated) coordinates.
pub fn reference_coordinates(kind: CellKind, coords: &[[f64; 3]], x: [f64; 3]) -> Option<[f64; 3]> {
    InverseMap::new(kind, coords)?.apply(x)
}

impl InverseMap {
    /// `None` for a degenerate affine cell (zero Jacobian) or a kind without
    /// a volume map (points, lines).
    pub fn new(kind: CellKind, coords: &[[f64; 3]]) -> Option<InverseMap> {
        let dim = kind.dim();
        if dim < 2 || coords.len() < kind.n_nodes() {
            return None;
        }
        let scale = crate::fe::cell_size(&coords[..kind.n_nodes()]);
        let tol = 1e-13 * scale;
        let e = |i: usize, j: usize| super::sub3(coords[i], coords[j]);
        let affine = match kind {
            CellKind::Tri3 | CellKind::Tet4 => true,
            CellKind::Quad4 => is_zero(add(e(2, 3), e(0, 1)), tol),
            CellKind::Hex8 => {
                // Trilinear terms vanish when opposite edges are parallel and equal.
                let a = e(1, 0);
                [(2, 3), (5, 4), (6, 7)]
                    .iter()
                    .all(|&(i, j)| is_zero(sub(e(i, j), a), tol))
                    && is_zero(sub(e(7, 4), e(3, 0)), tol)
                    && is_zero(sub(e(6, 5), e(3, 0)), tol)
            }
            _ => false,
        };
        if !affine {
            return Some(InverseMap::Newton {
                kind,
                coords: coords[..kind.n_nodes()].to_vec(),
            });
        }
        // Columns of the Jacobian of the affine map.
        let (cols, shift, half) = match kind {
            CellKind::Tri3 => ([e(1, 0), e(2, 0), [0.0, 0.0, 1.0]], 0.0, 1.0),
            CellKind::Tet4 => ([e(1, 0), e(2, 0), e(3, 0)], 0.0, 1.0),
            CellKind::Quad4 => ([e(1, 0), e(3, 0), [0.0, 0.0, 1.0]], -1.0, 0.5),
            _ => ([e(1, 0), e(3, 0), e(4, 0)], -1.0, 0.5),
        };
        let mut j = [[0.0; 3]; 3];
        for (c, col) in cols.iter().enumerate() {
            for r in 0..3 {
                // Tensor cells span [-1, 1]: dx/dxi is half the edge.
                j[r][c] = if c < dim { half * col[r] } else { col[r] };
            }
        }
        let inv = invert3(&j)?;
        Some(InverseMap::Affine {
            origin: coords[0],
            inv,
            shift,
            dim,
        })
    }

    /// Reference coordinates of `x` (the third coordinate is 0 in 2D).
    pub fn apply(&self, x: [f64; 3]) -> Option<[f64; 3]> {
        match self {
            InverseMap::Affine {
                origin,
                inv,
                shift,
                dim,
            } => {
                let d = super::sub3(x, *origin);
                let mut xi = [0.0; 3];
                for r in 0..*dim {
                    let row = inv[r];
                    xi[r] = row[0] * d[0] + row[1] * d[1] + row[2] * d[2] + shift;
                }
                Some(xi)
            }
            InverseMap::Newton { kind, coords } => newton(*kind, coords, x),
        }
    }
}

fn newton(kind: CellKind, coords: &[[f64; 3]], x: [f64; 3]) -> Option<[f64; 3]> {
    let nn = kind.n_nodes();
    let dim = kind.dim();
    let mut n = [0.0; 9];
    let mut dn = [[0.0; 3]; 9];
    let refs = kind.reference_nodes();
    let mut xi = [0.0; 3];
    for r in &refs[..kind.n_vertices()] {
        for d in 0..dim {
            xi[d] += r[d] / kind.n_vertices() as f64;
        }
    }
    let mut last = f64::INFINITY;
    for _ in 0..50 {
        shape(kind, xi, &mut n[..nn], &mut dn[..nn]);
        let mut res = x;
        let mut j = [[0.0; 3]; 3];
        for i in 0..nn {
            for r in 0..3 {
                res[r] -= n[i] * coords[i][r];
                for c in 0..dim {
                    j[r][c] += coords[i][r] * dn[i][c];
                }
            }
        }
        for c in dim..3 {
            j[c][c] = 1.0;
            res[c] = 0.0;
        }
        let inv = invert3(&j)?;
        let mut step = [0.0; 3];
        for r in 0..dim {
            step[r] = inv[r][0] * res[0] + inv[r][1] * res[1] + inv[r][2] * res[2];
        }
        let mut big: f64 = 0.0;
        for d in 0..dim {
            xi[d] += step[d];
            big = big.max(step[d].abs());
        }
        if !xi.iter().all(|v| v.is_finite() && v.abs() < 1e6) {
            return None;
        }
        // Converged, or stalled at round-off level (distorted cells with a
        // poorly conditioned Jacobian cannot get below it).
        if big < 1e-14 || (big < 1e-9 && big >= last) {
            return Some(xi);
        }
        last = big;
    }
    None
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn is_zero(a: [f64; 3], tol: f64) -> bool {
    a.iter().all(|v| v.abs() <= tol)
}

/// Inverse of a 3x3 matrix, `None` if singular.
fn invert3(m: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let c = |r: usize, k: usize| {
        let (r1, r2) = ((r + 1) % 3, (r + 2) % 3);
        let (k1, k2) = ((k + 1) % 3, (k + 2) % 3);
        m[r1][k1] * m[r2][k2] - m[r1][k2] * m[r2][k1]
    };
    let det = m[0][0] * c(0, 0) + m[0][1] * c(0, 1) + m[0][2] * c(0, 2);
    if !(det.abs() > 0.0) || !det.is_finite() {
        return None;
    }
    let mut inv = [[0.0; 3]; 3];
    for (r, row) in inv.iter_mut().enumerate() {
        for (k, v) in row.iter_mut().enumerate() {
            *v = c(k, r) / det;
        }
    }
    Some(inv)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Map xi through the cell, invert, compare.
    fn round_trip(kind: CellKind, coords: &[[f64; 3]], xi: [f64; 3]) {
        let nn = kind.n_nodes();
        let (mut n, mut dn) = (vec![0.0; nn], vec![[0.0; 3]; nn]);
        shape(kind, xi, &mut n, &mut dn);
        let mut x = [0.0; 3];
        for i in 0..nn {
            for d in 0..3 {
                x[d] += n[i] * coords[i][d];
            }
        }
        let back = reference_coordinates(kind, coords, x).expect("converges");
        for d in 0..kind.dim() {
            assert!(
                (back[d] - xi[d]).abs() < 1e-12,
                "{kind:?}: {back:?} vs {xi:?}"
            );
        }
    }

    #[test]
    fn affine_and_newton_maps_invert() {
        let tri = [[1.0, 1.0, 0.0], [3.0, 1.5, 0.0], [1.2, 2.0, 0.0]];
        round_trip(CellKind::Tri3, &tri, [0.2, 0.3, 0.0]);
        let para = [
            [0.0, 0.0, 0.0],
            [2.0, 0.5, 0.0],
            [2.5, 1.5, 0.0],
            [0.5, 1.0, 0.0],
        ];
        assert!(matches!(
            InverseMap::new(CellKind::Quad4, &para),
            Some(InverseMap::Affine { .. })
        ));
        round_trip(CellKind::Quad4, &para, [0.3, -0.7, 0.0]);
        let trapez = [
            [0.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            [1.6, 1.0, 0.0],
            [0.1, 1.2, 0.0],
        ];
        assert!(matches!(
            InverseMap::new(CellKind::Quad4, &trapez),
            Some(InverseMap::Newton { .. })
        ));
        round_trip(CellKind::Quad4, &trapez, [0.3, -0.7, 0.0]);
        round_trip(CellKind::Quad4, &trapez, [1.2, 1.1, 0.0]); // outside
        let tet = [[0.0; 3], [1.0, 0.1, 0.0], [0.2, 1.0, 0.1], [0.1, 0.2, 1.3]];
        round_trip(CellKind::Tet4, &tet, [0.1, 0.2, 0.3]);
        let mut hex: Vec<[f64; 3]> = CellKind::Hex8
            .reference_nodes()
            .iter()
            .map(|r| [1.0 + r[0] + 0.2 * r[1], 2.0 + r[1], 0.5 * r[2]])
            .collect();
        assert!(matches!(
            InverseMap::new(CellKind::Hex8, &hex),
            Some(InverseMap::Affine { .. })
        ));
        round_trip(CellKind::Hex8, &hex, [0.3, -0.2, 0.9]);
        hex[6][0] += 0.3;
        hex[6][2] += 0.1;
        round_trip(CellKind::Hex8, &hex, [0.3, -0.2, 0.9]);
        // Curved quadratic triangle.
        let tri6 = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.5, -0.05, 0.0],
            [0.55, 0.55, 0.0],
            [0.0, 0.5, 0.0],
        ];
        round_trip(CellKind::Tri6, &tri6, [0.25, 0.4, 0.0]);
    }

    #[test]
    fn degenerate_affine_cell_has_no_inverse() {
        let flat = [[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
        assert!(reference_coordinates(CellKind::Tri3, &flat, [0.5, 0.0, 0.0]).is_none());
    }
}
