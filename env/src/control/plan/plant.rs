//! One horizontal axis of a scenario as the planners see it: the pendulum
//! (or a hook block's double pendulum) under a speed-reference drive,
//! linearised about the hanging load (`docs/planning.md`, "The axis
//! model"), its exact discretisation under a zero-order hold, and the
//! axis' share of the task's success set as linear inequalities.
//!
//! States, in metres along the axis (the slew as an arc):
//! kinematic drive `(x, v, θ1, θ̇1[, θ2, θ̇2])`, force drive
//! `(x, v, w, z / m1, θ1, θ̇1[, θ2, θ̇2])`, with `w` the drive's shaped
//! setpoint and `z` its PI integrator; `θ1` is the swing at the rope's end
//! (the payload's, or the hook's), `θ2` the payload's below a hook block.

use nalgebra::{DMatrix, DVector};

use crate::task::AT_REST;

/// The share of the task's tolerances a plan may use: the nonlinear crane
/// (the slew's changing radius, its centrifugal and Coriolis terms) ends a
/// few per cent away from the linear model's end state.
pub(crate) const MARGIN: f64 = 0.9;
/// Points of the quarter ellipse between which the hook block's two mode
/// amplitudes share the swing tolerance (`docs/planning.md`, "Hook block").
const SHARE_CHORDS: usize = 4;

/// A hook block and its rigging on one axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Hook {
    /// Hook block mass `m_h` [kg].
    pub hook_mass: f64,
    /// Payload mass `m_p` [kg].
    pub payload_mass: f64,
    /// Rigging length `d` [m].
    pub rigging: f64,
}

/// One horizontal axis of one scenario, in metres along the axis.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct AxisPlant {
    /// A force drive (PI speed loop) or a kinematic one.
    pub force: bool,
    /// `τ` of the reference shaping [s].
    pub lag: f64,
    /// Top speed [m/s].
    pub max_speed: f64,
    /// Acceleration limit of the shaped reference [m/s²].
    pub max_accel: f64,
    /// Force limit of a force drive [N].
    pub max_force: f64,
    /// PI gains along the axis [N·s/m], [N/m].
    pub kp: f64,
    /// See `kp`.
    pub ki: f64,
    /// The axis' rigid mass without the suspended load, `m1` [kg].
    pub base_mass: f64,
    /// The suspended mass (payload and hook block) [kg].
    pub load: f64,
    /// [m/s²].
    pub gravity: f64,
    /// Target minus start [m].
    pub distance: f64,
    /// The hook block, if the load hangs below one.
    pub hook: Option<Hook>,
    /// The initial state (the swing the scenario starts with; drive at rest).
    pub start: DVector<f64>,
}

/// One period's discrete model: `s_{k+1} = A s_k + B u_k + E a_d`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Discrete {
    /// State transition.
    pub a: DMatrix<f64>,
    /// The reference's input [per m/s].
    pub b: DVector<f64>,
    /// A horizontal acceleration of the payload's input [per m/s²].
    pub e: DVector<f64>,
}

/// The axis' share of the success set: `tol / √2` of each 2-D tolerance
/// (the box inscribed in its disc), `MARGIN` of that and of the rest speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Share {
    /// Position tolerance of the payload [m].
    pub position: f64,
    /// Swing amplitude tolerance [rad].
    pub swing: f64,
    /// Rest speed [m/s].
    pub rest: f64,
}

/// A linear row on one sample's state and the end set's auxiliary
/// variables: `state · s + aux · t ≤ bound`, every row per unit of its
/// tolerance.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Row {
    /// Coefficients on the state.
    pub state: DVector<f64>,
    /// Coefficients on the auxiliary variables.
    pub aux: Vec<f64>,
    /// Right-hand side.
    pub bound: f64,
}

/// A swing amplitude bound at one sample: `‖(p · s, q · s)‖ ≤ t_aux`, a
/// second-order cone on the swing's phase point.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct AmplitudeCone {
    /// The auxiliary variable bounding the amplitude.
    pub aux: usize,
    /// The phase point's coordinates as rows on the state: the angle and
    /// the rate divided by the frequency.
    pub point: [DVector<f64>; 2],
}

/// The success set of one axis at one rope length: rows and cones imposed
/// at every sample of the hold on that sample's state and the auxiliary
/// variables (amplitude bounds, each `≥ 0`, shared by the samples), and
/// rows on the auxiliary variables alone.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct EndSet {
    /// Linear rows at each hold sample.
    pub rows: Vec<Row>,
    /// Amplitude cones at each hold sample.
    pub cones: Vec<AmplitudeCone>,
    /// Rows imposed once (their `state` is zero).
    pub global: Vec<Row>,
    /// Number of auxiliary variables.
    pub aux: usize,
}

