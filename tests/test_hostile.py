"""Hostile and careless input (issue 9): every case of the issue is an
error of the package naming the argument, the value and what is allowed —
never an abort, a ``PanicException``, a hang or a silently wrong result."""

import json
import subprocess
import sys
import uuid

import numpy as np
import pytest
from conftest import policy_document

import cranegym
from cranegym import CraneEnv, CraneVecEnv, CraneVectorEnv, _native, evaluation
from cranegym.cli import main


def cli(*args):
    """Runs the CLI in a subprocess: (exit status, stdout, stderr)."""
    done = subprocess.run([sys.executable, "-m", "cranegym", *args], capture_output=True, text=True, timeout=120)
    return done.returncode, done.stdout, done.stderr


def zeros(n):
    return ", ".join(["0"] * n)


def policy(**fields):
    """A valid policy document for the default preset with ``fields`` replaced."""
    return policy_document(**fields)


# -- sizes ---------------------------------------------------------------------


@pytest.mark.parametrize(
    "make", [lambda: CraneVectorEnv(10**9), lambda: CraneVecEnv(10**9), lambda: _native.Evaluation("polar_crane", 10**9)]
)
def test_oversized_requests_are_errors_not_aborts(make):
    with pytest.raises(cranegym.ConfigError, match=r"expected an integer in \[1, 1048576\], got 1000000000"):
        make()


def test_evaluate_with_a_billion_episodes_exits_2_with_one_line():
    status, out, err = cli("evaluate", "--episodes", "1000000000", "--controllers", "zv")
    assert status == 2
    assert err.count("\n") == 1 and "--episodes" in err and "1000000000" in err, err


def test_thread_counts_are_bounded():
    with pytest.raises(cranegym.ConfigError, match=r"`num_threads`: expected an integer in \[1, 1024\], got 20000"):
        CraneVectorEnv(2, num_threads=20000)
    # More threads than the batch can use start no idle threads.
    assert _native.Batch("polar_crane", 64, 0, 1024).num_threads == 2


@pytest.mark.parametrize(
    ("make", "name"),
    [
        (lambda: CraneVectorEnv(-1), "num_envs"),
        (lambda: CraneVectorEnv(2, num_threads=-1), "num_threads"),
        (lambda: CraneVectorEnv(2, seed=-1), "seed"),
        (lambda: CraneVecEnv(2, seed=2**64), "seed"),
        (lambda: _native.Evaluation("polar_crane", -5), "episodes"),
        (lambda: _native.serve("x", max_envs=-1), "max_envs"),
        (lambda: _native.serve("x", max_envs=0), "max_envs"),
        (lambda: _native.serve("x", max_sessions=0), "max_sessions"),
    ],
)
def test_negative_and_zero_counts_name_the_argument(make, name):
    with pytest.raises(cranegym.ConfigError, match=f"`{name}`"):
        make()


def test_server_limits_are_checked_at_start_up():
    for flag, value in [("--max-envs", "0"), ("--max-sessions", "0"), ("--max-envs", "-1"), ("--max-envs", "4294967295")]:
        status, _, err = cli("serve", "--service", f"cranegym-test-{uuid.uuid4().hex[:8]}", flag, value)
        assert status == 2, (flag, value, err)
        assert err.count("\n") == 1 and flag in err and value in err, err


# -- work ----------------------------------------------------------------------


def test_substeps_and_dt_are_bounded_and_dt_is_blamed_on_sim_dt():
    with pytest.raises(cranegym.ConfigError, match=r"`sim.substeps`.*\[1, 1000\]"):
        CraneVectorEnv(2, sim={"substeps": 10**9})
    with pytest.raises(cranegym.ConfigError, match=r"`sim.dt`: expected a control period in \(0, 1\] s.*got 1000000"):
        CraneVectorEnv(2, sim={"dt": 1e6})
    with pytest.raises(cranegym.ConfigError, match=r"`sim.dt`.*swing period"):
        CraneVectorEnv(2, sim={"dt": 0.5})


def test_simulate_refuses_a_time_step_that_returns_garbage():
    state = ([0, 10, 10, 0, 0], [0] * 5, np.zeros((3, 3)))
    with pytest.raises(cranegym.ConfigError, match=r"`dt`: expected a control period in \(0, 1\] s.*got 1000000"):
        cranegym.simulate(None, *state, dt=1e6)
    with pytest.raises(cranegym.ConfigError, match=r"`substeps`: expected an integer in \[1, 1000\], got -1"):
        cranegym.simulate(None, *state, dt=0.1, substeps=-1)
    with pytest.raises(cranegym.ConfigError, match=r"`dt`: expected a number"):
        cranegym.simulate(None, *state, dt="fast")  # type: ignore[arg-type]  # deliberately wrong


