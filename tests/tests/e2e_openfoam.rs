//! `coordinator up` with `[fluid] backend = "openfoam"`: the paper's 3.1
//! and 3.2 on OpenFOAM against the same analytic values as the built-in
//! fluid (tests/tests/e2e_benchmarks.rs), both backends' errors side by side,
//! parity of their profiles under refinement, np 2 against serial, and the
//! faults (a bad case, a missing library, OpenFOAM killed mid-run).
//!
//! They need OpenFOAM (Debian's `openfoam` package) and the adapter
//! (adapters/openfoam/build.sh). Without them they skip loudly, unless CI
//! or TFSI_REQUIRE_OPENFOAM (set, not empty or 0; scripts/test.sh sets 1)
//! makes that a failure (adapters/openfoam/README.md, "Tests").

mod common;
use common::*;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use tfsi_coordinator::record::RunRecord;

fn openfoam_case(name: &str) -> String {
    std::fs::read_to_string(
        workspace()
            .join("cases")
            .join(name)
            .join("tfsi_openfoam.toml"),
    )
    .unwrap()
}

/// Replace `from` (which must occur) by `to`.
fn edit(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "`{from}` not in the case");
    text.replace(from, to)
}

/// The fluid's last accepted velocity (2 per dof) and temperature with the
/// positions of its dofs (cell centroids for OpenFOAM, nodes for the
/// built-in fluid), from run.mcap.
struct FluidFields {
    points: Vec<[f64; 2]>,
    velocity: Vec<f64>,
    temperature: Vec<f64>,
}

fn fluid_fields(run: &Path) -> FluidFields {
    let record = RunRecord::read(&run.join("run.mcap")).unwrap();
    let last = record.steps.last().expect("an accepted step");
    let frame = record
        .meshes
        .iter()
        .find(|m| m.participant == "fluid")
        .expect("the fluid's mesh");
    let mesh = &frame.mesh;
    let points: Vec<[f64; 2]> = if frame.space == "cell" || frame.space == "P0" {
        mesh.iter_cells()
            .map(|(_, _, nodes, _)| {
                let c = tfsi_mesh::mesh::centroid(&mesh.points, nodes);
                [c[0], c[1]]
            })
            .collect()
    } else {
        mesh.points.iter().map(|p| [p[0], p[1]]).collect()
    };
    let get = |name: &str| {
        record
            .fields
            .iter()
            .filter(|f| f.participant == "fluid" && f.field == name && f.step == last.step)
            .max_by_key(|f| f.iteration)
            .unwrap_or_else(|| panic!("no fluid {name} at step {}", last.step))
            .values
            .clone()
    };
    let f = FluidFields {
        points,
        velocity: get("velocity"),
        temperature: get("temperature"),
    };
    assert_eq!(f.temperature.len(), f.points.len(), "space {}", frame.space);
    f
}

/// Linear interpolation of (coordinate, value) samples (sorted inside).
fn interpolate(samples: &[(f64, f64)], at: f64) -> f64 {
    let mut s = samples.to_vec();
    s.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap());
    let i = s
        .windows(2)
        .position(|w| w[0].0 <= at && at <= w[1].0)
        .unwrap_or_else(|| panic!("{at} outside the samples"));
    let (a, b) = (s[i], s[i + 1]);
    a.1 + (b.1 - a.1) * (at - a.0) / (b.0 - a.0)
}

fn run_ok(name: &str, text: &str) -> std::path::PathBuf {
    let started = Instant::now();
    let (out, run) = up(name, text);
    assert!(out.status.success(), "{name}: {}", stderr(&out));
    eprintln!("{name}: {:.1} s", started.elapsed().as_secs_f64());
    run
}

