//! The solid as a coupling participant: what `tfsi-solid participant` serves.
//!
//! Contract with the coordinator (all on solid nodes, SI units):
//! - reads `force` (dim components, N: the fluid's reaction B^T f) and
//!   `heat_rate` (1 component, W: B^T q);
//! - writes `velocity` (dim, m/s), `temperature` (1, K) and
//!   `displacement` (dim, m; the coordinator moves the transfer geometry).
//!
//! Every advance solves the step from the committed state at t_n, so the
//! coordinator may repeat a step as often as its fixed point needs.

use std::path::Path;

use tfsi_protocol::{
    expect_field, AdvanceRequest, FieldData, FunctionSpace, Participant, ParticipantKind, Register,
};
use tracing::info;

use crate::config::SolidConfig;
use crate::output::SolidWriter;
use crate::solver::{ExternalLoads, SolidSolver};
use crate::SolidError;

pub const READS: [&str; 2] = ["force", "heat_rate"];
pub const WRITES: [&str; 3] = ["velocity", "temperature", "displacement"];

pub struct SolidParticipant {
    solver: SolidSolver,
    writer: SolidWriter,
    run: String,
    name: String,
    write_every: usize,
    written_step: Option<usize>,
    last_solve_seconds: f64,
}

/// The solid set up but for its initial output, which is written after it
/// registered, while the coordinator builds the transfer
/// ([`tfsi_protocol::serve_staged`]).
pub struct SolidSetup {
    participant: SolidParticipant,
    seconds: f64,
}

impl SolidSetup {
    /// Load the solid config at `path` and build the solver; output goes to
    /// `output_dir`.
    pub fn new(path: &Path, output_dir: &Path, run: &str, name: &str) -> Result<Self, SolidError> {
        let started = std::time::Instant::now();
        let participant = SolidParticipant::unwritten(path, output_dir, run, name)?;
        Ok(SolidSetup {
            participant,
            seconds: started.elapsed().as_secs_f64(),
        })
    }

    /// Write the initial output.
    pub fn build(mut self) -> Result<SolidParticipant, SolidError> {
        let started = std::time::Instant::now();
        self.participant.write()?;
        info!(
            "solid set-up: {:.3} s before registering (config, mesh, solver), {:.3} s after (first output)",
            self.seconds,
            started.elapsed().as_secs_f64()
        );
        Ok(self.participant)
    }
}

impl tfsi_protocol::Setup for SolidSetup {
    type Participant = SolidParticipant;

    fn registration(&self) -> Register {
        Participant::registration(&self.participant).with_setup_seconds(self.seconds)
    }

    fn build(self) -> Result<SolidParticipant, String> {
        SolidSetup::build(self).map_err(|e| e.to_string())
    }
}

impl SolidParticipant {
    /// Load the solid config at `path`; output goes to `output_dir`.
    pub fn new(path: &Path, output_dir: &Path, run: &str, name: &str) -> Result<Self, SolidError> {
        SolidSetup::new(path, output_dir, run, name)?.build()
    }

    /// Everything but the initial output.
    fn unwritten(
        path: &Path,
        output_dir: &Path,
        run: &str,
        name: &str,
    ) -> Result<Self, SolidError> {
        let config = SolidConfig::from_file(path)?;
        let base = path.parent().unwrap_or(Path::new("."));
        let mesh = config.mesh.load(base)?;
        let write_every = config.output.every;
        info!(
            "solid participant `{name}`: {} nodes, {} cells ({}D), analysis {:?}",
            mesh.n_points(),
            mesh.n_cells(),
            mesh.dim,
            config.time.analysis
        );
        let solver = SolidSolver::new(config, mesh)?;
        let writer = SolidWriter::new(output_dir)?;
        Ok(SolidParticipant {
            solver,
            writer,
            run: run.to_string(),
            name: name.to_string(),
            write_every,
            written_step: None,
            last_solve_seconds: 0.0,
        })
    }

    fn write(&mut self) -> Result<(), SolidError> {
        let s = self.solver.state();
        self.writer
            .write(self.solver.mesh(), self.solver.coefficients(), s)?;
        self.written_step = Some(s.step);
        Ok(())
    }

    fn advance_inner(&mut self, req: &AdvanceRequest) -> Result<Vec<FieldData>, SolidError> {
        let mesh = self.solver.mesh();
        let (dim, n) = (mesh.dim, mesh.n_points());
        let t_n = self.solver.state().time;
        if (req.t - t_n).abs() > 1e-9 * req.dt.max(1e-300) + 1e-12 * t_n.abs() {
            return Err(SolidError::Protocol(format!(
                "asked to solve step {} from t = {} s but the solid's checkpoint is at t = {t_n} s",
                req.step, req.t
            )));
        }
        let field = |name: &str, components: usize| {
            expect_field(&req.inputs, &self.name, name, n, components)
                .map(|f| f.values.clone())
                .map_err(|e| SolidError::Protocol(e.to_string()))
        };
        let loads = ExternalLoads {
            force: field("force", dim)?,
            heat: field("heat_rate", 1)?,
        };
        let started = std::time::Instant::now();
        let s = self.solver.solve_step(req.dt, &loads)?;
        let mut out = vec![
            FieldData::new("velocity", dim, s.velocity.clone()),
            FieldData::new("temperature", 1, s.temperature.clone()),
            FieldData::new("displacement", dim, s.displacement.clone()),
        ];
        let (lo, hi) = self.solver.temperature_data_bounds();
        out.push(self.solver.heat_balance().to_field());
        out.push(tfsi_protocol::diagnostics::bounds_field(lo, hi));
        self.last_solve_seconds = started.elapsed().as_secs_f64();
        Ok(out)
    }
}

impl Participant for SolidParticipant {
    fn registration(&self) -> Register {
        let s = self.solver.state();
        let dim = self.solver.mesh().dim;
        Register::new(
            &self.run,
            &self.name,
            ParticipantKind::Solid,
            self.solver.mesh(),
            FunctionSpace::Nodal,
            &READS,
            &WRITES,
        )
        .with_initial(vec![
            FieldData::new("velocity", dim, s.velocity.clone()),
            FieldData::new("temperature", 1, s.temperature.clone()),
            FieldData::new("displacement", dim, s.displacement.clone()),
        ])
    }

    fn advance(&mut self, req: &AdvanceRequest) -> Result<Vec<FieldData>, String> {
        self.advance_inner(req).map_err(|e| e.to_string())
    }

    fn commit(&mut self, step: u64, t: f64) -> Result<(), String> {
        self.solver.commit().map_err(|e| e.to_string())?;
        let s = self.solver.state();
        if s.step as u64 != step || (s.time - t).abs() > 1e-9 * t.abs().max(1e-300) {
            return Err(format!(
                "commit of step {step} at t = {t} s, but the solid solved step {} to t = {} s",
                s.step, s.time
            ));
        }
        if self.write_every > 0 && s.step.is_multiple_of(self.write_every) {
            self.write().map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), String> {
        if self.written_step != Some(self.solver.state().step) {
            self.write().map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    fn phase_timings(&self) -> Vec<(String, f64)> {
        vec![("solve".to_string(), self.last_solve_seconds)]
    }
}
