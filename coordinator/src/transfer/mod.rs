//! The L2 (mortar) transfer between the solid and the fluid (DESIGN §5).
//!
//! The coupling operator is `B_ij = ∫_{Ω_f ∩ Ω_s} w_i v_j`, with `w_i` the
//! fluid basis (cell constants or nodal Lagrange on the fluid mesh) and
//! `v_j` the solid's nodal Lagrange basis on its current configuration
//! `x = X + d`. It is assembled from exact intersections (convex clipping),
//! with candidate pairs from a box tree over the fixed fluid cells, in
//! parallel over solid cells, and stored as CSR.
//!
//! What the fluid receives is nodal and lumped, the same for both backends:
//!
//! - `weight_i = Σ_j B_ij = ∫_overlap w_i` (m² in 2D, m³ in 3D);
//! - `chi_i = weight_i / ∫_{Ω_f} w_i`, the covered fraction of dof i;
//! - targets `ũ = forward(u_s)`; the fluid adds `ρ weight_i / ε (u_i − ũ_i)`.
//!
//! Forces go back conservatively: `F = Bᵀ f` for densities per fluid dof,
//! so `Σ_j F_j = Σ_i weight_i f_i` to round-off (never `Pᵀ`).
//!
//! Choices and limits:
//!
//! - cells are straight-sided: polygons/polyhedra from the vertices, the
//!   inverse map of the vertices (curved P2 edges are replaced by chords;
//!   hexahedron faces are taken planar, exact for affine hexahedra);
//! - quadrature of degree `p_f + p_s` in total degree (tensor cells count
//!   `dim · p`), plus two per cell whose map is not affine (bilinear quads,
//!   trilinear hexes that are not parallelepipeds: their basis functions
//!   are rational in x, so weights carry a quadrature error, below 1e-4
//!   relative for 20 % distorted quads; B^T stays exactly conservative and
//!   the consistent projection stays exact for linear fields);
//! - a P2 (Tri6) nodal fluid space is rejected: its vertex functions
//!   integrate to zero over a triangle, so lumped weights vanish even for
//!   fully covered dofs and the penalty would switch off there;
//! - Q2 (Quad9) weights are positive for fully covered dofs but can be
//!   negative at partly covered dofs (Q2 corner functions change sign);
//!   [`AssemblyStats::negative_weights`] counts them, `chi` is clamped to
//!   [0, 1], and targets there fall back to zero weight handling (see
//!   [`Transfer::forward`]).
//!
//! For a cut-cell fluid (2D; the fluid integrates its energy equation over
//! the water part of each cell and exchanges heat through the solid's
//! wetted boundary Γ), the transfer also gives two quadratures in the
//! configuration of the current operator, built on first request and
//! dropped when the operator is rebuilt:
//!
//! - [`Transfer::interface`]: points on Γ (exterior solid facets in contact
//!   with the fluid) with weights (m), outward normals, fluid cells and
//!   the solid's shape values `G`; [`Transfer::interface_forward`] gives
//!   `G t_s`, [`Transfer::interface_backward`] the conservative loads
//!   `Gᵀ (w ∘ flux)` ([`interface`] module);
//! - [`Transfer::overlap`]: points and weights (m²) covering each fluid
//!   cell ∩ Ω_s, exact to degree 8, with covered areas and the fully
//!   covered cells flagged ([`overlap`] module).

mod assemble;
mod cells;
pub mod heat_load;
pub mod interface;
pub mod overlap;

use std::fmt;
use std::sync::OnceLock;

use rayon::prelude::*;
use tfsi_mesh::geometry::{BoxTree, ConvexPolyhedron, Point2};
use tfsi_mesh::sparse::{csr_mul, csr_mul_transpose, ConstrainedSystem, Csr, DofPartition};
use tfsi_mesh::{CellBlock, CellKind, Mesh, MeshError};

