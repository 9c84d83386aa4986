//! Gauss quadrature of any order on lines, tensor cells (quads, hexes) and
//! simplices (triangles, tetrahedra).
//!
//! Tensor cells use Gauss-Legendre products. Simplices use small symmetric
//! rules for degrees 1 and 2 (the common case in assembly) and, for higher
//! degrees, Gauss-Legendre rules mapped by the Duffy (collapsed-coordinate)
//! transform, which are exact for any polynomial degree requested.

use crate::cell::CellKind;

/// Points (reference coordinates) and weights. Weights sum to the measure of
/// the reference cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Quadrature {
    pub points: Vec<[f64; 3]>,
    pub weights: Vec<f64>,
}

impl Quadrature {
    pub fn len(&self) -> usize {
        self.weights.len()
    }

    pub fn is_empty(&self) -> bool {
        self.weights.is_empty()
    }

    /// A rule exact for polynomials of total degree `degree` on the reference
    /// cell of `kind` (for tensor cells: degree in each variable).
    pub fn for_kind(kind: CellKind, degree: usize) -> Quadrature {
        match kind.linear() {
            CellKind::Point1 => Quadrature {
                points: vec![[0.0; 3]],
                weights: vec![1.0],
            },
            CellKind::Line2 => {
                let (x, w) = gauss_legendre(points_for_degree(degree));
                Quadrature {
                    points: x.iter().map(|&x| [x, 0.0, 0.0]).collect(),
                    weights: w,
                }
            }
            CellKind::Quad4 => tensor(points_for_degree(degree), 2),
            CellKind::Hex8 => tensor(points_for_degree(degree), 3),
            CellKind::Tri3 => triangle(degree),
            CellKind::Tet4 => tetrahedron(degree),
            _ => unreachable!("linear() returns a first-order kind"),
        }
    }
}

/// Number of Gauss points exact for degree `degree` in one variable.
fn points_for_degree(degree: usize) -> usize {
    degree / 2 + 1
}

/// Gauss-Legendre points and weights on [-1, 1] (Newton iteration on the
/// Legendre polynomial from the Chebyshev initial guesses).
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    assert!(n >= 1);
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    for i in 0..n.div_ceil(2) {
        let mut z = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        for _ in 0..100 {
            let (p, d) = legendre(n, z);
            let dz = p / d;
            z -= dz;
            if dz.abs() < 1e-16 {
                break;
            }
        }
        let (_, dp) = legendre(n, z);
        x[i] = -z;
        x[n - 1 - i] = z;
        w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
        w[n - 1 - i] = w[i];
    }
    (x, w)
}

/// Legendre polynomial P_n(z) and its derivative.
fn legendre(n: usize, z: f64) -> (f64, f64) {
    let (mut p0, mut p1) = (1.0, z);
    if n == 0 {
        return (1.0, 0.0);
    }
    for k in 2..=n {
        let k = k as f64;
        let p2 = ((2.0 * k - 1.0) * z * p1 - (k - 1.0) * p0) / k;
        p0 = p1;
        p1 = p2;
    }
    let dp = n as f64 * (z * p1 - p0) / (z * z - 1.0);
    (p1, dp)
}

fn tensor(n: usize, dim: usize) -> Quadrature {
    let (x, w) = gauss_legendre(n);
    let mut q = Quadrature {
        points: Vec::new(),
        weights: Vec::new(),
    };
    let nz = if dim == 3 { n } else { 1 };
    for k in 0..nz {
        for j in 0..n {
            for i in 0..n {
                let (zk, wk) = if dim == 3 { (x[k], w[k]) } else { (0.0, 1.0) };
                q.points.push([x[i], x[j], zk]);
                q.weights.push(w[i] * w[j] * wk);
            }
        }
    }
    q
}

/// Gauss-Legendre on [0, 1].
fn gauss_unit(n: usize) -> (Vec<f64>, Vec<f64>) {
    let (x, w) = gauss_legendre(n);
    (
        x.iter().map(|x| 0.5 * (x + 1.0)).collect(),
        w.iter().map(|w| 0.5 * w).collect(),
    )
}

fn triangle(degree: usize) -> Quadrature {
    match degree {
        0 | 1 => Quadrature {
            points: vec![[1.0 / 3.0, 1.0 / 3.0, 0.0]],
            weights: vec![0.5],
        },
        2 => Quadrature {
            points: vec![
                [1.0 / 6.0, 1.0 / 6.0, 0.0],
                [2.0 / 3.0, 1.0 / 6.0, 0.0],
                [1.0 / 6.0, 2.0 / 3.0, 0.0],
            ],
            weights: vec![1.0 / 6.0; 3],
        },
        _ => {
            // x = u, y = v (1 - u), dx dy = (1 - u) du dv: degree + 1 in u.
            let (u, wu) = gauss_unit(points_for_degree(degree + 1));
            let (v, wv) = gauss_unit(points_for_degree(degree));
            let mut q = Quadrature {
                points: Vec::new(),
                weights: Vec::new(),
            };
            for (a, &ua) in u.iter().enumerate() {
                for (b, &vb) in v.iter().enumerate() {
                    q.points.push([ua, vb * (1.0 - ua), 0.0]);
                    q.weights.push(wu[a] * wv[b] * (1.0 - ua));
                }
            }
            q
        }
    }
}

