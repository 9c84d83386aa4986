//! Solid solver performance: assembly time per element, first step
//! (factorisation + solve) and a repeated step (triangular solves only) for
//! 2D and 3D meshes of growing size.
//!
//! cargo bench -p tfsi-solid --bench solid            (all sizes)
//! cargo bench -p tfsi-solid --bench solid -- quick   (small sizes only)

use std::time::Instant;

use tfsi_mesh::generate::{cuboid, rectangle, Shape};
use tfsi_mesh::Mesh;
use tfsi_solid::model::Operators;
use tfsi_solid::{ExternalLoads, SolidConfig, SolidSolver};

const BODY: &str = r#"
[mesh]
generator = "rectangle"
lower = [0.0, 0.0]
upper = [1.0, 1.0]
cells = [1, 1]
shape = "quad"
[material]
density = 2700.0
youngs_modulus = 50e9
poisson_ratio = 0.25
thermal_conductivity = 3.0
specific_heat = 790.0
thermal_expansion = 8e-6
reference_temperature = 373.0
[time]
analysis = "transient"
dt = 1.0
end_time = 1.0
[[dirichlet]]
boundary = "bottom"
x = 0.0
y = 0.0
temperature = 323.0
"#;

fn measure(label: &str, mesh: Mesh) {
    let dim = mesh.dim;
    let mut body = BODY.to_string();
    if dim == 3 {
        body = body.replace("y = 0.0\n", "y = 0.0\nz = 0.0\n");
    }
    let cfg = SolidConfig::from_toml(&body).unwrap();
    let dofs = (dim + 1) * mesh.n_points();
    let cells = mesh.n_cells();
    let coefficients = tfsi_solid::model::Coefficients::from_material(&cfg.material);
    let t = Instant::now();
    let ops = Operators::assemble(&mesh, &coefficients);
    let assembly = t.elapsed().as_secs_f64();
    drop(ops);
    let mut solver = SolidSolver::new(cfg, mesh).unwrap();
    let loads = ExternalLoads::default();
    let t = Instant::now();
    solver.solve_step(1.0, &loads).unwrap();
    let first = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let repeats = 3;
    for _ in 0..repeats {
        solver.solve_step(1.0, &loads).unwrap();
    }
    let again = t.elapsed().as_secs_f64() / repeats as f64;
    println!(
        "| {label} | {cells} | {dofs} | {:.3} | {:.2} | {:.3} | {:.3} | {:.0}x |",
        assembly,
        1e6 * assembly / cells as f64,
        first,
        again,
        first / again
    );
}

fn main() {
    let quick = std::env::args().any(|a| a == "quick");
    println!("| mesh | cells | dofs | assembly (s) | assembly per cell (us) | first step (s) | repeated step (s) | ratio |");
    println!("|---|---|---|---|---|---|---|---|");
    let sizes_2d: &[usize] = if quick {
        &[57, 100]
    } else {
        &[57, 182, 300, 577]
    };
    for &n in sizes_2d {
        let m = rectangle([0.0, 0.0], [1.0, 1.0], n, n, Shape::Quad).unwrap();
        measure(&format!("2D Q1 {n}x{n}"), m);
    }
    let sizes_3d: &[usize] = if quick { &[13] } else { &[13, 20, 28] };
    for &n in sizes_3d {
        let m = cuboid([0.0; 3], [1.0; 3], [n; 3], Shape::Hexahedron).unwrap();
        measure(&format!("3D Q1 {n}^3"), m);
    }
}