use cells::CellSet;
pub use heat_load::HeatDistribution;
pub use interface::{InterfaceQuadrature, InterfaceStats};
pub use overlap::{OverlapQuadrature, OverlapStats};

/// The fluid's function space.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FluidSpace {
    /// One dof per cell (finite volumes, OpenFOAM).
    CellConstant,
    /// Nodal Lagrange on the fluid mesh's nodes (P1/Q1, Q2 on Quad9).
    Nodal,
}

/// How targets `ũ` are computed from the solid field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ForwardMode {
    /// `ũ_i = (B u_s)_i / weight_i`: exact for constants, positive weights,
    /// the exact covered-part average for cell-constant spaces.
    #[default]
    Lumped,
    /// The L2 projection onto the fluid functions active on the overlap:
    /// solve `M_ov ũ = B u_s` restricted to the dofs i with
    /// `∫_ov w_i² > consistent_min_coverage ∫_Ωf w_i²` (the others keep the
    /// lumped value). Exact for fields in the fluid space (linear fields on
    /// P1/Q1/Q2) on every dof when no overlapping dof is left out, and in
    /// fully covered regions otherwise.
    Consistent,
}

/// Settings of the transfer.
#[derive(Debug, Clone, PartialEq)]
pub struct TransferOptions {
    pub fluid_space: FluidSpace,
    pub forward: ForwardMode,
    /// Rebuild when some solid node moved more than this (m) since the last build.
    pub geometry_tolerance: f64,
    /// Consistent mode: dofs whose function is covered less than this
    /// fraction (in `∫ w_i²`) keep the lumped target, since projections onto
    /// barely covered functions are ill-conditioned. 0 keeps every dof that
    /// meets the overlap.
    pub consistent_min_coverage: f64,
    /// Fluid dofs whose solid fraction chi is below this get no penalty
    /// ([`Transfer::penalty_weight`] is zero there). 0 penalises every dof the
    /// solid touches (`[coupling] min_solid_fraction`).
    pub min_solid_fraction: f64,
    /// Participant names used in errors.
    pub fluid_label: String,
    pub solid_label: String,
}

impl Default for TransferOptions {
    fn default() -> Self {
        TransferOptions {
            fluid_space: FluidSpace::Nodal,
            forward: ForwardMode::Lumped,
            geometry_tolerance: 1e-9,
            consistent_min_coverage: 1e-6,
            min_solid_fraction: 0.0,
            fluid_label: "fluid".into(),
            solid_label: "solid".into(),
        }
    }
}

