//! [`Recorder`]: writes `run.mcap` during a run.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use mcap::records::MessageHeader;
use mcap::{WriteOptions, Writer};
use tfsi_mesh::Mesh;

use super::codec::{self, FieldHeader, FIELD_ENCODING, MESH_ENCODING};
use super::json::{IterationRecord, StepRecord, ITERATION_SCHEMA, STEP_SCHEMA};
use super::{
    check_name, RecordError, CONFIG_TOPIC, FIELDS_TOPIC_PREFIX, ITERATION_TOPIC, MESH_TOPIC_PREFIX,
    STEP_TOPIC,
};

/// How far each flush pushes the data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Durability {
    /// Hand every finished chunk to the operating system: the record
    /// survives the coordinator crashing or being killed (the default).
    #[default]
    ProcessCrash,
    /// Also `fsync` every finished chunk: the record survives the machine
    /// crashing or losing power, at the cost of a disk sync per iteration.
    Disk,
}

/// The file under the MCAP writer: buffered, and on flush optionally synced.
struct RecordFile {
    inner: BufWriter<File>,
    durability: Durability,
}

impl Write for RecordFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.inner.write(buf)
    }

    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        self.inner.write_all(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()?;
        if self.durability == Durability::Disk {
            self.inner.get_ref().sync_data()?;
        }
        Ok(())
    }
}

impl Seek for RecordFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(pos)
    }

    fn stream_position(&mut self) -> std::io::Result<u64> {
        self.inner.stream_position()
    }
}

/// Writes the run record `run.mcap` (format in the [module docs](super)).
///
/// Every [`iteration`](Self::iteration), [`step`](Self::step),
/// [`config`](Self::config) and [`mesh`](Self::mesh) call ends the current
/// chunk and flushes it, so a crash loses at most the iteration in flight.
/// [`finish`](Self::finish) writes the summary and footer; dropping a
/// recorder without it does the same, ignoring errors.
pub struct Recorder {
    path: PathBuf,
    writer: Writer<RecordFile>,
    /// Channel ids by topic.
    channels: HashMap<String, u16>,
    /// Next message sequence number per channel.
    sequences: HashMap<u16, u32>,
    last_log_time: u64,
    config_written: bool,
    /// Reused encoding buffer for field frames.
    scratch: Vec<u8>,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("path", &self.path)
            .field("channels", &self.channels.len())
            .finish_non_exhaustive()
    }
}

impl Recorder {
    /// Create (or replace) the record at `path`, flushing to the operating
    /// system after every iteration ([`Durability::ProcessCrash`]).
    pub fn create(path: &Path) -> Result<Recorder, RecordError> {
        Self::create_with(path, Durability::default())
    }

    /// Create (or replace) the record at `path` with the given durability.
    pub fn create_with(path: &Path, durability: Durability) -> Result<Recorder, RecordError> {
        let file = File::create(path).map_err(|source| RecordError::Io {
            path: path.to_path_buf(),
            action: "cannot create the run record",
            source,
        })?;
        let file = RecordFile {
            inner: BufWriter::with_capacity(1 << 16, file),
            durability,
        };
        // Uncompressed: field values are floating-point noise to a
        // compressor, and plain chunks keep the file readable by any MCAP
        // tool. Chunks close only when we flush, so one chunk is one
        // iteration: the unit a crash can lose.
        let options = WriteOptions::new()
            .compression(None)
            .chunk_size(None)
            .profile("tfsi")
            .library(concat!("tfsi-coordinator ", env!("CARGO_PKG_VERSION")));
        let writer = options.create(file).map_err(|source| RecordError::Mcap {
            path: path.to_path_buf(),
            action: "cannot start the file",
            source,
        })?;
        let mut recorder = Recorder {
            path: path.to_path_buf(),
            writer,
            channels: HashMap::new(),
            sequences: HashMap::new(),
            last_log_time: 0,
            config_written: false,
            scratch: Vec::new(),
        };
        recorder.flush()?;
        Ok(recorder)
    }

    /// Path of the record.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Record the resolved config (TOML text) on `/tfsi/config`, once.
    pub fn config(&mut self, resolved_toml: &str) -> Result<(), RecordError> {
        if self.config_written {
            return Err(RecordError::Invalid {
                path: self.path.clone(),
                reason: "the config is recorded once per run, and it was already".to_string(),
            });
        }
        let channel = self.channel(CONFIG_TOPIC, None, "toml", BTreeMap::new())?;
        self.write(channel, CONFIG_TOPIC, resolved_toml.as_bytes())?;
        self.config_written = true;
        self.flush()
    }

    /// Record a participant's mesh and the function space of its fields on
    /// `/tfsi/mesh/<participant>` (at registration, and again on change).
    pub fn mesh(&mut self, participant: &str, mesh: &Mesh, space: &str) -> Result<(), RecordError> {
        check_name(&self.path, "participant", participant)?;
        let topic = format!("{MESH_TOPIC_PREFIX}{participant}");
        let metadata = BTreeMap::from([("participant".to_string(), participant.to_string())]);
        let channel = self.channel(&topic, None, MESH_ENCODING, metadata)?;
        let data = codec::encode_mesh(mesh, space);
        self.write(channel, &topic, &data)?;
        self.flush()
    }

