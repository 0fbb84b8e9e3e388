//! The hook block and rigging: a double pendulum (`docs/model.md`, "Hook
//! block and rigging").
//!
//! Coordinates `q = (φ, r, l, α1, β1, α2, β2)`. The hook block (mass
//! `hook_mass`) hangs on the hoist rope of length `l` at the angles `α1, β1`
//! of the single-pendulum model; the payload (mass `payload_mass`) hangs
//! `d = rigging_length` below the hook at the absolute angles `α2, β2`, with
//! the same convention:
//!
//! `ρ_h = (r, 0, 0) + l u(α1, β1)`, `ρ_p = ρ_h + d u(α2, β2)`,
//! `u(α, β) = (sα cβ, sβ, −cα cβ)` in the bridge frame `(e_r, e_t, e_z)`.
//!
//! `M` and `h` are assembled exactly as for the single pendulum
//! ([`super::mass_matrix_and_bias`]): `Σ_i m_i J_iᵀ (J_i q̈ + J̇_i q̇ + g e_z)`
//! over the two point masses, plus the bridge, trolley and hoist terms. No
//! small-angle simplification is made. `env/tests/suite/hook.rs` checks `M`
//! and `h` against complex-step derivatives of `T − V`, the closed-form
//! small-oscillation frequencies, energy conservation and the reduction to the
//! single pendulum as `d → 0`.

use nalgebra::{SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};

use super::{ALPHA, BETA, CraneState, L, PHI, R, SwingTrig};
pub use crate::model::modes::{pendulum_frequencies, slow_mode_shape};
use crate::model::params::{CraneParams, DriveKind};

/// Index of the payload's radial swing `α2` in the 7-coordinate `q`.
pub const ALPHA2: usize = 5;
/// Index of the payload's tangential swing `β2` in the 7-coordinate `q`.
pub const BETA2: usize = 6;

/// A vector over the seven generalised coordinates of the hook model.
pub type Vec7 = SVector<f64, 7>;
/// A matrix over the seven generalised coordinates of the hook model.
pub type Mat7 = SMatrix<f64, 7, 7>;

/// External forces on the two bodies (wind drag, pushes) in bridge
/// components `(e_r, e_t, e_z)` [N]. Their generalised forces
/// `J_hᵀ F_hook + J_pᵀ F_payload` enter the right-hand side of
/// `M q̈ + h = Q`; in the single-pendulum model both act at the payload.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BodyForces {
    /// Force on the payload [N].
    pub payload: Vector3<f64>,
    /// Force on the hook block [N] (added to the payload's when there is no
    /// rigging).
    pub hook: Vector3<f64>,
}

/// The payload's swing below the hook: what the hook model adds to the
/// single pendulum's [`CraneState`] (whose `α, β` are then the hook's).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Rigging {
    /// Absolute swing angles of the payload `(α2, β2)` [rad], from the
    /// vertical with the convention of `(α, β)`.
    pub angles: [f64; 2],
    /// Their rates `(α̇2, β̇2)` [rad/s].
    pub rates: [f64; 2],
}

impl Rigging {
    /// Sines and cosines of the payload's angles `(α2, β2)`.
    #[inline]
    pub(crate) fn swing_trig(&self) -> SwingTrig {
        SwingTrig::of(self.angles[0], self.angles[1])
    }
}

/// Mechanical state of the hook model: coordinates and rates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HookState {
    /// `(φ [rad], r [m], l [m], α1, β1, α2, β2 [rad])`.
    pub q: Vec7,
    /// The rates of `q` [rad/s, m/s].
    pub qd: Vec7,
}

impl HookState {
    /// The state of the hook model made of the single pendulum's coordinates
    /// (the hook's swing) and the payload's swing.
    #[inline]
    pub fn new(crane: &CraneState, rigging: &Rigging) -> Self {
        let (q, qd) = (&crane.q, &crane.qd);
        Self {
            q: Vec7::from([q[0], q[1], q[2], q[3], q[4], rigging.angles[0], rigging.angles[1]]),
            qd: Vec7::from([qd[0], qd[1], qd[2], qd[3], qd[4], rigging.rates[0], rigging.rates[1]]),
        }
    }

    /// The single pendulum's coordinates (with the hook's swing) and the
    /// payload's swing.
    #[inline]
    pub fn split(&self) -> (CraneState, Rigging) {
        let crane = CraneState { q: self.q.fixed_rows::<5>(0).into_owned(), qd: self.qd.fixed_rows::<5>(0).into_owned() };
        let rigging = Rigging { angles: [self.q[ALPHA2], self.q[BETA2]], rates: [self.qd[ALPHA2], self.qd[BETA2]] };
        (crane, rigging)
    }

