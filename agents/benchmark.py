"""The algorithms benchmark (``make benchmark``): every training preset over seeds, beside the classical controllers and the limit.

Trains every preset of ``configs/train/`` (pure and residual, every
algorithm) with every seed into ``runs/benchmark/<preset>/seed<k>/``,
``--jobs`` runs at a time (a finished run is kept, a killed one resumed:
calling it again continues). Then it evaluates, paired on ``--episodes``
scenarios per suite from ``--seed`` (seeds no training or selection
uses):

- each run's kept policy on the suites of its crane (a residual preset's
  are the demo's, ``agents.demo.AGENTS``; a pure preset's are the polar
  crane's);
- every classical controller of those suites (``evaluation.baselines``);
- ``time_optimal``, the physical limit, on the first ``--limit-episodes``
  nominal scenarios: each scenario solves about twenty LPs, so it runs
  beside the training, as one more job.

It writes into ``--out`` (default ``results/benchmark/``):

- ``benchmark.md``: per preset, the training (steps, end-to-end
  throughput, steps and wall time to 99 % success on its first selection
  suite) and per suite the success rate and settle time, each as the mean
  and the range over the seeds; the classical controllers' rows; the
  default agents' seeds × suites table, each cell won, within or lost
  against the suite's best classical controller (``agents.demo.Score``),
  with 95 % intervals; each controller's settle time in excess of
  ``time_optimal`` on nominal; and the tower agent's runs and a few
  classical controllers on ``--light-episodes`` wind scenarios, split at
  2.5 t of payload;
- ``benchmark.csv``: one row per preset, seed and suite;
- ``curves_<preset>.png``: the selection's learning curves (mean and range
  over the seeds).

Run: ``python -m agents.benchmark [--presets ppo sac ...] [--seeds 0 1 2] [--jobs 2]``.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import platform
import time
from collections.abc import Iterable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents import curves, demo, train
from agents.atomic import write_csv, write_text
from cranegym import evaluation

ROOT = Path(__file__).resolve().parents[1]
LIMIT = "time_optimal"
LIMIT_SUITE = "nominal"
# Light payloads in wind: the tower agent's failures were those below this
# mass [kg] (results/wind.md). Column of the payload mass in a scenario row
# (`Evaluation.scenarios`: the initial (q, q̇), then m2).
LIGHT_SUITE, LIGHT_MASS, MASS_COLUMN = "wind", 2500.0, 10
# The classical controllers the light payloads are also judged with: the
# shapers that settle wind most often, the LQR and the MPC.
LIGHT_BASELINES = ["zvd", "ei2", "lqr", "mpc"]


def residual_base(residual: dict[str, Any], suites: dict[str, Any]) -> str:
    """What a residual preset corrects: its plan, or its operator's shaper, with the suites that correct another."""

    def name(table: dict[str, Any]) -> str:
        return table["shaper"] if table.get("base", "operator") == "operator" else table["base"]

    common = name(residual)
    others = [
        f"{name(residual | own['task']['residual'])} on {suite}" for suite, own in suites.items() if "residual" in own.get("task", {})
    ]
    return f"{common} ({', '.join(others)})" if others else common


@dataclass(frozen=True)
class Entry:
    """A benchmarked preset: its name, algorithm, the base under it (None: pure), its judged suites and first selection suite."""

    preset: str
    algorithm: str
    base: str | None
    suites: list[str]
    selection_suite: str

    @classmethod
    def of(cls, name: str) -> Entry:
        preset = train.load_preset(name)
        judged = {agent.preset: agent.suites for agent in demo.AGENTS.values()}
        controller = preset.get("controller", {})
        task = controller.get("task", {})
        base = residual_base(task["residual"], controller.get("suites", {})) if task.get("action_mode") == "residual" else None
        polar = demo.AGENTS["polar_crane"].suites
        training = {suite for suite, _ in train.training_parts(preset)}
        trains_on_polar = training <= set(polar) if training else preset["env"] == "polar_crane"
        if name not in judged and not trains_on_polar:
            raise ValueError(f"preset {name!r}: not a default agent, so judged on the polar crane's suites {polar}, but trains elsewhere")
        suites = judged.get(name, polar)
        return cls(name, preset["algorithm"], base, suites, preset["selection"]["suites"][0])


