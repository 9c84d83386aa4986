//! Energy on cases/expanding_block: a rock expanding in still water with no
//! heat source anywhere (every boundary and the initial state at 350 K, the
//! rock stress-free at 300 K). The only temperature change the physics
//! allows is the rock's thermo-elastic cooling, T0 beta tr(eps)/(rho c),
//! at most 14.2 mK for free plane-strain expansion; the water may cool
//! where it gives the rock heat, never warm.

mod common;
use common::*;

/// The case with the interface heat exchange, the given acceleration and a
/// tight tolerance, so that the methods' answers can be compared.
fn expanding(acceleration: &str) -> String {
    let text = case("expanding_block");
    assert!(text.contains("[solid]\n") && text.contains("[fluid.material]"));
    text.replace(
        "[solid]\n",
        &format!(
            "[coupling]\ntolerance = 1e-10\nmax_iterations = 200\nacceleration = {acceleration}\n\n[solid]\n"
        ),
    )
    .replace(
        "[fluid.material]",
        "[fluid.overlap]\nheat_exchange = \"interface\"\n\n[fluid.material]",
    )
}

#[test]
fn an_expanding_block_in_still_water_only_cools_by_its_thermo_elastic_heat() {
    // Free plane-strain expansion of the rock from 300 to 350 K:
    // tr(eps) = 2 (1 + nu) alpha dT, beta = -(3 lambda + 2 mu) alpha.
    let (e, nu, alpha, rho_c) = (1e9, 0.4, 8e-6, 1200.0 * 790.0);
    let (lambda, mu) = (
        e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)),
        e / (2.0 * (1.0 + nu)),
    );
    let beta = -(3.0 * lambda + 2.0 * mu) * alpha;
    let free_cooling = -300.0 * beta * 2.0 * (1.0 + nu) * alpha * 50.0 / rho_c;
    let mut runs = Vec::new();
    for (name, acceleration) in [
        ("iqn", "{ method = \"iqn-ils\" }"),
        ("aitken", "{ method = \"aitken\" }"),
    ] {
        let (out, run) = up(
            &format!("energy-expanding-{name}"),
            &expanding(acceleration),
        );
        assert!(out.status.success(), "{name}: {}", stderr(&out));
        let (_, rock, _) = last_fields(&run, "solid", "temperature");
        let water_max = steps_column(&run, "fluid_temperature_max");
        let rock_min = steps_column(&run, "solid_temperature_min");
        let imbalance = steps_column(&run, "heat_imbalance_rel");
        eprintln!(
            "{name}: rock min {rock_min:?} K (free expansion cools by {free_cooling:.4e} K), \
             water max {water_max:?} K, heat imbalance {imbalance:?}"
        );
        // The water does not warm (beyond the bounds' own tolerance, 1 mK).
        for w in &water_max {
            assert!(*w < 350.0 + 1e-3, "water at {w} K");
        }
        // The rock cools, by no more than free expansion would.
        for r in &rock_min {
            assert!(
                *r < 350.0 && 350.0 - r < 1.05 * free_cooling,
                "rock at {r} K"
            );
        }
        // The first step's heat balance closes (the rock's heat is its
        // thermo-elastic source, the water's what it gives the rock).
        assert!(imbalance[0] < 1e-3, "imbalance {}", imbalance[0]);
        runs.push(rock);
    }
    // Quasi-Newton and Aitken stop at the same answer.
    let diff = runs[0]
        .iter()
        .zip(&runs[1])
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(diff < 1e-6 * 350.0, "IQN-ILS and Aitken differ by {diff} K");
}
