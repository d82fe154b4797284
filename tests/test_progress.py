"""scanio.progress: the bars the command lines draw from the library's progress reports."""

from __future__ import annotations

import io

from rich.console import Console

from scanio.progress import ProgressBars
from slameval.single_run.config import RunConfig
from slameval.single_run.evaluate import evaluate


def _console() -> tuple[Console, io.StringIO]:
    out = io.StringIO()
    return Console(file=out, width=120, force_terminal=False), out


def test_bars_show_each_task_with_its_count_and_status() -> None:
    console, out = _console()
    with ProgressBars(console) as progress:
        for done in range(4):
            progress("SimTown 05", done, 3)
        progress("ae", 7, 10, "rec 0.25")
    text = out.getvalue()
    assert "SimTown 05" in text and "3/3" in text
    assert "ae" in text and "7/10" in text and "rec 0.25" in text


def test_bars_that_hear_nothing_draw_nothing() -> None:
    console, out = _console()
    with ProgressBars(console):
        pass
    assert out.getvalue() == ""


def test_a_runs_bar_is_labelled_sequence_and_preprocessor_and_keeps_its_width_in_80_columns(
    simtown_root, tmp_path
) -> None:
    tasks: set[str] = set()
    fields = {"seq": "05", "data": simtown_root, "out": tmp_path, "frames": 3}
    fields |= {"preprocess": {"name": "detect-delete"}, "slam": {"loops": {"enabled": False}}}
    config = RunConfig.model_validate(fields)
    evaluate(config, lambda task, done, total, status="": tasks.add(task))
    assert tasks == {"05 detect-delete"}  # not the run's name, detect-delete-gt-movable-odometry-first3
    bars = ProgressBars(Console(file=io.StringIO()))
    bars("05 detect-delete", 3, 3)  # a full bar: its width in "━"
    out = io.StringIO()
    Console(file=out, width=80, color_system=None).print(bars._bars.get_renderable())
    [line] = out.getvalue().splitlines()
    assert line.startswith("05 detect-delete ") and line.count("━") >= 30 and "3/3" in line