/// A Float64 array of the `<CellData>` (or `<PointData>`) section of a VTU
/// written by tfsi_mesh (base64, one UInt64 byte count, then the values).
fn vtu_section_array(vtu: &Path, section: &str, name: &str) -> Vec<f64> {
    use base64::Engine;
    let text = std::fs::read_to_string(vtu).unwrap();
    let open = text
        .find(&format!("<{section}>"))
        .unwrap_or_else(|| panic!("{}: no {section}", vtu.display()));
    let close = text[open..].find(&format!("</{section}>")).unwrap() + open;
    let part = &text[open..close];
    let start = part
        .find(&format!("Name=\"{name}\""))
        .unwrap_or_else(|| panic!("{}: no {section} array {name}", vtu.display()));
    let body = part[start..].find('>').unwrap() + start + 1;
    let end = part[body..].find('<').unwrap() + body;
    let bytes = base64::engine::general_purpose::STANDARD
        .decode(part[body..end].trim())
        .unwrap();
    bytes[8..]
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

/// The last entry of the run's fluid.pvd: its VTU, which must hold the
/// built-in fluid's arrays, as point data and (OpenFOAM) cell data.
fn last_fluid_vtu(run: &Path) -> (f64, std::path::PathBuf) {
    let entries = pvd_entries(&run.join("fluid.pvd"));
    let (t, vtu) = entries.last().expect("a fluid.pvd entry").clone();
    for (name, _) in tfsi_protocol::FLUID_OUTPUT_FIELDS {
        vtu_section_array(&vtu, "PointData", name);
        vtu_section_array(&vtu, "CellData", name);
    }
    (t, vtu)
}

// ---------------------------------------------------------------- 3.1 Couette

const H: f64 = 0.05;
const U_PLATE: f64 = 0.05;

/// The analytic channel profile of 3.1 (as in e2e_benchmarks.rs: the plate
/// conducts, so its bottom is below 283 K by the heat it passes).
fn couette_exact(y: f64) -> (f64, f64) {
    let (d, mu, kf, ks) = (0.05, 1.0, 0.1, 237.0);
    let bump = mu * U_PLATE * U_PLATE / (2.0 * kf);
    let ti = (kf * (273.0 + bump) + ks * H / d * 283.0) / (kf + ks * H / d);
    let eta = y / H;
    (
        U_PLATE * eta,
        273.0 + (ti - 273.0) * eta + bump * eta * (1.0 - eta),
    )
}

/// Linf errors of u and T over the channel's dofs (y <= h).
fn couette_errors(f: &FluidFields) -> (f64, f64) {
    let (mut eu, mut et) = (0.0f64, 0.0f64);
    for (i, p) in f
        .points
        .iter()
        .enumerate()
        .filter(|(_, p)| p[1] <= H + 1e-12)
    {
        let (u, t) = couette_exact(p[1]);
        eu = eu.max((f.velocity[2 * i] - u).abs());
        et = et.max((f.temperature[i] - t).abs());
    }
    (eu, et)
}

/// fluid.pvd of an OpenFOAM Couette run: its cell data are the recorded
/// fields bit for bit, written at t = 0 and at the end like the built-in
/// fluid; returns the point-data u error over the channel's vertices and the
/// plate's force from the penalty force density (sum of density x covered
/// area).
fn couette_vtu_errors(run: &Path, recorded: &FluidFields) -> (f64, f64) {
    let entries = pvd_entries(&run.join("fluid.pvd"));
    let times: Vec<f64> = entries.iter().map(|e| e.0).collect();
    assert_eq!(times, [0.0, 1e9], "the initial and the one step");
    let (_, vtu) = last_fluid_vtu(run);
    let cell_u = vtu_section_array(&vtu, "CellData", "velocity");
    let cell_t = vtu_section_array(&vtu, "CellData", "temperature");
    // 2D vectors are padded to 3 components in VTU.
    let u2: Vec<f64> = cell_u.chunks_exact(3).flat_map(|c| [c[0], c[1]]).collect();
    assert_eq!(u2, recorded.velocity, "cell velocity = the recorded output");
    assert_eq!(cell_t, recorded.temperature);
    let points = vtu_array(&vtu, "Points");
    let point_u = vtu_section_array(&vtu, "PointData", "velocity");
    let eu = points
        .chunks_exact(3)
        .zip(point_u.chunks_exact(3))
        .filter(|(p, _)| p[1] <= H)
        .map(|(p, u)| (u[0] - couette_exact(p[1]).0).abs())
        .fold(0.0, f64::max);
    // Force on the plate: density (N/m^3) x covered area, over the cells
    // (areas from the recorded mesh, the same cell order).
    let record = RunRecord::read(&run.join("run.mcap")).unwrap();
    let mesh = &record
        .meshes
        .iter()
        .find(|m| m.participant == "fluid")
        .unwrap()
        .mesh;
    let fraction = vtu_section_array(&vtu, "CellData", "solid_fraction");
    let density = vtu_section_array(&vtu, "CellData", "penalty_force_density");
    let force: f64 = mesh
        .iter_cells()
        .map(|(c, _, nodes, _)| {
            let p: Vec<[f64; 3]> = nodes.iter().map(|&i| mesh.points[i]).collect();
            let n = p.len();
            let area = (0..n)
                .map(|i| p[i][0] * p[(i + 1) % n][1] - p[(i + 1) % n][0] * p[i][1])
                .sum::<f64>()
                / 2.0;
            density[3 * c] * fraction[c] * area
        })
        .sum();
    (eu, force)
}

/// The plate's shear force (x) from steps.csv: -mu U / h over 0.1 m.
fn couette_force(run: &Path) -> f64 {
    *steps_column(run, "force_x").last().unwrap()
}

/// The profile u(y), T(y) of a run at the OpenFOAM cell centres `at` (the
/// built-in nodal solution interpolated along x = 0, the flow being uniform
/// in x).
fn column_profile(f: &FluidFields, x: f64, at: &[f64]) -> Vec<(f64, f64)> {
    let column: Vec<usize> = (0..f.points.len())
        .filter(|&i| (f.points[i][0] - x).abs() < 1e-9)
        .collect();
    let u: Vec<(f64, f64)> = column
        .iter()
        .map(|&i| (f.points[i][1], f.velocity[2 * i]))
        .collect();
    let t: Vec<(f64, f64)> = column
        .iter()
        .map(|&i| (f.points[i][1], f.temperature[i]))
        .collect();
    at.iter()
        .map(|&y| (interpolate(&u, y), interpolate(&t, y)))
        .collect()
}

#[test]
fn couette_on_openfoam_matches_the_analytic_profile_and_the_builtin_fluid() {
    if !openfoam_ready("OpenFOAM end-to-end test") {
        return;
    }
    let mut rows = Vec::new();
    let mut vtu_rows = Vec::new();
    for refine in [1usize, 2] {
        let ny = 20 * refine + 1;
        let foam_text = edit(&openfoam_case("couette"), "NY = 21", &format!("NY = {ny}"));
        let foam_run = run_ok(&format!("couette-openfoam-{refine}"), &foam_text);
        let builtin_text = edit(
            &case("couette"),
            "cells = [4, 20]",
            &format!("cells = [4, {}]", 20 * refine),
        );
        let builtin_run = run_ok(&format!("couette-builtin-{refine}"), &builtin_text);
        let foam = fluid_fields(&foam_run);
        let builtin = fluid_fields(&builtin_run);
        let (fu, ft) = couette_errors(&foam);
        let (bu, bt) = couette_errors(&builtin);
        // Parity on the channel's cell centres of one OpenFOAM column.
        let x0 = foam.points[0][0];
        let centres: Vec<(usize, f64)> = (0..foam.points.len())
            .filter(|&i| (foam.points[i][0] - x0).abs() < 1e-9 && foam.points[i][1] <= H)
            .map(|i| (i, foam.points[i][1]))
            .collect();
        let ys: Vec<f64> = centres.iter().map(|c| c.1).collect();
        let reference = column_profile(&builtin, 0.0, &ys);
        let (mut pu, mut pt) = (0.0f64, 0.0f64);
        for ((i, _), (u, t)) in centres.iter().zip(&reference) {
            pu = pu.max((foam.velocity[2 * i] - u).abs());
            pt = pt.max((foam.temperature[*i] - t).abs());
        }
        let force = couette_force(&foam_run);
        let vtu = couette_vtu_errors(&foam_run, &foam);
        rows.push((refine, fu, ft, bu, bt, pu, pt, force));
        vtu_rows.push(vtu);
    }
    // mu U / h (mu = 1 Pa s) over the plate's 0.1 m, against the motion.
    let shear = -(U_PLATE / H) * 0.1;
    eprintln!("couette (3.1), Linf over the channel: OpenFOAM (4 x NY cells) | built-in (4 x 20 refine Q1)");
    for (refine, fu, ft, bu, bt, pu, pt, force) in &rows {
        eprintln!(
            "  refine {refine}: OpenFOAM u {fu:.3e} m/s T {ft:.3e} K | built-in u {bu:.3e} m/s T {bt:.3e} K | parity u {pu:.3e} m/s T {pt:.3e} K | OpenFOAM plate force {force:.6e} N/m (exact {shear:.6e})"
        );
    }
    for (refine, (eu_points, penalty_force)) in [1, 2].iter().zip(&vtu_rows) {
        eprintln!(
            "  refine {refine} fluid.pvd: point-data u Linf {eu_points:.3e} m/s over the channel's vertices; penalty force density over the plate {penalty_force:.6e} N/m"
        );
        // The vertex values are a linear least-squares reconstruction: as
        // exact as the cell values for this linear profile.
        assert!(*eu_points < 2e-6, "point data u {eu_points}");
        assert!(
            (penalty_force - shear).abs() < 1e-2 * shear.abs(),
            "penalty force {penalty_force} vs {shear}"
        );
    }
    let (_, fu1, ft1, _, _, pu1, pt1, force1) = rows[0];
    let (_, fu2, ft2, _, _, pu2, pt2, force2) = rows[1];
    // Measured: u 4e-7 and 8e-7 m/s, T 1.8e-4 K (the built-in: 1.1e-6 m/s,
    // 1.5e-4 and 8.5e-5 K); bounds about twice the measurement. The P0
    // grid has its cell centres on y = h, so the error is the solvers' and
    // the penalty's, not the grid's, and does not fall with refinement.
    let bump = U_PLATE * U_PLATE / (8.0 * 0.1);
    assert!(fu1 < 2e-6 && fu2 < 2e-6, "{fu1} {fu2}");
    assert!(ft1 < 4e-4 && ft2 < 4e-4 && ft1 < 0.15 * bump, "{ft1} {ft2}");
    assert!(pu1 < 2e-6 && pu2 < 2e-6, "parity u {pu1} {pu2}");
    assert!(pt1 < 4e-4 && pt2 < 4e-4, "parity T {pt1} {pt2}");
    for f in [force1, force2] {
        assert!(
            (f - shear).abs() < 1e-2 * shear.abs(),
            "force {f} vs {shear}"
        );
    }
}

#[test]
fn fluid_pvd_is_written_at_the_builtin_fluids_times() {
    if !openfoam_ready("OpenFOAM end-to-end test") {
        return;
    }
    // Five transient two-block steps of 0.5 s, every second written: the
    // initial state, steps 2 and 4, and the last (5) as the built-in fluid
    // writes them.
    let every_second = |text: String| edit(&text, "dt = 0.5", "dt = 0.5\nwrite_every = 2");
    let foam_text = edit(
        &edit(
            &openfoam_case("two_blocks"),
            "end_time = 1e9",
            "end_time = 2.5",
        ),
        "dt = 1e9",
        "dt = 0.5",
    );
    let foam_text = edit(
        &foam_text,
        "analysis = \"steady\"",
        "analysis = \"quasi_static\"",
    );
    let foam_run = run_ok("two-blocks-openfoam-series", &every_second(foam_text));
    let builtin_run = run_ok(
        "two-blocks-builtin-series",
        &every_second(transient_two_blocks(5)),
    );
    let foam = pvd_entries(&foam_run.join("fluid.pvd"));
    let builtin = pvd_entries(&builtin_run.join("fluid.pvd"));
    let expected = [0.0, 1.0, 2.0, 2.5];
    for (entries, who) in [(&foam, "OpenFOAM"), (&builtin, "built-in")] {
        let times: Vec<f64> = entries.iter().map(|e| e.0).collect();
        assert_eq!(times.len(), expected.len(), "{who}: {times:?}");
        for (t, e) in times.iter().zip(expected) {
            assert!((t - e).abs() < 1e-12, "{who}: {times:?}");
        }
    }
    let names = |entries: &[(f64, std::path::PathBuf)], run: &Path| -> Vec<String> {
        entries
            .iter()
            .map(|e| e.1.strip_prefix(run).unwrap().display().to_string())
            .collect()
    };
    assert_eq!(names(&foam, &foam_run), names(&builtin, &builtin_run));
    last_fluid_vtu(&foam_run);
    // Each written step holds that step's accepted fields.
    let record = RunRecord::read(&foam_run.join("run.mcap")).unwrap();
    for (step, (_, vtu)) in [0u64, 2, 4, 5].iter().zip(&foam) {
        let cell_t = vtu_section_array(vtu, "CellData", "temperature");
        if *step == 0 {
            assert!(cell_t.iter().all(|&t| t == 305.0), "T_INIT everywhere");
            continue;
        }
        let accepted = record
            .fields
            .iter()
            .filter(|f| f.participant == "fluid" && f.field == "temperature" && f.step == *step)
            .max_by_key(|f| f.iteration)
            .unwrap();
        assert_eq!(cell_t, accepted.values, "step {step}");
    }
}

// ------------------------------------------------------------ 3.2 two blocks

/// Series conduction (k_f = 0.6, k_s = 45 W/(m K)): the fluid line in the
/// left block.
fn two_blocks_flux() -> f64 {
    10.0 / (0.1 / 0.6 + 0.1 / 45.0)
}

/// Linf error of the fluid temperature in the left block (x <= 0.1).
fn two_blocks_error(f: &FluidFields) -> f64 {
    let flux = two_blocks_flux();
    f.points
        .iter()
        .zip(&f.temperature)
        .filter(|(p, _)| p[0] <= 0.1 + 1e-12)
        .map(|(p, t)| (t - (300.0 + flux / 0.6 * p[0])).abs())
        .fold(0.0, f64::max)
}

/// Heat into the solid (W/m) in the last step (steps.csv).
fn solid_heat(run: &Path) -> f64 {
    *steps_column(run, "heat_rate").last().unwrap()
}

#[test]
fn two_blocks_on_openfoam_matches_the_series_lines_and_the_builtin_fluid() {
    if !openfoam_ready("OpenFOAM end-to-end test") {
        return;
    }
    let mut rows = Vec::new();
    for refine in [1usize, 2] {
        let nx = 40 * refine + 1;
        let foam_text = edit(
            &openfoam_case("two_blocks"),
            "NX = 41",
            &format!("NX = {nx}"),
        );
        let foam_text = edit(
            &foam_text,
            "cells = [20, 20]",
            &format!("cells = [{}, {}]", 20 * refine, 20 * refine),
        );
        let foam_run = run_ok(&format!("two-blocks-openfoam-{refine}"), &foam_text);
        let builtin_text = edit(
            &case("two_blocks"),
            "cells = [40, 20]",
            &format!("cells = [{}, {}]", 40 * refine, 20 * refine),
        );
        let builtin_text = edit(
            &builtin_text,
            "cells = [20, 20]",
            &format!("cells = [{}, {}]", 20 * refine, 20 * refine),
        );
        let builtin_run = run_ok(&format!("two-blocks-builtin-{refine}"), &builtin_text);
        let foam = fluid_fields(&foam_run);
        let builtin = fluid_fields(&builtin_run);
        let fe = two_blocks_error(&foam);
        let be = two_blocks_error(&builtin);
        // Parity: T along x at mid height, on the OpenFOAM cell centres of
        // the row nearest y = 0.05 (the field is uniform in y), against the
        // built-in nodal T interpolated along its row y = 0.05.
        let y_row = foam
            .points
            .iter()
            .map(|p| p[1])
            .min_by(|a, b| (a - 0.05).abs().partial_cmp(&(b - 0.05).abs()).unwrap())
            .unwrap();
        let row: Vec<usize> = (0..foam.points.len())
            .filter(|&i| (foam.points[i][1] - y_row).abs() < 1e-9)
            .collect();
        let reference: Vec<(f64, f64)> = (0..builtin.points.len())
            .filter(|&i| (builtin.points[i][1] - 0.05).abs() < 1e-9)
            .map(|i| (builtin.points[i][0], builtin.temperature[i]))
            .collect();
        let parity = row
            .iter()
            .map(|&i| (foam.temperature[i] - interpolate(&reference, foam.points[i][0])).abs())
            .fold(0.0, f64::max);
        rows.push((
            refine,
            nx,
            fe,
            be,
            parity,
            solid_heat(&foam_run),
            solid_heat(&builtin_run),
        ));
    }
    let flux = two_blocks_flux();
    let expected = -(flux * 0.1 - 0.6 * flux / 45.0 * 0.1);
    eprintln!("two blocks (3.2), fluid T Linf in the left block: OpenFOAM (NX x 4 cells) | built-in (40 x 20 refine Q1)");
    for (refine, nx, fe, be, parity, fh, bh) in &rows {
        eprintln!(
            "  refine {refine}: OpenFOAM NX {nx} {fe:.3e} K | built-in {be:.3e} K | parity {parity:.3e} K | heat into the solid OpenFOAM {fh:.4} W/m, built-in {bh:.4} W/m (expected {expected:.4})"
        );
    }
    let (_, _, fe1, _, p1, fh1, _) = rows[0];
    let (_, _, fe2, _, p2, fh2, _) = rows[1];
    assert!(
        fe1 < 5e-3 && fe2 < 0.6 * fe1,
        "OpenFOAM errors {fe1} then {fe2}"
    );
    // Measured 1.7e-3 then 1.1e-3 K: both first order, the P0 penalty
    // (covered-part average over the half-covered column) and the Q1 one
    // differ at O(h).
    assert!(
        p1 < 3.5e-3 && p2 < 0.75 * p1,
        "parity does not improve: {p1} then {p2}"
    );
    for h in [fh1, fh2] {
        assert!(
            (h - expected).abs() < 1e-2 * expected.abs(),
            "{h} vs {expected}"
        );
    }
}

// ------------------------------------------------- re-drive from a record

/// `coordinator replay RUN/run.mcap --redrive fluid --config FOAM.toml`:
/// OpenFOAM re-driven from a record of the built-in fluid. Returns the
/// accepted-iteration max |OpenFOAM - recorded| of velocity and temperature
/// (recorded nodal values at the OpenFOAM cell centroids) and the check of
/// the rebuilt coupling iterates.
fn redrive_openfoam(run: &Path, foam_config: &Path, tolerance: f64) -> (f64, f64, f64) {
    let out = Command::new(bin_dir().join("coordinator"))
        .arg("replay")
        .arg(run.join("run.mcap"))
        .args(["--redrive", "fluid", "--config"])
        .arg(foam_config)
        .args(["--tolerance", &tolerance.to_string()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string() + &stderr(&out);
    assert!(out.status.success(), "{text}");
    // Table rows: field, iterations, max_abs, max_recorded, relative,
    // "(step, it)", accepted max_abs, accepted relative.
    let accepted = |field: &str| -> f64 {
        let row = text
            .lines()
            .find(|l| l.split_whitespace().next() == Some(field))
            .unwrap_or_else(|| panic!("no row {field}:\n{text}"));
        let cols: Vec<&str> = row.split_whitespace().collect();
        cols[cols.len() - 2].parse().unwrap()
    };
    let rebuilt: f64 = text
        .split("inputs reproduced to ")
        .nth(1)
        .and_then(|t| t.split_whitespace().next())
        .unwrap_or_else(|| panic!("no reconstruction line:\n{text}"))
        .parse()
        .unwrap();
    assert!(text.contains("not compared: pressure"), "{text}");
    (accepted("velocity"), accepted("temperature"), rebuilt)
}

/// A built-in case as one steady step of 1e9 s, OpenFOAM's steady state
/// (the built-in solvers are steady whatever dt).
fn builtin_as_one_long_step(name: &str) -> String {
    edit(
        &edit(&case(name), "end_time = 1.0", "end_time = 1e9"),
        "dt = 1.0",
        "dt = 1e9",
    )
}

#[test]
fn openfoam_redriven_from_a_builtin_record_reproduces_its_outputs() {
    if !openfoam_ready("OpenFOAM end-to-end test") {
        return;
    }
    let dir = scratch("foam-redrive");
    // 3.1: the plate moves U t = 5e7 m in the step: never rebuild the overlap.
    let couette = edit(
        &builtin_as_one_long_step("couette"),
        "geometry_tolerance = 1e6",
        "geometry_tolerance = 1e12",
    );
    let run = run_ok("couette-builtin-redrive", &couette);
    let foam = dir.join("couette_openfoam.toml");
    std::fs::write(&foam, openfoam_case("couette")).unwrap();
    let started = Instant::now();
    // Relative to U = 0.05 m/s: the 2e-6 m/s parity bound.
    let (du, dt, rebuilt) = redrive_openfoam(&run, &foam, 4e-5);
    eprintln!(
        "re-drive 3.1: OpenFOAM from the built-in record in {:.1} s: accepted u {du:.3e} m/s, T {dt:.3e} K; inputs rebuilt to {rebuilt:.1e}",
        started.elapsed().as_secs_f64()
    );
    assert!(rebuilt <= 1e-12, "{rebuilt}");
    // The parity bounds of the Couette test above (measured here 6.5e-7
    // m/s and 4.1e-5 K, as there).
    assert!(du < 2e-6 && dt < 4e-4, "u {du} T {dt}");

    // 3.2 at two resolutions: the difference shrinks with the grids.
    let mut rows = Vec::new();
    for refine in [1usize, 2] {
        let builtin = edit(
            &edit(
                &builtin_as_one_long_step("two_blocks"),
                "cells = [40, 20]",
                &format!("cells = [{}, {}]", 40 * refine, 20 * refine),
            ),
            "cells = [20, 20]",
            &format!("cells = [{}, {}]", 20 * refine, 20 * refine),
        );
        let run = run_ok(&format!("two-blocks-builtin-redrive-{refine}"), &builtin);
        let foam = dir.join(format!("two_blocks_openfoam_{refine}.toml"));
        std::fs::write(
            &foam,
            edit(
                &openfoam_case("two_blocks"),
                "NX = 41",
                &format!("NX = {}", 40 * refine + 1),
            ),
        )
        .unwrap();
        let (_, dt, rebuilt) = redrive_openfoam(&run, &foam, 1e-5);
        assert!(rebuilt <= 1e-12, "{rebuilt}");
        rows.push(dt);
    }
    eprintln!(
        "re-drive 3.2: accepted T difference {:.3e} K (NX 41) -> {:.3e} K (NX 81)",
        rows[0], rows[1]
    );
    // Measured 1.34e-3 -> 9.8e-4 K (x 0.73); the parity test's first-order
    // shrink, over all cells.
    assert!(rows[0] < 3.5e-3 && rows[1] < 0.8 * rows[0], "{rows:?}");
}

// --------------------------------------------------------------- parallel

/// (centroid, u, T) per cell, sorted by position, of a run's last fields.
fn by_position(f: &FluidFields) -> Vec<([f64; 2], [f64; 2], f64)> {
    let mut cells: Vec<_> = (0..f.points.len())
        .map(|i| {
            (
                f.points[i],
                [f.velocity[2 * i], f.velocity[2 * i + 1]],
                f.temperature[i],
            )
        })
        .collect();
    cells.sort_by(|a, b| (a.0[1], a.0[0]).partial_cmp(&(b.0[1], b.0[0])).unwrap());
    cells
}

/// Largest differences between a serial and a `processes = 2` run of
/// `text`: (u relative to `u_scale`, T relative).
fn np2_difference(name: &str, text: &str, u_scale: f64) -> (f64, f64) {
    let serial = fluid_fields(&run_ok(&format!("{name}-np1"), text));
    let parallel = fluid_fields(&run_ok(
        &format!("{name}-np2"),
        &edit(text, "processes = 1", "processes = 2"),
    ));
    let (a, b) = (by_position(&serial), by_position(&parallel));
    assert_eq!(a.len(), b.len());
    let (mut du, mut dt) = (0.0f64, 0.0f64);
    for (s, p) in a.iter().zip(&b) {
        assert!((s.0[0] - p.0[0]).abs() < 1e-12 && (s.0[1] - p.0[1]).abs() < 1e-12);
        du = du.max((s.1[0] - p.1[0]).abs().max((s.1[1] - p.1[1]).abs()) / u_scale);
        dt = dt.max((s.2 - p.2).abs() / s.2);
    }
    (du, dt)
}

#[test]
fn two_processes_agree_with_serial_through_the_coordinator() {
    if !openfoam_ready("OpenFOAM end-to-end test") {
        return;
    }
    // Every rank's cells take part in the transfer; the result is the
    // serial one to 1e-6. Couette is split along y: GAMG cannot work across
    // cyclic patches cut by the decomposition (the case file says so).
    let (_, dt_blocks) = np2_difference("blocks", &openfoam_case("two_blocks"), 1.0);
    let couette = edit(
        &openfoam_case("couette"),
        "# decomposition = [1, 2, 1]",
        "decomposition = [1, 2, 1]",
    );
    let (du, dt) = np2_difference("couette", &couette, U_PLATE);
    eprintln!(
        "processes = 2 vs serial through coordinator up: two blocks T {dt_blocks:.2e}; couette u {du:.2e} (of U), T {dt:.2e} (relative)"
    );
    assert!(dt_blocks <= 1e-6, "{dt_blocks}");
    assert!(du <= 1e-6 && dt <= 1e-6, "{du} {dt}");
}

/// `[fluid] mesh` gives OpenFOAM a grid written by the coordinator
/// (tfsi_mesh::io::polymesh) instead of the template's blockMesh: on the
/// same cells (benchmark 4's template ungraded, 51 x 2*10 cells, against a
/// generated 51 x 20 rectangle; the coarse rocks) the coupled run is the same to the linear
/// solvers' tolerance, whatever the order of the cells and faces. Fails if
/// a face points the wrong way, a patch is misnamed, or the bridge maps a
/// written cell to the wrong field value.
#[test]
fn a_fluid_mesh_from_the_config_runs_as_the_templates_own_grid() {
    if !openfoam_ready("OpenFOAM end-to-end test") {
        return;
    }
    let text = edit(
        &edit(
            &edit(
                &edit(
                    &openfoam_case("asperities"),
                    "end_time = 4.0",
                    "end_time = 0.2",
                ),
                "file = \"asperities_medium.msh\"",
                &format!(
                    "file = \"{}\"",
                    workspace()
                        .join("cases/asperities/asperities_coarse.msh")
                        .display()
                ),
            ),
            "NX = 101 ",
            "NX = 51 ",
        ),
        "NY = 20 ",
        "GY = 1.0\nNY = 10 ",
    );
    let block_mesh = fluid_fields(&run_ok("asperities-blockmesh", &text));
    let written = fluid_fields(&run_ok(
        "asperities-written-mesh",
        &edit(
            &text,
            "processes = 1",
            "processes = 1\nmesh = { generator = \"rectangle\", lower = [0, 0], upper = [5, 1], cells = [51, 20], shape = \"quad\" }",
        ),
    ));
    // blockMesh and the generator place the same points with different
    // round-off: order the cells by their centroids on a micrometre grid.
    let on_grid = |f: &FluidFields| {
        let mut cells = by_position(f);
        cells.sort_by_key(|c| ((c.0[1] * 1e6).round() as i64, (c.0[0] * 1e6).round() as i64));
        cells
    };
    let (a, b) = (on_grid(&block_mesh), on_grid(&written));
    assert_eq!(a.len(), 51 * 20);
    assert_eq!(a.len(), b.len());
    let u_scale = a.iter().map(|c| c.1[0].abs()).fold(0.0, f64::max);
    let (mut du, mut dt) = (0.0f64, 0.0f64);
    for (x, y) in a.iter().zip(&b) {
        assert!((x.0[0] - y.0[0]).abs() < 1e-9 && (x.0[1] - y.0[1]).abs() < 1e-9);
        du = du.max((x.1[0] - y.1[0]).abs().max((x.1[1] - y.1[1]).abs()) / u_scale);
        dt = dt.max((x.2 - y.2).abs() / x.2);
    }
    eprintln!(
        "benchmark 4 template, 51 x 20 cells to 0.2 s: written polyMesh vs blockMesh u {du:.2e} (of max u_x {u_scale:.3e} m/s), T {dt:.2e} (relative)"
    );
    assert!(du <= 1e-6 && dt <= 1e-6, "{du} {dt}");
}

/// A participant's recorded mesh (its first).
fn recorded_mesh<'a>(record: &'a RunRecord, participant: &str) -> &'a tfsi_mesh::mesh::Mesh {
    &record
        .meshes
        .iter()
        .find(|m| m.participant == participant)
        .unwrap_or_else(|| panic!("no {participant} mesh in the record"))
        .mesh
}

/// A participant's field at the last iteration of `step`, if recorded.
fn recorded_field<'a>(
    record: &'a RunRecord,
    participant: &str,
    field: &str,
    step: u64,
) -> Option<&'a tfsi_coordinator::record::FieldFrame> {
    record
        .fields
        .iter()
        .filter(|f| f.participant == participant && f.field == field && f.step == step)
        .max_by_key(|f| f.iteration)
}

