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
        Command::Run { config, output } => tfsi_solid::standalone::run(&config, output),
    };
    match result {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
