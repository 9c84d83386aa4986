//! Gmsh MSH 4.1 reader against the fixtures in tests/data (hand-written
//! ones from make_fixtures.py, Gmsh-generated ones from the .geo files).
//! Expected counts for the generated files were read with Gmsh's own API;
//! areas, volumes and boundary integrals are exact geometric values.

use std::path::{Path, PathBuf};

use tfsi_mesh::fe::CellValues;
use tfsi_mesh::io::read_msh;
use tfsi_mesh::{CellKind, Mesh, MeshError};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn read(name: &str) -> Mesh {
    read_msh(&data(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// Total measure of the cells with region `tag` (all cells if None).
fn measure(mesh: &Mesh, tag: Option<i32>) -> f64 {
    let mut total = 0.0;
    let mut coords = Vec::new();
    for b in &mesh.cells {
        let mut cv = CellValues::with_degree(b.kind, 2);
        for (nodes, t) in b.iter() {
            if tag.is_some_and(|want| want != t) {
                continue;
            }
            mesh.gather(nodes, &mut coords);
            cv.reinit(&coords, mesh.dim).unwrap();
            total += cv.jxw.iter().sum::<f64>();
        }
    }
    total
}

/// (integral of n ds, integral of x.n ds) over the facets of a boundary.
fn boundary_integrals(mesh: &Mesh, name: &str) -> ([f64; 3], f64) {
    let (n_ds, xn_ds, _) = boundary_measures(mesh, name);
    (n_ds, xn_ds)
}

/// ∫ n ds, ∫ x·n ds and ∫ ds over the named boundary.
fn boundary_measures(mesh: &Mesh, name: &str) -> ([f64; 3], f64, f64) {
    let mut n_ds = [0.0; 3];
    let mut xn_ds = 0.0;
    let mut length = 0.0;
    let mut coords = Vec::new();
    for (kind, nodes) in mesh.boundary_facets(name).unwrap() {
        let mut cv = CellValues::with_degree(kind, 2);
        mesh.gather(nodes, &mut coords);
        cv.reinit(&coords, mesh.dim).unwrap();
        for q in 0..cv.n_points() {
            let (n, x, w) = (cv.normal[q], cv.x[q], cv.jxw[q]);
            length += w;
            for d in 0..3 {
                n_ds[d] += n[d] * w;
                xn_ds += x[d] * n[d] * w;
            }
        }
    }
    (n_ds, xn_ds, length)
}

fn assert_vec_close(a: [f64; 3], b: [f64; 3], what: &str) {
    for d in 0..3 {
        assert!((a[d] - b[d]).abs() < 1e-12, "{what}: {a:?} vs {b:?}");
    }
}

fn coords_of(mesh: &Mesh, nodes: &[usize]) -> Vec<[f64; 3]> {
    nodes.iter().map(|&n| mesh.points[n]).collect()
}

fn io_reason(err: MeshError) -> (String, String) {
    match err {
        MeshError::Io { path, reason } => (path, reason),
        e => panic!("expected MeshError::Io, got {e:?}"),
    }
}

#[test]
fn unit_square_of_triangles() {
    let m = read("square_tri.msh");
    assert_eq!(m.dim, 2);
    assert_eq!(m.n_points(), 5);
    assert_eq!(m.cells.len(), 1);
    assert_eq!(m.cells[0].kind, CellKind::Tri3);
    assert_eq!(m.cells[0].tags, vec![10; 4]);
    assert_eq!(m.region_names.get("fluid"), Some(&10));
    assert_eq!(m.region_names.len(), 1);
    let names: Vec<(&str, i32)> = m
        .boundary_names
        .iter()
        .map(|(k, &v)| (k.as_str(), v))
        .collect();
    // The point group "corner" is neither a region nor a boundary.
    assert_eq!(
        names,
        vec![("bottom", 1), ("left", 4), ("right", 2), ("top", 3)]
    );
    assert_eq!(m.facets.len(), 1);
    assert_eq!(m.facets[0].kind, CellKind::Line2);
    assert_eq!(m.facets[0].len(), 4);
    assert!((measure(&m, None) - 1.0).abs() < 1e-14);
    // Node tags 1..5 in file order become indices 0..4.
    assert_eq!(m.points[4], [0.5, 0.5, 0.0]);
    assert_eq!(m.boundary_nodes("left").unwrap(), vec![0, 3]);
    assert_eq!(m.boundary_nodes("bottom").unwrap(), vec![0, 1]);
    for (name, normal) in [
        ("left", [-1.0, 0.0, 0.0]),
        ("right", [1.0, 0.0, 0.0]),
        ("bottom", [0.0, -1.0, 0.0]),
        ("top", [0.0, 1.0, 0.0]),
    ] {
        assert_vec_close(boundary_integrals(&m, name).0, normal, name);
    }
}

#[test]
fn all_clockwise_triangles_are_reoriented() {
    let cw = read("square_tri_cw.msh");
    // Reversing [a, c, b] gives [a, b, c]: exactly the counter-clockwise file.
    assert_eq!(cw, read("square_tri.msh"));
}

#[test]
fn mixed_orientation_names_the_cell_and_file() {
    let (path, reason) = io_reason(read_msh(&data("square_tri_mixed.msh")).unwrap_err());
    assert!(path.ends_with("square_tri_mixed.msh"), "{path}");
    assert!(reason.contains("cell 2"), "{reason}");
    assert!(reason.contains("Gmsh element 8"), "{reason}");
    assert!(reason.contains("clockwise"), "{reason}");
}

#[test]
fn two_dimensional_mesh_must_lie_in_z0() {
    let (path, reason) = io_reason(read_msh(&data("square_tri_z.msh")).unwrap_err());
    assert!(path.ends_with("square_tri_z.msh"), "{path}");
    assert!(
        reason.contains("node 5") && reason.contains("0.25"),
        "{reason}"
    );
}

#[test]
fn mixed_triangles_and_quads_with_out_of_order_node_tags() {
    let m = read("mixed_tri_quad.msh");
    assert_eq!(m.dim, 2);
    assert_eq!(m.n_points(), 6);
    let kinds: Vec<(CellKind, usize)> = m.cells.iter().map(|b| (b.kind, b.len())).collect();
    assert_eq!(kinds, vec![(CellKind::Quad4, 1), (CellKind::Tri3, 2)]);
    assert_eq!(m.cells[0].tags, vec![1]);
    assert_eq!(m.cells[1].tags, vec![2, 2]);
    // The first node block lists tags 6, 5, 4: file order, not tag order.
    assert_eq!(m.points[0], [0.0, 1.0, 0.0]);
    // The quad is the unit square [0,1]^2 whatever the numbering.
    assert_eq!(
        coords_of(&m, m.cells[0].nodes(0)),
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0]
        ]
    );
    let solid = m.region_tag("solid").unwrap();
    let fluid = m.region_tag("fluid").unwrap();
    assert!((measure(&m, Some(solid)) - 1.0).abs() < 1e-14);
    assert!((measure(&m, Some(fluid)) - 1.0).abs() < 1e-14);
    assert!((measure(&m, None) - 2.0).abs() < 1e-14);

    // walls = bottom and top, two curves each: all six nodes.
    assert_eq!(m.boundary_nodes("walls").unwrap().len(), 6);
    for (name, x) in [("inlet", 0.0), ("interface", 1.0), ("outlet", 2.0)] {
        let nodes = m.boundary_nodes(name).unwrap();
        assert_eq!(nodes.len(), 2, "{name}");
        assert!(nodes.iter().all(|&n| m.points[n][0] == x), "{name}");
    }
    assert_vec_close(boundary_integrals(&m, "inlet").0, [-1.0, 0.0, 0.0], "inlet");
    assert_vec_close(
        boundary_integrals(&m, "outlet").0,
        [1.0, 0.0, 0.0],
        "outlet",
    );
    // Bottom and top normals cancel: the walls integrate to zero.
    assert_vec_close(boundary_integrals(&m, "walls").0, [0.0; 3], "walls");
}

#[test]
fn tetrahedral_unit_cube() {
    let m = read("tet_box.msh");
    assert_eq!(m.dim, 3);
    assert_eq!(m.n_points(), 8);
    assert_eq!(m.cells.len(), 1);
    assert_eq!((m.cells[0].kind, m.cells[0].len()), (CellKind::Tet4, 6));
    assert_eq!(m.region_names.get("solid"), Some(&31));
    assert!(m.cells[0].tags.iter().all(|&t| t == 31));
    assert!((measure(&m, None) - 1.0).abs() < 1e-14);
    assert_eq!(m.facets[0].kind, CellKind::Tri3);
    assert_eq!(m.facets[0].len(), 4);
    let bottom = m.boundary_nodes("bottom").unwrap();
    assert_eq!(bottom.len(), 4);
    assert!(bottom.iter().all(|&n| m.points[n][2] == 0.0));
    // The file lists the bottom triangles with inward normals; the reader
    // orients every boundary facet outward.
    let (n_ds, _) = boundary_integrals(&m, "bottom");
    assert_vec_close(n_ds, [0.0, 0.0, -1.0], "bottom");
    let (n_ds, _) = boundary_integrals(&m, "top");
    assert_vec_close(n_ds, [0.0, 0.0, 1.0], "top");
}

fn check_rect_quad9(m: &Mesh) {
    assert_eq!(m.dim, 2);
    assert_eq!(m.n_points(), 57);
    assert_eq!(m.cells.len(), 1);
    assert_eq!((m.cells[0].kind, m.cells[0].len()), (CellKind::Quad9, 11));
    assert!(m.cells[0].tags.iter().all(|&t| t == 7));
    assert_eq!(m.region_names.get("plate"), Some(&7));
    assert_eq!(m.facets.len(), 1);
    assert_eq!((m.facets[0].kind, m.facets[0].len()), (CellKind::Line3, 12));
    assert!((measure(m, None) - 2.0).abs() < 1e-13);
    for (name, count, normal, length) in [
        ("bottom", 9, [0.0, -1.0, 0.0], 2.0),
        ("right", 5, [1.0, 0.0, 0.0], 1.0),
        ("top", 9, [0.0, 1.0, 0.0], 2.0),
        ("left", 5, [-1.0, 0.0, 0.0], 1.0),
    ] {
        assert_eq!(m.boundary_nodes(name).unwrap().len(), count, "{name}");
        let expected = normal.map(|c| c * length);
        assert_vec_close(boundary_integrals(m, name).0, expected, name);
    }
}

#[test]
fn gmsh_generated_quad9_ascii() {
    check_rect_quad9(&read("rect_quad9_ascii.msh"));
}

#[test]
fn gmsh_generated_quad9_binary_matches_ascii() {
    let bin = read("rect_quad9_binary.msh");
    check_rect_quad9(&bin);
    let ascii = read("rect_quad9_ascii.msh");
    assert_eq!(bin.cells, ascii.cells);
    assert_eq!(bin.facets, ascii.facets);
    assert_eq!(bin.boundary_names, ascii.boundary_names);
    // ASCII coordinates carry 16 significant digits, binary all 17.
    for (a, b) in ascii.points.iter().zip(&bin.points) {
        for d in 0..3 {
            assert!((a[d] - b[d]).abs() <= 4.0 * f64::EPSILON, "{a:?} vs {b:?}");
        }
    }
}

#[test]
fn gmsh_generated_clockwise_disc() {
    let m = read("disc_cw.msh");
    assert_eq!(m.n_points(), 41);
    assert_eq!((m.cells[0].kind, m.cells[0].len()), (CellKind::Tri3, 64));
    // Straight triangles on 16 rim nodes: the inscribed 16-gon.
    let r: f64 = 0.5;
    let n = 16.0;
    let polygon = 0.5 * n * r * r * (2.0 * std::f64::consts::PI / n).sin();
    assert!((measure(&m, None) - polygon).abs() < 1e-12);
    let rim = m.boundary_nodes("rim").unwrap();
    assert_eq!(rim.len(), 16);
    for &i in &rim {
        let p = m.points[i];
        assert!(((p[0] * p[0] + p[1] * p[1]).sqrt() - r).abs() < 1e-12);
    }
    // Divergence theorem, div x = 2: the closed rim gives 2 * area when its
    // normals point outward (and -2 * area if they pointed in).
    let (n_ds, xn_ds) = boundary_integrals(&m, "rim");
    assert_vec_close(n_ds, [0.0; 3], "closed rim");
    assert!((xn_ds - 2.0 * polygon).abs() < 1e-12, "{xn_ds}");
}

#[test]
fn unsupported_element_type_names_type_and_file() {
    let (path, reason) = io_reason(read_msh(&data("prism.msh")).unwrap_err());
    assert!(path.ends_with("prism.msh"), "{path}");
    assert!(reason.contains("element type 6"), "{reason}");
    assert!(reason.contains("not supported"), "{reason}");
}

#[test]
fn missing_file_is_an_io_error_naming_it() {
    let (path, reason) = io_reason(read_msh(&data("no_such_mesh.msh")).unwrap_err());
    assert!(path.ends_with("no_such_mesh.msh"), "{path}");
    assert!(!reason.is_empty());
}

#[test]
fn malformed_files_are_errors_not_panics() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("io_gmsh");
    std::fs::create_dir_all(&dir).unwrap();

    // Not an MSH file at all.
    let (path, reason) = io_reason(read_msh(&data("rect_quad9.geo")).unwrap_err());
    assert!(path.ends_with("rect_quad9.geo"));
    assert!(reason.contains("not a Gmsh MSH file"), "{reason}");

    // MSH 2.2 header.
    let old = dir.join("old.msh");
    std::fs::write(&old, "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n").unwrap();
    let (_, reason) = io_reason(read_msh(&old).unwrap_err());
    assert!(reason.contains("2.2") && reason.contains("4.1"), "{reason}");

    // Truncated halfway, ASCII and binary.
    for name in ["square_tri.msh", "rect_quad9_binary.msh"] {
        let bytes = std::fs::read(data(name)).unwrap();
        let cut = dir.join(format!("cut_{name}"));
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let (path, reason) = io_reason(read_msh(&cut).unwrap_err());
        assert!(path.ends_with(&format!("cut_{name}")), "{path}");
        assert!(!reason.is_empty());
        // The message stays short (no hex dump of the rest of the file).
        assert!(reason.len() < 400, "{reason}");
    }
}

