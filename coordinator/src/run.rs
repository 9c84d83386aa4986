//! `coordinator up`: prepare the run directory, launch the participants,
//! wait for them to register, build the transfer, run the coupling loop and
//! shut everyone down, cleanly or after a failure.
//!
//! Run directory (DESIGN §9):
//!
//! ```text
//! DIR/tfsi.toml         the config as given
//! DIR/solid.toml        [solid] with the run's time, output and overlap data
//! DIR/fluid.toml        [fluid] in the built-in fluid's format
//! DIR/fluid_case/       or: the prepared OpenFOAM case (backend = "openfoam")
//! DIR/run.mcap          the full record
//! DIR/steps.csv         one row per accepted step
//! DIR/solid.pvd, DIR/solid/, DIR/fluid.pvd, DIR/fluid/
//! DIR/logs/<participant>.log
//! ```

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use tfsi_protocol::{
    Coordinator, CoordinatorOptions, FunctionSpace, NetworkConfig as ZenohNetwork, ProtocolError,
    Register, ENV_CONNECT, ENV_PARTICIPANT, ENV_RUN,
};

use crate::config::{CaseConfig, Launch};
use crate::coupling::{
    Coupling, CouplingError, CouplingSettings, Positions, Progress, RemotePeer, RunSummary,
    SolidState,
};
use crate::launch::{find_executable, ChildProcess, LaunchError};
use crate::openfoam::FoamFluid;
use crate::record::{Recorder, StepsCsv};
use crate::transfer::{FluidDomain, FluidSpace, Transfer};

