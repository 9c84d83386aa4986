//! The JSON records of `/tfsi/iteration` and `/tfsi/step` and their JSON
//! schemas (so Foxglove can plot residuals and timings).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// The residual of one coupled field after an iteration (DESIGN §3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FieldResidual {
    /// Field name, e.g. `displacement`, `temperature`.
    pub field: String,
    /// `‖y^{l+1} − y^l‖` in the field's units.
    #[serde(with = "number_or_null")]
    pub absolute: f64,
    /// The absolute residual over the field's scale (dimensionless).
    #[serde(with = "number_or_null")]
    pub relative: f64,
    /// What `relative` is measured against, in the field's units: the
    /// larger of `‖y^{l+1}‖` and the field's physical scale (the fluid's
    /// largest speed for a velocity). NaN in records that predate it.
    #[serde(with = "number_or_null", default = "nan")]
    pub scale: f64,
}

fn nan() -> f64 {
    f64::NAN
}

/// One coupling iteration, as recorded on `/tfsi/iteration`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IterationRecord {
    /// Time step index n.
    pub step: u64,
    /// Coupling iteration index l within the step.
    pub iteration: u64,
    /// Time the step solves for, t_n + dt, s.
    #[serde(with = "number_or_null")]
    pub time: f64,
    pub residuals: Vec<FieldResidual>,
    /// Relaxation factor applied to the solid's interface state after this
    /// iteration (1 = none).
    #[serde(with = "number_or_null")]
    pub relaxation: f64,
    /// Wall-clock seconds per phase (`fluid`, `solid`, `transfer`, ...).
    #[serde(with = "map_number_or_null")]
    pub timings: BTreeMap<String, f64>,
    /// Whether this iteration met the tolerance.
    pub converged: bool,
    /// The step size this iteration solved with, s: a step repeated with a
    /// smaller dt (`on_unconverged = "reduce_dt"`) continues the numbering
    /// of its iterations at the new dt (NaN in records that predate it).
    #[serde(with = "number_or_null", default = "nan")]
    pub dt: f64,
}

/// One accepted time step, as recorded on `/tfsi/step` and in `steps.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    pub step: u64,
    /// Time at the end of the step, s.
    #[serde(with = "number_or_null")]
    pub time: f64,
    /// Coupling iterations used.
    pub iterations: u64,
    /// False when the step was accepted at `max_iterations` without meeting
    /// the tolerance.
    pub converged: bool,
    /// Residuals of the accepted (last) iteration.
    pub residuals: Vec<FieldResidual>,
    /// Total force on the solid per component, N (N/m per unit depth in 2D).
    #[serde(with = "vec_number_or_null")]
    pub solid_force: Vec<f64>,
    /// Total heat rate into the solid, W (W/m per unit depth in 2D).
    #[serde(with = "number_or_null")]
    pub solid_heat: f64,
    /// Wall-clock seconds per phase over the whole step.
    #[serde(with = "map_number_or_null")]
    pub timings: BTreeMap<String, f64>,
    /// The step's size, s (NaN in records that predate it).
    #[serde(with = "number_or_null", default = "nan")]
    pub dt: f64,
    /// Estimated contraction rate of the fixed point per iteration over the
    /// step's last iterations (NaN when there were fewer than two).
    #[serde(with = "number_or_null", default = "nan")]
    pub contraction: f64,
    /// What this step's numbers should be read with: `unconverged` (accepted
    /// at `max_iterations`), `uncertain` (converged, but the contraction
    /// rate says the error may exceed the residual), `reduced_dt` (taken at
    /// a smaller dt after an unconverged attempt), `out_of_bounds` (a
    /// temperature outside the data's bounds by more than the tolerance).
    #[serde(default)]
    pub flags: Vec<String>,
    /// The step's heat balance over both participants, if both report one.
    #[serde(default)]
    pub heat: Option<StepHeat>,
    /// The accepted temperatures' range and the data's bounds, K.
    #[serde(default)]
    pub temperature: Option<TemperatureRange>,
}

