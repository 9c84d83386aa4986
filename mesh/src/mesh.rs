//! The mesh: points, blocks of cells with region tags, blocks of boundary
//! facets with boundary tags, and the names of those tags.

use std::collections::{BTreeMap, HashMap};

use crate::cell::CellKind;
use crate::MeshError;

/// Cells of one kind with one integer tag per cell (a region for volume
/// cells, a boundary id for facets).
#[derive(Debug, Clone, PartialEq)]
pub struct CellBlock {
    pub kind: CellKind,
    /// Flat connectivity, `kind.n_nodes()` entries per cell.
    pub connectivity: Vec<usize>,
    pub tags: Vec<i32>,
}

impl CellBlock {
    pub fn new(kind: CellKind) -> Self {
        CellBlock {
            kind,
            connectivity: Vec::new(),
            tags: Vec::new(),
        }
    }

    pub fn len(&self) -> usize {
        self.tags.len()
    }

    pub fn is_empty(&self) -> bool {
        self.tags.is_empty()
    }

    pub fn push(&mut self, nodes: &[usize], tag: i32) {
        debug_assert_eq!(nodes.len(), self.kind.n_nodes());
        self.connectivity.extend_from_slice(nodes);
        self.tags.push(tag);
    }

    pub fn nodes(&self, i: usize) -> &[usize] {
        let n = self.kind.n_nodes();
        &self.connectivity[i * n..(i + 1) * n]
    }

    pub fn iter(&self) -> impl Iterator<Item = (&[usize], i32)> + '_ {
        self.connectivity
            .chunks_exact(self.kind.n_nodes())
            .zip(self.tags.iter().copied())
    }
}

/// An unstructured mesh in 2D or 3D. Points always carry three coordinates
/// (z = 0 in 2D) so that writers and geometry need no special cases.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    /// Spatial dimension, 2 or 3.
    pub dim: usize,
    pub points: Vec<[f64; 3]>,
    /// Volume cells (dimension `dim`).
    pub cells: Vec<CellBlock>,
    /// Boundary facets (dimension `dim - 1`) tagged by boundary id.
    pub facets: Vec<CellBlock>,
    /// Names of boundary tags, e.g. "left" -> 1.
    pub boundary_names: BTreeMap<String, i32>,
    /// Names of region tags, e.g. "solid" -> 1.
    pub region_names: BTreeMap<String, i32>,
}

impl Mesh {
    pub fn n_points(&self) -> usize {
        self.points.len()
    }

    pub fn n_cells(&self) -> usize {
        self.cells.iter().map(CellBlock::len).sum()
    }

