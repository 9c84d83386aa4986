//! `coordinator up` on the paper's benchmark 3.3 (flow regimes), coarse and
//! short: the physics a reader can check without a reference solution.

mod common;
use common::*;

const H: f64 = 1e-3;

/// A case's `file = "..."` entry for the mesh `name` in `dir`, by absolute path.
fn mesh_file(dir: &std::path::Path, name: &str) -> String {
    format!("file = \"{}\"", dir.join(name).display())
}

/// The fast regime (v0 = 500) on the coarse grids (fluid cells 0.1 mm,
/// solid cells 0.1 mm), five steps of 0.02 s.
fn coarse_fast_case() -> String {
    let dir = workspace().join("cases/flow_regimes");
    let text = std::fs::read_to_string(dir.join("tfsi_fast.toml")).unwrap();
    let replaced = text
        .replace(
            "file = \"asperities_medium.msh\"",
            &mesh_file(&dir, "asperities_coarse.msh"),
        )
        .replace("cells = [160, 20]", "cells = [80, 10]")
        .replace("end_time = 0.8\ndt = 0.01", "end_time = 0.1\ndt = 0.02")
        .replace("write_every = 10", "write_every = 1");
    assert_ne!(replaced, text);
    assert!(replaced.contains("cells = [80, 10]") && replaced.contains("dt = 0.02"));
    replaced
}

#[test]
fn flow_regimes_fast_inlet_parabola_constriction_and_heat_into_the_rock() {
    let (out, run) = up("flow-regimes-fast", &coarse_fast_case());
    assert!(out.status.success(), "{}", stderr(&out));
    let v0 = 500.0;
    let inlet = |y: f64| 100.0 * v0 * (H - y) * y;
    let (p, u, comps) = last_fields(&run, "fluid", "velocity");
    // Inlet profile one node row into the channel (x = 0.01 cm, the paper's
    // Figure 11): the Poiseuille parabola.
    let mut inlet_err = 0.0f64;
    let mut n_inlet = 0;
    for (i, x) in p.iter().enumerate() {
        if (x[0] - 1e-4).abs() < 1e-12 {
            inlet_err = inlet_err.max((u[i * comps] - inlet(x[1])).abs());
            n_inlet += 1;
        }
    }
    let peak_in = inlet(H / 2.0);
    assert!(n_inlet >= 21, "no node column at x = 0.01 cm");
    // Mass conservation through the gap between the asperities (0.4 H
    // wide) at x = 0.4 cm: the flux equals the inlet's 100 v0 H^3 / 6, and
    // a developed profile there peaks at 2.5 x the inlet's peak.
    let mut column: Vec<(f64, f64)> = p
        .iter()
        .enumerate()
        .filter(|(_, x)| (x[0] - 4e-3).abs() < 1e-12)
        .map(|(i, x)| (x[1], u[i * comps]))
        .collect();
    column.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Simpson's rule per Q2 cell (nodes come in threes) integrates the
    // piecewise-quadratic velocity exactly.
    assert!(column.len() % 2 == 1, "a Q2 node column has an odd count");
    let flux: f64 = (0..column.len() - 2)
        .step_by(2)
        .map(|i| {
            let (y0, u0) = column[i];
            let (_, u1) = column[i + 1];
            let (y2, u2) = column[i + 2];
            (y2 - y0) / 6.0 * (u0 + 4.0 * u1 + u2)
        })
        .sum();
    let flux_in = 100.0 * v0 * H.powi(3) / 6.0;
    let peak_gap = column.iter().map(|c| c.1).fold(f64::MIN, f64::max);
    // Inside the asperities the penalty holds the water at the rock's rest.
    let in_rock = column
        .iter()
        .filter(|c| c.0 < 0.3 * H - 1e-12 || c.0 > 0.7 * H + 1e-12)
        .map(|c| c.1.abs())
        .fold(0.0, f64::max);
    // Temperatures: the rock starts at and is held at 300 K at its bases,
    // the water starts and enters at 550 K: the heat goes into the rock.
    let (_, ts, _) = last_fields(&run, "solid", "temperature");
    let (tmin, tmax) = ts
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &t| (a.min(t), b.max(t)));
    let tmean = ts.iter().sum::<f64>() / ts.len() as f64;
    let heat = steps_column(&run, "heat_rate");
    eprintln!(
        "3.3 fast, coarse: inlet max error {:.2e} of the peak; gap flux {flux:.4e} vs inlet {flux_in:.4e} m^2/s; gap peak {:.4} cm/s = {:.3} x inlet peak; |u| in rock <= {in_rock:.2e}; solid T {tmin:.3}..{tmax:.3} K, mean {tmean:.3}; heat into the rock {:?} W/m",
        inlet_err / peak_in,
        peak_gap * 100.0,
        peak_gap / peak_in,
        heat
    );
    assert!(inlet_err < 1e-2 * peak_in, "inlet not parabolic");
    assert!(
        (flux - flux_in).abs() < 1e-3 * flux_in,
        "gap flux {flux} vs inlet flux {flux_in}"
    );
    assert!(
        (peak_gap / peak_in - 2.5).abs() < 0.25,
        "gap peak {peak_gap} is not about 2.5 x the inlet peak {peak_in}"
    );
    assert!(in_rock < 1e-2 * peak_in, "water moves inside the rock");
    assert!(tmin >= 300.0 - 1e-6 && tmax <= 550.0, "{tmin} {tmax}");
    assert!(tmean > 300.5, "the rock did not warm: mean {tmean}");
    assert!(heat.len() == 5 && heat.iter().all(|&q| q > 0.0), "{heat:?}");
}

