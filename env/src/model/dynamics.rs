//! Equations of motion of the polar crane (`docs/model.md`, "Coordinates"
//! and "Equations of motion").
//!
//! Generalised coordinates `q = (φ, r, l, α, β)`: slew angle, trolley radius,
//! rope length, radial and tangential swing. The payload sits at
//! `X = r + l sα cβ`, `Y = l sβ`, `Z = −l cα cβ` in the rotating bridge frame
//! `(e_r, e_t, e_z)`.
//!
//! The mass matrix and bias terms are assembled from the payload's and the
//! trolley's Jacobians rather than by hand expansion: for a point mass `m` at
//! `p(q)`, d'Alembert's principle gives the generalised inertial force
//! `m Jᵀ (J q̈ + J̇ q̇ + g e_z)`. Expressed in the rotating frame (an orthogonal
//! change of basis, which leaves `JᵀJ` unchanged), the Jacobian's `φ` column
//! is `e_z × ρ` and the bias acceleration is the relative convective term plus
//! Coriolis `2Ω e_z × ρ̇_rel` and centripetal `−Ω² ρ_⊥` accelerations (the
//! Euler term `Ω̇ e_z × ρ` is the `φ̈` column). `env/tests/suite/lagrangian.rs` checks the
//! result against complex-step derivatives of `T − V`.
//!
//! The payload's mass is the suspended mass `payload_mass + hook_mass`
//! ([`CraneParams::suspended_mass`]; the hook block hangs with the payload
//! when there is no rigging). With rigging the hook model of [`hook`]
//! replaces this one.
//!
//! No small-angle simplification is made anywhere.

use std::f64::consts::TAU;

use nalgebra::{SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};

use crate::model::params::{CraneParams, DriveKind};

pub mod hook;

use hook::{ALPHA2, BETA2, BodyForces, HookState, HookTrig, Rigging};

/// Index of the slew angle `φ` in `q`.
pub const PHI: usize = 0;
/// Index of the trolley radius `r` in `q`.
pub const R: usize = 1;
/// Index of the rope length `l` in `q`.
pub const L: usize = 2;
/// Index of the radial swing `α` in `q`.
pub const ALPHA: usize = 3;
/// Index of the tangential swing `β` in `q`.
pub const BETA: usize = 4;

/// A vector over the five generalised coordinates.
pub type Vec5 = SVector<f64, 5>;
/// A matrix over the five generalised coordinates.
pub type Mat5 = SMatrix<f64, 5, 5>;

/// Largest tangential swing the model accepts [rad] (85°): at `|β| = 90°` the
/// `α` coordinate degenerates (`M[αα] = m2 l² cos²β = 0`).
pub const BETA_LIMIT: f64 = 85.0 * std::f64::consts::PI / 180.0;

/// Mechanical state: generalised coordinates and their rates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CraneState {
    /// `(φ [rad], r [m], l [m], α [rad], β [rad])`.
    pub q: Vec5,
    /// `(Ω = φ̇ [rad/s], ṙ [m/s], l̇ [m/s], α̇ [rad/s], β̇ [rad/s])`.
    pub qd: Vec5,
}

impl CraneState {
    /// The state at rest with the payload hanging plumb.
    pub fn at_rest(slew: f64, radius: f64, rope: f64) -> Self {
        Self { q: Vec5::new(slew, radius, rope, 0.0, 0.0), qd: Vec5::zeros() }
    }

    /// The state as the 10 numbers `(q, q̇)` of `simulate`'s rows.
    pub fn to_array(&self) -> [f64; 10] {
        let mut out = [0.0; 10];
        out[..5].copy_from_slice(self.q.as_slice());
        out[5..].copy_from_slice(self.qd.as_slice());
        out
    }

    /// Sines and cosines of the swing angles.
    #[inline]
    pub(crate) fn swing_trig(&self) -> SwingTrig {
        SwingTrig::of(self.q[ALPHA], self.q[BETA])
    }

    /// Payload position `(X, Y, Z)` in the bridge frame [m].
    pub fn payload_position(&self) -> Vector3<f64> {
        self.payload_position_with(&self.swing_trig())
    }

    /// [`CraneState::payload_position`] with the swing trigonometry at hand.
    #[inline]
    pub(crate) fn payload_position_with(&self, t: &SwingTrig) -> Vector3<f64> {
        let (r, l) = (self.q[R], self.q[L]);
        Vector3::new(r + l * t.sa * t.cb, l * t.sb, -l * t.ca * t.cb)
    }

