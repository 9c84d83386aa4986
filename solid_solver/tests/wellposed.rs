//! Set-ups whose step matrix is singular are refused when the solver is
//! built, with one message naming the missing condition; point constraints
//! pin single nodes, which is how a free block loses its rigid motion.

mod common;
use common::*;
use tfsi_mesh::generate::{rectangle, Shape};
use tfsi_solid::{ExternalLoads, SolidConfig, SolidSolver};

const E: f64 = 70e9;
const NU: f64 = 0.3;
const ALPHA: f64 = 2.3e-5;

fn time(analysis: &str) -> String {
    format!("[time]\nanalysis = \"{analysis}\"\ndt = 1.0\nend_time = 1.0\n")
}

/// The error `SolidSolver::new` gives for `body` on `mesh`.
fn refusal(body: &str, mesh: tfsi_mesh::Mesh) -> String {
    match SolidSolver::new(config(body), mesh) {
        Ok(_) => panic!("accepted a singular set-up:\n{body}"),
        Err(e) => e.to_string(),
    }
}

const HELD: &str =
    "[[dirichlet]]\nboundary = \"left\"\nx = 0.0\n[[dirichlet]]\nboundary = \"bottom\"\ny = 0.0\n";

#[test]
fn a_steady_solid_without_a_temperature_condition_is_refused() {
    let body = format!("{}{}{HELD}", material(E, NU, ALPHA), time("steady"));
    let err = refusal(&body, square(3, Shape::Quad));
    assert!(
        err.contains("steady heat problem has no temperature condition")
            && err.contains("`temperature = ...`")
            && err.contains("[[dirichlet]]"),
        "{err}"
    );
    // One temperature anywhere holds it, at a point too.
    let body = format!("{body}[[dirichlet]]\npoint = [1.0, 1.0]\ntemperature = 320.0\n");
    let mut s = solver(&body, square(3, Shape::Quad));
    let state = s.solve_step(1.0, &ExternalLoads::default()).unwrap();
    assert!(state.temperature.iter().all(|t| (t - 320.0).abs() < 1e-9));
}

#[test]
fn displacement_conditions_that_leave_rigid_motion_free_are_refused() {
    let temperature = "[[dirichlet]]\nboundary = \"top\"\ntemperature = 300.0\n";
    for analysis in ["quasi_static", "steady"] {
        let base = format!("{}{}{temperature}", material(E, NU, ALPHA), time(analysis));
        let err = refusal(&base, square(3, Shape::Quad));
        assert!(
            err.contains(
                "translation in x, translation in y and rotation in the xy-plane are not constrained"
            ) && err.contains(analysis),
            "{err}"
        );
        // x along the bottom holds x only: the rotation about a point of it
        // and the translation in y stay free.
        let body = format!("{base}[[dirichlet]]\nboundary = \"bottom\"\nx = 0.0\n");
        let err = refusal(&body, square(3, Shape::Triangle));
        assert!(
            err.contains("translation in y and rotation in the xy-plane are not constrained"),
            "{err}"
        );
        // One corner pinned: the rotation about it.
        let body = format!("{base}[[dirichlet]]\npoint = [0.0, 0.0]\nx = 0.0\ny = 0.0\n");
        let err = refusal(&body, square(3, Shape::Quad));
        assert!(
            err.contains("rotation in the xy-plane is not constrained") && err.contains("point"),
            "{err}"
        );
        assert!(!err.contains("translation"), "{err}");
        solver(&format!("{base}{HELD}"), square(3, Shape::Quad));
    }
    // 3D: rollers under the block only.
    let body = format!(
        "{}{}[[dirichlet]]\nboundary = \"bottom\"\nz = 0.0\ntemperature = 300.0\n",
        material(E, NU, ALPHA),
        time("quasi_static")
    );
    let err = refusal(&body, cube(2, Shape::Hexahedron));
    assert!(
        err.contains("translation in x, translation in y and rotation about z are not constrained"),
        "{err}"
    );
    // Inertia holds a transient body: nothing to refuse.
    let body = format!("{}{}", material(E, NU, ALPHA), time("transient"));
    solver(&body, square(3, Shape::Quad));
}