    /// Iterate over all volume cells: (global cell index, kind, nodes, region tag).
    pub fn iter_cells(&self) -> impl Iterator<Item = (usize, CellKind, &[usize], i32)> + '_ {
        self.cells
            .iter()
            .flat_map(|b| b.iter().map(move |(n, t)| (b.kind, n, t)))
            .enumerate()
            .map(|(i, (k, n, t))| (i, k, n, t))
    }

    /// Node coordinates of a cell, copied into `out` (first `nodes.len()` entries).
    pub fn gather(&self, nodes: &[usize], out: &mut Vec<[f64; 3]>) {
        out.clear();
        out.extend(nodes.iter().map(|&n| self.points[n]));
    }

    /// The highest Lagrange degree among the volume cells.
    pub fn degree(&self) -> usize {
        self.cells
            .iter()
            .map(|b| b.kind.degree())
            .max()
            .unwrap_or(1)
    }

    /// Resolve a boundary name (or a numeric tag written as text) to its tag.
    pub fn boundary_tag(&self, name: &str) -> Result<i32, MeshError> {
        if let Some(&t) = self.boundary_names.get(name) {
            return Ok(t);
        }
        if let Ok(t) = name.parse::<i32>() {
            if self.facets.iter().any(|b| b.tags.contains(&t)) {
                return Ok(t);
            }
        }
        Err(MeshError::UnknownTag {
            what: "boundary",
            name: name.to_string(),
            known: self.boundary_names.keys().cloned().collect(),
        })
    }

    /// Resolve a region name (or a numeric tag written as text) to its tag.
    pub fn region_tag(&self, name: &str) -> Result<i32, MeshError> {
        if let Some(&t) = self.region_names.get(name) {
            return Ok(t);
        }
        if let Ok(t) = name.parse::<i32>() {
            if self.cells.iter().any(|b| b.tags.contains(&t)) {
                return Ok(t);
            }
        }
        Err(MeshError::UnknownTag {
            what: "region",
            name: name.to_string(),
            known: self.region_names.keys().cloned().collect(),
        })
    }

    /// Sorted, unique nodes of all facets carrying the named boundary tag.
    pub fn boundary_nodes(&self, name: &str) -> Result<Vec<usize>, MeshError> {
        let tag = self.boundary_tag(name)?;
        let mut nodes: Vec<usize> = self
            .facets
            .iter()
            .flat_map(|b| b.iter())
            .filter(|(_, t)| *t == tag)
            .flat_map(|(n, _)| n.iter().copied())
            .collect();
        nodes.sort_unstable();
        nodes.dedup();
        Ok(nodes)
    }

    /// Facets of one boundary tag: (kind, nodes).
    pub fn boundary_facets(&self, name: &str) -> Result<Vec<(CellKind, &[usize])>, MeshError> {
        let tag = self.boundary_tag(name)?;
        Ok(self
            .facets
            .iter()
            .flat_map(|b| b.iter().map(move |(n, t)| (b.kind, n, t)))
            .filter(|(_, _, t)| *t == tag)
            .map(|(k, n, _)| (k, n))
            .collect())
    }

    /// Check connectivity indices, dimensions and that no cell is inverted or
    /// degenerate (a non-positive Jacobian at any node of the cell).
    pub fn validate(&self) -> Result<(), MeshError> {
        if self.dim != 2 && self.dim != 3 {
            return Err(MeshError::Invalid(format!(
                "spatial dimension must be 2 or 3, got {}",
                self.dim
            )));
        }
        let n = self.points.len();
        for b in self.cells.iter().chain(&self.facets) {
            if b.connectivity.len() != b.len() * b.kind.n_nodes() {
                return Err(MeshError::Invalid(format!(
                    "{} block has {} connectivity entries for {} cells",
                    b.kind.name(),
                    b.connectivity.len(),
                    b.len()
                )));
            }
            if let Some(&bad) = b.connectivity.iter().find(|&&i| i >= n) {
                return Err(MeshError::Invalid(format!(
                    "{} block refers to node {bad} but the mesh has {n} points",
                    b.kind.name()
                )));
            }
        }
        for b in &self.cells {
            if b.kind.dim() != self.dim {
                return Err(MeshError::Invalid(format!(
                    "volume cells of a {}D mesh must be {}D, found {}",
                    self.dim,
                    self.dim,
                    b.kind.name()
                )));
            }
        }
        // Cells are independent (a fine fluid mesh has ~1e5-1e6): in
        // parallel, reporting the first bad one.
        use rayon::prelude::*;
        let cells: Vec<(usize, CellKind, &[usize], i32)> = self.iter_cells().collect();
        let bad = cells
            .par_iter()
            .with_min_len(1024)
            .find_map_first(|&(c, kind, nodes, _)| {
                let coords: Vec<[f64; 3]> = nodes.iter().map(|&n| self.points[n]).collect();
                let min_det = crate::fe::min_jacobian_at_nodes(kind, &coords);
                let scale = crate::fe::cell_size(&coords).powi(self.dim as i32);
                (!(min_det > 1e-12 * scale)).then_some(MeshError::BadElement {
                    cell: c,
                    kind: kind.name(),
                    jacobian: min_det,
                })
            });
        bad.map_or(Ok(()), Err)
    }

    /// Build boundary facets from the cells: every facet that belongs to one
    /// cell only. Returns them untagged (tag 0) in one block per kind.
    pub fn exterior_facets(&self) -> Vec<CellBlock> {
        // Every facet of every cell, keyed by its vertices sorted and padded
        // (facets have at most 4); after sorting, a key that occurs once is
        // on the boundary. Sorting beats a hash map of facets here: a
        // generated 320 x 160 Q2 grid spent a tenth of the fluid's set-up
        // hashing them.
        let cells: Vec<(CellKind, &[usize])> = self
            .iter_cells()
            .map(|(_, kind, nodes, _)| (kind, nodes))
            .collect();
        let mut keyed: Vec<([usize; 4], u32, u8)> = Vec::new();
        for (c, &(kind, nodes)) in cells.iter().enumerate() {
            for (fi, f) in kind.facets().iter().enumerate() {
                let mut key = [usize::MAX; 4];
                for (k, &l) in f.iter().enumerate() {
                    key[k] = nodes[l];
                }
                key.sort_unstable();
                keyed.push((key, c as u32, fi as u8));
            }
        }
        keyed.sort_unstable_by_key(|&(key, _, _)| key);
        let mut boundary: Vec<(CellKind, Vec<usize>)> = keyed
            .chunk_by(|a, b| a.0 == b.0)
            .filter_map(|same| match same {
                &[(_, c, fi)] => {
                    let (kind, nodes) = cells[c as usize];
                    Some((kind.facet_kind(), facet_nodes(kind, nodes, fi as usize)))
                }
                _ => None,
            })
            .collect();
        boundary.sort_by(|a, b| a.1.cmp(&b.1));
        let mut blocks: Vec<CellBlock> = Vec::new();
        for (kind, nodes) in boundary {
            push_to_block(&mut blocks, kind, &nodes, 0);
        }
        blocks
    }

    /// Tag every exterior facet that no boundary tag of the mesh covers with
    /// a new tag named `name`, and return how many there are. A Gmsh file that
    /// names only the clamped base of a body can so name the rest of its
    /// surface (the wetted faces) for a boundary condition, without a new mesh.
    pub fn name_untagged_boundary(&mut self, name: &str) -> Result<usize, MeshError> {
        if self.boundary_names.contains_key(name) {
            return Err(MeshError::Invalid(format!(
                "`untagged_boundary = \"{name}\"`: the mesh already has a boundary of that name"
            )));
        }
        // Facets are compared by their sorted vertices, so a file's linear
        // facets match the facets of its cells whatever their node order.
        let key = |kind: CellKind, nodes: &[usize]| {
            let mut v = nodes[..kind.n_vertices()].to_vec();
            v.sort_unstable();
            v
        };
        let tagged: std::collections::HashSet<Vec<usize>> = self
            .facets
            .iter()
            .flat_map(|b| b.iter().map(move |(n, _)| key(b.kind, n)))
            .collect();
        let tag = self
            .facets
            .iter()
            .flat_map(|b| b.tags.iter().copied())
            .chain(self.boundary_names.values().copied())
            .max()
            .unwrap_or(0)
            + 1;
        let mut count = 0;
        for block in self.exterior_facets() {
            for (nodes, _) in block.iter() {
                if tagged.contains(&key(block.kind, nodes)) {
                    continue;
                }
                push_to_block(&mut self.facets, block.kind, nodes, tag);
                count += 1;
            }
        }
        if count == 0 {
            return Err(MeshError::Invalid(format!(
                "`untagged_boundary = \"{name}\"`: every exterior facet of the mesh already has a boundary tag"
            )));
        }
        self.boundary_names.insert(name.to_string(), tag);
        Ok(count)
    }

    /// Give region `tag` (named `name`) to every cell whose centroid
    /// satisfies `inside`.
    pub fn tag_region(&mut self, name: &str, tag: i32, inside: impl Fn([f64; 3]) -> bool) {
        for b in &mut self.cells {
            let nn = b.kind.n_nodes();
            for (c, nodes) in b.connectivity.chunks_exact(nn).enumerate() {
                if inside(centroid(&self.points, nodes)) {
                    b.tags[c] = tag;
                }
            }
        }
        self.region_names.insert(name.to_string(), tag);
    }

    /// A mesh of the same cells with second-order nodes (P2/Q2): edge midpoints
    /// for triangles, quads and lines, plus the centre of each quad. Facets are
    /// upgraded consistently. Existing point indices are kept, new points
    /// follow. Cells that are already quadratic are kept as they are.
    pub fn to_quadratic(&self) -> Result<Mesh, MeshError> {
        let mut out = Mesh {
            dim: self.dim,
            points: self.points.clone(),
            cells: Vec::new(),
            facets: Vec::new(),
            boundary_names: self.boundary_names.clone(),
            region_names: self.region_names.clone(),
        };
        let mut midpoints = HashMap::new();
        out.cells = upgrade_blocks(&self.cells, &mut out.points, &mut midpoints)?;
        out.facets = upgrade_blocks(&self.facets, &mut out.points, &mut midpoints)?;
        Ok(out)
    }

    /// The linear mesh on all nodes of a second-order mesh: each Tri6 becomes
    /// four Tri3, each Quad9 four Quad4, each Line3 two Line2; points and
    /// tags are kept. Its hat functions live on the same nodes as the P2/Q2
    /// basis but are non-negative, which is what a lumped (row-sum) penalty
    /// and transfer need: P2/Q2 vertex functions have zero or negative
    /// integrals over (parts of) cells.
    pub fn refine_quadratic(&self) -> Result<Mesh, MeshError> {
        let split = |blocks: &[CellBlock]| -> Result<Vec<CellBlock>, MeshError> {
            let mut out = Vec::new();
            for b in blocks {
                let (kind, pieces): (CellKind, &[&[usize]]) = match b.kind {
                    CellKind::Tri6 => (
                        CellKind::Tri3,
                        &[&[0, 3, 5], &[3, 1, 4], &[5, 4, 2], &[3, 4, 5]],
                    ),
                    CellKind::Quad9 => (
                        CellKind::Quad4,
                        &[&[0, 4, 8, 7], &[4, 1, 5, 8], &[8, 5, 2, 6], &[7, 8, 6, 3]],
                    ),
                    CellKind::Line3 => (CellKind::Line2, &[&[0, 2], &[2, 1]]),
                    k if k.degree() <= 1 => {
                        out.push(b.clone());
                        continue;
                    }
                    k => {
                        return Err(MeshError::Invalid(format!(
                            "cannot split {} cells into linear ones",
                            k.name()
                        )))
                    }
                };
                let mut nb = CellBlock::new(kind);
                let mut local = Vec::with_capacity(4);
                for (nodes, tag) in b.iter() {
                    for piece in pieces {
                        local.clear();
                        local.extend(piece.iter().map(|&l| nodes[l]));
                        nb.push(&local, tag);
                    }
                }
                out.push(nb);
            }
            Ok(out)
        };
        Ok(Mesh {
            dim: self.dim,
            points: self.points.clone(),
            cells: split(&self.cells)?,
            facets: split(&self.facets)?,
            boundary_names: self.boundary_names.clone(),
            region_names: self.region_names.clone(),
        })
    }

    /// Bounding box (min, max) of all points.
    pub fn bounding_box(&self) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in &self.points {
            for d in 0..3 {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
        }
        (lo, hi)
    }
}

