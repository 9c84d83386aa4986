//! The staggered fixed-point loop of one coupled run (docs/theory.md §6).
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
//! A step that does not converge in `max_iterations` ends the run, is
//! accepted, or is solved again with a smaller dt (`[coupling]
//! on_unconverged`, [`schedule`]); [`convergence`] says when a step is
//! converged and, when it is not, why. The loop talks to participants
//! through [`Peer`], so it runs the same over zenoh and, in tests,
//! in-process.

mod convergence;
mod schedule;

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use tfsi_protocol::{AdvanceRequest, AdvanceResponse, FieldData, ParticipantHandle, ProtocolError};

use crate::acceleration::{scale_floor, AccelerationConfig, Accelerator};
use crate::record::{
    FieldResidual, IterationRecord, Recorder, StepHeat, StepRecord, StepsCsv, TemperatureRange,
};
use crate::transfer::heat_load::{HeatDistribution, HeatLoad};
use crate::transfer::{Transfer, TransferError};
use tfsi_protocol::diagnostics::{
    bounds_from_fields, CUT_COVERED, CUT_OVERLAP, INTERFACE_HEAT_FLUX, INTERFACE_POINTS,
    INTERFACE_TEMPERATURE, REFERENCE_TEMPERATURE,
};
use tfsi_protocol::HeatBalance;

pub use convergence::{Convergence, Field, History, Trend};
pub use schedule::{Schedule, StepSlot, UnconvergedPolicy};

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
    #[error("step {step} (t = {time:.6e} s): the {participant}'s temperature is {value:.6e} K at node {node}{at}, below absolute zero: the coupled solution is not physical (see the step's bounds in steps.csv and docs/coupling.md)")]
    NegativeTemperature {
        step: u64,
        time: f64,
        participant: String,
        value: f64,
        node: usize,
        at: String,
    },
    #[error("step {step} (t = {time:.6e} s, dt = {dt:.3e} s) did not converge in {iterations} iterations: {field} residual {relative:.2e} relative (tolerance {tolerance:.1e}); {trend}. {advice}")]
    Unconverged {
        step: u64,
        time: f64,
        dt: f64,
        iterations: usize,
        field: String,
        relative: f64,
        tolerance: f64,
        trend: String,
        advice: String,
    },
    #[error(
        "step {step} from t = {time:.6e} s: {cause}; dt is already `[run] min_dt` = {min_dt:.3e} s"
    )]
    AtMinDt {
        step: u64,
        time: f64,
        min_dt: f64,
        cause: Box<CouplingError>,
    },
    #[error("step {step} (t = {time:.6e} s, dt = {dt:.3e} s): {trend} in {iterations} iterations, and then {cause}. The divergence is the cause: reduce dt, or set `[coupling] on_unconverged = \"reduce_dt\"`")]
    Diverged {
        step: u64,
        time: f64,
        dt: f64,
        iterations: usize,
        trend: String,
        cause: Box<CouplingError>,
    },
}

impl CouplingError {
    /// Whether another attempt at the step with a smaller dt can succeed:
    /// the coupling's own failures and a participant's solve that failed
    /// (it answers and restores its checkpoint), not a lost, hung or
    /// misbehaving participant, nor the record.
    fn retryable(&self) -> bool {
        match self {
            CouplingError::Unconverged { .. }
            | CouplingError::Diverged { .. }
            | CouplingError::NonFinite { .. }
            | CouplingError::Transfer(_) => true,
            CouplingError::Protocol(e) => matches!(e, ProtocolError::Failed { .. }),
            CouplingError::Record(_)
            | CouplingError::AtMinDt { .. }
            | CouplingError::NegativeTemperature { .. } => false,
        }
    }
}

/// What the loop needs to know about the physics and the numbers.
#[derive(Debug, Clone)]
pub struct CouplingSettings {
    pub dim: usize,
    /// s, the nominal (largest) step
    pub dt: f64,
    /// s
    pub end_time: f64,
    /// s, the smallest step `reduce_dt` may take
    pub min_dt: f64,
    pub on_unconverged: UnconvergedPolicy,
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
    /// Whether heat crosses through the solid's wetted boundary (the
    /// fluid's `[overlap] heat_exchange = "interface"`) rather than by the
    /// volume penalty.
    pub interface_heat: bool,
    /// K the fluid's heat balance counts advected heat from
    /// (tfsi_protocol::diagnostics::REFERENCE_TEMPERATURE): the solid's
    /// initial mean temperature.
    pub reference_temperature: f64,
    /// K a temperature may lie outside the data's bounds before the step is
    /// flagged `out_of_bounds`; None: a thousandth of the data's span (at
    /// least 1 mK).
    pub temperature_bounds_tolerance: Option<f64>,
}

