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
