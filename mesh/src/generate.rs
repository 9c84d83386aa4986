//! Structured mesh generators: rectangles (triangles or quads) and boxes
//! (tetrahedra or hexahedra) with named boundaries.
//!
//! Boundary names: `left` (x = x0), `right` (x = x1), `bottom` (y = y0),
//! `top` (y = y1) in 2D; in 3D `left`/`right` (x), `front`/`back` (y) and
//! `bottom`/`top` (z). All cells get region tag 1, named `domain`.

use serde::Deserialize;

use crate::cell::CellKind;
use crate::mesh::{centroid, CellBlock, Mesh};
use crate::MeshError;

/// Element shape for the generators.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    Triangle,
    Quad,
    Tetrahedron,
    Hexahedron,
}

const NAMES_2D: [&str; 4] = ["left", "right", "bottom", "top"];
const NAMES_3D: [&str; 6] = ["left", "right", "front", "back", "bottom", "top"];

/// A rectangle [x0, x1] x [y0, y1] split into nx x ny quads, or each quad
/// into two triangles.
pub fn rectangle(
    lower: [f64; 2],
    upper: [f64; 2],
    nx: usize,
    ny: usize,
    shape: Shape,
) -> Result<Mesh, MeshError> {
    check_box(&lower, &upper, &[nx, ny])?;
    let xs = Grading::Uniform.lines(lower[0], upper[0], nx)?;
    let ys = Grading::Uniform.lines(lower[1], upper[1], ny)?;
    rectangle_on_lines(&xs, &ys, shape)
}

/// The tensor grid of the coordinate lines `xs` x `ys` (each increasing,
/// from the rectangle's lower to its upper edge), in quads or triangles.
pub fn rectangle_on_lines(xs: &[f64], ys: &[f64], shape: Shape) -> Result<Mesh, MeshError> {
    check_lines(&[xs, ys])?;
    let (nx, ny) = (xs.len() - 1, ys.len() - 1);
    let lower = [xs[0], ys[0]];
    let upper = [xs[nx], ys[ny]];
    let mut points = Vec::with_capacity((nx + 1) * (ny + 1));
    for &y in ys {
        for &x in xs {
            points.push([x, y, 0.0]);
        }
    }
    let id = |i: usize, j: usize| j * (nx + 1) + i;
    let block = match shape {
        Shape::Quad => {
            let mut b = CellBlock::new(CellKind::Quad4);
            for j in 0..ny {
                for i in 0..nx {
                    b.push(&[id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)], 1);
                }
            }
            b
        }
        Shape::Triangle => {
            let mut b = CellBlock::new(CellKind::Tri3);
            for j in 0..ny {
                for i in 0..nx {
                    let (a, bb, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                    b.push(&[a, bb, c], 1);
                    b.push(&[a, c, d], 1);
                }
            }
            b
        }
        _ => {
            return Err(MeshError::Invalid(format!(
                "a rectangle is meshed with triangles or quads, not {shape:?}"
            )))
        }
    };
    finish(2, points, block, &lower_upper3(&lower, &upper))
}

/// A box split into nx x ny x nz hexahedra, or each hexahedron into six
/// tetrahedra (Kuhn's triangulation, conforming across neighbours).
pub fn cuboid(
    lower: [f64; 3],
    upper: [f64; 3],
    n: [usize; 3],
    shape: Shape,
) -> Result<Mesh, MeshError> {
    check_box(&lower, &upper, &n)?;
    let mut lines: [Vec<f64>; 3] = Default::default();
    for d in 0..3 {
        lines[d] = Grading::Uniform.lines(lower[d], upper[d], n[d])?;
    }
    cuboid_on_lines([&lines[0], &lines[1], &lines[2]], shape)
}