impl CouplingSettings {
    /// Steps at the nominal dt, for a progress bar.
    pub fn nominal_steps(&self) -> usize {
        Schedule::new(self.end_time, self.dt, self.min_dt).nominal_steps()
    }

    fn convergence(&self) -> Convergence {
        Convergence {
            tolerance: self.tolerance,
            absolute_tolerance: self.absolute_tolerance,
        }
    }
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
    pub dt: f64,
    pub iterations: usize,
    pub converged: bool,
    pub residual: f64,
}

/// What a finished run did.
#[derive(Debug, Clone, Default)]
pub struct RunSummary {
    pub steps: usize,
    /// Coupling iterations, those of abandoned attempts included.
    pub iterations: usize,
    /// Steps accepted without meeting the tolerance (`on_unconverged =
    /// "accept"`).
    pub unconverged_steps: usize,
    /// Steps converged whose contraction rate says the error may exceed
    /// the residual (flag `uncertain`).
    pub uncertain_steps: usize,
    /// Attempts abandoned for a smaller dt (`on_unconverged = "reduce_dt"`).
    pub retried_attempts: usize,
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
    /// Node positions of the fluid's and the solid's fields, for messages
    /// that name a place (empty: nodes are named by index only).
    pub positions: Positions,
}

/// Node positions of both participants' fields.
#[derive(Debug, Clone, Default)]
pub struct Positions {
    pub fluid: Vec<[f64; 3]>,
    pub solid: Vec<[f64; 3]>,
}

impl Positions {
    fn describe(points: &[[f64; 3]], node: usize, dim: usize) -> String {
        points
            .get(node)
            .map(|p| {
                let c: Vec<String> = p[..dim].iter().map(|x| format!("{x:.6e}")).collect();
                format!(" ({})", c.join(", "))
            })
            .unwrap_or_default()
    }
}

/// The lowest and highest values of a field, with their nodes.
#[derive(Debug, Clone, Copy)]
struct Extremes {
    min: (f64, usize),
    max: (f64, usize),
}

impl Extremes {
    fn of(values: &[f64]) -> Option<Extremes> {
        Self::of_where(values, |_| true)
    }

    /// Over the values whose index passes `keep`.
    fn of_where(values: &[f64], keep: impl Fn(usize) -> bool) -> Option<Extremes> {
        let mut it = values.iter().copied().enumerate().filter(|(i, _)| keep(*i));
        let (i0, v0) = it.next()?;
        let mut e = Extremes {
            min: (v0, i0),
            max: (v0, i0),
        };
        for (i, v) in it {
            if v < e.min.0 {
                e.min = (v, i);
            }
            if v > e.max.0 {
                e.max = (v, i);
            }
        }
        Some(e)
    }
}

