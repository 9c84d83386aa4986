//! The messages exchanged between the coordinator and a participant.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use tfsi_mesh::{CellBlock, CellKind, Mesh};

use crate::codec::{le_bytes, Message, MessageKind};
use crate::error::ProtocolError;
use crate::PROTOCOL_VERSION;

/// A field on a participant's dofs: `values[dof * components + c]`.
/// The values travel as raw little-endian f64 bytes, so they arrive
/// bit-identical.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FieldData {
    pub name: String,
    pub components: u32,
    #[serde(with = "le_bytes::f64s")]
    pub values: Vec<f64>,
}

impl FieldData {
    pub fn new(name: impl Into<String>, components: usize, values: Vec<f64>) -> Self {
        FieldData {
            name: name.into(),
            components: components as u32,
            values,
        }
    }

    /// Number of dofs, if the values divide evenly into `components`.
    pub fn n_dofs(&self) -> Option<usize> {
        let c = self.components as usize;
        (c > 0 && self.values.len() % c == 0).then(|| self.values.len() / c)
    }

    /// Check that this field has `dofs` x `components` values; the error
    /// names the participant that sent it and the field.
    pub fn check(
        &self,
        participant: &str,
        dofs: usize,
        components: usize,
    ) -> Result<(), ProtocolError> {
        if self.components as usize == components && self.values.len() == dofs * components {
            Ok(())
        } else {
            Err(ProtocolError::FieldSize {
                participant: participant.to_string(),
                field: self.name.clone(),
                expected_dofs: dofs,
                expected_components: components,
                got_values: self.values.len(),
                got_components: self.components as usize,
            })
        }
    }
}

/// Find field `name` among `fields` and check its size.
pub fn expect_field<'a>(
    fields: &'a [FieldData],
    participant: &str,
    name: &str,
    dofs: usize,
    components: usize,
) -> Result<&'a FieldData, ProtocolError> {
    let field =
        fields
            .iter()
            .find(|f| f.name == name)
            .ok_or_else(|| ProtocolError::MissingField {
                participant: participant.to_string(),
                field: name.to_string(),
                sent: fields.iter().map(|f| f.name.clone()).collect(),
            })?;
    field.check(participant, dofs, components)?;
    Ok(field)
}

/// What a participant simulates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ParticipantKind {
    Solid,
    Fluid,
}

/// Where a participant's field values live.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FunctionSpace {
    /// One value (per component) per mesh node: nodal Lagrange.
    Nodal,
    /// One value per cell: P0, as OpenFOAM's cell centres.
    Cell,
}

/// One block of cells of one kind, connectivity as raw little-endian u64.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellBlockData {
    pub kind: CellKind,
    #[serde(with = "le_bytes::u64s")]
    pub connectivity: Vec<u64>,
    pub tags: Vec<i32>,
}

/// A mesh on the wire; points are always 3 coordinates per node (the unused
/// ones zero), as in [`tfsi_mesh::Mesh`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeshData {
    pub dim: u32,
    #[serde(with = "le_bytes::f64s")]
    pub points: Vec<f64>,
    pub cells: Vec<CellBlockData>,
    pub facets: Vec<CellBlockData>,
    pub boundary_names: BTreeMap<String, i32>,
    pub region_names: BTreeMap<String, i32>,
}

fn block_data(b: &CellBlock) -> CellBlockData {
    CellBlockData {
        kind: b.kind,
        connectivity: b.connectivity.iter().map(|&i| i as u64).collect(),
        tags: b.tags.clone(),
    }
}

impl From<&Mesh> for MeshData {
    fn from(m: &Mesh) -> Self {
        MeshData {
            dim: m.dim as u32,
            points: m.points.iter().flatten().copied().collect(),
            cells: m.cells.iter().map(block_data).collect(),
            facets: m.facets.iter().map(block_data).collect(),
            boundary_names: m.boundary_names.clone(),
            region_names: m.region_names.clone(),
        }
    }
}

impl MeshData {
    pub fn n_points(&self) -> usize {
        self.points.len() / 3
    }

    pub fn n_cells(&self) -> usize {
        self.cells
            .iter()
            .map(|b| b.connectivity.len() / b.kind.n_nodes())
            .sum()
    }

