//! The cut-cell quadratures of the transfer: the solid's wetted boundary Γ
//! (lengths, normals, the divergence theorem, dry bases, the solid's
//! shape values there) and the overlap per fluid cell (moments, fully
//! covered cells), and how both follow the solid's displacement.
//!
//! Geometry after benchmark 4 (cases/asperities): a 5 m x 1 m channel with
//! trapezoidal asperities 0.6 m wide at the base and 0.2 m at the top,
//! meshed coarsely here.

mod transfer_common;

use tfsi_coordinator::transfer::{
    FluidDomain, FluidSpace, Transfer, TransferError, TransferOptions,
};
use tfsi_mesh::element::shape;
use tfsi_mesh::generate::{rectangle, Shape};
use tfsi_mesh::geometry::{convex_depth, polygon_area, Point2};
use tfsi_mesh::quadrature::gauss_legendre;
use tfsi_mesh::{CellBlock, CellKind, Mesh};
use transfer_common::*;

const LENGTH: f64 = 5.0;
const HEIGHT: f64 = 1.0;

/// A solid body: its mesh and its outline (a convex polygon, counter-clockwise).
struct Body {
    mesh: Mesh,
    outline: Vec<Point2>,
}

/// A trapezoid of base width `wb` at height `base`, top width `wt`, height
/// `h`, centred on x = `cx`, in `nx` x `ny` quads (or triangles). `hanging`
/// turns it upside down (base on top: the top asperities), by a rotation,
/// so the cells stay counter-clockwise.
fn trapezoid(
    cx: f64,
    base: f64,
    wb: f64,
    wt: f64,
    h: f64,
    n: [usize; 2],
    shape: Shape,
    hanging: bool,
) -> Body {
    let mut mesh = rectangle([0.0, 0.0], [1.0, 1.0], n[0], n[1], shape).unwrap();
    let sign = if hanging { -1.0 } else { 1.0 };
    let map = |s: f64, t: f64| -> Point2 {
        let width = wb + (wt - wb) * t;
        [cx + sign * (s - 0.5) * width, base + sign * h * t]
    };
    for p in &mut mesh.points {
        let q = map(p[0], p[1]);
        p[0] = q[0];
        p[1] = q[1];
    }
    let outline = vec![map(0.0, 0.0), map(1.0, 0.0), map(1.0, 1.0), map(0.0, 1.0)];
    Body { mesh, outline }
}

fn block(lower: Point2, upper: Point2, n: [usize; 2], shape: Shape) -> Body {
    Body {
        mesh: rectangle(lower, upper, n[0], n[1], shape).unwrap(),
        outline: vec![lower, [upper[0], lower[1]], upper, [lower[0], upper[1]]],
    }
}

/// Benchmark 4's four asperities: bottom ones on y = 0 (0.25 m high), top
/// ones hanging from y = 1 (0.20 m), centred at x = 1.5 and 3.5 m.
fn asperities(n: [usize; 2], shape: Shape) -> Vec<Body> {
    let mut bodies = Vec::new();
    for cx in [1.5, 3.5] {
        bodies.push(trapezoid(cx, 0.0, 0.6, 0.2, 0.25, n, shape, false));
        bodies.push(trapezoid(cx, HEIGHT, 0.6, 0.2, 0.20, n, shape, true));
    }
    bodies
}

/// One mesh of several bodies (their nodes apart).
fn merge(bodies: &[Body]) -> Mesh {
    let mut out = Mesh {
        dim: 2,
        ..Mesh::default()
    };
    for b in bodies {
        let offset = out.points.len();
        out.points.extend_from_slice(&b.mesh.points);
        for cells in &b.mesh.cells {
            let at = match out.cells.iter().position(|c| c.kind == cells.kind) {
                Some(k) => k,
                None => {
                    out.cells.push(CellBlock::new(cells.kind));
                    out.cells.len() - 1
                }
            };
            for (nodes, tag) in cells.iter() {
                let shifted: Vec<usize> = nodes.iter().map(|&n| n + offset).collect();
                out.cells[at].push(&shifted, tag);
            }
        }
    }
    out
}

