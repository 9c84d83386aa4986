//! `[fluid] backend = "openfoam"`: OpenFOAM (buoyantBoussinesqPimpleFoam with
//! the adapter of `adapters/openfoam/`) as the fluid participant.
//!
//! ```toml
//! [fluid]
//! backend = "openfoam"
//! case = "couette"          # a template of foam_cases/, or a folder (relative to this file)
//! processes = 1             # > 1: decomposePar + mpirun -np N
//! decomposition = [1, 2, 1] # subdomains along x, y, z (default: N slabs along x)
//! [fluid.material]          # the built-in fluid's keys, SI
//! density = 1000.0
//! viscosity = 1.0
//! specific_heat = 4200.0
//! conductivity = 0.1
//! [fluid.parameters]        # the template's placeholders (its `defaults` file)
//! NX = 4
//! NY = 21
//! ```
//!
//! `mesh = { file = "grid.msh" }` (any `[mesh]` spec of the built-in fluid,
//! 2D) replaces the template's blockMesh grid: the mesh is written into
//! the prepared case as `constant/polyMesh`, extruded one cell thick, its
//! second-order cells split into first-order ones and its named boundaries
//! the patches (`tfsi_mesh::io::polymesh`). The template's `0/` files must
//! name the same patches.
//!
//! `up` prepares `DIR/fluid_case` with `prepare_case.sh` (dt and end time from
//! [run], eps from [coupling], the material from here), builds the adapter
//! when its library is missing or stale (`build.sh`, output in
//! `DIR/logs/openfoam-build.log`) and spawns `run_participant.sh` as `fluid`
//! with `TFSI_FLUID_OUTPUT=DIR`: the adapter writes `DIR/fluid.pvd` and
//! `DIR/fluid/*.vtu` at the built-in fluid's times (initial state, every
//! `write_every`-th step, the last step).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use serde::Deserialize;

/// Env var naming the adapter folder (with `prepare_case.sh`,
/// `run_participant.sh`, `build.sh`), overriding the search.
pub const ENV_ADAPTER: &str = "TFSI_OPENFOAM_ADAPTER";

/// Env var the adapter reads for the directory of `fluid.pvd` (the run
/// directory); the bridge's `tfsi_openfoam_bridge::ENV_OUTPUT`.
pub const ENV_FLUID_OUTPUT: &str = "TFSI_FLUID_OUTPUT";

/// Placeholders the coordinator sets itself from [run], [coupling] and
/// [fluid.material]; a `[fluid.parameters]` entry must not contradict them.
const DERIVED: [(&str, &str); 13] = [
    ("DT", "[run] dt"),
    ("END_TIME", "[run] end_time"),
    ("EPS", "[coupling] penalty_relaxation_time"),
    ("RHO", "[fluid.material] density"),
    ("CP", "[fluid.material] specific_heat"),
    ("MU", "[fluid.material] viscosity"),
    ("K", "[fluid.material] conductivity"),
    ("NU", "[fluid.material] viscosity / density"),
    (
        "PR",
        "[fluid.material] viscosity, specific_heat, conductivity",
    ),
    ("WRITE_INTERVAL", "[run] write_every"),
    ("HEAT_STORAGE", "[fluid.overlap] heat_storage"),
    ("SOLID_DILATATION", "[fluid.overlap] solid_dilatation"),
    ("APPLICATION", "[fluid.overlap] solid_dilatation"),
];

#[derive(Debug, thiserror::Error)]
pub enum OpenFoamError {
    #[error("`fluid.{key}`: {message}")]
    Config { key: String, message: String },
    #[error("cannot find the OpenFOAM adapter (adapters/openfoam with run_participant.sh); looked in {looked}; set {ENV_ADAPTER} to its folder")]
    AdapterNotFound { looked: String },
    #[error("OpenFOAM template `{template}` not found: neither the folder {as_path} nor foam_cases/{template} in {repo}")]
    TemplateNotFound {
        template: String,
        as_path: String,
        repo: String,
    },
    #[error(
        "preparing the OpenFOAM case from `{template}` failed ({script}):\n{message}\n  log: {log}"
    )]
    Prepare {
        template: String,
        script: String,
        message: String,
        log: String,
    },
    #[error("building the OpenFOAM adapter failed ({script}); read {log}\n  last lines:\n{tail}")]
    Build {
        script: String,
        log: String,
        tail: String,
    },
    #[error("{path}: {reason}")]
    Io { path: String, reason: String },
}

