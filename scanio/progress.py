"""Progress reports: library functions take a `Progress` callback and never draw; the command lines pass
`ProgressBars`, which draws one rich bar per task on the terminal."""

from __future__ import annotations

from types import TracebackType
from typing import Protocol

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    ProgressColumn,
    Task,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.progress import Progress as RichProgress
from rich.text import Text


class Progress(Protocol):
    """A progress callback: `task` (e.g. "SimTown 05", "05 pure-dynamic", "ae") has `done` of `total` units
    (scans, frames, optimiser steps; total None while unknown); `status` is a short note (running losses)."""

    def __call__(self, task: str, done: int, total: int | None, status: str = "") -> None: ...


class _RateColumn(ProgressColumn):
    """The task's speed in units per second."""

    def render(self, task: Task) -> Text:
        speed = task.finished_speed or task.speed
        return Text("--/s" if speed is None else f"{speed:.1f}/s", style="progress.data.speed")


class ProgressBars:
    """A `Progress` that draws a rich bar per task (added on its first report) on `console` (default
    stderr) within its `with` block: task, bar, done/total, rate, elapsed time, time left (from the recent
    rate), status. Nothing is drawn until the first report, so a block that reports nothing leaves the
    terminal as it was."""

    def __init__(self, console: Console | None = None) -> None:
        columns = (
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            _RateColumn(),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            TextColumn("{task.fields[status]}"),
        )
        self._bars = RichProgress(*columns, console=console or Console(stderr=True))
        self._tasks: dict[str, TaskID] = {}

    def __enter__(self) -> ProgressBars:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._tasks:
            self._bars.stop()

    def __call__(self, task: str, done: int, total: int | None, status: str = "") -> None:
        if not self._tasks:
            self._bars.start()
        if task not in self._tasks:
            # the first report is the start: a resumed task's rate counts from where it resumed
            self._tasks[task] = self._bars.add_task(task, total=total, completed=done, status=status)
        else:
            self._bars.update(self._tasks[task], completed=done, total=total, status=status)
