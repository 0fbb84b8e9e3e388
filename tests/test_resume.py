"""Training that loses nothing when killed: the run folder is valid at every moment, and --resume continues it."""

import csv
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import ray
from conftest import tiny_preset
from ray import tune
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from agents import train
from agents import tune as sweeps
from cranegym import CraneVecEnv, evaluation

ROOT = Path(__file__).resolve().parents[1]
# 8 envs x 128 steps = 1024 steps a rollout, a selection on 8 nominal
# scenarios at every rollout start: a run of 10 rollouts takes seconds.


def tiny(total: int) -> str:
    """The tiny preset of ``total`` steps, its learning rate on a linear schedule."""
    return tiny_preset(total) + '[schedules]\nlearning_rate = "linear"\n'


TOTAL = 10 * 1024
SCHEDULE = list(range(0, TOTAL + 1, 1024))


def write_preset(folder: Path, text: str) -> Path:
    path = folder / "tiny.toml"
    path.write_text(text)
    return path


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def wait_for(condition, process: subprocess.Popen, log: Path, what: str) -> None:
    """Polls until ``condition()`` holds; fails, with the process's output, if it ends first."""
    while not condition():
        assert process.poll() is None, f"the process ended (code {process.returncode}) before {what}: {log.read_text()}"
        time.sleep(0.05)


def checkpointed_at(run: Path, steps: int) -> bool:
    state = train.read_state(run) if (run / "state.json").is_file() else None
    return state is not None and state["timesteps"] >= steps


def assert_valid(run: Path) -> None:
    """Every file of the run folder parses, and the checkpoint and kept policy load with SB3."""
    record = json.loads((run / "run.json").read_text())
    state = json.loads((run / "state.json").read_text())
    for path in (run / "policy.json", run / "last" / "policy.json", run / state["checkpoint"] / "policy.json"):
        assert json.loads(path.read_text())["format"] == "cranegym-mlp-v1"
    selection, curve = read_csv(run / "selection.csv"), read_csv(run / "learning_curve.csv")
    for row in selection + curve:
        assert all(float(value) == float(value) or value == "nan" for key, value in row.items() if key != "kept"), row
    # The published records are the committed state's (a kill may come before their publication: at most one step behind).
    assert [int(r["timesteps"]) for r in selection] == [r["timesteps"] for r in state["selection"]][: len(selection)]
    assert len(selection) >= len(state["selection"]) - 1
    envs = VecMonitor(CraneVecEnv(1, **record["preset"]["controller"]))
    for folder in (run, run / "last", run / state["checkpoint"], run / state["checkpoint"] / "kept"):
        model = PPO.load(folder / "model.zip", device="cpu")
        assert model.observation_space == envs.observation_space
        normalization = VecNormalize.load(str(folder / "vecnormalize.pkl"), envs)
        assert normalization.num_envs == 1 and normalization.norm_obs
    assert PPO.load(run / state["checkpoint"] / "model.zip", device="cpu").num_timesteps == state["timesteps"]


def without_seconds(rows: list[dict]) -> str:
    return json.dumps([{k: v for k, v in row.items() if k != "seconds"} for row in rows])


def assert_same_run(run: Path, reference: dict) -> None:
    """The run in ``run`` has the records, kept policy and last iterate of the uninterrupted ``reference``."""
    state = train.read_state(run)
    assert state is not None
    assert without_seconds(state["selection"]) == without_seconds(reference["selection"])
    assert without_seconds(state["curve"]) == without_seconds(reference["curve"])
    for name in ("policy.json", "last/policy.json"):
        assert (run / name).read_bytes() == (reference["out"] / name).read_bytes(), name


def snapshot(folder: Path) -> dict[str, tuple[int, bytes]]:
    return {str(p.relative_to(folder)): (p.stat().st_mtime_ns, p.read_bytes()) for p in folder.rglob("*") if p.is_file()}


def score(row: dict[str, str]) -> tuple[float, float]:
    return train.selection_score([{"success_rate": float(row["nominal_success_rate"]), "settle_time": float(row["nominal_settle_time"])}])


