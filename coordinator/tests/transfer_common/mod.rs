//! Mesh builders and exact integrals shared by the transfer tests.
#![allow(dead_code)]

use tfsi_mesh::fe::CellValues;
use tfsi_mesh::generate::{cuboid, rectangle, Shape};
use tfsi_mesh::{CellBlock, CellKind, Mesh};

/// SplitMix64: a fixed-seed generator for reproducible perturbations.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }
    pub fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [-1, 1].
    pub fn symmetric(&mut self) -> f64 {
        2.0 * self.uniform() - 1.0
    }
}

/// Move every node not on the bounding box by up to `fraction * h` per axis.
pub fn perturb(mesh: &mut Mesh, h: f64, fraction: f64, seed: u64) {
    let (lo, hi) = mesh.bounding_box();
    let mut rng = Rng::new(seed);
    let tol = 1e-12 * h;
    for p in &mut mesh.points {
        let on_boundary =
            (0..mesh.dim).any(|d| (p[d] - lo[d]).abs() < tol || (p[d] - hi[d]).abs() < tol);
        let shift: Vec<f64> = (0..mesh.dim)
            .map(|_| rng.symmetric() * fraction * h)
            .collect();
        if !on_boundary {
            for d in 0..mesh.dim {
                p[d] += shift[d];
            }
        }
    }
}

/// Rotate about `center` by `angle` in the x-y plane.
pub fn rotate(mesh: &mut Mesh, angle: f64, center: [f64; 2]) {
    let (s, c) = angle.sin_cos();
    for p in &mut mesh.points {
        let (x, y) = (p[0] - center[0], p[1] - center[1]);
        p[0] = center[0] + c * x - s * y;
        p[1] = center[1] + s * x + c * y;
    }
}

/// Rotate about the axis (1,1,1)/sqrt 3 through `center` by `angle`.
pub fn rotate3(mesh: &mut Mesh, angle: f64, center: [f64; 3]) {
    let k = [1.0 / 3f64.sqrt(); 3];
    let (s, c) = angle.sin_cos();
    for p in &mut mesh.points {
        let v = [p[0] - center[0], p[1] - center[1], p[2] - center[2]];
        let kv = k[0] * v[0] + k[1] * v[1] + k[2] * v[2];
        let kxv = [
            k[1] * v[2] - k[2] * v[1],
            k[2] * v[0] - k[0] * v[2],
            k[0] * v[1] - k[1] * v[0],
        ];
        for d in 0..3 {
            p[d] = center[d] + v[d] * c + kxv[d] * s + k[d] * kv * (1.0 - c);
        }
    }
}

/// A rectangle of quads where every other cell is split into two triangles.
pub fn mixed_rectangle(lower: [f64; 2], upper: [f64; 2], nx: usize, ny: usize) -> Mesh {
    let quads = rectangle(lower, upper, nx, ny, Shape::Quad).unwrap();
    let mut tri = CellBlock::new(CellKind::Tri3);
    let mut quad = CellBlock::new(CellKind::Quad4);
    for (c, n) in quads.cells[0].connectivity.chunks_exact(4).enumerate() {
        let (i, j) = (c % nx, c / nx);
        if (i + j) % 2 == 0 {
            tri.push(&[n[0], n[1], n[2]], 1);
            tri.push(&[n[0], n[2], n[3]], 1);
        } else {
            quad.push(n, 1);
        }
    }
    Mesh {
        cells: vec![tri, quad],
        ..quads
    }
}

/// A disk of radius `r` about `center`: a quad grid on [-1, 1]^2 mapped by
/// the elliptic square-to-disk map (straight-sided cells inscribed in it).
pub fn disk(center: [f64; 2], r: f64, n: usize) -> Mesh {
    let mut m = rectangle([-1.0, -1.0], [1.0, 1.0], n, n, Shape::Quad).unwrap();
    for p in &mut m.points {
        let (x, y) = (p[0], p[1]);
        p[0] = center[0] + r * x * (1.0 - 0.5 * y * y).sqrt();
        p[1] = center[1] + r * y * (1.0 - 0.5 * x * x).sqrt();
    }
    m
}

/// Area (2D) or volume (3D) of a mesh by its own finite-element map.
pub fn measure(mesh: &Mesh) -> f64 {
    let mut total = 0.0;
    let mut coords = Vec::new();
    for (_, kind, nodes, _) in mesh.iter_cells() {
        mesh.gather(nodes, &mut coords);
        let mut cv = CellValues::with_degree(kind, 4);
        cv.reinit(&coords, mesh.dim).unwrap();
        total += cv.jxw.iter().sum::<f64>();
    }
    total
}

/// L2 norm over the mesh of (sum_i u_i N_i - exact) with nodal values `u`.
pub fn l2_error_nodal(mesh: &Mesh, u: &[f64], exact: impl Fn([f64; 3]) -> f64) -> f64 {
    let mut e2 = 0.0;
    let mut coords = Vec::new();
    for (_, kind, nodes, _) in mesh.iter_cells() {
        mesh.gather(nodes, &mut coords);
        let mut cv = CellValues::with_degree(kind, 8);
        cv.reinit(&coords, mesh.dim).unwrap();
        for q in 0..cv.n_points() {
            let uh: f64 = (0..nodes.len()).map(|i| cv.n(q, i) * u[nodes[i]]).sum();
            e2 += cv.jxw[q] * (uh - exact(cv.x[q])).powi(2);
        }
    }
    e2.sqrt()
}

/// L2 norm over the mesh of (u_c - exact) with one value per cell.
pub fn l2_error_cells(mesh: &Mesh, u: &[f64], exact: impl Fn([f64; 3]) -> f64) -> f64 {
    let mut e2 = 0.0;
    let mut coords = Vec::new();
    for (c, kind, nodes, _) in mesh.iter_cells() {
        mesh.gather(nodes, &mut coords);
        let mut cv = CellValues::with_degree(kind, 8);
        cv.reinit(&coords, mesh.dim).unwrap();
        for q in 0..cv.n_points() {
            e2 += cv.jxw[q] * (u[c] - exact(cv.x[q])).powi(2);
        }
    }
    e2.sqrt()
}

pub fn unit_square(n: usize, shape: Shape) -> Mesh {
    rectangle([0.0, 0.0], [1.0, 1.0], n, n, shape).unwrap()
}

pub fn unit_cube(n: usize, shape: Shape) -> Mesh {
    cuboid([0.0; 3], [1.0; 3], [n, n, n], shape).unwrap()
}

/// Nodal values of f at the mesh points.
pub fn nodal(mesh: &Mesh, f: impl Fn([f64; 3]) -> f64) -> Vec<f64> {
    mesh.points.iter().map(|&p| f(p)).collect()
}

pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}
