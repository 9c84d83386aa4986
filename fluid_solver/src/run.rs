//! A standalone run of the built-in fluid: `tfsi-fluid run fluid.toml`.
//!
//! ```toml
//! [run]
//! dt = 0.01
//! end_time = 1.0
//! output = "out"          # fluid.pvd and fluid/ are written here
//! [mesh]
//! generator = "rectangle"
//! lower = [0.0, 0.0]
//! upper = [2.2, 0.41]
//! cells = [88, 16]
//! shape = "quad"
//! [fluid]                  # see `config::FluidConfig`
//! ...
//! [obstacle]               # optional penalised rigid body
//! shape = "disk"
//! centre = [0.2, 0.2]
//! radius = 0.05
//! velocity = [0, 0]
//! temperature = 300
//! ```

use std::path::PathBuf;

use serde::Deserialize;

use crate::config::{FluidConfig, ObstacleConfig};

/// Time stepping and output of a standalone run.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSettings {
    pub dt: f64,
    pub end_time: f64,
    #[serde(default)]
    pub start_time: f64,
    /// Output directory (relative to the config file); `fluid.pvd` and
    /// `fluid/` are written there.
    pub output: PathBuf,
    /// Write every n-th step (the last step is always written).
    #[serde(default = "default_every")]
    pub write_every: usize,
}

fn default_every() -> usize {
    1
}

/// A standalone run: `tfsi-fluid run fluid.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    pub run: RunSettings,
    pub mesh: tfsi_mesh::spec::MeshSpec,
    pub fluid: FluidConfig,
    pub obstacle: Option<ObstacleConfig>,
}

impl RunConfig {
    pub fn validate(&self) -> Result<(), String> {
        let r = &self.run;
        if !(r.dt.is_finite() && r.dt > 0.0) {
            return Err(format!("`run.dt` must be a positive number, got {}", r.dt));
        }
        if !(r.end_time.is_finite() && r.end_time > r.start_time) {
            return Err(format!(
                "`run.end_time` ({}) must be finite and after `run.start_time` ({})",
                r.end_time, r.start_time
            ));
        }
        if r.write_every == 0 {
            return Err("`run.write_every` must be at least 1".to_string());
        }
        if let Some(o) = &self.obstacle {
            if o.subdivisions == 0 || o.subdivisions > 64 {
                return Err(format!(
                    "`obstacle.subdivisions` must be between 1 and 64, got {}",
                    o.subdivisions
                ));
            }
            o.geometry().map_err(|e| format!("`obstacle`: {e}"))?;
        }
        self.fluid.validate()
    }
}
