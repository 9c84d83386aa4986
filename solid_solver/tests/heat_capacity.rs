//! Lumped against consistent heat capacity: the discrete maximum principle
//! under a sudden cold boundary or a sudden heat sink on cells thinner than
//! one step's heated skin (the asperity rocks under the penalty heat load),
//! and the lumped matrix's exact properties.

mod common;
use common::*;
use tfsi_mesh::generate::{rectangle, Shape};
use tfsi_mesh::sparse::csr_mul;
use tfsi_mesh::Mesh;
use tfsi_solid::{ExternalLoads, HeatCapacity, SolidConfig, SolidSolver};

const HOT: f64 = 373.0;
const COLD: f64 = 323.0;

/// A 1 m strip of 40 cells along x, one across: kappa = 1 m^2/s and
/// dt = 1e-4 s, so the skin sqrt(kappa dt) = 1 cm is 2.5x thinner than a
/// cell (h = 2.5 cm), the regime of the rocks' wetted faces.
const DT: f64 = 1e-4;

fn strip() -> Mesh {
    rectangle([0.0, 0.0], [1.0, 0.05], 40, 1, Shape::Quad).unwrap()
}

/// Quasi-static, no expansion: pure conduction, initially at 373 K.
fn body(cold_boundary: bool) -> String {
    let mut b = format!(
        "[material]\ndensity = 1.0\nyoungs_modulus = 1e6\npoisson_ratio = 0.25\n\
         thermal_conductivity = 1.0\nspecific_heat = 1.0\nreference_temperature = {HOT}\n\
         [time]\nanalysis = \"quasi_static\"\ndt = {DT}\nend_time = 1.0\n\
         [initial]\ntemperature = {HOT}\n\
         [[dirichlet]]\nboundary = \"right\"\nx = 0.0\ny = 0.0\n"
    );
    if cold_boundary {
        b += &format!("[[dirichlet]]\nboundary = \"left\"\ntemperature = {COLD}\n");
    }
    b
}

fn strip_solver(cold_boundary: bool, heat_capacity: HeatCapacity) -> SolidSolver {
    let mut cfg = config(&body(cold_boundary));
    cfg.heat_capacity = heat_capacity;
    SolidSolver::new(cfg, strip()).unwrap()
}

/// (min, max) of the temperature over `steps` steps with the given loads.
fn range(mut s: SolidSolver, loads: &ExternalLoads, steps: usize) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for _ in 0..steps {
        let state = s.solve_step(DT, loads).unwrap();
        for &t in &state.temperature {
            lo = lo.min(t);
            hi = hi.max(t);
        }
        s.commit().unwrap();
    }
    (lo, hi)
}

#[test]
fn sudden_cold_boundary_stays_within_bounds_only_when_lumped() {
    let none = ExternalLoads::default();
    let (lo, hi) = range(strip_solver(true, HeatCapacity::Lumped), &none, 5);
    eprintln!("cold boundary, lumped: T in [{lo:.6}, {hi:.6}] K");
    // Within [323, 373] K up to round-off of the solve.
    assert!(
        lo >= COLD - 1e-9 && hi <= HOT + 1e-9,
        "lumped: [{lo}, {hi}]"
    );
    // The cold front did move in: the test is not of a frozen field.
    assert!(lo < HOT - 1.0);
    let (lo, hi) = range(strip_solver(true, HeatCapacity::Consistent), &none, 5);
    eprintln!("cold boundary, consistent: T in [{lo:.6}, {hi:.6}] K");
    // The consistent mass couples the first inner node to the boundary's
    // sudden drop through a positive off-diagonal h/(6 dt) > k/h: it warms.
    assert!(hi > HOT + 0.1, "consistent did not overshoot: max {hi}");
}

