//! Replay: the summary table matches steps.csv, the VTU export holds the
//! recorded fields of each accepted iteration (read back by meshio), and
//! the recorded field sets come back for re-driving a participant.

mod record_common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use record_common::*;
use tfsi_coordinator::record::{
    export_vtu, field_set, summary, FieldResidual, RunRecord, StepRecord, StepsCsv,
};

/// steps.csv as columns by name.
fn read_csv(path: &Path) -> Vec<BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            assert_eq!(cells.len(), header.len(), "row {l}");
            header
                .iter()
                .zip(cells)
                .map(|(h, c)| (h.to_string(), c.to_string()))
                .collect()
        })
        .collect()
}

/// The summary's per-step table as columns by name.
fn read_table(text: &str) -> Vec<BTreeMap<String, String>> {
    let mut lines = text
        .lines()
        .skip_while(|l| !l.trim_start().starts_with("step  "));
    let header: Vec<&str> = lines
        .next()
        .expect("no table header")
        .split_whitespace()
        .collect();
    lines
        .take_while(|l| !l.trim().is_empty())
        .map(|l| {
            let cells: Vec<&str> = l.split_whitespace().collect();
            assert_eq!(cells.len(), header.len(), "row {l}");
            header
                .iter()
                .zip(cells)
                .map(|(h, c)| (h.to_string(), c.to_string()))
                .collect()
        })
        .collect()
}

/// `printed` (a `{:.Ne}` rendering) equals `exact` to the digits it shows:
/// within half a unit of its last mantissa digit.
fn shows(printed: &str, exact: f64) -> bool {
    let p: f64 = printed.parse().unwrap();
    if exact.is_nan() || p.is_nan() {
        return exact.is_nan() && p.is_nan();
    }
    let (mantissa, exp) = printed.split_once('e').unwrap();
    let decimals = mantissa.split_once('.').map_or(0, |(_, d)| d.len()) as i32;
    let exp: i32 = exp.parse().unwrap();
    (p - exact).abs() <= 0.5 * 10f64.powi(exp - decimals) * (1.0 + 1e-9)
}

#[test]
fn summary_table_matches_steps_csv() {
    let dir = dir("record_summary");
    let (run, rec) = write_run(&dir, None);
    rec.unwrap().finish().unwrap();
    let record = RunRecord::read(&dir.join("run.mcap")).unwrap();
    let text = summary(&record);
    println!("{text}");
    let csv = read_csv(&dir.join("steps.csv"));
    let table = read_table(&text);
    assert_eq!(csv.len(), run.steps.len());
    assert_eq!(table.len(), run.steps.len());

    let csv_header = std::fs::read_to_string(dir.join("steps.csv")).unwrap();
    assert_eq!(
        csv_header.lines().next().unwrap(),
        "time,step,iterations,converged,residual_displacement_abs,residual_displacement_rel,\
         residual_temperature_abs,residual_temperature_rel,force_x,force_y,heat_rate,dt,\
         contraction,flags,heat_stored,heat_boundary,heat_source,heat_exchange_mismatch,\
         heat_imbalance,heat_imbalance_rel,fluid_temperature_min,fluid_temperature_max,\
         solid_temperature_min,solid_temperature_max,data_min,data_max"
    );
    for ((c, t), s) in csv.iter().zip(&table).zip(&run.steps) {
        // steps.csv is exact: it parses back to the recorded numbers.
        assert_eq!(c["step"].parse::<u64>().unwrap(), s.step);
        assert_eq!(
            c["time"].parse::<f64>().unwrap().to_bits(),
            s.time.to_bits()
        );
        assert_eq!(
            c["heat_rate"].parse::<f64>().unwrap().to_bits(),
            s.solid_heat.to_bits()
        );
        assert_eq!(
            c["force_x"].parse::<f64>().unwrap().to_bits(),
            s.solid_force[0].to_bits()
        );
        // Every steps.csv column appears in the summary with the same value
        // to the digits shown.
        for (name, value) in c {
            let shown = t
                .get(name)
                .unwrap_or_else(|| panic!("summary lacks {name}"));
            match name.as_str() {
                "step" | "iterations" => assert_eq!(shown, value),
                "converged" => assert_eq!(shown == "yes", value == "true", "{name}"),
                "flags" if value.is_empty() => assert_eq!(shown, "-"),
                "flags" => assert_eq!(shown, value),
                _ => assert!(
                    shows(shown, value.parse().unwrap()),
                    "step {} {name}: summary {shown}, csv {value}",
                    s.step
                ),
            }
        }
        for (phase, seconds) in &s.timings {
            assert!(shows(&t[&format!("seconds_{phase}")], *seconds), "{phase}");
        }
    }
    assert!(text.contains("participant solid: 2D mesh, 15 points, 8 cells (quad4), space Q1"));
    assert!(text.contains("3 accepted steps, 9 iterations, 45 field frames"));
    assert!(!text.contains("TRUNCATED") && !text.contains("not accepted"));
}

