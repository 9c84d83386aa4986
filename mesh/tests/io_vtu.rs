//! VTU writer round trips: write with our writer, read back with Python's
//! meshio (an independent reader) and compare points, connectivity, cell
//! types and field values bit for bit.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use tfsi_mesh::generate::{cuboid, rectangle, Shape};
use tfsi_mesh::io::{write_vtu, Field};
use tfsi_mesh::{CellBlock, CellKind, Mesh, MeshError};

/// Reads a VTU with meshio and prints one line per array:
/// `<section> <name> <shape> <hex of little-endian bytes>`, so the Rust side
/// compares exact bit patterns (NaN payloads and -0.0 included).
const MESHIO_DUMP: &str = r#"
import sys, meshio, numpy as np
m = meshio.read(sys.argv[1])
def out(section, name, arr, dt):
    a = np.ascontiguousarray(np.asarray(arr).astype(dt))
    shape = ",".join(map(str, a.shape)) or "-"
    print(section, name, shape, a.tobytes().hex() or "-")
out("points", "-", m.points, "<f8")
for b in m.cells:
    out("cells", b.type, b.data, "<i8")
for k, v in m.point_data.items():
    out("point_data", k, v, "<f8")
for k, v in m.cell_data.items():
    out("cell_data", k, np.concatenate([np.asarray(x) for x in v]), "<f8")
"#;

#[derive(Debug)]
struct Array {
    shape: Vec<usize>,
    bytes: Vec<u8>,
}

impl Array {
    fn f64s(&self) -> Vec<u64> {
        self.bytes
            .chunks_exact(8)
            .map(|c| u64::from_le_bytes(c.try_into().unwrap()))
            .collect()
    }
    fn i64s(&self) -> Vec<i64> {
        self.bytes
            .chunks_exact(8)
            .map(|c| i64::from_le_bytes(c.try_into().unwrap()))
            .collect()
    }
}

#[derive(Debug, Default)]
struct MeshioView {
    points: Option<Array>,
    /// meshio cell blocks in file order: (type name, connectivity).
    cells: Vec<(String, Array)>,
    point_data: BTreeMap<String, Array>,
    cell_data: BTreeMap<String, Array>,
}

fn meshio_available() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import meshio, numpy"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ok {
        if std::env::var_os("CI").is_some() {
            panic!(
                "meshio is required for the VTU round-trip tests under CI: run the \
                 README's test command `scripts/test.sh`, which installs it \
                 (or `pip install meshio`)"
            );
        }
        eprintln!("SKIPPED: meshio not installed (pip install meshio)");
    }
    ok
}

fn read_with_meshio(path: &Path) -> MeshioView {
    let out = Command::new("python3")
        .args(["-c", MESHIO_DUMP])
        .arg(path)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "meshio failed to read {}:\n{}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let mut view = MeshioView::default();
    for line in String::from_utf8(out.stdout).unwrap().lines() {
        let parts: Vec<&str> = line.split(' ').collect();
        assert_eq!(parts.len(), 4, "unexpected meshio dump line: {line}");
        let shape = if parts[2] == "-" {
            vec![]
        } else {
            parts[2].split(',').map(|s| s.parse().unwrap()).collect()
        };
        let hex = if parts[3] == "-" { "" } else { parts[3] };
        let bytes = (0..hex.len() / 2)
            .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap())
            .collect();
        let a = Array { shape, bytes };
        match parts[0] {
            "points" => view.points = Some(a),
            "cells" => view.cells.push((parts[1].to_string(), a)),
            "point_data" => {
                view.point_data.insert(parts[1].to_string(), a);
            }
            "cell_data" => {
                view.cell_data.insert(parts[1].to_string(), a);
            }
            s => panic!("unknown section {s}"),
        }
    }
    view
}

fn out_path(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("io_vtu");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn meshio_type(kind: CellKind) -> &'static str {
    match kind {
        CellKind::Tri3 => "triangle",
        CellKind::Tri6 => "triangle6",
        CellKind::Quad4 => "quad",
        CellKind::Quad9 => "quad9",
        CellKind::Tet4 => "tetra",
        CellKind::Hex8 => "hexahedron",
        k => panic!("no volume kind {k:?}"),
    }
}

/// Values with awkward bit patterns, cycled through every field.
const AWKWARD: [f64; 8] = [
    0.1,
    -0.0,
    f64::NAN,
    f64::MIN_POSITIVE / 3.0, // subnormal
    1e308,
    -f64::INFINITY,
    std::f64::consts::PI,
    -2.5e-300,
];

