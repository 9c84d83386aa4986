//! The shipped cases converge with the convergence settings left at their
//! defaults (no `absolute_tolerance`, no `acceleration`): the measure needs
//! no tuning per case. Short runs (one to three steps, coarse grids where a
//! case has levels); the iteration counts against the tuned settings are
//! in docs/coupling.md (scripts/analysis/convergence_table.py).

mod common;
use common::*;

/// `text` with the `[coupling]` keys that tune convergence removed.
fn with_default_convergence(text: &str) -> String {
    let mut section = String::new();
    let mut out = String::new();
    for line in text.lines() {
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.split(']').next()) {
            section = name.to_string();
        }
        let key = line.split('=').next().unwrap_or("").trim();
        if section == "coupling" && (key == "absolute_tolerance" || key == "acceleration") {
            continue;
        }
        out.push_str(line);
        out.push('\n');
    }
    out
}

/// Mesh files of `case` by absolute path (the test's copy lives elsewhere).
fn case_text(case: &str, file: &str) -> String {
    let dir = workspace().join("cases").join(case);
    let text = std::fs::read_to_string(dir.join(file)).unwrap();
    let mut out = String::new();
    for line in text.lines() {
        match line.split_once("file = \"") {
            Some((head, rest)) if !rest.starts_with('/') => {
                out.push_str(&format!("{head}file = \"{}/{rest}", dir.display()));
            }
            _ => out.push_str(line),
        }
        out.push('\n');
    }
    out
}

