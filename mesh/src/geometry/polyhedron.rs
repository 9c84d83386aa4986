//! Convex polyhedra in 3D: clipping by half-spaces, volume, and the split
//! into tetrahedra from a centroid that carries the quadrature.
//!
//! Two forms: [`ConvexPolyhedron`] (shared vertices, faces as index lists:
//! what meshes and OpenFOAM cells provide) and [`Faces`] (each face with
//! its own coordinates: what clipping produces, cheap to rebuild).

use super::{cross3, dot3, norm3, sub3};
use crate::cell::CellKind;

/// The half-space `normal . x <= offset` (unit normal pointing out).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    pub normal: [f64; 3],
    pub offset: f64,
}

impl Plane {
    /// Signed distance: negative inside.
    #[inline]
    pub fn distance(&self, x: [f64; 3]) -> f64 {
        dot3(self.normal, x) - self.offset
    }
}

/// A convex polyhedron: vertices and faces (each a cycle of vertex indices,
/// either orientation; faces are treated as planar).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ConvexPolyhedron {
    pub vertices: Vec<[f64; 3]>,
    pub faces: Vec<Vec<usize>>,
}

/// Faces with their own coordinates: face `k` is
/// `points[offsets[k]..offsets[k + 1]]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Faces {
    pub points: Vec<[f64; 3]>,
    pub offsets: Vec<usize>,
}

impl Default for Faces {
    fn default() -> Self {
        Faces {
            points: Vec::new(),
            offsets: vec![0],
        }
    }
}

impl ConvexPolyhedron {
    /// The polyhedron of a tetrahedron or hexahedron from its vertex
    /// coordinates (the first `kind.n_vertices()` entries of `coords`).
    pub fn from_cell(kind: CellKind, coords: &[[f64; 3]]) -> ConvexPolyhedron {
        let nv = kind.n_vertices();
        ConvexPolyhedron {
            vertices: coords[..nv].to_vec(),
            faces: kind.facets().iter().map(|f| f.to_vec()).collect(),
        }
    }

    pub fn centroid(&self) -> [f64; 3] {
        mean(&self.vertices)
    }

    pub fn to_faces(&self) -> Faces {
        let mut f = Faces::default();
        self.write_faces(&mut f);
        f
    }

    /// Like [`to_faces`](Self::to_faces), reusing `out`'s storage.
    pub fn write_faces(&self, out: &mut Faces) {
        out.clear();
        for face in &self.faces {
            out.points.extend(face.iter().map(|&i| self.vertices[i]));
            out.offsets.push(out.points.len());
        }
    }

    /// Outward half-spaces of the faces (Newell normal through the face's
    /// mean point, turned away from the centroid).
    pub fn planes(&self) -> Vec<Plane> {
        let c = self.centroid();
        self.faces
            .iter()
            .map(|f| {
                let pts: Vec<[f64; 3]> = f.iter().map(|&i| self.vertices[i]).collect();
                face_plane(&pts, c)
            })
            .collect()
    }

    pub fn volume(&self) -> f64 {
        self.to_faces().volume()
    }

    /// Check indices, face count, positive volume and convexity (every
    /// vertex inside every face plane to `1e-6` of the cell size). Returns
    /// the reason when the polyhedron is unusable.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.vertices.len();
        if self.faces.len() < 4 {
            return Err(format!(
                "{} faces (a polyhedron needs at least 4)",
                self.faces.len()
            ));
        }
        for (k, f) in self.faces.iter().enumerate() {
            if f.len() < 3 {
                return Err(format!("face {k} has {} vertices", f.len()));
            }
            if let Some(&bad) = f.iter().find(|&&i| i >= n) {
                return Err(format!("face {k} refers to vertex {bad} of {n}"));
            }
        }
        if self.vertices.iter().flatten().any(|v| !v.is_finite()) {
            return Err("non-finite vertex coordinates".into());
        }
        let size = extent(&self.vertices);
        let vol = self.volume();
        if !(vol > 1e-12 * size.powi(3)) {
            return Err(format!("degenerate (volume {vol:.3e})"));
        }
        for (k, p) in self.planes().iter().enumerate() {
            for (i, &v) in self.vertices.iter().enumerate() {
                if p.distance(v) > 1e-6 * size {
                    return Err(format!(
                        "not convex: vertex {i} lies outside the plane of face {k}"
                    ));
                }
            }
        }
        Ok(())
    }
}

