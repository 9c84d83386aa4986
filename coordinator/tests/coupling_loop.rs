//! The coupling loop alone, with in-process model participants: what it
//! does with steps that converge, stall, diverge or fail.
//!
//! The model fluid follows the solid's transferred temperature T̃ and
//! reports a heat density κ (T̃ − T*); the model solid turns its heat load
//! Q = Bᵀ q back into T = T* + (λ / κ) Q / D (D the lumped overlap weights
//! of its nodes). One sweep is then the linear map
//! G(y) = T* + λ P (y − T*), with P = D⁻¹ Bᵀ W⁻¹ B a stochastic matrix
//! (eigenvalue 1 on constants): the fixed point is T*, the plain
//! iteration's contraction rate |λ|. λ grows with dt, as a transient
//! coupling's does, so a smaller dt can rescue a step.

use std::cell::Cell;
use std::rc::Rc;

use tfsi_coordinator::acceleration::AccelerationConfig;
use tfsi_coordinator::coupling::{
    Coupling, CouplingError, CouplingSettings, Peer, Positions, SolidState, UnconvergedPolicy,
};
use tfsi_coordinator::transfer::{FluidDomain, HeatDistribution, Transfer, TransferOptions};
use tfsi_mesh::generate::{rectangle, Shape};
use tfsi_protocol::{
    AdvanceRequest, AdvanceResponse, FieldData, Operation, ProtocolError, Status, Timings,
};

/// The fixed point at the end of a step: it moves by 1 K per second, so
/// every step starts off it.
fn t_star(req: &AdvanceRequest) -> f64 {
    350.0 + req.t + req.dt
}
const KAPPA: f64 = 1e3;

fn response(outputs: Vec<FieldData>) -> AdvanceResponse {
    AdvanceResponse {
        status: Status::Ok,
        outputs,
        timings: Timings::default(),
    }
}

fn input<'r>(req: &'r AdvanceRequest, name: &str) -> &'r [f64] {
    &req.inputs.iter().find(|f| f.name == name).unwrap().values
}

struct ModelFluid {
    n: usize,
    /// Fail (as a participant's solve does) when a target temperature
    /// leaves T* ± this.
    fail_beyond: f64,
}

impl Peer for ModelFluid {
    fn name(&self) -> &str {
        "fluid"
    }
    fn advance(&mut self, req: &AdvanceRequest) -> Result<AdvanceResponse, ProtocolError> {
        let target = input(req, "solid_temperature").to_vec();
        let weight = input(req, "penalty_weight");
        let t_star = t_star(req);
        if target
            .iter()
            .zip(weight)
            .any(|(t, w)| *w > 0.0 && (t - t_star).abs() > self.fail_beyond)
        {
            return Err(ProtocolError::Failed {
                participant: "fluid".into(),
                operation: Operation::Advance,
                message: "energy: no convergence (the model's limit)".into(),
            });
        }
        let q: Vec<f64> = target
            .iter()
            .zip(weight)
            .map(|(t, w)| if *w > 0.0 { KAPPA * (t - t_star) } else { 0.0 })
            .collect();
        Ok(response(vec![
            FieldData::new("velocity", 2, vec![0.0; 2 * self.n]),
            FieldData::new("temperature", 1, target),
            FieldData::new("penalty_heat_density", 1, q),
        ]))
    }
    fn commit(&mut self, _step: u64, _t: f64) -> Result<f64, ProtocolError> {
        Ok(0.0)
    }
}

struct ModelSolid {
    /// Σ_i B_ij per solid node.
    lumped: Vec<f64>,
    /// λ at dt = 1 s; λ(dt) = lambda_per_second * dt.
    lambda_per_second: f64,
    commits: Rc<Cell<usize>>,
}

impl Peer for ModelSolid {
    fn name(&self) -> &str {
        "solid"
    }
    fn advance(&mut self, req: &AdvanceRequest) -> Result<AdvanceResponse, ProtocolError> {
        let heat = input(req, "heat_rate");
        let lambda = self.lambda_per_second * req.dt;
        let t_star = t_star(req);
        let t: Vec<f64> = heat
            .iter()
            .zip(&self.lumped)
            .map(|(q, d)| t_star + lambda / KAPPA * q / d)
            .collect();
        let n = t.len();
        Ok(response(vec![
            FieldData::new("velocity", 2, vec![0.0; 2 * n]),
            FieldData::new("temperature", 1, t),
            FieldData::new("displacement", 2, vec![0.0; 2 * n]),
        ]))
    }
    fn commit(&mut self, _step: u64, _t: f64) -> Result<f64, ProtocolError> {
        self.commits.set(self.commits.get() + 1);
        Ok(0.0)
    }
}

