//! OpenFOAM as the fluid participant, driven by a test coordinator on
//! loopback: penalty convergence, bitwise repeats, commit, finish, faults.
//! The case is foam_cases/couette (3.1): the plate (y > 0.05 m) is the
//! penalised box.

mod common;

use std::time::Duration;

use common::*;
use tfsi_protocol::{AdvanceRequest, FunctionSpace, ParticipantKind, ProtocolError};

const DT: f64 = 0.01;
const PLATE_U: [f64; 2] = [0.05, 0.0];
const PLATE_T: f64 = 283.0;
const T0: f64 = 273.0;

fn in_plate(c: [f64; 2]) -> bool {
    c[1] > 0.05
}

fn request(
    step: u64,
    iteration: u32,
    t: f64,
    inputs: Vec<tfsi_protocol::FieldData>,
) -> AdvanceRequest {
    AdvanceRequest {
        step,
        iteration,
        t,
        dt: DT,
        inputs,
    }
}

/// One step from rest with the plate penalised at `eps`: the relative error
/// of the plate's mean velocity and temperature.
fn one_step_errors(eps: f64, name: &str) -> (f64, f64) {
    let dir = scratch(name);
    let case = prepare(&dir, "couette", DT, eps, &[]);
    let mut s = launch(&format!("eps{}", std::process::id()), &case, 1, &[]);
    let reg = s.register();
    let (inputs, covered) = box_inputs(&reg, in_plate, PLATE_U, PLATE_T);
    let out = s.advance(&request(0, 0, 0.0, inputs)).outputs;
    let u = box_mean(field(&out, "velocity"), &covered, 0);
    let t = box_mean(field(&out, "temperature"), &covered, 0);
    s.fluid()
        .finish("test done", Duration::from_secs(30))
        .unwrap();
    assert!(
        s.wait_exit(Duration::from_secs(60)).success(),
        "{}",
        s.log_text()
    );
    (
        (u - PLATE_U[0]).abs() / PLATE_U[0],
        (t - PLATE_T).abs() / (PLATE_T - T0),
    )
}

#[test]
fn the_penalised_box_follows_the_solid_as_eps_falls() {
    if !openfoam_ready() {
        return;
    }
    // Without diffusion a covered cell at rest reaches u_s / (1 + eps/dt)
    // in one implicit step: relative error eps / (dt + eps), first order in
    // eps; diffusion into the unpenalised channel only adds to it.
    let (u3, t3) = one_step_errors(1e-3, "eps3");
    let (u5, t5) = one_step_errors(1e-5, "eps5");
    let bound = |eps: f64| eps / (DT + eps);
    eprintln!("eps 1e-3: u error {u3:.3e}, T error {t3:.3e}; eps 1e-5: u {u5:.3e}, T {t5:.3e}");
    for (e, eps) in [(u3, 1e-3), (t3, 1e-3), (u5, 1e-5), (t5, 1e-5)] {
        assert!(
            e >= 0.99 * bound(eps),
            "error {e} below the no-diffusion value {}",
            bound(eps)
        );
        assert!(
            e < 1.5 * bound(eps),
            "error {e} far above the no-diffusion value {}",
            bound(eps)
        );
    }
    // First order: 100x smaller eps, ~100x smaller error.
    assert!(u5 / u3 < 0.02 && t5 / t3 < 0.02, "{u5}/{u3}, {t5}/{t3}");
}

