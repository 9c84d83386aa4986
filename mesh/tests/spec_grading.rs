//! A generated mesh with `grading` or `rotation` in its TOML spec: the cell
//! sizes follow the requested progression and the mesh covers the box
//! exactly; a rotated rectangle keeps its area and its sides' names.

use std::path::Path;
use tfsi_mesh::spec::MeshSpec;

fn load(text: &str) -> Result<tfsi_mesh::Mesh, String> {
    let spec: MeshSpec = toml::from_str(text).map_err(|e| e.to_string())?;
    spec.load(Path::new(".")).map_err(|e| e.to_string())
}

#[test]
fn a_rectangle_graded_towards_an_interior_line() {
    // y in [0, 0.03]: 20 cells up to y = 0.02 growing fine towards it (last
    // cell 1/50 of the first), 10 above growing coarse away from it.
    let m = load(
        r#"
        generator = "rectangle"
        lower = [0.0, 0.0]
        upper = [0.01, 0.03]
        cells = [2, 30]
        shape = "quad"
        grading = [1.0, [[2, 2, 0.02], [1, 1, 50.0]]]
        "#,
    )
    .unwrap();
    let mut ys: Vec<f64> = m.points.iter().map(|p| p[1]).collect();
    ys.sort_by(f64::total_cmp);
    ys.dedup();
    assert_eq!(ys.len(), 31);
    assert_eq!((ys[0], ys[30]), (0.0, 0.03));
    assert!(
        (ys[20] - 0.02).abs() < 1e-15,
        "the segments meet at y = 0.02: {}",
        ys[20]
    );
    let h: Vec<f64> = ys.windows(2).map(|w| w[1] - w[0]).collect();
    assert!((h[19] / h[0] - 0.02).abs() < 1e-10);
    assert!((h[29] / h[20] - 50.0).abs() < 1e-8);
    // Quads cover the box: total area.
    let area: f64 = m.cells[0]
        .iter()
        .map(|(n, _)| {
            let p: Vec<[f64; 3]> = n.iter().map(|&i| m.points[i]).collect();
            (p[1][0] - p[0][0]) * (p[3][1] - p[0][1])
        })
        .sum();
    assert!((area - 3e-4).abs() < 1e-18);
}

#[test]
fn a_grading_with_the_wrong_number_of_axes_is_refused() {
    let e = load(
        r#"
        generator = "rectangle"
        lower = [0.0, 0.0]
        upper = [1.0, 1.0]
        cells = [2, 2]
        shape = "quad"
        grading = [2.0]
        "#,
    )
    .unwrap_err();
    assert!(e.contains("`grading` needs 2 entries"), "{e}");
}

#[test]
fn a_rotated_rectangle_keeps_its_area_and_its_sides() {
    // 30 degrees about the centre (1, 0.5) of [0, 2] x [0, 1].
    let m = load(
        r#"
        generator = "rectangle"
        lower = [0.0, 0.0]
        upper = [2.0, 1.0]
        cells = [4, 2]
        shape = "quad"
        rotation = 30.0
        "#,
    )
    .unwrap();
    let (s, c) = 30f64.to_radians().sin_cos();
    let rotated = |x: f64, y: f64| {
        [
            1.0 + c * (x - 1.0) - s * (y - 0.5),
            0.5 + s * (x - 1.0) + c * (y - 0.5),
        ]
    };
    // The lower-left corner and every node of `left` (x = 0) moved rigidly.
    let corner = rotated(0.0, 0.0);
    assert!(m
        .points
        .iter()
        .any(|p| (p[0] - corner[0]).abs() < 1e-14 && (p[1] - corner[1]).abs() < 1e-14));
    let left = m.boundary_nodes("left").unwrap();
    assert_eq!(left.len(), 3);
    for &i in &left {
        let p = m.points[i];
        // On the rotated line x = 0: its distance to the centre along the
        // rotated x axis is -1.
        let along = c * (p[0] - 1.0) + s * (p[1] - 0.5);
        assert!((along + 1.0).abs() < 1e-14, "left node {p:?}");
    }
    // Quads stay parallelograms of the same area: |cross| of two edges.
    let area: f64 = m.cells[0]
        .iter()
        .map(|(n, _)| {
            let p: Vec<[f64; 3]> = n.iter().map(|&i| m.points[i]).collect();
            let (a, b) = (
                [p[1][0] - p[0][0], p[1][1] - p[0][1]],
                [p[3][0] - p[0][0], p[3][1] - p[0][1]],
            );
            (a[0] * b[1] - a[1] * b[0]).abs()
        })
        .sum();
    assert!((area - 2.0).abs() < 1e-13, "area {area}");
}

#[test]
fn rotation_is_refused_for_boxes() {
    let e = load(
        r#"
        generator = "box"
        lower = [0.0, 0.0, 0.0]
        upper = [1.0, 1.0, 1.0]
        cells = [1, 1, 1]
        shape = "hexahedron"
        rotation = 10.0
        "#,
    )
    .unwrap_err();
    assert!(e.contains("rotates rectangles only"), "{e}");
}