/// The fluid's cells.
#[derive(Debug, Clone, Copy)]
pub enum FluidDomain<'a> {
    /// A mesh: its nodes (nodal space) or its cells (cell-constant space).
    Mesh(&'a Mesh),
    /// Convex polygons, one cell-constant dof each (2D OpenFOAM cells).
    Polygons(&'a [Vec<Point2>]),
    /// Convex polyhedra, one cell-constant dof each (3D OpenFOAM cells).
    Polyhedra(&'a [ConvexPolyhedron]),
}

/// Counts and timing of the last assembly.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AssemblyStats {
    /// Pairs whose bounding boxes overlap.
    pub candidate_pairs: usize,
    /// Pairs with an intersection of positive measure.
    pub intersecting_pairs: usize,
    /// Triangles or tetrahedra integrated.
    pub pieces: usize,
    pub quadrature_points: usize,
    /// Fluid dofs whose lumped weight came out negative (Q2 only).
    pub negative_weights: usize,
    /// Wall time of the assembly (s).
    pub seconds: f64,
    /// Wall time of the interface and overlap quadratures of the current
    /// configuration (s), 0 until they are first requested.
    pub interface_seconds: f64,
    pub overlap_seconds: f64,
}

impl AssemblyStats {
    fn add(&mut self, o: &AssemblyStats) {
        self.candidate_pairs += o.candidate_pairs;
        self.intersecting_pairs += o.intersecting_pairs;
        self.pieces += o.pieces;
        self.quadrature_points += o.quadrature_points;
        self.negative_weights += o.negative_weights;
    }
}

#[derive(Debug, thiserror::Error)]
pub enum TransferError {
    #[error("{participant} mesh: {source}")]
    Mesh {
        participant: String,
        #[source]
        source: MeshError,
    },
    #[error("{participant} cell {cell}: {reason}")]
    Cell {
        participant: String,
        cell: usize,
        reason: String,
    },
    #[error("the fluid domain is {fluid}D but the solid mesh is {solid}D")]
    Dimension { fluid: usize, solid: usize },
    #[error("{participant}: a nodal fluid space on {kind} cells is not supported: {reason}")]
    UnsupportedSpace {
        participant: String,
        kind: &'static str,
        reason: &'static str,
    },
    #[error("{participant}: {what} is only available with a {needs} fluid space")]
    WrongSpace {
        participant: String,
        what: &'static str,
        needs: &'static str,
    },
    #[error("{what}: expected {expected} values ({per} per {entity} x {components} components), got {got}")]
    Length {
        what: &'static str,
        expected: usize,
        per: usize,
        entity: &'static str,
        components: usize,
        got: usize,
    },
    #[error("{participant}: the current mesh does not match the reference mesh: {reason}")]
    Topology { participant: String, reason: String },
    #[error("invalid transfer option: {0}")]
    Options(String),
    #[error("consistent transfer: {0}")]
    Solve(String),
    #[error("{what} is not available in 3D (2D solids only)")]
    Only2d { what: &'static str },
}

/// The assembled operator for one solid configuration.
struct Operator {
    b: Csr,
    weight: Vec<f64>,
    chi: Vec<f64>,
    penalty_weight: Vec<f64>,
    /// Consistent mode: the factorised overlap mass on well-covered dofs.
    consistent: Option<ConstrainedSystem>,
    /// Consistent mode: `∫_ov w_i² / ∫_Ωf w_i²` per fluid dof.
    coverage: Option<Vec<f64>>,
    stats: AssemblyStats,
    /// The solid's nodes in the configuration of this operator.
    solid_points: Vec<[f64; 3]>,
    /// The cut-cell quadratures of this configuration, built on request.
    interface: OnceLock<InterfaceQuadrature>,
    overlap: OnceLock<OverlapQuadrature>,
}

/// The solid-fluid transfer: fluid index built once, operator rebuilt when
/// the solid moves.
pub struct Transfer {
    options: TransferOptions,
    fluid: CellSet,
    fluid_tree: BoxTree,
    /// ∫_{Ω_f} w_i and ∫_{Ω_f} w_i².
    fluid_integral: Vec<f64>,
    fluid_square_integral: Vec<f64>,
    solid_reference: Mesh,
    /// The solid's exterior facets (topological, built on request).
    exterior_facets: OnceLock<Vec<CellBlock>>,
    /// Displacement (interleaved, `dim` per node) of the configuration of `op`.
    displacement: Vec<f64>,
    op: Operator,
}

impl fmt::Debug for Transfer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Transfer")
            .field("fluid_dofs", &self.fluid.n_dofs)
            .field("solid_nodes", &self.solid_reference.n_points())
            .field("options", &self.options)
            .field("stats", &self.op.stats)
            .finish()
    }
}

