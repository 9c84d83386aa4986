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
    /// Judge by the accepted iterations only (a fluid on another backend:
    /// the intermediate iterates are rough fields, which two discretisations
    /// take up differently; both are reported).
    pub accepted_only: bool,
}

impl RedriveOptions {
    pub fn new(participant: &str) -> Self {
        RedriveOptions {
            participant: participant.to_string(),
            tolerance: 1e-9,
            output: None,
            register_timeout: None,
            advance_timeout: None,
            accepted_only: false,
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
    /// max |new − recorded| and max |recorded| over the accepted iterations
    /// only (the last of each accepted step).
    pub accepted_max_abs: f64,
    pub accepted_max_recorded: f64,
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

    /// [`relative`](Self::relative) over the accepted iterations.
    pub fn accepted_relative(&self) -> f64 {
        if self.accepted_max_abs == 0.0 {
            0.0
        } else {
            self.accepted_max_abs / self.accepted_max_recorded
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
    /// Whether `passed` looks at the accepted iterations only.
    pub accepted_only: bool,
    pub seconds: f64,
    pub output: PathBuf,
}

impl RedriveReport {
    /// Whether every compared field is within the tolerance.
    pub fn passed(&self) -> bool {
        self.differences.iter().all(|d| {
            if self.accepted_only {
                d.accepted_relative() <= self.tolerance
            } else {
                d.relative() <= self.tolerance
            }
        })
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
            "{:>24}  {:>10}  {:>12}  {:>12}  {:>12}  {:>14}  {:>16}  {:>19}",
            "field",
            "iterations",
            "max_abs",
            "max_recorded",
            "relative",
            "worst (step, it)",
            "accepted max_abs",
            "accepted relative"
        );
        for d in &self.differences {
            let _ = writeln!(
                table,
                "{:>24}  {:>10}  {:>12.4e}  {:>12.4e}  {:>12.4e}  {:>14}  {:>16.4e}  {:>19.4e}",
                d.field,
                d.iterations,
                d.max_abs,
                d.max_recorded,
                d.relative(),
                format!("({}, {})", d.worst_at.0, d.worst_at.1),
                d.accepted_max_abs,
                d.accepted_relative(),
            );
        }
        f.write_str(&table)?;
        if !self.not_compared.is_empty() {
            writeln!(f, "not compared: {}", self.not_compared.join(", "))?;
        }
        write!(
            f,
            "{} (relative tolerance {:.1e}{})",
            if self.passed() {
                "outputs reproduced"
            } else {
                "OUTPUTS DIFFER"
            },
            self.tolerance,
            if self.accepted_only {
                ", on the accepted iterations"
            } else {
                ""
            }
        )
    }
}

/// Where a re-driven participant's inputs come from, and what its outputs
/// are compared against, per recorded (step, iteration).
pub trait InputSource {
    /// Called once with the re-driven participant's registration, before the
    /// first `inputs` (a source for another backend builds its transfer to
    /// the registered mesh here).
    fn registered(&mut self, _registration: &Register) -> Result<(), RedriveError> {
        Ok(())
    }
    /// The inputs to send, one per name the participant reads (called once
    /// per recorded iteration, in record order).
    fn inputs(
        &mut self,
        step: u64,
        iteration: u64,
        reads: &[String],
    ) -> Result<Vec<FieldData>, RedriveError>;
    /// The reference outputs among `writes`; a written field with no
    /// reference is left out (and reported as not compared).
    fn expected(
        &mut self,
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
        &mut self,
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
        &mut self,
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
    let heat_exchange = table
        .get("fluid")
        .and_then(|f| f.get("overlap"))
        .and_then(|o| o.get("heat_exchange"))
        .and_then(|v| v.as_str());
    if heat_exchange == Some("interface") {
        return Err(setup(
            "the run used `[fluid.overlap] heat_exchange = \"interface\"`, whose cut cells and interface fields are not recorded: it cannot be re-driven".to_string(),
        ));
    }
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
    let mut source = RecordedInputs {
        record: &record,
        participant: options.participant.clone(),
    };
    redrive_with(&record, &mut source, options)
}

/// Re-drive with inputs from any [`InputSource`] (see the module docs),
/// the participant started from its prepared config in the run directory.
pub fn redrive_with(
    record: &RunRecord,
    source: &mut dyn InputSource,
    options: &RedriveOptions,
) -> Result<RedriveReport, RedriveError> {
    let run_dir = record_dir(record);
    let (program, config) = participant_launch(&run_dir, &options.participant)?;
    redrive_launched(record, source, options, &|out_dir: &Path| {
        Ok(Launcher::Builtin {
            program,
            config: config.clone(),
            output: out_dir.to_path_buf(),
        })
    })
}

fn record_dir(record: &RunRecord) -> PathBuf {
    record
        .path
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// How the re-driven participant is started.
enum Launcher {
    /// A binary of this build: `program participant CONFIG --output DIR`.
    Builtin {
        program: &'static str,
        config: PathBuf,
        output: PathBuf,
    },
    /// A script (the OpenFOAM adapter's run_participant.sh) with its
    /// arguments and extra environment.
    Script {
        program: PathBuf,
        args: Vec<std::ffi::OsString>,
        env: Vec<(String, String)>,
    },
}

type LaunchFn<'a> = dyn Fn(&Path) -> Result<Launcher, RedriveError> + 'a;

fn redrive_launched(
    record: &RunRecord,
    source: &mut dyn InputSource,
    options: &RedriveOptions,
    launcher: &LaunchFn<'_>,
) -> Result<RedriveReport, RedriveError> {
    let name = options.participant.as_str();
    let setup = |reason: String| RedriveError::Setup {
        participant: name.to_string(),
        reason,
    };
    let run_dir = record_dir(record);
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
    let log = out_dir.join("logs").join(format!("{name}.log"));
    let (mut child, script) = match launcher(&out_dir)? {
        Launcher::Builtin {
            program,
            config,
            output,
        } => {
            let exe = find_executable(program)?;
            let child = crate::launch::spawn_participant(
                name,
                &exe,
                &config,
                &output,
                &coordinator.connect_env(),
                &run,
                &log,
            )?;
            (child, false)
        }
        Launcher::Script { program, args, env } => {
            let mut env = env;
            env.extend(crate::launch::participant_env(
                &coordinator.connect_env(),
                &run,
                name,
            ));
            (
                ChildProcess::spawn(name, &program, &args, &env, &log)?,
                true,
            )
        }
    };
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
        if script {
            // The script forwards SIGTERM to the solver (or mpirun); a kill
            // of the script alone would orphan it.
            crate::openfoam::terminate(child.pid());
            if child.wait_for(Duration::from_secs(5)).is_none() {
                child.kill();
            }
        } else {
            child.kill();
        }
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
        accepted_only: options.accepted_only,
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
    source: &mut dyn InputSource,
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
    source.registered(&reg)?;
    let handle = coordinator
        .participant(&name)
        .map_err(|e| explain(e, child))?;
    let accepted: BTreeMap<u64, f64> = record.steps.iter().map(|s| (s.step, s.time)).collect();

    let mut diffs: Vec<FieldDifference> = Vec::new();
    let mut not_compared: Vec<String> = Vec::new();
    let mut steps = 0;
    for (k, &(step, iteration)) in iterations.iter().enumerate() {
        let inputs = source.inputs(step, iteration, &reg.reads)?;
        // The step's start (the previous accepted step's end, as the
        // coupling loop takes it) and the dt the iteration recorded; records
        // without one ran at the config's dt from (step - 1) dt.
        let recorded_dt = record
            .iterations
            .iter()
            .find(|it| it.step == step && it.iteration == iteration)
            .map(|it| it.dt)
            .filter(|dt| dt.is_finite());
        let (t, dt) = match recorded_dt {
            Some(h) => (
                if step == 1 {
                    0.0
                } else {
                    accepted.get(&(step - 1)).copied().unwrap_or(f64::NAN)
                },
                h,
            ),
            None => ((step - 1) as f64 * dt, dt),
        };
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
                        accepted_max_abs: 0.0,
                        accepted_max_recorded: 0.0,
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
            let is_accepted = accepted.contains_key(&step)
                && iterations.get(k + 1).is_none_or(|&(s, _)| s != step);
            if is_accepted {
                entry.accepted_max_abs = entry.accepted_max_abs.max(max_abs);
                entry.accepted_max_recorded = entry.accepted_max_recorded.max(max_rec);
            }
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

// ------------------------------------------------------------------------
// Another fluid backend re-driven from a record: the OpenFOAM fluid fed
// from a run recorded with the built-in fluid.

/// Inputs for a fluid on another mesh than the recorded one: the recorded
/// solid state pushed through a transfer built for the re-driven fluid's
/// registered mesh, and the recorded fluid outputs mapped onto its dofs for
/// the comparison.
///
/// The state the recorded fluid saw at iteration l of a step is the
/// coupling's iterate y^l (accelerated) in the configuration of the solid's
/// last displacement, which the record does not hold directly: it is rebuilt
/// by running the recorded acceleration on the recorded sweeps (y^0 = the
/// last accepted solid state, the initial one for step 1; y^{l+1} =
/// accelerate(y^l, G(y^l)) with G the recorded solid outputs), and checked:
/// the recorded fluid's transfer applied to it must give back the recorded
/// fluid inputs.
pub struct TransferredInputs<'r> {
    record: &'r RunRecord,
    config: crate::config::CaseConfig,
    dim: usize,
    solid_mesh: tfsi_mesh::Mesh,
    recorded_fluid: tfsi_mesh::Mesh,
    /// (solid interface state y = [u_s, T_s], displacement) per (step, iteration).
    iterates: BTreeMap<(u64, u64), (Vec<f64>, Vec<f64>)>,
    transfer: Option<crate::transfer::Transfer>,
    /// The recorded fluid's nodal fields interpolated at the re-driven
    /// fluid's dofs (cell centroids, or nodes).
    probe: Option<Interpolation>,
    /// Largest relative difference of the rebuilt inputs on the recorded
    /// fluid's dofs from the recorded inputs.
    pub reconstruction_error: f64,
}

fn recorded_mesh<'r>(
    record: &'r RunRecord,
    participant: &str,
) -> Option<&'r crate::record::MeshFrame> {
    record.meshes.iter().find(|m| m.participant == participant)
}

impl<'r> TransferredInputs<'r> {
    /// Rebuild the coupling iterates of `record` from `initial` (the solid's
    /// state at t = 0: its registration's initial fields).
    pub fn new(
        record: &'r RunRecord,
        initial: &crate::coupling::SolidState,
    ) -> Result<Self, RedriveError> {
        use crate::transfer::{FluidDomain, FluidSpace, Transfer};
        let setup = |reason: String| RedriveError::Setup {
            participant: "fluid".to_string(),
            reason,
        };
        let text = record
            .config
            .as_deref()
            .ok_or_else(|| setup(format!("{} holds no config record", record.path.display())))?;
        let config: crate::config::CaseConfig = toml::from_str(text)
            .map_err(|e| setup(format!("the recorded config does not parse: {e}")))?;
        let solid_mesh = recorded_mesh(record, "solid")
            .ok_or_else(|| setup("the record holds no solid mesh".to_string()))?
            .mesh
            .clone();
        let fluid_frame = recorded_mesh(record, "fluid")
            .ok_or_else(|| setup("the record holds no fluid mesh".to_string()))?;
        let recorded_fluid = fluid_frame.mesh.clone();
        let dim = solid_mesh.dim;
        let n_solid = solid_mesh.n_points();
        if initial.temperature.len() != n_solid {
            return Err(setup(format!(
                "the solid registered {} nodes but the record's solid mesh has {n_solid}",
                initial.temperature.len()
            )));
        }
        let get = |step: u64, iteration: u64, field: &str| -> Result<Vec<f64>, RedriveError> {
            Ok(field_set(record, "solid", step, iteration, &[field])?[0]
                .values
                .clone())
        };
        let fields = vec![0..dim * n_solid, dim * n_solid..(dim + 1) * n_solid];
        let c = &config.coupling;
        let mut accelerator =
            crate::acceleration::Accelerator::new(c.acceleration.clone(), fields).with_scale_floor(
                crate::acceleration::scale_floor(c.tolerance, c.absolute_tolerance),
            );
        let mut iterates = BTreeMap::new();
        let mut state: (Vec<f64>, Vec<f64>) = (
            [initial.velocity.as_slice(), &initial.temperature].concat(),
            initial.displacement.clone(),
        );
        let all = recorded_iterations(record);
        let accepted: BTreeMap<u64, u64> = record
            .steps
            .iter()
            .map(|s| (s.step, s.iterations))
            .collect();
        // The dt each iteration solved with: a change within a step starts
        // a new attempt at it (`on_unconverged = "reduce_dt"`).
        let dt_of: BTreeMap<(u64, u64), u64> = record
            .iterations
            .iter()
            .map(|it| ((it.step, it.iteration), it.dt.to_bits()))
            .collect();
        let fluid_speed = |step: u64, iteration: u64| -> Result<f64, RedriveError> {
            let u = &field_set(record, "fluid", step, iteration, &["velocity"])?[0].values;
            Ok(u.chunks_exact(dim)
                .map(|c| c.iter().map(|x| x * x).sum::<f64>().sqrt())
                .fold(0.0, f64::max))
        };
        let mut k = 0;
        while k < all.len() {
            let step = all[k].0;
            let mut first_attempt = true;
            let mut l = 0u64;
            let mut attempt_end = (state.clone(), 0u64);
            while k < all.len() && all[k].0 == step {
                // One attempt: its iterations share a dt.
                let dt = dt_of.get(&all[k]).copied();
                if first_attempt {
                    accelerator.start_step();
                } else {
                    accelerator.restart_step();
                }
                first_attempt = false;
                let (mut y, mut displacement) = state.clone();
                let mut n = 0u64;
                while k < all.len() && all[k].0 == step && dt_of.get(&all[k]).copied() == dt {
                    if all[k].1 != l {
                        return Err(setup(format!(
                            "step {step}: iteration {} recorded where {l} was expected; a gap cannot be re-driven",
                            all[k].1
                        )));
                    }
                    if n == 0 {
                        // As the coupling loop: the velocity's scale is the
                        // fluid's largest speed of the attempt's first sweep.
                        accelerator.set_scale_floors(&[fluid_speed(step, l)?, 0.0]);
                    }
                    iterates.insert((step, l), (y.clone(), displacement.clone()));
                    let g = [get(step, l, "velocity")?, get(step, l, "temperature")?].concat();
                    let d = get(step, l, "displacement")?;
                    let last = k + 1 == all.len()
                        || all[k + 1].0 != step
                        || dt_of.get(&all[k + 1]).copied() != dt;
                    // As the coupling loop: the geometry follows the
                    // accelerated iterate (secondary data).
                    if last {
                        y = g;
                        displacement = d;
                    } else {
                        (y, displacement) =
                            accelerator.next_with_secondary(&y, &g, &displacement, &d);
                    }
                    l += 1;
                    n += 1;
                    k += 1;
                }
                attempt_end = ((y, displacement), n);
            }
            let ((y, displacement), n) = attempt_end;
            if accepted.get(&step) == Some(&n) {
                state = (y, displacement);
            } else if k < all.len() {
                return Err(setup(format!(
                    "step {step} has {l} recorded iterations but no accepted-step record for its last {n}"
                )));
            }
        }

        // Check: the recorded fluid's own transfer applied to the rebuilt
        // iterates gives back what the recorded fluid was sent.
        let space = match fluid_frame.space.as_str() {
            "cell" | "P0" => FluidSpace::CellConstant,
            _ => FluidSpace::Nodal,
        };
        let mut own = Transfer::new(
            FluidDomain::Mesh(&recorded_fluid),
            &solid_mesh,
            config.transfer_options(space),
        )
        .map_err(|e| setup(format!("the recorded fluid's transfer: {e}")))?;
        let mut worst = 0.0f64;
        for (&(step, it), (y, d)) in &iterates {
            own.update(d)
                .map_err(|e| setup(format!("the recorded fluid's transfer: {e}")))?;
            let (u, t) = y.split_at(dim * n_solid);
            let fwd = |v: &[f64], c: usize| {
                own.forward(v, c)
                    .map_err(|e| setup(format!("the recorded fluid's transfer: {e}")))
            };
            for (name, got) in [
                ("solid_velocity", fwd(u, dim)?),
                ("solid_temperature", fwd(t, 1)?),
                ("penalty_weight", own.penalty_weight().to_vec()),
            ] {
                let want = &field_set(record, "fluid", step, it, &[name])?[0].values;
                let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
                let diff = got
                    .iter()
                    .zip(want)
                    .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
                worst = worst.max(diff / scale);
            }
        }
        if !(worst <= 1e-9) {
            return Err(setup(format!(
                "the coupling iterates rebuilt from the record do not reproduce the recorded fluid inputs (relative difference {worst:.3e}): the record's acceleration or transfer settings differ from this build's"
            )));
        }
        Ok(TransferredInputs {
            record,
            config,
            dim,
            solid_mesh,
            recorded_fluid,
            iterates,
            transfer: None,
            probe: None,
            reconstruction_error: worst,
        })
    }
}

impl InputSource for TransferredInputs<'_> {
    fn registered(&mut self, reg: &Register) -> Result<(), RedriveError> {
        use crate::transfer::{FluidDomain, FluidSpace, Transfer};
        let setup = |reason: String| RedriveError::Setup {
            participant: reg.participant.clone(),
            reason,
        };
        let mesh = reg
            .mesh
            .to_mesh(&reg.participant)
            .map_err(|e| setup(e.to_string()))?;
        if mesh.dim != self.dim {
            return Err(setup(format!(
                "its mesh is {}D, the recorded solid {}D",
                mesh.dim, self.dim
            )));
        }
        let space = match reg.space {
            tfsi_protocol::FunctionSpace::Nodal => FluidSpace::Nodal,
            tfsi_protocol::FunctionSpace::Cell => FluidSpace::CellConstant,
        };
        self.transfer = Some(
            Transfer::new(
                FluidDomain::Mesh(&mesh),
                &self.solid_mesh,
                self.config.transfer_options(space),
            )
            .map_err(|e| setup(format!("transfer to its mesh: {e}")))?,
        );
        let probes: Vec<[f64; 3]> = match reg.space {
            tfsi_protocol::FunctionSpace::Nodal => mesh.points.clone(),
            tfsi_protocol::FunctionSpace::Cell => mesh
                .iter_cells()
                .map(|(_, _, nodes, _)| polygon_centroid(&mesh.points, nodes))
                .collect(),
        };
        self.probe = Some(
            Interpolation::new(&self.recorded_fluid, &probes)
                .map_err(|e| setup(format!("its dofs in the recorded fluid's mesh: {e}")))?,
        );
        Ok(())
    }

    fn inputs(
        &mut self,
        step: u64,
        iteration: u64,
        reads: &[String],
    ) -> Result<Vec<FieldData>, RedriveError> {
        let setup = |reason: String| RedriveError::Setup {
            participant: "fluid".to_string(),
            reason,
        };
        let transfer = self
            .transfer
            .as_mut()
            .ok_or_else(|| setup("inputs asked for before the registration".to_string()))?;
        let (y, d) = self.iterates.get(&(step, iteration)).ok_or_else(|| {
            setup(format!(
                "no rebuilt iterate for step {step} iteration {iteration}"
            ))
        })?;
        transfer
            .update(d)
            .map_err(|e| setup(format!("transfer: {e}")))?;
        let n_solid = self.solid_mesh.n_points();
        let (u, t) = y.split_at(self.dim * n_solid);
        let fwd = |v: &[f64], c: usize| {
            transfer
                .forward(v, c)
                .map_err(|e| setup(format!("transfer: {e}")))
        };
        reads
            .iter()
            .map(|name| {
                Ok(match name.as_str() {
                    "penalty_weight" => {
                        FieldData::new(name, 1, transfer.penalty_weight().to_vec())
                    }
                    "solid_velocity" => FieldData::new(name, self.dim, fwd(u, self.dim)?),
                    "solid_temperature" => FieldData::new(name, 1, fwd(t, 1)?),
                    "solid_fraction" => FieldData::new(name, 1, transfer.chi().to_vec()),
                    other => {
                        return Err(setup(format!(
                            "it reads `{other}`, which a fluid re-driven from a solid record cannot be given"
                        )))
                    }
                })
            })
            .collect()
    }

    fn expected(
        &mut self,
        step: u64,
        iteration: u64,
        writes: &[String],
    ) -> Result<Vec<FieldData>, RedriveError> {
        let probe = self.probe.as_ref().ok_or_else(|| RedriveError::Setup {
            participant: "fluid".to_string(),
            reason: "outputs compared before the registration".to_string(),
        })?;
        let mut out = Vec::new();
        for w in writes {
            // Pressure is not recorded (and has another gauge per backend).
            let Some(frame) = self.record.fields.iter().rev().find(|f| {
                f.participant == "fluid"
                    && f.step == step
                    && f.iteration == iteration
                    && f.field == *w
            }) else {
                continue;
            };
            let mapped = probe.apply(&frame.values, frame.components);
            out.push(FieldData::new(w, frame.components, mapped));
        }
        Ok(out)
    }
}

/// Area centroid of a polygon (a point for other cells: the node mean).
fn polygon_centroid(points: &[[f64; 3]], nodes: &[usize]) -> [f64; 3] {
    let n = nodes.len();
    let (mut a, mut cx, mut cy) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let p = points[nodes[i]];
        let q = points[nodes[(i + 1) % n]];
        let cross = p[0] * q[1] - q[0] * p[1];
        a += cross;
        cx += (p[0] + q[0]) * cross;
        cy += (p[1] + q[1]) * cross;
    }
    if a.abs() > 0.0 {
        [cx / (3.0 * a), cy / (3.0 * a), 0.0]
    } else {
        tfsi_mesh::mesh::centroid(points, nodes)
    }
}

/// Values of a nodal field of a linear 2D mesh (Tri3, Quad4) at fixed
/// points: per point, its containing cell's nodes and shape-function values.
struct Interpolation {
    nodes: Vec<Vec<usize>>,
    weights: Vec<Vec<f64>>,
}

impl Interpolation {
    fn new(mesh: &tfsi_mesh::Mesh, points: &[[f64; 3]]) -> Result<Self, String> {
        use tfsi_mesh::CellKind;
        let cells: Vec<(CellKind, Vec<usize>)> = mesh
            .iter_cells()
            .map(|(_, kind, nodes, _)| (kind, nodes.to_vec()))
            .collect();
        if let Some((kind, _)) = cells
            .iter()
            .find(|(k, _)| !matches!(k, CellKind::Tri3 | CellKind::Quad4))
        {
            return Err(format!(
                "{} cells (linear triangles and quadrilaterals only)",
                kind.name()
            ));
        }
        // Buckets of cells by bounding box on a uniform grid.
        let (lo, hi) = mesh.bounding_box();
        let nb = ((cells.len() as f64).sqrt().ceil() as usize).max(1);
        let size = [
            ((hi[0] - lo[0]) / nb as f64).max(f64::MIN_POSITIVE),
            ((hi[1] - lo[1]) / nb as f64).max(f64::MIN_POSITIVE),
        ];
        let bucket =
            |x: f64, d: usize| (((x - lo[d]) / size[d]).floor().max(0.0) as usize).min(nb - 1);
        let mut buckets: Vec<Vec<usize>> = vec![Vec::new(); nb * nb];
        for (c, (_, nodes)) in cells.iter().enumerate() {
            let (mut a, mut b) = ([f64::MAX; 2], [f64::MIN; 2]);
            for &n in nodes {
                for d in 0..2 {
                    a[d] = a[d].min(mesh.points[n][d]);
                    b[d] = b[d].max(mesh.points[n][d]);
                }
            }
            for i in bucket(a[0], 0)..=bucket(b[0], 0) {
                for j in bucket(a[1], 1)..=bucket(b[1], 1) {
                    buckets[i * nb + j].push(c);
                }
            }
        }
        let mut out = Interpolation {
            nodes: Vec::with_capacity(points.len()),
            weights: Vec::with_capacity(points.len()),
        };
        for (k, p) in points.iter().enumerate() {
            let candidates = &buckets[bucket(p[0], 0) * nb + bucket(p[1], 1)];
            let found = candidates.iter().find_map(|&c| {
                let (kind, nodes) = &cells[c];
                reference_point(*kind, nodes, &mesh.points, *p).map(|xi| {
                    let mut n = vec![0.0; nodes.len()];
                    let mut dn = vec![[0.0; 3]; nodes.len()];
                    tfsi_mesh::element::shape(*kind, xi, &mut n, &mut dn);
                    (nodes.clone(), n)
                })
            });
            let (nodes, w) = found
                .ok_or_else(|| format!("point {k} ({:.6e}, {:.6e}) lies in no cell", p[0], p[1]))?;
            out.nodes.push(nodes);
            out.weights.push(w);
        }
        Ok(out)
    }

    fn apply(&self, values: &[f64], components: usize) -> Vec<f64> {
        let mut out = vec![0.0; self.nodes.len() * components];
        for (k, (nodes, w)) in self.nodes.iter().zip(&self.weights).enumerate() {
            for (&n, &wn) in nodes.iter().zip(w) {
                for c in 0..components {
                    out[k * components + c] += wn * values[n * components + c];
                }
            }
        }
        out
    }
}

/// The reference coordinates of `p` in a Tri3 or Quad4 cell (Newton on the
/// bilinear map), if `p` lies in it (1e-9 slack).
fn reference_point(
    kind: tfsi_mesh::CellKind,
    nodes: &[usize],
    points: &[[f64; 3]],
    p: [f64; 3],
) -> Option<[f64; 3]> {
    use tfsi_mesh::CellKind;
    let mut xi = match kind {
        CellKind::Tri3 => [1.0 / 3.0, 1.0 / 3.0, 0.0],
        _ => [0.0; 3],
    };
    let mut n = vec![0.0; nodes.len()];
    let mut dn = vec![[0.0; 3]; nodes.len()];
    for _ in 0..20 {
        tfsi_mesh::element::shape(kind, xi, &mut n, &mut dn);
        let (mut x, mut j) = ([0.0; 2], [[0.0; 2]; 2]);
        for (i, &node) in nodes.iter().enumerate() {
            for a in 0..2 {
                x[a] += n[i] * points[node][a];
                for b in 0..2 {
                    j[a][b] += points[node][a] * dn[i][b];
                }
            }
        }
        let r = [p[0] - x[0], p[1] - x[1]];
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        if !(det.abs() > 0.0) {
            return None;
        }
        let d = [
            (j[1][1] * r[0] - j[0][1] * r[1]) / det,
            (-j[1][0] * r[0] + j[0][0] * r[1]) / det,
        ];
        xi[0] += d[0];
        xi[1] += d[1];
        if d[0].abs() + d[1].abs() < 1e-14 {
            break;
        }
    }
    let slack = 1e-9;
    let inside = match kind {
        CellKind::Tri3 => xi[0] >= -slack && xi[1] >= -slack && xi[0] + xi[1] <= 1.0 + slack,
        _ => xi[0].abs() <= 1.0 + slack && xi[1].abs() <= 1.0 + slack,
    };
    inside.then_some(xi)
}

/// The solid's state at t = 0: start it from the run's solid.toml, read its
/// registration's initial fields and finish it.
pub fn solid_initial_state(
    run_dir: &Path,
    out_dir: &Path,
) -> Result<crate::coupling::SolidState, RedriveError> {
    let (program, config) = participant_launch(run_dir, "solid")?;
    let dir = out_dir.join("solid_initial");
    std::fs::create_dir_all(&dir).map_err(|e| RedriveError::Setup {
        participant: "solid".to_string(),
        reason: format!("cannot create {}: {e}", dir.display()),
    })?;
    let run = format!("redrive-solid-initial-{}", std::process::id());
    let coordinator = Coordinator::open(&run, &CoordinatorOptions::default()).map_err(|e| {
        RedriveError::Participant {
            message: e.to_string(),
        }
    })?;
    let mut child = crate::launch::spawn_participant(
        "solid",
        &find_executable(program)?,
        &config,
        &dir,
        &coordinator.connect_env(),
        &run,
        &dir.join("solid.log"),
    )?;
    let result = (|| {
        let deadline = Instant::now() + Duration::from_secs(60);
        let reg = loop {
            match coordinator.wait_for_registrations(&["solid"], Duration::from_millis(250)) {
                Ok(mut r) => break r.remove(0),
                Err(ProtocolError::Timeout { .. }) if Instant::now() < deadline => {
                    if child.exited().is_some() {
                        return Err(explain(
                            ProtocolError::Failed {
                                participant: "solid".into(),
                                operation: tfsi_protocol::Operation::Register,
                                message: "exited before registering".into(),
                            },
                            &mut child,
                        ));
                    }
                }
                Err(e) => return Err(explain(e, &mut child)),
            }
        };
        let mesh = reg
            .mesh
            .to_mesh("solid")
            .map_err(|e| explain(e, &mut child))?;
        let (n, dim) = (mesh.n_points(), mesh.dim);
        let get = |name: &str, c: usize| {
            tfsi_protocol::expect_field(&reg.initial, "solid", name, n, c).map(|f| f.values.clone())
        };
        let state = (|| {
            Ok::<_, ProtocolError>(crate::coupling::SolidState {
                velocity: get("velocity", dim)?,
                temperature: get("temperature", 1)?,
                displacement: get("displacement", dim)?,
            })
        })();
        state.map_err(|e| explain(e, &mut child))
    })();
    let _ = coordinator.finish_all("initial state read", Duration::from_secs(10));
    if child.wait_for(Duration::from_secs(10)).is_none() {
        child.kill();
    }
    let _ = coordinator.close();
    result
}

/// `replay RECORD --redrive fluid --config OPENFOAM.toml`: re-drive an
/// OpenFOAM fluid (the `[fluid]` of `config`, backend "openfoam") from a
/// record of any fluid backend, at the recorded `[run]` and `[coupling]`
/// (dt, eps, acceleration), prepared in `<output>/fluid_case`.
pub fn redrive_openfoam(
    record: &RunRecord,
    config_path: &Path,
    options: &RedriveOptions,
) -> Result<(RedriveReport, f64), RedriveError> {
    let setup = |reason: String| RedriveError::Setup {
        participant: options.participant.clone(),
        reason,
    };
    if options.participant != "fluid" {
        return Err(setup(
            "--config re-drives a fluid from another backend: use --redrive fluid".into(),
        ));
    }
    let run_dir = record_dir(record);
    let out_dir = options
        .output
        .clone()
        .unwrap_or_else(|| run_dir.join("redrive").join("fluid"));
    std::fs::create_dir_all(out_dir.join("logs"))
        .map_err(|e| setup(format!("cannot create {}: {e}", out_dir.display())))?;
    let foam_config =
        crate::config::CaseConfig::from_file(config_path).map_err(|e| setup(e.to_string()))?;
    if foam_config.fluid_backend() != "openfoam" {
        return Err(setup(format!(
            "{}: [fluid] backend must be \"openfoam\" (the recorded fluid is re-driven as it is without --config)",
            config_path.display()
        )));
    }
    let initial = solid_initial_state(&run_dir, &out_dir)?;
    let mut source = TransferredInputs::new(record, &initial)?;
    let recorded = source.config.clone();
    for (what, a, b) in [
        ("[run] dt", foam_config.run.dt, recorded.run.dt),
        (
            "[coupling] penalty_relaxation_time",
            foam_config.coupling.penalty_relaxation_time,
            recorded.coupling.penalty_relaxation_time,
        ),
    ] {
        if a != b {
            return Err(setup(format!(
                "{}: {what} = {a}, but the record was run with {b}; the re-drive uses the recorded value, set it so",
                config_path.display()
            )));
        }
    }
    let case_dir = config_path
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    let adapter = crate::openfoam::adapter_dir().map_err(|e| setup(e.to_string()))?;
    let fluid = crate::openfoam::FoamFluid::from_config(&foam_config.fluid, &case_dir, &adapter)
        .map_err(|e| setup(e.to_string()))?;
    let case = out_dir.join("fluid_case");
    fluid
        .prepare_case(
            &adapter,
            &case,
            &recorded.run,
            recorded.coupling.penalty_relaxation_time,
            &out_dir.join("logs").join("fluid-prepare.log"),
        )
        .map_err(|e| setup(e.to_string()))?;
    crate::openfoam::ensure_built(
        &adapter,
        &out_dir.join("logs").join("openfoam-build.log"),
        fluid.solid_dilatation(),
    )
    .map_err(|e| setup(e.to_string()))?;
    let mut env = vec![(
        crate::openfoam::ENV_FLUID_OUTPUT.to_string(),
        out_dir.display().to_string(),
    )];
    if let Some(d) = fluid.decomposition.filter(|_| fluid.processes > 1) {
        env.push((
            "TFSI_OPENFOAM_SPLIT".to_string(),
            format!("({} {} {})", d[0], d[1], d[2]),
        ));
    }
    let script = adapter.join("run_participant.sh");
    let args: Vec<std::ffi::OsString> =
        vec![case.clone().into(), fluid.processes.to_string().into()];
    let options = RedriveOptions {
        output: Some(out_dir),
        accepted_only: true,
        ..options.clone()
    };
    let report = redrive_launched(record, &mut source, &options, &|_| {
        Ok(Launcher::Script {
            program: script.clone(),
            args: args.clone(),
            env: env.clone(),
        })
    })?;
    Ok((report, source.reconstruction_error))
}