fn perimeter(p: &[Point2]) -> f64 {
    (0..p.len())
        .map(|k| {
            let (a, b) = (p[k], p[(k + 1) % p.len()]);
            ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt()
        })
        .sum()
}

/// ∫∫ x^a y^b over a counter-clockwise polygon, by Green's theorem:
/// ∮ x^(a+1) y^b / (a + 1) dy, exact by Gauss-Legendre on each edge.
fn moment(p: &[Point2], a: i32, b: i32) -> f64 {
    let (gx, gw) = gauss_legendre(8);
    let mut total = 0.0;
    for k in 0..p.len() {
        let (p0, p1) = (p[k], p[(k + 1) % p.len()]);
        for (&xi, &w) in gx.iter().zip(&gw) {
            let t = 0.5 * (xi + 1.0);
            let x = p0[0] + t * (p1[0] - p0[0]);
            let y = p0[1] + t * (p1[1] - p0[1]);
            total += 0.5 * w * x.powi(a + 1) * y.powi(b) / f64::from(a + 1) * (p1[1] - p0[1]);
        }
    }
    total
}

/// ∫ x^a y^b ds over the outline's edges (Gauss-Legendre, exact).
fn line_moment(p: &[Point2], a: i32, b: i32) -> f64 {
    let (gx, gw) = gauss_legendre(8);
    let mut total = 0.0;
    for k in 0..p.len() {
        let (p0, p1) = (p[k], p[(k + 1) % p.len()]);
        let length = (p1[0] - p0[0]).hypot(p1[1] - p0[1]);
        for (&xi, &w) in gx.iter().zip(&gw) {
            let t = 0.5 * (xi + 1.0);
            let x = p0[0] + t * (p1[0] - p0[0]);
            let y = p0[1] + t * (p1[1] - p0[1]);
            total += 0.5 * w * length * x.powi(a) * y.powi(b);
        }
    }
    total
}

/// The fluid grids: non-matching quads and triangles, the built-in fluid's
/// coupling mesh (each Quad9 of a quad grid split into four Quad4).
fn fluid_grids(nx: usize, ny: usize) -> Vec<(&'static str, Mesh)> {
    let quads = rectangle([0.0, 0.0], [LENGTH, HEIGHT], nx, ny, Shape::Quad).unwrap();
    let coupling = rectangle([0.0, 0.0], [LENGTH, HEIGHT], nx / 2, ny / 2, Shape::Quad)
        .unwrap()
        .to_quadratic()
        .unwrap()
        .refine_quadratic()
        .unwrap();
    vec![
        ("quads", quads),
        (
            "triangles",
            rectangle([0.0, 0.0], [LENGTH, HEIGHT], nx, ny, Shape::Triangle).unwrap(),
        ),
        ("coupling quads", coupling),
    ]
}

/// The straight-sided polygon of every cell, in cell order.
fn polygons(mesh: &Mesh) -> Vec<Vec<Point2>> {
    mesh.iter_cells()
        .map(|(_, kind, nodes, _)| {
            nodes[..kind.n_vertices()]
                .iter()
                .map(|&n| [mesh.points[n][0], mesh.points[n][1]])
                .collect()
        })
        .collect()
}

fn nodal_transfer(fluid: &Mesh, solid: &Mesh) -> Transfer {
    Transfer::new(FluidDomain::Mesh(fluid), solid, TransferOptions::default()).unwrap()
}

fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// Σ w, Σ w n and Σ w x·n over the interface.
fn interface_sums(t: &Transfer) -> (f64, Point2, f64) {
    let q = t.interface().unwrap();
    let (mut length, mut net, mut flux) = (0.0, [0.0; 2], 0.0);
    for ((w, n), x) in q.weights().iter().zip(q.normals()).zip(q.points()) {
        length += w;
        net[0] += w * n[0];
        net[1] += w * n[1];
        flux += w * (x[0] * n[0] + x[1] * n[1]);
    }
    (length, net, flux)
}

