//! The participant runtime: what a solver binary embeds to take part in a
//! coupled run. The backend implements [`Participant`]; [`serve`] does the
//! networking and calls it, in request order, on the calling thread.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant};

use zenoh::query::{ConsolidationMode, Query};
use zenoh::Wait;

use crate::codec::{decode, encode, Message};
use crate::error::{Operation, ProtocolError};
use crate::keys::{validate_name, validate_participant, Keys, COORDINATOR};
use crate::messages::{
    Ack, AdvanceRequest, AdvanceResponse, CommitRequest, FieldData, FinishRequest, Heartbeat,
    Register, RegisterAck, Status, Timings,
};
use crate::network::{self, ENV_CONNECT, ENV_PARTICIPANT, ENV_RUN};

/// A simulation code seen from the coordinator. Each method answers one
/// request; an `Err` (or a panic) becomes a `Failed` reply carrying the
/// message, never a hang.
pub trait Participant {
    /// Who this participant is: mesh, function space, fields read and written.
    fn registration(&self) -> Register;
    /// Solve step `req.step` from the checkpoint at `req.t` with `req.inputs`;
    /// called again for every coupling iteration of the step.
    fn advance(&mut self, req: &AdvanceRequest) -> Result<Vec<FieldData>, String>;
    /// Accept the last solution of `step` (ending at `t`) as the new checkpoint.
    fn commit(&mut self, step: u64, t: f64) -> Result<(), String>;
    /// Write final output and release resources; `serve` returns afterwards.
    fn finish(&mut self) -> Result<(), String>;
    /// Optional per-phase timings of the last `advance` (assembly, solve, ...).
    fn phase_timings(&self) -> Vec<(String, f64)> {
        Vec::new()
    }
}

/// A participant that can register before its expensive set-up, so that
/// the set-up (assembly, factorisation, initial output) runs while the
/// coordinator builds the transfer instead of before it.
///
/// [`serve_staged`] sends [`Setup::registration`], then calls
/// [`Setup::build`]; requests that arrive meanwhile wait for it. The
/// registration must describe exactly the participant `build` returns.
pub trait Setup {
    type Participant: Participant;
    /// Mesh, function space, fields and initial state: what the coordinator
    /// needs before it can build the transfer.
    fn registration(&self) -> Register;
    /// The rest of the set-up. An error (or a panic) is the answer to every
    /// request that follows, so the coordinator reports it by name.
    fn build(self) -> Result<Self::Participant, String>;
}

/// A participant set up before it registers, for [`serve_staged`] (which,
/// unlike [`serve`], hands it back after finish).
pub struct Ready<P>(pub P);

impl<P: Participant> Setup for Ready<P> {
    type Participant = P;
    fn registration(&self) -> Register {
        self.0.registration()
    }
    fn build(self) -> Result<P, String> {
        Ok(self.0)
    }
}

/// How a participant reaches the coordinator and how patient it is.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    /// Coordinator endpoints to connect to, e.g. `tcp/127.0.0.1:7447`.
    pub connect: Vec<String>,
    /// How long to wait for the TCP connection to the coordinator.
    pub connect_timeout: Duration,
    /// How long to keep trying to register before giving up.
    pub register_timeout: Duration,
    /// Period of this participant's heartbeat.
    pub heartbeat_interval: Duration,
    /// Give up (and exit `serve` with `Lost { participant: "coordinator" }`)
    /// when the coordinator's heartbeat has been silent this long, so no
    /// participant outlives a crashed coordinator.
    pub coordinator_lost_after: Duration,
}

impl ServeOptions {
    pub fn new(connect: Vec<String>) -> Self {
        ServeOptions {
            connect,
            connect_timeout: Duration::from_secs(10),
            register_timeout: Duration::from_secs(30),
            heartbeat_interval: Duration::from_millis(500),
            coordinator_lost_after: Duration::from_secs(10),
        }
    }

