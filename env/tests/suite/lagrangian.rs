//! The assembled mass matrix and bias terms against an independently computed
//! Lagrangian: `T` and `V` are written out from their definitions (`docs/model.md`,
//! "Equations of motion": the energies in the inertial frame) and differentiated by complex
//! steps, which are exact to machine precision.

use cranegym_env::physics::{self};
use cranegym_env::{CraneParams, CraneState, DriveKind, Vec5};
use nalgebra::{Complex, ComplexField};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

type C = Complex<f64>;

/// Kinetic energy from the definition: bridge, trolley, hoist and the
/// payload's inertial velocity in the rotating frame `v = ρ̇_rel + Ω e_z × ρ`.
fn kinetic<S: ComplexField<RealField = f64> + Copy>(p: &CraneParams, q: [S; 5], qd: [S; 5]) -> S {
    let [_, r, l, a, b] = q;
    let [om, rd, ld, ad, bd] = qd;
    let half = S::from_real(0.5);
    let x = r + l * a.sin() * b.cos();
    let y = l * b.sin();
    let xd = rd + ld * a.sin() * b.cos() + l * ad * a.cos() * b.cos() - l * bd * a.sin() * b.sin();
    let yd = ld * b.sin() + l * bd * b.cos();
    let zd = -ld * a.cos() * b.cos() + l * ad * a.sin() * b.cos() + l * bd * a.cos() * b.sin();
    let (vr, vt, vz) = (xd - om * y, yd + om * x, zd);
    let bridge = half * S::from_real(p.bridge_inertia) * om * om;
    let trolley = half * S::from_real(p.trolley_mass) * (rd * rd + r * r * om * om);
    let hoist = half * S::from_real(p.hoist_mass) * ld * ld;
    let payload = half * S::from_real(p.payload_mass) * (vr * vr + vt * vt + vz * vz);
    bridge + trolley + hoist + payload
}

fn potential<S: ComplexField<RealField = f64> + Copy>(p: &CraneParams, q: [S; 5]) -> S {
    let [_, _, l, a, b] = q;
    S::from_real(p.payload_mass * p.gravity) * (-l * a.cos() * b.cos())
}

const STEP: f64 = 1e-30;

fn real(v: [f64; 5]) -> [C; 5] {
    v.map(|x| C::new(x, 0.0))
}

fn unit(i: usize) -> [f64; 5] {
    let mut e = [0.0; 5];
    e[i] = 1.0;
    e
}

/// Mass matrix entry by polarization of the quadratic form `T(q, ·)`; exact
/// because `T` is quadratic in `q̇`.
fn mass_entry(p: &CraneParams, q: [C; 5], i: usize, j: usize) -> C {
    if i == j {
        return kinetic(p, q, real(unit(i))) * C::new(2.0, 0.0);
    }
    let mut both = unit(i);
    both[j] = 1.0;
    kinetic(p, q, real(both)) - kinetic(p, q, real(unit(i))) - kinetic(p, q, real(unit(j)))
}

fn shifted(q: [f64; 5], k: usize) -> [C; 5] {
    let mut z = real(q);
    z[k] += C::new(0.0, STEP);
    z
}

/// `M` and `h = Ṁ q̇ − ∂T/∂q + ∂V/∂q` (Lagrange's equations with `q̈ = 0`).
#[allow(clippy::needless_range_loop)] // index loops read as the formulas
fn reference(p: &CraneParams, q: [f64; 5], qd: [f64; 5]) -> ([[f64; 5]; 5], [f64; 5]) {
    let mut mass = [[0.0; 5]; 5];
    let mut bias = [0.0; 5];
    for i in 0..5 {
        for j in 0..5 {
            mass[i][j] = mass_entry(p, real(q), i, j).re;
        }
    }
    for i in 0..5 {
        let mut mdot_qd = 0.0;
        for j in 0..5 {
            for k in 0..5 {
                let dm = mass_entry(p, shifted(q, k), i, j).im / STEP;
                mdot_qd += dm * qd[k] * qd[j];
            }
        }
        let dt_dq = kinetic(p, shifted(q, i), real(qd)).im / STEP;
        let dv_dq = potential(p, shifted(q, i)).im / STEP;
        bias[i] = mdot_qd - dt_dq + dv_dq;
    }
    (mass, bias)
}

fn random_case(rng: &mut Pcg64) -> (CraneParams, CraneState) {
    let params = CraneParams {
        bridge_inertia: rng.random_range(1e6..1e8),
        trolley_mass: rng.random_range(1e3..1e5),
        payload_mass: rng.random_range(1e3..2e5),
        hoist_mass: rng.random_range(0.0..1e4),
        ..CraneParams::default()
    };
    let q = Vec5::new(
        rng.random_range(-3.0..3.0),
        rng.random_range(-19.0..19.0),
        rng.random_range(2.0..44.0),
        rng.random_range(-1.2..1.2),
        rng.random_range(-1.2..1.2),
    );
    let qd = Vec5::from_fn(|_, _| rng.random_range(-0.5..0.5));
    (params, CraneState { q, qd })
}

