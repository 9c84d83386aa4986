//! Energy equation and penalty against the paper's benchmarks 3.1 and 3.2
//! and an analytic advection-diffusion solution.

mod common;
use common::*;
use tfsi_fluid::config::ObstacleShape;
use tfsi_fluid::obstacle::region_weights;
use tfsi_fluid::{FluidSolver, PenaltyData};
use tfsi_mesh::generate::Shape;
use tfsi_mesh::Expr;

const H: f64 = 0.05;
const U: f64 = 0.05;

/// Benchmark 3.1 (DESIGN §10): channel of height h below a plate of
/// thickness h moving at U and held at 283 K; the plate is a penalised
/// region of the fluid grid, the flow periodic in x. (With open, insulated
/// ends the steady energy problem at this Péclet number, about 1e5, is
/// nearly singular: the inflow profile is free, and the discrete solution
/// drifts by tenths of a kelvin.) Returns max nodal errors in the channel
/// (velocity, temperature) and the plate's mean velocity error.
fn couette(eps: f64, ny: usize) -> (f64, f64, f64) {
    let cfg = format!(
        r#"
        penalty_relaxation_time = {eps}
        periodic = ["left", "right"]
        [material]
        density = 1000.0
        viscosity = 1.0
        specific_heat = 4200.0
        conductivity = 0.1
        [time]
        scheme = "steady"
        [boundary.bottom]
        no_slip = true
        temperature = 273
        [boundary.top]
        velocity = [{U}, 0]
        temperature = 283
        "#
    );
    let mut f = solver(&cfg, [0.0, 0.0], [0.1, 2.0 * H], 2, ny);
    // The plate is longer than the grid, so the overlap stays a strip.
    let plate = ObstacleShape::Box {
        lower: [-1.0, H],
        upper: [1.0, 3.0 * H],
    };
    let w = region_weights(f.space(), &plate, 8);
    let n = f.n_nodes();
    let mut vel = vec![0.0; 2 * n];
    for i in 0..n {
        vel[2 * i] = U;
    }
    let pen = PenaltyData::new(w.clone(), vel, vec![283.0; n]);
    f.advance(1.0, &pen).unwrap();
    let (mu, k) = (1.0, 0.1);
    let (mut eu, mut et, mut plate_err, mut n_plate) = (0.0f64, 0.0f64, 0.0, 0);
    for (i, p) in f.velocity_nodes().points.iter().enumerate() {
        let y = p[1];
        if y <= H + 1e-12 {
            let s = y / H;
            let t = 273.0 + 10.0 * s + mu * U * U / (2.0 * k) * s * (1.0 - s);
            eu = eu.max((f.velocity()[2 * i] - U * s).abs());
            et = et.max((f.temperature()[i] - t).abs());
        } else if w[i] >= f.space().point_integral[i] * (1.0 - 1e-12) {
            plate_err += (f.velocity()[2 * i] - U).abs();
            n_plate += 1;
        }
    }
    (eu, et, plate_err / n_plate as f64)
}

