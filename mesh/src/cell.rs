//! Cell kinds: the topology of every element the project uses, with node
//! orderings that follow Gmsh (which for these kinds equals VTK's).

use serde::{Deserialize, Serialize};

/// The kind of a mesh element. Node order is Gmsh's: vertices first
/// (counter-clockwise in 2D), then edge midpoints, then face/cell centres.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum CellKind {
    Point1,
    Line2,
    Line3,
    Tri3,
    Tri6,
    Quad4,
    Quad9,
    Tet4,
    Hex8,
}

impl CellKind {
    /// Every kind the project knows, lowest dimension first.
    pub const ALL: [CellKind; 9] = [
        CellKind::Point1,
        CellKind::Line2,
        CellKind::Line3,
        CellKind::Tri3,
        CellKind::Tri6,
        CellKind::Quad4,
        CellKind::Quad9,
        CellKind::Tet4,
        CellKind::Hex8,
    ];

    /// Topological dimension of the reference cell.
    pub fn dim(self) -> usize {
        match self {
            CellKind::Point1 => 0,
            CellKind::Line2 | CellKind::Line3 => 1,
            CellKind::Tri3 | CellKind::Tri6 | CellKind::Quad4 | CellKind::Quad9 => 2,
            CellKind::Tet4 | CellKind::Hex8 => 3,
        }
    }

    pub fn n_nodes(self) -> usize {
        match self {
            CellKind::Point1 => 1,
            CellKind::Line2 => 2,
            CellKind::Line3 => 3,
            CellKind::Tri3 => 3,
            CellKind::Tri6 => 6,
            CellKind::Quad4 => 4,
            CellKind::Quad9 => 9,
            CellKind::Tet4 => 4,
            CellKind::Hex8 => 8,
        }
    }

    /// Number of corner vertices (the nodes that carry the geometry of a
    /// straight-sided cell).
    pub fn n_vertices(self) -> usize {
        self.linear().n_nodes()
    }

    /// Polynomial degree of the Lagrange basis living on this kind.
    pub fn degree(self) -> usize {
        match self {
            CellKind::Point1 => 0,
            CellKind::Line3 | CellKind::Tri6 | CellKind::Quad9 => 2,
            _ => 1,
        }
    }

    pub fn is_simplex(self) -> bool {
        matches!(
            self,
            CellKind::Line2 | CellKind::Line3 | CellKind::Tri3 | CellKind::Tri6 | CellKind::Tet4
        )
    }

    /// The first-order kind with the same reference shape.
    pub fn linear(self) -> CellKind {
        match self {
            CellKind::Line3 => CellKind::Line2,
            CellKind::Tri6 => CellKind::Tri3,
            CellKind::Quad9 => CellKind::Quad4,
            k => k,
        }
    }

    /// The second-order kind with the same reference shape, if the project has one.
    pub fn quadratic(self) -> Option<CellKind> {
        match self {
            CellKind::Line2 | CellKind::Line3 => Some(CellKind::Line3),
            CellKind::Tri3 | CellKind::Tri6 => Some(CellKind::Tri6),
            CellKind::Quad4 | CellKind::Quad9 => Some(CellKind::Quad9),
            _ => None,
        }
    }

