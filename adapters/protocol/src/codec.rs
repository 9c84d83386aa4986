//! Wire format: a short envelope (protocol version, message kind) followed by
//! the message in postcard, a compact, stable, well-kept serde binary format.
//!
//! The version comes first and is read before anything else, so a peer built
//! from other sources is reported as a version mismatch instead of as garbage,
//! whatever its message layout is.

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::error::{Operation, ProtocolError};
use crate::PROTOCOL_VERSION;

/// Which message an envelope carries; checked on decode so that a reply of
/// the wrong type is reported instead of being misread.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum MessageKind {
    Register = 1,
    RegisterAck = 2,
    AdvanceRequest = 3,
    AdvanceResponse = 4,
    CommitRequest = 5,
    FinishRequest = 6,
    Ack = 7,
    Heartbeat = 8,
}

impl MessageKind {
    fn from_u8(b: u8) -> Option<Self> {
        use MessageKind::*;
        [
            Register,
            RegisterAck,
            AdvanceRequest,
            AdvanceResponse,
            CommitRequest,
            FinishRequest,
            Ack,
            Heartbeat,
        ]
        .into_iter()
        .find(|k| *k as u8 == b)
    }

    pub fn name(self) -> &'static str {
        match self {
            MessageKind::Register => "register",
            MessageKind::RegisterAck => "register-ack",
            MessageKind::AdvanceRequest => "advance-request",
            MessageKind::AdvanceResponse => "advance-response",
            MessageKind::CommitRequest => "commit-request",
            MessageKind::FinishRequest => "finish-request",
            MessageKind::Ack => "ack",
            MessageKind::Heartbeat => "heartbeat",
        }
    }
}

/// A message type with its envelope kind.
pub trait Message: Serialize + DeserializeOwned {
    const KIND: MessageKind;
    /// Roughly the encoded size, so encoding allocates once.
    fn size_hint(&self) -> usize {
        64
    }
}

/// Why bytes could not be decoded; turned into a [`ProtocolError`] naming the
/// participant and operation by [`DecodeError::context`].
#[derive(Debug, Clone, PartialEq)]
pub enum DecodeError {
    Version { theirs: u32 },
    Kind { expected: MessageKind, got: String },
    Malformed(String),
}

impl DecodeError {
    pub fn context(self, participant: &str, operation: Operation) -> ProtocolError {
        let participant = participant.to_string();
        match self {
            DecodeError::Version { theirs } => ProtocolError::VersionMismatch {
                participant,
                operation,
                ours: PROTOCOL_VERSION,
                theirs,
            },
            DecodeError::Kind { expected, got } => ProtocolError::Garbage {
                participant,
                operation,
                reason: format!("expected a {} message, got {got}", expected.name()),
            },
            DecodeError::Malformed(reason) => ProtocolError::Garbage {
                participant,
                operation,
                reason,
            },
        }
    }
}

/// Encode `msg` with its envelope.
pub fn encode<M: Message>(msg: &M) -> Result<Vec<u8>, ProtocolError> {
    let header = (PROTOCOL_VERSION, M::KIND as u8);
    let out = Vec::with_capacity(msg.size_hint() + 16);
    let out = postcard::to_extend(&header, out).map_err(|e| ProtocolError::Encode {
        what: M::KIND.name(),
        reason: e.to_string(),
    })?;
    postcard::to_extend(msg, out).map_err(|e| ProtocolError::Encode {
        what: M::KIND.name(),
        reason: e.to_string(),
    })
}

/// Read only the protocol version of an envelope.
pub fn peek_version(bytes: &[u8]) -> Result<u32, DecodeError> {
    postcard::take_from_bytes::<u32>(bytes)
        .map(|(v, _)| v)
        .map_err(|e| {
            DecodeError::Malformed(format!(
                "no protocol version header in {} bytes ({e})",
                bytes.len()
            ))
        })
}

