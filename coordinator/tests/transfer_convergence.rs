//! L2 error of transferring u = sin(πx) sin(πy) from a rotated, perturbed
//! solid mesh onto a non-matching fluid mesh that it covers, under
//! refinement of both (fixed ratio of mesh sizes). The theoretical rates:
//! consistent L2 projection P1 -> P1 is O(h²); cell averages (P0) O(h);
//! Q2 from P2 O(h³). Run with --nocapture to see the measured table.

mod transfer_common;

use std::f64::consts::PI;

use tfsi_coordinator::transfer::{FluidDomain, FluidSpace, ForwardMode, Transfer, TransferOptions};
use tfsi_mesh::generate::{rectangle, Shape};
use tfsi_mesh::Mesh;
use transfer_common::*;

fn exact(p: [f64; 3]) -> f64 {
    (PI * p[0]).sin() * (PI * p[1]).sin()
}

/// A solid square of side 1.6 about (0.5, 0.5), rotated by 0.3 rad: it
/// covers the unit square (its inscribed radius 0.8 exceeds 0.71).
fn solid(n: usize, quadratic: bool) -> Mesh {
    let mut s = rectangle([-0.3, -0.3], [1.3, 1.3], n, n, Shape::Triangle).unwrap();
    perturb(&mut s, 1.6 / n as f64, 0.2, 31 + n as u64);
    rotate(&mut s, 0.3, [0.5, 0.5]);
    if quadratic {
        s.to_quadratic().unwrap()
    } else {
        s
    }
}

/// Triangles are perturbed; quads stay affine (a distorted quad's basis is
/// rational in x, so its integrals carry a quadrature error of their own:
/// see `distorted_quads_weights_carry_a_small_quadrature_error`).
fn fluid(n: usize, shape: Shape, quadratic: bool) -> Mesh {
    let mut f = unit_square(n, shape);
    if shape == Shape::Triangle {
        perturb(&mut f, 1.0 / n as f64, 0.2, 41 + n as u64);
    }
    if quadratic {
        f.to_quadratic().unwrap()
    } else {
        f
    }
}

/// Errors on the levels `ns` for one configuration.
fn errors(ns: &[usize], space: FluidSpace, mode: ForwardMode, shape: Shape, q2: bool) -> Vec<f64> {
    ns.iter()
        .map(|&n| {
            let f = fluid(n, shape, q2);
            // Solid cells about 1.3 times smaller than the fluid's.
            let s = solid((1.6 * 1.3 * n as f64).round() as usize, q2);
            let opts = TransferOptions {
                fluid_space: space,
                forward: mode,
                ..TransferOptions::default()
            };
            let t = Transfer::new(FluidDomain::Mesh(&f), &s, opts).unwrap();
            let dev = t.chi().iter().map(|&c| (c - 1.0).abs()).fold(0.0, f64::max);
            assert!(dev < 1e-12, "the solid covers the fluid");
            let u = t.forward(&nodal(&s, exact), 1).unwrap();
            match space {
                FluidSpace::Nodal => l2_error_nodal(&f, &u, exact),
                FluidSpace::CellConstant => l2_error_cells(&f, &u, exact),
            }
        })
        .collect()
}

fn rates(name: &str, ns: &[usize], e: &[f64]) -> Vec<f64> {
    let r: Vec<f64> = (1..e.len())
        .map(|k| (e[k - 1] / e[k]).ln() / (ns[k] as f64 / ns[k - 1] as f64).ln())
        .collect();
    let es: Vec<String> = e.iter().map(|v| format!("{v:.3e}")).collect();
    eprintln!("{name}: n = {ns:?}, L2 errors = {es:?}, rates = {r:.2?}");
    r
}

#[test]
fn p1_consistent_converges_at_second_order() {
    let ns = [6, 12, 24];
    let e = errors(
        &ns,
        FluidSpace::Nodal,
        ForwardMode::Consistent,
        Shape::Triangle,
        false,
    );
    let r = rates("P1 <- P1 consistent", &ns, &e);
    assert!(r.iter().all(|&r| r > 1.85), "{r:?}");
}

#[test]
fn q1_consistent_converges_at_second_order() {
    let ns = [6, 12, 24];
    let e = errors(
        &ns,
        FluidSpace::Nodal,
        ForwardMode::Consistent,
        Shape::Quad,
        false,
    );
    let r = rates("Q1 <- P1 consistent", &ns, &e);
    assert!(r.iter().all(|&r| r > 1.85), "{r:?}");
}

#[test]
fn lumped_p1_is_first_order_on_irregular_meshes() {
    // Pseudo-L2 (lumped) projection: D^-1 B commits an O(h) error per dof
    // wherever the mesh is irregular (random perturbations of O(h) do not
    // cancel), so only first order is guaranteed; measured rates fall from
    // 1.5 towards 1 under refinement.
    let ns = [6, 12, 24];
    let e = errors(
        &ns,
        FluidSpace::Nodal,
        ForwardMode::Lumped,
        Shape::Triangle,
        false,
    );
    let r = rates("P1 <- P1 lumped", &ns, &e);
    assert!(r.iter().all(|&r| r > 0.9), "{r:?}");
}

#[test]
fn distorted_quads_weights_carry_a_small_quadrature_error() {
    // Q1 on quads perturbed by 20 % of h, fully covered: chi = 1 up to the
    // quadrature error of the rational basis (measured 6.5e-5 at margin +2;
    // the bound guards against regressions of the rule selection).
    let mut f = unit_square(8, Shape::Quad);
    perturb(&mut f, 1.0 / 8.0, 0.2, 51);
    let s = solid(16, false);
    let t = Transfer::new(FluidDomain::Mesh(&f), &s, TransferOptions::default()).unwrap();
    let dev = t.chi().iter().map(|&c| (c - 1.0).abs()).fold(0.0, f64::max);
    eprintln!("distorted Q1: max |chi - 1| = {dev:.2e}");
    assert!(dev < 1e-3, "{dev}");
}

#[test]
fn cell_averages_converge_at_first_order() {
    let ns = [6, 12, 24];
    let e = errors(
        &ns,
        FluidSpace::CellConstant,
        ForwardMode::Lumped,
        Shape::Quad,
        false,
    );
    let r = rates("P0 <- P1 (cell averages)", &ns, &e);
    assert!(r.iter().all(|&r| r > 0.9), "{r:?}");
}

#[test]
fn q2_from_p2_converges_at_third_order() {
    let ns = [3, 6, 12];
    let e = errors(
        &ns,
        FluidSpace::Nodal,
        ForwardMode::Consistent,
        Shape::Quad,
        true,
    );
    let r = rates("Q2 <- P2 consistent", &ns, &e);
    assert!(r.iter().all(|&r| r > 2.8), "{r:?}");
}
