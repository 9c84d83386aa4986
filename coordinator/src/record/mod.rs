//! The run record (DESIGN §7, §9): one MCAP file per run, a `steps.csv`
//! beside it, and the replay functions that read them back.
//!
//! - [`Recorder`] writes `run.mcap` while the coordinator iterates;
//! - [`StepsCsv`] writes `steps.csv`, one row per accepted step;
//! - [`RunRecord::read`] reads a record back, a truncated one included;
//! - [`summary`], [`export_vtu`], [`field_set`] answer
//!   `coordinator replay`.
//!
//! # File format
//!
//! A standard MCAP file (<https://mcap.dev/spec>): uncompressed chunks,
//! message indexes, summary and footer, profile `tfsi`. Message
//! `log_time` and `publish_time` are wall-clock nanoseconds since the Unix
//! epoch at the moment of recording (never decreasing); simulation time is in
//! the payloads. Channels:
//!
//! | topic | message encoding | schema | payload |
//! |---|---|---|---|
//! | `/tfsi/config` | `toml` | none | the resolved config, UTF-8 |
//! | `/tfsi/mesh/<p>` | `tfsi.mesh.v1` | none | binary mesh, below |
//! | `/tfsi/fields/<p>/<field>` | `tfsi.field.v1` | none | binary field frame, below |
//! | `/tfsi/iteration` | `json` | `tfsi.IterationRecord` (`jsonschema`) | [`IterationRecord`] |
//! | `/tfsi/step` | `json` | `tfsi.StepRecord` (`jsonschema`) | [`StepRecord`] |
//!
//! Mesh and field channels carry metadata `participant` (and `field`).
//! Participant and field names are `[A-Za-z0-9_.-]+`, so topics and CSV
//! headers need no escaping. The JSON schemas are [`ITERATION_SCHEMA`] and
//! [`STEP_SCHEMA`]. JSON has no NaN or infinity: a non-finite number is
//! written as `null` and read back as NaN (the binary channels keep every
//! bit).
//!
//! All binary integers and floats are little-endian, with no padding.
//!
//! Field frame (`tfsi.field.v1`), a 48-byte header then the values:
//!
//! | offset | type | content |
//! |---|---|---|
//! | 0 | `[u8; 8]` | magic `TFSIFELD` |
//! | 8 | `u32` | format version, 1 |
//! | 12 | `u32` | components per tuple (1 scalar, 2 or 3 vector) |
//! | 16 | `u64` | time step index |
//! | 24 | `u64` | coupling iteration index within the step |
//! | 32 | `f64` | time, s |
//! | 40 | `u64` | number of values n = components × tuples |
//! | 48 | `f64[n]` | values, tuples interleaved (`x0 y0 x1 y1 ...`) |
//!
//! Mesh (`tfsi.mesh.v1`), read front to back; `str` is a `u32` byte length
//! then UTF-8 bytes:
//!
//! | type | content |
//! |---|---|
//! | `[u8; 8]` | magic `TFSIMESH` |
//! | `u32` | format version, 1 |
//! | `u32` | spatial dimension, 2 or 3 |
//! | `str` | function space of the participant's fields on it (`P1`, `Q2`, `P0`, ...) |
//! | `u64` | number of points np |
//! | `f64[3 np]` | point coordinates x y z (z = 0 in 2D), m |
//! | `u32` | number of volume cell blocks, then per block: |
//! | ` i32` | cell kind as its Gmsh element type (2 tri3, 3 quad4, 4 tet4, 5 hex8, 9 tri6, 10 quad9, 1 line2, 8 line3, 15 point) |
//! | ` u64` | number of cells nc |
//! | ` u64[nc × nodes per cell]` | connectivity, 0-based point indices, Gmsh node order |
//! | ` i32[nc]` | region (or boundary) tag per cell |
//! | `u32` | number of boundary facet blocks, each as a cell block |
//! | `u32` | number of boundary names, then per name: `str` name, `i32` tag |
//! | `u32` | number of region names, then per name: `str` name, `i32` tag |
//!
//! A Python reader of a field frame, with `mcap` and `numpy`:
//!
//! ```text
//! from mcap.reader import make_reader
//! import struct, numpy as np
//! for schema, channel, msg in make_reader(open("run.mcap", "rb")).iter_messages():
//!     if channel.message_encoding == "tfsi.field.v1":
//!         d = msg.data
//!         assert d[:8] == b"TFSIFELD"
//!         version, comps, step, it, t, n = struct.unpack_from("<IIQQdQ", d, 8)
//!         values = np.frombuffer(d, "<f8", n, 48).reshape(-1, comps)
//! ```
//!
//! # Crash safety
//!
//! Every [`Recorder::iteration`] and [`Recorder::step`] (and the config and
//! mesh records) ends the MCAP chunk and flushes it to the operating
//! system, so a chunk holds one iteration: its field frames followed by its
//! iteration record. A crash of the process loses at most the iteration in
//! flight; [`Durability::Disk`] also survives a crash of the machine at the
//! price of an `fsync` per flush (figures in `docs/performance.md`,
//! section "Record"). A truncated file is read chunk by chunk up to the
//! break.

