//! Penalty data of a standalone rigid obstacle: weight_i = integral over the
//! region of the node's Q2 basis function, by a sub-sampled Gauss rule of
//! the region's indicator.

use tfsi_mesh::Expr;

use crate::config::ObstacleShape;
use crate::space::Space;
use crate::PenaltyData;

impl ObstacleShape {
    pub fn contains(&self, p: [f64; 2]) -> bool {
        match *self {
            ObstacleShape::Box { lower, upper } => {
                p[0] >= lower[0] && p[0] <= upper[0] && p[1] >= lower[1] && p[1] <= upper[1]
            }
            ObstacleShape::Disk { centre, radius } => {
                let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
                dx * dx + dy * dy <= radius * radius
            }
            ObstacleShape::Polygons(ref polygons) => {
                polygons.iter().any(|polygon| inside_polygon(polygon, p))
            }
        }
    }

    /// Bounding box (lower, upper).
    pub fn bounds(&self) -> ([f64; 2], [f64; 2]) {
        match *self {
            ObstacleShape::Box { lower, upper } => (lower, upper),
            ObstacleShape::Disk { centre, radius } => (
                [centre[0] - radius, centre[1] - radius],
                [centre[0] + radius, centre[1] + radius],
            ),
            ObstacleShape::Polygons(ref polygons) => {
                let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
                for v in polygons.iter().flatten() {
                    for d in 0..2 {
                        lo[d] = lo[d].min(v[d]);
                        hi[d] = hi[d].max(v[d]);
                    }
                }
                (lo, hi)
            }
        }
    }
}