#[test]
fn a_dirichlet_entry_names_a_boundary_or_a_point() {
    let head = format!("{}{}", material(E, NU, ALPHA), time("transient"));
    let text = |entry: &str| {
        format!(
            "[mesh]\ngenerator = \"rectangle\"\nlower = [0.0, 0.0]\nupper = [1.0, 1.0]\ncells = [1, 1]\nshape = \"quad\"\n{head}[[dirichlet]]\n{entry}"
        )
    };
    let err = SolidConfig::from_toml(&text("boundary = \"left\"\npoint = [0.0, 0.0]\nx = 0.0\n"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("`dirichlet[0]` gives both `boundary` and `point`"),
        "{err}"
    );
    let err = SolidConfig::from_toml(&text("x = 0.0\n"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("`dirichlet[0]` needs `boundary = \"name\"` or `point = [x, y]`"),
        "{err}"
    );
    let err = refusal(
        &format!("{head}[[dirichlet]]\npoint = [0.0, 0.0, 0.0]\nx = 0.0\n"),
        square(2, Shape::Quad),
    );
    assert!(
        err.contains("`dirichlet[0].point` needs 2 coordinates"),
        "{err}"
    );
}

#[test]
fn a_point_that_is_not_at_a_node_is_refused_naming_the_nearest() {
    let body = format!(
        "{}{}[[dirichlet]]\npoint = [0.5, 0.26]\nx = 0.0\n",
        material(E, NU, ALPHA),
        time("transient")
    );
    // Nodes every 0.25: the nearest is (0.5, 0.25), 0.01 away.
    let err = refusal(&body, square(4, Shape::Quad));
    assert!(
        err.contains("`dirichlet[0].point` = [0.5, 0.26] is not at a mesh node")
            && err.contains("at [0.5, 0.25]")
            && err.contains("1.000e-2 m away"),
        "{err}"
    );
    // Within the tolerance (1e-6 of the diagonal) it is the node.
    let body = body.replace("0.26", "0.2500000001");
    solver(&body, square(4, Shape::Quad));
}

/// A block with no boundary constraint, heated uniformly by dT: a corner
/// pinned in x and y and the other bottom corner in y take out the rigid
/// motion and leave it free to expand. Plane strain: eps_xx = eps_yy =
/// (1 + nu) alpha dT, so the node at (x, y) moves by that times (x, y)
/// from the pinned corner, and the opposite corner by it times the size.
#[test]
fn a_block_pinned_at_two_corners_expands_freely() {
    let (lx, ly, dt_heat) = (2.0, 1.0, 40.0);
    let (x0, y0) = (1.0, -0.5);
    let t = 300.0 + dt_heat;
    for shape in [Shape::Quad, Shape::Triangle] {
        let mesh = rectangle([x0, y0], [x0 + lx, y0 + ly], 4, 2, shape).unwrap();
        // The temperature is held at every node (the sides and the three
        // inner nodes), so the thermo-elastic heating of the expansion
        // cannot move it.
        let mut body = format!("{}{}", material(E, NU, ALPHA), time("quasi_static"));
        body += &format!("[initial]\ntemperature = {t}\n");
        for name in BOUNDARIES_2D {
            body += &format!("[[dirichlet]]\nboundary = \"{name}\"\ntemperature = {t}\n");
        }
        for i in 1..4 {
            body += &format!(
                "[[dirichlet]]\npoint = [{}, {}]\ntemperature = {t}\n",
                x0 + 0.5 * i as f64,
                y0 + 0.5
            );
        }
        body += &format!("[[dirichlet]]\npoint = [{x0}, {y0}]\nx = 0.0\ny = 0.0\n");
        body += &format!("[[dirichlet]]\npoint = [{}, {y0}]\ny = 0.0\n", x0 + lx);
        let mut s = solver(&body, mesh.clone());
        let state = s
            .solve_step(1.0, &ExternalLoads::default())
            .unwrap()
            .clone();
        assert!(state.temperature.iter().all(|v| (v - t).abs() < 1e-9));
        let strain = (1.0 + NU) * ALPHA * dt_heat;
        let scale = strain * lx;
        for (p, x) in mesh.points.iter().enumerate() {
            let exact = [strain * (x[0] - x0), strain * (x[1] - y0)];
            for a in 0..2 {
                let d = state.displacement[2 * p + a];
                assert!(
                    (d - exact[a]).abs() < 1e-10 * scale,
                    "{shape:?} node {p} at {x:?}: d_{a} = {d:e}, free expansion {:e}",
                    exact[a]
                );
            }
        }
        let far = mesh
            .points
            .iter()
            .position(|x| (x[0] - x0 - lx).abs() < 1e-12 && (x[1] - y0 - ly).abs() < 1e-12)
            .unwrap();
        let moved = &state.displacement[2 * far..2 * far + 2];
        assert!((moved[0] - strain * lx).abs() < 1e-10 * scale);
        assert!((moved[1] - strain * ly).abs() < 1e-10 * scale);
    }
}