    /// The state as the 14 numbers `(q, q̇)` of `simulate`'s rows.
    pub fn to_array(&self) -> [f64; 14] {
        let mut out = [0.0; 14];
        out[..7].copy_from_slice(self.q.as_slice());
        out[7..].copy_from_slice(self.qd.as_slice());
        out
    }

    /// Hook position in the bridge frame [m].
    pub fn hook_position(&self) -> Vector3<f64> {
        Vector3::new(self.q[R], 0.0, 0.0) + unit(self.q[ALPHA], self.q[BETA]) * self.q[L]
    }

    /// Payload position in the bridge frame [m], for rigging length `d`.
    pub fn payload_position(&self, d: f64) -> Vector3<f64> {
        self.hook_position() + unit(self.q[ALPHA2], self.q[BETA2]) * d
    }

    /// Inertial velocity of the payload in bridge components [m/s], `J_p q̇`
    /// (the velocity a drag force is computed from).
    pub fn payload_velocity(&self, d: f64) -> Vector3<f64> {
        self.body_velocities(d).0
    }

    /// Inertial velocity of the hook in bridge components [m/s], `J_h q̇`.
    pub fn hook_velocity(&self, d: f64) -> Vector3<f64> {
        self.body_velocities(d).1
    }

    /// [`HookState::payload_velocity`] and [`HookState::hook_velocity`]
    /// from one evaluation of the kinematics.
    #[inline]
    pub(crate) fn body_velocities(&self, d: f64) -> (Vector3<f64>, Vector3<f64>) {
        self.body_velocities_with(d, &self.swing_trig())
    }

    /// [`HookState::body_velocities`] with the state's [`HookTrig`] at hand.
    #[inline]
    pub(crate) fn body_velocities_with(&self, d: f64, trig: &HookTrig) -> (Vector3<f64>, Vector3<f64>) {
        let (hook, payload) = kinematics(self, d, trig).velocities(&self.qd);
        (payload, hook)
    }

    /// Sines and cosines of the four swing angles.
    #[inline]
    pub(crate) fn swing_trig(&self) -> HookTrig {
        HookTrig { rope: SwingTrig::of(self.q[ALPHA], self.q[BETA]), sling: SwingTrig::of(self.q[ALPHA2], self.q[BETA2]) }
    }
}

/// The [`SwingTrig`] of the hook's angles `(α1, β1)` and of the payload's
/// `(α2, β2)`: computed once per RK4 stage for the dynamics and the drag.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct HookTrig {
    /// Of `(α1, β1)`.
    pub rope: SwingTrig,
    /// Of `(α2, β2)`.
    pub sling: SwingTrig,
}

/// `u(α, β) = (sα cβ, sβ, −cα cβ)`: the unit vector along a rope segment.
#[inline]
fn unit(alpha: f64, beta: f64) -> Vector3<f64> {
    let SwingTrig { sa, ca, sb, cb } = SwingTrig::of(alpha, beta);
    Vector3::new(sa * cb, sb, -ca * cb)
}

/// The unit vector `u(α, β)` of a rope segment and its derivatives at
/// rates `(α̇, β̇)`.
struct Direction {
    /// `u`.
    dir: Vector3<f64>,
    /// `∂u/∂α = (cα cβ, 0, sα cβ)`, of length `cβ`.
    u_a: Vector3<f64>,
    /// `∂u/∂β = (−sα sβ, cβ, cα sβ)`, of length 1 and orthogonal to `∂u/∂α`.
    u_b: Vector3<f64>,
    /// `u̇ = ∂u/∂α α̇ + ∂u/∂β β̇`.
    turning: Vector3<f64>,
    /// `Σ ∂²u/∂i∂j i̇ j̇` over `(α, β)`.
    second: Vector3<f64>,
}

#[inline(always)]
fn direction(trig: &SwingTrig, ad: f64, bd: f64) -> Direction {
    let SwingTrig { sa, ca, sb, cb } = *trig;
    let u_a = Vector3::new(ca * cb, 0.0, sa * cb);
    let u_b = Vector3::new(-sa * sb, cb, ca * sb);
    // Second derivatives of u: u_αα = (−sα cβ, 0, cα cβ), u_αβ = (−cα sβ, 0,
    // −sα sβ), u_ββ = (−sα cβ, −sβ, cα cβ).
    let second = Vector3::new(
        -(ad * ad + bd * bd) * sa * cb - 2.0 * ad * bd * ca * sb,
        -bd * bd * sb,
        (ad * ad + bd * bd) * ca * cb - 2.0 * ad * bd * sa * sb,
    );
    Direction { dir: Vector3::new(sa * cb, sb, -ca * cb), u_a, u_b, turning: u_a * ad + u_b * bd, second }
}

