//! The symmetric quasi-definite step: the scaled step matrix is symmetric,
//! LDLᵀ is what factorises it, and its step equals the LU step of the
//! non-symmetric matrix to round-off, in every analysis; and the single-pass
//! operators satisfy the identities that hold whatever the mesh.

mod common;
use common::*;
use tfsi_mesh::generate::Shape;
use tfsi_mesh::sparse::{csr_mul, Csr, FactorKind};
use tfsi_solid::{ExternalLoads, HeatCapacity, SolidSolver, StepFactorization};

/// A strongly coupled block (large expansion, so the thermo-elastic terms
/// matter), clamped and held at T0 below, heated and pushed on the right,
/// with a body force: every block of the step matrix is active.
fn coupled(analysis: &str, mesh: tfsi_mesh::Mesh) -> SolidSolver {
    coupled_with(analysis, mesh, HeatCapacity::Consistent)
}

fn coupled_with(analysis: &str, mesh: tfsi_mesh::Mesh, heat_capacity: HeatCapacity) -> SolidSolver {
    let dim = mesh.dim;
    let zero_z = if dim == 3 { "z = 0.0\n" } else { "" };
    let traction = if dim == 3 {
        "[1e6, -2e5, 3e5]"
    } else {
        "[1e6, -2e5]"
    };
    let gravity = if dim == 3 {
        "[0.0, -9.81, 1.0]"
    } else {
        "[0.0, -9.81]"
    };
    let body = format!(
        "[material]\ndensity = 2700.0\nyoungs_modulus = 7e10\npoisson_ratio = 0.3\n\
         thermal_conductivity = 200.0\nspecific_heat = 900.0\nthermal_expansion = 5e-4\n\
         reference_temperature = 300.0\n\
         [time]\nanalysis = \"{analysis}\"\ndt = 1e-3\nend_time = 1.0\n\
         [body_force]\nvalue = {gravity}\n\
         [[dirichlet]]\nboundary = \"bottom\"\nx = 0.0\ny = 0.0\n{zero_z}temperature = \"300 + 5 * x\"\n\
         [[traction]]\nboundary = \"right\"\nvalue = {traction}\n\
         [[heat_flux]]\nboundary = \"right\"\nvalue = 1e5\n\
         [initial]\ntemperature = \"300 + 20 * y\"\n"
    );
    let mut cfg = config(&body);
    cfg.heat_capacity = heat_capacity;
    SolidSolver::new(cfg, mesh).unwrap()
}

