//! Acceleration of the coupling iterations on a case that needs several:
//! the transient two-block case (three Euler steps of 0.5 s). Plain
//! Gauss-Seidel (constant relaxation 1) does not converge there (the
//! temperature iterates alternate); constant relaxation 0.5 does, and Aitken
//! and IQN-ILS must reach the same answer in fewer iterations.

mod common;
use common::*;

struct Outcome {
    iterations: Vec<usize>,
    converged: bool,
    fluid_t: Vec<f64>,
    solid_t: Vec<f64>,
}

fn run(name: &str, acceleration: &str) -> Outcome {
    let text = transient_two_blocks(3).replace(
        "max_iterations = 30",
        &format!("max_iterations = 100\nacceleration = {acceleration}"),
    );
    let (out, run) = up(name, &text);
    assert!(out.status.success(), "{acceleration}: {}", stderr(&out));
    let csv = std::fs::read_to_string(run.join("steps.csv")).unwrap();
    let rows: Vec<Vec<String>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    assert_eq!(rows.len(), 3, "{acceleration}: steps");
    let (_, fluid_t, _) = last_fields(&run, "fluid", "temperature");
    let (_, solid_t, _) = last_fields(&run, "solid", "temperature");
    Outcome {
        iterations: rows.iter().map(|r| r[2].parse().unwrap()).collect(),
        converged: rows.iter().all(|r| r[3] == "true"),
        fluid_t,
        solid_t,
    }
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn aitken_and_iqn_ils_reach_the_constant_relaxation_answer_in_fewer_iterations() {
    let constant = run(
        "acc-constant",
        "{ method = \"constant\", relaxation = 0.5 }",
    );
    let aitken = run("acc-aitken", "{ method = \"aitken\" }");
    let iqn = run("acc-iqn", "{ method = \"iqn-ils\" }");
    let total = |o: &Outcome| o.iterations.iter().sum::<usize>();
    eprintln!(
        "iterations per step (total): constant 0.5 {:?} ({}), aitken {:?} ({}), iqn-ils {:?} ({})",
        constant.iterations,
        total(&constant),
        aitken.iterations,
        total(&aitken),
        iqn.iterations,
        total(&iqn)
    );
    for (name, o) in [
        ("constant", &constant),
        ("aitken", &aitken),
        ("iqn-ils", &iqn),
    ] {
        assert!(o.converged, "{name} did not converge: {:?}", o.iterations);
    }
    // "Several iterations": the case is a real test of acceleration.
    assert!(constant.iterations.iter().all(|&n| n >= 8));
    for (name, o) in [("aitken", &aitken), ("iqn-ils", &iqn)] {
        assert!(
            total(o) < total(&constant),
            "{name} is not faster than constant relaxation"
        );
        for (s, (a, c)) in o.iterations.iter().zip(&constant.iterations).enumerate() {
            assert!(a <= c, "{name} step {}: {a} iterations vs {c}", s + 1);
        }
        // The same fixed point: the coupling tolerance (1e-8 relative, about
        // 3e-6 K on 310 K) bounds how far apart the answers may be, up to a
        // contraction factor of a few.
        let (df, ds) = (
            max_diff(&o.fluid_t, &constant.fluid_t),
            max_diff(&o.solid_t, &constant.solid_t),
        );
        eprintln!("{name}: final temperature vs constant: fluid {df:.3e} K, solid {ds:.3e} K");
        assert!(df < 2e-5 && ds < 2e-5, "{name}: {df:e} {ds:e}");
    }
}