/// One rope segment `len u(α, β)` hanging from a moving point.
struct Segment {
    /// `len u` [m].
    offset: Vector3<f64>,
    /// `u` (the Jacobian column of `len`).
    dir: Vector3<f64>,
    /// `len ∂u/∂α`.
    d_alpha: Vector3<f64>,
    /// `len ∂u/∂β`.
    d_beta: Vector3<f64>,
    /// Velocity relative to the top of the segment [m/s].
    velocity: Vector3<f64>,
    /// Convective acceleration `Σ ∂²(len u)/∂qi∂qj q̇i q̇j` over `(len, α, β)`.
    convective: Vector3<f64>,
}

#[inline(always)]
fn segment(trig: &SwingTrig, len: f64, len_rate: f64, ad: f64, bd: f64) -> Segment {
    let Direction { dir, u_a, u_b, turning, second } = direction(trig, ad, bd);
    Segment {
        offset: dir * len,
        dir,
        d_alpha: u_a * len,
        d_beta: u_b * len,
        velocity: dir * len_rate + turning * len,
        convective: turning * (2.0 * len_rate) + second * len,
    }
}

/// Both bodies' Jacobians (bridge components `e_r, e_t, e_z`) and bias
/// accelerations, by column. The payload hangs from the hook, so its
/// columns `r, l, α1, β1` are the hook's; the bodies differ in the slew
/// column `e_z × ρ` (each at its own radius), and only the payload has
/// `α2, β2` columns (the hook's are zero).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Bodies {
    /// The payload's `∂v/∂q̇`, column by coordinate `(φ, r, l, α1, β1, α2, β2)`.
    payload: [Vector3<f64>; 7],
    /// The hook's slew column `e_z × ρ_h` [m].
    hook_slew: Vector3<f64>,
    /// The hook's `J̇ q̇` [m/s²].
    hook_bias: Vector3<f64>,
    /// The payload's `J̇ q̇` [m/s²].
    payload_bias: Vector3<f64>,
}

impl Bodies {
    /// `(J_hᵀ a, J_pᵀ b)`.
    #[inline(always)]
    fn transposed_products(&self, a: &Vector3<f64>, b: &Vector3<f64>) -> (Vec7, Vec7) {
        let [slew, r, l, alpha, beta, alpha2, beta2] = &self.payload;
        let shared = |v: &Vector3<f64>| [r.dot(v), l.dot(v), alpha.dot(v), beta.dot(v)];
        let ([hr, hl, ha, hb], [pr, pl, pa, pb]) = (shared(a), shared(b));
        (
            Vec7::from([self.hook_slew.dot(a), hr, hl, ha, hb, 0.0, 0.0]),
            Vec7::from([slew.dot(b), pr, pl, pa, pb, alpha2.dot(b), beta2.dot(b)]),
        )
    }

    /// The hook's and the payload's velocities `J q̇` [m/s], summed column
    /// by column in coordinate order.
    fn velocities(&self, qd: &Vec7) -> (Vector3<f64>, Vector3<f64>) {
        let [slew, r, l, alpha, beta, alpha2, beta2] = &self.payload;
        let from = |slew: &Vector3<f64>| slew * qd[PHI] + r * qd[R] + l * qd[L] + alpha * qd[ALPHA] + beta * qd[BETA];
        let payload = from(slew) + alpha2 * qd[ALPHA2] + beta2 * qd[BETA2];
        (from(&self.hook_slew), payload)
    }
}

/// Coriolis `2Ω e_z × ρ̇_rel` plus centripetal `−Ω² ρ_⊥` accelerations.
#[inline(always)]
fn frame_terms(om: f64, rho: &Vector3<f64>, rel: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(-2.0 * om * rel.y - om * om * rho.x, 2.0 * om * rel.x - om * om * rho.y, 0.0)
}

