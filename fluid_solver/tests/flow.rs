//! Navier-Stokes against analytic solutions and published tables.

mod common;
use common::*;
use tfsi_fluid::{FluidSolver, PenaltyData};
use tfsi_mesh::generate::Shape;

/// Plane Poiseuille flow, u = U 4y(H-y)/H^2, dp/dx = -8 mu U / H^2: in the
/// Taylor-Hood space (quadratic velocity, linear pressure) the discrete
/// solution is the exact one, so the error is round-off.
#[test]
fn poiseuille_parabola_and_pressure_drop() {
    poiseuille(Shape::Quad, false);
}

/// The same on triangles: P2/P1 holds the parabola and the linear pressure.
#[test]
fn poiseuille_on_triangles_is_exact() {
    poiseuille(Shape::Triangle, false);
}

/// Momentum SUPG is residual-based: the exact solution's strong residual
/// rho u.grad u - mu lap u + grad p is zero, so the stabilised solution is
/// still the exact one. Fails if the streamline terms miss the pressure
/// gradient or the viscous Laplacian (the parabola's is not zero), at a
/// cell Reynolds number (0.3 x 0.125 / 0.01 = 3.75) where tau |u| / h is 0.3.
#[test]
fn momentum_supg_keeps_poiseuille_exact_on_quads_and_triangles() {
    poiseuille(Shape::Quad, true);
    poiseuille(Shape::Triangle, true);
}

fn poiseuille(shape: Shape, momentum_supg: bool) {
    let (l, h, u_max, mu) = (2.0, 0.5, 0.3, 0.01);
    let cfg = format!(
        r#"
        [solver]
        momentum_supg = {momentum_supg}
        [material]
        density = 1.0
        viscosity = {mu}
        specific_heat = 1.0
        conductivity = 1.0
        [time]
        scheme = "steady"
        [boundary.left]
        velocity = ["{u_max} * 4 * y * ({h} - y) / {h}^2", 0]
        [boundary.right]
        outflow = true
        "#
    );
    let mut f = solver_on(&cfg, [0.0, 0.0], [l, h], 8, 3, shape);
    let r = f.advance(1.0, &PenaltyData::none(f.n_nodes())).unwrap();
    let exact = |x: [f64; 2]| [u_max * 4.0 * x[1] * (h - x[1]) / (h * h), 0.0];
    let err = f.velocity_l2_error(exact);
    assert!(err < 1e-10, "velocity L2 error {err:e}");
    let dpdx = -8.0 * mu * u_max / (h * h);
    // Do-nothing outflow: p = mu du/dx = 0 at x = L.
    let p_err = f.pressure_l2_error(|x| dpdx * (x[0] - l));
    assert!(p_err < 1e-9, "pressure L2 error {p_err:e}");
    let s_in = f.sample([0.0, 0.3]).unwrap();
    let s_out = f.sample([l, 0.3]).unwrap();
    let drop = s_in.pressure - s_out.pressure;
    assert!(
        (drop - (-dpdx * l)).abs() < 1e-9 * (-dpdx * l),
        "pressure drop {drop}"
    );
    assert!(s_out.pressure.abs() < 1e-9);
    eprintln!(
        "poiseuille {shape:?} momentum SUPG {momentum_supg}: {} Picard iterations, velocity error {err:.2e}, pressure error {p_err:.2e}",
        r.picard_iterations
    );
}

fn kovasznay(n: usize, shape: Shape, momentum_supg: bool) -> (f64, f64, usize) {
    let re = 40.0f64;
    let lambda = re / 2.0 - (re * re / 4.0 + 4.0 * std::f64::consts::PI.powi(2)).sqrt();
    let u = format!("1 - exp({lambda} * x) * cos(2 * PI * y)");
    let v = format!("{lambda} / (2 * PI) * exp({lambda} * x) * sin(2 * PI * y)");
    let cfg = format!(
        r#"
        [solver]
        momentum_supg = {momentum_supg}
        [material]
        density = 1.0
        viscosity = {nu}
        specific_heat = 1.0
        conductivity = 1.0
        [time]
        scheme = "steady"
        [boundary.left]
        velocity = ["{u}", "{v}"]
        [boundary.right]
        velocity = ["{u}", "{v}"]
        [boundary.bottom]
        velocity = ["{u}", "{v}"]
        [boundary.top]
        velocity = ["{u}", "{v}"]
        "#,
        nu = 1.0 / re
    );
    let mut f = solver_on(&cfg, [-0.5, -0.5], [1.0, 1.5], 3 * n, 4 * n, shape);
    let r = f.advance(1.0, &PenaltyData::none(f.n_nodes())).unwrap();
    let tau = 2.0 * std::f64::consts::PI;
    let eu = f.velocity_l2_error(|x| {
        let e = (lambda * x[0]).exp();
        [
            1.0 - e * (tau * x[1]).cos(),
            lambda / tau * e * (tau * x[1]).sin(),
        ]
    });
    let ep = f.pressure_l2_error(|x| 0.5 * (1.0 - (2.0 * lambda * x[0]).exp()));
    (eu, ep, r.picard_iterations)
}