# -- silently wrong results ---------------------------------------------------------


def test_an_explicit_crane_value_wins_over_the_presets_randomization():
    venv = CraneVectorEnv(3, crane={"payload_mass": 5.0e4})
    venv.reset(seed=0)
    assert [venv.episode(i)["params"]["payload_mass"] for i in range(3)] == [5.0e4] * 3
    assert "payload_mass" not in venv.config["randomize"]
    # Given both in the same call, the value is the nominal one and the draw goes on.
    both = CraneVectorEnv(3, crane={"payload_mass": 5.0e4}, randomize={"payload_mass": {"uniform": [4.0e4, 6.0e4]}})
    both.reset(seed=0)
    masses = {both.episode(i)["params"]["payload_mass"] for i in range(3)}
    assert len(masses) == 3 and all(4.0e4 <= m <= 6.0e4 for m in masses)


@pytest.mark.parametrize(
    ("fields", "name"),
    [
        ({"clip_observation": -1}, "policy.clip_observation"),
        ({"observation_var": [-1.0] + [1.0] * 21}, r"policy.observation_var\[0\]"),
        ({"epsilon": -1e-8}, "policy.epsilon"),
        ({"epsilon": 0}, "policy.epsilon"),
    ],
)
def test_policy_files_are_validated_on_load(fields, name):
    run = _native.Evaluation("polar_crane", 2, 0, 1, 0)
    with pytest.raises(cranegym.ConfigError, match=f"`{name}`"):
        run.run_policy(json.dumps(policy(**fields)))


def test_a_policy_with_nan_actions_is_an_error_naming_scenario_and_step(tmp_path):
    hidden = {"weight": [[0.0] * 22] * 2, "bias": [1e308, 1e308], "activation": "identity"}
    output = {"weight": [[10.0, -10.0], [10.0, -10.0]], "bias": [0.0, 0.0], "activation": "identity"}
    path = tmp_path / "policy.json"
    path.write_text(json.dumps(policy(layers=[hidden, output])))
    with pytest.raises(cranegym.NonFiniteError, match=r"scenario \d+ at step 0 is non-finite"):
        evaluation.evaluate([str(path)], episodes=4)


def test_seeds_follow_one_rule_and_never_alias():
    venv, env = CraneVectorEnv(2), CraneEnv()
    for bad in (2**64, -1, 1.5, "3", True):
        with pytest.raises(cranegym.ConfigError, match="`seed`"):
            venv.reset(seed=bad)  # type: ignore[arg-type]  # deliberately wrong
        with pytest.raises(ValueError, match="`seed`"):
            env.reset(seed=bad)  # type: ignore[arg-type]  # deliberately wrong
    # Env 1 of a batch seeded 2**64 - 1 would wrap to seed 0.
    with pytest.raises(cranegym.ConfigError, match=r"below 2\*\*64 - 1"):
        venv.reset(seed=2**64 - 1)
    first, _ = venv.reset(seed=2**64 - 2)
    zero, _ = venv.reset(seed=0)
    assert not np.array_equal(first, zero)
    # Per-env seeds give each env exactly its seed, up to 2**64 - 1.
    observations, _ = venv.reset(seed=[2**64 - 1, 0])
    np.testing.assert_array_equal(observations[0], env.reset(seed=2**64 - 1)[0])
    np.testing.assert_array_equal(observations[1], env.reset(seed=0)[0])
    np.testing.assert_array_equal(env.reset(seed=np.uint64(7))[0], env.reset(seed=7)[0])


# -- unclear errors ------------------------------------------------------------------


def test_reset_options_and_indices_have_clear_errors():
    venv = CraneVectorEnv(2)
    with pytest.raises(TypeError, match="options: expected a dict"):
        venv.reset(options=[1])  # type: ignore[arg-type]  # deliberately wrong
    with pytest.raises(TypeError, match="options: expected a dict"):
        CraneEnv().reset(options=[1])  # type: ignore[arg-type]  # deliberately wrong
    sb3 = CraneVecEnv(2)
    with pytest.raises(IndexError, match=r"env index -1: expected an integer in \[0, 1\]"):
        sb3.get_attr("episode", indices=[-1])


