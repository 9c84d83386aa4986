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
//! - `overhead = wall - solve`, split into zenoh + launch, until both
//!   registered (process start, the participants' set-up before they
//!   register, zenoh), meshes + transfer build, record start, the wait for
//!   the participants' set-up after registering (the first advance), in the
//!   loop: `exchange` (advance round trips minus the solves and that wait:
//!   encode, zenoh, decode), `transfer` (B, Bᵀ, geometry), `acceleration`,
//!   `commit` (participants writing output), record and rest; then finish
//!   and exit;
//! - the overhead without the participants' own set-up and output: minus
//!   the set-up the coordinator waited for (the longer of the two set-ups
//!   before registering, which run at the same time, plus how long the
//!   first advances waited for the set-up after registering; the rest of
//!   that set-up ran beside the transfer build and cost the run nothing)
//!   and the output seconds they report for commits and finish.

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
    /// Seconds after start: both participants launched, both registered,
    /// transfer built, record started, loop over, finished, exited.
    launched: f64,
    registered: f64,
    transfer_built: f64,
    record_started: f64,
    finished: f64,
    /// Participants' set-up before registering (solid, fluid) and after
    /// (first advance), as they report it.
    setup_before: [f64; 2],
    setup_after: [f64; 2],
    /// Of the first advance round trips, the wait for that set-up.
    setup_wait: f64,
    /// Output seconds the participants report: commits (sum) and finish
    /// (the longer: they finish at the same time).
    commit_output: f64,
    finish_output: f64,
    solve: f64,
    exchange: f64,
    transfer: f64,
    acceleration: f64,
    commit: f64,
    iterations: usize,
    steps: usize,
    load: [String; 2],
}

impl Measured {
    /// The participants' set-up on the run's critical path: the registration
    /// waits for the longer of the two set-ups before registering, the first
    /// advances for what is left of the set-up after it.
    fn setup(&self) -> f64 {
        self.setup_before.iter().copied().fold(0.0, f64::max) + self.setup_wait
    }
    fn own(&self) -> f64 {
        self.wall - self.solve - self.setup() - self.commit_output - self.finish_output
    }
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".into())
}

/// The numbers after `key` in `line` ("... key 0.123 s ..."), in order.
fn numbers_after(line: &str, key: &str) -> Vec<f64> {
    line.find(key)
        .map(|i| {
            line[i + key.len()..]
                .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == 'e'))
                .filter_map(|w| w.parse::<f64>().ok())
                .collect()
        })
        .unwrap_or_default()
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
    let load_before = load_average();
    let started = Instant::now();
    let mut child = Command::new(coordinator)
        .args(["up", "--quiet", "--output"])
        .arg(dir)
        .arg(case)
        .env("RUST_LOG", "info")
        .env("NO_COLOR", "1")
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
    let registered = at(&lines, "both registered").ok_or_else(|| missing("both registered"))?;
    let transfer_built = at(&lines, "transfer: ").ok_or_else(|| missing("transfer"))?;
    let record_started = at(&lines, "record started").ok_or_else(|| missing("record started"))?;
    let finished = at(&lines, "finished in ").ok_or_else(|| missing("finished in"))?;
    let line = |needle: &str| {
        lines
            .iter()
            .rev()
            .find(|(_, l)| l.contains(needle))
            .map(|(_, l)| l.as_str())
            .unwrap_or("")
    };
    let before = |who: &str| {
        numbers_after(line("both registered"), &format!("{who} "))
            .first()
            .copied()
            .unwrap_or(0.0)
    };
    let finish_output = ["solid", "fluid"]
        .iter()
        .map(|who| {
            numbers_after(line("participants' last output"), &format!("{who} "))
                .first()
                .copied()
                .unwrap_or(0.0)
        })
        .fold(0.0, f64::max);
    let record = RunRecord::read(&dir.join("run.mcap")).map_err(|e| e.to_string())?;
    let sum = |key: &str| -> f64 {
        record
            .iterations
            .iter()
            .filter_map(|i| i.timings.get(key))
            .sum()
    };
    let step_sum =
        |key: &str| -> f64 { record.steps.iter().filter_map(|s| s.timings.get(key)).sum() };
    let solve = sum("fluid_advance") + sum("solid_advance");
    let setup_wait = sum("fluid_setup_wait") + sum("solid_setup_wait");
    Ok(Measured {
        wall,
        loop_seconds,
        launched,
        registered,
        transfer_built,
        record_started,
        finished,
        setup_before: [before("solid"), before("fluid")],
        setup_after: [sum("solid_setup"), sum("fluid_setup")],
        setup_wait,
        commit_output: step_sum("fluid_commit") + step_sum("solid_commit"),
        finish_output,
        solve,
        exchange: sum("fluid") + sum("solid") - solve - setup_wait,
        transfer: sum("transfer"),
        acceleration: sum("acceleration"),
        commit: step_sum("commit"),
        iterations: record.iterations.len(),
        steps: record.steps.len(),
        load: [load_before, load_average()],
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
                "run {r}: wall {:.3} s, solve {:.3} s, overhead {:.3} s = {:.1} %, without the participants' set-up and output {:.3} s = {:.1} % (load average {} before, {} after)",
                m.wall,
                m.solve,
                over,
                100.0 * over / m.wall,
                m.own(),
                100.0 * m.own() / m.wall,
                m.load[0],
                m.load[1],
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
    let in_loop_rest = m.loop_seconds
        - m.solve
        - m.setup_wait
        - m.exchange
        - m.transfer
        - m.acceleration
        - m.commit;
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
        "  zenoh + launch {:.3} s ({:.1} %), until both registered {:.3} s ({:.1} %), meshes + transfer build {:.3} s ({:.1} %), record start {:.3} s ({:.1} %)",
        m.launched,
        pct(m.launched),
        m.registered - m.launched,
        pct(m.registered - m.launched),
        m.transfer_built - m.registered,
        pct(m.transfer_built - m.registered),
        m.record_started - m.transfer_built,
        pct(m.record_started - m.transfer_built),
    );
    println!(
        "  participants' set-up (own work) before registering: solid {:.3} s, fluid {:.3} s; after: solid {:.3} s, fluid {:.3} s; the first advances waited {:.3} s ({:.1} %) for it",
        m.setup_before[0],
        m.setup_before[1],
        m.setup_after[0],
        m.setup_after[1],
        m.setup_wait,
        pct(m.setup_wait)
    );
    println!(
        "  in the loop: exchange {:.4} s ({:.2} %), transfer {:.4} s ({:.2} %), acceleration {:.4} s ({:.2} %), commit {:.4} s ({:.2} %; participants' output {:.4} s), record and rest {:.4} s ({:.2} %)",
        m.exchange,
        pct(m.exchange),
        m.transfer,
        pct(m.transfer),
        m.acceleration,
        pct(m.acceleration),
        m.commit,
        pct(m.commit),
        m.commit_output,
        in_loop_rest,
        pct(in_loop_rest)
    );
    println!(
        "  after the loop: finish {:.3} s ({:.1} %; participants' last output {:.3} s), exit {:.3} s ({:.1} %)",
        m.finished - m.record_started - m.loop_seconds,
        pct(m.finished - m.record_started - m.loop_seconds),
        m.finish_output,
        m.wall - m.finished,
        pct(m.wall - m.finished),
    );
    println!(
        "  overhead without the participants' set-up ({:.3} s waited for) and output ({:.3} s): {:.3} s ({:.1} %); load average {} before, {} after",
        m.setup(),
        m.commit_output + m.finish_output,
        m.own(),
        pct(m.own()),
        m.load[0],
        m.load[1]
    );
    Ok(())
}
