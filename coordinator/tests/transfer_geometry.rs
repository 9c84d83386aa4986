//! Overlap fractions and areas against exact geometry, degenerate
//! configurations, geometry updates, and the errors people see.

mod transfer_common;

use tfsi_coordinator::transfer::{
    FluidDomain, FluidSpace, Transfer, TransferError, TransferOptions,
};
use tfsi_mesh::generate::{cuboid, rectangle, Shape};
use tfsi_mesh::geometry::Point2;
use transfer_common::*;

fn opts(space: FluidSpace) -> TransferOptions {
    TransferOptions {
        fluid_space: space,
        ..TransferOptions::default()
    }
}

fn total_weight(t: &Transfer) -> f64 {
    t.weight().iter().sum()
}

#[test]
fn half_covered_cell_and_node_get_one_half() {
    let fluid = rectangle([0.0, 0.0], [1.0, 1.0], 2, 1, Shape::Quad).unwrap();
    // Covers cell 0 and the left half of cell 1.
    let solid = rectangle([-0.2, -0.1], [0.75, 1.1], 3, 4, Shape::Triangle).unwrap();
    let t = Transfer::new(
        FluidDomain::Mesh(&fluid),
        &solid,
        opts(FluidSpace::CellConstant),
    )
    .unwrap();
    assert!((t.chi()[0] - 1.0).abs() < 1e-15);
    assert!((t.chi()[1] - 0.5).abs() < 1e-15, "{}", t.chi()[1]);
    // Q1: the middle nodes' hat is symmetric about x = 0.5; a solid on x < 0.5 covers half of it.
    let solid = rectangle([-0.2, -0.1], [0.5, 1.1], 3, 4, Shape::Quad).unwrap();
    let t = Transfer::new(FluidDomain::Mesh(&fluid), &solid, opts(FluidSpace::Nodal)).unwrap();
    for (i, p) in fluid.points.iter().enumerate() {
        let expect = if p[0] == 0.5 {
            0.5
        } else if p[0] == 0.0 {
            1.0
        } else {
            0.0
        };
        assert!(
            (t.chi()[i] - expect).abs() < 1e-14,
            "node {i} at {p:?}: {}",
            t.chi()[i]
        );
    }
}

#[test]
fn disk_over_square_grid_total_is_the_disk_mesh_area() {
    let mut disk = disk([0.47, 0.52], 0.31, 7);
    rotate(&mut disk, 0.3, [0.47, 0.52]);
    let area = measure(&disk);
    let fluid = unit_square(9, Shape::Quad);
    let tri = unit_square(9, Shape::Triangle);
    let polys: Vec<Vec<Point2>> = fluid
        .iter_cells()
        .map(|(_, _, nodes, _)| {
            nodes
                .iter()
                .map(|&n| [fluid.points[n][0], fluid.points[n][1]])
                .collect()
        })
        .collect();
    let cases = [
        Transfer::new(
            FluidDomain::Mesh(&fluid),
            &disk,
            opts(FluidSpace::CellConstant),
        )
        .unwrap(),
        Transfer::new(FluidDomain::Mesh(&fluid), &disk, opts(FluidSpace::Nodal)).unwrap(),
        Transfer::new(FluidDomain::Mesh(&tri), &disk, opts(FluidSpace::Nodal)).unwrap(),
        Transfer::new(
            FluidDomain::Polygons(&polys),
            &disk,
            opts(FluidSpace::CellConstant),
        )
        .unwrap(),
    ];
    for t in &cases {
        assert!(
            (total_weight(t) - area).abs() < 1e-14,
            "{} vs {area}",
            total_weight(t)
        );
        assert!(t.chi().iter().all(|c| (0.0..=1.0).contains(c)));
        assert!(t.chi().iter().any(|&c| c == 1.0 || (c - 1.0).abs() < 1e-13));
    }
}

#[test]
fn solid_sticking_out_overlaps_by_the_rectangle_intersection() {
    let fluid = unit_square(6, Shape::Triangle);
    let mut solid = rectangle([0.55, -0.4], [1.7, 0.35], 5, 4, Shape::Quad).unwrap();
    perturb(&mut solid, 0.2, 0.2, 21);
    let exact = 0.45 * 0.35;
    for space in [FluidSpace::Nodal, FluidSpace::CellConstant] {
        let t = Transfer::new(FluidDomain::Mesh(&fluid), &solid, opts(space)).unwrap();
        assert!(
            (total_weight(&t) - exact).abs() < 1e-15,
            "{space:?}: {}",
            total_weight(&t)
        );
        // Loads conserve what the fluid sees even with the solid partly outside.
        let f = vec![2.0; t.n_fluid_dofs()];
        let loads = t.backward(&f, 1).unwrap();
        assert!((loads.iter().sum::<f64>() - 2.0 * exact).abs() < 1e-14);
    }
    // 3D: a box sticking out of the unit cube through a corner.
    let fluid = unit_cube(3, Shape::Hexahedron);
    let solid = cuboid(
        [0.4, 0.5, -0.3],
        [1.3, 1.2, 0.45],
        [3, 2, 3],
        Shape::Tetrahedron,
    )
    .unwrap();
    let exact = 0.6 * 0.5 * 0.45;
    for space in [FluidSpace::Nodal, FluidSpace::CellConstant] {
        let t = Transfer::new(FluidDomain::Mesh(&fluid), &solid, opts(space)).unwrap();
        assert!(
            (total_weight(&t) - exact).abs() < 1e-15,
            "{space:?}: {}",
            total_weight(&t)
        );
    }
}

