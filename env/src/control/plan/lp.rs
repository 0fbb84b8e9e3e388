//! The feasibility LP of one axis at a horizon `N`, condensed on the drive's
//! setpoint and built once for every horizon up to a largest one
//! (`docs/planning.md`, "The LP").
//!
//! The decision variables are the setpoints `w_1 … w_M` at the period
//! boundaries: with the drive's lag `c = e^{−dt/τ}` the reference of period
//! `k` is `u_k = (w_{k+1} − c w_k) / (1 − c)`, so the speed limit and the
//! setpoint's rate limit are rows of two entries each. The state at the
//! horizon of each rope model is an auxiliary vector `e_r`, tied to the
//! setpoints by `n` dense rows (the condensed response), and the success
//! set is imposed on `e_r` at the samples of the hold. A horizon `N < M`
//! leaves `w_{N+1} … w_M` free: nothing after the horizon depends on them,
//! so only the values of the dense rows change with `N` and Clarabel
//! updates them in place, keeping its symbolic factorisation.
//!
//! The drive's speed and rate limits are hard; every other row may be
//! violated by `σ` (per unit of its bound), which the LP minimises: `σ` is
//! the largest violation where positive and the smallest margin where
//! negative, so the LP is always feasible (the drive at rest satisfies the
//! hard rows), the solver never has to certify infeasibility near the
//! boundary, and `σ(N)` is a continuous measure the horizon search
//! interpolates. A horizon is feasible where `σ ≤ FEASIBILITY`. The force limits of a force
//! drive are added lazily: a solution whose force trajectory breaks a limit
//! gets that period's rows and is solved again (an exact cutting-plane
//! scheme: a point that satisfies every row is feasible for the whole LP).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, DVector};

use super::plant::{AxisPlant, EndSet, Share};

/// The largest violation of the conditions, per unit of their bounds, that
/// counts as none.
pub(crate) const FEASIBILITY: f64 = 1e-6;

/// The linear (time-varying) model of one rope length along the horizon:
/// `s_{k+1} = A_k s_k + B_k u_k + d_k`, and the rope length at each sample
/// (the end set's geometry).
#[derive(Debug, Clone)]
pub(crate) struct RopeModel {
    /// `(A_k, B_k, d_k)` of periods `0 … len − 1`.
    pub steps: Vec<(DMatrix<f64>, DVector<f64>, DVector<f64>)>,
    /// Rope length at samples `0 … len` [m].
    pub ropes: Vec<f64>,
    /// The state at sample 0.
    pub start: DVector<f64>,
}

/// The samples of the hold the end conditions are imposed at: every one of
/// the first second, then every half second. With the drive at rest the
/// set is invariant under the free swing (its amplitude and the suspension
/// point stay), so only the drive's decay after the last reference, within
/// about `2τ`, needs every sample.
pub(crate) fn hold_samples(hold: usize, dt: f64) -> Vec<usize> {
    let dense = (1.0 / dt).round() as usize;
    let sparse = (0.5 / dt).round().max(1.0) as usize;
    let mut samples: Vec<usize> = (0..=dense.min(hold)).chain((0..=hold).step_by(sparse)).chain(std::iter::once(hold)).collect();
    samples.sort_unstable();
    samples.dedup();
    samples
}

/// A sparse matrix's pattern in the order entries are pushed, with the
/// permutation into Clarabel's column-compressed order, so that the values
/// of every horizon are written in push order.
#[derive(Debug, Default)]
struct Pattern {
    rows: Vec<usize>,
    cols: Vec<usize>,
}

impl Pattern {
    fn push(&mut self, row: usize, col: usize) {
        self.rows.push(row);
        self.cols.push(col);
    }

