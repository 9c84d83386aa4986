//! What the coupling relies on: nodal external loads act as forces and heat
//! rates, a step can be solved again from the checkpoint, and repeating it
//! reuses the factorisation.

mod common;
use common::*;
use tfsi_mesh::generate::{rectangle, Shape};
use tfsi_solid::ExternalLoads;

/// A bar clamped on the left, nu = 0 (uniaxial), T fixed on the left.
fn bar(analysis: &str) -> (tfsi_solid::SolidSolver, tfsi_mesh::Mesh) {
    let mesh = rectangle([0.0, 0.0], [2.0, 0.1], 20, 2, Shape::Quad).unwrap();
    let body = format!(
        "[material]\ndensity = 1000.0\nyoungs_modulus = 1e9\npoisson_ratio = 0.0\nthermal_conductivity = 50.0\nspecific_heat = 500.0\nreference_temperature = 300.0\n\
         [time]\nanalysis = \"{analysis}\"\ndt = 0.01\nend_time = 1.0\n\
         [[dirichlet]]\nboundary = \"left\"\nx = 0.0\ny = 0.0\ntemperature = 300.0\n"
    );
    (solver(&body, mesh.clone()), mesh)
}

/// Totals spread over the right end as a uniform traction would be (each
/// edge gives half its share to each of its two nodes).
fn end_loads(mesh: &tfsi_mesh::Mesh, force: f64, heat: f64) -> ExternalLoads {
    let edges = mesh.boundary_facets("right").unwrap();
    let mut loads = ExternalLoads {
        force: vec![0.0; 2 * mesh.n_points()],
        heat: vec![0.0; mesh.n_points()],
    };
    let share = 0.5 / edges.len() as f64;
    for (_, nodes) in edges {
        for &p in nodes {
            loads.force[2 * p] += force * share;
            loads.heat[p] += heat * share;
        }
    }
    loads
}

#[test]
fn nodal_force_and_heat_rate_give_the_bar_solutions() {
    let (mut s, mesh) = bar("steady");
    // Total end force F (N per m thickness) and heat rate Q (W per m):
    // u(L) = F L / (E h), T(L) = T0 + Q L / (k h).
    let (force, heat) = (1e5, 40.0);
    let state = s.solve_step(1.0, &end_loads(&mesh, force, heat)).unwrap();
    for &p in &mesh.boundary_nodes("right").unwrap() {
        let u = state.displacement[2 * p];
        let t = state.temperature[p];
        assert!(
            (u - force * 2.0 / (1e9 * 0.1)).abs() < 1e-9 * u.abs(),
            "u(L) = {u}"
        );
        assert!(
            (t - 300.0 - heat * 2.0 / (50.0 * 0.1)).abs() < 1e-9,
            "T(L) = {t}"
        );
    }
}

#[test]
fn repeated_step_is_bitwise_identical_and_restore_works() {
    let (mut s, mesh) = bar("transient");
    let loads = end_loads(&mesh, 1e4, 10.0);
    s.solve_step(0.01, &loads).unwrap();
    s.commit().unwrap();
    let checkpoint = s.checkpoint();
    let first = s.solve_step(0.01, &loads).unwrap().clone();
    // A different load changes the trial solution ...
    let other = s
        .solve_step(0.01, &end_loads(&mesh, -3e4, 0.0))
        .unwrap()
        .clone();
    assert_ne!(first.displacement, other.displacement);
    // ... and the original load gives back the same bits: the step starts
    // from the committed state each time.
    let again = s.solve_step(0.01, &loads).unwrap().clone();
    assert_eq!(first, again);
    assert_eq!(s.state(), &checkpoint);
    assert_eq!(
        s.factorizations(),
        1,
        "repeating a step must reuse the factorisation"
    );
    s.commit().unwrap();
    assert_eq!(s.state().step, 2);
    s.restore(checkpoint.clone());
    assert_eq!(s.state(), &checkpoint);
    assert!(s.commit().is_err(), "nothing to commit after a restore");
}

#[test]
fn wrongly_sized_loads_are_rejected() {
    let (mut s, _) = bar("steady");
    let bad = ExternalLoads {
        force: vec![0.0; 3],
        heat: Vec::new(),
    };
    let err = s.solve_step(1.0, &bad).unwrap_err().to_string();
    assert!(err.contains("external force has 3 entries"), "{err}");
}

#[test]
fn overlap_correction_subtracts_fluid_properties() {
    let mesh = rectangle([0.0, 0.0], [1.0, 1.0], 2, 2, Shape::Quad).unwrap();
    let body = |extra: &str| {
        format!(
            "{}[time]\nanalysis = \"transient\"\ndt = 0.1\nend_time = 1.0\n\
             [overlap]\nfluid_density = 1000.0\nfluid_specific_heat = 1000.0\nfluid_conductivity = 0.6\n{extra}",
            material(1e9, 0.3, 1e-5)
        )
    };
    let s = solver(&body(""), mesh.clone());
    let k = s.coefficients();
    assert_eq!(k.inertial_density, 2700.0 - 1000.0);
    assert_eq!(k.conductivity, 200.0 - 0.6);
    assert_eq!(
        k.heat_capacity,
        2700.0 * 900.0,
        "heat capacity is kept unless asked"
    );
    let s = solver(&body("subtract_heat_capacity = true\n"), mesh.clone());
    assert_eq!(
        s.coefficients().heat_capacity,
        2700.0 * 900.0 - 1000.0 * 1000.0
    );
    // Water stores more heat per volume than this solid: refused, not run.
    let water = body("subtract_heat_capacity = true\n").replace(
        "fluid_specific_heat = 1000.0",
        "fluid_specific_heat = 4200.0",
    );
    let err = tfsi_solid::SolidSolver::new(config(&water), mesh)
        .err()
        .expect("must fail")
        .to_string();
    assert!(err.contains("non-positive solid coefficient"), "{err}");
}