/// The tensor grid of three sets of coordinate lines, in hexahedra or
/// tetrahedra.
pub fn cuboid_on_lines(lines: [&[f64]; 3], shape: Shape) -> Result<Mesh, MeshError> {
    check_lines(&lines)?;
    let [xs, ys, zs] = lines;
    let [nx, ny, nz] = [xs.len() - 1, ys.len() - 1, zs.len() - 1];
    let lower = [xs[0], ys[0], zs[0]];
    let upper = [xs[nx], ys[ny], zs[nz]];
    let mut points = Vec::with_capacity((nx + 1) * (ny + 1) * (nz + 1));
    for &z in zs {
        for &y in ys {
            for &x in xs {
                points.push([x, y, z]);
            }
        }
    }
    let id = |i: usize, j: usize, k: usize| (k * (ny + 1) + j) * (nx + 1) + i;
    let block = match shape {
        Shape::Hexahedron => {
            let mut b = CellBlock::new(CellKind::Hex8);
            for k in 0..nz {
                for j in 0..ny {
                    for i in 0..nx {
                        b.push(
                            &[
                                id(i, j, k),
                                id(i + 1, j, k),
                                id(i + 1, j + 1, k),
                                id(i, j + 1, k),
                                id(i, j, k + 1),
                                id(i + 1, j, k + 1),
                                id(i + 1, j + 1, k + 1),
                                id(i, j + 1, k + 1),
                            ],
                            1,
                        );
                    }
                }
            }
            b
        }
        Shape::Tetrahedron => {
            let mut b = CellBlock::new(CellKind::Tet4);
            const PERMS: [[usize; 3]; 6] = [
                [0, 1, 2],
                [0, 2, 1],
                [1, 0, 2],
                [1, 2, 0],
                [2, 0, 1],
                [2, 1, 0],
            ];
            for k in 0..nz {
                for j in 0..ny {
                    for i in 0..nx {
                        for p in PERMS {
                            // Walk from corner (0,0,0) to (1,1,1) along the axes in order p.
                            let mut c = [0usize; 3];
                            let mut tet = [id(i, j, k); 4];
                            for (s, &axis) in p.iter().enumerate() {
                                c[axis] = 1;
                                tet[s + 1] = id(i + c[0], j + c[1], k + c[2]);
                            }
                            if signed_volume(&points, &tet) < 0.0 {
                                tet.swap(2, 3);
                            }
                            b.push(&tet, 1);
                        }
                    }
                }
            }
            b
        }
        _ => {
            return Err(MeshError::Invalid(format!(
                "a box is meshed with tetrahedra or hexahedra, not {shape:?}"
            )))
        }
    };
    finish(3, points, block, &[lower, upper])
}

/// How the cells along one axis of a generated box are sized, as in
/// OpenFOAM's blockMesh: uniform, a geometric progression given by the
/// ratio of the last cell's size to the first's, or segments
/// `[length_fraction, cell_fraction, ratio]` each graded that way (fractions
/// are normalised, so `[[1, 1, 0.1], [1, 1, 10]]` halves the axis with fine
/// cells in the middle).
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(untagged)]
pub enum Grading {
    #[default]
    #[serde(skip)]
    Uniform,
    Ratio(f64),
    Segments(Vec<[f64; 3]>),
}

impl Grading {
    /// The n + 1 coordinate lines from `lo` to `hi`.
    pub fn lines(&self, lo: f64, hi: f64, n: usize) -> Result<Vec<f64>, MeshError> {
        let segments = match self {
            Grading::Uniform => {
                // a + (b - a) i / n, the generators' lines before grading
                // existed, to the bit.
                return Ok((0..=n)
                    .map(|i| {
                        if i == n {
                            hi
                        } else {
                            lo + (hi - lo) * i as f64 / n as f64
                        }
                    })
                    .collect());
            }
            Grading::Ratio(r) => vec![[1.0, 1.0, *r]],
            Grading::Segments(s) => s.clone(),
        };
        let bad = |what: String| MeshError::Invalid(format!("mesh grading: {what}"));
        if segments.is_empty() {
            return Err(bad("needs at least one segment".into()));
        }
        for s in &segments {
            if !s.iter().all(|v| v.is_finite() && *v > 0.0) {
                return Err(bad(format!(
                    "segment {s:?}: length fraction, cell fraction and ratio must be positive"
                )));
            }
        }
        let length: f64 = segments.iter().map(|s| s[0]).sum();
        let cells: f64 = segments.iter().map(|s| s[1]).sum();
        // Cells per segment: rounded running totals, so they add up to n.
        let mut counts = Vec::with_capacity(segments.len());
        let (mut done, mut share) = (0usize, 0.0);
        for s in &segments {
            share += s[1] / cells;
            let upto = (share * n as f64).round() as usize;
            counts.push(upto.saturating_sub(done));
            done = upto.max(done);
        }
        if let Some(c) = counts.iter().position(|&c| c == 0) {
            return Err(bad(format!(
                "segment {c} gets no cell of the {n} (raise the cell count or its cell fraction)"
            )));
        }
        let mut lines = Vec::with_capacity(n + 1);
        lines.push(lo);
        let mut start = lo;
        for (s, &m) in segments.iter().zip(&counts) {
            let span = (hi - lo) * s[0] / length;
            // Sizes h q^k, k = 0..m, with q^(m-1) = ratio.
            let q = if m > 1 {
                s[2].powf(1.0 / (m - 1) as f64)
            } else {
                1.0
            };
            let sizes: Vec<f64> = (0..m).map(|k| q.powi(k as i32)).collect();
            let total: f64 = sizes.iter().sum();
            let mut x = 0.0;
            for h in &sizes[..m - 1] {
                x += h / total;
                lines.push(start + span * x);
            }
            start += span;
            lines.push(start);
        }
        // The last line is the box's edge exactly, not a rounded sum.
        *lines.last_mut().expect("n >= 1") = hi;
        Ok(lines)
    }
}

