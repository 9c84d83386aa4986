//! Whether a step's linear system has a unique solution, decided from the
//! Dirichlet data before anything is assembled.
//!
//! Without inertia (`quasi_static`, `steady`) the momentum block is the
//! stiffness K alone, whose null space is the rigid motions of each body:
//! the displacement conditions must remove all of them (2D: translations in
//! x and y and the rotation in the plane, 3D: three translations and three
//! rotations). A steady heat block is the conduction matrix alone, which
//! takes constants to zero: each body needs a temperature condition.
//! Otherwise the factorisation returns an arbitrary rigid motion, or a
//! temperature fixed by round-off, without complaint.

use nalgebra::DMatrix;
use tfsi_mesh::Mesh;

use crate::config::Analysis;
use crate::SolidError;

/// Which component of a node a Dirichlet condition fixes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fixed {
    /// Displacement component 0..dim.
    Displacement(usize),
    Temperature,
}

/// The node `point` names: the mesh node within 1e-6 of the bounding-box
/// diagonal of it, or an error naming the nearest node and its distance.
pub fn point_node(mesh: &Mesh, key: &str, point: &[f64]) -> Result<usize, SolidError> {
    let dim = mesh.dim;
    if point.len() != dim {
        return Err(SolidError::Config(format!(
            "`{key}` needs {dim} coordinates for a {dim}D mesh, got {}",
            point.len()
        )));
    }
    let (lo, hi) = mesh.bounding_box();
    let diagonal = (0..dim)
        .map(|d| (hi[d] - lo[d]).powi(2))
        .sum::<f64>()
        .sqrt();
    let tolerance = 1e-6 * diagonal;
    let distance = |x: &[f64; 3]| {
        (0..dim)
            .map(|d| (x[d] - point[d]).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let (node, nearest) = mesh
        .points
        .iter()
        .enumerate()
        .map(|(p, x)| (p, distance(x)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .ok_or_else(|| SolidError::Config(format!("`{key}`: the mesh has no nodes")))?;
    if nearest <= tolerance {
        return Ok(node);
    }
    let at = &mesh.points[node][..dim];
    Err(SolidError::Config(format!(
        "`{key}` = {point:?} is not at a mesh node: the nearest node, {node} at {at:?}, is \
         {nearest:.3e} m away (a point must lie within {tolerance:.3e} m, 1e-6 of the mesh's \
         bounding-box diagonal)"
    )))
}

/// Refuse a set-up whose step matrix is singular: a steady analysis with a
/// body that has no temperature condition, or an analysis without inertia
/// whose displacement conditions leave a rigid motion of some body free.
/// `fixed` lists every (node, component) a Dirichlet condition prescribes.
pub fn check(mesh: &Mesh, analysis: Analysis, fixed: &[(usize, Fixed)]) -> Result<(), SolidError> {
    if analysis == Analysis::Transient {
        // The mass matrix makes the momentum block definite, the heat
        // capacity the heat block.
        return Ok(());
    }
    let bodies = Bodies::new(mesh);
    if analysis == Analysis::Steady {
        let mut held = vec![false; bodies.count];
        for &(p, what) in fixed {
            if what == Fixed::Temperature {
                if let Some(b) = bodies.of[p] {
                    held[b] = true;
                }
            }
        }
        if let Some(b) = held.iter().position(|h| !h) {
            return Err(SolidError::Config(format!(
                "the steady heat problem has no temperature condition{}, so its temperature is \
                 fixed only up to a constant: add `temperature = ...` to a `[[dirichlet]]` (on a \
                 `boundary` or at a `point`), or choose `time.analysis = \"quasi_static\"`, whose \
                 heat storage holds it",
                bodies.describe(mesh, b)
            )));
        }
    }
    let mut rows: Vec<Vec<(usize, usize)>> = vec![Vec::new(); bodies.count];
    for &(p, what) in fixed {
        if let (Fixed::Displacement(a), Some(b)) = (what, bodies.of[p]) {
            rows[b].push((p, a));
        }
    }
    for (b, rows) in rows.iter().enumerate() {
        let free = free_rigid_modes(mesh, bodies.nodes(b), rows);
        if !free.is_empty() {
            let names: Vec<&str> = free.iter().map(|&m| mode_name(mesh.dim, m)).collect();
            let (list, verb) = match names.len() {
                1 => (names[0].to_string(), "is"),
                n => (
                    format!("{} and {}", names[..n - 1].join(", "), names[n - 1]),
                    "are",
                ),
            };
            let (components, point) = if mesh.dim == 2 {
                ("`x`, `y`", "`point = [x, y]`")
            } else {
                ("`x`, `y`, `z`", "`point = [x, y, z]`")
            };
            return Err(SolidError::Config(format!(
                "the displacement conditions{} leave a rigid motion free: {list} {verb} not \
                 constrained, and `time.analysis = \"{}\"` has no inertia to hold {}; fix \
                 {components} in `[[dirichlet]]` entries on a `boundary` or pin nodes with \
                 {point} (a corner pinned in every component and a second corner in one \
                 removes all rigid motion of a free body)",
                bodies.describe(mesh, b),
                match analysis {
                    Analysis::Steady => "steady",
                    _ => "quasi_static",
                },
                if names.len() == 1 { "it" } else { "them" }
            )));
        }
    }
    Ok(())
}

/// The rigid motions of one body the constrained (node, component) pairs
/// do not remove, as a set of elementary modes (see [`mode_name`]) that
/// identifies them, in mode order; empty when the body is held.
///
/// The modes are the translations and the rotations about the body's
/// centroid, with coordinates scaled by the body's radius so that every
/// entry is in [-1, 1]; the rank of the modes restricted to the constrained
/// pairs comes from the singular values of that (pairs x modes) matrix with
/// a relative threshold.
fn free_rigid_modes(mesh: &Mesh, nodes: &[usize], rows: &[(usize, usize)]) -> Vec<usize> {
    let dim = mesh.dim;
    let k = if dim == 2 { 3 } else { 6 };
    let mut centroid = [0.0; 3];
    for &p in nodes {
        for d in 0..dim {
            centroid[d] += mesh.points[p][d] / nodes.len() as f64;
        }
    }
    let radius = nodes
        .iter()
        .map(|&p| {
            (0..dim)
                .map(|d| (mesh.points[p][d] - centroid[d]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .fold(0.0, f64::max);
    let scale = if radius > 0.0 { 1.0 / radius } else { 1.0 };
    // Zero rows pad the matrix to at least k rows, so that the SVD returns
    // all k right singular vectors.
    let mut a = DMatrix::<f64>::zeros(rows.len().max(k), k);
    for (r, &(p, c)) in rows.iter().enumerate() {
        let x: Vec<f64> = (0..3)
            .map(|d| (mesh.points[p][d] - centroid[d]) * scale)
            .collect();
        for m in 0..k {
            a[(r, m)] = rigid_mode(dim, m, [x[0], x[1], x[2]])[c];
        }
    }
    let svd = a.svd(false, true);
    let v_t = svd.v_t.expect("requested");
    let largest = svd.singular_values.max();
    // Rows of Vᵀ whose singular value is (relatively) zero span the free motions.
    let null: Vec<usize> = (0..k)
        .filter(|&i| !(svd.singular_values[i] > 1e-9 * largest))
        .collect();
    if null.is_empty() {
        return Vec::new();
    }
    // Name them by elementary modes whose coefficients identify a free
    // motion: greedy Gram-Schmidt on the null space's columns, rotations
    // first (x fixed along the bottom leaves the rotation about a point on
    // it free, which reads as "rotation", not as "translation in x").
    let order: Vec<usize> = (dim..k).chain(0..dim).collect();
    let mut basis: Vec<Vec<f64>> = Vec::new();
    let mut chosen = Vec::new();
    for &m in &order {
        let mut c: Vec<f64> = null.iter().map(|&i| v_t[(i, m)]).collect();
        for b in &basis {
            let dot: f64 = c.iter().zip(b).map(|(x, y)| x * y).sum();
            c.iter_mut().zip(b).for_each(|(x, y)| *x -= dot * y);
        }
        let norm = c.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm > 1e-6 {
            c.iter_mut().for_each(|x| *x /= norm);
            basis.push(c);
            chosen.push(m);
        }
        if chosen.len() == null.len() {
            break;
        }
    }
    chosen.sort_unstable();
    chosen
}

/// Rigid mode `m` at the (centred, scaled) position x: translations along
/// the axes first, then rotations (2D: the one in the plane, (-y, x); 3D:
/// about x, y and z, omega x r).
fn rigid_mode(dim: usize, m: usize, x: [f64; 3]) -> [f64; 3] {
    match (dim, m) {
        (_, m) if m < dim => {
            let mut e = [0.0; 3];
            e[m] = 1.0;
            e
        }
        (2, 2) => [-x[1], x[0], 0.0],
        (3, 3) => [0.0, -x[2], x[1]],
        (3, 4) => [x[2], 0.0, -x[0]],
        (3, 5) => [-x[1], x[0], 0.0],
        _ => unreachable!("2D has 3 rigid modes, 3D 6"),
    }
}

fn mode_name(dim: usize, m: usize) -> &'static str {
    match (dim, m) {
        (_, 0) => "translation in x",
        (_, 1) => "translation in y",
        (3, 2) => "translation in z",
        (2, 2) => "rotation in the xy-plane",
        (3, 3) => "rotation about x",
        (3, 4) => "rotation about y",
        (3, 5) => "rotation about z",
        _ => unreachable!("2D has 3 rigid modes, 3D 6"),
    }
}

/// The connected bodies of a mesh (nodes sharing cells): each has its own
/// rigid motions and its own constant temperature.
struct Bodies {
    /// Body of each node; `None` for a node in no cell.
    of: Vec<Option<usize>>,
    /// The nodes of each body.
    members: Vec<Vec<usize>>,
    count: usize,
}

impl Bodies {
    fn new(mesh: &Mesh) -> Self {
        let n = mesh.n_points();
        let mut parent: Vec<usize> = (0..n).collect();
        fn root(parent: &mut [usize], mut p: usize) -> usize {
            while parent[p] != p {
                parent[p] = parent[parent[p]];
                p = parent[p];
            }
            p
        }
        let mut used = vec![false; n];
        for block in &mesh.cells {
            for (nodes, _) in block.iter() {
                let first = root(&mut parent, nodes[0]);
                for &q in nodes {
                    used[q] = true;
                    let r = root(&mut parent, q);
                    if r != first {
                        parent[r] = first;
                    }
                }
            }
        }
        let mut index = vec![usize::MAX; n];
        let mut of = vec![None; n];
        let mut members: Vec<Vec<usize>> = Vec::new();
        for p in 0..n {
            if used[p] {
                let r = root(&mut parent, p);
                if index[r] == usize::MAX {
                    index[r] = members.len();
                    members.push(Vec::new());
                }
                of[p] = Some(index[r]);
                members[index[r]].push(p);
            }
        }
        let count = members.len();
        Bodies { of, members, count }
    }

    fn nodes(&self, b: usize) -> &[usize] {
        &self.members[b]
    }

    /// "" for a mesh of one body, else which body (its size and extent).
    fn describe(&self, mesh: &Mesh, b: usize) -> String {
        if self.count == 1 {
            return String::new();
        }
        let nodes = self.nodes(b);
        let dim = mesh.dim;
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for &p in nodes {
            for d in 0..dim {
                lo[d] = lo[d].min(mesh.points[p][d]);
                hi[d] = hi[d].max(mesh.points[p][d]);
            }
        }
        format!(
            " of body {} of {} (the mesh's {} unconnected parts; this one has {} nodes between \
             {:?} and {:?})",
            b + 1,
            self.count,
            self.count,
            nodes.len(),
            &lo[..dim],
            &hi[..dim]
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tfsi_mesh::generate::{cuboid, rectangle, Shape};

    fn on(mesh: &Mesh, name: &str, what: &[Fixed]) -> Vec<(usize, Fixed)> {
        let nodes = mesh.boundary_nodes(name).unwrap();
        nodes
            .iter()
            .flat_map(|&p| what.iter().map(move |&w| (p, w)))
            .collect()
    }

    fn free(mesh: &Mesh, fixed: &[(usize, Fixed)]) -> Vec<&'static str> {
        let rows: Vec<(usize, usize)> = fixed
            .iter()
            .filter_map(|&(p, w)| match w {
                Fixed::Displacement(a) => Some((p, a)),
                Fixed::Temperature => None,
            })
            .collect();
        let nodes: Vec<usize> = (0..mesh.n_points()).collect();
        free_rigid_modes(mesh, &nodes, &rows)
            .into_iter()
            .map(|m| mode_name(mesh.dim, m))
            .collect()
    }

    use Fixed::{Displacement as D, Temperature as T};

    #[test]
    fn rigid_modes_left_free_in_2d_are_named() {
        let mesh = rectangle([0.0, 0.0], [2.0, 1.0], 4, 2, Shape::Quad).unwrap();
        assert_eq!(
            free(&mesh, &[]),
            [
                "translation in x",
                "translation in y",
                "rotation in the xy-plane"
            ]
        );
        // Rollers on left (x) and bottom (y): held.
        let mut held = on(&mesh, "left", &[D(0)]);
        held.extend(on(&mesh, "bottom", &[D(1)]));
        assert!(free(&mesh, &held).is_empty());
        // x along the bottom: the rotation about a point of it and y are free.
        assert_eq!(
            free(&mesh, &on(&mesh, "bottom", &[D(0)])),
            ["translation in y", "rotation in the xy-plane"]
        );
        // y along the bottom holds y and the rotation.
        assert_eq!(
            free(&mesh, &on(&mesh, "bottom", &[D(1)])),
            ["translation in x"]
        );
        // x on left and right: y free.
        let mut sides = on(&mesh, "left", &[D(0)]);
        sides.extend(on(&mesh, "right", &[D(0)]));
        assert_eq!(free(&mesh, &sides), ["translation in y"]);
        // One node pinned in x and y: the rotation about it.
        assert_eq!(
            free(&mesh, &[(0, D(0)), (0, D(1))]),
            ["rotation in the xy-plane"]
        );
    }

    #[test]
    fn rigid_modes_left_free_in_3d_are_named() {
        let mesh = cuboid([0.0; 3], [1.0, 2.0, 3.0], [2, 2, 2], Shape::Hexahedron).unwrap();
        assert_eq!(free(&mesh, &[]).len(), 6);
        assert!(free(&mesh, &on(&mesh, "bottom", &[D(0), D(1), D(2)])).is_empty());
        assert_eq!(
            free(&mesh, &on(&mesh, "bottom", &[D(2)])),
            ["translation in x", "translation in y", "rotation about z"]
        );
        let mut rollers = on(&mesh, "left", &[D(0)]);
        rollers.extend(on(&mesh, "front", &[D(1)]));
        rollers.extend(on(&mesh, "bottom", &[D(2)]));
        assert!(free(&mesh, &rollers).is_empty());
        assert_eq!(
            free(&mesh, &[(0, D(0)), (0, D(1)), (0, D(2))]),
            ["rotation about x", "rotation about y", "rotation about z"]
        );
    }

    #[test]
    fn a_slender_clamped_beam_is_held() {
        // Aspect ratio 1000: the rotation's entries along the clamped end
        // are 1e-3 of the translations', far above the threshold.
        let mesh = rectangle([0.0, 0.0], [1000.0, 1.0], 1000, 1, Shape::Quad).unwrap();
        assert!(free(&mesh, &on(&mesh, "left", &[D(0), D(1)])).is_empty());
        assert_eq!(
            free(&mesh, &on(&mesh, "left", &[D(0)])),
            ["translation in y"]
        );
    }

    #[test]
    fn each_body_needs_its_own_conditions() {
        let a = rectangle([0.0, 0.0], [1.0, 1.0], 2, 2, Shape::Quad).unwrap();
        let b = rectangle([2.0, 0.0], [3.0, 1.0], 2, 2, Shape::Quad).unwrap();
        let mut mesh = a.clone();
        let offset = mesh.points.len();
        mesh.points.extend(b.points.iter().copied());
        for (block, other) in mesh.cells.iter_mut().zip(&b.cells) {
            block
                .connectivity
                .extend(other.connectivity.iter().map(|p| p + offset));
            block.tags.extend(&other.tags);
        }
        let bottom_a = on(&a, "bottom", &[D(0), D(1), T]);
        let err = check(&mesh, Analysis::Steady, &bottom_a)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("no temperature condition") && err.contains("body 2 of 2"),
            "{err}"
        );
        let mut both = bottom_a.clone();
        both.extend(
            on(&b, "bottom", &[T])
                .into_iter()
                .map(|(p, w)| (p + offset, w)),
        );
        let err = check(&mesh, Analysis::Steady, &both)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("body 2 of 2") && err.contains("translation in x"),
            "{err}"
        );
        assert!(check(&mesh, Analysis::Transient, &[]).is_ok());
    }
}
