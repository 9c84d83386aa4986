//! Everything written to a run record reads back equal, f64 bit for bit.

mod record_common;

use record_common::*;
use tfsi_coordinator::record::{RecordError, Recorder, RunRecord};

#[test]
fn everything_written_reads_back_bit_exact() {
    let dir = dir("record_roundtrip");
    let (run, rec) = write_run(&dir, None);
    rec.unwrap().finish().unwrap();

    let back = RunRecord::read(&dir.join("run.mcap")).unwrap();
    assert!(back.truncation.is_none(), "{:?}", back.truncation);
    assert_eq!(back.config.as_deref(), Some(CONFIG));
    assert_eq!(back.participants(), ["solid", "fluid"]);

    assert_eq!(back.meshes.len(), 2);
    assert_eq!(back.meshes[0].participant, "solid");
    assert_eq!(back.meshes[0].space, "Q1");
    assert_eq!(back.meshes[0].mesh, run.solid_mesh);
    assert_eq!(back.meshes[1].participant, "fluid");
    assert_eq!(back.meshes[1].space, "P0");
    assert_eq!(back.meshes[1].mesh, run.fluid_mesh);
    // Mesh equality above is f64 `==`; points must also keep their bits.
    let pts = |m: &tfsi_mesh::Mesh| bits(&m.points.iter().flatten().copied().collect::<Vec<_>>());
    assert_eq!(pts(&back.meshes[1].mesh), pts(&run.fluid_mesh));

    assert_eq!(back.fields.len(), run.fields.len());
    for (got, want) in back.fields.iter().zip(&run.fields) {
        assert_eq!(got.participant, want.participant);
        assert_eq!(got.field, want.field);
        assert_eq!(got.step, want.step);
        assert_eq!(got.iteration, want.iteration);
        assert_eq!(got.time.to_bits(), want.time.to_bits());
        assert_eq!(got.components, want.components);
        assert_eq!(
            bits(&got.values),
            bits(&want.values),
            "{} {}",
            want.participant,
            want.field
        );
    }

    assert_eq!(back.iterations.len(), run.iterations.len());
    for (got, want) in back.iterations.iter().zip(&run.iterations) {
        assert!(same_iteration(got, want), "{got:?} != {want:?}");
    }
    // The NaN residual came back as NaN, the finite ones bit-exact.
    assert!(back.iterations[3].residuals[1].relative.is_nan());
    assert_eq!(back.steps, run.steps);
    for (got, want) in back.steps.iter().zip(&run.steps) {
        assert_eq!(bits(&got.solid_force), bits(&want.solid_force));
        assert_eq!(got.solid_heat.to_bits(), want.solid_heat.to_bits());
    }
    // 1 config + 2 meshes + 5 fields and 1 iteration per iteration + steps.
    let n_it = run.iterations.len();
    assert_eq!(back.messages, 3 + 6 * n_it + run.steps.len());
    assert_eq!(back.other_messages, 0);
}

#[test]
fn a_changed_mesh_applies_to_the_fields_after_it() {
    let dir = dir("record_mesh_change");
    let path = dir.join("run.mcap");
    let (a, b) = meshes();
    let mut rec = Recorder::create(&path).unwrap();
    rec.mesh("solid", &a, "Q1").unwrap();
    rec.fields(
        "solid",
        0,
        0,
        0.1,
        &[("temperature", 1, &vec![1.0; a.n_points()])],
    )
    .unwrap();
    rec.mesh("solid", &b, "P1").unwrap();
    rec.fields(
        "solid",
        1,
        0,
        0.2,
        &[("temperature", 1, &vec![2.0; b.n_points()])],
    )
    .unwrap();
    rec.finish().unwrap();
    let back = RunRecord::read(&path).unwrap();
    let f0 = &back.fields[0];
    let f1 = &back.fields[1];
    assert_eq!(back.mesh_at("solid", f0.order).unwrap().mesh, a);
    assert_eq!(back.mesh_at("solid", f1.order).unwrap().mesh, b);
    assert_eq!(back.mesh_at("solid", f1.order).unwrap().space, "P1");
    assert!(back.mesh_at("fluid", f1.order).is_none());
}

#[test]
fn bad_input_is_an_error_naming_it() {
    let dir = dir("record_bad_input");
    let path = dir.join("run.mcap");
    let mut rec = Recorder::create(&path).unwrap();
    let e = rec
        .fields("so/lid", 0, 0, 0.0, &[("t", 1, &[1.0])])
        .unwrap_err();
    assert!(matches!(e, RecordError::BadName { .. }), "{e}");
    assert!(e.to_string().contains("so/lid"), "{e}");

    let e = rec
        .fields("solid", 0, 0, 0.0, &[("displacement", 2, &[1.0, 2.0, 3.0])])
        .unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("displacement") && msg.contains("3 values"),
        "{msg}"
    );
    let e = rec
        .fields("solid", 0, 0, 0.0, &[("t", 0, &[])])
        .unwrap_err();
    assert!(e.to_string().contains("0 components"), "{e}");

    rec.config("a = 1").unwrap();
    let e = rec.config("a = 2").unwrap_err();
    assert!(e.to_string().contains("once"), "{e}");
    rec.finish().unwrap();

    // The rejected calls wrote nothing.
    let back = RunRecord::read(&path).unwrap();
    assert!(back.fields.is_empty());
    assert_eq!(back.config.as_deref(), Some("a = 1"));

    let missing = dir.join("absent.mcap");
    let e = RunRecord::read(&missing).unwrap_err();
    assert!(e.to_string().contains("absent.mcap"), "{e}");

    let not_mcap = dir.join("steps.txt");
    std::fs::write(&not_mcap, "time,step\n0.1,0\n").unwrap();
    let e = RunRecord::read(&not_mcap).unwrap_err();
    assert!(e.to_string().contains("not an MCAP file"), "{e}");

    let e = Recorder::create(&dir.join("no_such_dir").join("run.mcap")).unwrap_err();
    assert!(e.to_string().contains("no_such_dir"), "{e}");
}
