//! Linear fields cross non-matching meshes exactly: consistent mode for
//! every nodal fluid space containing them, lumped mode for constants.

mod transfer_common;

use tfsi_coordinator::transfer::{FluidDomain, FluidSpace, ForwardMode, Transfer, TransferOptions};
use tfsi_mesh::generate::{rectangle, Shape};
use tfsi_mesh::geometry::ConvexPolyhedron;
use tfsi_mesh::Mesh;
use transfer_common::*;

fn linear2(p: [f64; 3]) -> f64 {
    1.5 + 2.0 * p[0] - 3.0 * p[1]
}

fn linear3(p: [f64; 3]) -> f64 {
    -0.5 + 2.0 * p[0] - 3.0 * p[1] + 0.7 * p[2]
}

fn consistent(space: FluidSpace) -> TransferOptions {
    TransferOptions {
        fluid_space: space,
        forward: ForwardMode::Consistent,
        // Keep every dof that meets the overlap: then the projection is
        // exact on all of them.
        consistent_min_coverage: 0.0,
        ..TransferOptions::default()
    }
}

/// Forward a linear field (two components: f and 2 - f) and compare with
/// the fluid interpolant on every dof whose function meets the overlap (a
/// nonzero row of B; Q2 dofs can meet it with a weight of either sign).
/// Dofs that barely meet it (coverage ∫_ov w² / ∫ w² below 1e-3) make the
/// projection ill-conditioned (round-off grows like 1/coverage): there only
/// finiteness is required.
fn check_linear(
    fluid: &Mesh,
    solid: &Mesh,
    f: fn([f64; 3]) -> f64,
    options: TransferOptions,
) -> usize {
    let t = Transfer::new(FluidDomain::Mesh(fluid), solid, options).unwrap();
    let us: Vec<f64> = solid
        .points
        .iter()
        .flat_map(|&p| [f(p), 2.0 - f(p)])
        .collect();
    let ut = t.forward(&us, 2).unwrap();
    let scale = fluid.points.iter().map(|&p| f(p).abs()).fold(1.0, f64::max);
    let mut checked = 0;
    let ptr = t.matrix().as_ref().symbolic().row_ptr().to_vec();
    let coverage = t.coverage().expect("consistent mode").to_vec();
    for (i, &p) in fluid.points.iter().enumerate() {
        if ptr[i + 1] > ptr[i] && coverage[i] < 1e-3 {
            assert!(ut[2 * i].is_finite() && ut[2 * i + 1].is_finite());
        } else if ptr[i + 1] > ptr[i] {
            let e = (ut[2 * i] - f(p))
                .abs()
                .max((ut[2 * i + 1] - (2.0 - f(p))).abs());
            assert!(
                e < 1e-11 * scale,
                "dof {i} at {p:?}: error {e:e}, weight {:e} of {:e}",
                t.weight()[i],
                t.fluid_integral()[i]
            );
            checked += 1;
        } else {
            assert_eq!((ut[2 * i], ut[2 * i + 1]), (0.0, 0.0));
        }
    }
    checked
}

#[test]
fn p1_fluid_from_rotated_perturbed_p1_solid() {
    let mut fluid = unit_square(12, Shape::Triangle);
    perturb(&mut fluid, 1.0 / 12.0, 0.3, 1);
    let mut solid = rectangle([0.2, 0.15], [0.85, 0.7], 9, 7, Shape::Triangle).unwrap();
    perturb(&mut solid, 0.07, 0.3, 2);
    rotate(&mut solid, 0.37, [0.5, 0.45]);
    let n = check_linear(&fluid, &solid, linear2, consistent(FluidSpace::Nodal));
    assert!(n > 40, "{n} dofs checked");
}