/// Kovasznay flow (Re = 40), an exact Navier-Stokes solution: Taylor-Hood
/// errors fall like h^3 (velocity, L2) and h^2 (pressure, L2).
#[test]
fn kovasznay_flow_converges_at_taylor_hood_rates() {
    kovasznay_rates(Shape::Quad, false);
}

/// P2/P1 on triangles (each square cut in two) has the same rates.
#[test]
fn kovasznay_flow_on_triangles_converges_at_taylor_hood_rates() {
    kovasznay_rates(Shape::Triangle, false);
}

/// With momentum SUPG the Taylor-Hood rates stay (the method is
/// consistent, and tau is O(h^2 / nu) where the cells resolve the flow).
#[test]
fn kovasznay_flow_with_momentum_supg_keeps_the_taylor_hood_rates() {
    kovasznay_rates(Shape::Quad, true);
    kovasznay_rates(Shape::Triangle, true);
}

fn kovasznay_rates(shape: Shape, momentum_supg: bool) -> Vec<(f64, f64, usize)> {
    let runs: Vec<_> = [2, 4, 8]
        .iter()
        .map(|&n| kovasznay(n, shape, momentum_supg))
        .collect();
    for (k, r) in runs.iter().enumerate() {
        eprintln!(
            "kovasznay {shape:?} momentum SUPG {momentum_supg} h = 0.5/{}: |u - u_h| = {:.3e}, |p - p_h| = {:.3e}, {} Picard iterations",
            [2, 4, 8][k],
            r.0,
            r.1,
            r.2
        );
    }
    let (ru, rp) = (rate(runs[1].0, runs[2].0), rate(runs[1].1, runs[2].1));
    eprintln!("kovasznay {shape:?} rates: velocity {ru:.2}, pressure {rp:.2}");
    assert!(ru > 2.8, "velocity L2 rate {ru}");
    assert!(rp > 1.8, "pressure L2 rate {rp}");
    runs
}

/// Ghia, Ghia & Shin (1982), Re = 100, Table I: u on the vertical centreline.
const GHIA_U: [(f64, f64); 17] = [
    (1.0000, 1.00000),
    (0.9766, 0.84123),
    (0.9688, 0.78871),
    (0.9609, 0.73722),
    (0.9531, 0.68717),
    (0.8516, 0.23151),
    (0.7344, 0.00332),
    (0.6172, -0.13641),
    (0.5000, -0.20581),
    (0.4531, -0.21090),
    (0.2813, -0.15662),
    (0.1719, -0.10150),
    (0.1016, -0.06434),
    (0.0703, -0.04775),
    (0.0625, -0.04192),
    (0.0547, -0.03717),
    (0.0000, 0.00000),
];

/// Ghia, Ghia & Shin (1982), Re = 100, Table II: v on the horizontal centreline.
const GHIA_V: [(f64, f64); 17] = [
    (1.0000, 0.00000),
    (0.9688, -0.05906),
    (0.9609, -0.07391),
    (0.9531, -0.08864),
    (0.9453, -0.10313),
    (0.9063, -0.16914),
    (0.8594, -0.22445),
    (0.8047, -0.24533),
    (0.5000, 0.05454),
    (0.2344, 0.17527),
    (0.2266, 0.17507),
    (0.1563, 0.16077),
    (0.0938, 0.12317),
    (0.0781, 0.10890),
    (0.0703, 0.10091),
    (0.0625, 0.09233),
    (0.0000, 0.00000),
];

/// Ghia, Ghia & Shin (1982), Re = 1000, Table I: u on the vertical centreline.
const GHIA_U_RE1000: [(f64, f64); 17] = [
    (1.0000, 1.00000),
    (0.9766, 0.65928),
    (0.9688, 0.57492),
    (0.9609, 0.51117),
    (0.9531, 0.46604),
    (0.8516, 0.33304),
    (0.7344, 0.18719),
    (0.6172, 0.05702),
    (0.5000, -0.06080),
    (0.4531, -0.10648),
    (0.2813, -0.27805),
    (0.1719, -0.38289),
    (0.1016, -0.29730),
    (0.0703, -0.22220),
    (0.0625, -0.20196),
    (0.0547, -0.18109),
    (0.0000, 0.00000),
];