fn lower_upper3(lower: &[f64; 2], upper: &[f64; 2]) -> [[f64; 3]; 2] {
    [[lower[0], lower[1], 0.0], [upper[0], upper[1], 0.0]]
}

pub(crate) fn check_box(lower: &[f64], upper: &[f64], n: &[usize]) -> Result<(), MeshError> {
    for d in 0..n.len() {
        if !(upper[d] > lower[d]) {
            return Err(MeshError::Invalid(format!(
                "box upper corner must exceed lower corner in every direction (axis {d}: {} .. {})",
                lower[d], upper[d]
            )));
        }
        if n[d] == 0 {
            return Err(MeshError::Invalid(format!(
                "number of cells along axis {d} must be at least 1"
            )));
        }
    }
    Ok(())
}

fn check_lines(lines: &[&[f64]]) -> Result<(), MeshError> {
    for (d, l) in lines.iter().enumerate() {
        if l.len() < 2 {
            return Err(MeshError::Invalid(format!(
                "number of cells along axis {d} must be at least 1"
            )));
        }
        if let Some(w) = l.windows(2).find(|w| !(w[1] > w[0])) {
            return Err(MeshError::Invalid(format!(
                "coordinate lines along axis {d} must increase ({} then {})",
                w[0], w[1]
            )));
        }
    }
    Ok(())
}

fn signed_volume(p: &[[f64; 3]], t: &[usize; 4]) -> f64 {
    let a = p[t[0]];
    let e = |i: usize| [p[t[i]][0] - a[0], p[t[i]][1] - a[1], p[t[i]][2] - a[2]];
    let (u, v, w) = (e(1), e(2), e(3));
    u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0])
        + u[2] * (v[0] * w[1] - v[1] * w[0])
}

