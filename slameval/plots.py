"""Trajectory figures (top view, x-y in metres, equal axes), drawn with matplotlib's object API.

No pyplot and no evo.tools.plot: figures are rendered by Agg whatever backend the session has set, and
written atomically (temp file + rename).
Every trajectory is drawn in the frame of its own first pose (the estimates' world frame), so the ground
truth and the estimates start at the origin and show drift as it accumulates.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from scanio.atomic_files import atomic_file
from scanio.errors import InputError

COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink")
# Sweep figures: blue is the curve, red the threshold crossing; measured values get the others.
MARK_COLORS = ("tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:orange")


def anchored(poses: np.ndarray) -> np.ndarray:
    """Poses (n,4,4) re-expressed in the frame of the first one (the first becomes the identity)."""
    return np.linalg.inv(poses[0]) @ poses


def _draw(ax: Axes, poses: np.ndarray, **style: object) -> None:
    xyz = anchored(poses)[:, :3, 3]
    ax.plot(xyz[:, 0], xyz[:, 1], **style)


def _finish(ax: Axes, title: str) -> None:
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")


def save_figure(fig: Figure, path: Path) -> None:
    """Write `fig` as a PNG at `path` atomically (120 dpi); InputError naming the file when it cannot."""
    try:
        with atomic_file(path) as tmp:
            fig.savefig(tmp, dpi=120)
    except OSError as err:
        raise InputError(f"{path}: cannot write figure ({err.strerror})") from None


def trajectory_figure(
    title: str,
    slam: np.ndarray,
    odometry: np.ndarray,
    gt: np.ndarray | None,
    closures: Sequence[tuple[int, int, bool]] = (),
) -> Figure:
    """trajectory.png: ground truth, odometry, SLAM, and the accepted loop closures as edges on SLAM.

    slam, odometry, gt: (n,4,4) poses. closures: (query_frame, reference_frame, wrong) of accepted closures;
    wrong ones (ground-truth error above the threshold) are drawn red, the others green.
    """
    fig = Figure(figsize=(7, 7))
    ax = fig.add_subplot()
    if gt is not None:
        _draw(ax, gt, color="black", lw=2.0, label="ground truth")
    _draw(ax, odometry, color="tab:orange", lw=1.2, ls="--", label="odometry")
    _draw(ax, slam, color="tab:blue", lw=1.2, label="SLAM")
    xyz = anchored(slam)[:, :3, 3]
    for wrong, color, label in ((False, "tab:green", "loop closure"), (True, "tab:red", "wrong closure")):
        edges = [(xyz[q, :2], xyz[t, :2]) for q, t, w in closures if w == wrong]
        if edges:
            label = f"{label} ({len(edges)})"
            ax.add_collection(LineCollection(edges, colors=color, linewidths=1.0, label=label))
    _finish(ax, title)
    return fig


def compare_figure(title: str, trajectories: Mapping[str, np.ndarray], gt: np.ndarray | None) -> Figure:
    """One sequence's SLAM trajectories (name -> (n,4,4) poses) of all preprocessors over the ground truth."""
    fig = Figure(figsize=(7, 7))
    ax = fig.add_subplot()
    if gt is not None:
        _draw(ax, gt, color="black", lw=2.0, label="ground truth")
    for i, (name, poses) in enumerate(trajectories.items()):
        _draw(ax, poses, color=COLORS[i % len(COLORS)], lw=1.2, label=name)
    _finish(ax, title)
    return fig


def spread_figure(
    title: str,
    groups: Mapping[str, Sequence[float]],
    notes: Mapping[str, str],
    ylabel: str,
) -> Figure:
    """One box per group (name -> its trials' values, e.g. a preprocessor's ATE in m over traffic seeds):
    quartiles, median, whiskers to the farthest value within 1.5 IQR, and every trial as a dot. `notes`
    (name -> text) go under the group's name on the x axis; a dashed line marks the first group's mean
    (the reference)."""
    names = list(groups)
    fig = Figure(figsize=(max(6.0, 2.3 * len(names)), 5.5))
    ax = fig.add_subplot()
    data = [np.asarray(groups[name], dtype=np.float64) for name in names]
    ax.boxplot(data, positions=range(len(names)), widths=0.5, showfliers=False)
    for i, values in enumerate(data):
        offsets = np.linspace(-0.12, 0.12, len(values)) if len(values) > 1 else np.zeros(1)
        ax.plot(i + offsets, values, "o", color=COLORS[i % len(COLORS)], alpha=0.8, ms=5)
    ax.axhline(float(data[0].mean()), color="gray", ls="--", lw=1.0, label=f"{names[0]} mean")
    ax.set_xticks(range(len(names)), [f"{name}\n{notes.get(name, '')}" for name in names], fontsize="small")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize="medium", wrap=True)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    fig.tight_layout()
    return fig