fn field_values(n: usize, seed: f64) -> Vec<f64> {
    (0..n)
        .map(|i| {
            if i % 5 == 0 {
                AWKWARD[(i / 5) % AWKWARD.len()]
            } else {
                seed * (i as f64).sin()
            }
        })
        .collect()
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Write `mesh` with a scalar and a dim-vector point field and a scalar and
/// a 3-component cell field, read back with meshio and compare everything.
fn round_trip(name: &str, mut mesh: Mesh) {
    if !meshio_available() {
        return;
    }
    // Two regions so the region array is not constant.
    mesh.tag_region("inclusion", 7, |x| x[0] < 0.5);
    let np = mesh.n_points();
    let nc = mesh.n_cells();
    let dim = mesh.dim;
    let temperature = field_values(np, 273.15);
    let velocity = field_values(np * dim, 0.05);
    let fraction = field_values(nc, 1.0);
    let stress = field_values(nc * 3, 6.9e10);
    let path = out_path(&format!("{name}.vtu"));
    write_vtu(
        &path,
        &mesh,
        &[
            Field::point("temperature", 1, &temperature),
            Field::point("velocity", dim, &velocity),
            Field::cell("solid_fraction", 1, &fraction),
            Field::cell("stress", 3, &stress),
        ],
    )
    .unwrap();

    let view = read_with_meshio(&path);

    let points = view.points.as_ref().expect("points");
    assert_eq!(points.shape, vec![np, 3]);
    let expected: Vec<f64> = mesh.points.iter().flatten().copied().collect();
    assert_eq!(points.f64s(), bits(&expected), "{name}: points");

    // meshio merges consecutive cells of one type; our blocks are uniform.
    let mut blocks = mesh.cells.iter().filter(|b| !b.is_empty());
    assert_eq!(
        view.cells.len(),
        mesh.cells.iter().filter(|b| !b.is_empty()).count(),
        "{name}: number of cell blocks"
    );
    for (ty, conn) in &view.cells {
        let b = blocks.next().unwrap();
        assert_eq!(ty, meshio_type(b.kind), "{name}: cell type");
        assert_eq!(conn.shape, vec![b.len(), b.kind.n_nodes()]);
        let expected: Vec<i64> = b.connectivity.iter().map(|&n| n as i64).collect();
        assert_eq!(conn.i64s(), expected, "{name}: connectivity of {ty}");
    }

    let t = &view.point_data["temperature"];
    assert_eq!(t.shape, vec![np]);
    assert_eq!(t.f64s(), bits(&temperature), "{name}: temperature");

    let v = &view.point_data["velocity"];
    assert_eq!(v.shape, vec![np, 3], "{name}: vectors are 3-component");
    let mut padded = Vec::new();
    for p in velocity.chunks_exact(dim) {
        padded.extend_from_slice(p);
        if dim == 2 {
            padded.push(0.0);
        }
    }
    assert_eq!(v.f64s(), bits(&padded), "{name}: velocity");

    let f = &view.cell_data["solid_fraction"];
    assert_eq!(f.shape, vec![nc]);
    assert_eq!(f.f64s(), bits(&fraction), "{name}: solid_fraction");
    let s = &view.cell_data["stress"];
    assert_eq!(s.shape, vec![nc, 3]);
    assert_eq!(s.f64s(), bits(&stress), "{name}: stress");

    let regions: Vec<f64> = mesh.iter_cells().map(|(_, _, _, t)| t as f64).collect();
    assert!(regions.contains(&7.0) && regions.contains(&1.0));
    assert_eq!(
        view.cell_data["region"].f64s(),
        bits(&regions),
        "{name}: region"
    );

    check_vtk_node_order(name, &view);
}

/// VTK's documented node order (vtkQuadraticTriangle, vtkBiQuadraticQuad):
/// vertices first, then the midpoints of edges (0,1), (1,2), (2,0|3), (3,0),
/// and for the biquadratic quad the centre last. Checked on the coordinates
/// meshio read back, so our Gmsh-ordered kinds are what ParaView expects.
fn check_vtk_node_order(name: &str, view: &MeshioView) {
    let pts: Vec<f64> = view
        .points
        .as_ref()
        .unwrap()
        .f64s()
        .into_iter()
        .map(f64::from_bits)
        .collect();
    let p = |i: i64| &pts[3 * i as usize..3 * i as usize + 3];
    let mid = |a: &[f64], b: &[f64]| {
        [
            0.5 * (a[0] + b[0]),
            0.5 * (a[1] + b[1]),
            0.5 * (a[2] + b[2]),
        ]
    };
    let close = |a: &[f64], b: &[f64]| (0..3).all(|d| (a[d] - b[d]).abs() < 1e-12);
    for (ty, conn) in &view.cells {
        let (nv, nn) = match ty.as_str() {
            "triangle6" => (3, 6),
            "quad9" => (4, 9),
            _ => continue,
        };
        for c in conn.i64s().chunks_exact(nn) {
            for e in 0..nv {
                let m = mid(p(c[e]), p(c[(e + 1) % nv]));
                assert!(close(p(c[nv + e]), &m), "{name}: {ty} edge node {e}");
            }
            if ty == "quad9" {
                let centre: Vec<f64> = (0..3)
                    .map(|d| (0..4).map(|v| p(c[v])[d]).sum::<f64>() / 4.0)
                    .collect();
                assert!(close(p(c[8]), &centre), "{name}: quad9 centre node");
            }
        }
    }
}

fn tri() -> Mesh {
    rectangle([0.0, 0.0], [1.0, 0.5], 3, 2, Shape::Triangle).unwrap()
}

fn quad() -> Mesh {
    rectangle([0.0, 0.0], [1.0, 0.5], 3, 2, Shape::Quad).unwrap()
}

#[test]
fn tri3_round_trip() {
    round_trip("tri3", tri());
}

#[test]
fn quad4_round_trip() {
    round_trip("quad4", quad());
}

#[test]
fn tri6_round_trip() {
    round_trip("tri6", tri().to_quadratic().unwrap());
}

#[test]
fn quad9_round_trip() {
    round_trip("quad9", quad().to_quadratic().unwrap());
}

#[test]
fn tet4_round_trip() {
    round_trip(
        "tet4",
        cuboid([0.0; 3], [1.0, 0.5, 0.25], [2, 2, 1], Shape::Tetrahedron).unwrap(),
    );
}

#[test]
fn hex8_round_trip() {
    round_trip(
        "hex8",
        cuboid([0.0; 3], [1.0, 0.5, 0.25], [2, 2, 1], Shape::Hexahedron).unwrap(),
    );
}

/// Triangles and quads in one mesh: two blocks, one file.
#[test]
fn mixed_tri_quad_round_trip() {
    let mut mesh = quad();
    // Split the quads of the top row into triangles.
    let quads = mesh.cells.remove(0);
    let mut q = CellBlock::new(CellKind::Quad4);
    let mut t = CellBlock::new(CellKind::Tri3);
    for (n, tag) in quads.iter() {
        let top = n.iter().all(|&i| mesh.points[i][1] >= 0.25 - 1e-12);
        if top {
            t.push(&[n[0], n[1], n[2]], tag);
            t.push(&[n[0], n[2], n[3]], tag);
        } else {
            q.push(n, tag);
        }
    }
    assert!(!q.is_empty() && !t.is_empty());
    mesh.cells = vec![q, t];
    mesh.validate().unwrap();
    round_trip("mixed", mesh);
}

#[test]
fn wrong_field_size_names_the_field() {
    let mesh = tri();
    let _ = std::fs::remove_file(out_path("bad.vtu"));
    let short = vec![0.0; mesh.n_points() * 2 - 1];
    let err = write_vtu(
        &out_path("bad.vtu"),
        &mesh,
        &[Field::point("displacement", 2, &short)],
    )
    .unwrap_err();
    match &err {
        MeshError::Invalid(msg) => assert!(msg.contains("displacement"), "{msg}"),
        e => panic!("expected Invalid, got {e:?}"),
    }
    let cells = vec![0.0; mesh.n_cells() + 1];
    let err = write_vtu(
        &out_path("bad.vtu"),
        &mesh,
        &[Field::cell("solid_fraction", 1, &cells)],
    )
    .unwrap_err();
    assert!(err.to_string().contains("solid_fraction"), "{err}");
    assert!(!out_path("bad.vtu").exists(), "nothing written on error");
}

#[test]
fn unwritable_path_is_an_io_error_naming_it() {
    let mesh = tri();
    let path = out_path("no_such_dir").join("x.vtu");
    match write_vtu(&path, &mesh, &[]).unwrap_err() {
        MeshError::Io { path: p, .. } => assert!(p.contains("no_such_dir"), "{p}"),
        e => panic!("expected Io, got {e:?}"),
    }
}

#[test]
fn reserved_and_duplicate_names_are_rejected() {
    let mesh = tri();
    let c = vec![0.0; mesh.n_cells()];
    let p = vec![0.0; mesh.n_points()];
    let err = write_vtu(&out_path("dup.vtu"), &mesh, &[Field::cell("region", 1, &c)]).unwrap_err();
    assert!(err.to_string().contains("region"), "{err}");
    let err = write_vtu(
        &out_path("dup.vtu"),
        &mesh,
        &[Field::point("T", 1, &p), Field::point("T", 1, &p)],
    )
    .unwrap_err();
    assert!(err.to_string().contains("`T`"), "{err}");
    // The same name at points and cells is fine (different VTK sections).
    write_vtu(
        &out_path("dup.vtu"),
        &mesh,
        &[Field::point("T", 1, &p), Field::cell("T", 1, &c)],
    )
    .unwrap();
}