/// Every point lies in its fluid cell, with a unit normal, and where its
/// facet runs along an edge of the cell the cell is on the water side of
/// it (the solid's normal points into the cell).
fn check_points_in_their_cells(t: &Transfer, cells: &[Vec<Point2>], what: &str) {
    let q = t.interface().unwrap();
    for ((x, &f), n) in q.points().iter().zip(q.fluid_cells()).zip(q.normals()) {
        let cell = &cells[f];
        let depth = convex_depth(*x, cell);
        assert!(
            depth >= -1e-12,
            "{what}: point {x:?} outside its cell {f} by {depth:e}"
        );
        for k in 0..cell.len() {
            let (a, b) = (cell[k], cell[(k + 1) % cell.len()]);
            let len = (b[0] - a[0]).hypot(b[1] - a[1]);
            // The edge's inward normal and the point's distance to it.
            let inward = [-(b[1] - a[1]) / len, (b[0] - a[0]) / len];
            let distance = (x[0] - a[0]) * inward[0] + (x[1] - a[1]) * inward[1];
            let along = (inward[0] * n[0] + inward[1] * n[1]).abs() > 1.0 - 1e-9;
            if distance < 1e-9 && along {
                assert!(
                    inward[0] * n[0] + inward[1] * n[1] > 0.0,
                    "{what}: cell {f} of point {x:?} is not on its water side"
                );
            }
        }
        assert!(((n[0] * n[0] + n[1] * n[1]).sqrt() - 1.0).abs() < 1e-15);
    }
}

#[test]
fn closed_wetted_boundaries_have_their_perimeter_no_net_normal_and_twice_their_area() {
    let solids = [
        (
            "quad block",
            block([1.13, 0.31], [1.87, 0.67], [5, 3], Shape::Quad),
        ),
        (
            "triangle block",
            block([1.13, 0.31], [1.87, 0.67], [5, 3], Shape::Triangle),
        ),
        (
            "quad trapezoid",
            trapezoid(3.47, 0.23, 0.6, 0.2, 0.25, [6, 4], Shape::Quad, false),
        ),
        (
            "triangle trapezoid",
            trapezoid(3.47, 0.23, 0.6, 0.2, 0.25, [6, 4], Shape::Triangle, false),
        ),
    ];
    for (fluid_name, fluid) in fluid_grids(46, 18) {
        let cells = polygons(&fluid);
        for (solid_name, body) in &solids {
            for order in [1, 2] {
                let solid = if order == 1 {
                    body.mesh.clone()
                } else {
                    body.mesh.to_quadratic().unwrap()
                };
                let what = format!("{solid_name} (order {order}) in {fluid_name}");
                let t = nodal_transfer(&fluid, &solid);
                let (length, net, flux) = interface_sums(&t);
                let (p, area) = (perimeter(&body.outline), polygon_area(&body.outline));
                assert!(relative(length, p) < 1e-12, "{what}: Σw {length} vs {p}");
                assert!(net[0].hypot(net[1]) < 1e-14 * p, "{what}: Σ w n = {net:?}");
                assert!(
                    relative(flux, 2.0 * area) < 1e-12,
                    "{what}: ∮x·n {flux} vs {}",
                    2.0 * area
                );
                // Degree 10 along the slanted faces: what Q2 fluid and
                // second-order solid functions need there.
                let q = t.interface().unwrap();
                for (a, b) in [(4, 4), (5, 5), (0, 10)] {
                    let got: f64 = q
                        .points()
                        .iter()
                        .zip(q.weights())
                        .map(|(x, w)| w * x[0].powi(a) * x[1].powi(b))
                        .sum();
                    let want = line_moment(&body.outline, a, b);
                    assert!(
                        relative(got, want) < 1e-12,
                        "{what}: ∫x^{a} y^{b} ds {got} vs {want}"
                    );
                }
                let stats = q.stats();
                assert_eq!(stats.wetted_facets, stats.exterior_facets, "{what}");
                assert_eq!(stats.outside_length, 0.0, "{what}");
                check_points_in_their_cells(&t, &cells, &what);
            }
        }
    }
}

