//! What `coordinator replay` answers: a per-step summary, a VTU/PVD export
//! of the accepted iterations, and the recorded field sets for re-driving a
//! participant.

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use tfsi_mesh::io::{Field, Location, PvdWriter};

use super::reader::{FieldFrame, RunRecord};
use super::{RecordError, StepRecord};

/// Function-space names whose values live on cells, not points.
const CELL_SPACES: [&str; 5] = ["P0", "DG0", "Q0", "cell", "FV"];

/// A per-step table of the run: step, time, iterations, convergence, final
/// absolute and relative residual per field, total solid force and heat
/// rate (the columns of `steps.csv`), then wall-clock seconds per phase.
/// Above it: participants, meshes and counts; below it: iterations of a
/// step that was never accepted (in flight when the record ends).
pub fn summary(record: &RunRecord) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "run record {}", record.path.display());
    match &record.config {
        Some(c) => {
            let _ = writeln!(out, "config: recorded ({} lines)", c.lines().count());
        }
        None => out.push_str("config: not recorded\n"),
    }
    for p in record.participants() {
        let n_fields: BTreeSet<&str> = record
            .fields
            .iter()
            .filter(|f| f.participant == p)
            .map(|f| f.field.as_str())
            .collect();
        let _ = write!(out, "participant {p}: ");
        match record.meshes.iter().rev().find(|m| m.participant == p) {
            Some(m) => {
                let kinds: BTreeSet<&str> = m.mesh.cells.iter().map(|b| b.kind.name()).collect();
                let _ = write!(
                    out,
                    "{}D mesh, {} points, {} cells ({}), space {}",
                    m.mesh.dim,
                    m.mesh.n_points(),
                    m.mesh.n_cells(),
                    kinds.into_iter().collect::<Vec<_>>().join(", "),
                    m.space
                );
            }
            None => out.push_str("no mesh recorded"),
        }
        let _ = writeln!(
            out,
            "; fields: {}",
            n_fields.into_iter().collect::<Vec<_>>().join(", ")
        );
    }
    let _ = writeln!(
        out,
        "{} accepted steps, {} iterations, {} field frames, {} messages",
        record.steps.len(),
        record.iterations.len(),
        record.fields.len(),
        record.messages
    );
    if let Some(t) = &record.truncation {
        let _ = writeln!(out, "TRUNCATED ({} bytes): {}", t.file_len, t.reason);
    }

    // Columns follow steps.csv; fields and phases are the union over steps.
    let mut res_fields: Vec<&str> = Vec::new();
    let mut force_components = 0;
    let mut phases: BTreeSet<&str> = BTreeSet::new();
    for s in &record.steps {
        for r in &s.residuals {
            if !res_fields.contains(&r.field.as_str()) {
                res_fields.push(&r.field);
            }
        }
        force_components = force_components.max(s.solid_force.len());
        phases.extend(s.timings.keys().map(String::as_str));
    }
    let mut header: Vec<String> = ["step", "time", "iterations", "converged"]
        .map(String::from)
        .to_vec();
    for f in &res_fields {
        header.push(format!("residual_{f}_abs"));
        header.push(format!("residual_{f}_rel"));
    }
    for c in ["x", "y", "z"].iter().take(force_components) {
        header.push(format!("force_{c}"));
    }
    header.push("heat_rate".to_string());
    header.extend(STEP_COLUMNS.iter().map(|c| c.to_string()));
    for p in &phases {
        header.push(format!("seconds_{p}"));
    }
    let dash = || "-".to_string();
    let mut rows = vec![header];
    for s in &record.steps {
        let mut row = vec![
            s.step.to_string(),
            format!("{:.6e}", s.time),
            s.iterations.to_string(),
            if s.converged { "yes" } else { "no" }.to_string(),
        ];
        for f in &res_fields {
            match s.residuals.iter().find(|r| r.field == *f) {
                Some(r) => {
                    row.push(format!("{:.4e}", r.absolute));
                    row.push(format!("{:.4e}", r.relative));
                }
                None => row.extend([dash(), dash()]),
            }
        }
        for c in 0..force_components {
            row.push(
                s.solid_force
                    .get(c)
                    .map_or_else(dash, |f| format!("{f:.4e}")),
            );
        }
        row.push(format!("{:.4e}", s.solid_heat));
        row.extend(step_columns(s));
        for p in &phases {
            row.push(s.timings.get(*p).map_or_else(dash, |t| format!("{t:.4e}")));
        }
        rows.push(row);
    }
    out.push('\n');
    push_table(&mut out, &rows);

    // Iterations after the last accepted step: what was in flight.
    let last_step = record.steps.iter().map(|s| s.step).max();
    let pending: Vec<_> = record
        .iterations
        .iter()
        .filter(|i| last_step.is_none_or(|s| i.step > s))
        .collect();
    if let Some(last) = pending.last() {
        let _ = write!(
            out,
            "\nstep {} not accepted: {} iterations recorded, the last (iteration {}) with residuals",
            last.step,
            pending.iter().filter(|i| i.step == last.step).count(),
            last.iteration
        );
        for r in &last.residuals {
            let _ = write!(
                out,
                " {} {:.4e} ({:.4e} relative)",
                r.field, r.absolute, r.relative
            );
        }
        out.push('\n');
    }
    out
}

fn push_table(out: &mut String, rows: &[Vec<String>]) {
    let n_cols = rows.iter().map(Vec::len).max().unwrap_or(0);
    let widths: Vec<usize> = (0..n_cols)
        .map(|c| {
            rows.iter()
                .filter_map(|r| r.get(c))
                .map(String::len)
                .max()
                .unwrap_or(0)
        })
        .collect();
    for row in rows {
        let line: Vec<String> = row
            .iter()
            .zip(&widths)
            .map(|(cell, w)| format!("{cell:>w$}"))
            .collect();
        let _ = writeln!(out, "{}", line.join("  "));
    }
}

