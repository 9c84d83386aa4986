//! Participants that hang, die, answer garbage or speak another version:
//! each must give a clear error naming it, quickly.

mod common;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant};

use common::*;
use tfsi_protocol::codec::{decode, encode};
use tfsi_protocol::keys::Keys;
use tfsi_protocol::zenoh::Wait;
use tfsi_protocol::{
    serve, AdvanceRequest, FieldData, Heartbeat, Operation, Participant, ProtocolError, Register,
    RegisterAck,
};

fn request() -> AdvanceRequest {
    AdvanceRequest {
        step: 0,
        iteration: 0,
        t: 0.0,
        dt: 1.0,
        inputs: vec![FieldData::new("x", 1, vec![1.0])],
    }
}

/// A solver that takes longer than the coordinator is willing to wait,
/// while its heartbeat keeps beating.
struct Slow {
    registration: Register,
}

impl Participant for Slow {
    fn registration(&self) -> Register {
        self.registration.clone()
    }
    fn advance(&mut self, _: &AdvanceRequest) -> Result<Vec<FieldData>, String> {
        thread::sleep(Duration::from_secs(3));
        Ok(vec![])
    }
    fn commit(&mut self, _: u64, _: f64) -> Result<(), String> {
        Ok(())
    }
    fn finish(&mut self) -> Result<(), String> {
        Ok(())
    }
}

#[test]
fn a_participant_that_never_answers_times_out_by_name() {
    let run = run_id("timeout");
    let c = coordinator(&run);
    let options = serve_options(&c);
    let r = run.clone();
    let slow = thread::spawn(move || {
        serve(
            &options,
            &r,
            "fluid",
            Slow {
                registration: registration(&r, "fluid"),
            },
        )
    });
    c.wait_for_registrations(&["fluid"], Duration::from_secs(10))
        .unwrap();
    let h = c.participant("fluid").unwrap();
    let start = Instant::now();
    let err = h.advance(&request(), Duration::from_secs(1)).unwrap_err();
    let elapsed = start.elapsed();
    match &err {
        ProtocolError::Timeout {
            participant,
            operation,
            ..
        } => {
            assert_eq!(participant, "fluid");
            assert_eq!(*operation, Operation::Advance);
        }
        other => panic!("expected Timeout, got {other:?}"),
    }
    assert!(
        err.to_string().contains("`fluid` did not answer advance"),
        "{err}"
    );
    assert!(
        elapsed >= Duration::from_millis(950) && elapsed < Duration::from_millis(2500),
        "{elapsed:?}"
    );
    // It recovers: the late answer is dropped, finish is served after it.
    h.finish("done", Duration::from_secs(10)).unwrap();
    slow.join().unwrap().unwrap();
}

/// A participant made by hand: registers, beats, and on its first advance
/// request does what `on_advance` says.
fn fake_participant(
    c: &tfsi_protocol::Coordinator,
    run: &str,
    name: &str,
    on_advance: impl Fn(tfsi_protocol::zenoh::query::Query, &AtomicBool) + Send + Sync + 'static,
) -> (tfsi_protocol::zenoh::Session, Arc<AtomicBool>) {
    let session = raw_session(c);
    let keys = Keys::new(run, name);
    let beating = Arc::new(AtomicBool::new(true));
    let b = beating.clone();
    let q = session
        .declare_queryable(&keys.advance)
        .callback(move |query| on_advance(query, &b))
        .wait()
        .unwrap();
    std::mem::forget(q); // lives as long as the session
    let hb_session = session.clone();
    let b = beating.clone();
    let name_owned = name.to_string();
    let hb_key = keys.heartbeat.clone();
    thread::spawn(move || {
        let mut seq = 0;
        while b.load(Ordering::Relaxed) {
            let msg = Heartbeat {
                participant: name_owned.clone(),
                seq,
            };
            if hb_session
                .put(&hb_key, encode(&msg).unwrap())
                .wait()
                .is_err()
            {
                break;
            }
            seq += 1;
            thread::sleep(Duration::from_millis(200));
        }
    });
    let mut reg = registration(run, name);
    reg.zid = session.zid().to_string();
    let ack = raw_register(&session, &keys.register, encode(&reg).unwrap());
    assert_eq!(decode::<RegisterAck>(&ack).unwrap(), RegisterAck::Accepted);
    (session, beating)
}

