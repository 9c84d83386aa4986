//! The run's time steps: the nominal dt, the last step cut to land on the
//! end time, and what an unconverged step does (`[coupling] on_unconverged`).

use serde::Deserialize;

/// What the loop does with a step whose fixed point did not converge in
/// `max_iterations`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum UnconvergedPolicy {
    /// End the run with an error naming the step, the field and its
    /// residual (the record keeps every iteration).
    #[default]
    Abort,
    /// Accept the last iterate and go on; the summary and the exit status
    /// count such steps.
    Accept,
    /// Solve the step again with dt halved, down to `[run] min_dt`; dt grows
    /// back (doubling, up to `[run] dt`) after converged steps.
    ReduceDt,
}

/// Converged steps at a reduced dt before it is doubled again.
const STEPS_BEFORE_GROWTH: usize = 2;

/// Where the run is in time and which dt the next step takes.
#[derive(Debug, Clone)]
pub struct Schedule {
    end_time: f64,
    /// `[run] dt`: the largest step.
    nominal: f64,
    min_dt: f64,
    /// The dt the next step tries (at most `nominal`).
    dt: f64,
    time: f64,
    steps: u64,
    converged_at_dt: usize,
    /// Time and step count where the current dt began: times are
    /// anchor + k dt, so that ten steps of 0.1 s end at 1.0 s, not at
    /// 0.9999999999999999 s.
    anchor: (f64, u64),
}

/// One step to attempt.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepSlot {
    /// 1-based index of the step.
    pub step: u64,
    /// Start time, s.
    pub t: f64,
    pub dt: f64,
    /// End time, s: t + dt as the run counts it (the end time itself for
    /// the last step, anchor + k dt at a constant dt).
    pub t_end: f64,
}

impl Schedule {
    pub fn new(end_time: f64, dt: f64, min_dt: f64) -> Self {
        Schedule {
            end_time,
            nominal: dt,
            min_dt: min_dt.min(dt),
            dt,
            time: 0.0,
            steps: 0,
            converged_at_dt: 0,
            anchor: (0.0, 0),
        }
    }

    /// Steps of the nominal dt from 0 to the end time (the last one cut).
    pub fn nominal_steps(&self) -> usize {
        (self.end_time / self.nominal - 1e-9).ceil().max(1.0) as usize
    }

    /// The next step, or None at the end time. A remainder within a
    /// millionth of dt of dt is a whole step, so round-off in t neither
    /// leaves a sliver of a step nor changes dt by an ulp.
    pub fn next(&self) -> Option<StepSlot> {
        let remaining = self.end_time - self.time;
        if remaining <= 1e-9 * self.nominal {
            return None;
        }
        let dt = if (remaining - self.dt).abs() <= 1e-6 * self.dt || remaining > self.dt {
            self.dt
        } else {
            remaining
        };
        let step = self.steps + 1;
        let t_end = if (self.end_time - (self.time + dt)).abs() <= 1e-6 * dt {
            self.end_time
        } else if dt == self.dt {
            let (t0, k0) = self.anchor;
            t0 + (step - k0) as f64 * dt
        } else {
            self.time + dt
        };
        Some(StepSlot {
            step,
            t: self.time,
            dt,
            t_end,
        })
    }

    /// The step `slot` was committed: advance the clock, and after enough
    /// converged steps at a reduced dt, double it (up to the nominal dt).
    pub fn commit(&mut self, slot: StepSlot, converged: bool) {
        self.steps = slot.step;
        self.time = slot.t_end;
        if !converged {
            self.converged_at_dt = 0;
            return;
        }
        self.converged_at_dt += 1;
        if self.dt < self.nominal && self.converged_at_dt >= STEPS_BEFORE_GROWTH {
            self.set_dt((2.0 * self.dt).min(self.nominal));
        }
    }

    fn set_dt(&mut self, dt: f64) {
        self.dt = dt;
        self.converged_at_dt = 0;
        self.anchor = (self.time, self.steps);
    }

    /// Halve the dt of the failed `slot` for another attempt; None when
    /// that would go below `min_dt`.
    pub fn reduce(&mut self, slot: StepSlot) -> Option<f64> {
        let half = 0.5 * slot.dt;
        if half < self.min_dt * (1.0 - 1e-9) {
            return None;
        }
        self.set_dt(half);
        Some(half)
    }

    pub fn min_dt(&self) -> f64 {
        self.min_dt
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(s: &mut Schedule) -> Vec<StepSlot> {
        let mut out = Vec::new();
        while let Some(slot) = s.next() {
            s.commit(slot, true);
            out.push(slot);
            assert!(out.len() < 1000);
        }
        out
    }

    #[test]
    fn steps_land_on_the_end_time() {
        let slots = run(&mut Schedule::new(1.0, 0.3, 0.01));
        let dts: Vec<f64> = slots.iter().map(|s| s.dt).collect();
        assert_eq!(dts.len(), 4);
        assert!((dts[3] - 0.1).abs() < 1e-12, "{dts:?}");
        // dt larger than the end time: one step of end_time.
        let slots = run(&mut Schedule::new(1.0, 5.0, 0.1));
        assert_eq!(slots.len(), 1);
        assert_eq!(slots[0].dt, 1.0);
        // Ten steps of 0.1 to 1.0, each of exactly 0.1 and starting at k 0.1.
        let slots = run(&mut Schedule::new(1.0, 0.1, 0.1));
        assert_eq!(slots.len(), 10);
        for (k, s) in slots.iter().enumerate() {
            assert_eq!((s.t, s.dt), (k as f64 * 0.1, 0.1));
        }
        assert_eq!(Schedule::new(1.0, 0.1, 0.1).nominal_steps(), 10);
    }

    #[test]
    fn a_reduced_dt_halves_down_to_min_dt_and_grows_back() {
        let mut s = Schedule::new(1.0, 0.4, 0.1);
        let first = s.next().unwrap();
        assert_eq!(s.reduce(first), Some(0.2));
        assert_eq!(s.reduce(s.next().unwrap()), Some(0.1));
        assert_eq!(s.reduce(s.next().unwrap()), None, "below min_dt");
        // Two converged steps at 0.1, then 0.2, two more, then 0.4 again.
        let mut dts = Vec::new();
        while let Some(slot) = s.next() {
            dts.push(slot.dt);
            s.commit(slot, true);
        }
        let want = [0.1, 0.1, 0.2, 0.2, 0.4];
        assert_eq!(dts.len(), want.len(), "{dts:?}");
        for (got, want) in dts.iter().zip(want) {
            assert!((got - want).abs() < 1e-12, "{dts:?}");
        }
        let end: f64 = dts.iter().sum();
        assert!((end - 1.0).abs() < 1e-12);
    }
}
