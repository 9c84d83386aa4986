//! The built-in fluid as a coupling participant (`tfsi-fluid participant`).
//!
//! Contract with the coordinator (per velocity/temperature node, SI units):
//! - reads `penalty_weight` (1: ∫_overlap w_i, m² in 2D), `solid_velocity`
//!   (2, m/s), `solid_temperature` (1, K) and `solid_fraction` (1, for output);
//! - writes `velocity` (2, m/s), `temperature` (1, K), `pressure` (1, Pa),
//!   and the penalty it applied: `penalty_force_density` (2, N/m³) and
//!   `penalty_heat_density` (1, W/m³), zero at nodes a boundary condition
//!   prescribes (their equation is replaced, so they exert no reaction).
//!
//! The coupling sees the Q2/P2 velocity nodes through the linear mesh that
//! splits every Quad9 into four Quad4 and every Tri6 into four Tri3
//! ([`tfsi_mesh::Mesh::refine_quadratic`]):
//! the same nodes, but hat functions that are non-negative, so the lumped
//! penalty weights (row sums of the transfer operator) are too.

use std::path::{Path, PathBuf};

use tfsi_mesh::io::PvdWriter;
use tfsi_mesh::Mesh;
use tfsi_protocol::{
    expect_field, AdvanceRequest, FieldData, FunctionSpace, Participant, ParticipantKind, Register,
};

use crate::run::RunConfig;
use crate::{FluidError, FluidSolver, PenaltyData};

pub const READS: [&str; 4] = [
    "penalty_weight",
    "solid_velocity",
    "solid_temperature",
    "solid_fraction",
];
pub const WRITES: [&str; 5] = [
    "velocity",
    "temperature",
    "pressure",
    "penalty_force_density",
    "penalty_heat_density",
];

pub struct FluidParticipant {
    solver: FluidSolver,
    coupling_mesh: Mesh,
    writer: PvdWriter,
    run: String,
    name: String,
    write_every: usize,
    /// The step whose start (t_n) is checkpointed, while it is being iterated.
    checkpointed: Option<u64>,
    last_written: Option<u64>,
    last_solve_seconds: f64,
}

fn registration(run: &str, name: &str, coupling_mesh: &Mesh) -> Register {
    Register::new(
        run,
        name,
        ParticipantKind::Fluid,
        coupling_mesh,
        FunctionSpace::Nodal,
        &READS,
        &WRITES,
    )
}

/// The fluid before its solver is built: enough to register (the coupling
/// mesh), so that the solver's set-up (symbolic LU analyses, constant
/// matrices) and its first output run while the coordinator builds the
/// transfer ([`tfsi_protocol::serve_staged`]).
pub struct FluidSetup {
    cfg: RunConfig,
    mesh: Mesh,
    /// The Quad9/Tri6 mesh the solver puts its velocity nodes on.
    velocity_nodes: Mesh,
    coupling_mesh: Mesh,
    output_dir: PathBuf,
    run: String,
    name: String,
    /// Own set-up before registering (config, mesh), reported with it.
    seconds: f64,
}

impl FluidSetup {
    /// `path`: a standalone-style fluid config (`[run]`, `[mesh]`, `[fluid]`)
    /// written by the coordinator; output goes to `output_dir/fluid.pvd`.
    pub fn new(path: &Path, output_dir: &Path, run: &str, name: &str) -> Result<Self, FluidError> {
        let started = std::time::Instant::now();
        let cfg = RunConfig::from_file(path)?;
        let base = path.parent().unwrap_or(Path::new("."));
        let mesh = cfg.mesh.load(base)?;
        // What `FluidSolver::new` builds its space on; `build` checks that
        // the solver's nodes are these, so the coupling sees the same mesh.
        let velocity_nodes = mesh.to_quadratic()?;
        let coupling_mesh = velocity_nodes.refine_quadratic()?;
        Ok(FluidSetup {
            cfg,
            mesh,
            velocity_nodes,
            coupling_mesh,
            output_dir: output_dir.to_path_buf(),
            run: run.to_string(),
            name: name.to_string(),
            seconds: started.elapsed().as_secs_f64(),
        })
    }

