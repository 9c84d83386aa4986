//! How the penalty heat reaches the solid nodes (`[coupling] heat_distribution`).
//!
//! The fluid's penalty draws `H_i = weight_i q_i` (W, or W/m in 2D) at fluid
//! dof i, with `q_i = ρ c (T_i − T̃_i)/ε` driven by the hat average `T̃_i` of
//! the solid. The consistent load `Q = Bᵀ q` hands node j the share
//! `B_ij / weight_i` of it whatever node j's own temperature is: a rock node
//! already colder than the water under a cooling hat is cooled further. At
//! the coupled fixed point the solid then sees `(ρc/ε) Bᵀ χ (T_f − M⁻¹ B T_s)`,
//! whose positive off-diagonal entries break the solid's discrete maximum
//! principle (benchmark 4's cold skin, docs/benchmarks/asperities.md).
//!
//! `limited` hands each `H_i` only to the solid nodes of its hat that the
//! exchange drives towards the fluid's temperature: when the fluid cools the
//! solid (`q_i < 0`) in proportion to `B_ij max(T_s,j − T_f,i, 0)`, when it
//! heats (`q_i > 0`) to `B_ij max(T_f,i − T_s,j, 0)`, and back to `B_ij` when
//! every such weight is zero. Per fluid dof the total is the consistent one
//! (`Σ_j Q_j = Σ_j (Bᵀ q)_j` to round-off).
//!
//! Which temperatures weigh: with every iterate's own (`limited-iterate`) a
//! node colder (warmer) than every fluid temperature of the hats it lies in
//! is never cooled (heated), so with a lumped heat capacity the coupled fixed
//! point keeps the solid within its old state's and the fluid's bounds. But
//! where no clipping happens that load is the node-local penalty
//! `(ρc/ε) B_ij (T_f,i − T_s,j)`, whose self-term the fluid does not cancel
//! (in `Bᵀ q` it does, the fluid following T̃): the sweep's gain is
//! ~ (ρc/ε) dt / (ρc)_s ~ 400 and the fixed point did not converge on
//! benchmark 4. `limited` takes the shares, and whether a dof cools or
//! heats, from the step's first sweep (the solid at t_n and the fluid's
//! first answer): linear in q within a step (choosing by each sweep's sign
//! of q diverged in step 2 there: an iterate hundreds of kelvin off flips
//! the signs), the bound no longer guaranteed within one step, but a node
//! that is on the fluid's side at the step's start gets nothing in it.
//!
//! Measured on benchmark 4, coarse (docs/benchmarks/asperities.md, Session
//! 7): neither helps. `limited-iterate` leaves every step at a cap of 40
//! (1-4 % temperature residual); with 400 its fixed points keep the rock
//! above the water (326 K minimum to 0.8 s, consistent 266 K) but take
//! 100-250 sweeps, double the heat out of the rock, and a rock cell
//! inverts in step 9. `limited` converges in 46-77
//! iterations (consistent: 29-36) but its rock minimum at 1 s is 150.5 K
//! against 251.6 K: within a step the shares lag, so a node warm at t_n
//! takes its hats' whole sink, and dofs whose q turns against the first
//! sweep's direction push nodes away from the fluid. Two repairs were
//! worse (4852c15: the consistent share where q turned, a kink at q = 0,
//! unconverged at 150 iterations; 9b683ca: the previous step's accepted
//! sweep as the reference, -8888 K at 1 s). The options stay for those
//! measurements; `consistent` is the default.

use serde::Deserialize;

use super::{check_len, TransferError};
use tfsi_mesh::sparse::{csr_mul_transpose, Csr};

/// How the fluid's penalty heat is distributed over the solid nodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HeatDistribution {
    /// `Q = Bᵀ q`, like the forces (linear, no maximum principle).
    #[default]
    Consistent,
    /// Per fluid dof the same total, given only to the nodes of its hat that
    /// were warmer (when cooled) or colder (when heated) than the fluid at
    /// the step's first sweep (solid at t_n, the fluid's first answer), the
    /// direction (cooling or heating) also that sweep's: the shares are
    /// fixed within a step, so the load is linear in q. Experimental: worse
    /// than `consistent` on benchmark 4 (module docs).
    Limited,
    /// The same with the shares of every iterate's own temperatures: the
    /// coupled fixed point keeps the maximum principle, but the load is
    /// nonlinear and as stiff as a node-local penalty (ρc/ε) B_ij (T_f − T_s,j):
    /// on benchmark 4 coarse no step converged in 40 iterations, 100-250
    /// with a cap of 400. Experimental, kept for those measurements.
    LimitedIterate,
}