/// What the participants said of heat and temperature in a sweep.
#[derive(Debug, Clone, Default)]
struct Diagnostics {
    fluid_heat: Option<HeatBalance>,
    solid_heat: Option<HeatBalance>,
    /// The union of the participants' data bounds.
    data: Option<(f64, f64)>,
    fluid_temperature: Option<Extremes>,
    solid_temperature: Option<Extremes>,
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

/// One participant's advance, timed: the round trip as `<who>`, the
/// participant's own solve inside it as `<who>_advance` (the rest is the
/// exchange, the coupling's overhead, but for the wait for its deferred
/// set-up, `<who>_setup_wait`).
fn timed_advance(
    peer: &mut dyn Peer,
    req: &AdvanceRequest,
    who: &str,
    laps: &mut Laps,
    summary: &mut RunSummary,
) -> Result<AdvanceResponse, CouplingError> {
    let out = peer.advance(req)?;
    laps.lap(who);
    laps.timings
        .insert(format!("{who}_advance"), out.timings.advance_seconds);
    setup_timings(&mut laps.timings, who, &out);
    summary.participant_seconds += out.timings.advance_seconds;
    Ok(out)
}

/// Accumulates wall time per phase of one iteration.
struct Laps {
    clock: Instant,
    timings: BTreeMap<String, f64>,
}

impl Laps {
    fn new() -> Self {
        Laps {
            clock: Instant::now(),
            timings: BTreeMap::new(),
        }
    }
    fn lap(&mut self, name: &str) {
        *self.timings.entry(name.to_string()).or_default() += self.clock.elapsed().as_secs_f64();
        self.clock = Instant::now();
    }
}

/// One sweep's results: the solid's new interface state G(y) and what the
/// record and the step's totals need.
struct Sweep {
    /// G(y): [velocity, temperature] on solid nodes.
    g: Vec<f64>,
    displacement: Vec<f64>,
    /// Largest fluid speed (m/s): the velocity's physical scale.
    fluid_speed: f64,
    force: Vec<f64>,
    heat: Vec<f64>,
    diagnostics: Diagnostics,
    timings: BTreeMap<String, f64>,
}

/// A step's last attempt: converged or not.
struct Attempt {
    record: StepRecord,
    state: SolidState,
    history: History,
    diagnostics: Diagnostics,
}

/// Where a step's iterations are: its slot and how many were recorded in
/// earlier attempts (a retry's iterations continue the numbering, so each
/// (step, iteration) of the record is unique).
#[derive(Clone, Copy)]
struct Position {
    slot: StepSlot,
    first_iteration: usize,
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
        let n_solid = initial.temperature.len();
        let mut accelerator = Accelerator::new(
            s.acceleration.clone(),
            vec![0..s.dim * n_solid, s.dim * n_solid..(s.dim + 1) * n_solid],
        )
        .with_scale_floor(scale_floor(s.tolerance, s.absolute_tolerance));
        let mut heat_load = HeatLoad::new(s.heat_distribution);
        let mut schedule = Schedule::new(s.end_time, s.dt, s.min_dt);
        let mut summary = RunSummary::default();
        let mut state = initial;
        // Iterations already recorded for the step being attempted (a retry's
        // numbering continues after the abandoned attempts', so each (step,
        // iteration) of the record is unique), and the run's count before it.
        let mut first_iteration = 0;
        let mut iterations_before_step = 0;
        // Whether the fluid holds the cut cells of the transfer's current
        // configuration (interface heat exchange).
        let mut cut_current = false;
        while let Some(slot) = schedule.next() {
            if first_iteration == 0 {
                accelerator.start_step();
                iterations_before_step = summary.iterations;
            } else {
                accelerator.restart_step();
            }
            heat_load.start_step();
            let position = Position {
                slot,
                first_iteration,
            };
            let attempt = self.attempt(
                position,
                &state,
                &mut accelerator,
                &mut heat_load,
                &mut cut_current,
                &mut summary,
            );
            let error = match attempt {
                Ok(a) if a.record.converged || s.on_unconverged == UnconvergedPolicy::Accept => {
                    let converged = a.record.converged;
                    if !converged {
                        summary.unconverged_steps += 1;
                        self.log_unconverged(&a);
                    } else if a.record.flags.iter().any(|f| f == "uncertain") {
                        summary.uncertain_steps += 1;
                    }
                    self.refuse_negative_temperature(slot, &a.diagnostics)?;
                    self.commit(slot, a.record, first_iteration > 0, &mut summary)?;
                    schedule.commit(slot, converged);
                    state = a.state;
                    first_iteration = 0;
                    self.report(&summary, &schedule, &mut progress);
                    continue;
                }
                Ok(a) => self.unconverged_error(&a, slot),
                Err(e) => e,
            };
            if s.on_unconverged != UnconvergedPolicy::ReduceDt || !error.retryable() {
                return Err(error);
            }
            let Some(dt) = schedule.reduce(slot) else {
                return Err(CouplingError::AtMinDt {
                    step: slot.step,
                    time: slot.t,
                    min_dt: schedule.min_dt(),
                    cause: Box::new(error),
                });
            };
            tracing::warn!("{error}; solving the step again with dt = {dt:.3e} s");
            summary.retried_attempts += 1;
            first_iteration = summary.iterations - iterations_before_step;
        }
        summary.loop_seconds = started.elapsed().as_secs_f64();
        Ok(summary)
    }