#[test]
fn a_participant_whose_session_dies_mid_request_is_lost_quickly() {
    let run = run_id("crash");
    let c = coordinator(&run);
    let crashed: Arc<Mutex<Option<tfsi_protocol::zenoh::Session>>> = Arc::new(Mutex::new(None));
    let slot = crashed.clone();
    let (session, _beating) = fake_participant(&c, &run, "solid", move |query, beating| {
        // Crash: heartbeats stop, the request is never answered and the
        // whole session goes away (as when the process dies).
        beating.store(false, Ordering::Relaxed);
        let s = slot.lock().unwrap().take();
        thread::spawn(move || {
            drop(query);
            if let Some(s) = s {
                let _ = s.close().wait();
            }
        });
    });
    *crashed.lock().unwrap() = Some(session);
    c.wait_for_registrations(&["solid"], Duration::from_secs(10))
        .unwrap();
    let h = c.participant("solid").unwrap();
    let start = Instant::now();
    let err = h.advance(&request(), Duration::from_secs(60)).unwrap_err();
    let elapsed = start.elapsed();
    match &err {
        ProtocolError::Lost { participant, .. } => assert_eq!(participant, "solid"),
        other => panic!("expected Lost, got {other:?}"),
    }
    eprintln!("dropped session reported lost after {elapsed:?}: {err}");
    // The closed session itself is noticed, not the heartbeat's silence
    // (that path reports "no heartbeat"); no wall-clock bound, which a
    // loaded machine could break.
    assert!(err.to_string().contains("disconnected"), "{err}");
}

#[test]
fn a_frozen_participant_is_lost_when_its_heartbeat_stops() {
    let run = run_id("frozen");
    let c = coordinator(&run);
    let held = Arc::new(Mutex::new(Vec::new()));
    let h2 = held.clone();
    // Frozen (like SIGSTOP): the session and the request stay open, nothing
    // is answered and the heartbeat stops.
    let (_session, _beating) = fake_participant(&c, &run, "fluid", move |query, beating| {
        beating.store(false, Ordering::Relaxed);
        h2.lock().unwrap().push(query);
    });
    c.wait_for_registrations(&["fluid"], Duration::from_secs(10))
        .unwrap();
    let h = c.participant("fluid").unwrap();
    let start = Instant::now();
    let err = h.advance(&request(), Duration::from_secs(60)).unwrap_err();
    let elapsed = start.elapsed();
    match &err {
        ProtocolError::Lost {
            participant,
            reason,
            ..
        } => {
            assert_eq!(participant, "fluid");
            assert!(reason.contains("no heartbeat"), "{reason}");
        }
        other => panic!("expected Lost, got {other:?}"),
    }
    eprintln!("frozen participant reported lost after {elapsed:?}: {err}");
    assert!(
        elapsed >= Duration::from_millis(1500) && elapsed < Duration::from_secs(4),
        "{elapsed:?}"
    );
    assert_eq!(held.lock().unwrap().len(), 1, "the request reached it once");
}

