//! `coordinator check` refuses set-ups whose linear systems are singular
//! with the participant's own message, and accepts what only coupling
//! makes well posed (no zenoh session: check runs the participants' own
//! `check` commands).

mod common;
use common::*;
use std::process::Command;

/// `coordinator check` on `text` written as a fresh tfsi.toml: (success,
/// stdout + stderr).
fn check(name: &str, text: &str) -> (bool, String) {
    let dir = scratch(name);
    let case = dir.join("tfsi.toml");
    std::fs::write(&case, text).unwrap();
    let out = Command::new(bin_dir().join("coordinator"))
        .arg("check")
        .arg(&case)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string() + &stderr(&out);
    (out.status.success(), text)
}

/// Benchmark 3.2's solid holds its right side in x, y and temperature.
const HELD: &str =
    "[[solid.dirichlet]]\nboundary = \"right\"\nx = 0.0\ny = 0.0\ntemperature = 310.0\n";

fn two_blocks_with_solid(dirichlet: &str) -> String {
    let text = case("two_blocks");
    assert!(text.contains(HELD));
    text.replace(HELD, dirichlet)
}

#[test]
fn check_refuses_a_singular_solid_naming_the_missing_condition() {
    let (ok, text) = check(
        "check-solid-steady",
        &two_blocks_with_solid("[[solid.dirichlet]]\nboundary = \"right\"\nx = 0.0\ny = 0.0\n"),
    );
    assert!(!ok, "{text}");
    assert!(
        text.contains("[solid]")
            && text.contains("the steady heat problem has no temperature condition")
            && text.contains("`temperature = ...`"),
        "{text}"
    );
    let (ok, text) = check(
        "check-solid-rigid",
        &two_blocks_with_solid(
            "[[solid.dirichlet]]\nboundary = \"right\"\nx = 0.0\ntemperature = 310.0\n",
        ),
    );
    assert!(!ok, "{text}");
    assert!(
        text.contains("[solid]") && text.contains("translation in y is not constrained"),
        "{text}"
    );
    // Two corner pins hold it instead of the side.
    let (ok, text) = check(
        "check-solid-pins",
        &two_blocks_with_solid(
            "[[solid.dirichlet]]\nboundary = \"right\"\ntemperature = 310.0\n\
         [[solid.dirichlet]]\npoint = [0.1, 0.0]\nx = 0.0\ny = 0.0\n\
         [[solid.dirichlet]]\npoint = [0.2, 0.0]\ny = 0.0\n",
        ),
    );
    assert!(ok, "{text}");
    let (ok, text) = check(
        "check-solid-off-node",
        &two_blocks_with_solid(
            "[[solid.dirichlet]]\nboundary = \"right\"\nx = 0.0\ny = 0.0\ntemperature = 310.0\n\
         [[solid.dirichlet]]\npoint = [0.1, 0.0001]\nx = 0.0\n",
        ),
    );
    assert!(!ok, "{text}");
    assert!(
        text.contains("`dirichlet[1].point` = [0.1, 0.0001] is not at a mesh node"),
        "{text}"
    );
}

#[test]
fn check_accepts_a_steady_fluid_whose_temperature_the_solid_holds() {
    // Without its walls' temperatures the steady fluid alone would be
    // singular; coupled, the solid's penalty holds it where it overlaps.
    let text = case("two_blocks")
        .replace("no_slip = true\ntemperature = 300.0", "no_slip = true")
        .replace("no_slip = true\ntemperature = 310.0", "no_slip = true");
    assert!(!text.contains("temperature = 300.0"));
    let (ok, out) = check("check-fluid-coupled", &text);
    assert!(ok, "{out}");
    assert!(
        out.contains("held by the solid's thermal penalty")
            && out.contains("pressure: fixed by its mean, no outflow boundary"),
        "{out}"
    );
}
