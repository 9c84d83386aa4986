//! Errors of the protocol: every one names the participant and the operation
//! it happened in, so a coordinator log line says who failed and when.

use std::fmt;

/// What a request was doing when it failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Operation {
    Register,
    Advance,
    Commit,
    Finish,
    Heartbeat,
}

impl Operation {
    pub fn as_str(self) -> &'static str {
        match self {
            Operation::Register => "register",
            Operation::Advance => "advance",
            Operation::Commit => "commit",
            Operation::Finish => "finish",
            Operation::Heartbeat => "heartbeat",
        }
    }
}

impl fmt::Display for Operation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Everything that can go wrong between the coordinator and a participant.
#[derive(Debug, thiserror::Error)]
pub enum ProtocolError {
    #[error("invalid {what} name `{name}`: {reason}")]
    InvalidName {
        what: &'static str,
        name: String,
        reason: &'static str,
    },

    #[error("invalid network endpoint `{endpoint}`: {reason}")]
    InvalidEndpoint { endpoint: String, reason: String },

    #[error("zenoh session ({context}): {reason}")]
    Session { context: String, reason: String },

    #[error("participant `{participant}` did not answer {operation} within {seconds:.1} s")]
    Timeout {
        participant: String,
        operation: Operation,
        seconds: f64,
    },

    #[error("participant `{participant}` was lost during {operation}: {reason}")]
    Lost {
        participant: String,
        operation: Operation,
        reason: String,
    },

    #[error("participant `{participant}` sent an undecodable {operation} message: {reason}")]
    Garbage {
        participant: String,
        operation: Operation,
        reason: String,
    },

    #[error(
        "participant `{participant}` speaks protocol version {theirs} in {operation}, \
         this build speaks version {ours}; rebuild both from the same source"
    )]
    VersionMismatch {
        participant: String,
        operation: Operation,
        ours: u32,
        theirs: u32,
    },

    #[error("participant `{participant}` failed in {operation}: {message}")]
    Failed {
        participant: String,
        operation: Operation,
        message: String,
    },

    #[error("participant `{participant}` registration was rejected by the coordinator: {reason}")]
    Rejected { participant: String, reason: String },

    #[error(
        "participant `{participant}`: field `{field}` has {got_values} values in {got_components} \
         component(s), expected {expected_dofs} dofs x {expected_components} component(s) = {} values",
        expected_dofs * expected_components
    )]
    FieldSize {
        participant: String,
        field: String,
        expected_dofs: usize,
        expected_components: usize,
        got_values: usize,
        got_components: usize,
    },

    #[error("participant `{participant}` did not send field `{field}`; it sent: {}", if sent.is_empty() { "no fields".to_string() } else { sent.join(", ") })]
    MissingField {
        participant: String,
        field: String,
        sent: Vec<String>,
    },

    #[error("participant `{participant}` sent an invalid mesh: {reason}")]
    InvalidMesh { participant: String, reason: String },

    #[error("participant `{participant}` is not registered; registered: {}", if known.is_empty() { "none".to_string() } else { known.join(", ") })]
    NotRegistered {
        participant: String,
        known: Vec<String>,
    },

    #[error("cannot encode {what}: {reason}")]
    Encode { what: &'static str, reason: String },

    #[error("environment variable {name} is not set; {hint}")]
    MissingEnv {
        name: &'static str,
        hint: &'static str,
    },
}

impl ProtocolError {
    pub(crate) fn session(context: impl Into<String>, err: impl fmt::Display) -> Self {
        ProtocolError::Session {
            context: context.into(),
            reason: err.to_string(),
        }
    }

    /// The participant this error is about, if any.
    pub fn participant(&self) -> Option<&str> {
        match self {
            ProtocolError::Timeout { participant, .. }
            | ProtocolError::Lost { participant, .. }
            | ProtocolError::Garbage { participant, .. }
            | ProtocolError::VersionMismatch { participant, .. }
            | ProtocolError::Failed { participant, .. }
            | ProtocolError::Rejected { participant, .. }
            | ProtocolError::FieldSize { participant, .. }
            | ProtocolError::MissingField { participant, .. }
            | ProtocolError::InvalidMesh { participant, .. }
            | ProtocolError::NotRegistered { participant, .. } => Some(participant),
            _ => None,
        }
    }
}