/// Assemble the mesh and tag exterior facets by the box face they lie on.
fn finish(
    dim: usize,
    points: Vec<[f64; 3]>,
    block: CellBlock,
    bounds: &[[f64; 3]; 2],
) -> Result<Mesh, MeshError> {
    let mut mesh = Mesh {
        dim,
        points,
        cells: vec![block],
        ..Default::default()
    };
    mesh.region_names.insert("domain".into(), 1);
    let names: &[&str] = if dim == 2 { &NAMES_2D } else { &NAMES_3D };
    for (t, name) in names.iter().enumerate() {
        mesh.boundary_names.insert(name.to_string(), t as i32 + 1);
    }
    let mut facets = mesh.exterior_facets();
    for b in &mut facets {
        let nn = b.kind.n_nodes();
        for (f, nodes) in b.connectivity.chunks_exact(nn).enumerate() {
            let c = centroid(&mesh.points, nodes);
            let mut tag = 0;
            for d in 0..dim {
                let h = (bounds[1][d] - bounds[0][d]) * 1e-9;
                if (c[d] - bounds[0][d]).abs() < h {
                    tag = 2 * d as i32 + 1;
                } else if (c[d] - bounds[1][d]).abs() < h {
                    tag = 2 * d as i32 + 2;
                }
            }
            b.tags[f] = tag;
        }
    }
    mesh.facets = facets;
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fe::CellValues;

    fn measure(mesh: &Mesh) -> f64 {
        let mut total = 0.0;
        let mut coords = Vec::new();
        for b in &mesh.cells {
            let mut cv = CellValues::with_degree(b.kind, 2);
            for (nodes, _) in b.iter() {
                mesh.gather(nodes, &mut coords);
                cv.reinit(&coords, mesh.dim).unwrap();
                total += cv.jxw.iter().sum::<f64>();
            }
        }
        total
    }

    #[test]
    fn rectangle_area_and_boundaries() {
        for shape in [Shape::Triangle, Shape::Quad] {
            let m = rectangle([0.0, -1.0], [2.0, 1.0], 4, 3, shape).unwrap();
            m.validate().unwrap();
            assert!((measure(&m) - 4.0).abs() < 1e-12);
            assert_eq!(m.boundary_nodes("left").unwrap().len(), 4);
            assert_eq!(m.boundary_nodes("top").unwrap().len(), 5);
            let total: usize = m.facets.iter().map(|b| b.len()).sum();
            assert_eq!(total, 2 * (4 + 3));
            assert!(m.facets.iter().all(|b| b.tags.iter().all(|&t| t > 0)));
        }
    }

    #[test]
    fn box_volume_and_boundaries() {
        for shape in [Shape::Tetrahedron, Shape::Hexahedron] {
            let m = cuboid([0.0; 3], [1.0, 2.0, 3.0], [2, 3, 2], shape).unwrap();
            m.validate().unwrap();
            assert!((measure(&m) - 6.0).abs() < 1e-12, "{shape:?}");
            assert_eq!(m.boundary_nodes("back").unwrap().len(), 3 * 3);
            assert!(m.facets.iter().all(|b| b.tags.iter().all(|&t| t > 0)));
        }
    }

    #[test]
    fn quadratic_upgrade_shares_midpoints() {
        let m = rectangle([0.0, 0.0], [1.0, 1.0], 2, 2, Shape::Triangle).unwrap();
        let q = m.to_quadratic().unwrap();
        // P2 nodes on a structured triangulation: (2n+1)^2.
        assert_eq!(q.n_points(), 25);
        assert_eq!(q.boundary_nodes("bottom").unwrap().len(), 5);
        q.validate().unwrap();
        let mq = rectangle([0.0, 0.0], [1.0, 1.0], 2, 2, Shape::Quad).unwrap();
        assert_eq!(mq.to_quadratic().unwrap().n_points(), 25);
    }

    #[test]
    fn refined_quadratic_mesh_keeps_nodes_area_and_boundaries() {
        for shape in [Shape::Triangle, Shape::Quad] {
            let q = rectangle([0.0, 0.0], [2.0, 1.0], 3, 2, shape)
                .unwrap()
                .to_quadratic()
                .unwrap();
            let r = q.refine_quadratic().unwrap();
            r.validate().unwrap();
            assert_eq!(r.n_points(), q.n_points());
            assert_eq!(r.n_cells(), 4 * q.n_cells());
            assert!((measure(&r) - 2.0).abs() < 1e-12);
            assert_eq!(
                r.boundary_nodes("top").unwrap(),
                q.boundary_nodes("top").unwrap()
            );
            // The same as refining the linear mesh directly (structured case).
            let (nx, ny) = (6, 4);
            let direct = rectangle([0.0, 0.0], [2.0, 1.0], nx, ny, shape).unwrap();
            assert_eq!(r.n_points(), direct.n_points());
        }
    }

    #[test]
    fn bad_boxes_are_rejected() {
        assert!(rectangle([0.0, 0.0], [0.0, 1.0], 2, 2, Shape::Quad).is_err());
        assert!(rectangle([0.0, 0.0], [1.0, 1.0], 0, 2, Shape::Quad).is_err());
        assert!(rectangle([0.0, 0.0], [1.0, 1.0], 2, 2, Shape::Hexahedron).is_err());
    }

    #[test]
    fn graded_lines_follow_the_geometric_progression() {
        // One segment: sizes h, hq, hq^2, hq^3 with q^3 = 8, so h (1 + 2 + 4 + 8) = 1.
        let l = Grading::Ratio(8.0).lines(0.0, 1.0, 4).unwrap();
        let want = [0.0, 1.0 / 15.0, 3.0 / 15.0, 7.0 / 15.0, 1.0];
        for (a, b) in l.iter().zip(want) {
            assert!((a - b).abs() < 1e-15, "{l:?}");
        }
        // Two mirrored segments: fine at the middle, symmetric about it.
        let g = Grading::Segments(vec![[1.0, 1.0, 0.1], [1.0, 1.0, 10.0]]);
        let l = g.lines(-1.0, 1.0, 10).unwrap();
        assert_eq!(l.len(), 11);
        assert!((l[5]).abs() < 1e-15);
        for i in 0..=10 {
            assert!((l[i] + l[10 - i]).abs() < 1e-14, "{l:?}");
        }
        let h: Vec<f64> = l.windows(2).map(|w| w[1] - w[0]).collect();
        assert!((h[4] / h[0] - 0.1).abs() < 1e-12, "{h:?}");
        assert!((h[9] / h[5] - 10.0).abs() < 1e-12, "{h:?}");
        // Uniform is the old a + (b - a) i / n to the bit.
        let l = Grading::Uniform.lines(0.1, 0.7, 3).unwrap();
        assert_eq!(l, vec![0.1, 0.1 + 0.6 / 3.0, 0.1 + 0.6 * 2.0 / 3.0, 0.7]);
    }

    #[test]
    fn bad_gradings_are_rejected() {
        let e = Grading::Segments(vec![[1.0, 1.0, 2.0], [1.0, 0.01, 2.0]])
            .lines(0.0, 1.0, 4)
            .unwrap_err();
        assert!(e.to_string().contains("segment 1 gets no cell"), "{e}");
        assert!(Grading::Ratio(-1.0).lines(0.0, 1.0, 4).is_err());
        assert!(Grading::Segments(vec![]).lines(0.0, 1.0, 4).is_err());
        assert!(rectangle_on_lines(&[0.0, 1.0, 0.5], &[0.0, 1.0], Shape::Quad).is_err());
    }
}
