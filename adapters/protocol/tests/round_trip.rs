//! Real zenoh sessions on loopback: register -> advance x N -> commit ->
//! finish, with values compared bit for bit.

mod common;

use std::net::TcpListener;
use std::sync::mpsc;
use std::thread;
use std::time::{Duration, Instant};

use common::*;
use tfsi_protocol::{
    serve, serve_staged, AdvanceRequest, FieldData, Participant, ProtocolError, Register,
    ServeOptions, ServeSummary, Setup,
};

/// Echoes every input and adds `doubled`: 2 x the first input + step, so the
/// test sees both transport fidelity and that the backend really ran.
struct Echo {
    registration: Register,
    committed: Vec<(u64, f64)>,
    finished: bool,
}

impl Participant for Echo {
    fn registration(&self) -> Register {
        self.registration.clone()
    }
    fn advance(&mut self, req: &AdvanceRequest) -> Result<Vec<FieldData>, String> {
        if req.inputs.iter().any(|f| f.name == "panic") {
            panic!("solver blew up at step {}", req.step);
        }
        if req.inputs.iter().any(|f| f.name == "fail") {
            return Err(format!("linear solve diverged at t = {}", req.t));
        }
        let mut out = req.inputs.clone();
        if let Some(first) = req.inputs.first() {
            out.push(FieldData::new(
                "doubled",
                first.components as usize,
                first
                    .values
                    .iter()
                    .map(|v| 2.0 * v + req.step as f64)
                    .collect(),
            ));
        }
        Ok(out)
    }
    fn commit(&mut self, step: u64, t: f64) -> Result<(), String> {
        self.committed.push((step, t));
        Ok(())
    }
    fn finish(&mut self) -> Result<(), String> {
        self.finished = true;
        Ok(())
    }
    fn phase_timings(&self) -> Vec<(String, f64)> {
        vec![("solve".to_string(), 0.0)]
    }
}

fn spawn_echo(
    options: ServeOptions,
    run: &str,
    name: &str,
) -> thread::JoinHandle<Result<ServeSummary, ProtocolError>> {
    let run = run.to_string();
    let name = name.to_string();
    thread::spawn(move || {
        let p = Echo {
            registration: registration(&run, &name),
            committed: Vec::new(),
            finished: false,
        };
        serve(&options, &run, &name, p)
    })
}

