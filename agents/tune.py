"""Sweeps a training preset's hyperparameters with Ray Tune: one SB3 training per trial.

The search space is the preset's ``[tune]`` table: the preset's own keys,
each set to one of Tune's sampling functions, e.g.::

    [tune]
    hyperparameters.learning_rate = { loguniform = [1.0e-4, 1.0e-3] }
    hyperparameters.clip_range = { choice = [0.1, 0.2, 0.3] }
    policy.log_std_init = { uniform = [-2.5, -1.0] }
    env_overrides.task.reward.swing_weight = { grid_search = [0.05, 0.1, 0.2] }

Kinds: ``uniform``, ``loguniform``, ``quniform`` (``[low, high, q]``),
``randint``, ``lograndint`` (``[low, high)``), ``choice``, ``grid_search``
(``ray.tune``'s functions of those names). Before any trial starts, every key
is checked against the preset, and each kind's bounds or values are built
into a model on the preset's envs: errors name the key, the value and what
is allowed.

Each trial trains with :func:`agents.train.train` and reports, at every
checkpoint of its run (every selection) and at its end, the kept policy's
native paired-evaluation score (mean success rate over the selection
suites, then mean settle time) with its run folder as the trial's
checkpoint: Tune copies it, from the node that ran it, to
``<out>/<name>/<name>_<trial id>/checkpoint_<k>/<name>_<trial id>/`` (the
last one is the result's; the layout ``cranegym evaluate --controllers``
accepts; ``<name>`` is the preset's). On a cluster ``--out`` must be storage every
node reaches (NFS, or a ``s3://``/``gs://`` URI). The best trial is the one
with the highest success rate, then the shortest settle time.

Nothing is lost when a trial or the sweep is killed: a failed trial (a
preempted node) is restarted up to ``--max-failures`` times, and resumes its
run from the run folder of its last checkpoint (``agents.train.resume``);
a sweep whose driver died is continued with ``--resume <out>/<name>``
(``Tuner.restore``), which resumes its unfinished and failed trials the same
way. The sweep's preset and settings are stored beside Tune's state in
``<out>/<name>/sweep.json``.

Run: ``python -m agents.tune --preset ppo --samples 8 [--timesteps N]
[--address ADDR] [--out DIR] [--max-failures N]``, or ``python -m
agents.tune --resume SWEEP_DIR [--address ADDR]``. Without ``--address`` it
starts a local Ray instance with all of the machine's CPUs (one trial per
``--cpus-per-trial``), or joins the cluster in ``RAY_ADDRESS`` (set under
``ray job submit``); with it, it joins a running cluster (``ray start
--head``). Needs ``pip install cranegym[ray]``.
"""

from __future__ import annotations

import argparse
import copy
import inspect
import json
import math
import os
import signal
import tempfile
from pathlib import Path
from typing import Any

import pyarrow.fs  # type: ignore[import-untyped]
import ray
from ray import tune

from agents import atomic, train

__all__ = [
    "DISTRIBUTIONS",
    "best_result",
    "preflight",
    "read_sweep",
    "resume_sweep",
    "run_folder",
    "search_space",
    "sweep",
    "trial_preset",
    "with_values",
]

# kind -> (ray.tune function, number of arguments (None: a non-empty list of values))
DISTRIBUTIONS: dict[str, tuple[Any, int | None]] = {
    "uniform": (tune.uniform, 2),
    "loguniform": (tune.loguniform, 2),
    "quniform": (tune.quniform, 3),
    "randint": (tune.randint, 2),
    "lograndint": (tune.lograndint, 2),
    "choice": (tune.choice, None),
    "grid_search": (tune.grid_search, None),
}
# Sections a trial may not change: its identity, and the search space itself.
FIXED = {"name", "algorithm", "tune"}
# Not shipped to a cluster with the code: builds, the venv, runs.
WORKING_DIR_EXCLUDES = [".git", ".venv", "target", "runs", "results"]
# Free-form sections: any key the env config accepts, checked by building the envs.
ENV_SECTIONS = {"env_overrides", "controller"}
# The sweep's own record in Tune's experiment folder: what --resume needs.
SWEEP = "sweep.json"


def _is_distribution(value: Any) -> bool:
    """``{ kind = [arguments] }``: a one-key table of a list (a kind's name or a misspelt one)."""
    return isinstance(value, dict) and len(value) == 1 and isinstance(next(iter(value.values())), list)


