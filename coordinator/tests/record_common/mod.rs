//! A small coupled "run" written through the recorder, with everything that
//! was written kept for comparison.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use tfsi_coordinator::record::{FieldResidual, IterationRecord, Recorder, StepRecord, StepsCsv};
use tfsi_mesh::generate::{rectangle, Shape};
use tfsi_mesh::Mesh;

pub const CONFIG: &str = "[run]\nname = \"record-test\"\nend_time = 0.3\ndt = 0.1\n\n[coupling]\nmax_iterations = 5\ntolerance = 1e-6\n";

/// Iterations per step of the fixture run.
pub const ITERATIONS: [u64; 3] = [3, 4, 2];

/// One field as written.
#[derive(Debug, Clone)]
pub struct Written {
    pub participant: &'static str,
    pub field: &'static str,
    pub step: u64,
    pub iteration: u64,
    pub time: f64,
    pub components: usize,
    pub values: Vec<f64>,
}

pub struct Run {
    pub solid_mesh: Mesh,
    pub fluid_mesh: Mesh,
    pub fields: Vec<Written>,
    pub iterations: Vec<IterationRecord>,
    pub steps: Vec<StepRecord>,
    /// File length after each flush that closed an iteration (index as in
    /// `iterations`) and after each step record (index as in `steps`).
    pub iteration_ends: Vec<u64>,
    pub step_ends: Vec<u64>,
}

pub fn dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Deterministic values with the awkward bit patterns a record must keep:
/// -0.0, a subnormal, a NaN with a payload, an infinity.
pub fn values(seed: u64, n: usize) -> Vec<f64> {
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..n)
        .map(|i| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            match i % 97 {
                11 => -0.0,
                23 => f64::from_bits(3),
                41 => f64::from_bits(0x7FF8_0000_0000_BEEF),
                59 => f64::NEG_INFINITY,
                _ => (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0,
            }
        })
        .collect()
}

pub fn meshes() -> (Mesh, Mesh) {
    let solid = rectangle([0.2, 0.2], [0.6, 0.4], 4, 2, Shape::Quad).unwrap();
    let fluid = rectangle([0.0, 0.0], [1.0, 1.0], 6, 5, Shape::Triangle).unwrap();
    (solid, fluid)
}

