"""The LQR through a hook block: the double pendulum's linear model, its weights, its gains."""

import numpy as np
import pytest
import scipy.linalg
from conftest import assert_lqr_settles_a_standing_sway

from cranegym import ShapeError, _native, evaluation, load_config, simulate
from cranegym.evaluation import lqr

HOOK = lqr.HookBlock(hook_mass=1.0e4, payload_mass=1.75e4, rigging=5.0)


def closed_form_frequencies(hook, rope, gravity):
    """env/src/model/modes.rs pendulum_frequencies: the roots of m_h l d ω⁴ − m g (l + d) ω² + m g² = 0."""
    m1, m, l, d = hook.hook_mass, hook.hook_mass + hook.payload_mass, rope, hook.rigging
    root = np.sqrt(m * (m * (l + d) ** 2 - 4.0 * m1 * l * d))
    scale = gravity / (2.0 * m1 * l * d)
    return np.sqrt(scale * (m * (l + d) - root)), np.sqrt(scale * (m * (l + d) + root))


def trolley_model():
    return lqr.axis_models(load_config("polar_crane"))[1]


@pytest.mark.parametrize("rope", [2.0, 10.0, 44.0])
@pytest.mark.parametrize("hook", [HOOK, lqr.HookBlock(5.0e3, 3.0e4, 2.0), lqr.HookBlock(1.5e4, 5.0e3, 8.0)])
def test_the_free_double_pendulum_swings_at_the_closed_form_frequencies(rope, hook):
    model = trolley_model()
    a, _ = lqr.linear_model(model, rope, hook)
    # The suspension held: the swing block (θ1, θ̇1, θ2, θ̇2) alone.
    eigenvalues = np.linalg.eigvals(a[2:, 2:])
    np.testing.assert_allclose(eigenvalues.real, 0.0, atol=1e-9)
    omegas = np.sort(np.abs(eigenvalues.imag))
    slow, fast = closed_form_frequencies(hook, rope, model.gravity)
    np.testing.assert_allclose(omegas, [slow, slow, fast, fast], rtol=1e-10)


def test_the_double_pendulum_reduces_to_the_single_pendulum():
    model = trolley_model()
    single_a, single_b = lqr.linear_model(model, 12.0)
    # A massless payload: the hook is the single pendulum and nothing couples back into it.
    a, b = lqr.linear_model(model, 12.0, lqr.HookBlock(1.0e4, 0.0, 5.0))
    np.testing.assert_array_equal(a[:4, :4], single_a)
    np.testing.assert_array_equal(b[:4], single_b)
    assert np.all(a[:4, 4:] == 0.0)
    # A vanishing rigging: the slow mode is the pendulum of the rope, the fast one leaves.
    slow, fast = closed_form_frequencies(lqr.HookBlock(1.0e4, 1.75e4, 1e-6), 12.0, model.gravity)
    assert slow == pytest.approx(np.sqrt(model.gravity / 12.0), rel=1e-6) and fast > 1e3
    # Single-pendulum weights are Bryson's.
    np.testing.assert_array_equal(lqr.swing_weight(model, 12.0, 0.01), np.diag([1e4, 1e4 * 12.0 / model.gravity]))


def test_the_linear_model_follows_the_nonlinear_hook_model_under_a_trolley_move():
    # The exact model (Rust, no small-angle simplification) under a kinematic trolley: a
    # 0.05 m/s² pulse of 2 s each way; the linear model integrated exactly under the same
    # piecewise-constant acceleration. Swing ~0.01 rad: the neglected cubic terms are ~1e-4 relative.
    rope, dt = 12.0, 0.1
    params = {"hook_mass": HOOK.hook_mass, "payload_mass": HOOK.payload_mass, "rigging_length": HOOK.rigging}
    accel = np.zeros(300)
    accel[:20], accel[20:40] = 0.05, -0.05
    inputs = np.zeros((300, 3))
    inputs[:, 1] = accel
    rows = simulate(params, [0.0, 10.0, rope, 0.0, 0.0, 0.0, 0.0], [0.0] * 7, inputs, dt, "kinematic", substeps=4)
    model = trolley_model()
    a, b = lqr.linear_model(model, rope, HOOK)
    # The swing rows under a suspension acceleration a = v̇ = (u − v) / τ: their input
    # column is B's times τ (the v column of A is its negative).
    swing_a = a[2:, 2:]
    swing_b = b[2:, 0] * model.lag
    step = scipy.linalg.expm(np.block([[swing_a, swing_b[:, None]], [np.zeros((1, 5))]]) * dt)
    state, states = np.zeros(4), [np.zeros(4)]
    for u in accel:
        state = step[:4, :4] @ state + step[:4, 4] * u
        states.append(state)
    linear = np.array(states)
    exact = rows[:, [3, 10, 5, 12]]  # α1, α̇1, α2, α̇2
    assert np.max(np.abs(exact[:, 0])) > 0.005
    np.testing.assert_allclose(linear, exact, atol=1e-3 * np.max(np.abs(exact)))


