"""The algorithms benchmark (agents/benchmark.py): its runs, its paired evaluation and its report."""

import csv
import math

import numpy as np
import pytest

from agents import benchmark, curves, demo
from cranegym import evaluation

PRESETS = ["polar_residual", "td3"]
SEEDS = [0, 1]
EPISODES, LIMIT_EPISODES, SEED = 4, 2, 0


@pytest.fixture(scope="module")
def tiny_benchmark(tmp_path_factory):
    """Two presets (a residual PPO and a pure TD3), two seeds, a few thousand steps each."""
    root = tmp_path_factory.mktemp("benchmark")
    argv = ["--presets", *PRESETS, "--seeds", *map(str, SEEDS), "--timesteps", "2500", "--episodes", str(EPISODES)]
    argv += ["--limit-episodes", str(LIMIT_EPISODES), "--seed", str(SEED), "--runs", str(root / "runs"), "--out", str(root / "out")]
    benchmark.main(argv)
    return root, argv


def read_rows(root):
    with (root / "out" / "benchmark.csv").open() as f:
        return list(csv.DictReader(f))


def test_every_run_is_evaluated_on_the_suites_of_its_crane(tiny_benchmark):
    root, _ = tiny_benchmark
    rows = read_rows(root)
    for preset in PRESETS:
        suites = benchmark.Entry.of(preset).suites
        got = sorted((int(r["seed"]), r["suite"]) for r in rows if r["preset"] == preset)
        assert got == sorted((k, s) for k in SEEDS for s in suites)
    assert {r["base"] for r in rows if r["preset"] == "polar_residual"} == {"time_optimal (time_optimal_robust on length_error)"}
    assert {r["base"] for r in rows if r["preset"] == "td3"} == {"none (pure)"}
    for name in ("benchmark.md", *(f"curves_{p}.png" for p in PRESETS)):
        assert (root / "out" / name).stat().st_size > 0


def test_the_reported_scores_are_the_paired_evaluation_of_the_kept_policy(tiny_benchmark):
    root, _ = tiny_benchmark
    row = next(r for r in read_rows(root) if r["preset"] == "polar_residual" and r["seed"] == "1" and r["suite"] == "initial_sway")
    run = root / "runs" / "polar_residual" / "seed1"
    again = evaluation.evaluate({"agent": str(run)}, ["initial_sway"], EPISODES, SEED)
    success, settle = benchmark.score(again, "initial_sway", "agent")
    assert float(row["success_rate"]) == success
    assert float(row["settle_time"]) == pytest.approx(settle, nan_ok=True)
    # The training figures are the run's own selection record.
    selection = curves.read_selection(run / "selection.csv")
    assert int(row["steps"]) == int(selection[-1]["timesteps"]) >= 2500


def test_the_limit_table_is_each_controllers_excess_over_time_optimal(tiny_benchmark):
    root, _ = tiny_benchmark
    both = evaluation.evaluate({"zv": "zv", "time_optimal": "time_optimal"}, ["nominal"], LIMIT_EPISODES, SEED)
    excess = both.get("nominal", "zv").column("settle_time") - both.get("nominal", "time_optimal").column("settle_time")
    assert np.isfinite(excess).all() and (excess > 0).all()  # ZV waits half a period the limit does not
    line = next(t for t in (root / "out" / "benchmark.md").read_text().splitlines() if t.startswith("| zv |") and "of 2)" in t)
    assert line == f"| zv | {excess.mean():.2f} ({LIMIT_EPISODES} of {LIMIT_EPISODES}) |"


def test_the_seeds_table_judges_each_default_run_against_the_best_classical_controller(tiny_benchmark):
    root, _ = tiny_benchmark
    lines = (root / "out" / "benchmark.md").read_text().splitlines()
    rows = {line.split(" | ")[0][2:]: line for line in lines if line.startswith("| ") and " | seed " not in line and "**" in line}
    suites = demo.AGENTS["polar_crane"].suites
    assert sorted(rows) == sorted(suites)  # td3 is no default agent
    runs = {f"seed{k}": str(root / "runs" / "polar_residual" / f"seed{k}") for k in SEEDS}
    for suite in suites:
        names = [n for n in evaluation.baselines(suite) if n != "unshaped"]
        again = evaluation.evaluate({**{n: n for n in names}, **runs}, [suite], EPISODES, SEED)
        best = demo.best_classical(again, suite)
        standings = [demo.Score.of(again, suite, f"seed{k}").standing(demo.Score.of(again, suite, best)) for k in SEEDS]
        cells = rows[suite].split(" | ")
        assert cells[1].startswith(f"{best}: ")
        assert [cell.split("**")[1] for cell in cells[2:-1]] == standings
        counted = "won" if set(standings) == {"won"} else "lost" if "lost" in standings else "within"
        assert cells[-1] == f"**{counted}** |"