impl Faces {
    pub fn clear(&mut self) {
        self.points.clear();
        self.offsets.clear();
        self.offsets.push(0);
    }

    pub fn n_faces(&self) -> usize {
        self.offsets.len() - 1
    }

    pub fn face(&self, k: usize) -> &[[f64; 3]] {
        &self.points[self.offsets[k]..self.offsets[k + 1]]
    }

    pub fn is_empty(&self) -> bool {
        self.n_faces() < 4
    }

    /// Call `f` with every tetrahedron of the split from the mean of the
    /// face points (inside, since the polyhedron is convex) and each face
    /// fanned from its first point. Orientation is not normalised.
    pub fn for_each_tetrahedron(&self, mut f: impl FnMut([[f64; 3]; 4])) {
        if self.is_empty() {
            return;
        }
        let c = mean(&self.points);
        for k in 0..self.n_faces() {
            let face = self.face(k);
            for i in 1..face.len().saturating_sub(1) {
                f([c, face[0], face[i], face[i + 1]]);
            }
        }
    }

    /// Volume as the sum of the centroid tetrahedra.
    pub fn volume(&self) -> f64 {
        let mut v = 0.0;
        self.for_each_tetrahedron(|t| v += tet_volume(&t).abs());
        v
    }

    /// Bounding box of the points.
    pub fn extent(&self) -> f64 {
        extent(&self.points)
    }

    /// Keep the part with `plane.distance(x) <= 0` in `out`. Points within
    /// `tol` of the plane count as inside, so shared faces and touching
    /// cells give empty or zero-volume results, never NaN.
    pub fn clip(&self, plane: &Plane, tol: f64, out: &mut Faces, cap: &mut Vec<[f64; 3]>) {
        out.clear();
        cap.clear();
        let (mut any_out, mut any_in) = (false, false);
        for &p in &self.points {
            let d = plane.distance(p);
            any_out |= d > tol;
            any_in |= d < -tol;
        }
        if !any_in {
            return; // outside or only touching
        }
        if !any_out {
            out.points.extend_from_slice(&self.points);
            out.offsets.extend_from_slice(&self.offsets[1..]);
            return;
        }
        for k in 0..self.n_faces() {
            let face = self.face(k);
            let start = out.points.len();
            let n = face.len();
            let mut prev = face[n - 1];
            let mut dprev = plane.distance(prev);
            for &cur in face {
                let dcur = plane.distance(cur);
                let (pin, cin) = (dprev <= tol, dcur <= tol);
                if pin != cin {
                    // From the inside point: the two faces sharing this edge
                    // then produce bit-identical points.
                    let (p, dp, q, dq) = if pin {
                        (prev, dprev, cur, dcur)
                    } else {
                        (cur, dcur, prev, dprev)
                    };
                    // A point inside only by the tolerance (0 < dp <= tol)
                    // counts as on the plane: with its own distance the
                    // ratio would be negative and extrapolate past p.
                    let dp = dp.min(0.0);
                    let t = dp / (dp - dq);
                    let x = [
                        p[0] + t * (q[0] - p[0]),
                        p[1] + t * (q[1] - p[1]),
                        p[2] + t * (q[2] - p[2]),
                    ];
                    out.points.push(x);
                    cap.push(x);
                }
                if cin {
                    out.points.push(cur);
                    if dcur.abs() <= tol {
                        cap.push(cur);
                    }
                }
                prev = cur;
                dprev = dcur;
            }
            dedup_cycle(&mut out.points, start, tol);
            if out.points.len() - start >= 3 {
                out.offsets.push(out.points.len());
            } else {
                out.points.truncate(start);
            }
        }
        // The cap: the new face in the clipping plane.
        sort_cap(cap, plane.normal, tol);
        if cap.len() >= 3 {
            out.points.extend_from_slice(cap);
            out.offsets.push(out.points.len());
        }
        if out.n_faces() < 4 {
            out.clear();
        }
    }

    /// Intersect with the convex polyhedron bounded by `planes`; `out`
    /// receives the result, `scratch` and `cap` are reused storage.
    pub fn clip_by_planes(
        &self,
        planes: &[Plane],
        tol: f64,
        out: &mut Faces,
        scratch: &mut Faces,
        cap: &mut Vec<[f64; 3]>,
    ) {
        out.clone_from(self);
        for p in planes {
            if out.is_empty() {
                out.clear();
                return;
            }
            std::mem::swap(out, scratch);
            scratch.clip(p, tol, out, cap);
        }
    }
}