/// With the interface on cell edges the channel solution (linear velocity,
/// quadratic temperature) lies in Q2, so what is left is the penalty error:
/// the plate's slip u(h) - U, which falls linearly with eps (the lumped
/// penalty per node balances the channel's shear stress over a node's
/// weight), and the temperature error it causes. Slower channel flow,
/// u = (U - slip) y/h, dissipates less: T falls by
/// (2 slip / U) mu U^2 / (8 k) at mid-channel, which is checked here as the
/// independent value, so the temperature error falls linearly with eps too.
/// (Before the momentum solve's refinement step, round-off of the penalty
/// rows left a ~1e-11 m/s vertical velocity in the channel which
/// rho c v dT/dy turned into a 2e-5 K floor at eps = 1e-6.)
#[test]
fn couette_with_penalised_plate_converges_in_eps() {
    let mut prev: Option<(f64, f64)> = None;
    let bump = 1.0 * U * U / (8.0 * 0.1);
    for eps in [1e-4, 1e-5, 1e-6] {
        let (eu, et, ep) = couette(eps, 8);
        let predicted = 2.0 * eu / U * bump;
        eprintln!("couette 2x8 cells, eps = {eps:e}: max |u - U y/h| = {eu:.3e} m/s, max |T - T_exact| = {et:.3e} K (slip-induced {predicted:.3e} K), plate |u - U| = {ep:.3e}");
        assert!(
            (et / predicted - 1.0).abs() < 0.05,
            "temperature error {et} K is not the slip's {predicted} K at eps = {eps}"
        );
        if let Some((pu, pt)) = prev {
            let (ru, rt) = ((pu / eu).log10(), (pt / et).log10());
            eprintln!("  error rate per decade of eps: velocity {ru:.2}, temperature {rt:.2}");
            assert!(ru > 0.95, "velocity rate {ru}");
            assert!(rt > 0.95, "temperature rate {rt}");
        }
        prev = Some((eu, et));
    }
    let (eu, et, _) = couette(1e-6, 8);
    assert!(eu < 1e-5 * U, "{eu}");
    assert!(et < 1e-7, "{et}");
}

/// With the interface inside cells (odd cell count) the kink of the
/// solution is not in the space: the error is a discretisation error that
/// falls with h.
#[test]
fn couette_with_plate_interface_inside_cells_converges_in_h() {
    let mut prev: Option<(f64, f64)> = None;
    for ny in [5, 11, 23] {
        let (eu, et, _) = couette(1e-6, ny);
        eprintln!("couette interface inside cells, 2x{ny}: max |u - U y/h| = {eu:.3e}, max |T - T_exact| = {et:.3e}");
        if let Some((pu, pt)) = prev {
            // h roughly halves (5 -> 11 -> 23 cells).
            eprintln!(
                "  ratio: velocity {:.2}, temperature {:.2}",
                pu / eu,
                pt / et
            );
            assert!(pu / eu > 1.8 && pt / et > 1.8, "{pu} {eu} {pt} {et}");
        }
        prev = Some((eu, et));
    }
}

/// Benchmark 3.2: fluid at rest over two 0.1 m squares, T = 300 K left,
/// 310 K right; the right square is penalised towards the solid's line
/// T_s = 1.32 x + 309.736. Series conduction with k_f = 0.6, k_s = 45 gives
/// T_f = 98.68 x + 300 on the left square (the paper reports an L-inf error
/// of about 1e-5).
#[test]
fn two_block_conduction_reproduces_the_paper_lines() {
    let cfg = r#"
        [material]
        density = 1000.0
        viscosity = 1e-3
        specific_heat = 4200.0
        conductivity = 0.6
        [time]
        scheme = "steady"
        [boundary.left]
        temperature = 300
        [boundary.right]
        temperature = 310
        "#;
    let mut f = solver(cfg, [0.0, 0.0], [0.2, 0.1], 10, 4);
    let solid = ObstacleShape::Box {
        lower: [0.1, -1.0],
        upper: [1.0, 1.0],
    };
    let w = region_weights(f.space(), &solid, 8);
    let ts = Expr::parse("1.32 * x + 309.736").unwrap();
    let pen = tfsi_fluid::obstacle::obstacle_penalty(
        f.space(),
        &w,
        &[Expr::constant(0.0), Expr::constant(0.0)],
        Some(&ts),
        0.0,
    );
    f.advance(1.0, &pen).unwrap();
    let mut err: f64 = 0.0;
    for (i, p) in f.velocity_nodes().points.iter().enumerate() {
        if p[0] <= 0.1 + 1e-12 {
            err = err.max((f.temperature()[i] - (98.68 * p[0] + 300.0)).abs());
        }
    }
    let umax = f.velocity().iter().fold(0.0f64, |a, v| a.max(v.abs()));
    eprintln!("two blocks: L-inf error on the fluid block {err:.3e} K, max |u| = {umax:.1e}");
    assert!(err < 1e-5, "L-inf error {err}");
    assert!(
        umax < 1e-12,
        "the fluid must stay at rest, max |u| = {umax}"
    );
}

