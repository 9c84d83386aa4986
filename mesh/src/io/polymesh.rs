//! OpenFOAM polyMesh out: a 2D mesh extruded one cell thick, so that an
//! OpenFOAM fluid runs on the grid the built-in fluid reads from Gmsh.
//!
//! Second-order cells are split into their first-order sub-cells
//! ([`Mesh::refine_quadratic`]): a finite-volume cell per node spacing, the
//! resolution per unknown of the built-in P2/Q2 fluid on the same file.
//! Every boundary edge must carry a named boundary tag; each name becomes
//! a patch (type `patch`, so any boundary condition applies), and the two
//! extruded faces of every cell form the `empty` patch `frontAndBack`.
//!
//! polyMesh's rules (OpenFOAM's primitiveMesh): internal faces first, in
//! upper-triangular order (by owner, then neighbour, owner < neighbour),
//! each face's normal (right-hand rule over its points) pointing out of its
//! owner; then the boundary faces, patch by patch.

use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::path::Path;

use crate::{CellKind, Mesh, MeshError};

/// A cell and one of its edges as the cell runs it (counter-clockwise).
type CellEdge = (usize, [usize; 2]);

/// The empty patch of the extruded faces (the name the case templates use).
pub const FRONT_AND_BACK: &str = "frontAndBack";

/// (file name, contents) of the polyMesh files.
type Files = Vec<(&'static str, String)>;

/// The polyMesh of a 2D mesh extruded one cell thick, built (and so
/// checked) once and written where it is needed.
#[derive(Debug, Clone, PartialEq)]
pub struct PolyMesh {
    /// Finite volumes (the first-order 2D cells).
    pub n_cells: usize,
    /// points, faces, owner, neighbour, boundary.
    files: Files,
}

impl PolyMesh {
    /// `mesh` extruded by `thickness` (m) along z.
    pub fn extruded(mesh: &Mesh, thickness: f64) -> Result<Self, MeshError> {
        let (n_cells, files) = polymesh_files(mesh, thickness)?;
        Ok(PolyMesh { n_cells, files })
    }

    /// Write the files into `dir` (created; usually
    /// `<case>/constant/polyMesh`).
    pub fn write(&self, dir: &Path) -> Result<(), MeshError> {
        let io = |path: &Path, e: std::io::Error| MeshError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        };
        std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        for (name, text) in &self.files {
            let path = dir.join(name);
            std::fs::write(&path, text).map_err(|e| io(&path, e))?;
        }
        Ok(())
    }
}

