//! VTK XML UnstructuredGrid (`.vtu`) writer.
//!
//! Arrays are written inline as `format="binary"`: base64 of a little-endian
//! UInt64 byte count followed by the raw little-endian data
//! (`header_type="UInt64"`), which ParaView and meshio both read. Values are
//! Float64 so a written field round-trips bit for bit, NaN included.

use std::fmt::Write as _;
use std::fs;
use std::io::Write as _;
use std::path::Path;

use base64::engine::general_purpose::STANDARD as BASE64;
use base64::Engine as _;

use crate::mesh::Mesh;
use crate::MeshError;

/// Where the values of a field live.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Location {
    /// One tuple per mesh point.
    Point,
    /// One tuple per volume cell, in the order of `Mesh::iter_cells`.
    Cell,
}

/// A named field to write: `components` values per point or per cell,
/// interleaved (`[x0, y0, x1, y1, ...]` for a 2-vector).
#[derive(Clone, Copy, Debug)]
pub struct Field<'a> {
    pub name: &'a str,
    pub location: Location,
    pub components: usize,
    pub values: &'a [f64],
}

impl<'a> Field<'a> {
    /// A field with one tuple of `components` values per mesh point.
    pub fn point(name: &'a str, components: usize, values: &'a [f64]) -> Self {
        Field {
            name,
            location: Location::Point,
            components,
            values,
        }
    }

    /// A field with one tuple of `components` values per volume cell.
    pub fn cell(name: &'a str, components: usize, values: &'a [f64]) -> Self {
        Field {
            name,
            location: Location::Cell,
            components,
            values,
        }
    }
}

/// Name of the cell-data array that carries the region tags.
pub const REGION_ARRAY: &str = "region";

/// Write `mesh` (its volume cells, all blocks) and `fields` to `path`.
///
/// The file is written to a temporary sibling and renamed into place, so a
/// reader never sees a half-written file. Vector fields with
/// `components == mesh.dim == 2` are padded to three components with zeros,
/// because ParaView treats only 3-component arrays as vectors. A cell array
/// `region` holds the region tags.
pub fn write_vtu(path: &Path, mesh: &Mesh, fields: &[Field]) -> Result<(), MeshError> {
    let xml = vtu_string(mesh, fields)?;
    write_atomically(path, xml.as_bytes())
}

/// The VTU document for `mesh` and `fields` (what [`write_vtu`] writes).
pub fn vtu_string(mesh: &Mesh, fields: &[Field]) -> Result<String, MeshError> {
    check_fields(mesh, fields)?;
    let n_points = mesh.n_points();
    let n_cells = mesh.n_cells();

    let mut xml = String::with_capacity(64 + 40 * (n_points + n_cells));
    xml.push_str("<?xml version=\"1.0\"?>\n");
    xml.push_str(
        "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n",
    );
    xml.push_str("  <UnstructuredGrid>\n");
    let _ = writeln!(
        xml,
        "    <Piece NumberOfPoints=\"{n_points}\" NumberOfCells=\"{n_cells}\">"
    );

    // Point data first (VTK's order), then cell data, then geometry.
    xml.push_str("      <PointData>\n");
    for f in fields.iter().filter(|f| f.location == Location::Point) {
        push_field(&mut xml, mesh.dim, f);
    }
    xml.push_str("      </PointData>\n");

    xml.push_str("      <CellData>\n");
    let regions: Vec<i32> = mesh.iter_cells().map(|(_, _, _, tag)| tag).collect();
    push_array(&mut xml, "Int32", REGION_ARRAY, 1, &le_bytes_i32(&regions));
    for f in fields.iter().filter(|f| f.location == Location::Cell) {
        push_field(&mut xml, mesh.dim, f);
    }
    xml.push_str("      </CellData>\n");

    xml.push_str("      <Points>\n");
    let coords: Vec<f64> = mesh.points.iter().flatten().copied().collect();
    push_array(&mut xml, "Float64", "Points", 3, &le_bytes_f64(&coords));
    xml.push_str("      </Points>\n");

    xml.push_str("      <Cells>\n");
    let mut connectivity: Vec<i64> = Vec::new();
    let mut offsets: Vec<i64> = Vec::with_capacity(n_cells);
    let mut types: Vec<u8> = Vec::with_capacity(n_cells);
    for block in &mesh.cells {
        let nn = block.kind.n_nodes();
        for nodes in block.connectivity.chunks_exact(nn) {
            connectivity.extend(nodes.iter().map(|&n| n as i64));
            offsets.push(connectivity.len() as i64);
            types.push(block.kind.vtk_type());
        }
    }
    push_array(
        &mut xml,
        "Int64",
        "connectivity",
        1,
        &le_bytes_i64(&connectivity),
    );
    push_array(&mut xml, "Int64", "offsets", 1, &le_bytes_i64(&offsets));
    push_array(&mut xml, "UInt8", "types", 1, &types);
    xml.push_str("      </Cells>\n");

    xml.push_str("    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n");
    Ok(xml)
}

