//! The fluid solver: incompressible Navier-Stokes (Taylor-Hood Q2/Q1,
//! Picard/Oseen linearisation) followed by the energy equation (Q2, SUPG,
//! viscous dissipation), both implicit in time (Euler, BDF2 or steady),
//! with the fictitious-domain penalty in the implicit part.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use rayon::prelude::*;
use tfsi_mesh::io::{Field, PvdWriter};
use tfsi_mesh::sparse::zeros_written;
use tfsi_mesh::{Expr, Mesh};
use tfsi_protocol::{HeatBalance, FLUID_OUTPUT_FIELDS};

use crate::config::{FluidConfig, Linearisation, Scheme, ThermalCondition, VelocityCondition};
use crate::cut::{Coverage, CutGeometry};
use crate::space::{CellGeometry, Point, Reference, Space, NN, NP};
use crate::system::{
    momentum_nodes, Blocks, Factored, MomentumColumns, ReducedSystem, RetiredFactors, ScalarColumns,
};
use crate::FluidError;

/// Penalty data per velocity/temperature node, nodal and lumped.
#[derive(Debug, Clone, PartialEq)]
pub struct PenaltyData {
    /// Integral over the overlap of the node's basis function, m^2 in 2D,
    /// >= 0; zero where there is no solid.
    pub weight: Vec<f64>,
    /// Target (solid) velocity at each node, interleaved [u0x, u0y, u1x, ...].
    pub velocity: Vec<f64>,
    /// Target (solid) temperature at each node.
    pub temperature: Vec<f64>,
    /// Whether the temperature is penalised too (a standalone obstacle
    /// without a temperature leaves the energy equation alone).
    pub thermal: bool,
}

impl PenaltyData {
    pub fn new(weight: Vec<f64>, velocity: Vec<f64>, temperature: Vec<f64>) -> Self {
        PenaltyData {
            weight,
            velocity,
            temperature,
            thermal: true,
        }
    }

    /// No solid anywhere.
    pub fn none(n_nodes: usize) -> Self {
        PenaltyData {
            weight: vec![0.0; n_nodes],
            velocity: vec![0.0; 2 * n_nodes],
            temperature: vec![0.0; n_nodes],
            thermal: false,
        }
    }

    fn check(&self, n: usize) -> Result<(), FluidError> {
        for (field, got, expected, what) in [
            ("weight", self.weight.len(), n, "one per velocity node"),
            (
                "velocity",
                self.velocity.len(),
                2 * n,
                "two per velocity node, interleaved",
            ),
            (
                "temperature",
                self.temperature.len(),
                n,
                "one per temperature node",
            ),
        ] {
            if got != expected {
                return Err(FluidError::PenaltyLength {
                    field,
                    got,
                    expected,
                    what,
                });
            }
        }
        for (i, &w) in self.weight.iter().enumerate() {
            if !(w.is_finite() && w >= 0.0) {
                return Err(FluidError::PenaltyValue {
                    field: "weight",
                    node: i,
                    value: w,
                });
            }
        }
        for (i, w) in self.weight.iter().enumerate() {
            if *w > 0.0 {
                for v in [self.velocity[2 * i], self.velocity[2 * i + 1]] {
                    if !v.is_finite() {
                        return Err(FluidError::PenaltyValue {
                            field: "velocity",
                            node: i,
                            value: v,
                        });
                    }
                }
                if self.thermal && !self.temperature[i].is_finite() {
                    return Err(FluidError::PenaltyValue {
                        field: "temperature",
                        node: i,
                        value: self.temperature[i],
                    });
                }
            }
        }
        Ok(())
    }
}

/// What one `advance` did.
#[derive(Debug, Clone, Default)]
pub struct StepReport {
    pub step: u64,
    /// Time at the end of the step.
    pub time: f64,
    pub dt: f64,
    pub picard_iterations: usize,
    /// Numeric LU factorisations of the momentum system this step.
    pub factorisations: usize,
    /// Nonlinear corrections halved because the full one did not reduce
    /// the residual (each counts as an iteration).
    pub backtracks: usize,
    /// Final nonlinear residual relative to the right-hand side.
    pub momentum_residual: f64,
    pub assembly_seconds: f64,
    pub factor_seconds: f64,
    pub solve_seconds: f64,
    pub energy_seconds: f64,
    pub total_seconds: f64,
    /// The step's heat balance as the discretisation counts it.
    pub heat: HeatBalance,
}

/// A sample of the solution at a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub velocity: [f64; 2],
    pub pressure: f64,
    pub temperature: f64,
}

#[derive(Debug, Clone, PartialEq)]
struct State {
    step: u64,
    time: f64,
    /// Interleaved [u0x, u0y, ...].
    velocity: Vec<f64>,
    velocity_old: Vec<f64>,
    pressure: Vec<f64>,
    temperature: Vec<f64>,
    temperature_old: Vec<f64>,
    /// Size of the step that produced the current state (None at the start).
    dt_old: Option<f64>,
    /// [lowest, highest] of the temperature data so far: the initial field
    /// and every prescribed boundary temperature (K).
    temperature_data: (f64, f64),
}

/// Per-cell mass, stiffness and the two divergence blocks (NP x NN).
type ConstantLocals = ([f64; NN * NN], [f64; NN * NN], [[f64; NP * NN]; 2]);

/// Source of a prescribed value.
#[derive(Debug, Clone, Copy)]
enum Fixed {
    Zero,
    /// Expression index, node.
    Expr(usize, usize),
}

/// Built-in incompressible thermal fluid on a grid of quadrilaterals and/or triangles.
pub struct FluidSolver {
    config: FluidConfig,
    space: Space,
    mass: Vec<f64>,
    stiffness: Vec<f64>,
    div: [Vec<f64>; 2],
    /// Grad-div blocks `[c][d]` (`[solver] grad_div` > 0).
    grad_div: Option<[[Vec<f64>; 2]; 2]>,
    momentum: ReducedSystem,
    energy: ReducedSystem,
    exprs: Vec<Expr>,
    velocity_fixed: Vec<Fixed>,
    temperature_fixed: Vec<Fixed>,
    /// Line3 boundary facets with a heat flux: (nodes, expression index).
    heat_flux: Vec<([usize; 3], usize)>,
    pin_pressure: bool,
    domain_area: f64,
    state: State,
    saved: Option<State>,
    /// The last step's penalty data, per mesh node.
    penalty: PenaltyData,
    /// The last step's penalty heat density rho c (T - T~) / eps per dof
    /// (W/m^3), from the energy's departure from T~.
    penalty_heat: Vec<f64>,
    /// The cut of the grid by the solid (`[overlap] heat_exchange =
    /// "interface"`), the solid's temperature at its interface points, and
    /// the last step's heat flux into the solid there (W/m^2).
    cut: Option<CutGeometry>,
    interface_temperature: Vec<f64>,
    interface_flux: Vec<f64>,
    /// The temperature the heat balance counts advected heat from (K).
    reference_temperature: f64,
    /// Solid fraction for outputs when the coupling supplies it.
    solid_fraction_override: Option<Vec<f64>>,
    /// Prescribed by a BC: velocity per (component, dof) at `c * n_dofs + dof`,
    /// temperature per dof.
    velocity_prescribed: Vec<bool>,
    temperature_prescribed: Vec<bool>,
    out_velocity: Vec<f64>,
    out_temperature: Vec<f64>,
    /// The last momentum factorisation (see `advance`).
    momentum_lu: Option<Arc<Factored>>,
    /// The factorisation at the checkpoint: a repeated step starts from the
    /// same approximate inverse as the first attempt, so it is bitwise the same.
    saved_lu: Option<Arc<Factored>>,
    /// With `solver.warm_start`: the last solved attempt at a step, as
    /// (start time, dt, interleaved velocity, pressure).
    last_attempt: Option<(f64, f64, Vec<f64>, Vec<f64>)>,
    /// Storage of factors no longer used, for the next factorisations.
    retired_momentum_lu: RetiredFactors,
    retired_energy_lu: RetiredFactors,
}