impl AxisPlant {
    /// Number of states.
    pub(crate) fn states(&self) -> usize {
        2 + if self.force { 2 } else { 0 } + if self.hook.is_some() { 4 } else { 2 }
    }

    /// Index of the drive's shaped setpoint `w` (a kinematic axis' speed).
    pub(crate) fn setpoint(&self) -> usize {
        if self.force { 2 } else { 1 }
    }

    /// Index of the first swing state `θ1`.
    pub(crate) fn swing(&self) -> usize {
        if self.force { 4 } else { 2 }
    }

    /// The force row `f` with `f · s` the drive's force per unit of `m1`
    /// (force drives only).
    pub(crate) fn force_row(&self) -> Option<DVector<f64>> {
        self.force.then(|| {
            let mut f = DVector::zeros(self.states());
            let kp = self.kp / self.base_mass;
            f[1] = -kp;
            f[2] = kp;
            f[3] = 1.0;
            f
        })
    }

    /// `(A, B)` of `ṡ = A s + B u` at rope length `rope` [m] changing at
    /// `rope_rate` [m/s] (`docs/planning.md`, "The axis model").
    pub(crate) fn continuous(&self, rope: f64, rope_rate: f64) -> (DMatrix<f64>, DVector<f64>) {
        let n = self.states();
        let (g, l, tau) = (self.gravity, rope, self.lag);
        let mut a = DMatrix::zeros(n, n);
        let mut b = DVector::zeros(n);
        a[(0, 1)] = 1.0;
        // The axis' acceleration as a row on (s, u).
        let mut accel = DVector::zeros(n);
        let mut accel_u = 0.0;
        let w = self.setpoint();
        let t1 = self.swing();
        if self.force {
            // m1 ẍ = kp (w − ẋ) + z + m g θ1: the drive and the rope's pull
            // (the suspended weight along the rope's angle); the integrator
            // and the force are kept per unit of m1, so that every state is
            // of order one.
            let (kp, ki) = (self.kp / self.base_mass, self.ki / self.base_mass);
            accel[1] = -kp;
            accel[2] = kp;
            accel[3] = 1.0;
            accel[t1] = self.load * g / self.base_mass;
            a[(2, 2)] = -1.0 / tau;
            b[2] = 1.0 / tau;
            a[(3, 1)] = -ki;
            a[(3, 2)] = ki;
        } else {
            accel[w] = -1.0 / tau;
            accel_u = 1.0 / tau;
        }
        for j in 0..n {
            a[(1, j)] += accel[j];
        }
        b[1] += accel_u;
        a[(t1, t1 + 1)] = 1.0;
        // θ̈1 = −ẍ / l − (swing stiffness) − 2 l̇ θ̇1 / l: the suspension
        // point's acceleration and the hoist's Coriolis term (`docs/planning.md`).
        for j in 0..n {
            a[(t1 + 1, j)] -= accel[j] / l;
        }
        b[t1 + 1] -= accel_u / l;
        a[(t1 + 1, t1 + 1)] -= 2.0 * rope_rate / l;
        match self.hook {
            None => a[(t1 + 1, t1)] -= g / l,
            Some(hook) => {
                // The double pendulum of `docs/baselines.md`, "LQR" (absolute
                // angles: the payload's row has no suspension acceleration).
                let (mh, mp, d) = (hook.hook_mass, hook.payload_mass, hook.rigging);
                let m = mh + mp;
                a[(t1 + 1, t1)] -= m * g / (mh * l);
                a[(t1 + 1, t1 + 2)] += mp * g / (mh * l);
                a[(t1 + 2, t1 + 3)] = 1.0;
                a[(t1 + 3, t1)] = m * g / (mh * d);
                a[(t1 + 3, t1 + 2)] = -m * g / (mh * d);
            }
        }
        (a, b)
    }

    /// The zero-order-hold discretisation over `dt` [s]: the exponential of
    /// the augmented matrix `[[A, B, E], [0, 0, 0]] dt`, with `E` the input
    /// of a horizontal acceleration of the payload (a disturbance `a_d`:
    /// `θ̈1 += a_d / l`, the steady wind's drag per unit of mass, say).
    pub(crate) fn discrete(&self, rope: f64, rope_rate: f64, dt: f64) -> Discrete {
        let (a, b) = self.continuous(rope, rope_rate);
        let n = a.nrows();
        let mut augmented = DMatrix::zeros(n + 2, n + 2);
        augmented.view_mut((0, 0), (n, n)).copy_from(&(a * dt));
        augmented.view_mut((0, n), (n, 1)).copy_from(&(b * dt));
        augmented[(self.swing() + 1, n + 1)] = dt / rope;
        let phi = augmented.exp();
        Discrete {
            a: phi.view((0, 0), (n, n)).into_owned(),
            b: phi.view((0, n), (n, 1)).column(0).into_owned(),
            e: phi.view((0, n + 1), (n, 1)).column(0).into_owned(),
        }
    }