    /// Iterate one step to convergence or `max_iterations`.
    fn attempt(
        &mut self,
        at: Position,
        state: &SolidState,
        accelerator: &mut Accelerator,
        heat_load: &mut HeatLoad,
        cut_current: &mut bool,
        summary: &mut RunSummary,
    ) -> Result<Attempt, CouplingError> {
        let s = self.settings.clone();
        let convergence = s.convergence();
        let n_solid = state.temperature.len();
        let mut y: Vec<f64> = [state.velocity.as_slice(), &state.temperature].concat();
        let mut displacement = state.displacement.clone();
        let mut step_timings: BTreeMap<String, f64> = BTreeMap::new();
        let mut history = History::default();
        for l in 0..s.max_iterations {
            let iteration = (at.first_iteration + l) as u32;
            let sweep = match self.sweep(
                at.slot,
                iteration,
                &y,
                &displacement,
                heat_load,
                cut_current,
                summary,
            ) {
                Ok(sweep) => sweep,
                // A participant or the geometry failing in a step whose
                // residual was running away is the divergence's doing.
                Err(cause) if history.diverging() => {
                    return Err(CouplingError::Diverged {
                        step: at.slot.step,
                        time: at.slot.t_end,
                        dt: at.slot.dt,
                        iterations: l,
                        trend: history
                            .trend()
                            .map(|t| t.to_string())
                            .unwrap_or_else(|| "the coupling diverged".into()),
                        cause: Box::new(cause),
                    })
                }
                Err(e) => return Err(e),
            };
            let mut timings = sweep.timings;
            let mut laps = Laps::new();
            let fields = [
                Field {
                    name: "velocity",
                    range: 0..s.dim * n_solid,
                    physical_scale: sweep.fluid_speed,
                },
                Field {
                    name: "temperature",
                    range: s.dim * n_solid..(s.dim + 1) * n_solid,
                    physical_scale: 0.0,
                },
            ];
            let g = sweep.g;
            let residuals = convergence.residuals(&y, &g, &fields);
            history.push(&convergence, &residuals);
            tracing::debug!(
                "step {} iteration {}: residuals {}",
                at.slot.step,
                iteration,
                residual_list(&residuals)
            );
            let converged = convergence.converged(&residuals);
            let last = converged || l + 1 == s.max_iterations;

            if l == 0 {
                // The velocity's scale in the fit is the one it is judged by.
                accelerator.set_scale_floors(&[sweep.fluid_speed, 0.0]);
            }
            // Accelerate unless the step ends here. The displacement that
            // places the next iteration's geometry is the accelerated
            // iterate's (secondary data), not this sweep's raw output: in a
            // stiff step's first iterations that can lie far beyond it
            // (asperities on OpenFOAM: 3 cm against 0.4 mm, an inverted
            // rock cell).
            if !last {
                (y, displacement) =
                    accelerator.next_with_secondary(&y, &g, &displacement, &sweep.displacement);
                if let Some(reset) = accelerator.take_reset() {
                    tracing::warn!("step {} iteration {}: {reset}", at.slot.step, iteration + 1);
                }
            } else {
                y.clone_from(&g);
                displacement.clone_from(&sweep.displacement);
            }
            laps.lap("acceleration");
            timings.extend(laps.timings);
            if let Some(rec) = self.recorder.as_deref_mut() {
                rec.iteration(&IterationRecord {
                    step: at.slot.step,
                    iteration: iteration as u64,
                    time: at.slot.t_end,
                    residuals: residuals.clone(),
                    relaxation: if last { 1.0 } else { accelerator.relaxation() },
                    timings: timings.clone(),
                    converged,
                    dt: at.slot.dt,
                })?;
            }
            for (k, v) in &timings {
                *step_timings.entry(k.clone()).or_default() += v;
            }
            summary.iterations += 1;
            if last {
                let total_force: Vec<f64> = (0..s.dim)
                    .map(|c| sweep.force.iter().skip(c).step_by(s.dim).sum())
                    .collect();
                let mut flags = Vec::new();
                if !converged {
                    flags.push("unconverged".to_string());
                } else if history.error_may_exceed_tolerance() {
                    flags.push("uncertain".to_string());
                }
                let d = &sweep.diagnostics;
                let temperature = self.temperature_range(at.slot, d, &mut flags);
                let heat = step_heat(d, at.slot.dt);
                tracing::debug!(
                    "step {} heat balance (W): fluid {:?}, solid {:?}",
                    at.slot.step,
                    d.fluid_heat,
                    d.solid_heat
                );
                let record = StepRecord {
                    step: at.slot.step,
                    time: at.slot.t_end,
                    iterations: l as u64 + 1,
                    converged,
                    residuals,
                    solid_force: total_force,
                    solid_heat: sweep.heat.iter().sum(),
                    timings: step_timings,
                    dt: at.slot.dt,
                    contraction: history.rate().unwrap_or(f64::NAN),
                    flags,
                    heat,
                    temperature,
                };
                let (u, t) = g.split_at(s.dim * n_solid);
                return Ok(Attempt {
                    record,
                    state: SolidState {
                        velocity: u.to_vec(),
                        temperature: t.to_vec(),
                        displacement: sweep.displacement,
                    },
                    history,
                    diagnostics: sweep.diagnostics,
                });
            }
        }
        unreachable!("max_iterations >= 1 ends the loop at its last iteration")
    }

