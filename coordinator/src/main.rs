//! `coordinator`: run, check and replay coupled TFSI simulations.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "coordinator",
    version,
    about = "Couple the thermo-elastic solid and the fluid by the fictitious-domain method",
    long_about = "Couple the thermo-elastic solid and the fluid by the fictitious-domain method.\n\n\
        Typical use:\n  coordinator check cases/couette/tfsi.toml\n  coordinator up cases/couette/tfsi.toml\n  \
        coordinator replay runs/couette/run.mcap\n  coordinator replay runs/couette/run.mcap --export runs/couette/replay"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a coupled case: launch the participants, iterate every step to
    /// convergence, write run.mcap, steps.csv and VTU/PVD output.
    Up {
        /// The case config (tfsi.toml).
        config: PathBuf,
        /// Run directory (default: `[run] output`, relative to the config).
        #[arg(long)]
        output: Option<PathBuf>,
        /// Log lines instead of a progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Validate a case config, including the participants' sections, without running.
    Check {
        /// The case config (tfsi.toml).
        config: PathBuf,
    },
    /// Read a run record: print the per-step summary, export VTU, or re-drive a participant.
    Replay {
        /// The record (run.mcap), complete or truncated.
        record: PathBuf,
        /// Write PVD/VTU series of the accepted iterations to this directory.
        #[arg(long)]
        export: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .with_target(false)
        .without_time()
        .init();
    let cli = Cli::parse();
    let result: Result<(), String> = match cli.command {
        Command::Up {
            config,
            output,
            quiet,
        } => tfsi_coordinator::run::up(&tfsi_coordinator::run::UpOptions {
            config,
            output,
            quiet,
        })
        .map(|(s, dir)| {
            eprintln!(
                "coordinator: {} steps, {} coupling iterations ({} steps not converged) in {:.2} s; output in {}",
                s.steps,
                s.iterations,
                s.unconverged_steps,
                s.loop_seconds,
                dir.display()
            );
        })
        .map_err(|e| e.to_string()),
        Command::Check { config } => tfsi_coordinator::check::check(&config).map(|report| {
            println!("{report}");
        }),
        Command::Replay { record, export } => replay(&record, export.as_deref()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("coordinator: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn replay(path: &std::path::Path, export: Option<&std::path::Path>) -> Result<(), String> {
    use tfsi_coordinator::record::{export_vtu, summary, RunRecord};
    let record = RunRecord::read(path).map_err(|e| e.to_string())?;
    print!("{}", summary(&record));
    if let Some(dir) = export {
        let files = export_vtu(&record, dir).map_err(|e| e.to_string())?;
        for f in files {
            eprintln!("wrote {}", f.display());
        }
    }
    Ok(())
}