def test_reentrant_use_of_one_env_is_a_state_error():
    # While `episode` reads the batch, the index's __index__ steps it: the
    # same exclusive borrow two threads would collide on.
    venv = CraneVectorEnv(2)
    venv.reset(seed=0)

    class Index:
        def __index__(self):
            venv.step(np.zeros((2, 2), np.float32))
            return 0

    with pytest.raises(cranegym.StateError, match="in use by another thread"):
        venv.episode(Index())
    venv.step(np.zeros((2, 2), np.float32))


def test_a_missing_policy_file_is_reported_as_missing(tmp_path):
    with pytest.raises(FileNotFoundError, match="no policy file"):
        evaluation.evaluate([str(tmp_path / "policy.json")], episodes=2)
    with pytest.raises(FileNotFoundError, match="neither policy.json nor model.zip"):
        evaluation.evaluate([str(tmp_path)], episodes=2)


def test_render_errors_are_clear_and_help_promises_only_gif(tmp_path, capsys):
    from cranegym.rollout import render_rollout

    with pytest.raises(cranegym.ConfigError, match="unknown suite 'nope'; expected one of"):
        render_rollout("zv", tmp_path / "a.gif", suite="nope")
    with pytest.raises(cranegym.ConfigError, match=r"`fps`"):
        render_rollout("zv", tmp_path / "a.gif", fps=0)
    with pytest.raises(cranegym.ConfigError, match=r"`every`"):
        render_rollout("zv", tmp_path / "a.gif", every=0)
    with pytest.raises(ValueError, match="GIF"):
        render_rollout("zv", tmp_path / "a.mp4")
    with pytest.raises(SystemExit):
        main(["render", "--help"])
    assert "MP4" not in capsys.readouterr().out.replace("for MP4 use gymnasium's RecordVideo", "")


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["evaluate", "--episodes", "-1"], ["--episodes", "-1"]),
        (["evaluate", "--seed", "-1"], ["--seed", "-1"]),
        (["evaluate", "--controllers", "missing.json", "--episodes", "2"], ["missing.json"]),
        (["evaluate", "--suites", "nope", "--episodes", "2"], ["nope"]),
        (["render", "--fps", "0"], ["--fps", "0"]),
        (["render", "--suite", "nope"], ["nope"]),
    ],
)
def test_cli_errors_are_one_line_and_exit_2(args, words):
    status, _, err = cli(*args)
    assert status == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert all(w in err for w in words), err


def test_cli_debug_keeps_the_traceback():
    status, _, err = cli("--debug", "evaluate", "--controllers", "missing.json", "--episodes", "2")
    assert status != 0 and "Traceback" in err and "FileNotFoundError" in err


# -- remote --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def service():
    with cranegym.server(threads=1) as name:
        yield name


def test_remote_bad_arguments_are_package_errors(service):
    with pytest.raises(cranegym.ConfigError, match="`timeout`"):
        cranegym.RemoteVecEnv(2, service=service, timeout=1e20)
    with pytest.raises(cranegym.ConfigError, match="`num_envs`"):
        cranegym.RemoteVecEnv(10**9, service=service)
    with pytest.raises(cranegym.ConfigError, match="`timeout`"):
        _native.server_status(service, timeout=-1.0)


def test_a_request_beyond_the_servers_limit_is_refused_and_others_go_on(service):
    venv = cranegym.RemoteVecEnv(2, service=service)
    first = venv.reset()
    with pytest.raises(cranegym.ConfigError, match="max-envs"):
        cranegym.RemoteVecEnv(70000, service=service)
    venv.step(np.zeros((2, 2), np.float32))
    np.testing.assert_array_equal(first, CraneVecEnv(2).reset())
    venv.close()


def test_remote_seeds_follow_the_same_rule(service):
    venv = cranegym.RemoteVectorEnv(2, service=service)
    with pytest.raises(cranegym.ConfigError, match="`seed`"):
        venv.reset(seed=2**64)
    local = CraneVectorEnv(2)
    np.testing.assert_array_equal(venv.reset(seed=[2**64 - 1, 0])[0], local.reset(seed=[2**64 - 1, 0])[0])
    np.testing.assert_array_equal(venv.reset(seed=5)[0], local.reset(seed=5)[0])
    venv.close()


def test_remote_vector_env_episode_is_a_clear_error(service):
    venv = cranegym.RemoteVectorEnv(2, service=service)
    with pytest.raises(cranegym.StateError, match="server process"):
        venv.episode(0)
    venv.close()
