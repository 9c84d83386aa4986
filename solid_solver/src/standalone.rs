//! `tfsi-solid run`: a solid problem on its own, from config to VTU/PVD.

use std::path::{Path, PathBuf};

use tracing::info;

use crate::config::SolidConfig;
use crate::output::SolidWriter;
use crate::solver::{ExternalLoads, SolidSolver, State};
use crate::SolidError;

/// Run the config at `path`; output goes to `output` if given, else to the
/// config's `output.directory` (relative to the config file). Returns the
/// final state.
pub fn run(path: &Path, output: Option<PathBuf>) -> Result<State, SolidError> {
    let config = SolidConfig::from_file(path)?;
    let base = path.parent().unwrap_or(Path::new("."));
    let mesh = config.mesh.load(base)?;
    let out_dir = output.unwrap_or_else(|| base.join(&config.output.directory));
    info!(
        "solid: {} nodes, {} cells ({}D), analysis {:?}, dt {} s, end {} s",
        mesh.n_points(),
        mesh.n_cells(),
        mesh.dim,
        config.time.analysis,
        config.time.dt,
        config.time.end_time
    );
    let every = config.output.every;
    let dt = config.time.dt;
    let end = config.time.end_time;
    let mut solver = SolidSolver::new(config, mesh)?;
    let mut writer = SolidWriter::new(&out_dir)?;
    writer.write(solver.mesh(), solver.coefficients(), solver.state())?;
    let n_steps = (end / dt - 1e-9).ceil().max(0.0) as usize;
    let loads = ExternalLoads::default();
    for step in 1..=n_steps {
        let started = std::time::Instant::now();
        solver.solve_step(dt, &loads)?;
        solver.commit()?;
        let last = step == n_steps;
        if last || (every > 0 && step.is_multiple_of(every)) {
            writer.write(solver.mesh(), solver.coefficients(), solver.state())?;
        }
        info!(
            "step {step}/{n_steps}  t = {:.6e} s  ({:.3} s)",
            solver.state().time,
            started.elapsed().as_secs_f64()
        );
    }
    info!("output written to {}", out_dir.display());
    Ok(solver.state().clone())
}

/// Validate a config and its mesh (boundary names, dimensions, materials)
/// without solving; returns a one-line summary.
pub fn check(path: &Path) -> Result<String, SolidError> {
    let config = SolidConfig::from_file(path)?;
    let base = path.parent().unwrap_or(Path::new("."));
    let mesh = config.mesh.load(base)?;
    let summary = format!(
        "ok: {} nodes, {} cells ({}D), analysis {:?}",
        mesh.n_points(),
        mesh.n_cells(),
        mesh.dim,
        config.time.analysis
    );
    SolidSolver::new(config, mesh)?;
    Ok(summary)
}
