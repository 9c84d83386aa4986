//! The coordinator's side: listen, accept registrations, and send requests
//! to participants with timeouts and liveness checks.

use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread;
use std::time::{Duration, Instant};

use zenoh::bytes::ZBytes;
use zenoh::query::{ConsolidationMode, Query};
use zenoh::Wait;

use crate::codec::{decode, encode, DecodeError, Message};
use crate::error::{Operation, ProtocolError};
use crate::keys::{self, participant_of, validate_name, validate_participant, Keys, COORDINATOR};
use crate::messages::{
    Ack, AdvanceRequest, AdvanceResponse, CommitRequest, FinishRequest, Heartbeat, Register,
    RegisterAck, Status,
};
use crate::network::{self, NetworkConfig};
use crate::PROTOCOL_VERSION;

/// Heartbeat period and how long a silent participant is still trusted.
#[derive(Debug, Clone, Copy)]
pub struct Liveness {
    /// Period of the coordinator's own heartbeat.
    pub heartbeat_interval: Duration,
    /// A participant whose heartbeat has been silent this long while a
    /// request is pending is reported `Lost`.
    pub lost_after: Duration,
}

impl Default for Liveness {
    fn default() -> Self {
        Liveness {
            heartbeat_interval: Duration::from_millis(500),
            lost_after: Duration::from_secs(3),
        }
    }
}

#[derive(Debug, Clone, Default)]
pub struct CoordinatorOptions {
    pub network: NetworkConfig,
    pub liveness: Liveness,
}

struct Shared {
    registrations: Mutex<BTreeMap<String, Result<Register, ProtocolError>>>,
    registered: Condvar,
    heartbeats: Mutex<HashMap<String, Instant>>,
    /// Zenoh session id of each registered participant.
    session_ids: Mutex<HashMap<String, String>>,
}

impl Shared {
    fn heartbeat_age(&self, name: &str) -> Option<Duration> {
        self.heartbeats
            .lock()
            .ok()
            .and_then(|h| h.get(name).map(|t| t.elapsed()))
    }
}

/// An open coordinator session for one run.
pub struct Coordinator {
    run: String,
    session: zenoh::Session,
    endpoints: Vec<String>,
    shared: Arc<Shared>,
    liveness: Liveness,
    stop: Arc<AtomicBool>,
    heartbeat: Option<thread::JoinHandle<()>>,
    _register_queryable: zenoh::query::Queryable<()>,
    _heartbeat_subscriber: zenoh::pubsub::Subscriber<()>,
}

impl Coordinator {
    /// Listen on `options.network.listen` (port 0 replaced by a free port)
    /// and start accepting registrations for run `run` at once, so none
    /// sent from now on is lost.
    pub fn open(run: &str, options: &CoordinatorOptions) -> Result<Coordinator, ProtocolError> {
        validate_name("run", run)?;
        // A port picked free can be taken by someone else before zenoh binds
        // it; pick again a few times before giving up.
        let mut last_error = None;
        for _ in 0..5 {
            let endpoints = options
                .network
                .listen
                .iter()
                .map(|e| network::resolve_port_zero(e))
                .collect::<Result<Vec<_>, _>>()?;
            let config = network::zenoh_config(
                &endpoints,
                &options.network.connect,
                Duration::from_secs(10),
            )?;
            match network::open(
                config,
                &format!("coordinator listening on {}", endpoints.join(", ")),
            ) {
                Ok(session) => return Self::start(run, session, endpoints, options.liveness),
                Err(e) => last_error = Some(e),
            }
        }
        Err(last_error.expect("at least one attempt"))
    }