/// The rocks' area (per unit depth) with the recorded displacement at the
/// last iteration of `step` (step 0: undeformed), by the cells' corners
/// (exact for the bilinear cells of asperities_fine.msh).
fn rock_area(record: &RunRecord, step: u64) -> f64 {
    let mesh = recorded_mesh(record, "solid");
    let displacement =
        recorded_field(record, "solid", "displacement", step).map(|f| (&f.values, f.components));
    let at = |n: usize| match displacement {
        Some((d, c)) => [
            mesh.points[n][0] + d[c * n],
            mesh.points[n][1] + d[c * n + 1],
        ],
        None => [mesh.points[n][0], mesh.points[n][1]],
    };
    mesh.iter_cells()
        .map(|(_, kind, nodes, _)| {
            let corners: Vec<_> = nodes[..kind.n_vertices()].iter().map(|&n| at(n)).collect();
            tfsi_mesh::geometry::polygon::polygon_area(&corners)
        })
        .sum()
}

/// The water's volume flux out of the right-hand boundary (x = 5 m) at the
/// last iteration of `step`: each cell with a face there, its velocity
/// times the face's length.
fn outflow(record: &RunRecord, step: u64) -> f64 {
    let u = &recorded_field(record, "fluid", "velocity", step)
        .expect("the fluid's velocity")
        .values;
    let mesh = recorded_mesh(record, "fluid");
    mesh.iter_cells()
        .map(|(c, _, nodes, _)| {
            let ys: Vec<f64> = nodes
                .iter()
                .filter(|&&n| (mesh.points[n][0] - 5.0).abs() < 1e-9)
                .map(|&n| mesh.points[n][1])
                .collect();
            if ys.len() == 2 {
                u[2 * c] * (ys[0] - ys[1]).abs()
            } else {
                0.0
            }
        })
        .sum()
}