#[test]
fn mass_matrix_and_bias_match_the_lagrangian() {
    let mut rng = Pcg64::seed_from_u64(7);
    for _ in 0..200 {
        let (params, state) = random_case(&mut rng);
        let (mass, bias) = physics::mass_matrix_and_bias(&params, &state);
        let (mass_ref, bias_ref) = reference(&params, state.q.into(), state.qd.into());
        let mass_scale = mass.abs().max();
        for i in 0..5 {
            for j in 0..5 {
                let err = (mass[(i, j)] - mass_ref[i][j]).abs() / mass_scale;
                assert!(err < 1e-13, "M[{i}][{j}] = {} vs {} at {state:?}", mass[(i, j)], mass_ref[i][j]);
            }
        }
        let bias_scale = bias_ref.iter().fold(params.payload_mass * params.gravity, |m, v| m.max(v.abs()));
        for i in 0..5 {
            let err = (bias[i] - bias_ref[i]).abs() / bias_scale;
            assert!(err < 1e-12, "h[{i}] = {} vs {} at {state:?}", bias[i], bias_ref[i]);
        }
    }
}

/// `docs/model.md` ("Equations of motion") lists the entries of `M`; the assembly must reproduce
/// each formula (and zeros elsewhere).
#[test]
fn mass_matrix_matches_the_listed_entries() {
    let mut rng = Pcg64::seed_from_u64(11);
    for _ in 0..50 {
        let (p, state) = random_case(&mut rng);
        let (mass, _) = physics::mass_matrix_and_bias(&p, &state);
        let [_, r, l, a, b]: [f64; 5] = state.q.into();
        let (sa, ca, sb, cb) = (a.sin(), a.cos(), b.sin(), b.cos());
        let m2 = p.payload_mass;
        let listed = [
            ((0, 0), p.bridge_inertia + p.trolley_mass * r * r + m2 * ((r + l * sa * cb).powi(2) + l * l * sb * sb)),
            ((0, 1), -m2 * l * sb),
            ((0, 2), m2 * r * sb),
            ((0, 3), -m2 * l * l * ca * sb * cb),
            ((0, 4), m2 * l * (l * sa + r * cb)),
            ((1, 1), p.trolley_mass + m2),
            ((1, 2), m2 * sa * cb),
            ((1, 3), m2 * l * ca * cb),
            ((1, 4), -m2 * l * sa * sb),
            ((2, 2), m2 + p.hoist_mass),
            ((2, 3), 0.0),
            ((2, 4), 0.0),
            ((3, 3), m2 * l * l * cb * cb),
            ((3, 4), 0.0),
            ((4, 4), m2 * l * l),
        ];
        for ((i, j), value) in listed {
            let scale = mass.abs().max();
            assert!((mass[(i, j)] - value).abs() < 1e-13 * scale, "M[{i}][{j}]");
            assert!((mass[(j, i)] - value).abs() < 1e-13 * scale, "M[{j}][{i}]");
        }
    }
}

/// The closed-form swing rows of the kinematic model equal the swing rows of
/// the full system solved with prescribed axis accelerations.
#[test]
fn kinematic_closed_form_matches_the_partitioned_solve() {
    let mut rng = Pcg64::seed_from_u64(3);
    for _ in 0..200 {
        let (mut params, state) = random_case(&mut rng);
        params.swing_damping = rng.random_range(0.0..1e5);
        let u = [rng.random_range(-0.01..0.01), rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3)];
        let (add, bdd) = physics::kinematic_swing(&params, &state, u);
        let (mass, bias) = physics::mass_matrix_and_bias(&params, &state);
        let rhs = physics::damping_forces(&params, &state.qd) - bias;
        let full = physics::solve_partitioned(&mass, &rhs, [Some(u[0]), Some(u[1]), Some(u[2]), None, None]);
        let scale = 1.0 + full[3].abs().max(full[4].abs());
        assert!((add - full[3]).abs() < 1e-11 * scale, "alpha: {add} vs {}", full[3]);
        assert!((bdd - full[4]).abs() < 1e-11 * scale, "beta: {bdd} vs {}", full[4]);
    }
}

/// Mixed drives: a force axis with a given force gives the same accelerations
/// as the all-force solve, and the prescribed kinematic accelerations come out
/// exactly.
#[test]
fn mixed_drives_are_consistent_with_the_full_solve() {
    let mut rng = Pcg64::seed_from_u64(5);
    for _ in 0..100 {
        let (params, state) = random_case(&mut rng);
        let forces = [rng.random_range(-1e5..1e5), rng.random_range(-1e4..1e4), -params.payload_mass * params.gravity];
        let all_force = physics::accelerations(&params, [DriveKind::Force; 3], &state, forces);
        let mixed = physics::accelerations(
            &params,
            [DriveKind::Force, DriveKind::Force, DriveKind::Kinematic],
            &state,
            [forces[0], forces[1], all_force[2]],
        );
        for i in 0..5 {
            assert!((mixed[i] - all_force[i]).abs() < 1e-9 * (1.0 + all_force[i].abs()), "row {i}");
        }
    }
}