/// The hook's and the payload's Jacobians and bias accelerations at
/// `(q, q̇)` for rigging length `d`, `trig` the state's [`HookTrig`].
#[inline(always)]
pub(crate) fn kinematics(state: &HookState, d: f64, trig: &HookTrig) -> Bodies {
    let (q, qd) = (&state.q, &state.qd);
    let om = qd[PHI];
    let rope = segment(&trig.rope, q[L], qd[L], qd[ALPHA], qd[BETA]);
    let sling = segment(&trig.sling, d, 0.0, qd[ALPHA2], qd[BETA2]);
    let rho_h = Vector3::new(q[R], 0.0, 0.0) + rope.offset;
    let rel_h = Vector3::new(qd[R], 0.0, 0.0) + rope.velocity;
    let rho_p = rho_h + sling.offset;
    let rel_p = rel_h + sling.velocity;
    Bodies {
        payload: [Vector3::new(-rho_p.y, rho_p.x, 0.0), Vector3::x(), rope.dir, rope.d_alpha, rope.d_beta, sling.d_alpha, sling.d_beta],
        hook_slew: Vector3::new(-rho_h.y, rho_h.x, 0.0),
        hook_bias: rope.convective + frame_terms(om, &rho_h, &rel_h),
        payload_bias: rope.convective + sling.convective + frame_terms(om, &rho_p, &rel_p),
    }
}

/// Mass matrix `M(q)` and bias `h(q, q̇)` of the hook model.
pub fn mass_matrix_and_bias(params: &CraneParams, state: &HookState) -> (Mat7, Vec7) {
    mass_matrix_and_bias_of(params, state, &kinematics(state, params.rigging_length, &state.swing_trig()))
}

/// [`mass_matrix_and_bias`] from the bodies' kinematics at the state.
///
/// `M = m_h J_hᵀ J_h + m_p J_pᵀ J_p`, entry by entry: the products of the
/// columns the bodies share ([`Bodies`]) are taken once.
#[inline(always)]
pub(crate) fn mass_matrix_and_bias_of(params: &CraneParams, state: &HookState, bodies: &Bodies) -> (Mat7, Vec7) {
    let (m_h, m_p) = (params.hook_mass, params.payload_mass);
    let [s, r, l, a, b, a2, b2] = &bodies.payload;
    let h = &bodies.hook_slew;
    let both = |k: f64| m_h * k + m_p * k;
    let slew = |hook: f64, payload: f64| m_h * hook + m_p * payload;
    let own = |k: f64| m_p * k;
    let (m00, m01, m02, m03, m04, m05, m06) = (
        slew(h.dot(h), s.dot(s)),
        slew(h.dot(r), s.dot(r)),
        slew(h.dot(l), s.dot(l)),
        slew(h.dot(a), s.dot(a)),
        slew(h.dot(b), s.dot(b)),
        own(s.dot(a2)),
        own(s.dot(b2)),
    );
    let (m11, m12, m13, m14, m15, m16) = (both(r.dot(r)), both(r.dot(l)), both(r.dot(a)), both(r.dot(b)), own(r.dot(a2)), own(r.dot(b2)));
    let (m22, m23, m24, m25, m26) = (both(l.dot(l)), both(l.dot(a)), both(l.dot(b)), own(l.dot(a2)), own(l.dot(b2)));
    let (m33, m34, m35, m36) = (both(a.dot(a)), both(a.dot(b)), own(a.dot(a2)), own(a.dot(b2)));
    let (m44, m45, m46) = (both(b.dot(b)), own(b.dot(a2)), own(b.dot(b2)));
    let (m55, m56, m66) = (own(a2.dot(a2)), own(a2.dot(b2)), own(b2.dot(b2)));
    // Symmetric: its columns are its rows.
    #[rustfmt::skip]
    let mut mass = Mat7::from([
        [m00, m01, m02, m03, m04, m05, m06],
        [m01, m11, m12, m13, m14, m15, m16],
        [m02, m12, m22, m23, m24, m25, m26],
        [m03, m13, m23, m33, m34, m35, m36],
        [m04, m14, m24, m34, m44, m45, m46],
        [m05, m15, m25, m35, m45, m55, m56],
        [m06, m16, m26, m36, m46, m56, m66],
    ]);
    let gravity = Vector3::new(0.0, 0.0, params.gravity);
    let (hook, payload) = bodies.transposed_products(&(bodies.hook_bias + gravity), &(bodies.payload_bias + gravity));
    let mut bias = hook * m_h + payload * m_p;
    // Trolley at (r, 0, 0), bridge and hoist: as in the single pendulum.
    super::add_frame_and_drives(params, (&state.q, &state.qd), &mut mass, &mut bias);
    (mass, bias)
}

