//! `coordinator up` on cases/rock_face: a rock face meets still cold water,
//! the 1D problem behind benchmark 4's hand estimate, with the water's
//! thermal layer resolved. Checked against the exact solution of two
//! semi-infinite bodies in contact (scripts/analysis/rock_face.py prints the
//! same comparison): face temperature, face stress, face motion, heat out.
//! On both fluid backends; the OpenFOAM one skips loudly without OpenFOAM
//! outside CI (tests/tests/e2e_openfoam.rs has the rule).

mod common;
use common::*;

use tfsi_mesh::generate::Grading;

const T_ROCK: f64 = 373.0;
const T_WATER: f64 = 323.0;
// Benchmark 4's rock and water (cases/rock_face/tfsi.toml).
const RHO_C_ROCK: f64 = 1200.0 * 790.0;
const K_ROCK: f64 = 3.2;
const RHO_C_WATER: f64 = 1000.0 * 4200.0;
const K_WATER: f64 = 0.6;
const E: f64 = 1e9;
const NU: f64 = 0.4;
const ALPHA: f64 = 8e-6;
const FACE: f64 = 0.02;
const WIDTH: f64 = 0.004;

/// The exact solution's values at t for a rock of heat capacity
/// `rho_c_rock`: face temperature, sigma_xx at `depth`, face motion, and
/// the heat the rock's own capacity gives off per face area.
struct Exact {
    face_temperature: f64,
    stress_at_depth: f64,
    face_motion: f64,
    heat_out: f64,
}

fn exact(rho_c_rock: f64, t: f64, depth: f64) -> Exact {
    let e_r = (K_ROCK * rho_c_rock).sqrt();
    let e_w = (K_WATER * RHO_C_WATER).sqrt();
    let t_c = (e_r * T_ROCK + e_w * T_WATER) / (e_r + e_w);
    let kappa = K_ROCK / rho_c_rock;
    let temp = T_ROCK + (t_c - T_ROCK) * libm::erfc(depth / (2.0 * (kappa * t).sqrt()));
    let q = 2.0 * (T_ROCK - T_WATER) * e_r * e_w / (e_r + e_w) * (t / std::f64::consts::PI).sqrt();
    Exact {
        face_temperature: t_c,
        stress_at_depth: -E * ALPHA * (temp - T_ROCK) / (1.0 - NU),
        face_motion: (1.0 + NU) / (1.0 - NU)
            * ALPHA
            * (t_c - T_ROCK)
            * 2.0
            * (kappa * t / std::f64::consts::PI).sqrt(),
        // The rock's own share when the water in the overlap stores heat too.
        heat_out: q * RHO_C_ROCK / rho_c_rock,
    }
}

/// Depth of the top solid cells' centres: the case's solid grid, 40 cells
/// to the face graded by 0.02.
fn top_cells_depth() -> f64 {
    let lines = Grading::Ratio(0.02).lines(0.0, FACE, 40).unwrap();
    0.5 * (lines[40] - lines[39])
}

struct Measured {
    face_temperature: f64,
    top_cell_stress: f64,
    face_motion: f64,
    heat_out: f64,
    iterations: usize,
}

fn run(name: &str, case: &str) -> Measured {
    let (out, run) = up(name, case);
    assert!(out.status.success(), "{}", stderr(&out));
    let (points, temperature, _) = last_fields(&run, "solid", "temperature");
    let (_, displacement, comps) = last_fields(&run, "solid", "displacement");
    let face: Vec<usize> = (0..points.len())
        .filter(|&i| (points[i][1] - FACE).abs() < 1e-12)
        .collect();
    assert_eq!(face.len(), 3, "three nodes on the face of the 2-cell strip");
    let mean = |f: &dyn Fn(usize) -> f64| face.iter().map(|&i| f(i)).sum::<f64>() / 3.0;
    // The generated 2 x 40 grid numbers its cells row by row from the base:
    // the last two are the top row. Six stress components per cell, xx first.
    let stress = vtu_array(&last_vtu(&run, "solid"), "stress");
    let n_cells = stress.len() / 6;
    assert_eq!(n_cells, 80);
    let top_cell_stress = 0.5 * (stress[6 * (n_cells - 2)] + stress[6 * (n_cells - 1)]);
    // Heat out: the steps' heat rates (W/m, negative out of the solid) over
    // their dt, per face width.
    let steps = std::fs::read_to_string(run.join("steps.csv")).unwrap();
    let mut lines = steps.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (time, iters, heat_rate) = (col("time"), col("iterations"), col("heat_rate"));
    let (mut heat, mut t_prev, mut iterations) = (0.0, 0.0, 0);
    for line in lines {
        let cols: Vec<&str> = line.split(',').collect();
        let t: f64 = cols[time].parse().unwrap();
        iterations += cols[iters].parse::<usize>().unwrap();
        heat -= cols[heat_rate].parse::<f64>().unwrap() * (t - t_prev);
        t_prev = t;
    }
    Measured {
        face_temperature: mean(&|i| temperature[i]),
        top_cell_stress,
        face_motion: mean(&|i| displacement[comps * i + 1]),
        heat_out: heat / WIDTH,
        iterations,
    }
}