fn loads(mesh: &tfsi_mesh::Mesh) -> ExternalLoads {
    let mut rng = Lcg::new(7);
    ExternalLoads {
        force: (0..mesh.dim * mesh.n_points())
            .map(|_| 1e3 * rng.next())
            .collect(),
        heat: (0..mesh.n_points()).map(|_| 10.0 * rng.next()).collect(),
    }
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

/// Three steps each way; the two factorisations must agree to round-off.
fn compare(analysis: &str, mesh: tfsi_mesh::Mesh) {
    compare_with(analysis, mesh, HeatCapacity::Consistent)
}

fn compare_with(analysis: &str, mesh: tfsi_mesh::Mesh, heat_capacity: HeatCapacity) {
    let ext = loads(&mesh);
    let mut sym = coupled_with(analysis, mesh.clone(), heat_capacity);
    let mut lu = coupled_with(analysis, mesh, heat_capacity);
    lu.set_step_factorization(StepFactorization::Lu);
    for step in 0..3 {
        let a = sym.solve_step(1e-3, &ext).unwrap().clone();
        let b = lu.solve_step(1e-3, &ext).unwrap().clone();
        let expected = if analysis == "steady" {
            FactorKind::Cholesky
        } else {
            FactorKind::Ldlt
        };
        assert_eq!(sym.factor_kind(), Some(expected));
        assert_eq!(lu.factor_kind(), Some(FactorKind::Lu));
        let dd = max_diff(&a.displacement, &b.displacement) / max_abs(&b.displacement);
        let dt = max_diff(&a.temperature, &b.temperature) / max_abs(&b.temperature);
        // The solutions must also move: a test of two zero fields is no test.
        assert!(
            max_abs(&b.displacement) > 1e-9,
            "{analysis}: no displacement"
        );
        let t_spread = b
            .temperature
            .iter()
            .fold(0.0f64, |m, t| m.max((t - 300.0).abs()));
        assert!(t_spread > 1e-3, "{analysis}: no temperature change");
        assert!(
            dd < 1e-10 && dt < 1e-12,
            "{analysis} step {step}: LDLT vs LU differ by {dd:e} (d, relative) and {dt:e} (T)"
        );
        sym.commit().unwrap();
        lu.commit().unwrap();
    }
}

#[test]
fn ldlt_step_equals_lu_step_transient_2d() {
    compare("transient", square(6, Shape::Quad));
}

#[test]
fn ldlt_step_equals_lu_step_quasi_static_2d_triangles() {
    let mut m = square(6, Shape::Triangle);
    perturb(&mut m, 1.0 / 6.0, 0.2, 3);
    compare("quasi_static", m);
}

#[test]
fn ldlt_step_equals_lu_step_with_lumped_heat_capacity() {
    // The lumped heat block is diagonal but still negative definite after
    // scaling: the quasi-definite LDLᵀ step must hold for it too.
    compare_with("transient", square(6, Shape::Quad), HeatCapacity::Lumped);
    let mut m = square(6, Shape::Triangle);
    perturb(&mut m, 1.0 / 6.0, 0.2, 5);
    compare_with("quasi_static", m, HeatCapacity::Lumped);
}

#[test]
fn cholesky_back_substitution_equals_lu_steady_2d() {
    compare("steady", square(6, Shape::Quad));
}

#[test]
fn ldlt_step_equals_lu_step_transient_3d() {
    compare("transient", cube(3, Shape::Hexahedron));
}

fn dense(a: &Csr) -> Vec<Vec<f64>> {
    let a = a.as_ref();
    let (ptr, idx, val) = (a.symbolic().row_ptr(), a.symbolic().col_idx(), a.val());
    let mut d = vec![vec![0.0; a.ncols()]; a.nrows()];
    for r in 0..a.nrows() {
        for k in ptr[r]..ptr[r + 1] {
            d[r][idx[k]] += val[k];
        }
    }
    d
}

#[test]
fn scaled_step_matrix_is_symmetric_with_definite_blocks() {
    for analysis in ["transient", "quasi_static"] {
        let mut mesh = square(4, Shape::Quad);
        perturb(&mut mesh, 0.25, 0.2, 11);
        let s = coupled(analysis, mesh.clone());
        let (a, scale) = s.step_matrix(1e-3);
        // -1/(T0 c_v): c_v = gamma/(beta dt) = 2/dt transient, 1/dt quasi-static.
        let c_v = if analysis == "transient" { 2e3 } else { 1e3 };
        assert!((scale + 1.0 / (300.0 * c_v)).abs() < 1e-15 * scale.abs());
        let d = dense(&a);
        let n = d.len();
        let nd = 2 * mesh.n_points();
        for i in 0..n {
            for j in 0..n {
                assert_eq!(d[i][j], d[j][i], "{analysis}: entry ({i}, {j})");
            }
        }
        // The coupling block is not empty and the diagonal has the
        // quasi-definite signs: + for displacement, - for temperature.
        assert!((0..nd).any(|i| (nd..n).any(|j| d[i][j] != 0.0)));
        assert!((0..nd).all(|i| d[i][i] > 0.0));
        assert!((nd..n).all(|i| d[i][i] < 0.0));
    }
}

#[test]
fn operators_satisfy_exact_identities() {
    // Perturbed 2D quads and 3D tets: total mass, rigid translations and
    // constants in the kernels, exact symmetry, and the thermal-stress
    // coupling of a uniform temperature is the boundary integral of beta n.
    for mesh in [
        {
            let mut m = square(5, Shape::Quad);
            perturb(&mut m, 0.2, 0.2, 5);
            m
        },
        {
            let mut m = cube(3, Shape::Tetrahedron);
            perturb(&mut m, 1.0 / 3.0, 0.15, 9);
            m
        },
    ] {
        let dim = mesh.dim;
        let n = mesh.n_points();
        let s = coupled("transient", mesh.clone());
        let ops = s.operators();
        let k = s.coefficients();
        let mut ones_d = vec![0.0; dim * n];
        for p in 0..n {
            ones_d[p * dim] = 1.0;
        }
        let mut y = vec![0.0; dim * n];
        csr_mul(&ops.mass, &ones_d, &mut y);
        let total: f64 = y.iter().sum();
        assert!((total - k.inertial_density).abs() < 1e-10 * k.inertial_density);
        csr_mul(&ops.stiffness, &ones_d, &mut y);
        assert!(
            max_abs(&y) < 1e-12 * k.mu,
            "K does not annihilate a translation"
        );
        let ones = vec![1.0; n];
        let mut z = vec![0.0; n];
        csr_mul(&ops.heat_capacity, &ones, &mut z);
        let cap: f64 = z.iter().sum();
        assert!((cap - k.heat_capacity).abs() < 1e-10 * k.heat_capacity);
        csr_mul(&ops.conduction, &ones, &mut z);
        assert!(max_abs(&z) < 1e-12 * k.conductivity);
        // G 1 = ∫ beta div(N_i e_a) = ∫_Γ beta N_i n_a: summed over nodes of
        // the unit box it is zero in each component (opposite faces cancel).
        csr_mul(&ops.thermal_stress, &ones, &mut y);
        for a in 0..dim {
            let sum: f64 = (0..n).map(|p| y[p * dim + a]).sum();
            assert!(sum.abs() < 1e-10 * k.beta.abs());
        }
        // On the right face (x = 1) the nodal values add up to beta * area.
        let right: f64 = mesh
            .boundary_nodes("right")
            .unwrap()
            .iter()
            .map(|&p| y[p * dim])
            .sum();
        assert!(
            (right - k.beta).abs() < 1e-10 * k.beta.abs(),
            "{right} vs {}",
            k.beta
        );
        for m in [
            &ops.mass,
            &ops.stiffness,
            &ops.heat_capacity,
            &ops.conduction,
        ] {
            let d = dense(m);
            for i in 0..d.len() {
                for j in 0..i {
                    assert_eq!(d[i][j], d[j][i]);
                }
            }
        }
    }
}
