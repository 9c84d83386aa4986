//! Shared helpers for the protocol tests: a coordinator on a free loopback
//! port, participants in threads, and hand-made misbehaving participants.
#![allow(dead_code)]

use std::sync::atomic::{AtomicU64, Ordering};
use std::thread;
use std::time::Duration;

use tfsi_mesh::generate::{rectangle, Shape};
use tfsi_protocol::zenoh::Wait;
use tfsi_protocol::{
    Coordinator, CoordinatorOptions, FunctionSpace, Liveness, ParticipantKind, Register,
    ServeOptions,
};

/// A run id unique per test, so tests in one binary never hear each other.
pub fn run_id(test: &str) -> String {
    static N: AtomicU64 = AtomicU64::new(0);
    format!(
        "{test}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

pub fn coordinator(run: &str) -> Coordinator {
    let options = CoordinatorOptions {
        liveness: Liveness {
            heartbeat_interval: Duration::from_millis(200),
            lost_after: Duration::from_secs(2),
        },
        ..Default::default()
    };
    Coordinator::open(run, &options).expect("coordinator opens on loopback")
}

pub fn serve_options(c: &Coordinator) -> ServeOptions {
    let mut o = ServeOptions::new(c.endpoints().to_vec());
    o.heartbeat_interval = Duration::from_millis(200);
    o.register_timeout = Duration::from_secs(10);
    o
}

pub fn registration(run: &str, name: &str) -> Register {
    let mesh = rectangle([0.0, 0.0], [1.0, 1.0], 4, 3, Shape::Triangle).unwrap();
    Register::new(
        run,
        name,
        ParticipantKind::Solid,
        &mesh,
        FunctionSpace::Nodal,
        &["force"],
        &["displacement"],
    )
}

/// A raw zenoh session connected to the coordinator, for participants that
/// misbehave in ways `serve` never would.
pub fn raw_session(c: &Coordinator) -> tfsi_protocol::zenoh::Session {
    let config =
        tfsi_protocol::network::zenoh_config(&[], c.endpoints(), Duration::from_secs(5)).unwrap();
    tfsi_protocol::network::open(config, "raw test participant").unwrap()
}

/// Register by hand on a raw session; returns the coordinator's answer bytes.
pub fn raw_register(session: &tfsi_protocol::zenoh::Session, key: &str, bytes: Vec<u8>) -> Vec<u8> {
    for _ in 0..100 {
        let replies = session
            .get(key)
            .payload(bytes.clone())
            .timeout(Duration::from_secs(2))
            .wait()
            .unwrap();
        if let Ok(reply) = replies.recv() {
            return reply.result().unwrap().payload().to_bytes().into_owned();
        }
        thread::sleep(Duration::from_millis(50));
    }
    panic!("the coordinator never answered the registration");
}
