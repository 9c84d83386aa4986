//! The staggered fixed-point loop of one coupled run (DESIGN §3).
//!
//! Per time step t_n -> t_n + dt, with y = (u_s, T_s) the solid's interface
//! state on solid nodes:
//!
//! ```text
//! y^0 = solid state at t_n
//! loop l = 0, 1, ...
//!   geometry: rebuild B if the solid moved more than geometry_tolerance
//!   fluid:    ũ = P u_s, T̃ = P T_s, weights; solve the step from t_n  -> u_f, T_f
//!   forces:   f = rho_f (u_f - ũ)/eps, q = rho_f c_f (T_f - T̃)/eps on fluid dofs
//!   solid:    F = Bᵀ f, Q = Bᵀ q; solve the step from t_n           -> G(y^l)
//!   residual: r = G(y^l) - y^l per field; converged -> commit both
//!   y^{l+1} = acceleration(y^l, G(y^l))
//! ```
//!
//! The fluid goes first so that the accelerated iterate is the solid's state.
//! The loop talks to participants through [`Peer`], so it runs the same over
//! zenoh and, in tests, in-process.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use tfsi_protocol::{AdvanceRequest, AdvanceResponse, FieldData, ParticipantHandle, ProtocolError};

use crate::acceleration::{scale_floor, AccelerationConfig, Accelerator};
use crate::record::{FieldResidual, IterationRecord, Recorder, StepRecord, StepsCsv};
use crate::transfer::heat_load::{HeatDistribution, HeatLoad};
use crate::transfer::{Transfer, TransferError};

/// A participant as the loop sees it.
pub trait Peer {
    fn name(&self) -> &str;
    fn advance(&mut self, req: &AdvanceRequest) -> Result<AdvanceResponse, ProtocolError>;
    /// Accept the step; returns the seconds the participant spent on it
    /// (its output), 0 if it does not say.
    fn commit(&mut self, step: u64, t: f64) -> Result<f64, ProtocolError>;
}

/// A participant reached over zenoh, with the run's request timeout.
pub struct RemotePeer {
    pub handle: ParticipantHandle,
    pub timeout: Duration,
    /// Added to the timeout of the first advance only: a participant that
    /// registered early finishes its set-up before answering it.
    pub setup_timeout: Duration,
}

