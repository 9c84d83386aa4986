//! Faults a user meets: a participant dying mid-run, a bad config key.

mod common;
use common::*;
use std::process::Command;
use std::time::{Duration, Instant};

#[test]
fn a_killed_participant_ends_the_run_naming_it_and_the_record_survives() {
    let (child, run) = start_long_two_blocks("kill");
    // Wait until some steps are recorded, then kill the fluid process.
    wait_for_steps(&run, 3);
    let pattern = format!(
        "tfsi-fluid participant {}",
        run.join("fluid.toml").display()
    );
    let killed = Command::new("pkill")
        .args(["-KILL", "-f", &pattern])
        .status()
        .unwrap();
    assert!(killed.success(), "could not find the fluid process");
    let t_kill = Instant::now();
    let output = child.wait_with_output().unwrap();
    let elapsed = t_kill.elapsed();
    let err = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(
        elapsed < Duration::from_secs(15),
        "took {elapsed:?} to notice"
    );
    assert!(
        err.contains("fluid"),
        "error does not name the fluid:\n{err}"
    );
    assert!(
        err.contains("fluid.log"),
        "error does not point to the log:\n{err}"
    );
    // The solid is gone too.
    let pattern = format!(
        "tfsi-solid participant {}",
        run.join("solid.toml").display()
    );
    std::thread::sleep(Duration::from_secs(2));
    let alive = Command::new("pgrep")
        .args(["-f", &pattern])
        .output()
        .unwrap();
    assert!(alive.stdout.is_empty(), "solid still running");
    // Every completed iteration is readable from the record.
    let record = tfsi_coordinator::record::RunRecord::read(&run.join("run.mcap")).unwrap();
    let steps_in_csv = std::fs::read_to_string(run.join("steps.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    assert!(
        record.steps.len() >= steps_in_csv,
        "{} steps recorded, {steps_in_csv} in the csv",
        record.steps.len()
    );
    assert!(!record.iterations.is_empty());
    eprintln!(
        "killed fluid noticed after {elapsed:?}; {} steps, {} iterations recovered",
        record.steps.len(),
        record.iterations.len()
    );
}

#[test]
fn an_unknown_config_key_is_named() {
    let text = case("two_blocks").replace(
        "max_iterations = 30",
        "max_iterations = 30\nmax_iteration = 3",
    );
    let (out, _) = up("bad-key", &text);
    let err = stderr(&out);
    assert!(!out.status.success());
    assert!(
        err.contains("unknown field `max_iteration`") && err.contains("line"),
        "{err}"
    );
    let text = case("two_blocks").replace(
        "conductivity = 0.6",
        "conductivity = 0.6\nconductivty = 1.0",
    );
    let (out, _) = up("bad-fluid-key", &text);
    let err = stderr(&out);
    assert!(!out.status.success());
    assert!(err.contains("conductivty"), "{err}");
}

#[test]
fn the_overlaps_heat_storage_is_removed_once_or_refused() {
    let text = case("rock_face").replace(
        "[solid.material]",
        "[solid.overlap]\nfluid_density = 1000.0\nfluid_specific_heat = 4200.0\nfluid_conductivity = 0.6\nsubtract_heat_capacity = true\n\n[solid.material]",
    );
    assert!(text.contains("heat_storage = false") && text.contains("subtract_heat_capacity"));
    let (out, _) = up("overlap-storage-twice", &text);
    let err = stderr(&out);
    assert!(!out.status.success());
    assert!(
        err.contains("heat_storage = false") && err.contains("subtract_heat_capacity = true"),
        "{err}"
    );
}

#[test]
fn a_fluid_whose_set_up_fails_after_registering_is_named_with_the_cause() {
    // The built-in fluid registers with its mesh before it builds its solver
    // (so that set-up runs beside the transfer build); a boundary condition
    // on a boundary the mesh lacks fails in that deferred set-up.
    let text = case("two_blocks").replace("[fluid.boundary.right]", "[fluid.boundary.rigth]");
    let started = Instant::now();
    let (out, dir) = up("bad-fluid-boundary", &text);
    let err = stderr(&out);
    assert!(!out.status.success(), "{err}");
    assert!(
        started.elapsed() < Duration::from_secs(30),
        "took {:?}",
        started.elapsed()
    );
    assert!(
        err.contains("fluid") && err.contains("set-up failed"),
        "{err}"
    );
    assert!(
        err.contains("boundary `rigth` is not a boundary of the mesh"),
        "{err}"
    );
    assert!(dir.join("logs").join("fluid.log").exists());
}

/// Start `coordinator up` on a transient two-block case with many small
/// steps (far more than a test waits for), stderr piped; returns the child
/// and its run directory.
fn start_long_two_blocks(name: &str) -> (std::process::Child, std::path::PathBuf) {
    let text = case("two_blocks")
        .replace("end_time = 1.0\ndt = 1.0", "end_time = 1000.0\ndt = 0.5")
        .replace("scheme = \"steady\"", "scheme = \"euler\"")
        .replace("analysis = \"steady\"", "analysis = \"quasi_static\"")
        .replace(
            "[fluid.boundary.left]",
            "[fluid.initial]\ntemperature = 305.0\n\n[fluid.boundary.left]",
        );
    assert!(text.contains("[fluid.initial]"));
    spawn_up(name, &text)
}

/// Wait until the run directory's steps.csv has `rows` data rows.
fn wait_for_steps(run: &std::path::Path, rows: usize) {
    let csv = run.join("steps.csv");
    let started = Instant::now();
    while std::fs::read_to_string(&csv)
        .map(|s| s.lines().count().saturating_sub(1))
        .unwrap_or(0)
        < rows
    {
        assert!(started.elapsed() < Duration::from_secs(120), "no progress");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The pid of the process whose command line contains `pattern`.
fn pid_of(pattern: &str) -> Option<String> {
    let out = Command::new("pgrep")
        .args(["-f", pattern])
        .output()
        .unwrap();
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .next()
        .map(str::to_string)
}

#[test]
fn a_stopped_fluid_process_is_reported_lost_by_name_and_the_record_survives() {
    // SIGSTOP: the process is still there but answers nothing, heartbeat
    // included, like a node that froze.
    let (child, run) = start_long_two_blocks("sigstop");
    wait_for_steps(&run, 3);
    let pattern = format!(
        "tfsi-fluid participant {}",
        run.join("fluid.toml").display()
    );
    let pid = pid_of(&pattern).expect("the fluid process");
    let stopped = Command::new("kill").args(["-STOP", &pid]).status().unwrap();
    assert!(stopped.success());
    let t_stop = Instant::now();
    let output = child.wait_with_output().unwrap();
    let elapsed = t_stop.elapsed();
    let err = String::from_utf8_lossy(&output.stderr);
    // Whatever happened, do not leave a stopped process behind.
    let _ = Command::new("kill")
        .args(["-KILL", &pid])
        .stderr(std::process::Stdio::null())
        .status();
    assert!(!output.status.success());
    assert!(
        err.contains("participant `fluid` was lost during") && err.contains("no heartbeat"),
        "{err}"
    );
    assert!(err.contains("fluid.log"), "{err}");
    // Liveness limit 3 s, the others' finish, 2 s of grace for the
    // stopped process before it is killed.
    assert!(
        elapsed < Duration::from_secs(10),
        "took {elapsed:?} to notice"
    );
    let record = tfsi_coordinator::record::RunRecord::read(&run.join("run.mcap")).unwrap();
    let steps_in_csv = std::fs::read_to_string(run.join("steps.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    assert!(record.steps.len() >= steps_in_csv && steps_in_csv >= 3);
    assert!(
        pid_of(&format!(
            "tfsi-solid participant {}",
            run.join("solid.toml").display()
        ))
        .is_none(),
        "solid still running"
    );
    eprintln!(
        "stopped fluid reported after {elapsed:?}; {} steps, {} iterations readable",
        record.steps.len(),
        record.iterations.len()
    );
}

/// A stand-in fluid on a plain Q1 grid of the two-block domain, to make
/// faults a real fluid never makes.
struct FakeFluid {
    run: String,
    mesh: tfsi_mesh::Mesh,
    fault: Fault,
    advances: u32,
}

#[derive(Clone, Copy)]
enum Fault {
    /// Returns a velocity with one node too few.
    ShortVelocity,
    /// Stops answering (but keeps its heartbeat) from this advance on.
    HangFrom(u32),
}

impl tfsi_protocol::Participant for FakeFluid {
    fn registration(&self) -> tfsi_protocol::Register {
        tfsi_protocol::Register::new(
            &self.run,
            "fluid",
            tfsi_protocol::ParticipantKind::Fluid,
            &self.mesh,
            tfsi_protocol::FunctionSpace::Nodal,
            &[
                "penalty_weight",
                "solid_velocity",
                "solid_temperature",
                "solid_fraction",
            ],
            &["velocity", "temperature"],
        )
    }

    fn advance(
        &mut self,
        _req: &tfsi_protocol::AdvanceRequest,
    ) -> Result<Vec<tfsi_protocol::FieldData>, String> {
        self.advances += 1;
        let n = self.mesh.n_points();
        let short = match self.fault {
            Fault::ShortVelocity => 1,
            Fault::HangFrom(k) => {
                if self.advances >= k {
                    std::thread::sleep(Duration::from_secs(30));
                }
                0
            }
        };
        Ok(vec![
            tfsi_protocol::FieldData::new("velocity", 2, vec![0.0; 2 * (n - short)]),
            tfsi_protocol::FieldData::new("temperature", 1, vec![305.0; n]),
        ])
    }

    fn commit(&mut self, _step: u64, _t: f64) -> Result<(), String> {
        Ok(())
    }

    fn finish(&mut self) -> Result<(), String> {
        Ok(())
    }
}

/// `coordinator up` in manual mode with the real solid started by hand and
/// a fake fluid in this process; returns the coordinator's status, stderr,
/// the run directory and the seconds from start to exit.
fn run_with_fake_fluid(
    name: &str,
    fault: Fault,
    network: &str,
) -> (std::process::ExitStatus, String, std::path::PathBuf, f64) {
    let text = case("two_blocks")
        .replace("end_time = 1.0\ndt = 1.0", "end_time = 2.0\ndt = 0.5")
        .replace("analysis = \"steady\"", "analysis = \"quasi_static\"")
        .replace("cells = [20, 20]", "cells = [10, 10]");
    let started = Instant::now();
    let manual = up_manual(name, &text, network);
    let run = manual.run.clone();
    let mut solid = manual
        .solid
        .spawn(&run.join("logs").join("solid-by-hand.log"));
    let connect = manual.fluid.env_var("TFSI_ZENOH_CONNECT");
    let run_id = manual.fluid.env_var("TFSI_RUN");
    let mesh = tfsi_mesh::generate::rectangle(
        [0.0, 0.0],
        [0.2, 0.1],
        20,
        10,
        tfsi_mesh::generate::Shape::Quad,
    )
    .unwrap();
    let fake = FakeFluid {
        run: run_id.clone(),
        mesh,
        fault,
        advances: 0,
    };
    // Not joined: a hung fake sleeps on after the test is decided.
    std::thread::spawn(move || {
        let options =
            tfsi_protocol::ServeOptions::new(connect.split(',').map(String::from).collect());
        let _ = tfsi_protocol::serve(&options, &run_id, "fluid", fake);
    });
    let (status, err) = manual.wait();
    let seconds = started.elapsed().as_secs_f64();
    // The coordinator finished the solid, or it exits after losing it.
    let deadline = Instant::now() + Duration::from_secs(15);
    while solid.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            let _ = solid.kill();
            panic!("the solid started by hand did not exit after the failed run");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    (status, err, run, seconds)
}

#[test]
fn a_wrongly_sized_field_is_rejected_naming_the_participant_and_the_field() {
    let (status, err, _, _) = run_with_fake_fluid("short-field", Fault::ShortVelocity, "");
    assert!(!status.success());
    // 21 x 11 nodes, one short.
    assert!(
        err.contains("participant `fluid`: field `velocity` has 460 values in 2 component(s), expected 231 dofs x 2 component(s) = 462 values"),
        "{err}"
    );
}

#[test]
fn a_participant_that_stops_answering_times_out_naming_it() {
    let (status, err, run, seconds) =
        run_with_fake_fluid("hang", Fault::HangFrom(3), "advance_timeout = 2.0");
    assert!(!status.success());
    assert!(
        err.contains("participant `fluid` did not answer advance within 2.0 s"),
        "{err}"
    );
    // 2 s of timeout, 3 s for the finish nobody answers, and the start.
    assert!(seconds < 20.0, "took {seconds} s");
    // The two iterations it answered are in the record.
    let record = tfsi_coordinator::record::RunRecord::read(&run.join("run.mcap")).unwrap();
    assert_eq!(record.iterations.len(), 2, "{:?}", record.iterations);
    eprintln!("hung fluid: run ended after {seconds:.1} s; 2 iterations readable");
}