/// The rock bases on the channel walls are dry: the wetted length drops by
/// their width, and Σ w n is what the closed boundary's base would have
/// cancelled, the base's width times its inward normal.
#[test]
fn bases_on_the_fluid_boundary_are_dry() {
    for shape in [Shape::Quad, Shape::Triangle] {
        let bodies = asperities([6, 4], shape);
        for (fluid_name, fluid) in fluid_grids(46, 18) {
            for (k, body) in bodies.iter().enumerate() {
                let what = format!("asperity {k} ({shape:?}) in {fluid_name}");
                let t = nodal_transfer(&fluid, &body.mesh);
                let (length, net, flux) = interface_sums(&t);
                let wb = 0.6;
                let p = perimeter(&body.outline);
                assert!(
                    relative(length, p - wb) < 1e-12,
                    "{what}: Σw {length} vs {}",
                    p - wb
                );
                // Bottom asperities' bases face -y, top ones' +y; the base
                // carries x·n = -y (0 at the bottom wall, -1 at the top).
                let hanging = k % 2 == 1;
                let inward = if hanging { -1.0 } else { 1.0 };
                assert!(
                    net[0].abs() < 1e-14 && (net[1] - wb * inward).abs() < 1e-14,
                    "{what}: Σ w n = {net:?}"
                );
                let area = polygon_area(&body.outline);
                let base_flux = if hanging { HEIGHT * wb } else { 0.0 };
                assert!(
                    relative(flux, 2.0 * area - base_flux) < 1e-12,
                    "{what}: ∮x·n {flux} vs {}",
                    2.0 * area - base_flux
                );
                let stats = t.interface().unwrap().stats();
                assert_eq!(
                    stats.exterior_facets - stats.wetted_facets,
                    6,
                    "{what}: the base's six facets"
                );
                assert!(relative(stats.exterior_length, p) < 1e-12);
            }
            // All four in one solid mesh.
            let solid = merge(&bodies);
            let t = nodal_transfer(&fluid, &solid);
            let (length, net, _) = interface_sums(&t);
            let wetted: f64 = bodies.iter().map(|b| perimeter(&b.outline) - 0.6).sum();
            assert!(
                relative(length, wetted) < 1e-12,
                "{fluid_name}: {length} vs {wetted}"
            );
            assert!(net[0].hypot(net[1]) < 1e-13, "{fluid_name}: {net:?}");
        }
    }
}

/// A solid whose edges lie on fluid grid lines inside the domain: every
/// piece on a shared edge goes to the cell on the water side, and the
/// lengths still add up.
#[test]
fn facets_on_fluid_cell_edges_belong_to_the_water_side() {
    let fluid = rectangle([0.0, 0.0], [LENGTH, HEIGHT], 50, 20, Shape::Quad).unwrap();
    let cells = polygons(&fluid);
    for shape in [Shape::Quad, Shape::Triangle] {
        // Edges on x = 1.2, 1.8 and y = 0.3, 0.6 (grid lines every 0.1 and 0.05 m),
        // solid nodes on and between fluid nodes.
        let body = block([1.2, 0.3], [1.8, 0.6], [9, 4], shape);
        let t = nodal_transfer(&fluid, &body.mesh);
        let (length, net, flux) = interface_sums(&t);
        assert!(relative(length, 1.8) < 1e-12, "{shape:?}: {length}");
        assert!(net[0].hypot(net[1]) < 1e-14, "{shape:?}: {net:?}");
        assert!(relative(flux, 2.0 * 0.18) < 1e-12, "{shape:?}: {flux}");
        check_points_in_their_cells(&t, &cells, &format!("{shape:?} block on grid lines"));
    }
}

