//! Coupling overhead of `coordinator up`: its wall time minus the
//! participants' own solve time, as a fraction of the run.
//!
//! ```text
//! cargo build --release --bins
//! target/release/bench_overhead cases/two_blocks/tfsi.toml [refine] [repeats]
//! ```
//!
//! Runs the `coordinator` next to this binary on the case (every
//! `cells = [a, b(, c)]` multiplied by `refine`, default 1), `repeats` times
//! (default 3), into a scratch directory; times its stderr lines as they
//! arrive and reads the per-iteration timings back from run.mcap. For the
//! median run by wall time it prints:
//!
//! - `wall`: the whole `coordinator up` process, launch to exit;
//! - `solve`: the participants' own `advance` time, as they report it;
//! - `overhead = wall - solve`, split into zenoh + launch, the participants'
//!   set-up until both registered (their meshes, assembly, initial output),
//!   meshes + transfer build, in the loop: `exchange` (advance round trips
//!   minus the solves: encode, zenoh, decode), `transfer` (B, Bᵀ, geometry),
//!   `acceleration`, `commit` (participants writing output), record and
//!   rest; then record set-up, finish and exit;
//! - the overhead without the participants' set-up and output.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use tfsi_coordinator::record::RunRecord;

fn refine_cells(text: &str, factor: usize) -> Result<String, String> {
    if factor == 1 {
        return Ok(text.to_string());
    }
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(i) = rest.find("cells = [") {
        let start = i + "cells = [".len();
        out.push_str(&rest[..start]);
        let end = rest[start..].find(']').ok_or("a `cells = [` without `]`")? + start;
        let scaled: Result<Vec<String>, String> = rest[start..end]
            .split(',')
            .map(|n| {
                n.trim()
                    .parse::<usize>()
                    .map(|n| (n * factor).to_string())
                    .map_err(|e| format!("cells entry `{}`: {e}", n.trim()))
            })
            .collect();
        out.push_str(&scaled?.join(", "));
        rest = &rest[end..];
    }
    out.push_str(rest);
    Ok(out)
}

struct Measured {
    wall: f64,
    loop_seconds: f64,
    /// Seconds after start: both participants launched, both registered
    /// (their own set-up done), transfer built.
    launched: f64,
    registered: f64,
    transfer_built: f64,
    solve: f64,
    exchange: f64,
    transfer: f64,
    acceleration: f64,
    commit: f64,
    iterations: usize,
    steps: usize,
}

/// Seconds from the coordinator's start at which a stderr line containing
/// `needle` arrived (the last such line).
fn at(lines: &[(f64, String)], needle: &str) -> Option<f64> {
    lines
        .iter()
        .rev()
        .find(|(_, l)| l.contains(needle))
        .map(|(t, _)| *t)
}