#[test]
fn steps_repeat_bitwise_commit_and_finish() {
    if !openfoam_ready() {
        return;
    }
    let dir = scratch("repeat");
    let case = prepare(&dir, "couette", DT, 1e-6, &["WRITE_INTERVAL=1000"]);
    let mut s = launch(&format!("repeat{}", std::process::id()), &case, 1, &[]);
    let reg = s.register();

    // The registration follows the fluid-participant contract.
    assert_eq!(reg.kind, ParticipantKind::Fluid);
    assert_eq!(reg.space, FunctionSpace::Cell);
    assert_eq!(
        reg.reads,
        [
            "penalty_weight",
            "solid_velocity",
            "solid_temperature",
            "solid_fraction"
        ]
    );
    assert_eq!(reg.writes, ["velocity", "temperature", "pressure"]);
    assert_eq!(reg.mesh.dim, 2);
    let (_, areas) = cell_geometry(&reg);
    assert_eq!(areas.len(), 2 * 40, "couette defaults NX = 2, NY = 40");
    let total: f64 = areas.iter().sum();
    assert!((total - 0.02 * 0.1).abs() < 1e-15, "grid area {total}");
    assert!(reg.mesh.points.chunks(3).all(|p| p[2] == 0.0));

    let (a, covered) = box_inputs(&reg, in_plate, PLATE_U, PLATE_T);
    let (b, _) = box_inputs(&reg, in_plate, [0.1, 0.0], 290.0);

    let out1 = s.advance(&request(0, 0, 0.0, a.clone())).outputs;
    let out2 = s.advance(&request(0, 1, 0.0, b.clone())).outputs;
    let out3 = s.advance(&request(0, 2, 0.0, a.clone())).outputs;
    for name in ["velocity", "temperature", "pressure"] {
        assert_eq!(bits(field(&out1, name)), bits(field(&out3, name)), "{name}");
    }
    assert_ne!(
        bits(field(&out1, "velocity")),
        bits(field(&out2, "velocity"))
    );
    let u_b = box_mean(field(&out2, "velocity"), &covered, 0);
    assert!(
        (u_b - 0.1).abs() < 1e-3 * 0.1,
        "plate mean {u_b} with u_s = 0.1"
    );

    // Out of order: commit of a step never advanced, a new step before the
    // current one is committed, a wrong dt.
    let err = s
        .fluid()
        .commit(5, DT, Duration::from_secs(10))
        .unwrap_err();
    assert!(err.to_string().contains("not advanced"), "{err}");
    let err = s
        .fluid()
        .advance(&request(1, 0, DT, a.clone()), Duration::from_secs(10))
        .unwrap_err();
    assert!(err.to_string().contains("not committed"), "{err}");
    let mut wrong_dt = request(0, 3, 0.0, a.clone());
    wrong_dt.dt = 2.0 * DT;
    let err = s
        .fluid()
        .advance(&wrong_dt, Duration::from_secs(10))
        .unwrap_err();
    assert!(err.to_string().contains("deltaT"), "{err}");

    s.fluid().commit(0, DT, Duration::from_secs(10)).unwrap();
    let err = s
        .fluid()
        .advance(&request(1, 0, 0.0, a.clone()), Duration::from_secs(10))
        .unwrap_err();
    assert!(
        err.to_string().contains("checkpoint is at t = 0.01"),
        "{err}"
    );

    // The next step starts from the committed one: the channel below the
    // plate has been dragged further.
    let out4 = s.advance(&request(1, 0, DT, a.clone())).outputs;
    let channel: Vec<bool> = covered.iter().map(|c| !c).collect();
    let drag1 = box_mean(field(&out1, "velocity"), &channel, 0);
    let drag2 = box_mean(field(&out4, "velocity"), &channel, 0);
    assert!(drag2 > drag1 && drag1 > 0.0, "{drag1} then {drag2}");
    let t_channel = box_mean(field(&out4, "temperature"), &channel, 0);
    assert!(t_channel > T0, "{t_channel}");
    s.fluid()
        .commit(1, 2.0 * DT, Duration::from_secs(10))
        .unwrap();

    s.fluid()
        .finish("test done", Duration::from_secs(30))
        .unwrap();
    let status = s.wait_exit(Duration::from_secs(60));
    assert!(status.success(), "exit {status}\n{}", s.log_text());
    // The committed state at t = 0.02 is written on finish.
    let u_file = std::fs::read_to_string(case.join("0.02/U")).unwrap();
    assert!(u_file.contains("internalField   nonuniform"), "{u_file}");
}

#[test]
fn a_missing_case_file_ends_with_an_error_naming_the_log() {
    if !openfoam_ready() {
        return;
    }
    let dir = scratch("missing");
    let case = prepare(&dir, "couette", DT, 1e-6, &[]);
    std::fs::remove_file(case.join("0/T")).unwrap();
    let mut s = launch(&format!("missing{}", std::process::id()), &case, 1, &[]);
    let status = s.wait_exit(Duration::from_secs(60));
    assert!(!status.success());
    let log = s.log_text();
    assert!(log.contains("T"), "{log}");
    let last = log.lines().last().unwrap_or_default();
    assert!(
        last.contains("error") && last.contains(&s.log.display().to_string()),
        "the last line should name the log: {last}"
    );
    // Nothing registered.
    assert!(s.coordinator.registered().is_empty());
}

