//! Thermo-elastic coupling against closed-form answers: free expansion,
//! a fully constrained block, transient conduction (erfc), and the sign and
//! size of thermo-elastic heating under adiabatic compression.

mod common;
use common::*;
use tfsi_mesh::generate::{rectangle, Shape};
use tfsi_solid::output::cell_stress;
use tfsi_solid::{ExternalLoads, HeatCapacity, SolidSolver};

const E: f64 = 70e9;
const NU: f64 = 0.3;
const ALPHA: f64 = 2.3e-5;
const DT: f64 = 50.0; // K above the reference temperature

fn uniform_temperature(names: &[&str], t: f64) -> String {
    names
        .iter()
        .map(|n| format!("[[dirichlet]]\nboundary = \"{n}\"\ntemperature = {t}\n"))
        .collect()
}

const STEADY: &str = "[time]\nanalysis = \"steady\"\ndt = 1.0\nend_time = 1.0\n";

#[test]
fn free_expansion_3d_is_stress_free_with_alpha_dt_strain() {
    for shape in [Shape::Tetrahedron, Shape::Hexahedron] {
        let mesh = cube(3, shape);
        // Symmetry rollers on three faces leave the block free to expand.
        let body = format!(
            "{}{STEADY}{}[[dirichlet]]\nboundary = \"left\"\nx = 0.0\n[[dirichlet]]\nboundary = \"front\"\ny = 0.0\n[[dirichlet]]\nboundary = \"bottom\"\nz = 0.0\n",
            material(E, NU, ALPHA),
            uniform_temperature(&BOUNDARIES_3D, 300.0 + DT)
        );
        let mut s = solver(&body, mesh.clone());
        let state = s
            .solve_step(1.0, &ExternalLoads::default())
            .unwrap()
            .clone();
        for (p, x) in mesh.points.iter().enumerate() {
            for a in 0..3 {
                let exact = ALPHA * DT * x[a];
                assert!(
                    (state.displacement[p * 3 + a] - exact).abs() < 1e-12,
                    "{shape:?}"
                );
            }
        }
        let beta_dt = s.coefficients().beta.abs() * DT;
        for v in cell_stress(&mesh, s.coefficients(), &state) {
            assert!(v.abs() < 1e-8 * beta_dt, "residual stress {v:e} Pa");
        }
    }
}

#[test]
fn free_expansion_plane_strain() {
    // eps_zz = 0 in plane strain, so in-plane strain is (1 + nu) alpha dT and
    // sigma_zz = -E alpha dT, while the in-plane stresses vanish.
    for shape in [Shape::Triangle, Shape::Quad] {
        let mesh = square(4, shape);
        let body = format!(
            "{}{STEADY}{}[[dirichlet]]\nboundary = \"left\"\nx = 0.0\n[[dirichlet]]\nboundary = \"bottom\"\ny = 0.0\n",
            material(E, NU, ALPHA),
            uniform_temperature(&BOUNDARIES_2D, 300.0 + DT)
        );
        let mut s = solver(&body, mesh.clone());
        let state = s
            .solve_step(1.0, &ExternalLoads::default())
            .unwrap()
            .clone();
        let strain = (1.0 + NU) * ALPHA * DT;
        for (p, x) in mesh.points.iter().enumerate() {
            for a in 0..2 {
                assert!((state.displacement[p * 2 + a] - strain * x[a]).abs() < 1e-12);
            }
        }
        let scale = E * ALPHA * DT;
        for c in cell_stress(&mesh, s.coefficients(), &state).chunks_exact(6) {
            assert!(
                c[0].abs() < 1e-8 * scale && c[1].abs() < 1e-8 * scale && c[3].abs() < 1e-8 * scale
            );
            assert!(
                (c[2] + scale).abs() < 1e-8 * scale,
                "sigma_zz {} vs {}",
                c[2],
                -scale
            );
        }
    }
}

