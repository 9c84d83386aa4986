//! Geometry for the transfer: exact intersection of convex cells and a
//! spatial index for candidate pairs.
//!
//! - [`polygon`]: convex polygon clipping (Sutherland-Hodgman), areas, and
//!   segments clipped by convex polygons in 2D;
//! - [`polyhedron`]: convex polyhedra given by faces, clipped by half-spaces
//!   and split into tetrahedra from a centroid in 3D;
//! - [`bvh`]: a bounding-box tree over cells, queried with boxes;
//! - [`inverse`]: physical-to-reference maps (affine solve, Newton otherwise);
//! - [`pieces`]: quadrature rules mapped onto the triangles and tetrahedra
//!   that make up an intersection.
//!
//! Cells are treated as straight-sided (faces planar): the polygon or
//! polyhedron of a cell is built from its vertices only.

pub mod bvh;
pub mod inverse;
pub mod pieces;
pub mod polygon;
pub mod polyhedron;

pub use bvh::{Aabb, BoxTree};
pub use inverse::{reference_coordinates, InverseMap};
pub use pieces::SimplexRule;
pub use polygon::{
    clip_convex_polygon, clip_segment, convex_depth, extent as polygon_extent, polygon_area, Point2,
};
pub use polyhedron::{ConvexPolyhedron, Plane};

/// Distance within which a point counts as on a clipping line or plane.
///
/// It must exceed the round-off already in the coordinates, or a face that
/// lies on a clipping plane is classified partly in and partly out and its
/// piece is counted twice. That round-off scales with the coordinates'
/// magnitude, not with the cell: Gmsh's transfinite nodes near x = 4.6e-3 m
/// sit 3e-16 m off their grid lines, 6e-12 of a 5e-5 m cell. `extent` is the
/// cells' size, `magnitude` their largest absolute coordinate.
#[inline]
pub fn clip_tolerance(extent: f64, magnitude: f64) -> f64 {
    1e-12 * extent.max(magnitude)
}

#[inline]
pub(crate) fn sub3(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline]
pub(crate) fn dot3(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
pub(crate) fn cross3(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[inline]
pub(crate) fn norm3(a: [f64; 3]) -> f64 {
    dot3(a, a).sqrt()
}