/// The per-step state of a [`HeatDistribution`]: the reference temperatures
/// the `limited` shares are taken from.
#[derive(Debug, Clone)]
pub struct HeatLoad {
    distribution: HeatDistribution,
    /// (heat density and temperature per fluid dof, temperature per solid
    /// node) of the step's first sweep.
    reference: Option<(Vec<f64>, Vec<f64>, Vec<f64>)>,
}

impl HeatLoad {
    pub fn new(distribution: HeatDistribution) -> HeatLoad {
        HeatLoad {
            distribution,
            reference: None,
        }
    }

    /// Forget the last step's reference temperatures.
    pub fn start_step(&mut self) {
        self.reference = None;
    }

    /// The heat on the solid nodes for this sweep through the coupling
    /// matrix `b` ([`Transfer::matrix`](super::Transfer::matrix)):
    /// `heat_density` and `fluid_temperature` per fluid dof as the fluid
    /// returned them, `solid_temperature` the iterate it was driven with.
    /// The first call after [`start_step`](Self::start_step) fixes the
    /// `limited` reference.
    pub fn load(
        &mut self,
        b: &Csr,
        heat_density: &[f64],
        fluid_temperature: &[f64],
        solid_temperature: &[f64],
    ) -> Result<Vec<f64>, TransferError> {
        match self.distribution {
            HeatDistribution::Consistent => return consistent_heat_load(b, heat_density),
            HeatDistribution::LimitedIterate => {
                return limited_heat_load(b, heat_density, fluid_temperature, solid_temperature)
            }
            HeatDistribution::Limited => {}
        }
        let (q0, t_f, t_s) = self.reference.get_or_insert_with(|| {
            (
                heat_density.to_vec(),
                fluid_temperature.to_vec(),
                solid_temperature.to_vec(),
            )
        });
        limited_heat_load_directed(b, heat_density, q0, t_f, t_s)
    }
}

/// `Bᵀ q`: the consistent heat on the solid nodes, as
/// [`Transfer::backward`](super::Transfer::backward) gives it.
pub fn consistent_heat_load(b: &Csr, heat_density: &[f64]) -> Result<Vec<f64>, TransferError> {
    check_len(
        "penalty heat density",
        heat_density.len(),
        b.nrows(),
        "fluid dof",
        1,
    )?;
    let mut out = vec![0.0; b.ncols()];
    csr_mul_transpose(b, heat_density, &mut out);
    Ok(out)
}

/// Heat on the solid nodes from penalty heat densities `q` (W/m³ per fluid
/// dof), with the limited distribution of the module docs. `fluid_temperature`
/// per fluid dof, `solid_temperature` per solid node (the iterate the fluid
/// was driven with).
pub fn limited_heat_load(
    b: &Csr,
    heat_density: &[f64],
    fluid_temperature: &[f64],
    solid_temperature: &[f64],
) -> Result<Vec<f64>, TransferError> {
    limited_heat_load_directed(
        b,
        heat_density,
        heat_density,
        fluid_temperature,
        solid_temperature,
    )
}