/// `[fluid.overlap] solid_dilatation = true` (tfsiBuoyantBoussinesqPimpleFoam,
/// div U = chi div u_s in the overlap) on the grid fitted to the rocks, in
/// still water: the water leaves the channel's only open boundary (its outlet) at
/// the rate the rocks' area grows (a conservation law: the water is
/// incompressible, the rocks' expansion displaces it), and it moves at that
/// displacement flow's scale Q/H. With div U = 0 (Debian's solver) the same
/// case drives 0.04-0.09 m/s of water at the rocks' corners in step 1 and
/// inverts a rock cell in step 3 (docs/benchmarks/asperities.md).
#[test]
fn an_expanding_rock_on_a_fitted_grid_displaces_its_own_volume() {
    if !openfoam_ready("OpenFOAM end-to-end test") {
        return;
    }
    let dir = workspace().join("cases/asperities");
    let case = std::fs::read_to_string(dir.join("tfsi_fitted_still_openfoam.toml")).unwrap();
    assert!(
        case.contains("solid_dilatation = true"),
        "the case's remedy"
    );
    let text = edit(
        &edit(
            &edit(&case, "end_time = 4.0", "end_time = 0.3"),
            "file = \"channel_fitted_2mm.msh\"",
            &format!(
                "file = \"{}\"",
                dir.join("channel_fitted_4mm.msh").display()
            ),
        ),
        "file = \"asperities_fine.msh\"",
        &format!("file = \"{}\"", dir.join("asperities_fine.msh").display()),
    );
    let run = run_ok("fitted-still-dilatation", &text);
    let record = RunRecord::read(&run.join("run.mcap")).unwrap();
    let (dt, channel_height) = (0.1, 1.0);
    assert_eq!(record.steps.len(), 3);
    let mut area = rock_area(&record, 0);
    for step in 1..=3 {
        let next = rock_area(&record, step);
        let growth = (next - area) / dt;
        area = next;
        let q = outflow(&record, step);
        let fastest = recorded_field(&record, "fluid", "velocity", step)
            .unwrap()
            .values
            .chunks_exact(2)
            .map(|u| u[0].hypot(u[1]))
            .fold(0.0, f64::max);
        eprintln!(
            "fitted 4 mm, solid_dilatation: step {step}: rocks' area grows {growth:.4e} m^2/s, water out {q:.4e} m^2/s (ratio {:.4}), fastest water {fastest:.3e} m/s = {:.2} Q/H",
            q / growth,
            fastest / (q / channel_height)
        );
        // Measured 1.01-1.03 on this grid, 1.02-1.05 on 2 mm and 1.02-1.06
        // on 1 mm in these steps: not falling with h at these sizes, and not
        // the solid's side (its FE velocity's boundary flux is the area
        // growth to 5 digits). Summed over the rock, the source is the flux
        // of the rock cells' average velocities through the rock-water
        // faces, not of the rock's face velocity; the two differ across the
        // rock's thermal skin (0.6 mm per step, under a cell), our reading.
        assert!(
            (q / growth - 1.0).abs() < 0.05,
            "step {step}: {q} vs {growth}"
        );
        assert!(
            fastest < 10.0 * q / channel_height,
            "step {step}: {fastest} m/s against Q/H = {}",
            q / channel_height
        );
    }
}