/// Decode a message of type `M`, checking version, kind and that every byte
/// was consumed.
pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, DecodeError> {
    let version = peek_version(bytes)?;
    if version != PROTOCOL_VERSION {
        return Err(DecodeError::Version { theirs: version });
    }
    let ((_, kind), rest): ((u32, u8), &[u8]) = postcard::take_from_bytes(bytes)
        .map_err(|e| DecodeError::Malformed(format!("truncated envelope ({e})")))?;
    match MessageKind::from_u8(kind) {
        Some(k) if k == M::KIND => {}
        Some(k) => {
            return Err(DecodeError::Kind {
                expected: M::KIND,
                got: format!("a {} message", k.name()),
            })
        }
        None => {
            return Err(DecodeError::Kind {
                expected: M::KIND,
                got: format!("unknown message kind {kind}"),
            })
        }
    }
    let (msg, trailing) = postcard::take_from_bytes::<M>(rest).map_err(|e| {
        DecodeError::Malformed(format!(
            "{} body of {} bytes does not parse ({e})",
            M::KIND.name(),
            rest.len()
        ))
    })?;
    if !trailing.is_empty() {
        return Err(DecodeError::Malformed(format!(
            "{} trailing bytes after the {} message",
            trailing.len(),
            M::KIND.name()
        )));
    }
    Ok(msg)
}

/// Serde adapters that carry numeric arrays as raw little-endian bytes: one
/// length prefix and 8 bytes per value, no per-element encoding.
pub mod le_bytes {
    use serde::de::{Error, Visitor};
    use serde::{Deserializer, Serializer};
    use std::fmt;

    macro_rules! le_array {
        ($module:ident, $t:ty, $size:expr, $what:expr) => {
            pub mod $module {
                use super::*;

                pub fn serialize<S: Serializer>(v: &[$t], s: S) -> Result<S::Ok, S::Error> {
                    // In memory the values already are their little-endian
                    // bytes on little-endian machines: no copy.
                    #[cfg(target_endian = "little")]
                    {
                        s.serialize_bytes(bytemuck::cast_slice(v))
                    }
                    #[cfg(not(target_endian = "little"))]
                    {
                        let mut bytes = Vec::with_capacity(v.len() * $size);
                        for x in v {
                            bytes.extend_from_slice(&x.to_le_bytes());
                        }
                        s.serialize_bytes(&bytes)
                    }
                }

                pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<$t>, D::Error> {
                    struct V;
                    impl<'de> Visitor<'de> for V {
                        type Value = Vec<$t>;
                        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                            write!(f, "a byte string of little-endian {}", $what)
                        }
                        fn visit_bytes<E: Error>(self, b: &[u8]) -> Result<Self::Value, E> {
                            if b.len() % $size != 0 {
                                return Err(E::custom(format!(
                                    "{} bytes is not a whole number of {}-byte {}",
                                    b.len(),
                                    $size,
                                    $what
                                )));
                            }
                            // One copy out of the (unaligned) message buffer.
                            #[cfg(target_endian = "little")]
                            {
                                Ok(bytemuck::pod_collect_to_vec::<u8, $t>(b))
                            }
                            #[cfg(not(target_endian = "little"))]
                            {
                                Ok(b.chunks_exact($size)
                                    .map(|c| {
                                        <$t>::from_le_bytes(c.try_into().expect("exact chunk"))
                                    })
                                    .collect())
                            }
                        }
                        fn visit_borrowed_bytes<E: Error>(
                            self,
                            b: &'de [u8],
                        ) -> Result<Self::Value, E> {
                            self.visit_bytes(b)
                        }
                        fn visit_byte_buf<E: Error>(self, b: Vec<u8>) -> Result<Self::Value, E> {
                            self.visit_bytes(&b)
                        }
                    }
                    d.deserialize_bytes(V)
                }
            }
        };
    }

    le_array!(f64s, f64, 8, "f64 values");
    le_array!(u64s, u64, 8, "u64 indices");
}
