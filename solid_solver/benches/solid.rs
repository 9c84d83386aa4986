//! Solid solver performance: assembly time per element, first step
//! (factorisation + solve) and a repeated step (triangular solves only) for
//! 2D and 3D meshes of growing size.
//!
//! cargo bench -p tfsi-solid --bench solid              (all sizes)
//! cargo bench -p tfsi-solid --bench solid -- quick     (small sizes only)
//! cargo bench -p tfsi-solid --bench solid -- 2d 577    (one mesh: 2d N or 3d N)
//! add `lu` to factorise the non-symmetric matrix by LU (the old path)

use std::time::Instant;

use tfsi_mesh::generate::{cuboid, rectangle, Shape};
use tfsi_mesh::Mesh;
use tfsi_solid::model::Operators;
use tfsi_solid::{ExternalLoads, SolidConfig, SolidSolver, StepFactorization};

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

fn measure(label: &str, mesh: Mesh, lu: bool) {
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
    if lu {
        solver.set_step_factorization(StepFactorization::Lu);
    }
    let t = Instant::now();
    drop(solver.step_matrix(1.0));
    let matrix = t.elapsed().as_secs_f64();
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
        "| {label} | {cells} | {dofs} | {:.3} | {:.2} | {:.3} | {:.3} | {:.3} | {:.0}x | {:?} |",
        assembly,
        1e6 * assembly / cells as f64,
        matrix,
        first,
        again,
        first / again,
        solver.factor_kind().expect("factorised"),
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "quick");
    let lu = args.iter().any(|a| a == "lu");
    let one = args.windows(2).find_map(|w| {
        let n = w[1].parse::<usize>().ok()?;
        (w[0] == "2d" || w[0] == "3d").then(|| (w[0].clone(), n))
    });
    println!(
        "| mesh | cells | dofs | assembly (s) | assembly per cell (us) | step matrix (s) \
         | first step (s) | repeated step (s) | first / repeated | factorisation |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let (sizes_2d, sizes_3d): (Vec<usize>, Vec<usize>) = match &one {
        Some((d, n)) if d == "2d" => (vec![*n], vec![]),
        Some((_, n)) => (vec![], vec![*n]),
        None if quick => (vec![57, 100], vec![13]),
        None => (vec![57, 100, 182, 300], vec![13, 20, 28]),
    };
    for n in sizes_2d {
        let m = rectangle([0.0, 0.0], [1.0, 1.0], n, n, Shape::Quad).unwrap();
        measure(&format!("2D Q1 {n}x{n}"), m, lu);
    }
    for n in sizes_3d {
        let m = cuboid([0.0; 3], [1.0; 3], [n; 3], Shape::Hexahedron).unwrap();
        measure(&format!("3D Q1 {n}^3"), m, lu);
    }
}
