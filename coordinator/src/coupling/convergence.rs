//! When a step's fixed point counts as converged, and what its residual
//! history says when it does not.
//!
//! Per field, the residual r = G(y) − y of the solid's interface state is
//! measured relative to a scale that cannot collapse to round-off:
//!
//! ```text
//! relative = ‖r‖_rms / max(‖G(y)‖_rms, physical scale)
//! ```
//!
//! The physical scale of the velocity is the largest fluid speed of the
//! sweep: a clamped rock in a flow moves at round-off (1e-11 m/s), and its
//! own norm would make that noise the measure, while what matters is the
//! velocity the fluid sees. A temperature in kelvin never collapses, so its
//! own norm is its scale. A field is converged when its relative residual is
//! below `tolerance`, or its RMS residual below `absolute_tolerance` (when
//! set). The history of a step's residuals gives the contraction rate of
//! the iteration, which says whether a small residual is a small error and,
//! when a step does not converge, whether it diverged, stagnated or was
//! converging too slowly.

use std::ops::Range;

use crate::record::FieldResidual;

/// A field of the interface vector, with the physical scale its residual is
/// measured against (besides its own norm).
#[derive(Debug, Clone)]
pub struct Field {
    pub name: &'static str,
    pub range: Range<usize>,
    pub physical_scale: f64,
}

/// The convergence test of `[coupling]`.
#[derive(Debug, Clone, Copy)]
pub struct Convergence {
    pub tolerance: f64,
    pub absolute_tolerance: f64,
}

fn rms(v: impl Iterator<Item = f64>, n: usize) -> f64 {
    (v.map(|x| x * x).sum::<f64>() / n.max(1) as f64).sqrt()
}

impl Convergence {
    /// The residual of each field between iterate `y` and sweep result `g`.
    pub fn residuals(&self, y: &[f64], g: &[f64], fields: &[Field]) -> Vec<FieldResidual> {
        fields
            .iter()
            .map(|f| {
                let n = f.range.len();
                let absolute = rms(f.range.clone().map(|i| g[i] - y[i]), n);
                let scale = rms(f.range.clone().map(|i| g[i]), n).max(f.physical_scale);
                FieldResidual {
                    field: f.name.to_string(),
                    absolute,
                    relative: if absolute == 0.0 {
                        0.0
                    } else {
                        absolute / scale
                    },
                    scale,
                }
            })
            .collect()
    }

    pub fn field_converged(&self, r: &FieldResidual) -> bool {
        r.relative < self.tolerance
            || (self.absolute_tolerance > 0.0 && r.absolute < self.absolute_tolerance)
    }

    pub fn converged(&self, residuals: &[FieldResidual]) -> bool {
        residuals.iter().all(|r| self.field_converged(r))
    }

    /// How far a field is from converged: its relative residual over the
    /// tolerance, or 0 when the absolute test passes. Below 1 is converged.
    pub fn distance(&self, r: &FieldResidual) -> f64 {
        if self.absolute_tolerance > 0.0 && r.absolute < self.absolute_tolerance {
            0.0
        } else {
            r.relative / self.tolerance
        }
    }