// ------------------------------------------------------------------ faults

#[test]
fn a_bad_case_is_one_error_naming_the_log_to_read() {
    if !openfoam_ready("OpenFOAM end-to-end test") {
        return;
    }
    let text = openfoam_case("couette");
    // An unknown template: refused before anything starts.
    let (out, _) = up(
        "foam-no-template",
        &edit(&text, "case = \"couette\"", "case = \"no_such_case\""),
    );
    let err = stderr(&out);
    assert!(!out.status.success());
    assert!(
        err.contains("no_such_case") && err.contains("foam_cases"),
        "{err}"
    );

    // A template folder missing a field file: OpenFOAM stops before it
    // registers; the error names the fluid and its log.
    let dir = scratch("foam-broken-template");
    let template = dir.join("broken");
    let copied = Command::new("cp")
        .arg("-r")
        .arg(workspace().join("foam_cases/couette"))
        .arg(&template)
        .status()
        .unwrap();
    assert!(copied.success());
    std::fs::remove_file(template.join("0/T")).unwrap();
    let started = Instant::now();
    let (out, run) = up(
        "foam-missing-file",
        &edit(
            &text,
            "case = \"couette\"",
            &format!("case = \"{}\"", template.display()),
        ),
    );
    let err = stderr(&out);
    assert!(!out.status.success());
    let log = run.join("logs/fluid.log");
    assert!(
        err.contains("fluid") && err.contains(&log.display().to_string()),
        "{err}"
    );
    assert!(
        std::fs::read_to_string(&log).unwrap().contains("0/T"),
        "the log says which file"
    );
    eprintln!(
        "missing 0/T: `up` failed after {:.1} s with:\n{err}",
        started.elapsed().as_secs_f64()
    );

    // A placeholder the template's defaults do not set: prepare_case.sh
    // refuses before anything starts, and the error names its log.
    let unset = dir.join("unset");
    assert!(Command::new("cp")
        .arg("-r")
        .arg(workspace().join("foam_cases/couette"))
        .arg(&unset)
        .status()
        .unwrap()
        .success());
    let u = std::fs::read_to_string(unset.join("0/U")).unwrap();
    std::fs::write(
        unset.join("0/U"),
        u.replace("uniform (0 0 0)", "uniform (@U_NOT_SET@ 0 0)"),
    )
    .unwrap();
    let (out, run) = up(
        "foam-unset-placeholder",
        &edit(
            &text,
            "case = \"couette\"",
            &format!("case = \"{}\"", unset.display()),
        ),
    );
    let err = stderr(&out);
    assert!(!out.status.success());
    assert!(
        err.contains("U_NOT_SET")
            && err.contains(&run.join("logs/fluid-prepare.log").display().to_string()),
        "{err}"
    );
}