    /// The matrix's column pointers and row indices, and for each pushed
    /// entry its index in the compressed values.
    fn compress(&self, rows: usize, cols: usize) -> (Vec<usize>, Vec<usize>, Vec<usize>) {
        let mut order: Vec<usize> = (0..self.rows.len()).collect();
        order.sort_unstable_by_key(|&i| (self.cols[i], self.rows[i]));
        let mut colptr = vec![0; cols + 1];
        for &c in &self.cols {
            colptr[c + 1] += 1;
        }
        for c in 0..cols {
            colptr[c + 1] += colptr[c];
        }
        let rowval: Vec<usize> = order.iter().map(|&i| self.rows[i]).collect();
        let mut position = vec![0; self.rows.len()];
        for (k, &i) in order.iter().enumerate() {
            position[i] = k;
        }
        debug_assert!(rowval.iter().all(|&r| r < rows));
        (colptr, rowval, position)
    }
}

/// A force row added at period `k` of the told rope: its coefficients on
/// `w_1 … w_k` and its constant, per unit of the force limit.
#[derive(Debug, Clone)]
struct Cut {
    period: usize,
    coefficients: Vec<f64>,
    constant: f64,
}

/// The LP of one axis for horizons up to `max_horizon`.
pub(crate) struct HorizonLp {
    plant: AxisPlant,
    share: Share,
    /// The told rope first (its rows carry the drive's limits), then the band.
    models: Vec<RopeModel>,
    max_horizon: usize,
    samples: Vec<usize>,
    lag: f64,
    cuts: Vec<Cut>,
    /// Whether the speed limit against the move's direction has its rows
    /// (added, like the force rows, once a solution breaks it).
    reverse_speed: bool,
    solver: Option<Built>,
    /// LPs solved.
    pub solves: usize,
    /// Solves that ended without a solution (counted as infeasible).
    pub failures: usize,
}

/// The solver of the current pattern and what writes its values.
struct Built {
    solver: DefaultSolver<f64>,
    position: Vec<usize>,
    nnz: usize,
    variables: usize,
}

/// A solution at one horizon: the references of its periods [m/s].
pub(crate) type References = Vec<f64>;

/// What a solve at one horizon found.
#[derive(Debug, Clone)]
pub(crate) struct Outcome {
    /// The least largest violation of the success set's rows (negative: the
    /// largest smallest margin).
    pub sigma: f64,
    /// The references, where the horizon is feasible.
    pub references: Option<References>,
}

impl HorizonLp {
    /// The LP of `plant` over `models` (the told rope first) for horizons up
    /// to `max_horizon`, each model holding at least `max_horizon + hold`
    /// periods.
    pub(crate) fn new(plant: AxisPlant, share: Share, models: Vec<RopeModel>, max_horizon: usize, hold: usize, dt: f64) -> Self {
        let lag = (-dt / plant.lag).exp();
        let reverse_speed = plant.distance == 0.0;
        Self {
            plant,
            share,
            models,
            max_horizon,
            samples: hold_samples(hold, dt),
            lag,
            cuts: vec![],
            reverse_speed,
            solver: None,
            solves: 0,
            failures: 0,
        }
    }

    /// The largest horizon this LP plans.
    pub(crate) fn max_horizon(&self) -> usize {
        self.max_horizon
    }

    /// Solves at `horizon` (at most the LP's largest): the least violation
    /// `σ` of the success set and, where it is within [`FEASIBILITY`], the
    /// plan's references. A solve the solver does not finish counts as
    /// infinitely violated ([`HorizonLp::failures`]).
    pub(crate) fn solve(&mut self, horizon: usize) -> Outcome {
        debug_assert!(horizon <= self.max_horizon);
        loop {
            let (sigma, w) = self.least_violation(horizon);
            let Some(w) = w else { return Outcome { sigma, references: None } };
            if !self.reverse_speed && self.breaks_reverse_speed(&w) {
                self.reverse_speed = true;
                self.solver = None;
                continue;
            }
            let references = self.references(&w, horizon);
            if !self.add_force_cuts(&references, horizon) {
                return Outcome { sigma, references: Some(references) };
            }
        }
    }

