//! Cut cells for the interface heat exchange (`[overlap] heat_exchange =
//! "interface"`): the energy equation is integrated over the water part of
//! each cell, and the solid's temperature is imposed on its wetted boundary
//! Γ by a penalty whose flux the solid receives.
//!
//! The coupling supplies, on the linear mesh the fluid registered (each
//! second-order cell split into four, [`tfsi_mesh::Mesh::refine_quadratic`]:
//! piece m of cell k is coupling cell 4k + m), per coupling cell whether the
//! solid covers none, part or all of it, quadrature points over the covered
//! part of the partly covered ones, and quadrature points on Γ with the
//! solid's outward normal. From them each fluid cell gets
//!
//! - its water part as its own rule minus points over the covered part
//!   (negative weights): the covered pieces' points, and a Gauss rule on each
//!   wholly covered piece; a cell covered whole has no points. The covered
//!   part of a cut cell keeps a thousandth of the water's equation (an
//!   ersatz material, [`ERSATZ`]): a dof whose support holds a sliver of
//!   water (a small cut cell) otherwise has next to no equation, and on
//!   coarse cells at a slanted face such dofs grew without bound in a few
//!   steps;
//! - its interface points, where the penalty beta (T - T_s) with
//!   beta = gamma k / h (h the cell's node spacing) acts: a Robin condition
//!   whose error is a contact resistance h / (gamma k);
//! - "dry" dofs, those whose support is covered whole: no water equation
//!   reaches them, and the volume penalty alone gives them the solid's
//!   temperature (for output).

use crate::space::{PointGeometry, Space};
use crate::FluidError;

/// How much of a fluid cell the solid covers.
#[derive(Debug, Clone)]
pub enum Coverage {
    Water,
    /// Points over the covered part, with negative weights.
    Cut(Vec<PointGeometry>),
    Solid,
}

/// A point of the wetted boundary in a fluid cell.
#[derive(Debug, Clone)]
pub struct InterfacePoint {
    pub cell: usize,
    /// The functions at the point; `jxw` is the boundary weight (m).
    pub point: PointGeometry,
    /// The penalty coefficient gamma k / h, W/(m^2 K).
    pub beta: f64,
}

/// The cut of the fluid grid by the solid, for one solid configuration.
#[derive(Debug, Clone)]
pub struct CutGeometry {
    pub cells: Vec<Coverage>,
    /// Per cell, the indices of its interface points.
    pub cell_interface: Vec<Vec<usize>>,
    pub interface: Vec<InterfacePoint>,
    /// Per dof: whether the solid covers its whole support.
    pub dry: Vec<bool>,
}

/// The fraction of the water's storage and conduction the covered part of a
/// cut cell keeps. Its cost: the solid there stores 1e-3 rho_f c_f more
/// (0.4 % of a rock's 0.95e6 J/(m^3 K) for water) and conducts 1e-3 k_f
/// alongside it.
pub const ERSATZ: f64 = 1e-3;

/// Pieces a second-order cell is split into on the coupling mesh.
const PIECES: usize = 4;

/// What the coupling sends, per coupling cell and point.
pub struct CutInput<'a> {
    /// Per coupling cell: 0 water, 1 partly covered, 2 covered whole.
    pub covered: &'a [f64],
    /// [coupling cell, x, y, weight (m^2)] per point over covered parts.
    pub overlap: &'a [f64],
    /// [coupling cell, x, y, weight (m), n_x, n_y] per wetted-boundary
    /// point, n the solid's outward normal.
    pub interface: &'a [f64],
}