fn converges(name: &str, text: &str) -> Vec<usize> {
    let text = with_default_convergence(text);
    assert!(!text
        .lines()
        .any(|l| l.starts_with("absolute_tolerance") || l.starts_with("acceleration")));
    let (out, run) = up(name, &text);
    assert!(out.status.success(), "{name}: {}", stderr(&out));
    let csv = std::fs::read_to_string(run.join("steps.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |h: &str| header.iter().position(|c| *c == h).unwrap();
    let (iterations, converged) = (col("iterations"), col("converged"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(!rows.is_empty());
    for r in &rows {
        assert_eq!(r[converged], "true", "{name}: {r:?}");
    }
    let counts: Vec<usize> = rows
        .iter()
        .map(|r| r[iterations].parse().unwrap())
        .collect();
    eprintln!("{name}: iterations per step {counts:?}");
    counts
}

#[test]
fn couette_and_two_blocks_converge_with_the_defaults() {
    let couette = case_text("couette", "tfsi.toml");
    converges("defaults-couette", &couette);
    // The fine level, which stopped unconverged at 30 iterations before the
    // heat density came from the fluid's departure from T~.
    let fine = couette
        .replace("cells = [8, 8]", "cells = [16, 16]")
        .replace("cells = [4, 20]", "cells = [8, 40]");
    assert_ne!(fine, couette);
    let counts = converges("defaults-couette-fine", &fine);
    assert!(counts[0] <= 10, "{counts:?}");
    converges("defaults-two-blocks", &case_text("two_blocks", "tfsi.toml"));
}

#[test]
fn a_clamped_rock_in_a_flow_converges_with_the_defaults() {
    // Benchmark 3.3: the rock does not move (no expansion), its velocity is
    // round-off; measured against the fluid's speed it converges.
    let text = case_text("flow_regimes", "tfsi_fast.toml")
        .replace("end_time = 0.8", "end_time = 0.02")
        .replace("asperities_medium.msh", "asperities_coarse.msh");
    assert!(text.contains("end_time = 0.02"));
    converges("defaults-flow-regimes", &text);
}

#[test]
fn benchmark_4_and_the_rock_face_converge_with_the_defaults() {
    // IQN-ILS reusing 8 past steps' columns, which the case's comment says
    // diverged before the safeguards (it sets reuse_steps = 0).
    let text = case_text("asperities", "tfsi.toml")
        .replace("_medium.msh", "_coarse.msh")
        .replace("end_time = 4.0", "end_time = 0.4")
        .replace("dt = 0.1", "dt = 0.2");
    assert!(text.contains("end_time = 0.4") && text.contains("reuse_steps = 0"));
    converges("defaults-asperities", &text);
    let rock_face =
        case_text("rock_face", "tfsi.toml").replace("end_time = 1.0", "end_time = 0.15");
    assert!(rock_face.contains("end_time = 0.15"));
    converges("defaults-rock-face", &rock_face);
}

#[test]
fn an_expanding_block_and_a_hot_block_converge_with_the_defaults() {
    converges(
        "defaults-expanding-block",
        &case_text("expanding_block", "tfsi.toml"),
    );
    let hot = case_text("hot_block", "tfsi.toml").replace("end_time = 4.0", "end_time = 0.3");
    assert!(hot.contains("end_time = 0.3"));
    converges("defaults-hot-block", &hot);
}

/// The transient two-block case with its right side warming at 20 K/s and
/// one coupling iteration allowed per step at a 1 % tolerance: a step's
/// first sweep misses the tolerance by its change over the step, so a 1 s
/// step fails and a 0.5 s step passes.
fn warming_two_blocks(dt: f64, policy: &str) -> String {
    let text = case("two_blocks");
    for key in [
        "end_time = 1.0\ndt = 1.0",
        "max_iterations = 30\ntolerance = 1e-8",
        "analysis = \"steady\"",
        "scheme = \"steady\"",
        "reference_temperature = 305.0",
    ] {
        assert!(text.contains(key), "{key}");
    }
    text.replace(
        "end_time = 1.0\ndt = 1.0",
        &format!("end_time = 1.0\ndt = {dt:?}"),
    )
    .replace(
        "max_iterations = 30\ntolerance = 1e-8",
        &format!("max_iterations = 1\ntolerance = 1e-2\non_unconverged = \"{policy}\""),
    )
    .replace("analysis = \"steady\"", "analysis = \"quasi_static\"")
    .replace("scheme = \"steady\"", "scheme = \"euler\"")
    .replace(
        "reference_temperature = 305.0",
        "reference_temperature = 300.0",
    )
    .replace("temperature = 310.0", "temperature = \"300 + 20 * t\"")
    .replace(
        "[fluid.boundary.left]",
        "[fluid.initial]\ntemperature = 300.0\n\n[fluid.boundary.left]",
    )
}

#[test]
fn an_unconverged_step_ends_the_run_with_its_field_and_a_readable_record() {
    let (out, run) = up("abort-unconverged", &warming_two_blocks(1.0, "abort"));
    let err = stderr(&out);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("step 1 (t = 1.000000e0 s, dt = 1.000e0 s) did not converge in 1 iterations")
            && err.contains("temperature residual"),
        "{err}"
    );
    // The record holds the attempt.
    let replay = coordinator(&["replay".as_ref(), run.join("run.mcap").as_os_str()]);
    let text = String::from_utf8_lossy(&replay.stdout);
    assert!(replay.status.success(), "{}", stderr(&replay));
    assert!(
        text.contains("step 1 not accepted: 1 iterations recorded"),
        "{text}"
    );
}

#[test]
fn reduce_dt_takes_a_failed_step_again_at_half_the_dt_as_a_fresh_run_would() {
    let (out, reduced) = up("reduce-dt", &warming_two_blocks(1.0, "reduce_dt"));
    assert!(out.status.success(), "{}", stderr(&out));
    let dts = steps_column(&reduced, "dt");
    assert_eq!(dts, vec![0.5, 0.5], "the 1 s step is taken as two of 0.5 s");
    let (out, fresh) = up("reduce-dt-fresh", &warming_two_blocks(0.5, "abort"));
    assert!(out.status.success(), "{}", stderr(&out));
    for participant in ["solid", "fluid"] {
        let (_, a, _) = last_fields(&reduced, participant, "temperature");
        let (_, b, _) = last_fields(&fresh, participant, "temperature");
        let diff = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        eprintln!("{participant}: reduced dt against a fresh 0.5 s run, max |dT| = {diff:.3e} K");
        assert!(diff < 1e-9 * 320.0, "{participant}: {diff} K");
    }
}

/// The OpenFOAM twins (skipped loudly without OpenFOAM outside CI, as in
/// e2e_openfoam.rs): 3.1, 3.2, the rock face and 3.3's fast regime.
#[test]
fn the_openfoam_cases_converge_with_the_defaults() {
    if !openfoam_ready("OpenFOAM convergence test") {
        return;
    }
    converges(
        "defaults-couette-openfoam",
        &case_text("couette", "tfsi_openfoam.toml"),
    );
    converges(
        "defaults-two-blocks-openfoam",
        &case_text("two_blocks", "tfsi_openfoam.toml"),
    );
    let rock_face =
        case_text("rock_face", "tfsi_openfoam.toml").replace("end_time = 1.0", "end_time = 0.15");
    assert!(rock_face.contains("end_time = 0.15"));
    converges("defaults-rock-face-openfoam", &rock_face);
    let fast = case_text("flow_regimes", "tfsi_openfoam_fast.toml")
        .replace("end_time = 0.8", "end_time = 0.02");
    assert!(fast.contains("end_time = 0.02"));
    converges("defaults-flow-regimes-openfoam", &fast);
}
