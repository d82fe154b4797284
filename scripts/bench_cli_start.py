"""How fast the light commands answer: `slameval --help`, `slameval config dump` and `slameval info`, each
in a fresh interpreter (the import time included), as a table of wall times (goal: under 1.5 s each).

    .venv/bin/python scripts/bench_cli_start.py [--data KITTI_ROOT] [--seq 00] [--repeats 5]

`info` reads the sequence --seq of the KITTI root --data; without --data it is left out. The times are wall
times of whole processes, so other jobs on the machine show in them: the table gives the fastest of the
repeats too, and a first row with the floor every command of this stack pays (an interpreter importing
NumPy, pydantic and typer, nothing of slameval). With PYTHONDONTWRITEBYTECODE set, every start compiles
slameval's sources again (an installed package has its bytecode): unset it to time what users get.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

GOAL_S = 1.5
FLOOR = ["-c", "import numpy, pydantic, typer, rich"]


def wall_times(args: list[str], repeats: int) -> list[float]:
    """Wall seconds of `python ARGS` in a fresh process, `repeats` times; SystemExit when it fails."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        done = subprocess.run([sys.executable, *args], capture_output=True, text=True)
        times.append(time.perf_counter() - start)
        if done.returncode != 0:
            sys.exit(f"python {' '.join(args)} failed (exit {done.returncode}): {done.stderr.strip()}")
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, help="a KITTI root for `info`")
    parser.add_argument("--seq", default="00", help="the sequence `info` reads")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    commands = {"floor: import numpy, pydantic, typer": FLOOR}
    commands["slameval --help"] = ["-m", "slameval", "--help"]
    commands["slameval config dump"] = ["-m", "slameval", "config", "dump"]
    if args.data is not None:
        commands["slameval info"] = ["-m", "slameval", "info", "--data", str(args.data), "--seq", args.seq]
    table = Table(title=f"start-up, {args.repeats} fresh processes each (goal < {GOAL_S} s)")
    for column in ("command", "median (s)", "fastest (s)", "goal met"):
        table.add_column(column, justify="left" if column == "command" else "right")
    for label, command in commands.items():
        times = wall_times(command, args.repeats)
        median = statistics.median(times)
        met = "" if command is FLOOR else str(median < GOAL_S)
        table.add_row(label, f"{median:.2f}", f"{min(times):.2f}", met)
    Console().print(table)


if __name__ == "__main__":
    main()
