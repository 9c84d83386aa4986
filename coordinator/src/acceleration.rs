//! Acceleration of the coupling fixed point y = G(y), where y is the solid's
//! interface state (velocity and temperature on solid nodes) and G is one
//! sweep: solid state -> fluid -> forces -> solid.
//!
//! Given the iterate y_k and the sweep result G(y_k), each method proposes
//! y_{k+1}:
//! - `Constant`: y_{k+1} = y_k + omega r_k with r_k = G(y_k) - y_k;
//! - `Aitken`: the same with omega updated by Aitken's delta-squared rule
//!   (Irons & Tuck), restarted every time step at the initial relaxation;
//! - `IqnIls`: interface quasi-Newton with an inverse Jacobian from least
//!   squares (Degroote et al. 2009): columns of residual and result
//!   differences from this time step and the last `reuse_steps` steps,
//!   filtered by QR so nearly dependent columns are dropped.
//!
//! Fields of different size and magnitude (m/s against K) are scaled by the
//! norm of their first sweep result in each time step, so neither the Aitken
//! factor nor the least-squares fit is decided by the temperature alone.
//! That norm is floored at what the convergence test accepts as zero
//! ([`scale_floor`]): a field that is round-off (a rock that does not move,
//! ~1e-21 m/s) would otherwise be blown up to order one, and its noise would
//! decide the fit and stall the other fields.
//!
//! The quasi-Newton and Aitken updates protect themselves
//! ([`Accelerator::take_reset`] says what they did):
//! - a quasi-Newton update that used columns of past steps and left a
//!   residual [`REUSE_GROWTH`] times the one it started from drops those
//!   columns (they no longer fit this step's map) and goes on with this
//!   step's own;
//! - an update that left a residual [`RESET_GROWTH`] times the one it
//!   started from drops every column and relaxes from the step's best
//!   iterate with the initial relaxation, once per step. Stiff steps'
//!   first quasi-Newton updates can overshoot by a few hundred times and
//!   recover (the penalised Couette plate: 530-fold), so the threshold is
//!   well above that.
//!
//! Constant relaxation is taken as given.
//!
//! Secondary data ([`Accelerator::next_with_secondary`]; the solid's
//! displacement, which places the transfer's geometry) takes no part in the
//! relaxation factor, the fit or the convergence test, but is combined with the
//! same coefficients, so it belongs to the same iterate as y_{k+1}. The raw
//! sweep result does not: where G amplifies (IQN's first iterations of a stiff
//! step) it can lie orders of magnitude beyond the iterate.

use std::collections::VecDeque;
use std::ops::Range;

use serde::Deserialize;

/// Acceleration settings as written in `[coupling]` of tfsi.toml.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "method", rename_all = "kebab-case", deny_unknown_fields)]
pub enum AccelerationConfig {
    Constant {
        #[serde(default = "one")]
        relaxation: f64,
    },
    Aitken {
        #[serde(default = "half")]
        initial_relaxation: f64,
    },
    IqnIls {
        #[serde(default = "half")]
        initial_relaxation: f64,
        /// Past time steps whose columns are kept.
        #[serde(default = "default_reuse")]
        reuse_steps: usize,
        /// Columns whose orthogonal part falls below `filter` times their
        /// norm are dropped (QR1 filter).
        #[serde(default = "default_filter")]
        filter: f64,
    },
}

fn one() -> f64 {
    1.0
}
fn half() -> f64 {
    0.5
}
fn default_reuse() -> usize {
    8
}
fn default_filter() -> f64 {
    1e-10
}

impl Default for AccelerationConfig {
    fn default() -> Self {
        AccelerationConfig::IqnIls {
            initial_relaxation: half(),
            reuse_steps: default_reuse(),
            filter: default_filter(),
        }
    }
}