/// Outward plane of a (nearly) planar face, oriented away from `inside`.
pub fn face_plane(pts: &[[f64; 3]], inside: [f64; 3]) -> Plane {
    let n = pts.len();
    let mut nrm = [0.0; 3];
    for i in 0..n {
        let (a, b) = (pts[i], pts[(i + 1) % n]);
        nrm[0] += (a[1] - b[1]) * (a[2] + b[2]);
        nrm[1] += (a[2] - b[2]) * (a[0] + b[0]);
        nrm[2] += (a[0] - b[0]) * (a[1] + b[1]);
    }
    let len = norm3(nrm);
    let mut normal = if len > 0.0 {
        [nrm[0] / len, nrm[1] / len, nrm[2] / len]
    } else {
        [0.0; 3]
    };
    let c = mean(pts);
    if dot3(normal, sub3(inside, c)) > 0.0 {
        normal = [-normal[0], -normal[1], -normal[2]];
    }
    Plane {
        normal,
        offset: dot3(normal, c),
    }
}

/// Signed volume of a tetrahedron.
#[inline]
pub fn tet_volume(t: &[[f64; 3]; 4]) -> f64 {
    let (u, v, w) = (sub3(t[1], t[0]), sub3(t[2], t[0]), sub3(t[3], t[0]));
    dot3(u, cross3(v, w)) / 6.0
}

fn mean(p: &[[f64; 3]]) -> [f64; 3] {
    let m = p.len().max(1) as f64;
    p.iter().fold([0.0; 3], |a, q| {
        [a[0] + q[0] / m, a[1] + q[1] / m, a[2] + q[2] / m]
    })
}

fn extent(p: &[[f64; 3]]) -> f64 {
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for q in p {
        for d in 0..3 {
            lo[d] = lo[d].min(q[d]);
            hi[d] = hi[d].max(q[d]);
        }
    }
    (0..3).map(|d| hi[d] - lo[d]).fold(0.0, f64::max)
}

#[inline]
fn close(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
    (a[0] - b[0]).abs() <= tol && (a[1] - b[1]).abs() <= tol && (a[2] - b[2]).abs() <= tol
}

/// Remove consecutive (cyclic) near-duplicates from `points[start..]`.
fn dedup_cycle(points: &mut Vec<[f64; 3]>, start: usize, tol: f64) {
    let mut w = start;
    for r in start..points.len() {
        if w == start || !close(points[w - 1], points[r], tol) {
            points[w] = points[r];
            w += 1;
        }
    }
    points.truncate(w);
    while points.len() - start > 1 && close(points[start], points[points.len() - 1], tol) {
        points.pop();
    }
}