struct Case {
    settings: CouplingSettings,
    lambda_per_second: f64,
    fail_beyond: f64,
}

impl Case {
    fn new(lambda_per_second: f64, acceleration: AccelerationConfig) -> Self {
        Case {
            settings: CouplingSettings {
                dim: 2,
                dt: 1.0,
                end_time: 3.0,
                min_dt: 1.0 / 16.0,
                on_unconverged: UnconvergedPolicy::default(),
                max_iterations: 30,
                tolerance: 1e-8,
                absolute_tolerance: 0.0,
                acceleration,
                penalty_relaxation_time: 1e-6,
                fluid_density: 1000.0,
                fluid_specific_heat: 4200.0,
                heat_distribution: HeatDistribution::default(),
                interface_heat: false,
                reference_temperature: 350.0,
                temperature_bounds_tolerance: None,
            },
            lambda_per_second,
            fail_beyond: f64::INFINITY,
        }
    }

    /// Run from a solid at T* + 1 K; the summary or the error, and the
    /// number of committed steps.
    fn run(
        &self,
    ) -> (
        Result<tfsi_coordinator::coupling::RunSummary, CouplingError>,
        usize,
        Vec<f64>,
    ) {
        let fluid_mesh = rectangle([0.0, 0.0], [1.0, 1.0], 4, 4, Shape::Quad).unwrap();
        let solid_mesh = rectangle([0.3, 0.3], [0.7, 0.7], 3, 3, Shape::Quad).unwrap();
        let transfer = Transfer::new(
            FluidDomain::Mesh(&fluid_mesh),
            &solid_mesh,
            TransferOptions::default(),
        )
        .unwrap();
        let n_solid = solid_mesh.n_points();
        // Bᵀ 1 = Σ_i B_ij.
        let lumped = transfer
            .backward(&vec![1.0; transfer.n_fluid_dofs()], 1)
            .unwrap();
        let commits = Rc::new(Cell::new(0));
        let mut fluid = ModelFluid {
            n: fluid_mesh.n_points(),
            fail_beyond: self.fail_beyond,
        };
        let mut solid = ModelSolid {
            lumped,
            lambda_per_second: self.lambda_per_second,
            commits: commits.clone(),
        };
        let mut coupling = Coupling {
            settings: self.settings.clone(),
            transfer,
            fluid: &mut fluid,
            solid: &mut solid,
            recorder: None,
            csv: None,
            positions: Positions::default(),
        };
        // Not uniform: a constant is P's eigenvector of eigenvalue 1, and
        // the other modes are what the iteration has to damp.
        let temperature: Vec<f64> = solid_mesh
            .points
            .iter()
            .map(|p| 350.0 + p[0] - 2.0 * p[1])
            .collect();
        let initial = SolidState {
            velocity: vec![0.0; 2 * n_solid],
            temperature,
            displacement: vec![0.0; 2 * n_solid],
        };
        let mut dts = Vec::new();
        let result = coupling.run(initial, |p| dts.push(p.dt));
        (result, commits.get(), dts)
    }
}

const CONSTANT: AccelerationConfig = AccelerationConfig::Constant { relaxation: 1.0 };

#[test]
fn a_diverging_step_aborts_the_run_by_default_naming_step_field_and_trend() {
    // λ = 1.5: the plain iteration diverges (P has eigenvalues near 1).
    let mut case = Case::new(1.5, CONSTANT);
    case.settings.max_iterations = 12;
    let (result, commits, _) = case.run();
    let e = result.unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(e, CouplingError::Unconverged { step: 1, .. }),
        "{msg}"
    );
    assert!(
        msg.contains("step 1")
            && msg.contains("temperature residual")
            && msg.contains("diverged")
            && msg.contains("12 iterations"),
        "{msg}"
    );
    assert_eq!(commits, 0, "nothing is committed");
}