/// Viscous generalised forces `−c q̇`: drive friction, and swing damping on
/// each of the four swing angles.
pub fn damping_forces(params: &CraneParams, qd: &Vec7) -> Vec7 {
    let c = params.swing_damping;
    -Vec7::from([
        params.slew_damping * qd[PHI],
        params.trolley_damping * qd[R],
        params.hoist_damping * qd[L],
        c * qd[ALPHA],
        c * qd[BETA],
        c * qd[ALPHA2],
        c * qd[BETA2],
    ])
}

/// Generalised forces `J_hᵀ F_hook + J_pᵀ F_payload` of external forces.
pub(crate) fn generalised_forces(bodies: &Bodies, forces: &BodyForces) -> Vec7 {
    let (hook, payload) = bodies.transposed_products(&forces.hook, &forces.payload);
    hook + payload
}

/// Accelerations `q̈` of the hook model for axis inputs `u` (as
/// [`super::accelerations`]) and optional external forces on the bodies.
///
/// All-kinematic drives solve only the four swing rows
/// ([`kinematic_swing`]); any force axis solves the full system by
/// eliminating the swing ([`solve_by_swing_block`]). Always inlined into the integrator's stage (a
/// call and a copy of the state less per evaluation).
#[inline(always)]
pub fn accelerations(params: &CraneParams, kinds: [DriveKind; 3], state: &HookState, u: [f64; 3], forces: Option<&BodyForces>) -> Vec7 {
    accelerations_with(params, kinds, state, &state.swing_trig(), u, forces)
}

/// [`accelerations`] with the state's [`HookTrig`] at hand (the
/// integrator's form).
#[inline(always)]
pub(crate) fn accelerations_with(
    params: &CraneParams,
    kinds: [DriveKind; 3],
    state: &HookState,
    trig: &HookTrig,
    u: [f64; 3],
    forces: Option<&BodyForces>,
) -> Vec7 {
    use DriveKind::{Force as F, Kinematic as K};
    // The force axes, in order: the system solved is sized to them.
    match kinds {
        [K, K, K] => {
            let swing = kinematic_swing_with(params, state, trig, u, forces);
            Vec7::from([u[0], u[1], u[2], swing[0], swing[1], swing[2], swing[3]])
        }
        [F, K, K] => with_force_axes(params, state, trig, u, forces, [PHI]),
        [K, F, K] => with_force_axes(params, state, trig, u, forces, [R]),
        [K, K, F] => with_force_axes(params, state, trig, u, forces, [L]),
        [F, F, K] => with_force_axes(params, state, trig, u, forces, [PHI, R]),
        [F, K, F] => with_force_axes(params, state, trig, u, forces, [PHI, L]),
        [K, F, F] => with_force_axes(params, state, trig, u, forces, [R, L]),
        [F, F, F] => with_force_axes(params, state, trig, u, forces, [PHI, R, L]),
    }
}

/// [`accelerations`] with the axes `free` force drives (`u` their
/// generalised forces) and the others kinematic (`u` their accelerations).
#[inline(always)]
fn with_force_axes<const N: usize>(
    params: &CraneParams,
    state: &HookState,
    trig: &HookTrig,
    u: [f64; 3],
    forces: Option<&BodyForces>,
    free: [usize; N],
) -> Vec7 {
    let bodies = kinematics(state, params.rigging_length, trig);
    let (mass, bias) = mass_matrix_and_bias_of(params, state, &bodies);
    let mut rhs = damping_forces(params, &state.qd) - bias;
    if let Some(forces) = forces {
        rhs += generalised_forces(&bodies, forces);
    }
    for &axis in &free {
        rhs[axis] += u[axis];
    }
    solve_by_swing_block(&mass, &rhs, u, free)
}

/// The swing block `[[D1, C], [Cᵀ, D2]]` of the hook model's mass matrix
/// (rows and columns α1, β1, α2, β2; see [`kinematic_swing`] for its
/// structure), factored by eliminating the hook's rows: the 2×2 Schur
/// complement `S = D2 − Cᵀ D1⁻¹ C` and the reciprocals that solve with it.
struct SwingBlock {
    /// `1 / diag(D1)`.
    inverse_d1: [f64; 2],
    /// `C` (hook rows, payload columns).
    coupling: [[f64; 2]; 2],
    /// `D1⁻¹ C`.
    w: [[f64; 2]; 2],
    /// `S⁻¹ = [[a, b], [b, d]]` as `(a, b, d)`.
    inverse_schur: [f64; 3],
}

