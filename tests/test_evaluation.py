"""Paired evaluation, reports, the CLI, exported policies and rendering."""

import csv
import json
from itertools import pairwise

import numpy as np
import pytest

import cranegym
from cranegym import _native, evaluation
from cranegym.cli import main as cli


def test_shaper_design_and_sensitivity_from_python():
    amplitudes, times = _native.design_shaper("zvd", 2.0)
    assert amplitudes == pytest.approx([0.25, 0.5, 0.25]) and times == pytest.approx([0, np.pi / 2, np.pi])
    v = _native.residual_vibration("zv", 1.0, [0.9, 1.0, 1.1])
    assert v[1] < 1e-12 and v[0] == pytest.approx(abs(np.cos(np.pi * 0.9 / 2)), rel=1e-9)
    with pytest.raises(cranegym.ConfigError, match="unknown shaper `zz`"):
        _native.design_shaper("zz", 1.0)


def test_every_controller_gets_the_same_scenarios():
    results = evaluation.evaluate(["unshaped", "zv", lambda obs: np.zeros((len(obs), 2), np.float32)], ["nominal"], episodes=16, seed=3)
    scenarios = [o.scenarios for o in results.outcomes]
    assert all(np.array_equal(scenarios[0], s) for s in scenarios[1:])
    # ... and they are the first episodes of envs seeded seed + i.
    batch = _native.Batch("polar_crane", 16, 3, 1, "disabled", None)
    np.testing.assert_array_equal(scenarios[0][:, :10], batch.states())


def test_shapers_beat_unshaped_moves_on_residual_swing():
    results = evaluation.evaluate(["unshaped", "zv", "zvd"], ["nominal"], episodes=64, seed=0)
    unshaped = np.nanmean(results.get("nominal", "unshaped").column("residual_swing_deg"))
    for name in ("zv", "zvd"):
        outcome = results.get("nominal", name)
        assert np.nanmean(outcome.column("residual_swing_deg")) < 0.1 * unshaped
        assert outcome.column("success_rate").mean() > 0.9
        assert outcome.trace is not None and outcome.trace.shape[1] == len(evaluation.TRACE_FIELDS)


def test_python_policy_sees_and_drives_every_scenario():
    calls = []

    def hold(observations):
        calls.append(observations.shape)
        return np.zeros((observations.shape[0], 2))

    results = evaluation.evaluate({"hold": hold}, ["nominal"], episodes=4, seed=0)
    outcome = results.get("nominal", "hold")
    assert calls[0] == (4, 22) and len(calls) == 600  # the time limit
    assert outcome.causes == ["time_limit"] * 4
    np.testing.assert_allclose(outcome.column("effort"), 0.0, atol=1e-12)


def test_bootstrap_interval_covers_the_mean():
    values = np.random.default_rng(0).normal(10.0, 1.0, 400)
    mean, low, high = evaluation.bootstrap(values)
    assert low < mean < high and mean == pytest.approx(values.mean())
    assert high - low == pytest.approx(2 * 1.96 / 20, rel=0.2)
    assert np.isnan(evaluation.bootstrap(np.array([np.nan]))[0])


