//! The intersection kernel: for every solid cell, the fluid cells its box
//! meets, their exact intersection ([`Clipper`], shared with the overlap
//! quadrature), and quadrature of w_i v_j on the pieces.

use std::time::Instant;

use faer::sparse::Triplet;
use rayon::prelude::*;
use tfsi_mesh::geometry::polyhedron::Faces;
use tfsi_mesh::geometry::{clip_convex_polygon, clip_tolerance, BoxTree, Point2, SimplexRule};
use tfsi_mesh::sparse::Csr;

use super::cells::CellSet;
use super::{AssemblyStats, TransferError};

/// B (fluid dofs x solid dofs) and, on request, the overlap mass matrix
/// M_ik = integral over the overlap of w_i w_k (fluid x fluid).
pub(crate) struct Assembled {
    pub b: Csr,
    pub overlap_mass: Option<Csr>,
    pub stats: AssemblyStats,
}

/// Pieces smaller than this fraction of the smaller cell are round-off
/// from touching cells (shared edges/faces); they carry no area worth the
/// quadrature and would only add structurally-zero entries.
const SLIVER: f64 = 1e-14;

/// The exact intersection of one solid cell with one fluid cell: a convex
/// polygon (2D) or the faces of a convex polyhedron (3D).
pub(crate) enum Intersection<'a> {
    Polygon(&'a [Point2]),
    Polyhedron(&'a Faces),
}

impl Intersection<'_> {
    /// Call `f(x, weight)` at the points of `rule` mapped onto each triangle
    /// (a fan from the polygon's first vertex) or tetrahedron of the
    /// intersection; returns the number of simplices.
    pub fn integrate(&self, rule: &SimplexRule, mut f: impl FnMut([f64; 3], f64)) -> usize {
        match self {
            Intersection::Polygon(poly) => {
                let p0 = [poly[0][0], poly[0][1], 0.0];
                for i in 1..poly.len() - 1 {
                    let t = [
                        p0,
                        [poly[i][0], poly[i][1], 0.0],
                        [poly[i + 1][0], poly[i + 1][1], 0.0],
                    ];
                    rule.on_triangle(t, &mut f);
                }
                poly.len() - 2
            }
            Intersection::Polyhedron(faces) => {
                let mut pieces = 0;
                faces.for_each_tetrahedron(|t| {
                    rule.on_tetrahedron(t, &mut f);
                    pieces += 1;
                });
                pieces
            }
        }
    }
}

/// Storage for clipping one solid cell against the fluid cells its box
/// meets, reused from cell to cell.
#[derive(Default)]
pub(crate) struct Clipper {
    candidates: Vec<usize>,
    poly: Vec<Point2>,
    poly_tmp: Vec<Point2>,
    faces: Faces,
    faces_tmp: Faces,
    cap: Vec<[f64; 3]>,
}

