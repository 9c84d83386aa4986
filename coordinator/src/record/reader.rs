//! [`RunRecord`]: a run record read back, whole or up to a break.

use std::path::{Path, PathBuf};

use mcap::read::{ChannelAccumulator, ChunkReader, LinearReader, Options};
use mcap::records::Record;
use mcap::Channel;
use tfsi_mesh::Mesh;

use super::codec::{self, FIELD_ENCODING, MESH_ENCODING};
use super::json::{IterationRecord, StepRecord};
use super::{RecordError, CONFIG_TOPIC, ITERATION_TOPIC, STEP_TOPIC};

/// A participant's mesh as recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshFrame {
    pub participant: String,
    /// Function space of the participant's fields (`P1`, `Q2`, `P0`, ...).
    pub space: String,
    pub mesh: Mesh,
    /// Position of the message in the record (orders meshes and fields).
    pub order: usize,
}

/// One recorded field of one participant at one coupling iteration.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldFrame {
    pub participant: String,
    pub field: String,
    pub step: u64,
    pub iteration: u64,
    /// s
    pub time: f64,
    /// Values per tuple (1 scalar, 2 or 3 vector).
    pub components: usize,
    /// Tuples interleaved: `x0 y0 x1 y1 ...`.
    pub values: Vec<f64>,
    /// Position of the message in the record.
    pub order: usize,
}

impl FieldFrame {
    /// Number of tuples (points or cells) the field has values for.
    pub fn n_tuples(&self) -> usize {
        self.values.len() / self.components
    }
}

/// Why a record ended early.
#[derive(Debug, Clone, PartialEq)]
pub struct Truncation {
    /// What the reader found where the record broke off.
    pub reason: String,
    /// Size of the file, bytes.
    pub file_len: u64,
}

/// Everything a run record holds, in recording order.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    pub path: PathBuf,
    /// The resolved config, if it was recorded.
    pub config: Option<String>,
    /// Meshes, each participant's possibly several times (on change).
    pub meshes: Vec<MeshFrame>,
    pub iterations: Vec<IterationRecord>,
    /// Accepted steps.
    pub steps: Vec<StepRecord>,
    pub fields: Vec<FieldFrame>,
    /// Messages read, all channels.
    pub messages: usize,
    /// Messages on channels this reader does not know (kept for tools that
    /// add their own; not decoded).
    pub other_messages: usize,
    /// Set when the file has no footer or breaks off mid-record: everything
    /// before the break was recovered.
    pub truncation: Option<Truncation>,
}

impl RunRecord {
    /// Read the record at `path`. A file cut short (a crash, a copy in
    /// progress, a full disk) is read up to the last complete chunk and
    /// flagged in [`truncation`](Self::truncation); only a file that is not
    /// MCAP, or messages of ours that do not decode, are errors.
    pub fn read(path: &Path) -> Result<RunRecord, RecordError> {
        let bytes = std::fs::read(path).map_err(|source| RecordError::Io {
            path: path.to_path_buf(),
            action: "cannot read the run record",
            source,
        })?;
        Self::from_bytes(path, &bytes)
    }

    /// Read a record held in memory; `path` only names it in errors.
    pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<RunRecord, RecordError> {
        let mut record = RunRecord {
            path: path.to_path_buf(),
            config: None,
            meshes: Vec::new(),
            iterations: Vec::new(),
            steps: Vec::new(),
            fields: Vec::new(),
            messages: 0,
            other_messages: 0,
            truncation: None,
        };
        let file_len = bytes.len() as u64;
        let magic = mcap::MAGIC;
        if bytes.len() < magic.len() {
            if magic.starts_with(bytes) {
                record.truncation = Some(Truncation {
                    reason: format!("the file holds {file_len} bytes, not even the MCAP magic"),
                    file_len,
                });
                return Ok(record);
            }
            return Err(not_mcap(path));
        }
        if !bytes.starts_with(magic) {
            return Err(not_mcap(path));
        }

        // Records one by one, chunks whole: a chunk is all or nothing, so a
        // cut inside one drops that chunk (the iteration in flight) entirely
        // rather than half of its fields.
        let records = LinearReader::new_with_options(bytes, Options::IgnoreEndMagic.into())
            .map_err(|source| RecordError::Mcap {
                path: path.to_path_buf(),
                action: "cannot start reading",
                source,
            })?;
        let mut channels = ChannelAccumulator::default();
        let mut broke_off = None;
        for r in records {
            let r = match r {
                Ok(r) => r,
                Err(e) => {
                    broke_off = Some(e.to_string());
                    break;
                }
            };
            match r {
                Record::Chunk { header, data } => {
                    // The chunk reader checks the chunk's CRC at its end.
                    let inner: Result<Vec<Record>, _> =
                        ChunkReader::new(header, &data).and_then(|c| c.collect());
                    match inner {
                        Ok(inner) => {
                            for r in inner {
                                record.apply(r, &mut channels)?;
                            }
                        }
                        Err(e) => {
                            broke_off = Some(format!("damaged chunk: {e}"));
                            break;
                        }
                    }
                }
                // The summary after it repeats what the data section said.
                Record::DataEnd(_) => break,
                r => record.apply(r, &mut channels)?,
            }
        }

        let has_footer = bytes.ends_with(magic) && mcap::read::footer(bytes).is_ok();
        record.truncation = match (broke_off, has_footer) {
            (None, true) => None,
            (Some(reason), _) => Some(Truncation {
                reason: format!(
                    "the record breaks off ({reason}); {} messages before it were recovered",
                    record.messages
                ),
                file_len,
            }),
            (None, false) => Some(Truncation {
                reason: format!(
                    "no footer: the recorder did not finish; {} messages were recovered",
                    record.messages
                ),
                file_len,
            }),
        };
        Ok(record)
    }