    /// Solves at `horizon`: `σ`, and the setpoints `w_0 … w_N` where `σ ≤ FEASIBILITY`.
    fn least_violation(&mut self, horizon: usize) -> (f64, Option<Vec<f64>>) {
        let (values, b) = self.values(horizon);
        match self.solver.as_mut() {
            None => self.solver = Some(self.build(&values, &b)),
            Some(built) => {
                let mut nz = vec![0.0; built.nnz];
                for (i, &p) in built.position.iter().enumerate() {
                    nz[p] = values[i];
                }
                // The pattern is the one the solver was built with, so the
                // updates cannot fail; should they, the solver is rebuilt.
                if built.solver.update_A(&nz).is_err() || built.solver.update_b(&b).is_err() {
                    self.solver = Some(self.build(&values, &b));
                }
            }
        }
        let Some(built) = self.solver.as_mut() else { return (f64::INFINITY, None) };
        built.solver.solve();
        self.solves += 1;
        let solution = &built.solver.solution;
        let sigma = solution.x[built.variables - 1];
        match solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved if sigma <= FEASIBILITY => {
                let w0 = self.models[0].start[self.plant.setpoint()];
                (sigma, Some(std::iter::once(w0).chain(solution.x[..horizon].iter().copied()).collect()))
            }
            SolverStatus::Solved | SolverStatus::AlmostSolved => (sigma, None),
            _ => {
                self.failures += 1;
                (f64::INFINITY, None)
            }
        }
    }

    /// Whether a reference runs against the move faster than the speed limit.
    fn breaks_reverse_speed(&self, w: &[f64]) -> bool {
        let (c, v) = (self.lag, self.plant.max_speed * (1.0 + FEASIBILITY));
        let direction = self.plant.distance.signum();
        w.windows(2).any(|pair| -direction * (pair[1] - c * pair[0]) / (1.0 - c) > v)
    }

    /// The references `u_k = (w_{k+1} − c w_k) / (1 − c)`, within the speed
    /// limit (the interior point leaves them a rounding error inside).
    fn references(&self, w: &[f64], horizon: usize) -> References {
        let (c, v) = (self.lag, self.plant.max_speed);
        (0..horizon).map(|k| ((w[k + 1] - c * w[k]) / (1.0 - c)).clamp(-v, v)).collect()
    }

    /// Checks the told rope's force at every period of the plan; adds the
    /// rows of the periods whose force breaks the limit and returns whether
    /// it added any.
    fn add_force_cuts(&mut self, references: &[f64], horizon: usize) -> bool {
        let Some(f) = self.plant.force_row() else { return false };
        let limit = self.plant.max_force / self.plant.base_mass;
        let model = &self.models[0];
        let mut s = model.start.clone();
        let mut broken = vec![];
        for (k, u) in references.iter().enumerate() {
            if (f.dot(&s) / limit).abs() > 1.0 + FEASIBILITY && !self.cuts.iter().any(|c| c.period == k) {
                broken.push(k);
            }
            let (a, b, d) = &model.steps[k];
            s = a * &s + b * *u + d;
        }
        debug_assert!(references.len() == horizon);
        if broken.is_empty() {
            return false;
        }
        for k in broken {
            let cut = self.cut(k, &f, limit);
            self.cuts.push(cut);
        }
        // A new pattern: the next solve builds its solver again.
        self.solver = None;
        true
    }

    /// The force row at period `k`: `f · s_k / limit` as a function of the
    /// setpoints `w_1 … w_k`.
    fn cut(&self, k: usize, f: &DVector<f64>, limit: f64) -> Cut {
        let model = &self.models[0];
        let (response, constant) = self.response(model, k);
        let coefficients = (0..k).map(|j| f.dot(&response.column(j)) / limit).collect();
        Cut { period: k, coefficients, constant: f.dot(&constant) / limit }
    }

    /// The state at sample `n` of `model` as `R w + c`, `w = (w_1 … w_n)`:
    /// `R` (states × n) and `c`.
    fn response(&self, model: &RopeModel, n: usize) -> (DMatrix<f64>, DVector<f64>) {
        let states = model.start.len();
        let c = self.lag;
        // Backward: Γ_k = Φ(n, k+1) B_k, constant Φ(n, 0) s_0 + Σ Φ(n, k+1) d_k.
        let mut gamma = DMatrix::zeros(states, n + 1);
        let mut q = DMatrix::identity(states, states);
        let mut constant = DVector::zeros(states);
        for k in (0..n).rev() {
            let (a, b, d) = &model.steps[k];
            gamma.set_column(k, &(&q * b));
            constant += &q * d;
            q = &q * a;
        }
        constant += &q * &model.start;
        // u_k = (w_{k+1} − c w_k) / (1 − c): w_j (1 ≤ j ≤ n) enters u_{j−1}
        // and u_j; w_0 (the drive's setpoint now) is a constant.
        let scale = 1.0 / (1.0 - c);
        let mut response = DMatrix::zeros(states, n);
        for j in 1..=n {
            let column = (gamma.column(j - 1) - gamma.column(j) * c) * scale;
            response.set_column(j - 1, &column);
        }
        let w0 = model.start[self.plant.setpoint()];
        constant -= gamma.column(0) * (c * scale * w0);
        (response, constant)
    }

    /// Number of variables: `w_1 … w_M`, each model's `e` and auxiliaries, `σ`.
    fn layout(&self) -> (Vec<usize>, usize) {
        let mut offsets = vec![];
        let mut next = self.max_horizon;
        let aux = self.end_set(0, 0).aux;
        for model in &self.models {
            offsets.push(next);
            next += model.start.len() + aux;
        }
        (offsets, next + 1)
    }

    fn end_set(&self, model: usize, sample: usize) -> EndSet {
        let m = &self.models[model];
        self.plant.end_set(m.ropes[sample.min(m.ropes.len() - 1)], &self.share)
    }

    /// The matrix values (in push order) and right-hand side at `horizon`;
    /// [`Self::build`] pushes the pattern in the same order.
    fn values(&self, horizon: usize) -> (Vec<f64>, Vec<f64>) {
        let mut lp = Rows::default();
        self.rows(horizon, &mut lp);
        (lp.values, lp.b)
    }

    fn build(&self, values: &[f64], b: &[f64]) -> Built {
        let mut lp = Rows::default();
        self.rows(self.max_horizon, &mut lp);
        let (_, variables) = self.layout();
        let (colptr, rowval, position) = lp.pattern.compress(lp.b.len(), variables);
        let mut nz = vec![0.0; position.len()];
        for (i, &p) in position.iter().enumerate() {
            nz[p] = values[i];
        }
        let a = CscMatrix::new(lp.b.len(), variables, colptr, rowval, nz);
        let p = CscMatrix::zeros((variables, variables));
        let mut q = vec![0.0; variables];
        q[variables - 1] = 1.0;
        let solver = DefaultSolver::new(&p, &q, &a, b, &lp.cones(), settings()).ok();
        // The data are finite and the cones fit the rows by construction.
        let solver = solver.unwrap_or_else(|| unreachable!("a well-formed LP"));
        Built { solver, position, nnz: lp.values.len(), variables }
    }

    /// Pushes every row at `horizon`: the equalities first, then the
    /// inequalities; entries whose value is zero at this horizon are still
    /// pushed, so the pattern is the same at every horizon.
    fn rows(&self, horizon: usize, lp: &mut Rows) {
        let (offsets, variables) = self.layout();
        let sigma = variables - 1;
        let m = self.max_horizon;
        let c = self.lag;
        let setpoint = self.plant.setpoint();
        // e_r − R_r w = c_r.
        for (r, model) in self.models.iter().enumerate() {
            let (response, constant) = self.response(model, horizon);
            for i in 0..model.start.len() {
                let row = lp.next(Kind::Equality);
                lp.entry(row, offsets[r] + i, 1.0);
                for j in 0..m {
                    lp.entry(row, j, if j < horizon { -response[(i, j)] } else { 0.0 });
                }
                lp.b.push(constant[i]);
            }
        }
        // The speed limit, |w_{k+1} − c w_k| ≤ (1 − c) v_max (hard), and the
        // setpoint's rate, |w_{k+1} − w_k| ≤ (1 − c) τ a_max.
        let w0 = self.models[0].start[setpoint];
        let speed = (1.0 - c) * self.plant.max_speed;
        let rate = (1.0 - c) * self.plant.lag * self.plant.max_accel;
        // Against the move, only once a solution needed them.
        let direction = if self.plant.distance < 0.0 { -1.0 } else { 1.0 };
        for k in 0..m {
            for sign in [1.0, -1.0] {
                if self.reverse_speed || sign == direction {
                    let row = lp.next(Kind::Linear);
                    lp.entry(row, k, sign);
                    if k > 0 {
                        lp.entry(row, k - 1, -sign * c);
                    }
                    lp.b.push(speed + if k == 0 { sign * c * w0 } else { 0.0 });
                }
                let row = lp.next(Kind::Linear);
                lp.entry(row, k, sign / rate);
                if k > 0 {
                    lp.entry(row, k - 1, -sign / rate);
                }
                lp.b.push(1.0 + if k == 0 { sign * w0 / rate } else { 0.0 });
            }
        }
        // The success set on e_r at the hold's samples.
        let force = self.plant.force_row();
        let force_limit = self.plant.max_force / self.plant.base_mass;
        for (r, model) in self.models.iter().enumerate() {
            let n = model.start.len();
            let (hold, drift) = self.hold(model, horizon);
            let mut aux = 0;
            for (&sample, (phi, h)) in self.samples.iter().zip(hold.iter().zip(&drift)) {
                let set = self.end_set(r, horizon + sample);
                aux = set.aux;
                let mut rows: Vec<(DVector<f64>, Vec<f64>, f64)> =
                    set.rows.into_iter().map(|row| (row.state, row.aux, row.bound)).collect();
                if r == 0 {
                    // The drive's force during the hold.
                    if let Some(f) = &force {
                        for sign in [1.0, -1.0] {
                            rows.push((f * (sign / force_limit), vec![], 1.0));
                        }
                    }
                }
                // A row on the sample's state s = Φ e + h: Φᵀ row on e, the
                // drift to the right-hand side.
                for (state, aux_row, bound) in rows {
                    let row = lp.next(Kind::Linear);
                    let on_e = phi.transpose() * &state;
                    for i in 0..n {
                        lp.entry(row, offsets[r] + i, on_e[i]);
                    }
                    for (i, v) in aux_row.iter().enumerate() {
                        lp.entry(row, offsets[r] + n + i, *v);
                    }
                    lp.entry(row, sigma, -1.0);
                    lp.b.push(bound - state.dot(h));
                }
                // ‖(p · s, q · s)‖ ≤ t: the cone's slack (t, p · s, q · s) = b − A x.
                for cone in &set.cones {
                    let row = lp.next(Kind::Cone);
                    lp.entry(row, offsets[r] + n + cone.aux, -1.0);
                    lp.b.push(0.0);
                    for point in &cone.point {
                        let row = lp.next(Kind::ConeRest);
                        let on_e = phi.transpose() * point;
                        for i in 0..n {
                            lp.entry(row, offsets[r] + i, -on_e[i]);
                        }
                        lp.b.push(point.dot(h));
                    }
                }
            }
            let set = self.end_set(r, horizon);
            for row in set.global {
                let index = lp.next(Kind::Linear);
                for (i, v) in row.aux.iter().enumerate() {
                    lp.entry(index, offsets[r] + n + i, *v);
                }
                lp.entry(index, sigma, -1.0);
                lp.b.push(row.bound);
            }
            if r == 0 {
                // The setpoint's rate as the references stop: |w_N| ≤ τ a_max.
                for sign in [1.0, -1.0] {
                    let index = lp.next(Kind::Linear);
                    lp.entry(index, offsets[r] + setpoint, sign / (self.plant.lag * self.plant.max_accel));
                    lp.entry(index, sigma, -1.0);
                    lp.b.push(1.0);
                }
            }
            debug_assert!(aux == set.aux);
        }
        // The force rows of the periods that broke the limit before.
        for cut in &self.cuts {
            let active = cut.period < horizon;
            for sign in [1.0, -1.0] {
                let row = lp.next(Kind::Linear);
                for (j, v) in cut.coefficients.iter().enumerate() {
                    lp.entry(row, j, if active { sign * v } else { 0.0 });
                }
                lp.entry(row, sigma, -1.0);
                lp.b.push(if active { 1.0 - sign * cut.constant } else { 1.0 });
            }
        }
    }

    /// The hold's transition matrices `Φ(N + j, N)` at the hold samples and
    /// the drift the model's offsets add to them.
    fn hold(&self, model: &RopeModel, horizon: usize) -> (Vec<DMatrix<f64>>, Vec<DVector<f64>>) {
        let n = model.start.len();
        let mut phi = DMatrix::identity(n, n);
        let mut drift = DVector::zeros(n);
        let (mut matrices, mut drifts) = (vec![], vec![]);
        let last = *self.samples.last().unwrap_or(&0);
        for j in 0..=last {
            if self.samples.contains(&j) {
                matrices.push(phi.clone());
                drifts.push(drift.clone());
            }
            let (a, _, d) = &model.steps[(horizon + j).min(model.steps.len() - 1)];
            phi = a * &phi;
            drift = a * &drift + d;
        }
        (matrices, drifts)
    }
}

