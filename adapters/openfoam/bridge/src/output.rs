//! The fluid's ParaView series from inside OpenFOAM: `DIR/fluid.pvd` with
//! `DIR/fluid/fluid_NNNNNN.vtu`, named, timed and filled like the built-in
//! fluid's (the initial state, every `write_every`-th committed step, the
//! last committed step at finish), so the same scripts read either backend.
//!
//! OpenFOAM's solution lives in the cells: every field is written as cell
//! data (the solver's own values). The built-in fluid writes nodal data,
//! which the figure scripts read, so the same names are also written as point
//! data, reconstructed at each vertex by a least-squares linear fit to the
//! cell values around it (exact for fields linear in x and y, walls
//! included; second-order accurate for smooth fields). These point values are
//! a post-processing interpolation, not a solution of the equations.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use tfsi_mesh::io::{Field, PvdWriter};
use tfsi_mesh::Mesh;
use tfsi_protocol::FLUID_OUTPUT_FIELDS;

use crate::bridge::DIM;
use crate::cells::FoamCells;
use crate::BridgeError;

/// Env var naming the directory for `fluid.pvd` (the run directory; set by
/// `coordinator up`). Unset: no VTU output.
pub const ENV_OUTPUT: &str = "TFSI_FLUID_OUTPUT";

/// How the written state is scaled and how often it is written.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutputSettings {
    /// Write every n-th committed step (0: only the initial and last).
    pub write_every: u64,
    /// kg/m³, for the penalty force density.
    pub density: f64,
    /// J/(kg K), for the penalty heat density; 0 if unknown (field omitted).
    pub specific_heat: f64,
    /// s; 0 if unknown (penalty densities omitted).
    pub penalty_relaxation_time: f64,
}

/// One fluid state, per cell in OpenFOAM's order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CellState {
    /// DIM per cell, m/s.
    pub velocity: Vec<f64>,
    /// K.
    pub temperature: Vec<f64>,
    /// Pa.
    pub pressure: Vec<f64>,
    /// Penalty indicator chi per cell (0 before the first advance).
    pub chi: Vec<f64>,
    /// DIM per cell, m/s.
    pub solid_velocity: Vec<f64>,
    /// K.
    pub solid_temperature: Vec<f64>,
    /// The coordinator's solid fraction.
    pub fraction: Vec<f64>,
}

impl CellState {
    /// A state with no solid (before the first advance).
    pub fn fluid_only(velocity: Vec<f64>, temperature: Vec<f64>, pressure: Vec<f64>) -> Self {
        let n = temperature.len();
        CellState {
            velocity,
            temperature,
            pressure,
            chi: vec![0.0; n],
            solid_velocity: vec![0.0; DIM * n],
            solid_temperature: vec![0.0; n],
            fraction: vec![0.0; n],
        }
    }
}

/// Point values as weighted sums of cell values: `weights[offsets[p]..offsets[p+1]]`
/// over `cells[..]` (registered order).
#[derive(Debug, Clone)]
struct Reconstruction {
    offsets: Vec<usize>,
    cells: Vec<usize>,
    weights: Vec<f64>,
}

impl Reconstruction {
    fn apply(&self, cell_values: &[f64], components: usize) -> Vec<f64> {
        let n_points = self.offsets.len() - 1;
        let mut out = vec![0.0; n_points * components];
        for p in 0..n_points {
            for k in self.offsets[p]..self.offsets[p + 1] {
                let (c, w) = (self.cells[k], self.weights[k]);
                for j in 0..components {
                    out[p * components + j] += w * cell_values[c * components + j];
                }
            }
        }
        out
    }
}

fn polygon_centroid(mesh: &Mesh, nodes: &[usize]) -> [f64; 2] {
    let n = nodes.len();
    let (mut a, mut cx, mut cy) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let p = mesh.points[nodes[i]];
        let q = mesh.points[nodes[(i + 1) % n]];
        let cross = p[0] * q[1] - q[0] * p[1];
        a += cross;
        cx += (p[0] + q[0]) * cross;
        cy += (p[1] + q[1]) * cross;
    }
    [cx / (3.0 * a), cy / (3.0 * a)]
}

