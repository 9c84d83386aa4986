//! Gmsh MSH 4.1 reader (ASCII and binary), built on the `mshio` parser.
//!
//! What becomes what:
//! - the mesh dimension is the highest dimension of any element in the file;
//! - elements of that dimension become `cells`, their region tag is the
//!   physical tag of their entity (0 if the entity is in no physical group);
//! - elements one dimension lower become `facets` with the physical tag as
//!   boundary tag; lower-dimensional elements are ignored;
//! - `$PhysicalNames` of those two dimensions fill `region_names` and
//!   `boundary_names`;
//! - only nodes of the cells are kept, numbered contiguously in file order
//!   (a node on no cell would be a singular row for a solver); a boundary
//!   element using any other node is an error.
//!
//! Orientation: Gmsh meshes a plane surface whose boundary loop runs
//! clockwise with clockwise elements. If every cell of a 2D mesh is
//! clockwise, each cell's nodes are reordered to counter-clockwise (same
//! vertices, same edge midpoints); a mesh with both orientations is an error
//! naming the first odd cell. Boundary facets are then ordered like the
//! matching face of their cell, so facet normals point out of the mesh as
//! they do for the generated meshes.

use std::collections::{BTreeMap, HashMap};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use mshio::{ElementType, MshFile};

use crate::cell::CellKind;
use crate::mesh::{facet_nodes, CellBlock, Mesh};
use crate::MeshError;

/// Read a Gmsh MSH 4.1 file (ASCII or binary) into a validated mesh.
pub fn read_msh(path: &Path) -> Result<Mesh, MeshError> {
    let bytes = std::fs::read(path).map_err(|e| MeshError::Io {
        path: path.display().to_string(),
        reason: format!("cannot read the mesh file: {e}"),
    })?;
    read_msh_bytes(&bytes, &path.display().to_string())
}

/// Read MSH 4.1 content; `source` names it in error messages (a path).
pub fn read_msh_bytes(bytes: &[u8], source: &str) -> Result<Mesh, MeshError> {
    let fail = |reason: String| MeshError::Io {
        path: source.to_string(),
        reason,
    };
    check_header(bytes).map_err(fail)?;
    // mshio panics (`unimplemented!`) on a few malformed headers; a bad
    // file must be an error, not a crash of the caller.
    let parsed = catch_unwind(AssertUnwindSafe(|| {
        mshio::parse_msh_bytes(bytes).map_err(|e| describe_parse_error(bytes, &e))
    }))
    .map_err(|_| fail("the MSH parser failed on malformed content".to_string()))?;
    let msh = parsed.map_err(fail)?;
    let names = physical_names(bytes).map_err(fail)?;
    let node_tags = node_tags_in_file_order(bytes, &msh).map_err(fail)?;
    build_mesh(&msh, &node_tags, &names).map_err(fail)
}

/// Check the `$MeshFormat` line before handing the bytes to mshio, which
/// only understands version 4.1 and panics on unusual data sizes.
fn check_header(bytes: &[u8]) -> Result<(), String> {
    let text = String::from_utf8_lossy(&bytes[..bytes.len().min(256)]);
    let mut lines = text.lines().map(str::trim);
    if lines.next() != Some("$MeshFormat") {
        return Err("not a Gmsh MSH file (it does not start with `$MeshFormat`)".to_string());
    }
    let format = lines.next().unwrap_or("");
    let fields: Vec<&str> = format.split_whitespace().collect();
    if fields.len() != 3 {
        return Err(format!("malformed `$MeshFormat` line `{format}`"));
    }
    if fields[0] != "4.1" {
        return Err(format!(
            "MSH format version {} is not supported; export as version 4.1 (gmsh -format msh41)",
            fields[0]
        ));
    }
    if fields[2] != "4" && fields[2] != "8" {
        return Err(format!(
            "unsupported data size {} in `$MeshFormat` (expected 8)",
            fields[2]
        ));
    }
    Ok(())
}