impl FluidSolver {
    /// Set up spaces, constant matrices, boundary data and the symbolic
    /// factorisations for `mesh` (Quad4 or Quad9 cells).
    pub fn new(config: FluidConfig, mesh: &Mesh) -> Result<Self, FluidError> {
        config.validate().map_err(FluidError::Config)?;
        mesh.validate()?;
        let unknown = |name: &String, mesh: &Mesh| FluidError::UnknownBoundary {
            name: name.clone(),
            known: mesh.boundary_names.keys().cloned().collect(),
        };
        let mut periodic_tags = Vec::new();
        if let Some(pair) = &config.periodic {
            for name in pair {
                periodic_tags.push(mesh.boundary_tag(name).map_err(|_| unknown(name, mesh))?);
            }
        }
        let space = Space::new(
            mesh,
            config
                .periodic
                .as_ref()
                .map(|[m, s]| (m.as_str(), s.as_str())),
        )?;
        let n = space.n_dofs;
        let np = space.n_pressure();

        // Conditions per facet tag.
        let mut by_tag: BTreeMap<i32, (String, VelocityCondition, ThermalCondition)> =
            BTreeMap::new();
        for (name, bc) in &config.boundary {
            let tag = space
                .mesh
                .boundary_tag(name)
                .map_err(|_| unknown(name, &space.mesh))?;
            let (v, t) = bc
                .resolve()
                .map_err(|e| FluidError::Config(format!("`boundary.{name}`: {e}")))?;
            by_tag.insert(tag, (name.clone(), v, t));
        }
        for (name, tag) in &space.mesh.boundary_names {
            if !by_tag.contains_key(tag) && !periodic_tags.contains(tag) {
                tracing::info!(
                    "fluid boundary `{name}` is not in the config: no-slip wall, insulated"
                );
            }
        }

        let mut exprs = Vec::new();
        // Velocity: prescribed values first, then walls (walls win where they meet).
        let mut vel: Vec<Option<Fixed>> = vec![None; 2 * n];
        let mut temp: Vec<Option<Fixed>> = vec![None; n];
        let mut heat_flux = Vec::new();
        let mut has_outflow = false;
        let facets: Vec<([usize; 3], i32)> = space
            .mesh
            .facets
            .iter()
            .flat_map(|b| b.iter())
            .filter(|(nodes, t)| nodes.len() == 3 && !periodic_tags.contains(t))
            .map(|(nodes, t)| ([nodes[0], nodes[1], nodes[2]], t))
            .collect();
        let mut expr_of: BTreeMap<(i32, usize), usize> = BTreeMap::new();
        let mut intern = |tag: i32, slot: usize, e: &Expr, exprs: &mut Vec<Expr>| -> usize {
            *expr_of.entry((tag, slot)).or_insert_with(|| {
                exprs.push(e.clone());
                exprs.len() - 1
            })
        };
        for pass in 0..2 {
            for &(nodes, tag) in &facets {
                let cond = by_tag.get(&tag);
                let vc = cond.map(|c| &c.1).unwrap_or(&VelocityCondition::NoSlip);
                match (pass, vc) {
                    (0, VelocityCondition::Prescribed(v)) => {
                        let ids = [
                            intern(tag, 0, &v[0], &mut exprs),
                            intern(tag, 1, &v[1], &mut exprs),
                        ];
                        for &node in &nodes {
                            let d = space.dof_of_node[node];
                            for c in 0..2 {
                                vel[c * n + d] = Some(Fixed::Expr(ids[c], node));
                            }
                        }
                    }
                    (1, VelocityCondition::NoSlip) => {
                        for &node in &nodes {
                            let d = space.dof_of_node[node];
                            for c in 0..2 {
                                vel[c * n + d] = Some(Fixed::Zero);
                            }
                        }
                    }
                    (0, VelocityCondition::Outflow) => has_outflow = true,
                    _ => {}
                }
                if pass == 0 {
                    match cond.map(|c| &c.2) {
                        Some(ThermalCondition::Temperature(e)) => {
                            let id = intern(tag, 2, e, &mut exprs);
                            for &node in &nodes {
                                temp[space.dof_of_node[node]] = Some(Fixed::Expr(id, node));
                            }
                        }
                        Some(ThermalCondition::HeatFlux(e)) => {
                            let id = intern(tag, 3, e, &mut exprs);
                            heat_flux.push((nodes, id));
                        }
                        _ => {}
                    }
                }
            }
        }
        let pin_pressure = !has_outflow;
        // Dofs whose value is prescribed carry no penalty reaction: their
        // equation is replaced, so rho (u - u~)/eps there means nothing.
        let velocity_prescribed: Vec<bool> = vel.iter().map(Option::is_some).collect();
        let temperature_prescribed: Vec<bool> = temp.iter().map(Option::is_some).collect();

        let (mut fixed_dofs, mut velocity_fixed) = prescribed(&vel);
        if pin_pressure {
            // Only velocity is prescribed: pressure is fixed up to a constant.
            fixed_dofs.push(2 * n);
            velocity_fixed.push(Fixed::Zero);
        }
        // The two symbolic LU analyses (their fill-reducing orderings are
        // most of the set-up) and the constant matrices do not depend on
        // each other: run them side by side.
        let analysis_started = Instant::now();
        let (momentum, (energy, constant)) = rayon::join(
            || {
                let started = Instant::now();
                let columns = MomentumColumns {
                    space: &space,
                    newton: config.solver.linearisation == Linearisation::Newton
                        || config.solver.grad_div > 0.0,
                };
                let system =
                    ReducedSystem::new(&columns, &fixed_dofs, Some(&momentum_nodes(&space)));
                (system, started.elapsed().as_secs_f64())
            },
            || {
                rayon::join(
                    || {
                        let started = Instant::now();
                        let (temp_dofs, temperature_fixed) = prescribed(&temp);
                        let system = ReducedSystem::new(&ScalarColumns(&space), &temp_dofs, None);
                        (system, temperature_fixed, started.elapsed().as_secs_f64())
                    },
                    || {
                        let started = Instant::now();
                        let matrices = constant_matrices(&space);
                        (matrices, started.elapsed().as_secs_f64())
                    },
                )
            },
        );
        let (momentum, momentum_seconds) = momentum;
        let (energy, temperature_fixed, energy_seconds) = energy;
        let ((mass, stiffness, div), constant_seconds) = constant;
        let momentum = momentum.map_err(|e| FluidError::Solve {
            step: 0,
            time: 0.0,
            field: "momentum",
            reason: e,
        })?;
        let energy = energy.map_err(|e| FluidError::Solve {
            step: 0,
            time: 0.0,
            field: "energy",
            reason: e,
        })?;
        tracing::debug!(
            "fluid set-up: symbolic LU of momentum {momentum_seconds:.3} s (ordering {:.3} s, \
             structure {:.3} s; {} unknowns, {} entries, fill bound {}) and energy \
             {energy_seconds:.3} s (fill bound {}), constant matrices {constant_seconds:.3} s, \
             side by side in {:.3} s",
            momentum.analysis().ordering_seconds,
            momentum.analysis().structure_seconds,
            momentum.n_free(),
            momentum.nnz(),
            momentum.analysis().fill_bound,
            energy.analysis().fill_bound,
            analysis_started.elapsed().as_secs_f64()
        );
        let domain_area = space.node_integral.iter().sum();
        let grad_div =
            (config.solver.grad_div > 0.0).then(|| grad_div_blocks(&space, config.solver.grad_div));

        let initial_time = 0.0;
        let mut velocity = vec![0.0; 2 * n];
        let mut temperature = vec![0.0; n];
        for i in 0..n {
            let p = space.dof_point(i);
            for c in 0..2 {
                velocity[2 * i + c] = config.initial.velocity[c].eval(p, initial_time);
            }
            temperature[i] = config.initial.temperature.eval(p, initial_time);
        }
        let state = State {
            step: 0,
            time: initial_time,
            velocity_old: velocity.clone(),
            velocity,
            pressure: vec![0.0; np],
            temperature_old: temperature.clone(),
            // A steady solve does not start from its initial field.
            temperature_data: if config.time.scheme == Scheme::Steady {
                bounds(&[])
            } else {
                bounds(&temperature)
            },
            temperature,
            dt_old: None,
        };
        let penalty = PenaltyData::none(space.n_points());
        let mut solver = FluidSolver {
            config,
            space,
            mass,
            stiffness,
            div,
            grad_div,
            momentum,
            energy,
            exprs,
            velocity_fixed,
            temperature_fixed,
            heat_flux,
            pin_pressure,
            domain_area,
            state,
            saved: None,
            penalty,
            penalty_heat: vec![0.0; n],
            cut: None,
            interface_temperature: Vec::new(),
            interface_flux: Vec::new(),
            reference_temperature: 0.0,
            solid_fraction_override: None,
            velocity_prescribed,
            temperature_prescribed,
            out_velocity: Vec::new(),
            out_temperature: Vec::new(),
            momentum_lu: None,
            saved_lu: None,
            last_attempt: None,
            retired_momentum_lu: RetiredFactors::default(),
            retired_energy_lu: RetiredFactors::default(),
        };
        let g = solver.fixed_values(&solver.temperature_fixed, initial_time);
        solver.state.temperature_data = widen(solver.state.temperature_data, &g);
        solver.refresh_outputs();
        Ok(solver)
    }

    /// [lowest, highest] temperature of the data so far (K): the initial
    /// field and the prescribed boundary temperatures.
    pub fn temperature_data_bounds(&self) -> (f64, f64) {
        self.state.temperature_data
    }

    /// Per-node copies of the per-dof state (they differ only on periodic
    /// boundaries).
    fn refresh_outputs(&mut self) {
        self.out_velocity = self.space.expand(&self.state.velocity, 2);
        self.out_temperature = self.space.expand(&self.state.temperature, 1);
    }

    /// Penalty data per node reduced to dofs: weights add up, targets are
    /// weight-averaged (a periodic dof has two nodes).
    fn penalty_on_dofs(&self, p: &PenaltyData) -> PenaltyData {
        let s = &self.space;
        if s.n_dofs == s.n_points() {
            return p.clone();
        }
        let n = s.n_dofs;
        let mut out = PenaltyData {
            weight: vec![0.0; n],
            velocity: vec![0.0; 2 * n],
            temperature: vec![0.0; n],
            thermal: p.thermal,
        };
        for (i, &d) in s.dof_of_node.iter().enumerate() {
            let w = p.weight[i];
            out.weight[d] += w;
            out.velocity[2 * d] += w * p.velocity[2 * i];
            out.velocity[2 * d + 1] += w * p.velocity[2 * i + 1];
            out.temperature[d] += w * p.temperature[i];
        }
        for d in 0..n {
            let w = out.weight[d];
            if w > 0.0 {
                out.velocity[2 * d] /= w;
                out.velocity[2 * d + 1] /= w;
                out.temperature[d] /= w;
            }
        }
        out
    }

    /// The Quad9/Tri6 mesh whose nodes carry velocity and temperature (what
    /// the coupling sees). Pressure lives on its cell vertices.
    pub fn velocity_nodes(&self) -> &Mesh {
        &self.space.mesh
    }

    pub fn space(&self) -> &Space {
        &self.space
    }

    /// Whether no outflow boundary sets the pressure's level: the pressure
    /// is then fixed at one node and reported with zero mean.
    pub fn pins_pressure(&self) -> bool {
        self.pin_pressure
    }

    /// Whether a boundary condition prescribes the temperature somewhere.
    pub fn prescribes_temperature(&self) -> bool {
        self.temperature_prescribed.iter().any(|&p| p)
    }

    pub fn config(&self) -> &FluidConfig {
        &self.config
    }

    /// Number of velocity/temperature nodes (mesh points of
    /// `velocity_nodes()`): the length of the per-node arrays.
    pub fn n_nodes(&self) -> usize {
        self.space.n_points()
    }

    /// Unknowns of the momentum-continuity system (free ones).
    pub fn n_momentum_unknowns(&self) -> usize {
        self.momentum.n_free()
    }

    pub fn time(&self) -> f64 {
        self.state.time
    }

    pub fn step(&self) -> u64 {
        self.state.step
    }

    /// Set the clock (before the first step, e.g. a run's start time).
    pub fn set_time(&mut self, t: f64) {
        self.state.time = t;
    }

    /// Interleaved nodal velocity [u0x, u0y, u1x, ...].
    pub fn velocity(&self) -> &[f64] {
        &self.out_velocity
    }

    /// Pressure at the vertices (`space().pressure_nodes` order).
    pub fn pressure(&self) -> &[f64] {
        &self.state.pressure
    }

    pub fn temperature(&self) -> &[f64] {
        &self.out_temperature
    }

