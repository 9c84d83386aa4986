//! Binary payloads of the mesh and field channels (layout in the module
//! docs of [`super`]).

use std::collections::BTreeMap;

use tfsi_mesh::{CellBlock, CellKind, Mesh};

pub(crate) const FIELD_MAGIC: &[u8; 8] = b"TFSIFELD";
pub(crate) const MESH_MAGIC: &[u8; 8] = b"TFSIMESH";
pub(crate) const FORMAT_VERSION: u32 = 1;
pub(crate) const FIELD_HEADER_LEN: usize = 48;
pub(crate) const FIELD_ENCODING: &str = "tfsi.field.v1";
pub(crate) const MESH_ENCODING: &str = "tfsi.mesh.v1";

/// Header of one field frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FieldHeader {
    pub components: u32,
    pub step: u64,
    pub iteration: u64,
    pub time: f64,
}

/// Append the frame for `values` to `out` (cleared first; reused between
/// calls so big fields cost one copy and no allocation).
pub(crate) fn encode_field(out: &mut Vec<u8>, header: FieldHeader, values: &[f64]) {
    out.clear();
    out.reserve(FIELD_HEADER_LEN + 8 * values.len());
    out.extend_from_slice(FIELD_MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&header.components.to_le_bytes());
    out.extend_from_slice(&header.step.to_le_bytes());
    out.extend_from_slice(&header.iteration.to_le_bytes());
    out.extend_from_slice(&header.time.to_le_bytes());
    out.extend_from_slice(&(values.len() as u64).to_le_bytes());
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

pub(crate) fn decode_field(data: &[u8]) -> Result<(FieldHeader, Vec<f64>), String> {
    let mut r = Cursor::new(data);
    r.magic(FIELD_MAGIC)?;
    r.version()?;
    let components = r.u32()?;
    let step = r.u64()?;
    let iteration = r.u64()?;
    let time = r.f64()?;
    let n = r.u64()?;
    if components == 0 {
        return Err("field frame with 0 components".to_string());
    }
    if n % components as u64 != 0 {
        return Err(format!(
            "{n} values do not split into tuples of {components} components"
        ));
    }
    let values = r.f64s(n)?;
    r.end()?;
    Ok((
        FieldHeader {
            components,
            step,
            iteration,
            time,
        },
        values,
    ))
}

pub(crate) fn encode_mesh(mesh: &Mesh, space: &str) -> Vec<u8> {
    let blocks_len: usize = mesh
        .cells
        .iter()
        .chain(&mesh.facets)
        .map(|b| 12 + 8 * b.connectivity.len() + 4 * b.tags.len())
        .sum();
    let mut out = Vec::with_capacity(64 + space.len() + 24 * mesh.points.len() + blocks_len);
    out.extend_from_slice(MESH_MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(mesh.dim as u32).to_le_bytes());
    put_str(&mut out, space);
    out.extend_from_slice(&(mesh.points.len() as u64).to_le_bytes());
    for p in &mesh.points {
        for c in p {
            out.extend_from_slice(&c.to_le_bytes());
        }
    }
    for blocks in [&mesh.cells, &mesh.facets] {
        out.extend_from_slice(&(blocks.len() as u32).to_le_bytes());
        for b in blocks {
            out.extend_from_slice(&b.kind.gmsh_type().to_le_bytes());
            out.extend_from_slice(&(b.tags.len() as u64).to_le_bytes());
            for &n in &b.connectivity {
                out.extend_from_slice(&(n as u64).to_le_bytes());
            }
            for t in &b.tags {
                out.extend_from_slice(&t.to_le_bytes());
            }
        }
    }
    for names in [&mesh.boundary_names, &mesh.region_names] {
        out.extend_from_slice(&(names.len() as u32).to_le_bytes());
        for (name, tag) in names {
            put_str(&mut out, name);
            out.extend_from_slice(&tag.to_le_bytes());
        }
    }
    out
}

pub(crate) fn decode_mesh(data: &[u8]) -> Result<(Mesh, String), String> {
    let mut r = Cursor::new(data);
    r.magic(MESH_MAGIC)?;
    r.version()?;
    let dim = r.u32()? as usize;
    if dim != 2 && dim != 3 {
        return Err(format!("spatial dimension must be 2 or 3, got {dim}"));
    }
    let space = r.str()?;
    let n_points = r.u64()?;
    let coords = r.f64s(
        n_points
            .checked_mul(3)
            .ok_or_else(|| format!("point count {n_points} overflows"))?,
    )?;
    let points = coords.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let mut mesh = Mesh {
        dim,
        points,
        ..Mesh::default()
    };
    for which in 0..2 {
        let n_blocks = r.u32()?;
        let mut blocks = Vec::new();
        for _ in 0..n_blocks {
            let code = r.i32()?;
            let kind = CellKind::from_gmsh_type(code)
                .ok_or_else(|| format!("unknown cell kind (Gmsh element type {code})"))?;
            let n_cells = r.u64()?;
            let n_conn = n_cells
                .checked_mul(kind.n_nodes() as u64)
                .ok_or_else(|| format!("cell count {n_cells} overflows"))?;
            let mut block = CellBlock::new(kind);
            block.connectivity = r
                .u64s(n_conn)?
                .into_iter()
                .map(|n| {
                    if n < n_points {
                        Ok(n as usize)
                    } else {
                        Err(format!(
                            "{} block refers to point {n} but the mesh has {n_points}",
                            kind.name()
                        ))
                    }
                })
                .collect::<Result<_, _>>()?;
            block.tags = r.i32s(n_cells)?;
            blocks.push(block);
        }
        if which == 0 {
            mesh.cells = blocks;
        } else {
            mesh.facets = blocks;
        }
    }
    mesh.boundary_names = r.names()?;
    mesh.region_names = r.names()?;
    r.end()?;
    Ok((mesh, space))
}

fn put_str(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

/// Bounds-checked little-endian reads: a damaged payload is an error, never
/// a panic or a huge allocation.
struct Cursor<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn new(data: &'a [u8]) -> Self {
        Cursor { data, pos: 0 }
    }

    fn take(&mut self, n: u64, what: &str) -> Result<&'a [u8], String> {
        let left = (self.data.len() - self.pos) as u64;
        if n > left {
            return Err(format!(
                "payload ends at byte {} but {what} needs {n} more bytes (only {left} left)",
                self.data.len()
            ));
        }
        let s = &self.data[self.pos..self.pos + n as usize];
        self.pos += n as usize;
        Ok(s)
    }

    fn magic(&mut self, magic: &[u8; 8]) -> Result<(), String> {
        let got = self.take(8, "the magic")?;
        if got != magic {
            return Err(format!(
                "bad magic {:?}, expected {:?}",
                String::from_utf8_lossy(got),
                String::from_utf8_lossy(magic)
            ));
        }
        Ok(())
    }

    fn version(&mut self) -> Result<(), String> {
        let v = self.u32()?;
        if v != FORMAT_VERSION {
            return Err(format!(
                "format version {v}; this reader knows version {FORMAT_VERSION}"
            ));
        }
        Ok(())
    }

    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(
            self.take(4, "a u32")?.try_into().unwrap(),
        ))
    }

    fn i32(&mut self) -> Result<i32, String> {
        Ok(i32::from_le_bytes(
            self.take(4, "an i32")?.try_into().unwrap(),
        ))
    }

    fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(
            self.take(8, "a u64")?.try_into().unwrap(),
        ))
    }

    fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_le_bytes(
            self.take(8, "an f64")?.try_into().unwrap(),
        ))
    }

    fn array(&mut self, n: u64, size: u64, what: &str) -> Result<&'a [u8], String> {
        let bytes = n
            .checked_mul(size)
            .ok_or_else(|| format!("{what} count {n} overflows"))?;
        self.take(bytes, what)
    }

    fn f64s(&mut self, n: u64) -> Result<Vec<f64>, String> {
        let b = self.array(n, 8, "f64 array")?;
        Ok(b.chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect())
    }

    fn u64s(&mut self, n: u64) -> Result<Vec<u64>, String> {
        let b = self.array(n, 8, "u64 array")?;
        Ok(b.chunks_exact(8)
            .map(|c| u64::from_le_bytes(c.try_into().unwrap()))
            .collect())
    }

    fn i32s(&mut self, n: u64) -> Result<Vec<i32>, String> {
        let b = self.array(n, 4, "i32 array")?;
        Ok(b.chunks_exact(4)
            .map(|c| i32::from_le_bytes(c.try_into().unwrap()))
            .collect())
    }

    fn str(&mut self) -> Result<String, String> {
        let n = self.u32()?;
        let b = self.take(n as u64, "a string")?;
        String::from_utf8(b.to_vec()).map_err(|_| "a name is not UTF-8".to_string())
    }

    fn names(&mut self) -> Result<BTreeMap<String, i32>, String> {
        let n = self.u32()?;
        let mut out = BTreeMap::new();
        for _ in 0..n {
            let name = self.str()?;
            let tag = self.i32()?;
            out.insert(name, tag);
        }
        Ok(out)
    }

    fn end(&self) -> Result<(), String> {
        if self.pos == self.data.len() {
            Ok(())
        } else {
            Err(format!(
                "{} unexpected bytes after the end of the payload",
                self.data.len() - self.pos
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tfsi_mesh::generate::{rectangle, Shape};

    #[test]
    fn field_frame_round_trip_and_damage() {
        let values = [1.5, -0.0, f64::NAN, f64::INFINITY, 3e-300, 7.0];
        let header = FieldHeader {
            components: 2,
            step: 4,
            iteration: 7,
            time: 0.125,
        };
        let mut buf = Vec::new();
        encode_field(&mut buf, header, &values);
        assert_eq!(buf.len(), FIELD_HEADER_LEN + 8 * values.len());
        let (h, v) = decode_field(&buf).unwrap();
        assert_eq!(h, header);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&v), bits(&values));
        // Cut anywhere: an error, never a panic.
        for cut in 0..buf.len() {
            assert!(decode_field(&buf[..cut]).is_err(), "cut at {cut}");
        }
        let mut bad = buf.clone();
        bad[0] = b'X';
        assert!(decode_field(&bad).unwrap_err().contains("magic"));
    }

    #[test]
    fn mesh_round_trip_and_damage() {
        let mesh = rectangle([0.0, 0.0], [2.0, 1.0], 3, 2, Shape::Triangle).unwrap();
        let buf = encode_mesh(&mesh, "P1");
        let (back, space) = decode_mesh(&buf).unwrap();
        assert_eq!(space, "P1");
        assert_eq!(back, mesh);
        for cut in 0..buf.len() {
            assert!(decode_mesh(&buf[..cut]).is_err(), "cut at {cut}");
        }
    }
}