/// Benchmark 4 coarse, three steps, with `min_solid_fraction = 0.5`: the
/// fluid dofs the rocks barely touch get no penalty. The rocks must stay
/// within their data's bounds (water 323 K, rock 373 K, walls and bases
/// 473 K), which the default breaks there (the cold skin,
/// docs/benchmarks/asperities.md), and the water inside a rock must still
/// follow the rock's temperature. A re-drive of another fluid from this
/// record must rebuild the inputs the fluid was sent, thresholded weights
/// included.
#[test]
fn asperities_min_solid_fraction_keeps_the_rocks_within_their_data_bounds() {
    let dir = workspace().join("cases/asperities");
    let text = std::fs::read_to_string(dir.join("tfsi.toml")).unwrap();
    let case = text
        .replace(
            "file = \"asperities_medium.msh\"",
            &mesh_file(&dir, "asperities_coarse.msh"),
        )
        .replace(
            "file = \"channel_medium.msh\"",
            &mesh_file(&dir, "channel_coarse.msh"),
        )
        .replace("end_time = 4.0", "end_time = 0.3")
        .replace("write_every = 10", "write_every = 3")
        .replace("[coupling]\n", "[coupling]\nmin_solid_fraction = 0.5\n");
    assert_eq!(case.matches(".msh\"").count(), 2);
    assert!(case.contains("end_time = 0.3") && case.contains("min_solid_fraction = 0.5"));
    let (out, run) = up("asperities-min-solid-fraction", &case);
    assert!(out.status.success(), "{}", stderr(&out));
    let (ps, ts, _) = last_fields(&run, "solid", "temperature");
    let (tmin, tmax) = ts
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &t| (a.min(t), b.max(t)));
    // Inside the first bottom rock, 10 cm above its base at mid-width.
    let nearest = |points: &[[f64; 3]], p: [f64; 2]| {
        (0..points.len())
            .min_by(|&a, &b| {
                let d = |i: usize| (points[i][0] - p[0]).hypot(points[i][1] - p[1]);
                d(a).total_cmp(&d(b))
            })
            .unwrap()
    };
    let (pf, tf, _) = last_fields(&run, "fluid", "temperature");
    let (i_s, i_f) = (nearest(&ps, [1.5, 0.1]), nearest(&pf, [1.5, 0.1]));
    eprintln!(
        "benchmark 4 coarse, min_solid_fraction 0.5, t = 0.3 s: rock {tmin:.2}..{tmax:.2} K; at (1.5, 0.1) m rock {:.3} K, water {:.3} K",
        ts[i_s], tf[i_f]
    );
    assert!(
        tmin >= 323.0 && tmax <= 473.0 + 1e-9,
        "rock {tmin}..{tmax} K"
    );
    // The inputs an OpenFOAM re-drive would be given (`replay --redrive
    // fluid --config`): rebuilt from the solid's record with the recorded
    // [coupling], they must match what the fluid was sent to 1e-9.
    let record = tfsi_coordinator::record::RunRecord::read(&run.join("run.mcap")).unwrap();
    let initial =
        tfsi_coordinator::redrive::solid_initial_state(&run, &run.join("redrive")).unwrap();
    if let Err(e) = tfsi_coordinator::redrive::TransferredInputs::new(&record, &initial) {
        panic!("the record's fluid inputs are not rebuilt: {e}");
    }
    assert!(
        (ts[i_s] - tf[i_f]).abs() < 0.5,
        "water {} K in the rock at {} K",
        tf[i_f],
        ts[i_s]
    );
}

/// The rocks of a fitted-grid case of benchmark 4 (`file` in
/// cases/asperities, on its 4 mm fluid grid) run to `FITTED_END`.
struct FittedRocks {
    /// Lowest and highest rock temperature [K].
    range: (f64, f64),
    /// Mean temperature of the bottom rocks' tops (y = 0.25 m) [K].
    tops_mean: f64,
    /// Heat leaving the rocks in the last step [W/m] (steps.csv).
    heat_out: f64,
}

/// 6 steps of 0.1 s: past step 5, where the flowing case stopped without
/// momentum SUPG on this grid.
const FITTED_END: &str = "end_time = 0.6";