    /// Overwrite the nodal velocity and temperature (initial data from a
    /// coupling partner or a restart). The history is reset to these values.
    pub fn set_fields(&mut self, velocity: &[f64], temperature: &[f64]) -> Result<(), FluidError> {
        let n = self.space.n_points();
        if velocity.len() != 2 * n || temperature.len() != n {
            return Err(FluidError::Config(format!(
                "set_fields: expected {} velocity and {n} temperature values, got {} and {}",
                2 * n,
                velocity.len(),
                temperature.len()
            )));
        }
        let s = &self.space;
        let v: Vec<f64> = (0..s.n_dofs)
            .flat_map(|d| {
                let i = s.node_of_dof[d];
                [velocity[2 * i], velocity[2 * i + 1]]
            })
            .collect();
        let t: Vec<f64> = s.node_of_dof.iter().map(|&i| temperature[i]).collect();
        self.state.velocity_old = v.clone();
        self.state.velocity = v;
        self.state.temperature_old = t.clone();
        self.state.temperature_data = widen(self.state.temperature_data, &t);
        self.state.temperature = t;
        self.state.dt_old = None;
        self.refresh_outputs();
        Ok(())
    }

    /// Pressure interpolated to every node (bilinear/linear inside each cell).
    pub fn pressure_at_nodes(&self) -> Vec<f64> {
        let s = &self.space;
        let mut out = vec![0.0; s.n_points()];
        for (ci, (c, d)) in s.cell_nodes.iter().zip(&s.cells).enumerate() {
            let nv = s.reference(ci).n_pressure;
            let pv: Vec<f64> = d[..nv]
                .iter()
                .map(|&v| self.state.pressure[s.pressure_index[v]])
                .collect();
            // Vertices, then edge midpoints in the same order (Quad9 and Tri6).
            for a in 0..nv {
                out[c[a]] = pv[a];
                out[c[nv + a]] = 0.5 * (pv[a] + pv[(a + 1) % nv]);
            }
            if nv == 4 {
                out[c[8]] = 0.25 * pv.iter().sum::<f64>();
            }
        }
        out
    }

    /// Remember the current state (t_n) so a step can be solved again.
    pub fn checkpoint(&mut self) {
        self.saved = Some(self.state.clone());
        let old = std::mem::replace(&mut self.saved_lu, self.momentum_lu.clone());
        self.retired_momentum_lu.retire(old);
    }

    /// Go back to the last checkpoint.
    pub fn restore(&mut self) -> Result<(), FluidError> {
        self.state = self.saved.clone().ok_or(FluidError::NoCheckpoint)?;
        // A warm start keeps the last attempt's factors: they are of the
        // iterate the repeated step starts from.
        if !self.config.solver.warm_start {
            let old = std::mem::replace(&mut self.momentum_lu, self.saved_lu.clone());
            self.retired_momentum_lu.retire(old);
        }
        self.refresh_outputs();
        Ok(())
    }

    /// Use `penalty` for the outputs (solid fraction, densities) before the
    /// first step, without solving.
    pub fn set_penalty_for_output(&mut self, penalty: PenaltyData) -> Result<(), FluidError> {
        penalty.check(self.space.n_points())?;
        self.penalty = penalty;
        Ok(())
    }

    /// The penalty data of the last step.
    pub fn penalty(&self) -> &PenaltyData {
        &self.penalty
    }

    /// Use `fraction` as the solid fraction, in outputs and, with
    /// `[overlap] heat_storage = false`, in the next step's heat storage (a
    /// coupled run gets it from the transfer, whose weights come from
    /// another basis).
    pub fn set_solid_fraction(&mut self, fraction: Vec<f64>) {
        self.solid_fraction_override = Some(fraction);
    }

    /// Use `cut` for the energy equation from the next step on (None: the
    /// whole grid, the volume penalty's exchange).
    pub fn set_cut(&mut self, cut: Option<CutGeometry>) {
        self.interface_flux = vec![0.0; cut.as_ref().map_or(0, |c| c.interface.len())];
        self.cut = cut;
    }

    pub fn cut(&self) -> Option<&CutGeometry> {
        self.cut.as_ref()
    }

    /// The solid's temperature at the cut's interface points, for the next
    /// step.
    pub fn set_interface_temperature(&mut self, t: Vec<f64>) -> Result<(), FluidError> {
        let n = self.cut.as_ref().map_or(0, |c| c.interface.len());
        if t.len() != n {
            return Err(FluidError::Config(format!(
                "interface temperature: {} values for {n} interface points",
                t.len()
            )));
        }
        self.interface_temperature = t;
        Ok(())
    }

    /// The temperature the heat balance counts advected heat from (K;
    /// tfsi_protocol::diagnostics::REFERENCE_TEMPERATURE).
    pub fn set_reference_temperature(&mut self, t: f64) {
        self.reference_temperature = t;
    }

    /// The last step's heat flux into the solid at the interface points
    /// (W/m^2), beta (T_f - T_s).
    pub fn interface_heat_flux(&self) -> &[f64] {
        &self.interface_flux
    }