/// Uniform flow U through a channel (walls moving with the flow), T = 0 at
/// the inlet and 1 at the outlet: T = (e^{Pe x / L} - 1) / (e^{Pe} - 1).
fn advection_diffusion(nx: usize, peclet: f64, supg: bool) -> (FluidSolver, f64) {
    advection_diffusion_with(nx, peclet, supg, false)
}

fn advection_diffusion_with(
    nx: usize,
    peclet: f64,
    supg: bool,
    capturing: bool,
) -> (FluidSolver, f64) {
    let (rho, c, u, l) = (1.0, 1.0, 1.0, 1.0);
    let k = rho * c * u * l / peclet;
    let cfg = format!(
        r#"
        [material]
        density = {rho}
        viscosity = 1.0
        specific_heat = {c}
        conductivity = {k}
        [solver]
        supg = {supg}
        discontinuity_capturing = {capturing}
        viscous_dissipation = false
        [time]
        scheme = "steady"
        [boundary.left]
        velocity = [{u}, 0]
        temperature = 0
        [boundary.right]
        outflow = true
        temperature = 1
        [boundary.bottom]
        velocity = [{u}, 0]
        [boundary.top]
        velocity = [{u}, 0]
        "#
    );
    let mut f = solver(&cfg, [0.0, 0.0], [l, 0.25], nx, 1);
    f.advance(1.0, &PenaltyData::none(f.n_nodes())).unwrap();
    let err = f.temperature_l2_error(|x| ((peclet * x[0]).exp_m1()) / peclet.exp_m1());
    (f, err)
}

#[test]
fn advection_diffusion_matches_the_exponential_profile() {
    for supg in [false, true] {
        let errs: Vec<f64> = [8, 16, 32]
            .iter()
            .map(|&n| advection_diffusion(n, 20.0, supg).1)
            .collect();
        let r = rate(errs[1], errs[2]);
        eprintln!("advection-diffusion Pe = 20, supg = {supg}: L2 errors {errs:?}, rate {r:.2}");
        assert!(r > 2.7, "rate {r}");
        assert!(errs[2] < 1e-4);
    }
}

/// At Pe = 1e4 on 10 cells the outlet layer is unresolved: Galerkin
/// oscillates through the whole channel, SUPG stays within a few percent of
/// [0, 1] and is 0 upstream, as the exact solution is.
#[test]
fn supg_keeps_high_peclet_solution_bounded() {
    let range = |f: &FluidSolver| {
        let t = f.temperature();
        (
            t.iter().cloned().fold(f64::INFINITY, f64::min),
            t.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
        )
    };
    let (fs, _) = advection_diffusion(10, 1e4, true);
    let (fg, _) = advection_diffusion(10, 1e4, false);
    let (smin, smax) = range(&fs);
    let (gmin, gmax) = range(&fg);
    let mid = fs.sample([0.5, 0.1]).unwrap().temperature;
    eprintln!("Pe = 1e4: SUPG range [{smin:.3}, {smax:.3}], T(0.5) = {mid:.2e}; Galerkin range [{gmin:.3}, {gmax:.3}]");
    assert!(smin > -0.05 && smax < 1.05, "SUPG range {smin} {smax}");
    assert!(mid.abs() < 1e-3, "upstream value {mid}");
    assert!(
        gmin < -0.2 || gmax > 1.2,
        "Galerkin was expected to oscillate: {gmin} {gmax}"
    );
}