@dataclass(frozen=True)
class Plan:
    """The runs: presets, seeds, steps per run (None: each preset's own) and the folder of the run folders."""

    entries: list[Entry]
    seeds: list[int]
    timesteps: int | None
    runs: Path

    def folder(self, preset: str, seed: int) -> Path:
        return self.runs / preset / f"seed{seed}"

    def controllers(self, entry: Entry) -> dict[str, str]:
        """The report names and run folders of a preset's runs."""
        return {f"{entry.preset}/seed{k}": str(self.folder(entry.preset, k)) for k in self.seeds}


def train_job(plan: Plan, preset: str, seed: int) -> tuple[str, int]:
    """Trains one run, or continues or keeps the run of the same preset, steps and seed there; in a worker process."""
    out, settings = plan.folder(preset, seed), train.load_preset(preset)
    total = plan.timesteps or settings["total_timesteps"]
    earlier = train.read_run(out) if (out / train.RUN).is_file() else None
    if earlier is not None and (earlier["preset"], earlier["seed"], earlier["total_timesteps"]) == (settings, seed, total):
        train.resume(out, progress=False)
    else:
        train.train(settings, out, total, progress=False, seed=seed)
    return preset, seed


def limit_job(episodes: int, seed: int) -> evaluation.Results:
    """``time_optimal`` on the first ``episodes`` nominal scenarios; in a worker process."""
    return evaluation.evaluate({LIMIT: LIMIT}, [LIMIT_SUITE], episodes, seed)


def run_jobs(plan: Plan, jobs: int, limit_episodes: int, seed: int) -> evaluation.Results:
    """Every training run and the limit's evaluation, ``jobs`` at a time; returns the limit's results."""
    context = multiprocessing.get_context("spawn")  # torch and the Rust pools do not survive a fork
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        limit = pool.submit(limit_job, limit_episodes, seed)
        runs = [pool.submit(train_job, plan, e.preset, k) for e in plan.entries for k in plan.seeds]
        for future in runs:
            name, k = future.result()
            print(f"trained {name} seed {k}", flush=True)
        return limit.result()


def evaluate_runs(plan: Plan, episodes: int, seed: int) -> evaluation.Results:
    """Each run's kept policy and every classical controller of its suites, paired (classical controllers once per suite)."""
    results = evaluation.Results(episodes=episodes, seed=seed)
    done: set[str] = set()
    for entry in plan.entries:
        for suite in entry.suites:
            controllers = plan.controllers(entry)
            if suite not in done:
                controllers |= {name: name for name in evaluation.baselines(suite)}
                done.add(suite)
            results.outcomes += evaluation.evaluate(controllers, [suite], episodes, seed).outcomes
    return results


def score(results: evaluation.Results, suite: str, controller: str) -> tuple[float, float]:
    """The demo's :class:`agents.demo.Score`: success rate and mean settle time [s] of the settled episodes (NaN: none settled)."""
    judged = demo.Score.of(results, suite, controller)
    return judged.success, judged.settle if math.isfinite(judged.settle) else math.nan


def spread(values: Iterable[float], digits: int, percent: bool = False) -> str:
    """Mean [min, max] of the finite values, and how many there are if not all."""
    values = list(values)
    finite = np.array([v for v in values if math.isfinite(v)]) * (100.0 if percent else 1.0)
    if finite.size == 0:
        return "—"
    unit = " %" if percent else ""
    if len(values) == 1:
        return f"{finite[0]:.{digits}f}{unit}"
    text = f"{finite.mean():.{digits}f}{unit} [{finite.min():.{digits}f}, {finite.max():.{digits}f}]"
    return text if finite.size == len(values) else f"{text} ({finite.size}/{len(values)} seeds)"