    /// The discrete models of `periods` periods along the rope lengths
    /// `ropes` at the period boundaries (held at the last): each period's
    /// model at its mean rope and rope rate. A fixed rope repeats the same
    /// exponential.
    pub(crate) fn along(&self, ropes: &[f64], dt: f64, periods: usize) -> Vec<Discrete> {
        let rope = |k: usize| ropes[k.min(ropes.len() - 1)];
        let mut out: Vec<Discrete> = Vec::with_capacity(periods);
        let mut last = (f64::NAN, f64::NAN);
        for k in 0..periods {
            let (l0, l1) = (rope(k), rope(k + 1));
            let key = (0.5 * (l0 + l1), (l1 - l0) / dt);
            let model = match out.last() {
                Some(previous) if key == last => previous.clone(),
                _ => self.discrete(key.0, key.1, dt),
            };
            last = key;
            out.push(model);
        }
        out
    }

    /// The axis' success set at rope length `rope` (`docs/planning.md`,
    /// "The success set"): the swing's amplitude `A` within the swing share,
    /// the drive at rest, and the suspension point within the position share
    /// less the payload's whole excursion, `|x − d| + l A ≤ P`, so that the
    /// payload stays in tolerance at every phase of the free swing.
    pub(crate) fn end_set(&self, rope: f64, share: &Share) -> EndSet {
        match self.hook {
            None => self.pendulum_end_set(rope, share),
            Some(hook) => self.hook_end_set(rope, &hook, share),
        }
    }

    /// A single pendulum: the amplitude `t ≥ √(θ² + (θ̇/ω)²)`.
    fn pendulum_end_set(&self, rope: f64, share: &Share) -> EndSet {
        let n = self.states();
        let t1 = self.swing();
        let omega = (self.gravity / rope).sqrt();
        let cones = vec![AmplitudeCone { aux: 0, point: [unit(n, t1), unit(n, t1 + 1) / omega] }];
        let mut rows = self.position_rows(&[rope], share).to_vec();
        rows.extend(self.rest_rows(share));
        let global = vec![Row { state: DVector::zeros(n), aux: vec![1.0 / share.swing], bound: 1.0 }];
        EndSet { rows, cones, global, aux: 1 }
    }

    /// A hook block: each mode's amplitude `t_i ≥ √(q_i² + (q̇_i/ω_i)²)`,
    /// sharing the swing share by the task's energy measure (`κ1 t1² +
    /// κ2 t2² ≤ S²`, by inner chords), and the payload's excursion
    /// `Σ p_i t_i`.
    fn hook_end_set(&self, rope: f64, hook: &Hook, share: &Share) -> EndSet {
        let n = self.states();
        let t1 = self.swing();
        let modes = Modes::new(hook, rope, self.gravity);
        let cones = modes
            .modes
            .iter()
            .enumerate()
            .map(|(i, mode)| {
                // q_i = row · (θ1, θ2), q̇_i likewise on the rates.
                let [c1, c2] = mode.coordinate;
                let mut angle = DVector::zeros(n);
                angle[t1] = c1;
                angle[t1 + 2] = c2;
                let mut rate = DVector::zeros(n);
                rate[t1 + 1] = c1 / mode.frequency;
                rate[t1 + 3] = c2 / mode.frequency;
                AmplitudeCone { aux: i, point: [angle, rate] }
            })
            .collect();
        let reach = [modes.modes[0].reach, modes.modes[1].reach];
        let mut rows = self.position_rows(&reach, share).to_vec();
        rows.extend(self.rest_rows(share));
        // The quarter ellipse κ1 t1² + κ2 t2² = S² through SHARE_CHORDS + 1
        // points; the chords between them bound its inner polygon.
        let radii: Vec<f64> = modes.modes.iter().map(|m| share.swing / m.weight.sqrt()).collect();
        let points: Vec<[f64; 2]> = (0..=SHARE_CHORDS)
            .map(|k| {
                let angle = std::f64::consts::FRAC_PI_2 * k as f64 / SHARE_CHORDS as f64;
                [radii[0] * angle.cos(), radii[1] * angle.sin()]
            })
            .collect();
        let global = points
            .windows(2)
            .map(|pair| {
                let ([x0, y0], [x1, y1]) = (pair[0], pair[1]);
                // The line through both points, normalised to bound 1.
                let (a, b) = (y1 - y0, x0 - x1);
                let c = a * x0 + b * y0;
                Row { state: DVector::zeros(n), aux: vec![a / c, b / c], bound: 1.0 }
            })
            .collect();
        EndSet { rows, cones, global, aux: 2 }
    }