#[test]
fn sudden_heat_sink_cools_without_warming_anything_only_when_lumped() {
    // A heat sink on the left end's nodes (W, as the penalty heat load comes
    // in): sink only, so nothing may rise above the initial 373 K, and
    // with it concentrated at x = 0, nothing may fall below the sink nodes.
    let mesh = strip();
    let mut heat = vec![0.0; mesh.n_points()];
    let left = mesh.boundary_nodes("left").unwrap();
    for &p in &left {
        heat[p] = -50.0;
    }
    let loads = ExternalLoads {
        force: Vec::new(),
        heat,
    };
    let check = |heat_capacity| {
        let mut s = strip_solver(false, heat_capacity);
        let mut hottest: f64 = f64::NEG_INFINITY;
        let mut coldest_inside: f64 = f64::INFINITY;
        let mut sink: f64 = f64::INFINITY;
        for _ in 0..5 {
            let state = s.solve_step(DT, &loads).unwrap();
            for (p, &t) in state.temperature.iter().enumerate() {
                hottest = hottest.max(t);
                if left.contains(&p) {
                    sink = sink.min(t);
                } else {
                    coldest_inside = coldest_inside.min(t);
                }
            }
            s.commit().unwrap();
        }
        (hottest, coldest_inside, sink)
    };
    let (hottest, inside, sink) = check(HeatCapacity::Lumped);
    eprintln!(
        "heat sink, lumped: max {hottest:.6} K, min inside {inside:.6} K, sink nodes {sink:.6} K"
    );
    assert!(hottest <= HOT + 1e-9, "lumped warmed to {hottest}");
    assert!(
        inside >= sink - 1e-9,
        "lumped: an inner node below the sink"
    );
    assert!(sink < HOT - 1.0, "the sink did not cool the end");
    let (hottest, _, _) = check(HeatCapacity::Consistent);
    eprintln!("heat sink, consistent: max {hottest:.6} K");
    assert!(
        hottest > HOT + 0.1,
        "consistent did not overshoot: max {hottest}"
    );
}

#[test]
fn lumped_matrix_is_diagonal_with_the_same_total_and_positive_entries() {
    let body = body(false);
    for mesh in [
        {
            let mut m = square(4, Shape::Quad);
            perturb(&mut m, 0.25, 0.2, 3);
            m
        },
        {
            // 6-node triangles: the row sums of their vertices vanish, so
            // these cells are lumped by the scaled diagonal.
            let mut m = square(4, Shape::Triangle);
            perturb(&mut m, 0.25, 0.2, 4);
            m.to_quadratic().unwrap()
        },
        cube(2, Shape::Hexahedron),
    ] {
        let mut cfg: SolidConfig = config(&body);
        if mesh.dim == 3 {
            cfg.dirichlet[0].z = cfg.dirichlet[0].x.clone();
        }
        cfg.heat_capacity = HeatCapacity::Lumped;
        let lumped = SolidSolver::new(cfg.clone(), mesh.clone()).unwrap();
        cfg.heat_capacity = HeatCapacity::Consistent;
        let consistent = SolidSolver::new(cfg, mesh.clone()).unwrap();
        let n = mesh.n_points();
        let m = lumped.operators().heat_capacity.as_ref();
        let (ptr, idx, val) = (m.symbolic().row_ptr(), m.symbolic().col_idx(), m.val());
        for r in 0..n {
            for k in ptr[r]..ptr[r + 1] {
                if idx[k] == r {
                    assert!(val[k] > 0.0, "non-positive lumped entry at node {r}");
                } else {
                    assert_eq!(val[k], 0.0, "off-diagonal ({r}, {}) kept", idx[k]);
                }
            }
        }
        // Same stored heat for a uniform temperature: 1ᵀ M 1 = rho c |Omega|.
        let ones = vec![1.0; n];
        let total = |s: &SolidSolver| {
            let mut y = vec![0.0; n];
            csr_mul(&s.operators().heat_capacity, &ones, &mut y);
            y.iter().sum::<f64>()
        };
        let (a, b) = (total(&lumped), total(&consistent));
        assert!((a - b).abs() < 1e-12 * b, "totals {a} vs {b}");
        assert!((b - 1.0).abs() < 1e-12, "unit box, rho c = 1: {b}");
    }
}

#[test]
fn heat_capacity_key_parses_and_bad_values_are_named() {
    let mesh = "[mesh]\ngenerator = \"rectangle\"\nlower = [0.0, 0.0]\nupper = [1.0, 1.0]\ncells = [1, 1]\nshape = \"quad\"\n";
    let material = "[material]\ndensity = 1.0\nyoungs_modulus = 1e6\npoisson_ratio = 0.25\nthermal_conductivity = 1.0\nspecific_heat = 1.0\nreference_temperature = 300.0\n";
    let cfg =
        SolidConfig::from_toml(&format!("heat_capacity = \"lumped\"\n{mesh}{material}")).unwrap();
    assert_eq!(cfg.heat_capacity, HeatCapacity::Lumped);
    let cfg = SolidConfig::from_toml(&format!("{mesh}{material}")).unwrap();
    assert_eq!(cfg.heat_capacity, HeatCapacity::Consistent);
    let err = SolidConfig::from_toml(&format!("heat_capacity = \"diagonal\"\n{mesh}{material}"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("diagonal") && err.contains("lumped"), "{err}");
}
