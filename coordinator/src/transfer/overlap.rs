//! The overlap Ω_f ∩ Ω_s per fluid cell as a quadrature in the solid's
//! current configuration (2D), for a cut-cell fluid that integrates over
//! the water part of each cell as (whole cell) − (overlap).
//!
//! The pieces are those of B: each solid cell clipped against each fluid
//! cell it meets (the transfer's [`Clipper`]), the convex intersection
//! split into a fan of triangles, and on every triangle the collapsed
//! Gauss-Legendre (Duffy) rule of total degree [`OVERLAP_DEGREE`] (5 x 5
//! points). Within a fluid cell the union of its pieces is the cell ∩ Ω_s
//! (solid cells do not overlap), so the rule is exact on the overlap for
//! polynomials of total degree 8 in x, y: on parallelogram fluid cells the
//! product of two Q2 functions (the mass term) is; higher products (a
//! Q2 velocity in the advection term) carry a quadrature error.
//!
//! Stored per fluid cell of the transfer's fluid domain (CSR-like offsets:
//! the points of cell f are `offsets[f]..offsets[f + 1]`): positions (m),
//! weights (m² per unit depth), the covered area (sum of the weights), the
//! cell's own area (of its straight-sided polygon), and whether the solid
//! covers the cell entirely, so that a consumer skips those cells instead
//! of subtracting two nearly equal integrals. Covered means: covered area
//! equal to the cell's within [`FULL_COVER`] relative, or within a strip
//! of the clipping tolerance's width along the cell's boundary if that is
//! more. The clip keeps points within its tolerance (1e-12 of the largest
//! coordinate) outside an edge as inside, so where solid and fluid lines
//! nearly coincide neighbouring cells both count such a strip: on
//! benchmark 4's medium Gmsh grids, fluid lines 2.3e-12 m off the rocks'
//! centre lines at x = 3.5 m give cells of 0.05 m x 1.4 mm wholly inside
//! a rock a covered area 4.5e-11 above their own, which a 1e-12 test
//! alone would leave as cut cells with a negative water part.

use std::time::Instant;

use rayon::prelude::*;
use tfsi_mesh::geometry::{clip_tolerance, BoxTree, Point2, SimplexRule};

use super::assemble::Clipper;
use super::cells::CellSet;

/// Total degree of the rule on each triangle piece.
pub const OVERLAP_DEGREE: usize = 8;

/// A fluid cell is fully covered when its covered area is its own within
/// this relative difference, or within the clipping's resolution if that
/// is coarser (module docs).
pub const FULL_COVER: f64 = 1e-12;

/// Counts and timing of the overlap quadrature.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct OverlapStats {
    /// Fluid cells the solid overlaps, and those it covers entirely.
    pub overlapped_cells: usize,
    pub covered_cells: usize,
    /// Solid-fluid cell pairs with an intersection, and its triangles.
    pub intersecting_pairs: usize,
    pub pieces: usize,
    pub points: usize,
    /// Wall time of the build (s).
    pub seconds: f64,
}

/// The quadrature of the overlap per fluid cell for one solid
/// configuration (module docs).
#[derive(Debug, Clone)]
pub struct OverlapQuadrature {
    offsets: Vec<usize>,
    points: Vec<Point2>,
    weights: Vec<f64>,
    covered_area: Vec<f64>,
    cell_area: Vec<f64>,
    fully_covered: Vec<bool>,
    stats: OverlapStats,
}

impl OverlapQuadrature {
    /// Number of fluid cells (of the transfer's fluid domain, overlapped or not).
    pub fn n_cells(&self) -> usize {
        self.cell_area.len()
    }

    /// Points and weights of fluid cell `f` (empty if the solid misses it).
    pub fn cell(&self, f: usize) -> (&[Point2], &[f64]) {
        let r = self.offsets[f]..self.offsets[f + 1];
        (&self.points[r.clone()], &self.weights[r])
    }

