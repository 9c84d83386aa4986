//! Derived fields (stress) and VTU/PVD output of solid states.

use std::path::Path;

use tfsi_mesh::fe::CellValues;
use tfsi_mesh::io::{Field, PvdWriter};
use tfsi_mesh::quadrature::Quadrature;
use tfsi_mesh::Mesh;

use crate::model::Coefficients;
use crate::solver::State;
use crate::SolidError;

/// Cauchy stress at each cell centre as a symmetric tensor in VTK order
/// (xx, yy, zz, xy, yz, xz), Pa. Plane strain in 2D: eps_zz = 0, so
/// sigma_zz = lambda tr(eps) + beta (T - T0) is not zero in general.
pub fn cell_stress(mesh: &Mesh, k: &Coefficients, state: &State) -> Vec<f64> {
    let dim = mesh.dim;
    let mut out = Vec::with_capacity(6 * mesh.n_cells());
    let mut coords = Vec::new();
    for block in &mesh.cells {
        let mut cv = CellValues::new(block.kind, &Quadrature::for_kind(block.kind, 0));
        for (nodes, _) in block.iter() {
            mesh.gather(nodes, &mut coords);
            cv.reinit(&coords, dim)
                .expect("mesh validated before output");
            let mut grad = [[0.0; 3]; 3]; // grad[a][b] = d u_a / d x_b
            let mut temp = 0.0;
            for (i, &p) in nodes.iter().enumerate() {
                let g = cv.dn(0, i);
                for a in 0..dim {
                    for b in 0..dim {
                        grad[a][b] += state.displacement[p * dim + a] * g[b];
                    }
                }
                temp += cv.n(0, i) * state.temperature[p];
            }
            let eps = |a: usize, b: usize| 0.5 * (grad[a][b] + grad[b][a]);
            let tr = eps(0, 0) + eps(1, 1) + eps(2, 2);
            let iso = k.lambda * tr + k.beta * (temp - k.reference_temperature);
            out.extend_from_slice(&[
                iso + 2.0 * k.mu * eps(0, 0),
                iso + 2.0 * k.mu * eps(1, 1),
                iso + 2.0 * k.mu * eps(2, 2),
                2.0 * k.mu * eps(0, 1),
                2.0 * k.mu * eps(1, 2),
                2.0 * k.mu * eps(0, 2),
            ]);
        }
    }
    out
}

/// Von Mises equivalent stress from the six stress components.
pub fn von_mises(stress: &[f64]) -> Vec<f64> {
    stress
        .chunks_exact(6)
        .map(|s| {
            let (xx, yy, zz, xy, yz, xz) = (s[0], s[1], s[2], s[3], s[4], s[5]);
            (0.5 * ((xx - yy).powi(2) + (yy - zz).powi(2) + (zz - xx).powi(2))
                + 3.0 * (xy * xy + yz * yz + xz * xz))
                .sqrt()
        })
        .collect()
}

/// Writes `solid.pvd` and `solid/*.vtu` in a directory.
pub struct SolidWriter {
    pvd: PvdWriter,
}

impl SolidWriter {
    pub fn new(directory: &Path) -> Result<Self, SolidError> {
        std::fs::create_dir_all(directory).map_err(|e| SolidError::Io {
            path: directory.display().to_string(),
            reason: e.to_string(),
        })?;
        Ok(SolidWriter {
            pvd: PvdWriter::new(&directory.join("solid.pvd"))?,
        })
    }

    pub fn write(
        &mut self,
        mesh: &Mesh,
        k: &Coefficients,
        state: &State,
    ) -> Result<(), SolidError> {
        let dim = mesh.dim;
        let stress = cell_stress(mesh, k, state);
        let vm = von_mises(&stress);
        let fields = [
            Field::point("displacement", dim, &state.displacement),
            Field::point("velocity", dim, &state.velocity),
            Field::point("temperature", 1, &state.temperature),
            Field::cell("stress", 6, &stress),
            Field::cell("von_mises_stress", 1, &vm),
        ];
        self.pvd.write_step(state.time, mesh, &fields)?;
        Ok(())
    }
}
