//! The standalone solid config (`solid.toml`) and the parts of it the
//! coupled run reuses. Unknown keys are rejected with their name and line.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use tfsi_mesh::spec::MeshSpec;
use tfsi_mesh::Expr;

use crate::material::Material;
use crate::SolidError;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolidConfig {
    pub mesh: MeshSpec,
    pub material: Material,
    #[serde(default)]
    pub time: TimeConfig,
    /// How heat storage rho c ∫ N_i N_j enters the heat equation.
    #[serde(default)]
    pub heat_capacity: HeatCapacity,
    #[serde(default)]
    pub dirichlet: Vec<DirichletBc>,
    #[serde(default)]
    pub traction: Vec<TractionBc>,
    #[serde(default)]
    pub heat_flux: Vec<HeatFluxBc>,
    pub body_force: Option<BodyForce>,
    #[serde(default)]
    pub initial: InitialConditions,
    /// Corrections for a solid immersed in a fictitious-domain fluid.
    pub overlap: Option<OverlapCorrection>,
    #[serde(default)]
    pub output: OutputConfig,
}

/// How time enters the equations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Analysis {
    /// Newmark (beta 1/4, gamma 1/2) for momentum, implicit Euler for heat.
    #[default]
    Transient,
    /// No inertia; implicit Euler for heat (the rate term uses (d - d_n)/dt).
    QuasiStatic,
    /// No inertia, no heat capacity: one steady thermo-elastic solve per step.
    Steady,
}

/// Discretisation of the heat capacity matrix.
///
/// `consistent` (the default) integrates rho c N_i N_j exactly; its
/// off-diagonal entries are positive, so a sudden cold boundary or heat sink
/// on a cell thinner than one step's heated skin, sqrt(kappa dt), pushes
/// the neighbouring nodes the wrong way (over- and undershoots: no discrete
/// maximum principle). `lumped` puts each cell's row sums on the diagonal
/// (for 6-node triangles, whose vertex rows sum to zero, the diagonal scaled
/// to the cell's total instead: the HRZ lumping, identical to the row sum
/// for linear and tensor-product elements); with implicit Euler and a
/// conduction matrix with non-positive off-diagonals the step then keeps
/// every temperature within the bounds of the data. The default stays
/// `consistent` so that runs made before the option existed reproduce;
/// coupled cases with penalty heat loads on thin cells should use `lumped`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum HeatCapacity {
    #[default]
    Consistent,
    Lumped,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeConfig {
    #[serde(default)]
    pub analysis: Analysis,
    /// s
    pub dt: f64,
    /// s
    pub end_time: f64,
    #[serde(default = "newmark_beta")]
    pub newmark_beta: f64,
    #[serde(default = "newmark_gamma")]
    pub newmark_gamma: f64,
}

fn newmark_beta() -> f64 {
    0.25
}
fn newmark_gamma() -> f64 {
    0.5
}

impl Default for TimeConfig {
    fn default() -> Self {
        TimeConfig {
            analysis: Analysis::Steady,
            dt: 1.0,
            end_time: 1.0,
            newmark_beta: newmark_beta(),
            newmark_gamma: newmark_gamma(),
        }
    }
}

/// Prescribed values on one boundary or at one node; any subset of the
/// components.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DirichletBc {
    /// Where: every node of a named boundary, or
    pub boundary: Option<String>,
    /// the mesh node at this position (m; one coordinate per dimension):
    /// a corner pin is the usual way to remove rigid motion.
    pub point: Option<Vec<f64>>,
    /// Displacement components (m).
    pub x: Option<Expr>,
    pub y: Option<Expr>,
    pub z: Option<Expr>,
    /// K
    pub temperature: Option<Expr>,
}

/// Surface traction sigma n = t (Pa), one expression per component.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TractionBc {
    pub boundary: String,
    pub value: Vec<Expr>,
}

/// Body force per unit mass b (m/s^2), one expression per component
/// (gravity: `value = [0.0, -9.81]`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyForce {
    pub value: Vec<Expr>,
}

/// Heat flux into the body, k dT/dn = q (W/m^2) with n the outward normal.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeatFluxBc {
    pub boundary: String,
    pub value: Expr,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct InitialConditions {
    /// m, per component (default 0)
    #[serde(default)]
    pub displacement: Vec<Expr>,
    /// m/s, per component (default 0)
    #[serde(default)]
    pub velocity: Vec<Expr>,
    /// K (default: the material's reference temperature)
    pub temperature: Option<Expr>,
}

