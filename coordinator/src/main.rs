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
        coordinator replay runs/couette/run.mcap\n  coordinator replay runs/couette/run.mcap --export runs/couette/replay\n  \
        coordinator replay runs/couette/run.mcap --redrive fluid\n  \
        coordinator replay runs/couette/run.mcap --redrive fluid --config cases/couette/tfsi_openfoam.toml --tolerance 1e-5"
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
        /// Start this participant alone (from the prepared config next to
        /// the record), feed it the recorded inputs of every recorded
        /// iteration and compare its outputs with the recorded ones; exits
        /// non-zero when a field differs by more than --tolerance.
        #[arg(long, value_name = "PARTICIPANT", value_parser = ["fluid", "solid"])]
        redrive: Option<String>,
        /// Largest accepted difference of a re-driven field, relative to the
        /// field's largest recorded magnitude.
        #[arg(long, default_value_t = 1e-9, requires = "redrive")]
        tolerance: f64,
        /// Where the re-driven participant writes its output and log
        /// (default: <run dir>/redrive/<participant>).
        #[arg(long, value_name = "DIR", requires = "redrive")]
        redrive_output: Option<PathBuf>,
        /// Re-drive the fluid on another backend: the `[fluid]` of this case
        /// file (backend = "openfoam"), fed the recorded solid state through
        /// a transfer to its own mesh, its outputs compared with the
        /// recorded ones averaged over its cells.
        #[arg(long, value_name = "TFSI_TOML", requires = "redrive")]
        config: Option<PathBuf>,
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
    // Exit status 3: the run finished, but steps were accepted unconverged
    // (`on_unconverged = "accept"`), so its numbers need reading with care.
    let mut accepted_unconverged = false;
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
            let mut notes = Vec::new();
            if s.unconverged_steps > 0 {
                notes.push(format!("{} accepted unconverged", s.unconverged_steps));
            }
            if s.uncertain_steps > 0 {
                notes.push(format!(
                    "{} converged with a contraction that leaves the error uncertain",
                    s.uncertain_steps
                ));
            }
            if s.retried_attempts > 0 {
                notes.push(format!(
                    "{} attempts repeated with a smaller dt",
                    s.retried_attempts
                ));
            }
            eprintln!(
                "coordinator: {} steps, {} coupling iterations ({}) in {:.3} s (participants' solves {:.3} s, commits {:.3} s); output in {}",
                s.steps,
                s.iterations,
                if notes.is_empty() {
                    "every step converged".to_string()
                } else {
                    notes.join(", ")
                },
                s.loop_seconds,
                s.participant_seconds,
                s.commit_seconds,
                dir.display()
            );
            accepted_unconverged = s.unconverged_steps > 0;
        })
        .map_err(|e| e.to_string()),
        Command::Check { config } => tfsi_coordinator::check::check(&config).map(|report| {
            println!("{report}");
        }),
        Command::Replay {
            record,
            export,
            redrive,
            tolerance,
            redrive_output,
            config,
        } => replay(
            &record,
            export.as_deref(),
            redrive.map(|p| tfsi_coordinator::redrive::RedriveOptions {
                tolerance,
                output: redrive_output,
                ..tfsi_coordinator::redrive::RedriveOptions::new(&p)
            }),
            config.as_deref(),
        ),
    };
    match result {
        Ok(()) if accepted_unconverged => ExitCode::from(3),
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("coordinator: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn replay(
    path: &std::path::Path,
    export: Option<&std::path::Path>,
    redrive: Option<tfsi_coordinator::redrive::RedriveOptions>,
    backend_config: Option<&std::path::Path>,
) -> Result<(), String> {
    use tfsi_coordinator::record::{export_vtu, summary, RunRecord};
    let record = RunRecord::read(path).map_err(|e| e.to_string())?;
    print!("{}", summary(&record));
    if let Some(dir) = export {
        let files = export_vtu(&record, dir).map_err(|e| e.to_string())?;
        for f in files {
            eprintln!("wrote {}", f.display());
        }
    }
    if let Some(options) = redrive {
        if !(options.tolerance >= 0.0) {
            return Err(format!(
                "--tolerance must be a non-negative number, got {}",
                options.tolerance
            ));
        }
        let report = match backend_config {
            None => tfsi_coordinator::redrive::redrive_with(
                &record,
                &mut tfsi_coordinator::redrive::RecordedInputs {
                    record: &record,
                    participant: options.participant.clone(),
                },
                &options,
            )
            .map_err(|e| e.to_string())?,
            Some(config) => {
                let (report, rebuilt) =
                    tfsi_coordinator::redrive::redrive_openfoam(&record, config, &options)
                        .map_err(|e| e.to_string())?;
                eprintln!(
                    "coupling iterates rebuilt from the record: the recorded fluid's inputs reproduced to {rebuilt:.1e} (relative)"
                );
                report
            }
        };
        println!("\n{report}");
        if !report.passed() {
            return Err(format!(
                "re-driven `{}` does not reproduce its recorded outputs within {:.1e} (relative)",
                report.participant, report.tolerance
            ));
        }
    }
    Ok(())
}
