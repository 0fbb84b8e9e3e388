"""Property-based fuzzing (issue 9) of every front end — configs and
overrides, actions, seeds, policy files, ``simulate`` and the CLI: each call
either succeeds or raises one of the package's errors (or a ``TypeError``
for an argument of the wrong type); none aborts, panics (pyo3's
``PanicException`` is a ``BaseException`` and would escape these checks) or
hangs, and the env stays usable afterwards.

Bounded in time: a fixed number of examples per property, no deadline (the
first call of a property also pays for imports and thread pools).
"""

import json

import numpy as np
import pytest
from conftest import policy_document
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

import cranegym
from cranegym import CraneEnv, CraneVectorEnv, _native
from cranegym.cli import main

PACKAGE_ERRORS = (
    cranegym.ConfigError,
    cranegym.ShapeError,
    cranegym.NonFiniteError,
    cranegym.SimulationError,
    cranegym.StateError,
)
EXPECTED = (*PACKAGE_ERRORS, TypeError)
FUZZ = settings(
    max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture], database=None
)

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.sampled_from([0, 1, -1, 0.1, 1e-9, 1e9, 2**64, 5.0e4, 1000, 10**9]),
)
scalars = st.one_of(numbers, st.booleans(), st.text(max_size=8), st.none())
values = st.recursive(
    scalars, lambda inner: st.one_of(st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=6), inner, max_size=3)), max_leaves=6
)
distributions = st.one_of(
    numbers,
    st.fixed_dictionaries({"uniform": st.lists(numbers, min_size=0, max_size=3)}),
    st.fixed_dictionaries({"loguniform": st.lists(numbers, min_size=2, max_size=2)}),
    st.fixed_dictionaries({"choice": st.lists(numbers, max_size=3)}),
)

SECTIONS = {
    "crane": st.dictionaries(st.sampled_from(list(cranegym.parameter_names()) + ["bogus"]), numbers, max_size=3),
    "sim": st.dictionaries(st.sampled_from(["dt", "substeps", "bogus"]), numbers, max_size=2),
    "task": st.dictionaries(
        st.sampled_from(
            ["time_limit", "action_delay", "swing_limit", "hold_time", "observation_noise", "axes", "action_mode", "privileged"]
        ),
        st.one_of(numbers, st.sampled_from(["all", "slew_trolley", "speed", "acceleration", "x"]), st.booleans()),
        max_size=3,
    ),
    "randomize": st.dictionaries(st.sampled_from(list(cranegym.parameter_names()) + ["bogus"]), distributions, max_size=2),
    "drives": st.dictionaries(
        st.sampled_from(["slew", "trolley", "hoist"]),
        st.dictionaries(
            st.sampled_from(["kind", "max_speed", "max_accel", "max_force", "time_constant", "bandwidth"]),
            st.one_of(numbers, st.sampled_from(["force", "kinematic", "x"])),
            max_size=2,
        ),
        max_size=2,
    ),
    "disturbance": st.fixed_dictionaries(
        {},
        optional={
            "wind": st.dictionaries(
                st.sampled_from(
                    [
                        "mean_speed",
                        "direction",
                        "spectrum",
                        "intensity",
                        "length_scale",
                        "air_density",
                        "payload_drag_coefficient",
                        "payload_area",
                        "hook_drag_coefficient",
                        "hook_area",
                        "bogus",
                    ]
                ),
                st.one_of(distributions, st.sampled_from(["none", "dryden", "kaimal", "x"]), st.booleans()),
                max_size=4,
            ),
            "push": st.dictionaries(st.sampled_from(["rate", "magnitude", "direction", "bogus"]), distributions, max_size=3),
            "bogus": numbers,
        },
    ),
}
overrides = st.one_of(
    st.fixed_dictionaries({}, optional=SECTIONS),
    st.dictionaries(st.sampled_from(["sim.dt", "task.time_limit", "crane.payload_mass", "bogus", "task"]), values, max_size=2),
)