    /// `±(x − d) + Σ reach_i t_i ≤ P`: the suspension point within the
    /// position share less the payload's excursion, `reach_i` [m] per unit
    /// of amplitude `t_i`.
    fn position_rows(&self, reach: &[f64], share: &Share) -> [Row; 2] {
        let offset = unit(self.states(), 0) / share.position;
        let aux: Vec<f64> = reach.iter().map(|r| r / share.position).collect();
        let d = self.distance / share.position;
        [Row { state: offset.clone(), aux: aux.clone(), bound: 1.0 + d }, Row { state: -offset, aux, bound: 1.0 - d }]
    }

    /// The drive at rest: `|v| ≤ rest`.
    fn rest_rows(&self, share: &Share) -> [Row; 2] {
        let speed = unit(self.states(), 1) / share.rest;
        [Row { state: speed.clone(), aux: vec![], bound: 1.0 }, Row { state: -speed, aux: vec![], bound: 1.0 }]
    }
}

impl Share {
    /// The share of one axis of the task's tolerances.
    pub(crate) fn of(position_tolerance: f64, swing_tolerance: f64, max_speed: f64) -> Self {
        let share = MARGIN / std::f64::consts::SQRT_2;
        Self { position: position_tolerance * share, swing: swing_tolerance * share, rest: AT_REST * MARGIN * max_speed }
    }
}

/// One of the double pendulum's modes.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Mode {
    /// `ω_i` [rad/s].
    frequency: f64,
    /// The row of the inverse of the mode-shape matrix: `q_i = row · (θ1, θ2)`.
    coordinate: [f64; 2],
    /// The payload's horizontal excursion per unit of the mode's amplitude,
    /// `|l φ1 + d φ2|` [m].
    reach: f64,
    /// `κ_i`: the task's squared amplitude per squared modal amplitude.
    weight: f64,
}

/// The double pendulum's two modes on a fixed support, from `M θ̈ + K θ = 0`
/// with `M = [[m l², m_p l d], [m_p l d, m_p d²]]`, `K = diag(m g l, m_p g d)`
/// (`docs/task.md`, "Swing amplitude with rigging").
struct Modes {
    modes: [Mode; 2],
}

impl Modes {
    fn new(hook: &Hook, rope: f64, gravity: f64) -> Self {
        let (mh, mp, l, d, g) = (hook.hook_mass, hook.payload_mass, rope, hook.rigging, gravity);
        let m = mh + mp;
        let (slow, fast) = crate::model::modes::pendulum_frequencies(mh, mp, l, d, g);
        let mass = nalgebra::Matrix2::new(m * l * l, mp * l * d, mp * l * d, mp * d * d);
        // Mode shapes from the first row of (K − ω² M) φ = 0, φ1 = 1.
        let shape = |w: f64| {
            let w2 = w * w;
            nalgebra::Vector2::new(1.0, (m * g * l - w2 * m * l * l) / (w2 * mp * l * d))
        };
        let shapes = [shape(slow), shape(fast)];
        let matrix = nalgebra::Matrix2::from_columns(&shapes);
        // The shapes are independent for every valid hook block (distinct
        // frequencies), so the inverse exists.
        let inverse = matrix.try_inverse().unwrap_or_else(nalgebra::Matrix2::identity);
        // The task's amplitude: θ² = 2E / (g C) with C of the slow mode
        // (`crate::task::rigged_amplitude`), E = ½ ω² A² φᵀ M φ per mode.
        let (c1, c2) = crate::model::modes::slow_mode_shape(mh, mp, l, d, g);
        let stiffness = (m * l * c1 * c1 + mp * d * c2 * c2) * (l + d) * (l + d) / ((l * c1 + d * c2) * (l * c1 + d * c2));
        let mode = |i: usize, w: f64| {
            let phi = shapes[i];
            Mode {
                frequency: w,
                coordinate: [inverse[(i, 0)], inverse[(i, 1)]],
                reach: (l * phi[0] + d * phi[1]).abs(),
                weight: w * w * phi.dot(&(mass * phi)) / (g * stiffness),
            }
        };
        Self { modes: [mode(0, slow), mode(1, fast)] }
    }
}

fn unit(n: usize, i: usize) -> DVector<f64> {
    let mut v = DVector::zeros(n);
    v[i] = 1.0;
    v
}