#[test]
fn a_missing_library_is_a_clear_error() {
    if !openfoam_ready() {
        return;
    }
    let dir = scratch("nolib");
    let case = prepare(&dir, "couette", DT, 1e-6, &[]);
    let nowhere = dir.join("no-such-lib");
    let mut s = launch(
        &format!("nolib{}", std::process::id()),
        &case,
        1,
        &[("TFSI_OPENFOAM_LIB_DIR", nowhere.to_str().unwrap())],
    );
    let status = s.wait_exit(Duration::from_secs(30));
    assert!(!status.success());
    let log = s.log_text();
    assert!(
        log.contains("libtfsiFoam.so") && log.contains("build.sh") && log.contains("no-such-lib"),
        "{log}"
    );
}

#[test]
fn a_killed_solver_is_reported_lost_by_name() {
    if !openfoam_ready() {
        return;
    }
    let dir = scratch("killed");
    let case = prepare(&dir, "couette", DT, 1e-6, &[]);
    let mut s = launch(&format!("killed{}", std::process::id()), &case, 1, &[]);
    let reg = s.register();
    let (a, _) = box_inputs(&reg, in_plate, PLATE_U, PLATE_T);
    s.advance(&request(0, 0, 0.0, a.clone()));
    let killed = std::process::Command::new("kill")
        .args(["-KILL", &reg.pid.to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let err = s
        .fluid()
        .advance(&request(0, 1, 0.0, a), Duration::from_secs(40))
        .unwrap_err();
    assert_eq!(err.participant(), Some("fluid"), "{err}");
    assert!(
        matches!(
            err,
            ProtocolError::Lost { .. } | ProtocolError::Timeout { .. }
        ),
        "{err}"
    );
    let status = s.wait_exit(Duration::from_secs(30));
    assert!(!status.success());
    assert!(s.log_text().contains(&s.log.display().to_string()));
}

/// One advance on `np` ranks: (centroid, velocity, temperature) per cell,
/// sorted by centroid so that serial and parallel orders compare.
fn one_step_by_position(np: usize, name: &str) -> Vec<([f64; 2], [f64; 2], f64)> {
    let dir = scratch(name);
    let case = prepare(&dir, "couette", DT, 1e-4, &[]);
    let mut s = launch(&format!("{name}{}", std::process::id()), &case, np, &[]);
    let reg = s.register();
    let (inputs, _) = box_inputs(&reg, in_plate, PLATE_U, PLATE_T);
    let mut out = Vec::new();
    for step in 0..2u64 {
        let t = step as f64 * DT;
        out = s.advance(&request(step, 0, t, inputs.clone())).outputs;
        s.fluid()
            .commit(step, t + DT, Duration::from_secs(20))
            .unwrap();
    }
    s.fluid()
        .finish("test done", Duration::from_secs(30))
        .unwrap();
    assert!(
        s.wait_exit(Duration::from_secs(60)).success(),
        "{}",
        s.log_text()
    );
    let (centroids, _) = cell_geometry(&reg);
    let u = field(&out, "velocity");
    let t = field(&out, "temperature");
    let mut cells: Vec<_> = centroids
        .iter()
        .enumerate()
        .map(|(i, &c)| (c, [u.values[2 * i], u.values[2 * i + 1]], t.values[i]))
        .collect();
    cells.sort_by(|a, b| (a.0[1], a.0[0]).partial_cmp(&(b.0[1], b.0[0])).unwrap());
    cells
}

#[test]
fn two_ranks_agree_with_serial() {
    if !openfoam_ready() {
        return;
    }
    let serial = one_step_by_position(1, "serial");
    let parallel = one_step_by_position(2, "parallel");
    assert_eq!(serial.len(), parallel.len());
    let u_scale = PLATE_U[0];
    let worst = serial
        .iter()
        .zip(&parallel)
        .map(|(a, b)| ((a.1[0] - b.1[0]).abs() / u_scale).max((a.2 - b.2).abs() / a.2))
        .fold(0.0, f64::max);
    eprintln!("np 2 vs serial: largest relative difference {worst:.2e}");
    for (a, b) in serial.iter().zip(&parallel) {
        assert!((a.0[0] - b.0[0]).abs() < 1e-12 && (a.0[1] - b.0[1]).abs() < 1e-12);
        for c in 0..2 {
            assert!((a.1[c] - b.1[c]).abs() <= 1e-6 * u_scale, "{a:?} vs {b:?}");
        }
        assert!((a.2 - b.2).abs() <= 1e-6 * a.2, "{a:?} vs {b:?}");
    }
}