def test_the_swing_weight_is_the_scored_energy_over_its_value_at_the_tolerance():
    model, rope, tolerance = trolley_model(), 12.0, 0.01
    weight = lqr.swing_weight(model, rope, tolerance, HOOK)
    m_h, m_p, d, g = HOOK.hook_mass, HOOK.payload_mass, HOOK.rigging, model.gravity
    slow, _ = closed_form_frequencies(HOOK, rope, g)
    # env/src/model/modes.rs slow_mode_shape: θ2 / θ1 of the slow mode.
    c2 = (m_h + m_p) * (g - slow**2 * rope) / (slow**2 * m_p * d)
    # A slow-mode swing whose payload angle about the trolley is the tolerance: at rest in
    # its extreme, and passing the vertical at the mode's frequency; both cost 1.
    scale = tolerance * (rope + d) / (rope + d * c2)
    extreme = scale * np.array([1.0, 0.0, c2, 0.0])
    passing = scale * slow * np.array([0.0, 1.0, 0.0, c2])
    assert extreme @ weight @ extreme == pytest.approx(1.0, rel=1e-12)
    assert passing @ weight @ passing == pytest.approx(1.0, rel=1e-12)


def test_the_hook_suite_designs_six_gains_at_the_centre_of_its_ranges():
    overrides = evaluation.suites()["hook"]["overrides"]
    document = load_config("polar_crane", overrides)
    # hook 5-15 t, payload 5-30 t, rigging 2-8 m (suites.toml).
    assert lqr.hook_block(document) == lqr.HookBlock(1.0e4, 1.75e4, 5.0)
    assert lqr.hook_block(load_config("polar_crane")) is None
    # A log-uniform range's centre is the geometric mean, a choice's the mean.
    other = {
        "sim": {"substeps": 2},
        "crane": {"hook_mass": 1.0e4, "rigging_length": 5.0},
        "randomize": {"hook_mass": {"loguniform": [5.0e3, 2.0e4]}, "payload_mass": {"choice": [1.0e4, 2.0e4]}},
    }
    assert lqr.hook_block(load_config("polar_crane", other)) == lqr.HookBlock(1.0e4, 1.5e4, 5.0)
    ropes, gains = lqr.gain_schedule("polar_crane", overrides)
    assert gains.shape == (lqr.SCHEDULE_POINTS, 2, 6)
    assert lqr.gain_schedule("polar_crane")[1].shape == (lqr.SCHEDULE_POINTS, 2, 4)


@pytest.mark.parametrize(
    "hook",
    [HOOK, *(lqr.HookBlock(h, p, d) for h in (5.0e3, 1.5e4) for p in (5.0e3, 3.0e4) for d in (2.0, 8.0))],
    ids=lambda h: f"{h.hook_mass:.0f}kg-{h.payload_mass:.0f}kg-{h.rigging:.0f}m",
)
def test_the_hook_schedule_stabilises_the_linear_double_pendulum_over_the_suites_ranges(hook):
    # Designed at the centre of the ranges, checked at the centre and at every corner.
    overrides = evaluation.suites()["hook"]["overrides"]
    document = load_config("polar_crane", overrides)
    ropes, gains = lqr.gain_schedule("polar_crane", overrides)
    for rope, rope_gains in zip(ropes, gains, strict=True):
        for model, gain in zip(lqr.axis_models(document), rope_gains, strict=True):
            a, b = lqr.linear_model(model, rope, hook)
            closed = np.linalg.eigvals(a - b @ gain[None, :])
            assert np.max(closed.real) < -1e-3, (model.name, rope, closed)


def test_a_wrong_shaped_schedule_is_refused_with_the_allowed_shapes():
    run = _native.Evaluation("polar_crane", 2, 0, None, 0)
    with pytest.raises(ShapeError, match=r"`gains`: expected \(3, 2, 4\) or \(3, 2, 6\), got \[3, 2, 5\]"):
        run.run_lqr(np.array([5.0, 10.0, 20.0]), np.zeros((3, 2, 5)))


def test_the_single_pendulum_gains_on_the_hook_alone_leave_long_ropes_unstable():
    # What a rope-angle sensor alone supports: the single pendulum's gains (of the
    # total mass) on the hook's swing. On the double pendulum at the hook suite's
    # centre their closed loop grows at the longest rope; the six-state gains damp it.
    overrides = evaluation.suites()["hook"]["overrides"]
    document = load_config("polar_crane", overrides)
    hook = lqr.hook_block(document)
    assert hook is not None
    task, rope = document["task"], document["crane"]["rope_max"]
    for model in lqr.axis_models(document):
        a, b = lqr.linear_model(model, rope, hook)
        single = lqr.lqr_gain(model, rope, task["position_tolerance"], task["swing_tolerance"])
        hook_only = np.concatenate([single, [0.0, 0.0]])
        full = lqr.lqr_gain(model, rope, task["position_tolerance"], task["swing_tolerance"], hook)
        assert np.max(np.linalg.eigvals(a - b @ hook_only[None, :]).real) > 0.0, model.name
        assert np.max(np.linalg.eigvals(a - b @ full[None, :]).real) < -1e-2, model.name


def test_the_hook_lqr_damps_a_sway_through_a_hook_block_in_the_nonlinear_model():
    # No move, hook and payload swung by 0.03 rad in both directions (a mix of both
    # modes). Without feedback the swing stays; the six-state LQR settles it.
    assert_lqr_settles_a_standing_sway(evaluation.suites()["hook"]["overrides"])