    /// Whether the file ended before its footer.
    pub fn is_truncated(&self) -> bool {
        self.truncation.is_some()
    }

    /// Participants with a recorded mesh or fields, in order of appearance.
    pub fn participants(&self) -> Vec<&str> {
        let mut seen: Vec<(usize, &str)> = Vec::new();
        let all = self
            .meshes
            .iter()
            .map(|m| (m.order, m.participant.as_str()))
            .chain(
                self.fields
                    .iter()
                    .map(|f| (f.order, f.participant.as_str())),
            );
        for (order, p) in all {
            match seen.iter_mut().find(|(_, q)| *q == p) {
                Some(s) => s.0 = s.0.min(order),
                None => seen.push((order, p)),
            }
        }
        seen.sort();
        seen.into_iter().map(|(_, p)| p).collect()
    }

    /// The mesh of `participant` in force at message position `order`: the
    /// last one recorded before it.
    pub fn mesh_at(&self, participant: &str, order: usize) -> Option<&MeshFrame> {
        self.meshes
            .iter()
            .filter(|m| m.participant == participant && m.order < order)
            .max_by_key(|m| m.order)
    }

    /// Take one record of the data section (inside or outside a chunk).
    fn apply(
        &mut self,
        r: Record<'_>,
        channels: &mut ChannelAccumulator<'static>,
    ) -> Result<(), RecordError> {
        let bad = |source| RecordError::Mcap {
            path: self.path.clone(),
            action: "inconsistent channel records",
            source,
        };
        match r {
            Record::Schema { header, data } => channels
                .add_schema(header, std::borrow::Cow::Owned(data.into_owned()))
                .map_err(bad),
            Record::Channel(c) => channels.add_channel(c).map_err(bad),
            Record::Message { header, data } => {
                let channel =
                    channels
                        .get(header.channel_id)
                        .ok_or_else(|| RecordError::Decode {
                            path: self.path.clone(),
                            topic: format!("channel {}", header.channel_id),
                            sequence: header.sequence,
                            reason: "a message on a channel that was never defined".to_string(),
                        })?;
                let order = self.messages;
                self.messages += 1;
                self.take(&channel, header.sequence, &data, order)
            }
            _ => Ok(()),
        }
    }

    fn take(
        &mut self,
        channel: &Channel,
        sequence: u32,
        data: &[u8],
        order: usize,
    ) -> Result<(), RecordError> {
        let decode = |reason: String| RecordError::Decode {
            path: self.path.clone(),
            topic: channel.topic.clone(),
            sequence,
            reason,
        };
        let meta = |key: &str| {
            channel
                .metadata
                .get(key)
                .cloned()
                .ok_or_else(|| decode(format!("the channel has no `{key}` metadata")))
        };
        match (channel.topic.as_str(), channel.message_encoding.as_str()) {
            (CONFIG_TOPIC, _) => {
                let text = std::str::from_utf8(data)
                    .map_err(|_| decode("the config is not UTF-8 text".to_string()))?;
                if self.config.is_none() {
                    self.config = Some(text.to_string());
                }
            }
            (ITERATION_TOPIC, "json") => {
                let r = serde_json::from_slice(data).map_err(|e| decode(e.to_string()))?;
                self.iterations.push(r);
            }
            (STEP_TOPIC, "json") => {
                let r = serde_json::from_slice(data).map_err(|e| decode(e.to_string()))?;
                self.steps.push(r);
            }
            (_, MESH_ENCODING) => {
                let participant = meta("participant")?;
                let (mesh, space) = codec::decode_mesh(data).map_err(decode)?;
                self.meshes.push(MeshFrame {
                    participant,
                    space,
                    mesh,
                    order,
                });
            }
            (_, FIELD_ENCODING) => {
                let participant = meta("participant")?;
                let field = meta("field")?;
                let (h, values) = codec::decode_field(data).map_err(decode)?;
                self.fields.push(FieldFrame {
                    participant,
                    field,
                    step: h.step,
                    iteration: h.iteration,
                    time: h.time,
                    components: h.components as usize,
                    values,
                    order,
                });
            }
            _ => self.other_messages += 1,
        }
        Ok(())
    }
}

fn not_mcap(path: &Path) -> RecordError {
    RecordError::Invalid {
        path: path.to_path_buf(),
        reason: "not an MCAP file (it does not start with the MCAP magic)".to_string(),
    }
}