/// `[overlap] heat_storage`: a fluid wholly inside a solid whose
/// temperature rises at 10 K/s. Storing heat, the penalised fluid lags the
/// solid by eps * 10 K/s (rho c dT/dt = rho c / eps (T_s - T) at steady
/// lag); leaving the storage to the solid, it has nothing to lag with and
/// follows exactly.
#[test]
fn overlap_heat_storage_sets_the_penalised_fluids_lag() {
    // Quad9 takes a cell's solid fraction at its centre node, Tri6 the
    // mean of its six nodes': both must remove all of it when covered.
    let lag = |storage: bool, shape: Shape| {
        let cfg = format!(
            r#"
            penalty_relaxation_time = 1e-3
            [material]
            density = 1000.0
            viscosity = 1e-3
            specific_heat = 4200.0
            conductivity = 0.6
            [initial]
            temperature = 300
            [overlap]
            heat_storage = {storage}
            "#
        );
        let mut f = solver_on(&cfg, [0.0, 0.0], [1.0, 1.0], 4, 4, shape);
        let all = ObstacleShape::Box {
            lower: [-1.0, -1.0],
            upper: [2.0, 2.0],
        };
        let w = region_weights(f.space(), &all, 4);
        let n = f.n_nodes();
        let dt = 0.1;
        // The largest lag behind the solid at t = 1 s, and over all ten
        // steps (from the first: the step's own penalty sets the storage).
        let largest = |solid: f64, t: &[f64]| {
            t.iter()
                .map(|v| solid - v)
                .fold(0.0f64, |a, b| if b.abs() > a.abs() { b } else { a })
        };
        let mut any_step = 0.0f64;
        for step in 1..=10 {
            let solid = 300.0 + 10.0 * dt * step as f64;
            let pen = PenaltyData::new(w.clone(), vec![0.0; 2 * n], vec![solid; n]);
            f.advance(dt, &pen).unwrap();
            any_step = any_step.max(largest(solid, f.temperature()).abs());
        }
        (largest(310.0, f.temperature()), any_step)
    };
    for shape in [Shape::Quad, Shape::Triangle] {
        let ((stored, _), (left, left_any_step)) = (lag(true, shape), lag(false, shape));
        eprintln!(
            "{shape:?}: lag behind a solid rising at 10 K/s: storing {stored:.3e} K, not storing {left:.3e} K"
        );
        // Each dof's lag L_i balances its storage against the penalty
        // (conduction is negligible beside rho c / eps):
        // rho c rate integral(N_i) = rho c w_i L_i / eps. On Quad9 w_i is
        // integral(N_i): L_i = eps rate = 1e-2 K. On Tri6 the penalty's w_i
        // are the sub-triangles' hat integrals, A/4 of a cell at a midside
        // node whose P2 function integrates to A/3 (and 0 at the vertices):
        // the largest lag is 4/3 eps rate.
        let expected = match shape {
            Shape::Quad => 1e-2,
            _ => 4.0 / 3.0 * 1e-2,
        };
        assert!(
            (stored - expected).abs() < 1e-4,
            "{shape:?}: lag {stored} K, expected {expected} K"
        );
        assert!(left.abs() < 1e-9, "{shape:?}: lag {left} K without storage");
        assert!(
            left_any_step < 1e-9,
            "{shape:?}: lag {left_any_step} K without storage in some step"
        );
    }
}

/// Still water against a wall suddenly held 1 K above it, on cells 30 times
/// the step's diffusion length sqrt(kappa dt): the exact profile is
/// erfc(y / 2 sqrt(kappa t)) and never negative. Returns the lowest nodal
/// temperature after the first step and after 10 steps, and the heat taken
/// in by t = 1 s against the exact 2 sqrt(kappa t / pi) per unit wall.
fn wall_layer(shape: Shape, capturing: bool) -> (f64, f64, f64) {
    let kappa = 1e-4;
    let cfg = format!(
        r#"
        [material]
        density = 1.0
        viscosity = 1.0
        specific_heat = 1.0
        conductivity = {kappa}
        [solver]
        discontinuity_capturing = {capturing}
        [time]
        scheme = "bdf2"
        [initial]
        temperature = 0
        [boundary.bottom]
        no_slip = true
        temperature = 1
        "#
    );
    let mut f = solver_on(&cfg, [0.0, 0.0], [0.2, 1.0], 2, 10, shape);
    let lowest = |f: &FluidSolver| {
        f.temperature()
            .iter()
            .cloned()
            .fold(f64::INFINITY, f64::min)
    };
    f.advance(0.1, &PenaltyData::none(f.n_nodes())).unwrap();
    let first = lowest(&f);
    for _ in 0..9 {
        f.advance(0.1, &PenaltyData::none(f.n_nodes())).unwrap();
    }
    let t = f.time();
    let exact = 2.0 * (kappa * t / std::f64::consts::PI).sqrt();
    // Heat per unit wall: the integral of T over the domain / its width.
    let content: f64 = f
        .temperature()
        .iter()
        .zip(&f.space().node_integral)
        .map(|(t, w)| t * w)
        .sum::<f64>()
        / 0.2;
    (first, lowest(&f), content / exact)
}

