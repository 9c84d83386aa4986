//! The coupled-run config, `cases/<name>/tfsi.toml`.
//!
//! `[run]`, `[coupling]` and `[network]` belong to the coordinator. `[solid]`
//! and `[fluid]` are handed to the participants as their own config files
//! (the coordinator never links a solver); the participants validate them
//! (`coordinator check` asks them to) and reject unknown keys themselves.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::acceleration::AccelerationConfig;
use crate::coupling::UnconvergedPolicy;
use crate::transfer::{FluidSpace, ForwardMode, HeatDistribution, TransferOptions};

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseConfig {
    pub run: RunConfig,
    #[serde(default)]
    pub coupling: CouplingConfig,
    pub solid: toml::Table,
    pub fluid: toml::Table,
    #[serde(default)]
    pub network: NetworkConfig,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    pub name: String,
    /// s
    pub end_time: f64,
    /// s
    pub dt: f64,
    /// Run directory, relative to the config file (`--output` overrides).
    #[serde(default = "default_output")]
    pub output: PathBuf,
    /// Write participant VTU output every n-th step (the last is always written).
    #[serde(default = "one")]
    pub write_every: usize,
    /// s: the smallest step `[coupling] on_unconverged = "reduce_dt"` may
    /// take (default dt / 16).
    #[serde(default)]
    pub min_dt: Option<f64>,
}

impl RunConfig {
    pub fn min_dt(&self) -> f64 {
        self.min_dt.unwrap_or(self.dt / 16.0)
    }
}

fn default_output() -> PathBuf {
    PathBuf::from("output")
}
fn one() -> usize {
    1
}

/// Which participant a sweep solves first. The paper's Algorithm 2.4 moves
/// forces to the solid first; both orders are Gauss-Seidel sweeps of the same
/// fixed point. We solve the fluid first so that the iterate the acceleration
/// works on is the solid's interface state (DESIGN §3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum SweepOrder {
    #[default]
    FluidFirst,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ForwardTransfer {
    /// Covered-part weighted averages (robust, exact for constants).
    #[default]
    Lumped,
    /// L2 projection with the overlap mass matrix (exact for linear fields).
    Consistent,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CouplingConfig {
    #[serde(default = "default_max_iterations")]
    pub max_iterations: usize,
    /// Relative residual |y_{k+1} - y_k| / |y_{k+1}| per field (the paper
    /// gives none; 1e-6 is our default).
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// Absolute residual per field (in the field's units, RMS over dofs) that
    /// also counts as converged; 0 disables.
    #[serde(default)]
    pub absolute_tolerance: f64,
    #[serde(default)]
    pub acceleration: AccelerationConfig,
    /// eps (s): the penalty relaxation time of both penalty terms.
    #[serde(default = "default_eps")]
    pub penalty_relaxation_time: f64,
    /// Rebuild the transfer when a solid node moved more than this (m).
    #[serde(default = "default_geometry_tolerance")]
    pub geometry_tolerance: f64,
    #[serde(default)]
    pub transfer: ForwardTransfer,
    /// fluid -> solid heat: `consistent` (Bᵀ q), or the experimental
    /// `limited` / `limited-iterate` (per fluid dof the same total, only to
    /// the nodes the exchange drives towards the fluid's temperature;
    /// transfer/heat_load.rs; both worse on benchmark 4).
    #[serde(default)]
    pub heat_distribution: HeatDistribution,
    /// Penalise only the fluid dofs whose solid fraction chi reaches this
    /// (both penalties; the others are left to the fluid). 0 (default):
    /// every dof the solid touches. Experimental: on benchmark 4, 0.5 keeps
    /// OpenFOAM's rocks above the water's temperature and halves its
    /// coupling iterations; on the built-in fluid only for 1 s, and the heat
    /// exchanged swings with the value (docs/benchmarks/asperities.md,
    /// Session 10).
    #[serde(default)]
    pub min_solid_fraction: f64,
    #[serde(default)]
    pub order: SweepOrder,
    /// A step not converged in `max_iterations`: `abort` (end the run,
    /// non-zero), `accept` (go on, counted) or `reduce_dt` (solve it again
    /// with dt halved, down to `[run] min_dt`).
    #[serde(default)]
    pub on_unconverged: UnconvergedPolicy,
    /// K a temperature may lie outside the bounds of the data (initial and
    /// prescribed temperatures) before the step is flagged `out_of_bounds`;
    /// default a thousandth of the data's span (at least 1 mK).
    #[serde(default)]
    pub temperature_bounds_tolerance: Option<f64>,
}

fn default_max_iterations() -> usize {
    30
}
fn default_tolerance() -> f64 {
    1e-6
}
fn default_eps() -> f64 {
    1e-6
}
fn default_geometry_tolerance() -> f64 {
    1e-9
}

impl Default for CouplingConfig {
    fn default() -> Self {
        CouplingConfig {
            max_iterations: default_max_iterations(),
            tolerance: default_tolerance(),
            absolute_tolerance: 0.0,
            acceleration: AccelerationConfig::default(),
            penalty_relaxation_time: default_eps(),
            geometry_tolerance: default_geometry_tolerance(),
            transfer: ForwardTransfer::default(),
            heat_distribution: HeatDistribution::default(),
            min_solid_fraction: 0.0,
            order: SweepOrder::default(),
            on_unconverged: UnconvergedPolicy::default(),
            temperature_bounds_tolerance: None,
        }
    }
}

/// How participants are reached. Default: everything on loopback, the
/// coordinator listening on a free port and spawning the participants.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkConfig {
    /// Zenoh endpoints the coordinator listens on.
    #[serde(default = "default_listen")]
    pub listen: Vec<String>,
    /// `spawn`: `coordinator up` starts the participants; `manual`: they are
    /// started by hand or on other hosts with the printed connect endpoint.
    #[serde(default)]
    pub launch: Launch,
    /// Seconds to wait for all participants to register.
    #[serde(default = "default_register_timeout")]
    pub register_timeout: f64,
    /// Seconds one advance may take before the participant counts as hung.
    #[serde(default = "default_advance_timeout")]
    pub advance_timeout: f64,
}

