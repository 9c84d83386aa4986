//! Inverted control: OpenFOAM owns its time loop, so the protocol runtime
//! ([`tfsi_protocol::serve`]) runs on a background thread with a
//! [`Participant`] that hands every request to the OpenFOAM thread over a
//! channel and waits for its answer. The OpenFOAM thread (the functionObject)
//! pulls requests with [`Bridge::next_request`] and answers with [`Bridge::reply`].

use std::path::Path;
use std::sync::mpsc::{self, Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Instant;

use tfsi_protocol::diagnostics::REFERENCE_TEMPERATURE;
use tfsi_protocol::{
    expect_field, AdvanceRequest, FieldData, FunctionSpace, HeatBalance, Participant,
    ParticipantKind, ProtocolError, Register, ServeOptions, ServeSummary,
};

use crate::cells::FoamCells;
use crate::output::{CellState, FluidOutput, OutputSettings};
use crate::BridgeError;

/// Fields the fluid reads, per cell (the fluid-participant contract).
pub const READS: [&str; 4] = [
    "penalty_weight",
    "solid_velocity",
    "solid_temperature",
    "solid_fraction",
];
/// Fields the fluid writes, per cell.
pub const WRITES: [&str; 3] = ["velocity", "temperature", "pressure"];

/// Space dimension of the cases this adapter couples (one cell thick).
pub const DIM: usize = 2;

/// chi above 1 by more than this means the weights were computed on another
/// mesh than the one registered.
const CHI_SLACK: f64 = 1e-6;

/// One advance, in OpenFOAM's cell order.
#[derive(Debug, Clone, PartialEq)]
pub struct AdvanceInputs {
    pub step: u64,
    pub iteration: u32,
    pub t: f64,
    pub dt: f64,
    /// Penalty indicator chi = penalty_weight / cell area, per cell.
    pub chi: Vec<f64>,
    /// Solid velocity (DIM per cell), m/s.
    pub velocity: Vec<f64>,
    /// Solid temperature, K.
    pub temperature: Vec<f64>,
    /// The coordinator's solid fraction, for output only.
    pub fraction: Vec<f64>,
    /// K the heat balance counts advected heat from
    /// (tfsi_protocol::diagnostics::REFERENCE_TEMPERATURE; 0 if not sent).
    pub reference_temperature: f64,
}

/// What the OpenFOAM thread is asked to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Request {
    Advance(AdvanceInputs),
    Commit { step: u64, t: f64 },
    Finish,
}

/// The fluid's answer to an advance, in OpenFOAM's cell order.
#[derive(Debug, Clone, PartialEq)]
pub struct AdvanceOutputs {
    /// DIM per cell, m/s.
    pub velocity: Vec<f64>,
    /// K.
    pub temperature: Vec<f64>,
    /// Pa.
    pub pressure: Vec<f64>,
    /// The step's heat balance as OpenFOAM's finite volumes count it (W per
    /// unit depth), if known.
    pub heat_balance: Option<HeatBalance>,
    /// [lowest, highest] temperature data so far (K), if known.
    pub temperature_bounds: Option<(f64, f64)>,
    /// Wall seconds of OpenFOAM's own time step.
    pub solve_seconds: f64,
    /// Wall seconds of the C++ adapter (rewind, scatter, gather).
    pub adapter_seconds: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    Advance(Result<AdvanceOutputs, String>),
    Done(Result<(), String>),
}

/// The protocol side: runs on the serve thread.
struct FoamParticipant {
    registration: Register,
    cells: FoamCells,
    to_foam: Sender<Request>,
    from_foam: Receiver<Reply>,
    phases: Vec<(String, f64)>,
    /// Sums of the phases over the run, reported at finish.
    costs: Costs,
    /// The VTU series, once the OpenFOAM thread has started it.
    output: Arc<Mutex<Option<FluidOutput>>>,
    /// The state of the last answered advance (OpenFOAM order).
    advanced: Option<(u64, CellState)>,
    /// The last committed state: (step, t, state).
    committed: Option<(u64, f64, CellState)>,
}