    /// Inertial velocity of the payload in bridge components [m/s], `J q̇`
    /// (the velocity a drag force is computed from).
    pub fn payload_velocity(&self) -> Vector3<f64> {
        self.payload_velocity_with(&self.swing_trig())
    }

    /// [`CraneState::payload_velocity`] with the swing trigonometry at hand.
    #[inline]
    pub(crate) fn payload_velocity_with(&self, trig: &SwingTrig) -> Vector3<f64> {
        payload_kinematics(self, trig).jacobian * self.qd
    }
}

/// `sin α, cos α, sin β, cos β` of a state, computed once where several
/// quantities need them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SwingTrig {
    /// `sin α`.
    pub sa: f64,
    /// `cos α`.
    pub ca: f64,
    /// `sin β`.
    pub sb: f64,
    /// `cos β`.
    pub cb: f64,
}

impl SwingTrig {
    /// Of the swing angles `(α, β)`.
    ///
    /// The `libm` crate's `sincos`, as every sine and cosine of the crate:
    /// glibc's (`f64::sin_cos`), which reads the SSE rounding mode at each
    /// call, took twice as long on swing angles (17 against 9 ns a call, 93
    /// against 57 instructions; both within an ulp). Pure Rust, `libm`'s
    /// also gives the same bits on every platform.
    #[inline]
    pub(crate) fn of(alpha: f64, beta: f64) -> Self {
        let (sa, ca) = libm::sincos(alpha);
        let (sb, cb) = libm::sincos(beta);
        Self { sa, ca, sb, cb }
    }
}

/// The [`SwingTrig`]s a step scored its state with, remembered with the
/// swing angles they are of, so that the next step's first RK4 stage reuses
/// them: of the rope's angles `(α, β)` (the hook's with rigging) and, with
/// rigging, of the payload's `(α2, β2)` (two `sincos` of a single-pendulum
/// step, four of a hook step). It is keyed by the angles' bits: a state
/// whose angles changed (a reset, a restored snapshot, a caller's edit) gets
/// its own, never a stale one. Derived data, so it is neither compared nor
/// serialised.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct KnownTrig(Option<([u64; 4], SwingTrig, Option<SwingTrig>)>);

impl KnownTrig {
    /// `rope`, the [`SwingTrig`] of `state`, and with rigging `sling`, that
    /// of the rigging's payload angles, remembered.
    pub(crate) fn of(state: &CraneState, rope: SwingTrig, sling: Option<(&Rigging, SwingTrig)>) -> Self {
        let [alpha2, beta2] = sling.map_or([0.0; 2], |(rigging, _)| rigging.angles);
        Self(Some((Self::key([state.q[ALPHA], state.q[BETA], alpha2, beta2]), rope, sling.map(|(_, trig)| trig))))
    }

    /// The [`SwingTrig`] of `state`: the remembered one if it is of the same
    /// angles, else computed.
    #[inline]
    pub(crate) fn get(&self, state: &CraneState) -> SwingTrig {
        match self.0 {
            Some((key, rope, _)) if key[..2] == Self::key([state.q[ALPHA], state.q[BETA]]) => rope,
            _ => state.swing_trig(),
        }
    }

    /// The [`HookTrig`] of `state`: the remembered one if it is of the same
    /// four angles, else computed.
    #[inline]
    pub(crate) fn get_hook(&self, state: &HookState) -> HookTrig {
        let q = &state.q;
        match self.0 {
            Some((key, rope, Some(sling))) if key == Self::key([q[ALPHA], q[BETA], q[ALPHA2], q[BETA2]]) => HookTrig { rope, sling },
            _ => state.swing_trig(),
        }
    }

    fn key<const N: usize>(angles: [f64; N]) -> [u64; N] {
        angles.map(f64::to_bits)
    }
}

impl PartialEq for KnownTrig {
    /// Always equal: whatever either remembers, [`KnownTrig::get`] gives
    /// the same bits for the same state.
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// `x` wrapped to `[−π, π]` (by the nearest whole turn, which is cheaper
/// than a floating-point remainder).
#[inline]
pub(crate) fn wrap_angle(x: f64) -> f64 {
    x - TAU * (x * (1.0 / TAU)).round()
}

/// Payload kinematics in the rotating frame: position `ρ`, Jacobian
/// `A = ∂v/∂q̇` (3×5) and bias acceleration `b` such that the inertial
/// acceleration in bridge components is `A q̈ + b`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PointKinematics {
    /// Jacobian `A` (rows `e_r, e_t, e_z`; columns `φ, r, l, α, β`).
    pub jacobian: SMatrix<f64, 3, 5>,
    /// Bias acceleration `b = J̇ q̇` in bridge components [m/s²].
    pub bias: Vector3<f64>,
}