impl AccelerationConfig {
    pub fn validate(&self) -> Result<(), String> {
        let omega = match self {
            AccelerationConfig::Constant { relaxation } => *relaxation,
            AccelerationConfig::Aitken { initial_relaxation }
            | AccelerationConfig::IqnIls {
                initial_relaxation, ..
            } => *initial_relaxation,
        };
        if !(omega > 0.0 && omega <= 1.0) {
            return Err(format!(
                "`coupling.acceleration` relaxation must lie in (0, 1], got {omega}"
            ));
        }
        if let AccelerationConfig::IqnIls { filter, .. } = self {
            if !(*filter > 0.0 && *filter < 1.0) {
                return Err(format!(
                    "`coupling.acceleration.filter` must lie in (0, 1), got {filter}"
                ));
            }
        }
        Ok(())
    }
}

/// A quasi-Newton update with past steps' columns whose residual is this
/// many times the one it started from (scaled norms) drops those columns.
pub const REUSE_GROWTH: f64 = 10.0;

/// An update whose residual is this many times the one it started from
/// makes the next start again from the step's best iterate.
pub const RESET_GROWTH: f64 = 1e4;

/// The best iterate of a step so far (scaled), to fall back to.
struct Best {
    norm: f64,
    y: Vec<f64>,
    residual: Vec<f64>,
    result: Vec<f64>,
    secondary: Vec<f64>,
    secondary_result: Vec<f64>,
}

/// One IQN column: differences of two successive iterations' scaled
/// residuals, scaled sweep results and (unscaled) secondary sweep results.
struct Column {
    residual: Vec<f64>,
    result: Vec<f64>,
    secondary: Vec<f64>,
}

/// The state of an accelerator over a run.
pub struct Accelerator {
    config: AccelerationConfig,
    fields: Vec<Range<usize>>,
    /// Per-field scale factors for this time step (set at the first sweep).
    scale: Vec<f64>,
    /// Smallest RMS norm a field is scaled by ([`scale_floor`]).
    scale_floor: f64,
    /// Per field, a physical scale the field is also floored at this step
    /// ([`Accelerator::set_scale_floors`]).
    field_floors: Vec<f64>,
    best: Option<Best>,
    /// The scaled residual norm the last update started from, if that
    /// update was quasi-Newton (or Aitken's own factor).
    accelerated_from: Option<f64>,
    /// Whether the last quasi-Newton update used columns of past steps.
    used_history: bool,
    /// Whether this step already fell back to its best iterate.
    reset_this_step: bool,
    /// What the last update's safeguard did, for the log.
    reset: Option<String>,
    /// Scaled residual, scaled sweep result and secondary sweep result of the
    /// previous iteration.
    previous: Option<(Vec<f64>, Vec<f64>, Vec<f64>)>,
    omega: f64,
    /// IQN columns of this step (newest last).
    columns: Vec<Column>,
    /// IQN columns of past steps, newest first.
    history: VecDeque<Vec<Column>>,
    /// Columns used by the last IQN update (after filtering).
    pub last_columns_used: usize,
    /// Length of the secondary data, fixed by the first call.
    secondary_len: Option<usize>,
}

impl Accelerator {
    /// `fields`: the ranges of the interface vector that hold each field.
    pub fn new(config: AccelerationConfig, fields: Vec<Range<usize>>) -> Self {
        let omega = match &config {
            AccelerationConfig::Constant { relaxation } => *relaxation,
            AccelerationConfig::Aitken { initial_relaxation }
            | AccelerationConfig::IqnIls {
                initial_relaxation, ..
            } => *initial_relaxation,
        };
        Accelerator {
            config,
            scale: vec![1.0; fields.len()],
            scale_floor: 0.0,
            field_floors: vec![0.0; fields.len()],
            best: None,
            accelerated_from: None,
            used_history: false,
            reset_this_step: false,
            reset: None,
            fields,
            previous: None,
            omega,
            columns: Vec::new(),
            history: VecDeque::new(),
            last_columns_used: 0,
            secondary_len: None,
        }
    }

    /// Scale no field by less than `floor` (RMS, in the field's units):
    /// [`scale_floor`] of the convergence test. 0 (the default) scales every
    /// field by its own norm.
    pub fn with_scale_floor(mut self, floor: f64) -> Self {
        self.scale_floor = floor;
        self
    }

    /// The relaxation factor of the last update (the initial one for IQN's
    /// first iteration; 1 for quasi-Newton updates).
    pub fn relaxation(&self) -> f64 {
        self.omega
    }

