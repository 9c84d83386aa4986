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

/// Intersect the convex polygon `subject` with the convex polygon `clip`
/// (both counter-clockwise) into `out`; `scratch` is reused storage.
///
/// Points within a relative distance of 1e-12 of a clip edge count as
/// inside, so polygons that share an edge or a vertex give an empty or
/// zero-area result instead of spurious slivers or NaN. Consecutive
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
    let tol = 1e-12 * scale;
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
}
