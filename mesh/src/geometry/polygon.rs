//! Convex polygons in the plane: signed area and Sutherland-Hodgman clipping
//! of a convex subject by a convex clip polygon.

/// A point in the plane.
pub type Point2 = [f64; 2];

/// Signed area by the shoelace formula: positive for counter-clockwise order.
pub fn polygon_area(p: &[Point2]) -> f64 {
    let n = p.len();
    if n < 3 {
        return 0.0;
    }
    let o = p[0];
    let mut a = 0.0;
    for i in 1..n - 1 {
        let (u, v) = (p[i], p[i + 1]);
        a += (u[0] - o[0]) * (v[1] - o[1]) - (u[1] - o[1]) * (v[0] - o[0]);
    }
    0.5 * a
}

/// Largest extent of the points' bounding box.
pub fn extent(p: &[Point2]) -> f64 {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for q in p {
        for d in 0..2 {
            lo[d] = lo[d].min(q[d]);
            hi[d] = hi[d].max(q[d]);
        }
    }
    (hi[0] - lo[0]).max(hi[1] - lo[1])
}

/// Largest absolute coordinate of the points.
fn magnitude(p: &[Point2]) -> f64 {
    p.iter().flatten().fold(0.0, |m, v| m.max(v.abs()))
}

/// Intersect the convex polygon `subject` with the convex polygon `clip`
/// (both counter-clockwise) into `out`; `scratch` is reused storage.
///
/// Points within [`super::clip_tolerance`] of a clip edge count as inside,
/// so polygons that share an edge or a vertex give an empty or zero-area
/// result instead of spurious slivers or NaN. Consecutive
/// duplicate points are removed. Returns the area of the result (>= 0 up
/// to round-off); `out` has fewer than three points when they do not overlap.
pub fn clip_convex_polygon(
    subject: &[Point2],
    clip: &[Point2],
    out: &mut Vec<Point2>,
    scratch: &mut Vec<Point2>,
) -> f64 {
    out.clear();
    out.extend_from_slice(subject);
    let scale = extent(subject).max(extent(clip));
    let tol = super::clip_tolerance(scale, magnitude(subject).max(magnitude(clip)));
    let nc = clip.len();
    for e in 0..nc {
        if out.len() < 3 {
            out.clear();
            return 0.0;
        }
        let a = clip[e];
        let b = clip[(e + 1) % nc];
        let (tx, ty) = (b[0] - a[0], b[1] - a[1]);
        let len = (tx * tx + ty * ty).sqrt();
        if !(len > tol) {
            continue; // a repeated clip vertex defines no half-plane
        }
        // Signed distance to the left of a->b (inside for CCW polygons).
        let dist = |p: Point2| (tx * (p[1] - a[1]) - ty * (p[0] - a[0])) / len;
        std::mem::swap(out, scratch);
        out.clear();
        let n = scratch.len();
        let mut prev = scratch[n - 1];
        let mut dprev = dist(prev);
        for &cur in scratch.iter() {
            let dcur = dist(cur);
            let (pin, cin) = (dprev >= -tol, dcur >= -tol);
            if cin != pin {
                // Compute from the inside point so both neighbours of an edge
                // produce bit-identical intersections.
                let (p, dp, q, dq) = if pin {
                    (prev, dprev, cur, dcur)
                } else {
                    (cur, dcur, prev, dprev)
                };
                // A point inside only by the tolerance (-tol <= dp < 0)
                // counts as on the edge: with its own distance the ratio
                // would be negative and extrapolate past p (Gmsh's vertices
                // are off their lines by ~1e-11 of a cell, more than tol).
                let dp = dp.max(0.0);
                let t = dp / (dp - dq);
                push_distinct(
                    out,
                    [p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])],
                    tol,
                );
            }
            if cin {
                push_distinct(out, cur, tol);
            }
            prev = cur;
            dprev = dcur;
        }
        while out.len() > 1 && close(out[0], out[out.len() - 1], tol) {
            out.pop();
        }
    }
    if out.len() < 3 {
        out.clear();
        return 0.0;
    }
    polygon_area(out)
}

#[inline]
fn close(a: Point2, b: Point2, tol: f64) -> bool {
    (a[0] - b[0]).abs() <= tol && (a[1] - b[1]).abs() <= tol
}