/// The relative misfits of a run against the exact values for `rho_c_rock`,
/// each as a fraction of the exact value (the face temperature's of the
/// drop from 373 K).
fn misfits(m: &Measured, rho_c_rock: f64, top_depth: f64) -> [f64; 4] {
    let x = exact(rho_c_rock, 1.0, top_depth);
    [
        (m.face_temperature - x.face_temperature) / (T_ROCK - x.face_temperature),
        (m.top_cell_stress - x.stress_at_depth) / x.stress_at_depth,
        (m.face_motion - x.face_motion) / x.face_motion,
        (m.heat_out - x.heat_out) / x.heat_out,
    ]
}

#[test]
fn rock_face_coupled_response_matches_the_contact_solution() {
    let text = case("rock_face");
    assert!(
        text.contains("heat_storage = false")
            && text.contains("dt = 0.05")
            && text.contains("[fluid.initial]\ntemperature = 323.0")
    );
    let top_depth = top_cells_depth();

    let base = run("rock-face", &text);
    let finer = run(
        "rock-face-dt",
        &text
            .replace("dt = 0.05", "dt = 0.0125")
            .replace("write_every = 10", "write_every = 40"),
    );
    // With the storage in, the covered fluid starts at the rock's 373 K
    // (the face's nodes at the mean, 348 K) or it would draw the water's
    // capacity times 50 K from the rock at once.
    let stored = run(
        "rock-face-stored",
        &text
            .replace("heat_storage = false", "heat_storage = true")
            .replace(
                "temperature = 323.0",
                "temperature = \"323 + 25 * (1 + signum(0.02 - y))\"",
            ),
    );
    let m_base = misfits(&base, RHO_C_ROCK, top_depth);
    let m_finer = misfits(&finer, RHO_C_ROCK, top_depth);
    // With the water's storage, the exact solution is that of a rock
    // holding rho_s c_s + rho_f c_f.
    let m_stored = misfits(&stored, RHO_C_ROCK + RHO_C_WATER, top_depth);
    let m_stored_vs_rock = misfits(&stored, RHO_C_ROCK, top_depth);
    eprintln!(
        "rock face at t = 1 s, misfits [face T (of the drop), sigma_xx, face motion, heat out]:\n  \
         dt 0.05 s: {m_base:.4?} ({} iterations)\n  dt 0.0125 s: {m_finer:.4?}\n  \
         heat_storage = true against its own exact solution: {m_stored:.4?}, against the rock's: \
         {m_stored_vs_rock:.4?} ({} iterations)\n  measured: T {:.3} / {:.3} / {:.3} K, sigma {:.4} MPa, \
         motion {:.4} um, heat {:.0} J/m^2",
        base.iterations,
        stored.iterations,
        base.face_temperature,
        finer.face_temperature,
        stored.face_temperature,
        base.top_cell_stress / 1e6,
        base.face_motion * 1e6,
        base.heat_out,
    );
    // Within 8 % at dt = 0.05 s (measured 3.8-5.2 %: the sudden contact's
    // time error, which falls as sqrt(dt))...
    for (what, m) in ["face T", "stress", "motion", "heat"].iter().zip(m_base) {
        assert!(m.abs() < 0.08, "{what}: misfit {m} at dt = 0.05 s");
    }
    // ...and closer at a quarter of the step, for every quantity.
    for (i, what) in ["face T", "stress", "motion", "heat"].iter().enumerate() {
        assert!(
            m_finer[i].abs() < m_base[i].abs(),
            "{what}: misfit {} at dt = 0.0125 s, {} at 0.05 s",
            m_finer[i],
            m_base[i]
        );
    }
    // The paper's formulation solves the problem of a rock whose capacity
    // is the water's and its own: it checks against that, and misses the
    // real rock's by far more than the discretisation does.
    for (what, m) in ["face T", "stress", "motion", "heat"].iter().zip(m_stored) {
        assert!(m.abs() < 0.08, "{what}: heat_storage = true, misfit {m}");
    }
    assert!(
        m_stored_vs_rock[0] > 0.3 && m_stored_vs_rock[2] < -0.5,
        "heat_storage = true against the rock alone: {m_stored_vs_rock:?}"
    );
}