#[test]
fn linear_solid_fields_reach_the_interface_exactly_and_loads_conserve_the_flux() {
    let temperature = |x: Point2| 300.0 + 2.0 * x[0] - 3.0 * x[1];
    let flux = |x: Point2| 1e3 * (1.0 + x[0] * x[0] + x[1]);
    let bodies = asperities([6, 4], Shape::Quad);
    let quads = merge(&bodies);
    let triangles = merge(&asperities([6, 4], Shape::Triangle));
    for (fluid_name, fluid) in fluid_grids(46, 18) {
        for (solid_name, solid) in [
            ("Q1", quads.clone()),
            ("P1", triangles.clone()),
            ("Q2", quads.to_quadratic().unwrap()),
            ("P2", triangles.to_quadratic().unwrap()),
        ] {
            let what = format!("{solid_name} asperities in {fluid_name}");
            let t = nodal_transfer(&fluid, &solid);
            let q = t.interface().unwrap();
            let nodes: Vec<f64> = solid
                .points
                .iter()
                .map(|p| temperature([p[0], p[1]]))
                .collect();
            let at_points = t.interface_forward(&nodes).unwrap();
            for (x, v) in q.points().iter().zip(&at_points) {
                assert!(
                    (v - temperature(*x)).abs() < 1e-12 * 300.0,
                    "{what}: {v} at {x:?}"
                );
            }
            // Each point sees its facet's nodes only: 2 (Line2) or 3 (Line3).
            let g = q.shape_values();
            let per_row = if solid_name.ends_with('2') { 3 } else { 2 };
            assert_eq!(
                g.as_ref().symbolic().row_ptr()[q.len()],
                per_row * q.len(),
                "{what}"
            );
            let density: Vec<f64> = q.points().iter().map(|&x| flux(x)).collect();
            let loads = t.interface_backward(&density).unwrap();
            let total: f64 = q.weights().iter().zip(&density).map(|(w, f)| w * f).sum();
            assert!(
                relative(loads.iter().sum(), total) < 1e-13,
                "{what}: {} vs {total}",
                loads.iter().sum::<f64>()
            );
            // Gᵀ is the adjoint of G: the loads' work on a linear field is
            // the flux's integral against it.
            let work: f64 = loads.iter().zip(&nodes).map(|(l, t)| l * t).sum();
            let exact: f64 = q
                .weights()
                .iter()
                .zip(&density)
                .zip(q.points())
                .map(|((w, f), x)| w * f * temperature(*x))
                .sum();
            assert!(relative(work, exact) < 1e-12, "{what}: {work} vs {exact}");
            // The bases get nothing: their nodes touch no wetted facet.
            let base_node = solid
                .points
                .iter()
                .position(|p| p[1] == 0.0 && (p[0] - 1.5).abs() < 1e-9)
                .unwrap();
            assert_eq!(loads[base_node], 0.0, "{what}");
        }
    }
    let t = nodal_transfer(&fluid_grids(46, 18)[0].1, &quads);
    assert!(t.interface_forward(&[1.0; 3]).is_err());
    let n = t.interface().unwrap().len();
    let msg = t
        .interface_backward(&vec![1.0; n + 1])
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("interface flux") && msg.contains(&format!("got {}", n + 1)),
        "{msg}"
    );
}

/// Reference coordinates map back to the points through the fluid cell's
/// own (vertex) map; cell-constant fluids get none.
#[test]
fn reference_coordinates_map_back_to_the_points() {
    let solid = merge(&asperities([6, 4], Shape::Quad));
    for (fluid_name, fluid) in fluid_grids(46, 18) {
        let t = nodal_transfer(&fluid, &solid);
        let q = t.interface().unwrap();
        let xi = q.reference_coordinates().expect("a nodal fluid has them");
        let cells: Vec<(CellKind, Vec<usize>)> = fluid
            .iter_cells()
            .map(|(_, kind, nodes, _)| (kind.linear(), nodes[..kind.n_vertices()].to_vec()))
            .collect();
        let (mut n, mut dn) = ([0.0; 4], [[0.0; 3]; 4]);
        for ((x, r), &f) in q.points().iter().zip(xi).zip(q.fluid_cells()) {
            let (kind, nodes) = &cells[f];
            let nv = nodes.len();
            shape(*kind, [r[0], r[1], 0.0], &mut n[..nv], &mut dn[..nv]);
            let back = (0..2).map(|d| {
                (0..nv)
                    .map(|i| n[i] * fluid.points[nodes[i]][d])
                    .sum::<f64>()
            });
            for (d, b) in back.enumerate() {
                assert!((b - x[d]).abs() < 1e-12, "{fluid_name}: {b} vs {x:?}");
            }
        }
    }
    let fluid = rectangle([0.0, 0.0], [LENGTH, HEIGHT], 46, 18, Shape::Quad).unwrap();
    let options = TransferOptions {
        fluid_space: FluidSpace::CellConstant,
        ..TransferOptions::default()
    };
    let t = Transfer::new(FluidDomain::Mesh(&fluid), &solid, options.clone()).unwrap();
    assert!(t.interface().unwrap().reference_coordinates().is_none());
    // OpenFOAM-style polygons: the same points and cells as the mesh.
    let polys = polygons(&fluid);
    let p = Transfer::new(FluidDomain::Polygons(&polys), &solid, options).unwrap();
    assert_eq!(
        p.interface().unwrap().points(),
        t.interface().unwrap().points()
    );
    assert_eq!(
        p.interface().unwrap().fluid_cells(),
        t.interface().unwrap().fluid_cells()
    );
}

