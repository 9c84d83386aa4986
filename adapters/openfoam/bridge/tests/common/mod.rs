//! Playing the coordinator against a real OpenFOAM participant.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use tfsi_protocol::{
    AdvanceRequest, AdvanceResponse, Coordinator, CoordinatorOptions, FieldData, Liveness,
    ParticipantHandle, Register,
};

pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../..")
        .canonicalize()
        .unwrap()
}

pub fn adapter() -> PathBuf {
    repo().join("adapters/openfoam")
}

#[path = "../support/openfoam_ready.rs"]
mod support;

/// Whether OpenFOAM and the adapter are usable (the rule of
/// `support/openfoam_ready.rs`: skip loudly, or fail under CI /
/// TFSI_REQUIRE_OPENFOAM).
pub fn openfoam_ready() -> bool {
    static READY: OnceLock<Result<(), String>> = OnceLock::new();
    let ready = READY.get_or_init(|| support::check_openfoam(&adapter(), &[]));
    support::ready_or_skip(ready, "OpenFOAM test")
}

/// A fresh folder for one test.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tfsi-openfoam-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// prepare_case.sh <template> <dir>/case <dt> 1 <eps> <fluid of 3.1> [extra].
pub fn prepare(dir: &Path, template: &str, dt: f64, eps: f64, extra: &[&str]) -> PathBuf {
    let case = dir.join("case");
    let out = Command::new(adapter().join("prepare_case.sh"))
        .arg(template)
        .arg(&case)
        .args([dt.to_string(), "1".into(), eps.to_string()])
        // 3.1's fluid: rho, cp, mu, k
        .args(["1000", "4200", "1", "0.1"])
        .args(extra)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "prepare_case.sh failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    case
}

pub struct Session {
    pub coordinator: Coordinator,
    pub child: Child,
    pub log: PathBuf,
    pub registration: Option<Register>,
}

/// Open a coordinator and spawn run_participant.sh on `case` as `fluid`.
pub fn launch(run: &str, case: &Path, np: usize, env: &[(&str, &str)]) -> Session {
    // Generous liveness: the tests share two cores with OpenFOAM and MPI.
    let options = CoordinatorOptions {
        liveness: Liveness {
            lost_after: Duration::from_secs(10),
            ..Liveness::default()
        },
        ..CoordinatorOptions::default()
    };
    let coordinator = Coordinator::open(run, &options).unwrap();
    let log = case.parent().unwrap().join("fluid.log");
    let file = std::fs::File::create(&log).unwrap();
    let mut cmd = Command::new(adapter().join("run_participant.sh"));
    cmd.arg(case)
        .arg(np.to_string())
        .env("TFSI_ZENOH_CONNECT", coordinator.connect_env())
        .env("TFSI_RUN", run)
        .env("TFSI_PARTICIPANT", "fluid")
        .stdin(Stdio::null())
        .stdout(file.try_clone().unwrap())
        .stderr(file);
    for (k, v) in env {
        cmd.env(k, v);
    }
    let child = cmd.spawn().unwrap();
    Session {
        coordinator,
        child,
        log,
        registration: None,
    }
}

impl Session {
    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    pub fn register(&mut self) -> Register {
        // In short slices, so that a participant that died is reported at once.
        let start = Instant::now();
        let reg = loop {
            match self
                .coordinator
                .wait_for_registrations(&["fluid"], Duration::from_millis(500))
            {
                Ok(mut regs) => break regs.remove(0),
                Err(e) => {
                    let exited = self.child.try_wait().unwrap();
                    if exited.is_some() || start.elapsed() > Duration::from_secs(120) {
                        panic!(
                            "{e} (participant exit: {exited:?})\n--- fluid log ---\n{}",
                            self.log_text()
                        );
                    }
                }
            }
        };
        self.registration = Some(reg.clone());
        reg
    }

    pub fn fluid(&self) -> ParticipantHandle {
        self.coordinator.participant("fluid").unwrap()
    }

