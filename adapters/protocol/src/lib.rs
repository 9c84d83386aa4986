//! `tfsi-protocol`: the one contract between the coordinator and the
//! participants (solid, fluid, OpenFOAM bridge). See DESIGN.md §6.
//!
//! - [`messages`]: versioned serde messages; f64 arrays travel as raw
//!   little-endian bytes ([`FieldData`]);
//! - [`codec`]: envelope (version, kind) + postcard;
//! - [`keys`]: the key expressions, `tfsi/<run>/<participant>/<operation>`;
//! - [`network`]: zenoh session setup, loopback-only by default;
//! - [`participant`]: the [`Participant`] trait and [`serve`] runtime;
//! - [`diagnostics`]: the optional heat balance and temperature bounds a
//!   participant reports with each advance;
//! - [`coordinator`]: [`Coordinator`] and per-participant [`ParticipantHandle`]s.
//!
//! Traffic: the participant registers with a query the coordinator answers
//! (retried until answered, so an early registration is never lost), then
//! hosts `advance`, `commit` and `finish` as queryables and publishes a
//! heartbeat; the coordinator publishes its own heartbeat so participants
//! exit when it is gone.

pub mod codec;
pub mod coordinator;
pub mod diagnostics;
pub mod error;
pub mod keys;
pub mod messages;
pub mod network;
pub mod participant;

pub use coordinator::{Coordinator, CoordinatorOptions, Liveness, ParticipantHandle};
pub use diagnostics::HeatBalance;
pub use error::{Operation, ProtocolError};
pub use messages::{
    expect_field, Ack, AdvanceRequest, AdvanceResponse, CellBlockData, CommitRequest, FieldData,
    FinishRequest, FunctionSpace, Heartbeat, MeshData, ParticipantKind, Register, RegisterAck,
    Status, Timings,
};
pub use network::{NetworkConfig, ENV_CONNECT, ENV_PARTICIPANT, ENV_RUN};
pub use participant::{
    serve, serve_from_env, serve_staged, Participant, Ready, ServeOptions, ServeSummary, Setup,
};

/// Version of the wire format; both sides must agree exactly.
/// 2: set-up and output seconds in `Register`, `Timings` and `Ack`.
pub const PROTOCOL_VERSION: u32 = 2;

/// The arrays (name, components) every fluid backend writes to its
/// `fluid.pvd`, as point data (the OpenFOAM bridge also as cell data): the
/// figure scripts and the end-to-end tests read them by these names.
pub const FLUID_OUTPUT_FIELDS: [(&str, usize); 6] = [
    ("velocity", 2),
    ("pressure", 1),
    ("temperature", 1),
    ("solid_fraction", 1),
    ("penalty_force_density", 2),
    ("penalty_heat_density", 1),
];

/// The zenoh crate this protocol is built on, for backends that need raw
/// access (the OpenFOAM bridge, tests).
pub use zenoh;
