#![allow(dead_code)]
//! Helpers: find the built binaries, run a case into a scratch directory,
//! read fields from the last VTU of a participant.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

#[path = "../../../adapters/openfoam/bridge/tests/support/openfoam_ready.rs"]
pub mod openfoam_support;

/// OpenFOAM and a current adapter library (checked once per test binary),
/// or skip `what` loudly / fail: the rule shared with the bridge's tests.
pub fn openfoam_ready(what: &str) -> bool {
    static READY: OnceLock<Result<(), String>> = OnceLock::new();
    let ready = READY.get_or_init(|| {
        openfoam_support::check_openfoam(
            &workspace().join("adapters/openfoam"),
            &["--if-stale", "--solver"],
        )
    });
    openfoam_support::ready_or_skip(ready, what)
}

/// target/<profile>/ of the running test (its executable is in deps/).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().unwrap();
    let dir = if dir.ends_with("deps") {
        dir.parent().unwrap()
    } else {
        dir
    };
    for b in ["coordinator", "tfsi-solid", "tfsi-fluid"] {
        assert!(
            dir.join(b).is_file(),
            "{} is missing: build the workspace's binaries first (scripts/test.sh runs cargo build --workspace --bins)",
            dir.join(b).display()
        );
    }
    dir.to_path_buf()
}

pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// A fresh `tfsi-e2e-<pid>-<name>` directory under the temp dir. The first
/// call in a test process removes those of processes that have ended, so
/// repeated test runs (CI on one machine) do not fill the disk: 35 runs had
/// left 3.5 GB in /tmp. The last test binary's directories stay for
/// inspection, and so do a failing one's (cargo stops after it).
pub fn scratch(name: &str) -> PathBuf {
    static STALE: std::sync::Once = std::sync::Once::new();
    STALE.call_once(remove_stale_scratch);
    let d = std::env::temp_dir().join(format!("tfsi-e2e-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Remove `tfsi-e2e-<pid>-*` directories whose process no longer runs.
fn remove_stale_scratch() {
    // Liveness is read from /proc: where there is none, leave everything.
    if !Path::new("/proc/self").exists() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(std::env::temp_dir()) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(rest) = name.to_str().and_then(|n| n.strip_prefix("tfsi-e2e-")) else {
            continue;
        };
        let Some(pid) = rest.split('-').next().and_then(|p| p.parse::<u32>().ok()) else {
            continue;
        };
        let alive = pid == std::process::id() || Path::new(&format!("/proc/{pid}")).exists();
        if !alive {
            let _ = std::fs::remove_dir_all(entry.path());
        }
    }
}

/// `coordinator up --quiet --output DIR/run DIR/tfsi.toml`, with `text`
/// written as DIR/tfsi.toml in a fresh scratch DIR; and DIR/run.
fn up_command(name: &str, text: &str) -> (Command, PathBuf) {
    let out = scratch(name);
    let case = out.join("tfsi.toml");
    std::fs::write(&case, text).unwrap();
    let run = out.join("run");
    let mut command = Command::new(bin_dir().join("coordinator"));
    command
        .args(["up", "--quiet", "--output"])
        .arg(&run)
        .arg(&case);
    (command, run)
}

/// Column `name` of a run's steps.csv, one value per step (by the header:
/// the columns are named, their order is not the tests' business).
pub fn steps_column(run: &Path, name: &str) -> Vec<f64> {
    let csv = std::fs::read_to_string(run.join("steps.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = header
        .iter()
        .position(|h| *h == name)
        .unwrap_or_else(|| panic!("steps.csv has no column {name}: {header:?}"));
    lines
        .map(|l| l.split(',').nth(k).unwrap().parse().unwrap_or(f64::NAN))
        .collect()
}

/// Column `name` of a run's steps.csv as text (the flags), one entry per
/// step.
pub fn steps_text_column(run: &Path, name: &str) -> Vec<String> {
    let csv = std::fs::read_to_string(run.join("steps.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = header
        .iter()
        .position(|h| *h == name)
        .unwrap_or_else(|| panic!("steps.csv has no column {name}: {header:?}"));
    lines
        .map(|l| l.split(',').nth(k).unwrap_or_default().to_string())
        .collect()
}

/// Run `coordinator up` on `text` to its end; returns the output and the
/// run directory.
pub fn up(name: &str, text: &str) -> (Output, PathBuf) {
    let (mut command, run) = up_command(name, text);
    (command.output().unwrap(), run)
}

/// Start `coordinator up` on `text` and leave it running (stderr piped), for
/// tests that act on a run in progress; returns the child and the run
/// directory.
pub fn spawn_up(name: &str, text: &str) -> (std::process::Child, PathBuf) {
    let (mut command, run) = up_command(name, text);
    let child = command
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    (child, run)
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

/// The last VTU of `participant` in a run directory.
pub fn last_vtu(run: &Path, participant: &str) -> PathBuf {
    let mut files: Vec<_> = std::fs::read_dir(run.join(participant))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "vtu"))
        .collect();
    files.sort();
    files.pop().unwrap()
}

/// Points, a named point field and its component count from the last VTU
/// of `participant` in a run directory.
pub fn last_fields(run: &Path, participant: &str, field: &str) -> (Vec<[f64; 3]>, Vec<f64>, usize) {
    let vtu = std::fs::read_to_string(last_vtu(run, participant)).unwrap();
    let points = data_array(&vtu, "Points");
    let values = data_array(&vtu, field);
    let comps = values.len() / (points.len() / 3);
    (
        points.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        values,
        comps,
    )
}

/// Decode a base64 Float64 DataArray (one block with a UInt64 byte count).
fn data_array(vtu: &str, name: &str) -> Vec<f64> {
    use base64::Engine;
    let start = vtu
        .find(&format!("Name=\"{name}\""))
        .unwrap_or_else(|| panic!("no array {name}"));
    let body_start = vtu[start..].find('>').unwrap() + start + 1;
    let body_end = vtu[body_start..].find('<').unwrap() + body_start;
    let bytes = base64::engine::general_purpose::STANDARD
        .decode(vtu[body_start..body_end].trim())
        .unwrap();
    bytes[8..]
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

/// A case of `cases/`, its run output redirected (the tests pass --output).
pub fn case(name: &str) -> String {
    std::fs::read_to_string(workspace().join("cases").join(name).join("tfsi.toml")).unwrap()
}

/// A named Float64 DataArray of a VTU file written by `tfsi_mesh::io`
/// (`Points` for the coordinates).
pub fn vtu_array(vtu: &Path, name: &str) -> Vec<f64> {
    data_array(&std::fs::read_to_string(vtu).unwrap(), name)
}

/// Whether a VTU file has a DataArray of this name.
pub fn vtu_has(vtu: &Path, name: &str) -> bool {
    std::fs::read_to_string(vtu)
        .unwrap()
        .contains(&format!("Name=\"{name}\""))
}

/// The (time, VTU path) entries of a PVD collection, paths made absolute.
pub fn pvd_entries(pvd: &Path) -> Vec<(f64, PathBuf)> {
    let text = std::fs::read_to_string(pvd).unwrap();
    let attr = |line: &str, key: &str| -> Option<String> {
        let start = line.find(&format!("{key}=\""))? + key.len() + 2;
        let end = line[start..].find('"')? + start;
        Some(line[start..end].to_string())
    };
    text.lines()
        .filter(|l| l.contains("<DataSet"))
        .map(|l| {
            let t: f64 = attr(l, "timestep").unwrap().parse().unwrap();
            let file = attr(l, "file").unwrap();
            (t, pvd.parent().unwrap().join(file))
        })
        .collect()
}

/// Run the coordinator binary with `args`.
pub fn coordinator(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(bin_dir().join("coordinator"))
        .args(args)
        .output()
        .unwrap()
}

/// A small transient two-block case: `steps` Euler steps of 0.5 s on a
/// coarse grid (10 x 10 solid cells), so steps need several iterations.
pub fn transient_two_blocks(steps: usize) -> String {
    case("two_blocks")
        .replace(
            "end_time = 1.0\ndt = 1.0",
            &format!("end_time = {:.1}\ndt = 0.5", 0.5 * steps as f64),
        )
        .replace("scheme = \"steady\"", "scheme = \"euler\"")
        .replace("analysis = \"steady\"", "analysis = \"quasi_static\"")
        .replace("cells = [40, 20]", "cells = [20, 10]")
        .replace("cells = [20, 20]", "cells = [10, 10]")
        // Transient, the water needs a start: at the solid's reference
        // temperature, between the walls' 300 and 310 K (the default, 0 K,
        // undershoots below absolute zero, which ends a run).
        .replace(
            "[fluid.boundary.left]",
            "[fluid.initial]\ntemperature = 305.0\n\n[fluid.boundary.left]",
        )
}

/// How `coordinator up` in `launch = "manual"` mode says to start one
/// participant: `VAR=value ... program args...`.
#[derive(Debug, Clone)]
pub struct ManualCommand {
    pub env: Vec<(String, String)>,
    pub program: String,
    pub args: Vec<String>,
}

impl ManualCommand {
    pub fn env_var(&self, name: &str) -> String {
        self.env
            .iter()
            .find(|(k, _)| k == name)
            .unwrap_or_else(|| panic!("no {name} in {:?}", self.env))
            .1
            .clone()
    }

    /// Start it as printed (the program from this build's binaries).
    pub fn spawn(&self, log: &Path) -> std::process::Child {
        let file = std::fs::File::create(log).unwrap();
        Command::new(bin_dir().join(&self.program))
            .args(&self.args)
            .envs(self.env.iter().cloned())
            .stdin(std::process::Stdio::null())
            .stdout(file.try_clone().unwrap())
            .stderr(file)
            .spawn()
            .unwrap()
    }
}

/// A `coordinator up` waiting for participants started by hand.
pub struct ManualRun {
    pub child: std::process::Child,
    pub run: PathBuf,
    pub solid: ManualCommand,
    pub fluid: ManualCommand,
    stderr: std::thread::JoinHandle<String>,
}

/// Start `coordinator up` on `text` with `[network] launch = "manual"`
/// added, and read the participant commands it prints.
pub fn up_manual(name: &str, text: &str, network: &str) -> ManualRun {
    use std::io::BufRead;
    let out = scratch(name);
    let case = out.join("tfsi.toml");
    std::fs::write(
        &case,
        format!("{text}\n[network]\nlaunch = \"manual\"\n{network}\n"),
    )
    .unwrap();
    let run = out.join("run");
    let mut child = Command::new(bin_dir().join("coordinator"))
        .args(["up", "--quiet", "--output"])
        .arg(&run)
        .arg(&case)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    let reader = std::thread::spawn(move || {
        let mut all = String::new();
        for line in std::io::BufReader::new(stderr).lines() {
            let Ok(line) = line else { break };
            let _ = tx.send(line.clone());
            all.push_str(&line);
            all.push('\n');
        }
        all
    });
    let parse = |line: &str| {
        let mut env = Vec::new();
        let mut words = line.split_whitespace();
        let program = loop {
            let w = words.next().unwrap();
            match w.split_once('=') {
                Some((k, v)) => env.push((k.to_string(), v.to_string())),
                None => break w.to_string(),
            }
        };
        ManualCommand {
            env,
            program,
            args: words.map(String::from).collect(),
        }
    };
    let (mut solid, mut fluid) = (None, None);
    while solid.is_none() || fluid.is_none() {
        let line = rx
            .recv_timeout(std::time::Duration::from_secs(60))
            .expect("coordinator printed no participant commands");
        if line.contains("TFSI_PARTICIPANT=solid") {
            solid = Some(parse(&line));
        } else if line.contains("TFSI_PARTICIPANT=fluid") {
            fluid = Some(parse(&line));
        }
    }
    ManualRun {
        child,
        run,
        solid: solid.unwrap(),
        fluid: fluid.unwrap(),
        stderr: reader,
    }
}

impl ManualRun {
    /// Wait for the coordinator to end: its exit status and whole stderr.
    pub fn wait(mut self) -> (std::process::ExitStatus, String) {
        let status = self.child.wait().unwrap();
        (status, self.stderr.join().unwrap())
    }
}
