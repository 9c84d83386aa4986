//! A standalone run of the built-in fluid: `tfsi-fluid run fluid.toml`.
//!
//! ```toml
//! [run]
//! dt = 0.01
//! end_time = 1.0
//! output = "out"          # fluid.pvd and fluid/ are written here
//! [mesh]
//! generator = "rectangle"
//! lower = [0.0, 0.0]
//! upper = [2.2, 0.41]
//! cells = [88, 16]
//! shape = "quad"
//! [fluid]                  # see `config::FluidConfig`
//! ...
//! [obstacle]               # optional penalised rigid body: "box", "disk" or
//!                          # "polygons" (polygons = [[[x, y], ...], ...])
//! shape = "disk"
//! centre = [0.2, 0.2]
//! radius = 0.05
//! velocity = [0, 0]
//! temperature = 300
//! ```

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Deserialize;
use tfsi_mesh::io::PvdWriter;

use crate::config::{FluidConfig, ObstacleConfig, Scheme};
use crate::obstacle::{obstacle_penalty, region_weights};
use crate::{FluidError, FluidSolver, PenaltyData};

/// Time stepping and output of a standalone run.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSettings {
    pub dt: f64,
    pub end_time: f64,
    #[serde(default)]
    pub start_time: f64,
    /// Output directory (relative to the config file); `fluid.pvd` and
    /// `fluid/` are written there.
    pub output: PathBuf,
    /// Write every n-th step (the last step is always written).
    #[serde(default = "default_every")]
    pub write_every: usize,
}

fn default_every() -> usize {
    1
}

/// A standalone run: `tfsi-fluid run fluid.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    pub run: RunSettings,
    pub mesh: tfsi_mesh::spec::MeshSpec,
    pub fluid: FluidConfig,
    pub obstacle: Option<ObstacleConfig>,
}

impl RunConfig {
    pub fn validate(&self) -> Result<(), String> {
        let r = &self.run;
        if !(r.dt.is_finite() && r.dt > 0.0) {
            return Err(format!("`run.dt` must be a positive number, got {}", r.dt));
        }
        if !(r.end_time.is_finite() && r.end_time > r.start_time) {
            return Err(format!(
                "`run.end_time` ({}) must be finite and after `run.start_time` ({})",
                r.end_time, r.start_time
            ));
        }
        if r.write_every == 0 {
            return Err("`run.write_every` must be at least 1".to_string());
        }
        if let Some(o) = &self.obstacle {
            if o.subdivisions == 0 || o.subdivisions > 64 {
                return Err(format!(
                    "`obstacle.subdivisions` must be between 1 and 64, got {}",
                    o.subdivisions
                ));
            }
            o.geometry().map_err(|e| format!("`obstacle`: {e}"))?;
        }
        self.fluid.validate()
    }
}

impl RunConfig {
    /// Read and check a config file; errors name the file and the key.
    pub fn from_file(path: &Path) -> Result<RunConfig, FluidError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| FluidError::Config(format!("cannot read {}: {e}", path.display())))?;
        let cfg: RunConfig = toml::from_str(&text)
            .map_err(|e| FluidError::Config(format!("{}: {e}", path.display())))?;
        cfg.validate()
            .map_err(|e| FluidError::Config(format!("{}: {e}", path.display())))?;
        Ok(cfg)
    }
}

/// How the set-up fixes the levels its equations leave open, for `check`'s
/// summary; or the refusal of one that leaves a level free.
///
/// The pressure of a closed domain (no outflow boundary) is fixed by the
/// solver itself (one node, then reported with zero mean). A steady energy
/// equation has no storage, so without a prescribed temperature somewhere
/// its matrix takes constants to zero: a standalone run needs a temperature
/// boundary or an obstacle with a temperature. In a coupled run
/// (`coupled`) the solid's thermal penalty holds the temperature where it
/// overlaps the grid, so nothing is missing there.
pub fn levels(
    cfg: &RunConfig,
    solver: &FluidSolver,
    coupled: bool,
) -> Result<Vec<&'static str>, String> {
    let mut notes = vec![if solver.pins_pressure() {
        "pressure: fixed by its mean, no outflow boundary"
    } else {
        "pressure: level set by the outflow boundary"
    }];
    if cfg.fluid.time.scheme == Scheme::Steady && !solver.prescribes_temperature() {
        let obstacle = cfg
            .obstacle
            .as_ref()
            .is_some_and(|o| o.temperature.is_some());
        if coupled {
            notes.push("temperature: steady, held by the solid's thermal penalty where it overlaps (no temperature boundary)");
        } else if obstacle {
            notes.push("temperature: steady, held by the obstacle's thermal penalty (no temperature boundary)");
        } else {
            return Err(
                "the steady energy equation (`fluid.time.scheme = \"steady\"`) has no temperature \
                 condition, so its temperature is fixed only up to a constant: add `temperature = \
                 ...` to a `[fluid.boundary.<name>]`, give the `[obstacle]` a `temperature`, or \
                 choose `scheme = \"euler\"` or `\"bdf2\"`, whose heat storage holds it"
                    .into(),
            );
        }
    }
    Ok(notes)
}