#[test]
fn accept_goes_on_and_counts_the_unconverged_steps() {
    let mut case = Case::new(1.5, CONSTANT);
    case.settings.max_iterations = 3;
    case.settings.on_unconverged = UnconvergedPolicy::Accept;
    let (result, commits, _) = case.run();
    let summary = result.unwrap();
    assert_eq!((summary.steps, summary.unconverged_steps), (3, 3));
    assert_eq!(commits, 3);
    let last = summary.last.unwrap();
    assert!(!last.converged && last.flags.contains(&"unconverged".to_string()));
    // The rate it diverged at: λ times P's largest non-constant eigenvalue,
    // above 1.
    assert!(last.contraction > 1.0, "{}", last.contraction);
}

#[test]
fn an_accepted_state_below_absolute_zero_ends_the_run() {
    // Accepting a diverging iteration's states: by step 3 some node is
    // below 0 K.
    let mut case = Case::new(1.5, CONSTANT);
    case.settings.max_iterations = 5;
    case.settings.on_unconverged = UnconvergedPolicy::Accept;
    let (result, commits, _) = case.run();
    let e = result.unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(e, CouplingError::NegativeTemperature { .. })
            && msg.contains("below absolute zero"),
        "{msg}"
    );
    assert_eq!(commits, 2, "the steps before stay committed");
}

#[test]
fn reduce_dt_recovers_a_step_that_diverges_at_the_full_dt() {
    // λ(dt) = 1.5 dt: diverges at dt = 1 s, converges at 0.5 s (0.75).
    let mut case = Case::new(1.5, CONSTANT);
    case.settings.on_unconverged = UnconvergedPolicy::ReduceDt;
    case.settings.max_iterations = 200;
    let (result, commits, dts) = case.run();
    let summary = result.unwrap();
    // 0.5, 0.5 (two converged steps at the reduced dt), then 1.0 is tried
    // again (and fails), and so on: the end time is reached in 0.5 s steps.
    assert_eq!(summary.unconverged_steps, 0);
    let end: f64 = dts.iter().sum();
    assert!((end - 3.0).abs() < 1e-12, "{dts:?}");
    assert_eq!(dts, vec![0.5; 6]);
    // Steps 1, 3 and 5 first failed at dt = 1 s.
    assert_eq!(summary.retried_attempts, 3, "{summary:?}");
    assert_eq!(commits, 6);
}

#[test]
fn reduce_dt_stops_at_min_dt_with_the_cause() {
    // λ = 40 dt: still 2.5 at dt = 1/16.
    let mut case = Case::new(40.0, CONSTANT);
    case.settings.on_unconverged = UnconvergedPolicy::ReduceDt;
    case.settings.max_iterations = 8;
    let (result, commits, _) = case.run();
    let msg = result.unwrap_err().to_string();
    assert!(msg.contains("min_dt") && msg.contains("6.250e-2"), "{msg}");
    assert_eq!(commits, 0);
}

#[test]
fn a_participant_failing_in_a_diverging_step_is_reported_as_divergence() {
    let mut case = Case::new(1.5, CONSTANT);
    case.fail_beyond = 1e3;
    let (result, _, _) = case.run();
    let e = result.unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, CouplingError::Diverged { .. }), "{msg}");
    assert!(
        msg.contains("diverged") && msg.contains("grew from") && msg.contains("the model's limit"),
        "{msg}"
    );
}

#[test]
fn a_slow_contraction_under_the_tolerance_is_flagged_uncertain() {
    // Plain iteration at rate 0.995 from 1 K off: it meets 1e-8 relative
    // (3.5e-6 K) after about 1300 sweeps, each correction still 0.5 % of
    // what is left, so the error is about 200 times the last residual.
    let mut case = Case::new(0.995, CONSTANT);
    case.settings.max_iterations = 5000;
    case.settings.end_time = 1.0;
    let (result, _, _) = case.run();
    let summary = result.unwrap();
    let last = summary.last.unwrap();
    assert!(last.converged);
    assert!(last.contraction > 0.99, "{}", last.contraction);
    assert_eq!(last.flags, vec!["uncertain".to_string()]);
    assert_eq!(summary.uncertain_steps, 1);
    // IQN-ILS on the same map converges in a few sweeps and is not flagged.
    let case = Case::new(0.995, AccelerationConfig::default());
    let (result, _, _) = case.run();
    let last = result.unwrap().last.unwrap();
    assert!(last.converged && last.flags.is_empty(), "{last:?}");
    assert!(last.iterations < 20, "{}", last.iterations);
}