    /// Endpoints from [`ENV_CONNECT`] (comma-separated).
    pub fn from_env() -> Result<Self, ProtocolError> {
        let list = std::env::var(ENV_CONNECT).map_err(|_| ProtocolError::MissingEnv {
            name: ENV_CONNECT,
            hint: "the coordinator sets it for the participants it launches; \
                   set it by hand to e.g. tcp/127.0.0.1:7447",
        })?;
        Ok(ServeOptions::new(network::parse_endpoint_list(&list)))
    }
}

/// What `serve` did, for the participant's own log.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ServeSummary {
    pub advances: u64,
    pub commits: u64,
    pub failures: u64,
}

enum Incoming {
    Advance(Query),
    Commit(Query),
    Finish(Query),
}

/// A request and when it arrived, to tell how long it waited for the
/// participant's deferred set-up.
struct Arrived {
    incoming: Incoming,
    at: Instant,
}

fn panic_message(payload: Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "a panic without a message".to_string()
    }
}

/// Run `f`, turning an error or a panic into a failure message.
fn guarded<T>(what: &str, f: impl FnOnce() -> Result<T, String>) -> Result<T, String> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(message)) => Err(message),
        Err(payload) => Err(format!("{what} panicked: {}", panic_message(payload))),
    }
}

/// Read run id, participant name and coordinator endpoints from
/// [`ENV_RUN`], [`ENV_PARTICIPANT`] and [`ENV_CONNECT`], then [`serve`].
pub fn serve_from_env(participant: impl Participant) -> Result<ServeSummary, ProtocolError> {
    let options = ServeOptions::from_env()?;
    let run = std::env::var(ENV_RUN).map_err(|_| ProtocolError::MissingEnv {
        name: ENV_RUN,
        hint: "the coordinator sets it to the run id",
    })?;
    let name = std::env::var(ENV_PARTICIPANT).map_err(|_| ProtocolError::MissingEnv {
        name: ENV_PARTICIPANT,
        hint: "the coordinator sets it to the participant's name (solid, fluid)",
    })?;
    serve(&options, &run, &name, participant)
}

/// Take part in run `run` as participant `name`: connect, register, then
/// answer advance/commit/finish requests in order until finish.
///
/// The request handlers are declared before registering, so the coordinator
/// can send the first request as soon as it has accepted the registration.
/// Heartbeats go out from a background thread for as long as this runs.
pub fn serve<P: Participant>(
    options: &ServeOptions,
    run: &str,
    name: &str,
    participant: P,
) -> Result<ServeSummary, ProtocolError> {
    serve_staged(options, run, name, Ready(participant)).map(|(summary, _)| summary)
}

