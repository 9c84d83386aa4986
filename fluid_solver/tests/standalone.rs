//! The standalone run, checkpoint/restore and the errors people see.

mod common;
use std::path::PathBuf;

use common::*;
use tfsi_fluid::config::ObstacleShape;
use tfsi_fluid::obstacle::{obstacle_penalty, region_weights};
use tfsi_fluid::run::{check_file, run_file};
use tfsi_fluid::{FluidError, PenaltyData};
use tfsi_mesh::Expr;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tfsi-fluid-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

const CASE: &str = r#"
[run]
dt = 0.1
end_time = 0.5
output = "out"

[mesh]
generator = "rectangle"
lower = [0.0, 0.0]
upper = [1.0, 0.25]
cells = [8, 2]
shape = "quad"

[fluid.material]
density = 1.0
viscosity = 0.01
specific_heat = 1.0
conductivity = 0.01

[fluid.initial]
temperature = 1

[fluid.boundary.left]
velocity = ["INFLOW", 0]
temperature = 2

[fluid.boundary.right]
outflow = true

[obstacle]
shape = "box"
lower = [0.4, 0.0]
upper = [0.6, 0.1]
temperature = 0
"#;

/// Run a case on a big-stack thread (exmex parses under toml; see common).
fn run_case(name: &str, text: &str) -> (PathBuf, Result<tfsi_fluid::run::RunSummary, FluidError>) {
    let dir = temp_dir(name);
    let path = dir.join("fluid.toml");
    std::fs::write(&path, text).unwrap();
    let p = path.clone();
    let r = std::thread::Builder::new()
        .stack_size(8 << 20)
        .spawn(move || run_file(&p, None))
        .unwrap()
        .join()
        .unwrap();
    (dir, r)
}

/// `check_file` on a case, on a big-stack thread as [`run_case`].
fn check_case(name: &str, text: &str, coupled: bool) -> Result<String, FluidError> {
    let dir = temp_dir(name);
    let path = dir.join("fluid.toml");
    std::fs::write(&path, text).unwrap();
    std::thread::Builder::new()
        .stack_size(8 << 20)
        .spawn(move || check_file(&path, coupled))
        .unwrap()
        .join()
        .unwrap()
}

fn pvd_entries(dir: &std::path::Path) -> usize {
    std::fs::read_to_string(dir.join("out/fluid.pvd"))
        .unwrap()
        .matches("<DataSet")
        .count()
}

#[test]
fn standalone_run_writes_every_step_with_all_fields() {
    let (dir, r) = run_case("ok", &CASE.replace("INFLOW", "4 * y * (0.25 - y) / 0.25^2"));
    let s = r.unwrap();
    assert_eq!(s.steps, 5);
    assert!((s.final_time - 0.5).abs() < 1e-12);
    assert_eq!(pvd_entries(&dir), 6, "initial state plus five steps");
    let vtu = std::fs::read_to_string(dir.join("out/fluid/fluid_000005.vtu")).unwrap();
    for (name, _) in tfsi_protocol::FLUID_OUTPUT_FIELDS {
        assert!(
            vtu.contains(&format!("Name=\"{name}\"")),
            "missing field {name}"
        );
    }
}

#[test]
fn diverging_step_names_step_time_and_field_and_keeps_earlier_output() {
    // The inflow becomes NaN after t = 0.25 (sqrt of a negative number).
    let (dir, r) = run_case("nan", &CASE.replace("INFLOW", "sqrt(0.25 - t)"));
    let e = r.unwrap_err();
    let msg = e.to_string();
    eprintln!("{msg}");
    assert!(matches!(e, FluidError::Diverged { step: 3, .. }), "{msg}");
    assert!(
        msg.contains("step 3") && msg.contains("3.0") && msg.contains("momentum"),
        "{msg}"
    );
    assert_eq!(
        pvd_entries(&dir),
        3,
        "initial state and steps 1, 2 stay on disk"
    );
}

#[test]
fn unknown_boundary_tag_lists_the_known_ones() {
    let (_, r) = run_case(
        "tag",
        &CASE
            .replace("INFLOW", "1")
            .replace("[fluid.boundary.right]", "[fluid.boundary.outlet]"),
    );
    let msg = r.unwrap_err().to_string();
    assert!(
        msg.contains("`outlet`") && msg.contains("bottom, left, right, top"),
        "{msg}"
    );
}

#[test]
fn bad_expression_and_unknown_key_are_named() {
    let (_, r) = run_case("expr", &CASE.replace("INFLOW", "4 * (y"));
    let msg = r.unwrap_err().to_string();
    eprintln!("{msg}");
    assert!(
        msg.contains("velocity") && msg.contains("line 24") && msg.contains("4 * (y"),
        "{msg}"
    );
    let (_, r) = run_case(
        "key",
        &CASE.replace("INFLOW", "1").replace(
            "conductivity = 0.01",
            "conductivity = 0.01\nconductivty = 3",
        ),
    );
    let msg = r.unwrap_err().to_string();
    assert!(msg.contains("conductivty"), "{msg}");
}