    pub fn advance(&self, req: &AdvanceRequest) -> AdvanceResponse {
        self.fluid()
            .advance(req, Duration::from_secs(60))
            .unwrap_or_else(|e| panic!("{e}\n--- fluid log ---\n{}", self.log_text()))
    }

    /// Wait for the participant process to end; its exit status.
    pub fn wait_exit(&mut self, timeout: Duration) -> std::process::ExitStatus {
        let start = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return status;
            }
            if start.elapsed() > timeout {
                let _ = self.child.kill();
                panic!(
                    "the participant did not exit within {timeout:?}\n--- fluid log ---\n{}",
                    self.log_text()
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        // Never leave a solver behind when a test fails.
        if let Ok(None) = self.child.try_wait() {
            if let Some(reg) = &self.registration {
                let _ = Command::new("kill").arg(reg.pid.to_string()).status();
            }
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Cell centroids and areas of a registered 2D mesh (in registered order).
pub fn cell_geometry(reg: &Register) -> (Vec<[f64; 2]>, Vec<f64>) {
    let mesh = reg.mesh.to_mesh("fluid").unwrap();
    let mut centroids = Vec::new();
    let mut areas = Vec::new();
    for (_, _, nodes, _) in mesh.iter_cells() {
        let p: Vec<[f64; 3]> = nodes.iter().map(|&i| mesh.points[i]).collect();
        let n = p.len();
        let mut a = 0.0;
        let (mut cx, mut cy) = (0.0, 0.0);
        for i in 0..n {
            let (x0, y0, x1, y1) = (p[i][0], p[i][1], p[(i + 1) % n][0], p[(i + 1) % n][1]);
            let cross = x0 * y1 - x1 * y0;
            a += cross;
            cx += (x0 + x1) * cross;
            cy += (y0 + y1) * cross;
        }
        a /= 2.0;
        centroids.push([cx / (6.0 * a), cy / (6.0 * a)]);
        areas.push(a);
    }
    (centroids, areas)
}

/// Penalty inputs: cells whose centroid satisfies `inside` are covered by a
/// solid moving at `velocity` with temperature `temperature`.
pub fn box_inputs(
    reg: &Register,
    inside: impl Fn([f64; 2]) -> bool,
    velocity: [f64; 2],
    temperature: f64,
) -> (Vec<FieldData>, Vec<bool>) {
    let (centroids, areas) = cell_geometry(reg);
    let covered: Vec<bool> = centroids.iter().map(|&c| inside(c)).collect();
    let weight: Vec<f64> = covered
        .iter()
        .zip(&areas)
        .map(|(&c, &a)| if c { a } else { 0.0 })
        .collect();
    let chi: Vec<f64> = covered.iter().map(|&c| if c { 1.0 } else { 0.0 }).collect();
    let n = areas.len();
    let u: Vec<f64> = (0..n).flat_map(|_| velocity).collect();
    (
        vec![
            FieldData::new("penalty_weight", 1, weight),
            FieldData::new("solid_velocity", 2, u),
            FieldData::new("solid_temperature", 1, vec![temperature; n]),
            FieldData::new("solid_fraction", 1, chi),
        ],
        covered,
    )
}

pub fn field<'a>(outputs: &'a [FieldData], name: &str) -> &'a FieldData {
    outputs
        .iter()
        .find(|f| f.name == name)
        .unwrap_or_else(|| panic!("no output field {name}"))
}

/// Mean over the covered cells of component `c` of a field.
pub fn box_mean(f: &FieldData, covered: &[bool], c: usize) -> f64 {
    let k = f.components as usize;
    let (sum, n) = covered
        .iter()
        .enumerate()
        .filter(|(_, &cov)| cov)
        .fold((0.0, 0usize), |(s, n), (i, _)| {
            (s + f.values[i * k + c], n + 1)
        });
    sum / n as f64
}

pub fn bits(f: &FieldData) -> Vec<u64> {
    f.values.iter().map(|v| v.to_bits()).collect()
}
