//! The `tfsi-solid run` command: a good config writes a PVD series; bad
//! input ends in one clear message naming the key or file, exit non-zero,
//! and no panic.

use std::path::{Path, PathBuf};
use std::process::Command;

const GOOD: &str = r#"
[mesh]
generator = "rectangle"
lower = [0.0, 0.0]
upper = [1.0, 0.2]
cells = [10, 2]
shape = "quad"

[material]
density = 2700.0
youngs_modulus = 70e9
poisson_ratio = 0.3
thermal_conductivity = 200.0
specific_heat = 900.0
thermal_expansion = 2.3e-5
reference_temperature = 300.0

[time]
analysis = "transient"
dt = 0.5
end_time = 1.0

[[dirichlet]]
boundary = "left"
x = 0.0
y = 0.0
temperature = "300 + 10 * t"

[output]
directory = "out"
"#;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tfsi-solid-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run(dir: &Path, config: &str) -> (bool, String) {
    let path = dir.join("solid.toml");
    std::fs::write(&path, config).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_tfsi-solid"))
        .arg("run")
        .arg(&path)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(
        !stderr.contains("panicked"),
        "the solver panicked:\n{stderr}"
    );
    (out.status.success(), stderr)
}

#[test]
fn good_config_writes_a_pvd_series() {
    let dir = scratch("good");
    let (ok, err) = run(&dir, GOOD);
    assert!(ok, "{err}");
    let pvd = std::fs::read_to_string(dir.join("out/solid.pvd")).unwrap();
    // Initial state plus two steps.
    assert_eq!(pvd.matches("<DataSet").count(), 3, "{pvd}");
    let vtus: Vec<_> = std::fs::read_dir(dir.join("out/solid")).unwrap().collect();
    assert_eq!(vtus.len(), 3);
    let vtu = std::fs::read_to_string(vtus[0].as_ref().unwrap().path()).unwrap();
    for field in ["displacement", "velocity", "temperature", "stress"] {
        assert!(
            vtu.contains(&format!("Name=\"{field}\"")),
            "missing {field}"
        );
    }
}

#[test]
fn gmsh_mesh_file_is_read_relative_to_the_config() {
    let dir = scratch("gmsh");
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("../mesh/tests/data/square_tri.msh");
    std::fs::copy(fixture, dir.join("square.msh")).unwrap();
    let mesh_spec = "[mesh]\ngenerator = \"rectangle\"\nlower = [0.0, 0.0]\nupper = [1.0, 0.2]\ncells = [10, 2]\nshape = \"quad\"\n";
    let config = GOOD.replace(mesh_spec, "[mesh]\nfile = \"square.msh\"\n");
    let (ok, err) = run(&dir, &config);
    assert!(ok, "{err}");
    assert!(dir.join("out/solid.pvd").exists());
}

fn assert_fails(name: &str, config: &str, expected: &[&str]) {
    let dir = scratch(name);
    let (ok, err) = run(&dir, config);
    assert!(!ok, "{name}: should fail");
    for e in expected {
        assert!(err.contains(e), "{name}: expected `{e}` in:\n{err}");
    }
    assert_eq!(
        err.trim()
            .lines()
            .filter(|l| l.starts_with("error"))
            .count(),
        1,
        "{err}"
    );
}

#[test]
fn bad_input_gives_one_clear_error() {
    assert_fails(
        "tag",
        &GOOD.replace("boundary = \"left\"", "boundary = \"inlet\""),
        &[
            "dirichlet[0].boundary",
            "unknown boundary tag `inlet`",
            "left, right",
        ],
    );
    assert_fails(
        "modulus",
        &GOOD.replace("youngs_modulus = 70e9", "youngs_modulus = -1.0"),
        &["material.youngs_modulus", "positive"],
    );
    assert_fails(
        "poisson",
        &GOOD.replace("poisson_ratio = 0.3", "poisson_ratio = 0.5"),
        &["material.poisson_ratio", "0.5"],
    );
    assert_fails(
        "expression",
        &GOOD.replace("\"300 + 10 * t\"", "\"300 + 10 * (t\""),
        &["cannot parse expression", "300 + 10 * (t"],
    );
    assert_fails(
        "variable",
        &GOOD.replace("\"300 + 10 * t\"", "\"300 + q\""),
        &["unknown variable `q`"],
    );
    assert_fails(
        "unknown key",
        &GOOD.replace("end_time = 1.0", "end_time = 1.0\nend_tme = 2.0"),
        &["unknown field `end_tme`", "line"],
    );
    let mesh_spec = "[mesh]\ngenerator = \"rectangle\"\nlower = [0.0, 0.0]\nupper = [1.0, 0.2]\ncells = [10, 2]\nshape = \"quad\"\n";
    assert_fails(
        "missing mesh",
        &GOOD.replace(mesh_spec, "[mesh]\nfile = \"no_such_mesh.msh\"\n"),
        &["no_such_mesh.msh"],
    );
    let dir = scratch("missing");
    let missing = dir.join("nope.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_tfsi-solid"))
        .arg("run")
        .arg(&missing)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("nope.toml"), "{err}");
}