# The hook block (`crane.hook_mass`, `crane.rigging_length`), fixed and
# drawn: mostly values near the valid ranges (hook 0-30 t, rigging 0-20 m,
# including the single pendulum's 0 and draws mixing it with > 0), so that
# the hook model is built and stepped, not only refused.
hook_masses = st.one_of(st.floats(-1.0e3, 3.0e4), st.sampled_from([0.0, 1.0e-9, 5.0e3, 1.5e4]), numbers)
rigging_lengths = st.one_of(st.floats(-1.0, 25.0), st.sampled_from([0.0, 1.0e-9, 2.0, 8.0, 20.0, 20.000001]), numbers)
# Hook blocks that are valid apart from their step's resolution: the most
# the fuzzing builds and steps.
sound_hook_masses = st.floats(1.0e3, 3.0e4)
sound_rigging_lengths = st.floats(0.5, 20.0)


def hook_distributions(values):
    """Fixed values and the config's distributions over ``values``."""
    return st.one_of(
        values,
        st.lists(values, min_size=2, max_size=2).map(lambda ab: {"uniform": sorted(ab)}),
        st.lists(values, min_size=2, max_size=2).map(lambda ab: {"loguniform": sorted(ab)}),
        st.lists(values, min_size=1, max_size=3).map(lambda choice: {"choice": choice}),
        st.lists(values, min_size=0, max_size=3).map(lambda bad: {"uniform": bad}),
    )


def hook_sections(masses, lengths):
    """Overrides with a hook block of ``masses`` and ``lengths``, fixed and drawn, and any disturbance."""
    return st.fixed_dictionaries(
        {"crane": st.fixed_dictionaries({"hook_mass": masses}, optional={"rigging_length": lengths})},
        optional={
            "randomize": st.fixed_dictionaries(
                {},
                optional={
                    "hook_mass": hook_distributions(masses),
                    "rigging_length": hook_distributions(lengths),
                    # The hook suite's payloads, and a fixed one.
                    "payload_mass": st.sampled_from([{"uniform": [5.0e3, 3.0e4]}, 1.0e4]),
                },
            ),
            "sim": st.fixed_dictionaries({"substeps": st.sampled_from([1, 2, 3, 10])}),
            "drives": st.sampled_from([{}, {"slew": {"kind": "force"}, "trolley": {"kind": "force"}, "hoist": {"kind": "force"}}]),
            "disturbance": SECTIONS["disturbance"],
        },
    )


hook_overrides = st.one_of(
    hook_sections(hook_masses, rigging_lengths),
    hook_sections(sound_hook_masses, sound_rigging_lengths).map(
        lambda o: {**o, "sim": {"substeps": 10}, "randomize": {"payload_mass": {"uniform": [5.0e3, 3.0e4]}, **o.get("randomize", {})}}
    ),
)


def built(make):
    """``make()``, or ``None`` where it raises an expected package error (recorded as a refusal)."""
    try:
        return make()
    except EXPECTED as e:
        event(f"refused: {type(e).__name__}")
        return None


def usable(env):
    """The env resets and steps after whatever came before."""
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape, np.float32))


@FUZZ
@given(overrides=overrides, num_envs=st.sampled_from([1, 2, 33]), actions=st.lists(st.floats(-2, 2), min_size=3, max_size=3))
def test_configs_and_overrides(overrides, num_envs, actions):
    venv = built(lambda: CraneVectorEnv(num_envs, num_threads=2, **overrides))
    if venv is None:
        return
    event("built")
    action = np.array(actions[: venv._batch.action_size], np.float32)
    try:
        venv.reset(seed=1)
        for _ in range(3):
            venv.step(np.tile(action, (num_envs, 1)))
    except PACKAGE_ERRORS:
        pass
    usable(venv)