/// The columns after `heat_rate`, as steps.csv has them.
const STEP_COLUMNS: [&str; 15] = [
    "dt",
    "contraction",
    "flags",
    "heat_stored",
    "heat_boundary",
    "heat_source",
    "heat_exchange_mismatch",
    "heat_imbalance",
    "heat_imbalance_rel",
    "fluid_temperature_min",
    "fluid_temperature_max",
    "solid_temperature_min",
    "solid_temperature_max",
    "data_min",
    "data_max",
];

fn step_columns(s: &StepRecord) -> Vec<String> {
    let number = |v: f64| format!("{v:.4e}");
    let mut out = vec![number(s.dt), number(s.contraction), {
        let f = s.flags.join(";");
        if f.is_empty() {
            "-".to_string()
        } else {
            f
        }
    }];
    out.extend(s.heat_and_range_columns().map(number));
    out
}

/// Write, for every participant with a mesh, a time series
/// `out_dir/<participant>.pvd` with one VTU per accepted step
/// (`out_dir/<participant>/<participant>_<index>.vtu`) holding the fields of
/// the step's last recorded iteration: point data when a field has one
/// tuple per mesh point, cell data when it has one per cell (a tie goes by
/// the space: `P0`, `DG0`, `Q0`, `cell`, `FV` mean cells). Each step uses the
/// participant's mesh last recorded before its fields. Returns the files
/// written, each participant's VTU files followed by its PVD.
pub fn export_vtu(record: &RunRecord, out_dir: &Path) -> Result<Vec<PathBuf>, RecordError> {
    std::fs::create_dir_all(out_dir).map_err(|source| RecordError::Io {
        path: out_dir.to_path_buf(),
        action: "cannot create the export directory",
        source,
    })?;
    let mut written = Vec::new();
    for participant in record.participants() {
        let bad = |reason: String| RecordError::Export {
            path: record.path.clone(),
            participant: participant.to_string(),
            reason,
        };
        let pvd_path = out_dir.join(format!("{participant}.pvd"));
        let mut pvd = PvdWriter::new(&pvd_path).map_err(|e| bad(e.to_string()))?;
        for step in &record.steps {
            let frames: Vec<&FieldFrame> = record
                .fields
                .iter()
                .filter(|f| f.participant == participant && f.step == step.step)
                .collect();
            let Some(last_iteration) = frames.iter().map(|f| f.iteration).max() else {
                continue;
            };
            let frames =
                latest_per_field(frames.into_iter().filter(|f| f.iteration == last_iteration));
            let first_order = frames.iter().map(|f| f.order).min().unwrap_or(usize::MAX);
            let mesh = record.mesh_at(participant, first_order).ok_or_else(|| {
                bad(format!(
                    "fields of step {} were recorded before any mesh",
                    step.step
                ))
            })?;
            let n_points = mesh.mesh.n_points();
            let n_cells = mesh.mesh.n_cells();
            let cell_space = CELL_SPACES.contains(&mesh.space.as_str());
            let mut vtu_fields = Vec::with_capacity(frames.len());
            for f in &frames {
                let n = f.n_tuples();
                let location = match (n == n_points, n == n_cells) {
                    (true, true) if cell_space => Location::Cell,
                    (true, _) => Location::Point,
                    (false, true) => Location::Cell,
                    (false, false) => {
                        return Err(bad(format!(
                            "field `{}` of step {} iteration {} has {n} tuples; the mesh has {n_points} points and {n_cells} cells",
                            f.field, f.step, f.iteration
                        )))
                    }
                };
                vtu_fields.push(Field {
                    name: &f.field,
                    location,
                    components: f.components,
                    values: &f.values,
                });
            }
            let vtu = pvd
                .write_step(step.time, &mesh.mesh, &vtu_fields)
                .map_err(|e| bad(e.to_string()))?;
            written.push(vtu);
        }
        written.push(pvd_path);
    }
    Ok(written)
}

/// The last recorded frame of each field among `frames`, in field order of
/// first appearance.
fn latest_per_field<'r>(frames: impl Iterator<Item = &'r FieldFrame>) -> Vec<&'r FieldFrame> {
    let mut out: Vec<&FieldFrame> = Vec::new();
    for f in frames {
        match out.iter_mut().find(|g| g.field == f.field) {
            Some(g) if g.order < f.order => *g = f,
            Some(_) => {}
            None => out.push(f),
        }
    }
    out
}

/// The recorded frames of `names` for `participant` at (step, iteration),
/// in the order of `names`; the last one if a field was recorded twice.
pub fn field_set<'r>(
    record: &'r RunRecord,
    participant: &str,
    step: u64,
    iteration: u64,
    names: &[&str],
) -> Result<Vec<&'r FieldFrame>, RecordError> {
    let here =
        latest_per_field(record.fields.iter().filter(|f| {
            f.participant == participant && f.step == step && f.iteration == iteration
        }));
    names
        .iter()
        .map(|name| {
            here.iter()
                .find(|f| f.field == *name)
                .copied()
                .ok_or_else(|| RecordError::MissingField {
                    path: record.path.clone(),
                    participant: participant.to_string(),
                    step,
                    iteration,
                    field: name.to_string(),
                    recorded: if here.is_empty() {
                        "nothing".to_string()
                    } else {
                        here.iter()
                            .map(|f| f.field.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    },
                })
        })
        .collect()
}