#[derive(Debug, thiserror::Error)]
pub enum UpError {
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error("{0}")]
    Case(String),
    #[error(transparent)]
    Launch(#[from] LaunchError),
    #[error("{message}")]
    Participant { message: String },
    #[error(transparent)]
    Coupling(#[from] CouplingError),
    #[error("record: {0}")]
    Record(#[from] crate::record::RecordError),
    #[error(transparent)]
    OpenFoam(#[from] crate::openfoam::OpenFoamError),
}

/// Options of `coordinator up`.
#[derive(Debug, Clone, Default)]
pub struct UpOptions {
    pub config: PathBuf,
    /// Overrides `[run] output`.
    pub output: Option<PathBuf>,
    /// No progress bar (logs only).
    pub quiet: bool,
}

/// The prepared run directory and participant configs.
pub struct Prepared {
    pub config: CaseConfig,
    pub dir: PathBuf,
    pub solid_config: PathBuf,
    /// The built-in fluid's config file, or the prepared OpenFOAM case folder.
    pub fluid_config: PathBuf,
    /// Set for `backend = "openfoam"`.
    pub openfoam: Option<OpenFoamLaunch>,
}

/// How the OpenFOAM fluid is started.
#[derive(Debug, Clone)]
pub struct OpenFoamLaunch {
    /// adapters/openfoam (scripts).
    pub adapter: PathBuf,
    pub fluid: FoamFluid,
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> UpError {
    UpError::Case(format!("{}: {e}", path.display()))
}

/// Make relative file paths in a `mesh` table absolute (they are relative to
/// the case file, but participant configs live in the run directory).
fn absolute_mesh_file(table: &mut toml::Table, case_dir: &Path) {
    if let Some(toml::Value::Table(mesh)) = table.get_mut("mesh") {
        if let Some(toml::Value::String(file)) = mesh.get_mut("file") {
            let p = Path::new(file.as_str());
            if p.is_relative() {
                *file = case_dir.join(p).display().to_string();
            }
        }
    }
}

/// The value at a dotted path of nested tables.
fn lookup<'a>(table: &'a toml::Table, path: &[&str]) -> Option<&'a toml::Value> {
    let mut v = table.get(path[0])?;
    for key in &path[1..] {
        v = v.as_table()?.get(*key)?;
    }
    Some(v)
}

fn number(table: &toml::Table, path: &[&str]) -> Option<f64> {
    let v = lookup(table, path)?;
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

/// Read the config, create the run directory and write the participants'
/// configs into it.
pub fn prepare(config_path: &Path, output: Option<&Path>) -> Result<Prepared, UpError> {
    let config = CaseConfig::from_file(config_path)?;
    let case_dir = config_path
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    let case_dir = case_dir.canonicalize().unwrap_or(case_dir);
    let dir = match output {
        Some(d) => d.to_path_buf(),
        None => case_dir.join(&config.run.output),
    };
    std::fs::create_dir_all(dir.join("logs")).map_err(|e| io_err(&dir, e))?;
    let dir = dir.canonicalize().unwrap_or(dir);
    std::fs::copy(config_path, dir.join("tfsi.toml")).map_err(|e| io_err(config_path, e))?;

    let fluid_density = number(&config.fluid, &["material", "density"]);
    let fluid_specific_heat = number(&config.fluid, &["material", "specific_heat"]);
    let fluid_conductivity = number(&config.fluid, &["material", "conductivity"]);

    // Solid: the run's clock and output, and the overlap data of the fluid.
    let mut solid = config.solid.clone();
    absolute_mesh_file(&mut solid, &case_dir);
    let time = solid
        .entry("time")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    let time = time
        .as_table_mut()
        .ok_or_else(|| UpError::Case("`solid.time` must be a table".into()))?;
    if time.contains_key("dt") || time.contains_key("end_time") {
        return Err(UpError::Case(
            "`solid.time.dt` and `solid.time.end_time` come from [run]; remove them from [solid.time]".into(),
        ));
    }
    time.insert("dt".into(), config.run.dt.into());
    time.insert("end_time".into(), config.run.end_time.into());
    let mut out = toml::Table::new();
    out.insert("directory".into(), dir.display().to_string().into());
    out.insert("every".into(), (config.run.write_every as i64).into());
    solid.insert("output".into(), out.into());
    if !solid.contains_key("overlap") {
        if let (Some(rho), Some(c), Some(k)) =
            (fluid_density, fluid_specific_heat, fluid_conductivity)
        {
            let mut overlap = toml::Table::new();
            overlap.insert("fluid_density".into(), rho.into());
            overlap.insert("fluid_specific_heat".into(), c.into());
            overlap.insert("fluid_conductivity".into(), k.into());
            solid.insert("overlap".into(), overlap.into());
        }
    }
    // The overlap's heat storage is taken out once: by the solid
    // (subtract_heat_capacity) or by the fluid (heat_storage = false).
    let flag = |t: &toml::Table, path: &[&str]| lookup(t, path).and_then(|v| v.as_bool());
    if flag(&config.fluid, &["overlap", "heat_storage"]) == Some(false)
        && flag(&solid, &["overlap", "subtract_heat_capacity"]) == Some(true)
    {
        return Err(UpError::Case(
            "`fluid.overlap.heat_storage = false` and `solid.overlap.subtract_heat_capacity = true` both remove the water's heat storage in the overlap; keep one".into(),
        ));
    }
    // With the interface heat exchange the water inside the solid neither
    // conducts nor stores heat: the solid keeps its own conductivity.
    if config.interface_heat_exchange() {
        if flag(&solid, &["overlap", "subtract_conduction"]) == Some(true) {
            return Err(UpError::Case(
                "`solid.overlap.subtract_conduction = true` subtracts the water's conduction in the overlap, but with `fluid.overlap.heat_exchange = \"interface\"` the water does not conduct there; remove it".into(),
            ));
        }
        if let Some(toml::Value::Table(overlap)) = solid.get_mut("overlap") {
            overlap.insert("subtract_conduction".into(), false.into());
        }
    }
    let solid_config = dir.join("solid.toml");
    write_toml(&solid_config, &solid)?;

    // Fluid (built-in): [run] + [mesh] + [fluid] in the fluid's own format.
    let mut fluid_config = dir.join("fluid.toml");
    let mut openfoam = None;
    if config.fluid_backend() == "builtin" {
        let mut fluid = config.fluid.clone();
        fluid.remove("backend");
        absolute_mesh_file(&mut fluid, &case_dir);
        let mesh = fluid
            .remove("mesh")
            .ok_or_else(|| UpError::Case("`fluid.mesh` is missing (the fluid grid)".into()))?;
        if let Some(eps) = number(&fluid, &["penalty_relaxation_time"]) {
            if eps != config.coupling.penalty_relaxation_time {
                return Err(UpError::Case(format!(
                    "`fluid.penalty_relaxation_time` ({eps}) differs from `coupling.penalty_relaxation_time` ({}); set it once, in [coupling]",
                    config.coupling.penalty_relaxation_time
                )));
            }
        }
        fluid.insert(
            "penalty_relaxation_time".into(),
            config.coupling.penalty_relaxation_time.into(),
        );
        let mut run = toml::Table::new();
        run.insert("dt".into(), config.run.dt.into());
        run.insert("end_time".into(), config.run.end_time.into());
        run.insert("output".into(), dir.display().to_string().into());
        run.insert("write_every".into(), (config.run.write_every as i64).into());
        let mut doc = toml::Table::new();
        doc.insert("run".into(), run.into());
        doc.insert("mesh".into(), mesh);
        doc.insert("fluid".into(), fluid.into());
        write_toml(&fluid_config, &doc)?;
    } else {
        // OpenFOAM: the template prepared into DIR/fluid_case with the run's
        // dt, eps and material.
        let adapter = crate::openfoam::adapter_dir()?;
        let fluid = FoamFluid::from_config(&config.fluid, &case_dir, &adapter)?;
        fluid_config = dir.join("fluid_case");
        fluid.prepare_case(
            &adapter,
            &fluid_config,
            &config.run,
            config.coupling.penalty_relaxation_time,
            &dir.join("logs").join("fluid-prepare.log"),
        )?;
        openfoam = Some(OpenFoamLaunch { adapter, fluid });
    }
    Ok(Prepared {
        config,
        dir,
        solid_config,
        fluid_config,
        openfoam,
    })
}

fn write_toml(path: &Path, table: &toml::Table) -> Result<(), UpError> {
    let text = toml::to_string_pretty(table).map_err(|e| io_err(path, e))?;
    std::fs::write(path, text).map_err(|e| io_err(path, e))
}

/// A unique run id: the case name, the process id and the start time.
fn run_id(name: &str) -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis())
        .unwrap_or(0);
    format!("{name}-{}-{secs}", std::process::id())
}

/// Turn a protocol error into one message naming the participant and its log.
fn explain(e: ProtocolError, children: &mut [ChildProcess]) -> UpError {
    let who = e.participant().map(str::to_string);
    let mut message = e.to_string();
    if let Some(name) = who {
        if let Some(c) = children.iter_mut().find(|c| c.name == name) {
            let status = c
                .wait_for(Duration::from_millis(500))
                .map(|s| format!("; its process exited ({s})"))
                .unwrap_or_default();
            message = format!(
                "{message}{status}\n  log: {}\n  last lines:\n{}",
                c.log.display(),
                indent(&c.log_tail(12))
            );
        }
    }
    UpError::Participant { message }
}

fn indent(text: &str) -> String {
    text.lines()
        .map(|l| format!("    {l}"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// Run a coupled case end to end.
pub fn up(options: &UpOptions) -> Result<(RunSummary, PathBuf), UpError> {
    let prepared = prepare(&options.config, options.output.as_deref())?;
    let cfg = &prepared.config;
    let dir = &prepared.dir;
    let run = run_id(&cfg.run.name);
    tracing::info!("run `{run}` in {}", dir.display());

    let network = ZenohNetwork {
        listen: cfg.network.listen.clone(),
        ..Default::default()
    };
    let coordinator = Coordinator::open(
        &run,
        &CoordinatorOptions {
            network,
            ..Default::default()
        },
    )
    .map_err(|e| UpError::Participant {
        message: e.to_string(),
    })?;
    let connect = coordinator.connect_env();

    // The OpenFOAM adapter is built (first run: minutes) before anything
    // starts, so the registration timeout need not allow for it.
    if let Some(foam) = &prepared.openfoam {
        let log = dir.join("logs").join("openfoam-build.log");
        tracing::info!(
            "checking the OpenFOAM adapter library (adapters/openfoam/build.sh, log {})",
            log.display()
        );
        crate::openfoam::ensure_built(&foam.adapter, &log, foam.fluid.solid_dilatation())?;
    }

    let mut children: Vec<ChildProcess> = Vec::new();
    let commands = participant_commands(&prepared);
    match cfg.network.launch {
        Launch::Spawn => {
            for (name, program, args) in commands {
                let exe = match program {
                    Program::Builtin(p) => find_executable(p)?,
                    Program::Script(p) => p,
                };
                let mut env = vec![
                    (ENV_CONNECT.to_string(), connect.clone()),
                    (ENV_RUN.to_string(), run.clone()),
                    (ENV_PARTICIPANT.to_string(), name.to_string()),
                ];
                if let (Some(split), "fluid") = (openfoam_split(&prepared), name) {
                    env.push(("TFSI_OPENFOAM_SPLIT".to_string(), split));
                }
                if let (Some(_), "fluid") = (&prepared.openfoam, name) {
                    // The adapter writes DIR/fluid.pvd as the built-in fluid does.
                    env.push((
                        crate::openfoam::ENV_FLUID_OUTPUT.to_string(),
                        dir.display().to_string(),
                    ));
                }
                let log = dir.join("logs").join(format!("{name}.log"));
                let child = ChildProcess::spawn(name, &exe, &args, &env, &log)?;
                tracing::info!(
                    "started {name} (pid {}), log {}",
                    child.pid(),
                    log.display()
                );
                children.push(child);
            }
        }
        Launch::Manual => {
            let lines: Vec<String> = commands
                .iter()
                .map(|(name, program, args)| {
                    let program = match program {
                        Program::Builtin(p) => p.to_string(),
                        Program::Script(p) => p.display().to_string(),
                    };
                    let args: Vec<String> =
                        args.iter().map(|a| a.to_string_lossy().to_string()).collect();
                    let mut split = match (openfoam_split(&prepared), *name) {
                        (Some(split), "fluid") => format!("TFSI_OPENFOAM_SPLIT='{split}' "),
                        _ => String::new(),
                    };
                    if let (Some(_), "fluid") = (&prepared.openfoam, *name) {
                        split += &format!(
                            "{}='{}' ",
                            crate::openfoam::ENV_FLUID_OUTPUT,
                            dir.display()
                        );
                    }
                    format!(
                        "  {ENV_CONNECT}={connect} {ENV_RUN}={run} {ENV_PARTICIPANT}={name} {split}{program} {}",
                        args.join(" ")
                    )
                })
                .collect();
            eprintln!(
                "waiting for participants; start them with\n{}",
                lines.join("\n")
            );
        }
    }

    let result = drive(&coordinator, cfg, dir, &mut children, options.quiet);
    // Shut down: a clean finish, or after a failure everyone still alive.
    let reason = if result.is_ok() {
        "run complete"
    } else {
        "run aborted"
    };
    let finishing = Instant::now();
    let mut outputs = Vec::new();
    for (name, r) in coordinator.finish_all_timed(
        reason,
        Duration::from_secs(if result.is_ok() { 60 } else { 3 }),
    ) {
        match r {
            Ok(seconds) => outputs.push(format!("{name} {seconds:.3} s")),
            Err(e) => {
                if result.is_ok() {
                    tracing::warn!("finish of {name}: {e}");
                }
            }
        }
    }
    tracing::info!(
        "finished in {:.3} s (participants' last output: {})",
        finishing.elapsed().as_secs_f64(),
        outputs.join(", ")
    );
    let exiting = Instant::now();
    // After a failure a participant may be hung (not answering finish):
    // do not wait long for it.
    let grace = Duration::from_secs(if result.is_ok() { 10 } else { 2 });
    for c in &mut children {
        if c.wait_for(grace).is_none() {
            if c.name == "fluid" && prepared.openfoam.is_some() {
                // SIGKILL of the script would orphan the solver: let the
                // script forward a SIGTERM first.
                tracing::warn!("fluid (OpenFOAM) did not exit after finish; terminating it");
                crate::openfoam::terminate(c.pid());
                if c.wait_for(Duration::from_secs(5)).is_some() {
                    continue;
                }
            }
            tracing::warn!("{} did not exit after finish; killing it", c.name);
            c.kill();
        }
    }
    tracing::info!(
        "participants exited {:.3} s after finish",
        exiting.elapsed().as_secs_f64()
    );
    let _ = coordinator.close();
    result.map(|s| (s, dir.clone()))
}

/// `[fluid] decomposition` as run_participant.sh reads it, "(nx ny nz)".
fn openfoam_split(prepared: &Prepared) -> Option<String> {
    let fluid = &prepared.openfoam.as_ref()?.fluid;
    let d = fluid.decomposition.filter(|_| fluid.processes > 1)?;
    Some(format!("({} {} {})", d[0], d[1], d[2]))
}

/// What starts a participant: a binary of this build (found next to the
/// coordinator or on PATH) or a script by path.
enum Program {
    Builtin(&'static str),
    Script(PathBuf),
}

/// Program and arguments of each participant: the built-in solvers, or the
/// OpenFOAM adapter's run_participant.sh on the prepared case.
fn participant_commands(prepared: &Prepared) -> Vec<(&'static str, Program, Vec<OsString>)> {
    let dir = &prepared.dir;
    let builtin_args = |config: &Path| -> Vec<OsString> {
        vec![
            "participant".into(),
            config.as_os_str().to_owned(),
            "--output".into(),
            dir.as_os_str().to_owned(),
        ]
    };
    let fluid = match &prepared.openfoam {
        None => (
            Program::Builtin("tfsi-fluid"),
            builtin_args(&prepared.fluid_config),
        ),
        Some(foam) => (
            Program::Script(foam.adapter.join("run_participant.sh")),
            vec![
                prepared.fluid_config.as_os_str().to_owned(),
                foam.fluid.processes.to_string().into(),
            ],
        ),
    };
    vec![
        (
            "solid",
            Program::Builtin("tfsi-solid"),
            builtin_args(&prepared.solid_config),
        ),
        ("fluid", fluid.0, fluid.1),
    ]
}

fn drive(
    coordinator: &Coordinator,
    cfg: &CaseConfig,
    dir: &Path,
    children: &mut [ChildProcess],
    quiet: bool,
) -> Result<RunSummary, UpError> {
    // Registration, watching the processes meanwhile.
    let deadline = Instant::now() + Duration::from_secs_f64(cfg.network.register_timeout);
    let names = ["solid", "fluid"];
    let regs: Vec<Register> = loop {
        match coordinator.wait_for_registrations(&names, Duration::from_millis(250)) {
            Ok(r) => break r,
            Err(ProtocolError::Timeout { .. }) if Instant::now() < deadline => {
                for c in children.iter_mut() {
                    if let Some(status) = c.exited() {
                        return Err(UpError::Participant {
                            message: format!(
                                "participant `{}` exited ({status}) before registering\n  log: {}\n  last lines:\n{}",
                                c.name,
                                c.log.display(),
                                indent(&c.log_tail(12))
                            ),
                        });
                    }
                }
            }
            Err(e) => return Err(explain(e, children)),
        }
    };
    let (solid_reg, fluid_reg) = (&regs[0], &regs[1]);
    // Their own work so far; a participant that registers early reports the
    // rest with its first advance.
    tracing::info!(
        "both registered; set-up before registering: solid {:.3} s, fluid {:.3} s",
        solid_reg.setup_seconds,
        fluid_reg.setup_seconds
    );
    let solid_mesh = solid_reg
        .mesh
        .to_mesh("solid")
        .map_err(|e| explain(e, children))?;
    let fluid_mesh = fluid_reg
        .mesh
        .to_mesh("fluid")
        .map_err(|e| explain(e, children))?;
    if solid_mesh.dim != fluid_mesh.dim {
        return Err(UpError::Case(format!(
            "the solid mesh is {}D but the fluid mesh is {}D",
            solid_mesh.dim, fluid_mesh.dim
        )));
    }
    let initial = initial_solid_state(solid_reg, &solid_mesh).map_err(|e| explain(e, children))?;

    let transfer = Transfer::new(
        FluidDomain::Mesh(&fluid_mesh),
        &solid_mesh,
        cfg.transfer_options(match fluid_reg.space {
            FunctionSpace::Nodal => FluidSpace::Nodal,
            FunctionSpace::Cell => FluidSpace::CellConstant,
        }),
    )
    .map_err(CouplingError::from)?;
    let stats = transfer.stats();
    tracing::info!(
        "transfer: {} intersecting cell pairs, overlap {:.6e} m^{}, built in {:.3} s",
        stats.intersecting_pairs,
        transfer.weight().iter().sum::<f64>(),
        solid_mesh.dim,
        stats.seconds
    );

    let recording = Instant::now();
    let mut recorder = Recorder::create(&dir.join("run.mcap"))?;
    let toml_text = std::fs::read_to_string(dir.join("tfsi.toml")).unwrap_or_default();
    recorder.config(&toml_text)?;
    recorder.mesh("solid", &solid_mesh, "nodal")?;
    recorder.mesh(
        "fluid",
        &fluid_mesh,
        match fluid_reg.space {
            FunctionSpace::Nodal => "nodal",
            FunctionSpace::Cell => "cell",
        },
    )?;
    let mut csv = StepsCsv::create(&dir.join("steps.csv"))?;
    tracing::info!(
        "record started (config and meshes) in {:.3} s",
        recording.elapsed().as_secs_f64()
    );

    let fluid_density = number(&cfg.fluid, &["material", "density"])
        .ok_or_else(|| UpError::Case("`fluid.material.density` is missing".into()))?;
    let fluid_specific_heat = number(&cfg.fluid, &["material", "specific_heat"])
        .ok_or_else(|| UpError::Case("`fluid.material.specific_heat` is missing".into()))?;
    let timeout = Duration::from_secs_f64(cfg.network.advance_timeout);
    // A participant may finish its set-up after registering: its first
    // advance may take the registration's allowance on top.
    let setup_timeout = Duration::from_secs_f64(cfg.network.register_timeout);
    let mut fluid = RemotePeer {
        handle: coordinator
            .participant("fluid")
            .map_err(|e| explain(e, children))?,
        timeout,
        setup_timeout,
    };
    let mut solid = RemotePeer {
        handle: coordinator
            .participant("solid")
            .map_err(|e| explain(e, children))?,
        timeout,
        setup_timeout,
    };
    let settings = CouplingSettings {
        dim: solid_mesh.dim,
        dt: cfg.run.dt,
        end_time: cfg.run.end_time,
        min_dt: cfg.run.min_dt(),
        on_unconverged: cfg.coupling.on_unconverged,
        max_iterations: cfg.coupling.max_iterations,
        tolerance: cfg.coupling.tolerance,
        absolute_tolerance: cfg.coupling.absolute_tolerance,
        acceleration: cfg.coupling.acceleration.clone(),
        penalty_relaxation_time: cfg.coupling.penalty_relaxation_time,
        fluid_density,
        fluid_specific_heat,
        heat_distribution: cfg.coupling.heat_distribution,
        interface_heat: cfg.interface_heat_exchange(),
        reference_temperature: initial.temperature.iter().sum::<f64>()
            / initial.temperature.len().max(1) as f64,
        temperature_bounds_tolerance: cfg.coupling.temperature_bounds_tolerance,
    };
    let bar = progress_bar(settings.nominal_steps(), quiet);
    let mut coupling = Coupling {
        settings,
        transfer,
        fluid: &mut fluid,
        solid: &mut solid,
        recorder: Some(&mut recorder),
        csv: Some(&mut csv),
        positions: Positions {
            fluid: fluid_mesh.points.clone(),
            solid: solid_mesh.points.clone(),
        },
    };
    let result = coupling.run(initial, |p: &Progress| {
        let line = format!(
            "step {}/{}  t = {:.4e} s  dt = {:.3e} s  {} it{}  residual {:.2e}",
            p.step,
            p.n_steps,
            p.time,
            p.dt,
            p.iterations,
            if p.converged { "" } else { " (not converged)" },
            p.residual
        );
        match &bar {
            Some(b) => {
                b.set_length(p.n_steps as u64);
                b.set_position(p.step);
                b.set_message(line);
            }
            None => tracing::info!("{line}"),
        }
    });
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    // Keep what was recorded, whatever happened.
    let finished = recorder.finish();
    let summary = match result {
        Ok(s) => s,
        Err(CouplingError::Protocol(e)) => return Err(explain(e, children)),
        Err(e) => return Err(e.into()),
    };
    finished?;
    Ok(summary)
}

/// The solid's state at t = 0 from its registration.
fn initial_solid_state(
    reg: &Register,
    mesh: &tfsi_mesh::Mesh,
) -> Result<SolidState, ProtocolError> {
    let n = mesh.n_points();
    let dim = mesh.dim;
    let get = |name: &str, c: usize| {
        tfsi_protocol::expect_field(&reg.initial, "solid", name, n, c).map(|f| f.values.clone())
    };
    Ok(SolidState {
        velocity: get("velocity", dim)?,
        temperature: get("temperature", 1)?,
        displacement: get("displacement", dim)?,
    })
}

fn progress_bar(n_steps: usize, quiet: bool) -> Option<indicatif::ProgressBar> {
    use std::io::IsTerminal;
    if quiet || !std::io::stderr().is_terminal() {
        return None;
    }
    let bar = indicatif::ProgressBar::new(n_steps as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} {elapsed_precise} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    Some(bar)
}
