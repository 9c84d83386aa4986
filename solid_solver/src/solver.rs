//! The time stepper: a monolithic thermo-elastic step, factorised once and
//! reused, with the committed state at t_n as the checkpoint.
//!
//! One step solves displacement and temperature at t_{n+1} together (the
//! thermal stress and the thermo-elastic heating couple them both ways):
//!
//! ```text
//! [ c_m M + K        G        ] [d]   [ F + G T0 + M (c_m (d_n + dt v_n) + (1/(2 beta) - 1) a_n) ]
//! [ -T0 c_v G^T   M_T/dt + K_T ] [T] = [ Q + M_T T_n / dt + T0 G^T (w_n - c_v d_n)               ]
//! ```
//!
//! with c_m = 1/(beta dt^2) and the Newmark velocity
//! v_{n+1} = c_v (d - d_n) + w_n, c_v = gamma/(beta dt),
//! w_n = (1 - gamma/beta) v_n + dt (1 - gamma/(2 beta)) a_n.
//! As written the matrix is not symmetric; multiplying the heat rows by
//! -1/(T0 c_v) makes it symmetric quasi-definite, which is factorised by
//! sparse LDLᵀ with a fill-reducing ordering (see [`SolidSolver::step_matrix`]).
//! The matrix depends only on dt: repeating a step with new loads costs two
//! triangular solves.

use tfsi_mesh::sparse::{
    csr_from_parts, csr_mul, csr_mul_transpose, ConstrainedSystem, Csr, DofPartition, FactorKind,
};
use tfsi_mesh::{CellKind, Expr, Mesh};

use crate::config::{Analysis, SolidConfig};
use crate::model::{body_force_vector, boundary_vector, Coefficients, Operators};
use crate::{wellposed, SolidError};
use tfsi_protocol::HeatBalance;

/// Loads from outside the solid's own config: the fluid's reaction force
/// (N, per displacement dof) and heat rate (W, per node).
#[derive(Debug, Clone, Default)]
pub struct ExternalLoads {
    pub force: Vec<f64>,
    pub heat: Vec<f64>,
}

/// The solution at one time.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    pub step: usize,
    /// s
    pub time: f64,
    /// m, interleaved per node
    pub displacement: Vec<f64>,
    /// m/s
    pub velocity: Vec<f64>,
    /// m/s^2
    pub acceleration: Vec<f64>,
    /// K
    pub temperature: Vec<f64>,
}

/// How the step matrix is factorised.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepFactorization {
    /// The default: heat rows scaled to make the matrix symmetric
    /// quasi-definite, LDLᵀ with AMD ordering (LU if LDLᵀ meets a zero
    /// pivot); steady: Cholesky of diag(K, K_T) and block back-substitution.
    SymmetricLdlt,
    /// The non-symmetric matrix with balanced heat rows, sparse LU: the
    /// reference the symmetric path is tested against.
    Lu,
}

/// Resolved boundary data: facets and the expressions on them.
struct BoundaryLoad {
    facets: Vec<(CellKind, Vec<usize>)>,
    values: Vec<Expr>,
}

pub struct SolidSolver {
    mesh: Mesh,
    config: SolidConfig,
    coefficients: Coefficients,
    operators: Operators,
    /// Prescribed dofs and, in `partition.fixed` order, (node, expression).
    partition: DofPartition,
    prescribed: Vec<(usize, Expr)>,
    tractions: Vec<BoundaryLoad>,
    heat_fluxes: Vec<BoundaryLoad>,
    /// The factorised step matrix and the dt it was built for.
    system: Option<(f64, ConstrainedSystem)>,
    /// How many times the step matrix was factorised (reuse is the point).
    factorizations: usize,
    step_factorization: StepFactorization,
    heat_row_scale: f64,
    committed: State,
    trial: Option<State>,
    /// The heat balance of the last solved step.
    heat: HeatBalance,
    /// [lowest, highest] temperature data so far (K): the initial field and
    /// the prescribed temperatures.
    temperature_data: (f64, f64),
}