#[test]
fn a_missing_adapter_library_is_one_error_naming_the_log() {
    if !openfoam_ready("OpenFOAM end-to-end test") {
        return;
    }
    let dir = scratch("foam-nolib");
    let case_file = dir.join("tfsi.toml");
    std::fs::write(&case_file, openfoam_case("couette")).unwrap();
    let out = Command::new(bin_dir().join("coordinator"))
        .args(["up", "--quiet", "--output"])
        .arg(dir.join("run"))
        .arg(&case_file)
        .env("TFSI_OPENFOAM_LIB_DIR", dir.join("no-such-lib"))
        .output()
        .unwrap();
    let err = stderr(&out);
    assert!(!out.status.success());
    let log = dir.join("run/logs/fluid.log");
    assert!(
        err.contains("fluid") && err.contains(&log.display().to_string()),
        "{err}"
    );
    assert!(
        err.contains("libtfsiFoam.so"),
        "the last lines say what is missing: {err}"
    );
}

/// `solid_dilatation = true` needs tfsiBuoyantBoussinesqPimpleFoam beside
/// the adapter library: with a library folder of the user's that has none
/// (TFSI_OPENFOAM_LIB_DIR, nothing is built), `check` fails naming it and
/// `up` ends in one error naming the solver and build.sh, not in Debian's
/// solver run silently without the source.
#[test]
fn a_missing_dilatation_solver_is_one_error_naming_it() {
    if !openfoam_ready("OpenFOAM end-to-end test") {
        return;
    }
    let dir = scratch("foam-nosolver");
    let lib_dir = dir.join("cache/lib");
    std::fs::create_dir_all(&lib_dir).unwrap();
    std::fs::copy(
        tfsi_coordinator::openfoam::library_path(),
        lib_dir.join("libtfsiFoam.so"),
    )
    .unwrap();
    let case_file = dir.join("tfsi.toml");
    std::fs::write(
        &case_file,
        openfoam_case("couette") + "\n[fluid.overlap]\nsolid_dilatation = true\n",
    )
    .unwrap();
    let check = Command::new(bin_dir().join("coordinator"))
        .arg("check")
        .arg(&case_file)
        .env("TFSI_OPENFOAM_LIB_DIR", &lib_dir)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&check.stdout).to_string() + &stderr(&check);
    assert!(!check.status.success(), "{text}");
    assert!(
        text.contains("tfsiBuoyantBoussinesqPimpleFoam, which is missing")
            && text.contains("TFSI_OPENFOAM_LIB_DIR"),
        "{text}"
    );
    let out = Command::new(bin_dir().join("coordinator"))
        .args(["up", "--quiet", "--output"])
        .arg(dir.join("run"))
        .arg(&case_file)
        .env("TFSI_OPENFOAM_LIB_DIR", &lib_dir)
        .output()
        .unwrap();
    let err = stderr(&out);
    assert!(!out.status.success());
    assert!(
        err.contains("tfsiBuoyantBoussinesqPimpleFoam")
            && err.contains("build.sh")
            && err.contains(&dir.join("run/logs/fluid.log").display().to_string()),
        "{err}"
    );
}