/// Checks of the overlap quadrature against one or more convex bodies.
fn check_overlap(t: &Transfer, fluid: &Mesh, bodies: &[Body], what: &str) {
    let q = t.overlap().unwrap();
    let outlines: Vec<&[Point2]> = bodies.iter().map(|b| &b.outline[..]).collect();
    let exact = |a, b| outlines.iter().map(|o| moment(o, a, b)).sum::<f64>();
    let integral = |f: &dyn Fn(Point2) -> f64| -> f64 {
        q.points()
            .iter()
            .zip(q.weights())
            .map(|(&x, w)| w * f(x))
            .sum()
    };
    let area: f64 = outlines.iter().map(|o| polygon_area(o)).sum();
    assert!(relative(integral(&|_| 1.0), area) < 1e-12, "{what}: area");
    assert!(
        relative(q.covered_area().iter().sum(), area) < 1e-12,
        "{what}: covered"
    );
    for (a, b, name) in [(1, 0, "x"), (1, 1, "x y"), (4, 4, "x^4 y^4"), (0, 8, "y^8")] {
        let got = integral(&|x| x[0].powi(a) * x[1].powi(b));
        let want = exact(a, b);
        assert!(
            relative(got, want) < 1e-12,
            "{what}: ∫{name} {got} vs {want} ({:.1e})",
            relative(got, want)
        );
    }
    // Fully covered exactly where every vertex of the cell is in a body.
    let cells = polygons(fluid);
    let mut covered = 0;
    for (f, cell) in cells.iter().enumerate() {
        let inside = outlines
            .iter()
            .any(|o| cell.iter().all(|&v| convex_depth(v, o) >= -1e-14));
        assert_eq!(
            q.fully_covered()[f],
            inside,
            "{what}: cell {f} {cell:?}, covered {}",
            q.covered_area()[f]
        );
        let (points, weights) = q.cell(f);
        assert_eq!(points.len(), weights.len());
        assert!(
            (weights.iter().sum::<f64>() - q.covered_area()[f]).abs() <= 1e-15 * q.cell_area()[f]
        );
        assert!(
            q.covered_area()[f] <= q.cell_area()[f] * (1.0 + 1e-12),
            "{what}: cell {f}"
        );
        covered += usize::from(inside);
    }
    assert!(
        covered > 0,
        "{what}: no cell is fully covered, the check is void"
    );
    assert_eq!(q.stats().covered_cells, covered);
    assert_eq!(q.overlapped_cells().count(), q.stats().overlapped_cells);
}

#[test]
fn overlap_quadrature_integrates_the_solid_moments_exactly() {
    for shape in [Shape::Quad, Shape::Triangle] {
        let single = vec![
            block([1.13, 0.31], [1.87, 0.67], [5, 3], shape),
            trapezoid(3.47, 0.23, 0.6, 0.2, 0.25, [6, 4], shape, false),
        ];
        let rocks = asperities([6, 4], shape);
        for (fluid_name, fluid) in fluid_grids(50, 20) {
            for body in &single {
                let t = nodal_transfer(&fluid, &body.mesh);
                check_overlap(
                    &t,
                    &fluid,
                    std::slice::from_ref(body),
                    &format!("{shape:?} body in {fluid_name}"),
                );
            }
            let solid = merge(&rocks);
            let t = nodal_transfer(&fluid, &solid);
            check_overlap(
                &t,
                &fluid,
                &rocks,
                &format!("{shape:?} asperities in {fluid_name}"),
            );
            let t = nodal_transfer(&fluid, &solid.to_quadratic().unwrap());
            check_overlap(
                &t,
                &fluid,
                &rocks,
                &format!("{shape:?} second-order asperities in {fluid_name}"),
            );
        }
    }
}