impl Transfer {
    /// Build the fluid index and the operator for the solid in its reference
    /// configuration `solid` (its nodes are the solid dofs).
    pub fn new(
        fluid: FluidDomain<'_>,
        solid: &Mesh,
        options: TransferOptions,
    ) -> Result<Transfer, TransferError> {
        if options.geometry_tolerance.is_nan() || options.geometry_tolerance < 0.0 {
            return Err(TransferError::Options(format!(
                "geometry_tolerance must be >= 0 m, got {}",
                options.geometry_tolerance
            )));
        }
        if !(0.0..1.0).contains(&options.consistent_min_coverage) {
            return Err(TransferError::Options(format!(
                "consistent_min_coverage must lie in [0, 1), got {}",
                options.consistent_min_coverage
            )));
        }
        if !(0.0..=1.0).contains(&options.min_solid_fraction) {
            return Err(TransferError::Options(format!(
                "min_solid_fraction must lie in [0, 1], got {}",
                options.min_solid_fraction
            )));
        }
        let started = std::time::Instant::now();
        let label = options.fluid_label.as_str();
        let fluid_set = match (fluid, options.fluid_space) {
            (FluidDomain::Mesh(m), FluidSpace::Nodal) => {
                if let Some(b) = m
                    .cells
                    .iter()
                    .find(|b| b.kind == CellKind::Tri6 && !b.is_empty())
                {
                    return Err(TransferError::UnsupportedSpace {
                        participant: label.into(),
                        kind: b.kind.name(),
                        reason: "P2 vertex functions integrate to zero over a triangle, so the \
                                 lumped penalty weight of a fully covered vertex dof is zero \
                                 (use Quad9, P1, or a cell-constant space)",
                    });
                }
                CellSet::from_mesh(m, true, label)?
            }
            (FluidDomain::Mesh(m), FluidSpace::CellConstant) => {
                CellSet::from_mesh(m, false, label)?
            }
            (FluidDomain::Polygons(p), FluidSpace::CellConstant) => {
                CellSet::from_polygons(p, label)?
            }
            (FluidDomain::Polyhedra(p), FluidSpace::CellConstant) => {
                CellSet::from_polyhedra(p, label)?
            }
            (_, FluidSpace::Nodal) => {
                return Err(TransferError::WrongSpace {
                    participant: label.into(),
                    what: "a fluid given as polygons or polyhedra",
                    needs: "cell-constant",
                })
            }
        };
        if fluid_set.dim != solid.dim {
            return Err(TransferError::Dimension {
                fluid: fluid_set.dim,
                solid: solid.dim,
            });
        }
        let fluid_seconds = started.elapsed().as_secs_f64();
        // The box tree (serial) beside the integrals and the solid's cells.
        let (fluid_tree, (integrals, solid_set)) = rayon::join(
            || BoxTree::new(&fluid_set.boxes),
            || {
                rayon::join(
                    || assemble::basis_integrals(&fluid_set),
                    || CellSet::from_mesh(solid, true, &options.solid_label),
                )
            },
        );
        let (fluid_integral, fluid_square_integral) = integrals?;
        let solid_set = solid_set?;
        let index_seconds = started.elapsed().as_secs_f64() - fluid_seconds;
        let op = build_operator(
            &fluid_set,
            &fluid_tree,
            &solid_set,
            solid.points.clone(),
            (&fluid_integral, &fluid_square_integral),
            &options,
        )?;
        let seconds = started.elapsed().as_secs_f64();
        tracing::debug!(
            "transfer built in {seconds:.3} s: fluid cells {fluid_seconds:.3} s, box tree + basis \
             integrals + solid cells {index_seconds:.3} s, operator {:.3} s (assembly {:.3} s)",
            seconds - fluid_seconds - index_seconds,
            op.stats.seconds
        );
        Ok(Transfer {
            displacement: vec![0.0; solid.n_points() * solid.dim],
            solid_reference: solid.clone(),
            exterior_facets: OnceLock::new(),
            fluid: fluid_set,
            fluid_tree,
            fluid_integral,
            fluid_square_integral,
            options,
            op,
        })
    }