    /// Rebuild the mesh, checking sizes and indices so that a bad message
    /// becomes an error naming `participant` rather than a later panic.
    pub fn to_mesh(&self, participant: &str) -> Result<Mesh, ProtocolError> {
        let bad = |reason: String| ProtocolError::InvalidMesh {
            participant: participant.to_string(),
            reason,
        };
        if !(1..=3).contains(&self.dim) {
            return Err(bad(format!("dimension {} is not 1, 2 or 3", self.dim)));
        }
        if self.points.len() % 3 != 0 {
            return Err(bad(format!(
                "{} point coordinates is not a multiple of 3",
                self.points.len()
            )));
        }
        let n_points = self.n_points();
        let points = self
            .points
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect();
        let blocks = |data: &[CellBlockData],
                      what: &str|
         -> Result<Vec<CellBlock>, ProtocolError> {
            data.iter()
                .enumerate()
                .map(|(bi, d)| {
                    let nn = d.kind.n_nodes();
                    if d.connectivity.len() % nn != 0 {
                        return Err(bad(format!(
                            "{what} block {bi} ({}): {} node indices is not a multiple of {nn}",
                            d.kind.name(),
                            d.connectivity.len()
                        )));
                    }
                    let n = d.connectivity.len() / nn;
                    if d.tags.len() != n {
                        return Err(bad(format!(
                            "{what} block {bi} ({}): {} tags for {n} cells",
                            d.kind.name(),
                            d.tags.len()
                        )));
                    }
                    if let Some(&i) = d.connectivity.iter().find(|&&i| i >= n_points as u64) {
                        return Err(bad(format!(
                            "{what} block {bi} ({}): node index {i} out of range (mesh has {n_points} points)",
                            d.kind.name()
                        )));
                    }
                    Ok(CellBlock {
                        kind: d.kind,
                        connectivity: d.connectivity.iter().map(|&i| i as usize).collect(),
                        tags: d.tags.clone(),
                    })
                })
                .collect()
        };
        Ok(Mesh {
            dim: self.dim as usize,
            points,
            cells: blocks(&self.cells, "cell")?,
            facets: blocks(&self.facets, "facet")?,
            boundary_names: self.boundary_names.clone(),
            region_names: self.region_names.clone(),
        })
    }
}

/// A participant introduces itself: what it is, its mesh, where its fields
/// live and which fields it reads and writes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Register {
    pub version: u32,
    pub run: String,
    pub participant: String,
    pub kind: ParticipantKind,
    pub mesh: MeshData,
    pub space: FunctionSpace,
    pub reads: Vec<String>,
    pub writes: Vec<String>,
    pub pid: u32,
    /// The participant's zenoh session id, filled in by [`crate::serve`]; lets
    /// the coordinator tell at once that a participant's session is gone.
    pub zid: String,
    /// The participant's state at the start time, in the fields it writes
    /// (the coordinator's first iterate; empty if it has none to offer).
    pub initial: Vec<FieldData>,
    /// Wall seconds of the participant's own set-up before it registered
    /// (config, mesh, ...; 0 if it does not say), for the coordinator's
    /// account of who spent the run's time.
    #[serde(default)]
    pub setup_seconds: f64,
}

impl Register {
    /// A registration for this process, at this build's protocol version.
    pub fn new(
        run: &str,
        participant: &str,
        kind: ParticipantKind,
        mesh: &Mesh,
        space: FunctionSpace,
        reads: &[&str],
        writes: &[&str],
    ) -> Self {
        Register {
            version: PROTOCOL_VERSION,
            run: run.to_string(),
            participant: participant.to_string(),
            kind,
            mesh: MeshData::from(mesh),
            space,
            reads: reads.iter().map(|s| s.to_string()).collect(),
            writes: writes.iter().map(|s| s.to_string()).collect(),
            pid: std::process::id(),
            zid: String::new(),
            initial: Vec::new(),
            setup_seconds: 0.0,
        }
    }

    /// Report the participant's own set-up before registering
    /// (see [`Register::setup_seconds`]).
    pub fn with_setup_seconds(mut self, seconds: f64) -> Self {
        self.setup_seconds = seconds;
        self
    }

    /// Attach the state at the start time (see [`Register::initial`]).
    pub fn with_initial(mut self, fields: Vec<FieldData>) -> Self {
        self.initial = fields;
        self
    }
}

/// The coordinator's answer to a registration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum RegisterAck {
    Accepted,
    Rejected { reason: String },
}

/// Solve step `step` (from t to t + dt) again from the checkpoint at `t`,
/// with these inputs; `iteration` counts the coupling iterations of the step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdvanceRequest {
    pub step: u64,
    pub iteration: u32,
    pub t: f64,
    pub dt: f64,
    pub inputs: Vec<FieldData>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Status {
    Ok,
    Failed { message: String },
}