/// The same on OpenFOAM (foam_cases/rock_face, finite volumes with the
/// adapter's heatStorage switch): measured 1.6 % (face T), 1.4 % (stress),
/// 2.3 % (motion) and 2.2 % (heat) off at dt = 0.05 s, and with the
/// water's storage the same solution of a rock holding both capacities.
#[test]
fn rock_face_on_openfoam_matches_the_contact_solution() {
    if !openfoam_ready("OpenFOAM rock-face test") {
        return;
    }
    let text =
        std::fs::read_to_string(workspace().join("cases/rock_face/tfsi_openfoam.toml")).unwrap();
    assert!(text.contains("heat_storage = false") && text.contains("backend = \"openfoam\""));
    let top_depth = top_cells_depth();
    let base = run("rock-face-openfoam", &text);
    let stored = run(
        "rock-face-openfoam-stored",
        &text.replace("heat_storage = false", "heat_storage = true"),
    );
    let m_base = misfits(&base, RHO_C_ROCK, top_depth);
    let m_stored = misfits(&stored, RHO_C_ROCK + RHO_C_WATER, top_depth);
    let m_stored_vs_rock = misfits(&stored, RHO_C_ROCK, top_depth);
    eprintln!(
        "OpenFOAM rock face at t = 1 s, misfits [face T, sigma_xx, motion, heat]: {m_base:.4?} \
         ({} iterations); heat_storage = true against its own exact solution {m_stored:.4?}, \
         against the rock's {m_stored_vs_rock:.4?} ({} iterations); face T {:.3} K",
        base.iterations, stored.iterations, base.face_temperature
    );
    for (what, m) in ["face T", "stress", "motion", "heat"].iter().zip(m_base) {
        assert!(m.abs() < 0.08, "{what}: misfit {m}");
    }
    for (what, m) in ["face T", "stress", "motion", "heat"].iter().zip(m_stored) {
        assert!(m.abs() < 0.08, "{what}: heat_storage = true, misfit {m}");
    }
    assert!(
        m_stored_vs_rock[0] > 0.3 && m_stored_vs_rock[2] < -0.5,
        "heat_storage = true against the rock alone: {m_stored_vs_rock:?}"
    );
}

/// The interface heat exchange (`[fluid.overlap] heat_exchange =
/// "interface"`: cut cells, the solid's temperature imposed on its face)
/// on the resolved grid: the same contact solution as the volume penalty
/// (measured: heat out 4.8 % low at dt = 0.05 s).
#[test]
fn rock_face_with_the_interface_exchange_matches_the_contact_solution() {
    let text = case("rock_face").replace("heat_storage = false", "heat_exchange = \"interface\"");
    assert!(text.contains("heat_exchange = \"interface\""));
    let top_depth = top_cells_depth();
    let base = run("rock-face-interface", &text);
    let finer = run(
        "rock-face-interface-dt",
        &text
            .replace("dt = 0.05", "dt = 0.0125")
            .replace("write_every = 10", "write_every = 40"),
    );
    let (m_base, m_finer) = (
        misfits(&base, RHO_C_ROCK, top_depth),
        misfits(&finer, RHO_C_ROCK, top_depth),
    );
    eprintln!(
        "rock face, interface exchange, misfits [face T, sigma_xx, motion, heat]: dt 0.05 s \
         {m_base:.4?} ({} iterations), dt 0.0125 s {m_finer:.4?}",
        base.iterations
    );
    for (i, what) in ["face T", "stress", "motion", "heat"].iter().enumerate() {
        assert!(
            m_base[i].abs() < 0.08,
            "{what}: misfit {} at dt = 0.05 s",
            m_base[i]
        );
        assert!(
            m_finer[i].abs() < m_base[i].abs(),
            "{what}: misfit {} at dt = 0.0125 s, {} at 0.05 s",
            m_finer[i],
            m_base[i]
        );
    }
}

