"""The figures of one run directory (slameval.rundir): what the scores measure, drawn.

- trajectory.png: the SLAM trajectory as ATE scores it (SE(3)-aligned onto the ground truth by
  metrics.aligned_trajectory, the alignment the metric itself uses), coloured by its APE, over the ground
  truth, with odometry (aligned the same way) and each accepted loop closure labelled with its frame ids;
  without ground truth, SLAM and odometry from the first pose.
- ape-distance.png: SLAM's and odometry's APE against the distance travelled along the ground truth, the
  closures' query frames marked.
- kitti-segments.png: KITTI's errors per segment length (metrics.segment_errors_by_length), the lengths the
  drive has a segment of; not drawn on a drive shorter than the shortest length (left_out_figures).
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from scanio.errors import InputError
from slameval.figures.plots import (
    anchored,
    ape_distance_figure,
    save_figure,
    segment_errors_figure,
    trajectory_figure,
)
from slameval.scoring.metrics import (
    KITTI_SEGMENT_LENGTHS_M,
    aligned_trajectory,
    distance_travelled,
    segment_errors_by_length,
)
from slameval.single_run import rundir
from slameval.single_run.trajectory_files import read_tum_trajectory

Closure = tuple[int, int, bool]  # (query frame, reference frame, wrong) of an accepted closure


def left_out_figures(gt: np.ndarray | None) -> dict[str, str]:
    """The figures a scored run does not draw, each with why (metrics.json's figures_left_out):
    kitti-segments.png when the ground truth `gt` (n,4,4) is shorter than KITTI's shortest segment, which
    leaves its axes empty."""
    if gt is None:
        return {}
    drive, shortest = float(distance_travelled(gt)[-1]), min(KITTI_SEGMENT_LENGTHS_M)
    if drive > shortest:
        return {}
    reason = f"the {drive:.1f} m drive is shorter than KITTI's shortest segment ({shortest:g} m)"
    return {rundir.SEGMENTS_PLOT_FILE: reason}


def figure_files(gt: np.ndarray | None) -> tuple[str, ...]:
    """The figures a run directory holds: with ground truth `gt` all three but those left_out_figures
    names, else one."""
    if gt is None:
        return (rundir.PLOT_FILE,)
    left_out = left_out_figures(gt)
    names = (rundir.PLOT_FILE, rundir.APE_PLOT_FILE, rundir.SEGMENTS_PLOT_FILE)
    return tuple(name for name in names if name not in left_out)


def run_figures(
    title: str, slam: np.ndarray, odometry: np.ndarray, gt: np.ndarray | None, closures: Sequence[Closure]
) -> dict[str, Figure]:
    """The run's figures by file name (figure_files: rundir.PLOT_FILE, APE_PLOT_FILE, SEGMENTS_PLOT_FILE but
    those left out; only the first without ground truth). slam, odometry, gt: (n,4,4) LiDAR poses, metres."""
    if gt is None:
        figure = trajectory_figure(
            f"{title}\nnot scored (no ground truth)", anchored(slam), None, None, closures, anchored(odometry)
        )
        return {rundir.PLOT_FILE: figure}
    scored, odometry_scored = aligned_trajectory(gt, slam), aligned_trajectory(gt, odometry)
    ate = f"ATE {scored.ate_m:.3f} m (odometry {odometry_scored.ate_m:.3f} m)"
    trajectory = trajectory_figure(
        f"{title}\nSLAM {ate}, SE(3)-aligned as scored",
        scored.poses,
        scored.ape_m,
        gt,
        closures,
        odometry_scored.poses,
    )
    distance = distance_travelled(gt)
    ape = ape_distance_figure(
        f"{title}: APE along the drive\n{ate}",
        {
            f"SLAM (ATE {scored.ate_m:.3f} m)": (distance, scored.ape_m),
            f"odometry (ATE {odometry_scored.ate_m:.3f} m)": (distance, odometry_scored.ape_m),
        },
        closures_at_m=[float(distance[query]) for query, _, _ in closures],
    )
    figures = {rundir.PLOT_FILE: trajectory, rundir.APE_PLOT_FILE: ape}
    if rundir.SEGMENTS_PLOT_FILE in figure_files(gt):
        lengths = ", ".join(f"{length:g}" for length in KITTI_SEGMENT_LENGTHS_M)
        figures[rundir.SEGMENTS_PLOT_FILE] = segment_errors_figure(
            f"{title}: KITTI segment errors\n"
            f"(lengths {lengths} m; those over the {distance[-1]:.0f} m drive left out)",
            {"SLAM": segment_errors_by_length(gt, slam), "odometry": segment_errors_by_length(gt, odometry)},
        )
    return figures


def write_run_figures(folder: Path, figures: dict[str, Figure]) -> None:
    """Write each figure (file name -> Figure) into `folder`, each atomically."""
    for name, figure in figures.items():
        save_figure(figure, Path(folder) / name)


def read_closures(path: Path) -> list[Closure]:
    """The accepted closures of a loop_closures.csv (query frame, reference frame, wrong); InputError naming
    the file when it is unreadable or lacks a column."""
    try:
        with open(path, newline="") as file:
            rows = list(csv.DictReader(file))
        return [
            (int(row["query_frame"]), int(row["reference_frame"]), row["wrong"] == "True")
            for row in rows
            if row["accepted"] == "True"
        ]
    except OSError as err:
        raise InputError(f"{path}: cannot read closures ({err.strerror})") from None
    except (KeyError, ValueError) as err:
        raise InputError(f"{path}: not a loop_closures.csv of this version ({err!r})") from None


def run_dir_figures(path: Path) -> dict[str, Figure]:
    """run_figures of the finished run directory `path`, from its pose files, closures and metrics.json."""
    path = Path(path)
    metrics = rundir.read_json(path / rundir.METRICS_FILE)
    slam, odometry, gt = (rundir.trajectory_path(path, name, "tum") for name in ("poses", "odometry", "gt"))
    return run_figures(
        f"sequence {metrics['sequence']}, {metrics['run']}",
        read_tum_trajectory(slam)[0],
        read_tum_trajectory(odometry)[0],
        read_tum_trajectory(gt)[0] if gt.is_file() else None,
        read_closures(path / rundir.CLOSURES_FILE),
    )


def write_missing_figures(path: Path) -> list[str]:
    """Draw the figures the finished run directory `path` lacks (a run written before they existed); returns
    the names written."""
    gt = rundir.trajectory_path(path, "gt", "tum")
    expected = figure_files(read_tum_trajectory(gt)[0] if gt.is_file() else None)
    if all((Path(path) / name).is_file() for name in expected):
        return []
    figures = run_dir_figures(path)
    missing = {name: figure for name, figure in figures.items() if not (Path(path) / name).is_file()}
    write_run_figures(path, missing)
    return list(missing)