/// Reject fields whose length does not match the mesh, duplicate names and
/// connectivity that points outside the point list.
fn check_fields(mesh: &Mesh, fields: &[Field]) -> Result<(), MeshError> {
    let n_points = mesh.n_points();
    for block in &mesh.cells {
        let nn = block.kind.n_nodes();
        if block.connectivity.len() != nn * block.tags.len() {
            return Err(MeshError::Invalid(format!(
                "cannot write VTU: {} block has {} connectivity entries for {} cells",
                block.kind.name(),
                block.connectivity.len(),
                block.tags.len()
            )));
        }
        if let Some(&bad) = block.connectivity.iter().find(|&&n| n >= n_points) {
            return Err(MeshError::Invalid(format!(
                "cannot write VTU: {} block refers to node {bad} but the mesh has {n_points} points",
                block.kind.name()
            )));
        }
    }
    for (i, f) in fields.iter().enumerate() {
        if f.name.is_empty() {
            return Err(MeshError::Invalid(format!(
                "cannot write VTU: field #{i} has an empty name"
            )));
        }
        if f.components == 0 {
            return Err(MeshError::Invalid(format!(
                "cannot write VTU: field `{}` has 0 components",
                f.name
            )));
        }
        let (count, what) = match f.location {
            Location::Point => (n_points, "points"),
            Location::Cell => (mesh.n_cells(), "cells"),
        };
        if f.values.len() != count * f.components {
            return Err(MeshError::Invalid(format!(
                "cannot write VTU: field `{}` has {} values, expected {} ({count} {what} x {} components)",
                f.name,
                f.values.len(),
                count * f.components,
                f.components
            )));
        }
        if f.location == Location::Cell && f.name == REGION_ARRAY {
            return Err(MeshError::Invalid(format!(
                "cannot write VTU: cell field name `{REGION_ARRAY}` is reserved for the region tags"
            )));
        }
        let clash = fields[..i]
            .iter()
            .any(|g| g.location == f.location && g.name == f.name);
        if clash {
            return Err(MeshError::Invalid(format!(
                "cannot write VTU: two {} arrays are named `{}`",
                what.trim_end_matches('s'),
                f.name
            )));
        }
    }
    Ok(())
}

fn push_field(xml: &mut String, dim: usize, f: &Field) {
    if f.components == 2 && dim == 2 {
        let mut padded = Vec::with_capacity(f.values.len() / 2 * 3);
        for v in f.values.chunks_exact(2) {
            padded.extend_from_slice(&[v[0], v[1], 0.0]);
        }
        push_array(xml, "Float64", f.name, 3, &le_bytes_f64(&padded));
    } else {
        push_array(
            xml,
            "Float64",
            f.name,
            f.components,
            &le_bytes_f64(f.values),
        );
    }
}

/// One `<DataArray>` with base64 of (UInt64 byte count, data).
fn push_array(xml: &mut String, ty: &str, name: &str, components: usize, data: &[u8]) {
    // Scalars omit NumberOfComponents (VTK's default is 1) so readers such
    // as meshio give them shape (n,) rather than (n, 1).
    let components = if components == 1 {
        String::new()
    } else {
        format!(" NumberOfComponents=\"{components}\"")
    };
    let _ = write!(
        xml,
        "        <DataArray type=\"{ty}\" Name=\"{}\"{components} format=\"binary\">\n          ",
        escape_attr(name)
    );
    let mut raw = Vec::with_capacity(8 + data.len());
    raw.extend_from_slice(&(data.len() as u64).to_le_bytes());
    raw.extend_from_slice(data);
    BASE64.encode_string(&raw, xml);
    xml.push_str("\n        </DataArray>\n");
}

fn le_bytes_f64(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn le_bytes_i64(v: &[i64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn le_bytes_i32(v: &[i32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Escape text for use inside a double-quoted XML attribute.
pub(crate) fn escape_attr(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

/// Write `bytes` to a temporary file next to `path`, then rename it over
/// `path`: readers see the old file or the new one, never a partial one.
pub(crate) fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), MeshError> {
    let io_err = |p: &Path, e: std::io::Error| MeshError::Io {
        path: p.display().to_string(),
        reason: e.to_string(),
    };
    let file_name = path.file_name().ok_or_else(|| MeshError::Io {
        path: path.display().to_string(),
        reason: "not a file path".to_string(),
    })?;
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(file_name);
    tmp_name.push(".tmp");
    let tmp = path.with_file_name(tmp_name);
    {
        let mut f = fs::File::create(&tmp).map_err(|e| io_err(&tmp, e))?;
        f.write_all(bytes).map_err(|e| io_err(&tmp, e))?;
        f.flush().map_err(|e| io_err(&tmp, e))?;
    }
    fs::rename(&tmp, path).map_err(|e| io_err(path, e))
}