/// Wall-clock seconds spent by the participant's runtime on one request.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// Decoding the request.
    pub decode_seconds: f64,
    /// Inside the backend's `advance` (the solve).
    pub advance_seconds: f64,
    /// Backend-specific phases (assembly, factorisation, ...), from
    /// [`crate::Participant::phase_timings`].
    pub phases: Vec<(String, f64)>,
    /// The participant's own set-up after it registered
    /// ([`crate::serve_staged`]); in the first advance reply only.
    #[serde(default)]
    pub setup_seconds: f64,
    /// How long this request waited at the participant for that set-up to
    /// end (part of `setup_seconds`, not of the exchange).
    #[serde(default)]
    pub waited_seconds: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdvanceResponse {
    pub status: Status,
    pub outputs: Vec<FieldData>,
    pub timings: Timings,
}

/// Step `step`, ending at time `t`, is accepted: the participant moves its
/// checkpoint forward and may write output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CommitRequest {
    pub step: u64,
    pub t: f64,
}

/// Orderly shutdown: the participant finishes its output and exits `serve`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FinishRequest {
    pub reason: String,
}

/// The answer to commit and finish.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ack {
    pub status: Status,
    /// Wall seconds the participant spent on the request (commit and finish:
    /// mostly writing its output).
    #[serde(default)]
    pub seconds: f64,
}

/// Liveness beacon, published periodically by each side.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Heartbeat {
    pub participant: String,
    pub seq: u64,
}

fn fields_size(fields: &[FieldData]) -> usize {
    fields
        .iter()
        .map(|f| 16 + f.name.len() + 8 * f.values.len())
        .sum()
}

impl Message for Register {
    const KIND: MessageKind = MessageKind::Register;
    fn size_hint(&self) -> usize {
        let blocks = |b: &[CellBlockData]| -> usize {
            b.iter()
                .map(|b| 16 + 8 * b.connectivity.len() + 5 * b.tags.len())
                .sum()
        };
        256 + 8 * self.mesh.points.len()
            + blocks(&self.mesh.cells)
            + blocks(&self.mesh.facets)
            + fields_size(&self.initial)
    }
}

impl Message for AdvanceRequest {
    const KIND: MessageKind = MessageKind::AdvanceRequest;
    fn size_hint(&self) -> usize {
        64 + fields_size(&self.inputs)
    }
}

impl Message for AdvanceResponse {
    const KIND: MessageKind = MessageKind::AdvanceResponse;
    fn size_hint(&self) -> usize {
        128 + fields_size(&self.outputs)
    }
}

