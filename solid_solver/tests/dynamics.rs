//! Elastodynamics: the first axial natural frequency of a fixed-free bar,
//! and energy conservation of free vibration under Newmark (beta 1/4,
//! gamma 1/2, the trapezoidal rule, which conserves energy exactly for
//! linear systems).

mod common;
use common::*;
use tfsi_mesh::generate::{rectangle, Shape};
use tfsi_mesh::sparse::{csr_mul, ConstrainedSystem, DofPartition};
use tfsi_solid::ExternalLoads;

const LENGTH: f64 = 1.0;
const E: f64 = 1e9;
const RHO: f64 = 1000.0;

/// nu = 0 makes plane strain uniaxial, so the bar obeys E u'' = rho u''_tt:
/// f1 = sqrt(E / rho) / (4 L) for a fixed-free bar. Rollers on the long
/// sides suppress bending so the axial mode is the lowest.
fn bar_body(analysis: &str, dt: f64, initial: &str) -> String {
    format!(
        "[material]\ndensity = {RHO}\nyoungs_modulus = {E:e}\npoisson_ratio = 0.0\nthermal_conductivity = 1.0\nspecific_heat = 1.0\nreference_temperature = 300.0\n\
         [time]\nanalysis = \"{analysis}\"\ndt = {dt:e}\nend_time = 1.0\n{initial}\
         [[dirichlet]]\nboundary = \"left\"\nx = 0.0\ny = 0.0\n\
         [[dirichlet]]\nboundary = \"bottom\"\ny = 0.0\n[[dirichlet]]\nboundary = \"top\"\ny = 0.0\n"
    )
}

#[test]
fn first_axial_frequency_within_one_percent() {
    let mesh = rectangle([0.0, 0.0], [LENGTH, 0.05], 80, 2, Shape::Quad).unwrap();
    let s = solver(&bar_body("transient", 1e-5, ""), mesh.clone());
    let ops = s.operators();
    // Displacement dofs fixed by the rollers and the clamp.
    let mut fixed = Vec::new();
    for name in ["left", "bottom", "top"] {
        for p in mesh.boundary_nodes(name).unwrap() {
            fixed.push(p * 2 + 1);
            if name == "left" {
                fixed.push(p * 2);
            }
        }
    }
    let nd = 2 * mesh.n_points();
    let k = ConstrainedSystem::new(&ops.stiffness, DofPartition::new(nd, &fixed), true).unwrap();
    let zeros = vec![0.0; k.partition.fixed.len()];
    // Inverse iteration: x <- K^-1 M x converges to the lowest mode.
    let mut x: Vec<f64> = (0..nd)
        .map(|i| if i % 2 == 0 { 1.0 } else { 0.0 })
        .collect();
    let mut mx = vec![0.0; nd];
    let mut lambda = 0.0;
    for _ in 0..60 {
        csr_mul(&ops.mass, &x, &mut mx);
        let y = k.solve(&mx, &zeros);
        let mut ky = vec![0.0; nd];
        let mut my = vec![0.0; nd];
        csr_mul(&ops.stiffness, &y, &mut ky);
        csr_mul(&ops.mass, &y, &mut my);
        let num: f64 = y.iter().zip(&ky).map(|(a, b)| a * b).sum();
        let den: f64 = y.iter().zip(&my).map(|(a, b)| a * b).sum();
        lambda = num / den;
        let norm = den.sqrt();
        x = y.iter().map(|v| v / norm).collect();
    }
    let f_fe = lambda.sqrt() / (2.0 * std::f64::consts::PI);
    let f_exact = (E / RHO).sqrt() / (4.0 * LENGTH);
    let rel = (f_fe - f_exact).abs() / f_exact;
    eprintln!("axial bar: f1 = {f_fe:.4} Hz (FE), {f_exact:.4} Hz (exact), rel. error {rel:.2e}");
    assert!(rel < 0.01);
}

#[test]
fn newmark_free_vibration_conserves_energy() {
    let mesh = rectangle([0.0, 0.0], [LENGTH, 0.05], 20, 2, Shape::Quad).unwrap();
    let period = 4.0 * LENGTH / (E / RHO).sqrt();
    let dt = period / 40.0;
    let initial = "[initial]\ndisplacement = [\"1e-4 * sin(PI * x / 2)\", \"0\"]\n";
    let mut s = solver(&bar_body("transient", dt, initial), mesh);
    let e0 = s.kinetic_energy(s.state()) + s.strain_energy(s.state());
    assert!(e0 > 0.0);
    let mut max_kinetic: f64 = 0.0;
    for _ in 0..200 {
        s.solve_step(dt, &ExternalLoads::default()).unwrap();
        s.commit().unwrap();
        let st = s.state();
        let e = s.kinetic_energy(st) + s.strain_energy(st);
        max_kinetic = max_kinetic.max(s.kinetic_energy(st));
        assert!(
            (e - e0).abs() < 1e-10 * e0,
            "energy drift {:.3e}",
            (e - e0) / e0
        );
    }
    // It really vibrated: energy went through the kinetic form.
    assert!(max_kinetic > 0.9 * e0);
}
