"""CLI options shared by several commands, defined once."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

DataOption = Annotated[
    Path | None,
    typer.Option(
        "--data",
        help="KITTI odometry root (holds sequences/NN/ and poses/NN.txt). "
        "Default: $SLAMEVAL_DATA, else the per-user cache, where built-in SimTown sequences are generated.",
        show_default=False,
    ),
]

SeqOption = Annotated[
    str,
    typer.Option(
        "--seq",
        help="Sequence id: a KITTI odometry sequence under --data (two digits, e.g. 05), "
        "or the id of a built-in SimTown sequence.",
    ),
]