impl SolidSolver {
    pub fn new(config: SolidConfig, mesh: Mesh) -> Result<Self, SolidError> {
        config.validate()?;
        let dim = mesh.dim;
        let n = mesh.n_points();
        let check_len = |key: &str, len: usize| -> Result<(), SolidError> {
            if len != 0 && len != dim {
                return Err(SolidError::Config(format!(
                    "`{key}` needs {dim} components for a {dim}D mesh, got {len}"
                )));
            }
            Ok(())
        };
        check_len(
            "body_force.value",
            config.body_force.as_ref().map_or(0, |b| b.value.len()),
        )?;
        check_len("initial.displacement", config.initial.displacement.len())?;
        check_len("initial.velocity", config.initial.velocity.len())?;

        let coefficients = effective_coefficients(&config)?;

        // Dirichlet data; a dof named twice takes the later value.
        let mut fixed: Vec<(usize, usize, Expr)> = Vec::new();
        let mut held: Vec<(usize, wellposed::Fixed)> = Vec::new();
        for (k, bc) in config.dirichlet.iter().enumerate() {
            let nodes = match (&bc.boundary, &bc.point) {
                (Some(name), _) => mesh
                    .boundary_nodes(name)
                    .map_err(|e| SolidError::Config(format!("`dirichlet[{k}].boundary`: {e}")))?,
                (None, Some(point)) => vec![wellposed::point_node(
                    &mesh,
                    &format!("dirichlet[{k}].point"),
                    point,
                )?],
                (None, None) => unreachable!("validated: a boundary or a point"),
            };
            let comps = [(0, &bc.x), (1, &bc.y), (2, &bc.z)];
            for (a, value) in comps {
                if let Some(e) = value {
                    if a >= dim {
                        return Err(SolidError::Config(format!(
                            "`dirichlet[{k}].z` given for a 2D mesh"
                        )));
                    }
                    fixed.extend(nodes.iter().map(|&p| (p * dim + a, p, e.clone())));
                    held.extend(
                        nodes
                            .iter()
                            .map(|&p| (p, wellposed::Fixed::Displacement(a))),
                    );
                }
            }
            if let Some(e) = &bc.temperature {
                fixed.extend(nodes.iter().map(|&p| (dim * n + p, p, e.clone())));
                held.extend(nodes.iter().map(|&p| (p, wellposed::Fixed::Temperature)));
            }
        }
        wellposed::check(&mesh, config.time.analysis, &held)?;
        let partition = DofPartition::new(
            (dim + 1) * n,
            &fixed.iter().map(|f| f.0).collect::<Vec<_>>(),
        );
        let mut prescribed: Vec<Option<(usize, Expr)>> = vec![None; partition.fixed.len()];
        for (dof, node, e) in fixed {
            let pos = partition.fixed_position(dof).expect("fixed dof");
            prescribed[pos] = Some((node, e));
        }
        let prescribed = prescribed.into_iter().map(|p| p.expect("set")).collect();

        let resolve = |what: &str, k: usize, name: &str, values: Vec<Expr>| {
            let facets = mesh
                .boundary_facets(name)
                .map_err(|e| SolidError::Config(format!("`{what}[{k}].boundary`: {e}")))?
                .into_iter()
                .map(|(kind, nodes)| (kind, nodes.to_vec()))
                .collect();
            Ok::<_, SolidError>(BoundaryLoad { facets, values })
        };
        let mut tractions = Vec::new();
        for (k, t) in config.traction.iter().enumerate() {
            if t.value.len() != dim {
                return Err(SolidError::Config(format!(
                    "`traction[{k}].value` needs {dim} components, got {}",
                    t.value.len()
                )));
            }
            tractions.push(resolve("traction", k, &t.boundary, t.value.clone())?);
        }
        let mut heat_fluxes = Vec::new();
        for (k, q) in config.heat_flux.iter().enumerate() {
            heat_fluxes.push(resolve("heat_flux", k, &q.boundary, vec![q.value.clone()])?);
        }

        let operators = Operators::assemble_with(&mesh, &coefficients, config.heat_capacity);
        let committed = initial_state(&config, &mesh);
        let mut solver = SolidSolver {
            mesh,
            config,
            coefficients,
            operators,
            partition,
            prescribed,
            tractions,
            heat_fluxes,
            system: None,
            factorizations: 0,
            step_factorization: StepFactorization::SymmetricLdlt,
            heat_row_scale: 1.0,
            temperature_data: (f64::INFINITY, f64::NEG_INFINITY),
            committed,
            trial: None,
            heat: HeatBalance::default(),
        };
        if solver.config.time.analysis == Analysis::Transient {
            solver.committed.acceleration = solver.initial_acceleration()?;
        }
        // A steady solve does not start from its initial field.
        let initial = match solver.config.time.analysis {
            Analysis::Steady => Vec::new(),
            _ => solver.committed.temperature.clone(),
        };
        solver.widen_temperature_data(&initial, 0.0);
        Ok(solver)
    }

