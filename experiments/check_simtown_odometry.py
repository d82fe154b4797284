"""How much do moving objects hurt KISS-ICP? Odometry alone on a SimTown sequence's static counterparts
(velodyne_static/: the same drive with every movable object removed) and on its scans, both scored against the
ground truth, side by side (acceptance of the world itself: at most 1% final error of path length on 05's
static scans; of a scenario: its scans' ATE against its static scans' ATE).

    .venv/bin/python experiments/check_simtown_odometry.py [--seq 05 05-platoon ...] [--frames N] [--data DIR]
        [--deskew auto|on|off ...]

Prints one row per sequence: frames, path length (m), MD% (moving points), and for the static scans and the
scans each: ATE (m, after SE(3) alignment), drift (m), final position error (% of path), KITTI t_err (%,
needs 100 m of path); and the ratios scans / static of ATE and drift. --deskew on off gives a row per
setting of KISS-ICP's deskewing (auto: on where the sequence's scans are motion-distorted, SimTown's sweep).
Without --data, missing built-in sequences (and variants such as 05-platoon or 05-dense-t2) are generated
first into the default data root; a --data folder is only read (`slameval simulate --data` writes into it).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from scanio.kitti import KittiSequence, path_length
from simtown.dynamism import sequence_dynamism
from slameval.data.sources import open_sequence
from slameval.scoring.metrics import TrajectoryMetrics, trajectory_metrics
from slameval.slam.odometry import KissIcpOdometry, OdometryConfig


def odometry_metrics(
    sequence: KittiSequence, scans: KittiSequence, n: int, deskew: bool
) -> tuple[TrajectoryMetrics, float]:
    """KISS-ICP over the first n `scans`, scored against the sequence's poses; and the final error (m)."""
    max_range = float((sequence.metadata or {}).get("sensor", {}).get("max_range_m", 100.0))
    odometry = KissIcpOdometry(OdometryConfig(data={"max_range": max_range, "deskew": deskew}))
    est = np.stack([odometry.register(scans[i])[0] for i in range(n)])
    gt = np.linalg.inv(sequence.poses[0]) @ sequence.poses[:n]
    return trajectory_metrics(gt, est), float(np.linalg.norm(est[-1, :3, 3] - gt[-1, :3, 3]))


def main() -> None:
    fmt = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=fmt)
    parser.add_argument("--seq", nargs="+", default=["05"], help="sequence ids (default 05)")
    parser.add_argument("--data", type=Path, default=None, help="data root (default: the SimTown cache)")
    parser.add_argument("--frames", type=int, default=None, help="only the first N frames")
    parser.add_argument(
        "--deskew",
        nargs="+",
        choices=("auto", "on", "off"),
        default=["auto"],
        help="deskewing (default auto)",
    )
    args = parser.parse_args()
    table = Table(title="KISS-ICP odometry: static counterparts vs scans")
    columns = ["seq", "deskew", "frames", "path (m)", "MD%"]
    for which in ("static", "scans"):
        columns += [f"ATE {which} (m)", f"drift {which} (m)", f"final {which} (%)", f"t_err {which} (%)"]
    for col in [*columns, "ATE ratio", "drift ratio"]:
        table.add_column(col, justify="right")
    for seq in args.seq:
        sequence = open_sequence(seq, args.data)
        static = sequence.static()
        if static is None:
            raise SystemExit(f"{sequence.path}: no static counterparts (velodyne_static/)")
        n = len(sequence) if args.frames is None else min(args.frames, len(sequence))
        length = path_length(sequence.poses[:n])
        dynamism = sequence_dynamism(sequence)
        for setting in args.deskew:
            deskew = sequence.motion_distorted if setting == "auto" else setting == "on"
            cells = [
                seq,
                "on" if deskew else "off",
                str(n),
                f"{length:.1f}",
                "-" if dynamism is None else f"{dynamism.moving_dynamic_pct:.1f}",
            ]
            results = [odometry_metrics(sequence, scans, n, deskew) for scans in (static, sequence)]
            for metrics, final in results:
                t_err = "-" if metrics.kitti_t_err_pct is None else f"{metrics.kitti_t_err_pct:.3f}"
                cells += [
                    f"{metrics.ate_m:.3f}",
                    f"{metrics.drift_m:.3f}",
                    f"{100 * final / length:.2f}",
                    t_err,
                ]
            (clean, _), (dirty, _) = results
            cells += [f"{dirty.ate_m / clean.ate_m:.2f}", f"{dirty.drift_m / clean.drift_m:.2f}"]
            table.add_row(*cells)
    Console(width=220).print(table)  # a wide report: never truncated, also in a pipe


if __name__ == "__main__":
    main()