impl FoamParticipant {
    fn send(&self, request: Request) -> Result<Reply, String> {
        self.to_foam.send(request).map_err(|_| {
            "the OpenFOAM solver no longer takes requests (it has ended)".to_string()
        })?;
        self.from_foam
            .recv()
            .map_err(|_| "the OpenFOAM solver ended without answering".to_string())
    }

    /// Check the inputs and put them in OpenFOAM's cell order.
    fn inputs(&self, req: &AdvanceRequest) -> Result<AdvanceInputs, String> {
        let name = &self.registration.participant;
        let n = self.cells.n_cells();
        let field = |f: &str, comps: usize| -> Result<&FieldData, String> {
            let field = expect_field(&req.inputs, name, f, n, comps).map_err(|e| e.to_string())?;
            if let Some(i) = field.values.iter().position(|v| !v.is_finite()) {
                return Err(format!(
                    "field `{f}` is not finite at cell {} (value {})",
                    i / comps,
                    field.values[i]
                ));
            }
            Ok(field)
        };
        let weight = field("penalty_weight", 1)?;
        let velocity = field("solid_velocity", DIM)?;
        let temperature = field("solid_temperature", 1)?;
        let fraction = field("solid_fraction", 1)?;
        let reference_temperature = match req
            .inputs
            .iter()
            .find(|f| f.name == REFERENCE_TEMPERATURE)
            .map(|f| f.values.as_slice())
        {
            None => 0.0,
            Some(&[t]) if t.is_finite() => t,
            Some(v) => {
                return Err(format!(
                    "field `{REFERENCE_TEMPERATURE}` must be one finite temperature (K), got {v:?}"
                ))
            }
        };
        let mut out = AdvanceInputs {
            step: req.step,
            iteration: req.iteration,
            t: req.t,
            dt: req.dt,
            chi: vec![0.0; n],
            velocity: vec![0.0; n * DIM],
            temperature: vec![0.0; n],
            fraction: vec![0.0; n],
            reference_temperature,
        };
        for (d, &c) in self.cells.dof_to_cell.iter().enumerate() {
            let chi = weight.values[d] / self.cells.areas[c];
            if !(0.0..=1.0 + CHI_SLACK).contains(&chi) {
                return Err(format!(
                    "penalty_weight of cell {d} is {} m², outside [0, cell area {} m²]: \
                     the weights must be integrals over the registered cells",
                    weight.values[d], self.cells.areas[c]
                ));
            }
            out.chi[c] = chi;
            out.velocity[c * DIM..(c + 1) * DIM]
                .copy_from_slice(&velocity.values[d * DIM..(d + 1) * DIM]);
            out.temperature[c] = temperature.values[d];
            out.fraction[c] = fraction.values[d];
        }
        Ok(out)
    }

    fn outputs(&self, o: &AdvanceOutputs) -> Result<Vec<FieldData>, String> {
        let n = self.cells.n_cells();
        if o.velocity.len() != n * DIM || o.temperature.len() != n || o.pressure.len() != n {
            return Err(format!(
                "OpenFOAM returned {} velocity, {} temperature and {} pressure values for {n} cells",
                o.velocity.len(),
                o.temperature.len(),
                o.pressure.len()
            ));
        }
        let order = &self.cells.dof_to_cell;
        let mut velocity = Vec::with_capacity(n * DIM);
        for &c in order {
            velocity.extend_from_slice(&o.velocity[c * DIM..(c + 1) * DIM]);
        }
        let mut fields = vec![
            FieldData::new("velocity", DIM, velocity),
            FieldData::new(
                "temperature",
                1,
                order.iter().map(|&c| o.temperature[c]).collect(),
            ),
            FieldData::new(
                "pressure",
                1,
                order.iter().map(|&c| o.pressure[c]).collect(),
            ),
        ];
        fields.extend(o.heat_balance.map(HeatBalance::to_field));
        fields.extend(
            o.temperature_bounds
                .map(|(lo, hi)| tfsi_protocol::diagnostics::bounds_field(lo, hi)),
        );
        Ok(fields)
    }
}