/// In the fictitious-domain coupling the fluid also lives where the solid is,
/// so the solid carries only the difference (Hesch et al. 2014): inertia with
/// rho_s - rho_f and conduction with k_s - k_f, both on by default. The same
/// argument applies to heat storage (rho_s c_s - rho_f c_f), but water stores
/// more heat per volume than the benchmarks' solids, which would leave a
/// negative capacity; that switch is therefore off by default and refused
/// where it would go negative. With it off, heat storage in the overlap is
/// counted by both participants: transients are slower there, steady states
/// are unaffected.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OverlapCorrection {
    pub fluid_density: f64,
    pub fluid_specific_heat: f64,
    pub fluid_conductivity: f64,
    #[serde(default = "yes")]
    pub subtract_inertia: bool,
    #[serde(default = "yes")]
    pub subtract_conduction: bool,
    #[serde(default)]
    pub subtract_heat_capacity: bool,
}

fn yes() -> bool {
    true
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputConfig {
    /// Directory for solid.pvd and solid/*.vtu (relative to the config file).
    #[serde(default = "default_output_dir")]
    pub directory: PathBuf,
    /// Write every n-th step (0: only the last).
    #[serde(default = "one")]
    pub every: usize,
}

fn default_output_dir() -> PathBuf {
    PathBuf::from("output")
}
fn one() -> usize {
    1
}

impl Default for OutputConfig {
    fn default() -> Self {
        OutputConfig {
            directory: default_output_dir(),
            every: 1,
        }
    }
}

impl SolidConfig {
    /// Read and validate a config file.
    pub fn from_file(path: &Path) -> Result<Self, SolidError> {
        let text = std::fs::read_to_string(path).map_err(|e| SolidError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::from_toml(&text).map_err(|e| match e {
            SolidError::Config(msg) => SolidError::Config(format!("{}: {msg}", path.display())),
            other => other,
        })
    }

    pub fn from_toml(text: &str) -> Result<Self, SolidError> {
        let cfg: SolidConfig =
            toml::from_str(text).map_err(|e| SolidError::Config(e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn validate(&self) -> Result<(), SolidError> {
        self.material.validate()?;
        let t = &self.time;
        if !(t.dt > 0.0 && t.dt.is_finite()) {
            return Err(SolidError::Config(format!(
                "`time.dt` must be positive, got {}",
                t.dt
            )));
        }
        if !(t.end_time >= 0.0) {
            return Err(SolidError::Config(format!(
                "`time.end_time` must be non-negative, got {}",
                t.end_time
            )));
        }
        if !(t.newmark_beta > 0.0 && t.newmark_gamma >= 0.5) {
            return Err(SolidError::Config(format!(
                "Newmark parameters need beta > 0 and gamma >= 1/2 (got beta {}, gamma {})",
                t.newmark_beta, t.newmark_gamma
            )));
        }
        for (k, bc) in self.dirichlet.iter().enumerate() {
            match (&bc.boundary, &bc.point) {
                (Some(_), Some(_)) => {
                    return Err(SolidError::Config(format!(
                        "`dirichlet[{k}]` gives both `boundary` and `point`; an entry holds one \
                         boundary or one node: split it in two"
                    )))
                }
                (None, None) => {
                    return Err(SolidError::Config(format!(
                        "`dirichlet[{k}]` needs `boundary = \"name\"` or `point = [x, y]` \
                         (`[x, y, z]` in 3D)"
                    )))
                }
                (None, Some(p)) if !p.iter().all(|v| v.is_finite()) => {
                    return Err(SolidError::Config(format!(
                        "`dirichlet[{k}].point` must be finite, got {p:?}"
                    )))
                }
                _ => {}
            }
        }
        if let Some(o) = &self.overlap {
            for (key, v) in [
                ("overlap.fluid_density", o.fluid_density),
                ("overlap.fluid_specific_heat", o.fluid_specific_heat),
                ("overlap.fluid_conductivity", o.fluid_conductivity),
            ] {
                if !(v >= 0.0 && v.is_finite()) {
                    return Err(SolidError::Config(format!(
                        "`{key}` must be non-negative, got {v}"
                    )));
                }
            }
        }
        Ok(())
    }
}
