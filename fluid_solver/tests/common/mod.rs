#![allow(dead_code)]
use tfsi_fluid::{FluidConfig, FluidSolver};
use tfsi_mesh::generate::{rectangle, Shape};

/// Parse a config. exmex's expression parser (under toml's deserializer)
/// needs more stack than a test thread's 2 MiB, so parse on a thread with
/// the 8 MiB a main thread gets.
pub fn parse<T: serde::de::DeserializeOwned + Send + 'static>(text: &str) -> Result<T, String> {
    let text = text.to_string();
    std::thread::Builder::new()
        .stack_size(8 << 20)
        .spawn(move || toml::from_str::<T>(&text).map_err(|e| e.to_string()))
        .unwrap()
        .join()
        .unwrap()
}

pub fn config(text: &str) -> FluidConfig {
    parse(text).unwrap_or_else(|e| panic!("test config does not parse: {e}"))
}

pub fn solver(text: &str, lower: [f64; 2], upper: [f64; 2], nx: usize, ny: usize) -> FluidSolver {
    solver_on(text, lower, upper, nx, ny, Shape::Quad)
}

/// A solver on nx x ny squares, as quads or each split into two triangles.
pub fn solver_on(
    text: &str,
    lower: [f64; 2],
    upper: [f64; 2],
    nx: usize,
    ny: usize,
    shape: Shape,
) -> FluidSolver {
    let mesh = rectangle(lower, upper, nx, ny, shape).unwrap();
    FluidSolver::new(config(text), &mesh).unwrap()
}

/// Observed convergence rate between two meshes (h halves).
pub fn rate(coarse: f64, fine: f64) -> f64 {
    (coarse / fine).log2()
}

/// Largest |a_i - b_i|.
pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}