/// The adapter's own cost against OpenFOAM's, summed over a run.
#[derive(Debug, Clone, Copy, Default)]
struct Costs {
    advances: u64,
    /// OpenFOAM's time steps.
    solve: f64,
    /// The C++ functionObject: rewind, scatter of the inputs, gather of the
    /// outputs over the ranks.
    cpp: f64,
    /// This crate: checks, chi, reordering in and out.
    bridge: f64,
    /// Channel hand-over between the serve thread and OpenFOAM's.
    handoff: f64,
    writes: u64,
    /// fluid.pvd: VTU files written at commit.
    write: f64,
}

impl Costs {
    fn report(&self, cells: usize) {
        if self.advances == 0 {
            return;
        }
        let n = self.advances as f64;
        let ms = |s: f64| 1e3 * s / n;
        let own = self.cpp + self.bridge + self.handoff;
        tracing::info!(
            "adapter cost per exchange over {} advances ({cells} cells): OpenFOAM step {:.3} ms; \
             adapter {:.3} ms = C++ (rewind, scatter, gather) {:.3} + bridge (check, reorder) {:.3} \
             + handoff {:.3} ({:.2} % of the step); fluid.pvd: {} VTU in {:.3} s",
            self.advances,
            ms(self.solve),
            ms(own),
            ms(self.cpp),
            ms(self.bridge),
            ms(self.handoff),
            100.0 * own / self.solve.max(f64::MIN_POSITIVE),
            self.writes,
            self.write
        );
    }
}

fn poisoned() -> String {
    "the fluid output's state is poisoned (a write panicked)".to_string()
}

impl FoamParticipant {
    /// Whether a VTU series is (or may be) written: keep the states for it.
    fn writes_output(&self) -> bool {
        self.output.lock().map(|o| o.is_some()).unwrap_or(false)
    }
}

impl Participant for FoamParticipant {
    fn registration(&self) -> Register {
        self.registration.clone()
    }

    fn advance(&mut self, req: &AdvanceRequest) -> Result<Vec<FieldData>, String> {
        let start = Instant::now();
        let inputs = self.inputs(req)?;
        // Kept for the VTU output (only when one is written).
        let kept = self.writes_output().then(|| inputs.clone());
        let convert_in = start.elapsed().as_secs_f64();
        let handed = Instant::now();
        let reply = self.send(Request::Advance(inputs))?;
        let round_trip = handed.elapsed().as_secs_f64();
        let outputs = match reply {
            Reply::Advance(r) => r?,
            Reply::Done(_) => return Err("OpenFOAM answered an advance as a commit".into()),
        };
        let t_out = Instant::now();
        let fields = self.outputs(&outputs)?;
        if let Some(inputs) = kept {
            self.advanced = Some((
                req.step,
                CellState {
                    velocity: outputs.velocity,
                    temperature: outputs.temperature,
                    pressure: outputs.pressure,
                    chi: inputs.chi,
                    solid_velocity: inputs.velocity,
                    solid_temperature: inputs.temperature,
                    fraction: inputs.fraction,
                },
            ));
        }
        let convert = convert_in + t_out.elapsed().as_secs_f64();
        let handoff = (round_trip - outputs.solve_seconds - outputs.adapter_seconds).max(0.0);
        self.phases = vec![
            ("openfoam_solve".into(), outputs.solve_seconds),
            ("adapter_openfoam".into(), outputs.adapter_seconds),
            ("adapter_bridge".into(), convert),
            ("handoff".into(), handoff),
        ];
        let c = &mut self.costs;
        c.advances += 1;
        c.solve += outputs.solve_seconds;
        c.cpp += outputs.adapter_seconds;
        c.bridge += convert;
        c.handoff += handoff;
        Ok(fields)
    }