    /// One sweep from iterate `y` placed by `displacement`: transfer, fluid,
    /// loads, solid.
    fn sweep(
        &mut self,
        slot: StepSlot,
        iteration: u32,
        y: &[f64],
        displacement: &[f64],
        heat_load: &mut HeatLoad,
        cut_current: &mut bool,
        summary: &mut RunSummary,
    ) -> Result<Sweep, CouplingError> {
        let s = &self.settings;
        let dim = s.dim;
        let n_solid = y.len() / (dim + 1);
        let n_fluid = self.transfer.n_fluid_dofs();
        let step = slot.step;
        let t_end = slot.t_end;
        let fluid_name = self.fluid.name().to_string();
        let solid_name = self.solid.name().to_string();
        let rho = s.fluid_density;
        let rho_c = s.fluid_density * s.fluid_specific_heat;
        let eps = s.penalty_relaxation_time;
        let mut laps = Laps::new();

        // Geometry and targets on the fluid dofs.
        if self.transfer.update(displacement)? {
            *cut_current = false;
        }
        let (u_s, t_s) = y.split_at(dim * n_solid);
        // Independent projections (each a triangular solve on the overlap
        // mass when consistent): side by side.
        let (u_target, t_target) = rayon::join(
            || self.transfer.forward(u_s, dim),
            || self.transfer.forward(t_s, 1),
        );
        let (u_target, t_target) = (u_target?, t_target?);
        let weight = self.transfer.penalty_weight().to_vec();
        let chi = self.transfer.chi().to_vec();
        laps.lap("transfer");

        let mut inputs = vec![
            FieldData::new("penalty_weight", 1, weight.clone()),
            FieldData::new("solid_velocity", dim, u_target.clone()),
            FieldData::new("solid_temperature", 1, t_target.clone()),
            FieldData::new("solid_fraction", 1, chi.clone()),
            FieldData::new(REFERENCE_TEMPERATURE, 1, vec![s.reference_temperature]),
        ];
        if s.interface_heat {
            if !*cut_current {
                inputs.extend(cut_fields(&self.transfer)?);
                *cut_current = true;
            }
            inputs.push(FieldData::new(
                INTERFACE_TEMPERATURE,
                1,
                self.transfer.interface_forward(t_s)?,
            ));
        }
        let fluid_req = AdvanceRequest {
            step,
            iteration,
            t: slot.t,
            dt: slot.dt,
            inputs,
        };
        let fluid_out = timed_advance(self.fluid, &fluid_req, "fluid", &mut laps, summary)?;
        let u_f = field(&fluid_out.outputs, &fluid_name, "velocity", n_fluid, dim)?;
        let t_f = field(&fluid_out.outputs, &fluid_name, "temperature", n_fluid, 1)?;
        check_finite(
            &[("velocity", u_f), ("temperature", t_f)],
            &fluid_name,
            step,
            iteration,
            t_end,
        )?;
        let fluid_speed = u_f
            .chunks_exact(dim)
            .map(|u| u.iter().map(|c| c * c).sum::<f64>().sqrt())
            .fold(0.0, f64::max);

        // Penalty densities where the solid is, then conservative loads. A
        // backend that reports the densities it applied (the built-in fluid:
        // zero at its prescribed dofs) is taken at its word; otherwise they
        // follow from the returned fields.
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
                        f[i * dim + c] = rho * (u_f[i * dim + c] - u_target[i * dim + c]) / eps;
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
            t_end,
        )?;
        let force = self.transfer.backward(&f, dim)?;
        let heat = if s.interface_heat {
            // The interface flux onto the solid's wetted boundary.
            let n_points = self.transfer.interface()?.len();
            let flux = field(
                &fluid_out.outputs,
                &fluid_name,
                INTERFACE_HEAT_FLUX,
                n_points,
                1,
            )?;
            check_finite(
                &[(INTERFACE_HEAT_FLUX, flux)],
                &fluid_name,
                step,
                iteration,
                t_end,
            )?;
            // And the volume penalty's, where the fluid still holds dofs
            // the solid (nearly) covers.
            let mut heat = self.transfer.interface_backward(flux)?;
            let held = heat_load.load(self.transfer.matrix(), &q, t_f, t_s)?;
            heat.iter_mut().zip(&held).for_each(|(h, v)| *h += v);
            heat
        } else {
            // The limited distributions weigh by the solid temperatures the
            // fluid was driven with and those it returned.
            heat_load.load(self.transfer.matrix(), &q, t_f, t_s)?
        };
        laps.lap("transfer");

