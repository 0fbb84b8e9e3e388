//! The hook block and rigging (`docs/model.md`, "Hook block and rigging"):
//! the 7-coordinate double pendulum against an independent Lagrangian
//! (complex-step derivatives of `T − V` written from their definitions), the
//! closed-form small-oscillation frequencies on a fixed support and with a
//! free trolley, energy conservation, and the reduction to the single
//! pendulum as the rigging shrinks.

use std::f64::consts::PI;

use cranegym_env::physics::hook::{self, ALPHA2, BETA2};
use cranegym_env::physics::{self, ALPHA, BETA, L, PHI, R};
use cranegym_env::{BodyForces, CraneParams, CraneState, DriveKind, HookState, Vec5, Vec7, simulate};
use nalgebra::{Complex, ComplexField, DMatrix, Matrix2, Matrix3, SymmetricEigen, Vector3};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

const K: DriveKind = DriveKind::Kinematic;
const F: DriveKind = DriveKind::Force;

type C = Complex<f64>;

/// A crane with a 10 t hook block and 3 m of rigging under a 60 t payload.
fn rigged() -> CraneParams {
    CraneParams { hook_mass: 1.0e4, payload_mass: 6.0e4, rigging_length: 3.0, ..CraneParams::default() }
}

fn hook_state(q: [f64; 7], qd: [f64; 7]) -> HookState {
    HookState { q: Vec7::from(q), qd: Vec7::from(qd) }
}

fn row_state(row: &[f64; 14]) -> HookState {
    hook_state(row[..7].try_into().expect("q"), row[7..].try_into().expect("qd"))
}

/// `u(α, β) = (sα cβ, sβ, −cα cβ)` and its time derivative.
fn unit<S: ComplexField<RealField = f64> + Copy>(a: S, b: S, ad: S, bd: S) -> ([S; 3], [S; 3]) {
    let (sa, ca, sb, cb) = (a.sin(), a.cos(), b.sin(), b.cos());
    ([sa * cb, sb, -ca * cb], [ca * cb * ad - sa * sb * bd, cb * bd, sa * cb * ad + ca * sb * bd])
}

/// Kinetic energy from the definition: the bodies' inertial velocities in
/// the rotating frame, `v = ρ̇_rel + Ω e_z × ρ`.
fn kinetic<S: ComplexField<RealField = f64> + Copy>(p: &CraneParams, q: [S; 7], qd: [S; 7]) -> S {
    let [_, r, l, a1, b1, a2, b2] = q;
    let [om, rd, ld, ad1, bd1, ad2, bd2] = qd;
    let d = S::from_real(p.rigging_length);
    let half = S::from_real(0.5);
    let (u1, du1) = unit(a1, b1, ad1, bd1);
    let (u2, du2) = unit(a2, b2, ad2, bd2);
    let zero = S::from_real(0.0);
    let trolley = [r, zero, zero];
    let trolley_rate = [rd, zero, zero];
    let mut hook_pos = [zero; 3];
    let mut hook_vel = [zero; 3];
    let mut load_pos = [zero; 3];
    let mut load_vel = [zero; 3];
    for i in 0..3 {
        hook_pos[i] = trolley[i] + l * u1[i];
        hook_vel[i] = trolley_rate[i] + ld * u1[i] + l * du1[i];
        load_pos[i] = hook_pos[i] + d * u2[i];
        load_vel[i] = hook_vel[i] + d * du2[i];
    }
    let speed2 = |pos: [S; 3], vel: [S; 3]| {
        let (vr, vt, vz) = (vel[0] - om * pos[1], vel[1] + om * pos[0], vel[2]);
        vr * vr + vt * vt + vz * vz
    };
    let bridge = half * S::from_real(p.bridge_inertia) * om * om;
    let trolley = half * S::from_real(p.trolley_mass) * (rd * rd + r * r * om * om);
    let hoist = half * S::from_real(p.hoist_mass) * ld * ld;
    bridge
        + trolley
        + hoist
        + half * S::from_real(p.hook_mass) * speed2(hook_pos, hook_vel)
        + half * S::from_real(p.payload_mass) * speed2(load_pos, load_vel)
}

fn potential<S: ComplexField<RealField = f64> + Copy>(p: &CraneParams, q: [S; 7]) -> S {
    let [_, _, l, a1, b1, a2, b2] = q;
    let z_hook = -l * a1.cos() * b1.cos();
    let z_load = z_hook - S::from_real(p.rigging_length) * a2.cos() * b2.cos();
    S::from_real(p.gravity) * (S::from_real(p.hook_mass) * z_hook + S::from_real(p.payload_mass) * z_load)
}

const STEP: f64 = 1e-30;

fn real(v: [f64; 7]) -> [C; 7] {
    v.map(|x| C::new(x, 0.0))
}

fn unit_vector(i: usize) -> [f64; 7] {
    let mut e = [0.0; 7];
    e[i] = 1.0;
    e
}

fn mass_entry(p: &CraneParams, q: [C; 7], i: usize, j: usize) -> C {
    if i == j {
        return kinetic(p, q, real(unit_vector(i))) * C::new(2.0, 0.0);
    }
    let mut both = unit_vector(i);
    both[j] = 1.0;
    kinetic(p, q, real(both)) - kinetic(p, q, real(unit_vector(i))) - kinetic(p, q, real(unit_vector(j)))
}