/// Ghia, Ghia & Shin (1982), Re = 1000, Table II: v on the horizontal centreline.
const GHIA_V_RE1000: [(f64, f64); 17] = [
    (1.0000, 0.00000),
    (0.9688, -0.21388),
    (0.9609, -0.27669),
    (0.9531, -0.33714),
    (0.9453, -0.39188),
    (0.9063, -0.51550),
    (0.8594, -0.42665),
    (0.8047, -0.31966),
    (0.5000, 0.02526),
    (0.2344, 0.32235),
    (0.2266, 0.33075),
    (0.1563, 0.37095),
    (0.0938, 0.32627),
    (0.0781, 0.30353),
    (0.0703, 0.29012),
    (0.0625, 0.27485),
    (0.0000, 0.00000),
];

fn cavity(n: usize, shape: Shape) -> (f64, f64) {
    let (du, dv, _, _) = cavity_with(n, shape, "picard", 0.5);
    (du, dv)
}

/// The steady lid-driven unit cavity (lid speed 1, density 1) at
/// Re = 1 / `viscosity` on n x n cells, not yet solved.
fn cavity_solver(
    n: usize,
    shape: Shape,
    linearisation: &str,
    refactor_ratio: f64,
    viscosity: f64,
    max_iterations: usize,
) -> FluidSolver {
    cavity_solver_with(
        n,
        shape,
        linearisation,
        refactor_ratio,
        viscosity,
        max_iterations,
        false,
    )
}

fn cavity_solver_with(
    n: usize,
    shape: Shape,
    linearisation: &str,
    refactor_ratio: f64,
    viscosity: f64,
    max_iterations: usize,
    momentum_supg: bool,
) -> FluidSolver {
    let cfg = format!(
        r#"
        [solver]
        momentum_supg = {momentum_supg}
        linearisation = "{linearisation}"
        refactor_ratio = {refactor_ratio}
        max_nonlinear_iterations = {max_iterations}
        [material]
        density = 1.0
        viscosity = {viscosity}
        specific_heat = 1.0
        conductivity = 1.0
        [time]
        scheme = "steady"
        [boundary.top]
        velocity = [1, 0]
        "#
    );
    solver_on(&cfg, [0.0, 0.0], [1.0, 1.0], n, n, shape)
}

/// Largest deviations (u, v) of the cavity's centreline velocities from
/// Ghia's tables: u along x = 0.5 (table rows (y, u)), v along y = 0.5
/// (rows (x, v)).
fn ghia_deviation(f: &FluidSolver, u_table: &[(f64, f64)], v_table: &[(f64, f64)]) -> (f64, f64) {
    let mut du: f64 = 0.0;
    let mut dv: f64 = 0.0;
    // The lid's end nodes belong to the side walls (no-slip wins there), so
    // the table's y = 1 point is compared just inside the lid.
    for &(y, u) in &u_table[1..] {
        du = du.max((f.sample([0.5, y]).unwrap().velocity[0] - u).abs());
    }
    for &(x, v) in v_table {
        dv = dv.max((f.sample([x, 0.5]).unwrap().velocity[1] - v).abs());
    }
    (du, dv)
}

/// The Re = 100 cavity with the given linearisation and refactorisation
/// ratio: deviations from Ghia (u, v), the nonlinear iterations, and the
/// solver (for its fields).
fn cavity_with(
    n: usize,
    shape: Shape,
    linearisation: &str,
    refactor_ratio: f64,
) -> (f64, f64, usize, FluidSolver) {
    let mut f = cavity_solver(n, shape, linearisation, refactor_ratio, 0.01, 50);
    let r = f.advance(1.0, &PenaltyData::none(f.n_nodes())).unwrap();
    let (du, dv) = ghia_deviation(&f, &GHIA_U, &GHIA_V);
    eprintln!("cavity Re=100 {n}x{n} {shape:?} {linearisation}, refactor ratio {refactor_ratio}: max |u - Ghia| = {du:.4}, max |v - Ghia| = {dv:.4}, {} nonlinear iterations, {} factorisations", r.picard_iterations, r.factorisations);
    (du, dv, r.picard_iterations, f)
}