    /// True if some solid node's displacement differs from the one of the
    /// current operator by more than `geometry_tolerance` (Euclidean), or
    /// if `displacement` has the wrong length (then [`update`](Self::update)
    /// reports the error).
    pub fn needs_rebuild(&self, displacement: &[f64]) -> bool {
        if displacement.len() != self.displacement.len() {
            return true;
        }
        let dim = self.solid_reference.dim;
        let tol2 = self.options.geometry_tolerance * self.options.geometry_tolerance;
        displacement
            .chunks_exact(dim)
            .zip(self.displacement.chunks_exact(dim))
            .any(|(a, b)| {
                let d2: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
                d2.is_nan() || d2 > tol2
            })
    }

    /// Rebuild the operator on `X + displacement` if [`needs_rebuild`](Self::needs_rebuild);
    /// returns whether it did.
    pub fn update(&mut self, displacement: &[f64]) -> Result<bool, TransferError> {
        let n = self.solid_reference.n_points();
        let dim = self.solid_reference.dim;
        if displacement.len() != n * dim {
            return Err(TransferError::Length {
                what: "solid displacement",
                expected: n * dim,
                per: dim,
                entity: "solid node",
                components: dim,
                got: displacement.len(),
            });
        }
        if !self.needs_rebuild(displacement) {
            return Ok(false);
        }
        let mut current = self.solid_reference.clone();
        for (p, d) in current
            .points
            .iter_mut()
            .zip(displacement.chunks_exact(dim))
        {
            for k in 0..dim {
                p[k] += d[k];
            }
        }
        self.rebuild(&current)?;
        // Keep the displacement as given (X + d - X differs by round-off).
        self.displacement.copy_from_slice(displacement);
        Ok(true)
    }

    /// Rebuild the operator on the solid's current configuration (same
    /// nodes and cells as the reference mesh, moved points). The fluid index
    /// is reused.
    pub fn rebuild(&mut self, solid_current: &Mesh) -> Result<(), TransferError> {
        let r = &self.solid_reference;
        let label = &self.options.solid_label;
        let mismatch = |reason: String| TransferError::Topology {
            participant: label.clone(),
            reason,
        };
        if solid_current.dim != r.dim || solid_current.n_points() != r.n_points() {
            return Err(mismatch(format!(
                "{}D with {} nodes, the reference is {}D with {} nodes",
                solid_current.dim,
                solid_current.n_points(),
                r.dim,
                r.n_points()
            )));
        }
        if solid_current.cells != r.cells {
            return Err(mismatch("the cells differ".into()));
        }
        let solid_set = CellSet::from_mesh(solid_current, true, label)?;
        self.op = build_operator(
            &self.fluid,
            &self.fluid_tree,
            &solid_set,
            solid_current.points.clone(),
            (&self.fluid_integral, &self.fluid_square_integral),
            &self.options,
        )?;
        let dim = r.dim;
        for (j, (p, q)) in solid_current.points.iter().zip(&r.points).enumerate() {
            for k in 0..dim {
                self.displacement[j * dim + k] = p[k] - q[k];
            }
        }
        Ok(())
    }

    /// Targets on the fluid dofs from solid nodal values (`components`
    /// interleaved per node, e.g. `[u0x, u0y, u1x, ...]`), by the configured
    /// [`ForwardMode`]. Dofs with no overlap get 0; with
    /// [`ForwardMode::Lumped`], so do dofs whose weight is not positive.
    pub fn forward(
        &self,
        solid_values: &[f64],
        components: usize,
    ) -> Result<Vec<f64>, TransferError> {
        self.forward_with(solid_values, components, self.options.forward)
    }

