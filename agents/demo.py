"""The main job on the embedded default (``make demo``):

1. reproduce the study's trolley simulations (``results/paper/``);
2. train the default agents — one per crane, one for the hook block and
   one under pushes, presets ``configs/train/`` named in ``AGENTS`` — into the run folders
   ``runs/demo/<name>/``
   (folders ``cranegym evaluate --controllers`` accepts), as many at a time
   as there are cores;
3. evaluate them with the unshaped operator, every input shaper (and its
   two-mode design where a suite has a hook block), the LQR, the
   time-optimal plans and the MPC on every scenario suite, paired, on seeds
   no training or selection used;
4. print the per-suite verdict against the best classical controller, and
   the plans against the shapers and the MPC against the LQR, and write the
   report and the plots into ``results/evaluation/``.

Run: ``python -m agents.demo [--timesteps N] [--episodes N] [--seed S] [--jobs N]``.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents import reproduce_paper, train
from cranegym import evaluation

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class DefaultAgent:
    """A default agent: its training preset (``configs/train/``) and the suites it is judged on."""

    preset: str
    suites: list[str]


# The default agents, by run folder (``runs/demo/<name>/``): one per crane,
# one for the polar crane lifting through a hook block (another env: its
# observation adds the payload's swing below the hook), and one for the
# polar crane under pushes (added to the polar agent's mixture, pushes left
# push at 94.2 % and took hoisting from 89.2 % to 88.0 %).
AGENTS = {
    "polar_crane": DefaultAgent("polar_residual", ["nominal", "initial_sway", "hoisting", "heavy_payload", "length_error"]),
    "tower_crane": DefaultAgent("tower_residual", ["tower", "wind"]),
    "hook": DefaultAgent("hook_residual", ["hook"]),
    "push": DefaultAgent("push_residual", ["push"]),
}
AGENT = "agent"
# The rule a suite is won by: as often settled (within half a point) and
# sooner on average, or settled at least five points more often.
SUCCESS_MARGIN = 0.005
SUCCESS_LEAD = 0.05
# Within reach of a suite, where it is not won: as often settled (within
# half a point) and at most this much slower on average.
SETTLE_WITHIN = 0.03
# The sensitivity sweep: the told rope's relative errors, and the nominal
# scenarios at each (the plans and the MPC plan every one anew).
SENSITIVITY_ERRORS = (-0.3, -0.15, 0.0, 0.15, 0.3)
SENSITIVITY_EPISODES = 50


@dataclass(frozen=True)
class Score:
    """Success rate and mean settle time [s] (of the settled episodes) of a controller on a suite."""

    success: float
    settle: float

    @classmethod
    def of(cls, results: evaluation.Results, suite: str, name: str) -> Score:
        outcome = results.get(suite, name)
        settle = outcome.column("settle_time")
        return cls(float(np.mean(outcome.column("success_rate"))), float(np.nanmean(settle)) if np.isfinite(settle).any() else float("inf"))

    def as_often(self, other: Score) -> bool:
        """Settled at least as often, within ``SUCCESS_MARGIN``."""
        return self.success >= other.success - SUCCESS_MARGIN

    def beats(self, other: Score) -> bool:
        """The suite's win rule."""
        return (self.as_often(other) and self.settle < other.settle) or self.success >= other.success + SUCCESS_LEAD

    def standing(self, other: Score) -> str:
        """``"won"`` by the suite's win rule, ``"within"`` reach (as often settled, at most ``SETTLE_WITHIN`` slower), else ``"lost"``."""
        if self.beats(other):
            return "won"
        if self.as_often(other) and self.settle <= other.settle * (1.0 + SETTLE_WITHIN):
            return "within"
        return "lost"

    def __str__(self) -> str:
        return f"{self.success:.1%} settled, {self.settle:.2f} s"


def best_classical(results: evaluation.Results, suite: str) -> str:
    """The classical controller (a shaper, the LQR, a plan or the MPC) with the highest success rate, then the lowest mean settle time."""
    classical = [name for name in results.controllers if name in evaluation.baselines(suite) and name != "unshaped"]
    return max(classical, key=lambda name: (Score.of(results, suite, name).success, -Score.of(results, suite, name).settle))


def verdict(results: evaluation.Results, agent: str = AGENT) -> tuple[list[str], int]:
    """Per suite: the agent against the best classical controller; returns the lines and the number of suites won."""
    lines, won = [], 0
    for suite in results.suites:
        best = best_classical(results, suite)
        ours, theirs = Score.of(results, suite, agent), Score.of(results, suite, best)
        won += ours.beats(theirs)
        outcome = {"won": "the agent wins", "within": f"{best} wins, the agent within reach", "lost": f"{best} wins"}[ours.standing(theirs)]
        lines.append(f"- {suite}: {agent} {ours}; best classical {best} {theirs} — {outcome}")
    return lines, won


