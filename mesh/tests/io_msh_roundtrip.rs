//! Generated meshes written as MSH 4.1 ASCII (by a minimal writer here) and
//! read back must come out identical: every kind the reader supports, on
//! meshes larger than the fixtures. The ignored test at the end is the
//! I/O benchmark recorded in docs/performance.md.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use tfsi_mesh::generate::{cuboid, rectangle, Shape};
use tfsi_mesh::io::{read_msh, write_vtu, Field};
use tfsi_mesh::Mesh;

/// MSH 4.1 ASCII with one entity per tag: entity (dim, t) is in physical
/// group t. Node tags are 1-based point indices; blocks are listed with the
/// highest dimension first, so the file order differs from Gmsh's.
fn to_msh(mesh: &Mesh) -> String {
    let dim = mesh.dim as i32;
    let mut region_tags: Vec<i32> = mesh.cells.iter().flat_map(|b| b.tags.clone()).collect();
    let mut boundary_tags: Vec<i32> = mesh.facets.iter().flat_map(|b| b.tags.clone()).collect();
    region_tags.sort_unstable();
    region_tags.dedup();
    boundary_tags.sort_unstable();
    boundary_tags.dedup();

    let mut s = String::from("$MeshFormat\n4.1 0 8\n$EndMeshFormat\n");
    let names: Vec<(i32, &String, &i32)> = mesh
        .region_names
        .iter()
        .map(|(n, t)| (dim, n, t))
        .chain(mesh.boundary_names.iter().map(|(n, t)| (dim - 1, n, t)))
        .collect();
    let _ = writeln!(s, "$PhysicalNames\n{}", names.len());
    for (d, n, t) in names {
        let _ = writeln!(s, "{d} {t} \"{n}\"");
    }
    s.push_str("$EndPhysicalNames\n$Entities\n");
    let mut counts = [0usize; 4];
    counts[dim as usize] = region_tags.len();
    counts[dim as usize - 1] = boundary_tags.len();
    let _ = writeln!(s, "{} {} {} {}", counts[0], counts[1], counts[2], counts[3]);
    for d in 1..=3 {
        let tags = if d == dim {
            &region_tags
        } else if d == dim - 1 {
            &boundary_tags
        } else {
            continue;
        };
        for t in tags {
            let _ = writeln!(s, "{t} 0 0 0 0 0 0 1 {t} 0");
        }
    }
    s.push_str("$EndEntities\n");

    let n = mesh.n_points();
    let _ = writeln!(s, "$Nodes\n1 {n} 1 {n}\n{dim} {} 0 {n}", region_tags[0]);
    for i in 1..=n {
        let _ = writeln!(s, "{i}");
    }
    for p in &mesh.points {
        // `{:?}` prints the shortest text that parses back to the same f64.
        let _ = writeln!(s, "{:?} {:?} {:?}", p[0], p[1], p[2]);
    }
    s.push_str("$EndNodes\n");

    // One element block per (dimension, kind, tag).
    let mut blocks = Vec::new();
    for (d, set) in [(dim, &mesh.cells), (dim - 1, &mesh.facets)] {
        for b in set.iter() {
            let tags = if d == dim {
                &region_tags
            } else {
                &boundary_tags
            };
            for &t in tags {
                let els: Vec<&[usize]> = b.iter().filter(|x| x.1 == t).map(|x| x.0).collect();
                if !els.is_empty() {
                    blocks.push((d, t, b.kind.gmsh_type(), els));
                }
            }
        }
    }
    let total: usize = blocks.iter().map(|b| b.3.len()).sum();
    let _ = writeln!(s, "$Elements\n{} {total} 1 {total}", blocks.len());
    let mut tag = 0;
    for (d, t, ty, els) in blocks {
        let _ = writeln!(s, "{d} {t} {ty} {}", els.len());
        for nodes in els {
            tag += 1;
            let _ = write!(s, "{tag}");
            for &i in nodes {
                let _ = write!(s, " {}", i + 1);
            }
            s.push('\n');
        }
    }
    s.push_str("$EndElements\n");
    s
}