fn config_err(key: &str, message: impl Into<String>) -> OpenFoamError {
    OpenFoamError::Config {
        key: key.to_string(),
        message: message.into(),
    }
}

/// The fluid material in SI units (the built-in fluid's key names).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FoamMaterial {
    /// kg/m^3
    pub density: f64,
    /// Pa s
    pub viscosity: f64,
    /// J/(kg K)
    pub specific_heat: f64,
    /// W/(m K)
    pub conductivity: f64,
}

/// `[fluid]` of an OpenFOAM run, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct FoamFluid {
    /// As written in the config.
    pub template: String,
    /// The template folder it resolves to.
    pub template_dir: PathBuf,
    /// MPI ranks (1: serial).
    pub processes: usize,
    /// Subdomains along x, y, z for `processes > 1` (None: slabs along x;
    /// ignored when serial).
    pub decomposition: Option<[usize; 3]>,
    pub material: FoamMaterial,
    /// Placeholder overrides, NAME -> VALUE, in the config's order.
    pub parameters: Vec<(String, String)>,
    /// `[fluid] mesh` as the polyMesh it becomes: the grid instead of the
    /// template's blockMesh.
    pub polymesh: Option<tfsi_mesh::io::PolyMesh>,
}

/// The z thickness (m) of a polyMesh written from `[fluid] mesh`: any
/// thickness gives the same 2D solution; 5 cm as the blockMesh templates.
const EXTRUSION_THICKNESS: f64 = 0.05;

fn positive(table: &toml::Table, key: &str, full: &str) -> Result<f64, OpenFoamError> {
    let v = table
        .get(key)
        .ok_or_else(|| config_err(full, "is missing"))?;
    let x = v
        .as_float()
        .or_else(|| v.as_integer().map(|i| i as f64))
        .ok_or_else(|| config_err(full, format!("must be a number, got {v}")))?;
    if !(x > 0.0 && x.is_finite()) {
        return Err(config_err(full, format!("must be positive, got {x}")));
    }
    Ok(x)
}

fn parameter_value(name: &str, v: &toml::Value) -> Result<String, OpenFoamError> {
    let key = format!("parameters.{name}");
    match v {
        toml::Value::Integer(i) => Ok(i.to_string()),
        toml::Value::Float(x) if x.is_finite() => Ok(format!("{x:?}")),
        toml::Value::Boolean(b) => Ok(if *b { "yes" } else { "no" }.to_string()),
        toml::Value::String(s) if !s.contains(['\n', '@']) && !s.is_empty() => Ok(s.clone()),
        other => Err(config_err(
            &key,
            format!("must be a number, a boolean or a one-line string without '@', got {other}"),
        )),
    }
}

impl FoamFluid {
    /// Whether `[fluid.overlap] solid_dilatation = true`: the case runs
    /// tfsiBuoyantBoussinesqPimpleFoam.
    pub fn solid_dilatation(&self) -> bool {
        self.parameters
            .iter()
            .any(|(k, v)| k == "SOLID_DILATATION" && v == "yes")
    }