fn fitted_rocks(file: &str, name: &str) -> FittedRocks {
    let dir = workspace().join("cases/asperities");
    let text = std::fs::read_to_string(dir.join(file)).unwrap();
    let case = text
        .replace(
            "file = \"asperities_fine.msh\"",
            &mesh_file(&dir, "asperities_fine.msh"),
        )
        .replace(
            "file = \"channel_fitted_2mm.msh\"",
            &mesh_file(&dir, "channel_fitted_4mm.msh"),
        )
        .replace("end_time = 4.0", FITTED_END);
    assert_eq!(case.matches(".msh\"").count(), 2, "{file}");
    assert!(
        case.contains(FITTED_END) && case.contains("dt = 0.1\n"),
        "{file}"
    );
    let (out, run) = up(name, &case);
    assert!(out.status.success(), "{file}: {}", stderr(&out));
    let (points, temperature, _) = last_fields(&run, "solid", "temperature");
    let range = temperature
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &t| {
            (lo.min(t), hi.max(t))
        });
    let tops: Vec<f64> = (0..points.len())
        .filter(|&i| (points[i][1] - 0.25).abs() < 1e-9)
        .map(|i| temperature[i])
        .collect();
    assert!(tops.len() > 10);
    let csv = std::fs::read_to_string(run.join("steps.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let column = header.iter().position(|&h| h == "heat_rate").unwrap();
    let last: Vec<&str> = csv.lines().last().unwrap().split(',').collect();
    // heat_rate is the heat into the solid.
    let heat_out = -last[column].parse::<f64>().unwrap();
    FittedRocks {
        range,
        tops_mean: tops.iter().sum::<f64>() / tops.len() as f64,
        heat_out,
    }
}

/// The still-water run, shared by the tests that need it.
fn still_fitted_rocks() -> &'static FittedRocks {
    static STILL: std::sync::OnceLock<FittedRocks> = std::sync::OnceLock::new();
    STILL.get_or_init(|| fitted_rocks("tfsi_fitted_still.toml", "asperities-fitted-still"))
}

/// Benchmark 4's rocks in still water on a fluid grid fitted to their
/// faces (cases/asperities/tfsi_fitted_still.toml on its 4 mm grid, to
/// 0.6 s): with no fluid cell cut by a face and the overlap's heat stored
/// by the rock alone, the cold skin of the cut grids is gone. The rock
/// stays between the water's 323 K and the base's 473 K (the maximum
/// principle; the cut grids put it at 280-290 K), and the bottom rocks'
/// tops sit near the hand estimate's contact temperature of rock and
/// still water, 349.16 K (on the cut grids 305-325 K: more than the
/// whole drop from 373 K below it; here within a quarter of it).
#[test]
fn asperities_in_still_water_on_the_fitted_grid_have_no_cold_skin() {
    let still = still_fitted_rocks();
    let (t_min, t_max) = still.range;
    assert!(
        t_min >= 323.0 && t_max <= 473.0 + 1e-9,
        "rock temperature {t_min} .. {t_max} K, outside the data's 323 .. 473 K"
    );
    let contact = 349.16;
    assert!(
        (still.tops_mean - contact).abs() < 0.25 * (373.0 - contact),
        "bottom tops at {} K, contact temperature {contact} K",
        still.tops_mean
    );
}

/// The same rocks in benchmark 4's flow (cases/asperities/tfsi_fitted.toml,
/// with momentum SUPG; without it this grid's run stopped in step 5): the
/// water moving past the faces carries the heat away faster than still
/// water conducts it, so the rocks lose more heat and their tops are
/// colder than in still water, and still warmer than the 323 K inflow.
/// Measured (session 13): heat out 3.50e4 against 2.03e4 W/m, tops 339.0
/// against 344.7 K, rock 318.8 .. 473 K at 0.6 s.
#[test]
fn asperities_in_flowing_water_on_the_fitted_grid_lose_more_heat_than_in_still_water() {
    let flowing = fitted_rocks("tfsi_fitted.toml", "asperities-fitted-flowing");
    let still = still_fitted_rocks();
    eprintln!(
        "fitted 4 mm at 0.6 s: heat out {:.3e} (still {:.3e}) W/m, tops {:.2} (still {:.2}) K, rock {:.2} .. {:.2} K",
        flowing.heat_out, still.heat_out, flowing.tops_mean, still.tops_mean, flowing.range.0, flowing.range.1
    );
    assert!(
        flowing.heat_out > still.heat_out,
        "heat out {} W/m flowing, {} still",
        flowing.heat_out,
        still.heat_out
    );
    assert!(
        flowing.tops_mean < still.tops_mean && flowing.tops_mean > 323.0,
        "bottom tops {} K flowing, {} still",
        flowing.tops_mean,
        still.tops_mean
    );
    assert!(
        flowing.range.1 <= 473.0 + 1e-9,
        "rock up to {} K",
        flowing.range.1
    );
}