/// [`serve`] for a participant that registers first and finishes its set-up
/// afterwards ([`Setup`]). Returns the participant after finish, so that a
/// process about to exit can skip freeing it piece by piece.
///
/// The deferred set-up's seconds go back in the first advance reply
/// ([`Timings::setup_seconds`]), with how long each request waited for it
/// ([`Timings::waited_seconds`]), so the coordinator can tell the
/// participant's own work from the coupling's.
pub fn serve_staged<S: Setup>(
    options: &ServeOptions,
    run: &str,
    name: &str,
    setup: S,
) -> Result<(ServeSummary, Option<S::Participant>), ProtocolError> {
    validate_name("run", run)?;
    validate_participant(name)?;
    let keys = Keys::new(run, name);
    let config = network::zenoh_config(&[], &options.connect, options.connect_timeout)?;
    let session = network::open(
        config,
        &format!(
            "participant `{name}` connecting to {}",
            options.connect.join(", ")
        ),
    )?;

    let (tx, rx) = mpsc::channel::<Arrived>();
    let declare = |key: &str, wrap: fn(Query) -> Incoming| {
        let tx = tx.clone();
        session
            .declare_queryable(key)
            .callback(move |q| {
                // A send error means serve has returned; the query is then
                // dropped, which tells the coordinator there is no answer.
                let _ = tx.send(Arrived {
                    incoming: wrap(q),
                    at: Instant::now(),
                });
            })
            .wait()
            .map_err(|e| ProtocolError::session(format!("declaring queryable {key}"), e))
    };
    let _advance_q = declare(&keys.advance, Incoming::Advance)?;
    let _commit_q = declare(&keys.commit, Incoming::Commit)?;
    let _finish_q = declare(&keys.finish, Incoming::Finish)?;

    // The coordinator's heartbeat, to notice when it is gone.
    let coordinator_seen = Arc::new(Mutex::new(Instant::now()));
    let seen = coordinator_seen.clone();
    let _coordinator_sub = session
        .declare_subscriber(Keys::new(run, COORDINATOR).heartbeat)
        .callback(move |_| {
            if let Ok(mut t) = seen.lock() {
                *t = Instant::now();
            }
        })
        .wait()
        .map_err(|e| ProtocolError::session("subscribing to the coordinator heartbeat", e))?;

    let stop = Arc::new(AtomicBool::new(false));
    let heartbeat = spawn_heartbeat(
        session.clone(),
        keys.heartbeat.clone(),
        name.to_string(),
        options.heartbeat_interval,
        stop.clone(),
    );

    let mut participant: Option<S::Participant> = None;
    let result = register(&session, &keys, name, options, setup.registration()).and_then(|()| {
        // The rest of the set-up, while the coordinator builds the transfer;
        // the heartbeat keeps going meanwhile.
        let started = Instant::now();
        let built = guarded("set-up", || setup.build());
        let setup_done = Instant::now();
        let setup_seconds = (setup_done - started).as_secs_f64();
        let built = match built {
            Ok(p) => {
                tracing::info!(
                    participant = name,
                    "set-up after registering: {setup_seconds:.3} s"
                );
                Ok(participant.insert(p))
            }
            Err(message) => {
                tracing::error!(participant = name, "set-up failed: {message}");
                Err(message)
            }
        };
        if let Ok(mut t) = coordinator_seen.lock() {
            *t = Instant::now();
        }
        handle_requests(
            name,
            options,
            &rx,
            &coordinator_seen,
            built,
            (started, setup_done),
        )
    });

    stop.store(true, Ordering::Relaxed);
    let _ = heartbeat.join();
    drop((_advance_q, _commit_q, _finish_q, _coordinator_sub));
    if let Err(e) = session.close().wait() {
        tracing::warn!(participant = name, "closing the zenoh session: {e}");
    }
    result.map(|summary| (summary, participant))
}

fn spawn_heartbeat(
    session: zenoh::Session,
    key: String,
    name: String,
    interval: Duration,
    stop: Arc<AtomicBool>,
) -> thread::JoinHandle<()> {
    thread::spawn(move || {
        let mut seq = 0u64;
        while !stop.load(Ordering::Relaxed) {
            match encode(&Heartbeat {
                participant: name.clone(),
                seq,
            }) {
                Ok(bytes) => {
                    if let Err(e) = session.put(&key, bytes).wait() {
                        tracing::warn!(participant = %name, "heartbeat {seq} not sent: {e}");
                    }
                }
                Err(e) => tracing::error!(participant = %name, "{e}"),
            }
            seq += 1;
            // Sleep in short slices so that stopping is prompt.
            let until = Instant::now() + interval;
            while !stop.load(Ordering::Relaxed) && Instant::now() < until {
                thread::sleep(Duration::from_millis(20).min(interval));
            }
        }
    })
}