def dynamism_figure(
    title: str,
    md_pct: Sequence[float],
    curves: Mapping[str, tuple[Sequence[float], Sequence[float]]],
    thresholds: Mapping[str, float],
    crossings: Mapping[str, float | None],
    densities: Mapping[str, float],
    k: float,
) -> Figure:
    """SLAM error against the share of moving points: one curve per preprocessor (name -> (mean ATE, sd),
    m, one value per density, at `md_pct`, percent), error bars +- sd; per preprocessor a dashed line in its
    colour at its threshold ATE (`thresholds`, m: k x its value with no moving traffic) and a cross where
    its curve first exceeds it (`crossings`: MD%, None: never). `densities` (name -> MD%) label the top
    axis."""
    fig = Figure(figsize=(9, 6.5))
    ax = fig.add_subplot()
    for i, (name, (ate, sd)) in enumerate(curves.items()):
        color = COLORS[i % len(COLORS)]
        ax.errorbar(md_pct, ate, yerr=sd, fmt="o-", color=color, lw=1.5, capsize=3, label=name)
        ax.axhline(thresholds[name], color=color, ls="--", lw=1.0, alpha=0.8)
        at = crossings.get(name)
        if at is not None:
            ax.plot([at], [thresholds[name]], "x", color=color, ms=11, mew=2.5)
    ax.plot([], [], "--", color="gray", lw=1.0, label=f"{k:g} x the ATE with no moving traffic (its colour)")
    ax.plot([], [], "x", color="gray", ms=9, mew=2, label=f"mean ATE first exceeds {k:g} x")
    top = ax.secondary_xaxis("top")
    top.set_xticks(list(densities.values()), list(densities), fontsize="x-small")
    top.set_xlabel("moving-traffic density (name, moving cars and pedestrians per 100 m of road)")
    ax.set_xlabel("moving points MD% (percent of a scan's points on moving objects, mean over the seeds)")
    ax.set_ylabel("ATE after SE(3) alignment (m)")
    fig.suptitle(title, fontsize="medium")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    fig.tight_layout()
    return fig


def sweep_figure(
    title: str,
    x: Sequence[float],
    ate: Sequence[float],
    xlabel: str,
    threshold_ate: float,
    crossing: float | None,
    crossing_label: str | None = None,
    marks: Mapping[str, float] | None = None,
    reverse_x: bool = False,
    ate_sd: Sequence[float] | None = None,
) -> Figure:
    """A corruption sweep: ATE (m) against the corruption measure `x` (one point per sweep level); with
    `ate_sd` (m, per level) the ATE is a mean over trials, drawn with +- sd error bars.

    Draws the horizontal threshold line (k x the clean ATE), the crossing of the curve with it as a red
    vertical line (the SRT in a noise sweep) or a note that the curve never crosses, and one dotted
    vertical line per entry of `marks` (name -> x, e.g. a preprocessor's measured Chamfer distance), labelled
    below or above the threshold. `reverse_x` puts large x on the left (fraction kept: 1.0 first).
    """
    fig = Figure(figsize=(8, 5))
    ax = fig.add_subplot()
    label = "SLAM ATE" if ate_sd is None else "SLAM ATE, mean ± sd over the traffic seeds"
    ax.errorbar(x, ate, yerr=ate_sd, fmt="o-", color="tab:blue", lw=1.5, capsize=3, label=label)
    ax.axhline(threshold_ate, color="gray", ls="--", lw=1.0, label=f"threshold ATE {threshold_ate:.3f} m")
    if crossing is not None:
        ax.axvline(crossing, color="tab:red", lw=1.5, label=crossing_label)
    else:
        note = "ATE never exceeds the threshold"
        ax.text(0.02, 0.03, note, transform=ax.transAxes, va="bottom", color="tab:red")
    for i, (name, value) in enumerate((marks or {}).items()):
        side = "" if crossing is None else (" (below SRT)" if value < crossing else " (above SRT)")
        color = MARK_COLORS[i % len(MARK_COLORS)]
        ax.axvline(value, color=color, ls=":", lw=1.5, label=f"{name}: {value:.3g}{side}")
    if reverse_x:
        ax.invert_xaxis()
    ax.set_xlabel(xlabel)
    ax.set_ylabel("ATE (m)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    fig.tight_layout()
    return fig