    /// The integration points of cell `ci` for the energy equation: its
    /// rule, less the covered part of a cut cell; none where the solid
    /// covers it whole.
    fn energy_points(&self, ci: usize) -> impl Iterator<Item = Point<'_>> {
        let (rule, extra): (bool, &[crate::space::PointGeometry]) =
            match self.cut.as_ref().map(|c| &c.cells[ci]) {
                Some(Coverage::Solid) => (false, &[]),
                Some(Coverage::Cut(points)) => (true, points),
                _ => (true, &[]),
            };
        let rule = rule.then(|| self.space.rule_points(ci));
        rule.into_iter()
            .flatten()
            .chain(extra.iter().map(Point::from))
    }

    /// solid_fraction_i = weight_i / integral of w_i, from the last step's
    /// penalty (or the fraction set by [`set_solid_fraction`](Self::set_solid_fraction)).
    pub fn solid_fraction(&self) -> Vec<f64> {
        self.solid_fraction_with(&self.penalty).into_owned()
    }

    /// The set fraction, or weight_i / integral of w_i of `node_penalty`.
    fn solid_fraction_with(&self, node_penalty: &PenaltyData) -> std::borrow::Cow<'_, [f64]> {
        match &self.solid_fraction_override {
            Some(f) => std::borrow::Cow::Borrowed(f),
            None => std::borrow::Cow::Owned(
                node_penalty
                    .weight
                    .iter()
                    .zip(&self.space.point_integral)
                    .map(|(w, m)| w / m)
                    .collect(),
            ),
        }
    }

    /// Penalty force density rho (u_i - u~_i) / eps per node (force on the
    /// solid per unit overlap volume, interleaved); zero outside the solid
    /// and at prescribed (Dirichlet) components.
    pub fn penalty_force_density(&self) -> Vec<f64> {
        let rho = self.config.material.density;
        let eps = self.config.penalty_relaxation_time;
        let mut f = vec![0.0; 2 * self.space.n_points()];
        for (i, &w) in self.penalty.weight.iter().enumerate() {
            if w > 0.0 {
                let d = self.space.dof_of_node[i];
                for c in 0..2 {
                    if self.velocity_prescribed[c * self.space.n_dofs + d] {
                        continue;
                    }
                    f[2 * i + c] = rho
                        * (self.out_velocity[2 * i + c] - self.penalty.velocity[2 * i + c])
                        / eps;
                }
            }
        }
        f
    }

    /// Penalty heat density rho c (T_i - T~_i) / eps per node (heat into the
    /// solid per unit overlap volume, W/m^3); zero outside the solid and at
    /// prescribed dofs. Computed from the energy's departure from T~, not
    /// from the two temperatures, whose difference is below their rounding.
    pub fn penalty_heat_density(&self) -> Vec<f64> {
        self.penalty
            .weight
            .iter()
            .enumerate()
            .map(|(i, &w)| {
                if w > 0.0 {
                    self.penalty_heat[self.space.dof_of_node[i]]
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// The solution at point `p`, or None outside the mesh.
    pub fn sample(&self, p: [f64; 2]) -> Option<Sample> {
        let s = &self.space;
        let (c, xi) = s.locate(p)?;
        let u = s.interpolate(c, xi, &self.state.velocity, 2);
        let t = s.interpolate(c, xi, &self.state.temperature, 1)[0];
        let r = s.reference(c);
        let psi = r.pressure_values(xi);
        let pr: f64 = (0..r.n_pressure)
            .map(|a| psi[a] * self.state.pressure[s.pressure_index[s.cells[c][a]]])
            .sum();
        Some(Sample {
            velocity: [u[0], u[1]],
            pressure: pr,
            temperature: t,
        })
    }

    /// L2 norm of (u_h - u) over the domain (the cells' quadrature rules).
    pub fn velocity_l2_error(&self, exact: impl Fn([f64; 2]) -> [f64; 2]) -> f64 {
        self.l2_error(|c, q, x| {
            let u = self.at_quadrature(c, q, &self.state.velocity, 2);
            let e = exact(x);
            (u[0] - e[0]).powi(2) + (u[1] - e[1]).powi(2)
        })
    }

    /// L2 norm of (T_h - T) over the domain.
    pub fn temperature_l2_error(&self, exact: impl Fn([f64; 2]) -> f64) -> f64 {
        self.l2_error(|c, q, x| {
            (self.at_quadrature(c, q, &self.state.temperature, 1)[0] - exact(x)).powi(2)
        })
    }

    /// L2 norm of (p_h - p) over the domain, both with their means removed
    /// (the pressure of an enclosed flow is fixed up to a constant).
    pub fn pressure_l2_error(&self, exact: impl Fn([f64; 2]) -> f64) -> f64 {
        let s = &self.space;
        let ph = |c: usize, q: usize| -> f64 {
            let r = s.reference(c);
            (0..r.n_pressure)
                .map(|a| r.pshape[q][a] * self.state.pressure[s.pressure_index[s.cells[c][a]]])
                .sum()
        };
        let mut mean = 0.0;
        for (c, g) in s.geometry.iter().enumerate() {
            for q in 0..s.reference(c).n_points {
                mean += (ph(c, q) - exact(g.x[q])) * g.jxw[q];
            }
        }
        mean /= self.domain_area;
        self.l2_error(|c, q, x| (ph(c, q) - exact(x) - mean).powi(2))
    }

    fn at_quadrature(&self, c: usize, q: usize, nodal: &[f64], stride: usize) -> [f64; 2] {
        let s = &self.space;
        let mut out = [0.0; 2];
        let r = s.reference(c);
        for a in 0..r.n_nodes {
            for (k, o) in out.iter_mut().enumerate().take(stride) {
                *o += r.shape[q][a] * nodal[s.cells[c][a] * stride + k];
            }
        }
        out
    }

    fn l2_error(&self, sq: impl Fn(usize, usize, [f64; 2]) -> f64) -> f64 {
        let s = &self.space;
        let mut sum = 0.0;
        for (c, g) in s.geometry.iter().enumerate() {
            for q in 0..s.reference(c).n_points {
                sum += sq(c, q, g.x[q]) * g.jxw[q];
            }
        }
        sum.sqrt()
    }

    /// Write velocity, pressure, temperature, solid fraction and penalty
    /// densities at the current time to a PVD series.
    pub fn write_output(&self, writer: &mut PvdWriter) -> Result<PathBuf, FluidError> {
        let p = self.pressure_at_nodes();
        let chi = self.solid_fraction();
        let f = self.penalty_force_density();
        let q = self.penalty_heat_density();
        // In the order of FLUID_OUTPUT_FIELDS.
        let values: [&[f64]; 6] = [&self.out_velocity, &p, &self.out_temperature, &chi, &f, &q];
        let fields: Vec<Field> = FLUID_OUTPUT_FIELDS
            .iter()
            .zip(values)
            .map(|(&(name, components), v)| Field::point(name, components, v))
            .collect();
        Ok(writer.write_step(self.state.time, &self.space.mesh, &fields)?)
    }

    fn fixed_values(&self, fixed: &[Fixed], t: f64) -> Vec<f64> {
        fixed
            .iter()
            .map(|f| match *f {
                Fixed::Zero => 0.0,
                Fixed::Expr(e, node) => self.exprs[e].eval(self.space.mesh.points[node], t),
            })
            .collect()
    }

    /// Solve t_n -> t_n + dt from the current state with the given penalty
    /// data. On error the state is left at t_n.
    pub fn advance(&mut self, dt: f64, penalty: &PenaltyData) -> Result<StepReport, FluidError> {
        let start = Instant::now();
        if !(dt.is_finite() && dt > 0.0) {
            return Err(FluidError::TimeStep(dt));
        }
        penalty.check(self.space.n_points())?;
        let node_penalty = penalty;
        let penalty = &self.penalty_on_dofs(node_penalty);
        let step = self.state.step + 1;
        let t_new = self.state.time + dt;
        let scheme = self.config.time.scheme;
        // Time derivative (a0 u^{n+1} - history) / dt, and an extrapolated
        // first guess for the advecting velocity.
        let (a0, h_new, h_old, guess_new, guess_old) = match (scheme, self.state.dt_old) {
            (Scheme::Steady, _) => (0.0, 0.0, 0.0, 1.0, 0.0),
            (Scheme::Euler, _) | (Scheme::Bdf2, None) => (1.0, 1.0, 0.0, 1.0, 0.0),
            (Scheme::Bdf2, Some(dt_old)) => {
                let w = dt / dt_old;
                (
                    (1.0 + 2.0 * w) / (1.0 + w),
                    1.0 + w,
                    -w * w / (1.0 + w),
                    1.0 + w,
                    -w,
                )
            }
        };
        let mut report = StepReport {
            step,
            time: t_new,
            dt,
            ..Default::default()
        };
        let history = |new: &[f64], old: &[f64]| -> Vec<f64> {
            new.iter()
                .zip(old)
                .map(|(a, b)| (h_new * a + h_old * b) / dt)
                .collect()
        };
        let u_hist = history(&self.state.velocity, &self.state.velocity_old);
        let repeated = self
            .last_attempt
            .take()
            .filter(|(start, h, _, _)| *start == self.state.time && *h == dt);
        let (mut u_guess, p_guess) = match repeated {
            Some((_, _, velocity, pressure)) => (velocity, pressure),
            None => (
                self.state
                    .velocity
                    .iter()
                    .zip(&self.state.velocity_old)
                    .map(|(a, b)| guess_new * a + guess_old * b)
                    .collect(),
                self.state.pressure.clone(),
            ),
        };
        // Prescribed values belong in the guess so the advecting field sees them.
        let g = self.fixed_values(&self.velocity_fixed, t_new);
        // The momentum LU of the last solve is kept as the chord iteration's
        // first approximate inverse: between steps the matrix changes only
        // through the advecting velocity (and dt or the penalty, if those
        // change), so most steps need no new factorisation.
        let mut lu = self.momentum_lu.take();
        if !self.config.solver.reuse_factorisation {
            self.retired_momentum_lu.retire(lu.take());
        }
        let solved = self.solve_momentum(
            step,
            t_new,
            dt,
            a0,
            &u_hist,
            &mut u_guess,
            &p_guess,
            &g,
            penalty,
            &mut lu,
            &mut report,
        );
        self.momentum_lu = lu;
        let (velocity, pressure, iterations, residual) = solved?;
        if self.config.solver.warm_start {
            self.last_attempt = Some((self.state.time, dt, velocity.clone(), pressure.clone()));
        }
        report.picard_iterations = iterations;
        report.momentum_residual = residual;

        let energy_start = Instant::now();
        let t_hist = history(&self.state.temperature, &self.state.temperature_old);
        let stored = self.stored_heat_fraction(node_penalty, penalty);
        // With cut cells the thermal penalty holds only the dry dofs (whose
        // support the solid covers whole); heat crosses at the interface.
        let energy_penalty = match &self.cut {
            Some(cut) => {
                let mut p = penalty.clone();
                for (w, &dry) in p.weight.iter_mut().zip(&cut.dry) {
                    if !dry {
                        *w = 0.0;
                    }
                }
                std::borrow::Cow::Owned(p)
            }
            None => std::borrow::Cow::Borrowed(penalty),
        };
        let penalty = energy_penalty.as_ref();
        let Departure { temperature, theta } = self.solve_energy(
            step,
            t_new,
            dt,
            a0,
            &velocity,
            &t_hist,
            penalty,
            stored.as_deref(),
            &self.solid_cells(node_penalty, penalty),
        )?;
        let interface_flux = match &self.cut {
            Some(cut) => cut.heat_flux(&self.space, &temperature, &self.interface_temperature),
            None => Vec::new(),
        };
        // The penalty's heat density per dof, from the departure.
        let rc_eps = self.config.material.density * self.config.material.specific_heat
            / self.config.penalty_relaxation_time;
        let penalty_heat: Vec<f64> = (0..self.space.n_dofs)
            .map(|i| {
                let acts = penalty.thermal && penalty.weight[i] > 0.0;
                if acts && !self.temperature_prescribed[i] {
                    rc_eps * theta[i]
                } else {
                    0.0
                }
            })
            .collect();
        report.heat = self.heat_balance(
            dt,
            a0,
            &velocity,
            &t_hist,
            &temperature,
            penalty,
            &penalty_heat,
            &interface_flux,
            stored.as_deref(),
        );
        report.energy_seconds = energy_start.elapsed().as_secs_f64();
        let g = self.fixed_values(&self.temperature_fixed, t_new);

        let old = std::mem::replace(&mut self.state.velocity, velocity);
        self.state.velocity_old = old;
        let old = std::mem::replace(&mut self.state.temperature, temperature);
        self.state.temperature_old = old;
        self.state.pressure = pressure;
        self.state.time = t_new;
        self.state.step = step;
        self.state.dt_old = Some(dt);
        self.state.temperature_data = widen(self.state.temperature_data, &g);
        self.penalty = node_penalty.clone();
        self.penalty_heat = penalty_heat;
        self.interface_flux = interface_flux;
        self.refresh_outputs();
        report.total_seconds = start.elapsed().as_secs_f64();
        Ok(report)
    }

    #[allow(clippy::too_many_arguments)]
    fn solve_momentum(
        &self,
        step: u64,
        t_new: f64,
        dt: f64,
        a0: f64,
        u_hist: &[f64],
        u_guess: &mut [f64],
        p_guess: &[f64],
        g: &[f64],
        penalty: &PenaltyData,
        lu: &mut Option<Arc<Factored>>,
        report: &mut StepReport,
    ) -> Result<(Vec<f64>, Vec<f64>, usize, f64), FluidError> {
        let s = &self.space;
        let n = s.n_dofs;
        let np = s.n_pressure();
        let mat = &self.config.material;
        let rho = mat.density;
        let eps = self.config.penalty_relaxation_time;
        let fail = |field: &'static str, reason: String| FluidError::Diverged {
            step,
            time: t_new,
            field,
            reason,
        };

        // Constant part: a0 rho/dt M + mu K.
        let m_coef = a0 * rho / dt;
        let base: Vec<f64> = self
            .mass
            .iter()
            .zip(&self.stiffness)
            .map(|(m, k)| m_coef * m + mat.viscosity * k)
            .collect();
        let diag: Vec<f64> = penalty.weight.iter().map(|w| rho * w / eps).collect();

        // Right-hand side: rho M history + rho g + penalty rho w/eps u~.
        let mut b = vec![0.0; 2 * n + np];
        // The loads rho (history + g) per component at the nodes, which
        // momentum SUPG also tests with its streamline functions.
        let loads: Option<[Vec<f64>; 2]> = self.config.solver.momentum_supg.then(|| {
            std::array::from_fn(|c| {
                (0..n)
                    .map(|i| rho * (u_hist[2 * i + c] + self.config.gravity[c]))
                    .collect()
            })
        });
        for c in 0..2 {
            let hist: Vec<f64> = (0..n).map(|i| u_hist[2 * i + c]).collect();
            let mh = pattern_mul(s, &self.mass, &hist);
            for i in 0..n {
                b[c * n + i] = rho * mh[i]
                    + rho * self.config.gravity[c] * s.node_integral[i]
                    + diag[i] * penalty.velocity[2 * i + c];
            }
        }
        let mut b_iterate = b.clone();

        // Global unknown vector [ux, uy, p] with the prescribed values set.
        let mut x = vec![0.0; 2 * n + np];
        for i in 0..n {
            x[i] = u_guess[2 * i];
            x[n + i] = u_guess[2 * i + 1];
        }
        x[2 * n..].copy_from_slice(p_guess);
        for (&d, &v) in self.momentum.fixed.iter().zip(g) {
            x[d] = v;
        }

        let tol = self.config.solver.nonlinear_tolerance;
        let max_it = self.config.solver.max_nonlinear_iterations;
        let mut first_residual = None;
        // A factorisation carried over from an earlier step (or an earlier
        // attempt at this one) is "stale": it is only an approximate inverse
        // of this step's matrix, which the chord iteration tolerates; if a
        // correction with it makes the residual grow, that correction is
        // undone and the matrix factorised at the last good iterate.
        let mut stale = lu.is_some();
        let mut force_refactor = false;
        let mut previous_residual = f64::INFINITY;
        let mut x_prev = x.clone();
        // Backtracking: a Newton correction computed with factors of the
        // iterate it starts from (`fresh_step`) that does not reduce the
        // residual is halved, down to MIN_STEP_LENGTH, before it is taken.
        // Newton from the previous step's state diverged without it on the
        // fitted asperities grid (1 mm cells at the rock corners) at dt =
        // 0.025 and 0.1 s; a full step is still taken whenever it reduces the
        // residual, so the quadratic convergence near the solution is kept.
        const MIN_STEP_LENGTH: f64 = 1.0 / 64.0;
        let mut step_length = 1.0;
        let mut fresh_step = false;
        // Whether the factors are Newton's Jacobian. Picard's first
        // correction of a solve is taken whole: it solves the Oseen problem
        // of the initial guess, which is no better an iterate, only another
        // one. From rest in the flowing rock face (Re 1000) that step cut
        // the relative residual 3-fold but raised its norm (the inflow's
        // convection enters the right-hand side), and halving it back
        // towards rest cost 50 iterations without converging. Later Picard
        // steps are halved as Newton's are: that damping is what brings the
        // steady Re 1000 cavity from rest.
        let mut newton_factors = false;
        // The last correction, from x_prev.
        let mut correction: Vec<f64> = Vec::new();
        // With a penalty the system mixes rows 1/eps apart in scale, and the
        // residual norm (dominated by the penalty rows) can meet the
        // tolerance while the LU's round-off still sits in the weak rows: a
        // spurious ~1e-11 m/s divergence-carrying velocity in the channel of
        // the Couette benchmark, which rho c v dT/dy (~1e9 there) turns into
        // 2e-5 K. One more defect correction at the converged iterate (as
        // for the energy) removes it: each row's residual is exact to its
        // own scale.
        let penalised = diag.iter().any(|&d| d > 0.0);
        let mut refined = !penalised;
        let mut node_values = vec![0.0; base.len()];
        // Newton whose corrections keep needing to be halved has left the
        // region where it converges fast: on the fitted asperities grid it
        // then stalled near 1e-4 relative (why is not measured: perhaps the
        // Jacobian, indefinite where the velocity gradient outweighs
        // rho/dt), while Picard's Oseen matrix still contracts. After the
        // second halving in a solve the remaining corrections are Picard's.
        const BACKTRACKS_BEFORE_PICARD: usize = 2;
        let mut newton = self.config.solver.linearisation == Linearisation::Newton;
        let sys = &self.momentum;
        for it in 0..=max_it {
            let t0 = Instant::now();
            // Picard: advect with the current iterate. Its matrix gives the
            // residual in either linearisation (A(x) x is the full nonlinear
            // operator, convection included).
            let advection = self.advection(&x[..n], &x[n..2 * n], a0 / dt);
            for ((v, b0), c) in node_values.iter_mut().zip(&base).zip(&advection.node) {
                *v = b0 + c;
            }
            // SUPG's right-hand side: the streamline functions tested
            // against the loads (mass-like block times the nodal loads).
            if let (Some(streamline), Some(loads)) = (&advection.streamline, &loads) {
                for (c, load) in loads.iter().enumerate() {
                    let tested = pattern_mul(s, &streamline.mass, load);
                    for i in 0..n {
                        b_iterate[c * n + i] = b[c * n + i] + tested[i];
                    }
                }
            }
            let blocks = Blocks {
                node: &node_values,
                diag: &diag,
                div: [&self.div[0], &self.div[1]],
                reaction: None,
                streamline_grad: advection
                    .streamline
                    .as_ref()
                    .map(|st| [st.grad[0].as_slice(), st.grad[1].as_slice()]),
                grad_div: self
                    .grad_div
                    .as_ref()
                    .map(|g| [[&g[0][0][..], &g[0][1][..]], [&g[1][0][..], &g[1][1][..]]]),
            };
            let values = sys.values(&blocks);
            let rhs = sys.reduced_rhs(&blocks, &b_iterate, g);
            let x_free = sys.restrict(&x);
            let r = sys.residual(&values, &rhs, &x_free);
            report.assembly_seconds += t0.elapsed().as_secs_f64();
            let rn = norm(&r);
            let bn = norm(&rhs).max(f64::MIN_POSITIVE);
            if !rn.is_finite() {
                return Err(fail(
                    "momentum",
                    "residual is not finite (NaN or inf)".into(),
                ));
            }
            let first = *first_residual.get_or_insert(rn);
            tracing::debug!(
                "fluid: step {step} momentum iteration {it}: residual {:.3e} relative, step length {step_length}{}",
                rn / bn,
                if stale { " (stale factors)" } else { "" }
            );
            if it > 0 {
                if rn <= tol * bn && refined {
                    let velocity = (0..n).flat_map(|i| [x[i], x[n + i]]).collect();
                    let mut p = x[2 * n..].to_vec();
                    if self.pin_pressure {
                        self.remove_mean_pressure(&mut p);
                    }
                    return Ok((velocity, p, it, rn / bn));
                }
                if rn > self.config.solver.divergence_factor * first.max(tol * bn) {
                    return Err(fail(
                        "momentum",
                        format!(
                            "{} iteration diverges: residual grew from {first:.3e} to {rn:.3e} in {it} iterations ({} backtracks; reduce dt)",
                            if newton { "Newton" } else { "Picard" },
                            report.backtracks
                        ),
                    ));
                }
            }
            let converged = it > 0 && rn <= tol * bn;
            if converged {
                // The refinement step below: same factors, no refactoring.
                refined = true;
            }
            // Before any retry below: a retry is an iteration too.
            if it == max_it {
                return Err(FluidError::NotConverged {
                    step,
                    time: t_new,
                    field: "momentum",
                    iterations: max_it,
                    residual: rn / bn,
                    tolerance: tol,
                });
            }
            if rn > previous_residual && !converged {
                if fresh_step && (newton_factors || it > 1) && step_length > MIN_STEP_LENGTH {
                    step_length *= 0.5;
                    report.backtracks += 1;
                    if newton && report.backtracks == BACKTRACKS_BEFORE_PICARD {
                        newton = false;
                        force_refactor = true;
                        tracing::debug!(
                            "fluid: step {step}: Newton corrections halved twice, Picard from here"
                        );
                    }
                    let trial: Vec<f64> = sys
                        .restrict(&x_prev)
                        .iter()
                        .zip(&correction)
                        .map(|(a, d)| a + step_length * d)
                        .collect();
                    sys.expand(&trial, g, &mut x);
                    continue;
                }
                if !fresh_step {
                    // Factors of an older iterate (an earlier step's, or a
                    // chord step's): undo the correction and refactorise
                    // at the last good iterate.
                    x.copy_from_slice(&x_prev);
                    stale = false;
                    force_refactor = true;
                    previous_residual = f64::INFINITY;
                    continue;
                }
                // The shortest step did not help either (or the step was
                // Picard's): take it, and let the divergence and iteration
                // limits judge.
            }
            // Chord iterations: keep the factorisation while the residual
            // falls fast enough; the defect correction below converges to
            // the Picard fixed point with any reasonable approximate inverse.
            fresh_step = lu.is_none()
                || force_refactor
                || (!converged && rn > self.config.solver.refactor_ratio * previous_residual);
            if fresh_step {
                let t1 = Instant::now();
                // The old factors lend their storage to the new ones unless
                // the checkpoint still holds them; then factors retired by a
                // restore do, if any (so at most two sets are alive, as
                // when the old ones were freed first).
                let storage = lu
                    .take()
                    .and_then(|old| Arc::try_unwrap(old).ok())
                    .or_else(|| self.retired_momentum_lu.take());
                // Newton factorises the Jacobian: Picard's matrix plus the
                // reaction of the iterate's gradient.
                let jacobian;
                let matrix = if newton {
                    let reaction = self.reaction(&x[..n], &x[n..2 * n], a0 / dt);
                    jacobian = sys.values(&Blocks {
                        reaction: Some([
                            [&reaction[0][0], &reaction[0][1]],
                            [&reaction[1][0], &reaction[1][1]],
                        ]),
                        ..blocks
                    });
                    &jacobian
                } else {
                    &values
                };
                *lu = Some(Arc::new(sys.factor(matrix, storage).map_err(|reason| {
                    FluidError::Solve {
                        step,
                        time: t_new,
                        field: "momentum",
                        reason,
                    }
                })?));
                report.factor_seconds += t1.elapsed().as_secs_f64();
                report.factorisations += 1;
                newton_factors = newton;
                if tracing::enabled!(tracing::Level::DEBUG) {
                    // How well the fresh factors solve their own matrix.
                    let mut d = r.clone();
                    lu.as_ref().expect("just factorised").solve_in_place(&mut d);
                    let linear = norm(&sys.residual(matrix, &r, &d)) / rn.max(f64::MIN_POSITIVE);
                    tracing::debug!(
                        "fluid: step {step} momentum iteration {it}: {} factors, linear residual {linear:.2e} relative",
                        if newton { "Newton" } else { "Picard" }
                    );
                }
                stale = false;
                force_refactor = false;
            }
            previous_residual = rn;
            x_prev.copy_from_slice(&x);
            let factors = lu.as_ref().expect("factorised above");
            let t2 = Instant::now();
            // Defect correction x += A^-1 (b - A x) rather than x = A^-1 b:
            // the same Picard step, but the correction is small, so round-off
            // scales with the residual and not with the penalty rows (1/eps
            // larger than the rest), which would otherwise pollute the
            // channel velocity (and, through rho c v dT/dy, the temperature).
            let mut delta = r;
            factors.solve_in_place(&mut delta);
            report.solve_seconds += t2.elapsed().as_secs_f64();
            if let Some(k) = delta.iter().position(|v| !v.is_finite()) {
                let d = sys.free[k];
                let field = if d < 2 * n { "velocity" } else { "pressure" };
                return Err(fail(field, "is not finite after the linear solve".into()));
            }
            let sol: Vec<f64> = x_free.iter().zip(&delta).map(|(a, b)| a + b).collect();
            sys.expand(&sol, g, &mut x);
            step_length = 1.0;
            correction = delta;
        }
        unreachable!("the loop returns at it == max_it")
    }

    /// The momentum's velocity block for the advecting field (ux, uy),
    /// given per node, on the pattern: rho int w_a (u . grad w_b), and with
    /// momentum SUPG the streamline test functions tau (u . grad w_a)
    /// applied to the strong operator rho (rate w_b + u . grad w_b) -
    /// mu lap w_b, to the pressure gradient and to the loads. `rate` is
    /// a0 / dt (0 when steady).
    ///
    /// The lumped penalty is left out of the strong residual: it has no
    /// pointwise form, and where it acts the advecting velocity is the
    /// solid's (micrometres per second), whose tau |u| / h is below 1e-3.
    /// In cells a solid face cuts, the flowing water's SUPG term then
    /// misses the penalty force; a grid fitted to the faces has none.
    fn advection(&self, ux: &[f64], uy: &[f64], rate: f64) -> Advection {
        let s = &self.space;
        let mat = &self.config.material;
        let (rho, mu) = (mat.density, mat.viscosity);
        // Galerkin alone assembles one block, not four: the Picard loop
        // reassembles it every iteration.
        if !self.config.solver.momentum_supg {
            let [node] = s.assemble_blocks(|ci| {
                let (c, g, r) = (&s.cells[ci], &s.geometry[ci], s.reference(ci));
                let mut k = [0.0; NN * NN];
                for q in 0..r.n_points {
                    let w = advecting_velocity(r, c, q, ux, uy);
                    for b in 0..r.n_nodes {
                        let adv =
                            rho * g.jxw[q] * (w[0] * g.grad[q][b][0] + w[1] * g.grad[q][b][1]);
                        for a in 0..r.n_nodes {
                            k[a * NN + b] += r.shape[q][a] * adv;
                        }
                    }
                }
                [k]
            });
            return Advection {
                node,
                streamline: None,
            };
        }
        let nu = mu / rho;
        let [node, mass, grad_x, grad_y] = s.assemble_blocks(|ci| {
            let (c, g, r) = (&s.cells[ci], &s.geometry[ci], s.reference(ci));
            let (nn, np) = (r.n_nodes, r.n_pressure);
            let mut k = [[0.0; NN * NN]; 4];
            for q in 0..r.n_points {
                let w = advecting_velocity(r, c, q, ux, uy);
                let tau = g.streamline_time(w, rate, nu);
                let jxw = g.jxw[q];
                let mut adv = [0.0; NN];
                let mut op = [0.0; NN];
                for b in 0..nn {
                    adv[b] = w[0] * g.grad[q][b][0] + w[1] * g.grad[q][b][1];
                    op[b] = rho * (rate * r.shape[q][b] + adv[b]) - mu * g.lap[q][b];
                }
                let mut pressure_grad = [[0.0; 2]; NP];
                for (v, pg) in pressure_grad.iter_mut().enumerate().take(np) {
                    for a in 0..nn {
                        for d in 0..2 {
                            pg[d] += r.pnodal[v][a] * g.grad[q][a][d];
                        }
                    }
                }
                for a in 0..nn {
                    let na = jxw * r.shape[q][a];
                    let sa = jxw * tau * adv[a];
                    for b in 0..nn {
                        k[0][a * NN + b] += na * rho * adv[b] + sa * op[b];
                        k[1][a * NN + b] += sa * r.shape[q][b];
                    }
                    for (v, pg) in pressure_grad.iter().enumerate().take(np) {
                        k[2][a * NN + v] += sa * pg[0];
                        k[3][a * NN + v] += sa * pg[1];
                    }
                }
            }
            k
        });
        Advection {
            node,
            streamline: Some(Streamline {
                mass,
                grad: [grad_x, grad_y],
            }),
        }
    }

    /// Newton's reaction blocks rho int v_a w_b d u_c / d x_d on the
    /// pattern, `[c][d]`, for the iterate (ux, uy) given per node, with
    /// v_a the test function: w_a, plus tau (u . grad w_a) with momentum
    /// SUPG. The test function's own dependence on u is left out of the
    /// Jacobian (its effect is tau times the strong residual, small near a
    /// solution); the residual stays the exact nonlinear one.
    fn reaction(&self, ux: &[f64], uy: &[f64], rate: f64) -> [[Vec<f64>; 2]; 2] {
        let s = &self.space;
        let mat = &self.config.material;
        let rho = mat.density;
        let nu = mat.viscosity / rho;
        let supg = self.config.solver.momentum_supg;
        let [xx, xy, yx, yy] = s.assemble_blocks(|ci| {
            let (c, g, r) = (&s.cells[ci], &s.geometry[ci], s.reference(ci));
            let nn = r.n_nodes;
            let mut k = [[0.0; NN * NN]; 4];
            for q in 0..r.n_points {
                // grad[c][d] = d u_c / d x_d at the point.
                let mut grad = [[0.0; 2]; 2];
                for a in 0..nn {
                    for d in 0..2 {
                        grad[0][d] += ux[c[a]] * g.grad[q][a][d];
                        grad[1][d] += uy[c[a]] * g.grad[q][a][d];
                    }
                }
                let w = advecting_velocity(r, c, q, ux, uy);
                let tau = if supg {
                    g.streamline_time(w, rate, nu)
                } else {
                    0.0
                };
                for a in 0..nn {
                    let streamline = tau * (w[0] * g.grad[q][a][0] + w[1] * g.grad[q][a][1]);
                    let va = rho * (r.shape[q][a] + streamline) * g.jxw[q];
                    for b in 0..nn {
                        let vab = va * r.shape[q][b];
                        for (block, kb) in k.iter_mut().enumerate() {
                            kb[a * NN + b] += vab * grad[block / 2][block % 2];
                        }
                    }
                }
            }
            k
        });
        [[xx, xy], [yx, yy]]
    }

    fn remove_mean_pressure(&self, p: &mut [f64]) {
        let s = &self.space;
        let mut integral = 0.0;
        for (ci, (c, g)) in s.cells.iter().zip(&s.geometry).enumerate() {
            let r = s.reference(ci);
            for q in 0..r.n_points {
                let v: f64 = (0..r.n_pressure)
                    .map(|a| r.pshape[q][a] * p[s.pressure_index[c[a]]])
                    .sum();
                integral += v * g.jxw[q];
            }
        }
        let mean = integral / self.domain_area;
        p.iter_mut().for_each(|v| *v -= mean);
    }

    /// The cells mostly inside the solid (mean solid fraction of their
    /// nodes above a half), where the energy's strong residual misses the
    /// penalty's heat: discontinuity capturing leaves them alone. A water
    /// cell beside a face on a grid line has its face nodes penalised
    /// (fraction about a half) and the rest free, so it stays in.
    fn solid_cells(&self, node_penalty: &PenaltyData, penalty: &PenaltyData) -> Vec<bool> {
        let s = &self.space;
        if !penalty.thermal || !self.config.solver.discontinuity_capturing {
            return vec![false; s.cells.len()];
        }
        let fraction = self.solid_fraction_with(node_penalty);
        s.cell_nodes
            .iter()
            .enumerate()
            .map(|(ci, c)| {
                let nn = s.reference(ci).n_nodes;
                (0..nn).map(|a| fraction[c[a]]).sum::<f64>() > 0.5 * nn as f64
            })
            .collect()
    }

    /// Per cell, the part of its heat storage the fluid keeps: None (all)
    /// unless `[overlap] heat_storage = false`, then 1 - chi_c with chi_c
    /// the cell's solid fraction: on Quad9 its centre node's (whose
    /// function lies in the cell), on Tri6 the mean of its nodes', zero at
    /// nodes without penalty. The fractions are the coupling's
    /// (`set_solid_fraction`, before the step) or, standalone, this step's
    /// weight / point_integral. Scaling the cell's
    /// consistent mass keeps the storage positive semidefinite; a lumped
    /// removal (rho c w_i off the diagonal) leaves modes with negative net
    /// capacity where water stores more heat than the rock: measured to
    /// grow without bound at dt = 0.025 s on cases/rock_face.
    fn stored_heat_fraction(
        &self,
        node_penalty: &PenaltyData,
        penalty: &PenaltyData,
    ) -> Option<Vec<f64>> {
        if self.config.overlap.heat_storage || !penalty.thermal {
            return None;
        }
        let fraction = self.solid_fraction_with(node_penalty);
        // A dof the penalty leaves free (`min_solid_fraction`) is real
        // fluid: its cell keeps its storage.
        let dof = &self.space.dof_of_node;
        let chi = |node: usize| {
            if penalty.weight[dof[node]] > 0.0 {
                fraction[node].clamp(0.0, 1.0)
            } else {
                0.0
            }
        };
        Some(
            self.space
                .cell_nodes
                .iter()
                .enumerate()
                .map(|(ci, c)| {
                    let nn = self.space.reference(ci).n_nodes;
                    let chi_c = if nn == 9 {
                        chi(c[8])
                    } else {
                        (0..nn).map(|a| chi(c[a])).sum::<f64>() / nn as f64
                    };
                    1.0 - chi_c
                })
                .collect(),
        )
    }

    /// The prescribed heat flux into the fluid at time `t` as nodal loads
    /// (W, or W/m in 2D), on the Line3 facets of heat-flux boundaries.
    fn heat_flux_load(&self, t: f64) -> Vec<f64> {
        let s = &self.space;
        let mut load = vec![0.0; s.n_dofs];
        let (gx, gw) = (
            [-(0.6f64).sqrt(), 0.0, (0.6f64).sqrt()],
            [5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0],
        );
        for &(nodes, e) in &self.heat_flux {
            let p: Vec<[f64; 3]> = nodes.iter().map(|&v| s.mesh.points[v]).collect();
            for (xi, w) in gx.iter().zip(gw) {
                let nv = [0.5 * xi * (xi - 1.0), 0.5 * xi * (xi + 1.0), 1.0 - xi * xi];
                let dn = [xi - 0.5, xi + 0.5, -2.0 * xi];
                let mut x = [0.0; 3];
                let mut tangent = [0.0; 2];
                for a in 0..3 {
                    for d in 0..2 {
                        x[d] += nv[a] * p[a][d];
                        tangent[d] += dn[a] * p[a][d];
                    }
                }
                let ds = (tangent[0] * tangent[0] + tangent[1] * tangent[1]).sqrt();
                let qv = self.exprs[e].eval(x, t);
                for a in 0..3 {
                    load[s.dof_of_node[nodes[a]]] += w * ds * qv * nv[a];
                }
            }
        }
        load
    }

    /// The step's heat balance, summed over the domain from the solution
    /// (all rates in W, or W/m in 2D):
    ///
    /// - stored: rho c (the stored fraction) times the time scheme's rate
    ///   (a0 T - history) / dt;
    /// - boundary: what the prescribed temperatures and heat fluxes let in
    ///   (the consistent reaction: the energy equation summed over all its
    ///   rows, prescribed ones included, minus the other terms) plus the
    ///   advection through the boundary, -∮ rho c (u·n) T = -∫ rho c (u·∇T
    ///   + T div u) by the divergence theorem;
    /// - source: the viscous dissipation;
    /// - exchanged: minus the penalty heat given to the solid (`penalty_heat`
    ///   per dof, W/m^3, zero where a boundary condition prescribes the
    ///   temperature).
    ///
    /// What the equation does not conserve remains: ∫ rho c (T - T_ref)
    /// div u, the heat of the volume a not exactly solenoidal discrete
    /// velocity makes.
    #[allow(clippy::too_many_arguments)]
    fn heat_balance(
        &self,
        dt: f64,
        a0: f64,
        velocity: &[f64],
        t_hist: &[f64],
        temperature: &[f64],
        penalty: &PenaltyData,
        penalty_heat: &[f64],
        interface_flux: &[f64],
        stored: Option<&[f64]>,
    ) -> HeatBalance {
        let s = &self.space;
        let mat = &self.config.material;
        let rc = mat.density * mat.specific_heat;
        let mu = mat.viscosity;
        let m = a0 / dt;
        let dissipation = self.config.solver.viscous_dissipation;
        let t_ref = self.reference_temperature;
        // Per cell: storage, advection u·∇T, (T - T_ref) div u and dissipation.
        let totals: [f64; 4] = s
            .cells
            .par_iter()
            .enumerate()
            .map(|(ci, c)| {
                let r = s.reference(ci);
                let rc_stored = rc * stored.map_or(1.0, |f| f[ci]);
                let mut out = [0.0; 4];
                for p in self.energy_points(ci) {
                    let (mut w, mut t, mut hq) = ([0.0; 2], 0.0, 0.0);
                    let mut grad_t = [0.0; 2];
                    let mut grad_u = [[0.0; 2]; 2];
                    for a in 0..r.n_nodes {
                        let na = p.shape[a];
                        let (ua, va) = (velocity[2 * c[a]], velocity[2 * c[a] + 1]);
                        w[0] += na * ua;
                        w[1] += na * va;
                        t += na * temperature[c[a]];
                        hq += na * t_hist[c[a]];
                        for d in 0..2 {
                            grad_t[d] += temperature[c[a]] * p.grad[a][d];
                            grad_u[0][d] += ua * p.grad[a][d];
                            grad_u[1][d] += va * p.grad[a][d];
                        }
                    }
                    let jxw = p.jxw;
                    out[0] += jxw * rc_stored * (m * t - hq);
                    out[1] += jxw * rc * (w[0] * grad_t[0] + w[1] * grad_t[1]);
                    out[2] += jxw * rc * (t - t_ref) * (grad_u[0][0] + grad_u[1][1]);
                    if dissipation {
                        let shear = grad_u[0][1] + grad_u[1][0];
                        out[3] += jxw
                            * 2.0
                            * mu
                            * (grad_u[0][0] * grad_u[0][0]
                                + grad_u[1][1] * grad_u[1][1]
                                + 0.5 * shear * shear);
                    }
                }
                out
            })
            .reduce(|| [0.0; 4], |a, b| std::array::from_fn(|k| a[k] + b[k]));
        let [storage, advection, dilatation, dissipated] = totals;
        if tracing::enabled!(tracing::Level::DEBUG) {
            let (div_int, div_abs): (f64, f64) = s
                .cells
                .iter()
                .zip(&s.geometry)
                .enumerate()
                .map(|(ci, (c, g))| {
                    let r = s.reference(ci);
                    let mut out = (0.0, 0.0);
                    for q in 0..r.n_points {
                        let mut d = 0.0;
                        for a in 0..r.n_nodes {
                            d += velocity[2 * c[a]] * g.grad[q][a][0]
                                + velocity[2 * c[a] + 1] * g.grad[q][a][1];
                        }
                        out.0 += g.jxw[q] * d;
                        out.1 += g.jxw[q] * d.abs();
                    }
                    out
                })
                .fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
            tracing::debug!(
                "fluid heat balance: storage {storage:.6e} W, advection {advection:.6e} W, \
                 rho c T div u {dilatation:.6e} W; div u integral {div_int:.3e}, |div u| integral {div_abs:.3e} m^2/s"
            );
        }
        // The heat given to the solid, w_i q_i summed; a prescribed dof's
        // penalty is not heat anyone receives (its equation is replaced).
        let interface_heat: f64 = match &self.cut {
            Some(cut) => cut
                .interface
                .iter()
                .zip(interface_flux)
                .map(|(p, f)| p.point.jxw * f)
                .sum(),
            None => 0.0,
        };
        let penalty_reported: f64 = penalty
            .weight
            .iter()
            .zip(penalty_heat)
            .map(|(w, q)| w * q)
            .sum::<f64>()
            + interface_heat;
        // The energy equation summed over its rows: storage + advection +
        // penalty - dissipation = the heat flux and the reaction at
        // prescribed temperatures (conduction's rows sum to zero): what the
        // boundary lets in by conduction.
        let conducted = storage + advection + penalty_reported - dissipated;
        HeatBalance {
            stored: storage,
            boundary: conducted - advection - dilatation,
            source: dissipated,
            exchanged: -penalty_reported,
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn solve_energy(
        &self,
        step: u64,
        t_new: f64,
        dt: f64,
        a0: f64,
        velocity: &[f64],
        t_hist: &[f64],
        penalty: &PenaltyData,
        stored: Option<&[f64]>,
        solid_cell: &[bool],
    ) -> Result<Departure, FluidError> {
        let s = &self.space;
        let n = s.n_dofs;
        let mat = &self.config.material;
        let rc = mat.density * mat.specific_heat;
        let k_cond = mat.conductivity;
        let kappa = k_cond / rc;
        let mu = mat.viscosity;
        let eps = self.config.penalty_relaxation_time;
        let m = a0 / dt;
        let supg = self.config.solver.supg;
        let dissipation = self.config.solver.viscous_dissipation;
        // The matrix and load of the energy equation; with `predicted`
        // (a first solution of this step) the conductivity gains the
        // discontinuity-capturing k_dc from that solution's residual.
        let assemble = |predicted: Option<&[f64]>| -> (Vec<f64>, Vec<f64>) {
            let locals: Vec<([f64; NN * NN], [f64; NN])> = s
                .cells
                .par_iter()
                .zip(&s.geometry)
                .enumerate()
                .map(|(ci, (c, g))| {
                    let r = s.reference(ci);
                    let nn = r.n_nodes;
                    // rho c of the heat this cell stores (all of it unless the
                    // overlap's storage is left to the solid).
                    let rc_stored = rc * stored.map_or(1.0, |f| f[ci]);
                    let mut k = [0.0; NN * NN];
                    let mut f = [0.0; NN];
                    for p in self.energy_points(ci) {
                        let (mut wx, mut wy, mut hq) = (0.0, 0.0, 0.0);
                        let mut grad_u = [[0.0; 2]; 2];
                        for a in 0..nn {
                            let na = p.shape[a];
                            let (ua, va) = (velocity[2 * c[a]], velocity[2 * c[a] + 1]);
                            wx += na * ua;
                            wy += na * va;
                            hq += na * t_hist[c[a]];
                            for d in 0..2 {
                                grad_u[0][d] += ua * p.grad[a][d];
                                grad_u[1][d] += va * p.grad[a][d];
                            }
                        }
                        // sigma : grad u = 2 mu eps(u) : eps(u).
                        let source = if dissipation {
                            let shear = grad_u[0][1] + grad_u[1][0];
                            2.0 * mu
                                * (grad_u[0][0] * grad_u[0][0]
                                    + grad_u[1][1] * grad_u[1][1]
                                    + 0.5 * shear * shear)
                        } else {
                            0.0
                        };
                        let tau = if supg {
                            g.streamline_time([wx, wy], m, kappa)
                        } else {
                            0.0
                        };
                        let jxw = p.jxw;
                        let mut op = [0.0; NN];
                        for b in 0..nn {
                            let gb = p.grad[b];
                            // rho c (m N_b + w . grad N_b) - k lap N_b
                            op[b] = rc_stored * m * p.shape[b] + rc * (wx * gb[0] + wy * gb[1])
                                - k_cond * p.lap[b];
                        }
                        let load = rc_stored * hq + source;
                        let k_dc = match predicted {
                            Some(t) if !solid_cell[ci] => {
                                let mut residual = -load;
                                let mut grad_t = [0.0; 2];
                                for b in 0..nn {
                                    let tb = t[c[b]];
                                    residual += op[b] * tb;
                                    grad_t[0] += p.grad[b][0] * tb;
                                    grad_t[1] += p.grad[b][1] * tb;
                                }
                                discontinuity_conductivity(g, residual, grad_t)
                            }
                            _ => 0.0,
                        };
                        let k_total = k_cond + k_dc;
                        for a in 0..nn {
                            let na = p.shape[a];
                            let ga = p.grad[a];
                            let sa = tau * (wx * ga[0] + wy * ga[1]);
                            f[a] += jxw * (na + sa) * load;
                            for b in 0..nn {
                                let gb = p.grad[b];
                                let galerkin = na
                                    * (rc_stored * m * p.shape[b] + rc * (wx * gb[0] + wy * gb[1]))
                                    + k_total * (ga[0] * gb[0] + ga[1] * gb[1]);
                                k[a * NN + b] += jxw * (galerkin + sa * op[b]);
                            }
                        }
                    }
                    // The interface condition T = T_s by its penalty beta.
                    if let Some(cut) = &self.cut {
                        for &i in &cut.cell_interface[ci] {
                            let ip = &cut.interface[i];
                            let bw = ip.beta * ip.point.jxw;
                            let ts = self.interface_temperature[i];
                            for a in 0..nn {
                                let na = ip.point.shape[a];
                                f[a] += bw * na * ts;
                                for b in 0..nn {
                                    k[a * NN + b] += bw * na * ip.point.shape[b];
                                }
                            }
                        }
                    }
                    (k, f)
                })
                .collect();
            let mut values = vec![0.0; s.pattern.nnz()];
            let mut b = vec![0.0; n];
            for (ci, ((pos, c), (k, f))) in s
                .cell_positions
                .iter()
                .zip(&s.cells)
                .zip(&locals)
                .enumerate()
            {
                let nn = s.reference(ci).n_nodes;
                for a in 0..nn {
                    for bb in 0..nn {
                        values[pos[a * NN + bb]] += k[a * NN + bb];
                    }
                    b[c[a]] += f[a];
                }
            }
            (values, b)
        };
        // The load that does not depend on the assembly: the heat flux into
        // the fluid on Line3 facets.
        let boundary_load = self.heat_flux_load(t_new);
        let diag: Vec<f64> = if penalty.thermal {
            penalty.weight.iter().map(|w| rc * w / eps).collect()
        } else {
            vec![0.0; n]
        };
        let g = self.fixed_values(&self.temperature_fixed, t_new);
        // The unknown is the departure theta = T - base from a base that is
        // the target T~ where the penalty acts (the prescribed value at
        // prescribed dofs, the last temperature elsewhere). There theta is
        // eps q / (rho c): about 1e-7 K under a 1e5 W/m^3 heat density at
        // eps = 1e-6 s, far below the 6e-14 K resolution of a 300 K number,
        // so q = rho c theta / eps is exact to theta's own precision, where
        // rho c (T - T~) / eps would carry T's rounding times 4e12 (relative
        // noise 1e-6 on benchmark 3.1, which the coupling's residual then
        // cannot get below). The penalty drops out of the right-hand side:
        // D (T~ - base) = 0.
        let mut base: Vec<f64> = (0..n)
            .map(|i| {
                if diag[i] > 0.0 {
                    penalty.temperature[i]
                } else {
                    self.state.temperature[i]
                }
            })
            .collect();
        for (&d, &v) in self.energy.fixed.iter().zip(&g) {
            base[d] = v;
        }
        let theta_fixed = vec![0.0; g.len()];
        let solve = |(values, b): (Vec<f64>, Vec<f64>)| -> Result<Departure, FluidError> {
            let base_load = pattern_mul(s, &values, &base);
            let b: Vec<f64> = (0..n)
                .map(|i| b[i] + boundary_load[i] - base_load[i])
                .collect();
            let blocks = Blocks {
                node: &values,
                diag: &diag,
                div: [&[], &[]],
                reaction: None,
                streamline_grad: None,
                grad_div: None,
            };
            let sys = &self.energy;
            let values = sys.values(&blocks);
            let rhs = sys.reduced_rhs(&blocks, &b, &theta_fixed);
            let lu = sys
                .factor(&values, self.retired_energy_lu.take())
                .map_err(|reason| FluidError::Solve {
                    step,
                    time: t_new,
                    field: "energy",
                    reason,
                })?;
            let mut sol = rhs.clone();
            lu.solve_in_place(&mut sol);
            // One step of iterative refinement: the penalty rows are 1/eps
            // larger than the conduction rows, and refinement brings each row's
            // residual down to its own scale.
            let mut delta = sys.residual(&values, &rhs, &sol);
            lu.solve_in_place(&mut delta);
            sol.iter_mut().zip(&delta).for_each(|(x, d)| *x += d);
            self.retired_energy_lu.put(lu);
            if sol.iter().any(|v| !v.is_finite()) {
                return Err(FluidError::Diverged {
                    step,
                    time: t_new,
                    field: "temperature",
                    reason: "is not finite after the linear solve".into(),
                });
            }
            let mut theta = vec![0.0; n];
            sys.expand(&sol, &theta_fixed, &mut theta);
            Ok(Departure {
                temperature: base.iter().zip(&theta).map(|(b, t)| b + t).collect(),
                theta,
            })
        };
        let predicted = solve(assemble(None))?;
        if !self.config.solver.discontinuity_capturing {
            return Ok(predicted);
        }
        // One corrector with the conductivity the predictor's residual asks
        // for: deterministic, twice the energy's cost, and no nonlinear
        // iteration whose convergence would need judging.
        solve(assemble(Some(&predicted.temperature)))
    }
}

/// The energy's solution and its departure from the penalty's target.
struct Departure {
    /// Per dof, K.
    temperature: Vec<f64>,
    /// T - T~ where the penalty acts (and T - base elsewhere), K, to the
    /// precision of the departure itself.
    theta: Vec<f64>,
}

/// Isotropic discontinuity-capturing conductivity (W/(m K)) at a point where
/// a solution has strong residual `residual` (W/m^3) and gradient `grad_t`:
/// k_dc = alpha h |R| / (2 |grad T|) (Codina 1993, with alpha = 0.7 his
/// value for linear elements), h half the cell length along grad T (two
/// node spacings per second-order cell). Zero where the residual is: a
/// solution the space holds gets none, so the method stays consistent.
fn discontinuity_conductivity(g: &CellGeometry, residual: f64, grad_t: [f64; 2]) -> f64 {
    const ALPHA: f64 = 0.7;
    let slope = (grad_t[0] * grad_t[0] + grad_t[1] * grad_t[1]).sqrt();
    if slope == 0.0 || residual == 0.0 {
        return 0.0;
    }
    let h = 0.5 * g.length_along([grad_t[0] / slope, grad_t[1] / slope]);
    0.5 * ALPHA * h * residual.abs() / slope
}

/// The momentum's per-iteration blocks ([`FluidSolver::advection`]).
struct Advection {
    /// Convection (and SUPG's streamline terms) of the velocity block.
    node: Vec<f64>,
    streamline: Option<Streamline>,
}

/// Momentum SUPG's blocks besides the velocity block.
struct Streamline {
    /// int tau (u . grad w_a) w_b: tests the nodal loads.
    mass: Vec<f64>,
    /// int tau (u . grad w_a) d psi_q / d x_c at (a, q), per component.
    grad: [Vec<f64>; 2],
}

/// The advecting velocity (ux, uy), given per dof, at quadrature point `q`
/// of a cell with dofs `c`.
fn advecting_velocity(
    r: &Reference,
    c: &[usize; NN],
    q: usize,
    ux: &[f64],
    uy: &[f64],
) -> [f64; 2] {
    let mut w = [0.0; 2];
    for a in 0..r.n_nodes {
        w[0] += r.shape[q][a] * ux[c[a]];
        w[1] += r.shape[q][a] * uy[c[a]];
    }
    w
}

/// Matrix on the node pattern times a vector (the pattern is symmetric, so
/// column storage works for rows too).
fn pattern_mul(s: &Space, values: &[f64], x: &[f64]) -> Vec<f64> {
    let p = &s.pattern;
    (0..s.n_dofs)
        .into_par_iter()
        .map(|i| {
            (p.col_ptr[i]..p.col_ptr[i + 1])
                .map(|k| values[s.transpose[k]] * x[p.row_idx[k]])
                .sum()
        })
        .collect()
}

/// [lowest, highest] of `values`.
fn bounds(values: &[f64]) -> (f64, f64) {
    widen((f64::INFINITY, f64::NEG_INFINITY), values)
}

/// `b` widened to include `values`.
fn widen(b: (f64, f64), values: &[f64]) -> (f64, f64) {
    values.iter().fold(b, |(lo, hi), &v| (lo.min(v), hi.max(v)))
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// The prescribed unknowns in global order (the order ReducedSystem lists
/// them) and where each one's value comes from.
fn prescribed(slots: &[Option<Fixed>]) -> (Vec<usize>, Vec<Fixed>) {
    slots
        .iter()
        .enumerate()
        .filter_map(|(d, f)| f.map(|f| (d, f)))
        .unzip()
}

/// Mass, stiffness and the two divergence blocks on the node pattern: the
/// matrices that do not change in time.
/// Grad-div blocks gamma int d w_a / d x_c d w_b / d x_d on the node
/// pattern, `[c][d]`.
fn grad_div_blocks(space: &Space, gamma: f64) -> [[Vec<f64>; 2]; 2] {
    let [xx, xy, yx, yy] = space.assemble_blocks(|ci| {
        let (g, r) = (&space.geometry[ci], space.reference(ci));
        let mut k = [[0.0; NN * NN]; 4];
        for q in 0..r.n_points {
            let w = gamma * g.jxw[q];
            for a in 0..r.n_nodes {
                for b in 0..r.n_nodes {
                    for (block, kb) in k.iter_mut().enumerate() {
                        kb[a * NN + b] += w * g.grad[q][a][block / 2] * g.grad[q][b][block % 2];
                    }
                }
            }
        }
        k
    });
    [[xx, xy], [yx, yy]]
}

fn constant_matrices(space: &Space) -> (Vec<f64>, Vec<f64>, [Vec<f64>; 2]) {
    let nnz = space.pattern.nnz();
    let mut mass = zeros_written(nnz);
    let mut stiffness = zeros_written(nnz);
    let mut div = [zeros_written(nnz), zeros_written(nnz)];
    let locals: Vec<ConstantLocals> = space
        .geometry
        .par_iter()
        .enumerate()
        .map(|(ci, g)| {
            let r = space.reference(ci);
            let (nn, np) = (r.n_nodes, r.n_pressure);
            let mut m = [0.0; NN * NN];
            let mut k = [0.0; NN * NN];
            let mut d = [[0.0; NP * NN]; 2];
            for q in 0..r.n_points {
                let w = g.jxw[q];
                for a in 0..nn {
                    for b in 0..nn {
                        m[a * NN + b] += w * r.shape[q][a] * r.shape[q][b];
                        k[a * NN + b] += w
                            * (g.grad[q][a][0] * g.grad[q][b][0]
                                + g.grad[q][a][1] * g.grad[q][b][1]);
                    }
                }
                for a in 0..np {
                    for b in 0..nn {
                        for c in 0..2 {
                            d[c][a * NN + b] -= w * r.pshape[q][a] * g.grad[q][b][c];
                        }
                    }
                }
            }
            (m, k, d)
        })
        .collect();
    for (ci, (pos, (m, k, d))) in space.cell_positions.iter().zip(&locals).enumerate() {
        let r = space.reference(ci);
        for a in 0..r.n_nodes {
            for b in 0..r.n_nodes {
                let e = a * NN + b;
                mass[pos[e]] += m[e];
                stiffness[pos[e]] += k[e];
            }
        }
        // Pressure rows are the vertex nodes, the first local nodes.
        for a in 0..r.n_pressure {
            for b in 0..r.n_nodes {
                let e = a * NN + b;
                for c in 0..2 {
                    div[c][pos[e]] += d[c][e];
                }
            }
        }
    }
    (mass, stiffness, div)
}