#[test]
fn fully_constrained_block_carries_beta_dt() {
    for (mesh, names) in [
        (cube(2, Shape::Hexahedron), &BOUNDARIES_3D[..]),
        (cube(2, Shape::Tetrahedron), &BOUNDARIES_3D[..]),
        (square(3, Shape::Quad), &BOUNDARIES_2D[..]),
    ] {
        let dim = mesh.dim;
        let comps = ["x", "y", "z"];
        let mut body = format!(
            "{}{STEADY}{}",
            material(E, NU, ALPHA),
            uniform_temperature(names, 300.0 + DT)
        );
        for n in names {
            body += &format!("[[dirichlet]]\nboundary = \"{n}\"\n");
            for c in comps.iter().take(dim) {
                body += &format!("{c} = 0.0\n");
            }
        }
        let mut s = solver(&body, mesh.clone());
        let state = s
            .solve_step(1.0, &ExternalLoads::default())
            .unwrap()
            .clone();
        // beta = -(3 lambda + 2 mu) alpha = -E alpha / (1 - 2 nu)
        let beta = -E * ALPHA / (1.0 - 2.0 * NU);
        assert!((s.coefficients().beta - beta).abs() < 1e-9 * beta.abs());
        for c in cell_stress(&mesh, s.coefficients(), &state).chunks_exact(6) {
            for a in 0..3 {
                assert!((c[a] - beta * DT).abs() < 1e-9 * (beta * DT).abs());
            }
            for a in 3..6 {
                assert!(c[a].abs() < 1e-9 * (beta * DT).abs());
            }
        }
    }
}

/// Semi-infinite conduction: T(x, t) = T1 + (T0 - T1) erf(x / (2 sqrt(kappa t))).
fn erfc_error(nx: usize, steps: usize, heat_capacity: HeatCapacity) -> f64 {
    let (length, t_end) = (1.0, 0.01);
    let mesh = rectangle([0.0, 0.0], [length, 0.02], nx, 1, Shape::Quad).unwrap();
    // kappa = k / (rho c) = 1 m^2/s; no expansion, mechanics held fixed.
    let body = format!(
        "[material]\ndensity = 1.0\nyoungs_modulus = 1e6\npoisson_ratio = 0.25\nthermal_conductivity = 1.0\nspecific_heat = 1.0\nreference_temperature = 300.0\n\
         [time]\nanalysis = \"transient\"\ndt = {}\nend_time = {t_end}\n\
         [initial]\ntemperature = 300.0\n\
         [[dirichlet]]\nboundary = \"left\"\ntemperature = 400.0\nx = 0.0\ny = 0.0\n",
        t_end / steps as f64
    );
    let mut cfg = config(&body);
    cfg.heat_capacity = heat_capacity;
    let mut s = SolidSolver::new(cfg, mesh.clone()).unwrap();
    for _ in 0..steps {
        s.solve_step(t_end / steps as f64, &ExternalLoads::default())
            .unwrap();
        s.commit().unwrap();
    }
    let state = s.state();
    let mut worst: f64 = 0.0;
    for (p, x) in mesh.points.iter().enumerate() {
        let exact = 400.0 + (300.0 - 400.0) * libm::erf(x[0] / (2.0 * t_end.sqrt()));
        worst = worst.max((state.temperature[p] - exact).abs());
    }
    worst / 100.0
}

#[test]
fn transient_conduction_matches_erfc_and_converges() {
    // Both heat capacity forms: lumping changes the time-derivative term by
    // O(h^2), so the lumped form must converge to the same erfc profile.
    for heat_capacity in [HeatCapacity::Consistent, HeatCapacity::Lumped] {
        let coarse = erfc_error(100, 50, heat_capacity);
        let fine = erfc_error(200, 200, heat_capacity);
        eprintln!("erfc ({heat_capacity:?}): max error / dT = {coarse:.3e} (h = 1/100, 50 steps), {fine:.3e} (h = 1/200, 200 steps)");
        assert!(fine < 5e-3, "{heat_capacity:?}: fine error {fine:e}");
        // Implicit Euler is first order in time: quartering dt (and halving h)
        // should cut the error by well over half.
        assert!(
            fine < 0.5 * coarse,
            "{heat_capacity:?}: no convergence: {coarse:e} -> {fine:e}"
        );
    }
}

