"""Which SLAM do moving objects hurt? Each odometry backend on SimTown's dynamic scans against their static
counterparts, over traffic seeds: the calibration table.

    .venv/bin/python scripts/backend_calibration.py --data runs/calibration-data --out runs/calibration \\
        --seq 05 05-platoon 05-overtaking --traffic-seeds 0 1 2 3 --frames 300 \\
        --backends kiss-icp genz-icp mad-icp ct-icp loam form --jobs 2

Generates the sequences (instantaneous scans, `slameval simulate --no-motion-distortion`: every point from
the scan's pose, so that no backend's deskewing or pose-time convention enters the comparison) into --data
once, then runs (or reuses: an interrupted run resumes) Pure-Dynamic on each sequence x traffic seed x
backend and on each drive's static counterparts (`--static-scans`, the same for every seed: one run per
drive and backend), with loop closure (or --no-loop-closure: odometry alone), through the executors. Per
backend, scenario and trajectory (the backend's odometry, and the pose graph with loop closure): ATE and
drift on the scans (mean ± sd over the seeds) and on the static counterparts, and their ratios scans /
static: geometric mean over the seeds with a 95 % percentile-bootstrap interval over them
(slameval.grids.paired_stats, the scenario table's method). Writes OUT/calibration.md and OUT/calibration.csv
(atomically) and prints the table.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from scanio.atomic_files import atomic_file
from scanio.progress import ProgressBars
from simtown.catalogue import builtin_config, traffic_variant
from slameval.data.sources import write_simtown
from slameval.grids.executors import CellFailure, ExecutorConfig, run_cells
from slameval.grids.paired_stats import RESAMPLES, RNG_SEED, min_bootstrap_pairs, paired_comparison, spread
from slameval.single_run import rundir
from slameval.single_run.config import RunConfig, absolute_paths
from slameval.single_run.evaluate import evaluate
from slameval.single_run.results import RunOutcome

# Seconds per scan relative to KISS-ICP's, about (scripts/bench_backends.py): the longest runs start first.
RELATIVE_COST = {"kiss-icp": 1.0, "genz-icp": 1.5, "mad-icp": 2.0, "ct-icp": 5.0, "form": 9.0, "loam": 15.0}

COLUMNS = (
    "backend",
    "scenario",
    "trajectory",
    "n",
    "frames",
    "ate_static_m",
    "ate_scans_m",
    "ate_scans_sd_m",
    "ate_ratio",
    "ate_ratio_ci_low",
    "ate_ratio_ci_high",
    "drift_static_m",
    "drift_scans_m",
    "drift_scans_sd_m",
    "drift_ratio",
    "drift_ratio_ci_low",
    "drift_ratio_ci_high",
    "fps_scans",
    "failed",
)


def _run_config(args: argparse.Namespace, seq: str, backend: str, static: bool) -> RunConfig:
    return absolute_paths(
        RunConfig.model_validate(
            {
                "seq": seq,
                "data": args.data,
                "out": args.out,
                "frames": args.frames,
                "static_scans": static,
                "chamfer_frames": 0,
                "map": {"enabled": False},
                "slam": {"loops": {"enabled": args.loop_closure}, "odometry": {"backend": backend}},
            }
        )
    )


def _ratio(scans: list[float], static: float) -> tuple[float, float, float] | tuple[None, None, None]:
    if not scans:
        return None, None, None
    if len(scans) == 1:
        return scans[0] / static, None, None  # type: ignore[return-value]
    paired = paired_comparison(scans, [static] * len(scans))
    low, high = paired.ratio_ci if paired.ratio_ci is not None else (None, None)
    return paired.ratio, low, high  # type: ignore[return-value]


def _fmt(value: float | None, digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _interval(ratio: float | None, low: float | None, high: float | None) -> str:
    if ratio is None:
        return "-"
    return f"{ratio:.2f}" if low is None else f"{ratio:.2f} [{low:.2f}, {high:.2f}]"


def _row(
    backend: str,
    seq: str,
    trajectory: str,
    scans: list[RunOutcome | CellFailure],
    static: RunOutcome | CellFailure,
) -> dict[str, object]:
    """One table row: `trajectory` is "odometry" (the backend's own) or "slam" (with loop closure)."""
    ok = [o for o in scans if isinstance(o, RunOutcome) and getattr(o.metrics, trajectory) is not None]
    failed = [o.error for o in [*scans, static] if isinstance(o, CellFailure)]
    row: dict[str, object] = dict.fromkeys(COLUMNS)
    row.update(
        backend=backend, scenario=seq, trajectory=trajectory, n=len(ok), failed=" | ".join(failed) or None
    )
    if not isinstance(static, RunOutcome) or not ok or len(ok) != len(scans):
        return row
    ate = [getattr(o.metrics, trajectory).ate_m for o in ok]
    drift = [getattr(o.metrics, trajectory).drift_m for o in ok]
    static_metrics = getattr(static.metrics, trajectory)
    ate_spread, drift_spread = spread(ate), spread(drift)
    row.update(
        frames=ok[0].metrics.frames,
        ate_static_m=static_metrics.ate_m,
        ate_scans_m=ate_spread.mean,
        ate_scans_sd_m=ate_spread.sd,
        drift_static_m=static_metrics.drift_m,
        drift_scans_m=drift_spread.mean,
        drift_scans_sd_m=drift_spread.sd,
        fps_scans=float(np.mean([o.metrics.frames_per_second for o in ok])),
    )
    row["ate_ratio"], row["ate_ratio_ci_low"], row["ate_ratio_ci_high"] = _ratio(ate, static_metrics.ate_m)
    row["drift_ratio"], row["drift_ratio_ci_low"], row["drift_ratio_ci_high"] = _ratio(
        drift, static_metrics.drift_m
    )
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, required=True, help="data root the sequences are generated into")
    parser.add_argument("--out", type=Path, required=True, help="folder of the runs and the table")
    parser.add_argument("--seq", nargs="+", default=["05", "05-platoon", "05-overtaking"])
    parser.add_argument("--traffic-seeds", nargs="+", type=int, default=[0, 1, 2, 3])
    parser.add_argument("--frames", type=int, default=300, help="the first N frames of each drive")
    parser.add_argument(
        "--backends", nargs="+", default=["kiss-icp", "genz-icp", "mad-icp", "ct-icp", "loam", "form"]
    )
    parser.add_argument(
        "--no-loop-closure",
        dest="loop_closure",
        action="store_false",
        help="odometry alone (default: with loop closure, which reports both trajectories)",
    )
    parser.add_argument("--jobs", type=int, default=2, help="local worker processes")
    args = parser.parse_args()

    with ProgressBars() as progress:
        for seq in args.seq:
            for seed in args.traffic_seeds:
                config = builtin_config(
                    traffic_variant(seq, seed), frames=args.frames, motion_distortion=False
                )
                write_simtown(config, args.data, progress=progress)
        # the static counterparts are the same for every seed: the seed-0 sequence's
        plan = [
            (backend, seq, seed, traffic_variant(seq, seed), False)
            for backend in args.backends
            for seq in args.seq
            for seed in args.traffic_seeds
        ]
        plan += [(backend, seq, None, seq, True) for backend in args.backends for seq in args.seq]
        cells = [(_run_config(args, sid, backend, static),) for backend, _, _, sid, static in plan]
        costs = [RELATIVE_COST.get(backend, 4.0) for backend, *_ in plan]
        executor = ExecutorConfig(kind="local", jobs=args.jobs)
        outcomes: list[RunOutcome | CellFailure] = run_cells(
            evaluate, cells, executor, progress=progress, costs=costs
        )

    results: dict[tuple[str, str, bool], list[RunOutcome | CellFailure]] = {}
    for (backend, seq, _, _, static), outcome in zip(plan, outcomes, strict=True):
        results.setdefault((backend, seq, static), []).append(outcome)
    trajectories = ("odometry", "slam") if args.loop_closure else ("odometry",)
    rows = [
        _row(backend, seq, trajectory, results[(backend, seq, False)], results[(backend, seq, True)][0])
        for backend in args.backends
        for seq in args.seq
        for trajectory in trajectories
    ]

    what = "with loop closure" if args.loop_closure else "odometry alone"
    seeds = " ".join(map(str, args.traffic_seeds))
    lines = [
        f"Pure-Dynamic, {what}, first {args.frames} frames, traffic seeds {seeds} (instantaneous SimTown "
        "scans); ratio = scans / static counterparts, geometric mean over the seeds, 95 % percentile "
        f"bootstrap over them ({RESAMPLES} resamples, RNG seed {RNG_SEED}; no interval below "
        f"{min_bootstrap_pairs()} seeds).",
        "",
        "trajectory: odometry = the backend's own; slam = with loop closure (MapClosures + GTSAM).",
        "",
        "| backend | scenario | trajectory | N | ATE static (m) | ATE scans (m) | ATE ratio [95% CI] | "
        "drift static (m) | drift scans (m) | drift ratio [95% CI] | frames/s |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in rows:
        if row["ate_ratio"] is None:
            lines.append(
                f"| {row['backend']} | {row['scenario']} | {row['trajectory']} | {row['n']} | "
                f"failed: {row['failed']} |"
            )
            continue
        lines.append(
            f"| {row['backend']} | {row['scenario']} | {row['trajectory']} | {row['n']} | "
            f"{_fmt(row['ate_static_m'])} | "
            f"{_fmt(row['ate_scans_m'])} ± {_fmt(row['ate_scans_sd_m'])} | "
            f"{_interval(row['ate_ratio'], row['ate_ratio_ci_low'], row['ate_ratio_ci_high'])} | "
            f"{_fmt(row['drift_static_m'])} | "
            f"{_fmt(row['drift_scans_m'])} ± {_fmt(row['drift_scans_sd_m'])} | "
            f"{_interval(row['drift_ratio'], row['drift_ratio_ci_low'], row['drift_ratio_ci_high'])} | "
            f"{_fmt(row['fps_scans'], 1)} |"
        )
    table = "\n".join(lines) + "\n"
    args.out.mkdir(parents=True, exist_ok=True)
    with atomic_file(args.out / "calibration.md") as tmp:
        tmp.write_text(table)
    with atomic_file(args.out / "calibration.csv") as tmp:
        rundir.write_csv(tmp, rows, COLUMNS)
    print(table, end="")
    return 1 if any(row["failed"] for row in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