/// Second-order versions of cell blocks; `midpoints` maps a sorted vertex
/// pair to its edge node so neighbours (and facets) share it.
fn upgrade_blocks(
    blocks: &[CellBlock],
    pts: &mut Vec<[f64; 3]>,
    midpoints: &mut HashMap<(usize, usize), usize>,
) -> Result<Vec<CellBlock>, MeshError> {
    let mut edge_node = |a: usize, b: usize, pts: &mut Vec<[f64; 3]>| -> usize {
        *midpoints.entry((a.min(b), a.max(b))).or_insert_with(|| {
            let (pa, pb) = (pts[a], pts[b]);
            pts.push([
                0.5 * (pa[0] + pb[0]),
                0.5 * (pa[1] + pb[1]),
                0.5 * (pa[2] + pb[2]),
            ]);
            pts.len() - 1
        })
    };
    let mut res = Vec::new();
    for b in blocks {
        if b.kind.degree() == 2 || b.kind == CellKind::Point1 {
            res.push(b.clone());
            continue;
        }
        let qk = b.kind.quadratic().ok_or_else(|| {
            MeshError::Invalid(format!(
                "no second-order element for {} cells",
                b.kind.name()
            ))
        })?;
        let mut nb = CellBlock::new(qk);
        let mut q = Vec::with_capacity(qk.n_nodes());
        for (nodes, tag) in b.iter() {
            q.clear();
            q.extend_from_slice(nodes);
            for e in b.kind.edges() {
                q.push(edge_node(nodes[e[0]], nodes[e[1]], pts));
            }
            if qk == CellKind::Quad9 {
                pts.push(centroid(pts, nodes));
                q.push(pts.len() - 1);
            }
            nb.push(&q, tag);
        }
        res.push(nb);
    }
    Ok(res)
}