    /// Facets (boundary entities of dimension dim-1) as lists of local vertex
    /// indices, oriented so that the outward normal follows the right-hand rule
    /// in 3D and the edge runs counter-clockwise around the cell in 2D.
    pub fn facets(self) -> &'static [&'static [usize]] {
        match self.linear() {
            CellKind::Line2 => &[&[0], &[1]],
            CellKind::Tri3 => &[&[0, 1], &[1, 2], &[2, 0]],
            CellKind::Quad4 => &[&[0, 1], &[1, 2], &[2, 3], &[3, 0]],
            CellKind::Tet4 => &[&[0, 2, 1], &[0, 1, 3], &[0, 3, 2], &[1, 2, 3]],
            CellKind::Hex8 => &[
                &[0, 3, 2, 1],
                &[0, 1, 5, 4],
                &[1, 2, 6, 5],
                &[2, 3, 7, 6],
                &[3, 0, 4, 7],
                &[4, 5, 6, 7],
            ],
            _ => &[],
        }
    }

    /// Edges as pairs of local vertex indices (used to place P2/Q2 midpoints).
    pub fn edges(self) -> &'static [[usize; 2]] {
        match self.linear() {
            CellKind::Line2 => &[[0, 1]],
            CellKind::Tri3 => &[[0, 1], [1, 2], [2, 0]],
            CellKind::Quad4 => &[[0, 1], [1, 2], [2, 3], [3, 0]],
            CellKind::Tet4 => &[[0, 1], [1, 2], [2, 0], [0, 3], [1, 3], [2, 3]],
            CellKind::Hex8 => &[
                [0, 1],
                [1, 2],
                [2, 3],
                [3, 0],
                [4, 5],
                [5, 6],
                [6, 7],
                [7, 4],
                [0, 4],
                [1, 5],
                [2, 6],
                [3, 7],
            ],
            _ => &[],
        }
    }

    /// The kind of the facets of this cell (all facets of our kinds agree).
    pub fn facet_kind(self) -> CellKind {
        match self {
            CellKind::Line2 | CellKind::Line3 => CellKind::Point1,
            CellKind::Tri3 | CellKind::Quad4 => CellKind::Line2,
            CellKind::Tri6 | CellKind::Quad9 => CellKind::Line3,
            CellKind::Tet4 => CellKind::Tri3,
            CellKind::Hex8 => CellKind::Quad4,
            CellKind::Point1 => CellKind::Point1,
        }
    }

    /// VTK cell type id.
    pub fn vtk_type(self) -> u8 {
        match self {
            CellKind::Point1 => 1,
            CellKind::Line2 => 3,
            CellKind::Line3 => 21,
            CellKind::Tri3 => 5,
            CellKind::Tri6 => 22,
            CellKind::Quad4 => 9,
            CellKind::Quad9 => 28,
            CellKind::Tet4 => 10,
            CellKind::Hex8 => 12,
        }
    }

    /// Gmsh element type id.
    pub fn gmsh_type(self) -> i32 {
        match self {
            CellKind::Point1 => 15,
            CellKind::Line2 => 1,
            CellKind::Line3 => 8,
            CellKind::Tri3 => 2,
            CellKind::Tri6 => 9,
            CellKind::Quad4 => 3,
            CellKind::Quad9 => 10,
            CellKind::Tet4 => 4,
            CellKind::Hex8 => 5,
        }
    }

    pub fn from_gmsh_type(t: i32) -> Option<CellKind> {
        CellKind::ALL.into_iter().find(|k| k.gmsh_type() == t)
    }

    pub fn name(self) -> &'static str {
        match self {
            CellKind::Point1 => "point",
            CellKind::Line2 => "line2",
            CellKind::Line3 => "line3",
            CellKind::Tri3 => "tri3",
            CellKind::Tri6 => "tri6",
            CellKind::Quad4 => "quad4",
            CellKind::Quad9 => "quad9",
            CellKind::Tet4 => "tet4",
            CellKind::Hex8 => "hex8",
        }
    }

    /// Reference coordinates of the nodes. Simplices live on the unit simplex
    /// (vertex 0 at the origin); tensor cells on [-1, 1]^d.
    pub fn reference_nodes(self) -> &'static [[f64; 3]] {
        match self {
            CellKind::Point1 => &[[0.0, 0.0, 0.0]],
            CellKind::Line2 => &[[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
            CellKind::Line3 => &[[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
            CellKind::Tri3 => &[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            CellKind::Tri6 => &[
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.5, 0.0, 0.0],
                [0.5, 0.5, 0.0],
                [0.0, 0.5, 0.0],
            ],
            CellKind::Quad4 => &[
                [-1.0, -1.0, 0.0],
                [1.0, -1.0, 0.0],
                [1.0, 1.0, 0.0],
                [-1.0, 1.0, 0.0],
            ],
            CellKind::Quad9 => &[
                [-1.0, -1.0, 0.0],
                [1.0, -1.0, 0.0],
                [1.0, 1.0, 0.0],
                [-1.0, 1.0, 0.0],
                [0.0, -1.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [-1.0, 0.0, 0.0],
                [0.0, 0.0, 0.0],
            ],
            CellKind::Tet4 => &[
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
            ],
            CellKind::Hex8 => &[
                [-1.0, -1.0, -1.0],
                [1.0, -1.0, -1.0],
                [1.0, 1.0, -1.0],
                [-1.0, 1.0, -1.0],
                [-1.0, -1.0, 1.0],
                [1.0, -1.0, 1.0],
                [1.0, 1.0, 1.0],
                [-1.0, 1.0, 1.0],
            ],
        }
    }

    /// Measure of the reference cell (for checks and averages).
    pub fn reference_measure(self) -> f64 {
        match self.linear() {
            CellKind::Point1 => 1.0,
            CellKind::Line2 => 2.0,
            CellKind::Tri3 => 0.5,
            CellKind::Quad4 => 4.0,
            CellKind::Tet4 => 1.0 / 6.0,
            CellKind::Hex8 => 8.0,
            _ => unreachable!("linear() returns a first-order kind"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_counts_match_reference_nodes() {
        for k in CellKind::ALL {
            assert_eq!(k.reference_nodes().len(), k.n_nodes(), "{k:?}");
            assert_eq!(CellKind::from_gmsh_type(k.gmsh_type()), Some(k));
        }
    }
}