/// Weights of a least-squares linear fit a + b.(x - x_p) to the values at
/// the centroids of `stencil`, evaluated at x_p; None if the centroids do
/// not span the plane (all on a line).
fn least_squares_weights(
    x: [f64; 3],
    stencil: &[usize],
    centroids: &[[f64; 2]],
) -> Option<(Vec<usize>, Vec<f64>)> {
    // Offsets scaled by the stencil's size, so the normal matrix is O(1).
    let h = stencil
        .iter()
        .map(|&c| (centroids[c][0] - x[0]).hypot(centroids[c][1] - x[1]))
        .fold(0.0, f64::max);
    if !(h > 0.0) || stencil.len() < 3 {
        return None;
    }
    let rows: Vec<[f64; 3]> = stencil
        .iter()
        .map(|&c| {
            [
                1.0,
                (centroids[c][0] - x[0]) / h,
                (centroids[c][1] - x[1]) / h,
            ]
        })
        .collect();
    let mut m = [[0.0; 3]; 3];
    for r in &rows {
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += r[i] * r[j];
            }
        }
    }
    let inv0 = first_row_of_inverse(&m)?;
    let w = rows
        .iter()
        .map(|r| inv0[0] * r[0] + inv0[1] * r[1] + inv0[2] * r[2])
        .collect();
    Some((stencil.to_vec(), w))
}

/// Least-squares linear fit around every point: over the cells touching it
/// (an interior vertex: on a regular grid the plain mean), else, where their
/// centroids lie on a line (walls, corners), over those cells and their
/// neighbours through a vertex. Falls back to the mean of the touching cells
/// where even those do not span the plane.
fn reconstruction(mesh: &Mesh) -> Reconstruction {
    let n_points = mesh.n_points();
    let cells: Vec<Vec<usize>> = mesh
        .iter_cells()
        .map(|(_, _, nodes, _)| nodes.to_vec())
        .collect();
    let centroids: Vec<[f64; 2]> = cells.iter().map(|c| polygon_centroid(mesh, c)).collect();
    let mut point_cells: Vec<Vec<usize>> = vec![Vec::new(); n_points];
    for (c, nodes) in cells.iter().enumerate() {
        for &p in nodes {
            point_cells[p].push(c);
        }
    }
    let mut offsets = vec![0];
    let mut stencil_cells = Vec::new();
    let mut weights = Vec::new();
    for p in 0..n_points {
        let ring1 = &point_cells[p];
        let fit = least_squares_weights(mesh.points[p], ring1, &centroids)
            .or_else(|| {
                // A wall or a corner: add the cells sharing a face with the
                // touching ones that lie off their line (one layer inwards),
                // not those along the wall, which may sit across a kink.
                let on_line = collinear_with(ring1, &centroids);
                let mut stencil = ring1.clone();
                for &c in ring1 {
                    for &q in &cells[c] {
                        for &d in &point_cells[q] {
                            let shared = cells[d].iter().filter(|n| cells[c].contains(n)).count();
                            if shared >= 2 && !stencil.contains(&d) && !on_line(centroids[d]) {
                                stencil.push(d);
                            }
                        }
                    }
                }
                least_squares_weights(mesh.points[p], &stencil, &centroids)
            })
            .or_else(|| {
                let mut ring2: Vec<usize> = ring1
                    .iter()
                    .flat_map(|&c| {
                        cells[c]
                            .iter()
                            .flat_map(|&q| point_cells[q].iter().copied())
                    })
                    .collect();
                ring2.sort_unstable();
                ring2.dedup();
                least_squares_weights(mesh.points[p], &ring2, &centroids)
            });
        match fit {
            Some((stencil, w)) => {
                stencil_cells.extend(stencil);
                weights.extend(w);
            }
            None => {
                for &c in ring1 {
                    stencil_cells.push(c);
                    weights.push(1.0 / ring1.len() as f64);
                }
            }
        }
        offsets.push(stencil_cells.len());
    }
    Reconstruction {
        offsets,
        cells: stencil_cells,
        weights,
    }
}

/// A test for "on the line through the centroids of `cells`" (always false
/// for a single cell: any other point is off it).
fn collinear_with(cells: &[usize], centroids: &[[f64; 2]]) -> impl Fn([f64; 2]) -> bool {
    let a = centroids[cells[0]];
    let far = cells
        .iter()
        .map(|&c| centroids[c])
        .max_by(|p, q| {
            let d = |r: &[f64; 2]| (r[0] - a[0]).hypot(r[1] - a[1]);
            d(p).total_cmp(&d(q))
        })
        .unwrap_or(a);
    let dir = [far[0] - a[0], far[1] - a[1]];
    let len = dir[0].hypot(dir[1]);
    move |p: [f64; 2]| {
        if !(len > 0.0) {
            return false;
        }
        let cross = (p[0] - a[0]) * dir[1] - (p[1] - a[1]) * dir[0];
        cross.abs() <= 1e-6 * len * len
    }
}

