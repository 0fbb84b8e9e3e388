"""The main job on the embedded default (``make demo``):

1. reproduce the study's trolley simulations (``results/paper/``);
2. train the default agent (PPO, ``configs/train/ppo.toml``, on the default
   polar crane) into ``runs/ppo/``;
3. evaluate it against the unshaped operator and the input shapers (ZV, ZVD,
   ZVDD, EI, 2-hump EI) on every scenario suite, paired, and print the table;
4. write the report and the plots into ``results/evaluation/``.

Run: ``python -m agents.demo [--timesteps N] [--episodes N]``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from agents import reproduce_paper, train
from cranegym import evaluation

ROOT = Path(__file__).resolve().parents[1]
SUITES = ["nominal", "initial_sway", "hoisting", "heavy_payload", "length_error", "tower"]


def score(results: evaluation.Results, suite: str, name: str) -> tuple[float, float]:
    """Success rate and mean settle time (of the settled episodes) of a controller on a suite."""
    outcome = results.get(suite, name)
    settle = outcome.column("settle_time")
    return float(np.mean(outcome.column("success_rate"))), float(np.nanmean(settle)) if np.isfinite(settle).any() else float("inf")


def verdict(results: evaluation.Results, agent: str) -> list[str]:
    """Per suite: the agent against the best shaper by success rate, then settle time."""
    lines = []
    shapers = [name for name in results.controllers if name in evaluation.SHAPERS]
    for suite in results.suites:
        best = max(shapers, key=lambda name: (score(results, suite, name)[0], -score(results, suite, name)[1]))
        (agent_success, agent_settle), (best_success, best_settle) = score(results, suite, agent), score(results, suite, best)
        better = (agent_success, -agent_settle) > (best_success, -best_settle)
        lines.append(
            f"- {suite}: {agent} {agent_success:.0%} settled, mean settle time {agent_settle:.1f} s; best shaper {best} "
            f"{best_success:.0%}, {best_settle:.1f} s — {'the agent is ahead' if better else 'the shaper is ahead'}"
        )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--timesteps", type=int, default=None, help="training steps (default: the preset's)")
    parser.add_argument("--episodes", type=int, default=1000, help="scenarios per suite")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    start = time.perf_counter()

    print("## 1. The study, reproduced\n")
    reproduce_paper.run_and_report(ROOT / "results" / "paper")

    print("\n## 2. Training the default agent (PPO)\n")
    preset = train.load_preset("ppo")
    result = train.train(preset, ROOT / "runs" / "ppo", args.timesteps)
    train.print_curve(result)

    print("\n## 3. Evaluation against input shaping\n")
    controllers = {name: name for name in evaluation.RUST_OPERATORS}
    controllers["ppo"] = str(ROOT / "runs" / "ppo" / "policy.json")
    results = evaluation.evaluate(controllers, SUITES, args.episodes, args.seed)
    curves = evaluation.sensitivity(controllers, episodes=200, seed=args.seed)
    out = ROOT / "results" / "evaluation"
    paths = evaluation.write_report(results, out, curves)
    print(evaluation.markdown(results))
    print("\n".join(verdict(results, "ppo")))
    print(f"\nWrote {', '.join(str(p.relative_to(ROOT)) for p in paths)}")
    print(f"Done in {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