fn shifted(q: [f64; 7], k: usize) -> [C; 7] {
    let mut z = real(q);
    z[k] += C::new(0.0, STEP);
    z
}

/// `M` and `h = Ṁ q̇ − ∂T/∂q + ∂V/∂q` from Lagrange's equations.
#[allow(clippy::needless_range_loop)] // index loops read as the formulas
fn reference(p: &CraneParams, q: [f64; 7], qd: [f64; 7]) -> ([[f64; 7]; 7], [f64; 7]) {
    let mut mass = [[0.0; 7]; 7];
    let mut bias = [0.0; 7];
    for i in 0..7 {
        for j in 0..7 {
            mass[i][j] = mass_entry(p, real(q), i, j).re;
        }
        let mut mdot_qd = 0.0;
        for j in 0..7 {
            for k in 0..7 {
                mdot_qd += mass_entry(p, shifted(q, k), i, j).im / STEP * qd[k] * qd[j];
            }
        }
        bias[i] = mdot_qd - kinetic(p, shifted(q, i), real(qd)).im / STEP + potential(p, shifted(q, i)).im / STEP;
    }
    (mass, bias)
}

fn random_case(rng: &mut Pcg64) -> (CraneParams, HookState) {
    let params = CraneParams {
        bridge_inertia: rng.random_range(1e6..1e8),
        trolley_mass: rng.random_range(1e3..1e5),
        payload_mass: rng.random_range(1e3..2e5),
        hook_mass: rng.random_range(1e2..2e4),
        hoist_mass: rng.random_range(0.0..1e4),
        rigging_length: rng.random_range(0.2..10.0),
        ..CraneParams::default()
    };
    let mut q = Vec7::from_fn(|_, _| rng.random_range(-1.2..1.2));
    q[PHI] = rng.random_range(-3.0..3.0);
    q[R] = rng.random_range(-19.0..19.0);
    q[L] = rng.random_range(2.0..44.0);
    let qd = Vec7::from_fn(|_, _| rng.random_range(-0.5..0.5));
    (params, HookState { q, qd })
}

#[test]
fn hook_mass_matrix_and_bias_match_the_lagrangian() {
    let mut rng = Pcg64::seed_from_u64(17);
    for _ in 0..200 {
        let (params, state) = random_case(&mut rng);
        let (mass, bias) = hook::mass_matrix_and_bias(&params, &state);
        let (mass_ref, bias_ref) = reference(&params, state.q.into(), state.qd.into());
        let mass_scale = mass.abs().max();
        for i in 0..7 {
            for j in 0..7 {
                let err = (mass[(i, j)] - mass_ref[i][j]).abs() / mass_scale;
                assert!(err < 1e-13, "M[{i}][{j}] = {} vs {} at {state:?}", mass[(i, j)], mass_ref[i][j]);
            }
        }
        let weight = (params.payload_mass + params.hook_mass) * params.gravity;
        let bias_scale = bias_ref.iter().fold(weight, |m, v| m.max(v.abs()));
        for i in 0..7 {
            assert!((bias[i] - bias_ref[i]).abs() / bias_scale < 1e-12, "h[{i}] = {} vs {} at {state:?}", bias[i], bias_ref[i]);
        }
    }
}

/// The kinematic path (the four swing rows, solved alone) and the force
/// and mixed drives' block elimination of the swing equal the full 7×7
/// partitioned solve, with damping and external forces.
#[test]
fn hook_structured_solves_match_the_partitioned_solve() {
    let mut rng = Pcg64::seed_from_u64(19);
    for case in 0..800 {
        let (mut params, state) = random_case(&mut rng);
        params.swing_damping = rng.random_range(0.0..1e5);
        let kinds = [[K; 3], [F, F, K], [K, F, F], [F; 3]][case % 4];
        // An acceleration for a kinematic axis, a torque or force for a force axis.
        let u: [f64; 3] = std::array::from_fn(|axis| match kinds[axis] {
            K => rng.random_range(-1.0..1.0) * [0.01, 0.3, 0.3][axis],
            F => rng.random_range(-1.0..1.0) * [1e7, 1e5, 1e5][axis] - if axis == L { 1.0e6 } else { 0.0 },
        });
        let forces = BodyForces {
            payload: Vector3::from_fn(|_, _| rng.random_range(-1e4..1e4)),
            hook: Vector3::from_fn(|_, _| rng.random_range(-1e3..1e3)),
        };
        let fast = hook::accelerations(&params, kinds, &state, u, Some(&forces));
        let (mass, bias) = hook::mass_matrix_and_bias(&params, &state);
        let bodies_q = {
            // J_hᵀ F_h + J_pᵀ F_p from the velocities' linearity in q̇.
            let mut q = Vec7::zeros();
            for k in 0..7 {
                let mut probe = state;
                probe.qd = Vec7::from(unit_vector(k));
                q[k] = probe.hook_velocity(params.rigging_length).dot(&forces.hook)
                    + probe.payload_velocity(params.rigging_length).dot(&forces.payload);
            }
            q
        };
        let mut rhs = hook::damping_forces(&params, &state.qd) - bias + bodies_q;
        let mut prescribed = [None; 7];
        for axis in 0..3 {
            match kinds[axis] {
                K => prescribed[axis] = Some(u[axis]),
                F => rhs[axis] += u[axis],
            }
        }
        let full = physics::solve_partitioned(&mass, &rhs, prescribed);
        let scale = 1.0 + full.amax();
        for i in 0..7 {
            assert!((fast[i] - full[i]).abs() < 1e-10 * scale, "{kinds:?} row {i}: {} vs {}", fast[i], full[i]);
        }
    }
}