# The planners' and the MPC's configs: the limits, tolerances and times
# they plan with, the action modes they refuse, a hook block; every config
# keeps the default's moves so that a plan is asked for.
limits = st.one_of(numbers, st.floats(1e-6, 1e6))
planner_overrides = st.fixed_dictionaries(
    {},
    optional={
        # Episodes of at most two minutes: an episode's own length is the
        # env's to bound (its fuzzing above), not the planners'.
        "task": st.dictionaries(
            st.sampled_from(["hold_time", "position_tolerance", "swing_tolerance", "swing_limit", "axes", "action_mode"]),
            st.one_of(limits, st.sampled_from(["all", "slew_trolley", "speed", "acceleration", "residual"])),
            max_size=3,
        ).flatmap(lambda task: st.fixed_dictionaries({}, optional={"time_limit": st.floats(0.05, 120.0)}).map(lambda t: {**task, **t})),
        "drives": st.dictionaries(
            st.sampled_from(["slew", "trolley"]),
            st.dictionaries(
                st.sampled_from(["kind", "max_speed", "max_accel", "max_force", "time_constant", "bandwidth"]),
                st.one_of(limits, st.sampled_from(["force", "kinematic"])),
                max_size=2,
            ),
            max_size=2,
        ),
        "crane": st.fixed_dictionaries({}, optional={"hook_mass": st.floats(1e3, 2e4), "rigging_length": st.floats(0.5, 8.0)}),
        "sim": st.dictionaries(st.sampled_from(["dt", "substeps"]), st.sampled_from([0.05, 0.1, 0.2, 1, 2]), max_size=1),
    },
)


@settings(FUZZ, max_examples=150)
@given(overrides=planner_overrides, robust=st.booleans())
def test_planner_and_mpc_configs(overrides, robust):
    # A plan, an MPC episode and one scenario's plan: each finishes (the
    # planners' horizon is capped) or refuses with a named cause.
    for run in (lambda e: e.run_time_optimal(robust), lambda e: e.run_mpc(), lambda e: e.plan(0, robust)):
        evaluation = built(lambda: _native.Evaluation("polar_crane", 1, 0, 1, 0, overrides))
        if evaluation is None:
            return
        try:
            run(evaluation)
            event("ran")
        except cranegym.ConfigError as error:
            assert any(cause in str(error) for cause in ("horizon cap", "limit too tight", "unsupported model", "action_mode")), error
            event("refused by the planner")


@settings(FUZZ, max_examples=400)
@given(overrides=hook_overrides, num_envs=st.sampled_from([1, 3]), actions=st.lists(st.floats(-1, 1), min_size=2, max_size=2))
def test_hook_block_configs(overrides, num_envs, actions):
    # Any hook block, fixed or drawn (with any disturbance): refused with a
    # package error, or an env whose steps are finite (the distance and swing
    # NaN only where the state left the model's domain) and whose info
    # reports a finite wind.
    venv = built(lambda: CraneVectorEnv(num_envs, num_threads=1, **overrides))
    if venv is None:
        return
    event("built with rigging" if venv.config["crane"]["rigging_length"] > 0 or "rigging_length" in venv.config["randomize"] else "built")
    venv.reset(seed=1)
    for _ in range(5):
        observations, rewards, _, _, infos = venv.step(np.tile(np.array(actions, np.float32), (num_envs, 1)))
        assert np.isfinite(observations).all() and np.isfinite(rewards).all()
        if not infos:
            continue  # every env was reset by the next-step autoreset
        assert infos["wind"].shape == (num_envs, 3) and np.isfinite(infos["wind"]).all()
        invalid = infos["cause"] == CraneEnv.metadata["causes"].index("invalid_state")
        assert np.isfinite(infos["residual_swing"][~invalid]).all()
    usable(venv)