/// The cell count and the polyMesh files of `mesh` extruded by `thickness`.
fn polymesh_files(mesh: &Mesh, thickness: f64) -> Result<(usize, Files), MeshError> {
    if mesh.dim != 2 {
        return Err(MeshError::Invalid(format!(
            "an OpenFOAM mesh is extruded from a 2D mesh; this one is {}D",
            mesh.dim
        )));
    }
    if !(thickness > 0.0 && thickness.is_finite()) {
        return Err(MeshError::Invalid(format!(
            "extrusion thickness must be positive, got {thickness}"
        )));
    }
    let linear = mesh.refine_quadratic()?;
    let cells = counter_clockwise_cells(&linear)?;

    // Points in use, renumbered in first-use order; z = 0, then z = thickness.
    let mut point_index: HashMap<usize, usize> = HashMap::new();
    let mut used: Vec<usize> = Vec::new();
    let cells: Vec<Vec<usize>> = cells
        .iter()
        .map(|c| {
            c.iter()
                .map(|&p| {
                    *point_index.entry(p).or_insert_with(|| {
                        used.push(p);
                        used.len() - 1
                    })
                })
                .collect()
        })
        .collect();
    let np = used.len();

    // Every edge, keyed by its sorted vertices: (cell, edge as the cell runs it).
    let mut edges: BTreeMap<(usize, usize), Vec<CellEdge>> = BTreeMap::new();
    for (c, nodes) in cells.iter().enumerate() {
        for k in 0..nodes.len() {
            let (a, b) = (nodes[k], nodes[(k + 1) % nodes.len()]);
            edges
                .entry((a.min(b), a.max(b)))
                .or_default()
                .push((c, [a, b]));
        }
    }

    // Boundary edges by patch name, from the mesh's named facet tags.
    let mut tag_of_edge: HashMap<(usize, usize), i32> = HashMap::new();
    for block in &linear.facets {
        for (nodes, tag) in block.iter() {
            let (Some(&a), Some(&b)) = (point_index.get(&nodes[0]), point_index.get(&nodes[1]))
            else {
                continue;
            };
            tag_of_edge.insert((a.min(b), a.max(b)), tag);
        }
    }
    let names: HashMap<i32, &str> = linear
        .boundary_names
        .iter()
        .map(|(n, &t)| (t, n.as_str()))
        .collect();

    let mut internal: Vec<(usize, usize, [usize; 2])> = Vec::new();
    let mut boundary: BTreeMap<&str, Vec<CellEdge>> = BTreeMap::new();
    let mut unnamed: Vec<[f64; 3]> = Vec::new();
    for (key, sides) in &edges {
        match sides.as_slice() {
            [(c, e)] => match tag_of_edge.get(key).and_then(|t| names.get(t)) {
                Some(name) => boundary.entry(name).or_default().push((*c, *e)),
                None => unnamed.push(linear.points[used[key.0]]),
            },
            [(c0, e0), (c1, _)] => {
                let (owner, neighbour, edge) = if c0 < c1 {
                    (*c0, *c1, *e0)
                } else {
                    (*c1, *c0, [e0[1], e0[0]])
                };
                internal.push((owner, neighbour, edge));
            }
            more => {
                return Err(MeshError::Invalid(format!(
                    "edge at ({:.6}, {:.6}) belongs to {} cells",
                    linear.points[used[key.0]][0],
                    linear.points[used[key.0]][1],
                    more.len()
                )))
            }
        }
    }
    if let Some(p) = unnamed.first() {
        return Err(MeshError::Invalid(format!(
            "{} boundary edges have no named boundary tag (one at ({:.6}, {:.6})); every boundary of an OpenFOAM mesh is a named patch: give them a Physical Curve in Gmsh",
            unnamed.len(),
            p[0],
            p[1]
        )));
    }
    internal.sort_unstable_by_key(|&(o, n, _)| (o, n));

    // Faces: the side quad of edge (a, b) run counter-clockwise by its owner
    // is (a, b, b', a') (primes at z = thickness): its normal points out.
    let side = |[a, b]: [usize; 2]| vec![a, b, b + np, a + np];
    let mut faces: Vec<Vec<usize>> = Vec::new();
    let mut owner: Vec<usize> = Vec::new();
    let mut neighbour: Vec<usize> = Vec::new();
    for &(o, n, e) in &internal {
        faces.push(side(e));
        owner.push(o);
        neighbour.push(n);
    }
    let mut patches: Vec<(&str, &str, usize, usize)> = Vec::new();
    for (name, mut list) in boundary {
        list.sort_unstable_by_key(|&(c, e)| (c, e));
        patches.push((name, "patch", faces.len(), list.len()));
        for (c, e) in list {
            faces.push(side(e));
            owner.push(c);
        }
    }
    // Front and back: z = 0 clockwise seen from +z (normal -z), z =
    // thickness counter-clockwise (normal +z).
    patches.push((FRONT_AND_BACK, "empty", faces.len(), 2 * cells.len()));
    for (c, nodes) in cells.iter().enumerate() {
        faces.push(nodes.iter().rev().copied().collect());
        owner.push(c);
        faces.push(nodes.iter().map(|&p| p + np).collect());
        owner.push(c);
    }

    let note = format!(
        "nPoints:{} nCells:{} nFaces:{} nInternalFaces:{}",
        2 * np,
        cells.len(),
        faces.len(),
        internal.len()
    );
    let mut points = String::new();
    let _ = writeln!(points, "{}\n(", 2 * np);
    for z in [0.0, thickness] {
        for &p in &used {
            let x = linear.points[p];
            let _ = writeln!(points, "({:?} {:?} {z:?})", x[0], x[1]);
        }
    }
    points.push_str(")\n");
    let mut face_text = String::new();
    let _ = writeln!(face_text, "{}\n(", faces.len());
    for f in &faces {
        let list: Vec<String> = f.iter().map(usize::to_string).collect();
        let _ = writeln!(face_text, "{}({})", f.len(), list.join(" "));
    }
    face_text.push_str(")\n");
    let labels = |v: &[usize]| {
        let mut s = String::new();
        let _ = writeln!(s, "{}\n(", v.len());
        for x in v {
            let _ = writeln!(s, "{x}");
        }
        s.push_str(")\n");
        s
    };
    let mut bnd = String::new();
    let _ = writeln!(bnd, "{}\n(", patches.len());
    for (name, kind, start, n) in &patches {
        let _ = writeln!(
            bnd,
            "    {name}\n    {{\n        type {kind};\n        inGroups 1({kind});\n        nFaces {n};\n        startFace {start};\n    }}"
        );
    }
    bnd.push_str(")\n");
    let files = vec![
        ("points", header("vectorField", "points", None) + &points),
        ("faces", header("faceList", "faces", None) + &face_text),
        (
            "owner",
            header("labelList", "owner", Some(&note)) + &labels(&owner),
        ),
        (
            "neighbour",
            header("labelList", "neighbour", Some(&note)) + &labels(&neighbour),
        ),
        (
            "boundary",
            header("polyBoundaryMesh", "boundary", None) + &bnd,
        ),
    ];
    Ok((cells.len(), files))
}