#[test]
fn a_garbage_reply_is_a_decode_error_naming_the_participant() {
    let run = run_id("garbage");
    let c = coordinator(&run);
    let (_session, _b) = fake_participant(&c, &run, "fluid", |query, _| {
        query
            .reply(
                query.key_expr().clone(),
                b"definitely not postcard".to_vec(),
            )
            .wait()
            .unwrap();
    });
    c.wait_for_registrations(&["fluid"], Duration::from_secs(10))
        .unwrap();
    let err = c
        .participant("fluid")
        .unwrap()
        .advance(&request(), Duration::from_secs(10))
        .unwrap_err();
    match &err {
        ProtocolError::Garbage {
            participant,
            operation,
            ..
        }
        | ProtocolError::VersionMismatch {
            participant,
            operation,
            ..
        } => {
            assert_eq!(participant, "fluid");
            assert_eq!(*operation, Operation::Advance);
        }
        other => panic!("expected a decode error, got {other:?}"),
    }
    assert!(err.to_string().contains("`fluid`"), "{err}");
}

#[test]
fn a_reply_of_the_wrong_message_type_is_garbage() {
    let run = run_id("wrongtype");
    let c = coordinator(&run);
    let (_session, _b) = fake_participant(&c, &run, "fluid", |query, _| {
        let ack = tfsi_protocol::Ack {
            status: tfsi_protocol::Status::Ok,
            seconds: 0.0,
        };
        query
            .reply(query.key_expr().clone(), encode(&ack).unwrap())
            .wait()
            .unwrap();
    });
    c.wait_for_registrations(&["fluid"], Duration::from_secs(10))
        .unwrap();
    let err = c
        .participant("fluid")
        .unwrap()
        .advance(&request(), Duration::from_secs(10))
        .unwrap_err();
    match &err {
        ProtocolError::Garbage { reason, .. } => {
            assert!(
                reason.contains("advance-response") && reason.contains("ack"),
                "{reason}"
            )
        }
        other => panic!("expected Garbage, got {other:?}"),
    }
}

#[test]
fn another_protocol_version_at_registration_is_a_clear_error() {
    let run = run_id("version");
    let c = coordinator(&run);
    let session = raw_session(&c);
    // An envelope from a build with version 99; its body layout is unknown
    // to us, so only the version may be read.
    let mut bytes = vec![99u8, 1];
    bytes.extend_from_slice(b"some future layout");
    let ack = raw_register(&session, &Keys::new(&run, "solid").register, bytes);
    match decode::<RegisterAck>(&ack).unwrap() {
        RegisterAck::Rejected { reason } => {
            assert!(
                reason.contains("99") && reason.contains("version"),
                "{reason}"
            )
        }
        RegisterAck::Accepted => panic!("accepted a version-99 registration"),
    }
    match c.wait_for_registrations(&["solid"], Duration::from_secs(5)) {
        Err(ProtocolError::VersionMismatch {
            participant,
            ours,
            theirs,
            ..
        }) => {
            assert_eq!(participant, "solid");
            assert_eq!(ours, tfsi_protocol::PROTOCOL_VERSION);
            assert_eq!(theirs, 99);
        }
        other => panic!("expected VersionMismatch, got {other:?}"),
    }
}

#[test]
fn a_register_message_claiming_another_version_is_refused_on_both_sides() {
    struct Old(Register);
    impl Participant for Old {
        fn registration(&self) -> Register {
            self.0.clone()
        }
        fn advance(&mut self, _: &AdvanceRequest) -> Result<Vec<FieldData>, String> {
            Ok(vec![])
        }
        fn commit(&mut self, _: u64, _: f64) -> Result<(), String> {
            Ok(())
        }
        fn finish(&mut self) -> Result<(), String> {
            Ok(())
        }
    }
    let run = run_id("oldreg");
    let c = coordinator(&run);
    let mut reg = registration(&run, "solid");
    reg.version = 0;
    let options = serve_options(&c);
    let r = run.clone();
    let p = thread::spawn(move || serve(&options, &r, "solid", Old(reg)));
    let err = c
        .wait_for_registrations(&["solid"], Duration::from_secs(10))
        .unwrap_err();
    let text = err.to_string();
    assert!(
        matches!(err, ProtocolError::VersionMismatch { theirs: 0, .. }),
        "{err:?}"
    );
    assert!(
        text.contains("`solid`") && text.contains("version 0"),
        "{text}"
    );
    match p.join().unwrap() {
        Err(ProtocolError::Rejected {
            participant,
            reason,
        }) => {
            assert_eq!(participant, "solid");
            assert!(reason.contains("version"), "{reason}");
        }
        other => panic!("expected Rejected, got {other:?}"),
    }
}

