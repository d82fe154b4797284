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