    /// Validate `[fluid]` (unknown keys refused) and resolve the template:
    /// a folder relative to `case_dir` (or absolute), else a name of
    /// `foam_cases/` next to the adapter.
    pub fn from_config(
        fluid: &toml::Table,
        case_dir: &Path,
        adapter: &Path,
    ) -> Result<Self, OpenFoamError> {
        for key in fluid.keys() {
            const KEYS: [&str; 8] = [
                "backend",
                "case",
                "processes",
                "decomposition",
                "material",
                "parameters",
                "overlap",
                "mesh",
            ];
            if !KEYS.contains(&key.as_str()) {
                return Err(config_err(
                    key,
                    "unknown key for backend = \"openfoam\" (expected case, processes, decomposition, material, parameters, overlap, mesh; the boundary conditions are the template's, its grid sized by [fluid.parameters] unless `mesh` gives one)",
                ));
            }
        }
        let template = match fluid.get("case") {
            Some(toml::Value::String(s)) if !s.is_empty() => s.clone(),
            Some(v) => {
                return Err(config_err(
                    "case",
                    format!("must be a template name or a folder, got {v}"),
                ))
            }
            None => {
                return Err(config_err(
                    "case",
                    "is missing: name a foam_cases template (couette, two_blocks, flow_regimes, asperities) or a case folder",
                ))
            }
        };
        let repo = adapter
            .parent()
            .and_then(Path::parent)
            .map(Path::to_path_buf)
            .unwrap_or_default();
        let as_path = case_dir.join(&template);
        let template_dir = if as_path.is_dir() {
            as_path.canonicalize().unwrap_or(as_path)
        } else if !template.contains('/') && repo.join("foam_cases").join(&template).is_dir() {
            repo.join("foam_cases").join(&template)
        } else {
            return Err(OpenFoamError::TemplateNotFound {
                template,
                as_path: as_path.display().to_string(),
                repo: repo.display().to_string(),
            });
        };
        let processes = match fluid.get("processes") {
            None => 1,
            Some(toml::Value::Integer(n)) if *n >= 1 => *n as usize,
            Some(v) => {
                return Err(config_err(
                    "processes",
                    format!("must be a whole number >= 1 (MPI ranks), got {v}"),
                ))
            }
        };
        let decomposition = match fluid.get("decomposition") {
            None => None,
            Some(toml::Value::Array(a)) => {
                let n: Vec<usize> = a
                    .iter()
                    .filter_map(|v| v.as_integer().filter(|&i| i >= 1).map(|i| i as usize))
                    .collect();
                if n.len() != 3 || a.len() != 3 {
                    return Err(config_err(
                        "decomposition",
                        format!("must be three whole numbers >= 1 (subdomains along x, y, z), got {a:?}"),
                    ));
                }
                // Ignored by a serial run, so one file can switch processes.
                if processes > 1 && n.iter().product::<usize>() != processes {
                    return Err(config_err(
                        "decomposition",
                        format!(
                            "{n:?} makes {} subdomains but processes = {processes}",
                            n.iter().product::<usize>()
                        ),
                    ));
                }
                Some([n[0], n[1], n[2]])
            }
            Some(v) => {
                return Err(config_err(
                    "decomposition",
                    format!("must be [nx, ny, nz], got {v}"),
                ))
            }
        };
        let material = match fluid.get("material") {
            Some(toml::Value::Table(m)) => {
                for key in m.keys() {
                    if !["density", "viscosity", "specific_heat", "conductivity"]
                        .contains(&key.as_str())
                    {
                        return Err(config_err(
                            &format!("material.{key}"),
                            "unknown key (expected density, viscosity, specific_heat, conductivity)",
                        ));
                    }
                }
                FoamMaterial {
                    density: positive(m, "density", "material.density")?,
                    viscosity: positive(m, "viscosity", "material.viscosity")?,
                    specific_heat: positive(m, "specific_heat", "material.specific_heat")?,
                    conductivity: positive(m, "conductivity", "material.conductivity")?,
                }
            }
            _ => {
                return Err(config_err(
                    "material",
                    "is missing: a table with density, viscosity, specific_heat, conductivity (SI)",
                ))
            }
        };
        let mut parameters = Vec::new();
        match fluid.get("parameters") {
            None => {}
            Some(toml::Value::Table(p)) => {
                for (name, v) in p {
                    let well_formed = name.starts_with(|c: char| c.is_ascii_uppercase())
                        && name
                            .chars()
                            .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_');
                    if !well_formed {
                        return Err(config_err(
                            &format!("parameters.{name}"),
                            "placeholder names are upper case (A-Z, 0-9, _), as in the template's `defaults` file",
                        ));
                    }
                    if let Some((_, from)) = DERIVED.iter().find(|(d, _)| d == name) {
                        return Err(config_err(
                            &format!("parameters.{name}"),
                            format!("is set by the coordinator from {from}; set it there"),
                        ));
                    }
                    parameters.push((name.clone(), parameter_value(name, v)?));
                }
            }
            Some(v) => {
                return Err(config_err(
                    "parameters",
                    format!("must be a table of NAME = value, got {v}"),
                ))
            }
        }
        // [fluid.overlap] heat_storage, as for the built-in fluid
        // (fluid_solver's OverlapSettings): the adapter's heatStorage switch;
        // solid_dilatation: the continuity div U = chi div u_s in the
        // overlap (tfsiBuoyantBoussinesqPimpleFoam, adapters/openfoam).
        match fluid.get("overlap") {
            None => {}
            Some(toml::Value::Table(o)) => {
                for (k, v) in o {
                    let name = match k.as_str() {
                        "heat_storage" => "HEAT_STORAGE",
                        "solid_dilatation" => "SOLID_DILATATION",
                        _ => {
                            return Err(config_err(
                                &format!("overlap.{k}"),
                                "unknown key (expected heat_storage or solid_dilatation)",
                            ))
                        }
                    };
                    let toml::Value::Boolean(b) = v else {
                        return Err(config_err(
                            &format!("overlap.{k}"),
                            format!("must be true or false, got {v}"),
                        ));
                    };
                    parameters.push((name.to_string(), if *b { "yes" } else { "no" }.to_string()));
                }
            }
            Some(v) => {
                return Err(config_err(
                    "overlap",
                    format!(
                        "must be a table (heat_storage, solid_dilatation = true | false), got {v}"
                    ),
                ))
            }
        }
        // Built here, so that a mesh OpenFOAM cannot take is refused before
        // any process starts; prepare_case writes it.
        let polymesh = match fluid.get("mesh") {
            None => None,
            Some(v) => {
                let spec = tfsi_mesh::spec::MeshSpec::deserialize(v.clone()).map_err(|e| {
                    config_err(
                        "mesh",
                        format!("must be a mesh spec ({{ file = \"grid.msh\" }} or a generator), got {v}: {e}"),
                    )
                })?;
                let mesh = spec
                    .load(case_dir)
                    .map_err(|e| config_err("mesh", e.to_string()))?;
                Some(
                    tfsi_mesh::io::PolyMesh::extruded(&mesh, EXTRUSION_THICKNESS).map_err(|e| {
                        config_err("mesh", format!("cannot be an OpenFOAM mesh: {e}"))
                    })?,
                )
            }
        };
        Ok(FoamFluid {
            template,
            template_dir,
            processes,
            decomposition,
            material,
            parameters,
            polymesh,
        })
    }

