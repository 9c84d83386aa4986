//! Manufactured solution: u_x = u_y = sin(pi x) sin(pi y) on the unit square
//! with the matching body force; the L2 error of P1 and Q1 falls at order 2.

mod common;
use common::*;
use tfsi_mesh::fe::CellValues;
use tfsi_mesh::generate::Shape;
use tfsi_solid::ExternalLoads;

fn l2_error(n: usize, shape: Shape) -> f64 {
    let (e, nu) = (1e3, 0.3);
    let lambda = e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu));
    let mu = e / (2.0 * (1.0 + nu));
    // b = -div sigma / rho with rho = 1:
    // div sigma_x = -2 pi^2 mu s + (lambda + mu) pi^2 (cos(pi x) cos(pi y) - s).
    let b = format!(
        "2 * PI^2 * {mu} * sin(PI*x)*sin(PI*y) - ({lambda} + {mu}) * PI^2 * (cos(PI*x)*cos(PI*y) - sin(PI*x)*sin(PI*y))"
    );
    let mut body = format!(
        "[material]\ndensity = 1.0\nyoungs_modulus = {e}\npoisson_ratio = {nu}\nthermal_conductivity = 1.0\nspecific_heat = 1.0\nreference_temperature = 300.0\n\
         [body_force]\nvalue = [\"{b}\", \"{b}\"]\n[time]\nanalysis = \"steady\"\ndt = 1.0\nend_time = 1.0\n"
    );
    for name in BOUNDARIES_2D {
        body += &format!(
            "[[dirichlet]]\nboundary = \"{name}\"\nx = 0.0\ny = 0.0\ntemperature = 300.0\n"
        );
    }
    let mesh = square(n, shape);
    let mut s = solver(&body, mesh.clone());
    let state = s.solve_step(1.0, &ExternalLoads::default()).unwrap();
    let mut err2 = 0.0;
    let mut coords = Vec::new();
    for block in &mesh.cells {
        let mut cv = CellValues::with_degree(block.kind, 6);
        for (nodes, _) in block.iter() {
            mesh.gather(nodes, &mut coords);
            cv.reinit(&coords, 2).unwrap();
            for q in 0..cv.n_points() {
                let x = cv.x[q];
                let exact =
                    (std::f64::consts::PI * x[0]).sin() * (std::f64::consts::PI * x[1]).sin();
                for a in 0..2 {
                    let uh: f64 = nodes
                        .iter()
                        .enumerate()
                        .map(|(i, &p)| cv.n(q, i) * state.displacement[p * 2 + a])
                        .sum();
                    err2 += cv.jxw[q] * (uh - exact).powi(2);
                }
            }
        }
    }
    err2.sqrt()
}

#[test]
fn manufactured_solution_converges_at_order_two() {
    for shape in [Shape::Triangle, Shape::Quad] {
        let errors: Vec<f64> = [8, 16, 32].iter().map(|&n| l2_error(n, shape)).collect();
        let rates: Vec<f64> = errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
        eprintln!("{shape:?}: L2 errors {errors:?}, rates {rates:.3?}");
        for r in rates {
            assert!(r > 1.9 && r < 2.2, "{shape:?} rate {r}");
        }
    }
}