    /// Build the solver and write the initial output.
    pub fn build(self) -> Result<FluidParticipant, FluidError> {
        let started = std::time::Instant::now();
        let mut solver = FluidSolver::new(self.cfg.fluid.clone(), &self.mesh)?;
        if solver.velocity_nodes() != &self.velocity_nodes {
            return Err(FluidError::UnsupportedMesh(
                "the solver's velocity nodes differ from the second-order mesh the fluid \
                 registered with"
                    .into(),
            ));
        }
        solver.set_time(self.cfg.run.start_time);
        tracing::info!(
            "fluid participant `{}`: {} cells, {} velocity/temperature nodes",
            self.name,
            self.mesh.n_cells(),
            solver.n_nodes()
        );
        let pvd: PathBuf = self.output_dir.join("fluid.pvd");
        let mut writer = PvdWriter::new(&pvd)?;
        solver.write_output(&mut writer)?;
        tracing::info!(
            "fluid set-up: {:.3} s before registering (config, mesh), {:.3} s after \
             (solver, first output)",
            self.seconds,
            started.elapsed().as_secs_f64()
        );
        Ok(FluidParticipant {
            solver,
            coupling_mesh: self.coupling_mesh,
            writer,
            run: self.run,
            name: self.name,
            write_every: self.cfg.run.write_every,
            checkpointed: None,
            last_written: Some(0),
            last_solve_seconds: 0.0,
        })
    }
}

impl tfsi_protocol::Setup for FluidSetup {
    type Participant = FluidParticipant;

    fn registration(&self) -> Register {
        registration(&self.run, &self.name, &self.coupling_mesh).with_setup_seconds(self.seconds)
    }

    fn build(self) -> Result<FluidParticipant, String> {
        FluidSetup::build(self).map_err(|e| e.to_string())
    }
}

impl FluidParticipant {
    fn advance_inner(&mut self, req: &AdvanceRequest) -> Result<Vec<FieldData>, String> {
        let n = self.solver.n_nodes();
        let field = |name: &str, components: usize| {
            expect_field(&req.inputs, &self.name, name, n, components)
                .map(|f| f.values.clone())
                .map_err(|e| e.to_string())
        };
        let penalty = PenaltyData::new(
            field("penalty_weight", 1)?,
            field("solid_velocity", 2)?,
            field("solid_temperature", 1)?,
        );
        let fraction = field("solid_fraction", 1)?;
        // Every iteration of a step starts again from t_n.
        if self.checkpointed == Some(req.step) {
            self.solver.restore().map_err(|e| e.to_string())?;
        } else {
            self.solver.checkpoint();
            self.checkpointed = Some(req.step);
        }
        let t_n = self.solver.time();
        if (req.t - t_n).abs() > 1e-9 * req.dt.max(1e-300) + 1e-12 * t_n.abs() {
            return Err(format!(
                "asked to solve step {} from t = {} s but the fluid is at t = {t_n} s",
                req.step, req.t
            ));
        }
        // Before the solve: a fluid that leaves the overlap's heat storage
        // to the solid reads its cells' solid fraction from it.
        self.solver.set_solid_fraction(fraction);
        self.read_cut(req)?;
        let report = self
            .solver
            .advance(req.dt, &penalty)
            .map_err(|e| e.to_string())?;
        self.last_solve_seconds = report.total_seconds;
        Ok(vec![
            FieldData::new("velocity", 2, self.solver.velocity().to_vec()),
            FieldData::new("temperature", 1, self.solver.temperature().to_vec()),
            FieldData::new("pressure", 1, self.solver.pressure_at_nodes()),
            FieldData::new(
                "penalty_force_density",
                2,
                self.solver.penalty_force_density(),
            ),
            FieldData::new(
                "penalty_heat_density",
                1,
                self.solver.penalty_heat_density(),
            ),
            report.heat.to_field(),
            FieldData::new(
                tfsi_protocol::diagnostics::INTERFACE_HEAT_FLUX,
                1,
                self.solver.interface_heat_flux().to_vec(),
            ),
            {
                let (lo, hi) = self.solver.temperature_data_bounds();
                tfsi_protocol::diagnostics::bounds_field(lo, hi)
            },
        ])
    }