    /// Begin a new time step: forget this step's iterates, keep IQN history.
    pub fn start_step(&mut self) {
        if let AccelerationConfig::IqnIls { reuse_steps, .. } = self.config {
            let cols = std::mem::take(&mut self.columns);
            if reuse_steps > 0 && !cols.is_empty() {
                self.history.push_front(cols);
                self.history.truncate(reuse_steps);
            }
        }
        self.forget_step();
    }

    /// Begin the same time step again (another dt): its columns, and the
    /// past steps' (of another dt), are dropped rather than kept.
    pub fn restart_step(&mut self) {
        self.history.clear();
        self.forget_step();
    }

    /// Forget this step's iterates, columns, scales and safeguard state.
    fn forget_step(&mut self) {
        self.columns.clear();
        self.previous = None;
        self.best = None;
        self.accelerated_from = None;
        self.used_history = false;
        self.reset_this_step = false;
        self.field_floors.iter_mut().for_each(|f| *f = 0.0);
    }

    /// Floor each field's scale at `floors` (RMS, field units) for this
    /// step: the physical scale the convergence test measures it against.
    /// Call before the step's first update.
    pub fn set_scale_floors(&mut self, floors: &[f64]) {
        assert_eq!(floors.len(), self.fields.len(), "one floor per field");
        self.field_floors.copy_from_slice(floors);
    }

    /// What the safeguard did in the last update, if anything.
    pub fn take_reset(&mut self) -> Option<String> {
        self.reset.take()
    }

    /// Given the iterate `y` and the sweep result `g = G(y)`, return the next
    /// iterate.
    pub fn next(&mut self, y: &[f64], g: &[f64]) -> Vec<f64> {
        self.next_with_secondary(y, g, &[], &[]).0
    }