    fn start(
        run: &str,
        session: zenoh::Session,
        endpoints: Vec<String>,
        liveness: Liveness,
    ) -> Result<Coordinator, ProtocolError> {
        let shared = Arc::new(Shared {
            registrations: Mutex::new(BTreeMap::new()),
            registered: Condvar::new(),
            heartbeats: Mutex::new(HashMap::new()),
            session_ids: Mutex::new(HashMap::new()),
        });

        let s = shared.clone();
        let run_id = run.to_string();
        let register_queryable = session
            .declare_queryable(keys::all_participants(run, "register"))
            .callback(move |query| on_register(&s, &run_id, query))
            .wait()
            .map_err(|e| ProtocolError::session("declaring the register queryable", e))?;

        let s = shared.clone();
        let heartbeat_subscriber = session
            .declare_subscriber(keys::all_participants(run, "heartbeat"))
            .callback(move |sample| {
                let Some(name) = participant_of(sample.key_expr().as_str()) else {
                    return;
                };
                if name == COORDINATOR {
                    return;
                }
                match decode::<Heartbeat>(&sample.payload().to_bytes()) {
                    Ok(hb) if hb.participant == name => {
                        if let Ok(mut h) = s.heartbeats.lock() {
                            h.insert(name.to_string(), Instant::now());
                        }
                    }
                    Ok(hb) => tracing::warn!(
                        "heartbeat on {}'s key claims to be from `{}`; ignored",
                        name,
                        hb.participant
                    ),
                    Err(e) => tracing::warn!("{}", e.context(name, Operation::Heartbeat)),
                }
            })
            .wait()
            .map_err(|e| ProtocolError::session("subscribing to heartbeats", e))?;

        let stop = Arc::new(AtomicBool::new(false));
        let heartbeat = {
            let session = session.clone();
            let key = Keys::new(run, COORDINATOR).heartbeat;
            let stop = stop.clone();
            thread::spawn(move || {
                let mut seq = 0u64;
                while !stop.load(Ordering::Relaxed) {
                    if let Ok(bytes) = encode(&Heartbeat {
                        participant: COORDINATOR.to_string(),
                        seq,
                    }) {
                        let _ = session.put(&key, bytes).wait();
                    }
                    seq += 1;
                    let until = Instant::now() + liveness.heartbeat_interval;
                    while !stop.load(Ordering::Relaxed) && Instant::now() < until {
                        thread::sleep(Duration::from_millis(20));
                    }
                }
            })
        };

        tracing::info!(run, endpoints = ?endpoints, "coordinator listening");
        Ok(Coordinator {
            run: run.to_string(),
            session,
            endpoints,
            shared,
            liveness,
            stop,
            heartbeat: Some(heartbeat),
            _register_queryable: register_queryable,
            _heartbeat_subscriber: heartbeat_subscriber,
        })
    }

    pub fn run(&self) -> &str {
        &self.run
    }

    /// The endpoints actually listened on (free ports filled in): what the
    /// participants connect to.
    pub fn endpoints(&self) -> &[String] {
        &self.endpoints
    }

    /// The value of [`network::ENV_CONNECT`] for the participants.
    pub fn connect_env(&self) -> String {
        self.endpoints.join(",")
    }

    /// Wait until every participant in `names` has registered, and return
    /// their registrations in that order. A registration that was refused
    /// (version mismatch, bad mesh, ...) is returned as its error at once.
    pub fn wait_for_registrations(
        &self,
        names: &[&str],
        timeout: Duration,
    ) -> Result<Vec<Register>, ProtocolError> {
        for n in names {
            validate_participant(n)?;
        }
        let deadline = Instant::now() + timeout;
        let mut regs = self
            .shared
            .registrations
            .lock()
            .map_err(|_| ProtocolError::session("registrations", "lock poisoned"))?;
        loop {
            for n in names {
                if matches!(regs.get(*n), Some(Err(_))) {
                    if let Some(Err(e)) = regs.remove(*n) {
                        return Err(e);
                    }
                }
            }
            let missing: Vec<&str> = names
                .iter()
                .copied()
                .filter(|n| !regs.contains_key(*n))
                .collect();
            if missing.is_empty() {
                return Ok(names
                    .iter()
                    .filter_map(|n| regs.get(*n).and_then(|r| r.as_ref().ok()).cloned())
                    .collect());
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(ProtocolError::Timeout {
                    participant: missing.join(", "),
                    operation: Operation::Register,
                    seconds: timeout.as_secs_f64(),
                });
            }
            regs = self
                .shared
                .registered
                .wait_timeout(regs, deadline - now)
                .map_err(|_| ProtocolError::session("registrations", "lock poisoned"))?
                .0;
        }
    }