/// `[fluid.overlap] solid_dilatation` is the OpenFOAM backend's: the
/// built-in fluid says so instead of running another model silently.
#[test]
fn solid_dilatation_is_refused_with_the_reason() {
    let (_, r) = run_case(
        "dilatation",
        &CASE.replace("INFLOW", "1").replace(
            "[fluid.material]",
            "[fluid.overlap]\nsolid_dilatation = true\n\n[fluid.material]",
        ),
    );
    let msg = r.unwrap_err().to_string();
    eprintln!("{msg}");
    assert!(
        msg.contains("solid_dilatation") && msg.contains("OpenFOAM") && msg.contains("div u = 0"),
        "{msg}"
    );
}

/// The same box given as `shape = "polygons"` runs the case to the bit,
/// and a malformed polygon list is named.
#[test]
fn a_box_given_as_a_polygon_runs_the_same_case_and_bad_polygons_are_named() {
    let case = CASE.replace("INFLOW", "4 * y * (0.25 - y) / 0.25^2");
    let as_polygon = |polygons: &str| {
        case.replace(
            "shape = \"box\"\nlower = [0.4, 0.0]\nupper = [0.6, 0.1]",
            &format!("shape = \"polygons\"\npolygons = {polygons}"),
        )
    };
    let polygon = as_polygon("[[[0.4, 0.0], [0.6, 0.0], [0.6, 0.1], [0.4, 0.1]]]");
    assert_ne!(polygon, case);
    let (boxed, r) = run_case("box", &case);
    r.unwrap();
    let (poly, r) = run_case("polygon", &polygon);
    r.unwrap();
    let last = |dir: &std::path::Path| {
        let mut files: Vec<_> = std::fs::read_dir(dir.join("out/fluid"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        files.sort();
        std::fs::read(files.last().unwrap()).unwrap()
    };
    assert!(last(&boxed) == last(&poly), "the last VTU files differ");
    for (polygons, expected) in [
        ("[]", "`polygons` is empty"),
        ("[[[0.4, 0.0], [0.6, 0.0]]]", "polygon 0 has 2 vertices"),
    ] {
        let (_, r) = run_case("bad-polygon", &as_polygon(polygons));
        let msg = r.unwrap_err().to_string();
        assert!(msg.contains(expected) && msg.contains("obstacle"), "{msg}");
    }
}

const UNSTEADY: &str = r#"
    [material]
    density = 1.0
    viscosity = 0.01
    specific_heat = 1.0
    conductivity = 0.01
    [time]
    scheme = "bdf2"
    [boundary.left]
    velocity = ["4 * y * (0.4 - y) / 0.16 * (1 - exp(-10 * t))", 0]
    temperature = 1
    [boundary.right]
    outflow = true
"#;

/// The penalty of a disk (radius 0.08 at (0.4, 0.2)) at temperature 2,
/// moving along x at `speed`, on `f`'s grid: the repeated-step tests' input.
fn hot_disk_penalty(f: &tfsi_fluid::FluidSolver, speed: f64) -> PenaltyData {
    let disk = ObstacleShape::Disk {
        centre: [0.4, 0.2],
        radius: 0.08,
    };
    let w = region_weights(f.space(), &disk, 8);
    let velocity = [Expr::constant(speed), Expr::constant(0.0)];
    obstacle_penalty(f.space(), &w, &velocity, Some(&Expr::constant(2.0)), 0.0)
}

/// The coupling repeats a step from its checkpoint: the same inputs must
/// give the same fields to the bit, other inputs other fields, and BDF2's
/// history must come back with the state.
#[test]
fn checkpoint_restore_repeats_a_step_bitwise() {
    let mut f = solver(UNSTEADY, [0.0, 0.0], [1.0, 0.4], 10, 4);
    let pen = hot_disk_penalty(&f, 0.0);
    for _ in 0..2 {
        f.advance(0.05, &pen).unwrap();
    }
    f.checkpoint();
    f.advance(0.05, &pen).unwrap();
    let (u1, t1, p1) = (
        f.velocity().to_vec(),
        f.temperature().to_vec(),
        f.pressure().to_vec(),
    );
    // A different penalty (the obstacle moving) changes the result ...
    f.restore().unwrap();
    f.advance(0.05, &hot_disk_penalty(&f, 0.1)).unwrap();
    assert_ne!(f.velocity(), &u1[..]);
    // ... and repeating the original step reproduces it exactly.
    f.restore().unwrap();
    assert_eq!(f.step(), 2);
    let r = f.advance(0.05, &pen).unwrap();
    assert_eq!(f.velocity(), &u1[..]);
    assert_eq!(f.temperature(), &t1[..]);
    assert_eq!(f.pressure(), &p1[..]);
    assert_eq!(r.step, 3);
}

/// With `solver.warm_start` a repeated step starts from the last attempt:
/// it reaches the same discrete solution (within the nonlinear tolerance,
/// not bitwise) in fewer iterations, and a step after a commit starts from
/// the extrapolation again (the last attempt is of another step).
#[test]
fn a_warm_started_repeated_step_reaches_the_same_solution_in_fewer_iterations() {
    let cfg = format!("[solver]\nwarm_start = true\nmax_nonlinear_iterations = 50\n{UNSTEADY}");
    let mut f = solver(&cfg, [0.0, 0.0], [1.0, 0.4], 10, 4);
    let pen = hot_disk_penalty(&f, 0.0);
    f.advance(0.05, &pen).unwrap();
    f.checkpoint();
    let first = f.advance(0.05, &pen).unwrap();
    let u1 = f.velocity().to_vec();
    f.restore().unwrap();
    let repeated = f.advance(0.05, &pen).unwrap();
    let scale = u1.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let diff = max_abs_diff(&u1, f.velocity());
    assert!(
        diff <= 1e-8 * scale,
        "repeated step off by {diff} (max |u| {scale})"
    );
    assert!(
        repeated.picard_iterations < first.picard_iterations,
        "repeated step took {} iterations, the first {}",
        repeated.picard_iterations,
        first.picard_iterations
    );
    // The next step is a new one: it starts from the extrapolation and
    // matches a solver that never repeated a step.
    f.checkpoint();
    f.advance(0.05, &pen).unwrap();
    let mut cold = solver(&cfg, [0.0, 0.0], [1.0, 0.4], 10, 4);
    for _ in 0..3 {
        cold.advance(0.05, &pen).unwrap();
    }
    let diff = max_abs_diff(cold.velocity(), f.velocity());
    assert!(diff <= 1e-8 * scale, "step 3 off by {diff}");
}

/// Flow past a penalised disk: the velocity at nodes fully inside falls
/// linearly with eps (Brinkman penalisation, the penalty force stays O(1)).
#[test]
fn velocity_inside_a_penalised_obstacle_vanishes_with_eps() {
    let mut prev: Option<f64> = None;
    for eps in [1e-3, 1e-4, 1e-5, 1e-6] {
        let cfg = format!(
            "penalty_relaxation_time = {eps}\n{}",
            UNSTEADY
                .replace("bdf2", "steady")
                .replace(" * (1 - exp(-10 * t))", "")
        );
        let mut f = solver(&cfg, [0.0, 0.0], [1.0, 0.4], 20, 8);
        let disk = ObstacleShape::Disk {
            centre: [0.4, 0.2],
            radius: 0.1,
        };
        let w = region_weights(f.space(), &disk, 8);
        let zero = [Expr::constant(0.0), Expr::constant(0.0)];
        f.advance(1.0, &obstacle_penalty(f.space(), &w, &zero, None, 0.0))
            .unwrap();
        let chi = f.solid_fraction();
        let inside = (0..f.n_nodes())
            .filter(|&i| chi[i] > 1.0 - 1e-12)
            .map(|i| f.velocity()[2 * i].hypot(f.velocity()[2 * i + 1]))
            .fold(0.0f64, f64::max);
        let umax = f.velocity().iter().fold(0.0f64, |a, v| a.max(v.abs()));
        eprintln!("obstacle eps = {eps:e}: max |u| inside = {inside:.3e} (max |u| = {umax:.3})");
        if let Some(p) = prev {
            let rate = (p / inside).log10();
            eprintln!("  rate per decade of eps: {rate:.2}");
            assert!(rate > 0.9, "rate {rate}");
        }
        prev = Some(inside);
    }
    assert!(prev.unwrap() < 1e-4);
}

#[test]
fn wrong_penalty_sizes_and_bad_steps_are_rejected() {
    let mut f = solver(UNSTEADY, [0.0, 0.0], [1.0, 0.4], 4, 2);
    let n = f.n_nodes();
    let e = f
        .advance(
            0.1,
            &PenaltyData::new(vec![0.0; n - 1], vec![0.0; 2 * n], vec![0.0; n]),
        )
        .unwrap_err();
    assert!(e.to_string().contains("`weight` has"), "{e}");
    let e = f
        .advance(
            0.1,
            &PenaltyData::new(vec![-1.0; n], vec![0.0; 2 * n], vec![0.0; n]),
        )
        .unwrap_err();
    assert!(
        e.to_string().contains("weight") && e.to_string().contains("node 0"),
        "{e}"
    );
    assert!(matches!(
        f.advance(0.0, &PenaltyData::none(n)),
        Err(FluidError::TimeStep(_))
    ));
    assert!(matches!(f.restore(), Err(FluidError::NoCheckpoint)));
}

/// The committed standalone case of benchmark 4's flow stays valid: it
/// parses, its mesh loads, and its four rock polygons' weights sum to their
/// area, 2 x 0.1 + 2 x 0.08 m^2, within 0.5 % (the sub-sampled rule on the
/// cut cells and the clamped negative Q2 integrals: 0.25 % on this grid).
#[test]
fn benchmark_4_flow_alone_case_is_valid_and_covers_the_rocks() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../cases/asperities/flow_alone.toml");
    let p = path.clone();
    let cfg = std::thread::Builder::new()
        .stack_size(8 << 20)
        .spawn(move || tfsi_fluid::run::RunConfig::from_file(&p))
        .unwrap()
        .join()
        .unwrap()
        .unwrap();
    let mesh = cfg.mesh.load(path.parent().unwrap()).unwrap();
    let space = tfsi_fluid::space::Space::new(&mesh, None).unwrap();
    let obstacle = cfg.obstacle.expect("the case has the rocks");
    let shape = obstacle.geometry().unwrap();
    let area: f64 = region_weights(&space, &shape, obstacle.subdivisions)
        .iter()
        .sum();
    let rocks = 2.0 * 0.1 + 2.0 * 0.08;
    eprintln!("flow_alone.toml: rock weights {area:.6} m^2, area {rocks} m^2");
    assert!((area - rocks).abs() < 5e-3 * rocks, "{area} vs {rocks}");
}

/// A closed, steady box: no outflow, so the solver fixes the pressure by
/// its mean; heat enters through the left wall and nothing prescribes a
/// temperature.
const CLOSED_STEADY: &str = r#"
[run]
dt = 1.0
end_time = 1.0
output = "out"

[mesh]
generator = "rectangle"
lower = [0.0, 0.0]
upper = [1.0, 1.0]
cells = [4, 4]
shape = "quad"

[fluid.material]
density = 1.0
viscosity = 0.01
specific_heat = 1.0
conductivity = 0.01

[fluid.time]
scheme = "steady"

[fluid.boundary.top]
velocity = [1, 0]

[fluid.boundary.left]
heat_flux = 1
"#;

#[test]
fn a_steady_energy_equation_without_a_temperature_condition_is_refused_standalone() {
    let (_, r) = run_case("steady-no-temperature", CLOSED_STEADY);
    let msg = r.unwrap_err().to_string();
    assert!(
        msg.contains("steady energy equation")
            && msg.contains("no temperature condition")
            && msg.contains("`temperature = ...`")
            && msg.contains("[fluid.boundary.<name>]"),
        "{msg}"
    );
    let checked = check_case("steady-no-temperature-check", CLOSED_STEADY, false)
        .unwrap_err()
        .to_string();
    let after_path = |m: &str| m.split_once("fluid.toml: ").unwrap().1.to_string();
    assert_eq!(after_path(&checked), after_path(&msg));
    // Coupled, the solid's penalty holds it where it overlaps.
    let summary = check_case("steady-coupled", CLOSED_STEADY, true).unwrap();
    assert!(
        summary.contains("held by the solid's thermal penalty"),
        "{summary}"
    );
    // So does an obstacle with a temperature, or a temperature boundary.
    let obstacle = format!(
        "{CLOSED_STEADY}\n[obstacle]\nshape = \"box\"\nlower = [0.4, 0.4]\nupper = [0.6, 0.6]\ntemperature = 300\n"
    );
    let summary = check_case("steady-obstacle", &obstacle, false).unwrap();
    assert!(summary.contains("held by the obstacle's"), "{summary}");
    let wall = CLOSED_STEADY.replace("heat_flux = 1", "temperature = 300");
    let summary = check_case("steady-wall", &wall, false).unwrap();
    assert!(!summary.contains("temperature:"), "{summary}");
    // Storage holds a transient one.
    let euler = CLOSED_STEADY.replace("scheme = \"steady\"", "scheme = \"euler\"");
    check_case("euler", &euler, false).unwrap();
}

#[test]
fn check_says_how_the_pressure_is_fixed() {
    let wall = CLOSED_STEADY.replace("heat_flux = 1", "temperature = 300");
    let summary = check_case("closed", &wall, false).unwrap();
    assert!(
        summary.contains("pressure: fixed by its mean, no outflow boundary"),
        "{summary}"
    );
    let open = CASE.replace("INFLOW", "1");
    let summary = check_case("open", &open, false).unwrap();
    assert!(
        summary.contains("pressure: level set by the outflow boundary"),
        "{summary}"
    );
}