def _leaves(table: dict[str, Any], path: tuple[str, ...] = ()) -> list[tuple[tuple[str, ...], str, Any]]:
    """The ``(path, kind, arguments)`` of every distribution in a ``[tune]`` table."""
    found = []
    for key, value in table.items():
        here = (*path, key)
        dotted = "tune." + ".".join(here)
        if _is_distribution(value):
            kind, arguments = next(iter(value.items()))
            if kind not in DISTRIBUTIONS:
                raise ValueError(f"{dotted}: unknown kind {kind!r}; expected one of {sorted(DISTRIBUTIONS)}")
            found.append((here, kind, arguments))
        elif isinstance(value, dict) and value:
            found.extend(_leaves(value, here))
        else:
            raise ValueError(
                f"{dotted} = {value!r}: expected a table with one of {sorted(DISTRIBUTIONS)}, e.g. {{ loguniform = [1.0e-4, 1.0e-3] }}"
            )
    return found


def _check_target(preset: dict[str, Any], path: tuple[str, ...]) -> None:
    """Raises unless ``path`` names a key a trial may set in this preset."""
    dotted = "tune." + ".".join(path)
    sweepable = sorted(train.SECTIONS - FIXED)
    if path[0] not in sweepable:
        raise ValueError(f"{dotted}: section {path[0]!r} cannot be swept; expected one of {sweepable}")
    if path[0] in ENV_SECTIONS:
        return
    if path[0] == "hyperparameters" and len(path) == 2:
        algorithm = train.ALGORITHMS[preset["algorithm"]]
        allowed = sorted(set(inspect.signature(algorithm).parameters) - {"policy", "env", "seed", "device"})
        allowed += ["action_noise_sigma"]
        if path[1] not in allowed:
            raise ValueError(f"{dotted}: not an argument of stable_baselines3.{algorithm.__name__}; expected one of {sorted(allowed)}")
        return
    node: Any = preset
    for depth, key in enumerate(path):
        if not isinstance(node, dict) or key not in node:
            where = ".".join(path[:depth]) or "the preset"
            keys = sorted(node) if isinstance(node, dict) else []
            raise ValueError(f"{dotted}: {where} has no key {key!r}; expected one of {keys}")
        node = node[key]


def _candidates(dotted: str, kind: str, arguments: Any) -> list[Any]:
    """The values a kind can take at its extremes (bounds) or all of them (lists); raises on bad arguments."""
    arity = DISTRIBUTIONS[kind][1]
    if arity is None:
        if not isinstance(arguments, list) or not arguments:
            raise ValueError(f"{dotted} = {{ {kind} = {arguments!r} }}: expected a non-empty list of values")
        return list(arguments)
    integer = kind in ("randint", "lograndint")
    kinds = (int,) if integer else (int, float)
    if (
        not isinstance(arguments, list)
        or len(arguments) != arity
        or not all(isinstance(a, kinds) and not isinstance(a, bool) and math.isfinite(a) for a in arguments)
    ):
        what = "integers" if integer else "finite numbers"
        shape = "[low, high, q]" if arity == 3 else "[low, high]"
        raise ValueError(f"{dotted} = {{ {kind} = {arguments!r} }}: expected {arity} {what}, {shape}")
    low, high = arguments[0], arguments[1]
    if not low < high:
        raise ValueError(f"{dotted} = {{ {kind} = {arguments!r} }}: expected low < high")
    if kind.startswith("log") and low <= 0:
        raise ValueError(f"{dotted} = {{ {kind} = {arguments!r} }}: expected 0 < low for a log scale")
    if arity == 3 and not arguments[2] > 0:
        raise ValueError(f"{dotted} = {{ {kind} = {arguments!r} }}: expected q > 0")
    # randint's high is exclusive.
    return [low, high - 1] if integer else [low, high]


def search_space(preset: dict[str, Any]) -> tuple[dict[str, Any], dict[str, list[Any]]]:
    """The preset's ``[tune]`` table as Tune's ``param_space`` (dotted keys), and each key's candidate values."""
    table = preset.get("tune")
    if not table:
        raise ValueError(
            f"preset {preset.get('name')!r} has no [tune] search space; add one, "
            "e.g. [tune] hyperparameters.learning_rate = { loguniform = [1.0e-4, 1.0e-3] }"
        )
    space, candidates = {}, {}
    for path, kind, arguments in _leaves(table):
        _check_target(preset, path)
        dotted = ".".join(path)
        candidates[dotted] = _candidates(f"tune.{dotted}", kind, arguments)
        space[dotted] = DISTRIBUTIONS[kind][0](arguments) if DISTRIBUTIONS[kind][1] is None else DISTRIBUTIONS[kind][0](*arguments)
    return space, candidates


