//! Finite-element values on physical cells: shape functions, physical
//! gradients and quadrature weights times the Jacobian, the one piece every
//! assembly loop (solid, fluid, transfer) shares.

use nalgebra::Matrix3;

use crate::cell::CellKind;
use crate::element::shape;
use crate::quadrature::Quadrature;

/// Shape values, gradients and weights of one cell at the points of a rule.
/// Volume cells get physical gradients; facets (one dimension lower than
/// space) get surface weights and unit normals instead.
#[derive(Debug, Clone)]
pub struct CellValues {
    pub kind: CellKind,
    pub n_nodes: usize,
    ref_points: Vec<[f64; 3]>,
    ref_weights: Vec<f64>,
    ref_shape: Vec<f64>,
    ref_grad: Vec<[f64; 3]>,
    /// N_i(x_q) at `[q * n_nodes + i]`.
    pub shape: Vec<f64>,
    /// grad N_i(x_q) at `[q * n_nodes + i]` (volume cells only).
    pub grad: Vec<[f64; 3]>,
    /// Quadrature weight times |J| at each point.
    pub jxw: Vec<f64>,
    /// Physical coordinates of the quadrature points.
    pub x: Vec<[f64; 3]>,
    /// Unit normal at each point (facets only; the orientation follows the
    /// facet's node order: right-hand rule in 3D, tangent rotated clockwise in 2D).
    pub normal: Vec<[f64; 3]>,
}

/// A cell whose Jacobian determinant is not positive at some quadrature point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DegenerateCell {
    pub jacobian: f64,
}

impl CellValues {
    pub fn new(kind: CellKind, rule: &Quadrature) -> Self {
        let nn = kind.n_nodes();
        let nq = rule.len();
        let mut ref_shape = vec![0.0; nq * nn];
        let mut ref_grad = vec![[0.0; 3]; nq * nn];
        for (q, &p) in rule.points.iter().enumerate() {
            shape(
                kind,
                p,
                &mut ref_shape[q * nn..(q + 1) * nn],
                &mut ref_grad[q * nn..(q + 1) * nn],
            );
        }
        CellValues {
            kind,
            n_nodes: nn,
            ref_points: rule.points.clone(),
            ref_weights: rule.weights.clone(),
            shape: ref_shape.clone(),
            ref_shape,
            ref_grad,
            grad: vec![[0.0; 3]; nq * nn],
            jxw: vec![0.0; nq],
            x: vec![[0.0; 3]; nq],
            normal: vec![[0.0; 3]; nq],
        }
    }

    /// Values for a rule of `degree` on `kind`.
    pub fn with_degree(kind: CellKind, degree: usize) -> Self {
        Self::new(kind, &Quadrature::for_kind(kind, degree))
    }

    pub fn n_points(&self) -> usize {
        self.jxw.len()
    }

    pub fn reference_points(&self) -> &[[f64; 3]] {
        &self.ref_points
    }

    /// N_i at point q.
    #[inline]
    pub fn n(&self, q: usize, i: usize) -> f64 {
        self.shape[q * self.n_nodes + i]
    }

    /// grad N_i at point q.
    #[inline]
    pub fn dn(&self, q: usize, i: usize) -> [f64; 3] {
        self.grad[q * self.n_nodes + i]
    }

    /// Map to the physical cell with node coordinates `coords` in a space of
    /// dimension `space_dim`.
    pub fn reinit(&mut self, coords: &[[f64; 3]], space_dim: usize) -> Result<(), DegenerateCell> {
        let nn = self.n_nodes;
        let kdim = self.kind.dim();
        for q in 0..self.ref_weights.len() {
            let n = &self.ref_shape[q * nn..(q + 1) * nn];
            let dn = &self.ref_grad[q * nn..(q + 1) * nn];
            let mut x = [0.0; 3];
            // Columns of J are dx/dxi_k.
            let mut jac = Matrix3::<f64>::zeros();
            for i in 0..nn {
                for d in 0..3 {
                    x[d] += n[i] * coords[i][d];
                    for k in 0..kdim {
                        jac[(d, k)] += coords[i][d] * dn[i][k];
                    }
                }
            }
            self.x[q] = x;
            if kdim == space_dim {
                for k in kdim..3 {
                    jac[(k, k)] = 1.0;
                }
                let det = jac.determinant();
                if !(det > 0.0) {
                    return Err(DegenerateCell { jacobian: det });
                }
                let inv = jac.try_inverse().ok_or(DegenerateCell { jacobian: det })?;
                self.jxw[q] = self.ref_weights[q] * det;
                // grad N = J^-T grad_ref N.
                for i in 0..nn {
                    let r = dn[i];
                    let mut g = [0.0; 3];
                    for d in 0..3 {
                        g[d] = inv[(0, d)] * r[0] + inv[(1, d)] * r[1] + inv[(2, d)] * r[2];
                    }
                    self.grad[q * nn + i] = g;
                }
            } else {
                let (measure, normal) = surface_element(&jac, kdim, space_dim);
                if !(measure > 0.0) {
                    return Err(DegenerateCell { jacobian: measure });
                }
                self.jxw[q] = self.ref_weights[q] * measure;
                self.normal[q] = normal;
            }
        }
        Ok(())
    }
}