    /// Run `prepare_case.sh` into `dest`; its output goes to `log`.
    pub fn prepare_case(
        &self,
        adapter: &Path,
        dest: &Path,
        run: &crate::config::RunConfig,
        penalty_relaxation_time: f64,
        log: &Path,
    ) -> Result<(), OpenFoamError> {
        let script = adapter.join("prepare_case.sh");
        let m = &self.material;
        let mut args: Vec<String> = vec![
            self.template_dir.display().to_string(),
            dest.display().to_string(),
        ];
        for x in [
            run.dt,
            run.end_time,
            penalty_relaxation_time,
            m.density,
            m.specific_heat,
            m.viscosity,
            m.conductivity,
        ] {
            // {:?} keeps every digit and always reads back as the same f64.
            args.push(format!("{x:?}"));
        }
        args.push(format!("WRITE_INTERVAL={}", run.write_every.max(1)));
        args.extend(self.parameters.iter().map(|(k, v)| format!("{k}={v}")));
        let out = Command::new(&script)
            .args(&args)
            .stdin(Stdio::null())
            .output()
            .map_err(|e| OpenFoamError::Io {
                path: script.display().to_string(),
                reason: format!("cannot run it: {e}"),
            })?;
        let text = String::from_utf8_lossy(&out.stderr).to_string()
            + &String::from_utf8_lossy(&out.stdout);
        std::fs::write(log, &text).map_err(|e| OpenFoamError::Io {
            path: log.display().to_string(),
            reason: e.to_string(),
        })?;
        if !out.status.success() {
            return Err(OpenFoamError::Prepare {
                template: self.template.clone(),
                script: script.display().to_string(),
                message: text.trim().to_string(),
                log: log.display().to_string(),
            });
        }
        if let Some(polymesh) = &self.polymesh {
            // The written grid replaces the template's: run_participant.sh
            // runs blockMesh only where there is no polyMesh.
            let dir = dest.join("constant").join("polyMesh");
            polymesh.write(&dir).map_err(|e| OpenFoamError::Io {
                path: dir.display().to_string(),
                reason: e.to_string(),
            })?;
            let block_mesh = dest.join("system").join("blockMeshDict");
            if block_mesh.is_file() {
                std::fs::remove_file(&block_mesh).map_err(|e| OpenFoamError::Io {
                    path: block_mesh.display().to_string(),
                    reason: e.to_string(),
                })?;
            }
        }
        Ok(())
    }
}