    /// Names of the participants registered so far.
    pub fn registered(&self) -> Vec<String> {
        self.shared
            .registrations
            .lock()
            .map(|r| {
                r.iter()
                    .filter(|(_, v)| v.is_ok())
                    .map(|(k, _)| k.clone())
                    .collect()
            })
            .unwrap_or_default()
    }

    /// A handle to send requests to a registered participant.
    pub fn participant(&self, name: &str) -> Result<ParticipantHandle, ProtocolError> {
        let registered = self.registered();
        if !registered.iter().any(|n| n == name) {
            return Err(ProtocolError::NotRegistered {
                participant: name.to_string(),
                known: registered,
            });
        }
        // The fast crash check needs the participant as a direct peer; one
        // behind a router (another host) is watched by heartbeat only.
        let zid = self
            .shared
            .session_ids
            .lock()
            .ok()
            .and_then(|ids| ids.get(name).cloned())
            .filter(|zid| {
                !zid.is_empty()
                    && self
                        .session
                        .info()
                        .peers_zid()
                        .wait()
                        .any(|p| p.to_string() == *zid)
            });
        Ok(ParticipantHandle {
            name: name.to_string(),
            direct_peer: zid,
            keys: Keys::new(&self.run, name),
            session: self.session.clone(),
            shared: self.shared.clone(),
            liveness: self.liveness,
        })
    }

    /// Ask every registered participant to finish (e.g. after another one
    /// failed); returns each one's outcome.
    pub fn finish_all(
        &self,
        reason: &str,
        timeout: Duration,
    ) -> Vec<(String, Result<(), ProtocolError>)> {
        self.finish_all_timed(reason, timeout)
            .into_iter()
            .map(|(name, r)| (name, r.map(|_| ())))
            .collect()
    }

    /// [`Coordinator::finish_all`], all at once (each writes its last output
    /// meanwhile), with the seconds each participant says it spent.
    pub fn finish_all_timed(
        &self,
        reason: &str,
        timeout: Duration,
    ) -> Vec<(String, Result<f64, ProtocolError>)> {
        let handles: Vec<(String, Result<ParticipantHandle, ProtocolError>)> = self
            .registered()
            .into_iter()
            .map(|name| {
                let h = self.participant(&name);
                (name, h)
            })
            .collect();
        thread::scope(|scope| {
            let pending: Vec<_> = handles
                .into_iter()
                .map(|(name, h)| {
                    let job = scope.spawn(move || h.and_then(|h| h.finish_timed(reason, timeout)));
                    (name, job)
                })
                .collect();
            pending
                .into_iter()
                .map(|(name, job)| {
                    let result = job.join().unwrap_or_else(|_| {
                        Err(ProtocolError::session(
                            format!("finishing `{name}`"),
                            "the request thread panicked",
                        ))
                    });
                    (name, result)
                })
                .collect()
        })
    }

    /// Stop the heartbeat and close the session.
    pub fn close(mut self) -> Result<(), ProtocolError> {
        self.stop_heartbeat();
        self.session
            .close()
            .wait()
            .map_err(|e| ProtocolError::session("closing the coordinator session", e))
    }

    fn stop_heartbeat(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.heartbeat.take() {
            let _ = h.join();
        }
    }
}

impl Drop for Coordinator {
    fn drop(&mut self) {
        self.stop_heartbeat();
    }
}