#[test]
fn degenerate_configurations_lose_no_area_and_make_no_nan() {
    let fluid = unit_square(4, Shape::Quad);
    // Solid edges on fluid grid lines (shifted by exactly half a cell),
    // solid nodes on fluid nodes, solid sharing the domain's boundary.
    let shifted = rectangle([0.125, 0.25], [0.875, 1.0], 6, 3, Shape::Triangle).unwrap();
    let same = unit_square(4, Shape::Triangle);
    // A sliver strip 1e-9 thick, and a solid edge a hair (1e-13) inside a grid line.
    let sliver = rectangle([0.1, 0.5], [0.9, 0.5 + 1e-9], 8, 1, Shape::Quad).unwrap();
    let hair = rectangle([0.25 + 1e-13, 0.0], [0.75, 0.5], 2, 2, Shape::Quad).unwrap();
    // Exact areas of the meshes as stored: 0.5 + 1e-9 is not exact in
    // binary, but the difference of the stored bounds is (Sterbenz).
    let thin = (0.5 + 1e-9) - 0.5;
    let narrow = 0.75 - (0.25 + 1e-13);
    for (solid, area) in [
        (&shifted, 0.75 * 0.75),
        (&same, 1.0),
        (&sliver, 0.8 * thin),
        (&hair, narrow * 0.5),
    ] {
        for space in [FluidSpace::Nodal, FluidSpace::CellConstant] {
            let t = Transfer::new(FluidDomain::Mesh(&fluid), solid, opts(space)).unwrap();
            let total = total_weight(&t);
            assert!(
                (total - area).abs() < 1e-13 * area,
                "{space:?}: {total} vs {area}"
            );
            let u = t.forward(&vec![1.0; solid.n_points()], 1).unwrap();
            assert!(u.iter().chain(t.chi()).all(|v| v.is_finite()));
            let loads = t.backward(&vec![1.0; t.n_fluid_dofs()], 1).unwrap();
            assert!((loads.iter().sum::<f64>() - area).abs() < 1e-13 * area);
        }
    }
    // 3D: identical hexahedral meshes (every face shared).
    let cube = unit_cube(2, Shape::Hexahedron);
    let tets = unit_cube(2, Shape::Tetrahedron);
    for solid in [&cube, &tets] {
        let t = Transfer::new(FluidDomain::Mesh(&cube), solid, opts(FluidSpace::Nodal)).unwrap();
        assert!((total_weight(&t) - 1.0).abs() < 1e-14);
        assert!(t.chi().iter().all(|&c| (c - 1.0).abs() < 1e-13));
    }
}

#[test]
fn geometry_updates_follow_the_displacement() {
    let fluid = unit_square(8, Shape::Quad);
    let solid = rectangle([0.2, 0.2], [0.6, 0.5], 4, 3, Shape::Triangle).unwrap();
    let options = TransferOptions {
        geometry_tolerance: 1e-6,
        ..TransferOptions::default()
    };
    let mut t = Transfer::new(FluidDomain::Mesh(&fluid), &solid, options.clone()).unwrap();
    let n = solid.n_points();
    let small = vec![5e-7; 2 * n];
    assert!(!t.needs_rebuild(&small));
    assert!(!t.update(&small).unwrap());
    // Translate by (0.13, 0.07): the result must equal a fresh build there.
    let d: Vec<f64> = (0..n).flat_map(|_| [0.13, 0.07]).collect();
    assert!(t.needs_rebuild(&d));
    assert!(t.update(&d).unwrap());
    assert_eq!(t.cached_displacement(), &d[..]);
    let mut moved = solid.clone();
    for p in &mut moved.points {
        p[0] += 0.13;
        p[1] += 0.07;
    }
    let fresh = Transfer::new(FluidDomain::Mesh(&fluid), &moved, options).unwrap();
    assert!(max_abs_diff(t.weight(), fresh.weight()) < 1e-15);
    assert!(!t.needs_rebuild(&d));
    // Wrong length: reported, not a panic.
    assert!(t.needs_rebuild(&d[1..]));
    let e = t.update(&d[1..]).unwrap_err().to_string();
    assert!(
        e.contains("solid displacement") && e.contains(&format!("{}", 2 * n)),
        "{e}"
    );
}

