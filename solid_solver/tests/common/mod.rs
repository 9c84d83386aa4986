//! Shared helpers for the solid tests: configs from TOML snippets and
//! perturbed structured meshes.
#![allow(dead_code)]

use tfsi_mesh::generate::{cuboid, rectangle, Shape};
use tfsi_mesh::Mesh;
use tfsi_solid::{SolidConfig, SolidSolver};

/// A config from a TOML body; a placeholder mesh spec is added because the
/// tests hand their own mesh to the solver.
pub fn config(body: &str) -> SolidConfig {
    let text = format!(
        "[mesh]\ngenerator = \"rectangle\"\nlower = [0.0, 0.0]\nupper = [1.0, 1.0]\ncells = [1, 1]\nshape = \"quad\"\n{body}"
    );
    SolidConfig::from_toml(&text).unwrap_or_else(|e| panic!("bad test config: {e}\n{text}"))
}

pub fn solver(body: &str, mesh: Mesh) -> SolidSolver {
    SolidSolver::new(config(body), mesh).unwrap()
}

/// Deterministic pseudo-random numbers in [-1, 1) (no dependency needed).
pub struct Lcg(u64);
impl Lcg {
    pub fn new(seed: u64) -> Self {
        Lcg(seed)
    }
    pub fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

/// Move every node not on the boundary of the box by up to `fraction` of
/// the cell size `h` in each direction.
pub fn perturb(mesh: &mut Mesh, h: f64, fraction: f64, seed: u64) {
    let (lo, hi) = mesh.bounding_box();
    let mut rng = Lcg::new(seed);
    let dim = mesh.dim;
    for p in &mut mesh.points {
        let on_boundary =
            (0..dim).any(|d| (p[d] - lo[d]).abs() < 1e-12 || (p[d] - hi[d]).abs() < 1e-12);
        if !on_boundary {
            for d in 0..dim {
                p[d] += fraction * h * rng.next();
            }
        }
    }
    mesh.validate().unwrap();
}

pub fn square(n: usize, shape: Shape) -> Mesh {
    rectangle([0.0, 0.0], [1.0, 1.0], n, n, shape).unwrap()
}

pub fn cube(n: usize, shape: Shape) -> Mesh {
    cuboid([0.0; 3], [1.0; 3], [n; 3], shape).unwrap()
}

pub const BOUNDARIES_2D: [&str; 4] = ["left", "right", "bottom", "top"];
pub const BOUNDARIES_3D: [&str; 6] = ["left", "right", "front", "back", "bottom", "top"];

/// A material block; `alpha` is the thermal expansion coefficient.
pub fn material(e: f64, nu: f64, alpha: f64) -> String {
    format!(
        "[material]\ndensity = 2700.0\nyoungs_modulus = {e:e}\npoisson_ratio = {nu}\nthermal_conductivity = 200.0\nspecific_heat = 900.0\nthermal_expansion = {alpha:e}\nreference_temperature = 300.0\n"
    )
}