impl Clipper {
    /// Call `visit(f, intersection)` for every fluid cell `f` whose
    /// intersection with solid cell `s` is more than a sliver (in the
    /// order the box tree returns the candidates). Returns the number of
    /// candidate pairs, or the first error of `visit`.
    pub fn for_each_intersection<E>(
        &mut self,
        fluid: &CellSet,
        tree: &BoxTree,
        solid: &CellSet,
        s: usize,
        mut visit: impl FnMut(usize, &Intersection<'_>) -> Result<(), E>,
    ) -> Result<usize, E> {
        let Clipper {
            candidates,
            poly,
            poly_tmp,
            faces,
            faces_tmp,
            cap,
        } = self;
        candidates.clear();
        tree.query(&solid.boxes[s], &fluid.boxes, candidates);
        for &f in candidates.iter() {
            let small = SLIVER * fluid.measure[f].min(solid.measure[s]);
            if fluid.dim == 2 {
                let area = clip_convex_polygon(solid.polygon(s), fluid.polygon(f), poly, poly_tmp);
                if area.is_nan() || area <= small {
                    continue;
                }
                visit(f, &Intersection::Polygon(poly))?;
            } else {
                let (sb, fb) = (&solid.boxes[s], &fluid.boxes[f]);
                let tol = clip_tolerance(
                    sb.extent().max(fb.extent()),
                    sb.magnitude().max(fb.magnitude()),
                );
                solid
                    .faces(s)
                    .clip_by_planes(fluid.planes(f), tol, faces, faces_tmp, cap);
                if faces.is_empty() || faces.volume().is_nan() || faces.volume() <= small {
                    continue;
                }
                visit(f, &Intersection::Polyhedron(faces))?;
            }
        }
        Ok(candidates.len())
    }
}

struct Scratch {
    clip: Clipper,
    wf: Vec<f64>,
    ws: Vec<f64>,
    grad: Vec<[f64; 3]>,
    local: Vec<f64>,
    mass: Vec<f64>,
    rows: Vec<usize>,
    vals: Vec<f64>,
}

struct Acc {
    b: Vec<Triplet<usize, usize, f64>>,
    m: Vec<Triplet<usize, usize, f64>>,
    stats: AssemblyStats,
    error: Option<TransferError>,
    s: Scratch,
}

fn rules(dim: usize, max_degree: usize) -> Vec<SimplexRule> {
    (0..=max_degree)
        .map(|d| {
            if dim == 2 {
                SimplexRule::triangle(d)
            } else {
                SimplexRule::tetrahedron(d)
            }
        })
        .collect()
}

pub(crate) fn assemble(
    fluid: &CellSet,
    tree: &BoxTree,
    solid: &CellSet,
    with_mass: bool,
) -> Result<Assembled, TransferError> {
    let start = Instant::now();
    let dim = fluid.dim;
    let max_deg = fluid.degree.iter().max().copied().unwrap_or(0)
        + solid.degree.iter().max().copied().unwrap_or(0);
    let rules = rules(dim, max_deg);
    let (mf, ms) = (fluid.max_dofs(), solid.max_dofs());
    let new_acc = || Acc {
        b: Vec::new(),
        m: Vec::new(),
        stats: AssemblyStats::default(),
        error: None,
        s: Scratch {
            clip: Clipper::default(),
            wf: vec![0.0; mf],
            ws: vec![0.0; ms],
            grad: vec![[0.0; 3]; mf.max(ms)],
            local: vec![0.0; mf * ms],
            mass: vec![0.0; mf * mf],
            rows: Vec::new(),
            vals: Vec::new(),
        },
    };
    let accs: Vec<Acc> = (0..solid.n_cells())
        .into_par_iter()
        .with_min_len(32)
        .fold(new_acc, |mut acc, s| {
            if acc.error.is_none() {
                if let Err(e) = solid_cell(fluid, tree, solid, s, &rules, with_mass, &mut acc) {
                    acc.error = Some(e);
                }
            }
            acc
        })
        .collect();
    let mut stats = AssemblyStats::default();
    let (mut nb, mut nm) = (0, 0);
    for a in &accs {
        nb += a.b.len();
        nm += a.m.len();
    }
    let mut bt = Vec::with_capacity(nb);
    let mut mt = Vec::with_capacity(nm);
    for a in accs {
        if let Some(e) = a.error {
            return Err(e);
        }
        stats.add(&a.stats);
        bt.extend(a.b);
        mt.extend(a.m);
    }
    let to_csr = |r, c, t: &mut [Triplet<usize, usize, f64>]| {
        tfsi_mesh::sparse::csr_from_triplets(r, c, t)
            .map_err(|e| TransferError::Solve(format!("building the sparse operator: {e}")))
    };
    // B and the overlap mass are independent: side by side.
    let (b, overlap_mass) = rayon::join(
        || to_csr(fluid.n_dofs, solid.n_dofs, &mut bt),
        || with_mass.then(|| to_csr(fluid.n_dofs, fluid.n_dofs, &mut mt)),
    );
    drop((bt, mt));
    let b = b?;
    let overlap_mass = overlap_mass.transpose()?;
    stats.seconds = start.elapsed().as_secs_f64();
    Ok(Assembled {
        b,
        overlap_mass,
        stats,
    })
}

fn solid_cell(
    fluid: &CellSet,
    tree: &BoxTree,
    solid: &CellSet,
    s: usize,
    rules: &[SimplexRule],
    with_mass: bool,
    acc: &mut Acc,
) -> Result<(), TransferError> {
    let Scratch {
        clip,
        wf,
        ws,
        grad,
        local,
        mass,
        rows,
        vals,
    } = &mut acc.s;
    let stats = &mut acc.stats;
    let overlap_mass = &mut acc.m;
    let sd = solid.dofs(s);
    let ns = sd.len();
    rows.clear();
    vals.clear();
    let candidates = clip.for_each_intersection(fluid, tree, solid, s, |f, piece| {
        let fd = fluid.dofs(f);
        let nf = fd.len();
        let rule = &rules[fluid.degree[f] + solid.degree[s]];
        local[..nf * ns].iter_mut().for_each(|v| *v = 0.0);
        if with_mass {
            mass[..nf * nf].iter_mut().for_each(|v| *v = 0.0);
        }
        let mut failed: Option<(bool, usize)> = None;
        let mut points = 0usize;
        let pieces = piece.integrate(rule, |x, w| {
            if !fluid.eval(f, x, wf, grad) {
                failed = Some((true, f));
                return;
            }
            if !solid.eval(s, x, ws, grad) {
                failed = Some((false, s));
                return;
            }
            points += 1;
            for a in 0..nf {
                let wa = w * wf[a];
                let row = &mut local[a * ns..(a + 1) * ns];
                for b in 0..ns {
                    row[b] += wa * ws[b];
                }
                if with_mass {
                    for c in 0..nf {
                        mass[a * nf + c] += wa * wf[c];
                    }
                }
            }
        });
        if let Some((is_fluid, cell)) = failed {
            let set = if is_fluid { fluid } else { solid };
            return Err(TransferError::Cell {
                participant: set.label.clone(),
                cell,
                reason: "the inverse reference map did not converge at an intersection point"
                    .into(),
            });
        }
        stats.intersecting_pairs += 1;
        stats.pieces += pieces;
        stats.quadrature_points += points;
        // Merge rows of the same fluid dof met through neighbouring cells.
        for a in 0..nf {
            let pos = match rows.iter().position(|&r| r == fd[a]) {
                Some(p) => p,
                None => {
                    rows.push(fd[a]);
                    vals.extend(std::iter::repeat_n(0.0, ns));
                    rows.len() - 1
                }
            };
            for b in 0..ns {
                vals[pos * ns + b] += local[a * ns + b];
            }
        }
        if with_mass {
            for a in 0..nf {
                for c in 0..nf {
                    let v = mass[a * nf + c];
                    if v != 0.0 {
                        overlap_mass.push(Triplet::new(fd[a], fd[c], v));
                    }
                }
            }
        }
        Ok(())
    })?;
    stats.candidate_pairs += candidates;
    for (p, &r) in rows.iter().enumerate() {
        for b in 0..ns {
            let v = vals[p * ns + b];
            if v != 0.0 {
                acc.b.push(Triplet::new(r, sd[b], v));
            }
        }
    }
    Ok(())
}

/// Integrals of each fluid basis function and of its square over the whole
/// fluid domain, on the same polygons/polyhedra and with the same rules as
/// the overlap (so a fully covered dof gets chi = 1 to round-off).
pub(crate) fn basis_integrals(set: &CellSet) -> Result<(Vec<f64>, Vec<f64>), TransferError> {
    let max_deg = set.degree.iter().max().copied().unwrap_or(0);
    let rules = rules(set.dim, max_deg);
    let m = set.max_dofs();
    type Local = (Vec<f64>, Vec<f64>);
    let per_cell: Vec<Result<Local, TransferError>> = (0..set.n_cells())
        .into_par_iter()
        .map_init(
            || (vec![0.0; m], vec![[0.0; 3]; m]),
            |(w, grad), c| {
                let n = set.dofs(c).len();
                if n == 1 && matches!(set.basis[c], super::cells::Basis::Constant) {
                    return Ok((vec![set.measure[c]], vec![set.measure[c]]));
                }
                let rule = &rules[set.degree[c]];
                let mut out = vec![0.0; n];
                let mut sq = vec![0.0; n];
                let mut ok = true;
                let mut integrate = |x: [f64; 3], wt: f64| {
                    if !set.eval(c, x, w, grad) {
                        ok = false;
                        return;
                    }
                    for a in 0..n {
                        out[a] += wt * w[a];
                        sq[a] += wt * w[a] * w[a];
                    }
                };
                let whole = if set.dim == 2 {
                    Intersection::Polygon(set.polygon(c))
                } else {
                    Intersection::Polyhedron(set.faces(c))
                };
                whole.integrate(rule, &mut integrate);
                if ok {
                    Ok((out, sq))
                } else {
                    Err(TransferError::Cell {
                        participant: set.label.clone(),
                        cell: c,
                        reason: "the inverse reference map did not converge inside the cell".into(),
                    })
                }
            },
        )
        .collect();
    let mut total = vec![0.0; set.n_dofs];
    let mut square = vec![0.0; set.n_dofs];
    for (c, r) in per_cell.into_iter().enumerate() {
        let (vals, sq) = r?;
        for ((&d, v), q) in set.dofs(c).iter().zip(vals).zip(sq) {
            total[d] += v;
            square[d] += q;
        }
    }
    Ok((total, square))
}