#[test]
fn steps_csv_numbers_read_back_exactly_and_stay_short() {
    let dir = dir("record_csv_numbers");
    let path = dir.join("steps.csv");
    let mut csv = StepsCsv::create(&path).unwrap();
    let awkward = [
        1e-300,
        -6.02214076e23,
        0.1 + 0.2,
        -0.0,
        f64::from_bits(1),
        2.5e-5,
        f64::INFINITY,
    ];
    let mut step = StepRecord {
        step: 0,
        time: 1e-9,
        iterations: 1,
        converged: true,
        residuals: vec![FieldResidual {
            field: "temperature".into(),
            absolute: awkward[0],
            relative: f64::NAN,
            scale: 300.0,
        }],
        solid_force: vec![awkward[1], awkward[2]],
        solid_heat: awkward[3],
        timings: BTreeMap::new(),
        dt: 0.25,
        contraction: f64::NAN,
        flags: vec!["unconverged".into(), "reduced_dt".into()],
        heat: None,
        temperature: None,
    };
    csv.append(&step).unwrap();
    step.step = 1;
    step.time = awkward[4];
    step.residuals[0].absolute = awkward[5];
    step.solid_heat = awkward[6];
    csv.append(&step).unwrap();
    let rows = read_csv(&path);
    let text = std::fs::read_to_string(&path).unwrap();
    // Two rows of shortest-form numbers (and NaN for the heat and bounds a
    // hand-made record leaves out) after the header.
    let header = text.lines().next().unwrap().len();
    assert!(text.len() < header + 2 * 150, "{text}");
    let num = |r: &BTreeMap<String, String>, k: &str| r[k].parse::<f64>().unwrap().to_bits();
    assert_eq!(num(&rows[0], "time"), 1e-9f64.to_bits());
    assert_eq!(
        num(&rows[0], "residual_temperature_abs"),
        awkward[0].to_bits()
    );
    assert!(rows[0]["residual_temperature_rel"]
        .parse::<f64>()
        .unwrap()
        .is_nan());
    assert_eq!(num(&rows[0], "force_x"), awkward[1].to_bits());
    assert_eq!(num(&rows[0], "force_y"), awkward[2].to_bits());
    assert_eq!(num(&rows[0], "heat_rate"), awkward[3].to_bits());
    assert_eq!(num(&rows[1], "time"), awkward[4].to_bits());
    assert_eq!(
        num(&rows[1], "residual_temperature_abs"),
        awkward[5].to_bits()
    );
    assert_eq!(num(&rows[1], "heat_rate"), awkward[6].to_bits());

    // A row whose columns differ from the header's is refused, naming it.
    step.step = 2;
    step.residuals[0].field = "velocity".into();
    let e = csv.append(&step).unwrap_err().to_string();
    assert!(
        e.contains("step 2") && e.contains("velocity") && e.contains("temperature"),
        "{e}"
    );
    step.residuals[0].field = "temperature".into();
    step.solid_force.push(0.0);
    let e = csv.append(&step).unwrap_err().to_string();
    assert!(e.contains("3 components"), "{e}");
    assert_eq!(read_csv(&path).len(), 2);
}

#[test]
fn summary_of_an_interrupted_run_shows_the_step_in_flight() {
    let dir = dir("record_summary_interrupted");
    // Step 0 has 3 iterations; 5 in total leaves two of step 1, unaccepted.
    let (_run, rec) = write_run(&dir, Some(5));
    std::mem::forget(rec);
    let record = RunRecord::read(&dir.join("run.mcap")).unwrap();
    let text = summary(&record);
    println!("{text}");
    assert!(text.contains("TRUNCATED"), "{text}");
    assert!(text.contains("step 1 not accepted: 2 iterations recorded, the last (iteration 1)"));
    assert_eq!(read_table(&text).len(), 1);
}

/// meshio's view of a VTU: (section, name) -> (shape, little-endian f64 bits).
type Arrays = BTreeMap<(String, String), (Vec<usize>, Vec<u64>)>;