/// A short message from mshio's error: the innermost problem, the section it
/// was in and the line (ASCII) or byte offset where it happened. mshio's own
/// Display would append a hex dump of the rest of the file.
fn describe_parse_error(bytes: &[u8], e: &mshio::MshParserError<&[u8]>) -> String {
    let errors: Vec<_> = e.filter_msh_errors().collect();
    let Some((at, kind)) = errors.first() else {
        return "cannot parse the file as MSH 4.1".to_string();
    };
    let offset = (at.as_ptr() as usize).saturating_sub(bytes.as_ptr() as usize);
    let offset = offset.min(bytes.len());
    let line = bytes[..offset].iter().filter(|&&b| b == b'\n').count() + 1;
    let context: Vec<String> = errors[1..]
        .iter()
        .rev()
        .map(|(_, k)| k.to_string())
        .collect();
    let within = if context.is_empty() {
        String::new()
    } else {
        format!(" (in {})", context.join(" > "))
    };
    format!("parse error near line {line} (byte {offset}){within}: {kind}")
}

/// Binary MSH files write the int 1 right after the `$MeshFormat` line.
fn binary_is_little_endian(bytes: &[u8]) -> bool {
    section(bytes, "MeshFormat")
        .and_then(|b| {
            let nl = b.iter().position(|&c| c == b'\n')?;
            b.get(nl + 1..nl + 5)
        })
        .is_none_or(|one| one == [1, 0, 0, 0])
}

/// The `$PhysicalNames` section (always ASCII, also in binary files):
/// (dimension, tag) -> name.
fn physical_names(bytes: &[u8]) -> Result<HashMap<(i32, i32), String>, String> {
    let mut names = HashMap::new();
    let Some(body) = section(bytes, "PhysicalNames") else {
        return Ok(names);
    };
    let text = String::from_utf8_lossy(body);
    let mut lines = text.lines().map(str::trim).filter(|l| !l.is_empty());
    let count: usize = lines
        .next()
        .and_then(|l| l.parse().ok())
        .ok_or("`$PhysicalNames` does not start with the number of names")?;
    for _ in 0..count {
        let line = lines
            .next()
            .ok_or("`$PhysicalNames` has fewer names than it announces")?;
        let bad = || format!("malformed physical name line `{line}` (expected: dim tag \"name\")");
        let mut parts = line.splitn(3, char::is_whitespace);
        let dim: i32 = parts.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
        let tag: i32 = parts
            .next()
            .and_then(|s| s.trim().parse().ok())
            .ok_or_else(bad)?;
        let name = parts.next().ok_or_else(bad)?.trim();
        let name = name
            .strip_prefix('"')
            .and_then(|n| n.strip_suffix('"'))
            .ok_or_else(bad)?;
        names.insert((dim, tag), name.to_string());
    }
    Ok(names)
}

/// The bytes between the `$Name` line and the `$EndName` line.
fn section<'a>(bytes: &'a [u8], name: &str) -> Option<&'a [u8]> {
    let start_tag = format!("${name}");
    let end_tag = format!("$End{name}");
    let start = find_line(bytes, start_tag.as_bytes(), 0)?;
    let body_start = start + start_tag.len();
    let body_start = body_start + line_break_len(&bytes[body_start..]);
    let end = find_line(bytes, end_tag.as_bytes(), body_start)?;
    Some(&bytes[body_start..end])
}

/// Position of a line consisting of `tag` (at file start or after '\n',
/// followed by a line break), searching from `from`.
fn find_line(bytes: &[u8], tag: &[u8], from: usize) -> Option<usize> {
    let mut i = from;
    while i + tag.len() <= bytes.len() {
        let at_line_start = i == 0 || bytes[i - 1] == b'\n';
        if at_line_start && bytes[i..].starts_with(tag) {
            let rest = &bytes[i + tag.len()..];
            if rest.is_empty() || line_break_len(rest) > 0 {
                return Some(i);
            }
        }
        i += 1;
    }
    None
}