/// The adapter folder: `$TFSI_OPENFOAM_ADAPTER`, else `adapters/openfoam`
/// above the coordinator's executable (a target dir inside the repo), else
/// in the source tree this coordinator was built from.
pub fn adapter_dir() -> Result<PathBuf, OpenFoamError> {
    let ok =
        |d: &Path| d.join("run_participant.sh").is_file() && d.join("prepare_case.sh").is_file();
    if let Some(dir) = std::env::var_os(ENV_ADAPTER) {
        let dir = PathBuf::from(dir);
        if ok(&dir) {
            return Ok(dir);
        }
        return Err(OpenFoamError::AdapterNotFound {
            looked: format!("{ENV_ADAPTER}={}", dir.display()),
        });
    }
    let mut looked = Vec::new();
    let mut candidates: Vec<PathBuf> = Vec::new();
    if let Ok(exe) = std::env::current_exe() {
        candidates.extend(
            exe.ancestors()
                .skip(1)
                .map(|d| d.join("adapters").join("openfoam")),
        );
    }
    candidates.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../adapters/openfoam"));
    for c in candidates {
        if ok(&c) {
            return Ok(c.canonicalize().unwrap_or(c));
        }
        looked.push(c.display().to_string());
    }
    Err(OpenFoamError::AdapterNotFound {
        looked: looked.join(", "),
    })
}

/// Where build.sh puts the adapter library (`TFSI_OPENFOAM_LIB_DIR`, else
/// `$TFSI_CACHE/openfoam/lib`, `~/.cache/tfsi` by default).
pub fn library_path() -> PathBuf {
    if let Some(dir) = std::env::var_os("TFSI_OPENFOAM_LIB_DIR") {
        return PathBuf::from(dir).join("libtfsiFoam.so");
    }
    let cache = std::env::var_os("TFSI_CACHE")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache/tfsi")))
        .unwrap_or_else(|| PathBuf::from(".cache/tfsi"));
    cache.join("openfoam/lib/libtfsiFoam.so")
}

/// Where `adapters/openfoam/build.sh` puts tfsiBuoyantBoussinesqPimpleFoam,
/// the solver of `[fluid.overlap] solid_dilatation = true` (beside the
/// library's folder, as run_participant.sh looks for it).
pub fn dilatation_solver_path() -> PathBuf {
    let lib = library_path();
    let lib_dir = lib.parent().unwrap_or(Path::new("."));
    lib_dir
        .parent()
        .unwrap_or(Path::new("."))
        .join("bin/tfsiBuoyantBoussinesqPimpleFoam")
}

/// Whether OpenFOAM's solver is on PATH.
pub fn solver_installed() -> bool {
    std::env::var_os("PATH").is_some_and(|path| {
        std::env::split_paths(&path).any(|d| d.join("buoyantBoussinesqPimpleFoam").is_file())
    })
}