fn on_register(shared: &Shared, run: &str, query: Query) {
    let Some(name) = participant_of(query.key_expr().as_str()).map(str::to_string) else {
        return;
    };
    let bytes = query
        .payload()
        .map(|p| p.to_bytes().into_owned())
        .unwrap_or_default();
    let outcome: Result<Register, ProtocolError> = match decode::<Register>(&bytes) {
        Err(e) => Err(e.context(&name, Operation::Register)),
        Ok(reg) if reg.version != PROTOCOL_VERSION => Err(DecodeError::Version {
            theirs: reg.version,
        }
        .context(&name, Operation::Register)),
        Ok(reg) if reg.participant != name || reg.run != run => Err(ProtocolError::Rejected {
            participant: name.clone(),
            reason: format!(
                "registration for `{}` in run `{}` arrived on the key of `{name}` in run `{run}`",
                reg.participant, reg.run
            ),
        }),
        Ok(reg) => reg.mesh.to_mesh(&name).map(|_| reg),
    };
    let ack = match &outcome {
        Ok(_) => RegisterAck::Accepted,
        Err(e) => RegisterAck::Rejected {
            reason: e.to_string(),
        },
    };
    match &outcome {
        Ok(reg) => tracing::info!(
            participant = %name,
            kind = ?reg.kind,
            pid = reg.pid,
            points = reg.mesh.n_points(),
            cells = reg.mesh.n_cells(),
            "registered"
        ),
        Err(e) => tracing::error!("{e}"),
    }
    if let Ok(mut h) = shared.heartbeats.lock() {
        h.insert(name.clone(), Instant::now());
    }
    if let (Ok(reg), Ok(mut ids)) = (&outcome, shared.session_ids.lock()) {
        ids.insert(name.clone(), reg.zid.clone());
    }
    if let Ok(mut regs) = shared.registrations.lock() {
        // A registration already accepted is not replaced by a refused
        // retry; a refused one is replaced by a later good one.
        if !(outcome.is_err() && matches!(regs.get(&name), Some(Ok(_)))) {
            regs.insert(name.clone(), outcome);
        }
    }
    shared.registered.notify_all();
    match encode(&ack) {
        Ok(bytes) => {
            if let Err(e) = query.reply(query.key_expr().clone(), bytes).wait() {
                tracing::warn!(participant = %name, "cannot answer the registration: {e}");
            }
        }
        Err(e) => tracing::error!("{e}"),
    }
}

/// Requests to one participant. Cheap to clone; `Send`, so requests to
/// different participants can run on different threads.
#[derive(Clone)]
pub struct ParticipantHandle {
    name: String,
    /// The participant's zenoh id, if it is connected to us directly.
    direct_peer: Option<String>,
    keys: Keys,
    session: zenoh::Session,
    shared: Arc<Shared>,
    liveness: Liveness,
}

impl ParticipantHandle {
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Time since the participant's last heartbeat (or registration).
    pub fn heartbeat_age(&self) -> Option<Duration> {
        self.shared.heartbeat_age(&self.name)
    }

    /// Solve a step (again). A `Failed` status becomes
    /// [`ProtocolError::Failed`] with the participant's message.
    pub fn advance(
        &self,
        req: &AdvanceRequest,
        timeout: Duration,
    ) -> Result<AdvanceResponse, ProtocolError> {
        let response: AdvanceResponse = self.request(Operation::Advance, req, timeout)?;
        match response.status {
            Status::Ok => Ok(response),
            Status::Failed { message } => Err(ProtocolError::Failed {
                participant: self.name.clone(),
                operation: Operation::Advance,
                message: format!("step {} iteration {}: {message}", req.step, req.iteration),
            }),
        }
    }

    pub fn commit(&self, step: u64, t: f64, timeout: Duration) -> Result<(), ProtocolError> {
        self.commit_timed(step, t, timeout).map(|_| ())
    }

    /// [`ParticipantHandle::commit`], returning the seconds the participant
    /// spent on it (its output).
    pub fn commit_timed(&self, step: u64, t: f64, timeout: Duration) -> Result<f64, ProtocolError> {
        let ack: Ack = self.request(Operation::Commit, &CommitRequest { step, t }, timeout)?;
        self.check_ack(Operation::Commit, ack)
    }

    pub fn finish(&self, reason: &str, timeout: Duration) -> Result<(), ProtocolError> {
        self.finish_timed(reason, timeout).map(|_| ())
    }

    /// [`ParticipantHandle::finish`], returning the seconds the participant
    /// spent on it (its last output).
    pub fn finish_timed(&self, reason: &str, timeout: Duration) -> Result<f64, ProtocolError> {
        let req = FinishRequest {
            reason: reason.to_string(),
        };
        let ack: Ack = self.request(Operation::Finish, &req, timeout)?;
        self.check_ack(Operation::Finish, ack)
    }

    /// The participant's seconds on the request, or its failure.
    fn check_ack(&self, operation: Operation, ack: Ack) -> Result<f64, ProtocolError> {
        match ack.status {
            Status::Ok => Ok(ack.seconds),
            Status::Failed { message } => Err(ProtocolError::Failed {
                participant: self.name.clone(),
                operation,
                message,
            }),
        }
    }