/// Values that stress the byte transport: a deterministic pseudo-random
/// sweep over exponents, with NaN payloads, signed zeros and subnormals.
fn tricky_values(n: usize) -> Vec<f64> {
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    (0..n)
        .map(|i| match i % 97 {
            0 => -0.0,
            1 => f64::from_bits(0x7ff4_0000_0000_0000 | i as u64), // signalling-NaN pattern
            2 => f64::MIN_POSITIVE / 3.0,
            _ => {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                f64::from_bits(state & 0xbfff_ffff_ffff_ffff) // finite or NaN, any sign
            }
        })
        .collect()
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

#[test]
fn register_advance_commit_finish_bit_identical() {
    let run = run_id("roundtrip");
    let c = coordinator(&run);
    let solid = spawn_echo(serve_options(&c), &run, "solid");
    let regs = c
        .wait_for_registrations(&["solid"], Duration::from_secs(10))
        .unwrap();
    assert_eq!(regs[0].participant, "solid");
    assert_eq!(regs[0].mesh.n_points(), 5 * 4);
    let mesh = regs[0].mesh.to_mesh("solid").unwrap();
    assert_eq!(mesh.n_cells(), 4 * 3 * 2);

    let h = c.participant("solid").unwrap();
    let timeout = Duration::from_secs(10);
    let steps = 4;
    for step in 0..steps {
        for iteration in 0..2 {
            let values = tricky_values(999 + step as usize);
            let req = AdvanceRequest {
                step,
                iteration,
                t: step as f64 * 0.1,
                dt: 0.1,
                inputs: vec![FieldData::new("velocity", 3, values.clone())],
            };
            let resp = h.advance(&req, timeout).unwrap();
            assert_eq!(resp.outputs.len(), 2);
            assert_eq!(resp.outputs[0].name, "velocity");
            assert_eq!(resp.outputs[0].components, 3);
            assert!(same_bits(&resp.outputs[0].values, &values));
            let doubled: Vec<f64> = values.iter().map(|v| 2.0 * v + step as f64).collect();
            assert!(same_bits(&resp.outputs[1].values, &doubled));
            assert_eq!(resp.timings.phases, vec![("solve".to_string(), 0.0)]);
            assert!(resp.timings.advance_seconds >= 0.0);
        }
        h.commit(step, (step + 1) as f64 * 0.1, timeout).unwrap();
    }
    h.finish("end of run", timeout).unwrap();
    let summary = solid.join().unwrap().unwrap();
    assert_eq!(
        summary,
        ServeSummary {
            advances: 2 * steps,
            commits: steps,
            failures: 0
        }
    );
    c.close().unwrap();
}

#[test]
fn a_million_doubles_cross_intact() {
    let run = run_id("million");
    let c = coordinator(&run);
    let fluid = spawn_echo(serve_options(&c), &run, "fluid");
    c.wait_for_registrations(&["fluid"], Duration::from_secs(10))
        .unwrap();
    let h = c.participant("fluid").unwrap();
    let values = tricky_values(1_000_000);
    let req = AdvanceRequest {
        step: 1,
        iteration: 0,
        t: 0.0,
        dt: 1.0,
        inputs: vec![FieldData::new("temperature", 1, values.clone())],
    };
    let resp = h.advance(&req, Duration::from_secs(30)).unwrap();
    assert!(same_bits(&resp.outputs[0].values, &values));
    resp.outputs[1].check("fluid", 1_000_000, 1).unwrap();
    h.finish("done", Duration::from_secs(10)).unwrap();
    fluid.join().unwrap().unwrap();
}

#[test]
fn errors_and_panics_in_the_backend_become_failed_replies() {
    let run = run_id("failed");
    let c = coordinator(&run);
    let solid = spawn_echo(serve_options(&c), &run, "solid");
    c.wait_for_registrations(&["solid"], Duration::from_secs(10))
        .unwrap();
    let h = c.participant("solid").unwrap();
    let t = Duration::from_secs(10);
    let ask = |name: &str| AdvanceRequest {
        step: 2,
        iteration: 5,
        t: 0.5,
        dt: 0.1,
        inputs: vec![FieldData::new(name, 1, vec![1.0])],
    };
    match h.advance(&ask("fail"), t) {
        Err(ProtocolError::Failed {
            participant,
            message,
            ..
        }) => {
            assert_eq!(participant, "solid");
            assert!(message.contains("diverged at t = 0.5"), "{message}");
            assert!(message.contains("step 2 iteration 5"), "{message}");
        }
        other => panic!("expected Failed, got {other:?}"),
    }
    let err = h.advance(&ask("panic"), t).unwrap_err().to_string();
    assert!(
        err.contains("solid") && err.contains("panicked") && err.contains("blew up at step 2"),
        "{err}"
    );
    // The participant is still serving after both.
    assert_eq!(h.advance(&ask("ok"), t).unwrap().outputs.len(), 2);
    h.finish("done", t).unwrap();
    let summary = solid.join().unwrap().unwrap();
    assert_eq!(summary.failures, 2);
}

#[test]
fn a_participant_started_before_the_coordinator_still_registers() {
    // Reserve a port, start the participant first, then the coordinator.
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let run = run_id("early");
    let mut options = ServeOptions::new(vec![endpoint.clone()]);
    options.heartbeat_interval = Duration::from_millis(200);
    let solid = spawn_echo(options, &run, "solid");
    thread::sleep(Duration::from_millis(800));
    let c = tfsi_protocol::Coordinator::open(
        &run,
        &tfsi_protocol::CoordinatorOptions {
            network: tfsi_protocol::NetworkConfig {
                listen: vec![endpoint],
                connect: vec![],
            },
            ..Default::default()
        },
    )
    .unwrap();
    c.wait_for_registrations(&["solid"], Duration::from_secs(15))
        .unwrap();
    c.participant("solid")
        .unwrap()
        .finish("done", Duration::from_secs(10))
        .unwrap();
    solid.join().unwrap().unwrap();
}

#[test]
fn participants_exit_when_the_coordinator_goes_silent() {
    let run = run_id("orphan");
    let c = coordinator(&run);
    let mut options = serve_options(&c);
    options.coordinator_lost_after = Duration::from_secs(1);
    let solid = spawn_echo(options, &run, "solid");
    c.wait_for_registrations(&["solid"], Duration::from_secs(10))
        .unwrap();
    let start = Instant::now();
    drop(c);
    match solid.join().unwrap() {
        Err(ProtocolError::Lost { participant, .. }) => assert_eq!(participant, "coordinator"),
        other => panic!("expected Lost coordinator, got {other:?}"),
    }
    assert!(
        start.elapsed() < Duration::from_secs(5),
        "{:?}",
        start.elapsed()
    );
}

#[test]
fn two_participants_are_served_concurrently_in_one_run() {
    let run = run_id("two");
    let c = coordinator(&run);
    let solid = spawn_echo(serve_options(&c), &run, "solid");
    let fluid = spawn_echo(serve_options(&c), &run, "fluid");
    let regs = c
        .wait_for_registrations(&["solid", "fluid"], Duration::from_secs(10))
        .unwrap();
    assert_eq!(
        regs.iter()
            .map(|r| r.participant.as_str())
            .collect::<Vec<_>>(),
        ["solid", "fluid"]
    );
    let hs = c.participant("solid").unwrap();
    let hf = c.participant("fluid").unwrap();
    let t = Duration::from_secs(10);
    let req = |x: f64| AdvanceRequest {
        step: 0,
        iteration: 0,
        t: 0.0,
        dt: 1.0,
        inputs: vec![FieldData::new("x", 1, vec![x])],
    };
    // Jacobi-style: both at once from two threads.
    let hs2 = hs.clone();
    let th = thread::spawn(move || hs2.advance(&req(1.0), t).unwrap());
    let rf = hf.advance(&req(2.0), t).unwrap();
    let rs = th.join().unwrap();
    assert_eq!(rs.outputs[1].values, [2.0]);
    assert_eq!(rf.outputs[1].values, [4.0]);
    for (name, r) in c.finish_all("done", t) {
        r.unwrap_or_else(|e| panic!("{name}: {e}"));
    }
    solid.join().unwrap().unwrap();
    fluid.join().unwrap().unwrap();
}

/// An [`Echo`] that registers first and is "built" afterwards: the build
/// ends when the test says so through `release` (or at once when the test
/// keeps no sender), then fails with `fail` if given. The gate, not a sleep,
/// orders the events, so the test holds on a loaded machine.
struct SlowSetup {
    registration: Register,
    release: mpsc::Receiver<()>,
    fail: Option<String>,
}

impl Setup for SlowSetup {
    type Participant = Echo;
    fn registration(&self) -> Register {
        self.registration.clone()
    }
    fn build(self) -> Result<Echo, String> {
        // A dropped sender ends the wait too.
        let _ = self.release.recv();
        if let Some(message) = self.fail {
            return Err(message);
        }
        Ok(Echo {
            registration: self.registration,
            committed: Vec::new(),
            finished: false,
        })
    }
}

fn spawn_staged(
    options: ServeOptions,
    run: &str,
    release: mpsc::Receiver<()>,
    fail: Option<&str>,
) -> thread::JoinHandle<Result<(ServeSummary, Option<Echo>), ProtocolError>> {
    let run = run.to_string();
    let fail = fail.map(str::to_string);
    thread::spawn(move || {
        let setup = SlowSetup {
            registration: registration(&run, "fluid"),
            release,
            fail,
        };
        serve_staged(&options, &run, "fluid", setup)
    })
}

#[test]
fn a_staged_participant_registers_before_its_set_up_and_reports_it_with_the_first_advance() {
    let run = run_id("staged");
    let c = coordinator(&run);
    let (release, gate) = mpsc::channel();
    let fluid = spawn_staged(serve_options(&c), &run, gate, None);
    // Registered while its set-up cannot have ended: the gate is still shut.
    c.wait_for_registrations(&["fluid"], Duration::from_secs(10))
        .unwrap();
    let h = c.participant("fluid").unwrap();
    let t = Duration::from_secs(10);
    let req = |x: f64| AdvanceRequest {
        step: 1,
        iteration: 0,
        t: 0.0,
        dt: 1.0,
        inputs: vec![FieldData::new("x", 1, vec![x])],
    };
    // The first request is sent while the set-up is held, and is answered
    // only once the set-up is released.
    let sent = Instant::now();
    let first = {
        let h = h.clone();
        thread::spawn(move || h.advance(&req(1.5), t))
    };
    thread::sleep(Duration::from_millis(300));
    assert!(!first.is_finished(), "answered before the set-up ended");
    release.send(()).unwrap();
    let first = first.join().unwrap().unwrap();
    let answered = sent.elapsed().as_secs_f64();
    assert_eq!(first.outputs[1].values, [4.0]);
    // It waited for the set-up, and says so: the wait is part of the set-up
    // and of the time between sending and the answer.
    let timings = &first.timings;
    assert!(
        timings.waited_seconds > 0.0
            && timings.waited_seconds <= timings.setup_seconds
            && timings.waited_seconds <= answered,
        "{timings:?}, answered {answered} s after sending"
    );
    // Only once.
    let second = h.advance(&req(2.0), t).unwrap();
    assert_eq!(second.timings.setup_seconds, 0.0);
    assert_eq!(second.timings.waited_seconds, 0.0);
    assert!(h.commit_timed(1, 1.0, t).unwrap() >= 0.0);
    assert!(h.finish_timed("done", t).unwrap() >= 0.0);
    let (summary, echo) = fluid.join().unwrap().unwrap();
    assert_eq!(summary.advances, 2);
    let echo = echo.expect("the built participant comes back");
    assert_eq!(echo.committed, [(1, 1.0)]);
    assert!(echo.finished);
}

#[test]
fn a_failed_deferred_set_up_is_the_answer_to_the_next_request() {
    let run = run_id("stagedfail");
    let c = coordinator(&run);
    // No sender kept: the set-up ends at once, in failure.
    let fluid = spawn_staged(
        serve_options(&c),
        &run,
        mpsc::channel::<()>().1,
        Some("assembly: cell 7 is inverted"),
    );
    c.wait_for_registrations(&["fluid"], Duration::from_secs(10))
        .unwrap();
    let h = c.participant("fluid").unwrap();
    let t = Duration::from_secs(10);
    let req = AdvanceRequest {
        step: 1,
        iteration: 0,
        t: 0.0,
        dt: 1.0,
        inputs: vec![FieldData::new("x", 1, vec![1.0])],
    };
    match h.advance(&req, t) {
        Err(ProtocolError::Failed {
            participant,
            message,
            ..
        }) => {
            assert_eq!(participant, "fluid");
            assert!(
                message.contains("set-up failed: assembly: cell 7 is inverted"),
                "{message}"
            );
        }
        other => panic!("expected Failed, got {other:?}"),
    }
    // Finish is answered (with the failure), and serve ends in an error.
    let err = h.finish("aborted", t).unwrap_err().to_string();
    assert!(err.contains("set-up failed"), "{err}");
    assert!(fluid.join().unwrap().is_err());
}