/// Row 0 of the inverse of a symmetric 3x3 matrix, or None if it is (nearly)
/// singular: the centroids lie on a line.
fn first_row_of_inverse(m: &[[f64; 3]; 3]) -> Option<[f64; 3]> {
    let c00 = m[1][1] * m[2][2] - m[1][2] * m[2][1];
    let c01 = m[1][2] * m[2][0] - m[1][0] * m[2][2];
    let c02 = m[1][0] * m[2][1] - m[1][1] * m[2][0];
    let det = m[0][0] * c00 + m[0][1] * c01 + m[0][2] * c02;
    let scale = m[0][0] * m[1][1] * m[2][2];
    if !(det.abs() > 1e-8 * scale.abs()) {
        return None;
    }
    Some([c00 / det, c01 / det, c02 / det])
}

/// The output mesh: the registered cells with the points each rank sent
/// separately merged (a processor boundary's points come once per rank).
fn merged_mesh(registered: &Mesh) -> Mesh {
    let (lo, hi) = registered.bounding_box();
    let span = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(f64::MIN_POSITIVE);
    let quantum = 1e-9 * span;
    let mut index: HashMap<(i64, i64), usize> = HashMap::new();
    let mut points = Vec::new();
    let map: Vec<usize> = registered
        .points
        .iter()
        .map(|p| {
            let key = (
                (p[0] / quantum).round() as i64,
                (p[1] / quantum).round() as i64,
            );
            *index.entry(key).or_insert_with(|| {
                points.push(*p);
                points.len() - 1
            })
        })
        .collect();
    let mut mesh = registered.clone();
    mesh.points = points;
    for block in &mut mesh.cells {
        for n in &mut block.connectivity {
            *n = map[*n];
        }
    }
    mesh
}

/// Writes the series; lives on the bridge's serve thread.
#[derive(Debug)]
pub struct FluidOutput {
    writer: PvdWriter,
    mesh: Mesh,
    reconstruction: Reconstruction,
    /// Registered cell d is OpenFOAM cell dof_to_cell[d].
    dof_to_cell: Vec<usize>,
    settings: OutputSettings,
    last_written: Option<u64>,
}

impl FluidOutput {
    /// Start `dir/fluid.pvd` (replacing a series of that name).
    pub fn new(
        dir: &Path,
        cells: &FoamCells,
        settings: OutputSettings,
    ) -> Result<Self, BridgeError> {
        let pvd: PathBuf = dir.join("fluid.pvd");
        let writer = PvdWriter::new(&pvd)
            .map_err(|e| BridgeError::Output(format!("cannot start {}: {e}", pvd.display())))?;
        let mesh = merged_mesh(&cells.mesh);
        let reconstruction = reconstruction(&mesh);
        Ok(FluidOutput {
            writer,
            mesh,
            reconstruction,
            dof_to_cell: cells.dof_to_cell.clone(),
            settings,
            last_written: None,
        })
    }

    /// The output mesh (merged points, registered cell order).
    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    pub fn pvd_path(&self) -> &Path {
        self.writer.pvd_path()
    }

    /// Whether the built-in fluid would write committed step `step`.
    pub fn due(&self, step: u64) -> bool {
        self.settings.write_every > 0 && step.is_multiple_of(self.settings.write_every)
    }

    pub fn last_written(&self) -> Option<u64> {
        self.last_written
    }

