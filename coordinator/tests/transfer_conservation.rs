//! Conservation of the backward transfer: the loads on the solid add up to
//! the integral of the fluid's density over the overlap, computed here
//! independently (closed-form overlap areas, or the solid's own quadrature).

mod transfer_common;

use tfsi_coordinator::transfer::{FluidDomain, FluidSpace, Transfer, TransferOptions};
use tfsi_mesh::fe::CellValues;
use tfsi_mesh::generate::{cuboid, rectangle, Shape};
use transfer_common::*;

fn p0() -> TransferOptions {
    TransferOptions {
        fluid_space: FluidSpace::CellConstant,
        ..TransferOptions::default()
    }
}

/// Length of [a0, a1] ∩ [b0, b1].
fn overlap(a0: f64, a1: f64, b0: f64, b1: f64) -> f64 {
    (a1.min(b1) - a0.max(b0)).max(0.0)
}

#[test]
fn cell_constant_loads_sum_to_closed_form_integral_2d() {
    let n = 8;
    let fluid = unit_square(n, Shape::Quad);
    let (lo, hi) = ([0.3, 0.2], [0.71, 0.93]);
    let mut solid = rectangle(lo, hi, 7, 9, Shape::Triangle).unwrap();
    perturb(&mut solid, 0.05, 0.3, 11);
    let t = Transfer::new(FluidDomain::Mesh(&fluid), &solid, p0()).unwrap();
    let mut rng = Rng::new(12);
    // Two components, interleaved.
    let f: Vec<f64> = (0..2 * n * n).map(|_| rng.symmetric() * 1e3).collect();
    let loads = t.backward(&f, 2).unwrap();
    for comp in 0..2 {
        let mut exact = 0.0;
        let mut scale = 0.0;
        for c in 0..n * n {
            let (i, j) = ((c % n) as f64, (c / n) as f64);
            let h = 1.0 / n as f64;
            let area = overlap(i * h, (i + 1.0) * h, lo[0], hi[0])
                * overlap(j * h, (j + 1.0) * h, lo[1], hi[1]);
            exact += f[2 * c + comp] * area;
            scale += (f[2 * c + comp] * area).abs();
        }
        let total: f64 = loads.iter().skip(comp).step_by(2).sum();
        assert!(
            (total - exact).abs() < 1e-12 * scale,
            "component {comp}: {total} vs {exact}"
        );
    }
}

#[test]
#[allow(clippy::needless_range_loop)] // cell index arithmetic on the grid
fn cell_constant_loads_sum_to_closed_form_integral_3d() {
    let n = 4;
    let fluid = unit_cube(n, Shape::Hexahedron);
    let (lo, hi) = ([0.1, 0.3, 0.05], [0.6, 0.9, 0.55]);
    let solid = cuboid(lo, hi, [3, 3, 2], Shape::Tetrahedron).unwrap();
    let t = Transfer::new(FluidDomain::Mesh(&fluid), &solid, p0()).unwrap();
    let mut rng = Rng::new(13);
    let f: Vec<f64> = (0..n * n * n).map(|_| rng.symmetric()).collect();
    let loads = t.backward(&f, 1).unwrap();
    let h = 1.0 / n as f64;
    let (mut exact, mut scale) = (0.0, 0.0);
    for c in 0..n * n * n {
        let idx = [c % n, (c / n) % n, c / (n * n)];
        let vol: f64 = (0..3)
            .map(|d| overlap(idx[d] as f64 * h, (idx[d] + 1) as f64 * h, lo[d], hi[d]))
            .product();
        exact += f[c] * vol;
        scale += (f[c] * vol).abs();
        assert!((t.weight()[c] - vol).abs() < 1e-15, "cell {c}");
    }
    let total: f64 = loads.iter().sum();
    assert!((total - exact).abs() < 1e-12 * scale, "{total} vs {exact}");
}

#[test]
fn nodal_loads_sum_to_integral_over_the_solid() {
    // A linear density on a P1 fluid is represented exactly, so the
    // integral over the overlap (the solid lies inside the fluid) is the
    // solid mesh's own quadrature of the linear function.
    let g = |p: [f64; 3]| 3.0 - 2.0 * p[0] + 5.0 * p[1];
    let mut fluid = unit_square(10, Shape::Triangle);
    perturb(&mut fluid, 0.1, 0.3, 14);
    let mut solid = mixed_rectangle([0.25, 0.3], [0.7, 0.65], 6, 5);
    perturb(&mut solid, 0.07, 0.25, 15);
    rotate(&mut solid, 0.8, [0.5, 0.5]);
    let t = Transfer::new(
        FluidDomain::Mesh(&fluid),
        &solid,
        TransferOptions::default(),
    )
    .unwrap();
    let f = nodal(&fluid, g);
    let loads = t.backward(&f, 1).unwrap();
    let mut exact = 0.0;
    let mut coords = Vec::new();
    for (_, kind, nodes, _) in solid.iter_cells() {
        solid.gather(nodes, &mut coords);
        let mut cv = CellValues::with_degree(kind, 4);
        cv.reinit(&coords, 2).unwrap();
        for q in 0..cv.n_points() {
            exact += cv.jxw[q] * g(cv.x[q]);
        }
    }
    let total: f64 = loads.iter().sum();
    assert!(
        (total - exact).abs() < 1e-12 * exact.abs(),
        "{total} vs {exact}"
    );
    // And the discrete identity Σ_j F_j = Σ_i weight_i f_i for any density.
    let mut rng = Rng::new(16);
    let f: Vec<f64> = (0..fluid.n_points()).map(|_| rng.symmetric()).collect();
    let loads = t.backward(&f, 1).unwrap();
    let lhs: f64 = loads.iter().sum();
    let rhs: f64 = t.weight().iter().zip(&f).map(|(w, f)| w * f).sum();
    let scale: f64 = t.weight().iter().zip(&f).map(|(w, f)| (w * f).abs()).sum();
    assert!((lhs - rhs).abs() < 1e-12 * scale);
}

#[test]
fn p1_on_identical_meshes_gives_the_mass_matrix() {
    // Matching meshes (every edge shared): B must be the P1 mass matrix,
    // here assembled independently with the element routines.
    let mut m = unit_square(5, Shape::Triangle);
    perturb(&mut m, 0.2, 0.3, 17);
    let t = Transfer::new(FluidDomain::Mesh(&m), &m, TransferOptions::default()).unwrap();
    let n = m.n_points();
    let mut mass = vec![0.0; n * n];
    let mut coords = Vec::new();
    for (_, kind, nodes, _) in m.iter_cells() {
        m.gather(nodes, &mut coords);
        let mut cv = CellValues::with_degree(kind, 2);
        cv.reinit(&coords, 2).unwrap();
        for q in 0..cv.n_points() {
            for a in 0..3 {
                for b in 0..3 {
                    mass[nodes[a] * n + nodes[b]] += cv.jxw[q] * cv.n(q, a) * cv.n(q, b);
                }
            }
        }
    }
    let dense = t.matrix().to_dense();
    for i in 0..n {
        for j in 0..n {
            assert!((dense[(i, j)] - mass[i * n + j]).abs() < 1e-15, "({i},{j})");
        }
        assert!((t.chi()[i] - 1.0).abs() < 1e-13);
    }
}
