"""scanio.progress: the bars the command lines draw from the library's progress reports."""

from __future__ import annotations

import io

from rich.console import Console

from scanio.progress import ProgressBars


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