    /// [`forward`](Self::forward) with an explicit mode (a consistent
    /// request on an operator built without the overlap mass falls back to
    /// lumped, which is the same for cell-constant spaces).
    pub fn forward_with(
        &self,
        solid_values: &[f64],
        components: usize,
        mode: ForwardMode,
    ) -> Result<Vec<f64>, TransferError> {
        let ns = self.solid_reference.n_points();
        check_len(
            "solid field",
            solid_values.len(),
            ns,
            "solid node",
            components,
        )?;
        let nf = self.fluid.n_dofs;
        // The components are independent projections: in parallel.
        let project = |c: usize| {
            let us: Vec<f64> = (0..ns).map(|j| solid_values[j * components + c]).collect();
            let mut bu = vec![0.0; nf];
            csr_mul(&self.op.b, &us, &mut bu);
            let lumped = |i: usize| {
                let w = self.op.weight[i];
                if w > 0.0 {
                    bu[i] / w
                } else {
                    0.0
                }
            };
            match (&self.op.consistent, mode) {
                (Some(sys), ForwardMode::Consistent) => {
                    // Restricted projection: left-out dofs do not enter the
                    // system (g = 0), then take their lumped value.
                    let g = vec![0.0; sys.partition.fixed.len()];
                    let mut v = sys.solve(&bu, &g);
                    for &d in &sys.partition.fixed {
                        v[d] = lumped(d);
                    }
                    v
                }
                _ => (0..nf).map(lumped).collect(),
            }
        };
        let per_component: Vec<Vec<f64>> = (0..components).into_par_iter().map(project).collect();
        let mut out = vec![0.0; nf * components];
        for (c, values) in per_component.iter().enumerate() {
            for i in 0..nf {
                out[i * components + c] = values[i];
            }
        }
        Ok(out)
    }

    /// Conservative loads on the solid nodes: `F = Bᵀ f` per component,
    /// `f` being densities per unit overlap volume on the fluid dofs
    /// (interleaved like [`forward`](Self::forward)).
    pub fn backward(
        &self,
        fluid_density: &[f64],
        components: usize,
    ) -> Result<Vec<f64>, TransferError> {
        let nf = self.fluid.n_dofs;
        check_len(
            "fluid density",
            fluid_density.len(),
            nf,
            "fluid dof",
            components,
        )?;
        let ns = self.solid_reference.n_points();
        let mut out = vec![0.0; ns * components];
        let mut f = vec![0.0; nf];
        let mut fs = vec![0.0; ns];
        for c in 0..components {
            for i in 0..nf {
                f[i] = fluid_density[i * components + c];
            }
            csr_mul_transpose(&self.op.b, &f, &mut fs);
            for j in 0..ns {
                out[j * components + c] = fs[j];
            }
        }
        Ok(out)
    }

    /// `weight_i = ∫_overlap w_i` per fluid dof (m² in 2D, m³ in 3D).
    pub fn weight(&self) -> &[f64] {
        &self.op.weight
    }

    /// The weights the fluid's penalty uses: [`Transfer::weight`], zero at
    /// the dofs whose solid fraction is below `min_solid_fraction`.
    pub fn penalty_weight(&self) -> &[f64] {
        &self.op.penalty_weight
    }

    /// Covered fraction per fluid dof, `weight_i / ∫_{Ω_f} w_i`, clamped to
    /// [0, 1] (it leaves that range only by quadrature round-off on
    /// non-affine cells, or for Q2 at partly covered dofs).
    pub fn chi(&self) -> &[f64] {
        &self.op.chi
    }

    /// Consistent mode only: `∫_ov w_i² / ∫_Ωf w_i²` per fluid dof, the
    /// measure that decides which dofs enter the projection.
    pub fn coverage(&self) -> Option<&[f64]> {
        self.op.coverage.as_deref()
    }

    /// `∫_{Ω_f} w_i` per fluid dof.
    pub fn fluid_integral(&self) -> &[f64] {
        &self.fluid_integral
    }

    /// The coupling matrix B (fluid dofs x solid nodes).
    pub fn matrix(&self) -> &Csr {
        &self.op.b
    }

    /// The operator's counts and timing, with those of the cut-cell
    /// quadratures built so far for its configuration.
    pub fn stats(&self) -> AssemblyStats {
        AssemblyStats {
            interface_seconds: self.op.interface.get().map_or(0.0, |q| q.stats().seconds),
            overlap_seconds: self.op.overlap.get().map_or(0.0, |q| q.stats().seconds),
            ..self.op.stats
        }
    }