/// Benchmark 4's rocks tag only their clamped bases; `untagged_boundary`
/// names the rest, the wetted faces. Their length is the trapezoids'
/// perimeter less the bases: per bottom rock (0.6 m base, 0.2 m top, 0.25 m
/// high) 0.2 + 2 sqrt(0.2^2 + 0.25^2), per top rock (0.20 m high)
/// 0.2 + 2 sqrt(0.2^2 + 0.2^2).
#[test]
fn untagged_boundary_names_the_rocks_wetted_faces() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../cases/asperities/asperities_coarse.msh");
    let mut m = read_msh(&path).unwrap();
    let base_length = boundary_measures(&m, "base").2;
    let added = m.name_untagged_boundary("wetted").unwrap();
    let wetted_length = boundary_measures(&m, "wetted").2;
    let expected =
        2.0 * (0.2 + 2.0 * (0.2f64.hypot(0.25))) + 2.0 * (0.2 + 2.0 * (0.2f64.hypot(0.2)));
    assert!(added > 0);
    assert!(
        (wetted_length - expected).abs() < 1e-12,
        "wetted {wetted_length} m, expected {expected} m"
    );
    assert!(
        (base_length - 4.0 * 0.6).abs() < 1e-12,
        "base {base_length} m changed"
    );
    // The two boundaries meet only at the rocks' 8 base corners.
    let base = m.boundary_nodes("base").unwrap();
    let wetted = m.boundary_nodes("wetted").unwrap();
    assert_eq!(
        wetted
            .iter()
            .filter(|n| base.binary_search(n).is_ok())
            .count(),
        8
    );
    // A taken name, and a mesh with nothing left to name, are errors.
    let taken = m.name_untagged_boundary("base").unwrap_err().to_string();
    assert!(
        taken.contains("already has a boundary of that name"),
        "{taken}"
    );
    let none = m.name_untagged_boundary("rest").unwrap_err().to_string();
    assert!(none.contains("every exterior facet"), "{none}");
}