@settings(FUZZ, max_examples=400)
@given(
    hook_mass=st.one_of(sound_hook_masses, hook_masses),
    rigging_length=st.one_of(sound_rigging_lengths, rigging_lengths),
    payload_mass=st.sampled_from([1.0e4, 1.0e5]),
    coordinates=st.sampled_from([None, None, 5, 7]),
    swing=st.floats(-0.3, 0.3),
    steps=st.integers(0, 20),
    drive=st.sampled_from(["kinematic", "force"]),
    substeps=st.sampled_from([1, 4, 50]),
)
def test_simulate_with_a_hook_block(hook_mass, rigging_length, payload_mass, coordinates, swing, steps, drive, substeps):
    # Refused with a package error (a bad hook block, coordinates that do
    # not fit it, a step that cannot resolve its fast swing), or finite
    # states of the width its coordinates give (`None`: those the rigging needs).
    coordinates = coordinates or (7 if rigging_length > 0 else 5)
    q0 = [0.0, 5.0, 10.0, swing, 0.0, -swing, 0.0][:coordinates]
    params = {"hook_mass": hook_mass, "rigging_length": rigging_length, "payload_mass": payload_mass}
    states = built(lambda: cranegym.simulate(params, q0, [0.0] * coordinates, np.zeros((steps, 3)), 0.1, drive, substeps=substeps))
    if states is None:
        return
    event(f"simulated {coordinates} coordinates")
    assert states.shape == (steps + 1, 2 * coordinates) and np.isfinite(states).all()


@FUZZ
@given(text=st.text(max_size=40), at=st.integers(0, 2000), tmp_name=st.sampled_from(["a.toml", "b.toml"]))
@example(text="\r", at=66, tmp_name="a.toml")  # a lone CR in place of a newline: refused, and not the preset
def test_config_files(tmp_path, text, at, tmp_name):
    preset = cranegym.preset_text("polar_crane")
    at = min(at, len(preset))
    path = tmp_path / tmp_name
    # As bytes: reading text back would turn a lone "\r" (which TOML
    # refuses) into the "\n" it replaced.
    written = preset[:at] + text + preset[at + len(text) :]
    path.write_bytes(written.encode())
    try:
        loaded = _native.load_config(str(path))
    except (*PACKAGE_ERRORS, OSError):
        assert written != preset, "the preset's own text was refused"
        event("refused")
        return
    event("loaded")
    # What loads is a whole, valid config: its text loads to itself and builds an env.
    again = tmp_path / "again.toml"
    again.write_text(loaded)
    assert _native.load_config(str(again)) == loaded
    _native.Batch(str(again)).close()


actions = st.one_of(
    st.lists(st.lists(numbers, min_size=0, max_size=4), min_size=0, max_size=4),
    st.lists(numbers, max_size=4),
    numbers,
    st.text(max_size=4),
    st.none(),
)


@FUZZ
@given(actions=actions, dtype=st.sampled_from([None, np.float32, np.float64, np.int64, object]))
def test_actions(actions, dtype):
    venv = CraneVectorEnv(2)
    venv.reset(seed=0)
    try:
        array = np.array(actions, dtype=dtype) if dtype is not None else actions
    except (ValueError, TypeError, OverflowError):
        return
    try:
        venv.step(array)
    except EXPECTED:
        pass
    usable(venv)


seeds = st.one_of(
    st.integers(min_value=-(2**66), max_value=2**66),
    st.sampled_from([2**64 - 1, 2**64 - 2, 2**64, -1, 0]),
    st.floats(allow_nan=True),
    st.booleans(),
    st.text(max_size=3),
    st.none(),
    st.lists(st.one_of(st.none(), st.integers(min_value=-2, max_value=2**64 + 2)), min_size=0, max_size=4),
    st.integers(0, 2**63).map(np.uint64),
)


@FUZZ
@given(seed=seeds, num_envs=st.sampled_from([1, 3]))
def test_seeds(seed, num_envs):
    venv = CraneVectorEnv(num_envs)
    expected_ok = (
        seed is None
        or (type(seed) is int and 0 <= seed <= 2**64 - num_envs)
        or isinstance(seed, np.integer)
        or (isinstance(seed, list) and len(seed) == num_envs and all(s is None or 0 <= s < 2**64 for s in seed))
    )
    try:
        venv.reset(seed=seed)
        assert expected_ok, f"accepted {seed!r}"
    except PACKAGE_ERRORS:
        assert not expected_ok, f"refused {seed!r}"
    usable(venv)
    env = CraneEnv()
    try:
        env.reset(seed=seed)
    except EXPECTED:
        pass
    usable(env)