/// [`limited_heat_load`] with the cooling or heating shares chosen by the
/// sign of `direction` per fluid dof instead of the sign of `q` (0: the
/// consistent share): with fixed temperatures and direction the load is
/// linear in `q`.
pub fn limited_heat_load_directed(
    b: &Csr,
    heat_density: &[f64],
    direction: &[f64],
    fluid_temperature: &[f64],
    solid_temperature: &[f64],
) -> Result<Vec<f64>, TransferError> {
    let r = b.as_ref();
    let (nf, ns) = (r.nrows(), r.ncols());
    check_len(
        "penalty heat density",
        heat_density.len(),
        nf,
        "fluid dof",
        1,
    )?;
    check_len("heat direction", direction.len(), nf, "fluid dof", 1)?;
    check_len(
        "fluid temperature",
        fluid_temperature.len(),
        nf,
        "fluid dof",
        1,
    )?;
    check_len(
        "solid temperature",
        solid_temperature.len(),
        ns,
        "solid node",
        1,
    )?;
    let (ptr, idx, val) = (r.symbolic().row_ptr(), r.symbolic().col_idx(), r.val());
    let mut out = vec![0.0; ns];
    for i in 0..nf {
        let q = heat_density[i];
        if q == 0.0 {
            continue;
        }
        let row = ptr[i]..ptr[i + 1];
        // The hat's total, as the consistent Bᵀ q gives it (negative entries
        // of higher-order bases included, so the totals agree).
        let total: f64 = val[row.clone()].iter().sum::<f64>() * q;
        let t_f = fluid_temperature[i];
        let cooling = direction[i] < 0.0;
        let drive = |k: usize| {
            if direction[i] == 0.0 {
                return 0.0;
            }
            let gap = if cooling {
                solid_temperature[idx[k]] - t_f
            } else {
                t_f - solid_temperature[idx[k]]
            };
            val[k].max(0.0) * gap.max(0.0)
        };
        let sum: f64 = row.clone().map(drive).sum();
        if sum > 0.0 && sum.is_finite() {
            for k in row {
                out[idx[k]] += total * (drive(k) / sum);
            }
        } else {
            // No node of the hat lies on the far side of the fluid's
            // temperature (or the temperatures are not finite): the
            // consistent share.
            for k in row {
                out[idx[k]] += val[k] * q;
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tfsi_mesh::sparse::{csr_mul, Triplets};

    fn csr(nrows: usize, ncols: usize, entries: &[(usize, usize, f64)]) -> Csr {
        let mut t = Triplets::new(nrows, ncols);
        for &(r, c, v) in entries {
            t.push(r, c, v);
        }
        t.into_csr()
    }

    fn consistent(b: &Csr, q: &[f64]) -> Vec<f64> {
        consistent_heat_load(b, q).unwrap()
    }

    #[test]
    fn two_nodes_by_hand() {
        // One fluid dof, weight 1, covering two solid nodes.
        let b = csr(1, 2, &[(0, 0, 0.25), (0, 1, 0.75)]);
        // Cooling: 4 W leave, node gaps above 300 K are 10 and 30 K, so the
        // shares are 0.25*10 : 0.75*30 = 2.5 : 22.5.
        let q = limited_heat_load(&b, &[-4.0], &[300.0], &[310.0, 330.0]).unwrap();
        assert!(
            (q[0] + 0.4).abs() < 1e-14 && (q[1] + 3.6).abs() < 1e-14,
            "{q:?}"
        );
        // The consistent load would be -1, -3.
        assert_eq!(consistent(&b, &[-4.0]), vec![-1.0, -3.0]);
        // Heating at 320 K: only node 0 (310 K) is colder than the fluid.
        let q = limited_heat_load(&b, &[4.0], &[320.0], &[310.0, 330.0]).unwrap();
        assert_eq!(q, vec![4.0, 0.0]);
        // Cooling although no node is warmer than the fluid: consistent share.
        let q = limited_heat_load(&b, &[-4.0], &[340.0], &[310.0, 330.0]).unwrap();
        assert_eq!(q, vec![-1.0, -3.0]);
        // Directed: the cooling shares whatever the sign of q (linear in q);
        // no direction: the consistent share.
        let d = limited_heat_load_directed(&b, &[4.0], &[-1.0], &[300.0], &[310.0, 330.0]);
        let d = d.unwrap();
        assert!(
            (d[0] - 0.4).abs() < 1e-14 && (d[1] - 3.6).abs() < 1e-14,
            "{d:?}"
        );
        let d = limited_heat_load_directed(&b, &[4.0], &[0.0], &[300.0], &[310.0, 330.0]);
        assert_eq!(d.unwrap(), vec![1.0, 3.0]);
    }

    #[test]
    fn conserves_each_fluid_dofs_heat() {
        // Three fluid dofs sharing four solid nodes, one negative entry (a
        // higher-order basis), mixed signs of q.
        let b = csr(
            3,
            4,
            &[
                (0, 0, 0.3),
                (0, 1, 0.2),
                (1, 1, 0.1),
                (1, 2, 0.4),
                (1, 3, -0.05),
                (2, 2, 0.15),
                (2, 3, 0.35),
            ],
        );
        let q = [-7.0e5, 3.0e4, -2.5e5];
        let t_f = [330.0, 360.0, 340.0];
        let t_s = [325.0, 371.0, 352.0, 336.0];
        let limited = limited_heat_load(&b, &q, &t_f, &t_s).unwrap();
        let total: f64 = limited.iter().sum();
        let expected: f64 = consistent(&b, &q).iter().sum();
        // Independently: Σ_i q_i Σ_j B_ij.
        let by_rows = q[0] * 0.5 + q[1] * 0.45 + q[2] * 0.5;
        assert!((expected - by_rows).abs() < 1e-9);
        assert!(
            (total - by_rows).abs() < 1e-12 * by_rows.abs(),
            "{total} vs {by_rows}"
        );
        // Node 0 (325 K) is colder than fluid dof 0 (330 K), the only hat it
        // lies in: it is not cooled, where the consistent load cools it.
        assert_eq!(limited[0], 0.0);
        assert!(consistent(&b, &q)[0] < 0.0);
    }

    #[test]
    fn rejects_wrong_lengths() {
        let b = csr(1, 2, &[(0, 0, 0.5), (0, 1, 0.5)]);
        let e = limited_heat_load(&b, &[1.0], &[300.0], &[300.0]).unwrap_err();
        assert!(e.to_string().contains("solid temperature"), "{e}");
        let e = limited_heat_load(&b, &[1.0, 2.0], &[300.0], &[300.0, 1.0]).unwrap_err();
        assert!(e.to_string().contains("penalty heat density"), "{e}");
    }

    /// A 1-D toy of a rock face under a cooling fluid dof, solved to its
    /// coupled fixed point. Rock on [0, 4 h_s] (5 nodes, lumped heat
    /// capacity, conduction), fluid hat w = 1 - x/h on [0, h], h = 2 h_s
    /// (half of it in the rock), one fluid dof relaxed towards the hat
    /// average T̃ = (B T_s)/weight by the penalty and fed by 323 K inflow.
    /// Returns the rock's temperatures after one step, the fluid's, and the
    /// load on the surface node, all at the fixed point.
    fn toy_step(distribution: HeatDistribution) -> (Vec<f64>, f64, f64) {
        let hs = 1e-3; // m
        let h = 2.0 * hs;
        let n = 5;
        // B_0j = ∫_0^h w v_j dx, exact by Simpson per solid cell (products of
        // linear functions are quadratic).
        let w = |x: f64| (1.0 - x / h).max(0.0);
        let mut bj = vec![0.0; n];
        for c in 0..2 {
            let (a, e) = (c as f64 * hs, (c + 1) as f64 * hs);
            let m = 0.5 * (a + e);
            let va = |x: f64| (e - x) / hs; // node c
            let vb = |x: f64| (x - a) / hs; // node c + 1
            let simpson = |f: &dyn Fn(f64) -> f64| hs / 6.0 * (f(a) + 4.0 * f(m) + f(e));
            bj[c] += simpson(&|x| w(x) * va(x));
            bj[c + 1] += simpson(&|x| w(x) * vb(x));
        }
        let weight: f64 = bj.iter().sum();
        assert!((weight - h / 2.0).abs() < 1e-15); // ∫_0^h (1 - x/h) dx
        let b = csr(
            1,
            n,
            &bj.iter()
                .enumerate()
                .map(|(j, &v)| (0, j, v))
                .collect::<Vec<_>>(),
        );
        // Water: rho c = 4.2e6, eps = 1e-3 s; rock: rho c = 9.5e5, k = 3.2.
        let (rc_f, eps, rc_s, k, dt) = (4.2e6, 1e-3, 9.5e5, 3.2, 0.1);
        // The fluid dof's own volume and its inflow exchange (per m²).
        let (volume, inflow, t_in) = (h, 50.0 * h, 323.0);
        let t_f_old = 323.0;
        // The surface node has cooled to 325 K, the rock behind is at 373 K.
        let t_old = vec![325.0, 373.0, 373.0, 373.0, 373.0];
        let cap: Vec<f64> = (0..n)
            .map(|j| rc_s * hs * if j == 0 || j == n - 1 { 0.5 } else { 1.0 } / dt)
            .collect();
        let mut t_s = t_old.clone();
        let mut heat_load = HeatLoad::new(distribution);
        for it in 0..200_000 {
            // Fluid: implicit in its own temperature, penalty towards T̃.
            let mut bt = [0.0];
            csr_mul(&b, &t_s, &mut bt);
            let t_tilde = bt[0] / weight;
            let (a_old, a_pen) = (volume / dt, weight / eps);
            let t_f =
                (a_old * t_f_old + inflow * t_in + a_pen * t_tilde) / (a_old + inflow + a_pen);
            let q = rc_f * (t_f - t_tilde) / eps;
            // One step: the first sweep fixes the `limited` reference.
            let load = heat_load.load(&b, &[q], &[t_f], &t_s).unwrap();
            // Rock: lumped capacity, conduction, the far end insulated;
            // tridiagonal solve (Thomas).
            let g = k / hs;
            let mut diag: Vec<f64> = cap.clone();
            let mut rhs: Vec<f64> = (0..n).map(|j| cap[j] * t_old[j] + load[j]).collect();
            for e in 0..n - 1 {
                diag[e] += g;
                diag[e + 1] += g;
            }
            let off = -g;
            for j in 1..n {
                let m = off / diag[j - 1];
                diag[j] -= m * off;
                rhs[j] -= m * rhs[j - 1];
            }
            let mut new = vec![0.0; n];
            new[n - 1] = rhs[n - 1] / diag[n - 1];
            for j in (0..n - 1).rev() {
                new[j] = (rhs[j] - off * new[j + 1]) / diag[j];
            }
            // Under-relaxed Picard: the penalty's gain is large, and the
            // iterate-weighted load's kinks need a small factor (0.02 cycles).
            let change = new
                .iter()
                .zip(&t_s)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            for (s, v) in t_s.iter_mut().zip(&new) {
                *s += 0.005 * (v - *s);
            }
            if change < 1e-10 {
                return (t_s, t_f, load[0]);
            }
            assert!(
                it < 199_999,
                "toy fixed point did not converge: change {change}"
            );
        }
        unreachable!()
    }

    #[test]
    fn limited_keeps_the_toy_rock_above_the_water_where_consistent_does_not() {
        let floor = 323.0_f64.min(325.0); // min(T_in, T_f_old, T_s_old)
        let (consistent_rock, tf_c, _) = toy_step(HeatDistribution::Consistent);
        let (iterate_rock, tf_i, _) = toy_step(HeatDistribution::LimitedIterate);
        let (step_rock, tf_s, surface_load) = toy_step(HeatDistribution::Limited);
        let min = |v: &[f64]| v.iter().cloned().fold(f64::INFINITY, f64::min);
        // The consistent load over-cools the surface node below the water.
        assert!(
            min(&consistent_rock) < floor - 1.0,
            "consistent {consistent_rock:?}, fluid {tf_c}"
        );
        // Shares of the iterate: the fixed point keeps the bound.
        assert!(
            min(&iterate_rock) >= floor - 1e-9,
            "limited-iterate {iterate_rock:?}, fluid {tf_i}"
        );
        assert!(iterate_rock.iter().all(|&t| t <= 373.0 + 1e-9));
        // Shares of the step's start: the surface node, colder than the
        // fluid then, is not cooled at all; the bound is not guaranteed
        // (the nodes behind it take the whole sink), but the undershoot is
        // less than the consistent one's.
        assert_eq!(surface_load, 0.0, "fluid {tf_s}");
        assert!(
            min(&step_rock) > min(&consistent_rock) && step_rock.iter().all(|&t| t <= 373.0),
            "limited {step_rock:?}, consistent {consistent_rock:?}"
        );
        eprintln!(
            "toy minima: consistent {:.2}, limited {:.2}, limited-iterate {:.2} K",
            min(&consistent_rock),
            min(&step_rock),
            min(&iterate_rock)
        );
    }

    #[test]
    fn heat_load_keeps_the_steps_first_temperatures() {
        use crate::transfer::{FluidDomain, Transfer, TransferOptions};
        use tfsi_mesh::generate::{rectangle, Shape};
        // A 4 x 4 fluid grid over [0, 1]², a solid block over a corner of it
        // whose edges cut fluid cells.
        let fluid = rectangle([0.0, 0.0], [1.0, 1.0], 4, 4, Shape::Quad).unwrap();
        let solid = rectangle([0.1, 0.1], [0.6, 0.55], 3, 3, Shape::Quad).unwrap();
        let transfer = Transfer::new(
            FluidDomain::Mesh(&fluid),
            &solid,
            TransferOptions::default(),
        )
        .unwrap();
        let (nf, ns) = (transfer.n_fluid_dofs(), transfer.n_solid_nodes());
        let b = transfer.matrix();
        let t_s0: Vec<f64> = solid.points.iter().map(|p| 350.0 + 40.0 * p[0]).collect();
        let t_f0: Vec<f64> = fluid.points.iter().map(|p| 330.0 + 30.0 * p[1]).collect();
        let q: Vec<f64> = (0..nf)
            .map(|i| if i % 3 == 0 { 2e5 } else { -1e6 })
            .collect();
        let t_s1: Vec<f64> = t_s0.iter().map(|t| 2.0 * 340.0 - t).collect();
        let t_f1: Vec<f64> = t_f0.iter().map(|t| t - 25.0).collect();

        // Consistent: Bᵀ q bit for bit.
        let mut c = HeatLoad::new(HeatDistribution::Consistent);
        assert_eq!(
            c.load(b, &q, &t_f1, &t_s1).unwrap(),
            transfer.backward(&q, 1).unwrap()
        );
        // Limited: the second sweep of a step is weighted by the first
        // sweep's temperatures, the first of the next step by its own.
        // The second sweep's densities flip sign at some dofs: they keep the
        // first sweep's direction, so the load is linear in q.
        let q1: Vec<f64> = q
            .iter()
            .enumerate()
            .map(|(i, v)| if i % 4 == 1 { -0.3 * v } else { 1.7 * v })
            .collect();
        let mut l = HeatLoad::new(HeatDistribution::Limited);
        let first = l.load(b, &q, &t_f0, &t_s0).unwrap();
        let second = l.load(b, &q1, &t_f1, &t_s1).unwrap();
        assert_eq!(first, limited_heat_load(b, &q, &t_f0, &t_s0).unwrap());
        assert_eq!(
            second,
            limited_heat_load_directed(b, &q1, &q, &t_f0, &t_s0).unwrap()
        );
        let q2: Vec<f64> = q1.iter().map(|v| 2.0 * v).collect();
        let doubled = l.load(b, &q2, &t_f1, &t_s1).unwrap();
        for (d, s) in doubled.iter().zip(&second) {
            assert!(
                (d - 2.0 * s).abs() <= 1e-12 * s.abs().max(1.0),
                "{d} vs 2 x {s}"
            );
        }
        assert_ne!(second, limited_heat_load(b, &q1, &t_f0, &t_s0).unwrap());
        l.start_step();
        let next = l.load(b, &q, &t_f1, &t_s1).unwrap();
        assert_eq!(next, limited_heat_load(b, &q, &t_f1, &t_s1).unwrap());
        assert_ne!(next, first);
        // Limited-iterate: every sweep its own.
        let mut it = HeatLoad::new(HeatDistribution::LimitedIterate);
        it.load(b, &q, &t_f0, &t_s0).unwrap();
        assert_eq!(it.load(b, &q, &t_f1, &t_s1).unwrap(), next);
        // Every variant puts the same total on the solid.
        let total = |v: &[f64]| v.iter().sum::<f64>();
        let expected = total(&transfer.backward(&q, 1).unwrap());
        for v in [&first, &next] {
            assert!((total(v) - expected).abs() < 1e-12 * expected.abs());
        }
        let expected = total(&transfer.backward(&q1, 1).unwrap());
        assert!((total(&second) - expected).abs() < 1e-12 * expected.abs());
        assert_eq!(first.len(), ns);
    }
}