#[test]
fn errors_name_the_participant_and_the_cell() {
    let fluid = unit_square(4, Shape::Quad);
    let mut solid = rectangle([0.2, 0.2], [0.6, 0.5], 2, 2, Shape::Quad).unwrap();
    // Invert cell 3 by swapping two of its nodes' positions.
    let nodes = solid.cells[0].nodes(3).to_vec();
    solid.points.swap(nodes[1], nodes[2]);
    let e = Transfer::new(
        FluidDomain::Mesh(&fluid),
        &solid,
        TransferOptions::default(),
    )
    .unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, TransferError::Mesh { .. }), "{msg}");
    assert!(
        msg.starts_with("solid mesh") && msg.contains("cell 3"),
        "{msg}"
    );

    let p2 = unit_square(2, Shape::Triangle).to_quadratic().unwrap();
    let ok = rectangle([0.2, 0.2], [0.6, 0.5], 2, 2, Shape::Quad).unwrap();
    let msg = Transfer::new(FluidDomain::Mesh(&p2), &ok, opts(FluidSpace::Nodal))
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("fluid") && msg.contains("tri6") && msg.contains("zero"),
        "{msg}"
    );
    // The same P2 mesh as cell constants is fine.
    assert!(Transfer::new(FluidDomain::Mesh(&p2), &ok, opts(FluidSpace::CellConstant)).is_ok());

    let bad_poly: Vec<Vec<Point2>> = vec![vec![[0.0, 0.0], [1.0, 0.0], [0.2, 0.2], [0.0, 1.0]]];
    let msg = Transfer::new(
        FluidDomain::Polygons(&bad_poly),
        &ok,
        opts(FluidSpace::CellConstant),
    )
    .unwrap_err()
    .to_string();
    assert!(
        msg.contains("fluid cell 0") && msg.contains("convex"),
        "{msg}"
    );

    let cube = unit_cube(1, Shape::Hexahedron);
    assert!(matches!(
        Transfer::new(FluidDomain::Mesh(&cube), &ok, TransferOptions::default()),
        Err(TransferError::Dimension { fluid: 3, solid: 2 })
    ));
    let t = Transfer::new(FluidDomain::Mesh(&fluid), &ok, TransferOptions::default()).unwrap();
    let msg = t.forward(&[1.0; 5], 2).unwrap_err().to_string();
    assert!(
        msg.contains("solid field") && msg.contains("got 5"),
        "{msg}"
    );
    assert!(t.backward(&[1.0; 3], 1).is_err());
}

/// Benchmark 3.3's Gmsh asperities on fluid grids whose lines coincide with
/// the solid's cell edges (160 x 20) and on grids that cut through them
/// (161 x 20): the overlap is the two asperities' exact area 2 x 2e-3 x 3e-4
/// m^2, and no cell is more than covered. Gmsh's transfinite nodes lie
/// 3e-16 m off the grid lines; the clip once extrapolated there and gave
/// 1.20625e-6 m^2 on the matching grid, one cell 1.44 times its own area.
#[test]
fn gmsh_nodes_on_matching_fluid_grid_lines_give_the_exact_overlap() {
    let solid = tfsi_mesh::io::gmsh::read_msh(std::path::Path::new(
        "../cases/flow_regimes/asperities_medium.msh",
    ))
    .unwrap();
    let exact = 2.0 * 2e-3 * 3e-4;
    for nx in [160usize, 161] {
        let fluid = rectangle([0.0, 0.0], [8e-3, 1e-3], nx, 20, Shape::Quad).unwrap();
        let cell_area = 8e-3 / nx as f64 * 1e-3 / 20.0;
        let t = Transfer::new(
            FluidDomain::Mesh(&fluid),
            &solid,
            opts(FluidSpace::CellConstant),
        )
        .unwrap();
        let total = total_weight(&t);
        assert!(
            (total - exact).abs() < 1e-12 * exact,
            "{nx} x 20 cells: overlap {total:e} m^2, exact {exact:e}"
        );
        for (c, w) in t.weight().iter().enumerate() {
            assert!(
                *w <= cell_area * (1.0 + 1e-10),
                "{nx} x 20 cells: cell {c} overlap {w:e} > its area {cell_area:e}"
            );
        }
        // The nodal (Q1) space: chi is a fraction of each node's hat.
        let t = Transfer::new(FluidDomain::Mesh(&fluid), &solid, opts(FluidSpace::Nodal)).unwrap();
        let total = total_weight(&t);
        assert!(
            (total - exact).abs() < 1e-12 * exact,
            "{nx} x 20 nodes: overlap {total:e} m^2, exact {exact:e}"
        );
        assert!(
            t.chi().iter().all(|&c| c <= 1.0 + 1e-10),
            "{nx}: chi above 1"
        );
    }
}
