//! The solid's wetted boundary Γ as a quadrature in the current
//! configuration (2D), for a fluid that exchanges heat with the solid
//! through Γ (penalty or Nitsche at the interface) instead of a volume
//! penalty in the overlap.
//!
//! Γ is found from the solid's cells, not from boundary tags: the exterior
//! facets (edges of exactly one cell), less those not in contact with the
//! fluid. A facet is wetted when its midpoint, moved outward along its
//! normal by [`WET_PROBE`] of its length, lies in some fluid cell; a rock
//! base on the channel wall (the fluid domain's boundary) probes outside
//! every fluid cell and is dropped.
//!
//! Each wetted facet, straight between its end vertices (the transfer's
//! straight-sided cells), is split among the fluid cells it crosses and
//! every piece carries [`INTERFACE_POINTS`] Gauss-Legendre points. A piece
//! on an edge shared by two fluid cells belongs to the cell on the water
//! side (the one the solid's normal points into): the other is covered by
//! the solid there. The pieces of a facet partition it, so their lengths
//! add up to the facet's to round-off.
//!
//! Per point: position (m), weight (the piece's length times the Gauss
//! weight: m, per unit depth), the solid's outward unit normal (pointing
//! into the water), the fluid cell it lies in, its reference coordinates
//! there (nodal fluid spaces), and the values of the facet's own solid
//! shape functions, the rows of `G` (points x solid nodes, Line2 or Line3):
//!
//! - forward: `T_q = (G T_s)_q`, exact for solid fields linear along the
//!   facet;
//! - backward: `Q = Gᵀ (w ∘ q)`, nodal loads (W/m in 2D) from a flux
//!   density `q_q` (W/m²), conservative: `Σ_j Q_j = Σ_q w_q q_q` to
//!   round-off (the rows of `G` sum to one).

use faer::sparse::Triplet;
use rayon::prelude::*;
use tfsi_mesh::element::shape;
use tfsi_mesh::geometry::{clip_segment, clip_tolerance, convex_depth, Aabb, BoxTree, Point2};
use tfsi_mesh::quadrature::gauss_legendre;
use tfsi_mesh::sparse::{csr_from_triplets, csr_mul, csr_mul_transpose, Csr};
use tfsi_mesh::{CellBlock, CellKind};

use super::cells::CellSet;
use super::{check_len, TransferError};

/// Gauss-Legendre points per piece of Γ: exact to degree 11 in the
/// piece's parameter, for `w_i w_k v_j` of degree `2 p_f + p_s` along it.
/// A Q2 function is of degree 4 along a line not parallel to the cell's
/// axes (x² y² with x, y linear in the parameter), so Q2 fluid and
/// second-order solid functions on a slanted rock face need 2·4 + 2 = 10;
/// four points (degree 7) suffice only along grid lines or for P2/Q1.
pub const INTERFACE_POINTS: usize = 6;

/// How far outward (in facet lengths) the midpoint of an exterior facet is
/// probed for water: far above round-off, well below any fluid cell or gap
/// worth resolving.
pub const WET_PROBE: f64 = 1e-3;

/// How far outward (in facet lengths) a piece on a fluid cell edge is
/// probed to find the cell on its water side.
const SIDE_PROBE: f64 = 1e-6;

/// Counts and timing of the interface quadrature.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct InterfaceStats {
    /// Edges of exactly one solid cell.
    pub exterior_facets: usize,
    /// Exterior facets in contact with the fluid.
    pub wetted_facets: usize,
    /// Length of the exterior and of the wetted facets (m).
    pub exterior_length: f64,
    pub wetted_length: f64,
    /// Wetted length in no fluid cell (a solid sticking out of the fluid
    /// domain): not integrated (m).
    pub outside_length: f64,
    /// Facet pieces (one per facet and fluid cell).
    pub pieces: usize,
    pub points: usize,
    /// Wall time of the build (s).
    pub seconds: f64,
}

