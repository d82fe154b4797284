"""The comparison's figures: per trial sequence its runs' trajectories over the ground truth and their APE
along the drive, per sequence the ATE spread over the seeds (drawn with slameval.figures.plots)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from slameval.grids.cells import REFERENCE_LABEL, CompareCell
from slameval.grids.compare_table import interval_text
from slameval.grids.grid import SequenceTrials
from slameval.grids.rows import CompareRow
from slameval.scoring.metrics import aligned_trajectory, distance_travelled
from slameval.single_run import rundir
from slameval.single_run.trajectory_files import read_tum_trajectory


def figure_name(stem: str, backend: str) -> str:
    """A comparison figure's file name: STEM.png, STEM-BACKEND.png for a backend other than kiss-icp."""
    return f"{stem}.png" if backend == "kiss-icp" else f"{stem}-{backend}.png"


def _trajectory(path: Path) -> np.ndarray | None:
    return read_tum_trajectory(path)[0] if path.is_file() else None


def trajectory_figures(out: Path, rows: Sequence[CompareRow]) -> list[Path]:
    """For each trial sequence among `rows`: OUT/RUNSEQ/compare.png, its runs' SLAM trajectories over the
    ground truth, each SE(3)-aligned onto it as ATE scores it (from the first pose without ground truth), and
    with ground truth OUT/RUNSEQ/compare-ape.png, each run's APE along the distance travelled (the names
    carry the backend unless it is kiss-icp: figure_name; `rows` are of one backend). Runs are named by
    their labels ('DSLR-Seg (GT-Seg)')."""
    # matplotlib is imported where figures are drawn
    from slameval.figures.plots import anchored, ape_distance_figure, compare_figure, save_figure

    figures = []
    for sid in dict.fromkeys(row.sequence for row in rows):
        runs = {row.label: rundir.run_dir_path(out, sid, row.run) for row in rows if row.sequence == sid}
        trajectories = {
            label: read_tum_trajectory(rundir.trajectory_path(run, "poses", "tum"))[0]
            for label, run in runs.items()
        }
        gt = _trajectory(rundir.trajectory_path(next(iter(runs.values())), "gt", "tum"))
        if gt is None:
            drawn = {label: anchored(poses) for label, poses in trajectories.items()}
            title = f"sequence {sid}: SLAM per preprocessor, from the first pose (no ground truth)"
        else:
            scored = {label: aligned_trajectory(gt, poses) for label, poses in trajectories.items()}
            drawn = {label: s.poses for label, s in scored.items()}
            title = f"sequence {sid}: SLAM per preprocessor, SE(3)-aligned as ATE scores it"
        backend = next(row.backend for row in rows if row.sequence == sid)
        title = f"{title} ({backend})"
        figure = rundir.run_dir_path(out, sid, figure_name("compare", backend))
        save_figure(compare_figure(title, drawn, gt), figure)
        figures.append(figure)
        if gt is not None:
            distance = distance_travelled(gt)
            curves = {f"{label} (ATE {s.ate_m:.3f} m)": (distance, s.ape_m) for label, s in scored.items()}
            figure = rundir.run_dir_path(out, sid, figure_name("compare-ape", backend))
            title = f"sequence {sid}: SLAM APE along the drive ({backend})"
            save_figure(ape_distance_figure(title, curves), figure)
            figures.append(figure)
    return figures


def _spread_note(cell: CompareCell) -> str:
    paired = cell.versus_reference
    if paired is None:
        return cell.verdict
    return f"×{interval_text(paired.ratio, paired.ratio_ci, '.2f')}\n{cell.verdict}"


def ate_spread_figure(out: Path, trials: SequenceTrials) -> Path | None:
    """OUT/SEQ/compare-ate.png: each preprocessor's ATE over the seeds, its ratio to the reference and its
    verdict; None (nothing drawn) without ground truth or with a failed run."""
    from slameval.figures.plots import save_figure, spread_figure

    if any(row.ate_m is None for row in trials.rows):
        return None
    cells = trials.cells
    figure = rundir.run_dir_path(out, cells[0].sequence, figure_name("compare-ate", cells[0].backend))
    n = cells[0].n
    drawn = "box: quartiles; dots: seeds" if n > 1 else "dot: the run"
    fig = spread_figure(
        f"sequence {cells[0].sequence} ({cells[0].backend}): SLAM ATE per preprocessor over {n} traffic "
        f"seed{'s' * (n > 1)} ({drawn}; below: ATE ratio to {REFERENCE_LABEL} [95% CI], verdict)",
        {c.label: [r.ate_m for r in trials.rows if r.run == c.run] for c in cells},
        {c.label: _spread_note(c) for c in cells},
        ylabel="ATE after SE(3) alignment (m)",
    )
    save_figure(fig, figure)
    return figure