fn line_break_len(b: &[u8]) -> usize {
    if b.starts_with(b"\r\n") {
        2
    } else if b.starts_with(b"\n") {
        1
    } else {
        0
    }
}

/// The node tags of the `$Nodes` section in file order.
///
/// mshio keeps the tags only when they are sparse; when they are dense it
/// assumes file order equals tag order, which MSH 4.1 does not promise
/// (blocks may come in any order). So the tags are read here; the
/// coordinates come from mshio in the same order.
fn node_tags_in_file_order(bytes: &[u8], msh: &MshFile<u64, i32, f64>) -> Result<Vec<u64>, String> {
    let Some(body) = section(bytes, "Nodes") else {
        return Ok(Vec::new());
    };
    let h = &msh.header;
    let mut tags = Vec::new();
    if h.file_type == 0 {
        let text = std::str::from_utf8(body).map_err(|_| "`$Nodes` is not valid text")?;
        let tokens: Vec<&str> = text.split_ascii_whitespace().collect();
        let mut pos = 0usize;
        let mut next = |what: &str| -> Result<u64, String> {
            let t = tokens
                .get(pos)
                .ok_or_else(|| format!("`$Nodes` ends early: expected {what}"))?;
            pos += 1;
            // Entity dimensions and tags are ints; only counts and node
            // tags need to be non-negative.
            t.parse::<u64>()
                .or_else(|_| t.parse::<i64>().map(|v| v as u64))
                .or_else(|_| t.parse::<f64>().map(|_| 0))
                .map_err(|_| format!("`$Nodes`: expected {what}, found `{t}`"))
        };
        let blocks = next("the number of entity blocks")?;
        for _ in 0..3 {
            next("the node counts")?;
        }
        for _ in 0..blocks {
            for _ in 0..3 {
                next("a node block header")?;
            }
            let n = next("the number of nodes in a block")?;
            for _ in 0..n {
                tags.push(next("a node tag")?);
            }
            for _ in 0..3 * n {
                next("a coordinate")?;
            }
        }
    } else {
        let mut r = BinReader {
            bytes: body,
            pos: 0,
            little: binary_is_little_endian(bytes),
        };
        let st = h.size_t_size;
        let blocks = r.uint(st)?;
        for _ in 0..3 {
            r.uint(st)?;
        }
        for _ in 0..blocks {
            for _ in 0..3 {
                r.uint(h.int_size)?;
            }
            let n = r.uint(st)?;
            for _ in 0..n {
                tags.push(r.uint(st)?);
            }
            let coords = usize::try_from(n)
                .ok()
                .and_then(|n| n.checked_mul(3 * h.float_size))
                .ok_or("`$Nodes`: node block size out of range")?;
            r.skip(coords)?;
        }
    }
    Ok(tags)
}

struct BinReader<'a> {
    bytes: &'a [u8],
    pos: usize,
    little: bool,
}

impl BinReader<'_> {
    fn uint(&mut self, size: usize) -> Result<u64, String> {
        if size > 8 || self.pos + size > self.bytes.len() {
            return Err("`$Nodes` ends early (binary)".to_string());
        }
        let b = &self.bytes[self.pos..self.pos + size];
        self.pos += size;
        let mut v = 0u64;
        for i in 0..size {
            let byte = if self.little { b[size - 1 - i] } else { b[i] };
            v = (v << 8) | byte as u64;
        }
        Ok(v)
    }

    fn skip(&mut self, n: usize) -> Result<(), String> {
        if self.pos + n > self.bytes.len() {
            return Err("`$Nodes` ends early (binary)".to_string());
        }
        self.pos += n;
        Ok(())
    }
}

