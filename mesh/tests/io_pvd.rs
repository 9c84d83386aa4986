//! PVD time series: the collection file lists every step written so far
//! with its exact time and a relative path to an existing VTU.

use std::path::{Path, PathBuf};

use tfsi_mesh::generate::{rectangle, Shape};
use tfsi_mesh::io::{Field, PvdWriter};
use tfsi_mesh::MeshError;

fn out_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("io_pvd")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The value of attribute `name` in one XML tag's text.
fn attr<'a>(tag: &'a str, name: &str) -> &'a str {
    let key = format!(" {name}=\"");
    let start = tag
        .find(&key)
        .unwrap_or_else(|| panic!("no {name} in {tag}"))
        + key.len();
    let len = tag[start..].find('"').unwrap();
    &tag[start..start + len]
}

/// Parse a .pvd simply: check the envelope, return (timestep, file) of
/// every `<DataSet .../>` in order.
fn parse_pvd(path: &Path) -> Vec<(f64, String)> {
    let text = std::fs::read_to_string(path).unwrap();
    assert!(text.starts_with("<?xml"), "{text}");
    assert!(text.contains("<VTKFile type=\"Collection\""), "{text}");
    assert!(text.trim_end().ends_with("</VTKFile>"), "{text}");
    let body_start = text.find("<Collection>").expect("Collection opens");
    let body_end = text.find("</Collection>").expect("Collection closes");
    text[body_start..body_end]
        .split("<DataSet")
        .skip(1)
        .map(|t| {
            let tag = &t[..t.find("/>").expect("DataSet is self-closing")];
            (
                attr(tag, "timestep").parse().unwrap(),
                attr(tag, "file").to_string(),
            )
        })
        .collect()
}

#[test]
fn three_steps_give_a_valid_series_after_each() {
    let dir = out_dir("series");
    let pvd = dir.join("solid.pvd");
    let mesh = rectangle([0.0, 0.0], [1.0, 1.0], 2, 2, Shape::Quad).unwrap();
    let mut writer = PvdWriter::new(&pvd).unwrap();
    assert!(
        parse_pvd(&pvd).is_empty(),
        "valid and empty before any step"
    );

    // Times chosen to need full precision and the exponent form.
    let times = [0.0, 1e-9, 0.1 + 0.2];
    for (i, &t) in times.iter().enumerate() {
        let temperature = vec![t; mesh.n_points()];
        let vtu = writer
            .write_step(t, &mesh, &[Field::point("temperature", 1, &temperature)])
            .unwrap();
        let expected_name = format!("solid_{i:06}.vtu");
        assert_eq!(vtu, dir.join("solid").join(&expected_name));
        assert!(vtu.is_file());

        let steps = parse_pvd(&pvd);
        assert_eq!(steps.len(), i + 1);
        for (j, (time, file)) in steps.iter().enumerate() {
            assert_eq!(time.to_bits(), times[j].to_bits(), "time of step {j}");
            assert_eq!(file, &format!("solid/solid_{j:06}.vtu"));
            assert!(dir.join(file).is_file(), "{file} exists");
        }
        assert_eq!(writer.len(), i + 1);
    }
    // No temporary files left behind.
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .chain(std::fs::read_dir(dir.join("solid")).unwrap())
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn a_failed_step_leaves_the_series_as_it_was() {
    let dir = out_dir("failed");
    let pvd = dir.join("fluid.pvd");
    let mesh = rectangle([0.0, 0.0], [1.0, 1.0], 2, 2, Shape::Triangle).unwrap();
    let mut writer = PvdWriter::new(&pvd).unwrap();
    writer.write_step(0.5, &mesh, &[]).unwrap();
    let bad = vec![0.0; 3];
    let err = writer
        .write_step(1.0, &mesh, &[Field::point("pressure", 1, &bad)])
        .unwrap_err();
    assert!(err.to_string().contains("pressure"), "{err}");
    let err = writer.write_step(f64::NAN, &mesh, &[]).unwrap_err();
    assert!(matches!(err, MeshError::Invalid(_)), "{err:?}");
    assert_eq!(
        parse_pvd(&pvd),
        vec![(0.5, "fluid/fluid_000000.vtu".to_string())]
    );
    // The next good step takes the next index.
    let vtu = writer.write_step(1.0, &mesh, &[]).unwrap();
    assert!(vtu.ends_with("fluid/fluid_000001.vtu"), "{}", vtu.display());
    assert_eq!(parse_pvd(&pvd).len(), 2);
}

#[test]
fn uncreatable_directory_is_an_io_error() {
    let dir = out_dir("blocked");
    // A file where the VTU directory should go.
    std::fs::write(dir.join("solid"), "not a directory").unwrap();
    match PvdWriter::new(&dir.join("solid.pvd")).unwrap_err() {
        MeshError::Io { path, .. } => assert!(path.ends_with("solid"), "{path}"),
        e => panic!("expected Io, got {e:?}"),
    }
}
