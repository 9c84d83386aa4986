//! Assembly benchmark of the L2 transfer operator.
//!
//! `bench_transfer <2|3> <fluid cells per side> [p1|q1|p0] [lumped|consistent]`
//!
//! Fluid: the unit square (quads, or triangles for p1) / unit cube (hexes,
//! or tets for p1). Solid: a box over the middle 60 % with cells of about the
//! fluid's size, rotated so nothing matches (triangles in 2D, tetrahedra in
//! 3D). Prints the setup time (fluid index + basis integrals + first
//! operator), then the time of a rebuild after a displacement (operator
//! only), of one coupling iteration's forward (velocity + temperature) and
//! backward (force + heat) transfers, the pair counts, and pairs per second
//! of the rebuild. Threads: set RAYON_NUM_THREADS; RUST_LOG=debug shows the
//! parts of the build.

use std::time::Instant;

use tfsi_coordinator::transfer::{FluidDomain, FluidSpace, ForwardMode, Transfer, TransferOptions};
use tfsi_mesh::generate::{cuboid, rectangle, Shape};

fn main() {
    if let Err(e) = run() {
        eprintln!("bench_transfer: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    // RUST_LOG=debug shows where the transfer's build goes.
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: bench_transfer <2|3> <fluid cells per side> [p1|q1|p0] [lumped|consistent]";
    let dim: usize = args.first().ok_or(usage)?.parse()?;
    let n: usize = args.get(1).ok_or(usage)?.parse()?;
    let space = args.get(2).map(String::as_str).unwrap_or("q1");
    let mode = match args.get(3).map(String::as_str).unwrap_or("lumped") {
        "lumped" => ForwardMode::Lumped,
        "consistent" => ForwardMode::Consistent,
        m => return Err(format!("unknown forward mode `{m}`; {usage}").into()),
    };
    let (fluid_space, simplex) = match space {
        "p1" => (FluidSpace::Nodal, true),
        "q1" => (FluidSpace::Nodal, false),
        "p0" => (FluidSpace::CellConstant, false),
        s => return Err(format!("unknown fluid space `{s}`; {usage}").into()),
    };
    let ns = ((0.6 * n as f64).round() as usize).max(1);
    let (fluid, mut solid) = match dim {
        2 => (
            rectangle(
                [0.0; 2],
                [1.0; 2],
                n,
                n,
                if simplex {
                    Shape::Triangle
                } else {
                    Shape::Quad
                },
            )?,
            rectangle([0.2; 2], [0.8; 2], ns, ns, Shape::Triangle)?,
        ),
        3 => (
            cuboid(
                [0.0; 3],
                [1.0; 3],
                [n; 3],
                if simplex {
                    Shape::Tetrahedron
                } else {
                    Shape::Hexahedron
                },
            )?,
            cuboid([0.2; 3], [0.8; 3], [ns; 3], Shape::Tetrahedron)?,
        ),
        _ => return Err(usage.into()),
    };
    let (s, c) = 0.3f64.sin_cos();
    for p in &mut solid.points {
        let (x, y) = (p[0] - 0.5, p[1] - 0.5);
        p[0] = 0.5 + c * x - s * y;
        p[1] = 0.5 + s * x + c * y;
    }
    let options = TransferOptions {
        fluid_space,
        forward: mode,
        geometry_tolerance: 0.0,
        ..TransferOptions::default()
    };
    let threads = rayon::current_num_threads();
    let t0 = Instant::now();
    let mut t = Transfer::new(FluidDomain::Mesh(&fluid), &solid, options)?;
    let setup = t0.elapsed().as_secs_f64();
    let d: Vec<f64> = (0..solid.n_points() * dim)
        .map(|i| 1e-4 * ((i % 7) as f64 / 7.0))
        .collect();
    let t1 = Instant::now();
    t.update(&d)?;
    let rebuild = t1.elapsed().as_secs_f64();
    // One coupling iteration's use of the operator: a velocity and a
    // temperature forward, a force and a heat backward.
    let velocity: Vec<f64> = (0..solid.n_points() * dim)
        .map(|i| ((i % 13) as f64 / 13.0) - 0.5)
        .collect();
    let temperature: Vec<f64> = (0..solid.n_points())
        .map(|i| 300.0 + (i % 11) as f64)
        .collect();
    let t2 = Instant::now();
    let u_target = t.forward(&velocity, dim)?;
    let t_target = t.forward(&temperature, 1)?;
    let forward = t2.elapsed().as_secs_f64();
    let t3 = Instant::now();
    let force = t.backward(&u_target, dim)?;
    let heat = t.backward(&t_target, 1)?;
    let backward = t3.elapsed().as_secs_f64();
    std::hint::black_box((force, heat));
    let st = t.stats();
    let area: f64 = t.weight().iter().sum();
    println!(
        "dim={dim} space={space} mode={mode:?} threads={threads} fluid_cells={} solid_cells={} \
         setup_s={setup:.3} rebuild_s={rebuild:.3} forward_s={forward:.4} backward_s={backward:.4} \
         assembly_s={:.3} candidate_pairs={} \
         intersecting_pairs={} pieces={} qpoints={} nnz={} pairs_per_s={:.3e} overlap={area:.6}",
        fluid.n_cells(),
        solid.n_cells(),
        st.seconds,
        st.candidate_pairs,
        st.intersecting_pairs,
        st.pieces,
        st.quadrature_points,
        t.matrix().compute_nnz(),
        st.intersecting_pairs as f64 / rebuild,
    );
    Ok(())
}
