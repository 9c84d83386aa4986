//! `coordinator replay <run.mcap> --redrive <participant>`: start one
//! participant alone, feed it the inputs recorded for it at every recorded
//! coupling iteration, in order (advance, advance again for a repeated
//! iteration, commit at the end of each accepted step, finish), and compare
//! what it returns with the outputs recorded for it.
//!
//! Which fields are inputs and which are outputs comes from the re-driven
//! participant's own registration (`reads`, `writes`), not from a list here,
//! so any backend that speaks the protocol can be re-driven.
//!
//! # Hook for another backend
//!
//! Where the inputs come from and what the outputs are compared with is the
//! [`InputSource`] trait. [`RecordedInputs`] hands back the recorded frames
//! unchanged: right when the re-driven participant has the recorded
//! participant's dofs (the same backend and mesh). To re-drive, say, an
//! OpenFOAM fluid from a built-in-fluid record, an implementation would
//! rebuild the transfer between the recorded solid mesh (with the recorded
//! displacement) and the new participant's registered mesh, push the recorded
//! solid state through it to get that backend's penalty inputs, and map the
//! recorded outputs onto its dofs (or its outputs back onto the recorded
//! ones) for the comparison; [`redrive_with`] takes any [`InputSource`], and
//! [`participant_launch`] is where a new backend's program and prepared
//! config are named.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use tfsi_protocol::{
    AdvanceRequest, Coordinator, CoordinatorOptions, FieldData, NetworkConfig, ProtocolError,
    Register,
};

use crate::launch::{find_executable, ChildProcess, LaunchError};
use crate::record::{field_set, RecordError, RunRecord};

#[derive(Debug, thiserror::Error)]
pub enum RedriveError {
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error(transparent)]
    Launch(#[from] LaunchError),
    #[error("{message}")]
    Participant { message: String },
    #[error("re-drive of `{participant}`: {reason}")]
    Setup { participant: String, reason: String },
    #[error("re-drive of `{participant}`: step {step} iteration {iteration}: {reason}")]
    Mismatch {
        participant: String,
        step: u64,
        iteration: u64,
        reason: String,
    },
}

/// Options of a re-drive.
#[derive(Debug, Clone)]
pub struct RedriveOptions {
    /// The participant to re-drive (`fluid`, `solid`).
    pub participant: String,
    /// Largest accepted difference relative to the recorded field's largest
    /// magnitude (per field, over all iterations).
    pub tolerance: f64,
    /// Where the re-driven participant writes its output and log (default
    /// `<run dir>/redrive/<participant>`).
    pub output: Option<PathBuf>,
    /// Seconds to wait for registration; seconds one advance may take
    /// (default: the recorded `[network]` values, else 60 and 600).
    pub register_timeout: Option<f64>,
    pub advance_timeout: Option<f64>,
}

impl RedriveOptions {
    pub fn new(participant: &str) -> Self {
        RedriveOptions {
            participant: participant.to_string(),
            tolerance: 1e-9,
            output: None,
            register_timeout: None,
            advance_timeout: None,
        }
    }
}

/// The difference between re-driven and recorded outputs of one field.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldDifference {
    pub field: String,
    /// Iterations in which it was compared.
    pub iterations: usize,
    /// max |new − recorded| over all values and iterations.
    pub max_abs: f64,
    /// max |recorded| over the same values.
    pub max_recorded: f64,
    /// (step, iteration) of the largest difference.
    pub worst_at: (u64, u64),
}

impl FieldDifference {
    /// `max_abs / max_recorded` (0 when both are 0).
    pub fn relative(&self) -> f64 {
        if self.max_abs == 0.0 {
            0.0
        } else {
            self.max_abs / self.max_recorded
        }
    }
}

/// What a re-drive did.
#[derive(Debug, Clone)]
pub struct RedriveReport {
    pub participant: String,
    pub steps: usize,
    pub iterations: usize,
    pub differences: Vec<FieldDifference>,
    /// Recorded outputs the participant does not write, and writes that were
    /// not recorded (not compared).
    pub not_compared: Vec<String>,
    pub tolerance: f64,
    pub seconds: f64,
    pub output: PathBuf,
}

impl RedriveReport {
    /// Whether every compared field is within the tolerance.
    pub fn passed(&self) -> bool {
        self.differences
            .iter()
            .all(|d| d.relative() <= self.tolerance)
    }
}