#[test]
fn adiabatic_compression_heats_by_t0_beta_dtr_over_rho_c() {
    // Uniform compression of an insulated block: rho c dT = T0 beta d(tr eps),
    // beta < 0 and d(tr eps) < 0, so the block warms.
    let strain = -1e-3;
    for (mesh, dim) in [(square(3, Shape::Quad), 2), (cube(2, Shape::Hexahedron), 3)] {
        let top = if dim == 2 { "y" } else { "z" };
        let mut body = format!(
            "{}[time]\nanalysis = \"quasi_static\"\ndt = 1.0\nend_time = 1.0\n\
             [[dirichlet]]\nboundary = \"bottom\"\n{top} = 0.0\n\
             [[dirichlet]]\nboundary = \"top\"\n{top} = {strain}\n\
             [[dirichlet]]\nboundary = \"left\"\nx = 0.0\n[[dirichlet]]\nboundary = \"right\"\nx = 0.0\n",
            material(E, NU, ALPHA)
        );
        if dim == 3 {
            body += "[[dirichlet]]\nboundary = \"front\"\ny = 0.0\n[[dirichlet]]\nboundary = \"back\"\ny = 0.0\n";
        }
        let mut s = solver(&body, mesh.clone());
        let state = s
            .solve_step(1.0, &ExternalLoads::default())
            .unwrap()
            .clone();
        let k = *s.coefficients();
        let rise = k.reference_temperature * k.beta * strain / k.heat_capacity;
        assert!(rise > 0.0);
        // The rise is a difference against 300 K: round-off of ~1e-12 T in the
        // solve shows at ~1e-9 of the rise, so 1e-8 is "exact" here.
        for &t in &state.temperature {
            assert!(
                (t - 300.0 - rise).abs() < 1e-8 * rise,
                "{}D: rise {} vs {rise}",
                dim,
                t - 300.0
            );
        }
    }
}

