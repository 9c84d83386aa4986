//! Thermo-elastic coupling against closed-form answers: free expansion,
//! a fully constrained block, transient conduction (erfc), and the sign and
//! size of thermo-elastic heating under adiabatic compression.

mod common;
use common::*;
use tfsi_mesh::generate::{rectangle, Shape};
use tfsi_solid::output::cell_stress;
use tfsi_solid::{ExternalLoads, HeatCapacity, SolidSolver};

const E: f64 = 70e9;
const NU: f64 = 0.3;
const ALPHA: f64 = 2.3e-5;
const DT: f64 = 50.0; // K above the reference temperature

fn uniform_temperature(names: &[&str], t: f64) -> String {
    names
        .iter()
        .map(|n| format!("[[dirichlet]]\nboundary = \"{n}\"\ntemperature = {t}\n"))
        .collect()
}

const STEADY: &str = "[time]\nanalysis = \"steady\"\ndt = 1.0\nend_time = 1.0\n";

#[test]
fn free_expansion_3d_is_stress_free_with_alpha_dt_strain() {
    for shape in [Shape::Tetrahedron, Shape::Hexahedron] {
        let mesh = cube(3, shape);
        // Symmetry rollers on three faces leave the block free to expand.
        let body = format!(
            "{}{STEADY}{}[[dirichlet]]\nboundary = \"left\"\nx = 0.0\n[[dirichlet]]\nboundary = \"front\"\ny = 0.0\n[[dirichlet]]\nboundary = \"bottom\"\nz = 0.0\n",
            material(E, NU, ALPHA),
            uniform_temperature(&BOUNDARIES_3D, 300.0 + DT)
        );
        let mut s = solver(&body, mesh.clone());
        let state = s
            .solve_step(1.0, &ExternalLoads::default())
            .unwrap()
            .clone();
        for (p, x) in mesh.points.iter().enumerate() {
            for a in 0..3 {
                let exact = ALPHA * DT * x[a];
                assert!(
                    (state.displacement[p * 3 + a] - exact).abs() < 1e-12,
                    "{shape:?}"
                );
            }
        }
        let beta_dt = s.coefficients().beta.abs() * DT;
        for v in cell_stress(&mesh, s.coefficients(), &state) {
            assert!(v.abs() < 1e-8 * beta_dt, "residual stress {v:e} Pa");
        }
    }
}

#[test]
fn free_expansion_plane_strain() {
    // eps_zz = 0 in plane strain, so in-plane strain is (1 + nu) alpha dT and
    // sigma_zz = -E alpha dT, while the in-plane stresses vanish.
    for shape in [Shape::Triangle, Shape::Quad] {
        let mesh = square(4, shape);
        let body = format!(
            "{}{STEADY}{}[[dirichlet]]\nboundary = \"left\"\nx = 0.0\n[[dirichlet]]\nboundary = \"bottom\"\ny = 0.0\n",
            material(E, NU, ALPHA),
            uniform_temperature(&BOUNDARIES_2D, 300.0 + DT)
        );
        let mut s = solver(&body, mesh.clone());
        let state = s
            .solve_step(1.0, &ExternalLoads::default())
            .unwrap()
            .clone();
        let strain = (1.0 + NU) * ALPHA * DT;
        for (p, x) in mesh.points.iter().enumerate() {
            for a in 0..2 {
                assert!((state.displacement[p * 2 + a] - strain * x[a]).abs() < 1e-12);
            }
        }
        let scale = E * ALPHA * DT;
        for c in cell_stress(&mesh, s.coefficients(), &state).chunks_exact(6) {
            assert!(
                c[0].abs() < 1e-8 * scale && c[1].abs() < 1e-8 * scale && c[3].abs() < 1e-8 * scale
            );
            assert!(
                (c[2] + scale).abs() < 1e-8 * scale,
                "sigma_zz {} vs {}",
                c[2],
                -scale
            );
        }
    }
}

#[test]
fn fully_constrained_block_carries_beta_dt() {
    for (mesh, names) in [
        (cube(2, Shape::Hexahedron), &BOUNDARIES_3D[..]),
        (cube(2, Shape::Tetrahedron), &BOUNDARIES_3D[..]),
        (square(3, Shape::Quad), &BOUNDARIES_2D[..]),
    ] {
        let dim = mesh.dim;
        let comps = ["x", "y", "z"];
        let mut body = format!(
            "{}{STEADY}{}",
            material(E, NU, ALPHA),
            uniform_temperature(names, 300.0 + DT)
        );
        for n in names {
            body += &format!("[[dirichlet]]\nboundary = \"{n}\"\n");
            for c in comps.iter().take(dim) {
                body += &format!("{c} = 0.0\n");
            }
        }
        let mut s = solver(&body, mesh.clone());
        let state = s
            .solve_step(1.0, &ExternalLoads::default())
            .unwrap()
            .clone();
        // beta = -(3 lambda + 2 mu) alpha = -E alpha / (1 - 2 nu)
        let beta = -E * ALPHA / (1.0 - 2.0 * NU);
        assert!((s.coefficients().beta - beta).abs() < 1e-9 * beta.abs());
        for c in cell_stress(&mesh, s.coefficients(), &state).chunks_exact(6) {
            for a in 0..3 {
                assert!((c[a] - beta * DT).abs() < 1e-9 * (beta * DT).abs());
            }
            for a in 3..6 {
                assert!(c[a].abs() < 1e-9 * (beta * DT).abs());
            }
        }
    }
}