/// `tfsi-fluid check`: read the config, build the mesh and the solver and
/// refuse a singular set-up ([`levels`]; `coupled`: as the participant of a
/// coupled run). Returns a one-line summary.
pub fn check_file(path: &Path, coupled: bool) -> Result<String, FluidError> {
    let cfg = RunConfig::from_file(path)?;
    let base = path.parent().unwrap_or(Path::new("."));
    let mesh = cfg.mesh.load(base)?;
    let solver = FluidSolver::new(cfg.fluid.clone(), &mesh)?;
    let notes = levels(&cfg, &solver, coupled)
        .map_err(|e| FluidError::Config(format!("{}: {e}", path.display())))?;
    Ok(format!(
        "{} nodes, {} momentum unknowns; {}",
        solver.n_nodes(),
        solver.n_momentum_unknowns(),
        notes.join("; ")
    ))
}

/// What a finished run did.
#[derive(Debug, Clone)]
pub struct RunSummary {
    pub steps: u64,
    pub final_time: f64,
    pub outputs: usize,
    pub pvd: PathBuf,
    pub wall_seconds: f64,
}

/// Run a standalone case: build the mesh and solver, penalise the obstacle
/// (if any), march to `end_time` and write `fluid.pvd` + `fluid/` under the
/// output directory (`output` overrides the config's, which is relative to
/// the config file). The initial state is written first and each written
/// step is complete on disk before the next is solved, so a failing step
/// leaves every earlier output readable.
pub fn run_file(path: &Path, output: Option<&Path>) -> Result<RunSummary, FluidError> {
    let start = Instant::now();
    let cfg = RunConfig::from_file(path)?;
    let base = path.parent().unwrap_or(Path::new("."));
    let mesh = cfg.mesh.load(base)?;
    let mut solver = FluidSolver::new(cfg.fluid.clone(), &mesh)?;
    levels(&cfg, &solver, false)
        .map_err(|e| FluidError::Config(format!("{}: {e}", path.display())))?;
    solver.set_time(cfg.run.start_time);
    tracing::info!(
        "fluid: {} cells, {} velocity/temperature nodes, {} momentum unknowns",
        mesh.n_cells(),
        solver.n_nodes(),
        solver.n_momentum_unknowns()
    );
    let obstacle = match &cfg.obstacle {
        Some(o) => {
            let shape = o.geometry().map_err(FluidError::Config)?;
            let w = region_weights(solver.space(), &shape, o.subdivisions);
            let area: f64 = w.iter().sum();
            tracing::info!("fluid: obstacle {shape:?} covers {area:.6e} m^2 of the grid");
            Some((o.clone(), w))
        }
        None => None,
    };
    let penalty_at = |solver: &FluidSolver, t: f64| -> PenaltyData {
        match &obstacle {
            Some((o, w)) => {
                obstacle_penalty(solver.space(), w, &o.velocity, o.temperature.as_ref(), t)
            }
            None => PenaltyData::none(solver.n_nodes()),
        }
    };
    let dir = match output {
        Some(d) => d.to_path_buf(),
        None if cfg.run.output.is_absolute() => cfg.run.output.clone(),
        None => base.join(&cfg.run.output),
    };
    let pvd = dir.join("fluid.pvd");
    let mut writer = PvdWriter::new(&pvd)?;
    // The initial state carries the obstacle's fraction too.
    let initial = penalty_at(&solver, cfg.run.start_time);
    solver.set_penalty_for_output(initial)?;
    solver.write_output(&mut writer)?;
    let dt = cfg.run.dt;
    let end = cfg.run.end_time;
    let mut steps = 0u64;
    while solver.time() < end - 1e-9 * dt {
        let h = dt.min(end - solver.time());
        let penalty = penalty_at(&solver, solver.time() + h);
        let report = solver.advance(h, &penalty)?;
        steps += 1;
        tracing::info!(
            "fluid: step {} t = {:.6e} s, {} Picard iterations (residual {:.1e}), {:.3} s",
            report.step,
            report.time,
            report.picard_iterations,
            report.momentum_residual,
            report.total_seconds
        );
        let last = solver.time() >= end - 1e-9 * dt;
        if steps.is_multiple_of(cfg.run.write_every as u64) || last {
            solver.write_output(&mut writer)?;
        }
    }
    Ok(RunSummary {
        steps,
        final_time: solver.time(),
        outputs: writer.len(),
        pvd,
        wall_seconds: start.elapsed().as_secs_f64(),
    })
}