def with_values(preset: dict[str, Any], values: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``preset`` with the dotted keys of ``values`` set, without its ``[tune]`` table."""
    config = copy.deepcopy({k: v for k, v in preset.items() if k != "tune"})
    for dotted, value in values.items():
        *parents, last = dotted.split(".")
        node = config
        for key in parents:
            node = node.setdefault(key, {})
        node[last] = value
    return config


def preflight(preset: dict[str, Any], candidates: dict[str, list[Any]]) -> None:
    """Builds the model and envs of the preset with each candidate value; raises naming the first that fails."""
    for dotted, values in candidates.items():
        for value in values:
            config = with_values(preset, {dotted: value})
            where = f"tune.{dotted} = {value!r}"
            train.check_preset(config, where)
            try:
                model, venv = train.build_model(config, config["seed"])
            except Exception as error:  # any library's rejection, reported with the key that caused it
                raise ValueError(f"{where}: the preset does not build with it: {type(error).__name__}: {error}") from error
            venv.close()
            del model


def trial_metrics(summary: dict[str, Any]) -> dict[str, Any]:
    """What a trial reports: its kept policy's score so far, its steps, and whether its run is complete."""
    success, negated_settle = summary["best"]
    return {"success_rate": success, "settle_time": -negated_settle, "timesteps": summary["timesteps"], "complete": summary["complete"]}


def run_trial(params: dict[str, Any], preset: dict[str, Any], timesteps: int | None) -> None:
    """One Tune trial: trains the preset with ``params``, reporting its kept score with its run folder at every checkpoint.

    The run folder is the trial's checkpoint: a trial Tune restarts (after
    a failure, or in a restored sweep) resumes its run from the last one.
    """
    config = with_values(preset, params)
    with tempfile.TemporaryDirectory() as checkpoint:
        # The run folder's name is the controller's name in `cranegym evaluate`.
        out = Path(checkpoint) / run_name(preset, tune.get_context().get_trial_id())

        def report(summary: dict[str, Any]) -> None:
            tune.report(trial_metrics(summary), checkpoint=tune.Checkpoint.from_directory(checkpoint))

        restored = tune.get_checkpoint()
        if restored is None:
            result = train.train(config, out, timesteps, progress=False, on_checkpoint=report)
        else:
            restored.to_directory(checkpoint)
            result = train.resume(out, progress=False, on_checkpoint=report)
        report(result)


def run_name(preset: dict[str, Any], trial_id: str) -> str:
    return f"{preset['name']}_{trial_id}"


def run_folder(preset: dict[str, Any], result: tune.Result) -> Path:
    """A finished trial's run folder (inside its checkpoint)."""
    return Path(result.checkpoint.path) / run_name(preset, result.metrics["trial_id"])


def best_result(results: tune.ResultGrid) -> tune.Result:
    """The trial with the highest success rate, then the shortest settle time (the selection's order)."""
    return max(results, key=lambda r: (r.metrics["success_rate"], -r.metrics["settle_time"]))


def connect(address: str | None) -> None:
    """Uses an initialized Ray, or joins the cluster at ``address`` (default ``RAY_ADDRESS``), or starts a local one."""
    if not ray.is_initialized() and address:
        # A cluster's workers import agents/ from the repository shipped as
        # the job's working directory (ray job submit --working-dir does it too).
        ray.init(address=address, runtime_env={"working_dir": str(train.ROOT), "excludes": WORKING_DIR_EXCLUDES})
    elif not ray.is_initialized():
        # Not ray.init()'s default, which joins the last cluster started on the machine.
        ray.init(address=os.environ.get("RAY_ADDRESS", "local"))


def trial_preset(preset: dict[str, Any], cpus: float) -> dict[str, Any]:
    """The preset a trial trains: no more torch threads than the CPUs Ray reserves it, so that trials side by side share the cores."""
    return {**preset, "torch_threads": max(1, min(preset.get("torch_threads", 1), int(cpus)))}


def trainable(record: dict[str, Any]) -> Any:
    """The trial function of a sweep record (``sweep.json``), with its resources."""
    preset = trial_preset(record["preset"], record["cpus_per_trial"])
    function = tune.with_parameters(run_trial, preset=preset, timesteps=record["timesteps"])
    return tune.with_resources(function, {"cpu": record["cpus_per_trial"]})


def experiment_path(preset: dict[str, Any], out: str) -> str:
    """The sweep's folder (or URI): Tune's experiment directory, ``<out>/<preset name>``."""
    return f"{out.rstrip('/')}/{preset['name']}" if "://" in out else str(Path(out).resolve() / preset["name"])


def write_sweep(experiment: str, record: dict[str, Any]) -> None:
    """``sweep.json`` in the experiment folder: what ``--resume`` needs beside Tune's own state."""
    text = json.dumps(record, indent=2)
    if "://" in experiment:
        filesystem, path = pyarrow.fs.FileSystem.from_uri(experiment)
        filesystem.create_dir(path)
        with filesystem.open_output_stream(f"{path}/{SWEEP}") as stream:  # an object store's put is atomic
            stream.write(text.encode())
    else:
        Path(experiment).mkdir(parents=True, exist_ok=True)
        atomic.write_text(Path(experiment) / SWEEP, text)


def read_sweep(experiment: str) -> dict[str, Any]:
    """The record of the sweep in ``experiment`` (a URI or an absolute path); raises ``ValueError`` naming it if it holds none."""
    filesystem, path = pyarrow.fs.FileSystem.from_uri(experiment)
    if filesystem.get_file_info(f"{path}/{SWEEP}").type != pyarrow.fs.FileType.File or not tune.Tuner.can_restore(experiment):
        raise ValueError(f"{experiment} is not a sweep's folder: it has no {SWEEP} and Tune state (python -m agents.tune writes them)")
    with filesystem.open_input_stream(f"{path}/{SWEEP}") as stream:
        record = json.loads(stream.read().decode())
    train.check_preset(record["preset"], f"{experiment}/{SWEEP}")
    return record


def fit(tuner: tune.Tuner) -> tune.ResultGrid:
    """Runs the tuner; raises if a trial failed."""
    interrupt = signal.getsignal(signal.SIGINT)
    try:
        results = tuner.fit()
    finally:
        # Tune installs its own SIGINT handler for the run and leaves it in
        # place; the caller's Ctrl-C must work again afterwards.
        signal.signal(signal.SIGINT, interrupt)
    if results.errors:
        raise RuntimeError(f"{len(results.errors)} of {len(results)} trials failed; the first: {results.errors[0]}")
    return results


def sweep(
    preset: dict[str, Any],
    samples: int,
    out: str,
    timesteps: int | None = None,
    address: str | None = None,
    cpus_per_trial: float = 1,
    max_failures: int = 2,
) -> tune.ResultGrid:
    """Runs ``samples`` draws of the preset's search space as Tune trials; results and run folders under ``out`` (a folder or URI).

    Ray: see :func:`connect`. A trial that fails (its node lost, say) is
    restarted up to ``max_failures`` times, resuming its run from its last
    checkpoint; :func:`resume_sweep` continues a sweep whose driver died.
    """
    if samples < 1:
        raise ValueError(f"samples: {samples}, expected at least 1")
    if max_failures < 0:
        raise ValueError(f"max_failures: {max_failures}, expected 0 or more")
    space, candidates = search_space(preset)
    preflight(preset, candidates)
    connect(address)
    record = {"preset": preset, "timesteps": timesteps, "cpus_per_trial": cpus_per_trial}
    write_sweep(experiment_path(preset, out), record)
    tuner = tune.Tuner(
        trainable(record),
        param_space=space,
        tune_config=tune.TuneConfig(num_samples=samples, trial_dirname_creator=lambda trial: run_name(preset, trial.trial_id)),
        run_config=tune.RunConfig(
            name=preset["name"],
            storage_path=out if "://" in out else str(Path(out).resolve()),
            verbose=1,
            # Every checkpoint is kept (Tune's default): the experiment state a
            # restore reads is saved every few seconds and may name an older one.
            failure_config=tune.FailureConfig(max_failures=max_failures),
        ),
    )
    return fit(tuner)


def resume_sweep(experiment: str, address: str | None = None) -> tuple[dict[str, Any], tune.ResultGrid]:
    """Continues the sweep in ``experiment`` (``<out>/<preset name>``) with ``Tuner.restore``; returns its preset and results.

    Unfinished and errored trials resume their runs from their last
    checkpoints; finished ones are kept as they are.
    """
    experiment = experiment if "://" in experiment else str(Path(experiment).resolve())
    record = read_sweep(experiment)
    check_experiment_state(experiment)
    before = trial_ids(experiment, record["preset"])
    connect(address)
    tuner = tune.Tuner.restore(experiment, trainable(record), resume_unfinished=True, resume_errored=True)
    results = fit(tuner)
    if before and not before & {result.metrics["trial_id"] for result in results}:
        # Tune logs "Failed to restore the run state" and starts the sweep over when it cannot read its state.
        raise RuntimeError(f"{experiment}: Tune did not restore the sweep but ran it again from the start (see its log above)")
    return record["preset"], results


def check_experiment_state(experiment: str) -> None:
    """Raises unless Tune's newest experiment state in ``experiment`` parses.

    Tune writes it in place, so a driver killed while writing it leaves it
    cut short, and ``Tuner.restore`` would then run the sweep again from the
    start (it logs "Failed to restore the run state") instead of failing.
    """
    filesystem, path = pyarrow.fs.FileSystem.from_uri(experiment)
    states = sorted(e.path for e in filesystem.get_file_info(pyarrow.fs.FileSelector(path)) if e.base_name.startswith("experiment_state-"))
    if not states:
        raise ValueError(f"{experiment}: Tune's experiment state (experiment_state-*.json) is missing; Tune cannot restore this sweep")
    with filesystem.open_input_stream(states[-1]) as stream:
        text = stream.read().decode()
    try:
        json.loads(text)
    except ValueError as error:
        raise ValueError(f"{states[-1]}: Tune's experiment state is cut short ({error}); Tune cannot restore this sweep") from error


def trial_ids(experiment: str, preset: dict[str, Any]) -> set[str]:
    """The ids of the trials whose folders (``<name>_<trial id>``) are in ``experiment``."""
    filesystem, path = pyarrow.fs.FileSystem.from_uri(experiment)
    prefix = f"{preset['name']}_"
    entries = filesystem.get_file_info(pyarrow.fs.FileSelector(path))
    return {e.base_name.removeprefix(prefix) for e in entries if e.type == pyarrow.fs.FileType.Directory and e.base_name.startswith(prefix)}


def print_results(preset: dict[str, Any], results: tune.ResultGrid) -> None:
    print("\n| trial | " + " | ".join(results[0].config) + " | success rate | settle time [s] | run folder |")
    print("|---|" + "---:|" * len(results[0].config) + "---:|---:|---|")
    for result in sorted(results, key=lambda r: (-r.metrics["success_rate"], r.metrics["settle_time"])):
        cells = " | ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in result.config.values())
        m = result.metrics
        print(f"| {m['trial_id']} | {cells} | {m['success_rate']:.3f} | {m['settle_time']:.1f} | {run_folder(preset, result)} |")
    best = best_result(results)
    m = best.metrics
    print(f"\nBest configuration: {best.config} (success rate {m['success_rate']:.3f}, settle time {m['settle_time']:.1f} s)")
    print(f"Evaluate it: cranegym evaluate --controllers {run_folder(preset, best)}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default=None, help="training preset name or .toml path (with a [tune] table; default ppo)")
    parser.add_argument("--samples", type=int, default=None, help="draws of the search space (Tune's num_samples; default 4)")
    parser.add_argument("--timesteps", type=int, default=None, help="override total_timesteps of every trial")
    parser.add_argument("--address", default=None, help="a Ray cluster (e.g. 10.0.0.1:6379); default: RAY_ADDRESS, else a local instance")
    parser.add_argument("--out", default=None, help="Tune's storage path, a folder or a URI (default runs/tune)")
    parser.add_argument("--cpus-per-trial", type=float, default=None, help="CPUs Ray reserves per trial (default 1)")
    parser.add_argument("--max-failures", type=int, default=None, help="restarts of a failed trial from its last checkpoint (default 2)")
    parser.add_argument(
        "--resume",
        default=None,
        metavar="SWEEP_DIR",
        help="continue the interrupted sweep in SWEEP_DIR (<out>/<preset name>) with its own preset and settings",
    )
    args = parser.parse_args(argv)
    if args.resume is None:
        preset = train.load_preset(args.preset or "ppo")
        out = args.out or str(train.ROOT / "runs" / "tune")
        max_failures = 2 if args.max_failures is None else args.max_failures
        results = sweep(preset, args.samples or 4, out, args.timesteps, args.address, args.cpus_per_trial or 1, max_failures)
    else:
        fixed = ("preset", "samples", "timesteps", "out", "cpus_per_trial", "max_failures")
        given = ["--" + name.replace("_", "-") for name in fixed if getattr(args, name) is not None]
        if given:
            parser.error(f"--resume {args.resume} continues the sweep with its own settings; drop {', '.join(given)}")
        try:
            preset, results = resume_sweep(args.resume, args.address)
        except ValueError as error:
            parser.error(f"--resume: {error}")
    print_results(preset, results)


if __name__ == "__main__":
    main()