#[test]
fn bilinear_q1_fluid_on_distorted_quads_from_mixed_solid() {
    // Non-affine fluid quads (Newton inverse maps) and a tri+quad solid.
    let mut fluid = unit_square(10, Shape::Quad);
    perturb(&mut fluid, 0.1, 0.25, 3);
    let mut solid = mixed_rectangle([0.1, 0.2], [0.9, 0.75], 8, 6);
    perturb(&mut solid, 0.09, 0.25, 4);
    rotate(&mut solid, -0.6, [0.5, 0.5]);
    let n = check_linear(&fluid, &solid, linear2, consistent(FluidSpace::Nodal));
    assert!(n > 40, "{n} dofs checked");
}

#[test]
fn q2_fluid_from_p2_solid() {
    let fluid = unit_square(6, Shape::Quad).to_quadratic().unwrap();
    let mut solid = mixed_rectangle([0.15, 0.1], [0.8, 0.9], 5, 6);
    perturb(&mut solid, 0.13, 0.2, 5);
    rotate(&mut solid, 0.2, [0.5, 0.5]);
    let solid = solid.to_quadratic().unwrap();
    let n = check_linear(&fluid, &solid, linear2, consistent(FluidSpace::Nodal));
    assert!(n > 60, "{n} dofs checked");
}

#[test]
fn p1_fluid_from_p1_solid_in_3d() {
    let mut fluid = unit_cube(4, Shape::Tetrahedron);
    perturb(&mut fluid, 0.25, 0.2, 6);
    let mut solid = tfsi_mesh::generate::cuboid(
        [0.2, 0.15, 0.1],
        [0.8, 0.85, 0.7],
        [3, 3, 3],
        Shape::Hexahedron,
    )
    .unwrap();
    perturb(&mut solid, 0.2, 0.15, 7);
    rotate3(&mut solid, 0.4, [0.5; 3]);
    let n = check_linear(&fluid, &solid, linear3, consistent(FluidSpace::Nodal));
    assert!(n > 20, "{n} dofs checked");
}

#[test]
fn trilinear_fluid_from_tetrahedral_solid_in_3d() {
    let mut fluid = unit_cube(3, Shape::Hexahedron);
    perturb(&mut fluid, 1.0 / 3.0, 0.15, 8);
    let mut solid =
        tfsi_mesh::generate::cuboid([0.1; 3], [0.9, 0.8, 0.85], [3, 3, 3], Shape::Tetrahedron)
            .unwrap();
    rotate3(&mut solid, -0.3, [0.5; 3]);
    let n = check_linear(&fluid, &solid, linear3, consistent(FluidSpace::Nodal));
    assert!(n > 20, "{n} dofs checked");
}

#[test]
fn lumped_reproduces_constants_in_every_space() {
    let mut solid = mixed_rectangle([0.12, 0.2], [0.9, 0.8], 7, 5);
    perturb(&mut solid, 0.1, 0.25, 9);
    rotate(&mut solid, 0.5, [0.5, 0.5]);
    let solid2 = solid.to_quadratic().unwrap();
    let mut tri = unit_square(9, Shape::Triangle);
    perturb(&mut tri, 1.0 / 9.0, 0.3, 10);
    let quad9 = unit_square(5, Shape::Quad).to_quadratic().unwrap();
    for (fluid, space) in [
        (&tri, FluidSpace::Nodal),
        (&tri, FluidSpace::CellConstant),
        (&quad9, FluidSpace::CellConstant),
    ] {
        for s in [&solid, &solid2] {
            let opts = TransferOptions {
                fluid_space: space,
                ..TransferOptions::default()
            };
            let t = Transfer::new(FluidDomain::Mesh(fluid), s, opts).unwrap();
            let us = vec![4.25; s.n_points()];
            let ut = t.forward(&us, 1).unwrap();
            let mut covered = 0;
            for (i, &v) in ut.iter().enumerate() {
                if t.weight()[i] > 0.0 {
                    assert!((v - 4.25).abs() < 1e-13, "{space:?} dof {i}: {v}");
                    covered += 1;
                } else {
                    assert_eq!(v, 0.0);
                }
            }
            assert!(covered > 10);
        }
    }
}