    /// Record field values of one participant at (step, iteration), one
    /// message per field on `/tfsi/fields/<participant>/<field>`. Each entry
    /// is (name, components per tuple, interleaved values). Not flushed:
    /// the fields belong to the iteration that [`iteration`](Self::iteration)
    /// closes.
    pub fn fields(
        &mut self,
        participant: &str,
        step: u64,
        iteration: u64,
        time: f64,
        fields: &[(&str, usize, &[f64])],
    ) -> Result<(), RecordError> {
        check_name(&self.path, "participant", participant)?;
        for &(name, components, values) in fields {
            check_name(&self.path, "field", name)?;
            let bad = |reason: String| RecordError::BadField {
                path: self.path.clone(),
                participant: participant.to_string(),
                field: name.to_string(),
                reason,
            };
            if components == 0 || components > u32::MAX as usize {
                return Err(bad(format!(
                    "{components} components per tuple; a field has 1 or more"
                )));
            }
            if values.len() % components != 0 {
                return Err(bad(format!(
                    "{} values do not split into tuples of {components} components",
                    values.len()
                )));
            }
            let topic = format!("{FIELDS_TOPIC_PREFIX}{participant}/{name}");
            let metadata = BTreeMap::from([
                ("participant".to_string(), participant.to_string()),
                ("field".to_string(), name.to_string()),
            ]);
            let channel = self.channel(&topic, None, FIELD_ENCODING, metadata)?;
            let header = FieldHeader {
                components: components as u32,
                step,
                iteration,
                time,
            };
            let mut data = std::mem::take(&mut self.scratch);
            codec::encode_field(&mut data, header, values);
            let written = self.write(channel, &topic, &data);
            self.scratch = data;
            written?;
        }
        Ok(())
    }

    /// Record one coupling iteration on `/tfsi/iteration` and flush: the
    /// iteration and the fields recorded since the last flush are now safe.
    pub fn iteration(&mut self, record: &IterationRecord) -> Result<(), RecordError> {
        let data = self.json(ITERATION_TOPIC, record)?;
        let schema = self.schema("tfsi.IterationRecord", ITERATION_SCHEMA)?;
        let channel = self.channel(ITERATION_TOPIC, Some(schema), "json", BTreeMap::new())?;
        self.write(channel, ITERATION_TOPIC, &data)?;
        self.flush()
    }

    /// Record one accepted step on `/tfsi/step` and flush.
    pub fn step(&mut self, record: &StepRecord) -> Result<(), RecordError> {
        let data = self.json(STEP_TOPIC, record)?;
        let schema = self.schema("tfsi.StepRecord", STEP_SCHEMA)?;
        let channel = self.channel(STEP_TOPIC, Some(schema), "json", BTreeMap::new())?;
        self.write(channel, STEP_TOPIC, &data)?;
        self.flush()
    }

    /// End the current chunk and push it to the file (and the disk with
    /// [`Durability::Disk`]).
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.writer.flush().map_err(|source| RecordError::Mcap {
            path: self.path.clone(),
            action: "cannot flush",
            source,
        })
    }

    /// Write the summary section and footer, and close the file.
    pub fn finish(mut self) -> Result<(), RecordError> {
        self.writer.finish().map_err(|source| RecordError::Mcap {
            path: self.path.clone(),
            action: "cannot write the summary and footer",
            source,
        })?;
        let mut file = self.writer.into_inner();
        file.flush().map_err(|source| RecordError::Io {
            path: self.path.clone(),
            action: "cannot flush the finished record",
            source,
        })
    }

    fn json<T: serde::Serialize>(&self, topic: &str, record: &T) -> Result<Vec<u8>, RecordError> {
        serde_json::to_vec(record).map_err(|e| RecordError::Invalid {
            path: self.path.clone(),
            reason: format!("cannot encode a {topic} record as JSON: {e}"),
        })
    }

    fn schema(&mut self, name: &str, schema: &str) -> Result<u16, RecordError> {
        // The writer deduplicates by content and returns the same id.
        self.writer
            .add_schema(name, "jsonschema", schema.as_bytes())
            .map_err(|source| RecordError::Mcap {
                path: self.path.clone(),
                action: "cannot add a schema",
                source,
            })
    }

    fn channel(
        &mut self,
        topic: &str,
        schema: Option<u16>,
        encoding: &str,
        metadata: BTreeMap<String, String>,
    ) -> Result<u16, RecordError> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let id = self
            .writer
            .add_channel(schema.unwrap_or(0), topic, encoding, &metadata)
            .map_err(|source| RecordError::Mcap {
                path: self.path.clone(),
                action: "cannot add a channel",
                source,
            })?;
        self.channels.insert(topic.to_string(), id);
        Ok(id)
    }

    fn write(&mut self, channel: u16, topic: &str, data: &[u8]) -> Result<(), RecordError> {
        let now = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0);
        // Readers expect log times that never go back, whatever the clock does.
        self.last_log_time = self.last_log_time.max(now);
        let sequence = self.sequences.entry(channel).or_insert(0);
        let header = MessageHeader {
            channel_id: channel,
            sequence: *sequence,
            log_time: self.last_log_time,
            publish_time: self.last_log_time,
        };
        *sequence = sequence.wrapping_add(1);
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|source| RecordError::McapWrite {
                path: self.path.clone(),
                topic: topic.to_string(),
                source,
            })
    }
}