macro_rules! message {
    ($t:ty, $k:ident) => {
        impl Message for $t {
            const KIND: MessageKind = MessageKind::$k;
        }
    };
}
message!(RegisterAck, RegisterAck);
message!(CommitRequest, CommitRequest);
message!(FinishRequest, FinishRequest);
message!(Ack, Ack);
message!(Heartbeat, Heartbeat);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::{decode, encode, DecodeError};
    use tfsi_mesh::generate::{rectangle, Shape};

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn field_values_arrive_bit_identical_including_special_values() {
        let values = vec![
            0.0,
            -0.0,
            1.0 / 3.0,
            f64::MIN_POSITIVE / 7.0, // subnormal
            f64::MAX,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::from_bits(0x7ff8_dead_beef_0001), // NaN with a payload
            -273.15,
        ];
        let req = AdvanceRequest {
            step: 7,
            iteration: 3,
            t: 0.25,
            dt: 1e-3,
            inputs: vec![FieldData::new("velocity", 3, values.clone())],
        };
        let back: AdvanceRequest = decode(&encode(&req).unwrap()).unwrap();
        assert_eq!(bits(&back.inputs[0].values), bits(&values));
        assert_eq!((back.step, back.iteration), (7, 3));
    }

    #[test]
    fn values_cost_eight_bytes_each_on_the_wire() {
        let n = 10_000;
        let f = FieldData::new("t", 1, (0..n).map(|i| i as f64 * 0.1).collect());
        let req = AdvanceRequest {
            step: 0,
            iteration: 0,
            t: 0.0,
            dt: 1.0,
            inputs: vec![f],
        };
        let len = encode(&req).unwrap().len();
        assert!(len >= 8 * n && len < 8 * n + 64, "{len} bytes");
    }

    #[test]
    fn a_field_not_in_whole_doubles_is_garbage_not_a_panic() {
        let req = AdvanceRequest {
            step: 0,
            iteration: 0,
            t: 0.0,
            dt: 1.0,
            inputs: vec![FieldData::new("t", 1, vec![1.0, 2.0])],
        };
        let mut bytes = encode(&req).unwrap();
        // Layout tail: ... name, components, len(=16) varint, 16 bytes.
        let len_at = bytes.len() - 17;
        assert_eq!(bytes[len_at], 16);
        bytes[len_at] = 15;
        bytes.pop();
        match decode::<AdvanceRequest>(&bytes) {
            // postcard keeps no custom message; the body is reported as unparsable.
            Err(DecodeError::Malformed(m)) => assert!(m.contains("does not parse"), "{m}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn version_kind_truncation_and_trailing_bytes_are_reported() {
        let bytes = encode(&CommitRequest { step: 3, t: 1.5 }).unwrap();
        // Another version: the first varint.
        let mut other = bytes.clone();
        other[0] = (crate::PROTOCOL_VERSION + 1) as u8;
        assert_eq!(
            decode::<CommitRequest>(&other),
            Err(DecodeError::Version {
                theirs: crate::PROTOCOL_VERSION + 1
            })
        );
        assert!(matches!(
            decode::<Ack>(&bytes),
            Err(DecodeError::Kind { .. })
        ));
        assert!(matches!(
            decode::<CommitRequest>(&bytes[..bytes.len() - 1]),
            Err(DecodeError::Malformed(_))
        ));
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(matches!(
            decode::<CommitRequest>(&longer),
            Err(DecodeError::Malformed(m)) if m.contains("trailing")
        ));
        assert!(matches!(
            decode::<CommitRequest>(&[]),
            Err(DecodeError::Malformed(_))
        ));
        assert_eq!(
            decode::<CommitRequest>(&bytes).unwrap(),
            CommitRequest { step: 3, t: 1.5 }
        );
    }

    #[test]
    fn mesh_round_trips_through_the_wire() {
        let mut mesh = rectangle([0.0, -1.0], [2.0, 1.0], 3, 2, Shape::Triangle).unwrap();
        mesh.points[4][0] += 1e-13; // not on a grid any more
        let reg = Register::new(
            "r",
            "solid",
            ParticipantKind::Solid,
            &mesh,
            FunctionSpace::Nodal,
            &["force", "heat"],
            &["displacement"],
        );
        let back: Register = decode(&encode(&reg).unwrap()).unwrap();
        assert_eq!(back, reg);
        let m = back.mesh.to_mesh("solid").unwrap();
        assert_eq!(m.dim, mesh.dim);
        assert_eq!(m.points, mesh.points);
        assert_eq!(m.cells.len(), mesh.cells.len());
        for (a, b) in m.cells.iter().zip(&mesh.cells) {
            assert_eq!(
                (a.kind, &a.connectivity, &a.tags),
                (b.kind, &b.connectivity, &b.tags)
            );
        }
        for (a, b) in m.facets.iter().zip(&mesh.facets) {
            assert_eq!(
                (a.kind, &a.connectivity, &a.tags),
                (b.kind, &b.connectivity, &b.tags)
            );
        }
        assert_eq!(m.boundary_names, mesh.boundary_names);
        m.validate().unwrap();
    }

    #[test]
    fn a_mesh_with_an_index_out_of_range_names_the_participant() {
        let mesh = rectangle([0.0, 0.0], [1.0, 1.0], 1, 1, Shape::Quad).unwrap();
        let mut data = MeshData::from(&mesh);
        data.cells[0].connectivity[2] = 99;
        let err = data.to_mesh("fluid").unwrap_err().to_string();
        assert!(err.contains("fluid") && err.contains("99"), "{err}");
        let mut data = MeshData::from(&mesh);
        data.cells[0].tags.push(1);
        assert!(data.to_mesh("fluid").is_err());
        let mut data = MeshData::from(&mesh);
        data.dim = 4;
        assert!(data.to_mesh("fluid").is_err());
    }

    #[test]
    fn field_size_check_names_participant_field_and_sizes() {
        let f = FieldData::new("temperature", 1, vec![0.0; 10]);
        f.check("solid", 10, 1).unwrap();
        let err = f.check("solid", 12, 1).unwrap_err().to_string();
        assert!(
            err.contains("solid") && err.contains("temperature") && err.contains("12"),
            "{err}"
        );
        let err = f.check("solid", 5, 2).unwrap_err().to_string();
        assert!(err.contains("2 component"), "{err}");
        let fields = [f];
        let err = expect_field(&fields, "solid", "force", 10, 2)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("force") && err.contains("temperature"),
            "{err}"
        );
        assert!(expect_field(&fields, "solid", "temperature", 10, 1).is_ok());
    }
}