fn run_once(coordinator: &Path, case: &Path, dir: &Path) -> Result<Measured, String> {
    use std::io::BufRead;
    let _ = std::fs::remove_dir_all(dir);
    let started = Instant::now();
    let mut child = Command::new(coordinator)
        .args(["up", "--quiet", "--output"])
        .arg(dir)
        .arg(case)
        .env("RUST_LOG", "info")
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .map_err(|e| format!("{}: {e}", coordinator.display()))?;
    // Each line with the time it arrived: the phases before the loop.
    let mut lines: Vec<(f64, String)> = Vec::new();
    let stderr = child.stderr.take().ok_or("no stderr")?;
    for line in std::io::BufReader::new(stderr).lines() {
        let line = line.map_err(|e| e.to_string())?;
        lines.push((started.elapsed().as_secs_f64(), line));
    }
    let status = child.wait().map_err(|e| e.to_string())?;
    let wall = started.elapsed().as_secs_f64();
    let err: String = lines
        .iter()
        .map(|(_, l)| l.as_str())
        .collect::<Vec<_>>()
        .join("\n");
    if !status.success() {
        return Err(format!("coordinator up failed:\n{err}"));
    }
    // "... in <loop> s (participants' solves ..." on the last line.
    let loop_seconds = lines
        .iter()
        .rev()
        .find_map(|(_, l)| {
            let i = l.find(" coupling iterations ")?;
            let after = &l[i..];
            let j = after.find(" in ")? + 4;
            after[j..].split_whitespace().next()?.parse::<f64>().ok()
        })
        .ok_or_else(|| format!("no loop time in the coordinator's output:\n{err}"))?;
    let missing = |what: &str| format!("no `{what}` line in the coordinator's output:\n{err}");
    let launched = at(&lines, "started fluid").ok_or_else(|| missing("started fluid"))?;
    let registered = at(&lines, "registered").ok_or_else(|| missing("registered"))?;
    let transfer_built = at(&lines, "transfer: ").ok_or_else(|| missing("transfer"))?;
    let record = RunRecord::read(&dir.join("run.mcap")).map_err(|e| e.to_string())?;
    let sum = |key: &str| -> f64 {
        record
            .iterations
            .iter()
            .filter_map(|i| i.timings.get(key))
            .sum()
    };
    let solve = sum("fluid_advance") + sum("solid_advance");
    Ok(Measured {
        wall,
        loop_seconds,
        launched,
        registered,
        transfer_built,
        solve,
        exchange: sum("fluid") + sum("solid") - solve,
        transfer: sum("transfer"),
        acceleration: sum("acceleration"),
        commit: record
            .steps
            .iter()
            .filter_map(|s| s.timings.get("commit"))
            .sum(),
        iterations: record.iterations.len(),
        steps: record.steps.len(),
    })
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: bench_overhead <tfsi.toml> [refine] [repeats]";
    let case = PathBuf::from(args.get(1).ok_or(usage)?);
    let refine: usize = args
        .get(2)
        .map(|s| s.parse().map_err(|_| usage))
        .transpose()?
        .unwrap_or(1);
    let repeats: usize = args
        .get(3)
        .map(|s| s.parse().map_err(|_| usage))
        .transpose()?
        .unwrap_or(3);
    let text = std::fs::read_to_string(&case).map_err(|e| format!("{}: {e}", case.display()))?;
    let text = refine_cells(&text, refine)?;
    let here = std::env::current_exe()
        .map_err(|e| e.to_string())?
        .parent()
        .ok_or("no executable directory")?
        .to_path_buf();
    let coordinator = here.join("coordinator");
    let scratch = std::env::temp_dir().join(format!("tfsi-bench-overhead-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).map_err(|e| e.to_string())?;
    // The case's mesh files, if any, are relative to the case: keep it there.
    let case_copy = case
        .parent()
        .unwrap_or(Path::new("."))
        .join(format!(".bench_overhead_{}.toml", std::process::id()));
    std::fs::write(&case_copy, &text).map_err(|e| e.to_string())?;
    let mut runs = Vec::new();
    let result = (|| {
        for r in 0..repeats {
            let m = run_once(&coordinator, &case_copy, &scratch.join("run"))?;
            let over = m.wall - m.solve;
            println!(
                "run {r}: wall {:.3} s, solve {:.3} s, overhead {:.3} s = {:.1} % (set-up until registered {:.3} s, loop {:.3} s)",
                m.wall,
                m.solve,
                over,
                100.0 * over / m.wall,
                m.registered - m.launched,
                m.loop_seconds,
            );
            runs.push(m);
        }
        Ok::<(), String>(())
    })();
    let _ = std::fs::remove_file(&case_copy);
    let _ = std::fs::remove_dir_all(&scratch);
    result?;
    // Median run by wall time.
    runs.sort_by(|a, b| a.wall.total_cmp(&b.wall));
    let m = &runs[runs.len() / 2];
    let over = m.wall - m.solve;
    let setup = m.registered - m.launched;
    let after_loop = m.wall - m.transfer_built - m.loop_seconds;
    let in_loop_rest =
        m.loop_seconds - m.solve - m.exchange - m.transfer - m.acceleration - m.commit;
    let own = over - setup - m.commit;
    let pct = |x: f64| 100.0 * x / m.wall;
    println!(
        "median of {}: {} (refine {refine}), {} steps, {} iterations: wall {:.3} s, solve {:.3} s ({:.1} %), overhead = wall - solve {:.3} s ({:.1} %)",
        runs.len(),
        case.display(),
        m.steps,
        m.iterations,
        m.wall,
        m.solve,
        pct(m.solve),
        over,
        pct(over)
    );
    println!(
        "  zenoh + launch {:.3} s ({:.1} %), participants' set-up until registered {:.3} s ({:.1} %), meshes + transfer build {:.3} s ({:.1} %)",
        m.launched,
        pct(m.launched),
        setup,
        pct(setup),
        m.transfer_built - m.registered,
        pct(m.transfer_built - m.registered)
    );
    println!(
        "  in the loop: exchange {:.4} s ({:.2} %), transfer {:.4} s ({:.2} %), acceleration {:.4} s ({:.2} %), commit (participants' output) {:.4} s ({:.2} %), record and rest {:.4} s ({:.2} %)",
        m.exchange,
        pct(m.exchange),
        m.transfer,
        pct(m.transfer),
        m.acceleration,
        pct(m.acceleration),
        m.commit,
        pct(m.commit),
        in_loop_rest,
        pct(in_loop_rest)
    );
    println!(
        "  record set-up, finish and exit {:.3} s ({:.1} %); overhead without the participants' set-up and output {:.3} s ({:.1} %)",
        after_loop,
        pct(after_loop),
        own,
        pct(own)
    );
    Ok(())
}