/// The quadrature of the wetted boundary Γ for one solid configuration
/// (module docs).
#[derive(Debug, Clone)]
pub struct InterfaceQuadrature {
    points: Vec<Point2>,
    weights: Vec<f64>,
    normals: Vec<Point2>,
    fluid_cells: Vec<usize>,
    reference: Option<Vec<Point2>>,
    g: Csr,
    stats: InterfaceStats,
}

impl InterfaceQuadrature {
    pub fn len(&self) -> usize {
        self.weights.len()
    }

    pub fn is_empty(&self) -> bool {
        self.weights.is_empty()
    }

    /// Physical positions of the points (m).
    pub fn points(&self) -> &[Point2] {
        &self.points
    }

    /// Weights: piece length times Gauss weight (m, per unit depth).
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// The solid's outward unit normals, pointing into the water.
    pub fn normals(&self) -> &[Point2] {
        &self.normals
    }

    /// The fluid cell of each point: its index among the cells of the
    /// transfer's fluid domain (a mesh's cells in block order, or the
    /// polygons as given). For the built-in fluid that is its coupling
    /// mesh ([`tfsi_mesh::Mesh::refine_quadratic`] of its Quad9/Tri6
    /// mesh): cell `4k + m` is piece `m` of the fluid's cell `k`.
    pub fn fluid_cells(&self) -> &[usize] {
        &self.fluid_cells
    }

    /// Reference coordinates of each point in its fluid cell (of the cell's
    /// straight-sided vertex map); nodal fluid spaces only.
    pub fn reference_coordinates(&self) -> Option<&[Point2]> {
        self.reference.as_deref()
    }

    /// `G_qj = v_j(x_q)`: the solid's shape functions at the points
    /// (points x solid nodes).
    pub fn shape_values(&self) -> &Csr {
        &self.g
    }

    pub fn stats(&self) -> InterfaceStats {
        self.stats
    }

    /// Solid nodal values at the points, `G t_s`.
    pub fn forward(&self, solid_values: &[f64]) -> Result<Vec<f64>, TransferError> {
        check_len(
            "solid field",
            solid_values.len(),
            self.g.ncols(),
            "solid node",
            1,
        )?;
        let mut out = vec![0.0; self.len()];
        csr_mul(&self.g, solid_values, &mut out);
        Ok(out)
    }

    /// Nodal loads on the solid from a flux density per point,
    /// `Gᵀ (w ∘ flux)` (W/m² in, W/m per node out in 2D).
    pub fn backward(&self, flux: &[f64]) -> Result<Vec<f64>, TransferError> {
        check_len(
            "interface flux",
            flux.len(),
            self.len(),
            "interface point",
            1,
        )?;
        let weighted: Vec<f64> = flux.iter().zip(&self.weights).map(|(f, w)| f * w).collect();
        let mut out = vec![0.0; self.g.ncols()];
        csr_mul_transpose(&self.g, &weighted, &mut out);
        Ok(out)
    }
}

/// One facet's share of the quadrature.
#[derive(Default)]
struct FacetPoints {
    wetted: bool,
    length: f64,
    outside: f64,
    pieces: usize,
    normal: Point2,
    x: Vec<Point2>,
    w: Vec<f64>,
    cell: Vec<usize>,
    /// Shape values of the facet's nodes, `n_nodes` per point.
    shape: Vec<f64>,
}

#[derive(Default)]
struct Scratch {
    candidates: Vec<usize>,
    /// (fluid cell, t0, t1) for every cell the facet crosses.
    hits: Vec<(usize, f64, f64)>,
    crossings: Vec<f64>,
    /// (fluid cell or none, t0, t1): the facet's partition.
    runs: Vec<(Option<usize>, f64, f64)>,
}