def test_cli_writes_results_csv_md_and_plots(tmp_path, capsys):
    out = tmp_path / "report"
    suites, controllers = ("nominal", "length_error"), ("unshaped", "zv", "ei")
    code = cli(
        [
            "evaluate",
            "--suites",
            *suites,
            "--controllers",
            *controllers,
            "--episodes",
            "8",
            "--seed",
            "1",
            "--out",
            str(out),
            "--sensitivity",
        ]
    )
    assert code == 0
    with (out / "results.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [(r["suite"], r["controller"]) for r in rows] == [(s, c) for s in suites for c in controllers]
    # The figures are those of the same evaluation run directly.
    direct = evaluation.evaluate(list(controllers), list(suites), episodes=8, seed=1)
    expected = evaluation.summary(direct)
    for column in evaluation.METRIC_NAMES + [f"{n}_ci_{b}" for n in evaluation.METRIC_NAMES for b in ("low", "high")]:
        np.testing.assert_array_equal([float(r[column]) for r in rows], [e[column] for e in expected], err_msg=column)
    assert [int(r["episodes"]) for r in rows] == [8] * len(rows)
    report = (out / "results.md").read_text()
    assert report == evaluation.markdown(direct)
    assert all(f"### {s}" in report for s in suites) and all(f"| {c} |" in report for c in controllers)
    assert report in capsys.readouterr().out
    # The swing plot draws one line per controller, in matplotlib's first colours.
    from PIL import Image

    swing = np.asarray(Image.open(out / "swing_nominal.png").convert("RGB"))
    for colour in ([31, 119, 180], [255, 127, 14], [44, 160, 44]):
        assert np.all(swing == colour, axis=2).sum() > 100, colour
    for name in ("settle_times_nominal.png", "sensitivity.png"):
        image = np.asarray(Image.open(out / name).convert("RGB"))
        assert image.std() > 10, name


def test_length_error_suite_degrades_zv_more_than_ei():
    results = evaluation.evaluate(["zv", "ei"], ["nominal", "length_error"], episodes=64, seed=0)

    def residual(suite, name):
        return np.nanmean(results.get(suite, name).column("residual_swing_deg"))

    assert residual("length_error", "zv") > 2 * residual("nominal", "zv")
    assert residual("length_error", "ei") < 1.5 * residual("nominal", "ei")


def test_unknown_suite_and_controller():
    with pytest.raises(cranegym.ConfigError, match="unknown suite"):
        evaluation.evaluate(["zv"], ["windy"], episodes=2)
    with pytest.raises(ValueError, match="unknown controller"):
        evaluation.evaluate(["pid"], ["nominal"], episodes=2)


def test_exported_policy_in_rust_matches_sb3(tmp_path):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.train import export_policy
    from cranegym import CraneVecEnv

    venv = VecNormalize(CraneVecEnv(4, seed=0))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, seed=0, device="cpu")
    model.learn(256)
    export_policy(model, venv, tmp_path / "policy.json")
    document = json.loads((tmp_path / "policy.json").read_text())
    assert document["format"] == "cranegym-mlp-v1" and len(document["layers"]) == 3
    # Rust inference of the exported network vs SB3's deterministic predict,
    # on the same observations.
    rust = evaluation.evaluate({"exported": str(tmp_path / "policy.json")}, ["nominal"], episodes=8, seed=5)
    venv.training = False

    def sb3(observations):
        actions, _ = model.predict(venv.normalize_obs(observations), deterministic=True)
        return actions

    python = evaluation.evaluate({"sb3": sb3}, ["nominal"], episodes=8, seed=5)
    rust_trace, python_trace = rust.outcomes[0].trace, python.outcomes[0].trace
    assert rust_trace is not None and python_trace is not None
    np.testing.assert_allclose(rust_trace[:, 8:10], python_trace[:, 8:10], atol=1e-5)
    np.testing.assert_allclose(rust.outcomes[0].metrics, python.outcomes[0].metrics, rtol=1e-4, atol=1e-6)


def test_malformed_policy_documents_are_rejected(tmp_path):
    path = tmp_path / "policy.json"
    path.write_text(
        json.dumps(
            {
                "format": "cranegym-mlp-v1",
                "observation_mean": [0.0] * 22,
                "observation_var": [1.0] * 22,
                "epsilon": 1e-8,
                "clip_observation": 10.0,
                "layers": [{"weight": [[0.0] * 17] * 2, "bias": [0.0, 0.0], "activation": "tanh"}],
            }
        )
    )
    with pytest.raises(cranegym.ShapeError, match=r"expected \(2, 22\)"):
        evaluation.evaluate({"bad": str(path)}, ["nominal"], episodes=1)
    path.write_text("{}")
    with pytest.raises(cranegym.ConfigError, match="policy JSON"):
        evaluation.evaluate({"bad": str(path)}, ["nominal"], episodes=1)


def test_render_rollout_writes_a_gif(tmp_path):
    from PIL import Image, ImageSequence

    from cranegym.rollout import render_rollout

    path = render_rollout("zv", tmp_path / "rollout.gif", every=60)
    # One frame per 60 control steps of the episode's trace, each a moment of it.
    _, _, trace, _, _ = evaluation.run_controller("nominal", "zv", 1, 0, num_threads=1, traced=1)
    assert trace is not None
    with Image.open(path) as gif:
        frames = [np.asarray(frame.convert("RGB")) for frame in ImageSequence.Iterator(gif)]
    assert len(frames) == len(range(0, len(trace), 60)) > 2
    assert frames[0].shape == (400, 800, 3)
    assert all(np.any(a != b) for a, b in pairwise(frames))
    with pytest.raises(ValueError, match="GIF"):
        render_rollout("zv", tmp_path / "rollout.mp4")


def test_record_video_wrapper_accepts_the_env(tmp_path):
    import gymnasium as gym

    folder = tmp_path / "videos"  # a folder of its own: RecordVideo warns of overwriting one that exists
    env = gym.wrappers.RecordVideo(gym.make("cranegym/PolarCrane-v0", render_mode="rgb_array"), str(folder), video_length=20)
    env.reset(seed=0)
    for _ in range(25):
        env.step(env.action_space.sample())
    env.close()
    videos = list(folder.glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1_000
