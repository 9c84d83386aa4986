//! Configuration of the fluid solver (the `[fluid]` part a coupled run also
//! uses) and of a standalone run (`tfsi-fluid run fluid.toml`).
//!
//! ```toml
//! penalty_relaxation_time = 1e-6     # s, the penalty's epsilon
//! [material]
//! density = 1000.0                   # kg/m^3
//! viscosity = 1e-3                   # Pa s (dynamic)
//! specific_heat = 4200.0             # J/(kg K)
//! conductivity = 0.6                 # W/(m K)
//! [time]
//! scheme = "bdf2"                    # "euler" | "bdf2" | "steady"
//! [boundary.left]
//! velocity = ["100 * 5 * (1e-3 - y) * y", 0]
//! temperature = 550
//! [boundary.right]
//! outflow = true                     # do-nothing: (mu grad u - p I) n = 0
//! [boundary.top]
//! no_slip = true
//! heat_flux = 0                      # W/m^2 into the fluid
//! ```
//!
//! `[overlap] heat_storage = false` takes the heat storage of the water the
//! penalty pins to a solid out of the fluid's equation, leaving it to the
//! solid (docs/coupling.md, heat storage in the overlap).
//!
//! Boundaries the config does not mention are no-slip walls and insulated.
//! `periodic = ["left", "right"]` identifies two boundaries instead.

use std::collections::BTreeMap;

use serde::Deserialize;
use tfsi_mesh::Expr;

/// Fluid material properties (SI).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// kg/m^3
    pub density: f64,
    /// Dynamic viscosity, Pa s.
    pub viscosity: f64,
    /// J/(kg K)
    pub specific_heat: f64,
    /// W/(m K)
    pub conductivity: f64,
}

/// Time discretisation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Scheme {
    /// Implicit (backward) Euler, first order.
    Euler,
    /// Variable-step BDF2, second order (the first step is implicit Euler).
    #[default]
    Bdf2,
    /// No time derivative: each `advance` solves the steady problem with
    /// the boundary data at the new time.
    Steady,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct TimeSettings {
    #[serde(default)]
    pub scheme: Scheme,
}

/// Nonlinear (Picard) iteration and safety limits.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSettings {
    /// Most nonlinear (Picard or Newton) iterations per step.
    pub max_nonlinear_iterations: usize,
    /// How the convection term is linearised in each nonlinear iteration.
    pub linearisation: Linearisation,
    /// Converged when the nonlinear residual is below this fraction of the
    /// right-hand side's norm.
    pub nonlinear_tolerance: f64,
    /// A residual this many times larger than the first one means divergence.
    pub divergence_factor: f64,
    /// Refactor the momentum matrix when a Picard iteration reduces the
    /// residual by less than this factor (otherwise the last LU is reused).
    pub refactor_ratio: f64,
    /// Start each step's chord iteration from the previous step's momentum
    /// factorisation (refactorised when it does not reduce the residual
    /// fast enough).
    pub reuse_factorisation: bool,
    /// Start a repeated step (a coupling iteration after the first) from
    /// the last attempt's velocity, pressure and factors instead of the
    /// extrapolation from the past steps. The result then depends on the
    /// earlier attempts within the nonlinear tolerance, not bitwise; off
    /// by default for that reason.
    pub warm_start: bool,
    /// Streamline-upwind Petrov-Galerkin stabilisation of the energy
    /// equation (needed at high Péclet numbers).
    pub supg: bool,
    /// SUPG stabilisation of the momentum equations (for cell Reynolds
    /// numbers far above 1). Residual-based, so consistent: the Poiseuille
    /// and Couette solutions stay exact. Off by default so that the
    /// benchmarks' documented results keep their method.
    pub momentum_supg: bool,
    /// Isotropic discontinuity capturing in the energy equation: a second
    /// solve of each step with the conductivity raised where the first
    /// solution's strong residual is large against its gradient (layers
    /// the cells do not resolve, where SUPG's second-order solution over-
    /// and undershoots). Off by default.
    pub discontinuity_capturing: bool,
    /// Include sigma : grad u = 2 mu eps(u) : eps(u) as a heat source.
    pub viscous_dissipation: bool,
    /// Grad-div stabilisation gamma int (div u)(div v) in the momentum
    /// equations (Pa s; 0 = off). Consistent (zero for a solenoidal
    /// velocity); it makes the Taylor-Hood velocity closer to pointwise
    /// solenoidal, whose divergence the energy's advective form otherwise
    /// turns into heat.
    pub grad_div: f64,
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            max_nonlinear_iterations: 50,
            linearisation: Linearisation::Picard,
            nonlinear_tolerance: 1e-9,
            divergence_factor: 1e8,
            refactor_ratio: 0.5,
            reuse_factorisation: true,
            warm_start: false,
            supg: true,
            momentum_supg: false,
            discontinuity_capturing: false,
            viscous_dissipation: true,
            grad_div: 0.0,
        }
    }
}