    /// Write `state` (OpenFOAM order) as step `step` at time `t`.
    pub fn write(&mut self, step: u64, t: f64, state: &CellState) -> Result<(), BridgeError> {
        let n = self.dof_to_cell.len();
        for (name, len, per) in [
            ("velocity", state.velocity.len(), DIM),
            ("temperature", state.temperature.len(), 1),
            ("pressure", state.pressure.len(), 1),
            ("chi", state.chi.len(), 1),
            ("solid velocity", state.solid_velocity.len(), DIM),
            ("solid temperature", state.solid_temperature.len(), 1),
            ("solid fraction", state.fraction.len(), 1),
        ] {
            if len != n * per {
                return Err(BridgeError::Output(format!(
                    "step {step}: {len} {name} values for {n} cells"
                )));
            }
        }
        let order = &self.dof_to_cell;
        let scalar = |v: &[f64]| -> Vec<f64> { order.iter().map(|&c| v[c]).collect() };
        let vector = |v: &[f64]| -> Vec<f64> {
            order
                .iter()
                .flat_map(|&c| v[c * DIM..(c + 1) * DIM].iter().copied())
                .collect()
        };
        // The built-in fluid's arrays, by the names both backends share.
        let [velocity, pressure, temperature, fraction, force_density, heat_density] =
            FLUID_OUTPUT_FIELDS.map(|(name, _)| name);
        let mut cell_fields: Vec<(&str, usize, Vec<f64>)> = vec![
            (velocity, DIM, vector(&state.velocity)),
            (pressure, 1, scalar(&state.pressure)),
            (temperature, 1, scalar(&state.temperature)),
            (fraction, 1, scalar(&state.fraction)),
        ];
        let s = self.settings;
        if s.penalty_relaxation_time > 0.0 {
            // As the built-in fluid: rho (u - u~)/eps and rho c (T - T~)/eps
            // per unit overlap volume, zero where no solid covers the cell.
            let eps = s.penalty_relaxation_time;
            let mut force = vec![0.0; n * DIM];
            let mut heat = vec![0.0; n];
            for (d, &c) in order.iter().enumerate() {
                if state.chi[c] > 0.0 {
                    for k in 0..DIM {
                        force[d * DIM + k] = s.density
                            * (state.velocity[c * DIM + k] - state.solid_velocity[c * DIM + k])
                            / eps;
                    }
                    heat[d] = s.density
                        * s.specific_heat
                        * (state.temperature[c] - state.solid_temperature[c])
                        / eps;
                }
            }
            cell_fields.push((force_density, DIM, force));
            if s.specific_heat > 0.0 {
                cell_fields.push((heat_density, 1, heat));
            }
        }
        let point_values: Vec<Vec<f64>> = cell_fields
            .iter()
            .map(|(_, k, v)| self.reconstruction.apply(v, *k))
            .collect();
        let mut fields: Vec<Field> = cell_fields
            .iter()
            .zip(&point_values)
            .map(|((name, k, _), v)| Field::point(name, *k, v))
            .collect();
        fields.extend(
            cell_fields
                .iter()
                .map(|(name, k, v)| Field::cell(name, *k, v)),
        );
        self.writer
            .write_step(t, &self.mesh, &fields)
            .map_err(|e| BridgeError::Output(format!("step {step} at t = {t} s: {e}")))?;
        self.last_written = Some(step);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cells::from_polygons;

    /// An nx x ny grid of unit-aspect quads on [0, 2] x [0, 1], given as
    /// two "ranks" whose shared column of points is duplicated.
    fn two_rank_grid(nx: usize, ny: usize) -> FoamCells {
        let half = nx / 2;
        let mut xy = Vec::new();
        let mut offsets = vec![0];
        let mut nodes = Vec::new();
        for (i0, i1) in [(0, half), (half, nx)] {
            let base = xy.len() / 2;
            let cols = i1 - i0 + 1;
            for j in 0..=ny {
                for i in i0..=i1 {
                    xy.push(2.0 * i as f64 / nx as f64);
                    xy.push(j as f64 / ny as f64);
                }
            }
            let id = |i: usize, j: usize| base + j * cols + (i - i0);
            for j in 0..ny {
                for i in i0..i1 {
                    nodes.extend([id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)]);
                    offsets.push(nodes.len());
                }
            }
        }
        from_polygons(&xy, &offsets, &nodes).unwrap()
    }

    #[test]
    fn duplicated_rank_points_are_merged() {
        let cells = two_rank_grid(4, 3);
        assert_eq!(cells.mesh.n_points(), 2 * 3 * 4);
        let mesh = merged_mesh(&cells.mesh);
        assert_eq!(mesh.n_points(), 5 * 4);
        assert_eq!(mesh.n_cells(), 12);
        mesh.validate().unwrap();
    }

    #[test]
    fn linear_fields_are_reconstructed_exactly_at_every_vertex() {
        let cells = two_rank_grid(6, 4);
        let mesh = merged_mesh(&cells.mesh);
        let r = reconstruction(&mesh);
        let f = |p: [f64; 2]| 3.0 - 2.0 * p[0] + 5.0 * p[1];
        let values: Vec<f64> = mesh
            .iter_cells()
            .map(|(_, _, nodes, _)| f(polygon_centroid(&mesh, nodes)))
            .collect();
        let at_points = r.apply(&values, 1);
        for (p, v) in mesh.points.iter().zip(&at_points) {
            let exact = f([p[0], p[1]]);
            assert!((v - exact).abs() < 1e-12, "at {p:?}: {v} vs {exact}");
        }
    }

    #[test]
    fn a_quadratic_field_converges_at_second_order() {
        // Poiseuille-like u = y (1 - y): max error on vertices, walls included.
        let err = |n: usize| {
            let cells = two_rank_grid(2 * n, n);
            let mesh = merged_mesh(&cells.mesh);
            let r = reconstruction(&mesh);
            let f = |p: [f64; 2]| p[1] * (1.0 - p[1]);
            let values: Vec<f64> = mesh
                .iter_cells()
                .map(|(_, _, nodes, _)| f(polygon_centroid(&mesh, nodes)))
                .collect();
            r.apply(&values, 1)
                .iter()
                .zip(&mesh.points)
                .map(|(v, p)| (v - f([p[0], p[1]])).abs())
                .fold(0.0, f64::max)
        };
        let (coarse, fine) = (err(4), err(8));
        let order = (coarse / fine).log2();
        assert!(order > 1.9, "order {order} ({coarse} -> {fine})");
    }
}