/// Build the adapter library if it is missing or older than its sources
/// (`build.sh --if-stale`), and with `solver` tfsiBuoyantBoussinesqPimpleFoam
/// too (`--solver`), output to `log`. Skipped when `TFSI_OPENFOAM_LIB_DIR`
/// names a library of the user's.
pub fn ensure_built(adapter: &Path, log: &Path, solver: bool) -> Result<(), OpenFoamError> {
    if std::env::var_os("TFSI_OPENFOAM_LIB_DIR").is_some() {
        return Ok(());
    }
    let script = adapter.join("build.sh");
    let io = |e: std::io::Error| OpenFoamError::Io {
        path: log.display().to_string(),
        reason: e.to_string(),
    };
    let file = std::fs::File::create(log).map_err(io)?;
    let mut command = Command::new(&script);
    command.arg("--if-stale");
    if solver {
        command.arg("--solver");
    }
    let status = command
        .stdin(Stdio::null())
        .stdout(Stdio::from(file.try_clone().map_err(io)?))
        .stderr(Stdio::from(file))
        .status()
        .map_err(|e| OpenFoamError::Io {
            path: script.display().to_string(),
            reason: format!("cannot run it: {e}"),
        })?;
    if !status.success() {
        let text = std::fs::read_to_string(log).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        let tail = lines[lines.len().saturating_sub(12)..]
            .iter()
            .map(|l| format!("    {l}"))
            .collect::<Vec<_>>()
            .join("\n");
        return Err(OpenFoamError::Build {
            script: script.display().to_string(),
            log: log.display().to_string(),
            tail,
        });
    }
    Ok(())
}

/// Ask a participant's process (the run_participant.sh shell) to stop: it
/// forwards SIGTERM to the solver (or mpirun), which a plain kill of the
/// shell would leave running.
pub fn terminate(pid: u32) {
    let _ = Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status();
}

#[cfg(test)]
mod tests {
    use super::*;

    fn adapter() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../adapters/openfoam")
    }

    fn table(text: &str) -> toml::Table {
        toml::from_str(text).unwrap()
    }

    const OK: &str = r#"