    /// The quadrature of the solid's wetted boundary Γ in the configuration
    /// of the current operator (2D), built on the first request after each
    /// rebuild ([`interface`] module).
    pub fn interface(&self) -> Result<&InterfaceQuadrature, TransferError> {
        if let Some(q) = self.op.interface.get() {
            return Ok(q);
        }
        self.require_2d("the interface quadrature")?;
        let facets = self
            .exterior_facets
            .get_or_init(|| self.solid_reference.exterior_facets());
        let q = interface::build(&self.fluid, &self.fluid_tree, facets, &self.op.solid_points)?;
        tracing::debug!(
            "interface quadrature: {} of {} exterior facets wetted, {} points, {:.3} s",
            q.stats().wetted_facets,
            q.stats().exterior_facets,
            q.len(),
            q.stats().seconds
        );
        Ok(self.op.interface.get_or_init(|| q))
    }

    /// Solid nodal values (one per node) at the interface points, `G t_s`.
    pub fn interface_forward(&self, solid_values: &[f64]) -> Result<Vec<f64>, TransferError> {
        self.interface()?.forward(solid_values)
    }

    /// Conservative nodal loads on the solid from a flux density per
    /// interface point, `Gᵀ (w ∘ flux)` (W/m² in, W/m per node in 2D).
    pub fn interface_backward(&self, flux: &[f64]) -> Result<Vec<f64>, TransferError> {
        self.interface()?.backward(flux)
    }

    /// The quadrature of the overlap per fluid cell in the configuration of
    /// the current operator (2D), built on the first request after each
    /// rebuild ([`overlap`] module).
    pub fn overlap(&self) -> Result<&OverlapQuadrature, TransferError> {
        if let Some(q) = self.op.overlap.get() {
            return Ok(q);
        }
        self.require_2d("the overlap quadrature")?;
        // Only the cells' polygons are needed: no basis, no inverse maps.
        let current = Mesh {
            points: self.op.solid_points.clone(),
            ..self.solid_reference.clone()
        };
        let solid = CellSet::from_mesh(&current, false, &self.options.solid_label)?;
        let q = overlap::build(&self.fluid, &self.fluid_tree, &solid);
        tracing::debug!(
            "overlap quadrature: {} fluid cells overlapped ({} covered), {} points, {:.3} s",
            q.stats().overlapped_cells,
            q.stats().covered_cells,
            q.stats().points,
            q.stats().seconds
        );
        Ok(self.op.overlap.get_or_init(|| q))
    }

    fn require_2d(&self, what: &'static str) -> Result<(), TransferError> {
        if self.solid_reference.dim == 2 {
            Ok(())
        } else {
            Err(TransferError::Only2d { what })
        }
    }

    pub fn n_fluid_dofs(&self) -> usize {
        self.fluid.n_dofs
    }

    pub fn n_solid_nodes(&self) -> usize {
        self.solid_reference.n_points()
    }

    /// The displacement the current operator was built for.
    pub fn cached_displacement(&self) -> &[f64] {
        &self.displacement
    }

    pub fn options(&self) -> &TransferOptions {
        &self.options
    }
}

fn check_len(
    what: &'static str,
    got: usize,
    n: usize,
    entity: &'static str,
    components: usize,
) -> Result<(), TransferError> {
    if components == 0 || got != n * components {
        return Err(TransferError::Length {
            what,
            expected: n * components,
            per: 1,
            entity,
            components,
            got,
        });
    }
    Ok(())
}