/// Register as a query the coordinator answers, retried until it does: a
/// registration sent before the coordinator listens is simply asked again,
/// so none is lost.
fn register(
    session: &zenoh::Session,
    keys: &Keys,
    name: &str,
    options: &ServeOptions,
    mut registration: Register,
) -> Result<(), ProtocolError> {
    registration.zid = session.zid().to_string();
    if registration.participant != name {
        return Err(ProtocolError::Rejected {
            participant: name.to_string(),
            reason: format!(
                "the backend registers as `{}` but serves as `{name}`",
                registration.participant
            ),
        });
    }
    let bytes = encode(&registration)?;
    let start = Instant::now();
    let mut attempt = 0u32;
    loop {
        attempt += 1;
        let replies = session
            .get(&keys.register)
            .payload(bytes.clone())
            .consolidation(ConsolidationMode::None)
            .timeout(Duration::from_secs(2))
            .wait()
            .map_err(|e| ProtocolError::session("sending the registration", e))?;
        if let Ok(reply) = replies.recv() {
            let ack = match reply.result() {
                Ok(sample) => decode::<RegisterAck>(&sample.payload().to_bytes())
                    .map_err(|e| e.context(COORDINATOR, Operation::Register))?,
                Err(err) => {
                    return Err(ProtocolError::Garbage {
                        participant: COORDINATOR.to_string(),
                        operation: Operation::Register,
                        reason: format!(
                            "error reply: {}",
                            String::from_utf8_lossy(&err.payload().to_bytes())
                        ),
                    })
                }
            };
            return match ack {
                RegisterAck::Accepted => {
                    tracing::info!(participant = name, attempt, "registered");
                    Ok(())
                }
                RegisterAck::Rejected { reason } => Err(ProtocolError::Rejected {
                    participant: name.to_string(),
                    reason,
                }),
            };
        }
        if start.elapsed() >= options.register_timeout {
            return Err(ProtocolError::Timeout {
                participant: COORDINATOR.to_string(),
                operation: Operation::Register,
                seconds: start.elapsed().as_secs_f64(),
            });
        }
        thread::sleep(Duration::from_millis(50));
    }
}

fn reply<M: Message>(query: &Query, name: &str, msg: &M) -> Result<(), ProtocolError> {
    let bytes = encode(msg)?;
    query
        .reply(query.key_expr().clone(), bytes)
        .wait()
        .map_err(|e| ProtocolError::session(format!("participant `{name}` replying"), e))
}

fn request_bytes(query: &Query) -> Vec<u8> {
    query
        .payload()
        .map(|p| p.to_bytes().into_owned())
        .unwrap_or_default()
}