def run_rows(plan: Plan, results: evaluation.Results) -> list[dict[str, Any]]:
    """One row per preset, seed and suite: the training's figures and the evaluation's."""
    rows = []
    for entry in plan.entries:
        for k in plan.seeds:
            selection = curves.read_selection(plan.folder(entry.preset, k) / "selection.csv")
            trained = curves.summarize(entry.preset, entry.selection_suite, k, selection)
            for suite in entry.suites:
                success, settle = score(results, suite, f"{entry.preset}/seed{k}")
                rows.append(
                    {
                        "preset": entry.preset,
                        "algorithm": entry.algorithm,
                        "base": entry.base or "none (pure)",
                        "seed": k,
                        "steps": trained["steps"],
                        "seconds": trained["seconds"],
                        "steps_per_second": trained["steps_per_second"],
                        "to_99_suite": entry.selection_suite,
                        "steps_to_99": trained["steps_to_99"],
                        "seconds_to_99": trained["seconds_to_99"],
                        "suite": suite,
                        "success_rate": success,
                        "settle_time": settle,
                    }
                )
    return rows


def training_table(entries: list[Entry], rows: list[dict[str, Any]]) -> list[str]:
    lines = [
        "| preset | algorithm | base under it | steps | wall time [s] | steps/s | steps to 99 % success | wall time to 99 % [s] |",
        "|---|---|---|---:|---|---|---|---|",
    ]
    for entry in entries:
        first = {r["seed"]: r for r in rows if r["preset"] == entry.preset}.values()  # one row per seed
        lines.append(
            f"| {entry.preset} | {entry.algorithm} | {entry.base or 'none (pure)'} | {max(r['steps'] for r in first)} "
            f"| {spread((r['seconds'] for r in first), 0)} | {spread((r['steps_per_second'] for r in first), 0)} "
            f"| {spread((r['steps_to_99'] for r in first), 0)} on {next(iter(first))['to_99_suite']} "
            f"| {spread((r['seconds_to_99'] for r in first), 0)} |"
        )
    return lines


def suite_table(entries: list[Entry], rows: list[dict[str, Any]], results: evaluation.Results) -> list[str]:
    lines = ["| suite | controller | success rate | settle time [s] |", "|---|---|---|---|"]
    for suite in results.suites:
        for entry in (e for e in entries if suite in e.suites):
            group = [r for r in rows if r["preset"] == entry.preset and r["suite"] == suite]
            lines.append(
                f"| {suite} | {entry.preset} ({len(group)} seeds) | {spread((r['success_rate'] for r in group), 1, True)} "
                f"| {spread((r['settle_time'] for r in group), 2)} |"
            )
        for name in evaluation.baselines(suite):
            success, settle = score(results, suite, name)
            lines.append(f"| {suite} | {name} | {spread([success], 1, True)} | {spread([settle], 2)} |")
    return lines


def interval(outcome: evaluation.Outcome) -> str:
    """Success rate and mean settle time, each with its bootstrap 95 % interval."""
    success, s_low, s_high = evaluation.bootstrap(outcome.column("success_rate"))
    settle, t_low, t_high = evaluation.bootstrap(outcome.column("settle_time"))
    return f"{100 * success:.1f} % [{100 * s_low:.1f}, {100 * s_high:.1f}], {settle:.2f} s [{t_low:.2f}, {t_high:.2f}]"