fn default_listen() -> Vec<String> {
    vec!["tcp/127.0.0.1:0".to_string()]
}
fn default_register_timeout() -> f64 {
    60.0
}
fn default_advance_timeout() -> f64 {
    600.0
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Launch {
    #[default]
    Spawn,
    Manual,
}

impl Default for NetworkConfig {
    fn default() -> Self {
        NetworkConfig {
            listen: default_listen(),
            launch: Launch::default(),
            register_timeout: default_register_timeout(),
            advance_timeout: default_advance_timeout(),
        }
    }
}

/// A config error for people: the file and what is wrong (with the key and
/// line for syntax and unknown keys, from the TOML parser).
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct ConfigError {
    pub path: String,
    pub message: String,
}

impl CaseConfig {
    /// The transfer's settings from `[coupling]`, for a fluid in `fluid_space`:
    /// the one place a coupled run and a re-drive take them from.
    pub fn transfer_options(&self, fluid_space: FluidSpace) -> TransferOptions {
        let c = &self.coupling;
        TransferOptions {
            fluid_space,
            forward: match c.transfer {
                ForwardTransfer::Lumped => ForwardMode::Lumped,
                ForwardTransfer::Consistent => ForwardMode::Consistent,
            },
            geometry_tolerance: c.geometry_tolerance,
            min_solid_fraction: c.min_solid_fraction,
            ..Default::default()
        }
    }

    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let err = |message: String| ConfigError {
            path: path.display().to_string(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let cfg: CaseConfig = toml::from_str(&text).map_err(|e| err(e.to_string()))?;
        cfg.validate().map_err(err)?;
        Ok(cfg)
    }

    pub fn validate(&self) -> Result<(), String> {
        let r = &self.run;
        if r.name.is_empty() || r.name.contains(['/', ' ', '*', '?', '#']) {
            return Err(format!(
                "`run.name` must be a non-empty word without '/', spaces or wildcards (it is part of the zenoh keys), got `{}`",
                r.name
            ));
        }
        if !(r.dt > 0.0 && r.dt.is_finite()) {
            return Err(format!("`run.dt` must be positive, got {}", r.dt));
        }
        if !(r.end_time > 0.0 && r.end_time.is_finite()) {
            return Err(format!(
                "`run.end_time` must be positive, got {}",
                r.end_time
            ));
        }
        if let Some(min_dt) = r.min_dt {
            if !(min_dt > 0.0 && min_dt <= r.dt) {
                return Err(format!(
                    "`run.min_dt` must lie in (0, run.dt = {}], got {min_dt}",
                    r.dt
                ));
            }
        }
        let c = &self.coupling;
        if c.max_iterations == 0 {
            return Err("`coupling.max_iterations` must be at least 1".into());
        }
        if !(c.tolerance > 0.0 && c.tolerance < 1.0) {
            return Err(format!(
                "`coupling.tolerance` must lie in (0, 1), got {}",
                c.tolerance
            ));
        }
        if !(c.absolute_tolerance >= 0.0) {
            return Err(format!(
                "`coupling.absolute_tolerance` must be >= 0, got {}",
                c.absolute_tolerance
            ));
        }
        if !(c.penalty_relaxation_time > 0.0 && c.penalty_relaxation_time.is_finite()) {
            return Err(format!(
                "`coupling.penalty_relaxation_time` must be positive (s), got {}",
                c.penalty_relaxation_time
            ));
        }
        if !(c.geometry_tolerance >= 0.0) {
            return Err(format!(
                "`coupling.geometry_tolerance` must be >= 0 (m), got {}",
                c.geometry_tolerance
            ));
        }
        if !(0.0..=1.0).contains(&c.min_solid_fraction) {
            return Err(format!(
                "`coupling.min_solid_fraction` must lie in [0, 1] (a covered fraction), got {}",
                c.min_solid_fraction
            ));
        }
        if let Some(t) = c.temperature_bounds_tolerance {
            if !(t >= 0.0 && t.is_finite()) {
                return Err(format!(
                    "`coupling.temperature_bounds_tolerance` must be >= 0 (K), got {t}"
                ));
            }
        }
        c.acceleration.validate()?;
        let n = &self.network;
        if n.listen.is_empty() {
            return Err("`network.listen` needs at least one endpoint".into());
        }
        for (key, v) in [
            ("network.register_timeout", n.register_timeout),
            ("network.advance_timeout", n.advance_timeout),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(format!("`{key}` must be positive (s), got {v}"));
            }
        }
        if self.interface_heat_exchange() && self.fluid_backend() != "builtin" {
            return Err("`fluid.overlap.heat_exchange = \"interface\"` is the built-in fluid's; the OpenFOAM backend exchanges heat by the volume penalty (remove the key or set `backend = \"builtin\"`)".into());
        }
        match self.fluid.get("backend").and_then(|v| v.as_str()) {
            Some("builtin") | Some("openfoam") | None => {}
            Some(other) => {
                return Err(format!(
                    "`fluid.backend` must be \"builtin\" or \"openfoam\", got \"{other}\""
                ))
            }
        }
        Ok(())
    }

    /// Whether the fluid exchanges heat through the solid's wetted boundary
    /// (`[fluid.overlap] heat_exchange = "interface"`) instead of by the
    /// volume penalty.
    pub fn interface_heat_exchange(&self) -> bool {
        self.fluid
            .get("overlap")
            .and_then(|o| o.get("heat_exchange"))
            .and_then(|v| v.as_str())
            == Some("interface")
    }

    /// The fluid backend (default: the built-in solver).
    pub fn fluid_backend(&self) -> &str {
        self.fluid
            .get("backend")
            .and_then(|v| v.as_str())
            .unwrap_or("builtin")
    }

    /// Number of time steps of `[run] dt` to reach `end_time` (the last one
    /// cut to land on it).
    pub fn n_steps(&self) -> usize {
        crate::coupling::Schedule::new(self.run.end_time, self.run.dt, self.run.min_dt())
            .nominal_steps()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"
[run]
name = "couette"
end_time = 1.0
dt = 0.1
[solid]
mesh = { generator = "rectangle" }
[fluid]
backend = "builtin"
"#;

    #[test]
    fn defaults_follow_the_design() {
        let c: CaseConfig = toml::from_str(MINIMAL).unwrap();
        c.validate().unwrap();
        assert_eq!(c.coupling.max_iterations, 30);
        assert_eq!(c.coupling.tolerance, 1e-6);
        assert_eq!(c.coupling.penalty_relaxation_time, 1e-6);
        assert_eq!(c.network.listen, vec!["tcp/127.0.0.1:0"]);
        assert_eq!(c.n_steps(), 10);
        assert_eq!(c.fluid_backend(), "builtin");
    }

    #[test]
    fn unknown_keys_are_named_with_their_line() {
        let text = MINIMAL.replace("dt = 0.1", "dt = 0.1\ndtt = 2");
        let e = toml::from_str::<CaseConfig>(&text).unwrap_err().to_string();
        assert!(
            e.contains("unknown field `dtt`") && e.contains("line 6"),
            "{e}"
        );
        let text =
            format!("{MINIMAL}[coupling]\nacceleration = {{ method = \"aitken\", omega = 0.3 }}\n");
        let e = toml::from_str::<CaseConfig>(&text).unwrap_err().to_string();
        assert!(e.contains("omega"), "{e}");
    }

    #[test]
    fn acceleration_methods_parse() {
        for (text, ok) in [
            ("{ method = \"constant\", relaxation = 0.7 }", true),
            ("{ method = \"aitken\" }", true),
            ("{ method = \"iqn-ils\", reuse_steps = 3 }", true),
            ("{ method = \"broyden\" }", false),
        ] {
            let full = format!("{MINIMAL}[coupling]\nacceleration = {text}\n");
            assert_eq!(toml::from_str::<CaseConfig>(&full).is_ok(), ok, "{text}");
        }
    }

    #[test]
    fn bad_values_are_refused() {
        for (from, to, key) in [
            ("dt = 0.1", "dt = -0.1", "run.dt"),
            ("name = \"couette\"", "name = \"my run\"", "run.name"),
            (
                "backend = \"builtin\"",
                "backend = \"fluent\"",
                "fluid.backend",
            ),
        ] {
            let c: CaseConfig = toml::from_str(&MINIMAL.replace(from, to)).unwrap();
            let e = c.validate().unwrap_err();
            assert!(e.contains(key), "{e}");
        }
        for bad in ["1.5", "-0.1"] {
            let text = format!("{MINIMAL}[coupling]\nmin_solid_fraction = {bad}\n");
            let c: CaseConfig = toml::from_str(&text).unwrap();
            let e = c.validate().unwrap_err();
            assert!(e.contains("coupling.min_solid_fraction"), "{e}");
        }
    }
}
