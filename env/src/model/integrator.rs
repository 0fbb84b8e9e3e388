//! Fixed-step RK4 and the guards applied after every substep.
//!
//! The substep is not error-adaptive: its count per control period is a
//! function of the config and the step's start state alone (`sim.substeps`,
//! raised where the hook block's fast swing needs more, [`Mechanics::substeps`]),
//! so that every controller sees the same discretisation of the same states
//! (`docs/model.md`, "Integration and guards"). End stops and rope limits are applied after
//! each substep as perfectly inelastic stops of the driven axis; the impulse
//! acts on that axis only, so the generalised momentum of every free
//! coordinate (the swing, and force-driven axes) is conserved through the
//! impact: `M_UU Δq̇_U = −M_UK Δq̇_K`.

use nalgebra::{SMatrix, SVector};

use crate::error::Fault;
use crate::model::drive::{AxisOutput, DriveState};
use crate::model::dynamics::hook::{self, BETA2, BodyForces, HookState, HookTrig};
use crate::model::dynamics::{self, BETA, BETA_LIMIT, CraneState, L, R, SwingTrig};
use crate::model::params::{CraneParams, DriveKind};

/// A state RK4 integrates: sums and multiples, entry by entry, so that
/// the same numbers give the same bits however the state's parts are held.
pub(crate) trait Linear: Copy {
    /// `self + other`.
    fn plus(&self, other: &Self) -> Self;
    /// `c self`.
    fn times(&self, c: f64) -> Self;
}

impl Linear for DriveState {
    #[inline(always)]
    fn plus(&self, other: &Self) -> Self {
        let sum = |a: [f64; 3], b: [f64; 3]| [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
        DriveState { setpoint: sum(self.setpoint, other.setpoint), integral: sum(self.integral, other.integral) }
    }

    #[inline(always)]
    fn times(&self, c: f64) -> Self {
        DriveState { setpoint: self.setpoint.map(|v| v * c), integral: self.integral.map(|v| v * c) }
    }
}

/// The mechanics and the force drives' states (setpoints `w` and PI
/// integrators `z`), integrated together.
#[derive(Debug, Clone, Copy)]
struct Driven<M> {
    crane: M,
    drives: DriveState,
}

impl<M: Linear> Linear for Driven<M> {
    #[inline(always)]
    fn plus(&self, other: &Self) -> Self {
        Driven { crane: self.crane.plus(&other.crane), drives: self.drives.plus(&other.drives) }
    }

    #[inline(always)]
    fn times(&self, c: f64) -> Self {
        Driven { crane: self.crane.times(c), drives: self.drives.times(c) }
    }
}

/// One classical fourth-order Runge–Kutta step of `ẏ = f(y, known)` with
/// step `h`: `known` is what the caller knows of the state `f` is
/// evaluated at (`start`, of `y`, at the first stage; nothing after).
#[inline(always)]
pub(crate) fn rk4<Y: Linear, T>(y: &Y, start: Option<&T>, h: f64, f: impl Fn(&Y, Option<&T>) -> Y) -> Y {
    let k1 = f(y, start);
    let k2 = f(&y.plus(&k1.times(0.5 * h)), None);
    let k3 = f(&y.plus(&k2.times(0.5 * h)), None);
    let k4 = f(&y.plus(&k3.times(h)), None);
    y.plus(&k1.plus(&k2.plus(&k3).times(2.0)).plus(&k4).times(h / 6.0))
}

/// A mechanical state the integrator advances: the single pendulum's
/// [`CraneState`] (10 numbers) or the hook model's [`HookState`] (14). Each
/// has its own equations of motion, stops and domain; [`advance`] is the one
/// substep loop over both (monomorphised, so the single pendulum's path is
/// the code it was before the hook model existed).
pub trait Mechanics: Copy + std::fmt::Debug {
    /// Entries of `(q, q̇)`.
    const LEN: usize;
    /// A row of `simulate`'s output, `(q, q̇)`.
    type Row: Copy;

