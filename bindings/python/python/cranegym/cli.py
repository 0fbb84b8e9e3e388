"""The ``cranegym`` command line.

- ``cranegym evaluate --suites nominal tower --controllers unshaped zv runs/ppo --episodes 1000 --seed 0 --out DIR``
  writes ``DIR/results.csv`` and ``DIR/results.md``, prints the tables, then
  writes the plots (``--no-plots``: not; the plots need the ``plot`` extra);
- ``cranegym render --controller zv --out rollout.gif`` renders one episode;
- ``cranegym serve --service NAME --threads N`` serves environments over shared memory;
- ``cranegym presets`` lists the env presets and suites.

Bad input — an invalid argument, config, controller or file — prints one
line, ``cranegym: error: ...``, and exits with status 2; ``--debug`` shows the
traceback instead.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn, TypeAlias

import numpy as np

__all__ = ["main"]


def _evaluate(args: argparse.Namespace) -> int:
    from cranegym import evaluation

    start = time.perf_counter()
    results = evaluation.evaluate(args.controllers, args.suites, args.episodes, args.seed, args.threads, progress=not args.no_progress)
    elapsed = time.perf_counter() - start
    out = Path(args.out)
    # The tables first, on the core install too; the plots need the plot extra.
    tables = evaluation.write_tables(results, out)
    print(evaluation.markdown(results))
    print(f"Evaluated {len(results.controllers)} controllers x {len(results.suites)} suites x {args.episodes} scenarios in {elapsed:.1f} s")
    print("Wrote " + ", ".join(str(p) for p in tables))
    if args.no_plots:
        return 0
    from cranegym.evaluation import plots

    curves = None
    if args.sensitivity:
        curves = evaluation.sensitivity(args.controllers, episodes=min(args.episodes, 200), seed=args.seed)
    print("Wrote " + ", ".join(str(p) for p in plots.write_all(results, out, curves)))
    return 0


def _render(args: argparse.Namespace) -> int:
    from cranegym.rollout import render_rollout

    path = render_rollout(args.controller, Path(args.out), suite=args.suite, seed=args.seed, fps=args.fps, every=args.every)
    print(f"Wrote {path}")
    return 0


def _serve(args: argparse.Namespace) -> int:
    import signal

    from cranegym import _native

    # SIGTERM stops the server like Ctrl-C, so that it frees its resources.
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        _native.serve(args.service, args.threads, args.max_sessions, args.max_envs, args.spin_us)
    except KeyboardInterrupt:
        pass
    return 0


class _Parser(argparse.ArgumentParser):
    """Reports a usage error in one line (argparse prints the usage too)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def _integer(low: int, high: int | None = None) -> Callable[[str], int]:
    """An argparse type: an integer in ``[low, high]``, with a message naming the range."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < low or (high is not None and value > high):
            allowed = f"an integer >= {low}" if high is None else f"an integer in [{low}, {high}]"
            raise argparse.ArgumentTypeError(f"expected {allowed}, got {text!r}")
        return value

    return parse


# What counts as bad input: the package's errors and Python's for bad values,
# types and files. Anything else is a bug and keeps its traceback.
def _bad_input() -> tuple[type[BaseException], ...]:
    from cranegym import _native
    from cranegym._optional import MissingExtra

    return (ValueError, TypeError, OSError, KeyError, MissingExtra, _native.StateError, _native.SimulationError, _native.RemoteError)


def _presets(_: argparse.Namespace) -> int:
    import cranegym
    from cranegym import evaluation

    print("env presets:", ", ".join(cranegym.presets()))
    for name, suite in evaluation.suites().items():
        print(f"suite {name}: {suite['description']}")
    return 0


# The subcommands of the parser.
_Commands: TypeAlias = "argparse._SubParsersAction[_Parser]"
# Seeds, as every front end takes them: gymnasium's rule.
_SEED = _integer(0, 2**64 - 1)


def _add_evaluate(commands: _Commands) -> None:
    from cranegym import _native, evaluation

    evaluate = commands.add_parser(
        "evaluate", help="paired evaluation of controllers on scenario suites", formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    evaluate.add_argument("--suites", nargs="+", default=["nominal"], help=f"scenario suites, of: {', '.join(evaluation.suites())}")
    evaluate.add_argument(
        "--controllers",
        nargs="+",
        default=list(evaluation.RUST_OPERATORS),
        help=f"built-in controllers ({', '.join(evaluation.BASELINES)}), policy.json files or training run folders",
    )
    evaluate.add_argument("--episodes", type=_integer(1, _native.MAX_EPISODES), default=100)
    evaluate.add_argument("--seed", type=_SEED, default=0)
    evaluate.add_argument("--threads", type=_integer(1, _native.MAX_THREADS), default=None)
    evaluate.add_argument("--out", default="results/evaluation")
    evaluate.add_argument("--sensitivity", action="store_true", help="also plot residual swing vs rope-length error")
    evaluate.add_argument("--no-plots", action="store_true", help="write and print the tables only (no plot extra needed)")
    evaluate.add_argument("--no-progress", action="store_true", help="no progress display (a bar on a terminal, a line a minute elsewhere)")
    evaluate.set_defaults(run=_evaluate)


def _add_render(commands: _Commands) -> None:
    render = commands.add_parser("render", help="render one episode to an animated GIF")
    render.add_argument("--controller", default="zv")
    render.add_argument("--suite", default="nominal")
    render.add_argument("--seed", type=_SEED, default=0)
    render.add_argument("--fps", type=_integer(1, 1000), default=20)
    render.add_argument("--every", type=_integer(1), default=5, help="render every n-th control step")
    render.add_argument("--out", default="results/rollout.gif", help="output .gif (for MP4 use gymnasium's RecordVideo)")
    render.set_defaults(run=_render)


def _add_serve(commands: _Commands) -> None:
    from cranegym import _native

    # The server's defaults and limits are its own (ServerConfig, configs/server.toml).
    defaults = _native.SERVER_DEFAULTS
    serve = commands.add_parser("serve", help="serve environments over shared memory (until Ctrl-C)")
    serve.add_argument("--service", default=defaults["service"])
    serve.add_argument(
        "--threads", type=_integer(0, _native.MAX_THREADS), default=defaults["threads"], help="threads per session (0: all cores)"
    )
    serve.add_argument("--max-sessions", type=_integer(1, _native.MAX_SESSIONS), default=defaults["max_sessions"])
    serve.add_argument("--max-envs", type=_integer(1, _native.MAX_ENVS), default=defaults["max_envs"])
    serve.add_argument(
        "--spin-us",
        type=_integer(0, _native.MAX_SPIN_US),
        default=None,
        help=f"always busy-poll this long after each answer [µs] (default: up to {defaults['spin_us']} µs, adaptively; 0: always block)",
    )
    serve.set_defaults(run=_serve)


def _parser() -> _Parser:
    parser = _Parser(prog="cranegym", description="Anti-sway control of a polar crane")
    parser.add_argument("--debug", action="store_true", help="show tracebacks instead of one-line errors")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_evaluate(commands)
    _add_render(commands)
    _add_serve(commands)
    commands.add_parser("presets", help="list env presets and evaluation suites").set_defaults(run=_presets)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    np.set_printoptions(precision=4)
    try:
        status: int = args.run(args)
        sys.stdout.flush()  # inside the try: a closed pipe shows here
        return status
    except BrokenPipeError:
        # The reader closed the pipe (`cranegym presets | head -1`): end
        # quietly, and keep the interpreter's final flush off the closed pipe.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except _bad_input() as e:
        if args.debug:
            raise
        message = " ".join(str(e.args[0] if isinstance(e, KeyError) and e.args else e).split())
        print(f"cranegym: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
