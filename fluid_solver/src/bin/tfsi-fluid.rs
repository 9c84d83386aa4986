//! `tfsi-fluid`: the built-in fluid as a standalone program.
//!
//! ```text
//! tfsi-fluid run fluid.toml [--output DIR]   march the case, write DIR/fluid.pvd
//! tfsi-fluid check fluid.toml [--coupled]    parse and validate, build the mesh and solver
//! ```

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use tfsi_fluid::run::{check_file, run_file};

#[derive(Parser)]
#[command(
    name = "tfsi-fluid",
    version,
    about = "Built-in incompressible thermal fluid with fictitious-domain penalty"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a standalone case.
    Run {
        /// The case's TOML file.
        config: PathBuf,
        /// Output directory (overrides `run.output`).
        #[arg(long)]
        output: Option<PathBuf>,
    },
    /// Validate a case without running it.
    Check {
        config: PathBuf,
        /// Check it as the participant of a coupled run (what `coordinator
        /// check` asks): the solid's penalty then holds the temperature
        /// where it overlaps, so a steady energy equation needs no
        /// temperature boundary.
        #[arg(long)]
        coupled: bool,
    },
    /// Take part in a coupled run (started by `coordinator up`; reads
    /// TFSI_ZENOH_CONNECT, TFSI_RUN and TFSI_PARTICIPANT from the environment).
    Participant {
        /// The fluid config written by the coordinator from [fluid].
        config: PathBuf,
        /// Directory for fluid.pvd and fluid/*.vtu.
        #[arg(long)]
        output: PathBuf,
    },
}

fn main() -> ExitCode {
    tfsi_fluid::init_logging("info");
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run { config, output } => run_file(&config, output.as_deref()).map(|s| {
            eprintln!(
                "tfsi-fluid: {} steps to t = {:.6e} s in {:.2} s; {} outputs in {}",
                s.steps,
                s.final_time,
                s.wall_seconds,
                s.outputs,
                s.pvd.display()
            );
        }),
        Command::Check { config, coupled } => check_file(&config, coupled).map(|summary| {
            eprintln!("tfsi-fluid: {} is valid ({summary})", config.display());
        }),
        Command::Participant { config, output } => {
            return match participant(&config, &output) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("tfsi-fluid: error: {e}");
                    ExitCode::FAILURE
                }
            }
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("tfsi-fluid: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn participant(config: &std::path::Path, output: &std::path::Path) -> Result<(), String> {
    use tfsi_protocol::{ENV_PARTICIPANT, ENV_RUN};
    let run = std::env::var(ENV_RUN)
        .map_err(|_| format!("{ENV_RUN} is not set (the coordinator sets it)"))?;
    let name = std::env::var(ENV_PARTICIPANT).unwrap_or_else(|_| "fluid".to_string());
    // Register with the coupling mesh first: the solver's set-up (its LU
    // analyses, most of it) then runs while the coordinator builds the
    // transfer (docs/performance.md, "Coupling overhead", session 7).
    let setup = tfsi_fluid::participant::FluidSetup::new(config, output, &run, &name)
        .map_err(|e| e.to_string())?;
    let options = tfsi_protocol::ServeOptions::from_env().map_err(|e| e.to_string())?;
    let (summary, solver) =
        tfsi_protocol::serve_staged(&options, &run, &name, setup).map_err(|e| e.to_string())?;
    tracing::info!(
        "fluid: finished after {} advances, {} commits",
        summary.advances,
        summary.commits
    );
    // The process exits next and the OS takes its memory back at once;
    // freeing the factorisations piece by piece only delays the exit the
    // coordinator waits for. Its output is written and closed already.
    std::mem::forget(solver);
    Ok(())
}