/// Rows being pushed: the pattern, the values, the right-hand side and
/// each row's cone.
#[derive(Default)]
struct Rows {
    pattern: Pattern,
    values: Vec<f64>,
    b: Vec<f64>,
    kinds: Vec<Kind>,
}

/// The cone a row belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// `A x = b` (all equalities come first).
    Equality,
    /// `A x ≤ b`.
    Linear,
    /// The first row of a 3-dimensional second-order cone.
    Cone,
    /// The other rows of that cone.
    ConeRest,
}

impl Rows {
    fn next(&mut self, kind: Kind) -> usize {
        self.kinds.push(kind);
        self.b.len()
    }

    fn entry(&mut self, row: usize, col: usize, value: f64) {
        self.pattern.push(row, col);
        self.values.push(value);
    }

    /// Clarabel's cones in row order: runs of linear rows merged.
    fn cones(&self) -> Vec<SupportedConeT<f64>> {
        let mut cones: Vec<SupportedConeT<f64>> = vec![];
        for kind in &self.kinds {
            match (kind, cones.last_mut()) {
                (Kind::Equality, Some(SupportedConeT::ZeroConeT(k))) | (Kind::Linear, Some(SupportedConeT::NonnegativeConeT(k))) => *k += 1,
                (Kind::Equality, _) => cones.push(SupportedConeT::ZeroConeT(1)),
                (Kind::Linear, _) => cones.push(SupportedConeT::NonnegativeConeT(1)),
                (Kind::Cone, _) => cones.push(SupportedConeT::SecondOrderConeT(3)),
                (Kind::ConeRest, _) => {}
            }
        }
        cones
    }
}

/// Clarabel's settings for the planners' LPs: data updates allowed (no
/// presolve, structural zeros kept), quiet.
fn settings() -> DefaultSettings<f64> {
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .iterative_refinement_enable(false)
        .build();
    settings.unwrap_or_default()
}