/// Benchmark 4's rocks alone with the hand estimate's boundary data
/// (cases/asperities/rock_alone.toml): bases clamped at the 473 K walls,
/// wetted faces at the 349.16 K contact temperature, rock at 373 K. At
/// mid-width of the two bottom rocks, the cells on the top face and on the
/// base must carry the 1D layers' erfc temperature at their centres' depth
/// and the layer stress -E alpha (T - T_ref) / (1 - nu) of it; the top faces
/// must rise by the heated base layer's expansion less the cooled top
/// skin's contraction, (1 + nu) / (1 - nu) alpha (100 K - 23.84 K)
/// 2 sqrt(kappa t / pi), less at most the core's compression under the
/// slanted faces' tensile skins (estimated below), which the 1D layers omit.
#[test]
fn benchmark_4_rocks_alone_match_the_hand_estimates_layers() {
    let case = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../cases/asperities/rock_alone.toml");
    let config = tfsi_solid::SolidConfig::from_file(&case).unwrap();
    let mesh = config.mesh.load(case.parent().unwrap()).unwrap();
    let m = &config.material;
    let (e, nu, alpha) = (m.youngs_modulus, m.poisson_ratio, m.thermal_expansion);
    let kappa = m.thermal_conductivity / (m.density * m.specific_heat);
    // The rock starts stress-free; the hand's surface temperature of rock
    // on still water (Table 3: k 0.6, rho 1000, c 4200) from the
    // effusivities sqrt(k rho c), not the case's rounded Dirichlet value.
    let (t_rock, t_base, t_water) = (m.reference_temperature, 473.0, 323.0);
    let (e_rock, e_water) = (
        (m.thermal_conductivity * m.density * m.specific_heat).sqrt(),
        (0.6f64 * 1000.0 * 4200.0).sqrt(),
    );
    let t_contact = (e_rock * t_rock + e_water * t_water) / (e_rock + e_water);
    let (y_tops, centres) = (0.25, [1.5, 3.5]);
    let layer_stress = |temp: f64| -e * alpha * (temp - t_rock) / (1.0 - nu);
    let erfc_temperature = |surface: f64, depth: f64, t: f64| {
        t_rock + (surface - t_rock) * libm::erfc(depth / (2.0 * (kappa * t).sqrt()))
    };

    // Per cell: centre (the mean of a bilinear cell's corners) and the
    // nodes; then the two cells nearest each bottom rock's mid-width on a face.
    let cells: Vec<([f64; 2], Vec<usize>)> = mesh
        .iter_cells()
        .map(|(_, _, nodes, _)| {
            let c = tfsi_mesh::mesh::centroid(&mesh.points, &nodes[..4]);
            ([c[0], c[1]], nodes[..4].to_vec())
        })
        .collect();
    let mid_width = |y_face: f64| -> Vec<usize> {
        let mut picked = Vec::new();
        for xc in centres {
            let mut near: Vec<usize> = (0..cells.len())
                .filter(|&c| {
                    let (centre, nodes) = &cells[c];
                    centre[1] < y_tops
                        && (centre[0] - xc).abs() < 0.3
                        && nodes
                            .iter()
                            .any(|&p| (mesh.points[p][1] - y_face).abs() < 1e-9)
                })
                .collect();
            near.sort_by(|&a, &b| {
                (cells[a].0[0] - xc)
                    .abs()
                    .total_cmp(&(cells[b].0[0] - xc).abs())
            });
            picked.extend_from_slice(&near[..2]);
        }
        picked
    };
    let (top_cells, base_cells) = (mid_width(y_tops), mid_width(0.0));
    let top_nodes: Vec<Vec<usize>> = centres
        .iter()
        .map(|&xc| {
            let mut n: Vec<usize> = (0..mesh.n_points())
                .filter(|&p| {
                    (mesh.points[p][1] - y_tops).abs() < 1e-9
                        && (mesh.points[p][0] - xc).abs() < 0.3
                })
                .collect();
            n.sort_by(|&a, &b| mesh.points[a][0].total_cmp(&mesh.points[b][0]));
            n
        })
        .collect();

    let dt = config.time.dt;
    let mut solver = SolidSolver::new(config, mesh.clone()).unwrap();
    for step in 1..=40 {
        solver.solve_step(dt, &ExternalLoads::default()).unwrap();
        solver.commit().unwrap();
        if step % 10 != 0 {
            continue;
        }
        let t = step as f64 * dt;
        let state = solver.state();
        let temp = &state.temperature;
        let (lo, hi) = temp
            .iter()
            .fold((f64::MAX, f64::MIN), |(l, h), &v| (l.min(v), h.max(v)));
        assert!(
            lo > t_contact - 1e-9 && hi < t_base + 1e-9,
            "t = {t}: rock {lo}..{hi} K outside the boundary data's range"
        );
        let stress = cell_stress(&mesh, solver.coefficients(), state);
        for (layer, surface, picked, y_face) in [
            ("top skin", t_contact, &top_cells, y_tops),
            ("base layer", t_base, &base_cells, 0.0),
        ] {
            for &c in picked.iter() {
                let (centre, nodes) = &cells[c];
                let depth = (centre[1] - y_face).abs();
                let fe_temp = nodes.iter().map(|&p| temp[p]).sum::<f64>() / 4.0;
                let hand_temp = erfc_temperature(surface, depth, t);
                let sigma_xx = stress[6 * c];
                if c == picked[0] {
                    eprintln!(
                        "t = {t} s, {layer}, depth {:.2} mm: T {fe_temp:.2} K (hand {hand_temp:.2}), sigma_xx {:.4} MPa (hand {:.4})",
                        depth * 1e3,
                        sigma_xx / 1e6,
                        layer_stress(hand_temp) / 1e6
                    );
                }
                // The surface temperature step's 1 %, and 3 % of the surface
                // stress: the layer's finite width and the rock's corners are
                // 2D effects the 1D layers leave out.
                assert!(
                    (fe_temp - hand_temp).abs() < 0.01 * (surface - t_rock).abs(),
                    "t = {t}, {layer}: T {fe_temp} against {hand_temp}"
                );
                let scale = layer_stress(surface).abs();
                assert!(
                    (sigma_xx - layer_stress(hand_temp)).abs() < 0.03 * scale,
                    "t = {t}, {layer}: sigma_xx {sigma_xx} against {}",
                    layer_stress(hand_temp)
                );
            }
        }
        // The top faces' lift at mid-width, both rocks' mean.
        let lift = top_nodes
            .iter()
            .zip(centres)
            .map(|(nodes, xc)| {
                let k = nodes.partition_point(|&p| mesh.points[p][0] < xc);
                let (a, b) = (nodes[k - 1], nodes[k]);
                let w = (xc - mesh.points[a][0]) / (mesh.points[b][0] - mesh.points[a][0]);
                (1.0 - w) * state.displacement[2 * a + 1] + w * state.displacement[2 * b + 1]
            })
            .sum::<f64>()
            / 2.0;
        let heated_depth = 2.0 * (kappa * t / std::f64::consts::PI).sqrt();
        let layers = (1.0 + nu) / (1.0 - nu)
            * alpha
            * ((t_base - t_rock) - (t_rock - t_contact))
            * heated_depth;
        // The slanted faces' tensile skins (force sigma_s * heated_depth per
        // face, vertical share 0.25 / 0.32) compress the core, of mean width
        // 0.4 m and height 0.25 m, in plane strain.
        let skin_force = layer_stress(t_contact) * heated_depth * 0.25 / 0.2f64.hypot(0.25);
        let core = 2.0 * skin_force / 0.4 * (1.0 - nu * nu) / e * 0.25;
        eprintln!("t = {t} s: lift at mid-width {:.3} um; hand 1D layers {:.3} um, less the core {:.3} um", lift * 1e6, layers * 1e6, (layers - core) * 1e6);
        assert!(
            lift < layers && lift > layers - core,
            "t = {t}: lift {lift} outside [{}, {layers}]",
            layers - core
        );
    }
}