impl std::fmt::Display for RedriveReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "re-drove `{}`: {} steps, {} iterations in {:.2} s (output in {})",
            self.participant,
            self.steps,
            self.iterations,
            self.seconds,
            self.output.display()
        )?;
        let mut table = String::new();
        let _ = writeln!(
            table,
            "{:>24}  {:>10}  {:>12}  {:>12}  {:>12}  {:>14}",
            "field", "iterations", "max_abs", "max_recorded", "relative", "worst (step, it)"
        );
        for d in &self.differences {
            let _ = writeln!(
                table,
                "{:>24}  {:>10}  {:>12.4e}  {:>12.4e}  {:>12.4e}  {:>14}",
                d.field,
                d.iterations,
                d.max_abs,
                d.max_recorded,
                d.relative(),
                format!("({}, {})", d.worst_at.0, d.worst_at.1),
            );
        }
        f.write_str(&table)?;
        if !self.not_compared.is_empty() {
            writeln!(f, "not compared: {}", self.not_compared.join(", "))?;
        }
        write!(
            f,
            "{} (relative tolerance {:.1e})",
            if self.passed() {
                "outputs reproduced"
            } else {
                "OUTPUTS DIFFER"
            },
            self.tolerance
        )
    }
}

/// Where a re-driven participant's inputs come from, and what its outputs
/// are compared against, per recorded (step, iteration).
pub trait InputSource {
    /// The inputs to send, one per name the participant reads.
    fn inputs(
        &self,
        step: u64,
        iteration: u64,
        reads: &[String],
    ) -> Result<Vec<FieldData>, RedriveError>;
    /// The reference outputs among `writes`; a written field with no
    /// reference is left out (and reported as not compared).
    fn expected(
        &self,
        step: u64,
        iteration: u64,
        writes: &[String],
    ) -> Result<Vec<FieldData>, RedriveError>;
}

/// The recorded frames of one participant, unchanged (same dofs).
pub struct RecordedInputs<'r> {
    pub record: &'r RunRecord,
    pub participant: String,
}

impl InputSource for RecordedInputs<'_> {
    fn inputs(
        &self,
        step: u64,
        iteration: u64,
        reads: &[String],
    ) -> Result<Vec<FieldData>, RedriveError> {
        let names: Vec<&str> = reads.iter().map(String::as_str).collect();
        let frames = field_set(self.record, &self.participant, step, iteration, &names)?;
        Ok(frames
            .into_iter()
            .map(|f| FieldData::new(f.field.clone(), f.components, f.values.clone()))
            .collect())
    }

    fn expected(
        &self,
        step: u64,
        iteration: u64,
        writes: &[String],
    ) -> Result<Vec<FieldData>, RedriveError> {
        let recorded: Vec<&str> = writes
            .iter()
            .map(String::as_str)
            .filter(|w| {
                self.record.fields.iter().any(|f| {
                    f.participant == self.participant
                        && f.step == step
                        && f.iteration == iteration
                        && f.field == *w
                })
            })
            .collect();
        let frames = field_set(self.record, &self.participant, step, iteration, &recorded)?;
        Ok(frames
            .into_iter()
            .map(|f| FieldData::new(f.field.clone(), f.components, f.values.clone()))
            .collect())
    }
}

/// The program that runs `participant` and its prepared config in the run
/// directory (written there by `coordinator up`). A new backend adds its
/// program and config here.
pub fn participant_launch(
    run_dir: &Path,
    participant: &str,
) -> Result<(&'static str, PathBuf), RedriveError> {
    let (program, config) = match participant {
        "solid" => ("tfsi-solid", run_dir.join("solid.toml")),
        "fluid" => ("tfsi-fluid", run_dir.join("fluid.toml")),
        other => {
            return Err(RedriveError::Setup {
                participant: other.to_string(),
                reason: "only `fluid` and `solid` can be re-driven".to_string(),
            })
        }
    };
    if !config.is_file() {
        return Err(RedriveError::Setup {
            participant: participant.to_string(),
            reason: format!(
                "its prepared config {} is gone (coordinator up writes it next to run.mcap); run the case again or restore the run directory",
                config.display()
            ),
        });
    }
    Ok((program, config))
}

/// `[run] dt` and the `[network]` timeouts from the recorded config.
fn recorded_settings(
    record: &RunRecord,
    participant: &str,
) -> Result<(f64, Option<f64>, Option<f64>), RedriveError> {
    let setup = |reason: String| RedriveError::Setup {
        participant: participant.to_string(),
        reason,
    };
    let text = record.config.as_deref().ok_or_else(|| {
        setup(format!(
            "{} holds no config record, so the time step is unknown",
            record.path.display()
        ))
    })?;
    let table: toml::Table = toml::from_str(text)
        .map_err(|e| setup(format!("the recorded config does not parse: {e}")))?;
    let number = |section: &str, key: &str| {
        table
            .get(section)
            .and_then(|s| s.get(key))
            .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
    };
    let dt = number("run", "dt")
        .ok_or_else(|| setup("the recorded config has no `[run] dt`".to_string()))?;
    Ok((
        dt,
        number("network", "register_timeout"),
        number("network", "advance_timeout"),
    ))
}