mod codec;
mod csv;
mod json;
mod reader;
mod replay;
mod writer;

use std::path::{Path, PathBuf};

pub use csv::StepsCsv;
pub use json::{
    FieldResidual, IterationRecord, StepHeat, StepRecord, TemperatureRange, ITERATION_SCHEMA,
    STEP_SCHEMA,
};
pub use reader::{FieldFrame, MeshFrame, RunRecord, Truncation};
pub use replay::{export_vtu, field_set, summary};
pub use writer::{Durability, Recorder};

/// Topic of the resolved config.
pub const CONFIG_TOPIC: &str = "/tfsi/config";
/// Topic of the per-iteration JSON records.
pub const ITERATION_TOPIC: &str = "/tfsi/iteration";
/// Topic of the per-step JSON records.
pub const STEP_TOPIC: &str = "/tfsi/step";
/// Topic prefix of participant meshes: `/tfsi/mesh/<participant>`.
pub const MESH_TOPIC_PREFIX: &str = "/tfsi/mesh/";
/// Topic prefix of field frames: `/tfsi/fields/<participant>/<field>`.
pub const FIELDS_TOPIC_PREFIX: &str = "/tfsi/fields/";

/// Errors of recording and replay. Each names the file and what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{path}: {action}: {source}")]
    Io {
        path: PathBuf,
        action: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: MCAP {action}: {source}")]
    Mcap {
        path: PathBuf,
        action: &'static str,
        #[source]
        source: mcap::McapError,
    },
    #[error("{path}: cannot write a message on `{topic}`: {source}")]
    McapWrite {
        path: PathBuf,
        topic: String,
        #[source]
        source: mcap::McapError,
    },
    #[error("{path}: {what} name `{name}` is not allowed: names are non-empty and use only letters, digits, `_`, `.` and `-`")]
    BadName {
        path: PathBuf,
        what: &'static str,
        name: String,
    },
    #[error("{path}: {participant} field `{field}`: {reason}")]
    BadField {
        path: PathBuf,
        participant: String,
        field: String,
        reason: String,
    },
    #[error("{path}: {reason}")]
    Invalid { path: PathBuf, reason: String },
    #[error("{path}: message {sequence} on `{topic}`: {reason}")]
    Decode {
        path: PathBuf,
        topic: String,
        sequence: u32,
        reason: String,
    },
    #[error("{path}: step {step}: {reason}")]
    CsvRow {
        path: PathBuf,
        step: u64,
        reason: String,
    },
    #[error("{path}: {participant} step {step} iteration {iteration}: no recorded field `{field}` (recorded there: {recorded})")]
    MissingField {
        path: PathBuf,
        participant: String,
        step: u64,
        iteration: u64,
        field: String,
        recorded: String,
    },
    #[error("{path}: export of {participant}: {reason}")]
    Export {
        path: PathBuf,
        participant: String,
        reason: String,
    },
}

/// Names become topic segments and CSV column names: keep them plain.
fn check_name(path: &Path, what: &'static str, name: &str) -> Result<(), RecordError> {
    let ok = !name.is_empty()
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'.' | b'-'));
    if ok {
        Ok(())
    } else {
        Err(RecordError::BadName {
            path: path.to_path_buf(),
            what,
            name: name.to_string(),
        })
    }
}