/// The momentum equation's nonlinear iteration. Both converge to the same
/// discrete solution (the residual is the full nonlinear one); they differ
/// in the correction's matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Linearisation {
    /// Oseen: advect with the current iterate, (u_k . grad) u. Contracts
    /// linearly, at a rate that degrades as dt |grad u| grows.
    #[default]
    Picard,
    /// Newton: adds (u . grad) u_k, the convection's full Jacobian, so the
    /// velocity components are coupled (a larger LU); converges
    /// quadratically near the solution.
    Newton,
}

/// Conditions on one boundary tag. At most one velocity condition and at
/// most one thermal condition.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct BoundaryCondition {
    /// Prescribed velocity (expressions of x, y, z, t).
    pub velocity: Option<[Expr; 2]>,
    /// u = 0.
    #[serde(default)]
    pub no_slip: bool,
    /// Do-nothing outflow, (mu grad u - p I) n = 0.
    #[serde(default)]
    pub outflow: bool,
    /// Prescribed temperature, K.
    pub temperature: Option<Expr>,
    /// Heat flux into the fluid, W/m^2 (k dT/dn with n the outward normal).
    pub heat_flux: Option<Expr>,
}

/// What a boundary does to the velocity, after validation.
#[derive(Debug, Clone)]
pub enum VelocityCondition {
    Prescribed([Expr; 2]),
    NoSlip,
    Outflow,
}

/// What a boundary does to the temperature, after validation.
#[derive(Debug, Clone)]
pub enum ThermalCondition {
    Temperature(Expr),
    HeatFlux(Expr),
    Insulated,
}

impl BoundaryCondition {
    /// The velocity and thermal conditions, or a message saying what clashes.
    pub fn resolve(&self) -> Result<(VelocityCondition, ThermalCondition), String> {
        let n_vel =
            self.velocity.is_some() as usize + self.no_slip as usize + self.outflow as usize;
        if n_vel > 1 {
            return Err(
                "give at most one of `velocity`, `no_slip = true`, `outflow = true`".to_string(),
            );
        }
        if self.temperature.is_some() && self.heat_flux.is_some() {
            return Err("give at most one of `temperature` and `heat_flux`".to_string());
        }
        let v = match (&self.velocity, self.outflow) {
            (Some(v), _) => VelocityCondition::Prescribed(v.clone()),
            (None, true) => VelocityCondition::Outflow,
            // no_slip = true, or nothing said: a wall.
            (None, false) => VelocityCondition::NoSlip,
        };
        let t = match (&self.temperature, &self.heat_flux) {
            (Some(t), _) => ThermalCondition::Temperature(t.clone()),
            (None, Some(q)) => ThermalCondition::HeatFlux(q.clone()),
            (None, None) => ThermalCondition::Insulated,
        };
        Ok((v, t))
    }
}

/// Initial fields (expressions of x, y, z; t is the start time).
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct InitialConditions {
    #[serde(default)]
    pub velocity: [Expr; 2],
    #[serde(default)]
    pub temperature: Expr,
}

/// The fluid where it overlaps a solid (fictitious-domain coupling).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OverlapSettings {
    /// Whether the fluid the thermal penalty pins to the solid stores heat.
    /// With `true` (the paper's formulation) both participants store it
    /// there, so the overlap holds rho_s c_s + rho_f c_f per volume; `false`
    /// scales each cell's heat storage by its uncovered fraction 1 - chi_c,
    /// so the solid's own capacity is the overlap's.
    #[serde(default = "default_heat_storage")]
    pub heat_storage: bool,
    /// `true` asks for the continuity div u = chi div u_s in the overlap, the
    /// OpenFOAM backend's remedy for a grid fitted to an expanding solid.
    /// This solver keeps div u = 0 there (its inf-sup stable pressure does not
    /// fight the penalty the same way) and refuses `true`.
    #[serde(default)]
    pub solid_dilatation: bool,
    /// How heat crosses between the fluid and the solid (see [`HeatExchange`]).
    #[serde(default)]
    pub heat_exchange: HeatExchange,
    /// `heat_exchange = "interface"`: the penalty gamma of the interface
    /// condition T_f = T_s, whose coefficient is gamma k_f / h with h the
    /// cut cell's node spacing (dimensionless). The condition's error is of
    /// order h / gamma: a contact resistance of h / (gamma k_f).
    #[serde(default = "default_interface_penalty")]
    pub interface_penalty: f64,
}

