//! Convex polygons in the plane: signed area, Sutherland-Hodgman clipping
//! of a convex subject by a convex clip polygon, the part of a segment
//! inside a convex polygon (Cyrus-Beck), and how deep a point lies in one.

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

/// Signed distance of `p` inside the convex counter-clockwise polygon
/// `poly`: the smallest distance to the lines of its edges, positive inside,
/// zero on the boundary, negative outside (outside it is the largest excess
/// over one edge's line, a lower bound of the true distance). Repeated
/// vertices are skipped.
pub fn convex_depth(p: Point2, poly: &[Point2]) -> f64 {
    let n = poly.len();
    let mut depth = f64::INFINITY;
    for e in 0..n {
        let (a, b) = (poly[e], poly[(e + 1) % n]);
        let (tx, ty) = (b[0] - a[0], b[1] - a[1]);
        let len = (tx * tx + ty * ty).sqrt();
        if len > 0.0 {
            depth = depth.min((tx * (p[1] - a[1]) - ty * (p[0] - a[0])) / len);
        }
    }
    depth
}

/// The part of the segment `a -> b` inside the convex counter-clockwise
/// polygon `clip`, as the interval `[t0, t1]` of the parameter of
/// `a + t (b - a)`, `0 <= t0 < t1 <= 1`; `None` if they share at most a
/// point.
///
/// Points within [`super::clip_tolerance`] of an edge count as inside (as
/// in [`clip_convex_polygon`]), so a segment lying on an edge shared by two
/// cells is inside both: callers that partition a segment among cells must
/// break that tie themselves. Each crossing is computed from the inside
/// end, so neighbouring cells get bit-identical parameters.
pub fn clip_segment(a: Point2, b: Point2, clip: &[Point2]) -> Option<(f64, f64)> {
    let seg = [a, b];
    let scale = extent(&seg).max(extent(clip));
    let tol = super::clip_tolerance(scale, magnitude(&seg).max(magnitude(clip)));
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    let nc = clip.len();
    for e in 0..nc {
        let (p, q) = (clip[e], clip[(e + 1) % nc]);
        let (tx, ty) = (q[0] - p[0], q[1] - p[1]);
        let len = (tx * tx + ty * ty).sqrt();
        if !(len > tol) {
            continue; // a repeated vertex defines no half-plane
        }
        let dist = |x: Point2| (tx * (x[1] - p[1]) - ty * (x[0] - p[0])) / len;
        let (da, db) = (dist(a), dist(b));
        match (da >= -tol, db >= -tol) {
            (true, true) => {}
            (false, false) => return None,
            // A end inside only by the tolerance counts as on the line.
            (true, false) => {
                let da = da.max(0.0);
                t1 = t1.min(da / (da - db));
            }
            (false, true) => {
                let db = db.max(0.0);
                t0 = t0.max(1.0 - db / (db - da));
            }
        }
    }
    (t1 > t0).then_some((t0, t1))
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
    fn segments_clip_to_their_part_inside() {
        let sq = square(0.0, 0.0, 1.0);
        // Through the square: enters at x = 0, leaves at x = 1.
        let (t0, t1) = clip_segment([-1.0, 0.5], [3.0, 0.5], &sq).unwrap();
        assert!(
            (t0 - 0.25).abs() < 1e-15 && (t1 - 0.5).abs() < 1e-15,
            "{t0} {t1}"
        );
        // Diagonal from inside to outside through the corner (1, 1).
        let (t0, t1) = clip_segment([0.5, 0.5], [1.5, 1.5], &sq).unwrap();
        assert!(t0 == 0.0 && (t1 - 0.5).abs() < 1e-15, "{t0} {t1}");
        // Wholly inside, on an edge (inside by the tolerance), outside,
        // touching a corner only.
        assert_eq!(clip_segment([0.2, 0.3], [0.7, 0.9], &sq), Some((0.0, 1.0)));
        assert_eq!(clip_segment([0.2, 1.0], [0.7, 1.0], &sq), Some((0.0, 1.0)));
        assert_eq!(clip_segment([0.2, 1.5], [0.7, 1.2], &sq), None);
        assert_eq!(clip_segment([1.0, 1.0], [2.0, 2.0], &sq), None);
    }

    #[test]
    fn depth_is_the_distance_to_the_nearest_edge_line() {
        let sq = square(1.0, 2.0, 2.0);
        assert!((convex_depth([2.0, 3.0], &sq) - 1.0).abs() < 1e-15);
        assert!((convex_depth([1.5, 3.5], &sq) - 0.5).abs() < 1e-15);
        assert_eq!(convex_depth([1.0, 3.0], &sq), 0.0);
        assert!((convex_depth([0.25, 3.0], &sq) + 0.75).abs() < 1e-15);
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