fn tmp(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("io_msh_roundtrip");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn round_trip(name: &str, mut mesh: Mesh) {
    // A second region so region tags are exercised.
    mesh.tag_region("inclusion", 5, |x| x[0] > 0.6);
    let path = tmp(&format!("{name}.msh"));
    std::fs::write(&path, to_msh(&mesh)).unwrap();
    let back = read_msh(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
    // Facet blocks come back grouped by kind, in tag order within a kind.
    let mut expected = mesh.clone();
    for b in &mut expected.facets {
        let nn = b.kind.n_nodes();
        let mut f: Vec<(i32, Vec<usize>)> =
            b.iter().map(|(n, t)| (t, n.to_vec())).collect::<Vec<_>>();
        f.sort_by_key(|x| x.0);
        b.tags = f.iter().map(|x| x.0).collect();
        b.connectivity = f.into_iter().flat_map(|x| x.1).collect();
        assert_eq!(b.connectivity.len(), nn * b.tags.len());
    }
    for b in &mut expected.cells {
        let mut c: Vec<(i32, Vec<usize>)> = b.iter().map(|(n, t)| (t, n.to_vec())).collect();
        c.sort_by_key(|x| x.0);
        b.tags = c.iter().map(|x| x.0).collect();
        b.connectivity = c.into_iter().flat_map(|x| x.1).collect();
    }
    assert_eq!(back.dim, expected.dim, "{name}");
    assert_eq!(back.points, expected.points, "{name}: points bit for bit");
    assert_eq!(back.cells, expected.cells, "{name}: cells");
    // The generators orient facets outward, and so does the reader.
    assert_eq!(back.facets, expected.facets, "{name}: facets");
    assert_eq!(back.region_names, expected.region_names, "{name}");
    assert_eq!(back.boundary_names, expected.boundary_names, "{name}");
}

#[test]
fn tri3_and_tri6() {
    let m = rectangle([0.0, 0.0], [1.0, 0.7], 6, 5, Shape::Triangle).unwrap();
    round_trip("tri3", m.clone());
    round_trip("tri6", m.to_quadratic().unwrap());
}

#[test]
fn quad4_and_quad9() {
    let m = rectangle([-1.0, 0.0], [1.0, 0.3], 7, 3, Shape::Quad).unwrap();
    round_trip("quad4", m.clone());
    round_trip("quad9", m.to_quadratic().unwrap());
}

#[test]
fn tet4_and_hex8() {
    let n = [3, 2, 2];
    round_trip(
        "tet4",
        cuboid([0.0; 3], [1.0, 0.5, 0.5], n, Shape::Tetrahedron).unwrap(),
    );
    round_trip(
        "hex8",
        cuboid([0.0; 3], [1.0, 0.5, 0.5], n, Shape::Hexahedron).unwrap(),
    );
}

/// Release benchmark for docs/performance.md:
/// `cargo test --release -p tfsi-mesh --test io_msh_roundtrip -- --ignored --nocapture`
#[test]
#[ignore]
fn bench_io() {
    let m = rectangle([0.0, 0.0], [1.0, 1.0], 500, 500, Shape::Quad).unwrap();
    let (np, nc) = (m.n_points(), m.n_cells());
    let t = vec![1.0; np];
    let v = vec![0.5; 2 * np];
    let f = vec![0.25; nc];
    let fields = [
        Field::point("temperature", 1, &t),
        Field::point("velocity", 2, &v),
        Field::cell("solid_fraction", 1, &f),
    ];
    let path = tmp("bench.vtu");
    let reps = 5;
    let start = Instant::now();
    for _ in 0..reps {
        write_vtu(&path, &m, &fields).unwrap();
    }
    let dt = start.elapsed().as_secs_f64() / reps as f64;
    let mb = std::fs::metadata(&path).unwrap().len() as f64 / 1e6;
    println!(
        "write_vtu: {np} points, {nc} quad4 cells, 3 fields: {:.1} ms per file, {mb:.1} MB, {:.0} MB/s",
        dt * 1e3,
        mb / dt
    );

    let m = rectangle([0.0, 0.0], [1.0, 1.0], 300, 300, Shape::Triangle).unwrap();
    let path = tmp("bench.msh");
    std::fs::write(&path, to_msh(&m)).unwrap();
    let mb = std::fs::metadata(&path).unwrap().len() as f64 / 1e6;
    let start = Instant::now();
    let mut cells = 0;
    for _ in 0..reps {
        cells = read_msh(&path).unwrap().n_cells();
    }
    let dt = start.elapsed().as_secs_f64() / reps as f64;
    println!(
        "read_msh (ASCII): {} points, {cells} tri3 cells: {:.1} ms per file, {mb:.1} MB, {:.0} MB/s",
        m.n_points(),
        dt * 1e3,
        mb / dt
    );
}