/// Physical tag of every entity (dim, tag); entities in several groups are
/// reported when their elements are used.
fn entity_physicals(msh: &MshFile<u64, i32, f64>) -> HashMap<(i32, i32), Vec<i32>> {
    let mut map = HashMap::new();
    if let Some(e) = &msh.data.entities {
        for p in &e.points {
            map.insert((0, p.tag), p.physical_tags.clone());
        }
        for c in &e.curves {
            map.insert((1, c.tag), c.physical_tags.clone());
        }
        for s in &e.surfaces {
            map.insert((2, s.tag), s.physical_tags.clone());
        }
        for v in &e.volumes {
            map.insert((3, v.tag), v.physical_tags.clone());
        }
    }
    map
}

fn kind_of(t: ElementType) -> Option<CellKind> {
    CellKind::from_gmsh_type(t as i32)
}

fn build_mesh(
    msh: &MshFile<u64, i32, f64>,
    node_tags: &[u64],
    names: &HashMap<(i32, i32), String>,
) -> Result<Mesh, String> {
    let elements = msh
        .data
        .elements
        .as_ref()
        .ok_or_else(|| "the file has no `$Elements` section".to_string())?;
    let dim = elements
        .element_blocks
        .iter()
        .filter(|b| !b.elements.is_empty())
        .map(|b| b.entity_dim)
        .max()
        .unwrap_or(0);
    if dim != 2 && dim != 3 {
        return Err(format!(
            "the file has no 2D or 3D elements (highest element dimension {dim})"
        ));
    }

    // Coordinates in file order; mshio and `node_tags` agree on the order.
    let mut coords: Vec<[f64; 3]> = Vec::new();
    if let Some(nodes) = &msh.data.nodes {
        for b in &nodes.node_blocks {
            coords.extend(b.nodes.iter().map(|n| [n.x, n.y, n.z]));
        }
    }
    if coords.len() != node_tags.len() {
        return Err(format!(
            "`$Nodes` lists {} node tags but {} coordinates",
            node_tags.len(),
            coords.len()
        ));
    }
    let mut file_index: HashMap<u64, usize> = HashMap::with_capacity(node_tags.len());
    for (i, &t) in node_tags.iter().enumerate() {
        if file_index.insert(t, i).is_some() {
            return Err(format!("node tag {t} appears twice in `$Nodes`"));
        }
    }

    let physicals = entity_physicals(msh);
    // Cells first, then facets, so facets can be checked against the cells.
    // Connectivity holds file indices of nodes until the renumbering below.
    let mut cells: Vec<CellBlock> = Vec::new();
    let mut facets: Vec<CellBlock> = Vec::new();
    // Per cell block: the Gmsh element tag of each cell (for messages).
    let mut cell_element_tags: Vec<Vec<u64>> = Vec::new();
    let mut local: Vec<usize> = Vec::new();
    for edim in [dim, dim - 1] {
        for block in elements.element_blocks.iter() {
            if block.entity_dim != edim || block.elements.is_empty() {
                continue;
            }
            let kind = kind_of(block.element_type)
                .filter(|k| k.dim() as i32 == edim)
                .ok_or_else(|| {
                    format!(
                        "element type {} ({:?}, entity {} of dimension {edim}) is not supported; \
                         supported {edim}D types: {}",
                        block.element_type as i32,
                        block.element_type,
                        block.entity_tag,
                        supported_types(edim)
                    )
                })?;
            let groups = physicals
                .get(&(edim, block.entity_tag))
                .cloned()
                .unwrap_or_default();
            let tags: Vec<i32> = if groups.is_empty() { vec![0] } else { groups };
            if edim == dim && tags.len() > 1 {
                return Err(format!(
                    "volume entity {} is in {} physical groups {:?}; a cell needs exactly one region",
                    block.entity_tag,
                    tags.len(),
                    tags
                )
                );
            }
            let target = if edim == dim { &mut cells } else { &mut facets };
            let bi = match target.iter().position(|b| b.kind == kind) {
                Some(i) => i,
                None => {
                    target.push(CellBlock::new(kind));
                    if edim == dim {
                        cell_element_tags.push(Vec::new());
                    }
                    target.len() - 1
                }
            };
            for el in &block.elements {
                if el.nodes.len() != kind.n_nodes() {
                    return Err(format!(
                        "element {} has {} nodes, a {} needs {}",
                        el.element_tag,
                        el.nodes.len(),
                        kind.name(),
                        kind.n_nodes()
                    ));
                }
                local.clear();
                for &t in &el.nodes {
                    local.push(*file_index.get(&t).ok_or_else(|| {
                        format!(
                            "element {} refers to node {t}, which `$Nodes` does not list",
                            el.element_tag
                        )
                    })?);
                }
                // A facet in several physical groups is kept once per group.
                for &tag in &tags {
                    target[bi].push(&local, tag);
                }
                if edim == dim {
                    cell_element_tags[bi].push(el.element_tag);
                }
            }
        }
    }
    if cells.is_empty() {
        return Err(format!("the file has no {dim}D elements"));
    }

    // Keep the nodes of cells, numbered in file order.
    let mut new_index: Vec<usize> = vec![usize::MAX; coords.len()];
    for b in &cells {
        for &fi in &b.connectivity {
            new_index[fi] = 0;
        }
    }
    let mut points: Vec<[f64; 3]> = Vec::new();
    for (fi, slot) in new_index.iter_mut().enumerate() {
        if *slot == 0 {
            *slot = points.len();
            points.push(coords[fi]);
        }
    }
    for b in &mut cells {
        for n in &mut b.connectivity {
            *n = new_index[*n];
        }
    }
    for b in &mut facets {
        for n in &mut b.connectivity {
            let i = new_index[*n];
            if i == usize::MAX {
                return Err(format!(
                    "a boundary element ({}) uses node {}, which is on no {dim}D element",
                    b.kind.name(),
                    node_tags[*n]
                ));
            }
            *n = i;
        }
    }
    if dim == 2 {
        if let Some(fi) =
            (0..coords.len()).find(|&fi| new_index[fi] != usize::MAX && coords[fi][2] != 0.0)
        {
            return Err(format!(
                "2D mesh with a node off the plane z = 0 (node {}, z = {})",
                node_tags[fi], coords[fi][2]
            ));
        }
    }

    let mut mesh = Mesh {
        dim: dim as usize,
        points,
        cells,
        facets,
        boundary_names: BTreeMap::new(),
        region_names: BTreeMap::new(),
    };
    for (&(d, tag), name) in names {
        if d == dim {
            mesh.region_names.insert(name.clone(), tag);
        } else if d == dim - 1 {
            mesh.boundary_names.insert(name.clone(), tag);
        }
    }
    if mesh.dim == 2 {
        orient_counter_clockwise(&mut mesh, &cell_element_tags)?;
    }
    orient_facets_outward(&mut mesh);
    mesh.validate().map_err(|e| match e {
        MeshError::BadElement { cell, .. } => {
            let tag = element_tag_of(&mesh, &cell_element_tags, cell);
            format!("{e} (Gmsh element {tag})")
        }
        e => e.to_string(),
    })?;
    Ok(mesh)
}