        let solid_req = AdvanceRequest {
            step,
            iteration,
            t: slot.t,
            dt: slot.dt,
            inputs: vec![
                FieldData::new("force", dim, force.clone()),
                FieldData::new("heat_rate", 1, heat.clone()),
            ],
        };
        let solid_out = timed_advance(self.solid, &solid_req, "solid", &mut laps, summary)?;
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
            t_end,
        )?;

        if let Some(rec) = self.recorder.as_deref_mut() {
            rec.fields(
                &fluid_name,
                step,
                iteration as u64,
                t_end,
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
                iteration as u64,
                t_end,
                &[
                    ("force", dim, force.as_slice()),
                    ("heat_rate", 1, heat.as_slice()),
                    ("velocity", dim, u_new),
                    ("temperature", 1, t_new),
                    ("displacement", dim, d_new),
                ],
            )?;
        }
        let union = |a: Option<(f64, f64)>, b: Option<(f64, f64)>| match (a, b) {
            (Some(a), Some(b)) => Some((a.0.min(b.0), a.1.max(b.1))),
            (a, None) => a,
            (None, b) => b,
        };
        let diagnostics = Diagnostics {
            fluid_heat: HeatBalance::from_fields(&fluid_out.outputs),
            solid_heat: HeatBalance::from_fields(&solid_out.outputs),
            data: union(
                bounds_from_fields(&fluid_out.outputs),
                bounds_from_fields(&solid_out.outputs),
            ),
            // With the interface exchange the fluid's dofs mostly inside
            // the solid hold an extension of the water's field.
            fluid_temperature: if s.interface_heat {
                Extremes::of_where(t_f, |i| chi[i] < 0.5)
            } else {
                Extremes::of(t_f)
            },
            solid_temperature: Extremes::of(t_new),
        };
        Ok(Sweep {
            g: [u_new, t_new].concat(),
            displacement: d_new.to_vec(),
            fluid_speed,
            force,
            heat,
            diagnostics,
            timings: laps.timings,
        })
    }

    /// An accepted state below 0 K ends the run, naming the place.
    fn refuse_negative_temperature(
        &self,
        slot: StepSlot,
        d: &Diagnostics,
    ) -> Result<(), CouplingError> {
        let dim = self.settings.dim;
        for (participant, extremes, points) in [
            (
                self.fluid.name(),
                d.fluid_temperature,
                &self.positions.fluid,
            ),
            (
                self.solid.name(),
                d.solid_temperature,
                &self.positions.solid,
            ),
        ] {
            if let Some(Extremes {
                min: (value, node), ..
            }) = extremes
            {
                if value < 0.0 {
                    return Err(CouplingError::NegativeTemperature {
                        step: slot.step,
                        time: slot.t_end,
                        participant: participant.to_string(),
                        value,
                        node,
                        at: Positions::describe(points, node, dim),
                    });
                }
            }
        }
        Ok(())
    }

    /// The accepted temperatures' range against the data's bounds; a
    /// temperature beyond them by more than the tolerance flags the step
    /// and is logged with its place.
    fn temperature_range(
        &self,
        slot: StepSlot,
        d: &Diagnostics,
        flags: &mut Vec<String>,
    ) -> Option<TemperatureRange> {
        let both = [
            (
                self.fluid.name(),
                d.fluid_temperature,
                &self.positions.fluid,
            ),
            (
                self.solid.name(),
                d.solid_temperature,
                &self.positions.solid,
            ),
        ];
        let (fluid, solid) = (d.fluid_temperature?, d.solid_temperature?);
        let (data_min, data_max) = d.data.unwrap_or((f64::NAN, f64::NAN));
        if let Some((lo, hi)) = d.data {
            let tolerance = self
                .settings
                .temperature_bounds_tolerance
                .unwrap_or(1e-3 * (hi - lo).max(1.0));
            let mut outside = Vec::new();
            for (name, extremes, points) in both {
                let Some(e) = extremes else { continue };
                for ((value, node), bound, below) in [(e.min, lo, true), (e.max, hi, false)] {
                    let beyond = if below { bound - value } else { value - bound };
                    if beyond > tolerance {
                        outside.push(format!(
                            "{name} {value:.4} K at node {node}{} ({beyond:.3e} K {} the data's {bound})",
                            Positions::describe(points, node, self.settings.dim),
                            if below { "below" } else { "above" }
                        ));
                    }
                }
            }
            if !outside.is_empty() {
                flags.push("out_of_bounds".to_string());
                tracing::warn!(
                    "step {} (t = {:.6e} s): temperature outside the data's bounds [{lo}, {hi}] K by more than {tolerance:.1e} K: {}",
                    slot.step,
                    slot.t_end,
                    outside.join("; ")
                );
            }
        }
        Some(TemperatureRange {
            fluid_min: fluid.min.0,
            fluid_max: fluid.max.0,
            solid_min: solid.min.0,
            solid_max: solid.max.0,
            data_min,
            data_max,
        })
    }

    /// Commit an accepted step in both participants and record it.
    fn commit(
        &mut self,
        slot: StepSlot,
        mut record: StepRecord,
        retried: bool,
        summary: &mut RunSummary,
    ) -> Result<(), CouplingError> {
        if retried {
            record.flags.push("reduced_dt".into());
        }
        let t_end = slot.t_end;
        let commit_started = Instant::now();
        let fluid_commit = self.fluid.commit(slot.step, t_end)?;
        let solid_commit = self.solid.commit(slot.step, t_end)?;
        // Participants write their output at commit: "commit" is the round
        // trips, the rest what they say they spent.
        record
            .timings
            .insert("commit".into(), commit_started.elapsed().as_secs_f64());
        record.timings.insert("fluid_commit".into(), fluid_commit);
        record.timings.insert("solid_commit".into(), solid_commit);
        summary.commit_seconds += commit_started.elapsed().as_secs_f64();
        summary.participant_output_seconds += fluid_commit + solid_commit;
        if let Some(rec) = self.recorder.as_deref_mut() {
            rec.step(&record)?;
        }
        if let Some(csv) = self.csv.as_deref_mut() {
            csv.append(&record)?;
        }
        summary.steps += 1;
        summary.last = Some(record);
        Ok(())
    }

    fn report(
        &self,
        summary: &RunSummary,
        schedule: &Schedule,
        progress: &mut impl FnMut(&Progress),
    ) {
        let Some(record) = &summary.last else { return };
        progress(&Progress {
            step: record.step,
            n_steps: schedule.nominal_steps().max(record.step as usize),
            time: record.time,
            dt: record.dt,
            iterations: record.iterations as usize,
            converged: record.converged,
            residual: record
                .residuals
                .iter()
                .map(|r| r.relative)
                .fold(0.0, f64::max),
        });
    }

    fn log_unconverged(&self, a: &Attempt) {
        tracing::warn!(
            "step {}: not converged in {} iterations (residuals {}){}; accepted (on_unconverged = \"accept\")",
            a.record.step,
            a.record.iterations,
            residual_list(&a.record.residuals),
            a.history
                .trend()
                .map(|t| format!(": {t}"))
                .unwrap_or_default()
        );
    }

    fn unconverged_error(&self, a: &Attempt, slot: StepSlot) -> CouplingError {
        let convergence = self.settings.convergence();
        let (field, relative) = convergence
            .worst(&a.record.residuals)
            .map(|(r, _)| (r.field.clone(), r.relative))
            .unwrap_or_else(|| ("?".into(), f64::NAN));
        let trend = a.history.trend();
        let advice = match (&trend, self.settings.on_unconverged) {
            (_, UnconvergedPolicy::ReduceDt) => "Trying a smaller dt".into(),
            (Some(Trend::Slow { .. }), _) => {
                "Raise `[coupling] max_iterations`, or set `on_unconverged = \"reduce_dt\"` (or \"accept\")".into()
            }
            _ => "Reduce dt, or set `[coupling] on_unconverged = \"reduce_dt\"` (or \"accept\" to go on)".into(),
        };
        CouplingError::Unconverged {
            step: slot.step,
            time: slot.t_end,
            dt: slot.dt,
            iterations: a.record.iterations as usize,
            field,
            relative,
            tolerance: self.settings.tolerance,
            trend: trend
                .map(|t| t.to_string())
                .unwrap_or_else(|| "no trend from a single iteration".into()),
            advice,
        }
    }
}