/// In a closed domain (Couette: periodic and walls, p_rgh needs a
/// reference) an expanding solid's water has nowhere to go and the pressure
/// equation with the overlap's source has no solution: the fvOption refuses
/// `solid_dilatation = true` there in one error, before the first step.
#[test]
fn solid_dilatation_in_a_closed_channel_is_refused_with_the_reason() {
    if !openfoam_ready("OpenFOAM end-to-end test") {
        return;
    }
    let (out, run) = up(
        "foam-closed-dilatation",
        &(openfoam_case("couette") + "\n[fluid.overlap]\nsolid_dilatation = true\n"),
    );
    let err = stderr(&out);
    assert!(!out.status.success());
    assert!(
        err.contains("needs a boundary of fixed pressure")
            && err.contains(&run.join("logs/fluid.log").display().to_string()),
        "{err}"
    );
}

/// Pids of OpenFOAM solvers running on the case folder `case`.
fn solver_pids(case: &Path) -> Vec<u32> {
    let needle = case.display().to_string();
    std::fs::read_dir("/proc")
        .unwrap()
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok())
        .filter(|pid| {
            let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
            cmd.starts_with("buoyantBoussinesqPimpleFoam") && cmd.contains(&needle)
        })
        .collect()
}

#[test]
fn killing_openfoam_mid_run_ends_up_naming_the_fluid() {
    if !openfoam_ready("OpenFOAM end-to-end test") {
        return;
    }
    // Many short steps, so that the run is still going when it is killed
    // (accepted as they come: at dt = 1e-3 s the steady case's temperature
    // does not converge in 30 iterations, which is not this test's subject).
    let text = edit(
        &edit(
            &edit(&openfoam_case("couette"), "dt = 1e9", "dt = 1e-3"),
            "end_time = 1e9",
            "end_time = 1000.0",
        ),
        "[coupling]\n",
        "[coupling]\non_unconverged = \"accept\"\n",
    );
    let (mut child, run) = spawn_up("foam-killed", &text);
    // Wait for a few accepted steps.
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let rows = std::fs::read_to_string(run.join("steps.csv"))
            .map(|t| t.lines().count())
            .unwrap_or(0);
        if rows > 3 {
            break;
        }
        assert!(Instant::now() < deadline, "no steps after 120 s");
        assert!(child.try_wait().unwrap().is_none(), "up ended early");
        std::thread::sleep(Duration::from_millis(100));
    }
    let pids = solver_pids(&run.join("fluid_case"));
    assert_eq!(pids.len(), 1, "one solver process: {pids:?}");
    let killed_at = Instant::now();
    assert!(Command::new("kill")
        .args(["-KILL", &pids[0].to_string()])
        .status()
        .unwrap()
        .success());
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            killed_at.elapsed() < Duration::from_secs(30),
            "up still running 30 s after OpenFOAM was killed"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let seconds = killed_at.elapsed().as_secs_f64();
    let mut err = String::new();
    use std::io::Read;
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert!(!status.success());
    assert!(err.contains("fluid"), "{err}");
    assert!(
        err.contains(&run.join("logs/fluid.log").display().to_string()),
        "{err}"
    );
    eprintln!("OpenFOAM killed: `up` exited ({status}) after {seconds:.1} s:\n{err}");
    assert!(seconds < 15.0, "{seconds} s");
    // The record survives up to the last completed iteration.
    let record = RunRecord::read(&run.join("run.mcap")).unwrap();
    assert!(record.steps.len() >= 3);
}

#[test]
fn check_validates_an_openfoam_case() {
    if !openfoam_ready("OpenFOAM end-to-end test") {
        return;
    }
    let path = workspace().join("cases/couette/tfsi_openfoam.toml");
    let out = Command::new(bin_dir().join("coordinator"))
        .arg("check")
        .arg(&path)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string() + &stderr(&out);
    assert!(out.status.success(), "{text}");
    assert!(
        text.contains("fluid backend openfoam") && text.contains("84 cells"),
        "{text}"
    );
    let dir = scratch("foam-check-bad");
    let bad = dir.join("tfsi.toml");
    std::fs::write(
        &bad,
        edit(&openfoam_case("couette"), "NX = 4", "NX = 4\nnx = 4"),
    )
    .unwrap();
    let out = Command::new(bin_dir().join("coordinator"))
        .arg("check")
        .arg(&bad)
        .output()
        .unwrap();
    let text = stderr(&out);
    assert!(!out.status.success());
    assert!(text.contains("fluid.parameters.nx"), "{text}");
}

// ------------------------------------ changing dt, heat balance, data bounds

/// cases/hot_block on OpenFOAM (backward, a flow through the inlet and
/// outlet, the penalised block) on coarse grids: 40 x 10 fluid cells of
/// 1 cm, 10 x 4 rock cells.
fn coarse_hot_block(dt: f64, end_time: f64) -> String {
    let text = edit(
        &openfoam_case("hot_block"),
        "end_time = 4.0\ndt = 0.1",
        &format!("end_time = {end_time:?}\ndt = {dt:?}"),
    );
    let text = edit(&text, "cells = [80, 20]", "cells = [40, 10]");
    edit(&text, "cells = [20, 8]", "cells = [10, 4]")
}

/// 3.2 on OpenFOAM as a transient from 305 K (quasi-static solid), `steps`
/// of `dt`.
fn transient_foam_two_blocks(dt: f64, steps: usize) -> String {
    let text = edit(
        &openfoam_case("two_blocks"),
        "end_time = 1e9\ndt = 1e9",
        &format!("end_time = {:?}\ndt = {dt:?}", dt * steps as f64),
    );
    edit(
        &text,
        "analysis = \"steady\"",
        "analysis = \"quasi_static\"",
    )
}

#[test]
fn openfoam_lands_on_an_end_time_that_is_not_a_multiple_of_dt() {
    if !openfoam_ready("OpenFOAM end-to-end test") {
        return;
    }
    // Steps of 0.1 s to 0.25 s: the last is cut to 0.05 s, which OpenFOAM
    // takes as asked (its commit is refused unless its clock agrees).
    let run = run_ok("hot-block-cut-step", &coarse_hot_block(0.1, 0.25));
    let times = steps_column(&run, "time");
    let dts = steps_column(&run, "dt");
    assert_eq!(times.len(), 3, "{times:?}");
    assert_eq!(*times.last().unwrap(), 0.25, "{times:?}");
    for (got, want) in dts.iter().zip([0.1, 0.1, 0.05]) {
        assert!((got - want).abs() < 1e-12, "{dts:?}");
    }
    // OpenFOAM ends where the coordinator does: the committed state is
    // written at 0.25 s, and fluid.pvd's last entry is at 0.25 s.
    assert!(
        run.join("fluid_case/0.25/T").is_file(),
        "no OpenFOAM time folder 0.25"
    );
    let (t, _) = last_fluid_vtu(&run);
    assert_eq!(t, 0.25);
    // The cut step's storage is counted with its own dt: the balance
    // closes there as in the others.
    let rel = steps_column(&run, "heat_imbalance_rel");
    assert!(rel.iter().all(|r| *r < 1e-6), "{rel:?}");
}