#[test]
fn a_registration_that_never_comes_times_out_naming_the_missing() {
    let run = run_id("absent");
    let c = coordinator(&run);
    let err = c
        .wait_for_registrations(&["solid", "fluid"], Duration::from_millis(300))
        .unwrap_err();
    assert!(
        matches!(&err, ProtocolError::Timeout { participant, operation: Operation::Register, .. } if participant == "solid, fluid"),
        "{err:?}"
    );
    assert!(matches!(
        c.participant("solid"),
        Err(ProtocolError::NotRegistered { .. })
    ));
}

/// Run as a child process by `a_killed_participant_process_is_lost_quickly`
/// (this test binary re-executed with `--ignored --exact`): serves as
/// `solid` with an advance that takes far longer than the test waits.
#[test]
#[ignore = "child process of a_killed_participant_process_is_lost_quickly"]
fn child_participant_process() {
    let (Ok(run), Ok(connect)) = (
        std::env::var(tfsi_protocol::ENV_RUN),
        std::env::var(tfsi_protocol::ENV_CONNECT),
    ) else {
        panic!("run only as the child of a_killed_participant_process_is_lost_quickly");
    };
    struct Stuck(Register);
    impl Participant for Stuck {
        fn registration(&self) -> Register {
            self.0.clone()
        }
        fn advance(&mut self, _: &AdvanceRequest) -> Result<Vec<FieldData>, String> {
            thread::sleep(Duration::from_secs(60));
            Ok(vec![])
        }
        fn commit(&mut self, _: u64, _: f64) -> Result<(), String> {
            Ok(())
        }
        fn finish(&mut self) -> Result<(), String> {
            Ok(())
        }
    }
    let mut options =
        tfsi_protocol::ServeOptions::new(tfsi_protocol::network::parse_endpoint_list(&connect));
    options.heartbeat_interval = Duration::from_millis(200);
    let reg = registration(&run, "solid");
    serve(&options, &run, "solid", Stuck(reg)).unwrap();
}

#[test]
fn a_killed_participant_process_is_lost_quickly() {
    let run = run_id("sigkill");
    let c = coordinator(&run);
    let mut child = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--ignored", "--exact", "child_participant_process"])
        .env(tfsi_protocol::ENV_RUN, &run)
        .env(tfsi_protocol::ENV_CONNECT, c.connect_env())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let regs = c
        .wait_for_registrations(&["solid"], Duration::from_secs(20))
        .unwrap();
    assert_eq!(regs[0].pid, child.id(), "registered by the child process");
    let h = c.participant("solid").unwrap();
    let pid = child.id();
    let killer = thread::spawn(move || {
        thread::sleep(Duration::from_millis(500));
        child.kill().unwrap(); // SIGKILL: no cleanup runs in the child
        child.wait().unwrap()
    });
    let start = Instant::now();
    let err = h.advance(&request(), Duration::from_secs(60)).unwrap_err();
    let elapsed = start.elapsed();
    let status = killer.join().unwrap();
    assert!(!status.success(), "child {pid} was not killed: {status}");
    match &err {
        ProtocolError::Lost { participant, .. } => assert_eq!(participant, "solid"),
        other => panic!("expected Lost, got {other:?}"),
    }
    eprintln!("killed participant reported lost after {elapsed:?}: {err}");
    // Killed at 0.5 s; noticed by the closed connection, before lost_after
    // (2 s) and long before the request timeout (60 s).
    assert!(err.to_string().contains("disconnected"), "{err}");
    assert!(elapsed < Duration::from_secs(2), "{elapsed:?}");
}