#[test]
fn a_displacement_rebuilds_both_quadratures() {
    let fluid = rectangle([0.0, 0.0], [LENGTH, HEIGHT], 50, 20, Shape::Quad).unwrap();
    let body = trapezoid(3.47, 0.23, 0.6, 0.2, 0.25, [6, 4], Shape::Quad, false);
    let options = TransferOptions {
        geometry_tolerance: 1e-6,
        ..TransferOptions::default()
    };
    let mut t = Transfer::new(FluidDomain::Mesh(&fluid), &body.mesh, options.clone()).unwrap();
    assert_eq!(
        (t.stats().interface_seconds, t.stats().overlap_seconds),
        (0.0, 0.0)
    );
    let before = t.interface().unwrap() as *const _;
    t.overlap().unwrap();
    assert!(t.stats().interface_seconds > 0.0 && t.stats().overlap_seconds > 0.0);
    // Below the tolerance: nothing is rebuilt, the same quadrature is served.
    let n = body.mesh.n_points();
    assert!(!t.update(&vec![1e-7; 2 * n]).unwrap());
    assert!(std::ptr::eq(before, t.interface().unwrap()));
    // Stretch by 10 % about x = 3.47 and lift by 0.031 m.
    let d: Vec<f64> = body
        .mesh
        .points
        .iter()
        .flat_map(|p| [0.1 * (p[0] - 3.47), 0.031])
        .collect();
    assert!(t.update(&d).unwrap());
    assert_eq!(
        (t.stats().interface_seconds, t.stats().overlap_seconds),
        (0.0, 0.0)
    );
    let moved_outline: Vec<Point2> = body
        .outline
        .iter()
        .map(|p| [p[0] + 0.1 * (p[0] - 3.47), p[1] + 0.031])
        .collect();
    let moved = Body {
        mesh: Mesh {
            points: body
                .mesh
                .points
                .iter()
                .zip(d.chunks_exact(2))
                .map(|(p, d)| [p[0] + d[0], p[1] + d[1], 0.0])
                .collect(),
            ..body.mesh.clone()
        },
        outline: moved_outline,
    };
    let (length, net, flux) = interface_sums(&t);
    let (p, area) = (perimeter(&moved.outline), polygon_area(&moved.outline));
    assert!(relative(length, p) < 1e-12 && relative(flux, 2.0 * area) < 1e-12);
    assert!(net[0].hypot(net[1]) < 1e-14);
    check_overlap(&t, &fluid, std::slice::from_ref(&moved), "moved trapezoid");
    // The same as a fresh transfer on the moved solid.
    let fresh = Transfer::new(FluidDomain::Mesh(&fluid), &moved.mesh, options).unwrap();
    let (a, b) = (t.interface().unwrap(), fresh.interface().unwrap());
    assert_eq!(a.points(), b.points());
    assert_eq!(a.weights(), b.weights());
    assert_eq!(a.fluid_cells(), b.fluid_cells());
    assert_eq!(
        t.overlap().unwrap().weights(),
        fresh.overlap().unwrap().weights()
    );
    assert_eq!(
        t.overlap().unwrap().points(),
        fresh.overlap().unwrap().points()
    );
}

#[test]
fn three_dimensional_solids_are_refused() {
    let fluid = unit_cube(2, Shape::Hexahedron);
    let solid =
        tfsi_mesh::generate::cuboid([0.2; 3], [0.6; 3], [1, 1, 1], Shape::Hexahedron).unwrap();
    let t = Transfer::new(
        FluidDomain::Mesh(&fluid),
        &solid,
        TransferOptions::default(),
    )
    .unwrap();
    for e in [t.interface().unwrap_err(), t.overlap().unwrap_err()] {
        assert!(matches!(e, TransferError::Only2d { .. }));
        assert!(e.to_string().contains("not available in 3D"), "{e}");
    }
    assert!(t.interface_forward(&[0.0; 8]).is_err());
}