    /// Widen the temperature data bounds by `values` and the prescribed
    /// temperatures at time `t`.
    fn widen_temperature_data(&mut self, values: &[f64], t: f64) {
        let nd = self.mesh.dim * self.mesh.n_points();
        let prescribed = self
            .partition
            .fixed
            .iter()
            .zip(&self.prescribed)
            .filter(|(dof, _)| **dof >= nd)
            .map(|(_, (node, e))| e.eval(self.mesh.points[*node], t));
        let (lo, hi) = values
            .iter()
            .copied()
            .chain(prescribed)
            .fold(self.temperature_data, |(lo, hi), v| (lo.min(v), hi.max(v)));
        self.temperature_data = (lo, hi);
    }

    /// [lowest, highest] temperature of the data so far (K).
    pub fn temperature_data_bounds(&self) -> (f64, f64) {
        self.temperature_data
    }

    /// The heat balance of the last solved step (W, or W/m in 2D): stored =
    /// the capacity's rate 1ᵀ M_T (T - T_n) / dt, source = the
    /// thermo-elastic heating T0 ∫ beta div v, exchanged = the external heat
    /// load, boundary = what the prescribed temperatures and heat fluxes
    /// let in (the heat rows summed over all dofs: stored - source -
    /// exchanged, as conduction's rows sum to zero).
    pub fn heat_balance(&self) -> HeatBalance {
        self.heat
    }

    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    pub fn config(&self) -> &SolidConfig {
        &self.config
    }

    pub fn coefficients(&self) -> &Coefficients {
        &self.coefficients
    }

    pub fn operators(&self) -> &Operators {
        &self.operators
    }

    /// Number of factorisations of the step matrix so far.
    pub fn factorizations(&self) -> usize {
        self.factorizations
    }

    /// The committed state at t_n (the checkpoint).
    pub fn state(&self) -> &State {
        &self.committed
    }

    /// The last solved, not yet committed, state at t_{n+1}.
    pub fn trial(&self) -> Option<&State> {
        self.trial.as_ref()
    }

    /// Save the committed state (for callers that keep their own checkpoints).
    pub fn checkpoint(&self) -> State {
        self.committed.clone()
    }

    /// Go back to a saved state; any trial solution is dropped.
    pub fn restore(&mut self, state: State) {
        self.committed = state;
        self.trial = None;
    }

    /// Accept the trial solution: t_{n+1} becomes the new t_n.
    pub fn commit(&mut self) -> Result<(), SolidError> {
        match self.trial.take() {
            Some(s) => {
                self.committed = s;
                Ok(())
            }
            None => Err(SolidError::Protocol(
                "commit requested but no step has been solved since the last commit".into(),
            )),
        }
    }