    /// The fluid cells the solid overlaps, in increasing order.
    pub fn overlapped_cells(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.n_cells()).filter(|&f| self.offsets[f + 1] > self.offsets[f])
    }

    /// `offsets[f]..offsets[f + 1]` indexes the points of fluid cell f
    /// (`n_cells + 1` entries).
    pub fn offsets(&self) -> &[usize] {
        &self.offsets
    }

    /// All positions (m), grouped by fluid cell.
    pub fn points(&self) -> &[Point2] {
        &self.points
    }

    /// All weights (m² per unit depth), grouped by fluid cell.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Area of each fluid cell the solid covers: the sum of its weights (m²).
    pub fn covered_area(&self) -> &[f64] {
        &self.covered_area
    }

    /// Area of each fluid cell's straight-sided polygon (m²): the water
    /// part of cell f has `cell_area[f] - covered_area[f]`.
    pub fn cell_area(&self) -> &[f64] {
        &self.cell_area
    }

    /// Cells the solid covers entirely (within [`FULL_COVER`]).
    pub fn fully_covered(&self) -> &[bool] {
        &self.fully_covered
    }

    pub fn stats(&self) -> OverlapStats {
        self.stats
    }
}

/// Per-thread share: the points of a run of solid cells, each tagged with
/// its fluid cell.
#[derive(Default)]
struct Acc {
    cell: Vec<u32>,
    points: Vec<Point2>,
    weights: Vec<f64>,
    pairs: usize,
    pieces: usize,
    clip: Clipper,
}

/// Build the overlap quadrature of the solid cells `solid` (current
/// configuration) on the fluid cells `fluid`.
pub(crate) fn build(fluid: &CellSet, tree: &BoxTree, solid: &CellSet) -> OverlapQuadrature {
    let started = Instant::now();
    let rule = SimplexRule::triangle(OVERLAP_DEGREE);
    let accs: Vec<Acc> = (0..solid.n_cells())
        .into_par_iter()
        .with_min_len(32)
        .fold(Acc::default, |mut acc, s| {
            let Acc {
                cell,
                points,
                weights,
                pairs,
                pieces,
                clip,
            } = &mut acc;
            let visited = clip.for_each_intersection(fluid, tree, solid, s, |f, piece| {
                *pairs += 1;
                *pieces += piece.integrate(&rule, |x, w| {
                    cell.push(f as u32);
                    points.push([x[0], x[1]]);
                    weights.push(w);
                });
                Ok::<(), std::convert::Infallible>(())
            });
            let Ok(_) = visited;
            acc
        })
        .collect();
    // Group by fluid cell, keeping the order of the solid cells within one
    // (a counting sort), so the sums are reproducible.
    let n = fluid.n_cells();
    let mut offsets = vec![0usize; n + 1];
    for a in &accs {
        for &f in &a.cell {
            offsets[f as usize + 1] += 1;
        }
    }
    for f in 0..n {
        offsets[f + 1] += offsets[f];
    }
    let total = offsets[n];
    let mut next = offsets.clone();
    let mut points = vec![[0.0; 2]; total];
    let mut weights = vec![0.0; total];
    let mut stats = OverlapStats::default();
    for a in &accs {
        stats.intersecting_pairs += a.pairs;
        stats.pieces += a.pieces;
        for ((&f, p), w) in a.cell.iter().zip(&a.points).zip(&a.weights) {
            let k = &mut next[f as usize];
            points[*k] = *p;
            weights[*k] = *w;
            *k += 1;
        }
    }
    let covered_area: Vec<f64> = (0..n)
        .map(|f| weights[offsets[f]..offsets[f + 1]].iter().sum())
        .collect();
    let cell_area = fluid.measure.clone();
    let fully_covered: Vec<bool> = (0..n)
        .map(|f| {
            let (b, a) = (&fluid.boxes[f], cell_area[f]);
            let strip = clip_tolerance(b.extent(), b.magnitude()) * perimeter(fluid.polygon(f));
            offsets[f + 1] > offsets[f]
                && (covered_area[f] - a).abs() <= (FULL_COVER * a).max(strip)
        })
        .collect();
    stats.overlapped_cells = (0..n).filter(|&f| offsets[f + 1] > offsets[f]).count();
    stats.covered_cells = fully_covered.iter().filter(|&&c| c).count();
    stats.points = total;
    stats.seconds = started.elapsed().as_secs_f64();
    OverlapQuadrature {
        offsets,
        points,
        weights,
        covered_area,
        cell_area,
        fully_covered,
        stats,
    }
}

fn perimeter(p: &[Point2]) -> f64 {
    (0..p.len())
        .map(|k| {
            let (a, b) = (p[k], p[(k + 1) % p.len()]);
            (b[0] - a[0]).hypot(b[1] - a[1])
        })
        .sum()
}