impl StepRecord {
    /// The heat balance and the temperature range as steps.csv's columns
    /// after `flags` (NaN where absent).
    pub fn heat_and_range_columns(&self) -> [f64; 12] {
        let heat = self.heat.map_or([f64::NAN; 6], |h| {
            [
                h.stored,
                h.boundary,
                h.source,
                h.exchange_mismatch,
                h.imbalance,
                h.relative,
            ]
        });
        let range = self.temperature.map_or([f64::NAN; 6], |r| {
            [
                r.fluid_min,
                r.fluid_max,
                r.solid_min,
                r.solid_max,
                r.data_min,
                r.data_max,
            ]
        });
        std::array::from_fn(|k| if k < 6 { heat[k] } else { range[k - 6] })
    }
}

/// Heat over one step, J (J/m in 2D), summed over both participants as
/// each one's discretisation counts it (docs/coupling.md, "Heat balance").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepHeat {
    /// Change of the heat both store.
    #[serde(with = "number_or_null")]
    pub stored: f64,
    /// Heat in through both participants' boundaries.
    #[serde(with = "number_or_null")]
    pub boundary: f64,
    /// Heat made inside (dissipation, thermo-elastic heating).
    #[serde(with = "number_or_null")]
    pub source: f64,
    /// Heat the solid received minus heat the fluid gave (0 for a
    /// conservative exchange).
    #[serde(with = "number_or_null")]
    pub exchange_mismatch: f64,
    /// stored − (boundary + source + exchange_mismatch).
    #[serde(with = "number_or_null")]
    pub imbalance: f64,
    /// |imbalance| over the sum of the magnitudes of every participant's
    /// terms.
    #[serde(with = "number_or_null")]
    pub relative: f64,
}

/// The accepted temperatures of a step against the bounds of the data.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TemperatureRange {
    /// The fluid's lowest and highest (where it is water: with the interface
    /// heat exchange, its dofs inside the solid carry an extension of the
    /// water's field, not water).
    #[serde(with = "number_or_null")]
    pub fluid_min: f64,
    #[serde(with = "number_or_null")]
    pub fluid_max: f64,
    #[serde(with = "number_or_null")]
    pub solid_min: f64,
    #[serde(with = "number_or_null")]
    pub solid_max: f64,
    /// Lowest and highest initial or prescribed temperature of either
    /// participant so far (NaN where neither reports them).
    #[serde(with = "number_or_null")]
    pub data_min: f64,
    #[serde(with = "number_or_null")]
    pub data_max: f64,
}

/// JSON schema of [`IterationRecord`] (schema name `tfsi.IterationRecord`).
pub const ITERATION_SCHEMA: &str = r#"{
  "$schema": "http://json-schema.org/draft-07/schema#",
  "title": "tfsi.IterationRecord",
  "description": "One coupling iteration of a TFSI run. Non-finite numbers are null.",
  "type": "object",
  "required": ["step", "iteration", "time", "residuals", "relaxation", "timings", "converged"],
  "properties": {
    "step": {"type": "integer", "minimum": 0, "description": "time step index"},
    "iteration": {"type": "integer", "minimum": 0, "description": "coupling iteration within the step"},
    "time": {"type": ["number", "null"], "description": "time the step solves for, s"},
    "residuals": {
      "type": "array",
      "items": {
        "type": "object",
        "required": ["field", "absolute", "relative"],
        "properties": {
          "field": {"type": "string"},
          "absolute": {"type": ["number", "null"], "description": "RMS of the change, field units"},
          "relative": {"type": ["number", "null"], "description": "change over the field's scale"},
          "scale": {"type": ["number", "null"], "description": "larger of the new value's RMS and the field's physical scale, field units"}
        }
      }
    },
    "relaxation": {"type": ["number", "null"], "description": "relaxation factor applied after this iteration"},
    "timings": {
      "type": "object",
      "description": "wall-clock seconds per phase",
      "additionalProperties": {"type": ["number", "null"]}
    },
    "converged": {"type": "boolean"},
    "dt": {"type": ["number", "null"], "description": "step size of this attempt, s"}
  }
}"#;