backend = "openfoam"
case = "couette"
processes = 2
material = { density = 1000.0, viscosity = 1, specific_heat = 4200.0, conductivity = 0.1 }
parameters = { NX = 4, LX = 0.1, VISCOUS_HEATING = false, T_WALL = "273" }
"#;

    #[test]
    fn a_template_name_resolves_to_foam_cases() {
        let f = FoamFluid::from_config(&table(OK), Path::new("/nonexistent"), &adapter()).unwrap();
        assert!(f.template_dir.ends_with("foam_cases/couette"), "{f:?}");
        assert!(f.template_dir.join("system/blockMeshDict").is_file());
        assert_eq!(f.processes, 2);
        assert_eq!(f.material.viscosity, 1.0);
        assert_eq!(
            f.parameters,
            [
                ("LX".to_string(), "0.1".to_string()),
                ("NX".into(), "4".into()),
                ("T_WALL".into(), "273".into()),
                ("VISCOUS_HEATING".into(), "no".into()),
            ]
        );
    }

    #[test]
    fn the_overlap_switches_become_the_adapters_placeholders() {
        let text = format!("{OK}overlap = {{ heat_storage = false, solid_dilatation = true }}\n");
        let f =
            FoamFluid::from_config(&table(&text), Path::new("/nonexistent"), &adapter()).unwrap();
        let get = |name: &str| {
            f.parameters
                .iter()
                .find(|(k, _)| k == name)
                .map(|(_, v)| v.as_str())
        };
        assert_eq!(get("HEAT_STORAGE"), Some("no"));
        assert_eq!(get("SOLID_DILATATION"), Some("yes"));
    }

    #[test]
    fn bad_fluid_tables_name_the_key() {
        for (from, to, key) in [
            (
                "case = \"couette\"",
                "case = \"no_such_case\"",
                "no_such_case",
            ),
            ("case = \"couette\"", "", "fluid.case"),
            ("processes = 2", "processes = 0", "fluid.processes"),
            ("processes = 2", "processes = 2\nmesh = 3", "fluid.mesh"),
            (
                "processes = 2",
                "processes = 2\nmesh = { generator = \"box\", lower = [0, 0, 0], upper = [1, 1, 1], cells = [1, 1, 1], shape = \"hexahedron\" }",
                "extruded from a 2D mesh",
            ),
            (
                "processes = 2",
                "processes = 2\nmesh = { file = \"no_such.msh\" }",
                "no_such.msh",
            ),
            (
                "viscosity = 1,",
                "viscosity = -1,",
                "fluid.material.viscosity",
            ),
            (
                "viscosity = 1,",
                "viscocity = 1,",
                "fluid.material.viscocity",
            ),
            ("NX = 4", "nx = 4", "fluid.parameters.nx"),
            (
                "processes = 2",
                "processes = 2\noverlap = { heat_storage = 1 }",
                "fluid.overlap.heat_storage",
            ),
            (
                "processes = 2",
                "processes = 2\noverlap = { heat_capacity = false }",
                "fluid.overlap.heat_capacity",
            ),
            (
                "NX = 4",
                "HEAT_STORAGE = false",
                "[fluid.overlap] heat_storage",
            ),
            (
                "processes = 2",
                "processes = 2\noverlap = { solid_dilatation = \"yes\" }",
                "fluid.overlap.solid_dilatation",
            ),
            (
                "NX = 4",
                "APPLICATION = \"simpleFoam\"",
                "[fluid.overlap] solid_dilatation",
            ),
            ("NX = 4", "DT = 4", "[run] dt"),
            ("NX = 4", "NU = 4", "fluid.parameters.NU"),
            ("NX = 4", "NX = [4]", "fluid.parameters.NX"),
            (
                "processes = 2",
                "processes = 2\ndecomposition = [1, 1, 1]",
                "1 subdomains",
            ),
            (
                "processes = 2",
                "processes = 2\ndecomposition = [2, 1]",
                "fluid.decomposition",
            ),
        ] {
            let text = OK.replace(from, to);
            let e = FoamFluid::from_config(&table(&text), Path::new("/nonexistent"), &adapter())
                .unwrap_err()
                .to_string();
            assert!(e.contains(key), "{to}: {e}");
        }
    }

    /// `[fluid] mesh` is written into the prepared case as its polyMesh, in
    /// place of the template's blockMeshDict (OpenFOAM itself not needed:
    /// prepare_case.sh is bash).
    #[test]
    fn a_fluid_mesh_becomes_the_prepared_cases_polymesh() {
        let text = OK.to_string()
            + "mesh = { generator = \"rectangle\", lower = [0, 0], upper = [0.1, 1], cells = [2, 3], shape = \"quad\" }\n";
        let f =
            FoamFluid::from_config(&table(&text), Path::new("/nonexistent"), &adapter()).unwrap();
        assert_eq!(f.polymesh.as_ref().map(|p| p.n_cells), Some(6));
        let dest = std::env::temp_dir().join(format!("tfsi-foam-mesh-{}", std::process::id()));
        let run = crate::config::RunConfig {
            name: "mesh".into(),
            dt: 0.1,
            end_time: 1.0,
            output: dest.clone(),
            write_every: 1,
            min_dt: None,
        };
        f.prepare_case(&adapter(), &dest, &run, 1e-3, &dest.with_extension("log"))
            .unwrap();
        let owner = std::fs::read_to_string(dest.join("constant/polyMesh/owner")).unwrap();
        assert!(owner.contains("nCells:6 "), "{owner}");
        assert!(!dest.join("system/blockMeshDict").exists());
        let _ = std::fs::remove_dir_all(&dest);
        let _ = std::fs::remove_file(dest.with_extension("log"));
    }

    #[test]
    fn the_adapter_is_found_from_the_source_tree() {
        let dir = adapter_dir().unwrap();
        assert!(dir.join("build.sh").is_file(), "{}", dir.display());
    }
}