json_numbers = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False), st.integers(-(2**70), 2**70), st.sampled_from([1e308, -1e308, 0, -1])
)
policy_fields = st.fixed_dictionaries(
    {},
    optional={
        "format": st.sampled_from(["cranegym-mlp-v1", "other", ""]),
        "observation_mean": st.lists(json_numbers, max_size=19),
        "observation_var": st.one_of(st.lists(json_numbers, min_size=22, max_size=22), st.lists(json_numbers, max_size=3)),
        "epsilon": json_numbers,
        "clip_observation": st.one_of(json_numbers, st.none()),
        "layers": st.one_of(
            # Shapes that fit the preset (22 inputs, 2 outputs), any weights.
            st.tuples(st.integers(1, 4), st.sampled_from(["tanh", "relu", "identity"]), json_numbers, json_numbers).map(
                lambda h: [
                    {"weight": [[h[2]] * 22] * h[0], "bias": [h[3]] * h[0], "activation": h[1]},
                    {"weight": [[h[2]] * h[0]] * 2, "bias": [0.0, 0.0], "activation": "identity"},
                ]
            ),
            st.lists(
                st.fixed_dictionaries(
                    {
                        "weight": st.one_of(
                            st.lists(st.lists(json_numbers, min_size=22, max_size=22), min_size=2, max_size=2),
                            st.lists(st.lists(json_numbers, max_size=3), max_size=3),
                        ),
                        "bias": st.lists(json_numbers, max_size=3),
                        "activation": st.sampled_from(["tanh", "relu", "identity", "sigmoid"]),
                    }
                ),
                max_size=3,
            ),
        ),
    },
)


@settings(FUZZ, max_examples=1500)
@given(fields=policy_fields, garbage=st.one_of(st.none(), st.text(max_size=20)))
def test_policy_files(fields, garbage):
    evaluation = _native.Evaluation("polar_crane", 2, 0, 1, 0, {"task": {"time_limit": 3.0}})
    text = json.dumps(policy_document(0.01, **fields)) if garbage is None else garbage
    try:
        evaluation.run_policy(text)
        event("ran")
    except PACKAGE_ERRORS as e:
        # Only a changed document may be refused: the well-formed one runs.
        assert fields or garbage is not None, f"the well-formed policy was refused: {e}"
        event(f"refused: {type(e).__name__}")


@settings(FUZZ, max_examples=300)
@given(
    hidden=st.integers(1, 3),
    weights=st.lists(st.sampled_from([0.0, 1.0, -1.0, 1e154, -1e154, 1e308, -1e308, 1e-300]), min_size=4, max_size=4),
    activation=st.sampled_from(["tanh", "relu", "identity"]),
)
def test_policy_weights(hidden, weights, activation):
    # Well-formed policies whose finite weights may overflow: the evaluation
    # either runs or names the scenario and step of the first NaN action.
    w1, b1, w2, b2 = weights
    layers = [
        {"weight": [[w1] * 22] * hidden, "bias": [b1] * hidden, "activation": activation},
        {"weight": [[w2, -w2, *([w2] * (hidden - 2))][:hidden]] * 2, "bias": [b2, b2], "activation": "identity"},
    ]
    evaluation = _native.Evaluation("polar_crane", 2, 0, 1, 0, {"task": {"time_limit": 3.0}})
    try:
        evaluation.run_policy(json.dumps(policy_document(0.01, layers=layers)))
        event("ran")
    except cranegym.NonFiniteError as e:
        assert "at step" in str(e) and "scenario" in str(e)
        event("non-finite action")
    _, causes = evaluation.metrics()
    assert "invalid_state" not in causes