    /// The field furthest from converged, and its distance.
    pub fn worst<'r>(&self, residuals: &'r [FieldResidual]) -> Option<(&'r FieldResidual, f64)> {
        residuals
            .iter()
            .map(|r| (r, self.distance(r)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
    }
}

/// The residuals of one step's iterations, in order.
#[derive(Debug, Clone, Default)]
pub struct History {
    /// Per iteration, the worst field's distance from convergence.
    distances: Vec<f64>,
    /// Per iteration, each field's residual.
    residuals: Vec<Vec<FieldResidual>>,
}

/// Iterations the contraction rate is measured over (a geometric mean, so
/// that an oscillating iteration is not judged by one ratio).
const RATE_WINDOW: usize = 3;

/// The trend of a step that did not converge.
#[derive(Debug, Clone, PartialEq)]
pub enum Trend {
    /// The residual grew: from `from` (its smallest, at iteration `at`) to
    /// `to` relative, in the field named.
    Diverging {
        field: String,
        from: f64,
        at: usize,
        to: f64,
    },
    /// Falling by less than 5 % per iteration (but falling).
    Stagnating { rate: f64 },
    /// Falling, too slowly for the iterations allowed: about `more` more
    /// would be needed at this rate.
    Slow { rate: f64, more: usize },
}

impl History {
    pub fn push(&mut self, convergence: &Convergence, residuals: &[FieldResidual]) {
        let worst = convergence.worst(residuals).map_or(0.0, |(_, d)| d);
        self.distances.push(worst);
        self.residuals.push(residuals.to_vec());
    }

    pub fn len(&self) -> usize {
        self.distances.len()
    }

    pub fn is_empty(&self) -> bool {
        self.distances.is_empty()
    }

    /// The estimated contraction rate per iteration over the last few
    /// iterations (None before the second iteration, or when the residual
    /// has vanished).
    pub fn rate(&self) -> Option<f64> {
        let n = self.distances.len();
        if n < 2 {
            return None;
        }
        let m = (n - 1).min(RATE_WINDOW);
        let (a, b) = (self.distances[n - 1 - m], self.distances[n - 1]);
        (a > 0.0 && b > 0.0).then(|| (b / a).powf(1.0 / m as f64))
    }

    /// Whether the last iteration's residual says too little about the
    /// error: with contraction rate ρ the remaining error is about
    /// ρ / (1 − ρ) times the last correction, and a rate at or above 1
    /// bounds nothing.
    pub fn error_may_exceed_tolerance(&self) -> bool {
        let (Some(rate), Some(&last)) = (self.rate(), self.distances.last()) else {
            return false;
        };
        last > 0.0 && (rate >= 1.0 || last * rate / (1.0 - rate) > 1.0)
    }

    /// The index and value of the smallest distance so far.
    fn best(&self) -> Option<(usize, f64)> {
        self.distances
            .iter()
            .copied()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// Whether the residual has grown well beyond its smallest value: the
    /// iteration is running away (a participant failing now is a
    /// consequence, not the cause).
    pub fn diverging(&self) -> bool {
        match (self.best(), self.distances.last()) {
            (Some((at, best)), Some(&last)) => {
                at + 1 < self.distances.len() && last > DIVERGENCE_GROWTH * best.max(1e-300)
            }
            _ => false,
        }
    }

    /// What the history of an unconverged step says.
    pub fn trend(&self) -> Option<Trend> {
        let last = *self.distances.last()?;
        let (at, best) = self.best()?;
        let growing = self.rate().is_some_and(|r| r >= 1.0) && last > best;
        if self.diverging() || growing || (at == 0 && self.distances.len() > 1 && last > best) {
            // The field whose residual grew the most from that iteration.
            let grown = self.residuals.last()?.iter().enumerate().max_by(|a, b| {
                let g = |i: usize, r: &FieldResidual| {
                    r.relative / self.residuals[at][i].relative.max(1e-300)
                };
                g(a.0, a.1).total_cmp(&g(b.0, b.1))
            })?;
            return Some(Trend::Diverging {
                field: grown.1.field.clone(),
                from: self.residuals[at][grown.0].relative,
                at,
                to: grown.1.relative,
            });
        }
        let rate = self.rate()?;
        if rate > 0.95 {
            return Some(Trend::Stagnating { rate });
        }
        let more = (last.ln() / -rate.ln()).ceil().max(1.0) as usize;
        Some(Trend::Slow { rate, more })
    }
}

/// A residual this many times its smallest value in the step counts as
/// diverging.
const DIVERGENCE_GROWTH: f64 = 100.0;

impl std::fmt::Display for Trend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Trend::Diverging {
                field,
                from,
                at,
                to,
            } => write!(
                f,
                "the coupling diverged: the {field} residual grew from {from:.2e} (iteration {}) to {to:.2e} relative",
                at + 1
            ),
            Trend::Stagnating { rate } => write!(
                f,
                "the coupling stagnated: the residual fell by a factor {rate:.3} per iteration"
            ),
            Trend::Slow { rate, more } => write!(
                f,
                "the coupling converged too slowly: the residual fell by a factor {rate:.3} per iteration, about {more} more iterations were needed"
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn residual(name: &str, relative: f64) -> FieldResidual {
        FieldResidual {
            field: name.into(),
            absolute: relative,
            relative,
            scale: 1.0,
        }
    }

    const TEST: Convergence = Convergence {
        tolerance: 1e-6,
        absolute_tolerance: 0.0,
    };

    fn history(values: &[f64]) -> History {
        let mut h = History::default();
        for &v in values {
            h.push(&TEST, &[residual("temperature", v * TEST.tolerance)]);
        }
        h
    }

    #[test]
    fn a_field_of_round_off_is_measured_against_its_physical_scale() {
        // A clamped solid's velocity: 1e-11 m/s of noise on a field that is
        // itself 1e-11, in a flow of 0.05 m/s.
        let y = vec![1e-11, -1e-11, 300.0, 301.0];
        let g = vec![-1e-11, 1e-11, 300.0 + 1e-5, 301.0];
        let fields = [
            Field {
                name: "velocity",
                range: 0..2,
                physical_scale: 0.05,
            },
            Field {
                name: "temperature",
                range: 2..4,
                physical_scale: 0.0,
            },
        ];
        let r = TEST.residuals(&y, &g, &fields);
        assert!((r[0].relative - 2e-11 / 0.05).abs() < 1e-20, "{r:?}");
        let t_scale = ((300.0f64 + 1e-5).powi(2) / 2.0 + 301.0f64.powi(2) / 2.0).sqrt();
        assert!((r[1].scale - t_scale).abs() < 1e-9);
        assert!(TEST.converged(&r));
        // Without the physical scale the same noise is relative 2 (never
        // converged).
        let bare = [Field {
            physical_scale: 0.0,
            ..fields[0].clone()
        }];
        assert!((TEST.residuals(&y, &g, &bare)[0].relative - 2.0).abs() < 1e-12);
    }

    #[test]
    fn the_rate_is_the_geometric_mean_of_the_last_ratios() {
        let h = history(&[1.0, 0.5, 0.25, 0.125, 0.0625]);
        assert!((h.rate().unwrap() - 0.5).abs() < 1e-12);
        assert!(history(&[1.0]).rate().is_none());
        // Oscillating: 0.1, 1, 0.1, 1 over a window of 3 gives 10^(-1/3)...
        let h = history(&[1.0, 0.1, 0.5, 0.05]);
        assert!((h.rate().unwrap() - 0.05f64.powf(1.0 / 3.0)).abs() < 1e-12);
    }

    #[test]
    fn a_slow_contraction_says_the_error_may_exceed_the_residual() {
        // Converged at 0.5e-6 but falling by only 0.99 per iteration: the
        // error is about 99 times the last correction.
        let slow: Vec<f64> = (0..6).map(|k| 0.5 * 0.99f64.powi(k - 5)).collect();
        assert!(history(&slow).error_may_exceed_tolerance());
        let fast: Vec<f64> = (0..6).map(|k| 0.5 * 0.1f64.powi(k - 5)).collect();
        assert!(!history(&fast).error_may_exceed_tolerance());
    }

    #[test]
    fn trends_name_divergence_stagnation_and_slowness() {
        match history(&[10.0, 1.0, 0.5, 200.0]).trend().unwrap() {
            Trend::Diverging {
                field,
                from,
                at,
                to,
            } => {
                assert_eq!((field.as_str(), at), ("temperature", 2));
                assert!((from - 0.5e-6).abs() < 1e-18 && (to - 200e-6).abs() < 1e-15);
            }
            t => panic!("{t:?}"),
        }
        assert!(!history(&[10.0, 1.0, 0.5, 1.0]).diverging());
        assert!(matches!(
            history(&[10.0, 9.9, 9.8, 9.7]).trend(),
            Some(Trend::Stagnating { .. })
        ));
        // Growing over the last iterations, from a smallest value not 100
        // times below: diverging, not stagnating.
        assert!(matches!(
            history(&[10.0, 1.0, 2.5, 6.0, 15.0]).trend(),
            Some(Trend::Diverging { at: 1, .. })
        ));
        match history(&[1e3, 1e2, 1e1, 1.0 + 1e-9]).trend().unwrap() {
            Trend::Slow { rate, more } => {
                assert!((rate - 0.1).abs() < 1e-6);
                assert_eq!(more, 1);
            }
            t => panic!("{t:?}"),
        }
        let msg = Trend::Diverging {
            field: "temperature".into(),
            from: 1e-3,
            at: 4,
            to: 2.0,
        }
        .to_string();
        assert!(
            msg.contains("diverged") && msg.contains("iteration 5"),
            "{msg}"
        );
    }
}
