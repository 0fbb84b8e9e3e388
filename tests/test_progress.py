"""The progress display of long work (cranegym.progress): a bar on a terminal, plain lines elsewhere."""

import io
import re

import pytest

from agents import train
from cranegym import evaluation
from cranegym.progress import Progress

# steps done of the total, elapsed, time left, rate, then what the work is at.
LINE = re.compile(
    r"^(?P<desc>[^:]+): +(?P<percent>\d+)% (?P<done>\S+)/(?P<total>\S+) (?P<unit>\w+) \[\S+ elapsed, ETA \S+, [^,\]]+(?P<rest>.*)\]$"
)


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def lines(text: str) -> list[re.Match[str]]:
    found = [LINE.match(line) for line in text.splitlines()]
    assert all(found), text
    return [m for m in found if m is not None]


def test_off_a_terminal_it_writes_a_line_at_the_first_update_every_interval_and_at_the_end():
    stream = io.StringIO()
    with Progress(4_000_000, "train polar_residual", interval=0, stream=stream) as shown:
        shown.update(1_200_000, 0.875)
        shown.update(2_000_000, note="nominal/zv")
    found = lines(stream.getvalue())
    assert [(m["percent"], m["done"], m["total"], m["unit"]) for m in found] == [
        ("30", "1.20M", "4.00M", "steps"),
        ("50", "2.00M", "4.00M", "steps"),
    ]
    # The success rate stays shown once known; the note comes before it.
    assert found[0]["rest"] == ", success 87.5%" and found[1]["rest"] == ", nominal/zv, success 87.5%"


def test_a_count_past_the_total_reads_as_done():
    stream = io.StringIO()
    with Progress(4_000_000, "train polar_residual", interval=0, stream=stream) as shown:
        shown.update(4_014_080, 0.97)
    assert [(m["percent"], m["done"], m["total"]) for m in lines(stream.getvalue())] == [("100", "4.01M", "4.01M")]


def test_within_the_interval_only_the_first_and_last_updates_are_written():
    stream = io.StringIO()
    with Progress(100, "evaluate", unit="episodes", stream=stream) as shown:
        for done in range(10, 101, 10):
            shown.update(done, 1.0)
    found = lines(stream.getvalue())
    assert [(m["done"], m["total"], m["unit"]) for m in found] == [("10", "100", "episodes"), ("100", "100", "episodes")]


def test_work_that_fails_before_its_first_step_writes_nothing():
    stream = io.StringIO()
    with pytest.raises(RuntimeError), Progress(100, "evaluate", stream=stream):
        raise RuntimeError("no policy file")
    assert stream.getvalue() == ""


def test_on_a_terminal_it_is_a_live_bar():
    stream = Terminal()
    with Progress(100, "evaluate", unit="episodes", stream=stream) as shown:
        shown.update(50, 0.5, "nominal/zv")
    text = stream.getvalue()
    assert "\r" in text and "|" in text and "50/100" in text and "nominal/zv, success 50.0%" in text


def test_a_resumed_run_counts_its_rate_from_where_it_resumed():
    stream = io.StringIO()
    with Progress(1000, "train", initial=600, interval=0, stream=stream) as shown:
        shown.update(800)
    assert [m["percent"] for m in lines(stream.getvalue())] == ["80"]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"display": "live"}, r"display: expected one of \['auto', 'bar', 'lines'\], got 'live'"),
        ({"interval": -1.0}, r"interval: expected a number of seconds >= 0, got -1.0"),
    ],
)
def test_bad_settings_are_refused_by_name(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Progress(10, "x", stream=io.StringIO(), **kwargs)


def test_training_shows_its_steps_and_the_training_episodes_success_rate(tmp_path, capsys):
    preset = train.load_preset("ppo")
    preset.update(num_envs=4, total_timesteps=2 * 512)
    preset["hyperparameters"].update(n_steps=128, batch_size=256, n_epochs=1)
    preset["selection"] = {"every": 10_000, "suites": ["nominal"], "episodes": 2}
    # 5 s episodes, so that some end (and so count in the success rate) within the run.
    preset["env_overrides"] = {"task": {"time_limit": 5.0}}
    train.train(preset, tmp_path, progress="lines")
    found = lines(capsys.readouterr().err)
    assert found[0]["desc"] == "train ppo" and found[0]["total"] == "1024" and int(found[0]["done"]) < 1024
    assert (found[-1]["percent"], found[-1]["done"]) == ("100", "1024") and found[-1]["rest"] == ", success 0.0%"


def test_evaluation_shows_the_episodes_run_and_the_last_controllers_success_rate(capsys):
    evaluation.evaluate(["unshaped", "zv"], ["nominal"], episodes=8, progress="lines")
    found = lines(capsys.readouterr().err)
    assert [(m["done"], m["total"], m["unit"]) for m in found] == [("8", "16", "episodes"), ("16", "16", "episodes")]
    assert found[-1]["rest"] == ", nominal/zv, success 100.0%"
    evaluation.evaluate(["zv"], ["nominal"], episodes=2)
    assert capsys.readouterr().err == ""  # the library call is quiet by default
