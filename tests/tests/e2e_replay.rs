//! `coordinator replay` on real runs: the summary against steps.csv, the VTU
//! export against the participants' own output, and re-driving the fluid
//! and the solid from the record.

mod common;
use common::*;
use std::ffi::OsStr;
use std::path::Path;

use tfsi_coordinator::redrive::{redrive, RedriveOptions};

fn run_case(name: &str, text: &str) -> std::path::PathBuf {
    let (out, run) = up(name, text);
    assert!(out.status.success(), "{}", stderr(&out));
    run
}

/// A value as the summary prints it (`yes`/`no` for booleans).
fn summary_value(v: &str) -> f64 {
    match v {
        "yes" => 1.0,
        "no" => 0.0,
        _ => v.parse().unwrap_or_else(|_| panic!("not a number: {v}")),
    }
}

fn csv_value(v: &str) -> f64 {
    match v {
        "true" => 1.0,
        "false" => 0.0,
        _ => v.parse().unwrap_or_else(|_| panic!("not a number: {v}")),
    }
}

/// Every steps.csv column of every row appears in the `replay` table with
/// the same value, to the table's printed precision (5 significant digits,
/// 7 for time).
fn summary_matches_csv(run: &Path) -> usize {
    let out = coordinator(&[OsStr::new("replay"), run.join("run.mcap").as_os_str()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    let mut lines = text
        .lines()
        .skip_while(|l| !l.trim_start().starts_with("step "));
    let header: Vec<&str> = lines.next().expect("a table").split_whitespace().collect();
    let rows: Vec<Vec<&str>> = lines
        .take_while(|l| !l.trim().is_empty())
        .map(|l| l.split_whitespace().collect())
        .collect();
    let csv = std::fs::read_to_string(run.join("steps.csv")).unwrap();
    let mut csv_lines = csv.lines();
    let csv_header: Vec<&str> = csv_lines.next().unwrap().split(',').collect();
    let csv_rows: Vec<Vec<&str>> = csv_lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), csv_rows.len(), "steps in summary vs csv");
    assert!(!rows.is_empty());
    let mut compared = 0;
    for (row, csv_row) in rows.iter().zip(&csv_rows) {
        assert_eq!(row.len(), header.len());
        for (c, name) in csv_header.iter().enumerate() {
            if *name == "flags" {
                // Text: `;`-joined in the csv, `-` for none in the summary.
                let shown = row[header.iter().position(|h| h == name).unwrap()];
                let want = if csv_row[c].is_empty() {
                    "-"
                } else {
                    csv_row[c]
                };
                assert_eq!(shown, want, "step {}: flags", csv_row[1]);
                continue;
            }
            let s = header
                .iter()
                .position(|h| h == name)
                .unwrap_or_else(|| panic!("summary has no column {name}: {header:?}"));
            let (a, b) = (summary_value(row[s]), csv_value(csv_row[c]));
            if a.is_nan() || b.is_nan() {
                assert!(
                    a.is_nan() && b.is_nan(),
                    "step {}: {name} {a} vs {b}",
                    csv_row[1]
                );
                compared += 1;
                continue;
            }
            let digits = if *name == "time" { 6 } else { 4 };
            let tol = 0.5001 * 10f64.powi(-digits) * b.abs();
            assert!(
                (a - b).abs() <= tol,
                "step {}: {name} is {a} in the summary, {b} in steps.csv",
                csv_row[1]
            );
            compared += 1;
        }
    }
    compared
}

#[test]
fn the_replay_summary_matches_steps_csv() {
    let two_blocks = run_case("summary-two-blocks", &transient_two_blocks(3));
    let n1 = summary_matches_csv(&two_blocks);
    // Couette has a non-zero force on the solid.
    let couette = run_case("summary-couette", &case("couette"));
    let n2 = summary_matches_csv(&couette);
    eprintln!("summary vs steps.csv: {n1} + {n2} values agree");
}