/// Build the quadrature of Γ: `facets` are the solid's exterior facets
/// (Line2/Line3 blocks, oriented counter-clockwise around their cells),
/// `points` its nodes in the current configuration.
pub(crate) fn build(
    fluid: &CellSet,
    tree: &BoxTree,
    facets: &[CellBlock],
    points: &[[f64; 3]],
) -> Result<InterfaceQuadrature, TransferError> {
    let started = std::time::Instant::now();
    let (gx, gw) = gauss_legendre(INTERFACE_POINTS);
    let list: Vec<(CellKind, &[usize])> = facets
        .iter()
        .flat_map(|b| b.iter().map(move |(n, _)| (b.kind, n)))
        .collect();
    let per_facet: Vec<FacetPoints> = list
        .par_iter()
        .with_min_len(64)
        .map_init(Scratch::default, |s, &(kind, nodes)| {
            facet(fluid, tree, kind, nodes, points, (&gx, &gw), s)
        })
        .collect();
    let mut stats = InterfaceStats {
        exterior_facets: list.len(),
        ..InterfaceStats::default()
    };
    let n = per_facet.iter().map(|f| f.w.len()).sum();
    let mut x = Vec::with_capacity(n);
    let mut weights = Vec::with_capacity(n);
    let mut normals = Vec::with_capacity(n);
    let mut fluid_cells = Vec::with_capacity(n);
    let mut triplets = Vec::new();
    for (fp, &(_, nodes)) in per_facet.iter().zip(&list) {
        stats.exterior_length += fp.length;
        if !fp.wetted {
            continue;
        }
        stats.wetted_facets += 1;
        stats.wetted_length += fp.length;
        stats.outside_length += fp.outside;
        stats.pieces += fp.pieces;
        for (k, values) in fp.shape.chunks_exact(nodes.len()).enumerate() {
            for (&node, &v) in nodes.iter().zip(values) {
                triplets.push(Triplet::new(weights.len() + k, node, v));
            }
        }
        x.extend_from_slice(&fp.x);
        weights.extend_from_slice(&fp.w);
        normals.extend(std::iter::repeat_n(fp.normal, fp.w.len()));
        fluid_cells.extend_from_slice(&fp.cell);
    }
    let g = csr_from_triplets(weights.len(), points.len(), &mut triplets)
        .map_err(|e| TransferError::Solve(format!("building the interface operator: {e}")))?;
    let reference = if fluid.maps.iter().all(Option::is_some) {
        Some(reference_coordinates(fluid, &x, &fluid_cells)?)
    } else {
        None
    };
    stats.points = weights.len();
    stats.seconds = started.elapsed().as_secs_f64();
    Ok(InterfaceQuadrature {
        points: x,
        weights,
        normals,
        fluid_cells,
        reference,
        g,
        stats,
    })
}

