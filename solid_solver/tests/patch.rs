//! Patch tests: linear displacement and temperature fields are reproduced
//! exactly by P1 and Q1 elements on distorted meshes, in 2D and 3D.

mod common;
use common::*;
use tfsi_mesh::generate::Shape;
use tfsi_solid::ExternalLoads;

fn steady() -> &'static str {
    "[time]\nanalysis = \"steady\"\ndt = 1.0\nend_time = 1.0\n"
}

/// Dirichlet blocks prescribing `d` (one expression per component) and T on
/// every listed boundary.
fn all_dirichlet(names: &[&str], d: &[&str], t: &str) -> String {
    let comps = ["x", "y", "z"];
    let mut s = String::new();
    for name in names {
        s += &format!("[[dirichlet]]\nboundary = \"{name}\"\ntemperature = \"{t}\"\n");
        for (a, e) in d.iter().enumerate() {
            s += &format!("{} = \"{e}\"\n", comps[a]);
        }
    }
    s
}

fn check_displacement_patch(mesh: tfsi_mesh::Mesh, names: &[&str], d: &[&str]) {
    let dim = mesh.dim;
    let body = format!(
        "{}{}{}",
        material(1e9, 0.3, 1e-5),
        steady(),
        all_dirichlet(names, d, "300")
    );
    let exprs: Vec<tfsi_mesh::Expr> = d
        .iter()
        .map(|e| tfsi_mesh::Expr::parse(e).unwrap())
        .collect();
    let mut s = solver(&body, mesh.clone());
    let state = s
        .solve_step(1.0, &ExternalLoads::default())
        .unwrap()
        .clone();
    let mut worst: f64 = 0.0;
    for (p, x) in mesh.points.iter().enumerate() {
        for a in 0..dim {
            worst = worst.max((state.displacement[p * dim + a] - exprs[a].eval(*x, 1.0)).abs());
        }
        assert!((state.temperature[p] - 300.0).abs() < 1e-9);
    }
    assert!(worst < 1e-12, "displacement patch error {worst:e}");
    // The stress of a linear field is constant: every cell agrees.
    let k = s.coefficients();
    let stress = tfsi_solid::output::cell_stress(&mesh, k, &state);
    for c in stress.chunks_exact(6) {
        for (a, b) in c.iter().zip(&stress[..6]) {
            assert!((a - b).abs() < 1e-6 * stress[..6].iter().map(|v| v.abs()).fold(1.0, f64::max));
        }
    }
}

#[test]
fn linear_displacement_exact_p1_q1_2d() {
    for shape in [Shape::Triangle, Shape::Quad] {
        let mut m = square(6, shape);
        perturb(&mut m, 1.0 / 6.0, 0.25, 7);
        check_displacement_patch(
            m,
            &BOUNDARIES_2D,
            &["1e-3 + 2e-3 * x - 1e-3 * y", "-5e-4 + 1e-3 * x + 3e-3 * y"],
        );
    }
}

#[test]
fn linear_displacement_exact_p1_q1_3d() {
    for shape in [Shape::Tetrahedron, Shape::Hexahedron] {
        let mut m = cube(3, shape);
        perturb(&mut m, 1.0 / 3.0, 0.2, 11);
        check_displacement_patch(
            m,
            &BOUNDARIES_3D,
            &[
                "1e-3 * x - 2e-3 * y + 1e-3 * z",
                "2e-3 * y + 4e-4 * z",
                "1e-4 + 1e-3 * x - 1e-3 * z",
            ],
        );
    }
}

#[test]
fn linear_temperature_exact_p1_q1_2d_3d() {
    let cases = [
        (square(6, Shape::Triangle), &BOUNDARIES_2D[..], 1.0 / 6.0),
        (square(6, Shape::Quad), &BOUNDARIES_2D[..], 1.0 / 6.0),
        (cube(3, Shape::Tetrahedron), &BOUNDARIES_3D[..], 1.0 / 3.0),
        (cube(3, Shape::Hexahedron), &BOUNDARIES_3D[..], 1.0 / 3.0),
    ];
    let field = "300 + 10 * x - 5 * y + 2 * z";
    let exact = tfsi_mesh::Expr::parse(field).unwrap();
    for (mut mesh, names, h) in cases {
        perturb(&mut mesh, h, 0.2, 3);
        let zeros: Vec<&str> = vec!["0"; mesh.dim];
        let body = format!(
            "{}{}{}",
            material(1e9, 0.3, 1e-5),
            steady(),
            all_dirichlet(names, &zeros, field)
        );
        let mut s = solver(&body, mesh.clone());
        let state = s.solve_step(1.0, &ExternalLoads::default()).unwrap();
        for (p, x) in mesh.points.iter().enumerate() {
            let e = (state.temperature[p] - exact.eval(*x, 0.0)).abs();
            assert!(e < 1e-10, "temperature patch error {e:e} at node {p}");
        }
    }
}

#[test]
fn heat_flux_into_the_body_gives_the_linear_steady_profile() {
    // k dT/dn = q on the left (n = -x), T = 300 on the right: T = 300 + q (1 - x) / k.
    let mesh = tfsi_mesh::generate::rectangle([0.0, 0.0], [1.0, 0.1], 10, 2, Shape::Quad).unwrap();
    let body = format!(
        "{}{}[[dirichlet]]\nboundary = \"right\"\ntemperature = 300.0\n[[dirichlet]]\nboundary = \"left\"\nx = 0.0\ny = 0.0\n[[heat_flux]]\nboundary = \"left\"\nvalue = 1000.0\n",
        material(1e9, 0.3, 0.0),
        steady()
    );
    let mut s = solver(&body, mesh.clone());
    let state = s.solve_step(1.0, &ExternalLoads::default()).unwrap();
    for (p, x) in mesh.points.iter().enumerate() {
        let exact = 300.0 + 1000.0 * (1.0 - x[0]) / 200.0;
        assert!(
            (state.temperature[p] - exact).abs() < 1e-9,
            "node {p}: {} vs {exact}",
            state.temperature[p]
        );
    }
}