#[test]
#[allow(clippy::needless_range_loop)] // cell index arithmetic on the grid
fn cell_constant_targets_are_exact_covered_part_averages() {
    // P0 fluid on a square grid, solid rectangle [0.25, 0.75] x [0.3, 0.62]:
    // a linear field's average over a covered part is its value at the
    // part's centroid, known in closed form for these rectangles.
    let fluid = unit_square(4, Shape::Quad);
    let solid = rectangle([0.25, 0.3], [0.75, 0.62], 3, 2, Shape::Triangle).unwrap();
    let opts = TransferOptions {
        fluid_space: FluidSpace::CellConstant,
        ..TransferOptions::default()
    };
    let t = Transfer::new(FluidDomain::Mesh(&fluid), &solid, opts).unwrap();
    let ut = t.forward(&nodal(&solid, linear2), 1).unwrap();
    for c in 0..16 {
        let (i, j) = (c % 4, c / 4);
        let (x0, x1) = (
            (0.25 * i as f64).max(0.25),
            (0.25 * (i + 1) as f64).min(0.75),
        );
        let (y0, y1) = (
            (0.25 * j as f64).max(0.3),
            (0.25 * (j + 1) as f64).min(0.62),
        );
        if x1 > x0 && y1 > y0 {
            let centroid = [0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.0];
            assert!((ut[c] - linear2(centroid)).abs() < 1e-13, "cell {c}");
            assert!((t.weight()[c] - (x1 - x0) * (y1 - y0)).abs() < 1e-15);
        } else {
            assert_eq!(t.weight()[c], 0.0);
        }
    }
}

#[test]
fn polyhedra_fluid_gets_exact_averages_in_3d() {
    // OpenFOAM-like input: the fluid as polyhedra (cubes of a 3^3 grid),
    // one dof per cell; a rotated tetrahedral solid. A linear field's
    // covered-part average must equal the mean of the consistent nodal
    // field over the same part, and constants are exact.
    let grid = unit_cube(3, Shape::Hexahedron);
    let polys: Vec<ConvexPolyhedron> = grid
        .iter_cells()
        .map(|(_, k, nodes, _)| {
            let coords: Vec<[f64; 3]> = nodes.iter().map(|&n| grid.points[n]).collect();
            ConvexPolyhedron::from_cell(k, &coords)
        })
        .collect();
    let mut solid =
        tfsi_mesh::generate::cuboid([0.2; 3], [0.8, 0.9, 0.7], [3, 3, 3], Shape::Tetrahedron)
            .unwrap();
    rotate3(&mut solid, 0.3, [0.5; 3]);
    let opts = TransferOptions {
        fluid_space: FluidSpace::CellConstant,
        ..TransferOptions::default()
    };
    let t = Transfer::new(FluidDomain::Polyhedra(&polys), &solid, opts.clone()).unwrap();
    let tm = Transfer::new(FluidDomain::Mesh(&grid), &solid, opts).unwrap();
    let ones = vec![1.0; solid.n_points()];
    let u1 = t.forward(&ones, 1).unwrap();
    let ul = t.forward(&nodal(&solid, linear3), 1).unwrap();
    let ulm = tm.forward(&nodal(&solid, linear3), 1).unwrap();
    let total: f64 = t.weight().iter().sum();
    assert!((total - measure(&solid)).abs() < 1e-13, "{total}");
    for c in 0..polys.len() {
        if t.weight()[c] > 0.0 {
            assert!((u1[c] - 1.0).abs() < 1e-13);
        }
        // Same cells given as a mesh or as polyhedra: same operator.
        assert!((ul[c] - ulm[c]).abs() < 1e-13);
        assert!((t.weight()[c] - tm.weight()[c]).abs() < 1e-15);
    }
}