impl SwingBlock {
    /// From `D1`, `D2` (diagonals) and `C`; `None` if the block is not
    /// positive definite (a degenerate state).
    #[inline(always)]
    fn new(d1: [f64; 2], d2: [f64; 2], coupling: [[f64; 2]; 2]) -> Option<Self> {
        if !(d1[0] > 0.0 && d1[1] > 0.0) {
            return None;
        }
        let inverse_d1 = [1.0 / d1[0], 1.0 / d1[1]];
        let w = [coupling[0].map(|v| v * inverse_d1[0]), coupling[1].map(|v| v * inverse_d1[1])];
        let s11 = d2[0] - coupling[0][0] * w[0][0] - coupling[1][0] * w[1][0];
        let s12 = -coupling[0][0] * w[0][1] - coupling[1][0] * w[1][1];
        let s22 = d2[1] - coupling[0][1] * w[0][1] - coupling[1][1] * w[1][1];
        let det = s11 * s22 - s12 * s12;
        if !(s11 > 0.0 && det > 0.0) {
            return None;
        }
        let inverse_det = 1.0 / det;
        Some(Self { inverse_d1, coupling, w, inverse_schur: [s22 * inverse_det, -s12 * inverse_det, s11 * inverse_det] })
    }

    /// `(x1, x2)` with `[[D1, C], [Cᵀ, D2]] (x1, x2) = (r1, r2)` (the hook's
    /// rows, then the payload's).
    #[inline(always)]
    fn solve(&self, r1: [f64; 2], r2: [f64; 2]) -> [f64; 4] {
        let (w, c, [a, b, d]) = (&self.w, &self.coupling, self.inverse_schur);
        let rhs = [r2[0] - w[0][0] * r1[0] - w[1][0] * r1[1], r2[1] - w[0][1] * r1[0] - w[1][1] * r1[1]];
        let x2 = [a * rhs[0] + b * rhs[1], b * rhs[0] + d * rhs[1]];
        let x1 = [
            (r1[0] - c[0][0] * x2[0] - c[0][1] * x2[1]) * self.inverse_d1[0],
            (r1[1] - c[1][0] * x2[0] - c[1][1] * x2[1]) * self.inverse_d1[1],
        ];
        [x1[0], x1[1], x2[0], x2[1]]
    }
}

/// The swing rows and columns `α1, β1, α2, β2` of the hook model.
const SWING: [usize; 4] = [ALPHA, BETA, ALPHA2, BETA2];

/// Solves `M q̈ = rhs` for the axes `free` (in order) and the others'
/// accelerations given in `u`, by block elimination of the swing:
/// `M_SS⁻¹` from its structure ([`SwingBlock`]; its `(α1, β1)` and
/// `(α2, β2)` entries vanish, the ropes' angle derivatives being
/// orthogonal), then the free axes' `N×N` system
/// `(M_FF − M_FS M_SS⁻¹ M_SF) q̈_F = rhs_F − M_FS M_SS⁻¹ rhs_S`, by Cholesky. The same solution as
/// [`super::solve_partitioned`] of the full 7×7 system (to rounding, tested) at
/// a fraction of its work. NaNs if the system is not positive definite.
fn solve_by_swing_block<const N: usize>(mass: &Mat7, rhs: &Vec7, u: [f64; 3], free: [usize; N]) -> Vec7 {
    let Some(block) = SwingBlock::new(
        [mass[(ALPHA, ALPHA)], mass[(BETA, BETA)]],
        [mass[(ALPHA2, ALPHA2)], mass[(BETA2, BETA2)]],
        [[mass[(ALPHA, ALPHA2)], mass[(ALPHA, BETA2)]], [mass[(BETA, ALPHA2)], mass[(BETA, BETA2)]]],
    ) else {
        return Vec7::repeat(f64::NAN);
    };
    let swing = |v: &Vec7| block.solve([v[ALPHA], v[BETA]], [v[ALPHA2], v[BETA2]]);
    // The prescribed axes' columns moved to the right-hand side.
    let mut b = *rhs;
    for (k, &value) in u.iter().enumerate() {
        if !free.contains(&k) {
            b -= mass.column(k) * value;
        }
    }
    let y = swing(&b);
    // `M_SS⁻¹ M_Sk` of each free axis k.
    let columns = free.map(|k| swing(&mass.column(k).into_owned()));
    let across = |i: usize, x: &[f64; 4]| (0..4).map(|s| mass[(i, SWING[s])] * x[s]).sum::<f64>();
    let reduced = SMatrix::<f64, N, N>::from_fn(|i, j| mass[(free[i], free[j])] - across(free[i], &columns[j]));
    let g = SVector::<f64, N>::from_fn(|i, _| b[free[i]] - across(free[i], &y));
    let Some(axes) = reduced.cholesky().map(|chol| chol.solve(&g)) else {
        return Vec7::repeat(f64::NAN);
    };
    let mut out = Vec7::from([u[0], u[1], u[2], 0.0, 0.0, 0.0, 0.0]);
    for (i, &k) in free.iter().enumerate() {
        out[k] = axes[i];
    }
    for (s, &row) in SWING.iter().enumerate() {
        out[row] = y[s] - (0..N).map(|i| columns[i][s] * axes[i]).sum::<f64>();
    }
    out
}