def test_a_second_call_keeps_the_finished_runs(tiny_benchmark):
    root, argv = tiny_benchmark
    run = root / "runs" / "td3" / "seed0" / "run.json"
    before = run.stat().st_mtime_ns, (run.parent / "selection.csv").read_text()
    benchmark.train_job(benchmark.Plan([benchmark.Entry.of("td3")], [0], 2500, root / "runs"), "td3", 0)
    assert (run.stat().st_mtime_ns, (run.parent / "selection.csv").read_text()) == before


def test_spread_is_the_mean_and_range_of_the_finite_values():
    assert benchmark.spread([1.0, 2.0, 6.0], 1) == "3.0 [1.0, 6.0]"
    assert benchmark.spread([0.5, math.nan, 1.0], 1, percent=True) == "75.0 % [50.0, 100.0] (2/3 seeds)"
    assert benchmark.spread([math.nan], 2) == "—"
    assert benchmark.spread([0.25], 2) == "0.25"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--jobs", "0"], "--jobs 0: expected at least 1"),
        (["--episodes", "10", "--limit-episodes", "20"], "--limit-episodes 20: expected at most --episodes (10)"),
    ],
)
def test_bad_arguments_are_refused_before_any_training(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        benchmark.main(argv)
    assert exit_.value.code == 2 and message in capsys.readouterr().err


def test_a_preset_that_is_no_default_agent_must_train_on_the_polar_cranes_suites(tmp_path):
    td3 = (benchmark.ROOT / "configs" / "train" / "td3.toml").read_text()
    elsewhere = {
        "pure_tower.toml": td3.replace('env = "polar_crane"', 'env = "tower_crane"'),
        "pushed.toml": td3.replace('env = "polar_crane"', 'training_suites = ["nominal", "push"]\nenv = "polar_crane"'),
    }
    assert all(text != td3 for text in elsewhere.values())
    for name, text in elsewhere.items():
        path = tmp_path / name
        path.write_text(text)
        with pytest.raises(ValueError, match=r"not a default agent, so judged on the polar crane's suites \['nominal', .*\], but trains"):
            benchmark.Entry.of(str(path))
    # The pure PPO agent trains on two of the polar suites: judged on all five.
    assert benchmark.Entry.of("ppo").suites == demo.AGENTS["polar_crane"].suites


def test_a_standing_is_won_by_the_verdicts_rule_within_three_percent_else_lost():
    best = demo.Score(0.99, 20.0)
    assert demo.Score(0.99, 19.9).standing(best) == "won"  # as often, sooner
    assert demo.Score(0.986, 19.9).standing(best) == "won"  # inside the half point, sooner
    assert demo.Score(0.80, 40.0).standing(demo.Score(0.70, 10.0)) == "won"  # five points more often
    assert demo.Score(0.99, 20.5).standing(best) == "within"  # 2.5 % slower
    assert demo.Score(0.986, 20.6).standing(best) == "within"  # the half point, 3 % slower
    assert demo.Score(0.99, 20.7).standing(best) == "lost"  # 3.5 % slower
    assert demo.Score(0.98, 19.0).standing(best) == "lost"  # a point less often


def test_the_light_payload_table_splits_the_wind_scenarios_by_the_drawn_mass():
    results = evaluation.evaluate({"zvd": "zvd", "ei2": "ei2"}, [benchmark.LIGHT_SUITE], 40, SEED)
    lines = benchmark.light_table(results)
    masses = results.get(benchmark.LIGHT_SUITE, "zvd").scenarios[:, benchmark.MASS_COLUMN]
    # The tower crane's payloads: U(0.5 t, 10 t), every one drawn per scenario.
    assert 500.0 <= masses.min() and masses.max() <= 10000.0 and np.unique(masses).size == masses.size
    light = masses < benchmark.LIGHT_MASS
    assert f"{int(light.sum())} with a payload below 2.5 t" in lines[0]
    for name in ("zvd", "ei2"):
        success = results.get(benchmark.LIGHT_SUITE, name).column("success_rate")
        cells = next(line for line in lines if line.startswith(f"| {name} |")).split(" | ")[1:]
        for cell, part in zip(cells, (success[light], success[~light], success), strict=True):
            assert cell.startswith(f"{100 * part.mean():.1f} % [")