    /// Solve t_n -> t_n + dt from the committed state with the given
    /// external loads (empty vectors mean none). May be called again for
    /// the same step with new loads; only the trial state changes.
    pub fn solve_step(&mut self, dt: f64, loads: &ExternalLoads) -> Result<&State, SolidError> {
        let dim = self.mesh.dim;
        let n = self.mesh.n_points();
        let nd = dim * n;
        if !loads.force.is_empty() && loads.force.len() != nd {
            return Err(SolidError::Protocol(format!(
                "external force has {} entries, expected {nd} ({dim} per node)",
                loads.force.len()
            )));
        }
        if !loads.heat.is_empty() && loads.heat.len() != n {
            return Err(SolidError::Protocol(format!(
                "external heat rate has {} entries, expected {n} (one per node)",
                loads.heat.len()
            )));
        }
        self.ensure_system(dt)?;
        let time = &self.config.time;
        let (beta_n, gamma_n) = (time.newmark_beta, time.newmark_gamma);
        let analysis = time.analysis;
        let s = &self.committed;
        let t = s.time + dt;
        let t0 = self.coefficients.reference_temperature;
        let ops = &self.operators;

        // Momentum right-hand side.
        let mut rhs = vec![0.0; nd + n];
        let (f, q) = rhs.split_at_mut(nd);
        if !loads.force.is_empty() {
            f.copy_from_slice(&loads.force);
        }
        if let Some(b) = &self.config.body_force {
            body_force_vector(
                &self.mesh,
                self.coefficients.inertial_density,
                &b.value,
                t,
                f,
            );
        }
        for tr in &self.tractions {
            let facets: Vec<(CellKind, &[usize])> =
                tr.facets.iter().map(|(k, v)| (*k, v.as_slice())).collect();
            boundary_vector(&self.mesh, &facets, &tr.values, t, dim, 0, f);
        }
        let mut tmp_d = vec![0.0; nd];
        let t0_vec = vec![t0; n];
        csr_mul(&ops.thermal_stress, &t0_vec, &mut tmp_d);
        add(f, &tmp_d, 1.0);
        let c_m = 1.0 / (beta_n * dt * dt);
        let (c_v, w_n): (f64, Vec<f64>) = match analysis {
            Analysis::Transient => {
                let mut pred = vec![0.0; nd];
                for i in 0..nd {
                    pred[i] = c_m * (s.displacement[i] + dt * s.velocity[i])
                        + (0.5 / beta_n - 1.0) * s.acceleration[i];
                }
                csr_mul(&ops.mass, &pred, &mut tmp_d);
                add(f, &tmp_d, 1.0);
                let w = (0..nd)
                    .map(|i| {
                        (1.0 - gamma_n / beta_n) * s.velocity[i]
                            + dt * (1.0 - gamma_n / (2.0 * beta_n)) * s.acceleration[i]
                    })
                    .collect();
                (gamma_n / (beta_n * dt), w)
            }
            Analysis::QuasiStatic => (1.0 / dt, vec![0.0; nd]),
            Analysis::Steady => (0.0, vec![0.0; nd]),
        };

        // Heat right-hand side.
        if !loads.heat.is_empty() {
            q.copy_from_slice(&loads.heat);
        }
        for hf in &self.heat_fluxes {
            let facets: Vec<(CellKind, &[usize])> =
                hf.facets.iter().map(|(k, v)| (*k, v.as_slice())).collect();
            boundary_vector(&self.mesh, &facets, &hf.values, t, 1, 0, q);
        }
        let mut tmp_t = vec![0.0; n];
        if analysis != Analysis::Steady {
            csr_mul(&ops.heat_capacity, &s.temperature, &mut tmp_t);
            add(q, &tmp_t, 1.0 / dt);
            let rate: Vec<f64> = (0..nd).map(|i| w_n[i] - c_v * s.displacement[i]).collect();
            csr_mul_transpose(&ops.thermal_stress, &rate, &mut tmp_t);
            add(q, &tmp_t, t0);
        }
        for v in q.iter_mut() {
            *v *= self.heat_row_scale;
        }

        let g: Vec<f64> = self
            .prescribed
            .iter()
            .map(|(node, e)| e.eval(self.mesh.points[*node], t))
            .collect();
        let (_, system) = self.system.as_ref().expect("ensured above");
        let mut x = system.solve(&rhs, &g);
        if analysis == Analysis::Steady
            && self.step_factorization == StepFactorization::SymmetricLdlt
        {
            // Block back-substitution of [[K, G], [0, K_T]]: x holds the exact
            // T already; move G T to the momentum side and solve for d.
            csr_mul(&ops.thermal_stress, &x[nd..], &mut tmp_d);
            add(&mut rhs[..nd], &tmp_d, -1.0);
            x = system.solve(&rhs, &g);
        }
        if let Some(bad) = x.iter().position(|v| !v.is_finite()) {
            let field = if bad < nd {
                "displacement"
            } else {
                "temperature"
            };
            return Err(SolidError::Diverged {
                step: s.step + 1,
                time: t,
                field,
                hint: "the system may be singular: check that the Dirichlet conditions remove \
                       rigid-body motions and, in a steady analysis, fix the temperature somewhere",
            });
        }
        let (d, temperature) = (x[..nd].to_vec(), x[nd..].to_vec());
        let (velocity, acceleration) = match analysis {
            Analysis::Transient => {
                let mut a = vec![0.0; nd];
                let mut v = vec![0.0; nd];
                for i in 0..nd {
                    a[i] = c_m * (d[i] - s.displacement[i] - dt * s.velocity[i])
                        - (0.5 / beta_n - 1.0) * s.acceleration[i];
                    v[i] =
                        s.velocity[i] + dt * ((1.0 - gamma_n) * s.acceleration[i] + gamma_n * a[i]);
                }
                (v, a)
            }
            _ => {
                let v: Vec<f64> = (0..nd).map(|i| (d[i] - s.displacement[i]) / dt).collect();
                let a = (0..nd).map(|i| (v[i] - s.velocity[i]) / dt).collect();
                (v, a)
            }
        };
        let heat = self.step_heat_balance(dt, &temperature, &velocity, loads);
        self.heat = heat;
        self.widen_temperature_data(&[], t);
        let s = &self.committed;
        self.trial = Some(State {
            step: s.step + 1,
            time: t,
            displacement: d,
            velocity,
            acceleration,
            temperature,
        });
        Ok(self.trial.as_ref().expect("just set"))
    }