/// Even-odd rule: a ray from `p` towards +x crosses the boundary of a simple
/// polygon an odd number of times iff `p` is inside. Points on an edge may
/// fall either way (a set of measure zero for the quadrature).
fn inside_polygon(polygon: &[[f64; 2]], p: [f64; 2]) -> bool {
    let mut inside = false;
    let mut j = polygon.len() - 1;
    for (i, a) in polygon.iter().enumerate() {
        let b = polygon[j];
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
            if p[0] < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

/// Weights integral_{region} w_i dx per mesh node: each cell touching the
/// region's bounding box is split into `subdivisions`^2 sub-cells with a
/// Gauss rule each. On quads w_i is the Q2 function; Q2 functions change
/// sign inside a cell, so a cell cut by the boundary can give a slightly
/// negative integral for a node outside the region; those are clamped to
/// zero (the weights must be >= 0). On triangles w_i is the hat function of
/// the node on the four sub-triangles of its Tri6 cell (the same
/// non-negative basis the coupled transfer uses: P2 vertex functions
/// integrate to zero, so a P2 weight would leave the vertices unpenalised).
pub fn region_weights(space: &Space, shape: &ObstacleShape, subdivisions: usize) -> Vec<f64> {
    let (lo, hi) = shape.bounds();
    let pts = &space.mesh.points;
    let mut weight = vec![0.0; space.n_points()];
    let g = [-(0.6f64).sqrt(), 0.0, (0.6f64).sqrt()];
    let gw = [5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0];
    let s = subdivisions.max(1);
    let h = 2.0 / s as f64;
    for (ci, c) in space.cell_nodes.iter().enumerate() {
        let r = space.reference(ci);
        let (mut clo, mut chi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for &v in &c[..r.n_pressure] {
            for d in 0..2 {
                clo[d] = clo[d].min(pts[v][d]);
                chi[d] = chi[d].max(pts[v][d]);
            }
        }
        if chi[0] < lo[0] || clo[0] > hi[0] || chi[1] < lo[1] || clo[1] > hi[1] {
            continue;
        }
        let coords: Vec<[f64; 2]> = c[..r.n_nodes]
            .iter()
            .map(|&n| [pts[n][0], pts[n][1]])
            .collect();
        let add = |xi: [f64; 2], w_ref: f64, weight: &mut Vec<f64>| {
            let (n, dn, _) = r.values(xi);
            let (mut x, mut jac) = ([0.0; 2], [[0.0; 2]; 2]);
            for a in 0..r.n_nodes {
                for d in 0..2 {
                    x[d] += n[a] * coords[a][d];
                    for k in 0..2 {
                        jac[d][k] += coords[a][d] * dn[a][k];
                    }
                }
            }
            if !shape.contains(x) {
                return;
            }
            let det = jac[0][0] * jac[1][1] - jac[0][1] * jac[1][0];
            let w = w_ref * det;
            if r.n_nodes == 9 {
                for a in 0..9 {
                    weight[c[a]] += w * n[a];
                }
            } else {
                for (a, hat) in sub_triangle_hats(xi).iter().enumerate() {
                    weight[c[a]] += w * hat;
                }
            }
        };
        if r.n_nodes == 9 {
            for sj in 0..s {
                for si in 0..s {
                    for (j, wj) in g.iter().zip(gw) {
                        for (i, wi) in g.iter().zip(gw) {
                            let xi = [
                                -1.0 + h * (si as f64 + 0.5 * (1.0 + i)),
                                -1.0 + h * (sj as f64 + 0.5 * (1.0 + j)),
                            ];
                            add(xi, wi * wj * 0.25 * h * h, &mut weight);
                        }
                    }
                }
            }
        } else {
            // s^2 sub-triangles of the reference triangle (s(s+1)/2 upright,
            // s(s-1)/2 inverted), a degree-2 rule on each.
            let d = 1.0 / s as f64;
            let rule = [
                [1.0 / 6.0, 1.0 / 6.0],
                [2.0 / 3.0, 1.0 / 6.0],
                [1.0 / 6.0, 2.0 / 3.0],
            ];
            for j in 0..s {
                for i in 0..s - j {
                    let (x0, y0) = (i as f64 * d, j as f64 * d);
                    for p in rule {
                        add([x0 + d * p[0], y0 + d * p[1]], d * d / 6.0, &mut weight);
                        if i + j + 1 < s {
                            add(
                                [x0 + d - d * p[0], y0 + d - d * p[1]],
                                d * d / 6.0,
                                &mut weight,
                            );
                        }
                    }
                }
            }
        }
    }
    weight.iter_mut().for_each(|w| *w = w.max(0.0));
    weight
}

/// Hat functions of the six Tri6 nodes on the four sub-triangles
/// (0,3,5), (3,1,4), (5,4,2), (3,4,5) of the reference triangle, at `xi`.
pub fn sub_triangle_hats(xi: [f64; 2]) -> [f64; 6] {
    let l = [1.0 - xi[0] - xi[1], xi[0], xi[1]];
    let mut h = [0.0; 6];
    // Corner sub-triangle of vertex k when l_k >= 1/2: there the hat of
    // vertex k is 2 l_k - 1 and those of its two edges 2 l_other.
    let edges = [(0usize, 1usize, 3usize), (1, 2, 4), (2, 0, 5)];
    for k in 0..3 {
        if l[k] >= 0.5 {
            h[k] = 2.0 * l[k] - 1.0;
            for &(a, b, e) in &edges {
                if a == k || b == k {
                    let other = if a == k { b } else { a };
                    h[e] = 2.0 * l[other];
                }
            }
            return h;
        }
    }
    // Middle sub-triangle (3, 4, 5): hat of edge (a, b) is 1 - 2 l_opposite.
    for &(a, b, e) in &edges {
        let opposite = 3 - a - b;
        h[e] = 1.0 - 2.0 * l[opposite];
    }
    h
}

/// Penalty data of a rigid obstacle with prescribed velocity and
/// (optionally) temperature, evaluated at time `t`.
pub fn obstacle_penalty(
    space: &Space,
    weight: &[f64],
    velocity: &[Expr; 2],
    temperature: Option<&Expr>,
    t: f64,
) -> PenaltyData {
    let n = space.n_points();
    let mut vel = vec![0.0; 2 * n];
    let mut temp = vec![0.0; n];
    for (i, p) in space.mesh.points.iter().enumerate() {
        if weight[i] > 0.0 {
            vel[2 * i] = velocity[0].eval(*p, t);
            vel[2 * i + 1] = velocity[1].eval(*p, t);
            if let Some(e) = temperature {
                temp[i] = e.eval(*p, t);
            }
        }
    }
    PenaltyData {
        weight: weight.to_vec(),
        velocity: vel,
        temperature: temp,
        thermal: temperature.is_some(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tfsi_mesh::fe::CellValues;
    use tfsi_mesh::generate::{rectangle, Shape};

    /// On triangles the penalty weights are integrals of the hat functions
    /// of `velocity_nodes().refine_quadratic()` (the mesh the coupling
    /// registers): checked against tfsi-mesh's own Tri3 values on that
    /// mesh, for a box whose edges lie on refined-cell edges (so a sub-cell
    /// Gauss rule is exact), and all >= 0.
    #[test]
    fn triangle_weights_are_the_refined_hat_integrals_and_non_negative() {
        let mesh = rectangle([0.0, 0.0], [1.0, 1.0], 4, 4, Shape::Triangle).unwrap();
        let space = Space::new(&mesh, None).unwrap();
        let refined = space.mesh.refine_quadratic().unwrap();
        assert!(refined
            .cells
            .iter()
            .all(|b| b.kind == tfsi_mesh::CellKind::Tri3));
        let boxes = [
            ObstacleShape::Box {
                lower: [-1.0, -1.0],
                upper: [2.0, 2.0],
            },
            ObstacleShape::Box {
                lower: [0.25, -1.0],
                upper: [0.625, 0.5],
            },
        ];
        for shape in boxes {
            let w = region_weights(&space, &shape, 8);
            let mut expected = vec![0.0; space.n_points()];
            let mut cv = CellValues::with_degree(tfsi_mesh::CellKind::Tri3, 2);
            let mut coords = Vec::new();
            for (_, _, nodes, _) in refined.iter_cells() {
                refined.gather(nodes, &mut coords);
                let centre = tfsi_mesh::mesh::centroid(&refined.points, nodes);
                if !shape.contains([centre[0], centre[1]]) {
                    continue;
                }
                cv.reinit(&coords, 2).unwrap();
                for q in 0..cv.n_points() {
                    for (a, &node) in nodes.iter().enumerate() {
                        expected[node] += cv.n(q, a) * cv.jxw[q];
                    }
                }
            }
            for (i, (&got, &want)) in w.iter().zip(&expected).enumerate() {
                assert!(got >= 0.0, "node {i}: negative weight {got}");
                assert!((got - want).abs() < 1e-14, "node {i}: {got} vs {want}");
            }
            if let ObstacleShape::Box { lower, .. } = shape {
                if lower[0] < 0.0 {
                    // Full cover: the weights are the lumping measures.
                    for (g, m) in w.iter().zip(&space.point_integral) {
                        assert!((g - m).abs() < 1e-14);
                    }
                }
            }
        }
    }

    /// A rectangle given as a polygon (either orientation) is the box, and
    /// the weights of a union of disjoint polygons are the sums of theirs.
    #[test]
    fn polygon_weights_match_the_box_and_add_over_disjoint_polygons() {
        let mesh = rectangle([0.0, 0.0], [2.0, 1.0], 8, 5, Shape::Quad).unwrap();
        let space = Space::new(&mesh, None).unwrap();
        let (lower, upper) = ([0.33, 0.21], [1.07, 0.64]);
        let boxed = region_weights(&space, &ObstacleShape::Box { lower, upper }, 8);
        let ring = vec![
            [lower[0], lower[1]],
            [upper[0], lower[1]],
            [upper[0], upper[1]],
            [lower[0], upper[1]],
        ];
        let reversed: Vec<_> = ring.iter().rev().copied().collect();
        for polygon in [ring.clone(), reversed] {
            let w = region_weights(&space, &ObstacleShape::Polygons(vec![polygon]), 8);
            assert_eq!(w, boxed);
        }
        // Benchmark 4's bottom trapezoid and a triangle clear of it.
        let trapezoid = vec![[0.2, 0.0], [0.8, 0.0], [0.6, 0.25], [0.4, 0.25]];
        let triangle = vec![[1.2, 0.9], [1.9, 0.3], [1.9, 0.9]];
        let one = region_weights(&space, &ObstacleShape::Polygons(vec![trapezoid.clone()]), 8);
        let two = region_weights(&space, &ObstacleShape::Polygons(vec![triangle.clone()]), 8);
        let both = region_weights(
            &space,
            &ObstacleShape::Polygons(vec![trapezoid.clone(), triangle.clone()]),
            8,
        );
        for i in 0..both.len() {
            assert!((both[i] - one[i] - two[i]).abs() < 1e-15, "node {i}");
        }
        // On triangles the lumping functions (sub-triangle hats) are a
        // non-negative partition of unity, so nothing is clamped and the
        // weights sum to the sub-sampled integral of the indicator, which
        // tends to the polygons' area, 0.1 + 0.21 m^2, as the sub-cells
        // shrink (first order: the cut sub-cells along the 3.7 m of edges).
        // On quads the clamped negative Q2 integrals add a few per cent.
        let mesh = rectangle([0.0, 0.0], [2.0, 1.0], 8, 5, Shape::Triangle).unwrap();
        let space = Space::new(&mesh, None).unwrap();
        let shape = ObstacleShape::Polygons(vec![trapezoid, triangle]);
        let error = |s: usize| (region_weights(&space, &shape, s).iter().sum::<f64>() - 0.31).abs();
        let (coarse, fine) = (error(8), error(32));
        eprintln!("polygons' weights on triangles: area error {coarse:.2e} (8 sub-cells), {fine:.2e} (32)");
        assert!(
            fine < coarse / 3.0 && fine < 1e-3,
            "area errors {coarse} -> {fine}"
        );
    }

    #[test]
    fn the_even_odd_rule_sees_a_concave_polygon() {
        // An L: the unit square without its upper-right quarter.
        let l = [
            [0.0, 0.0],
            [1.0, 0.0],
            [1.0, 0.5],
            [0.5, 0.5],
            [0.5, 1.0],
            [0.0, 1.0],
        ];
        for (p, inside) in [
            ([0.25, 0.25], true),
            ([0.75, 0.25], true),
            ([0.25, 0.75], true),
            ([0.75, 0.75], false),
            ([1.5, 0.25], false),
            ([-0.1, 0.5], false),
        ] {
            assert_eq!(inside_polygon(&l, p), inside, "{p:?}");
        }
    }

    #[test]
    fn sub_triangle_hats_are_a_partition_of_unity_and_nodal() {
        let nodes = tfsi_mesh::CellKind::Tri6.reference_nodes();
        for (i, p) in nodes.iter().enumerate() {
            let h = sub_triangle_hats([p[0], p[1]]);
            for (j, v) in h.iter().enumerate() {
                assert!((v - if i == j { 1.0 } else { 0.0 }).abs() < 1e-14);
            }
        }
        for xi in [[0.1, 0.2], [0.3, 0.3], [0.05, 0.9], [0.6, 0.1]] {
            let h = sub_triangle_hats(xi);
            assert!(h.iter().all(|&v| v >= -1e-15));
            assert!((h.iter().sum::<f64>() - 1.0).abs() < 1e-14);
        }
    }
}