/// Swing accelerations `(α̈1, β̈1, α̈2, β̈2)` for prescribed `(φ̈, r̈, l̈)`:
/// the four swing rows `Σ_i m_i J_iSᵀ (J_iS q̈_S + a_i) = Q_S` (S the swing
/// columns, `a_i = J_iA u + J̇_i q̇ + g e_z` the body's acceleration with
/// the swing held, A the axes).
///
/// The swing block of `M` is `[[D1, C], [Cᵀ, D2]]` with diagonal
/// `D1 = m l² diag(cos²β1, 1)`, `D2 = m_p d² diag(cos²β2, 1)` (the columns
/// `∂u/∂α`, `∂u/∂β` of each rope are orthogonal, of lengths `cos β` and 1)
/// and `C = m_p l d [∂u1/∂α1, ∂u1/∂β1]ᵀ [∂u2/∂α2, ∂u2/∂β2]`, so it is solved
/// by eliminating the hook's rows (a 2×2 Schur complement), not by a 4×4
/// factorisation. NaNs if the block is not positive definite (a degenerate
/// state), which the domain guard turns into a fault.
#[inline(always)]
pub fn kinematic_swing(params: &CraneParams, state: &HookState, u: [f64; 3], forces: Option<&BodyForces>) -> [f64; 4] {
    kinematic_swing_with(params, state, &state.swing_trig(), u, forces)
}

/// [`kinematic_swing`] with the state's [`HookTrig`] at hand.
///
/// Each rope's rows are divided by its length and solved for
/// `(l α̈1, l β̈1, d α̈2, d β̈2)`, so that the columns are the unit
/// derivatives of [`Direction`]: `D1 = m diag(cos²β1, 1)`,
/// `D2 = m_p diag(cos²β2, 1)`, `C = m_p [∂u1/∂α1, ∂u1/∂β1]ᵀ [∂u2/∂α2, ∂u2/∂β2]`.
/// The horizontal-only terms (the slew column `e_z × ρ`, Coriolis and
/// centripetal) are formed in `(e_r, e_t)` alone.
#[inline(always)]
fn kinematic_swing_with(params: &CraneParams, state: &HookState, trig: &HookTrig, u: [f64; 3], forces: Option<&BodyForces>) -> [f64; 4] {
    let (q, qd) = (&state.q, &state.qd);
    let (d, m_h, m_p, c) = (params.rigging_length, params.hook_mass, params.payload_mass, params.swing_damping);
    let (l, ld, om) = (q[L], qd[L], qd[PHI]);
    let rope = direction(&trig.rope, qd[ALPHA], qd[BETA]);
    let sling = direction(&trig.sling, qd[ALPHA2], qd[BETA2]);
    let (hang, swing) = (rope.dir * l, rope.dir * ld + rope.turning * l);
    let rho_h = Vector3::new(q[R] + hang.x, hang.y, hang.z);
    let rel_h = Vector3::new(qd[R] + swing.x, swing.y, swing.z);
    let (rho_p, rel_p) = (rho_h + sling.dir * d, rel_h + sling.turning * d);
    // The slew column e_z × ρ times φ̈ plus the frame's terms
    // ([`frame_terms`]): their (e_r, e_t) components, the e_z ones being zero.
    let horizontal = |rho: &Vector3<f64>, rel: &Vector3<f64>| {
        let frame = frame_terms(om, rho, rel);
        [frame.x - rho.y * u[0], frame.y + rho.x * u[0]]
    };
    // Each body's acceleration with the swing held (J_iA u + J̇_i q̇) plus
    // gravity: the trolley's r̈, the hoist's l̈ u1 and the rope's turning are
    // shared.
    let common = Vector3::new(u[1], 0.0, params.gravity) + rope.dir * u[2] + rope.turning * (2.0 * ld) + rope.second * l;
    let (h, p) = (horizontal(&rho_h, &rel_h), horizontal(&rho_p, &rel_p));
    let a_h = Vector3::new(common.x + h[0], common.y + h[1], common.z);
    let below = common + sling.second * d;
    let a_p = Vector3::new(below.x + p[0], below.y + p[1], below.z);
    let hook_rows = a_h * m_h + a_p * m_p;
    let payload_rows = a_p * m_p;
    let (inverse_l, inverse_d) = (1.0 / l, 1.0 / d);
    // `∂u/∂α` has no e_t component: its products skip it.
    let along_a = |v: &Vector3<f64>, u_a: &Vector3<f64>| v.x * u_a.x + v.z * u_a.z;
    let mut r1 = [-along_a(&hook_rows, &rope.u_a) - c * qd[ALPHA] * inverse_l, -hook_rows.dot(&rope.u_b) - c * qd[BETA] * inverse_l];
    let mut r2 =
        [-along_a(&payload_rows, &sling.u_a) - c * qd[ALPHA2] * inverse_d, -payload_rows.dot(&sling.u_b) - c * qd[BETA2] * inverse_d];
    if let Some(f) = forces {
        // J_hᵀ F_h + J_pᵀ F_p on the swing columns, divided by the lengths.
        let on_hook = f.hook + f.payload;
        r1 = [r1[0] + along_a(&on_hook, &rope.u_a), r1[1] + on_hook.dot(&rope.u_b)];
        r2 = [r2[0] + along_a(&f.payload, &sling.u_a), r2[1] + f.payload.dot(&sling.u_b)];
    }
    let m = m_h + m_p;
    let (cb1, cb2) = (trig.rope.cb, trig.sling.cb);
    let coupling = [
        [m_p * along_a(&sling.u_a, &rope.u_a), m_p * along_a(&sling.u_b, &rope.u_a)],
        [m_p * along_a(&rope.u_b, &sling.u_a), m_p * rope.u_b.dot(&sling.u_b)],
    ];
    match SwingBlock::new([m * cb1 * cb1, m], [m_p * cb2 * cb2, m_p], coupling) {
        Some(block) => {
            let [a1, b1, a2, b2] = block.solve(r1, r2);
            [a1 * inverse_l, b1 * inverse_l, a2 * inverse_d, b2 * inverse_d]
        }
        None => [f64::NAN; 4],
    }
}