/// Write the fixture run to `dir/run.mcap` and `dir/steps.csv`. Stops
/// after `stop_after` iterations in total (if given), leaving the recorder
/// unfinished, and returns it so a test can simulate a crash or a drop.
pub fn write_run(dir: &Path, stop_after: Option<usize>) -> (Run, Option<Recorder>) {
    let (solid_mesh, fluid_mesh) = meshes();
    let mcap_path = dir.join("run.mcap");
    let mut rec = Recorder::create(&mcap_path).unwrap();
    let mut csv = StepsCsv::create(&dir.join("steps.csv")).unwrap();
    rec.config(CONFIG).unwrap();
    rec.mesh("solid", &solid_mesh, "Q1").unwrap();
    rec.mesh("fluid", &fluid_mesh, "P0").unwrap();
    let len = || std::fs::metadata(&mcap_path).unwrap().len();

    let mut run = Run {
        solid_mesh: solid_mesh.clone(),
        fluid_mesh: fluid_mesh.clone(),
        fields: Vec::new(),
        iterations: Vec::new(),
        steps: Vec::new(),
        iteration_ends: Vec::new(),
        step_ends: Vec::new(),
    };
    let ns = solid_mesh.n_points();
    let nf = fluid_mesh.n_cells();
    let dt = 0.1;
    for (step, &n_it) in ITERATIONS.iter().enumerate() {
        let step = step as u64;
        let time = (step + 1) as f64 * dt;
        let mut step_timings = BTreeMap::new();
        for it in 0..n_it {
            if stop_after == Some(run.iterations.len()) {
                return (run, Some(rec));
            }
            let seed = 1000 * step + it;
            let specs: [(&'static str, &'static str, usize, usize); 5] = [
                ("solid", "displacement", 2, ns),
                ("solid", "temperature", 1, ns),
                ("fluid", "velocity", 2, nf),
                ("fluid", "temperature", 1, nf),
                ("fluid", "solid_fraction", 1, nf),
            ];
            for (k, &(p, f, c, n)) in specs.iter().enumerate() {
                run.fields.push(Written {
                    participant: p,
                    field: f,
                    step,
                    iteration: it,
                    time,
                    components: c,
                    values: values(seed * 10 + k as u64, c * n),
                });
            }
            for p in ["solid", "fluid"] {
                let these: Vec<&Written> = run
                    .fields
                    .iter()
                    .filter(|w| w.participant == p && w.step == step && w.iteration == it)
                    .collect();
                let list: Vec<(&str, usize, &[f64])> = these
                    .iter()
                    .map(|w| (w.field, w.components, w.values.as_slice()))
                    .collect();
                rec.fields(p, step, it, time, &list).unwrap();
            }
            let converged = it + 1 == n_it && step != 1;
            let r = 10f64.powi(-(it as i32) - 2) * (1.0 + step as f64 / 3.0);
            let timings = BTreeMap::from([
                ("fluid".to_string(), 0.25 + 0.01 * it as f64),
                ("solid".to_string(), 0.125 / 3.0),
                ("transfer".to_string(), 1e-3 * (step + 1) as f64),
            ]);
            for (k, v) in &timings {
                *step_timings.entry(k.clone()).or_insert(0.0) += v;
            }
            let record = IterationRecord {
                step,
                iteration: it,
                time,
                residuals: vec![
                    FieldResidual {
                        field: "displacement".to_string(),
                        absolute: r * 3.7e-6,
                        relative: r,
                        scale: 3.7e-6,
                    },
                    FieldResidual {
                        field: "temperature".to_string(),
                        absolute: r * 283.0,
                        // A diverged-looking entry: JSON must carry it.
                        relative: if step == 1 && it == 0 {
                            f64::NAN
                        } else {
                            r / 7.0
                        },
                        scale: 283.0,
                    },
                ],
                relaxation: 0.5 + 0.1 * it as f64,
                timings,
                converged,
                dt: 0.1,
            };
            rec.iteration(&record).unwrap();
            run.iteration_ends.push(len());
            run.iterations.push(record);
        }
        let last = run.iterations.last().unwrap();
        let step_record = StepRecord {
            step,
            time,
            iterations: n_it,
            converged: last.converged,
            residuals: last.residuals.clone(),
            solid_force: vec![-1.5e3 * (step + 1) as f64, 0.1 / 3.0],
            solid_heat: 42.0 + step as f64 / 7.0,
            timings: step_timings,
            dt: 0.1,
            contraction: 0.25 + step as f64 / 8.0,
            flags: if last.converged {
                Vec::new()
            } else {
                vec!["unconverged".into()]
            },
            heat: Some(tfsi_coordinator::record::StepHeat {
                stored: 1.5,
                boundary: 1.0,
                source: 0.25,
                exchange_mismatch: 1e-17,
                imbalance: 0.25,
                relative: 0.1,
            }),
            temperature: Some(tfsi_coordinator::record::TemperatureRange {
                fluid_min: 273.0,
                fluid_max: 283.5,
                solid_min: 273.25,
                solid_max: 283.0,
                data_min: 273.0,
                data_max: 283.0,
            }),
        };
        rec.step(&step_record).unwrap();
        csv.append(&step_record).unwrap();
        run.step_ends.push(len());
        run.steps.push(step_record);
    }
    (run, Some(rec))
}

/// Bit patterns, so NaN payloads and -0.0 compare exactly.
pub fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// IterationRecord equality up to NaN (JSON keeps NaN as null -> NaN).
pub fn same_iteration(a: &IterationRecord, b: &IterationRecord) -> bool {
    let num = |x: f64, y: f64| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan());
    a.step == b.step
        && a.iteration == b.iteration
        && num(a.time, b.time)
        && num(a.relaxation, b.relaxation)
        && a.converged == b.converged
        && a.timings.len() == b.timings.len()
        && a.timings
            .iter()
            .zip(&b.timings)
            .all(|((k, x), (l, y))| k == l && num(*x, *y))
        && a.residuals.len() == b.residuals.len()
        && a.residuals.iter().zip(&b.residuals).all(|(x, y)| {
            x.field == y.field && num(x.absolute, y.absolute) && num(x.relative, y.relative)
        })
}