    /// As [`Accelerator::next`], and the secondary data of the next iterate
    /// from `s` (that of `y`) and `s_g` (that of `g`), by the same relaxation
    /// or the same quasi-Newton coefficients: `s + omega (s_g - s)`, or
    /// `s_g + sum_c alpha_c (s_g,c+1 - s_g,c)` over the kept columns. Exact
    /// (s stays the same linear function of the iterate as of the results) for
    /// this step's columns; reused columns of past steps enter y rescaled by
    /// the ratio of their step's field scales to this one's, s unscaled.
    pub fn next_with_secondary(
        &mut self,
        y: &[f64],
        g: &[f64],
        s: &[f64],
        s_g: &[f64],
    ) -> (Vec<f64>, Vec<f64>) {
        assert_eq!(y.len(), g.len(), "iterate and sweep result sizes differ");
        assert_eq!(s.len(), s_g.len(), "secondary data sizes differ");
        // One size of secondary data for the whole run (the solid's
        // displacement), so every IQN column carries it.
        if let Some(width) = self.secondary_len {
            assert_eq!(s_g.len(), width, "secondary data changed size");
        }
        self.secondary_len = Some(s_g.len());
        if self.previous.is_none() {
            self.set_scale(g);
        }
        let ys = self.scaled(y);
        let gs = self.scaled(g);
        let r: Vec<f64> = gs.iter().zip(&ys).map(|(a, b)| a - b).collect();
        let s_r: Vec<f64> = s_g.iter().zip(s).map(|(a, b)| a - b).collect();
        if let Some(fallback) = self.safeguard(&ys, &r, &gs, s, s_g) {
            return fallback;
        }
        let (next_scaled, s_next) = match self.config.clone() {
            AccelerationConfig::Constant { relaxation } => {
                self.omega = relaxation;
                (relax(&ys, &r, relaxation), relax(s, &s_r, relaxation))
            }
            AccelerationConfig::Aitken { initial_relaxation } => {
                self.omega = match &self.previous {
                    None => initial_relaxation,
                    Some((r_prev, _, _)) => {
                        let dr: Vec<f64> = r.iter().zip(r_prev).map(|(a, b)| a - b).collect();
                        let den = dot(&dr, &dr);
                        if den > 0.0 {
                            -self.omega * dot(r_prev, &dr) / den
                        } else {
                            self.omega
                        }
                    }
                };
                (relax(&ys, &r, self.omega), relax(s, &s_r, self.omega))
            }
            AccelerationConfig::IqnIls {
                initial_relaxation,
                filter,
                ..
            } => {
                if let Some((r_prev, g_prev, s_prev)) = &self.previous {
                    let diff = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x - y).collect();
                    self.columns.push(Column {
                        residual: diff(&r, r_prev),
                        result: diff(&gs, g_prev),
                        secondary: diff(s_g, s_prev),
                    });
                }
                match self.quasi_newton(&r, &gs, s_g, filter) {
                    Some(x) => {
                        self.omega = 1.0;
                        x
                    }
                    None => {
                        self.omega = initial_relaxation;
                        (
                            relax(&ys, &r, initial_relaxation),
                            relax(s, &s_r, initial_relaxation),
                        )
                    }
                }
            }
        };
        self.previous = Some((r, gs, s_g.to_vec()));
        (self.unscaled(&next_scaled), s_next)
    }

    /// Keep the best iterate of the step, and act on an update that raised
    /// the residual (see the module's docs): drop past steps' columns, or
    /// every column and relax from the best iterate instead (returned).
    fn safeguard(
        &mut self,
        ys: &[f64],
        r: &[f64],
        gs: &[f64],
        s: &[f64],
        s_g: &[f64],
    ) -> Option<(Vec<f64>, Vec<f64>)> {
        let omega0 = match self.config {
            AccelerationConfig::Constant { .. } => return None,
            AccelerationConfig::Aitken { initial_relaxation }
            | AccelerationConfig::IqnIls {
                initial_relaxation, ..
            } => initial_relaxation,
        };
        let norm = dot(r, r).sqrt();
        if self.best.as_ref().is_none_or(|b| norm < b.norm) {
            self.best = Some(Best {
                norm,
                y: ys.to_vec(),
                residual: r.to_vec(),
                result: gs.to_vec(),
                secondary: s.to_vec(),
                secondary_result: s_g.to_vec(),
            });
        }
        let growth = self
            .accelerated_from
            .take()
            .map_or(0.0, |from| norm / from.max(f64::MIN_POSITIVE));
        // The update about to be computed is accelerated unless it is the
        // step's first (relaxation) one.
        self.accelerated_from = self.previous.is_some().then_some(norm);
        let method = match self.config {
            AccelerationConfig::Aitken { .. } => "Aitken",
            _ => "quasi-Newton",
        };
        if growth > RESET_GROWTH && !self.reset_this_step {
            let dropped = self.columns.len() + self.history.iter().map(Vec::len).sum::<usize>();
            self.columns.clear();
            self.history.clear();
            self.reset_this_step = true;
            self.accelerated_from = None;
            self.reset = Some(format!(
                "the {method} update raised the residual {growth:.1e}-fold; dropped {dropped} columns, relaxing ({omega0}) from the step's best iterate"
            ));
            self.omega = omega0;
            let best = self.best.as_ref().expect("set above");
            let y = relax(&best.y, &best.residual, omega0);
            let s_r: Vec<f64> = best
                .secondary_result
                .iter()
                .zip(&best.secondary)
                .map(|(a, b)| a - b)
                .collect();
            let s_next = relax(&best.secondary, &s_r, omega0);
            self.previous = Some((
                best.residual.clone(),
                best.result.clone(),
                best.secondary_result.clone(),
            ));
            return Some((self.unscaled(&y), s_next));
        }
        if growth > REUSE_GROWTH && self.used_history {
            let dropped: usize = self.history.iter().map(Vec::len).sum();
            self.history.clear();
            self.reset = Some(format!(
                "the quasi-Newton update raised the residual {growth:.1e}-fold; dropped the {dropped} columns of past steps"
            ));
        }
        None
    }

    /// y_{k+1} = G(y_k) + W alpha with alpha = argmin |V alpha + r_k|, the
    /// columns taken newest first and filtered by modified Gram-Schmidt; the
    /// secondary data s_g + W_s alpha alongside.
    fn quasi_newton(
        &mut self,
        r: &[f64],
        g: &[f64],
        s_g: &[f64],
        filter: f64,
    ) -> Option<(Vec<f64>, Vec<f64>)> {
        let all: Vec<&Column> = self
            .columns
            .iter()
            .rev()
            .chain(self.history.iter().flat_map(|s| s.iter().rev()))
            .collect();
        if all.is_empty() {
            self.last_columns_used = 0;
            self.used_history = false;
            return None;
        }
        // Orthonormal Q and upper-triangular R of the kept columns of V.
        let mut q: Vec<Vec<f64>> = Vec::new();
        let mut rmat: Vec<Vec<f64>> = Vec::new(); // rmat[j][i] = R_ij for i <= j
        let mut kept: Vec<usize> = Vec::new();
        for (c, column) in all.iter().enumerate() {
            let v = &column.residual;
            let norm0 = dot(v, v).sqrt();
            if norm0 == 0.0 {
                continue;
            }
            let mut w = v.clone();
            let mut col = Vec::with_capacity(q.len() + 1);
            for qi in &q {
                let h = dot(qi, &w);
                for (a, b) in w.iter_mut().zip(qi) {
                    *a -= h * b;
                }
                col.push(h);
            }
            let norm = dot(&w, &w).sqrt();
            if norm <= filter * norm0 {
                continue;
            }
            for a in &mut w {
                *a /= norm;
            }
            col.push(norm);
            q.push(w);
            rmat.push(col);
            kept.push(c);
        }
        self.last_columns_used = kept.len();
        self.used_history = kept.iter().any(|&c| c >= self.columns.len());
        if kept.is_empty() {
            return None;
        }
        // R alpha = -Q^T r by back substitution.
        let n = kept.len();
        let rhs: Vec<f64> = q.iter().map(|qi| -dot(qi, r)).collect();
        let mut alpha = vec![0.0; n];
        for i in (0..n).rev() {
            let mut s = rhs[i];
            for j in i + 1..n {
                s -= rmat[j][i] * alpha[j];
            }
            alpha[i] = s / rmat[i][i];
        }
        let mut x = g.to_vec();
        let mut s = s_g.to_vec();
        for (a, &c) in alpha.iter().zip(&kept) {
            for (xi, wi) in x.iter_mut().zip(&all[c].result) {
                *xi += a * wi;
            }
            for (si, wi) in s.iter_mut().zip(&all[c].secondary) {
                *si += a * wi;
            }
        }
        Some((x, s))
    }

    fn set_scale(&mut self, g: &[f64]) {
        for ((s, range), &floor) in self
            .scale
            .iter_mut()
            .zip(&self.fields)
            .zip(&self.field_floors)
        {
            let part = &g[range.clone()];
            let norm = (dot(part, part) / part.len().max(1) as f64)
                .sqrt()
                .max(self.scale_floor);
            let norm = norm.max(floor);
            *s = if norm > 0.0 { 1.0 / norm } else { 1.0 };
        }
    }

    fn scaled(&self, v: &[f64]) -> Vec<f64> {
        let mut out = v.to_vec();
        for (s, range) in self.scale.iter().zip(&self.fields) {
            for x in &mut out[range.clone()] {
                *x *= s;
            }
        }
        out
    }

    fn unscaled(&self, v: &[f64]) -> Vec<f64> {
        let mut out = v.to_vec();
        for (s, range) in self.scale.iter().zip(&self.fields) {
            for x in &mut out[range.clone()] {
                *x /= s;
            }
        }
        out
    }
}

