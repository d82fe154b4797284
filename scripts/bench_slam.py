"""Benchmark the SLAM backend on one sequence: KISS-ICP alone, then the full SLAM (loops + pose graph).

Prints one table row per run: frames/s (wall), CPU ms per frame (all threads), ATE (m, SE(3)-aligned RMSE
via slameval.scoring.metrics), closures accepted and wrong among them (GT relative pose off by more than
ReturnsConfig's tolerances, 1 m / 3 deg), and the loop / graph time (s); then every closure with its
candidate source and GT error, and the peak RSS.

    .venv/bin/python scripts/bench_slam.py --data ROOT --seq 05 [--frames N] [--config '{"loops": {...}}']
"""

from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path

import numpy as np

from scanio.kitti import KittiSequence
from slameval.scoring.metrics import relative_pose_error, trajectory_metrics
from slameval.slam import SlamConfig, run_slam
from slameval.slam.returns import ReturnsConfig, closure_is_wrong


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", type=Path, required=True, help="KITTI-layout root")
    parser.add_argument("--seq", default="05", help="sequence id (default 05)")
    parser.add_argument("--frames", type=int, default=None, help="first N frames only (default: all)")
    parser.add_argument("--config", default="{}", help="SlamConfig overrides as JSON (default: none)")
    args = parser.parse_args()

    sequence = KittiSequence(args.data, args.seq)
    n = len(sequence) if args.frames is None else min(args.frames, len(sequence))
    gt = None if sequence.poses is None else np.linalg.inv(sequence.poses[0]) @ sequence.poses[:n]
    base = SlamConfig.model_validate(json.loads(args.config))
    odometry_only = base.model_copy(deep=True)
    odometry_only.loops.enabled = False
    tolerances = ReturnsConfig()

    print(f"sequence {args.seq}, {n} frames, config {base.model_dump_json()}")
    header = (
        f"{'run':<14}{'frames/s':>9}{'CPU ms/f':>9}{'ATE m':>9}{'accepted':>9}{'wrong':>6}{'loops s':>9}"
        f"{'graph s':>9}"
    )
    print(header)
    for name, config in (("kiss-icp", odometry_only), ("slam", base)):
        cpu = time.process_time()
        result = run_slam((sequence[i] for i in range(n)), config)
        cpu_ms = (time.process_time() - cpu) * 1000 / n
        ate = float("nan") if gt is None else trajectory_metrics(gt, result.poses).ate_m
        accepted = result.accepted_closures
        wrong = 0
        if gt is not None:
            wrong = sum(
                closure_is_wrong(
                    *relative_pose_error(gt, c.query_frame, c.reference_frame, c.relative_pose), tolerances
                )
                for c in accepted
            )
        t = result.timings
        print(
            f"{name:<14}{t['frames_per_second']:>9.1f}{cpu_ms:>9.1f}{ate:>9.3f}{len(accepted):>9d}{wrong:>6d}"
            f"{t['loops']:>9.2f}{t['graph']:>9.2f}"
        )
        if name == "slam" and gt is not None:
            for c in result.closures:
                t_err, r_err = relative_pose_error(gt, c.query_frame, c.reference_frame, c.relative_pose)
                print(
                    f"    closure {c.reference_frame:>5d} <- {c.query_frame:>5d}  {c.source:<12}  "
                    f"inliers {'-' if c.inliers is None else c.inliers:>4}  "
                    f"fitness {c.fitness:.2f}  overlap {c.overlap:.2f}  scan {c.scan_fitness:.2f}  "
                    f"accepted {c.accepted!s:<5}  "
                    f"GT error {t_err:.2f} m {r_err:.2f} deg"
                )
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak RSS {peak_mb:.0f} MB")


if __name__ == "__main__":
    main()