fn meshio_arrays(vtu: &Path) -> Option<Arrays> {
    const DUMP: &str = r#"
import sys, meshio, numpy as np
m = meshio.read(sys.argv[1])
def out(section, name, arr):
    a = np.ascontiguousarray(np.asarray(arr).astype("<f8"))
    print(section, name, ",".join(map(str, a.shape)), a.tobytes().hex() or "-")
out("points", "-", m.points)
for k, v in m.point_data.items():
    out("point_data", k, v)
for k, v in m.cell_data.items():
    out("cell_data", k, np.concatenate([np.asarray(x) for x in v]))
"#;
    let ok = Command::new("python3")
        .args(["-c", "import meshio, numpy"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ok {
        if std::env::var_os("CI").is_some() {
            panic!("meshio is required under CI: run scripts/test.sh (or pip install meshio)");
        }
        eprintln!("SKIPPED: meshio not installed (pip install meshio)");
        return None;
    }
    let out = Command::new("python3")
        .args(["-c", DUMP])
        .arg(vtu)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut arrays = BTreeMap::new();
    for line in String::from_utf8(out.stdout).unwrap().lines() {
        let parts: Vec<&str> = line.split(' ').collect();
        let shape = parts[2].split(',').map(|s| s.parse().unwrap()).collect();
        let hex = parts[3];
        let bytes: Vec<u8> = if hex == "-" {
            vec![]
        } else {
            (0..hex.len())
                .step_by(2)
                .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
                .collect()
        };
        let bits = bytes
            .chunks_exact(8)
            .map(|c| u64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        arrays.insert((parts[0].to_string(), parts[1].to_string()), (shape, bits));
    }
    Some(arrays)
}

#[test]
fn exported_vtu_holds_the_accepted_iteration_of_each_step() {
    let dir = dir("record_export");
    let (run, rec) = write_run(&dir, None);
    rec.unwrap().finish().unwrap();
    let record = RunRecord::read(&dir.join("run.mcap")).unwrap();
    let out = dir.join("export");
    let files = export_vtu(&record, &out).unwrap();
    let pvds: Vec<_> = files
        .iter()
        .filter(|f| f.extension().unwrap() == "pvd")
        .collect();
    assert_eq!(pvds, [&out.join("solid.pvd"), &out.join("fluid.pvd")]);
    assert_eq!(files.len(), 2 + 2 * run.steps.len());

    for (participant, mesh) in [("solid", &run.solid_mesh), ("fluid", &run.fluid_mesh)] {
        // The series lists one VTU per accepted step at the step's time.
        let pvd = std::fs::read_to_string(out.join(format!("{participant}.pvd"))).unwrap();
        let entries: Vec<(f64, String)> = pvd
            .lines()
            .filter(|l| l.contains("<DataSet"))
            .map(|l| {
                let attr = |k: &str| {
                    let start = l.find(&format!("{k}=\"")).unwrap() + k.len() + 2;
                    l[start..start + l[start..].find('"').unwrap()].to_string()
                };
                (attr("timestep").parse().unwrap(), attr("file"))
            })
            .collect();
        assert_eq!(entries.len(), run.steps.len());
        for ((time, file), step) in entries.iter().zip(&run.steps) {
            assert_eq!(time.to_bits(), step.time.to_bits());
            let Some(arrays) = meshio_arrays(&out.join(file)) else {
                return;
            };
            let points: Vec<u64> = mesh.points.iter().flatten().map(|x| x.to_bits()).collect();
            assert_eq!(arrays[&("points".into(), "-".into())].1, points);
            let last = ITERATIONS[step.step as usize] - 1;
            let written: Vec<&Written> = run
                .fields
                .iter()
                .filter(|w| {
                    w.participant == participant && w.step == step.step && w.iteration == last
                })
                .collect();
            assert!(!written.is_empty());
            let section = if participant == "solid" {
                "point_data"
            } else {
                "cell_data"
            };
            for w in written {
                let (shape, bits) = &arrays[&(section.to_string(), w.field.to_string())];
                let n = w.values.len() / w.components;
                // 2-vectors are padded to 3 components for ParaView.
                let stored = if w.components == 2 { 3 } else { w.components };
                assert_eq!(shape[0], n, "{participant} {}", w.field);
                assert_eq!(bits.len(), n * stored);
                for i in 0..n {
                    for c in 0..stored {
                        let want = if c < w.components {
                            w.values[i * w.components + c].to_bits()
                        } else {
                            0.0f64.to_bits()
                        };
                        assert_eq!(
                            bits[i * stored + c],
                            want,
                            "{participant} {} [{i}][{c}]",
                            w.field
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn recorded_inputs_and_outputs_come_back_for_redriving() {
    let dir = dir("record_redrive");
    let (run, rec) = write_run(&dir, None);
    rec.unwrap().finish().unwrap();
    let record = RunRecord::read(&dir.join("run.mcap")).unwrap();
    let inputs = ["solid_fraction", "velocity"];
    let got = field_set(&record, "fluid", 1, 2, &inputs).unwrap();
    let outputs = field_set(&record, "fluid", 1, 2, &["temperature"]).unwrap();
    for (frame, name) in
        got.iter()
            .chain(&outputs)
            .zip(["solid_fraction", "velocity", "temperature"])
    {
        let w = run
            .fields
            .iter()
            .find(|w| {
                w.participant == "fluid" && w.field == name && w.step == 1 && w.iteration == 2
            })
            .unwrap();
        assert_eq!(frame.field, name);
        assert_eq!(frame.components, w.components);
        assert_eq!(bits(&frame.values), bits(&w.values));
    }
    let e = field_set(&record, "fluid", 1, 2, &["pressure"])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("pressure") && e.contains("velocity") && e.contains("step 1 iteration 2"),
        "{e}"
    );
    let e = field_set(&record, "fluid", 9, 0, &["velocity"])
        .unwrap_err()
        .to_string();
    assert!(e.contains("nothing"), "{e}");
}
