//! Cost of recording one coupling iteration (fields + iteration record +
//! flush) and of reading the record back. Ignored by default; run with
//!
//!     cargo test --release -p tfsi-coordinator --test record_bench -- --ignored --nocapture

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use tfsi_coordinator::record::{Durability, FieldResidual, IterationRecord, Recorder, RunRecord};

fn iteration_record(step: u64, iteration: u64) -> IterationRecord {
    IterationRecord {
        step,
        iteration,
        time: 0.1 * (step + 1) as f64,
        residuals: vec![FieldResidual {
            field: "velocity".into(),
            absolute: 1e-3,
            relative: 1e-5,
            scale: 0.1,
        }],
        relaxation: 0.5,
        timings: BTreeMap::from([("fluid".into(), 1.0), ("solid".into(), 0.5)]),
        converged: false,
        dt: 0.1,
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
#[ignore]
fn record_one_iteration_cost() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("record_bench");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bench.mcap");
    println!("| doubles per iteration | durability | fields() ms | iteration() (flush) ms | total ms | MB/s | read back MB/s |");
    println!("|---|---|---|---|---|---|---|");
    for n in [100_000usize, 1_000_000] {
        let values: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        for durability in [Durability::ProcessCrash, Durability::Disk] {
            let reps = if n > 500_000 { 10 } else { 30 };
            let mut rec = Recorder::create_with(&path, durability).unwrap();
            let (mut t_fields, mut t_flush, mut t_total) = (vec![], vec![], vec![]);
            for it in 0..reps {
                let t0 = Instant::now();
                // One field per iteration: a 1e5 or 1e6 double vector field
                // recorded as 2-component tuples.
                rec.fields("fluid", 0, it, 0.1, &[("velocity", 2, &values)])
                    .unwrap();
                let t1 = Instant::now();
                rec.iteration(&iteration_record(0, it)).unwrap();
                let t2 = Instant::now();
                t_fields.push((t1 - t0).as_secs_f64());
                t_flush.push((t2 - t1).as_secs_f64());
                t_total.push((t2 - t0).as_secs_f64());
            }
            rec.finish().unwrap();
            let mb = 8.0 * n as f64 / 1e6;
            let t0 = Instant::now();
            let back = RunRecord::read(&path).unwrap();
            let t_read = t0.elapsed().as_secs_f64();
            assert_eq!(back.fields.len(), reps as usize);
            let file_mb = std::fs::metadata(&path).unwrap().len() as f64 / 1e6;
            println!(
                "| {n} | {durability:?} | {:.2} | {:.3} | {:.2} | {:.0} | {:.0} |",
                1e3 * median(t_fields),
                1e3 * median(t_flush.clone()),
                1e3 * median(t_total.clone()),
                mb / median(t_total),
                file_mb / t_read,
            );
        }
    }
}