/// Order the cap points by angle around their mean in the plane with
/// normal `n`, dropping near-duplicates.
fn sort_cap(cap: &mut Vec<[f64; 3]>, n: [f64; 3], tol: f64) {
    if cap.len() < 3 {
        cap.clear();
        return;
    }
    let c = mean(cap);
    // Any unit vector orthogonal to n.
    let a = if n[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let u = cross3(n, a);
    let u = {
        let l = norm3(u);
        [u[0] / l, u[1] / l, u[2] / l]
    };
    let v = cross3(n, u);
    let angle = |p: [f64; 3]| {
        let d = sub3(p, c);
        dot3(d, v).atan2(dot3(d, u))
    };
    cap.sort_by(|p, q| angle(*p).total_cmp(&angle(*q)));
    // Near-duplicates may be separated by points of nearly equal angle only
    // when they are all near the same spot; a quadratic pass keeps it exact.
    let mut kept: Vec<[f64; 3]> = Vec::with_capacity(cap.len());
    for &p in cap.iter() {
        if !kept.iter().any(|&k| close(k, p, tol)) {
            kept.push(p);
        }
    }
    *cap = kept;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube(lo: [f64; 3], h: f64) -> ConvexPolyhedron {
        let mut v = Vec::new();
        for r in CellKind::Hex8.reference_nodes() {
            v.push([
                lo[0] + h * 0.5 * (r[0] + 1.0),
                lo[1] + h * 0.5 * (r[1] + 1.0),
                lo[2] + h * 0.5 * (r[2] + 1.0),
            ]);
        }
        ConvexPolyhedron::from_cell(CellKind::Hex8, &v)
    }

    fn intersect(a: &ConvexPolyhedron, b: &ConvexPolyhedron) -> f64 {
        let (mut out, mut s, mut cap) = (Faces::default(), Faces::default(), Vec::new());
        a.to_faces()
            .clip_by_planes(&b.planes(), 1e-13, &mut out, &mut s, &mut cap);
        out.volume()
    }

    #[test]
    fn cube_volumes_and_overlaps() {
        let a = cube([0.0; 3], 1.0);
        assert!((a.volume() - 1.0).abs() < 1e-15);
        a.validate().unwrap();
        let b = cube([0.5, 0.25, -0.5], 1.0);
        assert!((intersect(&a, &b) - 0.5 * 0.75 * 0.5).abs() < 1e-15);
        // Shared face and shared edge: nothing.
        assert!(intersect(&a, &cube([1.0, 0.0, 0.0], 1.0)).abs() < 1e-15);
        assert!(intersect(&a, &cube([1.0, 1.0, 0.0], 1.0)).abs() < 1e-15);
        assert!((intersect(&a, &a) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn tetrahedron_cut_by_cube_corner() {
        // Tet with vertices 0, 2e_x, 2e_y, 2e_z cut by the unit cube: the
        // part of x+y+z <= 2 inside [0,1]^3 has volume 1 - 1/6 = 5/6.
        let t = ConvexPolyhedron::from_cell(
            CellKind::Tet4,
            &[[0.0; 3], [2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]],
        );
        assert!((t.volume() - 8.0 / 6.0).abs() < 1e-14);
        let v = intersect(&t, &cube([0.0; 3], 1.0));
        assert!((v - 5.0 / 6.0).abs() < 1e-14, "{v}");
        let v = intersect(&cube([0.0; 3], 1.0), &t);
        assert!((v - 5.0 / 6.0).abs() < 1e-14, "{v}");
    }

    #[test]
    fn validate_rejects_flat_and_concave() {
        let mut c = cube([0.0; 3], 1.0);
        c.vertices[6] = [0.4, 0.4, 0.4]; // pushed into the cube: concave
        assert!(c.validate().unwrap_err().contains("convex"));
        let mut flat = cube([0.0; 3], 1.0);
        for v in &mut flat.vertices {
            v[2] = 0.0;
        }
        assert!(flat.validate().is_err());
    }

    /// A cube whose corners sit up to 3e-16 m off the grid planes, the
    /// round-off of coordinates near 4.6e-3 m (6e-12 of its size): the 27
    /// cells around cut it into pieces whose volumes add up to its own. With
    /// a tolerance of 1e-12 of the cell instead, below that round-off, its
    /// faces on the planes came out partly in, partly out, and the pieces
    /// added up to 1.28 times the cube.
    #[test]
    fn perturbed_corners_on_grid_planes_conserve_volume() {
        let h = 5e-5;
        let lo = [91.0 * h, 0.0, 0.0];
        let mut v = Vec::new();
        for (k, r) in CellKind::Hex8.reference_nodes().iter().enumerate() {
            let wobble = |d: usize| {
                let s = ((k * 3 + d) % 5) as f64 - 2.0; // -2..2
                let nudge = if (k + d).is_multiple_of(2) {
                    1e-17
                } else {
                    0.0
                };
                s * 1.5e-16 - nudge
            };
            v.push([
                lo[0] + h * 0.5 * (r[0] + 1.0) + wobble(0),
                lo[1] + h * 0.5 * (r[1] + 1.0) + wobble(1),
                lo[2] + h * 0.5 * (r[2] + 1.0) + wobble(2),
            ]);
        }
        let subject = ConvexPolyhedron::from_cell(CellKind::Hex8, &v);
        let tol = super::super::clip_tolerance(h, lo[0] + 2.0 * h);
        let (mut out, mut s, mut cap) = (Faces::default(), Faces::default(), Vec::new());
        let mut total = 0.0;
        for i in -1..=1 {
            for j in -1..=1 {
                for k in -1..=1 {
                    let cell = cube(
                        [
                            lo[0] + i as f64 * h,
                            lo[1] + j as f64 * h,
                            lo[2] + k as f64 * h,
                        ],
                        h,
                    );
                    subject.to_faces().clip_by_planes(
                        &cell.planes(),
                        tol,
                        &mut out,
                        &mut s,
                        &mut cap,
                    );
                    if !out.is_empty() {
                        total += out.volume();
                    }
                }
            }
        }
        let expect = subject.volume();
        assert!(
            (total - expect).abs() <= 1e-11 * expect,
            "pieces {total:e}, subject {expect:e}"
        );
    }
}
