//! ParaView data (`.pvd`) time series: one VTU per step plus a collection
//! file listing (time, file) pairs.

use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use super::vtu::{escape_attr, write_atomically, write_vtu, Field};
use crate::mesh::Mesh;
use crate::MeshError;

/// Writes a time series `DIR/<stem>.pvd` with its VTU files in
/// `DIR/<stem>/<stem>_<index:06>.vtu`.
///
/// The `.pvd` is rewritten (temporary file + rename) after every step, so
/// whatever happens to the process, the file on disk is a valid series of
/// every step written so far.
#[derive(Debug)]
pub struct PvdWriter {
    pvd_path: PathBuf,
    stem: String,
    vtu_dir: PathBuf,
    /// (time, path of the VTU relative to the .pvd's directory).
    steps: Vec<(f64, String)>,
}

impl PvdWriter {
    /// Start a new series at `pvd_path` (e.g. `DIR/solid.pvd`; the VTU files go
    /// to `DIR/solid/solid_000000.vtu`, ...). Creates the directories and
    /// writes an empty, valid `.pvd` right away. An existing series of the
    /// same name is replaced step by step (its `.pvd` immediately).
    pub fn new(pvd_path: &Path) -> Result<Self, MeshError> {
        let bad = |reason: String| MeshError::Io {
            path: pvd_path.display().to_string(),
            reason,
        };
        let stem = pvd_path
            .file_stem()
            .and_then(|s| s.to_str())
            .filter(|s| !s.is_empty())
            .ok_or_else(|| bad("a .pvd path needs a UTF-8 file name".to_string()))?
            .to_string();
        let parent = pvd_path.parent().map(Path::to_path_buf).unwrap_or_default();
        let vtu_dir = parent.join(&stem);
        fs::create_dir_all(&vtu_dir).map_err(|e| MeshError::Io {
            path: vtu_dir.display().to_string(),
            reason: format!("cannot create the VTU directory: {e}"),
        })?;
        let writer = PvdWriter {
            pvd_path: pvd_path.to_path_buf(),
            stem,
            vtu_dir,
            steps: Vec::new(),
        };
        writer.write_collection()?;
        Ok(writer)
    }

    /// Write one VTU for `time` and rewrite the `.pvd`. Returns the VTU path.
    pub fn write_step(
        &mut self,
        time: f64,
        mesh: &Mesh,
        fields: &[Field],
    ) -> Result<PathBuf, MeshError> {
        let file_name = format!("{}_{:06}.vtu", self.stem, self.steps.len());
        let vtu_path = self.vtu_dir.join(&file_name);
        if !time.is_finite() {
            return Err(MeshError::Invalid(format!(
                "time series {}: step time must be finite, got {time}",
                self.pvd_path.display()
            )));
        }
        write_vtu(&vtu_path, mesh, fields)?;
        self.steps
            .push((time, format!("{}/{}", self.stem, file_name)));
        if let Err(e) = self.write_collection() {
            self.steps.pop();
            return Err(e);
        }
        Ok(vtu_path)
    }

    /// Path of the `.pvd` collection file.
    pub fn pvd_path(&self) -> &Path {
        &self.pvd_path
    }

    /// Number of steps written so far.
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    fn write_collection(&self) -> Result<(), MeshError> {
        let mut xml = String::new();
        xml.push_str("<?xml version=\"1.0\"?>\n");
        xml.push_str(
            "<VTKFile type=\"Collection\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n",
        );
        xml.push_str("  <Collection>\n");
        for (time, file) in &self.steps {
            let _ = writeln!(
                xml,
                "    <DataSet timestep=\"{}\" group=\"\" part=\"0\" file=\"{}\"/>",
                format_time(*time),
                escape_attr(file)
            );
        }
        xml.push_str("  </Collection>\n</VTKFile>\n");
        write_atomically(&self.pvd_path, xml.as_bytes())
    }
}

/// Shortest text that parses back to exactly `t`; exponent form for very
/// small or large magnitudes so times like 1e-9 stay readable.
fn format_time(t: f64) -> String {
    let a = t.abs();
    if t == 0.0 || (1e-4..1e15).contains(&a) {
        format!("{t}")
    } else {
        format!("{t:e}")
    }
}