fn element_tag_of(mesh: &Mesh, tags: &[Vec<u64>], cell: usize) -> u64 {
    let mut c = cell;
    for (b, block) in mesh.cells.iter().enumerate() {
        if c < block.len() {
            return tags[b][c];
        }
        c -= block.len();
    }
    0
}

fn supported_types(dim: i32) -> String {
    CellKind::ALL[1..]
        .iter()
        .filter(|k| k.dim() as i32 == dim)
        .map(|k| format!("{} ({})", k.gmsh_type(), k.name()))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Twice the signed area of a 2D cell's vertex polygon (positive when
/// counter-clockwise).
fn signed_area2(points: &[[f64; 3]], vertices: &[usize]) -> f64 {
    let n = vertices.len();
    (0..n)
        .map(|i| {
            let a = points[vertices[i]];
            let b = points[vertices[(i + 1) % n]];
            a[0] * b[1] - a[1] * b[0]
        })
        .sum()
}

/// Node permutation that reverses a 2D cell's orientation: vertex 0 stays,
/// the others run backwards, and edge midpoints follow their edges.
fn reversal(kind: CellKind) -> &'static [usize] {
    match kind {
        CellKind::Tri3 => &[0, 2, 1],
        CellKind::Tri6 => &[0, 2, 1, 5, 4, 3],
        CellKind::Quad4 => &[0, 3, 2, 1],
        CellKind::Quad9 => &[0, 3, 2, 1, 7, 6, 5, 4, 8],
        _ => &[],
    }
}