/// The (step, iteration) pairs of `participant` in record order: those with
/// an iteration record (complete iterations).
fn recorded_iterations(record: &RunRecord) -> Vec<(u64, u64)> {
    let mut out: Vec<(u64, u64)> = Vec::new();
    for it in &record.iterations {
        if !out.contains(&(it.step, it.iteration)) {
            out.push((it.step, it.iteration));
        }
    }
    out
}

/// Re-drive `options.participant` of the record at `record_path` from its
/// recorded inputs.
pub fn redrive(
    record_path: &Path,
    options: &RedriveOptions,
) -> Result<RedriveReport, RedriveError> {
    let record = RunRecord::read(record_path)?;
    let source = RecordedInputs {
        record: &record,
        participant: options.participant.clone(),
    };
    redrive_with(&record, &source, options)
}

/// Re-drive with inputs from any [`InputSource`] (see the module docs).
pub fn redrive_with(
    record: &RunRecord,
    source: &dyn InputSource,
    options: &RedriveOptions,
) -> Result<RedriveReport, RedriveError> {
    let name = options.participant.as_str();
    let setup = |reason: String| RedriveError::Setup {
        participant: name.to_string(),
        reason,
    };
    let run_dir = record
        .path
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    let (program, config) = participant_launch(&run_dir, name)?;
    let (dt, reg_timeout, adv_timeout) = recorded_settings(record, name)?;
    let iterations = recorded_iterations(record);
    if iterations.is_empty() {
        return Err(setup(format!(
            "{} holds no complete coupling iteration",
            record.path.display()
        )));
    }
    if !record.participants().contains(&name) {
        return Err(setup(format!(
            "{} holds nothing of `{name}` (participants: {})",
            record.path.display(),
            record.participants().join(", ")
        )));
    }
    let out_dir = options
        .output
        .clone()
        .unwrap_or_else(|| run_dir.join("redrive").join(name));
    std::fs::create_dir_all(out_dir.join("logs")).map_err(|e| {
        setup(format!(
            "cannot create the output directory {}: {e}",
            out_dir.display()
        ))
    })?;
    let register_timeout =
        Duration::from_secs_f64(options.register_timeout.or(reg_timeout).unwrap_or(60.0));
    let advance_timeout =
        Duration::from_secs_f64(options.advance_timeout.or(adv_timeout).unwrap_or(600.0));

    let started = Instant::now();
    let run = format!(
        "redrive-{name}-{}-{}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_millis())
            .unwrap_or(0)
    );
    let coordinator = Coordinator::open(
        &run,
        &CoordinatorOptions {
            network: NetworkConfig::default(),
            ..Default::default()
        },
    )
    .map_err(|e| RedriveError::Participant {
        message: e.to_string(),
    })?;
    let exe = find_executable(program)?;
    let mut child = crate::launch::spawn_participant(
        name,
        &exe,
        &config,
        &out_dir,
        &coordinator.connect_env(),
        &run,
        &out_dir.join("logs").join(format!("{name}.log")),
    )?;
    tracing::info!(
        "re-driving {name} (pid {}), log {}",
        child.pid(),
        child.log.display()
    );
    let result = drive(
        &coordinator,
        &mut child,
        source,
        record,
        &iterations,
        dt,
        register_timeout,
        advance_timeout,
    );
    let reason = if result.is_ok() {
        "re-drive complete"
    } else {
        "re-drive aborted"
    };
    for (who, r) in coordinator.finish_all(
        reason,
        Duration::from_secs(if result.is_ok() { 60 } else { 3 }),
    ) {
        if let Err(e) = r {
            if result.is_ok() {
                tracing::warn!("finish of {who}: {e}");
            }
        }
    }
    if child.wait_for(Duration::from_secs(10)).is_none() {
        child.kill();
    }
    let _ = coordinator.close();
    let (differences, not_compared, steps) = result?;
    Ok(RedriveReport {
        participant: name.to_string(),
        steps,
        iterations: iterations.len(),
        differences,
        not_compared,
        tolerance: options.tolerance,
        seconds: started.elapsed().as_secs_f64(),
        output: out_dir,
    })
}

type DriveResult = (Vec<FieldDifference>, Vec<String>, usize);