def test_a_killed_run_resumes_to_the_planned_schedule_and_a_finished_one_is_left_alone(tmp_path, capsys):
    preset, run = write_preset(tmp_path, tiny(TOTAL)), tmp_path / "run"
    command = [sys.executable, "-m", "agents.train", "--preset", str(preset), "--out", str(run), "--no-progress"]
    log = tmp_path / "train.log"
    with log.open("w") as output:
        process = subprocess.Popen(command, cwd=ROOT, stdout=output, stderr=subprocess.STDOUT)
    try:
        wait_for(lambda: checkpointed_at(run, 2048), process, log, "its checkpoint at 2048 steps")
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait()
    killed = train.read_state(run)
    assert killed is not None and not killed["complete"] and killed["timesteps"] < TOTAL, "the run ended before it was killed"
    assert_valid(run)
    assert [r["timesteps"] for r in killed["selection"]] == SCHEDULE[: len(killed["selection"])]

    # A new run into the killed one's folder is refused: it would throw the run away.
    with pytest.raises(SystemExit):
        train.main(["--preset", str(preset), "--out", str(run)])
    assert f"--out {run} holds an unfinished run" in capsys.readouterr().err

    train.main(["--resume", str(run), "--no-progress"])
    assert f"Trained {TOTAL} steps" in capsys.readouterr().out
    state = train.read_state(run)
    assert state is not None and state["complete"] and state["resumed_at"] == [killed["timesteps"]]
    # The record continues where the checkpoint left it: every planned selection once, no gap, no repeat.
    rows = read_csv(run / "selection.csv")
    assert [int(r["timesteps"]) for r in rows] == SCHEDULE
    assert json.dumps(state["selection"][: len(killed["selection"])]) == json.dumps(killed["selection"])
    seconds = [float(r["seconds"]) for r in rows]
    assert seconds == sorted(seconds)
    curve = [int(r["timesteps"]) for r in read_csv(run / "learning_curve.csv")]
    assert curve == sorted(set(curve)) and curve[-1] > killed["timesteps"]
    # The kept policy is the best so far at every row, across the resume, and it is the folder's.
    for i, row in enumerate(rows):
        assert (row["kept"] == "True") == all(score(row) > score(earlier) for earlier in rows[:i]), i
    kept = [r for r in rows if r["kept"] == "True"][-1]
    metrics, *_ = evaluation.run_controller("nominal", run, 8, train.SELECTION_SEED, traced=0)
    assert float(np.mean(metrics[:, evaluation.METRIC_NAMES.index("success_rate")])) == float(kept["nominal_success_rate"])
    results = evaluation.evaluate([str(run)], ["nominal"], episodes=4)
    assert results.get("nominal", "run").metrics.shape[0] == 4
    assert PPO.load(run / "model.zip", device="cpu").num_timesteps == int(kept["timesteps"])
    assert_valid(run)
    # Nothing was lost: the killed and resumed run is, bit for bit, the run that was not killed.
    assert_same_run(run, train.train(train.load_preset(str(preset)), tmp_path / "reference", progress=False))

    before = snapshot(run)
    train.main(["--resume", str(run)])  # returns: exit code 0
    assert capsys.readouterr().out == f"{run}: the run is complete ({TOTAL} steps); nothing to resume\n"
    assert snapshot(run) == before


def assert_resume_refuses(main, capsys, folder, missing, arguments, drop):
    """``main --resume folder`` exits with status 2 saying ``missing``; with ``arguments`` of its own, saying ``drop``."""
    with pytest.raises(SystemExit) as exit_:
        main(["--resume", str(folder)])
    assert exit_.value.code == 2
    assert f"--resume: {folder} is not {missing}" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--resume", str(folder), *arguments])
    assert drop in capsys.readouterr().err


def test_resume_refuses_a_folder_that_is_not_a_run_and_arguments_of_its_own(tmp_path, capsys):
    missing, drop = "a training run folder: it has no run.json", "from its run.json; drop --preset, --seed"
    assert_resume_refuses(train.main, capsys, tmp_path, missing, ["--preset", "ppo", "--seed", "3"], drop)
    with pytest.raises(ValueError, match=rf"{tmp_path} is not a training run folder"):
        train.resume(tmp_path)


class Crash(Exception):
    pass