/// RK4 substeps for a control period `dt` from `state`: at least `fewest`,
/// and enough for [`crate::limits::MIN_SUBSTEPS_PER_SWING`] per period of
/// the hook block's fast swing at the shortest rope of the period (the
/// start's, less the hoist's travel at its start rate), at most
/// [`crate::limits::MAX_SUBSTEPS`]. `params` are the episode's own: a
/// fixed count must resolve the fastest corner of the randomization (the
/// heaviest payload on the lightest hook and shortest rigging) at
/// `rope_min` in every step of every episode, while most draws swing
/// slower, and the fast swing is 1.3–2 times slower at a 30 m rope than at
/// 2 m; the accuracy rule is the single pendulum's, where it is needed.
/// Deterministic: a function of the parameters and the start state,
/// whatever the threads. A state outside the domain (NaN) keeps `fewest`
/// (its step faults).
#[inline]
pub(crate) fn substeps(params: &CraneParams, state: &HookState, dt: f64, fewest: usize) -> usize {
    let rope = (state.q[L] + state.qd[L].min(0.0) * dt).max(params.rope_min);
    let (_, fast) = pendulum_frequencies(params.hook_mass, params.payload_mass, rope, params.rigging_length, params.gravity);
    let needed = (dt * fast * crate::limits::MIN_SUBSTEPS_PER_SWING / std::f64::consts::TAU).ceil();
    if needed > fewest as f64 { (needed as usize).min(crate::limits::MAX_SUBSTEPS) } else { fewest }
}

/// Total mechanical energy `T + V` [J], `V = g (m_h Z_h + m_p Z_p)` (zero at
/// the suspension height).
pub fn energy(params: &CraneParams, state: &HookState) -> f64 {
    let (mass, _) = mass_matrix_and_bias(params, state);
    let z = params.hook_mass * state.hook_position().z + params.payload_mass * state.payload_position(params.rigging_length).z;
    0.5 * state.qd.dot(&(mass * state.qd)) + params.gravity * z
}

/// Generalised momentum `p = M q̇`; `p[PHI]` is the vertical angular
/// momentum of the whole crane [kg·m²/s].
pub fn momentum(params: &CraneParams, state: &HookState) -> Vec7 {
    let (mass, _) = mass_matrix_and_bias(params, state);
    mass * state.qd
}