/// Newton's iteration solves the same discrete problem as Picard's (the
/// residual is the same nonlinear one; only the correction's matrix adds
/// the convection's Jacobian): the two cavity solutions agree to the
/// nonlinear tolerance, both match Ghia, and with a fresh matrix at
/// (nearly) every iteration Newton's quadratic convergence needs at most
/// half the iterations of Picard's linear contraction.
#[test]
fn newton_solves_the_cavity_picard_solves_in_fewer_iterations() {
    // Refactorise unless an iteration reduced the residual 100-fold.
    let (du_p, dv_p, its_p, picard) = cavity_with(32, Shape::Quad, "picard", 0.01);
    let (du_n, dv_n, its_n, newton) = cavity_with(32, Shape::Quad, "newton", 0.01);
    assert!(
        du_n < 0.01 && dv_n < 0.01,
        "Newton against Ghia: u {du_n}, v {dv_n}"
    );
    assert!((du_n - du_p).abs() < 1e-6 && (dv_n - dv_p).abs() < 1e-6);
    let diff = max_abs_diff(picard.velocity(), newton.velocity());
    assert!(
        diff < 1e-7,
        "Picard and Newton velocities differ by {diff} (lid speed 1)"
    );
    assert!(
        2 * its_n <= its_p,
        "Newton took {its_n} iterations, Picard {its_p}"
    );
}

/// Lid-driven cavity at Re = 100 on 32 x 32 Q2 cells (65 x 65 velocity
/// nodes): centreline velocities within 0.01 (1 % of the lid speed) of Ghia
/// et al.'s 129 x 129 tables, whose own values are given to that order.
#[test]
fn lid_driven_cavity_re100_matches_ghia() {
    let (du, dv) = cavity(32, Shape::Quad);
    assert!(
        du < 0.01 && dv < 0.01,
        "deviation from Ghia: u {du}, v {dv}"
    );
}

/// The same on 32 x 32 squares cut into two P2/P1 triangles each (65 x 65
/// grid nodes plus the diagonal midpoints), to the same 0.01.
#[test]
fn lid_driven_cavity_re100_on_triangles_matches_ghia() {
    let (du, dv) = cavity(32, Shape::Triangle);
    assert!(
        du < 0.01 && dv < 0.01,
        "deviation from Ghia: u {du}, v {dv}"
    );
}

/// Newton from rest on the steady cavity at Re = 1000: the full Newton
/// correction from u = 0 overshoots (the residual grows), so the iteration
/// halves it until the residual falls, and still reaches the discrete
/// solution Picard's iteration reaches (the same nonlinear residual).
#[test]
fn newton_backtracks_to_the_re1000_cavity_solution_from_rest() {
    let run = |linearisation: &str| {
        let mut f = cavity_solver(16, Shape::Quad, linearisation, 0.01, 0.001, 400);
        let r = f.advance(1.0, &PenaltyData::none(f.n_nodes()));
        (r, f)
    };
    let (newton, fn_) = run("newton");
    let newton = newton.unwrap();
    let (picard, fp) = run("picard");
    let picard = picard.unwrap();
    eprintln!(
        "Re 1000 cavity 16x16: Newton {} iterations ({} backtracks), Picard {}",
        newton.picard_iterations, newton.backtracks, picard.picard_iterations
    );
    assert!(newton.backtracks > 0, "no correction was halved");
    let diff = max_abs_diff(fp.velocity(), fn_.velocity());
    assert!(
        diff < 1e-6,
        "Picard and Newton differ by {diff} (lid speed 1)"
    );
}

/// A uniformly accelerating flow, u = (g t, 0) under the body force rho g
/// in a channel periodic in x whose walls move with it: BDF2 is exact for
/// a velocity linear in time and the space holds a constant, so the
/// discrete solution is the exact one. With momentum SUPG (a cell Reynolds
/// number up to 1 x 0.125 / 1e-3 = 125 at t = 0.5 s) it stays exact only if the
/// streamline functions test the time derivative's history and the body
/// force as well as the unknown's rate.
#[test]
fn momentum_supg_keeps_a_uniformly_accelerating_flow_exact() {
    for shape in [Shape::Quad, Shape::Triangle] {
        let g = 2.0;
        let cfg = format!(
            r#"
            periodic = ["left", "right"]
            gravity = [{g}, 0]
            [solver]
            momentum_supg = true
            [material]
            density = 1000.0
            viscosity = 1.0
            specific_heat = 1.0
            conductivity = 1.0
            [time]
            scheme = "bdf2"
            [boundary.bottom]
            velocity = ["{g} * t", 0]
            [boundary.top]
            velocity = ["{g} * t", 0]
            "#
        );
        let mut f = solver_on(&cfg, [0.0, 0.0], [1.0, 0.5], 8, 4, shape);
        let dt = 0.1;
        for _ in 0..5 {
            f.advance(dt, &PenaltyData::none(f.n_nodes())).unwrap();
        }
        let t = f.time();
        let exact: Vec<f64> = (0..f.velocity().len() / 2)
            .flat_map(|_| [g * t, 0.0])
            .collect();
        let err = max_abs_diff(f.velocity(), &exact);
        eprintln!(
            "accelerating flow {shape:?} with momentum SUPG at t = {t}: max |u - g t| = {err:.2e}"
        );
        assert!(err < 1e-9 * g * t, "{shape:?}: max velocity error {err:e}");
    }
}

