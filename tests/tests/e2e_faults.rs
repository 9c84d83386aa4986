//! Faults a user meets: a participant dying mid-run, a bad config key.

mod common;
use common::*;
use std::process::Command;
use std::time::{Duration, Instant};

#[test]
fn a_killed_participant_ends_the_run_naming_it_and_the_record_survives() {
    // A transient version of the two-block case with many small steps.
    let text = case("two_blocks")
        .replace("end_time = 1.0\ndt = 1.0", "end_time = 1000.0\ndt = 0.5")
        .replace("scheme = \"steady\"", "scheme = \"euler\"")
        .replace("analysis = \"steady\"", "analysis = \"quasi_static\"");
    let out = scratch("kill");
    let case_file = out.join("tfsi.toml");
    std::fs::write(&case_file, text).unwrap();
    let run = out.join("run");
    let child = Command::new(bin_dir().join("coordinator"))
        .args(["up", "--quiet", "--output"])
        .arg(&run)
        .arg(&case_file)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until some steps are recorded, then kill the fluid process.
    let csv = run.join("steps.csv");
    let started = Instant::now();
    while std::fs::read_to_string(&csv)
        .map(|s| s.lines().count())
        .unwrap_or(0)
        < 4
    {
        assert!(started.elapsed() < Duration::from_secs(120), "no progress");
        std::thread::sleep(Duration::from_millis(100));
    }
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
    let steps_in_csv = std::fs::read_to_string(&csv).unwrap().lines().count() - 1;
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