def seeds_table(plan: Plan, results: evaluation.Results) -> list[str]:
    """The default agents' seeds × suites: each run won, within or lost against the suite's best classical controller.

    A suite counts as won only if every seed wins it; the intervals show
    which margins are inside the noise.
    """
    defaults = {agent.preset for agent in demo.AGENTS.values()}
    entries = [e for e in plan.entries if e.preset in defaults]
    if not entries:
        return ["No default agent's preset was benchmarked."]
    header = " | ".join(f"seed {k}" for k in plan.seeds)
    lines = [f"| suite | best classical | {header} | suite |", "|---|---|" + "---|" * len(plan.seeds) + "---|"]
    for entry in entries:
        for suite in entry.suites:
            best = demo.best_classical(results, suite)
            theirs = demo.Score.of(results, suite, best)
            cells, standings = [], []
            for k in plan.seeds:
                name = f"{entry.preset}/seed{k}"
                standing = demo.Score.of(results, suite, name).standing(theirs)
                standings.append(standing)
                cells.append(f"**{standing}**: {interval(results.get(suite, name))}")
            counted = "won" if all(s == "won" for s in standings) else "within" if "lost" not in standings else "lost"
            lines.append(f"| {suite} | {best}: {interval(results.get(suite, best))} | {' | '.join(cells)} | **{counted}** |")
    return lines


def light_payloads(plan: Plan, episodes: int, seed: int) -> evaluation.Results | None:
    """The wind suite's agents and ``LIGHT_BASELINES`` on ``episodes`` scenarios (enough for hundreds below ``LIGHT_MASS``)."""
    entries = [e for e in plan.entries if LIGHT_SUITE in e.suites]
    if not entries or episodes == 0:
        return None
    controllers = {name: name for name in LIGHT_BASELINES} | {n: f for e in entries for n, f in plan.controllers(e).items()}
    return evaluation.evaluate(controllers, [LIGHT_SUITE], episodes, seed)


def light_table(results: evaluation.Results) -> list[str]:
    """Success on the light and the heavy payloads of the wind suite, with bootstrap 95 % intervals."""
    masses = results.outcomes[0].scenarios[:, MASS_COLUMN]
    light = masses < LIGHT_MASS
    lines = [
        f"On {masses.size} `{LIGHT_SUITE}` scenarios from seed {results.seed}, {int(light.sum())} with a payload below "
        f"{LIGHT_MASS / 1000:g} t:",
        "",
        f"| controller | success below {LIGHT_MASS / 1000:g} t | from {LIGHT_MASS / 1000:g} t | all |",
        "|---|---|---|---|",
    ]
    for outcome in results.outcomes:
        success = outcome.column("success_rate")
        cells = []
        for part in (success[light], success[~light], success):
            mean, low, high = evaluation.bootstrap(part)
            cells.append(f"{100 * mean:.1f} % [{100 * low:.1f}, {100 * high:.1f}]")
        lines.append(f"| {outcome.controller} | {' | '.join(cells)} |")
    return lines


def limit_table(plan: Plan, results: evaluation.Results, limit: evaluation.Results) -> list[str]:
    """Each controller's settle time less ``time_optimal``'s on the nominal scenarios both settled."""
    bound = limit.get(LIMIT_SUITE, LIMIT).column("settle_time")
    n = bound.size
    success, settle = score(limit, LIMIT_SUITE, LIMIT)
    lines = [
        f"On the first {n} `{LIMIT_SUITE}` scenarios `{LIMIT}` settles {100 * success:.1f} % in {settle:.2f} s on average.",
        "",
        "| controller | excess settle time over time_optimal [s], mean (scenarios both settled) |",
        "|---|---|",
    ]
    named = [(name, [name]) for name in evaluation.baselines(LIMIT_SUITE) if name != "unshaped"]
    named += [(e.preset, list(plan.controllers(e))) for e in plan.entries if LIMIT_SUITE in e.suites]
    for label, controllers in named:
        excess = [results.get(LIMIT_SUITE, c).column("settle_time")[:n] - bound for c in controllers]
        means = [float(np.nanmean(x)) if np.isfinite(x).any() else math.nan for x in excess]
        settled = int(np.mean([np.isfinite(x).sum() for x in excess]))
        lines.append(f"| {label} | {spread(means, 2)} ({settled} of {n}) |")
    return lines