/// The steady Re = 1000 cavity on 32 x 32 Q2 cells (cell Reynolds
/// number up to 16 per node spacing at the lid) with momentum SUPG:
/// centreline velocities within 0.015 of Ghia et al.'s Re = 1000 tables
/// (whose own u minimum, -0.38289, is 0.006 from Botella & Peyret's
/// spectral -0.38857), and Picard's iteration from rest converges in fewer
/// iterations than without the stabilisation.
#[test]
fn momentum_supg_cavity_re1000_matches_ghia_in_fewer_picard_iterations() {
    let run = |supg: bool| {
        let mut f = cavity_solver_with(32, Shape::Quad, "picard", 0.5, 0.001, 200, supg);
        let r = f.advance(1.0, &PenaltyData::none(f.n_nodes())).unwrap();
        let (du, dv) = ghia_deviation(&f, &GHIA_U_RE1000, &GHIA_V_RE1000);
        eprintln!(
            "cavity Re=1000 32x32 momentum SUPG {supg}: max |u - Ghia| = {du:.4}, max |v - Ghia| = {dv:.4}, {} Picard iterations",
            r.picard_iterations
        );
        (du, dv, r.picard_iterations)
    };
    let (du, dv, its_supg) = run(true);
    let (_, _, its_galerkin) = run(false);
    assert!(
        du < 0.015 && dv < 0.015,
        "deviation from Ghia: u {du}, v {dv}"
    );
    assert!(
        its_supg < its_galerkin,
        "Picard took {its_supg} iterations with momentum SUPG, {its_galerkin} without"
    );
}

/// Picard's first step from rest raises the residual norm of a flow at
/// Re = 1000 (0.15 m/s peak inflow into the top 1 cm of a 3 cm tall, 30 cm
/// long channel of water: the inflow's own convection enters the residual) before
/// the iteration contracts. Picard must take that step, not halve it back
/// towards rest: backtracking that first step cost the flowing rock face
/// of benchmark 4 its first step (50 iterations, residual 1.5e-7; here 50
/// iterations end at 0.68). Later Picard steps are still damped (the
/// steady Re 1000 cavity from rest needs it, the test above). The
/// converged step also carries the inflow out: the outlet's volume flux
/// equals the inlet's.
#[test]
fn picard_from_rest_converges_where_its_first_step_raises_the_residual() {
    let cfg = r#"
        [material]
        density = 1000.0
        viscosity = 1e-3
        specific_heat = 4200.0
        conductivity = 0.6
        [time]
        scheme = "bdf2"
        [boundary.left]
        velocity = ["6 * 0.1 * (y - 0.02) * (0.03 - y) / 1e-4 * (1 + signum(y - 0.02)) / 2", 0]
        [boundary.right]
        outflow = true
        [boundary.bottom]
        no_slip = true
        [boundary.top]
        no_slip = true
    "#;
    let mut f = solver_on(cfg, [0.0, 0.0], [0.3, 0.03], 60, 15, Shape::Quad);
    let r = f.advance(0.05, &PenaltyData::none(f.n_nodes())).unwrap();
    // Volume fluxes through x = 0 and x = 0.3 m: Simpson on each cell's
    // three nodes, exact for the Q2 velocity.
    let flux = |x: f64| {
        let n = 30;
        (0..=n)
            .map(|k| {
                let y = 0.03 * k as f64 / n as f64;
                let w = if k == 0 || k == n {
                    1.0
                } else if k % 2 == 1 {
                    4.0
                } else {
                    2.0
                };
                w * f.sample([x, y]).unwrap().velocity[0]
            })
            .sum::<f64>()
            * 0.03
            / (3.0 * n as f64)
    };
    let (q_in, q_out) = (flux(0.0), flux(0.3));
    eprintln!(
        "Re 1000 channel from rest: {} Picard iterations, flux in {q_in:.6e}, out {q_out:.6e} m^2/s",
        r.picard_iterations
    );
    assert!((q_in - 1e-3).abs() < 1e-6 * 1e-3, "inflow flux {q_in}");
    assert!(
        (q_out - q_in).abs() < 1e-3 * q_in,
        "outflow {q_out} against {q_in}"
    );
}