/// The penalty weights: the overlap weights, zeroed at the dofs whose
/// solid fraction is below `min_solid_fraction`. A dof the solid
/// barely touches is otherwise pinned to the solid's values (its rate
/// chi / eps is still far above 1 / dt), which thickens the solid by up to a
/// fluid cell; its penalty heat comes out of the solid's sliver under it.
/// The loads need no change: the densities at a zero weight are zero, so
/// `Bᵀ` never sees those rows.
fn penalty_weights(weight: &[f64], chi: &[f64], min_solid_fraction: f64) -> Vec<f64> {
    weight
        .iter()
        .zip(chi)
        .map(|(&w, &c)| if c < min_solid_fraction { 0.0 } else { w })
        .collect()
}

fn build_operator(
    fluid: &CellSet,
    tree: &BoxTree,
    solid: &CellSet,
    solid_points: Vec<[f64; 3]>,
    (fluid_integral, fluid_square_integral): (&[f64], &[f64]),
    options: &TransferOptions,
) -> Result<Operator, TransferError> {
    let consistent =
        options.forward == ForwardMode::Consistent && options.fluid_space == FluidSpace::Nodal;
    let asm = assemble::assemble(fluid, tree, solid, consistent)?;
    let mut stats = asm.stats;
    let b = asm.b;
    let mut weight = vec![0.0; fluid.n_dofs];
    {
        let r = b.as_ref();
        let (ptr, val) = (r.symbolic().row_ptr(), r.val());
        for (i, w) in weight.iter_mut().enumerate() {
            *w = val[ptr[i]..ptr[i + 1]].iter().sum();
        }
    }
    stats.negative_weights = weight.iter().filter(|&&w| w < 0.0).count();
    let chi: Vec<f64> = weight
        .iter()
        .zip(fluid_integral)
        .map(|(&w, &m)| {
            if m > 0.0 {
                (w / m).clamp(0.0, 1.0)
            } else {
                0.0
            }
        })
        .collect();
    let penalty_weight = penalty_weights(&weight, &chi, options.min_solid_fraction);
    let mut coverage = None;
    let consistent = match asm.overlap_mass {
        Some(m) => {
            let mut diag = vec![0.0; fluid.n_dofs];
            {
                let r = m.as_ref();
                let (ptr, idx, val) = (r.symbolic().row_ptr(), r.symbolic().col_idx(), r.val());
                for (i, d) in diag.iter_mut().enumerate() {
                    for k in ptr[i]..ptr[i + 1] {
                        if idx[k] == i {
                            *d += val[k];
                        }
                    }
                }
            }
            let fixed: Vec<usize> = (0..fluid.n_dofs)
                .filter(|&i| {
                    !(diag[i] > 0.0
                        && diag[i] > options.consistent_min_coverage * fluid_square_integral[i])
                })
                .collect();
            coverage = Some(
                diag.iter()
                    .zip(fluid_square_integral)
                    .map(|(&d, &q)| if q > 0.0 { d / q } else { 0.0 })
                    .collect(),
            );
            if fixed.len() == fluid.n_dofs {
                None // no overlap: every target is zero
            } else {
                let part = DofPartition::new(fluid.n_dofs, &fixed);
                Some(ConstrainedSystem::new(&m, part, true).map_err(|e| {
                    TransferError::Solve(format!("factorising the overlap mass matrix: {e}"))
                })?)
            }
        }
        None => None,
    };
    Ok(Operator {
        b,
        weight,
        chi,
        penalty_weight,
        consistent,
        coverage,
        stats,
        solid_points,
        interface: OnceLock::new(),
        overlap: OnceLock::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::penalty_weights;

    #[test]
    fn weights_below_the_minimum_solid_fraction_are_dropped() {
        let weight = [0.0, 0.1, 0.4, 1.0];
        let chi = [0.0, 0.1, 0.5, 1.0];
        assert_eq!(penalty_weights(&weight, &chi, 0.0), weight.to_vec());
        assert_eq!(
            penalty_weights(&weight, &chi, 0.5),
            vec![0.0, 0.0, 0.4, 1.0]
        );
        assert_eq!(
            penalty_weights(&weight, &chi, 1.0),
            vec![0.0, 0.0, 0.0, 1.0]
        );
    }
}
