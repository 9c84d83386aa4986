//! Penalty data of a standalone rigid obstacle: weight_i = integral over the
//! region of the node's Q2 basis function, by a sub-sampled Gauss rule of
//! the region's indicator.

use tfsi_mesh::Expr;

use crate::config::ObstacleShape;
use crate::space::{q2_reference, Space};
use crate::PenaltyData;

impl ObstacleShape {
    pub fn contains(&self, p: [f64; 2]) -> bool {
        match *self {
            ObstacleShape::Box { lower, upper } => {
                p[0] >= lower[0] && p[0] <= upper[0] && p[1] >= lower[1] && p[1] <= upper[1]
            }
            ObstacleShape::Disk { centre, radius } => {
                let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
                dx * dx + dy * dy <= radius * radius
            }
        }
    }

    /// Bounding box (lower, upper).
    pub fn bounds(&self) -> ([f64; 2], [f64; 2]) {
        match *self {
            ObstacleShape::Box { lower, upper } => (lower, upper),
            ObstacleShape::Disk { centre, radius } => (
                [centre[0] - radius, centre[1] - radius],
                [centre[0] + radius, centre[1] + radius],
            ),
        }
    }
}

/// Weights integral_{region} w_i dx per mesh node: each cell touching the
/// region's bounding box is split into `subdivisions`^2 sub-cells with a
/// 3x3 Gauss rule each. Q2 functions change sign inside a cell, so a cell
/// cut by the boundary can give a slightly negative integral for a node
/// outside the region; those are clamped to zero (the weights must be >= 0).
pub fn region_weights(space: &Space, shape: &ObstacleShape, subdivisions: usize) -> Vec<f64> {
    let (lo, hi) = shape.bounds();
    let pts = &space.mesh.points;
    let mut weight = vec![0.0; space.n_points()];
    let g = [-(0.6f64).sqrt(), 0.0, (0.6f64).sqrt()];
    let gw = [5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0];
    let s = subdivisions.max(1);
    let h = 2.0 / s as f64;
    for c in &space.cell_nodes {
        let (mut clo, mut chi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for &v in &c[..4] {
            for d in 0..2 {
                clo[d] = clo[d].min(pts[v][d]);
                chi[d] = chi[d].max(pts[v][d]);
            }
        }
        if chi[0] < lo[0] || clo[0] > hi[0] || chi[1] < lo[1] || clo[1] > hi[1] {
            continue;
        }
        let coords: Vec<[f64; 2]> = c.iter().map(|&n| [pts[n][0], pts[n][1]]).collect();
        for sj in 0..s {
            for si in 0..s {
                for (j, wj) in g.iter().zip(gw) {
                    for (i, wi) in g.iter().zip(gw) {
                        let xi = [
                            -1.0 + h * (si as f64 + 0.5 * (1.0 + i)),
                            -1.0 + h * (sj as f64 + 0.5 * (1.0 + j)),
                        ];
                        let (n, dn, _) = q2_reference(xi);
                        let (mut x, mut jac) = ([0.0; 2], [[0.0; 2]; 2]);
                        for a in 0..9 {
                            for d in 0..2 {
                                x[d] += n[a] * coords[a][d];
                                for k in 0..2 {
                                    jac[d][k] += coords[a][d] * dn[a][k];
                                }
                            }
                        }
                        if !shape.contains(x) {
                            continue;
                        }
                        let det = jac[0][0] * jac[1][1] - jac[0][1] * jac[1][0];
                        let w = wi * wj * 0.25 * h * h * det;
                        for a in 0..9 {
                            weight[c[a]] += w * n[a];
                        }
                    }
                }
            }
        }
    }
    weight.iter_mut().for_each(|w| *w = w.max(0.0));
    weight
}

/// Penalty data of a rigid obstacle with prescribed velocity and
/// (optionally) temperature, evaluated at time `t`.
pub fn obstacle_penalty(
    space: &Space,
    weight: &[f64],
    velocity: &[Expr; 2],
    temperature: Option<&Expr>,
    t: f64,
) -> PenaltyData {
    let n = space.n_points();
    let mut vel = vec![0.0; 2 * n];
    let mut temp = vec![0.0; n];
    for (i, p) in space.mesh.points.iter().enumerate() {
        if weight[i] > 0.0 {
            vel[2 * i] = velocity[0].eval(*p, t);
            vel[2 * i + 1] = velocity[1].eval(*p, t);
            if let Some(e) = temperature {
                temp[i] = e.eval(*p, t);
            }
        }
    }
    PenaltyData {
        weight: weight.to_vec(),
        velocity: vel,
        temperature: temp,
        thermal: temperature.is_some(),
    }
}