def planners_verdict(results: evaluation.Results) -> list[str]:
    """Per suite: the better of the two plans against every shaper, and the MPC against the LQR, by the suites' win rule."""
    shapers = set(evaluation.SHAPERS) | set(evaluation.TWO_MODE_SHAPERS)
    lines = []
    for suite in results.suites:
        names = [o.controller for o in results.outcomes if o.suite == suite]
        plans = {name: Score.of(results, suite, name) for name in evaluation.TIME_OPTIMAL}
        plan = max(plans, key=lambda name: (plans[name].success, -plans[name].settle))
        shaped = [name for name in names if name in shapers]
        unbeaten = [name for name in shaped if not plans[plan].beats(Score.of(results, suite, name))]
        mpc, lqr = Score.of(results, suite, evaluation.MPC), Score.of(results, suite, "lqr")
        against = f"beats every shaper ({len(shaped)})" if not unbeaten else f"does not beat {', '.join(unbeaten)}"
        lines.append(
            f"- {suite}: {plan} {plans[plan]} {against}; mpc {mpc} {'beats' if mpc.beats(lqr) else 'does not beat'} the LQR ({lqr})"
        )
    return lines


def evaluate_agents(runs: dict[str, Path], episodes: int, seed: int) -> evaluation.Results:
    """Every baseline and each default agent on its suites, paired."""
    results = evaluation.Results(episodes=episodes, seed=seed)
    for suite, run in [(suite, run) for name, run in runs.items() for suite in AGENTS[name].suites]:
        controllers = {name: name for name in evaluation.baselines(suite)} | {AGENT: str(run)}
        part = evaluation.evaluate(controllers, [suite], episodes, seed, progress=True)
        results.outcomes += part.outcomes
        results.seconds |= part.seconds
    return results


def train_agents(presets: dict[str, dict[str, Any]], out: Path, timesteps: int | None, jobs: int) -> dict[str, dict[str, Any]]:
    """Trains each preset into ``out/<name>/``, ``jobs`` at a time, each in its own process; the runs' summaries, by name.

    Each training runs torch on one thread, and its envs' trajectories do
    not depend on the threads stepping them, so the agents are the same
    whatever ``jobs`` is (``tests/test_agents.py``); on 2 cores two
    trainings at a time take about two thirds of the time of one after the
    other.
    """
    context = multiprocessing.get_context("spawn")  # torch and the Rust pools do not survive a fork
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        # The longest first, so that the last to end ends soonest; lines, not
        # bars: the trainings share the terminal.
        order = sorted(presets, key=lambda name: -(timesteps or presets[name]["total_timesteps"]))
        futures = {name: pool.submit(train.train, presets[name], out / name, timesteps, progress="lines") for name in order}
        return {name: futures[name].result() for name in presets}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--timesteps", type=int, default=None, help="training steps per agent (default: the presets')")
    parser.add_argument("--episodes", type=int, default=300, help="scenarios per suite")
    parser.add_argument(
        "--seed", type=int, default=0, help="evaluation seed: scenarios seed..seed+episodes-1 (training uses none below 10000)"
    )
    parser.add_argument(
        "--jobs", type=int, default=min(len(AGENTS), os.cpu_count() or 1), help="trainings at a time (default: one per core)"
    )
    args = parser.parse_args()
    if args.jobs < 1:
        parser.error(f"argument --jobs: {args.jobs} trainings at a time; allowed: an integer >= 1")
    start = time.perf_counter()

    print("## 1. The study, reproduced\n")
    reproduce_paper.run_and_report(ROOT / "results" / "paper")

    folder = ROOT / "runs" / "demo"
    print(f"\n## 2. Training the default agents, {args.jobs} at a time\n")
    presets = {name: train.load_preset(agent.preset) for name, agent in AGENTS.items()}
    for name, result in train_agents(presets, folder, args.timesteps, args.jobs).items():
        print(f"\n### The {name} agent ({AGENTS[name].preset})")
        train.print_curve(result)
    runs = {name: folder / name for name in AGENTS}

    print("\n## 3. Evaluation against the classical controllers\n")
    results = evaluate_agents(runs, args.episodes, args.seed)
    curves = evaluation.sensitivity(
        {name: name for name in evaluation.baselines("nominal")} | {AGENT: str(runs["polar_crane"])},
        SENSITIVITY_ERRORS,
        episodes=SENSITIVITY_EPISODES,
        seed=args.seed,
    )
    out = ROOT / "results" / "evaluation"
    paths = evaluation.write_report(results, out, curves)
    print(evaluation.markdown(results))

    print("## 4. Verdict\n")
    lines, won = verdict(results)
    print("\n".join(lines))
    print(f"\nThe agents win {won} of {len(results.suites)} suites.")
    print("\n## 5. The plans against the shapers, the MPC against the LQR\n")
    print("\n".join(planners_verdict(results)))
    # The README's verdict and performance tables from results/ (agents.readme,
    # run as its command: it imports this module's verdict rule).
    subprocess.run([sys.executable, "-m", "agents.readme"], cwd=ROOT, check=True)
    print(f"\nWrote {', '.join(str(p.relative_to(ROOT)) for p in paths)}")
    print(f"Done in {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
