//! `steps.csv`: one row per accepted step (DESIGN §9).

use std::fmt::Write as _;
use std::fs::File;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use super::json::StepRecord;
use super::{check_name, RecordError};

/// The shortest text that reads back to exactly `x`: plain for moderate
/// magnitudes, exponent form for tiny or huge ones (plain `{}` would spell
/// out every zero of 1e-300); `NaN`, `inf`, `-inf` as Python reads them.
struct Num(f64);

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        if self.0 == 0.0 || !self.0.is_finite() || (1e-4..1e15).contains(&a) {
            write!(f, "{}", self.0)
        } else {
            write!(f, "{:e}", self.0)
        }
    }
}

/// Writes `steps.csv`: a header, then one row per accepted step, each
/// flushed to the file as it is appended.
///
/// Columns: `time,step,iterations,converged`, then per residual field
/// `residual_<field>_abs,residual_<field>_rel`, then `force_x,force_y`
/// (`,force_z` in 3D), then `heat_rate`, `dt`, `contraction` (the
/// estimated contraction rate per iteration), `flags` (`;`-separated, see
/// [`StepRecord::flags`]), the heat balance `heat_stored, heat_boundary,
/// heat_source, heat_exchange_mismatch, heat_imbalance` (J, J/m in 2D) and
/// `heat_imbalance_rel`, and `fluid_temperature_min, fluid_temperature_max,
/// solid_temperature_min, solid_temperature_max, data_min, data_max` (K);
/// NaN where a participant reports nothing. The residual
/// fields and force
/// components are those of the first row; later rows must match. Numbers
/// are written in the shortest form that reads back to the same `f64`;
/// `converged` is `true` or `false`.
#[derive(Debug)]
pub struct StepsCsv {
    path: PathBuf,
    file: File,
    /// Residual field names and force components, fixed by the first row.
    columns: Option<(Vec<String>, usize)>,
    line: String,
}

impl StepsCsv {
    /// Create (or replace) `path`. The header is written with the first row,
    /// whose residual fields and force components define the columns.
    pub fn create(path: &Path) -> Result<StepsCsv, RecordError> {
        let file = File::create(path).map_err(|source| RecordError::Io {
            path: path.to_path_buf(),
            action: "cannot create steps.csv",
            source,
        })?;
        Ok(StepsCsv {
            path: path.to_path_buf(),
            file,
            columns: None,
            line: String::new(),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Append the row of `step` and flush it to the file.
    pub fn append(&mut self, step: &StepRecord) -> Result<(), RecordError> {
        let bad = |reason: String| RecordError::CsvRow {
            path: self.path.clone(),
            step: step.step,
            reason,
        };
        let fields: Vec<String> = step.residuals.iter().map(|r| r.field.clone()).collect();
        self.line.clear();
        match &self.columns {
            None => {
                for f in &fields {
                    check_name(&self.path, "residual field", f)?;
                }
                if !(2..=3).contains(&step.solid_force.len()) {
                    return Err(bad(format!(
                        "solid_force has {} components; steps.csv takes 2 (2D) or 3 (3D)",
                        step.solid_force.len()
                    )));
                }
                self.line.push_str("time,step,iterations,converged");
                for f in &fields {
                    let _ = write!(self.line, ",residual_{f}_abs,residual_{f}_rel");
                }
                for c in ["x", "y", "z"].iter().take(step.solid_force.len()) {
                    let _ = write!(self.line, ",force_{c}");
                }
                self.line.push_str(
                    ",heat_rate,dt,contraction,flags,heat_stored,heat_boundary,heat_source,\
                     heat_exchange_mismatch,heat_imbalance,heat_imbalance_rel,\
                     fluid_temperature_min,fluid_temperature_max,solid_temperature_min,\
                     solid_temperature_max,data_min,data_max\n",
                );
                self.columns = Some((fields, step.solid_force.len()));
            }
            Some((known, n_force)) => {
                if *known != fields {
                    return Err(bad(format!(
                        "residual fields [{}] differ from the columns [{}]",
                        fields.join(", "),
                        known.join(", ")
                    )));
                }
                if *n_force != step.solid_force.len() {
                    return Err(bad(format!(
                        "solid_force has {} components, the columns {n_force}",
                        step.solid_force.len()
                    )));
                }
            }
        }
        let _ = write!(
            self.line,
            "{},{},{},{}",
            Num(step.time),
            step.step,
            step.iterations,
            step.converged
        );
        for r in &step.residuals {
            let _ = write!(self.line, ",{},{}", Num(r.absolute), Num(r.relative));
        }
        for &f in &step.solid_force {
            let _ = write!(self.line, ",{}", Num(f));
        }
        let _ = write!(
            self.line,
            ",{},{},{},{}",
            Num(step.solid_heat),
            Num(step.dt),
            Num(step.contraction),
            step.flags.join(";")
        );
        for v in step.heat_and_range_columns() {
            let _ = write!(self.line, ",{}", Num(v));
        }
        self.line.push('\n');
        // One write per row, straight to the file: a crash keeps whole rows.
        self.file
            .write_all(self.line.as_bytes())
            .and_then(|_| self.file.flush())
            .map_err(|source| RecordError::Io {
                path: self.path.clone(),
                action: "cannot append a row",
                source,
            })
    }
}