def report(
    plan: Plan, results: evaluation.Results, limit: evaluation.Results, light: evaluation.Results | None, out: Path, minutes: float
) -> Path:
    rows = run_rows(plan, results)
    write_csv(out / "benchmark.csv", rows)
    for entry in plan.entries:
        selections = [curves.read_selection(plan.folder(entry.preset, k) / "selection.csv") for k in plan.seeds]
        curves.plot(entry.preset, entry.selection_suite, selections, out / f"curves_{entry.preset}.png")
    steps = f"{plan.timesteps} steps per run" if plan.timesteps else "each preset its own steps"
    seeds = ", ".join(map(str, plan.seeds))
    text = [
        "# Algorithms benchmark",
        "",
        f"Written by `make benchmark` (`python -m agents.benchmark`) in {minutes:.0f} min on {platform.machine()} "
        f"with {multiprocessing.cpu_count()} cores, {len(plan.seeds)} training seeds per preset ({seeds}), {steps}, "
        f"{results.episodes} evaluation scenarios per suite from seed {results.seed} "
        "(no training or selection env uses them). Figures over seeds: mean [min, max].",
        "",
        "## Training",
        "",
        *training_table(plan.entries, rows),
        "",
        "Wall times and throughput are end to end (stepping, learning, selections), "
        "with the other jobs of the benchmark sharing the machine.",
        "",
        "## Evaluation: the kept policy of each run, and the classical controllers",
        "",
        *suite_table(plan.entries, rows, results),
        "",
        "## The default agents over training seeds",
        "",
        "Each cell: the run against the suite's best classical controller (any shaper, the LQR, a plan or the MPC) by "
        "the verdict's rule (docs/evaluation.md): **won**; **within** (settled as often within half a point, mean "
        "settle time at most 3 % longer); or **lost**. A suite counts as won only if every seed wins it, as within "
        "if none loses it. Success rate and mean settle time with their bootstrap 95 % intervals.",
        "",
        *seeds_table(plan, results),
        "",
        "## The physical limit",
        "",
        *limit_table(plan, results, limit),
        "",
    ]
    if light is not None:
        text += ["## Light payloads in wind", "", *light_table(light), ""]
    path = out / "benchmark.md"
    write_text(path, "\n".join(text))
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--presets", nargs="+", default=train.preset_names(), help="training presets (default: every one)")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--jobs", type=int, default=2, help="training runs at a time")
    parser.add_argument("--episodes", type=int, default=500, help="evaluation scenarios per suite")
    parser.add_argument("--limit-episodes", type=int, default=100, help="nominal scenarios time_optimal plans")
    parser.add_argument(
        "--light-episodes", type=int, default=2500, help=f"{LIGHT_SUITE} scenarios for the light payloads (0: none; 2500: about 530 light)"
    )
    parser.add_argument(
        "--seed", type=int, default=7000, help="evaluation seed (training and selection use none below 10000; the demo judges from 0)"
    )
    parser.add_argument("--timesteps", type=int, default=None, help="steps per run (default: each preset's own)")
    parser.add_argument("--runs", type=Path, default=ROOT / "runs" / "benchmark", help="folder of the run folders")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "benchmark")
    args = parser.parse_args(argv)
    if args.light_episodes < 0:
        parser.error(f"--light-episodes {args.light_episodes}: expected at least 0")
    for name in ("jobs", "episodes", "limit_episodes", "timesteps"):
        value = getattr(args, name)
        if value is not None and value < 1:
            parser.error(f"--{name.replace('_', '-')} {value}: expected at least 1")
    if args.limit_episodes > args.episodes:
        parser.error(f"--limit-episodes {args.limit_episodes}: expected at most --episodes ({args.episodes})")
    start = time.perf_counter()
    plan = Plan([Entry.of(name) for name in args.presets], args.seeds, args.timesteps, args.runs)
    limit = run_jobs(plan, args.jobs, args.limit_episodes, args.seed)
    results = evaluate_runs(plan, args.episodes, args.seed)
    light = light_payloads(plan, args.light_episodes, args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    path = report(plan, results, limit, light, args.out, (time.perf_counter() - start) / 60)
    print(path.read_text())
    print(f"Wrote {path}, {args.out / 'benchmark.csv'} and the curves_<preset>.png beside them")


if __name__ == "__main__":
    main()