/// Heat out of the rock per face area and its lowest temperature over the
/// steps of a run (steps.csv).
fn heat_and_coldest_rock(run: &std::path::Path) -> (f64, f64) {
    let steps = std::fs::read_to_string(run.join("steps.csv")).unwrap();
    let mut lines = steps.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (time, heat_rate, coldest) = (col("time"), col("heat_rate"), col("solid_temperature_min"));
    let (mut heat, mut t_prev, mut lowest) = (0.0, 0.0, f64::INFINITY);
    for line in lines {
        let c: Vec<&str> = line.split(',').collect();
        let t: f64 = c[time].parse().unwrap();
        heat -= c[heat_rate].parse::<f64>().unwrap() * (t - t_prev);
        lowest = lowest.min(c[coldest].parse().unwrap());
        t_prev = t;
    }
    (heat / WIDTH, lowest)
}

/// On fluid cells of 4-6 mm, 10 times the water's thermal layer at 1 s,
/// cut by the face inside a cell: the volume penalty pins the water of the
/// cut cells to the rock and draws their heat from under the face, so the
/// rock falls below the coldest water and loses more than it could if its
/// face were held at the water's temperature, (e_r + e_w) / e_w = 2.10
/// times the exact heat. With the interface exchange the heat leaves
/// through the face: the rock stays above the water and under that bound.
/// Measured: volume 1.97x / 2.80x the exact heat, rock 322.3 / 313.4 K;
/// interface 1.02x / 1.15x, rock 334.4 / 331.8 K.
#[test]
fn on_coarse_cells_the_interface_exchange_keeps_the_rock_above_the_water() {
    let text = case("rock_face");
    let grid =
        "cells = [2, 44], shape = \"quad\", grading = [1.0, [[20, 24, 0.01607], [10, 20, 31.95]]]";
    assert!(text.contains(grid));
    let e_r = (K_ROCK * RHO_C_ROCK).sqrt();
    let e_w = (K_WATER * RHO_C_WATER).sqrt();
    let exact_heat = exact(RHO_C_ROCK, 1.0, 0.0).heat_out;
    let most = (e_r + e_w) / e_w * exact_heat;
    for cells in [7, 5] {
        let coarse = text.replace(grid, &format!("cells = [1, {cells}], shape = \"quad\""));
        let (out, volume) = up(&format!("rock-face-coarse-volume-{cells}"), &coarse);
        assert!(out.status.success(), "{}", stderr(&out));
        let interface_case =
            coarse.replace("heat_storage = false", "heat_exchange = \"interface\"");
        let (out, interface) = up(
            &format!("rock-face-coarse-interface-{cells}"),
            &interface_case,
        );
        assert!(out.status.success(), "{}", stderr(&out));
        let (q_volume, cold_volume) = heat_and_coldest_rock(&volume);
        let (q_interface, cold_interface) = heat_and_coldest_rock(&interface);
        eprintln!(
            "{cells} fluid cells over 30 mm: heat out / exact: volume {:.3}, interface {:.3} \
             (bound {:.3}); coldest rock: volume {cold_volume:.2} K, interface {cold_interface:.2} K",
            q_volume / exact_heat,
            q_interface / exact_heat,
            most / exact_heat
        );
        assert!(cold_interface >= T_WATER, "rock at {cold_interface} K");
        assert!(q_interface < most, "heat {q_interface} J/m^2 over {most}");
        // The same grid breaks both with the volume penalty.
        assert!(
            cold_volume < T_WATER || q_volume > most,
            "volume penalty: rock {cold_volume} K, heat {q_volume} J/m^2"
        );
    }
}
