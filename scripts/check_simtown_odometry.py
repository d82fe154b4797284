"""Is the SimTown world non-degenerate? KISS-ICP odometry alone on the static (or dynamic) scans of built-in
sequences, scored against the ground truth (acceptance: at most 1% drift of path length on 05's static scans).

    .venv/bin/python scripts/check_simtown_odometry.py [--seq 05 ...] [--dynamic] [--frames N] [--data DIR]

Prints a table per sequence: frames, path length (m), final position error (m and percent of path length)
and the KITTI segment errors (t_err %, r_err deg/100 m; needs at least 100 m of path). Without --data,
missing built-in sequences (and variants such as 05-platoon or 05-dense-t2) are generated first into the
default data root; a --data folder is only read (`slameval simulate --data` writes into it).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from slameval.data.kitti import path_length
from slameval.data.sources import open_sequence
from slameval.metrics import kitti_segment_errors
from slameval.slam.odometry import Odometry, OdometryConfig


def odometry_drift(seq: str, data: Path | None, dynamic: bool, frames: int | None) -> dict[str, float | None]:
    """Run KISS-ICP over a sequence's static counterparts (or its scans) and score the trajectory."""
    sequence = open_sequence(seq, data)
    scans = sequence if dynamic else sequence.static()
    if scans is None:
        raise SystemExit(f"{sequence.path}: no static counterparts (velodyne_static/)")
    max_range = float((sequence.metadata or {}).get("sensor", {}).get("max_range_m", 100.0))
    odometry = Odometry(OdometryConfig(max_range=max_range))
    n = len(sequence) if frames is None else min(frames, len(sequence))
    est = np.stack([odometry.register(scans[i].points)[0] for i in range(n)])
    gt = np.linalg.inv(sequence.poses[0]) @ sequence.poses[:n]
    length = path_length(gt)
    final = float(np.linalg.norm(est[-1, :3, 3] - gt[-1, :3, 3]))
    t_err, r_err = kitti_segment_errors(gt, est)
    return {
        "frames": n,
        "length_m": length,
        "final_m": final,
        "final_pct": 100 * final / max(length, 1e-9),
        "t_err_pct": t_err,
        "r_err": r_err,
    }


def main() -> None:
    fmt = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=fmt)
    parser.add_argument("--seq", nargs="+", default=["05"], help="sequence ids (default 05)")
    parser.add_argument("--data", type=Path, default=None, help="data root (default: the SimTown cache)")
    parser.add_argument("--dynamic", action="store_true", help="the scans with movable objects instead")
    parser.add_argument("--frames", type=int, default=None, help="only the first N frames")
    args = parser.parse_args()
    which = "dynamic" if args.dynamic else "static"
    table = Table(title=f"KISS-ICP odometry on the {which} scans")
    for col in (
        "seq",
        "frames",
        "path (m)",
        "final error (m)",
        "final / path (%)",
        "t_err (%)",
        "r_err (deg/100 m)",
    ):
        table.add_column(col, justify="right")

    def fmt_opt(value: float | None, spec: str) -> str:
        return "-" if value is None else format(value, spec)

    for seq in args.seq:
        r = odometry_drift(seq, args.data, args.dynamic, args.frames)
        table.add_row(
            seq,
            str(r["frames"]),
            f"{r['length_m']:.1f}",
            f"{r['final_m']:.2f}",
            f"{r['final_pct']:.2f}",
            fmt_opt(r["t_err_pct"], ".2f"),
            fmt_opt(r["r_err"], ".3f"),
        )
    Console().print(table)


if __name__ == "__main__":
    main()