def test_an_off_policy_run_resumes_with_its_replay_buffer(tmp_path):
    text = tiny(1024).replace('algorithm = "ppo"', 'algorithm = "sac"').replace("num_envs = 8", "num_envs = 4")
    hyperparameters = "[hyperparameters]\nlearning_rate = 3.0e-4\nbuffer_size = 2048\nlearning_starts = 64\nbatch_size = 32\ngamma = 0.99\n"
    text = text[: text.index("[hyperparameters]")] + hyperparameters + text[text.index("[selection]") :]
    text = text.replace("every = 1024", "every = 256").replace("reward = true", "reward = false")
    preset = train.load_preset(str(write_preset(tmp_path, text)))

    def crash(summary):
        if summary["timesteps"] >= 512:
            raise Crash

    with pytest.raises(Crash):
        train.train(preset, tmp_path / "run", progress=False, on_checkpoint=crash)
    killed = train.read_state(tmp_path / "run")
    assert killed is not None and killed["timesteps"] == 512
    folder = tmp_path / "run" / killed["checkpoint"]
    buffer = SAC.load(folder / "model.zip", device="cpu")
    buffer.load_replay_buffer(folder / "replay_buffer.pkl")
    assert buffer.replay_buffer is not None and buffer.replay_buffer.pos == 512 // 4

    result = train.resume(tmp_path / "run", progress=False)
    assert result["complete"] and [r["timesteps"] for r in result["selection"]] == [0, 256, 512, 768, 1024]
    state = train.read_state(tmp_path / "run")
    assert state is not None
    final = SAC.load(tmp_path / "run" / state["checkpoint"] / "model.zip", device="cpu")
    final.load_replay_buffer(tmp_path / "run" / state["checkpoint"] / "replay_buffer.pkl")
    assert final.replay_buffer is not None and final.replay_buffer.pos == 1024 // 4
    # The resumed run kept the transitions of the killed one, and added its own: those of the run that was not killed.
    np.testing.assert_array_equal(final.replay_buffer.observations[:128], buffer.replay_buffer.observations[:128])
    reference = train.train(preset, tmp_path / "reference", progress=False)
    assert_same_run(tmp_path / "run", reference)


# Two stages: short trolley moves from the start, the slew held, then at
# 5000 steps (between the checkpoints at 4096 and 5120) long ones.
CURRICULUM = """
[[curriculum]]
timestep = 0
change = { "task.start.trolley" = 11.0, "task.target.trolley" = { uniform = [10.5, 11.5] }, "task.target.slew_offset" = 0.0 }
[[curriculum]]
timestep = 5000
change = { "task.start.trolley" = 8.0, "task.target.trolley" = 14.0 }
"""


def test_a_presets_curriculum_changes_the_training_and_resumes_with_its_later_stages(tmp_path):
    preset = train.load_preset(str(write_preset(tmp_path, tiny(TOTAL) + CURRICULUM)))
    assert [c.schedule for c in train.curriculum(preset, 4096)] == [[(5000, preset["curriculum"][1]["change"])]]
    assert train.curriculum(preset, 5000) == []

    def crash(summary):
        if summary["timesteps"] >= 4096:
            raise Crash

    with pytest.raises(Crash):
        train.train(preset, tmp_path / "run", progress=False, on_checkpoint=crash)
    result = train.resume(tmp_path / "run", progress=False)
    assert result["complete"] and result["timesteps"] >= TOTAL
    # The resumed run applied the later stage at its step, as the run that was not killed did.
    reference = train.train(preset, tmp_path / "reference", progress=False)
    assert_same_run(tmp_path / "run", reference)
    # And the stages made a difference: without them the training is another one.
    plain = train.train(train.load_preset(str(write_preset(tmp_path, tiny(TOTAL)))), tmp_path / "plain", progress=False)
    assert without_seconds(plain["curve"]) != without_seconds(reference["curve"])
    only_first = tiny(TOTAL) + CURRICULUM[: CURRICULUM.index("[[curriculum]]\ntimestep = 5000")]
    first = train.train(train.load_preset(str(write_preset(tmp_path, only_first))), tmp_path / "first", progress=False)
    assert without_seconds(first["curve"]) != without_seconds(reference["curve"])


@pytest.mark.parametrize("stage", ["timestep = 0", "timestep = 0\nchange = {}\nat = 1"])
def test_a_malformed_curriculum_stage_is_refused_by_name(tmp_path, stage):
    path = write_preset(tmp_path, tiny(TOTAL) + f"[[curriculum]]\n{stage}\n")
    with pytest.raises(ValueError, match=r"curriculum\[0\] = .*expected a table of 'timestep' and 'change'"):
        train.load_preset(str(path))


def recorded_checkpoint(experiment: Path) -> int:
    """The index of the trial's newest checkpoint that Tune's experiment state has registered (-1: none yet).

    Registered, not only named: the state names a checkpoint in the trial's
    last result as soon as the result arrives, and registers it when the
    save task that follows is processed, a moment later (longer on a loaded
    machine); a restore starts from the registered one.
    """
    if not any(experiment.glob("experiment_state-*.json")):
        return -1
    try:
        trials = tune.ExperimentAnalysis(str(experiment)).trials
    except ValueError:  # the state file half written (Tune rewrites it in place)
        return -1
    checkpoint = trials[0].checkpoint if trials else None
    return -1 if checkpoint is None else int(re.findall(r"checkpoint_(\d{6})", checkpoint.path)[-1])