/// JSON schema of [`StepRecord`] (schema name `tfsi.StepRecord`).
pub const STEP_SCHEMA: &str = r#"{
  "$schema": "http://json-schema.org/draft-07/schema#",
  "title": "tfsi.StepRecord",
  "description": "One accepted time step of a TFSI run. Non-finite numbers are null.",
  "type": "object",
  "required": ["step", "time", "iterations", "converged", "residuals", "solid_force", "solid_heat", "timings"],
  "properties": {
    "step": {"type": "integer", "minimum": 0},
    "time": {"type": ["number", "null"], "description": "time at the end of the step, s"},
    "iterations": {"type": "integer", "minimum": 0, "description": "coupling iterations used"},
    "converged": {"type": "boolean"},
    "residuals": {
      "type": "array",
      "items": {
        "type": "object",
        "required": ["field", "absolute", "relative"],
        "properties": {
          "field": {"type": "string"},
          "absolute": {"type": ["number", "null"]},
          "relative": {"type": ["number", "null"]},
          "scale": {"type": ["number", "null"]}
        }
      }
    },
    "solid_force": {
      "type": "array",
      "items": {"type": ["number", "null"]},
      "description": "total force on the solid per component, N (N/m in 2D)"
    },
    "solid_heat": {"type": ["number", "null"], "description": "total heat rate into the solid, W (W/m in 2D)"},
    "timings": {
      "type": "object",
      "description": "wall-clock seconds per phase",
      "additionalProperties": {"type": ["number", "null"]}
    },
    "dt": {"type": ["number", "null"], "description": "step size, s"},
    "contraction": {"type": ["number", "null"], "description": "estimated contraction rate per iteration"},
    "flags": {"type": "array", "items": {"type": "string"}, "description": "unconverged, uncertain, reduced_dt, out_of_bounds"},
    "heat": {
      "type": ["object", "null"],
      "description": "heat over the step, J (J/m in 2D), both participants",
      "properties": {
        "stored": {"type": ["number", "null"]},
        "boundary": {"type": ["number", "null"]},
        "source": {"type": ["number", "null"]},
        "exchange_mismatch": {"type": ["number", "null"]},
        "imbalance": {"type": ["number", "null"]},
        "relative": {"type": ["number", "null"]}
      }
    },
    "temperature": {
      "type": ["object", "null"],
      "description": "accepted temperatures against the data's bounds, K",
      "properties": {
        "fluid_min": {"type": ["number", "null"]},
        "fluid_max": {"type": ["number", "null"]},
        "solid_min": {"type": ["number", "null"]},
        "solid_max": {"type": ["number", "null"]},
        "data_min": {"type": ["number", "null"]},
        "data_max": {"type": ["number", "null"]}
      }
    }
  }
}"#;

/// A number that JSON can hold, or `null` for NaN and infinities.
#[derive(Clone, Copy)]
struct Num(f64);

impl Serialize for Num {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        if self.0.is_finite() {
            s.serialize_f64(self.0)
        } else {
            s.serialize_none()
        }
    }
}

impl<'de> Deserialize<'de> for Num {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v: Option<f64> = Option::deserialize(d)?;
        Ok(Num(v.unwrap_or(f64::NAN)))
    }
}

mod number_or_null {
    use super::Num;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        Num(*v).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Num::deserialize(d)?.0)
    }
}

mod vec_number_or_null {
    use super::Num;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(v.iter().map(|&x| Num(x)))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        Ok(Vec::<Num>::deserialize(d)?
            .into_iter()
            .map(|n| n.0)
            .collect())
    }
}

mod map_number_or_null {
    use std::collections::BTreeMap;

    use super::Num;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &BTreeMap<String, f64>, s: S) -> Result<S::Ok, S::Error> {
        s.collect_map(v.iter().map(|(k, &x)| (k, Num(x))))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<BTreeMap<String, f64>, D::Error> {
        Ok(BTreeMap::<String, Num>::deserialize(d)?
            .into_iter()
            .map(|(k, n)| (k, n.0))
            .collect())
    }
}