/// Answer requests until finish. `participant` is the built participant or
/// why its set-up failed (then every request is answered with that);
/// `setup` = (when the deferred set-up began, when it ended).
fn handle_requests<P: Participant>(
    name: &str,
    options: &ServeOptions,
    rx: &mpsc::Receiver<Arrived>,
    coordinator_seen: &Mutex<Instant>,
    mut participant: Result<&mut P, String>,
    setup: (Instant, Instant),
) -> Result<ServeSummary, ProtocolError> {
    let (setup_began, setup_ended) = setup;
    let mut summary = ServeSummary::default();
    let mut last_commit: Option<u64> = None;
    // Reported once, with the first advance.
    let mut setup_seconds = Some((setup_ended - setup_began).as_secs_f64());
    let failed_setup = |message: &String| format!("set-up failed: {message}");
    loop {
        let Arrived { incoming, at } = match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(i) => i,
            Err(mpsc::RecvTimeoutError::Timeout) => {
                let silent = coordinator_seen
                    .lock()
                    .map(|t| t.elapsed())
                    .unwrap_or_default();
                if silent > options.coordinator_lost_after {
                    return Err(ProtocolError::Lost {
                        participant: COORDINATOR.to_string(),
                        operation: Operation::Heartbeat,
                        reason: format!("no heartbeat for {:.1} s", silent.as_secs_f64()),
                    });
                }
                continue;
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                return Err(ProtocolError::session(
                    format!("participant `{name}`"),
                    "request handlers closed",
                ))
            }
        };
        match incoming {
            Incoming::Advance(query) => {
                // The part of the set-up this request waited for: one that
                // arrived while registration was still being acknowledged
                // waited for all of it, not longer.
                let waited_seconds = setup_ended
                    .saturating_duration_since(at.max(setup_began))
                    .as_secs_f64();
                let t0 = Instant::now();
                let request = decode::<AdvanceRequest>(&request_bytes(&query));
                let decode_seconds = t0.elapsed().as_secs_f64();
                let t1 = Instant::now();
                let result = match (request, participant.as_mut()) {
                    (Ok(req), Ok(p)) => guarded("advance", || p.advance(&req)),
                    (Ok(_), Err(message)) => Err(failed_setup(message)),
                    (Err(e), _) => Err(format!(
                        "undecodable advance request: {}",
                        e.context(COORDINATOR, Operation::Advance)
                    )),
                };
                let advance_seconds = t1.elapsed().as_secs_f64();
                let (status, outputs) = match result {
                    Ok(outputs) => (Status::Ok, outputs),
                    Err(message) => {
                        summary.failures += 1;
                        tracing::error!(participant = name, "advance failed: {message}");
                        (Status::Failed { message }, Vec::new())
                    }
                };
                let response = AdvanceResponse {
                    status,
                    outputs,
                    timings: Timings {
                        decode_seconds,
                        advance_seconds,
                        phases: participant
                            .as_ref()
                            .map(|p| p.phase_timings())
                            .unwrap_or_default(),
                        setup_seconds: setup_seconds.take().unwrap_or(0.0),
                        waited_seconds,
                    },
                };
                reply(&query, name, &response)?;
                summary.advances += 1;
            }
            Incoming::Commit(query) => {
                let started = Instant::now();
                let status = match decode::<CommitRequest>(&request_bytes(&query)) {
                    // A repeated commit of the same step (a retried request)
                    // must not move the checkpoint twice.
                    Ok(req) if last_commit == Some(req.step) => Status::Ok,
                    Ok(req) => match participant.as_mut() {
                        Ok(p) => match guarded("commit", || p.commit(req.step, req.t)) {
                            Ok(()) => {
                                last_commit = Some(req.step);
                                summary.commits += 1;
                                Status::Ok
                            }
                            Err(message) => Status::Failed { message },
                        },
                        Err(message) => Status::Failed {
                            message: failed_setup(message),
                        },
                    },
                    Err(e) => Status::Failed {
                        message: format!(
                            "undecodable commit request: {}",
                            e.context(COORDINATOR, Operation::Commit)
                        ),
                    },
                };
                let seconds = started.elapsed().as_secs_f64();
                reply(&query, name, &Ack { status, seconds })?;
            }
            Incoming::Finish(query) => {
                let started = Instant::now();
                let status = match decode::<FinishRequest>(&request_bytes(&query)) {
                    Ok(req) => {
                        tracing::info!(participant = name, reason = %req.reason, "finishing");
                        match participant.as_mut() {
                            Ok(p) => match guarded("finish", || p.finish()) {
                                Ok(()) => Status::Ok,
                                Err(message) => Status::Failed { message },
                            },
                            Err(message) => Status::Failed {
                                message: failed_setup(message),
                            },
                        }
                    }
                    Err(e) => Status::Failed {
                        message: format!(
                            "undecodable finish request: {}",
                            e.context(COORDINATOR, Operation::Finish)
                        ),
                    },
                };
                reply(
                    &query,
                    name,
                    &Ack {
                        status: status.clone(),
                        seconds: started.elapsed().as_secs_f64(),
                    },
                )?;
                // Dropping the query sends the final marker, so the
                // coordinator's request completes before we close.
                drop(query);
                return match status {
                    Status::Ok => Ok(summary),
                    Status::Failed { message } => Err(ProtocolError::Failed {
                        participant: name.to_string(),
                        operation: Operation::Finish,
                        message,
                    }),
                };
            }
        }
    }
}