/// Benchmark 4's rocks (medium, from Gmsh) in two fluid grids as the
/// coupling sees them (Quad9 or Tri6 split in four): the medium channel,
/// which cuts the rocks' faces, and the grid fitted to them, whose every
/// wetted facet lies on fluid cell edges. The wetted length is the four
/// rocks' perimeters less their bases, the overlap their area, the covered
/// cells exactly those inside a rock. Prints counts and build times
/// (`--nocapture`); times are not asserted.
#[test]
fn benchmark_4_meshes() {
    let read = |name: &str| {
        tfsi_mesh::io::gmsh::read_msh(std::path::Path::new(&format!("../cases/asperities/{name}")))
            .unwrap()
    };
    let solid = read("asperities_medium.msh");
    let rocks: Vec<Vec<Point2>> = asperities([2, 2], Shape::Quad)
        .into_iter()
        .map(|b| b.outline)
        .collect();
    for channel in ["channel_medium.msh", "channel_fitted_4mm.msh"] {
        let fluid = read(channel)
            .to_quadratic()
            .unwrap()
            .refine_quadratic()
            .unwrap();
        let t = nodal_transfer(&fluid, &solid);
        let interface = t.interface().unwrap();
        let overlap = t.overlap().unwrap();
        let (bottom, top) = (0.2f64.hypot(0.25), 0.2f64.hypot(0.2));
        let wetted = 2.0 * (0.2 + 2.0 * bottom) + 2.0 * (0.2 + 2.0 * top);
        let (length, net, _) = interface_sums(&t);
        assert!(
            relative(length, wetted) < 1e-12,
            "{channel}: {length} vs {wetted}"
        );
        assert!(
            net[0].abs() < 1e-12 && net[1].abs() < 1e-12,
            "{channel}: {net:?}"
        );
        let cells = polygons(&fluid);
        check_points_in_their_cells(&t, &cells, channel);
        let area = 2.0 * (0.1 + 0.08);
        assert!(
            relative(overlap.weights().iter().sum(), area) < 1e-12,
            "{channel}"
        );
        // Covered exactly where every vertex of the cell is in (or within
        // 1e-9 m of) one rock.
        for (f, cell) in cells.iter().enumerate() {
            let inside = rocks
                .iter()
                .any(|r| cell.iter().all(|&v| convex_depth(v, r) >= -1e-9));
            assert_eq!(
                overlap.fully_covered()[f],
                inside,
                "{channel}: cell {f} {cell:?}"
            );
        }
        // How clearly the covered cells stand apart from the others.
        let fraction = |f: usize| overlap.covered_area()[f] / overlap.cell_area()[f];
        let worst_covered = (0..overlap.n_cells())
            .filter(|&f| overlap.fully_covered()[f])
            .map(|f| (fraction(f) - 1.0).abs())
            .fold(0.0, f64::max);
        let most_cut = overlap
            .overlapped_cells()
            .filter(|&f| !overlap.fully_covered()[f])
            .map(fraction)
            .fold(0.0, f64::max);
        let (s, i, o) = (t.stats(), interface.stats(), overlap.stats());
        eprintln!(
            "benchmark 4, {channel}: {} fluid cells, {} solid cells; operator {:.4} s ({} \
             pairs); interface {:.4} s ({} of {} facets wetted, {} pieces, {} points); overlap \
             {:.4} s ({} cells, {} covered, {} points); covered cells within \
             {worst_covered:.1e} of their area, cut ones at most {most_cut:.6} of theirs",
            fluid.n_cells(),
            solid.n_cells(),
            s.seconds,
            s.intersecting_pairs,
            s.interface_seconds,
            i.wetted_facets,
            i.exterior_facets,
            i.pieces,
            i.points,
            s.overlap_seconds,
            o.overlapped_cells,
            o.covered_cells,
            o.points
        );
    }
}