/// Payload Jacobian and bias acceleration at `(q, q̇)`, with `trig` its
/// [`SwingTrig`].
#[inline]
pub(crate) fn payload_kinematics(state: &CraneState, trig: &SwingTrig) -> PointKinematics {
    let (q, qd) = (&state.q, &state.qd);
    let SwingTrig { sa, ca, sb, cb } = *trig;
    let (r, l) = (q[R], q[L]);
    let (om, rd, ld, ad, bd) = (qd[PHI], qd[R], qd[L], qd[ALPHA], qd[BETA]);

    let x = r + l * sa * cb;
    let y = l * sb;
    // Velocity relative to the bridge.
    let xd = rd + ld * sa * cb + l * ad * ca * cb - l * bd * sa * sb;
    let yd = ld * sb + l * bd * cb;

    #[rustfmt::skip]
    let jacobian = SMatrix::<f64, 3, 5>::new(
        -y,  1.0, sa * cb,  l * ca * cb, -l * sa * sb,
        x,   0.0, sb,       0.0,          l * cb,
        0.0, 0.0, -ca * cb, l * sa * cb,  l * ca * sb,
    );

    // Relative convective acceleration Σ ∂²ρ/∂qi∂qj q̇i q̇j over (r, l, α, β).
    let xdd = 2.0 * ld * ad * ca * cb - 2.0 * ld * bd * sa * sb - l * (ad * ad + bd * bd) * sa * cb - 2.0 * l * ad * bd * ca * sb;
    let ydd = 2.0 * ld * bd * cb - l * bd * bd * sb;
    let zdd = 2.0 * ld * ad * sa * cb + 2.0 * ld * bd * ca * sb + l * (ad * ad + bd * bd) * ca * cb - 2.0 * l * ad * bd * sa * sb;
    // Plus Coriolis 2Ω e_z × ρ̇_rel and centripetal −Ω² (X, Y, 0).
    let bias = Vector3::new(xdd - 2.0 * om * yd - om * om * x, ydd + 2.0 * om * xd - om * om * y, zdd);
    PointKinematics { jacobian, bias }
}

/// Mass matrix `M(q)` and bias `h(q, q̇)` (Coriolis, centrifugal, gravity) of
/// `M q̈ + h = Q`.
pub fn mass_matrix_and_bias(params: &CraneParams, state: &CraneState) -> (Mat5, Vec5) {
    mass_matrix_and_bias_with(params, state, &state.swing_trig())
}

/// [`mass_matrix_and_bias`] with the state's [`SwingTrig`] at hand.
#[inline]
pub(crate) fn mass_matrix_and_bias_with(params: &CraneParams, state: &CraneState, trig: &SwingTrig) -> (Mat5, Vec5) {
    let payload = payload_kinematics(state, trig);
    let m2 = params.suspended_mass();
    let mut mass = payload.jacobian.transpose() * payload.jacobian * m2;
    let gravity = Vector3::new(0.0, 0.0, params.gravity);
    let mut bias = payload.jacobian.transpose() * (payload.bias + gravity) * m2;
    add_frame_and_drives(params, (&state.q, &state.qd), &mut mass, &mut bias);
    (mass, bias)
}

/// Adds the bridge's inertia, the trolley and the hoist drum to the mass
/// matrix and bias of the swinging bodies: the part shared by the single
/// pendulum and the hook model ([`hook`]), whose first three coordinates are
/// the same `(φ, r, l)`.
///
/// Trolley at ρ_s = (r, 0, 0): Jacobian columns φ = (0, r, 0), r = (1, 0, 0);
/// bias (−Ω² r, 2Ω ṙ, 0).
pub(crate) fn add_frame_and_drives<const N: usize>(
    params: &CraneParams,
    (q, qd): (&SVector<f64, N>, &SVector<f64, N>),
    mass: &mut SMatrix<f64, N, N>,
    bias: &mut SVector<f64, N>,
) {
    let (r, om, rd) = (q[R], qd[PHI], qd[R]);
    let m1 = params.trolley_mass;
    mass[(PHI, PHI)] += params.bridge_inertia + m1 * r * r;
    mass[(R, R)] += m1;
    mass[(L, L)] += params.hoist_mass;
    bias[PHI] += m1 * r * 2.0 * om * rd;
    bias[R] -= m1 * r * om * om;
}

