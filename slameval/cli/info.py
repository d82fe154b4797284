"""`slameval info`: what a sequence holds (scans, points, poses, path length, labels, static counterpart)."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from scanio.kitti import SequenceSummary, summarize
from scanio.progress import ProgressBars
from slameval.cli.app import app
from slameval.cli.options import (
    DataArgument,
    DataOption,
    DatasetOption,
    PosesOption,
    SeqOption,
    TopicOption,
    data_path,
)
from slameval.data.sources import open_sequence


def _yes_no(flag: bool) -> str:
    return "yes" if flag else "no"


def summary_table(summary: SequenceSummary) -> Table:
    """The summary as a two-column rich table."""
    table = Table(show_header=False)
    table.add_column("field")
    table.add_column("value", justify="right")
    table.add_row("scans", str(summary.scans))
    if summary.scans_read == 1:
        table.add_row("points (first scan)", f"{summary.points_min:,}")
    else:
        table.add_row(
            f"points min / mean / max ({summary.scans_read} scans)",
            f"{summary.points_min:,} / {summary.points_mean:,.0f} / {summary.points_max:,}",
        )
    table.add_row("poses", _yes_no(summary.has_poses))
    table.add_row("path length (m)", "-" if summary.path_length_m is None else f"{summary.path_length_m:.2f}")
    table.add_row("duration (s)", "-" if summary.duration_s is None else f"{summary.duration_s:.2f}")
    table.add_row("labels", _yes_no(summary.has_labels))
    table.add_row("static counterpart", _yes_no(summary.has_static))
    table.add_row("metadata", summary.generator or "-")
    return table


@app.command()
def info(
    data: DataArgument = None,
    data_option: DataOption = None,
    seq: SeqOption = "05",
    dataset: DatasetOption = None,
    poses: PosesOption = None,
    topic: TopicOption = None,
    check: Annotated[
        bool,
        typer.Option(
            "--check",
            help="Read every scan (and label file), validating each, and report min/mean/max points per "
            "scan. Default: read only the first scan.",
        ),
    ] = False,
) -> None:
    """Print what a sequence holds: scans, points per scan, poses, path length (m), duration (s), labels,
    static counterpart and generator metadata.

    Without --data, a missing built-in SimTown id is generated first into the default data root; a folder
    named by --data is only read. Checks the layout (calib.txt; frame numbering; poses, times and label
    counts; rigid pose rotations; increasing times; scan sizes) and every scan read (with --check the static
    counterparts in velodyne_static/ too); bad input exits with code 2.
    """
    data = data_path(data, data_option)
    with ProgressBars() as progress:
        sequence = open_sequence(seq, data, progress, dataset=dataset, poses=poses, topic=topic)
    summary = summarize(sequence, read_all_scans=check)
    console = Console()
    console.print(summary.path, soft_wrap=True, highlight=False)
    console.print(summary_table(summary))