fn tetrahedron(degree: usize) -> Quadrature {
    match degree {
        0 | 1 => Quadrature {
            points: vec![[0.25; 3]],
            weights: vec![1.0 / 6.0],
        },
        2 => {
            let (a, b) = (0.138_196_601_125_010_5, 0.585_410_196_624_968_5);
            Quadrature {
                points: vec![[a, a, a], [b, a, a], [a, b, a], [a, a, b]],
                weights: vec![1.0 / 24.0; 4],
            }
        }
        _ => {
            // x = u, y = v (1 - u), z = w (1 - u)(1 - v); J = (1-u)^2 (1-v).
            let (u, wu) = gauss_unit(points_for_degree(degree + 2));
            let (v, wv) = gauss_unit(points_for_degree(degree + 1));
            let (w, ww) = gauss_unit(points_for_degree(degree));
            let mut q = Quadrature {
                points: Vec::new(),
                weights: Vec::new(),
            };
            for (a, &ua) in u.iter().enumerate() {
                for (b, &vb) in v.iter().enumerate() {
                    for (c, &wc) in w.iter().enumerate() {
                        q.points
                            .push([ua, vb * (1.0 - ua), wc * (1.0 - ua) * (1.0 - vb)]);
                        q.weights
                            .push(wu[a] * wv[b] * ww[c] * (1.0 - ua).powi(2) * (1.0 - vb));
                    }
                }
            }
            q
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn factorial(n: u32) -> f64 {
        (1..=n).map(f64::from).product()
    }

    /// Exact integral of x^a y^b z^c over the unit simplex of dimension dim:
    /// a! b! c! / (a + b + c + dim)!.
    fn simplex_monomial(a: u32, b: u32, c: u32, dim: u32) -> f64 {
        factorial(a) * factorial(b) * factorial(c) / factorial(a + b + c + dim)
    }

    #[test]
    fn gauss_legendre_integrates_monomials_exactly() {
        for n in 1..12 {
            let (x, w) = gauss_legendre(n);
            for p in 0..(2 * n) {
                let s: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(p as i32)).sum();
                let exact = if p % 2 == 0 {
                    2.0 / (p as f64 + 1.0)
                } else {
                    0.0
                };
                assert!((s - exact).abs() < 1e-13, "n={n} p={p}: {s} vs {exact}");
            }
        }
    }

    #[test]
    fn triangle_rules_exact_to_their_degree() {
        for degree in 0..12u32 {
            let q = Quadrature::for_kind(CellKind::Tri3, degree as usize);
            for a in 0..=degree {
                for b in 0..=(degree - a) {
                    let s: f64 = q
                        .points
                        .iter()
                        .zip(&q.weights)
                        .map(|(p, w)| w * p[0].powi(a as i32) * p[1].powi(b as i32))
                        .sum();
                    let exact = simplex_monomial(a, b, 0, 2);
                    assert!((s - exact).abs() < 1e-14, "deg {degree} x^{a} y^{b}");
                }
            }
        }
    }

    #[test]
    fn tetrahedron_rules_exact_to_their_degree() {
        for degree in 0..9u32 {
            let q = Quadrature::for_kind(CellKind::Tet4, degree as usize);
            for a in 0..=degree {
                for b in 0..=(degree - a) {
                    for c in 0..=(degree - a - b) {
                        let s: f64 = q
                            .points
                            .iter()
                            .zip(&q.weights)
                            .map(|(p, w)| {
                                w * p[0].powi(a as i32) * p[1].powi(b as i32) * p[2].powi(c as i32)
                            })
                            .sum();
                        let exact = simplex_monomial(a, b, c, 3);
                        assert!((s - exact).abs() < 1e-14, "deg {degree} {a}{b}{c}");
                    }
                }
            }
        }
    }

    #[test]
    fn tensor_rules_exact_to_their_degree() {
        for degree in 0..10 {
            let q = Quadrature::for_kind(CellKind::Hex8, degree);
            let s: f64 = q
                .points
                .iter()
                .zip(&q.weights)
                .map(|(p, w)| {
                    w * (p[0] + 1.0).powi(degree as i32) * (p[2] + 1.0).powi(degree as i32)
                })
                .sum();
            let one_d = 2f64.powi(degree as i32 + 1) / (degree as f64 + 1.0);
            assert!(
                (s - one_d * one_d * 2.0).abs() < 1e-10 * s.abs(),
                "degree {degree}"
            );
        }
    }
}
