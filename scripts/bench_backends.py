"""The odometry backends' speed on the same scans, and what slameval's wrapper adds to each.

    .venv/bin/python scripts/bench_backends.py --seq 05 [--data ROOT] [--frames 100]
        [--backends kiss-icp genz-icp mad-icp ct-icp loam form]

The scans (the first --frames of the sequence, which must exist in the data root) are read beforehand; each
backend then registers them in order (its default parameters, deskewing as the sequence needs). Per backend:
frames/s through slameval's interface (wall), frames/s of the pipeline's own add_lidar (timed in its
process: evalio's pipelines only), and their ratio, wrapper / own time: the conversion to evalio's organised
scan and the transport to the pipeline's process (goal <= 1.2x). KISS-ICP runs in this process without a
conversion: its row has no ratio. bench.py prints the same rows with --backend-frames.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from slameval.data.sources import open_sequence
from slameval.single_run.config import RunConfig
from slameval.slam import SlamConfig
from slameval.slam.evalio_pipelines import EvalioOdometry
from slameval.slam.registry import make_odometry, scan_stamps, sensor_layout

BACKENDS = ("kiss-icp", "genz-icp", "mad-icp", "ct-icp", "loam", "form")


def backend_rows(
    seq: str, data: Path | None, n: int, backends: tuple[str, ...] = BACKENDS
) -> dict[str, dict]:
    """backend -> {frames, per_s (through slameval), own_per_s (the pipeline's add_lidar alone, evalio
    only), wrapper_ratio (wrapper / own time)} on the first n scans of `seq`."""
    sequence = open_sequence(seq, data)
    n = min(n, len(sequence))
    scans = [sequence[i] for i in range(n)]
    rows = {}
    for backend in backends:
        config = SlamConfig().odometry.model_copy(update={"backend": backend})
        config.data.deskew = sequence.motion_distorted
        layout = sensor_layout(sequence, config, RunConfig().rate_hz)
        stamps = scan_stamps(sequence, n, layout)
        odometry = make_odometry(config, layout)
        try:
            start = time.perf_counter()
            for scan, stamp in zip(scans, stamps, strict=True):
                odometry.register(scan, float(stamp))
            list(odometry.finish())
            wall = time.perf_counter() - start
        finally:
            odometry.close()
        own = odometry.pipeline_seconds if isinstance(odometry, EvalioOdometry) else None
        rows[backend] = {
            "frames": n,
            "per_s": n / wall,
            "own_per_s": None if own is None else n / own,
            "wrapper_ratio": None if own is None else wall / own,
        }
    return rows


def backend_table(rows: dict[str, dict], title: str) -> Table:
    """The rows as a rich table."""
    table = Table(title=title)
    for column in ("backend", "frames/s (slameval)", "frames/s (pipeline's own)", "wrapper / own"):
        table.add_column(column, justify="left" if column == "backend" else "right")
    for backend, row in rows.items():
        own = "-" if row["own_per_s"] is None else f"{row['own_per_s']:.2f}"
        ratio = "-" if row["wrapper_ratio"] is None else f"{row['wrapper_ratio']:.2f}x"
        table.add_row(backend, f"{row['per_s']:.2f}", own, ratio)
    return table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seq", default="05")
    parser.add_argument("--data", type=Path, default=None)
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--backends", nargs="+", default=list(BACKENDS))
    args = parser.parse_args()
    rows = backend_rows(args.seq, args.data, args.frames, tuple(args.backends))
    Console().print(
        backend_table(rows, f"odometry backends on sequence {args.seq}, first {args.frames} scans")
    )


if __name__ == "__main__":
    main()