/// 3.2 on OpenFOAM from 300 K everywhere, the solid's right face heated at
/// 20 K/s; one coupling iteration per step with a tolerance of 1 % on the
/// solid temperature's change: a 1 s step changes it by 1.5 %, half steps
/// by 0.73 %. With `reduce_dt` the first step of 1 s fails and is solved
/// again at 0.5 s.
fn two_blocks_ramp(dt: f64, scheme: &str) -> String {
    let text = edit(
        &openfoam_case("two_blocks"),
        "end_time = 1e9\ndt = 1e9",
        &format!("end_time = 1.0\ndt = {dt:?}"),
    );
    let text = edit(
        &text,
        "max_iterations = 30\ntolerance = 1e-8",
        "max_iterations = 1\ntolerance = 1e-2\non_unconverged = \"reduce_dt\"",
    );
    let text = edit(
        &text,
        "analysis = \"steady\"",
        "analysis = \"quasi_static\"",
    );
    let text = edit(
        &text,
        "reference_temperature = 305.0",
        "reference_temperature = 300.0",
    );
    let text = edit(
        &text,
        "temperature = 310.0",
        "temperature = \"300 + 20 * t\"",
    );
    let text = edit(&text, "T_INIT = 305", "T_INIT = 300");
    let text = edit(&text, "T_RIGHT = 310", "T_RIGHT = 300");
    format!("{text}DDT_SCHEME = \"{scheme}\"\n")
}

#[test]
fn openfoam_solves_a_failed_step_again_at_half_the_dt_as_a_fresh_run_would() {
    if !openfoam_ready("OpenFOAM end-to-end test") {
        return;
    }
    // The run with reduce_dt tries its first step at 1 s, fails, and takes
    // two steps of 0.5 s; the other takes 0.5 s steps from the start. Every
    // field exchanged in the accepted steps is the same, bit for bit: the
    // failed attempt left nothing behind (fields, old time levels, deltaT0).
    for scheme in ["Euler", "backward"] {
        let reduced = run_ok(
            &format!("ramp-reduced-{scheme}"),
            &two_blocks_ramp(1.0, scheme),
        );
        let fresh = run_ok(
            &format!("ramp-fresh-{scheme}"),
            &two_blocks_ramp(0.5, scheme),
        );
        assert_eq!(steps_column(&reduced, "dt"), [0.5, 0.5], "{scheme}");
        assert_eq!(steps_column(&fresh, "dt"), [0.5, 0.5], "{scheme}");
        let flags = steps_text_column(&reduced, "flags");
        assert!(flags[0].contains("reduced_dt"), "{scheme}: {flags:?}");
        let (a, b) = (
            RunRecord::read(&reduced.join("run.mcap")).unwrap(),
            RunRecord::read(&fresh.join("run.mcap")).unwrap(),
        );
        for step in [1u64, 2] {
            for (participant, field) in [
                ("fluid", "velocity"),
                ("fluid", "temperature"),
                ("fluid", "solid_temperature"),
                ("solid", "temperature"),
                ("solid", "heat_rate"),
            ] {
                let get = |r: &RunRecord| {
                    recorded_field(r, participant, field, step)
                        .unwrap_or_else(|| panic!("no {participant} {field} at step {step}"))
                        .values
                        .clone()
                };
                assert_eq!(
                    get(&a),
                    get(&b),
                    "{scheme}: step {step} {participant} {field}, reduced vs fresh"
                );
            }
        }
        eprintln!("{scheme}: a step solved again at dt/2 = the fresh run's, bit for bit");
    }
}

/// What OpenFOAM's T solver leaves of the fluid's heat balance in `step`
/// (W/m): it stops at sum |b - A T| <= 1e-13 normFactor (the templates'
/// tolerance, relTol 0), normFactor = sum |A (T - mean T)| + |b - A mean
/// T| ~ 2 sum |A (T - mean T)|, whose diagonal is V (a/dt + chi/eps) with a
/// <= 2 (Euler 1, backward 1 + dt/(dt + dt0)); times rho c per unit depth,
/// with ten times the room for the off-diagonal terms.
fn solver_allowance(record: &RunRecord, step: u64, dt: f64, eps: f64, rho_c: f64) -> f64 {
    let mesh = recorded_mesh(record, "fluid");
    let get = |name: &str| {
        &recorded_field(record, "fluid", name, step)
            .unwrap_or_else(|| panic!("no fluid {name} at step {step}"))
            .values
    };
    let (t, weight) = (get("temperature"), get("penalty_weight"));
    let mean = t.iter().sum::<f64>() / t.len() as f64;
    let diagonal: f64 = mesh
        .iter_cells()
        .map(|(c, kind, nodes, _)| {
            let corners: Vec<_> = nodes[..kind.n_vertices()]
                .iter()
                .map(|&n| [mesh.points[n][0], mesh.points[n][1]])
                .collect();
            let area = tfsi_mesh::geometry::polygon::polygon_area(&corners);
            (2.0 * area / dt + weight[c] / eps) * (t[c] - mean).abs()
        })
        .sum();
    10.0 * 1e-13 * 2.0 * rho_c * diagonal
}

#[test]
fn openfoam_heat_balance_closes_to_the_solver_tolerance() {
    if !openfoam_ready("OpenFOAM end-to-end test") {
        return;
    }
    // Short coarse transients: 3.2 (conduction through prescribed
    // temperatures, Euler, GAMG), the hot block (advection through the inlet
    // and outlet, viscous heating, backward, PBiCGStab) and 3.1 (periodic:
    // the cyclic faces are internal, viscous heating, four PIMPLE passes).
    // Summed over the cells, T's equation gives stored = boundary + source +
    // exchanged but for the T solver's residual; the solid's balance is
    // exact by construction, so steps.csv's heat_imbalance is the fluid's.
    let couette = edit(
        &edit(
            &openfoam_case("couette"),
            "end_time = 1e9\ndt = 1e9",
            "end_time = 1.0\ndt = 0.5",
        ),
        "NY = 21",
        "NY = 11",
    );
    let cases = [
        (
            "two-blocks",
            transient_foam_two_blocks(0.5, 2),
            1e-6,
            (300.0, 310.0),
        ),
        (
            "hot-block",
            coarse_hot_block(0.1, 0.3),
            1e-3,
            (323.0, 383.0),
        ),
        ("couette", couette, 1e-6, (273.0, 283.0)),
    ];
    let rho_c = 1000.0 * 4200.0;
    for (name, text, eps, bounds) in cases {
        let run = run_ok(&format!("balance-{name}"), &text);
        let record = RunRecord::read(&run.join("run.mcap")).unwrap();
        let dts = steps_column(&run, "dt");
        let imbalance = steps_column(&run, "heat_imbalance");
        let relative = steps_column(&run, "heat_imbalance_rel");
        let mismatch = steps_column(&run, "heat_exchange_mismatch");
        let heat = steps_column(&run, "heat_rate");
        let (lo, hi) = (
            steps_column(&run, "data_min"),
            steps_column(&run, "data_max"),
        );
        for (k, &dt) in dts.iter().enumerate() {
            let step = k as u64 + 1;
            let watts = imbalance[k] / dt;
            let allowed = solver_allowance(&record, step, dt, eps, rho_c);
            eprintln!(
                "{name} step {step}: imbalance {watts:.2e} W/m (allowed {allowed:.1e}), \
                 {:.2e} relative; exchange mismatch {:.2e} W/m of {:.4e}",
                relative[k],
                mismatch[k] / dt,
                heat[k]
            );
            assert!(watts.abs() <= allowed, "{name} step {step}: {watts:e} W/m");
            // What the fluid says it gives is what the solid receives.
            assert!(
                (mismatch[k] / dt).abs() <= 1e-9 * heat[k].abs() + 1e-12,
                "{name} step {step}"
            );
            assert_eq!((lo[k], hi[k]), bounds, "{name} step {step}: data bounds");
        }
    }
}