/// Viscous generalised forces `−c q̇` of drive friction and swing damping.
pub fn damping_forces(params: &CraneParams, qd: &Vec5) -> Vec5 {
    -Vec5::new(
        params.slew_damping * qd[PHI],
        params.trolley_damping * qd[R],
        params.hoist_damping * qd[L],
        params.swing_damping * qd[ALPHA],
        params.swing_damping * qd[BETA],
    )
}

/// Solves `M x = rhs` where the entries of `x` listed in `prescribed` are
/// given: the other rows form the reduced SPD system
/// `M_UU x_U = rhs_U − M_UK x_K`, solved by Cholesky. Returns NaNs if the
/// reduced matrix is not positive definite (a degenerate state), which the
/// integrator's guard turns into a fault.
///
/// Generic over the number of coordinates: 5 for the single pendulum, 7 for
/// the hook model ([`hook`]).
pub fn solve_partitioned<const N: usize>(
    mass: &SMatrix<f64, N, N>,
    rhs: &SVector<f64, N>,
    prescribed: [Option<f64>; N],
) -> SVector<f64, N> {
    let mut reduced = *mass;
    let mut b = *rhs;
    for (k, value) in prescribed.iter().enumerate() {
        if let Some(value) = *value {
            for i in 0..N {
                b[i] -= mass[(i, k)] * value;
            }
        }
    }
    for (k, value) in prescribed.iter().enumerate() {
        if let Some(value) = *value {
            reduced.row_mut(k).fill(0.0);
            reduced.column_mut(k).fill(0.0);
            reduced[(k, k)] = 1.0;
            b[k] = value;
        }
    }
    match reduced.cholesky() {
        Some(chol) => chol.solve(&b),
        None => SVector::repeat(f64::NAN),
    }
}

/// Accelerations `q̈` for axis inputs `u = (slew, trolley, hoist)`: an
/// acceleration for a kinematic axis, a generalised force (torque or force,
/// along the increasing coordinate) for a force axis.
///
/// All-kinematic drives take the closed form of the swing rows
/// ([`kinematic_swing`]); any force axis takes the partitioned solve of the
/// full system.
#[inline(always)]
pub fn accelerations(params: &CraneParams, kinds: [DriveKind; 3], state: &CraneState, u: [f64; 3]) -> Vec5 {
    accelerations_with(params, kinds, state, &state.swing_trig(), u)
}

/// [`accelerations`] with the state's [`SwingTrig`] at hand.
#[inline(always)]
fn accelerations_with(params: &CraneParams, kinds: [DriveKind; 3], state: &CraneState, trig: &SwingTrig, u: [f64; 3]) -> Vec5 {
    if kinds == [DriveKind::Kinematic; 3] {
        let (add, bdd) = kinematic_swing_with(params, state, trig, u);
        return Vec5::new(u[0], u[1], u[2], add, bdd);
    }
    let (mass, bias) = mass_matrix_and_bias_with(params, state, trig);
    partitioned(kinds, &mass, damping_forces(params, &state.qd) - bias, u)
}

/// The partitioned solve of `M q̈ = rhs + Q_u` with the kinematic axes'
/// accelerations prescribed and the force axes' inputs added to `rhs`.
#[inline]
fn partitioned(kinds: [DriveKind; 3], mass: &Mat5, mut rhs: Vec5, u: [f64; 3]) -> Vec5 {
    let mut prescribed = [None; 5];
    for axis in 0..3 {
        match kinds[axis] {
            DriveKind::Kinematic => prescribed[axis] = Some(u[axis]),
            DriveKind::Force => rhs[axis] += u[axis],
        }
    }
    solve_partitioned(mass, &rhs, prescribed)
}

/// [`accelerations`] under external forces on the payload and the hook
/// (one point in this model, so their sum acts at the payload): the
/// generalised forces `Jᵀ F` join the right-hand side. `None` is
/// [`accelerations`] itself, bit for bit. Always inlined, so that a
/// caller's constant `None` leaves none of the forces' code.
#[inline(always)]
pub fn accelerations_under(
    params: &CraneParams,
    kinds: [DriveKind; 3],
    state: &CraneState,
    u: [f64; 3],
    forces: Option<&BodyForces>,
) -> Vec5 {
    accelerations_under_with(params, kinds, state, &state.swing_trig(), u, forces)
}