#[inline]
fn push_distinct(out: &mut Vec<Point2>, p: Point2, tol: f64) {
    if out.last().is_none_or(|&l| !close(l, p, tol)) {
        out.push(p);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x0: f64, y0: f64, h: f64) -> Vec<Point2> {
        vec![[x0, y0], [x0 + h, y0], [x0 + h, y0 + h], [x0, y0 + h]]
    }

    #[test]
    fn overlapping_squares() {
        let (mut out, mut s) = (Vec::new(), Vec::new());
        let a = clip_convex_polygon(
            &square(0.0, 0.0, 1.0),
            &square(0.5, 0.25, 1.0),
            &mut out,
            &mut s,
        );
        assert!((a - 0.5 * 0.75).abs() < 1e-15);
        assert_eq!(out.len(), 4);
    }

    #[test]
    fn rotated_square_in_square_gives_octagon() {
        // A unit square rotated 45 degrees about the common centre: the
        // intersection is a regular octagon of area 2 (sqrt 2 - 1).
        let c = 0.5;
        let r = std::f64::consts::FRAC_1_SQRT_2;
        let rot: Vec<Point2> = (0..4)
            .map(|k| {
                let t = std::f64::consts::FRAC_PI_2 * k as f64;
                [c + r * t.cos(), c + r * t.sin()]
            })
            .collect();
        let (mut out, mut s) = (Vec::new(), Vec::new());
        let a = clip_convex_polygon(&rot, &square(0.0, 0.0, 1.0), &mut out, &mut s);
        assert_eq!(out.len(), 8);
        assert!((a - 2.0 * (2f64.sqrt() - 1.0)).abs() < 1e-14, "{a}");
    }

    #[test]
    fn shared_edge_and_vertex_give_nothing() {
        let (mut out, mut s) = (Vec::new(), Vec::new());
        let a = clip_convex_polygon(
            &square(0.0, 0.0, 1.0),
            &square(1.0, 0.0, 1.0),
            &mut out,
            &mut s,
        );
        assert!(a.abs() < 1e-15 && out.len() < 3, "{out:?}");
        let a = clip_convex_polygon(
            &square(0.0, 0.0, 1.0),
            &square(1.0, 1.0, 1.0),
            &mut out,
            &mut s,
        );
        assert!(a.abs() < 1e-15 && out.len() < 3, "{out:?}");
    }

    #[test]
    fn identical_and_contained() {
        let (mut out, mut s) = (Vec::new(), Vec::new());
        let a = clip_convex_polygon(
            &square(0.0, 0.0, 1.0),
            &square(0.0, 0.0, 1.0),
            &mut out,
            &mut s,
        );
        assert!((a - 1.0).abs() < 1e-15);
        assert_eq!(out.len(), 4);
        let tri = vec![[0.2, 0.2], [0.8, 0.2], [0.2, 0.8]];
        let a = clip_convex_polygon(&tri, &square(0.0, 0.0, 1.0), &mut out, &mut s);
        assert!((a - 0.18).abs() < 1e-15);
    }

    /// Corners moved off the grid lines by a few 1e-12 of the cell (as
    /// Gmsh's transfinite nodes are, more than the clip's tolerance): the
    /// pieces cut by the nine cells around must add up to the subject's
    /// area and stay inside their cells. Before the fix a corner inside
    /// only by the tolerance extrapolated its edge's intersection and the
    /// total grew by up to 44 %.
    #[test]
    fn perturbed_corners_on_grid_lines_conserve_area() {
        let h = 5e-5;
        let x0 = 91.0 * h;
        let offsets = [
            [
                -2.9e-16, 0.0, -3.7e-16, 0.0, -2.4e-16, -5.9e-20, -2.1e-17, -5.3e-20,
            ],
            [
                4.1e-16, -3.3e-16, -2.0e-17, 2.6e-16, 3.9e-16, 1.1e-16, -2.5e-16, -4.4e-16,
            ],
            [
                -1.0e-17, 3.0e-16, 2.9e-16, -1.0e-17, -3.0e-16, -2.9e-16, 1.0e-17, 3.0e-16,
            ],
        ];
        let (mut out, mut s) = (Vec::new(), Vec::new());
        for off in offsets {
            let subject: Vec<Point2> = square(x0, 0.0, h)
                .iter()
                .enumerate()
                .map(|(k, p)| [p[0] + off[2 * k], p[1] + off[2 * k + 1]])
                .collect();
            let mut total = 0.0;
            for i in -1..=1 {
                for j in -1..=1 {
                    let cell = square(x0 + i as f64 * h, j as f64 * h, h);
                    let a = clip_convex_polygon(&subject, &cell, &mut out, &mut s);
                    let slack = 1e-11 * h;
                    for q in &out {
                        assert!(
                            q[0] >= cell[0][0] - slack
                                && q[0] <= cell[2][0] + slack
                                && q[1] >= cell[0][1] - slack
                                && q[1] <= cell[2][1] + slack,
                            "piece point {q:?} outside cell ({i}, {j})"
                        );
                    }
                    total += a;
                }
            }
            let expect = polygon_area(&subject);
            assert!(
                (total - expect).abs() <= 1e-12 * expect,
                "pieces {total:e}, subject {expect:e}"
            );
        }
    }
}
