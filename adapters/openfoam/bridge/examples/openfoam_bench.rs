//! Time per step of OpenFOAM on the 3.3 channel and the adapter's own cost
//! per exchange, with a test coordinator on loopback.
//!
//! cargo run --release -p tfsi-openfoam-bridge --example openfoam_bench -- [steps] [NXxNY ...]
//! (adapters/openfoam/build.sh must have built the library.)

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use tfsi_protocol::{AdvanceRequest, Coordinator, CoordinatorOptions, FieldData};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn phase(p: &[(String, f64)], name: &str) -> f64 {
    p.iter()
        .find(|(n, _)| n == name)
        .map(|(_, v)| *v)
        .unwrap_or(f64::NAN)
}

fn bench(adapter: &Path, nx: usize, ny: usize, steps: u64) -> Result<(), String> {
    let dir = std::env::temp_dir().join(format!("tfsi-openfoam-bench-{nx}x{ny}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let case = dir.join("case");
    let dt = 1e-4;
    let status = Command::new(adapter.join("prepare_case.sh"))
        .arg("flow_regimes")
        .arg(&case)
        .args([&dt.to_string(), "1", "1e-6", "1000", "4200", "1e-3", "0.6"])
        .args([
            format!("NX={nx}"),
            format!("NY={ny}"),
            "WRITE_INTERVAL=100000".into(),
        ])
        .status()
        .map_err(|e| e.to_string())?;
    if !status.success() {
        return Err("prepare_case.sh failed".into());
    }
    let run = format!("bench{}", std::process::id());
    let coordinator =
        Coordinator::open(&run, &CoordinatorOptions::default()).map_err(|e| e.to_string())?;
    let log = dir.join("fluid.log");
    let file = std::fs::File::create(&log).map_err(|e| e.to_string())?;
    let mut child = Command::new(adapter.join("run_participant.sh"))
        .arg(&case)
        .env("TFSI_ZENOH_CONNECT", coordinator.connect_env())
        .env("TFSI_RUN", &run)
        .env("TFSI_PARTICIPANT", "fluid")
        .stdout(file.try_clone().map_err(|e| e.to_string())?)
        .stderr(file)
        .stdin(Stdio::null())
        .spawn()
        .map_err(|e| e.to_string())?;
    let reg = coordinator
        .wait_for_registrations(&["fluid"], Duration::from_secs(300))
        .map_err(|e| format!("{e}; see {}", log.display()))?
        .remove(0);
    let mesh = reg.mesh.to_mesh("fluid").map_err(|e| e.to_string())?;
    let n = mesh.n_cells();
    // The two asperities (x in 0.3..0.5 cm, 0.03 cm high), cells by centroid.
    let mut weight = vec![0.0; n];
    let mut fraction = vec![0.0; n];
    for (i, _, nodes, _) in mesh.iter_cells() {
        let c = tfsi_mesh::mesh::centroid(&mesh.points, nodes);
        let area = {
            let p: Vec<[f64; 3]> = nodes.iter().map(|&k| mesh.points[k]).collect();
            (0..p.len())
                .map(|k| {
                    let (a, b) = (p[k], p[(k + 1) % p.len()]);
                    a[0] * b[1] - b[0] * a[1]
                })
                .sum::<f64>()
                / 2.0
        };
        if (0.003..0.005).contains(&c[0]) && (c[1] < 3e-4 || c[1] > 7e-4) {
            weight[i] = area;
            fraction[i] = 1.0;
        }
    }
    let inputs = vec![
        FieldData::new("penalty_weight", 1, weight),
        FieldData::new("solid_velocity", 2, vec![0.0; 2 * n]),
        FieldData::new("solid_temperature", 1, vec![300.0; n]),
        FieldData::new("solid_fraction", 1, fraction),
    ];
    let fluid = coordinator
        .participant("fluid")
        .map_err(|e| e.to_string())?;
    let timeout = Duration::from_secs(120);
    let (mut total, mut solve, mut adapter_cpp, mut bridge, mut handoff, mut again) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    for step in 0..steps {
        let t = step as f64 * dt;
        let mut req = AdvanceRequest {
            step,
            iteration: 0,
            t,
            dt,
            inputs: inputs.clone(),
        };
        let t0 = Instant::now();
        let r = fluid.advance(&req, timeout).map_err(|e| e.to_string())?;
        let wall = t0.elapsed().as_secs_f64();
        let p = &r.timings.phases;
        let s = phase(p, "openfoam_solve");
        total.push(wall);
        solve.push(s);
        adapter_cpp.push(phase(p, "adapter_openfoam"));
        bridge.push(phase(p, "adapter_bridge"));
        handoff.push(phase(p, "handoff"));
        // One repeated iteration per step: the rewind's cost.
        req.iteration = 1;
        let r = fluid.advance(&req, timeout).map_err(|e| e.to_string())?;
        again.push(phase(&r.timings.phases, "adapter_openfoam"));
        fluid
            .commit(step, t + dt, timeout)
            .map_err(|e| e.to_string())?;
    }
    fluid
        .finish("bench done", timeout)
        .map_err(|e| e.to_string())?;
    let _ = child.wait();
    let ms = |v: Vec<f64>| 1e3 * median(v);
    let solve_ms = ms(solve.clone());
    let total_ms = ms(total);
    println!(
        "{nx}x{ny} ({n} cells), {steps} steps, medians: advance round trip {total_ms:.3} ms, \
         OpenFOAM step {solve_ms:.3} ms, adapter: C++ {:.3} ms (rewind+scatter+gather {:.3} ms), \
         bridge {:.3} ms, thread handoff {:.3} ms, zenoh+codec {:.3} ms",
        ms(adapter_cpp.clone()),
        ms(again),
        ms(bridge.clone()),
        ms(handoff.clone()),
        total_ms - solve_ms - ms(adapter_cpp) - ms(bridge) - ms(handoff),
    );
    Ok(())
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let steps: u64 = args.first().and_then(|s| s.parse().ok()).unwrap_or(50);
    let sizes: Vec<(usize, usize)> = if args.len() > 1 {
        args[1..]
            .iter()
            .filter_map(|s| {
                let (a, b) = s.split_once('x')?;
                Some((a.parse().ok()?, b.parse().ok()?))
            })
            .collect()
    } else {
        vec![(80, 10), (160, 20)]
    };
    let adapter: PathBuf = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for (nx, ny) in sizes {
        if let Err(e) = bench(&adapter, nx, ny, steps) {
            eprintln!("openfoam_bench {nx}x{ny}: {e}");
            std::process::exit(1);
        }
    }
}