    fn step_heat_balance(
        &self,
        dt: f64,
        temperature: &[f64],
        velocity: &[f64],
        loads: &ExternalLoads,
    ) -> HeatBalance {
        if self.config.time.analysis == Analysis::Steady {
            let exchanged: f64 = loads.heat.iter().sum();
            return HeatBalance {
                stored: 0.0,
                boundary: -exchanged,
                source: 0.0,
                exchanged,
            };
        }
        let ops = &self.operators;
        let n = self.mesh.n_points();
        let change: Vec<f64> = temperature
            .iter()
            .zip(&self.committed.temperature)
            .map(|(a, b)| (a - b) / dt)
            .collect();
        let mut tmp = vec![0.0; n];
        csr_mul(&ops.heat_capacity, &change, &mut tmp);
        let stored: f64 = tmp.iter().sum();
        // 1ᵀ Gᵀ v = vᵀ (G 1): G 1 per displacement dof.
        let mut g1 = vec![0.0; velocity.len()];
        csr_mul(&ops.thermal_stress, &vec![1.0; n], &mut g1);
        let source = self.coefficients.reference_temperature
            * g1.iter().zip(velocity).map(|(a, b)| a * b).sum::<f64>();
        let exchanged: f64 = loads.heat.iter().sum();
        HeatBalance {
            stored,
            boundary: stored - source - exchanged,
            source,
            exchanged,
        }
    }

    /// Factorise the step matrix for `dt` unless it already is.
    fn ensure_system(&mut self, dt: f64) -> Result<(), SolidError> {
        if let Some((built, _)) = &self.system {
            if *built == dt {
                return Ok(());
            }
        }
        let (a, heat_row_scale) = self.step_matrix(dt);
        self.heat_row_scale = heat_row_scale;
        let steady = self.config.time.analysis == Analysis::Steady;
        let partition = self.partition.clone();
        let system = match (steady, self.step_factorization) {
            (true, StepFactorization::SymmetricLdlt) => {
                ConstrainedSystem::with_kind(&a, partition, FactorKind::Cholesky).map_err(|e| {
                    SolidError::Solve(format!(
                        "{e}: the steady elastic or conduction block is singular; check that \
                         the Dirichlet conditions remove rigid-body motions and fix the \
                         temperature somewhere"
                    ))
                })
            }
            (false, StepFactorization::SymmetricLdlt) => {
                ConstrainedSystem::symmetric_indefinite(&a, partition)
                    .map_err(|e| SolidError::Solve(e.to_string()))
            }
            (_, StepFactorization::Lu) => {
                ConstrainedSystem::with_kind(&a, partition, FactorKind::Lu)
                    .map_err(|e| SolidError::Solve(e.to_string()))
            }
        }?;
        self.system = Some((dt, system));
        self.factorizations += 1;
        Ok(())
    }