impl Peer for RemotePeer {
    fn name(&self) -> &str {
        self.handle.name()
    }
    fn advance(&mut self, req: &AdvanceRequest) -> Result<AdvanceResponse, ProtocolError> {
        let timeout = self.timeout + std::mem::take(&mut self.setup_timeout);
        self.handle.advance(req, timeout)
    }
    fn commit(&mut self, step: u64, t: f64) -> Result<f64, ProtocolError> {
        self.handle.commit_timed(step, t, self.timeout)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum CouplingError {
    #[error(transparent)]
    Protocol(#[from] ProtocolError),
    #[error("transfer: {0}")]
    Transfer(#[from] TransferError),
    #[error("record: {0}")]
    Record(#[from] crate::record::RecordError),
    #[error("participant `{participant}` returned a non-finite `{field}` at step {step}, iteration {iteration} (t = {time:.6e} s): the solve diverged; see its log")]
    NonFinite {
        participant: String,
        field: String,
        step: u64,
        iteration: u32,
        time: f64,
    },
}

/// What the loop needs to know about the physics and the numbers.
#[derive(Debug, Clone)]
pub struct CouplingSettings {
    pub dim: usize,
    /// s
    pub dt: f64,
    pub n_steps: usize,
    pub max_iterations: usize,
    pub tolerance: f64,
    pub absolute_tolerance: f64,
    pub acceleration: AccelerationConfig,
    /// eps (s)
    pub penalty_relaxation_time: f64,
    /// rho_f (kg/m^3)
    pub fluid_density: f64,
    /// c_f (J/(kg K))
    pub fluid_specific_heat: f64,
    /// How the penalty heat is spread over the solid nodes.
    pub heat_distribution: HeatDistribution,
}

/// The solid state the loop iterates on.
#[derive(Debug, Clone, PartialEq)]
pub struct SolidState {
    pub velocity: Vec<f64>,
    pub temperature: Vec<f64>,
    pub displacement: Vec<f64>,
}

/// Per-step progress for a progress bar or a log.
#[derive(Debug, Clone)]
pub struct Progress {
    pub step: u64,
    pub n_steps: usize,
    pub time: f64,
    pub iterations: usize,
    pub converged: bool,
    pub residual: f64,
}

/// What a finished run did.
#[derive(Debug, Clone, Default)]
pub struct RunSummary {
    pub steps: usize,
    pub iterations: usize,
    pub unconverged_steps: usize,
    /// Wall seconds the participants spent in their own solves (their
    /// reported advance time), and in the whole loop.
    pub participant_seconds: f64,
    pub loop_seconds: f64,
    /// Wall seconds of the commits (participants write output there).
    pub commit_seconds: f64,
    /// Of those, the seconds the participants say they spent (their output).
    pub participant_output_seconds: f64,
    pub last: Option<StepRecord>,
}

pub struct Coupling<'a> {
    pub settings: CouplingSettings,
    pub transfer: Transfer,
    pub fluid: &'a mut dyn Peer,
    pub solid: &'a mut dyn Peer,
    pub recorder: Option<&'a mut Recorder>,
    pub csv: Option<&'a mut StepsCsv>,
}

fn field<'f>(
    outputs: &'f [FieldData],
    participant: &str,
    name: &str,
    dofs: usize,
    components: usize,
) -> Result<&'f [f64], ProtocolError> {
    tfsi_protocol::expect_field(outputs, participant, name, dofs, components)
        .map(|f| f.values.as_slice())
}

fn check_finite(
    fields: &[(&str, &[f64])],
    participant: &str,
    step: u64,
    iteration: u32,
    time: f64,
) -> Result<(), CouplingError> {
    for (name, values) in fields {
        if values.iter().any(|v| !v.is_finite()) {
            return Err(CouplingError::NonFinite {
                participant: participant.to_string(),
                field: name.to_string(),
                step,
                iteration,
                time,
            });
        }
    }
    Ok(())
}

/// The deferred set-up a participant reports with its first advance, and how
/// long the request waited for it, as `<who>_setup` and `<who>_setup_wait`.
fn setup_timings(timings: &mut BTreeMap<String, f64>, who: &str, out: &AdvanceResponse) {
    if out.timings.setup_seconds > 0.0 {
        timings.insert(format!("{who}_setup"), out.timings.setup_seconds);
    }
    if out.timings.waited_seconds > 0.0 {
        timings.insert(format!("{who}_setup_wait"), out.timings.waited_seconds);
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

impl Coupling<'_> {
    /// Run all steps from `initial` (the solid state at t = 0).
    pub fn run(
        &mut self,
        initial: SolidState,
        mut progress: impl FnMut(&Progress),
    ) -> Result<RunSummary, CouplingError> {
        let started = Instant::now();
        let s = self.settings.clone();
        let dim = s.dim;
        let n_solid = initial.temperature.len();
        let n_fluid = self.transfer.n_fluid_dofs();
        let fluid_name = self.fluid.name().to_string();
        let solid_name = self.solid.name().to_string();
        let fields = vec![0..dim * n_solid, dim * n_solid..(dim + 1) * n_solid];
        let mut accelerator = Accelerator::new(s.acceleration.clone(), fields)
            .with_scale_floor(scale_floor(s.tolerance, s.absolute_tolerance));
        let mut state = initial;
        let mut summary = RunSummary::default();
        let rho = s.fluid_density;
        let rho_c = s.fluid_density * s.fluid_specific_heat;
        let eps = s.penalty_relaxation_time;
        let mut heat_load = HeatLoad::new(s.heat_distribution);

        for n in 0..s.n_steps {
            let step = n as u64 + 1;
            let t = n as f64 * s.dt;
            accelerator.start_step();
            heat_load.start_step();
            let mut y: Vec<f64> = [state.velocity.as_slice(), &state.temperature].concat();
            let mut displacement = state.displacement.clone();
            let mut step_timings: BTreeMap<String, f64> = BTreeMap::new();
            let mut accepted: Option<(StepRecord, SolidState)> = None;
            for l in 0..s.max_iterations {
                let iteration = l as u32;
                let mut timings: BTreeMap<String, f64> = BTreeMap::new();
                let mut clock = Instant::now();
                let mut lap = |name: &str, timings: &mut BTreeMap<String, f64>| {
                    let e = clock.elapsed().as_secs_f64();
                    *timings.entry(name.to_string()).or_default() += e;
                    clock = Instant::now();
                };

                // Geometry and targets on the fluid dofs.
                self.transfer.update(&displacement)?;
                let (u_s, t_s) = y.split_at(dim * n_solid);
                // Independent projections (each a triangular solve on the
                // overlap mass when consistent): side by side.
                let (u_target, t_target) = rayon::join(
                    || self.transfer.forward(u_s, dim),
                    || self.transfer.forward(t_s, 1),
                );
                let (u_target, t_target) = (u_target?, t_target?);
                let weight = self.transfer.penalty_weight().to_vec();
                let chi = self.transfer.chi().to_vec();
                lap("transfer", &mut timings);

                let fluid_req = AdvanceRequest {
                    step,
                    iteration,
                    t,
                    dt: s.dt,
                    inputs: vec![
                        FieldData::new("penalty_weight", 1, weight.clone()),
                        FieldData::new("solid_velocity", dim, u_target.clone()),
                        FieldData::new("solid_temperature", 1, t_target.clone()),
                        FieldData::new("solid_fraction", 1, chi.clone()),
                    ],
                };
                let fluid_out = self.fluid.advance(&fluid_req)?;
                lap("fluid", &mut timings);
                // The participant's own solve inside that round trip: the
                // rest is the exchange (coupling overhead), but for the wait
                // for its deferred set-up.
                timings.insert("fluid_advance".into(), fluid_out.timings.advance_seconds);
                setup_timings(&mut timings, "fluid", &fluid_out);
                summary.participant_seconds += fluid_out.timings.advance_seconds;
                let u_f = field(&fluid_out.outputs, &fluid_name, "velocity", n_fluid, dim)?;
                let t_f = field(&fluid_out.outputs, &fluid_name, "temperature", n_fluid, 1)?;
                check_finite(
                    &[("velocity", u_f), ("temperature", t_f)],
                    &fluid_name,
                    step,
                    iteration,
                    t + s.dt,
                )?;

                // Penalty densities where the solid is, then conservative loads.
                // A backend that reports the densities it applied (the
                // built-in fluid: zero at its prescribed dofs) is taken at its
                // word; otherwise they follow from the returned fields.
                let reported = |name: &str, c: usize| {
                    fluid_out
                        .outputs
                        .iter()
                        .any(|f| f.name == name)
                        .then(|| field(&fluid_out.outputs, &fluid_name, name, n_fluid, c))
                        .transpose()
                };
                let f = match reported("penalty_force_density", dim)? {
                    Some(v) => v.to_vec(),
                    None => {
                        let mut f = vec![0.0; dim * n_fluid];
                        for i in (0..n_fluid).filter(|&i| weight[i] > 0.0) {
                            for c in 0..dim {
                                f[i * dim + c] =
                                    rho * (u_f[i * dim + c] - u_target[i * dim + c]) / eps;
                            }
                        }
                        f
                    }
                };
                let q = match reported("penalty_heat_density", 1)? {
                    Some(v) => v.to_vec(),
                    None => (0..n_fluid)
                        .map(|i| {
                            if weight[i] > 0.0 {
                                rho_c * (t_f[i] - t_target[i]) / eps
                            } else {
                                0.0
                            }
                        })
                        .collect(),
                };
                check_finite(
                    &[("penalty_force_density", &f), ("penalty_heat_density", &q)],
                    &fluid_name,
                    step,
                    iteration,
                    t + s.dt,
                )?;
                let force = self.transfer.backward(&f, dim)?;
                // The limited distributions weigh by the solid temperatures
                // the fluid was driven with and those it returned.
                let heat = heat_load.load(self.transfer.matrix(), &q, t_f, t_s)?;
                lap("transfer", &mut timings);

                let solid_req = AdvanceRequest {
                    step,
                    iteration,
                    t,
                    dt: s.dt,
                    inputs: vec![
                        FieldData::new("force", dim, force.clone()),
                        FieldData::new("heat_rate", 1, heat.clone()),
                    ],
                };
                let solid_out = self.solid.advance(&solid_req)?;
                lap("solid", &mut timings);
                timings.insert("solid_advance".into(), solid_out.timings.advance_seconds);
                setup_timings(&mut timings, "solid", &solid_out);
                summary.participant_seconds += solid_out.timings.advance_seconds;
                let u_new = field(&solid_out.outputs, &solid_name, "velocity", n_solid, dim)?;
                let t_new = field(&solid_out.outputs, &solid_name, "temperature", n_solid, 1)?;
                let d_new = field(
                    &solid_out.outputs,
                    &solid_name,
                    "displacement",
                    n_solid,
                    dim,
                )?;
                check_finite(
                    &[
                        ("velocity", u_new),
                        ("temperature", t_new),
                        ("displacement", d_new),
                    ],
                    &solid_name,
                    step,
                    iteration,
                    t + s.dt,
                )?;
                let g: Vec<f64> = [u_new, t_new].concat();

                // Residuals per field.
                let residuals: Vec<FieldResidual> = [
                    ("velocity", 0..dim * n_solid),
                    ("temperature", dim * n_solid..(dim + 1) * n_solid),
                ]
                .into_iter()
                .map(|(name, range)| {
                    let r: Vec<f64> = range.clone().map(|i| g[i] - y[i]).collect();
                    let (rn, gn) = (norm(&r), norm(&g[range.clone()]));
                    FieldResidual {
                        field: name.to_string(),
                        absolute: rn / (range.len().max(1) as f64).sqrt(),
                        relative: if rn == 0.0 { 0.0 } else { rn / gn },
                    }
                })
                .collect();
                let converged = residuals.iter().all(|r| {
                    r.relative < s.tolerance
                        || (s.absolute_tolerance > 0.0 && r.absolute < s.absolute_tolerance)
                });
                let last = converged || l + 1 == s.max_iterations;

                if let Some(rec) = self.recorder.as_deref_mut() {
                    rec.fields(
                        &fluid_name,
                        step,
                        l as u64,
                        t + s.dt,
                        &[
                            ("penalty_weight", 1, weight.as_slice()),
                            ("solid_velocity", dim, u_target.as_slice()),
                            ("solid_temperature", 1, t_target.as_slice()),
                            // For output only, but an input: re-driving needs it.
                            ("solid_fraction", 1, chi.as_slice()),
                            ("velocity", dim, u_f),
                            ("temperature", 1, t_f),
                        ],
                    )?;
                    rec.fields(
                        &solid_name,
                        step,
                        l as u64,
                        t + s.dt,
                        &[
                            ("force", dim, force.as_slice()),
                            ("heat_rate", 1, heat.as_slice()),
                            ("velocity", dim, u_new),
                            ("temperature", 1, t_new),
                            ("displacement", dim, d_new),
                        ],
                    )?;
                }
                // Accelerate unless the step ends here. The displacement that
                // places the next iteration's geometry is the accelerated
                // iterate's (secondary data), not this sweep's raw output: in a
                // stiff step's first iterations that can lie far beyond it
                // (asperities on OpenFOAM: 3 cm against 0.4 mm, an inverted
                // rock cell).
                if !last {
                    (y, displacement) =
                        accelerator.next_with_secondary(&y, &g, &displacement, d_new);
                } else {
                    y = g.clone();
                    displacement = d_new.to_vec();
                }
                lap("acceleration", &mut timings);
                if let Some(rec) = self.recorder.as_deref_mut() {
                    rec.iteration(&IterationRecord {
                        step,
                        iteration: l as u64,
                        time: t + s.dt,
                        residuals: residuals.clone(),
                        relaxation: if last { 1.0 } else { accelerator.relaxation() },
                        timings: timings.clone(),
                        converged,
                    })?;
                }
                for (k, v) in &timings {
                    *step_timings.entry(k.clone()).or_default() += v;
                }
                summary.iterations += 1;
                if last {
                    let total_force: Vec<f64> = (0..dim)
                        .map(|c| force.iter().skip(c).step_by(dim).sum())
                        .collect();
                    accepted = Some((
                        StepRecord {
                            step,
                            time: t + s.dt,
                            iterations: l as u64 + 1,
                            converged,
                            residuals,
                            solid_force: total_force,
                            solid_heat: heat.iter().sum(),
                            timings: step_timings.clone(),
                        },
                        SolidState {
                            velocity: u_new.to_vec(),
                            temperature: t_new.to_vec(),
                            displacement: d_new.to_vec(),
                        },
                    ));
                    break;
                }
            }
            let (mut record, new_state) = accepted.expect("max_iterations >= 1");
            let commit_started = Instant::now();
            let fluid_commit = self.fluid.commit(step, t + s.dt)?;
            let solid_commit = self.solid.commit(step, t + s.dt)?;
            // Participants write their output at commit: "commit" is the
            // round trips, the rest what they say they spent.
            record
                .timings
                .insert("commit".into(), commit_started.elapsed().as_secs_f64());
            record.timings.insert("fluid_commit".into(), fluid_commit);
            record.timings.insert("solid_commit".into(), solid_commit);
            summary.commit_seconds += commit_started.elapsed().as_secs_f64();
            summary.participant_output_seconds += fluid_commit + solid_commit;
            if !record.converged {
                summary.unconverged_steps += 1;
                tracing::warn!(
                    "step {step}: not converged in {} iterations (residuals {})",
                    record.iterations,
                    record
                        .residuals
                        .iter()
                        .map(|r| format!("{} {:.2e}", r.field, r.relative))
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            }
            if let Some(rec) = self.recorder.as_deref_mut() {
                rec.step(&record)?;
            }
            if let Some(csv) = self.csv.as_deref_mut() {
                csv.append(&record)?;
            }
            progress(&Progress {
                step,
                n_steps: s.n_steps,
                time: record.time,
                iterations: record.iterations as usize,
                converged: record.converged,
                residual: record
                    .residuals
                    .iter()
                    .map(|r| r.relative)
                    .fold(0.0, f64::max),
            });
            state = new_state;
            summary.steps += 1;
            summary.last = Some(record);
        }
        summary.loop_seconds = started.elapsed().as_secs_f64();
        Ok(summary)
    }
}