/// Discontinuity capturing adds k_dc = 0.7 h |R| / (2 |grad T|); a
/// second-order solution's strong residual R is O(h) where it is smooth,
/// so k_dc is O(h^2) there and the L2 rate on the resolved Pe = 20 profile
/// falls from 3 to 2 (the price of the method, measured: 3.3e-3 -> 8.3e-4
/// from 16 to 32 cells). On the unresolved Pe = 1e4 outlet layer it keeps
/// the solution within [0, 1] to 1e-3, where SUPG alone overshoots by a few
/// percent, and 0 upstream as the exact solution is.
#[test]
fn discontinuity_capturing_is_second_order_where_resolved_and_bounded_at_layers() {
    let errs: Vec<f64> = [8, 16, 32]
        .iter()
        .map(|&n| advection_diffusion_with(n, 20.0, true, true).1)
        .collect();
    let r = rate(errs[1], errs[2]);
    eprintln!("advection-diffusion Pe = 20, SUPG + capturing: L2 errors {errs:?}, rate {r:.2}");
    assert!(r > 1.8, "rate {r}");
    let (f, _) = advection_diffusion_with(10, 1e4, true, true);
    let t = f.temperature();
    let lo = t.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = t.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let mid = f.sample([0.5, 0.1]).unwrap().temperature;
    eprintln!("Pe = 1e4, SUPG + capturing: range [{lo:.2e}, {hi:.6}], T(0.5) = {mid:.2e}");
    assert!(lo > -1e-3 && hi < 1.0 + 1e-3, "range {lo} {hi}");
    assert!(mid.abs() < 1e-3, "upstream value {mid}");
}

/// The wall layer of benchmark 4's 473 K walls in miniature: without
/// capturing, the second-order solution undershoots the water's initial
/// temperature by 14 % (quads) and 31 % (triangles) of the wall's jump in
/// the first step (at 150 K, the 276 K water the fitted asperities grid
/// showed at its inlet corner); with it the lowest node stays within 2 % of
/// the jump after 10 steps (quads: none below). The price is the heat
/// taken in, measured at 2.9 / 2.5x the exact value on these cells against
/// Galerkin's 1.35 / 1.32x (not asserted: it falls with h only as the
/// layer is resolved).
#[test]
fn discontinuity_capturing_removes_the_unresolved_wall_layers_undershoot() {
    for shape in [Shape::Quad, Shape::Triangle] {
        let (g1, g10, g_heat) = wall_layer(shape, false);
        let (c1, c10, c_heat) = wall_layer(shape, true);
        eprintln!(
            "wall layer {shape:?}: lowest T after 1 / 10 steps {g1:.4} / {g10:.4} without capturing, {c1:.4} / {c10:.4} with; heat in / exact {g_heat:.3} / {c_heat:.3}"
        );
        assert!(
            g1 < -0.1,
            "{shape:?}: Galerkin was expected to undershoot: {g1}"
        );
        assert!(
            c10 > -0.02,
            "{shape:?}: lowest temperature {c10} with capturing"
        );
    }
}
