//! Quadrature on the pieces of an intersection: a rule on the unit
//! triangle or tetrahedron mapped affinely onto each physical simplex.

use crate::cell::CellKind;
use crate::quadrature::Quadrature;

use super::{cross3, dot3, sub3};

/// A rule on the unit simplex (vertex 0 at the origin), exact for total
/// degree `degree`.
#[derive(Debug, Clone)]
pub struct SimplexRule {
    pub degree: usize,
    pub points: Vec<[f64; 3]>,
    pub weights: Vec<f64>,
}

impl SimplexRule {
    pub fn triangle(degree: usize) -> SimplexRule {
        Self::from(degree, Quadrature::for_kind(CellKind::Tri3, degree))
    }

    pub fn tetrahedron(degree: usize) -> SimplexRule {
        Self::from(degree, Quadrature::for_kind(CellKind::Tet4, degree))
    }

    fn from(degree: usize, q: Quadrature) -> SimplexRule {
        SimplexRule {
            degree,
            points: q.points,
            weights: q.weights,
        }
    }

    /// Call `f(x, weight)` at the mapped points of the triangle `t`; the
    /// weights sum to its area whatever its orientation.
    #[inline]
    pub fn on_triangle(&self, t: [[f64; 3]; 3], mut f: impl FnMut([f64; 3], f64)) {
        let (u, v) = (sub3(t[1], t[0]), sub3(t[2], t[0]));
        let c = cross3(u, v);
        let jac = dot3(c, c).sqrt();
        for (p, &w) in self.points.iter().zip(&self.weights) {
            let x = [0, 1, 2].map(|d| t[0][d] + p[0] * u[d] + p[1] * v[d]);
            f(x, w * jac);
        }
    }

    /// Call `f(x, weight)` at the mapped points of the tetrahedron `t`; the
    /// weights sum to its volume whatever its orientation.
    #[inline]
    pub fn on_tetrahedron(&self, t: [[f64; 3]; 4], mut f: impl FnMut([f64; 3], f64)) {
        let (u, v, w) = (sub3(t[1], t[0]), sub3(t[2], t[0]), sub3(t[3], t[0]));
        let jac = dot3(u, cross3(v, w)).abs();
        for (p, &wt) in self.points.iter().zip(&self.weights) {
            let x = [0, 1, 2].map(|d| t[0][d] + p[0] * u[d] + p[1] * v[d] + p[2] * w[d]);
            f(x, wt * jac);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mapped_rules_integrate_polynomials_on_physical_simplices() {
        // Integral of x^2 y over the triangle (0,0), (2,0), (0,1) (clockwise
        // input on purpose): by the simplex formula it is 2 * 2^2 * 1 * 2!1!/5! = 2/15.
        let rule = SimplexRule::triangle(3);
        let mut s = 0.0;
        rule.on_triangle([[0.0; 3], [0.0, 1.0, 0.0], [2.0, 0.0, 0.0]], |x, w| {
            s += w * x[0] * x[0] * x[1]
        });
        assert!((s - 2.0 / 15.0).abs() < 1e-14, "{s}");
        // Integral of x y z over the tet (0, 2e_x, e_y, e_z).
        let rule = SimplexRule::tetrahedron(3);
        let mut s = 0.0;
        rule.on_tetrahedron(
            [[0.0; 3], [2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            |x, w| s += w * x[0] * x[1] * x[2],
        );
        // X Y Z over the unit tet is 1/720; x = 2X gives a factor 2 (integrand) * 2 (volume).
        assert!((s - 4.0 / 720.0).abs() < 1e-15, "{s}");
    }
}