/// How heat crosses between the fluid and an immersed solid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HeatExchange {
    /// The paper's: the energy equation on the whole grid, its temperature
    /// pinned to the solid's by a volume penalty wherever the solid covers
    /// a function's support; the solid receives the penalty's reaction
    /// Bᵀ q as a volume load.
    #[default]
    Volume,
    /// Cut cells: the energy equation on the water part of each cell only,
    /// the condition T_f = T_s imposed on the solid's wetted boundary by a
    /// penalty, whose flux the solid receives as a boundary load; the
    /// water inside the solid does not conduct or store heat.
    Interface,
}

fn default_heat_storage() -> bool {
    true
}

fn default_interface_penalty() -> f64 {
    1000.0
}

impl Default for OverlapSettings {
    fn default() -> Self {
        OverlapSettings {
            heat_storage: default_heat_storage(),
            solid_dilatation: false,
            heat_exchange: HeatExchange::default(),
            interface_penalty: default_interface_penalty(),
        }
    }
}

fn default_penalty_relaxation_time() -> f64 {
    1e-6
}

/// Everything the fluid solver needs besides the mesh.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidConfig {
    pub material: Material,
    /// Gravity (m/s^2); body force rho g.
    #[serde(default)]
    pub gravity: [f64; 2],
    /// Penalty relaxation time epsilon, s (the paper's 1e-6).
    #[serde(default = "default_penalty_relaxation_time")]
    pub penalty_relaxation_time: f64,
    #[serde(default)]
    pub time: TimeSettings,
    #[serde(default)]
    pub solver: SolverSettings,
    #[serde(default)]
    pub initial: InitialConditions,
    #[serde(default)]
    pub overlap: OverlapSettings,
    /// Conditions per boundary name (or numeric tag written as text).
    #[serde(default)]
    pub boundary: BTreeMap<String, BoundaryCondition>,
    /// Periodic pair `[master, slave]`, e.g. `["left", "right"]`: the
    /// slave's nodes are the master's translated (flow periodic in x).
    pub periodic: Option<[String; 2]>,
}

impl FluidConfig {
    /// Check the numbers a person may get wrong; the message names the key.
    pub fn validate(&self) -> Result<(), String> {
        let m = &self.material;
        for (key, v) in [
            ("material.density", m.density),
            ("material.viscosity", m.viscosity),
            ("material.specific_heat", m.specific_heat),
            ("material.conductivity", m.conductivity),
            ("penalty_relaxation_time", self.penalty_relaxation_time),
            (
                "solver.nonlinear_tolerance",
                self.solver.nonlinear_tolerance,
            ),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("`{key}` must be a positive number, got {v}"));
            }
        }
        if !(self.solver.refactor_ratio > 0.0 && self.solver.refactor_ratio <= 1.0) {
            return Err(format!(
                "`solver.refactor_ratio` must be in (0, 1], got {}",
                self.solver.refactor_ratio
            ));
        }
        if self.solver.max_nonlinear_iterations == 0 {
            return Err("`solver.max_nonlinear_iterations` must be at least 1".to_string());
        }
        if self.overlap.solid_dilatation {
            return Err("`overlap.solid_dilatation = true` is the OpenFOAM backend's (its collocated pressure needs the solid's dilatation in the overlap's continuity); the built-in fluid keeps div u = 0 there: remove it".to_string());
        }
        if !(self.overlap.interface_penalty.is_finite() && self.overlap.interface_penalty > 0.0) {
            return Err(format!(
                "`overlap.interface_penalty` must be a positive number, got {}",
                self.overlap.interface_penalty
            ));
        }
        if self.overlap.heat_exchange == HeatExchange::Interface && !self.overlap.heat_storage {
            return Err("`overlap.heat_storage = false` is for `heat_exchange = \"volume\"`: with `\"interface\"` the fluid stores heat in its water part only already; remove it".to_string());
        }
        if !self.gravity.iter().all(|g| g.is_finite()) {
            return Err(format!("`gravity` must be finite, got {:?}", self.gravity));
        }
        for (name, bc) in &self.boundary {
            bc.resolve()
                .map_err(|e| format!("`boundary.{name}`: {e}"))?;
        }
        if let Some([m, s]) = &self.periodic {
            if m == s {
                return Err(format!(
                    "`periodic` needs two different boundaries, got `{m}` twice"
                ));
            }
            for b in [m, s] {
                if self.boundary.contains_key(b) {
                    return Err(format!(
                        "boundary `{b}` is periodic; remove its `[boundary.{b}]` conditions"
                    ));
                }
            }
        }
        Ok(())
    }
}