/// An error about the child, with its log's last lines.
fn explain(e: ProtocolError, child: &mut ChildProcess) -> RedriveError {
    let status = child
        .wait_for(Duration::from_millis(500))
        .map(|s| format!("; its process exited ({s})"))
        .unwrap_or_default();
    RedriveError::Participant {
        message: format!(
            "{e}{status}\n  log: {}\n  last lines:\n{}",
            child.log.display(),
            child
                .log_tail(12)
                .lines()
                .map(|l| format!("    {l}"))
                .collect::<Vec<_>>()
                .join("\n")
        ),
    }
}

#[allow(clippy::too_many_arguments)]
fn drive(
    coordinator: &Coordinator,
    child: &mut ChildProcess,
    source: &dyn InputSource,
    record: &RunRecord,
    iterations: &[(u64, u64)],
    dt: f64,
    register_timeout: Duration,
    advance_timeout: Duration,
) -> Result<DriveResult, RedriveError> {
    let name = child.name.clone();
    let deadline = Instant::now() + register_timeout;
    let reg: Register = loop {
        match coordinator.wait_for_registrations(&[name.as_str()], Duration::from_millis(250)) {
            Ok(mut r) => break r.remove(0),
            Err(ProtocolError::Timeout { .. }) if Instant::now() < deadline => {
                if let Some(status) = child.exited() {
                    return Err(explain(
                        ProtocolError::Failed {
                            participant: name.clone(),
                            operation: tfsi_protocol::Operation::Register,
                            message: format!("exited ({status}) before registering"),
                        },
                        child,
                    ));
                }
            }
            Err(e) => return Err(explain(e, child)),
        }
    };
    let handle = coordinator
        .participant(&name)
        .map_err(|e| explain(e, child))?;
    let accepted: BTreeMap<u64, f64> = record.steps.iter().map(|s| (s.step, s.time)).collect();

    let mut diffs: Vec<FieldDifference> = Vec::new();
    let mut not_compared: Vec<String> = Vec::new();
    let mut steps = 0;
    for (k, &(step, iteration)) in iterations.iter().enumerate() {
        let inputs = source.inputs(step, iteration, &reg.reads)?;
        // The same t as the coupling loop computes it, bit for bit.
        let t = (step - 1) as f64 * dt;
        let req = AdvanceRequest {
            step,
            iteration: iteration as u32,
            t,
            dt,
            inputs,
        };
        let response = handle
            .advance(&req, advance_timeout)
            .map_err(|e| explain(e, child))?;
        let expected = source.expected(step, iteration, &reg.writes)?;
        for w in &reg.writes {
            if !expected.iter().any(|e| e.name == *w) && !not_compared.contains(w) {
                not_compared.push(w.clone());
            }
        }
        for e in &expected {
            let mismatch = |reason: String| RedriveError::Mismatch {
                participant: name.clone(),
                step,
                iteration,
                reason,
            };
            let got = response
                .outputs
                .iter()
                .find(|o| o.name == e.name)
                .ok_or_else(|| mismatch(format!("it did not return `{}`", e.name)))?;
            if got.components != e.components || got.values.len() != e.values.len() {
                return Err(mismatch(format!(
                    "`{}` has {} values in {} component(s); recorded: {} in {}",
                    e.name,
                    got.values.len(),
                    got.components,
                    e.values.len(),
                    e.components
                )));
            }
            let (mut max_abs, mut max_rec) = (0.0f64, 0.0f64);
            for (a, b) in got.values.iter().zip(&e.values) {
                let d = (a - b).abs();
                // NaN differences count as infinitely large.
                max_abs = if d.is_nan() {
                    f64::INFINITY
                } else {
                    max_abs.max(d)
                };
                max_rec = max_rec.max(b.abs());
            }
            let entry = match diffs.iter_mut().find(|d| d.field == e.name) {
                Some(d) => d,
                None => {
                    diffs.push(FieldDifference {
                        field: e.name.clone(),
                        iterations: 0,
                        max_abs: 0.0,
                        max_recorded: 0.0,
                        worst_at: (step, iteration),
                    });
                    diffs.last_mut().expect("just pushed")
                }
            };
            entry.iterations += 1;
            if max_abs > entry.max_abs {
                entry.max_abs = max_abs;
                entry.worst_at = (step, iteration);
            }
            entry.max_recorded = entry.max_recorded.max(max_rec);
        }
        // Commit at the end of an accepted step: when the next recorded
        // iteration belongs to another step, or this is the last one.
        let step_ends = iterations.get(k + 1).is_none_or(|&(s, _)| s != step);
        if step_ends {
            if let Some(&time) = accepted.get(&step) {
                handle
                    .commit(step, time, advance_timeout)
                    .map_err(|e| explain(e, child))?;
                steps += 1;
            }
        }
    }
    not_compared.retain(|w| !diffs.iter().any(|d| d.field == *w));
    Ok((diffs, not_compared, steps))
}
