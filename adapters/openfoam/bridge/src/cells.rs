//! OpenFOAM's cells as a `tfsi_mesh::Mesh`: for a 2D case (one cell thick,
//! `empty` front and back) each cell is represented by its face at the
//! minimum z, which the C++ side extracts. Here the polygons become Quad4 or
//! Tri3 cells, counter-clockwise in the xy plane, with z = 0.

use tfsi_mesh::{CellBlock, CellKind, Mesh};

use crate::BridgeError;

/// The registered mesh and how its cells map to OpenFOAM's.
#[derive(Debug, Clone)]
pub struct FoamCells {
    /// Quad4 cells first, then Tri3 (one block per kind), dim = 2.
    pub mesh: Mesh,
    /// `dof_to_cell[d]` = OpenFOAM cell (in gathered, rank-major order) of
    /// registered cell `d`; the protocol's fields are in registered order.
    pub dof_to_cell: Vec<usize>,
    /// 2D area (m², per unit depth) of each OpenFOAM cell, in OpenFOAM order:
    /// chi = penalty_weight / area.
    pub areas: Vec<f64>,
}

impl FoamCells {
    pub fn n_cells(&self) -> usize {
        self.areas.len()
    }
}

fn signed_area(points: &[[f64; 2]], nodes: &[usize]) -> f64 {
    let n = nodes.len();
    (0..n)
        .map(|i| {
            let a = points[nodes[i]];
            let b = points[nodes[(i + 1) % n]];
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        / 2.0
}

/// Build the mesh from polygons: `points_xy` holds x, y per point; cell `c`
/// has the nodes `nodes[offsets[c]..offsets[c + 1]]`, in either orientation.
pub fn from_polygons(
    points_xy: &[f64],
    offsets: &[usize],
    nodes: &[usize],
) -> Result<FoamCells, BridgeError> {
    if points_xy.len() % 2 == 1 {
        return Err(BridgeError::InvalidInput(format!(
            "{} point coordinates is not a multiple of 2",
            points_xy.len()
        )));
    }
    let points: Vec<[f64; 2]> = points_xy.chunks_exact(2).map(|p| [p[0], p[1]]).collect();
    if offsets.is_empty() || offsets[0] != 0 || *offsets.last().unwrap_or(&0) != nodes.len() {
        return Err(BridgeError::InvalidInput(format!(
            "cell offsets must start at 0 and end at the number of node indices ({})",
            nodes.len()
        )));
    }
    let n_cells = offsets.len() - 1;
    let mut quads = CellBlock::new(CellKind::Quad4);
    let mut tris = CellBlock::new(CellKind::Tri3);
    let mut quad_cells = Vec::new();
    let mut tri_cells = Vec::new();
    let mut areas = Vec::with_capacity(n_cells);
    for c in 0..n_cells {
        let (lo, hi) = (offsets[c], offsets[c + 1]);
        if hi < lo {
            return Err(BridgeError::InvalidInput(format!(
                "cell {c}: offsets decrease ({lo} then {hi})"
            )));
        }
        let mut cell: Vec<usize> = nodes[lo..hi].to_vec();
        if let Some(&bad) = cell.iter().find(|&&i| i >= points.len()) {
            return Err(BridgeError::InvalidInput(format!(
                "cell {c}: point index {bad} out of range ({} points)",
                points.len()
            )));
        }
        if cell.len() != 3 && cell.len() != 4 {
            return Err(BridgeError::UnsupportedCell {
                cell: c,
                vertices: cell.len(),
            });
        }
        let mut area = signed_area(&points, &cell);
        if !(area.abs() > 0.0) {
            return Err(BridgeError::DegenerateCell { cell: c, area });
        }
        if area < 0.0 {
            cell.reverse();
            area = -area;
        }
        areas.push(area);
        if cell.len() == 4 {
            quads.push(&cell, 0);
            quad_cells.push(c);
        } else {
            tris.push(&cell, 0);
            tri_cells.push(c);
        }
    }
    let mut cells = Vec::new();
    if !quads.is_empty() {
        cells.push(quads);
    }
    if !tris.is_empty() {
        cells.push(tris);
    }
    let mesh = Mesh {
        dim: 2,
        points: points.iter().map(|p| [p[0], p[1], 0.0]).collect(),
        cells,
        ..Mesh::default()
    };
    quad_cells.extend(tri_cells);
    Ok(FoamCells {
        mesh,
        dof_to_cell: quad_cells,
        areas,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mixed_polygons_become_quads_then_triangles_counter_clockwise() {
        // A unit square split into a clockwise quad [0,1]x[0,1] and two
        // triangles to its right, one of them clockwise.
        let xy = [0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0, 2.0, 0.0, 2.0, 1.0];
        let nodes = [1, 4, 5, 0, 3, 2, 1, 1, 2, 5];
        let offsets = [0, 3, 7, 10];
        let cells = from_polygons(&xy, &offsets, &nodes).unwrap();
        assert_eq!(cells.dof_to_cell, vec![1, 0, 2]);
        assert_eq!(cells.areas, vec![0.5, 1.0, 0.5]);
        let m = &cells.mesh;
        assert_eq!(m.cells[0].kind, CellKind::Quad4);
        assert_eq!(m.cells[0].connectivity, vec![1, 2, 3, 0]);
        assert_eq!(m.cells[1].kind, CellKind::Tri3);
        assert_eq!(m.cells[1].connectivity, vec![1, 4, 5, 5, 2, 1]);
        m.validate().unwrap();
        assert!(m.points.iter().all(|p| p[2] == 0.0));
    }

    #[test]
    fn other_shapes_and_degenerate_cells_are_refused_by_index() {
        let xy = [0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0, 0.5, 1.5];
        let err = from_polygons(&xy, &[0, 5], &[0, 1, 4, 2, 3]).unwrap_err();
        assert!(err.to_string().contains("cell 0") && err.to_string().contains("5"));
        let err = from_polygons(&xy, &[0, 4, 7], &[0, 1, 2, 3, 0, 1, 1]).unwrap_err();
        assert!(err.to_string().contains("cell 1"), "{err}");
        let err = from_polygons(&xy, &[0, 3], &[0, 1, 9]).unwrap_err();
        assert!(err.to_string().contains("9"), "{err}");
        assert!(from_polygons(&xy, &[0, 4], &[0, 1, 2]).is_err());
    }
}