@FUZZ
@given(
    params=st.one_of(
        st.none(),
        st.sampled_from(["polar_crane", "nope"]),
        st.dictionaries(st.sampled_from(list(cranegym.parameter_names()) + ["x"]), numbers, max_size=2),
    ),
    q0=st.lists(numbers, min_size=4, max_size=6),
    steps=st.integers(0, 20),
    dt=st.one_of(numbers, st.text(max_size=3)),
    substeps=st.one_of(st.integers(-3, 2000), st.floats(), st.none()),
    drive=st.sampled_from(["kinematic", "force", ["force", "kinematic", "force"], "x", ["x"]]),
)
def test_simulate(params, q0, steps, dt, substeps, drive):
    kwargs = {} if substeps is None else {"substeps": substeps}
    try:
        states = cranegym.simulate(params, q0, [0.0] * 5, np.zeros((steps, 3)), dt, drive, **kwargs)
    except EXPECTED:
        return
    assert np.isfinite(states).all()


@settings(FUZZ, max_examples=500)
@given(
    section=SECTIONS["disturbance"],
    seed=seeds,
    steps=st.one_of(st.integers(-2, 300), st.sampled_from([10**7 + 1, 2**64, 1.5, "x", None])),
)
def test_disturbance_series(section, seed, steps):
    # Any [disturbance] section: refused with a package error, or a finite
    # record of the asked length.
    made = built(lambda: _native.disturbance_series("polar_crane", seed, steps, {"disturbance": section}))
    if made is None:
        return
    wind, pushes = made
    event("recorded")
    assert wind.shape == pushes.shape == (steps, 3)
    assert np.isfinite(wind).all() and np.isfinite(pushes).all()


ints = st.sampled_from(["-1", "0", "1", "2", "1000000000", "x", "1.5", "18446744073709551616"])


@settings(FUZZ, max_examples=300)
@given(
    argv=st.one_of(
        st.tuples(
            st.just("evaluate"),
            st.sampled_from(["--episodes", "--seed", "--threads"]),
            ints,
            st.sampled_from([["--controllers", "zv"], ["--controllers", "nope.json"], ["--suites", "nope"]]),
        ),
        st.tuples(
            st.just("render"),
            st.sampled_from(["--fps", "--every", "--seed"]),
            ints,
            st.sampled_from([["--suite", "nope"], ["--out", "x.mp4"], ["--controller", "nope.json"]]),
        ),
        st.tuples(
            st.just("serve"),
            st.sampled_from(["--max-envs", "--max-sessions", "--threads", "--spin-us"]),
            st.sampled_from(["-1", "0x", "1.5", "4294967296"]),
            st.just([]),
        ),
        st.tuples(st.sampled_from(["presets", "nope", "--help-me"]), st.just("--x"), ints, st.just([])),
    )
)
def test_cli(tmp_path, argv):
    command, flag, value, rest = argv
    args = [command, flag, value, *rest, *(["--out", str(tmp_path / "out")] if command == "evaluate" else [])]
    if command == "evaluate" and flag != "--episodes":
        args += ["--episodes", "2"]
    try:
        status: int | str | None = main(args)
    except SystemExit as e:
        status = e.code
    assert status in (0, 2), (args, status)


@pytest.fixture(scope="module")
def service():
    with cranegym.server(threads=1) as name:
        yield name


@settings(FUZZ, max_examples=150)
@given(overrides=overrides, num_envs=st.sampled_from([1, 2, 70000, 10**9, -1]), seed=seeds, actions=actions)
def test_remote_sessions(service, overrides, num_envs, seed, actions):
    # Whatever one client sends, the server answers it and serves the next.
    try:
        venv = cranegym.RemoteVectorEnv(num_envs, service=service, **overrides)
    except EXPECTED as e:
        event(f"refused: {type(e).__name__}")
    else:
        event("opened")
        try:
            venv.reset(seed=seed)
            venv.step(actions)
        except EXPECTED:
            pass
        usable(venv)
        venv.close()
    probe = cranegym.RemoteVectorEnv(1, service=service)
    usable(probe)
    probe.close()
