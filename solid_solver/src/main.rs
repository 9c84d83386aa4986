use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Thermo-elastic solid solver of the TFSI tool.
#[derive(Parser)]
#[command(name = "tfsi-solid", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Solve a solid problem on its own and write VTU/PVD output.
    Run {
        /// The solid config (TOML).
        config: PathBuf,
        /// Output directory (default: `output.directory` of the config).
        #[arg(long)]
        output: Option<PathBuf>,
    },
    /// Validate a solid config and its mesh without solving.
    Check {
        /// The solid config (TOML).
        config: PathBuf,
    },
    /// Take part in a coupled run (started by `coordinator up`; reads
    /// TFSI_ZENOH_CONNECT, TFSI_RUN and TFSI_PARTICIPANT from the environment).
    Participant {
        /// The solid config (TOML), written by the coordinator from [solid].
        config: PathBuf,
        /// Directory for solid.pvd and solid/*.vtu.
        #[arg(long)]
        output: PathBuf,
    },
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_target(false)
        .without_time()
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run { config, output } => tfsi_solid::standalone::run(&config, output).map(|_| ()),
        Command::Check { config } => tfsi_solid::standalone::check(&config).map(|summary| {
            println!("{}: {summary}", config.display());
        }),
        Command::Participant { config, output } => participant(&config, &output),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn participant(
    config: &std::path::Path,
    output: &std::path::Path,
) -> Result<(), tfsi_solid::SolidError> {
    use tfsi_protocol::{ENV_PARTICIPANT, ENV_RUN};
    let protocol =
        |e: tfsi_protocol::ProtocolError| tfsi_solid::SolidError::Protocol(e.to_string());
    let run = std::env::var(ENV_RUN).map_err(|_| {
        tfsi_solid::SolidError::Protocol(format!("{ENV_RUN} is not set (the coordinator sets it)"))
    })?;
    let name = std::env::var(ENV_PARTICIPANT).unwrap_or_else(|_| "solid".to_string());
    // Register first; the initial output is written while the coordinator
    // builds the transfer.
    let setup = tfsi_solid::participant::SolidSetup::new(config, output, &run, &name)?;
    let options = tfsi_protocol::ServeOptions::from_env().map_err(protocol)?;
    let (summary, solver) =
        tfsi_protocol::serve_staged(&options, &run, &name, setup).map_err(protocol)?;
    tracing::info!(
        "solid: finished after {} advances, {} commits",
        summary.advances,
        summary.commits
    );
    // The process exits next: the OS takes its memory back at once (the
    // output is written and closed already).
    std::mem::forget(solver);
    Ok(())
}