/// Whether one exterior facet is wetted and, if so, its points.
fn facet(
    fluid: &CellSet,
    tree: &BoxTree,
    kind: CellKind,
    nodes: &[usize],
    points: &[[f64; 3]],
    (gx, gw): (&[f64], &[f64]),
    s: &mut Scratch,
) -> FacetPoints {
    let (a, b) = (points[nodes[0]], points[nodes[1]]);
    let (a, b) = ([a[0], a[1]], [b[0], b[1]]);
    let (tx, ty) = (b[0] - a[0], b[1] - a[1]);
    let length = (tx * tx + ty * ty).sqrt();
    let mut out = FacetPoints {
        length,
        ..FacetPoints::default()
    };
    if !(length > 0.0) {
        return out;
    }
    // Counter-clockwise around its cell: the outside is on the right.
    let normal = [ty / length, -tx / length];
    out.normal = normal;
    let at = |t: f64| [a[0] + t * tx, a[1] + t * ty];
    let off = |p: Point2, d: f64| [p[0] + d * normal[0], p[1] + d * normal[1]];
    let magnitude = a.iter().chain(&b).fold(0.0f64, |m, v| m.max(v.abs()));
    let tol = clip_tolerance(length, magnitude);
    let probe = off(at(0.5), WET_PROBE * length);
    let probe_box = Aabb::from_points(&[[probe[0], probe[1], 0.0]]).inflate(tol);
    s.candidates.clear();
    tree.query(&probe_box, &fluid.boxes, &mut s.candidates);
    out.wetted = s
        .candidates
        .iter()
        .any(|&f| convex_depth(probe, fluid.polygon(f)) >= -tol);
    if !out.wetted {
        return out;
    }
    // Partition the facet at every crossing of a fluid cell boundary.
    let seg_box = Aabb::from_points(&[[a[0], a[1], 0.0], [b[0], b[1], 0.0]]).inflate(tol);
    s.candidates.clear();
    tree.query(&seg_box, &fluid.boxes, &mut s.candidates);
    s.hits.clear();
    s.crossings.clear();
    s.crossings.extend([0.0, 1.0]);
    for &f in &s.candidates {
        if let Some((t0, t1)) = clip_segment(a, b, fluid.polygon(f)) {
            s.hits.push((f, t0, t1));
            s.crossings.extend([t0, t1]);
        }
    }
    s.crossings.sort_unstable_by(f64::total_cmp);
    // Crossings closer than the clip's tolerance are one: the pieces
    // between them are round-off (where the facet passes through a fluid
    // vertex, its four cells cross it within ~1e-13 m of each other).
    let same = tol / length;
    s.crossings.dedup_by(|later, kept| *later - *kept <= same);
    if let Some(last) = s.crossings.last_mut() {
        *last = 1.0; // 1 may have merged into a crossing just below it
    }
    s.runs.clear();
    for k in 0..s.crossings.len() - 1 {
        let (t0, t1) = (s.crossings[k], s.crossings[k + 1]);
        let covering = s
            .hits
            .iter()
            .filter(|h| h.1 <= t0 + same && h.2 >= t1 - same);
        // Several cells only where the facet runs along their common edge:
        // the piece is the water side's.
        let side = off(at(0.5 * (t0 + t1)), SIDE_PROBE * length);
        let owner = covering
            .map(|h| (h.0, convex_depth(side, fluid.polygon(h.0))))
            .max_by(|x, y| x.1.total_cmp(&y.1))
            .map(|(f, _)| f);
        match s.runs.last_mut() {
            Some(run) if run.0 == owner => run.2 = t1,
            _ => s.runs.push((owner, t0, t1)),
        }
    }
    let nn = nodes.len();
    let mut values = [0.0; 3];
    let mut grad = [[0.0; 3]; 3];
    for &(owner, t0, t1) in &s.runs {
        let Some(f) = owner else {
            out.outside += (t1 - t0) * length;
            continue;
        };
        out.pieces += 1;
        let piece = (t1 - t0) * length;
        for (&xi, &wi) in gx.iter().zip(gw) {
            let t = t0 + 0.5 * (xi + 1.0) * (t1 - t0);
            out.x.push(at(t));
            out.w.push(0.5 * wi * piece);
            out.cell.push(f);
            shape(
                kind,
                [2.0 * t - 1.0, 0.0, 0.0],
                &mut values[..nn],
                &mut grad[..nn],
            );
            out.shape.extend_from_slice(&values[..nn]);
        }
    }
    out
}

/// Reference coordinates of each point in its fluid cell.
fn reference_coordinates(
    fluid: &CellSet,
    points: &[Point2],
    cells: &[usize],
) -> Result<Vec<Point2>, TransferError> {
    points
        .par_iter()
        .zip(cells)
        .map(|(p, &f)| {
            let map = fluid.maps[f]
                .as_ref()
                .expect("checked: every cell has a map");
            map.apply([p[0], p[1], 0.0])
                .map(|xi| [xi[0], xi[1]])
                .ok_or_else(|| TransferError::Cell {
                    participant: fluid.label.clone(),
                    cell: f,
                    reason: "the inverse reference map did not converge at an interface point"
                        .into(),
                })
        })
        .collect()
}