/// The scale floor that matches the coupling's convergence test: a field is
/// converged when its relative residual is below `tolerance` or its RMS
/// residual below `absolute_tolerance` (0: not used). Scaled by
/// 1 / max(RMS norm, `absolute_tolerance / tolerance`), its scaled residual
/// is below `tolerance` exactly when the test passes, so the fit weighs
/// every field by how far it is from converged, and a field of round-off
/// counts for nothing.
pub fn scale_floor(tolerance: f64, absolute_tolerance: f64) -> f64 {
    if absolute_tolerance > 0.0 {
        absolute_tolerance / tolerance
    } else {
        0.0
    }
}

fn relax(y: &[f64], r: &[f64], omega: f64) -> Vec<f64> {
    y.iter().zip(r).map(|(a, b)| a + omega * b).collect()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
// One field spanning the whole interface vector is what `vec![0..n]` means here.
#[allow(clippy::single_range_in_vec_init)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    /// G(y) = A y + b with a fixed seed; `radius` sets the spectral radius.
    fn problem(n: usize, radius: f64, seed: u64) -> (DMatrix<f64>, DVector<f64>) {
        let mut s = seed;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let m = DMatrix::from_fn(n, n, |_, _| rnd());
        // A = radius * Q diag(spread) Q^T for a random orthogonal Q: symmetric,
        // eigenvalues between -radius and radius.
        let q = m.qr().q();
        let d = DMatrix::from_diagonal(&DVector::from_fn(n, |i, _| {
            radius * (1.0 - 2.0 * i as f64 / (n - 1) as f64)
        }));
        let a = &q * d * q.transpose();
        let b = DVector::from_fn(n, |_, _| rnd());
        (a, b)
    }

    /// Iterate to |r| < tol |y|; returns (iterations, solution).
    fn solve(
        acc: &mut Accelerator,
        a: &DMatrix<f64>,
        b: &DVector<f64>,
        y0: &[f64],
    ) -> (usize, Vec<f64>) {
        acc.start_step();
        let mut y = y0.to_vec();
        for k in 1..=500 {
            let g = a * DVector::from_column_slice(&y) + b;
            let r = (&g - DVector::from_column_slice(&y)).norm();
            if r < 1e-10 * g.norm() {
                return (k, g.as_slice().to_vec());
            }
            y = acc.next(&y, g.as_slice());
        }
        (usize::MAX, y)
    }

    fn exact(a: &DMatrix<f64>, b: &DVector<f64>) -> DVector<f64> {
        let n = a.nrows();
        (DMatrix::identity(n, n) - a).lu().solve(b).unwrap()
    }

    /// Constant relaxation by `relaxation`, Aitken and IQN-ILS (no reuse)
    /// from 0.5.
    fn methods(relaxation: f64) -> [AccelerationConfig; 3] {
        [
            AccelerationConfig::Constant { relaxation },
            AccelerationConfig::Aitken {
                initial_relaxation: 0.5,
            },
            AccelerationConfig::IqnIls {
                initial_relaxation: 0.5,
                reuse_steps: 0,
                filter: 1e-10,
            },
        ]
    }

    #[test]
    fn all_methods_reach_the_same_fixed_point_and_acceleration_pays() {
        let n = 20;
        let (a, b) = problem(n, 0.9, 1);
        let x = exact(&a, &b);
        let y0 = vec![0.0; n];
        let fields = vec![0..n];
        let mut counts = Vec::new();
        for cfg in methods(0.5) {
            let mut acc = Accelerator::new(cfg.clone(), fields.clone());
            let (k, y) = solve(&mut acc, &a, &b, &y0);
            let err = (DVector::from_column_slice(&y) - &x).norm() / x.norm();
            assert!(err < 1e-8, "{cfg:?}: error {err:e}");
            counts.push(k);
        }
        eprintln!(
            "iterations to 1e-10: constant {}, aitken {}, iqn-ils {}",
            counts[0], counts[1], counts[2]
        );
        assert!(counts[1] < counts[0], "Aitken {counts:?}");
        // Quasi-Newton is exact on a linear map after n + 1 sweeps at most.
        assert!(counts[2] <= n + 2, "IQN-ILS {counts:?}");
    }

    #[test]
    fn iqn_converges_where_plain_iteration_diverges() {
        // Spectral radius 1.6: like strong added-mass coupling.
        let n = 12;
        let (a, b) = problem(n, 1.6, 2);
        let x = exact(&a, &b);
        let mut constant =
            Accelerator::new(AccelerationConfig::Constant { relaxation: 1.0 }, vec![0..n]);
        assert_eq!(solve(&mut constant, &a, &b, &vec![0.0; n]).0, usize::MAX);
        let mut iqn = Accelerator::new(AccelerationConfig::default(), vec![0..n]);
        let (k, y) = solve(&mut iqn, &a, &b, &vec![0.0; n]);
        assert!(k <= n + 2, "{k}");
        assert!((DVector::from_column_slice(&y) - x).norm() < 1e-8);
    }

    #[test]
    fn reusing_past_steps_saves_iterations() {
        let n = 30;
        let (a, b0) = problem(n, 0.95, 3);
        let run = |reuse: usize| -> usize {
            let mut acc = Accelerator::new(
                AccelerationConfig::IqnIls {
                    initial_relaxation: 0.5,
                    reuse_steps: reuse,
                    filter: 1e-10,
                },
                vec![0..n],
            );
            let mut y = vec![0.0; n];
            let mut total = 0;
            for step in 0..6 {
                let b = &b0 * (1.0 + 0.1 * step as f64);
                let (k, sol) = solve(&mut acc, &a, &b, &y);
                total += k;
                y = sol;
            }
            total
        };
        let (without, with) = (run(0), run(4));
        eprintln!("6 steps: {without} iterations without reuse, {with} with 4 steps reused");
        assert!(with < without);
    }

    #[test]
    fn fields_of_different_magnitude_are_scaled() {
        // Two fields: one of order 0.05 (velocity), one of order 300 (K).
        let n = 10;
        let (a, mut b) = problem(2 * n, 0.9, 4);
        for i in n..2 * n {
            b[i] += 300.0;
        }
        for i in 0..n {
            b[i] *= 0.05;
        }
        let x = exact(&a, &b);
        let mut acc = Accelerator::new(AccelerationConfig::default(), vec![0..n, n..2 * n]);
        let (k, y) = solve(&mut acc, &a, &b, &vec![0.0; 2 * n]);
        assert!(k <= 2 * n + 2, "{k}");
        let small = (0..n).map(|i| (y[i] - x[i]).abs()).fold(0.0, f64::max);
        assert!(small < 1e-8, "small field error {small:e}");
    }

    /// The coupling loop's test: every field's relative residual below
    /// `tolerance` or its RMS residual below `absolute_tolerance`.
    fn converged(
        fields: &[Range<usize>],
        y: &[f64],
        g: &[f64],
        tolerance: f64,
        absolute_tolerance: f64,
    ) -> bool {
        fields.iter().all(|f| {
            let r: Vec<f64> = f.clone().map(|i| g[i] - y[i]).collect();
            let (rn, gn) = (dot(&r, &r).sqrt(), dot(&g[f.clone()], &g[f.clone()]).sqrt());
            rn <= tolerance * gn || rn / (f.len() as f64).sqrt() < absolute_tolerance
        })
    }

    #[test]
    fn a_field_of_round_off_does_not_stall_the_others() {
        // A temperature (order 300 K) coupled through a linear map, and a
        // velocity whose sweep result is round-off, 1e-21 m/s of noise
        // whatever the iterate: a rock that does not move (3.3 on OpenFOAM).
        let n = 10;
        let (a, mut b) = problem(n, 0.9, 6);
        b.add_scalar_mut(300.0);
        let (tolerance, absolute_tolerance) = (1e-6, 1e-12);
        let run = |floor: f64, noise_nodes: usize| -> usize {
            let mut fields = vec![0..n];
            if noise_nodes > 0 {
                fields.push(n..n + noise_nodes);
            }
            let cfg = AccelerationConfig::IqnIls {
                initial_relaxation: 0.5,
                reuse_steps: 0,
                filter: 1e-10,
            };
            let mut acc = Accelerator::new(cfg, fields.clone()).with_scale_floor(floor);
            acc.start_step();
            let mut seed = 7u64;
            let mut y = vec![0.0; n + noise_nodes];
            for k in 1..=60 {
                let mut g = (&a * DVector::from_column_slice(&y[..n]) + &b)
                    .as_slice()
                    .to_vec();
                for _ in 0..noise_nodes {
                    seed = seed
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    g.push(1e-21 * ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5));
                }
                if converged(&fields, &y, &g, tolerance, absolute_tolerance) {
                    return k;
                }
                y = acc.next(&y, &g);
            }
            usize::MAX
        };
        let alone = run(0.0, 0);
        let floored = run(scale_floor(tolerance, absolute_tolerance), n);
        let unfloored = run(0.0, n);
        eprintln!(
            "sweeps to converge: temperature alone {alone}, with a round-off velocity \
             {floored} (scale floored), {unfloored} (each field by its own norm)"
        );
        assert!(alone <= n + 2, "{alone}");
        // The floored noise enters the fit at 1e-21 / 1e-6 = 1e-15 of the
        // temperature's weight: the same sweeps as without it.
        assert_eq!(floored, alone);
        // Scaled by its own norm the noise is of order one, as large as the
        // temperature's residual, and decides the fit.
        assert!(unfloored > alone + 5, "{unfloored} against {alone}");
    }

    #[test]
    fn secondary_data_belongs_to_the_accelerated_iterate() {
        // The solid's displacement is a linear function of its state, s = C y
        // (thermal expansion of the temperature). Combined with the
        // accelerator's coefficients it stays C y_{k+1}; the raw sweep's C g
        // is what placed the geometry before, far from it where G amplifies.
        let (n, m) = (12, 5);
        let (a, b) = problem(n, 1.6, 5);
        let c = DMatrix::from_fn(m, n, |i, j| ((i * n + j) % 7) as f64 - 3.0);
        for cfg in methods(0.3) {
            let mut acc = Accelerator::new(cfg.clone(), vec![0..n / 2, n / 2..n]);
            let mut y = DVector::from_element(n, 1.0);
            let mut raw_off = 0.0_f64;
            for step in 0..3 {
                acc.start_step();
                let mut s = (&c * &y).as_slice().to_vec();
                for _ in 0..8 {
                    let g = &a * &y + &b * (1.0 + step as f64);
                    let s_g = (&c * &g).as_slice().to_vec();
                    let (y_next, s_next) =
                        acc.next_with_secondary(y.as_slice(), g.as_slice(), &s, &s_g);
                    y = DVector::from_column_slice(&y_next);
                    let want = &c * &y;
                    let scale = want.norm().max(1.0);
                    let err = (DVector::from_column_slice(&s_next) - &want).norm() / scale;
                    assert!(err < 1e-9, "{cfg:?}: secondary off by {err:e}");
                    let off = (DVector::from_column_slice(&s_g) - &want).norm() / scale;
                    raw_off = raw_off.max(off);
                    s = s_next;
                }
            }
            assert!(raw_off > 0.5, "{cfg:?}: the raw result was {raw_off:e} off");
        }
    }

    #[test]
    fn columns_that_no_longer_fit_are_dropped_when_they_raise_the_residual() {
        // Step 1 builds columns for G = A y + b; step 2's map is G = -A y + b,
        // so the reused columns predict the wrong Jacobian.
        let n = 16;
        let (a, b) = problem(n, 0.9, 9);
        let mut acc = Accelerator::new(
            AccelerationConfig::IqnIls {
                initial_relaxation: 0.5,
                reuse_steps: 8,
                filter: 1e-10,
            },
            vec![0..n],
        );
        let (k1, y1) = solve(&mut acc, &a, &b, &vec![0.0; n]);
        assert!(k1 <= n + 2, "{k1}");
        acc.start_step();
        let flipped = -&a;
        let mut y = y1;
        let mut resets = 0;
        let mut k2 = usize::MAX;
        for k in 1..=200 {
            let g = &flipped * DVector::from_column_slice(&y) + &b;
            if (&g - DVector::from_column_slice(&y)).norm() < 1e-10 * g.norm() {
                k2 = k;
                break;
            }
            y = acc.next(&y, g.as_slice());
            resets += acc.take_reset().is_some() as usize;
        }
        eprintln!("step 2 with misleading reused columns: {k2} sweeps, {resets} resets");
        assert!(resets >= 1, "the safeguard never fired");
        assert!(k2 <= 2 * n + 4, "{k2}");
        let x = exact(&flipped, &b);
        assert!((DVector::from_column_slice(&y) - &x).norm() < 1e-8 * x.norm());
    }

    #[test]
    fn bad_relaxation_is_rejected() {
        assert!(AccelerationConfig::Constant { relaxation: 1.5 }
            .validate()
            .is_err());
        assert!(AccelerationConfig::Aitken {
            initial_relaxation: 0.0
        }
        .validate()
        .is_err());
        assert!(AccelerationConfig::default().validate().is_ok());
    }
}