    /// The step matrix for `dt` on all dofs (before Dirichlet elimination)
    /// and the factor the heat rows were multiplied by.
    ///
    /// Transient and quasi-static, [`StepFactorization::SymmetricLdlt`]: the
    /// heat rows are multiplied by -1/(T0 c_v), which turns -T0 c_v Gᵀ into
    /// Gᵀ and the heat block into -(c_t M_T + K_T)/(T0 c_v):
    ///
    /// ```text
    /// [ c_m M + K             G                 ]
    /// [ Gᵀ        -(c_t M_T + K_T) / (T0 c_v)   ]
    /// ```
    ///
    /// symmetric quasi-definite (positive definite momentum block, negative
    /// definite heat block), so LDLᵀ exists for any symmetric ordering.
    /// Steady (c_v = 0): the heat rows do not see d, the system is block
    /// upper triangular; the matrix returned is its block diagonal
    /// diag(K, K_T), and `solve_step` applies G by block back-substitution
    /// (T first, then d), which is the exact solution of the monolithic system.
    /// [`StepFactorization::Lu`]: the heat rows are scaled to the size of the
    /// momentum rows and the non-symmetric matrix is returned as it is.
    pub fn step_matrix(&self, dt: f64) -> (Csr, f64) {
        let dim = self.mesh.dim;
        let n = self.mesh.n_points();
        let nd = dim * n;
        let time = &self.config.time;
        let t0 = self.coefficients.reference_temperature;
        let ops = &self.operators;
        let (c_m, c_v, c_t) = self.step_coefficients(dt);
        let steady = time.analysis == Analysis::Steady;
        let symmetric = self.step_factorization == StepFactorization::SymmetricLdlt;
        let heat_row_scale = if symmetric {
            if steady {
                1.0
            } else {
                -1.0 / (t0 * c_v)
            }
        } else {
            // Balance the heat rows against the momentum rows for pivoting.
            let momentum = diag_max(&ops.stiffness, 1.0).max(diag_max(&ops.mass, c_m));
            let heat = diag_max(&ops.conduction, 1.0).max(diag_max(&ops.heat_capacity, c_t));
            if heat > 0.0 {
                momentum / heat
            } else {
                1.0
            }
        };
        let s = heat_row_scale;
        // Coefficient of Gᵀ in the (scaled) heat rows; exactly 1 when symmetric.
        let coupling_t = if symmetric {
            if steady {
                0.0
            } else {
                1.0
            }
        } else {
            -t0 * c_v * s
        };
        let coupling = if symmetric && steady { 0.0 } else { 1.0 };
        let gt = ops
            .thermal_stress
            .to_col_major()
            .expect("memory for the transposed thermal-stress matrix");
        let (mass, stiff) = (ops.mass.as_ref(), ops.stiffness.as_ref());
        let (cap, cond) = (ops.heat_capacity.as_ref(), ops.conduction.as_ref());
        let g = ops.thermal_stress.as_ref();
        let gt = gt.as_ref();
        let mut row_ptr = Vec::with_capacity(nd + n + 1);
        let nnz = stiff.val().len() + 2 * g.val().len() + cond.val().len();
        let mut col_idx = Vec::with_capacity(nnz);
        let mut values = Vec::with_capacity(nnz);
        row_ptr.push(0);
        // Rows of one operator: (column offset, scale, matrix); the assembled
        // operators of a pair share one pattern, so they are added entrywise.
        let pairs_share_pattern = mass.symbolic().row_ptr() == stiff.symbolic().row_ptr()
            && mass.symbolic().col_idx() == stiff.symbolic().col_idx()
            && cap.symbolic().row_ptr() == cond.symbolic().row_ptr()
            && cap.symbolic().col_idx() == cond.symbolic().col_idx();
        assert!(
            pairs_share_pattern,
            "operators are assembled on one node-graph pattern"
        );
        for r in 0..nd {
            let (sp, si) = (stiff.symbolic().row_ptr(), stiff.symbolic().col_idx());
            for k in sp[r]..sp[r + 1] {
                col_idx.push(si[k]);
                values.push(c_m * mass.val()[k] + stiff.val()[k]);
            }
            let (gp, gi) = (g.symbolic().row_ptr(), g.symbolic().col_idx());
            for k in gp[r]..gp[r + 1] {
                col_idx.push(nd + gi[k]);
                values.push(coupling * g.val()[k]);
            }
            row_ptr.push(col_idx.len());
        }
        for r in 0..n {
            // Row r of Gᵀ is column r of G.
            let (tp, ti) = (gt.symbolic().col_ptr(), gt.symbolic().row_idx());
            for k in tp[r]..tp[r + 1] {
                col_idx.push(ti[k]);
                values.push(coupling_t * gt.val()[k]);
            }
            let (cp, ci) = (cond.symbolic().row_ptr(), cond.symbolic().col_idx());
            for k in cp[r]..cp[r + 1] {
                col_idx.push(nd + ci[k]);
                values.push(s * (c_t * cap.val()[k] + cond.val()[k]));
            }
            row_ptr.push(col_idx.len());
        }
        (
            csr_from_parts(nd + n, nd + n, row_ptr, col_idx, values),
            heat_row_scale,
        )
    }