fn header(class: &str, object: &str, note: Option<&str>) -> String {
    let note = note.map_or(String::new(), |n| format!("    note        \"{n}\";\n"));
    format!(
        "FoamFile\n{{\n    version     2.0;\n    format      ascii;\n    class       {class};\n{note}    location    \"constant/polyMesh\";\n    object      {object};\n}}\n// written by tfsi-mesh (io::polymesh)\n\n"
    )
}

/// The vertex lists of the first-order 2D cells, each counter-clockwise.
fn counter_clockwise_cells(mesh: &Mesh) -> Result<Vec<Vec<usize>>, MeshError> {
    // A valid mesh has no inverted cell: 2D cells run counter-clockwise.
    mesh.validate()?;
    let mut out = Vec::with_capacity(mesh.n_cells());
    for (c, kind, nodes, _) in mesh.iter_cells() {
        if !matches!(kind, CellKind::Tri3 | CellKind::Quad4) {
            return Err(MeshError::Invalid(format!(
                "cell {c} is a {}; an OpenFOAM mesh is extruded from triangles and quadrilaterals",
                kind.name()
            )));
        }
        out.push(nodes.to_vec());
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::{rectangle, Shape};

    /// The entries of a written list: the lines between its `(` and `)`.
    fn entries(text: &str) -> impl Iterator<Item = &str> {
        text[text.find("\n\n").unwrap()..]
            .lines()
            .skip_while(|l| !l.starts_with('('))
            .skip(1)
            .take_while(|l| !l.starts_with(')'))
    }

    fn parse_list<T: std::str::FromStr>(text: &str) -> Vec<T> {
        entries(text)
            .map(|l| l.trim().parse().ok().unwrap())
            .collect()
    }

    fn parse_faces(text: &str) -> Vec<Vec<usize>> {
        entries(text)
            .map(|l| {
                let inner = &l[l.find('(').unwrap() + 1..l.len() - 1];
                inner.split(' ').map(|x| x.parse().unwrap()).collect()
            })
            .collect()
    }

    fn parse_points(text: &str) -> Vec<[f64; 3]> {
        entries(text)
            .map(|l| {
                let v: Vec<f64> = l[1..l.len() - 1]
                    .split(' ')
                    .map(|x| x.parse().unwrap())
                    .collect();
                [v[0], v[1], v[2]]
            })
            .collect()
    }

    /// Area vector of a planar polygon (right-hand rule over its points).
    fn area_vector(points: &[[f64; 3]], face: &[usize]) -> [f64; 3] {
        let mut s = [0.0; 3];
        for k in 0..face.len() {
            let a = points[face[k]];
            let b = points[face[(k + 1) % face.len()]];
            s[0] += 0.5 * (a[1] * b[2] - a[2] * b[1]);
            s[1] += 0.5 * (a[2] * b[0] - a[0] * b[2]);
            s[2] += 0.5 * (a[0] * b[1] - a[1] * b[0]);
        }
        s
    }

    /// On a Q2 rectangle split into Q4 sub-cells and on a P2 one split into
    /// triangles: every cell is closed (its faces' outward area vectors sum
    /// to zero, which fails if any face points the wrong way), the cell
    /// volumes add up to the extruded rectangle's, internal faces are
    /// upper-triangular, and the patches are the rectangle's four sides
    /// plus frontAndBack with the right face counts.
    #[test]
    fn extruded_cells_are_closed_and_ordered_as_openfoam_requires() {
        for (shape, cells_per_q2) in [(Shape::Quad, 4), (Shape::Triangle, 8)] {
            let (nx, ny, t) = (3, 2, 0.05);
            let mesh = rectangle([0.0, 0.0], [1.5, 1.0], nx, ny, shape)
                .and_then(|m| m.to_quadratic())
                .unwrap();
            let poly = PolyMesh::extruded(&mesh, t).unwrap();
            assert_eq!(poly.n_cells, nx * ny * cells_per_q2);
            let files: HashMap<_, _> = poly.files.into_iter().collect();
            let points = parse_points(&files["points"]);
            let faces = parse_faces(&files["faces"]);
            let owner: Vec<usize> = parse_list(&files["owner"]);
            let neighbour: Vec<usize> = parse_list(&files["neighbour"]);
            let n_cells = nx * ny * cells_per_q2;
            assert_eq!(owner.len(), faces.len());
            assert_eq!(owner.iter().max().unwrap() + 1, n_cells);
            // Upper-triangular internal faces.
            for k in 0..neighbour.len() {
                assert!(owner[k] < neighbour[k]);
                if k > 0 {
                    assert!((owner[k - 1], neighbour[k - 1]) < (owner[k], neighbour[k]));
                }
            }
            // Closed cells, and their volumes by the divergence theorem.
            let mut closure = vec![[0.0; 3]; n_cells];
            let mut volume = vec![0.0; n_cells];
            for (f, face) in faces.iter().enumerate() {
                let s = area_vector(&points, face);
                let centre = face.iter().fold([0.0; 3], |mut c, &p| {
                    (0..3).for_each(|d| c[d] += points[p][d] / face.len() as f64);
                    c
                });
                let flux: f64 = (0..3).map(|d| s[d] * centre[d]).sum::<f64>() / 3.0;
                for d in 0..3 {
                    closure[owner[f]][d] += s[d];
                }
                volume[owner[f]] += flux;
                if f < neighbour.len() {
                    for d in 0..3 {
                        closure[neighbour[f]][d] -= s[d];
                    }
                    volume[neighbour[f]] -= flux;
                }
            }
            for (c, s) in closure.iter().enumerate() {
                assert!(
                    s.iter().all(|x| x.abs() < 1e-14),
                    "{shape:?} cell {c}: {s:?}"
                );
                assert!(volume[c] > 0.0, "{shape:?} cell {c} volume {}", volume[c]);
            }
            let total: f64 = volume.iter().sum();
            assert!((total - 1.5 * 1.0 * t).abs() < 1e-12, "{total}");
            // Patches: the sides (2 sub-edges per Q2 edge) and frontAndBack.
            let bnd = &files["boundary"];
            for (name, n) in [
                ("bottom", 2 * nx),
                ("top", 2 * nx),
                ("left", 2 * ny),
                ("right", 2 * ny),
                (FRONT_AND_BACK, 2 * n_cells),
            ] {
                let at = bnd.find(&format!("    {name}\n")).unwrap();
                assert!(
                    bnd[at..].contains(&format!("nFaces {n};")),
                    "{shape:?} {name}: {bnd}"
                );
            }
            assert!(bnd.contains("type empty;"));
        }
    }

    /// A boundary edge without a named tag is refused with its place.
    #[test]
    fn an_unnamed_boundary_edge_is_refused() {
        let mut mesh = rectangle([0.0, 0.0], [1.0, 1.0], 2, 2, Shape::Quad)
            .and_then(|m| m.to_quadratic())
            .unwrap();
        let left = mesh.boundary_tag("left").unwrap();
        for block in &mut mesh.facets {
            let nn = block.kind.n_nodes();
            let keep: Vec<bool> = block.tags.iter().map(|&t| t != left).collect();
            block.connectivity = block
                .connectivity
                .chunks_exact(nn)
                .zip(&keep)
                .filter(|(_, &k)| k)
                .flat_map(|(c, _)| c.to_vec())
                .collect();
            block.tags.retain(|&t| t != left);
        }
        let err = PolyMesh::extruded(&mesh, 0.1).unwrap_err().to_string();
        assert!(
            err.contains("4 boundary edges have no named boundary tag"),
            "{err}"
        );
    }
}