    /// `(q̇, q̈)` under axis inputs `u` and external forces on the bodies (see
    /// [`dynamics::accelerations_under`]).
    fn derivative(&self, params: &CraneParams, kinds: [DriveKind; 3], u: [f64; 3], forces: Option<&BodyForces>) -> Self;
    /// The rate of axis `axis` (0 slew, 1 trolley, 2 hoist).
    fn axis_rate(&self, axis: usize) -> f64;
    /// Applies the end stops and rope limits ([`apply_stops`]).
    fn stops(&mut self, params: &CraneParams, kinds: [DriveKind; 3]) -> StopEvents;
    /// Checks that the state is finite and inside the model's domain.
    fn check_domain(&self) -> Result<(), Fault>;
    /// RK4 substeps for a control period `dt` from this state: `fewest` (the
    /// config's `sim.substeps`) for the single pendulum, whose swing the
    /// config's validation resolves at the shortest rope; for the hook model
    /// as many more as its fast swing needs ([`hook::substeps`]).
    fn substeps(&self, params: &CraneParams, dt: f64, fewest: usize) -> usize;
    /// The state as a row of `simulate`'s output.
    fn row(&self) -> Self::Row;
}

/// What the env's integration needs of a [`Mechanics`] type beyond its
/// public face: RK4's arithmetic and the derivative with the swing's
/// trigonometry given.
pub(crate) trait Advance: Mechanics + Linear {
    /// Trigonometry of the state that a caller may have at hand: the single
    /// pendulum's [`SwingTrig`], the hook model's [`HookTrig`].
    type Trig: Copy;
    /// The state's [`Advance::Trig`].
    fn trig(&self) -> Self::Trig;
    /// [`Mechanics::derivative`] with the state's `trig` at hand (bit for
    /// bit the same).
    fn derivative_with(
        &self,
        trig: &Self::Trig,
        params: &CraneParams,
        kinds: [DriveKind; 3],
        u: [f64; 3],
        forces: Option<&BodyForces>,
    ) -> Self;
}

/// Implements [`Mechanics`] and [`Advance`] for a state `$state { q, qd }` of
/// `LEN` = `$len` entries: `$accelerations` its `q̈` (`$with` the same with
/// the state's `$trig`, computed by `$trig_of`, at hand), `$mass` its mass
/// matrix and bias, `$swing` the swing angles bounded by
/// [`BETA_LIMIT`]. One definition serves both models, so they share the
/// stops and the domain (only the numbers and the equations of motion
/// differ).
macro_rules! mechanics {
    ($state:ident, len: $len:literal, accelerations: $accelerations:path,
     trig: $trig:ty = $trig_of:expr, with: $with:path, mass: $mass:path, swing: [$($swing:expr),+],
     substeps: $substeps:expr) => {
        impl Mechanics for $state {
            const LEN: usize = $len;
            type Row = [f64; $len];

            #[inline(always)]
            fn derivative(&self, params: &CraneParams, kinds: [DriveKind; 3], u: [f64; 3], forces: Option<&BodyForces>) -> Self {
                $state { q: self.qd, qd: $accelerations(params, kinds, self, u, forces) }
            }

            #[inline(always)]
            fn axis_rate(&self, axis: usize) -> f64 {
                self.qd[axis]
            }

            #[inline(always)]
            fn stops(&mut self, params: &CraneParams, kinds: [DriveKind; 3]) -> StopEvents {
                let $state { q, qd } = self;
                clamp_stops(params, kinds, q, qd, |q, qd| $mass(params, &$state { q: *q, qd: *qd }).0)
            }

            #[inline(always)]
            fn check_domain(&self) -> Result<(), Fault> {
                check_coordinates(&self.q, &self.qd, &[$($swing),+])
            }

            #[inline(always)]
            fn substeps(&self, params: &CraneParams, dt: f64, fewest: usize) -> usize {
                $substeps(params, self, dt, fewest)
            }

            fn row(&self) -> [f64; $len] {
                self.to_array()
            }
        }

        impl Linear for $state {
            #[inline(always)]
            fn plus(&self, other: &Self) -> Self {
                $state { q: self.q + other.q, qd: self.qd + other.qd }
            }

            #[inline(always)]
            fn times(&self, c: f64) -> Self {
                $state { q: self.q * c, qd: self.qd * c }
            }
        }

        impl Advance for $state {
            type Trig = $trig;

            #[inline(always)]
            fn trig(&self) -> $trig {
                $trig_of(self)
            }

            #[inline(always)]
            fn derivative_with(
                &self,
                trig: &$trig,
                params: &CraneParams,
                kinds: [DriveKind; 3],
                u: [f64; 3],
                forces: Option<&BodyForces>,
            ) -> Self {
                $state { q: self.qd, qd: $with(params, kinds, self, trig, u, forces) }
            }
        }
    };
}

mechanics!(CraneState, len: 10, accelerations: dynamics::accelerations_under,
    trig: SwingTrig = CraneState::swing_trig, with: dynamics::accelerations_under_with, mass: dynamics::mass_matrix_and_bias, swing: [BETA],
    substeps: |_: &CraneParams, _: &CraneState, _: f64, fewest: usize| fewest);
mechanics!(HookState, len: 14, accelerations: hook::accelerations,
    trig: HookTrig = HookState::swing_trig, with: hook::accelerations_with, mass: hook::mass_matrix_and_bias, swing: [BETA, BETA2],
    substeps: hook::substeps);

/// Integrates one control period `dt` in RK4 substeps of `ẏ = rates(y)`,
/// at least `fewest` and as many as the start state needs
/// ([`Mechanics::substeps`]), and applies the stops and the domain check
/// after each substep: the one substep loop of the open-loop simulation,
/// the kinematic env step and the closed loop of force drives.
///
/// `y` is the mechanical state `M` itself, or `M` with the force drives'
/// states (integrated alongside and left to `rates`); `(read, write)` get
/// and set its `M`; `rates` is told `start`, what the caller knows of the
/// start state (see [`rk4`]). Returns the stops hit in any substep; on a fault
/// `y` holds the substep that left the domain.
#[inline]
pub(crate) fn advance<M: Mechanics, Y: Linear, T>(
    params: &CraneParams,
    kinds: [DriveKind; 3],
    y: &mut Y,
    (dt, fewest): (f64, usize),
    mut start: Option<&T>,
    rates: impl Fn(&Y, Option<&T>) -> Y,
    (read, write): (impl Fn(&Y) -> M, impl Fn(&M, &mut Y)),
) -> Result<StopEvents, Fault> {
    let substeps = read(y).substeps(params, dt, fewest);
    let h = dt / substeps as f64;
    let mut events = StopEvents::default();
    for _ in 0..substeps {
        *y = rk4(y, start.take(), h, &rates);
        let mut crane = read(y);
        let stops = crane.stops(params, kinds);
        write(&crane, y);
        events.trolley |= stops.trolley;
        events.hoist |= stops.hoist;
        crane.check_domain()?;
    }
    Ok(events)
}

/// [`advance`] of the mechanics alone, under axis inputs and external forces
/// that may depend on the state (a kinematic drive's acceleration depends on
/// the axis speed, the drag on the bodies' velocities; `forces` is told the
/// state's trigonometry, which the stage computes once for both); `start`
/// is the start state's trigonometry, if the caller has it; `period` is
/// `(dt, fewest substeps)`, as in [`advance`].
#[inline]
pub(crate) fn advance_mechanics<M: Advance>(
    params: &CraneParams,
    kinds: [DriveKind; 3],
    state: &mut M,
    period: (f64, usize),
    start: Option<&M::Trig>,
    inputs: impl Fn(&M) -> [f64; 3],
    forces: impl Fn(&M, &M::Trig) -> Option<BodyForces>,
) -> Result<StopEvents, Fault> {
    // RK4 on `M` itself (and on `M` beside the drive states in
    // `advance_driven`): no vector to pack and unpack at every stage,
    // whose mixed-width copies stalled the loads of the next stage
    // (store-to-load forwarding fails across them). One stage function
    // serves all four stages, the first told `start`: a copy of the stage
    // for it was more code than the instruction cache holds (cachegrind:
    // 22 misses per step of the kinematic preset, none without it).
    let rates = |s: &M, known: Option<&M::Trig>| {
        let trig = known.copied().unwrap_or_else(|| s.trig());
        s.derivative_with(&trig, params, kinds, inputs(s), forces(s, &trig).as_ref())
    };
    advance(params, kinds, state, period, start, rates, (|s: &M| *s, |crane: &M, s: &mut M| *s = *crane))
}

/// Integrates the mechanics and the force drives' states `drives` together
/// ([`Driven`]). `outputs` gives each axis' input and drive-state rates at
/// a state; `forces` and `start` are as in [`advance_mechanics`].
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn advance_driven<M: Advance>(
    state: &mut M,
    drives: &mut DriveState,
    params: &CraneParams,
    kinds: [DriveKind; 3],
    period: (f64, usize),
    start: Option<&M::Trig>,
    outputs: impl Fn(&M, &DriveState) -> [AxisOutput; 3],
    forces: impl Fn(&M, &M::Trig) -> Option<BodyForces>,
) -> Result<StopEvents, Fault> {
    let mut y = Driven { crane: *state, drives: *drives };
    let rates = |y: &Driven<M>, known: Option<&M::Trig>| {
        let out = outputs(&y.crane, &y.drives);
        let trig = known.copied().unwrap_or_else(|| y.crane.trig());
        Driven {
            crane: y.crane.derivative_with(&trig, params, kinds, out.map(|axis| axis.input), forces(&y.crane, &trig).as_ref()),
            drives: DriveState { setpoint: out.map(|axis| axis.setpoint_rate), integral: out.map(|axis| axis.integral_rate) },
        }
    };
    let stepped =
        advance(params, kinds, &mut y, period, start, rates, (|y: &Driven<M>| y.crane, |crane: &M, y: &mut Driven<M>| y.crane = *crane));
    (*state, *drives) = (y.crane, y.drives);
    stepped
}

/// Which stops were hit during a substep.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StopEvents {
    /// The trolley reached an end stop.
    pub trolley: bool,
    /// The rope reached a hoist limit.
    pub hoist: bool,
}

