//! Time per step of the built-in fluid on the benchmark 3.3 channel
//! (0.8 cm x 0.1 cm, two penalised asperities, inflow 100 v0 (H - y) y with
//! v0 = 500, water), BDF2 with dt = 0.01 s.
//!
//! ```text
//! cargo build --release -p tfsi-fluid
//! target/release/tfsi-fluid-bench 10 20 40      # ny values (nx = 8 ny)
//! target/release/tfsi-fluid-bench --plain --steps 10 10 20 40
//! ```
//!
//! Options: `--plain` drops the asperities (the channel OpenFOAM runs in
//! `fluid_solver/benches/openfoam_side_by_side.sh`), `--steps N` (default
//! 4), `--triangles` cuts every cell into two P2/P1 triangles,
//! `--no-reuse` refactorises at the start of every step (the old
//! behaviour).

use std::time::Instant;

use tfsi_fluid::config::ObstacleShape;
use tfsi_fluid::obstacle::region_weights;
use tfsi_fluid::{FluidConfig, FluidSolver, PenaltyData};
use tfsi_mesh::generate::{rectangle, Shape};

const CONFIG: &str = r#"
penalty_relaxation_time = 1e-6
[material]
density = 1000.0
viscosity = 1e-3
specific_heat = 4200.0
conductivity = 0.6
[time]
scheme = "bdf2"
[initial]
temperature = 550
[boundary.left]
velocity = ["100 * 500 * (1e-3 - y) * y", 0]
temperature = 550
[boundary.right]
outflow = true
"#;

fn main() -> anyhow::Result<()> {
    // `RUST_LOG=tfsi_fluid=debug` prints the set-up's phases on stderr.
    tfsi_fluid::init_logging("warn");
    let (mut plain, mut triangles, mut reuse, mut steps) = (false, false, true, 4usize);
    let mut sizes: Vec<usize> = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--plain" => plain = true,
            "--triangles" => triangles = true,
            "--no-reuse" => reuse = false,
            "--steps" => {
                steps = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .filter(|&n: &usize| n > 0)
                    .ok_or_else(|| anyhow::anyhow!("--steps needs a positive integer"))?
            }
            v => sizes.push(v.parse().map_err(|e| {
                anyhow::anyhow!("`{v}`: arguments are options or ny values (integers): {e}")
            })?),
        }
    }
    if sizes.is_empty() {
        sizes = vec![10, 20, 40];
    }
    let shape = if triangles {
        Shape::Triangle
    } else {
        Shape::Quad
    };
    eprintln!(
        "{} steps of dt = 0.01 s, {}, {:?} cells, factorisation reuse across steps {}",
        steps,
        if plain {
            "plain channel"
        } else {
            "two asperities"
        },
        shape,
        if reuse { "on" } else { "off" }
    );
    println!("| cells (nx x ny) | velocity DOFs | momentum unknowns | setup (s) | step (s) | Picard its/step | LU/step | assembly | LU factor | LU solve | energy |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for ny in sizes {
        let nx = 8 * ny;
        let mut cfg: FluidConfig = toml::from_str(CONFIG)?;
        cfg.solver.reuse_factorisation = reuse;
        let mesh = rectangle([0.0, 0.0], [8e-3, 1e-3], nx, ny, shape)?;
        let t0 = Instant::now();
        let mut f = FluidSolver::new(cfg, &mesh)?;
        let n = f.n_nodes();
        let mut weight = vec![0.0; n];
        let asperities = [
            ObstacleShape::Box {
                lower: [3e-3, -1.0],
                upper: [5e-3, 3e-4],
            },
            ObstacleShape::Box {
                lower: [3e-3, 7e-4],
                upper: [5e-3, 1.0],
            },
        ];
        for shape in if plain {
            &asperities[..0]
        } else {
            &asperities[..]
        } {
            for (w, v) in weight.iter_mut().zip(region_weights(f.space(), shape, 4)) {
                *w += v;
            }
        }
        let penalty = PenaltyData::new(weight, vec![0.0; 2 * n], vec![300.0; n]);
        let setup = t0.elapsed().as_secs_f64();
        let (mut total, mut its, mut lus, mut asm, mut fac, mut sol, mut en) =
            (0.0, 0, 0, 0.0, 0.0, 0.0, 0.0);
        for _ in 0..steps {
            let r = f.advance(0.01, &penalty)?;
            total += r.total_seconds;
            its += r.picard_iterations;
            lus += r.factorisations;
            asm += r.assembly_seconds;
            fac += r.factor_seconds;
            sol += r.solve_seconds;
            en += r.energy_seconds;
        }
        let s = steps as f64;
        println!(
            "| {nx} x {ny} | {} | {} | {setup:.2} | {:.2} | {:.1} | {:.1} | {:.2} | {:.2} | {:.2} | {:.2} |",
            2 * n,
            f.n_momentum_unknowns(),
            total / s,
            its as f64 / s,
            lus as f64 / s,
            asm / s,
            fac / s,
            sol / s,
            en / s
        );
    }
    Ok(())
}