/// [`accelerations_under`] with the state's [`SwingTrig`] at hand.
#[inline(always)]
pub(crate) fn accelerations_under_with(
    params: &CraneParams,
    kinds: [DriveKind; 3],
    state: &CraneState,
    trig: &SwingTrig,
    u: [f64; 3],
    forces: Option<&BodyForces>,
) -> Vec5 {
    let Some(forces) = forces else { return accelerations_with(params, kinds, state, trig, u) };
    let external = payload_kinematics(state, trig).jacobian.transpose() * (forces.payload + forces.hook);
    if kinds == [DriveKind::Kinematic; 3] {
        let (add, bdd) = kinematic_swing_with(params, state, trig, u);
        // The swing rows are diagonal: M_αα = m2 l² cos²β, M_ββ = m2 l²,
        // M_αβ = 0 (`docs/model.md`, "Equations of motion").
        let (l, cb) = (state.q[L], trig.cb);
        let m_l2 = params.suspended_mass() * l * l;
        return Vec5::new(u[0], u[1], u[2], add + external[ALPHA] / (m_l2 * cb * cb), bdd + external[BETA] / m_l2);
    }
    let (mass, bias) = mass_matrix_and_bias_with(params, state, trig);
    partitioned(kinds, &mass, damping_forces(params, &state.qd) - bias + external, u)
}

/// Swing accelerations `(α̈, β̈)` for prescribed `(φ̈, r̈, l̈)`: the swing rows
/// of the Lagrangian, divided through by `m2 l cβ` and `m2 l` (`docs/model.md`,
/// "Drives": kinematic drives), plus swing damping. The hoist acceleration does not
/// enter: it acts along the rope.
#[inline(always)]
pub fn kinematic_swing(params: &CraneParams, state: &CraneState, u: [f64; 3]) -> (f64, f64) {
    kinematic_swing_with(params, state, &state.swing_trig(), u)
}

/// [`kinematic_swing`] with the state's [`SwingTrig`] at hand.
#[inline(always)]
fn kinematic_swing_with(params: &CraneParams, state: &CraneState, trig: &SwingTrig, u: [f64; 3]) -> (f64, f64) {
    let (q, qd) = (&state.q, &state.qd);
    let SwingTrig { sa, ca, sb, cb } = *trig;
    let (r, l) = (q[R], q[L]);
    let (om, rd, ld, ad, bd) = (qd[PHI], qd[R], qd[L], qd[ALPHA], qd[BETA]);
    let (omd, rdd) = (u[0], u[1]);
    let g = params.gravity;
    let om2 = om * om;

    let alpha_row =
        -g * sa + (r * om2 - rdd) * ca + l * om2 * sa * ca * cb + 2.0 * l * ad * bd * sb + 2.0 * l * om * bd * ca * cb + l * omd * ca * sb
            - 2.0 * ld * ad * cb
            + 2.0 * ld * om * ca * sb;
    let beta_row = -g * ca * sb + (rdd - r * om2) * sa * sb
        - (r * omd + 2.0 * rd * om) * cb
        - l * omd * sa
        - l * ad * ad * sb * cb
        - 2.0 * l * ad * om * ca * cb * cb
        + l * om2 * ca * ca * sb * cb
        - 2.0 * ld * bd
        - 2.0 * ld * om * sa;

    let (inv_l, inv_cb) = (1.0 / l, 1.0 / cb);
    let damping = params.swing_damping * inv_l * inv_l / params.suspended_mass();
    let add = (alpha_row * inv_l - damping * ad * inv_cb) * inv_cb;
    let bdd = beta_row * inv_l - damping * bd;
    (add, bdd)
}

/// Total mechanical energy `T + V` [J], with `V = m2 g Z` (zero at the
/// suspension height).
pub fn energy(params: &CraneParams, state: &CraneState) -> f64 {
    let (mass, _) = mass_matrix_and_bias(params, state);
    0.5 * state.qd.dot(&(mass * state.qd)) + params.suspended_mass() * params.gravity * state.payload_position().z
}

/// Generalised momentum `p = ∂T/∂q̇ = M q̇`; `p[PHI]` is the vertical angular
/// momentum of the whole crane [kg·m²/s].
pub fn momentum(params: &CraneParams, state: &CraneState) -> Vec5 {
    let (mass, _) = mass_matrix_and_bias(params, state);
    mass * state.qd
}

/// Jacobi integral of the swing for prescribed constant `r`, `l`, `Ω`:
/// `Σ_{α,β} q̇_i ∂L/∂q̇_i − L` [J], conserved when the drives hold `ṙ = l̇ = 0`
/// and `Ω` constant (a scleronomic system in the rotating frame).
pub fn jacobi_integral(params: &CraneParams, state: &CraneState) -> f64 {
    let p = momentum(params, state);
    let lagrangian = energy(params, state) - 2.0 * params.suspended_mass() * params.gravity * state.payload_position().z;
    state.qd[ALPHA] * p[ALPHA] + state.qd[BETA] * p[BETA] - lagrangian
}