/// The penalised rigid obstacle of a standalone run:
/// `shape = "box"` with `lower`, `upper`, `shape = "disk"` with `centre`,
/// `radius`, or `shape = "polygons"` with `polygons`, a list of simple
/// polygons (each a list of [x, y] vertices) whose union is the region.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleConfig {
    pub shape: ShapeKind,
    pub lower: Option<[f64; 2]>,
    pub upper: Option<[f64; 2]>,
    pub centre: Option<[f64; 2]>,
    pub radius: Option<f64>,
    pub polygons: Option<Vec<Vec<[f64; 2]>>>,
    /// Velocity of the obstacle (expressions of x, y, z, t).
    #[serde(default)]
    pub velocity: [Expr; 2],
    /// Temperature of the obstacle; without it the obstacle exerts no
    /// thermal penalty.
    pub temperature: Option<Expr>,
    /// Sub-cells per direction for integrating the indicator (default 8).
    #[serde(default = "default_subdivisions")]
    pub subdivisions: usize,
}

fn default_subdivisions() -> usize {
    8
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ShapeKind {
    Box,
    Disk,
    Polygons,
}

impl ObstacleConfig {
    /// The region, or a message naming the missing or extra key.
    pub fn geometry(&self) -> Result<ObstacleShape, String> {
        if self.shape != ShapeKind::Polygons && self.polygons.is_some() {
            return Err("`polygons` belongs to `shape = \"polygons\"`".into());
        }
        match self.shape {
            ShapeKind::Box => {
                if self.centre.is_some() || self.radius.is_some() {
                    return Err(
                        "a box obstacle takes `lower` and `upper`, not `centre`/`radius`".into(),
                    );
                }
                let (Some(lower), Some(upper)) = (self.lower, self.upper) else {
                    return Err("a box obstacle needs `lower` and `upper`".into());
                };
                if !(upper[0] > lower[0] && upper[1] > lower[1]) {
                    return Err(format!(
                        "obstacle `upper` {upper:?} must exceed `lower` {lower:?} in x and y"
                    ));
                }
                Ok(ObstacleShape::Box { lower, upper })
            }
            ShapeKind::Disk => {
                if self.lower.is_some() || self.upper.is_some() {
                    return Err(
                        "a disk obstacle takes `centre` and `radius`, not `lower`/`upper`".into(),
                    );
                }
                let (Some(centre), Some(radius)) = (self.centre, self.radius) else {
                    return Err("a disk obstacle needs `centre` and `radius`".into());
                };
                if !(radius.is_finite() && radius > 0.0) {
                    return Err(format!("obstacle `radius` must be positive, got {radius}"));
                }
                Ok(ObstacleShape::Disk { centre, radius })
            }
            ShapeKind::Polygons => {
                if self.lower.is_some()
                    || self.upper.is_some()
                    || self.centre.is_some()
                    || self.radius.is_some()
                {
                    return Err("a polygons obstacle takes only `polygons`".into());
                }
                let Some(polygons) = &self.polygons else {
                    return Err("a polygons obstacle needs `polygons`".into());
                };
                if polygons.is_empty() {
                    return Err("`polygons` is empty".into());
                }
                for (k, p) in polygons.iter().enumerate() {
                    if p.len() < 3 {
                        return Err(format!(
                            "polygon {k} has {} vertices, at least 3 are needed",
                            p.len()
                        ));
                    }
                    if let Some(v) = p.iter().find(|v| !(v[0].is_finite() && v[1].is_finite())) {
                        return Err(format!("polygon {k}: vertex {v:?} is not finite"));
                    }
                }
                Ok(ObstacleShape::Polygons(polygons.clone()))
            }
        }
    }
}

/// A penalised region of the plane.
#[derive(Debug, Clone, PartialEq)]
pub enum ObstacleShape {
    Box {
        lower: [f64; 2],
        upper: [f64; 2],
    },
    Disk {
        centre: [f64; 2],
        radius: f64,
    },
    /// The union of simple polygons (vertices in either orientation).
    Polygons(Vec<Vec<[f64; 2]>>),
}