    /// (c_m, c_v, c_t): the factors of M, of d in the velocity, and of M_T.
    fn step_coefficients(&self, dt: f64) -> (f64, f64, f64) {
        let time = &self.config.time;
        match time.analysis {
            Analysis::Transient => (
                1.0 / (time.newmark_beta * dt * dt),
                time.newmark_gamma / (time.newmark_beta * dt),
                1.0 / dt,
            ),
            Analysis::QuasiStatic => (0.0, 1.0 / dt, 1.0 / dt),
            Analysis::Steady => (0.0, 0.0, 0.0),
        }
    }

    /// Choose how the step matrix is factorised (the next step refactorises).
    pub fn set_step_factorization(&mut self, kind: StepFactorization) {
        if kind != self.step_factorization {
            self.step_factorization = kind;
            self.system = None;
        }
    }

    /// The factorisation of the current step matrix, if one was built.
    pub fn factor_kind(&self) -> Option<FactorKind> {
        self.system.as_ref().map(|(_, s)| s.kind())
    }

    /// M a0 = F(0) - K d0 - G (T0 - T_ref) on the free displacement dofs.
    fn initial_acceleration(&self) -> Result<Vec<f64>, SolidError> {
        let dim = self.mesh.dim;
        let n = self.mesh.n_points();
        let nd = dim * n;
        let s = &self.committed;
        let ops = &self.operators;
        let mut r = vec![0.0; nd];
        if let Some(b) = &self.config.body_force {
            body_force_vector(
                &self.mesh,
                self.coefficients.inertial_density,
                &b.value,
                s.time,
                &mut r,
            );
        }
        for tr in &self.tractions {
            let facets: Vec<(CellKind, &[usize])> =
                tr.facets.iter().map(|(k, v)| (*k, v.as_slice())).collect();
            boundary_vector(&self.mesh, &facets, &tr.values, s.time, dim, 0, &mut r);
        }
        let mut tmp = vec![0.0; nd];
        csr_mul(&ops.stiffness, &s.displacement, &mut tmp);
        add(&mut r, &tmp, -1.0);
        let dt_field: Vec<f64> = s
            .temperature
            .iter()
            .map(|t| t - self.coefficients.reference_temperature)
            .collect();
        csr_mul(&ops.thermal_stress, &dt_field, &mut tmp);
        add(&mut r, &tmp, -1.0);
        let fixed: Vec<usize> = self
            .partition
            .fixed
            .iter()
            .copied()
            .filter(|&d| d < nd)
            .collect();
        let partition = DofPartition::new(nd, &fixed);
        let g = vec![0.0; partition.fixed.len()];
        let system = ConstrainedSystem::new(&ops.mass, partition, true)
            .map_err(|e| SolidError::Solve(format!("initial acceleration: {e}")))?;
        Ok(system.solve(&r, &g))
    }