/// Surface measure and unit normal of a facet from the columns of its Jacobian.
fn surface_element(jac: &Matrix3<f64>, kdim: usize, space_dim: usize) -> (f64, [f64; 3]) {
    let t1 = [jac[(0, 0)], jac[(1, 0)], jac[(2, 0)]];
    match (kdim, space_dim) {
        (0, _) => (1.0, [0.0; 3]),
        (1, 2) => {
            let len = (t1[0] * t1[0] + t1[1] * t1[1]).sqrt();
            (len, [t1[1] / len, -t1[0] / len, 0.0])
        }
        (2, 3) => {
            let t2 = [jac[(0, 1)], jac[(1, 1)], jac[(2, 1)]];
            let c = [
                t1[1] * t2[2] - t1[2] * t2[1],
                t1[2] * t2[0] - t1[0] * t2[2],
                t1[0] * t2[1] - t1[1] * t2[0],
            ];
            let a = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
            (a, [c[0] / a, c[1] / a, c[2] / a])
        }
        _ => {
            let len = (t1[0] * t1[0] + t1[1] * t1[1] + t1[2] * t1[2]).sqrt();
            (len, [0.0; 3])
        }
    }
}

/// The smallest Jacobian determinant over the cell's reference nodes and
/// centroid: non-positive means inverted or degenerate.
pub fn min_jacobian_at_nodes(kind: CellKind, coords: &[[f64; 3]]) -> f64 {
    let refs = kind.reference_nodes();
    let centroid = refs.iter().fold([0.0; 3], |a, p| {
        let m = refs.len() as f64;
        [a[0] + p[0] / m, a[1] + p[1] / m, a[2] + p[2] / m]
    });
    let dim = kind.dim();
    let nn = kind.n_nodes();
    let (mut n, mut dn) = (vec![0.0; nn], vec![[0.0; 3]; nn]);
    let mut min = f64::INFINITY;
    for &xi in refs.iter().chain(std::iter::once(&centroid)) {
        shape(kind, xi, &mut n, &mut dn);
        let mut jac = Matrix3::<f64>::identity();
        for d in 0..dim {
            for k in 0..dim {
                jac[(d, k)] = (0..nn).map(|i| coords[i][d] * dn[i][k]).sum();
            }
        }
        min = min.min(jac.determinant());
    }
    min
}

/// Largest extent of the cell's bounding box (a length scale for tolerances).
pub fn cell_size(coords: &[[f64; 3]]) -> f64 {
    let mut h: f64 = 0.0;
    for d in 0..3 {
        let lo = coords.iter().map(|p| p[d]).fold(f64::INFINITY, f64::min);
        let hi = coords
            .iter()
            .map(|p| p[d])
            .fold(f64::NEG_INFINITY, f64::max);
        h = h.max(hi - lo);
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn affine_triangle_area_and_gradients() {
        let coords = [[1.0, 1.0, 0.0], [3.0, 1.0, 0.0], [1.0, 2.0, 0.0]];
        let mut cv = CellValues::with_degree(CellKind::Tri3, 2);
        cv.reinit(&coords, 2).unwrap();
        let area: f64 = cv.jxw.iter().sum();
        assert!((area - 1.0).abs() < 1e-14);
        // N1 = (x - 1) / 2 has gradient (1/2, 0).
        assert!((cv.dn(0, 1)[0] - 0.5).abs() < 1e-14);
        assert!(cv.dn(0, 1)[1].abs() < 1e-14);
    }

    #[test]
    fn inverted_quad_is_rejected() {
        let coords = [
            [0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [1.0, 1.0, 0.0],
            [1.0, 0.0, 0.0],
        ];
        let mut cv = CellValues::with_degree(CellKind::Quad4, 2);
        assert!(cv.reinit(&coords, 2).is_err());
        assert!(min_jacobian_at_nodes(CellKind::Quad4, &coords) < 0.0);
    }

    #[test]
    fn facet_measure_and_normal() {
        // Edge from (0,0) to (0,2): left boundary of a cell that lies at x > 0
        // when traversed downward; traversed upward the normal points to -x.
        let mut cv = CellValues::with_degree(CellKind::Line2, 1);
        cv.reinit(&[[0.0, 2.0, 0.0], [0.0, 0.0, 0.0]], 2).unwrap();
        assert!((cv.jxw.iter().sum::<f64>() - 2.0).abs() < 1e-14);
        assert!((cv.normal[0][0] + 1.0).abs() < 1e-14);
        let mut tri = CellValues::with_degree(CellKind::Tri3, 1);
        tri.reinit(&[[0.0, 0.0, 1.0], [2.0, 0.0, 1.0], [0.0, 2.0, 1.0]], 3)
            .unwrap();
        assert!((tri.jxw.iter().sum::<f64>() - 2.0).abs() < 1e-14);
        assert!((tri.normal[0][2] - 1.0).abs() < 1e-14);
    }
}