    fn commit(&mut self, step: u64, t: f64) -> Result<(), String> {
        match self.send(Request::Commit { step, t })? {
            Reply::Done(r) => r?,
            Reply::Advance(_) => return Err("OpenFOAM answered a commit as an advance".into()),
        }
        if let Some((s, state)) = self.advanced.take() {
            if s == step {
                self.committed = Some((step, t, state));
            }
        }
        let mut guard = self.output.lock().map_err(|_| poisoned())?;
        if let (Some(out), Some((s, t, state))) = (guard.as_mut(), &self.committed) {
            if *s == step && out.due(step) {
                let started = Instant::now();
                out.write(step, *t, state).map_err(|e| e.to_string())?;
                self.costs.writes += 1;
                self.costs.write += started.elapsed().as_secs_f64();
            }
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), String> {
        match self.send(Request::Finish)? {
            Reply::Done(r) => r?,
            Reply::Advance(_) => return Err("OpenFOAM answered finish as an advance".into()),
        }
        // As the built-in fluid: the last committed step is always written.
        let mut guard = self.output.lock().map_err(|_| poisoned())?;
        if let (Some(out), Some((step, t, state))) = (guard.as_mut(), &self.committed) {
            if out.last_written() != Some(*step) {
                let started = Instant::now();
                out.write(*step, *t, state).map_err(|e| e.to_string())?;
                self.costs.writes += 1;
                self.costs.write += started.elapsed().as_secs_f64();
            }
        }
        drop(guard);
        self.costs.report(self.cells.n_cells());
        Ok(())
    }

    fn phase_timings(&self) -> Vec<(String, f64)> {
        self.phases.clone()
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Pending {
    Advance,
    Done,
}

/// The OpenFOAM thread's end of the bridge.
pub struct Bridge {
    requests: Receiver<Request>,
    replies: Sender<Reply>,
    serve: Option<JoinHandle<Result<ServeSummary, ProtocolError>>>,
    pending: Option<Pending>,
    n_cells: usize,
    cells: FoamCells,
    output: Arc<Mutex<Option<FluidOutput>>>,
}

impl Bridge {
    /// Register `cells` as participant `name` of run `run` and serve requests
    /// on a background thread.
    pub fn start(
        cells: FoamCells,
        options: ServeOptions,
        run: &str,
        name: &str,
    ) -> Result<Bridge, BridgeError> {
        cells.mesh.validate().map_err(|e| {
            BridgeError::InvalidInput(format!("the mesh built from OpenFOAM's cells: {e}"))
        })?;
        let registration = Register::new(
            run,
            name,
            ParticipantKind::Fluid,
            &cells.mesh,
            FunctionSpace::Cell,
            &READS,
            &WRITES,
        );
        let (to_foam, requests) = mpsc::channel();
        let (replies, from_foam) = mpsc::channel();
        let n_cells = cells.n_cells();
        let output = Arc::new(Mutex::new(None));
        let participant = FoamParticipant {
            registration,
            cells: cells.clone(),
            to_foam,
            from_foam,
            phases: Vec::new(),
            costs: Costs::default(),
            output: output.clone(),
            advanced: None,
            committed: None,
        };
        let (run, name) = (run.to_string(), name.to_string());
        let serve = std::thread::Builder::new()
            .name("tfsi-serve".into())
            .spawn(move || tfsi_protocol::serve(&options, &run, &name, participant))
            .map_err(|e| BridgeError::Session(format!("cannot start the serve thread: {e}")))?;
        Ok(Bridge {
            requests,
            replies,
            serve: Some(serve),
            pending: None,
            n_cells,
            cells,
            output,
        })
    }

    /// Start the VTU series `dir/fluid.pvd` and write `initial` (OpenFOAM
    /// order, no solid yet) as step 0 at time `t`; later committed steps are
    /// written as `settings` say, from the serve thread.
    pub fn start_output(
        &mut self,
        dir: &Path,
        settings: OutputSettings,
        t: f64,
        initial: &CellState,
    ) -> Result<(), BridgeError> {
        let mut out = FluidOutput::new(dir, &self.cells, settings)?;
        out.write(0, t, initial)?;
        tracing::info!("fluid output: {}", out.pvd_path().display());
        let mut guard = self
            .output
            .lock()
            .map_err(|_| BridgeError::Output(poisoned()))?;
        if guard.is_some() {
            return Err(BridgeError::Usage(
                "the fluid output is already started".to_string(),
            ));
        }
        *guard = Some(out);
        Ok(())
    }

    /// [`Bridge::start`] with the run, name and endpoints from the
    /// environment the coordinator sets (TFSI_RUN, TFSI_PARTICIPANT,
    /// TFSI_ZENOH_CONNECT).
    pub fn start_from_env(cells: FoamCells) -> Result<Bridge, BridgeError> {
        let env = |name: &'static str| {
            std::env::var(name).map_err(|_| {
                BridgeError::Session(format!(
                    "environment variable {name} is not set; the coordinator sets it \
                     when it launches the fluid (see adapters/openfoam/run_participant.sh)"
                ))
            })
        };
        let options = ServeOptions::from_env().map_err(|e| BridgeError::Session(e.to_string()))?;
        let run = env(tfsi_protocol::ENV_RUN)?;
        let name = env(tfsi_protocol::ENV_PARTICIPANT)?;
        Bridge::start(cells, options, &run, &name)
    }

    pub fn n_cells(&self) -> usize {
        self.n_cells
    }

    /// Block until the coordinator's next request. When the session has
    /// ended (coordinator lost, registration refused, ...) the error says why.
    pub fn next_request(&mut self) -> Result<Request, BridgeError> {
        if let Some(p) = self.pending {
            return Err(BridgeError::Usage(format!(
                "a request is still unanswered ({p:?}); reply before asking for the next"
            )));
        }
        match self.requests.recv() {
            Ok(r) => {
                self.pending = Some(match r {
                    Request::Advance(_) => Pending::Advance,
                    _ => Pending::Done,
                });
                Ok(r)
            }
            Err(_) => Err(match self.join_serve() {
                Ok(summary) => BridgeError::Session(format!(
                    "the coupling session ended without a finish request \
                     ({} advances, {} commits)",
                    summary.advances, summary.commits
                )),
                Err(e) => e,
            }),
        }
    }

    /// Answer the request last returned by [`Bridge::next_request`].
    pub fn reply(&mut self, reply: Reply) -> Result<(), BridgeError> {
        let expected = self
            .pending
            .take()
            .ok_or_else(|| BridgeError::Usage("a reply without a pending request".to_string()))?;
        let kind = match reply {
            Reply::Advance(_) => Pending::Advance,
            Reply::Done(_) => Pending::Done,
        };
        if kind != expected {
            self.pending = Some(expected);
            return Err(BridgeError::Usage(format!(
                "a {kind:?} reply to a {expected:?} request"
            )));
        }
        self.replies
            .send(reply)
            .map_err(|_| BridgeError::Session("the coupling session has ended".to_string()))
    }

    /// A failure answer to whatever request is pending.
    pub fn fail(&mut self, message: String) -> Result<(), BridgeError> {
        match self.pending {
            Some(Pending::Advance) => self.reply(Reply::Advance(Err(message))),
            Some(Pending::Done) => self.reply(Reply::Done(Err(message))),
            None => Err(BridgeError::Usage(
                "a failure reply without a pending request".to_string(),
            )),
        }
    }

    fn join_serve(&mut self) -> Result<ServeSummary, BridgeError> {
        let Some(handle) = self.serve.take() else {
            return Err(BridgeError::Session(
                "the coupling session has already ended".to_string(),
            ));
        };
        match handle.join() {
            Ok(Ok(summary)) => Ok(summary),
            Ok(Err(e)) => Err(BridgeError::Session(e.to_string())),
            Err(_) => Err(BridgeError::Session(
                "the serve thread panicked".to_string(),
            )),
        }
    }

    /// Wait for the serve thread to return (after the finish reply went out).
    pub fn join(mut self) -> Result<ServeSummary, BridgeError> {
        self.join_serve()
    }
}