    /// Kinetic energy 1/2 v^T M v of a state (J per unit thickness in 2D).
    pub fn kinetic_energy(&self, s: &State) -> f64 {
        0.5 * quadratic_form(&self.operators.mass, &s.velocity)
    }

    /// Strain energy 1/2 d^T K d of a state.
    pub fn strain_energy(&self, s: &State) -> f64 {
        0.5 * quadratic_form(&self.operators.stiffness, &s.displacement)
    }
}

/// max_r |s A_rr|.
fn diag_max(a: &Csr, s: f64) -> f64 {
    let a = a.as_ref();
    let (ptr, idx, val) = (a.symbolic().row_ptr(), a.symbolic().col_idx(), a.val());
    let mut m: f64 = 0.0;
    for r in 0..a.nrows() {
        for k in ptr[r]..ptr[r + 1] {
            if idx[k] == r {
                m = m.max((s * val[k]).abs());
            }
        }
    }
    m
}

fn quadratic_form(a: &Csr, x: &[f64]) -> f64 {
    let mut y = vec![0.0; x.len()];
    csr_mul(a, x, &mut y);
    x.iter().zip(&y).map(|(a, b)| a * b).sum()
}

fn add(y: &mut [f64], x: &[f64], s: f64) {
    for (a, b) in y.iter_mut().zip(x) {
        *a += s * b;
    }
}

/// Material coefficients with the optional fictitious-domain subtraction.
fn effective_coefficients(config: &SolidConfig) -> Result<Coefficients, SolidError> {
    let m = &config.material;
    let mut k = Coefficients::from_material(m);
    if let Some(o) = &config.overlap {
        if o.subtract_inertia {
            k.inertial_density = m.density - o.fluid_density;
        }
        if o.subtract_heat_capacity {
            k.heat_capacity = m.density * m.specific_heat - o.fluid_density * o.fluid_specific_heat;
        }
        if o.subtract_conduction {
            k.conductivity = m.thermal_conductivity - o.fluid_conductivity;
        }
        let dynamic = config.time.analysis == Analysis::Transient;
        let transient = config.time.analysis != Analysis::Steady;
        if (dynamic && k.inertial_density <= 0.0)
            || (transient && k.heat_capacity <= 0.0)
            || k.conductivity < 0.0
        {
            return Err(SolidError::Config(format!(
                "`overlap`: the correction leaves a non-positive solid coefficient \
                 (rho = {:.4e} kg/m^3, rho c = {:.4e} J/(m^3 K), k = {:.4e} W/(m K)); the solid \
                 must exceed the fluid in each subtracted property, or switch that subtraction off",
                k.inertial_density, k.heat_capacity, k.conductivity
            )));
        }
    }
    Ok(k)
}

/// d0, v0, T0 from the initial conditions (a0 is computed by the solver).
fn initial_state(config: &SolidConfig, mesh: &Mesh) -> State {
    let dim = mesh.dim;
    let n = mesh.n_points();
    let field = |exprs: &[Expr]| -> Vec<f64> {
        let mut v = vec![0.0; dim * n];
        if !exprs.is_empty() {
            for (p, x) in mesh.points.iter().enumerate() {
                for a in 0..dim {
                    v[p * dim + a] = exprs[a].eval(*x, 0.0);
                }
            }
        }
        v
    };
    let t_ref = config.material.reference_temperature;
    let temperature = mesh
        .points
        .iter()
        .map(|x| {
            config
                .initial
                .temperature
                .as_ref()
                .map_or(t_ref, |e| e.eval(*x, 0.0))
        })
        .collect();
    State {
        step: 0,
        time: 0.0,
        displacement: field(&config.initial.displacement),
        velocity: field(&config.initial.velocity),
        acceleration: vec![0.0; dim * n],
        temperature,
    }
}