/// The cut cells of the transfer's current configuration for a fluid with
/// the interface heat exchange (tfsi_protocol::diagnostics): each coupling
/// cell's coverage, points over the covered part of the partly covered ones,
/// and the wetted boundary's points with their normals.
fn cut_fields(transfer: &Transfer) -> Result<Vec<FieldData>, TransferError> {
    let overlap = transfer.overlap()?;
    let mut covered = vec![0.0; overlap.n_cells()];
    let mut points = Vec::new();
    for c in overlap.overlapped_cells() {
        if overlap.fully_covered()[c] {
            covered[c] = 2.0;
            continue;
        }
        covered[c] = 1.0;
        let (xs, ws) = overlap.cell(c);
        for (x, w) in xs.iter().zip(ws) {
            points.extend([c as f64, x[0], x[1], *w]);
        }
    }
    let interface = transfer.interface()?;
    let mut wetted = Vec::with_capacity(6 * interface.len());
    for k in 0..interface.len() {
        let (x, n) = (interface.points()[k], interface.normals()[k]);
        wetted.extend([
            interface.fluid_cells()[k] as f64,
            x[0],
            x[1],
            interface.weights()[k],
            n[0],
            n[1],
        ]);
    }
    Ok(vec![
        FieldData::new(CUT_COVERED, 1, covered),
        FieldData::new(CUT_OVERLAP, 4, points),
        FieldData::new(INTERFACE_POINTS, 6, wetted),
    ])
}

/// The step's heat over both participants (J, or J/m in 2D), if both
/// report their balance.
fn step_heat(d: &Diagnostics, dt: f64) -> Option<StepHeat> {
    let (f, s) = (d.fluid_heat?, d.solid_heat?);
    let magnitude: f64 = [f, s]
        .iter()
        .flat_map(|b| [b.stored, b.boundary, b.source, b.exchanged])
        .map(f64::abs)
        .sum();
    let imbalance = f.imbalance() + s.imbalance();
    Some(StepHeat {
        stored: dt * (f.stored + s.stored),
        boundary: dt * (f.boundary + s.boundary),
        source: dt * (f.source + s.source),
        exchange_mismatch: dt * (f.exchanged + s.exchanged),
        imbalance: dt * imbalance,
        relative: if magnitude > 0.0 {
            imbalance.abs() / magnitude
        } else {
            0.0
        },
    })
}

fn residual_list(residuals: &[FieldResidual]) -> String {
    residuals
        .iter()
        .map(|r| format!("{} {:.2e}", r.field, r.relative))
        .collect::<Vec<_>>()
        .join(", ")
}