    /// The cut cells and the solid's interface temperature of an advance
    /// (`[overlap] heat_exchange = "interface"`): the cut comes when the
    /// solid's configuration changes and is kept until the next one.
    fn read_cut(&mut self, req: &AdvanceRequest) -> Result<(), String> {
        use tfsi_protocol::diagnostics::{
            CUT_COVERED, CUT_OVERLAP, INTERFACE_POINTS, INTERFACE_TEMPERATURE,
        };
        let get = |name: &str| req.inputs.iter().find(|f| f.name == name);
        let interface_mode =
            self.solver.config().overlap.heat_exchange == crate::config::HeatExchange::Interface;
        if let Some(covered) = get(CUT_COVERED) {
            let (Some(overlap), Some(points)) = (get(CUT_OVERLAP), get(INTERFACE_POINTS)) else {
                return Err(format!(
                    "`{CUT_COVERED}` came without `{CUT_OVERLAP}` and `{INTERFACE_POINTS}`"
                ));
            };
            let m = &self.solver.config().overlap;
            let cut = crate::cut::CutGeometry::new(
                self.solver.space(),
                &crate::cut::CutInput {
                    covered: &covered.values,
                    overlap: &overlap.values,
                    interface: &points.values,
                },
                self.solver.config().material.conductivity,
                m.interface_penalty,
            )
            .map_err(|e| e.to_string())?;
            self.solver.set_cut(Some(cut));
        } else if interface_mode && self.solver.cut().is_none() {
            return Err(format!(
                "`[overlap] heat_exchange = \"interface\"` but the coordinator sent no cut cells (`{CUT_COVERED}`)"
            ));
        }
        if let Some(t) = get(tfsi_protocol::diagnostics::REFERENCE_TEMPERATURE) {
            if let Some(&t) = t.values.first() {
                self.solver.set_reference_temperature(t);
            }
        }
        if let Some(t) = get(INTERFACE_TEMPERATURE) {
            self.solver
                .set_interface_temperature(t.values.clone())
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    fn write(&mut self) -> Result<(), String> {
        self.solver
            .write_output(&mut self.writer)
            .map_err(|e| e.to_string())?;
        self.last_written = Some(self.solver.step());
        Ok(())
    }
}

impl Participant for FluidParticipant {
    fn registration(&self) -> Register {
        registration(&self.run, &self.name, &self.coupling_mesh)
    }

    fn advance(&mut self, req: &AdvanceRequest) -> Result<Vec<FieldData>, String> {
        self.advance_inner(req)
    }

    fn commit(&mut self, step: u64, t: f64) -> Result<(), String> {
        if self.checkpointed != Some(step) || self.solver.step() != step {
            return Err(format!(
                "commit of step {step}, but the fluid has solved step {} (checkpoint {:?})",
                self.solver.step(),
                self.checkpointed
            ));
        }
        if (self.solver.time() - t).abs() > 1e-9 * t.abs().max(1e-300) {
            return Err(format!(
                "commit at t = {t} s, but the fluid is at t = {} s",
                self.solver.time()
            ));
        }
        self.checkpointed = None;
        if self.write_every > 0 && step.is_multiple_of(self.write_every as u64) {
            self.write()?;
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), String> {
        if self.last_written != Some(self.solver.step()) {
            self.write()?;
        }
        Ok(())
    }

    fn phase_timings(&self) -> Vec<(String, f64)> {
        vec![("solve".to_string(), self.last_solve_seconds)]
    }
}
