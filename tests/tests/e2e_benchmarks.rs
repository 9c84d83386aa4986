//! `coordinator up` on the paper's verification cases 3.1 and 3.2 with the
//! built-in fluid, against their analytic solutions.

mod common;
use common::*;

/// Series conduction through the two blocks (k_f = 0.6, k_s = 45 W/(m K)).
fn two_blocks_errors(refine: usize) -> (f64, f64, usize, f64) {
    let text = case("two_blocks")
        .replace(
            "cells = [40, 20]",
            &format!("cells = [{}, {}]", 40 * refine, 20 * refine),
        )
        .replace(
            "cells = [20, 20]",
            &format!("cells = [{}, {}]", 20 * refine, 20 * refine),
        );
    let (out, run) = up(&format!("two-blocks-{refine}"), &text);
    assert!(out.status.success(), "{}", stderr(&out));
    let flux = 10.0 / (0.1 / 0.6 + 0.1 / 45.0);
    let (pf, tf, _) = last_fields(&run, "fluid", "temperature");
    let fluid_err = pf
        .iter()
        .zip(&tf)
        .filter(|(p, _)| p[0] <= 0.1 + 1e-12)
        .map(|(p, t)| (t - (300.0 + flux / 0.6 * p[0])).abs())
        .fold(0.0, f64::max);
    let (ps, ts, _) = last_fields(&run, "solid", "temperature");
    let solid_err = ps
        .iter()
        .zip(&ts)
        .map(|(p, t)| (t - (310.0 - flux / 45.0 * (0.2 - p[0]))).abs())
        .fold(0.0, f64::max);
    let iterations = steps_column(&run, "iterations")[0] as usize;
    let heat = steps_column(&run, "heat_rate")[0];
    (fluid_err, solid_err, iterations, heat)
}

#[test]
fn two_blocks_reproduces_the_series_conduction_lines() {
    let (f1, s1, it1, heat) = two_blocks_errors(1);
    let (f2, s2, it2, _) = two_blocks_errors(2);
    eprintln!(
        "two blocks: Linf fluid {f1:.3e} / {f2:.3e} K, solid {s1:.3e} / {s2:.3e} K (h, h/2); {it1} / {it2} iterations; heat into the solid {heat:.4} W/m"
    );
    // The heat entering the solid leaves the fluid through the overlap:
    // minus the series flux, less the part the fluid itself conducts in the
    // overlap (k_f slope_s H), to 1%.
    let flux = 10.0 / (0.1 / 0.6 + 0.1 / 45.0);
    let expected = -(flux * 0.1 - 0.6 * flux / 45.0 * 0.1);
    assert!(
        (heat - expected).abs() < 1e-2 * expected.abs(),
        "{heat} vs {expected}"
    );
    // Penalty heat is spread over the first solid cell, an O(h) error: it
    // must be small and halve with h.
    assert!(f1 < 2e-3 && s1 < 2e-3, "{f1:e} {s1:e}");
    assert!(f2 < 0.6 * f1 && s2 < 0.6 * s1, "no first-order convergence");
}

#[test]
fn couette_matches_the_linear_velocity_and_heated_temperature_profile() {
    let (out, run) = up("couette", &case("couette"));
    assert!(out.status.success(), "{}", stderr(&out));
    let (h, d, u_plate, mu, kf, ks) = (0.05, 0.05, 0.05, 1.0, 0.1, 237.0);
    let bump = mu * u_plate * u_plate / (2.0 * kf);
    // The plate conducts: its bottom sits below 283 K by the heat it passes.
    let ti = (kf * (273.0 + bump) + ks * h / d * 283.0) / (kf + ks * h / d);
    let (p, u, comps) = last_fields(&run, "fluid", "velocity");
    let (_, t, _) = last_fields(&run, "fluid", "temperature");
    let (mut eu, mut et) = (0.0f64, 0.0f64);
    let mut mid = None;
    for (i, x) in p.iter().enumerate().filter(|(_, x)| x[1] <= h + 1e-12) {
        let eta = x[1] / h;
        eu = eu.max((u[i * comps] - u_plate * eta).abs());
        let exact = 273.0 + (ti - 273.0) * eta + bump * eta * (1.0 - eta);
        et = et.max((t[i] - exact).abs());
        if (x[1] - h / 2.0).abs() < 1e-12 {
            mid = Some((u[i * comps], t[i], exact));
        }
    }
    let (um, tm, te) = mid.expect("a node at mid-channel");
    eprintln!(
        "couette: u Linf {eu:.3e} m/s, T Linf {et:.3e} K (heating bump {:.3e} K); mid-channel u {um:.6} (exact {}), T {tm:.6} (exact {te:.6})",
        bump / 4.0,
        u_plate / 2.0
    );
    assert!(eu < 1e-5, "velocity error {eu:e}");
    assert!(
        et < 0.1 * bump / 4.0,
        "temperature error {et:e} vs bump {}",
        bump / 4.0
    );
    // Shear on the plate: mu U / h over its length 0.1 m, against the motion.
    let force_x = steps_column(&run, "force_x")[0];
    assert!(
        (force_x + mu * u_plate / h * 0.1).abs() < 1e-3 * 0.1,
        "force {force_x}"
    );
}