/// Clamps the trolley to its end stops and the rope to its limits, stopping
/// the axis inelastically if it moves outward.
pub fn apply_stops(params: &CraneParams, kinds: [DriveKind; 3], state: &mut CraneState) -> StopEvents {
    state.stops(params, kinds)
}

/// [`apply_stops`] on the coordinates `q`, `q̇` of either model, with
/// `mass(q, q̇)` its mass matrix.
#[inline(always)]
fn clamp_stops<const N: usize>(
    params: &CraneParams,
    kinds: [DriveKind; 3],
    q: &mut SVector<f64, N>,
    qd: &mut SVector<f64, N>,
    mass: impl Fn(&SVector<f64, N>, &SVector<f64, N>) -> SMatrix<f64, N, N>,
) -> StopEvents {
    let trolley = clamp(kinds, q, qd, R, (params.trolley_min, params.trolley_max), &mass);
    let hoist = clamp(kinds, q, qd, L, (params.rope_min, params.rope_max), &mass);
    StopEvents { trolley, hoist }
}

/// Clamps coordinate `axis` of `q` to `[low, high]`; if it moves outward,
/// stops it by the impulse on that axis alone that keeps the kinematic
/// axes' rates: `M_UU Δq̇_U = −M_UK Δq̇_K` with `mass(q, q̇)` the mass matrix.
fn clamp<const N: usize>(
    kinds: [DriveKind; 3],
    q: &mut SVector<f64, N>,
    qd: &mut SVector<f64, N>,
    axis: usize,
    (low, high): (f64, f64),
    mass: impl Fn(&SVector<f64, N>, &SVector<f64, N>) -> SMatrix<f64, N, N>,
) -> bool {
    let position = q[axis];
    let bound = if position < low {
        low
    } else if position > high {
        high
    } else {
        return false;
    };
    q[axis] = bound;
    let rate = qd[axis];
    if (bound == low && rate < 0.0) || (bound == high && rate > 0.0) {
        let mass = mass(q, qd);
        let mut prescribed = [None; N];
        for (other, kind) in kinds.iter().enumerate() {
            if *kind == DriveKind::Kinematic {
                prescribed[other] = Some(0.0);
            }
        }
        prescribed[axis] = Some(-rate);
        let jump = dynamics::solve_partitioned(&mass, &SVector::zeros(), prescribed);
        *qd += jump;
        qd[axis] = 0.0;
    }
    true
}

/// Checks that the coordinates `q`, `q̇` are finite and that each swing
/// angle in `swing` is inside the model's domain `|β| < BETA_LIMIT`.
#[inline(always)]
fn check_coordinates<const N: usize>(q: &SVector<f64, N>, qd: &SVector<f64, N>, swing: &[usize]) -> Result<(), Fault> {
    if !q.iter().chain(qd.iter()).all(|v| v.is_finite()) {
        return Err(Fault::NonFinite);
    }
    if swing.iter().any(|&angle| q[angle].abs() >= BETA_LIMIT) {
        return Err(Fault::SwingDomain);
    }
    Ok(())
}
