//! OpenFOAM as the fluid participant, driven by a test coordinator on
//! loopback: penalty convergence, bitwise repeats, steps of changing dt,
//! the heat balance, commit, finish, faults.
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
    request_dt(step, iteration, t, DT, inputs)
}

fn request_dt(
    step: u64,
    iteration: u32,
    t: f64,
    dt: f64,
    inputs: Vec<tfsi_protocol::FieldData>,
) -> AdvanceRequest {
    AdvanceRequest {
        step,
        iteration,
        t,
        dt,
        inputs,
    }
}

/// The fields an advance answers, bit for bit.
fn answer_bits(out: &[tfsi_protocol::FieldData]) -> Vec<(String, Vec<u64>)> {
    ["velocity", "temperature", "pressure"]
        .iter()
        .map(|n| (n.to_string(), bits(field(out, n))))
        .collect()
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
    wrong_dt.dt = -DT;
    let err = s
        .fluid()
        .advance(&wrong_dt, Duration::from_secs(10))
        .unwrap_err();
    assert!(err.to_string().contains("dt must be positive"), "{err}");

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

/// Two steps on `np` ranks: (centroid, velocity, temperature) per cell of
/// the last, sorted by centroid so that serial and parallel orders compare,
/// and its heat balance.
type ByPosition = (Vec<([f64; 2], [f64; 2], f64)>, tfsi_protocol::HeatBalance);

fn one_step_by_position(np: usize, name: &str) -> ByPosition {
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
    let balance = tfsi_protocol::HeatBalance::from_fields(&out).expect("a heat balance");
    (cells, balance)
}

#[test]
fn two_ranks_agree_with_serial() {
    if !openfoam_ready() {
        return;
    }
    let (serial, serial_heat) = one_step_by_position(1, "serial");
    let (parallel, parallel_heat) = one_step_by_position(2, "parallel");
    assert_eq!(serial.len(), parallel.len());
    // The balance is summed over the ranks, the faces between them left out.
    for (a, b) in [
        (serial_heat.stored, parallel_heat.stored),
        (serial_heat.boundary, parallel_heat.boundary),
        (serial_heat.source, parallel_heat.source),
        (serial_heat.exchanged, parallel_heat.exchanged),
    ] {
        assert!(
            (a - b).abs() <= 1e-6 * serial_heat.stored.abs(),
            "{serial_heat:?} vs {parallel_heat:?}"
        );
    }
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

/// Steps of `dts` from rest on the couette case with the plate penalised,
/// each tried first at the dts in `tries` of it (answers discarded), then
/// at its own dt with `repeats` extra iterations of other inputs and the
/// same again (which must answer the same bits); the answer of each step.
fn steps_of(
    name: &str,
    scheme: &str,
    dts: &[f64],
    tries: &[Vec<f64>],
    repeats: bool,
) -> Vec<Vec<(String, Vec<u64>)>> {
    let dir = scratch(name);
    let ddt = format!("DDT_SCHEME={scheme}");
    let case = prepare(&dir, "couette", DT, 1e-4, &[&ddt, "WRITE_INTERVAL=1000"]);
    let mut s = launch(&format!("{name}{}", std::process::id()), &case, 1, &[]);
    let reg = s.register();
    let (a, _) = box_inputs(&reg, in_plate, PLATE_U, PLATE_T);
    let (b, _) = box_inputs(&reg, in_plate, [0.1, 0.0], 290.0);
    let mut t = 0.0;
    let mut answers = Vec::new();
    for (step, &dt) in dts.iter().enumerate() {
        let step = step as u64;
        let mut iteration = 0;
        let mut advance = |dt: f64, inputs: &Vec<tfsi_protocol::FieldData>| {
            let out = s
                .advance(&request_dt(step, iteration, t, dt, inputs.clone()))
                .outputs;
            iteration += 1;
            out
        };
        for &other in tries.get(step as usize).into_iter().flatten() {
            advance(other, &a);
        }
        let first = answer_bits(&advance(dt, &a));
        if repeats {
            advance(dt, &b);
            let again = answer_bits(&advance(dt, &a));
            assert_eq!(
                first, again,
                "{scheme}: step {step} (dt {dt}) repeated with the same inputs"
            );
        }
        answers.push(first);
        t += dt;
        s.fluid()
            .commit(step, t, Duration::from_secs(20))
            .unwrap_or_else(|e| panic!("{e}\n{}", s.log_text()));
    }
    s.fluid()
        .finish("test done", Duration::from_secs(30))
        .unwrap();
    assert!(
        s.wait_exit(Duration::from_secs(60)).success(),
        "{}",
        s.log_text()
    );
    answers
}

#[test]
fn a_shortened_step_is_the_step_a_fresh_run_takes() {
    if !openfoam_ready() {
        return;
    }
    // Half steps, then a full one. In one run the second step is first
    // tried at the full dt and solved again at half (as `reduce_dt` does
    // after an unconverged attempt), and every step is repeated; the other
    // run takes the half steps straight away. The backward scheme reads the
    // previous step's size (deltaT0): the retried second step must see the
    // first's, not its discarded attempt's, and the repeated third (the
    // first after the dt changes) the second's in every iteration.
    for scheme in ["Euler", "backward"] {
        let dts = [0.5 * DT, 0.5 * DT, DT];
        let retried = steps_of(
            &format!("retried-{scheme}"),
            scheme,
            &dts,
            &[vec![], vec![DT]],
            true,
        );
        let fresh = steps_of(&format!("fresh-{scheme}"), scheme, &dts, &[], false);
        for (step, (r, f)) in retried.iter().zip(&fresh).enumerate() {
            assert_eq!(r, f, "{scheme}: step {step} retried vs fresh");
        }
    }
}

/// What the T solver's tolerance leaves of the heat balance (W/m): OpenFOAM
/// stops at sum |b - A T| <= 1e-13 normFactor, normFactor = sum |A (T -
/// mean T)| + |b - A mean T| ~ 2 sum |A (T - mean T)|, here dominated by
/// the diagonal V (1/dt + chi/eps); times rho c per unit depth (3.1's fluid
/// of `prepare`, rho c = 4.2e6 J/(m³ K)), with ten times the room.
fn solver_allowance(
    areas: &[f64],
    covered: &[bool],
    temperature: &[f64],
    dt: f64,
    eps: f64,
) -> f64 {
    let mean = temperature.iter().sum::<f64>() / temperature.len() as f64;
    let diagonal: f64 = areas
        .iter()
        .zip(covered)
        .zip(temperature)
        .map(|((a, &c), t)| a * (1.0 / dt + if c { 1.0 / eps } else { 0.0 }) * (t - mean).abs())
        .sum();
    10.0 * 1e-13 * 2.0 * 4.2e6 * diagonal
}

#[test]
fn the_heat_balance_closes_and_the_bounds_are_the_data() {
    if !openfoam_ready() {
        return;
    }
    // Three steps of the plate dragging and heating the channel. Summed over
    // the cells, T's equation leaves stored = boundary + source + exchanged
    // but for the linear solver's residual (solver_allowance). With
    // heatStorage no the penalised water stores nothing.
    let eps = 1e-4;
    for (scheme, storage) in [("Euler", "yes"), ("backward", "yes"), ("backward", "no")] {
        let name = format!("balance-{scheme}-{storage}");
        let dir = scratch(&name);
        let ddt = format!("DDT_SCHEME={scheme}");
        let heat = format!("HEAT_STORAGE={storage}");
        let case = prepare(&dir, "couette", DT, eps, &[&ddt, &heat]);
        let mut s = launch(&format!("{name}{}", std::process::id()), &case, 1, &[]);
        let reg = s.register();
        let (a, covered) = box_inputs(&reg, in_plate, PLATE_U, PLATE_T);
        let (_, areas) = cell_geometry(&reg);
        for step in 0..3u64 {
            let t = step as f64 * DT;
            let out = s.advance(&request(step, 0, t, a.clone())).outputs;
            let b = tfsi_protocol::HeatBalance::from_fields(&out).expect("a heat balance");
            let allowed = solver_allowance(
                &areas,
                &covered,
                &field(&out, "temperature").values,
                DT,
                eps,
            );
            eprintln!(
                "{scheme}, heat storage {storage}, step {step}: stored {:.6e}, boundary {:.6e}, \
                 source {:.6e}, exchanged {:.6e} W/m; imbalance {:.2e} W/m (allowed {allowed:.1e})",
                b.stored,
                b.boundary,
                b.source,
                b.exchanged,
                b.imbalance(),
            );
            // The plate heats the water in the first step (backward's
            // second then overshoots its jump and gives some back).
            assert!(step > 0 || b.exchanged > 0.0 && b.stored > 0.0, "{b:?}");
            assert!(b.source > 0.0, "the channel's shear heats it: {b:?}");
            assert!(
                b.imbalance().abs() <= allowed,
                "{b:?}, allowed {allowed:.2e}"
            );
            // Only the bottom wall prescribes T (273 K, the initial field's).
            assert_eq!(
                tfsi_protocol::diagnostics::bounds_from_fields(&out),
                Some((T0, T0))
            );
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
    }
}