#[test]
fn the_vtu_export_equals_the_live_output_at_the_written_steps() {
    // Output every second step, so the export (every accepted step) and the
    // live series differ in length and are matched by time.
    let text = transient_two_blocks(4).replace("dt = 0.5\n", "dt = 0.5\nwrite_every = 2\n");
    let run = run_case("export", &text);
    let export = run.join("replay");
    let out = coordinator(&[
        OsStr::new("replay"),
        run.join("run.mcap").as_os_str(),
        OsStr::new("--export"),
        export.as_os_str(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    for (participant, fields) in [
        ("fluid", &["velocity", "temperature", "solid_fraction"][..]),
        ("solid", &["velocity", "temperature", "displacement"][..]),
    ] {
        let live = pvd_entries(&run.join(format!("{participant}.pvd")));
        let exported = pvd_entries(&export.join(format!("{participant}.pvd")));
        assert_eq!(
            exported.len(),
            4,
            "{participant}: one VTU per accepted step"
        );
        let mut matched = 0;
        for (t, live_vtu) in &live {
            let Some((_, exp_vtu)) = exported.iter().find(|(te, _)| te == t) else {
                assert_eq!(
                    *t, 0.0,
                    "{participant}: live output at t = {t} not exported"
                );
                continue;
            };
            assert_eq!(
                vtu_array(live_vtu, "Points"),
                vtu_array(exp_vtu, "Points"),
                "{participant} points at t = {t}"
            );
            for f in fields {
                assert!(vtu_has(live_vtu, f), "{participant} live output lacks {f}");
                let (a, b) = (vtu_array(live_vtu, f), vtu_array(exp_vtu, f));
                assert_eq!(a.len(), b.len(), "{participant} {f} at t = {t}");
                // Bit for bit: both are the same doubles, written by the
                // participant and recorded by the coordinator.
                assert!(
                    a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()),
                    "{participant} {f} at t = {t} differs: max {:e}",
                    a.iter()
                        .zip(&b)
                        .map(|(x, y)| (x - y).abs())
                        .fold(0.0, f64::max)
                );
            }
            matched += 1;
        }
        // t = 1 and t = 2 (write_every = 2; the last step is 4).
        assert_eq!(matched, 2, "{participant}: written steps compared");
        eprintln!(
            "{participant}: export equals live output at {matched} written steps ({})",
            fields.join(", ")
        );
    }
}

#[test]
fn redriving_the_fluid_and_the_solid_reproduces_their_recorded_outputs() {
    let run = run_case("redrive", &transient_two_blocks(3));
    let record = run.join("run.mcap");
    for participant in ["fluid", "solid"] {
        let report = redrive(&record, &RedriveOptions::new(participant)).unwrap();
        eprintln!("{report}");
        assert_eq!(report.steps, 3);
        assert!(report.iterations > 3, "steps need several iterations");
        let names: Vec<&str> = report
            .differences
            .iter()
            .map(|d| d.field.as_str())
            .collect();
        let expected: &[&str] = if participant == "fluid" {
            &["velocity", "temperature"]
        } else {
            &["velocity", "temperature", "displacement"]
        };
        assert_eq!(names, expected, "{participant}: fields compared");
        for d in &report.differences {
            assert_eq!(d.iterations, report.iterations);
            assert!(
                d.relative() <= 1e-12,
                "{participant} {}: {:e} relative",
                d.field,
                d.relative()
            );
        }
        assert!(report.passed());
    }
    // Couette moves the fluid: the velocity is compared on non-zero values.
    let run = run_case("redrive-couette", &case("couette"));
    let out = coordinator(&[
        OsStr::new("replay"),
        run.join("run.mcap").as_os_str(),
        OsStr::new("--redrive"),
        OsStr::new("fluid"),
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}\n{}", stderr(&out));
    assert!(text.contains("outputs reproduced"), "{text}");
    let report = redrive(&run.join("run.mcap"), &RedriveOptions::new("fluid")).unwrap();
    let u = &report.differences[0];
    assert_eq!(u.field, "velocity");
    assert!(u.max_recorded > 0.04, "{u:?}");
    assert!(u.relative() <= 1e-12, "{u:?}");
}

#[test]
fn a_redriven_participant_that_differs_is_reported_and_fails() {
    let run = run_case("redrive-differs", &transient_two_blocks(2));
    // The same fluid with another conductivity: its temperatures differ.
    let fluid_toml = run.join("fluid.toml");
    let text = std::fs::read_to_string(&fluid_toml).unwrap();
    assert!(text.contains("conductivity = 0.6"), "{text}");
    std::fs::write(
        &fluid_toml,
        text.replace("conductivity = 0.6", "conductivity = 0.66"),
    )
    .unwrap();
    let out = coordinator(&[
        OsStr::new("replay"),
        run.join("run.mcap").as_os_str(),
        OsStr::new("--redrive"),
        OsStr::new("fluid"),
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    let err = stderr(&out);
    assert!(!out.status.success(), "{text}");
    assert!(text.contains("OUTPUTS DIFFER"), "{text}");
    assert!(err.contains("does not reproduce"), "{err}");
    let report = redrive(&run.join("run.mcap"), &RedriveOptions::new("fluid")).unwrap();
    let t = report
        .differences
        .iter()
        .find(|d| d.field == "temperature")
        .unwrap();
    assert!(t.relative() > 1e-6, "{t:?}");
    eprintln!(
        "conductivity +10%: fluid temperature differs by {:.3e} K ({:.2e} relative)",
        t.max_abs,
        t.relative()
    );

    // Without the prepared config there is nothing to start: say so.
    std::fs::remove_file(&fluid_toml).unwrap();
    let out = coordinator(&[
        OsStr::new("replay"),
        run.join("run.mcap").as_os_str(),
        OsStr::new("--redrive"),
        OsStr::new("fluid"),
    ]);
    let err = stderr(&out);
    assert!(!out.status.success());
    assert!(
        err.contains("fluid.toml") && err.contains("is gone"),
        "{err}"
    );
}