    fn key(&self, operation: Operation) -> &str {
        match operation {
            Operation::Advance => &self.keys.advance,
            Operation::Commit => &self.keys.commit,
            Operation::Finish => &self.keys.finish,
            Operation::Register => &self.keys.register,
            Operation::Heartbeat => &self.keys.heartbeat,
        }
    }

    fn lost_if_silent(&self, operation: Operation) -> Result<(), ProtocolError> {
        let age = self.heartbeat_age().unwrap_or(Duration::MAX);
        if age > self.liveness.lost_after {
            return Err(ProtocolError::Lost {
                participant: self.name.clone(),
                operation,
                reason: format!(
                    "no heartbeat for {:.1} s (limit {:.1} s)",
                    age.as_secs_f64().min(1e9),
                    self.liveness.lost_after.as_secs_f64()
                ),
            });
        }
        Ok(())
    }

    /// After a query ended unanswered: if the participant's zenoh session
    /// is no longer connected to us, it is gone (exited or crashed), and
    /// there is no point waiting for its heartbeat to time out.
    fn lost_if_disconnected(&self, operation: Operation) -> Result<(), ProtocolError> {
        let Some(zid) = &self.direct_peer else {
            return Ok(());
        };
        let connected = self
            .session
            .info()
            .peers_zid()
            .wait()
            .any(|p| p.to_string() == *zid);
        if connected {
            Ok(())
        } else {
            Err(ProtocolError::Lost {
                participant: self.name.clone(),
                operation,
                reason: format!(
                    "its zenoh session ({zid}) disconnected without answering \
                     (the process exited or crashed)"
                ),
            })
        }
    }

    /// Send one request and wait for its reply, failing early if the
    /// participant's heartbeat stops. A query that ends with no answer at all
    /// (no handler reachable: the participant exited, or its handlers are not
    /// yet known here) is asked again while the heartbeat is fresh; the
    /// participant treats repeats as idempotent.
    fn request<Req: Message, Resp: Message>(
        &self,
        operation: Operation,
        req: &Req,
        timeout: Duration,
    ) -> Result<Resp, ProtocolError> {
        let payload = ZBytes::from(encode(req)?);
        let start = Instant::now();
        let deadline = start + timeout;
        let timed_out = || ProtocolError::Timeout {
            participant: self.name.clone(),
            operation,
            seconds: timeout.as_secs_f64(),
        };
        let tick = Duration::from_millis(50);
        loop {
            let now = Instant::now();
            if now >= deadline {
                return Err(timed_out());
            }
            let replies = self
                .session
                .get(self.key(operation))
                .payload(payload.clone())
                .consolidation(ConsolidationMode::None)
                // Zenoh's own timeout comes later than ours, so a timeout is
                // always reported by us, by name, and not as zenoh's error reply.
                .timeout(deadline - now + Duration::from_secs(1))
                .wait()
                .map_err(|e| {
                    ProtocolError::session(format!("{operation} request to `{}`", self.name), e)
                })?;
            loop {
                match replies.recv_timeout(tick) {
                    Ok(Some(reply)) => {
                        return match reply.result() {
                            Ok(sample) => decode::<Resp>(&sample.payload().to_bytes())
                                .map_err(|e| e.context(&self.name, operation)),
                            Err(err) => {
                                let text =
                                    String::from_utf8_lossy(&err.payload().to_bytes()).into_owned();
                                if text == "Timeout" {
                                    Err(timed_out())
                                } else {
                                    Err(ProtocolError::Garbage {
                                        participant: self.name.clone(),
                                        operation,
                                        reason: format!("error reply: {text}"),
                                    })
                                }
                            }
                        };
                    }
                    Ok(None) => {
                        self.lost_if_silent(operation)?;
                        if Instant::now() >= deadline {
                            return Err(timed_out());
                        }
                    }
                    // The query is over and nobody answered.
                    Err(_) => break,
                }
            }
            if Instant::now() + Duration::from_millis(20) >= deadline {
                return Err(timed_out());
            }
            self.lost_if_silent(operation)?;
            self.lost_if_disconnected(operation)?;
            tracing::debug!(
                participant = %self.name,
                %operation,
                "no handler answered; asking again"
            );
            thread::sleep(Duration::from_millis(100));
        }
    }
}