fn orient_counter_clockwise(mesh: &mut Mesh, element_tags: &[Vec<u64>]) -> Result<(), String> {
    let (mut ccw, mut cw) = (0usize, 0usize);
    let mut first_cw = None;
    let mut first_ccw = None;
    for (c, kind, nodes, _) in mesh.iter_cells() {
        let a = signed_area2(&mesh.points, &nodes[..kind.n_vertices()]);
        if a > 0.0 {
            ccw += 1;
            first_ccw.get_or_insert(c);
        } else if a < 0.0 {
            cw += 1;
            first_cw.get_or_insert(c);
        }
    }
    if cw == 0 {
        return Ok(());
    }
    if ccw > 0 {
        // Name the first cell of the minority orientation.
        let (odd, what) = if cw <= ccw {
            (first_cw.unwrap_or(0), "clockwise")
        } else {
            (first_ccw.unwrap_or(0), "counter-clockwise")
        };
        let tag = element_tag_of(mesh, element_tags, odd);
        return Err(format!(
            "cell {odd} (Gmsh element {tag}) is {what} but the mesh mixes orientations \
             ({ccw} counter-clockwise, {cw} clockwise cells); reorient the surfaces in Gmsh \
             (e.g. `ReverseMesh Surface{{...}};`)"
        ));
    }
    for b in &mut mesh.cells {
        let perm = reversal(b.kind);
        let nn = b.kind.n_nodes();
        let mut tmp = vec![0; nn];
        for cell in b.connectivity.chunks_exact_mut(nn) {
            for (t, &p) in tmp.iter_mut().zip(perm) {
                *t = cell[p];
            }
            cell.copy_from_slice(&tmp);
        }
    }
    Ok(())
}

/// Order each facet that lies on exactly one cell like that cell's face, so
/// its normal points out of the cell. Facets inside the mesh (interfaces)
/// keep the file's order.
fn orient_facets_outward(mesh: &mut Mesh) {
    let key = |nodes: &[usize], nv: usize| {
        let mut k = [usize::MAX; 4];
        k[..nv].copy_from_slice(&nodes[..nv]);
        k.sort_unstable();
        k
    };
    // Only faces that match a file facet are collected (there are far
    // fewer facets than cell faces).
    let mut faces: HashMap<[usize; 4], (Vec<usize>, u32)> = HashMap::new();
    for b in &mesh.facets {
        let (nn, nv) = (b.kind.n_nodes(), b.kind.n_vertices());
        for f in b.connectivity.chunks_exact(nn) {
            faces.insert(key(f, nv), (Vec::new(), 0));
        }
    }
    for (_, kind, nodes, _) in mesh.iter_cells() {
        for (fi, f) in kind.facets().iter().enumerate() {
            let mut k = [usize::MAX; 4];
            for (slot, &l) in k.iter_mut().zip(f.iter()) {
                *slot = nodes[l];
            }
            k[..f.len()].sort_unstable();
            if let Some(entry) = faces.get_mut(&k) {
                if entry.1 == 0 {
                    entry.0 = facet_nodes(kind, nodes, fi);
                }
                entry.1 += 1;
            }
        }
    }
    for b in &mut mesh.facets {
        let nn = b.kind.n_nodes();
        let nv = b.kind.n_vertices();
        for f in b.connectivity.chunks_exact_mut(nn) {
            if let Some((outward, 1)) = faces.get(&key(f, nv)) {
                if outward.len() == nn {
                    f.copy_from_slice(outward);
                }
            }
        }
    }
}