/// Append a cell to the block of its kind, starting one if there is none.
fn push_to_block(blocks: &mut Vec<CellBlock>, kind: CellKind, nodes: &[usize], tag: i32) {
    match blocks.iter_mut().find(|b| b.kind == kind) {
        Some(b) => b.push(nodes, tag),
        None => {
            let mut b = CellBlock::new(kind);
            b.push(nodes, tag);
            blocks.push(b);
        }
    }
}

/// All nodes of facet `fi` of a cell, in facet-kind order (vertices, then
/// the edge midpoint for second-order cells).
pub fn facet_nodes(kind: CellKind, nodes: &[usize], fi: usize) -> Vec<usize> {
    let f = kind.facets()[fi];
    let mut out: Vec<usize> = f.iter().map(|&l| nodes[l]).collect();
    if kind.degree() == 2 {
        // 2D second-order cells: edge i joins vertices i and i+1 and its
        // midpoint is node n_vertices + i.
        out.push(nodes[kind.n_vertices() + fi]);
    }
    out
}

/// Mean of the listed points.
pub fn centroid(points: &[[f64; 3]], nodes: &[usize]) -> [f64; 3] {
    let m = nodes.len() as f64;
    nodes.iter().fold([0.0; 3], |a, &n| {
        let p = points[n];
        [a[0] + p[0] / m, a[1] + p[1] / m, a[2] + p[2] / m]
    })
}