/// Semi-infinite conduction: T(x, t) = T1 + (T0 - T1) erf(x / (2 sqrt(kappa t))).
fn erfc_error(nx: usize, steps: usize, heat_capacity: HeatCapacity) -> f64 {
    let (length, t_end) = (1.0, 0.01);
    let mesh = rectangle([0.0, 0.0], [length, 0.02], nx, 1, Shape::Quad).unwrap();
    // kappa = k / (rho c) = 1 m^2/s; no expansion, mechanics held fixed.
    let body = format!(
        "[material]\ndensity = 1.0\nyoungs_modulus = 1e6\npoisson_ratio = 0.25\nthermal_conductivity = 1.0\nspecific_heat = 1.0\nreference_temperature = 300.0\n\
         [time]\nanalysis = \"transient\"\ndt = {}\nend_time = {t_end}\n\
         [initial]\ntemperature = 300.0\n\
         [[dirichlet]]\nboundary = \"left\"\ntemperature = 400.0\nx = 0.0\ny = 0.0\n",
        t_end / steps as f64
    );
    let mut cfg = config(&body);
    cfg.heat_capacity = heat_capacity;
    let mut s = SolidSolver::new(cfg, mesh.clone()).unwrap();
    for _ in 0..steps {
        s.solve_step(t_end / steps as f64, &ExternalLoads::default())
            .unwrap();
        s.commit().unwrap();
    }
    let state = s.state();
    let mut worst: f64 = 0.0;
    for (p, x) in mesh.points.iter().enumerate() {
        let exact = 400.0 + (300.0 - 400.0) * libm::erf(x[0] / (2.0 * t_end.sqrt()));
        worst = worst.max((state.temperature[p] - exact).abs());
    }
    worst / 100.0
}

#[test]
fn transient_conduction_matches_erfc_and_converges() {
    // Both heat capacity forms: lumping changes the time-derivative term by
    // O(h^2), so the lumped form must converge to the same erfc profile.
    for heat_capacity in [HeatCapacity::Consistent, HeatCapacity::Lumped] {
        let coarse = erfc_error(100, 50, heat_capacity);
        let fine = erfc_error(200, 200, heat_capacity);
        eprintln!("erfc ({heat_capacity:?}): max error / dT = {coarse:.3e} (h = 1/100, 50 steps), {fine:.3e} (h = 1/200, 200 steps)");
        assert!(fine < 5e-3, "{heat_capacity:?}: fine error {fine:e}");
        // Implicit Euler is first order in time: quartering dt (and halving h)
        // should cut the error by well over half.
        assert!(
            fine < 0.5 * coarse,
            "{heat_capacity:?}: no convergence: {coarse:e} -> {fine:e}"
        );
    }
}

#[test]
fn adiabatic_compression_heats_by_t0_beta_dtr_over_rho_c() {
    // Uniform compression of an insulated block: rho c dT = T0 beta d(tr eps),
    // beta < 0 and d(tr eps) < 0, so the block warms.
    let strain = -1e-3;
    for (mesh, dim) in [(square(3, Shape::Quad), 2), (cube(2, Shape::Hexahedron), 3)] {
        let top = if dim == 2 { "y" } else { "z" };
        let mut body = format!(
            "{}[time]\nanalysis = \"quasi_static\"\ndt = 1.0\nend_time = 1.0\n\
             [[dirichlet]]\nboundary = \"bottom\"\n{top} = 0.0\n\
             [[dirichlet]]\nboundary = \"top\"\n{top} = {strain}\n\
             [[dirichlet]]\nboundary = \"left\"\nx = 0.0\n[[dirichlet]]\nboundary = \"right\"\nx = 0.0\n",
            material(E, NU, ALPHA)
        );
        if dim == 3 {
            body += "[[dirichlet]]\nboundary = \"front\"\ny = 0.0\n[[dirichlet]]\nboundary = \"back\"\ny = 0.0\n";
        }
        let mut s = solver(&body, mesh.clone());
        let state = s
            .solve_step(1.0, &ExternalLoads::default())
            .unwrap()
            .clone();
        let k = *s.coefficients();
        let rise = k.reference_temperature * k.beta * strain / k.heat_capacity;
        assert!(rise > 0.0);
        // The rise is a difference against 300 K: round-off of ~1e-12 T in the
        // solve shows at ~1e-9 of the rise, so 1e-8 is "exact" here.
        for &t in &state.temperature {
            assert!(
                (t - 300.0 - rise).abs() < 1e-8 * rise,
                "{}D: rise {} vs {rise}",
                dim,
                t - 300.0
            );
        }
    }
}
