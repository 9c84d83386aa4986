//! Geometric properties the cases' grids are built for, checked on the
//! committed .msh files against the exact geometry of asperities.geo.

use std::path::Path;

use tfsi_mesh::geometry::{clip_convex_polygon, polygon_area, Aabb, BoxTree, Point2};
use tfsi_mesh::io::read_msh;
use tfsi_mesh::Mesh;

fn case_mesh(name: &str) -> Mesh {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../cases/asperities")
        .join(name);
    read_msh(&path).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// Each cell's corner polygon, counter-clockwise (cells of any kind: the
/// first nodes of a Gmsh cell are its corners in order).
fn corner_polygons(m: &Mesh) -> Vec<Vec<Point2>> {
    m.iter_cells()
        .map(|(_, kind, nodes, _)| {
            let corners = kind.n_vertices();
            let mut p: Vec<Point2> = nodes[..corners]
                .iter()
                .map(|&n| [m.points[n][0], m.points[n][1]])
                .collect();
            if polygon_area(&p) < 0.0 {
                p.reverse();
            }
            p
        })
        .collect()
}

fn bounds(p: &[Point2]) -> Aabb {
    let mut b = Aabb::EMPTY;
    for q in p {
        b.include([q[0], q[1], 0.0]);
    }
    b
}

/// Fraction of each fluid cell's area covered by the rock cells.
fn covered_fractions(fluid: &Mesh, rock: &Mesh) -> Vec<f64> {
    let rock_cells = corner_polygons(rock);
    let rock_boxes: Vec<Aabb> = rock_cells.iter().map(|p| bounds(p)).collect();
    let tree = BoxTree::new(&rock_boxes);
    let (mut out, mut scratch, mut hits) = (Vec::new(), Vec::new(), Vec::new());
    corner_polygons(fluid)
        .iter()
        .map(|cell| {
            hits.clear();
            tree.query(&bounds(cell), &rock_boxes, &mut hits);
            let covered: f64 = hits
                .iter()
                .map(|&r| clip_convex_polygon(cell, &rock_cells[r], &mut out, &mut scratch))
                .sum();
            covered / polygon_area(cell)
        })
        .collect()
}

/// The four trapezoids of asperities.geo: bases 0.6 m, tops 0.2 m, the
/// bottom rocks 0.25 m high and the top ones 0.20 m.
const ROCK_AREA: f64 = 0.5 * (0.6 + 0.2) * (2.0 * 0.25 + 2.0 * 0.20);

#[test]
fn the_fitted_channel_grid_cuts_no_rock_face() {
    let rock = case_mesh("asperities_coarse.msh");
    let fitted = case_mesh("channel_fitted_2mm.msh");
    let fractions = covered_fractions(&fitted, &rock);
    let cut: Vec<usize> = (0..fractions.len())
        .filter(|&c| fractions[c] > 1e-9 && fractions[c] < 1.0 - 1e-9)
        .collect();
    assert!(
        cut.is_empty(),
        "{} of {} fitted cells are cut by a rock face (first: cell {}, {:.3} covered)",
        cut.len(),
        fractions.len(),
        cut[0],
        fractions[cut[0]]
    );
    // The whole cells inside the rocks tile them exactly.
    let polys = corner_polygons(&fitted);
    let inside: f64 = polys
        .iter()
        .zip(&fractions)
        .filter(|(_, &f)| f > 0.5)
        .map(|(p, _)| polygon_area(p))
        .sum();
    assert!(
        (inside - ROCK_AREA).abs() < 1e-9,
        "fitted cells inside the rocks cover {inside} m^2, the rocks {ROCK_AREA} m^2"
    );
    // The check sees cuts where there are some: the case's unfitted grid.
    let unfitted = covered_fractions(&case_mesh("channel_coarse.msh"), &rock);
    assert!(unfitted.iter().any(|&f| f > 0.01 && f < 0.99));
}