impl CutGeometry {
    pub fn new(
        space: &Space,
        input: &CutInput,
        conductivity: f64,
        gamma: f64,
    ) -> Result<CutGeometry, FluidError> {
        let n_cells = space.cells.len();
        let bad = |what: String| FluidError::Config(format!("cut cells: {what}"));
        if input.covered.len() != PIECES * n_cells {
            return Err(bad(format!(
                "{} coverage flags for {} coupling cells ({n_cells} cells split in {PIECES})",
                input.covered.len(),
                PIECES * n_cells
            )));
        }
        if !input.overlap.len().is_multiple_of(4) || !input.interface.len().is_multiple_of(6) {
            return Err(bad(
                "overlap points need 4 numbers each, interface points 6".into(),
            ));
        }
        let piece_flag = |c: usize, m: usize| input.covered[PIECES * c + m] as u8;
        let mut cut_points: Vec<Vec<PointGeometry>> = vec![Vec::new(); n_cells];
        for p in input.overlap.chunks_exact(4) {
            let (sub, x, w) = (p[0] as usize, [p[1], p[2]], p[3]);
            let c = sub / PIECES;
            if c >= n_cells {
                return Err(bad(format!("coupling cell {sub} does not exist")));
            }
            let xi = space.reference_point(c, x);
            cut_points[c].push(space.point_geometry(c, xi, -(1.0 - ERSATZ) * w));
        }
        let cells: Vec<Coverage> = (0..n_cells)
            .map(|c| {
                let flags: Vec<u8> = (0..PIECES).map(|m| piece_flag(c, m)).collect();
                if flags.iter().all(|&f| f == 2) {
                    return Coverage::Solid;
                }
                if flags.iter().all(|&f| f == 0) {
                    return Coverage::Water;
                }
                let mut points = std::mem::take(&mut cut_points[c]);
                for (m, _) in flags.iter().enumerate().filter(|(_, &f)| f == 2) {
                    points.extend(piece_rule(space, c, m));
                }
                Coverage::Cut(points)
            })
            .collect();
        let mut cell_interface = vec![Vec::new(); n_cells];
        let mut interface = Vec::with_capacity(input.interface.len() / 6);
        for p in input.interface.chunks_exact(6) {
            let (sub, x, w) = (p[0] as usize, [p[1], p[2]], p[3]);
            let c = sub / PIECES;
            if c >= n_cells {
                return Err(bad(format!("coupling cell {sub} does not exist")));
            }
            let xi = space.reference_point(c, x);
            // Node spacing: half the cell's smallest length (second order).
            let h = 0.5 * space.geometry[c].min_length();
            cell_interface[c].push(interface.len());
            interface.push(InterfacePoint {
                cell: c,
                point: space.point_geometry(c, xi, w),
                beta: gamma * conductivity / h,
            });
        }
        let mut dry = vec![true; space.n_dofs];
        for (c, cov) in cells.iter().enumerate() {
            if !matches!(cov, Coverage::Solid) {
                let nn = space.reference(c).n_nodes;
                for &d in &space.cells[c][..nn] {
                    dry[d] = false;
                }
            }
        }
        Ok(CutGeometry {
            cells,
            cell_interface,
            interface,
            dry,
        })
    }

    /// The interface heat flux beta (T_f - T_s) into the solid at each
    /// interface point (W/m^2), for the fluid temperature `temperature`
    /// (per dof) and the solid's `solid` at the points.
    pub fn heat_flux(&self, space: &Space, temperature: &[f64], solid: &[f64]) -> Vec<f64> {
        self.interface
            .iter()
            .zip(solid)
            .map(|(p, ts)| {
                let nn = space.reference(p.cell).n_nodes;
                let tf: f64 = (0..nn)
                    .map(|a| p.point.shape[a] * temperature[space.cells[p.cell][a]])
                    .sum();
                p.beta * (tf - ts)
            })
            .collect()
    }
}

/// A Gauss rule, with negative weights, on piece `m` of cell `c` (the
/// piece's part of the reference cell, as refine_quadratic splits it).
fn piece_rule(space: &Space, c: usize, m: usize) -> Vec<PointGeometry> {
    let r = space.reference(c);
    let (points, weights) = (&r.points[..r.n_points], &r.weights[..r.n_points]);
    let map: Box<dyn Fn([f64; 2]) -> [f64; 2]> = if r.n_pressure == 4 {
        // Quad9 pieces [0,4,8,7], [4,1,5,8], [8,5,2,6], [7,8,6,3]: the
        // quarters of [-1, 1]^2 centred at c_m / 2.
        let centre = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]][m];
        Box::new(move |p: [f64; 2]| [0.5 * (p[0] + centre[0]), 0.5 * (p[1] + centre[1])])
    } else {
        // Tri6 pieces [0,3,5], [3,1,4], [5,4,2], [3,4,5] of the unit triangle.
        let node = [
            [0.0, 0.0],
            [1.0, 0.0],
            [0.0, 1.0],
            [0.5, 0.0],
            [0.5, 0.5],
            [0.0, 0.5],
        ];
        let [a, b, d] = [[0, 3, 5], [3, 1, 4], [5, 4, 2], [3, 4, 5]][m].map(|k| node[k]);
        Box::new(move |p: [f64; 2]| {
            [
                a[0] + p[0] * (b[0] - a[0]) + p[1] * (d[0] - a[0]),
                a[1] + p[0] * (b[1] - a[1]) + p[1] * (d[1] - a[1]),
            ]
        })
    };
    points
        .iter()
        .zip(weights)
        .map(|(&p, &w)| {
            let xi = map(p);
            // A piece is a quarter of the reference cell.
            let jxw = -(1.0 - ERSATZ) * 0.25 * w * space.jacobian(c, xi);
            space.point_geometry(c, xi, jxw)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use tfsi_mesh::generate::{rectangle, Shape};

    #[test]
    fn a_covered_piece_takes_its_quarter_of_the_cell() {
        for shape in [Shape::Quad, Shape::Triangle] {
            let mesh = rectangle([0.0, 0.0], [2.0, 1.0], 2, 1, shape).unwrap();
            let space = Space::new(&mesh, None).unwrap();
            let area: f64 = space.geometry[0].jxw.iter().sum();
            for m in 0..PIECES {
                let piece: f64 = piece_rule(&space, 0, m).iter().map(|p| -p.jxw).sum();
                let want = (1.0 - ERSATZ) * 0.25 * area;
                assert!((piece - want).abs() < 1e-14, "{shape:?} piece {m}");
            }
        }
    }
}