/// Downward zero crossings of `signal`, linearly interpolated.
fn mean_period(signal: &[f64], dt: f64) -> f64 {
    let crossings: Vec<f64> = signal
        .windows(2)
        .enumerate()
        .filter(|(_, w)| w[0] > 0.0 && w[1] <= 0.0)
        .map(|(k, w)| (k as f64 + w[0] / (w[0] - w[1])) * dt)
        .collect();
    assert!(crossings.len() >= 3, "too few oscillations");
    (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64
}

/// Generalised eigenfrequencies of `K − ω² M` (symmetric, `M` SPD), ascending,
/// with their mode shapes.
fn modes(mass: &DMatrix<f64>, stiffness: &DMatrix<f64>) -> Vec<(f64, Vec<f64>)> {
    let chol = mass.clone().cholesky().expect("M SPD");
    let l_inv = chol.l().try_inverse().expect("L invertible");
    let eigen = SymmetricEigen::new(&l_inv * stiffness * l_inv.transpose());
    let mut out: Vec<(f64, Vec<f64>)> = (0..eigen.eigenvalues.len())
        .map(|i| {
            let shape = l_inv.transpose() * eigen.eigenvectors.column(i);
            (eigen.eigenvalues[i].max(0.0).sqrt(), shape.iter().copied().collect())
        })
        .collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

/// The linearisation at rest of the Rust model in the coordinates `idx`:
/// `M` at rest and `K = ∂h/∂q` by central differences.
fn linearised(params: &CraneParams, rest: &HookState, idx: &[usize]) -> (DMatrix<f64>, DMatrix<f64>) {
    let (mass, _) = hook::mass_matrix_and_bias(params, rest);
    let n = idx.len();
    let m = DMatrix::from_fn(n, n, |i, j| mass[(idx[i], idx[j])]);
    let eps = 1e-6;
    let k = DMatrix::from_fn(n, n, |i, j| {
        let (mut plus, mut minus) = (*rest, *rest);
        plus.q[idx[j]] += eps;
        minus.q[idx[j]] -= eps;
        (hook::mass_matrix_and_bias(params, &plus).1[idx[i]] - hook::mass_matrix_and_bias(params, &minus).1[idx[i]]) / (2.0 * eps)
    });
    (m, k)
}

/// The frequency of a pure mode in simulation: start in the mode's shape at
/// a small amplitude (1e-5 rad) and time its modal coordinate `cᵀ M x` (which the
/// M-orthogonal other modes do not enter).
fn simulated_frequency(params: &CraneParams, kinds: [DriveKind; 3], rest: &HookState, idx: &[usize], shape: &[f64], period: f64) -> f64 {
    let mut start = *rest;
    // Small enough that the amplitude's effect on the frequency (amplified by
    // the mass ratio in a light hook's fast mode) stays below 1e-6.
    let scale = 1e-5 / shape.iter().map(|c| c.abs()).fold(0.0, f64::max);
    for (k, &i) in idx.iter().enumerate() {
        start.q[i] += scale * shape[k];
    }
    let (mass, _) = linearised(params, rest, idx);
    let dt = period / 200.0;
    // Substeps enough for the fast mode at the shortest rope (the step check).
    let rows = simulate(params, kinds, start, &vec![[0.0; 3]; 2000], dt, 20).expect("simulate");
    let modal: Vec<f64> = rows
        .iter()
        .map(|row| {
            let x = nalgebra::DVector::from_fn(idx.len(), |k, _| row[idx[k]] - rest.q[idx[k]]);
            nalgebra::DVector::from_column_slice(shape).dot(&(&mass * x))
        })
        .collect();
    2.0 * PI / mean_period(&modal, dt)
}

#[test]
fn double_pendulum_frequencies_on_a_fixed_support() {
    for (hook_mass, payload_mass, rope, rigging) in [(1.0e4, 6.0e4, 10.0, 3.0), (2.0e3, 1.0e5, 25.0, 1.0), (5.0e4, 5.0e4, 4.0, 8.0)] {
        let params = CraneParams { hook_mass, payload_mass, rigging_length: rigging, ..CraneParams::default() };
        let (g, m1, m, l, d) = (params.gravity, hook_mass, hook_mass + payload_mass, rope, rigging);
        // ω² = g/(2 m1 l d) [m (l + d) ± √(m (m (l + d)² − 4 m1 l d))].
        let root = (m * (m * (l + d).powi(2) - 4.0 * m1 * l * d)).sqrt();
        let expected = [(g / (2.0 * m1 * l * d) * (m * (l + d) - root)).sqrt(), (g / (2.0 * m1 * l * d) * (m * (l + d) + root)).sqrt()];
        let (slow, fast) = hook::pendulum_frequencies(hook_mass, payload_mass, rope, rigging, g);
        assert!((slow / expected[0] - 1.0).abs() < 1e-12 && (fast / expected[1] - 1.0).abs() < 1e-12, "{slow} {fast} vs {expected:?}");

        let rest = hook_state([0.0, 10.0, rope, 0.0, 0.0, 0.0, 0.0], [0.0; 7]);
        let idx = [ALPHA, ALPHA2];
        let (mass, stiffness) = linearised(&params, &rest, &idx);
        let found = modes(&mass, &stiffness);
        for (k, (omega, shape)) in found.iter().enumerate() {
            assert!((omega / expected[k] - 1.0).abs() < 1e-7, "eigen {k}: {omega} vs {}", expected[k]);
            let simulated = simulated_frequency(&params, [K; 3], &rest, &idx, shape, 2.0 * PI / omega);
            assert!((simulated / expected[k] - 1.0).abs() < 1e-5, "simulated {k}: {simulated} vs {}", expected[k]);
        }
        // The tangential plane has the same two frequencies.
        let (mass, stiffness) = linearised(&params, &rest, &[BETA, BETA2]);
        for (k, (omega, _)) in modes(&mass, &stiffness).iter().enumerate() {
            assert!((omega / expected[k] - 1.0).abs() < 1e-7, "tangential {k}");
        }
        // The slow mode's shape, as the task's amplitude uses it.
        let (c1, c2) = hook::slow_mode_shape(hook_mass, payload_mass, rope, rigging, g);
        let shape = &found[0].1;
        assert!(((shape[1] / shape[0]) / (c2 / c1) - 1.0).abs() < 1e-6, "slow mode shape");
    }
}

/// A free trolley (force drive, no force) of mass `m_t` carrying the double
/// pendulum: the linearised 3-dof system in `(r, α1, α2)` has
/// `M = [[m_t + m, m l, m_p d], [m l, m l², m_p l d], [m_p d, m_p l d, m_p d²]]`,
/// `K = diag(0, m g l, m_p g d)`; eliminating `r` (its momentum is
/// conserved) leaves the Schur complement `M_θθ − M_θr M_rθ / M_rr` against
/// `K_θθ`, whose two frequencies are the roots of a quadratic in `ω²`.
#[test]
fn free_trolley_with_a_hook_block_gives_the_coupled_frequencies() {
    let p = rigged();
    let (g, mt, m1, m2, l, d) = (p.gravity, p.trolley_mass, p.hook_mass, p.payload_mass, 12.0, p.rigging_length);
    let m = m1 + m2;
    let full = Matrix3::new(mt + m, m * l, m2 * d, m * l, m * l * l, m2 * l * d, m2 * d, m2 * l * d, m2 * d * d);
    let coupling = nalgebra::Vector2::new(full[(0, 1)], full[(0, 2)]);
    let reduced = Matrix2::new(full[(1, 1)], full[(1, 2)], full[(2, 1)], full[(2, 2)]) - coupling * coupling.transpose() / full[(0, 0)];
    let stiff = Matrix2::new(m * g * l, 0.0, 0.0, m2 * g * d);
    // det(K − ω² M_r) = 0: a ω⁴ − b ω² + c = 0.
    let a = reduced.determinant();
    let b = stiff[(0, 0)] * reduced[(1, 1)] + stiff[(1, 1)] * reduced[(0, 0)];
    let c = stiff.determinant();
    let disc = (b * b - 4.0 * a * c).sqrt();
    let expected = [((b - disc) / (2.0 * a)).sqrt(), ((b + disc) / (2.0 * a)).sqrt()];
    // The free trolley stiffens both modes against the fixed support.
    let fixed = hook::pendulum_frequencies(m1, m2, l, d, g);
    assert!(expected[0] > fixed.0 * 1.01 && expected[1] > fixed.1 * 1.001, "{expected:?} vs {fixed:?}");

    let rest = hook_state([0.0, 5.0, l, 0.0, 0.0, 0.0, 0.0], [0.0; 7]);
    let idx = [R, ALPHA, ALPHA2];
    let (mass, stiffness) = linearised(&p, &rest, &idx);
    let found = modes(&mass, &stiffness);
    assert!(found[0].0 < 1e-3, "the free trolley's rigid mode: {}", found[0].0);
    for k in 0..2 {
        let (omega, shape) = &found[k + 1];
        assert!((omega / expected[k] - 1.0).abs() < 1e-7, "eigen {k}: {omega} vs {}", expected[k]);
        let simulated = simulated_frequency(&p, [K, F, K], &rest, &idx, shape, 2.0 * PI / omega);
        assert!((simulated / expected[k] - 1.0).abs() < 1e-5, "simulated {k}: {simulated} vs {}", expected[k]);
    }
}

#[test]
fn hook_energy_is_conserved_with_the_axes_at_rest() {
    let p = CraneParams { trolley_min: -1e4, trolley_max: 1e4, ..rigged() };
    // Free slew and trolley (force drives, no force), hoist held: a
    // conservative system whose energy and angular momentum must stay.
    let initial = hook_state([0.3, 8.0, 9.0, 0.15, -0.1, 0.25, 0.05], [0.01, 0.05, 0.0, -0.05, 0.08, 0.1, -0.1]);
    let rows = simulate(&p, [F, F, K], initial, &vec![[0.0; 3]; 6000], 0.1, 8).expect("simulate");
    let e0 = hook::energy(&p, &initial);
    let p0 = hook::momentum(&p, &initial)[PHI];
    let swing_energy = (p.payload_mass + p.hook_mass) * p.gravity * initial.q[L] * (1.0 - 0.25_f64.cos());
    for row in &rows {
        let s = row_state(row);
        assert!((hook::energy(&p, &s) - e0).abs() / swing_energy < 1e-5, "energy drift at {s:?}");
        // RK4's drift over 600 s (five times the single pendulum's check).
        let dp = (hook::momentum(&p, &s)[PHI] - p0).abs() / p0.abs();
        assert!(dp < 5e-7, "angular momentum drift {dp}");
    }
    // Kinematic drives at rest: the support is fixed, the swing energy stays.
    let rows = simulate(&p, [K; 3], initial.with_axes_at_rest(), &vec![[0.0; 3]; 6000], 0.1, 8).expect("simulate");
    let e0 = hook::energy(&p, &initial.with_axes_at_rest());
    let mut travelled: f64 = 0.0;
    for row in &rows {
        let s = row_state(row);
        assert!((hook::energy(&p, &s) - e0).abs() / swing_energy < 1e-5, "energy drift at rest {s:?}");
        travelled = travelled.max((s.q[ALPHA2] - s.q[ALPHA]).abs());
    }
    // The payload swung against the hook: both modes are in the motion.
    assert!(travelled > 0.05, "{travelled}");
}

/// Trait-free helper: the state with the axes' rates zeroed.
trait AxesAtRest {
    fn with_axes_at_rest(&self) -> Self;
}

impl AxesAtRest for HookState {
    fn with_axes_at_rest(&self) -> Self {
        let mut s = *self;
        for axis in [PHI, R, L] {
            s.qd[axis] = 0.0;
        }
        s
    }
}

/// As the rigging shrinks, the hook model's hook (and payload) follow the
/// single pendulum of mass `m_h + m_p`, the error falling with `d`; at
/// `d = 0` the single pendulum is the model itself, which the rest of the
/// suite pins.
#[test]
fn short_rigging_reduces_to_the_single_pendulum() {
    let base = CraneParams { hook_mass: 2.0e4, payload_mass: 8.0e4, trolley_min: -1e4, trolley_max: 1e4, ..CraneParams::default() };
    let single = CraneParams { payload_mass: 1.0e5, hook_mass: 0.0, ..base };
    let mut inputs = vec![[0.0, 0.1, 0.0]; 100];
    inputs.extend(vec![[0.0; 3]; 500]);
    let (dt, substeps) = (0.05, 10);
    let start = CraneState { q: Vec5::new(0.0, 0.0, 10.0, 0.05, -0.02), qd: Vec5::zeros() };
    let reference = simulate(&single, [K; 3], start, &inputs, dt, substeps).expect("single");
    // The same single pendulum with the hook mass counted separately.
    let split =
        simulate(&CraneParams { payload_mass: 8.0e4, hook_mass: 2.0e4, ..base }, [K; 3], start, &inputs, dt, substeps).expect("split");
    for (a, b) in reference.iter().zip(&split) {
        for i in 0..10 {
            assert!((a[i] - b[i]).abs() <= 1e-12 * (1.0 + a[i].abs()), "m_p + m_h is the suspended mass");
        }
    }
    let mut errors = Vec::new();
    for d in [0.4, 0.1, 0.025] {
        let params = CraneParams { rigging_length: d, ..base };
        // The payload in line with the rope, as the single pendulum's mass.
        let initial = hook_state([0.0, 0.0, 10.0, 0.05, -0.02, 0.05, -0.02], [0.0; 7]);
        let rows = simulate(&params, [K; 3], initial, &inputs, dt, substeps).expect("hook");
        let error =
            rows.iter().zip(&reference).map(|(h, s)| (h[ALPHA] - s[ALPHA]).abs().max((h[BETA] - s[BETA]).abs())).fold(0.0, f64::max);
        errors.push(error);
    }
    // First order in d: the slow mode's length is l + d m_p / m, and its
    // phase drifts over the 30 s (0.025 rad at d = 0.4 m).
    assert!(errors[2] < 2e-3, "{errors:?}");
    assert!(errors[1] < errors[0] / 3.0 && errors[2] < errors[1] / 3.0, "the error falls with d: {errors:?}");
}

/// The hook model refuses the wrong state type, and without rigging the
/// single pendulum refuses the 7 coordinates.
#[test]
fn simulate_takes_the_state_of_the_configured_model() {
    let initial = CraneState { q: Vec5::new(0.0, 5.0, 10.0, 0.0, 0.0), qd: Vec5::zeros() };
    let err = simulate(&rigged(), [K; 3], initial, &[[0.0; 3]], 0.1, 4).expect_err("5 coordinates under rigging");
    assert!(err.to_string().contains("rigging_length = 3"), "{err}");
    let err = simulate(&CraneParams::default(), [K; 3], hook_state([0.0, 5.0, 10.0, 0.0, 0.0, 0.0, 0.0], [0.0; 7]), &[[0.0; 3]], 0.1, 4)
        .expect_err("7 coordinates without rigging");
    assert!(err.to_string().contains("rigging_length = 0"), "{err}");
    let rows =
        simulate(&rigged(), [K; 3], hook_state([0.0, 5.0, 10.0, 0.0, 0.0, 0.1, 0.0], [0.0; 7]), &[[0.0; 3]; 3], 0.1, 4).expect("rows");
    assert_eq!(rows.len(), 4);
    assert_eq!(rows[0].len(), 14);
}

/// Bad hook parameters are refused with the field, the value and the range.
#[test]
fn bad_hook_parameters_are_refused() {
    for (params, field, needle) in [
        (CraneParams { hook_mass: -1.0, ..CraneParams::default() }, "crane.hook_mass", ">= 0"),
        (CraneParams { hook_mass: 1e3, rigging_length: -0.5, ..CraneParams::default() }, "crane.rigging_length", "[0, 20]"),
        (CraneParams { hook_mass: 1e3, rigging_length: 25.0, ..CraneParams::default() }, "crane.rigging_length", "[0, 20]"),
        (CraneParams { hook_mass: 0.0, rigging_length: 2.0, ..CraneParams::default() }, "crane.hook_mass", "> 0 kg under rigging"),
        (CraneParams { hook_mass: f64::NAN, ..CraneParams::default() }, "crane.hook_mass", "finite"),
    ] {
        let message = params.validate().expect_err("refused").to_string();
        assert!(message.contains(field) && message.contains(needle), "{message}");
    }
    assert!(rigged().validate().is_ok());
}

/// External forces enter as `Jᵀ F`: a horizontal force on a payload at rest
/// under a fixed support accelerates its swing by `F / (m_p d)` relative to
/// the hook, and none (`None`) leaves the accelerations bit for bit.
#[test]
fn body_forces_enter_as_generalised_forces() {
    let p = rigged();
    let rest = hook_state([0.0, 5.0, 10.0, 0.0, 0.0, 0.0, 0.0], [0.0; 7]);
    let none = hook::accelerations(&p, [K; 3], &rest, [0.0; 3], None);
    let zero = hook::accelerations(&p, [K; 3], &rest, [0.0; 3], Some(&BodyForces::default()));
    assert_eq!(none, zero);
    let push = BodyForces { payload: Vector3::new(1000.0, 0.0, 0.0), hook: Vector3::zeros() };
    let qdd = hook::accelerations(&p, [K; 3], &rest, [0.0; 3], Some(&push));
    // At rest with the payload below the hook the horizontal equations are
    // m_h l α̈1 … solved exactly by the 2×2 system in (α1, α2):
    let (m1, m2, l, d) = (p.hook_mass, p.payload_mass, 10.0, p.rigging_length);
    let mass = Matrix2::new((m1 + m2) * l * l, m2 * l * d, m2 * l * d, m2 * d * d);
    let expected = mass.lu().solve(&nalgebra::Vector2::new(1000.0 * l, 1000.0 * d)).expect("solve");
    assert!((qdd[ALPHA] - expected[0]).abs() < 1e-12 && (qdd[ALPHA2] - expected[1]).abs() < 1e-12, "{qdd:?} vs {expected:?}");
    // The single pendulum: the same force at its payload, bit for bit
    // without one.
    let single = CraneState { q: Vec5::new(0.0, 5.0, 10.0, 0.1, 0.05), qd: Vec5::new(0.01, 0.1, 0.0, 0.02, -0.03) };
    for kinds in [[K; 3], [F, F, K]] {
        let base = physics::accelerations(&CraneParams::default(), kinds, &single, [0.0, 0.0, 0.0]);
        assert_eq!(physics::accelerations_under(&CraneParams::default(), kinds, &single, [0.0; 3], None), base);
        let pushed = physics::accelerations_under(&CraneParams::default(), kinds, &single, [0.0; 3], Some(&push));
        let (mass, _) = physics::mass_matrix_and_bias(&CraneParams::default(), &single);
        let change = mass * (pushed - base);
        let q = single_generalised(&single, &push.payload);
        for i in 0..5 {
            if kinds[i.min(2)] == F || i >= 3 {
                assert!((change[i] - q[i]).abs() < 1e-6 * (1.0 + q[i].abs()), "row {i}: {} vs {}", change[i], q[i]);
            }
        }
    }
}

/// `Jᵀ F` of the single pendulum from the payload velocity's linearity in q̇.
fn single_generalised(state: &CraneState, force: &Vector3<f64>) -> Vec5 {
    Vec5::from_fn(|k, _| {
        let mut probe = *state;
        probe.qd = Vec5::zeros();
        probe.qd[k] = 1.0;
        probe.payload_velocity().dot(force)
    })
}

/// The kinematic polar crane with a 10 t hook block and 3 m of rigging.
fn hook_config(extra: &str) -> cranegym_env::ValidConfig {
    let text = format!("[crane]\nhook_mass = 1.0e4\nrigging_length = 3.0\n{extra}");
    cranegym_env::EnvConfig::load("polar_crane_kinematic", Some(text.parse().expect("toml"))).expect("hook config")
}

/// With rigging the observation gains the payload's four swing entries
/// (last), the task scores the payload's position, and the swing limit and
/// amplitude read the payload's swing.
#[test]
fn a_hook_config_observes_and_scores_the_payload() {
    use std::sync::Arc;
    let plain = cranegym_env::EnvConfig::load("polar_crane_kinematic", None).expect("config");
    let config = hook_config("[task]\nstart = { swing_radial = 0.02, swing_tangential = -0.01 }\n");
    let size = cranegym_env::observation_size(&config);
    assert_eq!(size, cranegym_env::observation_size(&plain) + 4);
    let names = cranegym_env::observation_names(&config);
    assert_eq!(names.len(), size);
    assert_eq!(
        &names[size - 4..],
        ["payload_swing_radial", "payload_swing_tangential", "payload_swing_radial_rate", "payload_swing_tangential_rate"]
    );
    let mut env = cranegym_env::CraneEnv::new(Arc::new(config.clone().into_inner()), 5);
    let rigging = env.state().rigging.expect("the payload's swing");
    assert_eq!(rigging.angles, [0.02, -0.01], "the payload starts in line with the rope");
    let mut obs = vec![0.0f32; size];
    let (mut moved, mut apart) = (0.0f64, 0.0f64);
    for k in 0..300 {
        let action = if k < 60 { [1.0f32, 1.0] } else { [0.0, 0.0] };
        let t = env.step(&action);
        env.observe(&mut obs);
        let state = env.state();
        let rigging = state.rigging.expect("rigging");
        let limit = config.task.swing_limit;
        assert!((f64::from(obs[size - 4]) - rigging.angles[0] / limit).abs() < 1e-6, "step {k}");
        assert!((f64::from(obs[size - 3]) - rigging.angles[1] / limit).abs() < 1e-6, "step {k}");
        let hook = HookState::new(&state.crane, &rigging);
        let payload = hook.payload_position(env.episode().params.rigging_length);
        let target = env.episode().target;
        let (s, c) = (target.slew - state.crane.q[PHI]).sin_cos();
        let error = ((target.trolley * c - payload.x).powi(2) + (target.trolley * s - payload.y).powi(2)).sqrt();
        assert!((t.position_error - error).abs() < 1e-9, "step {k}: the payload's position error");
        moved = moved.max(t.swing_amplitude);
        apart = apart.max((rigging.angles[0] - state.crane.q[ALPHA]).abs());
        if t.terminated() || t.truncated() {
            break;
        }
    }
    assert!(moved > 0.005 && apart > 1e-4, "the move swung the payload against the hook: {moved} {apart}");
}

/// The swing amplitude with rigging: zero at rest, and for a small pure
/// slow-mode swing the amplitude of the payload's angle about the trolley.
#[test]
fn the_rigged_swing_amplitude_is_the_slow_modes_payload_angle() {
    use std::sync::Arc;
    let config = hook_config("[task]\nstart = { swing_radial = 0.0, swing_tangential = 0.0 }\n");
    let p = CraneParams { hook_mass: 1.0e4, rigging_length: 3.0, ..config.crane };
    let env = cranegym_env::CraneEnv::new(Arc::new(config.clone().into_inner()), 1);
    let l = env.state().crane.q[L];
    let (c1, c2) = hook::slow_mode_shape(p.hook_mass, env.episode().params.payload_mass, l, p.rigging_length, p.gravity);
    // Start in the slow mode with the payload 0.01 rad about the trolley.
    let theta = 0.01;
    let s = theta * (l + p.rigging_length) / (l * c1 + p.rigging_length * c2);
    let mut state = env.state().clone();
    state.crane.q[ALPHA] = s * c1;
    state.rigging = Some(cranegym_env::Rigging { angles: [s * c2, 0.0], rates: [0.0; 2] });
    let t = cranegym_env::step(&config, env.episode(), &mut state, &[0.0, 0.0]);
    assert!((t.swing_amplitude / theta - 1.0).abs() < 1e-3, "{} vs {theta}", t.swing_amplitude);
}

#[test]
fn rigging_randomized_across_zero_is_refused() {
    let text = "[crane]\nhook_mass = 1.0e4\n[randomize]\nrigging_length = { uniform = [0.0, 4.0] }\n";
    let err = cranegym_env::EnvConfig::load("polar_crane_kinematic", Some(text.parse().expect("toml"))).expect_err("refused");
    let message = err.to_string();
    assert!(message.contains("randomize.rigging_length") && message.contains("all > 0"), "{message}");
    let text = "[crane]\nhook_mass = 1.0e4\n[randomize]\nrigging_length = { uniform = [1.0, 4.0] }\n";
    let config = cranegym_env::EnvConfig::load("polar_crane_kinematic", Some(text.parse().expect("toml"))).expect("randomized rigging");
    let plain = cranegym_env::EnvConfig::load("polar_crane_kinematic", None).expect("config");
    assert_eq!(cranegym_env::observation_size(&config), cranegym_env::observation_size(&plain) + 4);
}

/// A snapshot carries the payload's swing: a restored hook batch's envs
/// continue bit for bit.
#[test]
fn a_hook_snapshot_restores_the_payloads_swing() {
    use cranegym_env::{AutoReset, Batch};
    let config = hook_config("[task]\nstart = { swing_radial = { uniform = [-0.02, 0.02] } }\n");
    let batch = Batch::new(config.clone(), 3, 7, Some(1), AutoReset::NextStep).expect("batch");
    let mut originals: Vec<_> = batch.envs().to_vec();
    for env in &mut originals {
        for _ in 0..20 {
            env.step(&[0.7, -0.4]);
        }
    }
    let restored = Batch::restore(config, Some(1), AutoReset::NextStep, &batch.snapshot().expect("snapshot")).expect("restore");
    let mut copies: Vec<_> = restored.envs().to_vec();
    for (original, copy) in originals.iter_mut().zip(&mut copies) {
        for _ in 0..20 {
            copy.step(&[0.7, -0.4]);
        }
        assert_eq!(original.state(), copy.state());
        assert!(copy.state().rigging.is_some_and(|r| r.rates[0] != 0.0), "the payload swings");
        for _ in 0..20 {
            assert_eq!(original.step(&[-0.2, 0.3]), copy.step(&[-0.2, 0.3]));
        }
        assert_eq!(original.state(), copy.state());
    }
}

/// The hook model takes the RK4 substeps its fast swing needs at the
/// step's rope (10 per period, the single pendulum's rule), and at least
/// `sim.substeps`: a step asked for one substep is, bit for bit, the step
/// at the count the rule gives. A config whose fastest corner would need
/// more than `limits::MAX_SUBSTEPS` is refused, naming `dt`, the bound and
/// the parameters that set it.
#[test]
fn the_hook_model_takes_the_substeps_its_fast_swing_needs() {
    use cranegym_env::physics::Mechanics;
    let params = CraneParams { hook_mass: 1.0e4, rigging_length: 5.0, ..CraneParams::default() };
    // 100 t under a 10 t hook on 5 m of rigging: the fast swing's period is
    // 0.73 s at the 2 m rope (2 substeps at dt = 0.1 s) and 1.22 s at 20 m (1).
    for (rope, period, expected) in [(2.0, 0.73, 2), (20.0, 1.22, 1)] {
        let (_, fast) = hook::pendulum_frequencies(1.0e4, 1.0e5, rope, 5.0, 9.81);
        assert!((2.0 * PI / fast - period).abs() < 0.01, "{}", 2.0 * PI / fast);
        let start = hook_state([0.0, 5.0, rope, 0.05, 0.02, -0.03, 0.01], [0.0; 7]);
        assert_eq!(start.substeps(&params, 0.1, 1), expected);
        assert_eq!(start.substeps(&params, 0.1, 4), 4, "sim.substeps is the fewest");
        let inputs = [[0.0; 3]; 50];
        assert_eq!(simulate(&params, [K; 3], start, &inputs, 0.1, 1), simulate(&params, [K; 3], start, &inputs, 0.1, expected));
    }
    // Lowering the rope: the count is the shortest rope's of the step.
    let at = |rope_rate: f64| hook_state([0.0, 5.0, 6.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, rope_rate, 0.0, 0.0, 0.0, 0.0]);
    assert_eq!(at(0.0).substeps(&params, 0.1, 1), 1);
    assert_eq!(at(20.0).substeps(&params, 0.1, 1), 1);
    assert_eq!(at(-20.0).substeps(&params, 0.1, 1), 2);

    let refused =
        |text: &str| cranegym_env::EnvConfig::load("polar_crane_kinematic", Some(text.parse().expect("toml"))).expect_err(text).to_string();
    let message = refused("[crane]\nhook_mass = 1.0e4\nrigging_length = 1.0e-7\n");
    let parts = ["sim.dt", "fast swing", "rigging_length = 0.0000001", "at 1000 substep(s)", "MAX_SUBSTEPS"];
    assert!(parts.iter().all(|part| message.contains(part)), "{message}");
    // Randomized rigging: the corner that swings fastest.
    let message = refused("[crane]\nhook_mass = 1.0e4\n[randomize]\nrigging_length = { uniform = [1.0e-7, 4.0] }\n");
    assert!(message.contains("rigging_length = 0.0000001"), "{message}");
    let tiny = CraneParams { rigging_length: 1.0e-7, ..params };
    let start = hook_state([0.0, 5.0, 10.0, 0.0, 0.0, 0.0, 0.0], [0.0; 7]);
    let err = simulate(&tiny, [K; 3], start, &[[0.0; 3]], 0.1, 1).expect_err("simulate");
    assert!(err.to_string().contains("fast swing"), "{err}");
}

/// The rule's accuracy where the task reads it: a 4 m trolley move (0.1
/// m/s² for 1.7 s each way) and 25 s of swing after it, at corners of the
/// `hook` suite and under the bench's 217 t payload; the payload's angles
/// at the rule's substeps stay within 1e-5 rad of 40 substeps per step
/// (2.4e-6 rad measured; the suite's swing tolerance is about 1e-2 rad).
#[test]
fn the_hook_models_substeps_keep_the_payloads_swing_accurate() {
    for (hook_mass, payload_mass, rigging_length, rope) in
        [(5.0e3, 3.0e4, 2.0, 3.0), (5.0e3, 3.0e4, 2.0, 10.0), (1.0e4, 1.0e4, 5.0, 20.0), (1.0e4, 2.17e5, 4.0, 15.0)]
    {
        let params = CraneParams { hook_mass, payload_mass, rigging_length, ..CraneParams::default() };
        let start = hook_state([0.0, 5.0, rope, 0.0, 0.0, 0.0, 0.0], [0.0; 7]);
        let mut inputs = vec![[0.0; 3]; 300];
        inputs[..17].iter_mut().for_each(|u| u[1] = 0.1);
        inputs[30..47].iter_mut().for_each(|u| u[1] = -0.1);
        let rule = simulate(&params, [K; 3], start, &inputs, 0.1, 1).expect("rule");
        let fine = simulate(&params, [K; 3], start, &inputs, 0.1, 40).expect("fine");
        let peak = fine.iter().map(|row| row[ALPHA2].abs().max(row[BETA2].abs())).fold(0.0, f64::max);
        let error = rule.iter().zip(&fine).flat_map(|(a, b)| [ALPHA2, BETA2].map(|i| (a[i] - b[i]).abs())).fold(0.0, f64::max);
        assert!(peak > 0.01 && error < 1.0e-5, "{params:?} at {rope} m: peak {peak:e}, error {error:e} rad");
    }
}