# The sweep's driver, with its trial held after its second checkpoint until
# the kill: the kill comes at a known point of the run, whatever the
# machine's speed (a trial free to go on could finish before Tune records
# the checkpoint the test waits for). The trial function is defined here,
# in the driver's __main__, so Ray ships it to the trial's worker by value.
HELD_SWEEP = """
import sys
import time

from ray import tune

from agents import tune as sweeps

trial = sweeps.run_trial


# Named as agents.tune's: Tune restores a sweep only with a trial function of the name it started with.
def run_trial(params, preset, timesteps):
    report, reports = tune.report, []

    def report_then_hold(*args, **kwargs):
        report(*args, **kwargs)
        reports.append(None)
        while len(reports) >= 2:
            time.sleep(1.0)

    tune.report = report_then_hold
    trial(params, preset, timesteps)


sweeps.run_trial = run_trial
sweeps.main(sys.argv[1:])
"""


def test_a_killed_sweep_resumes_its_trial_from_its_last_checkpoint(tmp_path, capsys):
    text = tiny(8 * 1024) + "[tune]\nhyperparameters.learning_rate = { choice = [3.0e-4] }\n"
    preset, out = write_preset(tmp_path, text), tmp_path / "sweep"
    driver = tmp_path / "held_sweep.py"
    driver.write_text(HELD_SWEEP)
    command = [sys.executable, str(driver), "--preset", str(preset), "--samples", "1", "--out", str(out)]
    log = tmp_path / "tune.log"
    # Tune saves its experiment state every second instead of every 10 s or
    # more: the trial's checkpoints get recorded in it. The driver imports
    # agents/ from the repository, as `python -m agents.tune` run there does.
    environment = {**os.environ, "TUNE_GLOBAL_CHECKPOINT_S": "1", "PYTHONPATH": str(ROOT)}
    with log.open("w") as output:
        # Its own session: the kill takes the driver and the Ray processes it started, as a lost machine would.
        process = subprocess.Popen(command, cwd=ROOT, stdout=output, stderr=subprocess.STDOUT, env=environment, start_new_session=True)
    try:
        wait_for(lambda: recorded_checkpoint(out / "tiny") >= 1, process, log, "Tune recorded the trial's second checkpoint")
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    killed = sorted(out.glob("tiny/tiny_*/checkpoint_*/tiny_*"))[-1]
    assert not train.is_complete(killed)

    # The resume in this process, on a Ray it starts and stops (the CLI joins an initialized one).
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        sweeps.main(["--resume", str(out / "tiny")])
    finally:
        ray.shutdown()
    printed = capsys.readouterr().out
    # The trial's last checkpoint is its finished run folder.
    folder = sorted(out.glob("tiny/tiny_*/checkpoint_*/tiny_*"))[-1]
    state = train.read_state(folder)
    assert state is not None and state["complete"]
    # The restarted trial continued its run from a checkpoint, to the planned schedule.
    assert len(state["resumed_at"]) == 1 and state["resumed_at"][0] in SCHEDULE[1:]
    assert [r["timesteps"] for r in state["selection"]] == SCHEDULE[:9]
    assert f"Evaluate it: cranegym evaluate --controllers {folder}" in printed


def test_resume_of_a_folder_that_is_not_a_sweep_names_it(tmp_path, capsys):
    missing = "a sweep's folder: it has no sweep.json"
    drop = "continues the sweep with its own settings; drop --samples, --max-failures"
    assert_resume_refuses(sweeps.main, capsys, tmp_path, missing, ["--samples", "2", "--max-failures", "0"], drop)


def test_resume_of_a_sweep_whose_tune_state_was_cut_short_fails_before_any_trial(tmp_path, capsys):
    preset = train.load_preset(str(write_preset(tmp_path, tiny(2048))))
    experiment = tmp_path / "sweep" / "tiny"
    sweeps.write_sweep(str(experiment), {"preset": preset, "timesteps": None, "cpus_per_trial": 1})
    (experiment / "tuner.pkl").write_bytes(b"")  # what Tuner.can_restore looks for
    with pytest.raises(SystemExit):
        sweeps.main(["--resume", str(experiment)])
    assert f"{experiment}: Tune's experiment state (experiment_state-*.json) is missing" in capsys.readouterr().err
    (experiment / "experiment_state-2026-01-01_00-00-00.json").write_text('{"trial_data": [["{\\n')
    with pytest.raises(SystemExit):
        sweeps.main(["--resume", str(experiment)])
    assert "experiment_state-2026-01-01_00-00-00.json: Tune's experiment state is cut short" in capsys.readouterr().err
    assert not ray.is_initialized()
