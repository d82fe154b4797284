"""Trajectory figures (top view, x-y in metres, equal axes), drawn with matplotlib's object API.

No pyplot and no evo.tools.plot: figures are rendered by Agg whatever backend the session has set, and
written atomically (temp file + rename).
Trajectories are drawn as the caller gives them: the run and comparison figures pass estimates SE(3)-aligned
onto the ground truth as ATE scores them (slameval.metrics.aligned_trajectory), so what is drawn is what is
scored.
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
from slameval.scoring.metrics import SegmentErrors

COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink")
# Loop closures on a trajectory: wrong (ground-truth error above the tolerances) -> colour, line style, name.
CLOSURE_STYLES = {False: ("black", "-", "loop closure"), True: ("magenta", "--", "wrong closure")}
# Sweep figures: blue is the curve, red the threshold crossing; measured values get the others.
MARK_COLORS = ("tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:orange")


def anchored(poses: np.ndarray) -> np.ndarray:
    """Poses (n,4,4) re-expressed in the frame of the first one (the first becomes the identity)."""
    return np.linalg.inv(poses[0]) @ poses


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
    estimate: np.ndarray,
    ape_m: np.ndarray | None,
    gt: np.ndarray | None,
    closures: Sequence[tuple[int, int, bool]] = (),
    odometry: np.ndarray | None = None,
) -> Figure:
    """trajectory.png: the SLAM trajectory as it is scored, over the ground truth, with its loop closures.

    estimate, gt, odometry: (n,4,4) poses in one world frame (the estimates SE(3)-aligned onto the ground
    truth, metrics.aligned_trajectory), drawn as given. ape_m: (n,) the estimate's APE per frame, metres: the
    line is coloured by it (viridis, perceptually uniform, with a colour bar); None (no ground truth): one
    colour. closures: (query_frame, reference_frame, wrong) of the accepted closures, each a line between
    its two poses labelled with both frame ids, black, or magenta and dashed when wrong (ground-truth error
    above the tolerances). odometry: thin, dashed, red (no viridis colour) and above SLAM's line, so that it
    shows where the two coincide.
    """
    fig = Figure(figsize=(8, 7))
    ax = fig.add_subplot()
    if gt is not None:
        xy = gt[:, :2, 3]
        ax.plot(xy[:, 0], xy[:, 1], color="0.6", lw=4.0, alpha=0.6, label="ground truth", gid="gt")
    if odometry is not None:
        xy = odometry[:, :2, 3]
        style = {"color": "tab:red", "lw": 1.0, "ls": "--", "zorder": 3}
        ax.plot(xy[:, 0], xy[:, 1], label="odometry", gid="odometry", **style)
    xy = estimate[:, :2, 3]
    segments = np.stack([xy[:-1], xy[1:]], axis=1)
    if ape_m is None:
        line = LineCollection(segments, colors="tab:blue", linewidths=1.8, label="SLAM", gid="estimate")
        ax.add_collection(line)
    else:
        # A segment takes the mean APE of its two ends.
        line = LineCollection(segments, cmap="viridis", linewidths=1.8, label="SLAM", gid="estimate")
        line.set_array(0.5 * (ape_m[:-1] + ape_m[1:]))
        ax.add_collection(line)
        fig.colorbar(line, ax=ax, shrink=0.8, label="SLAM APE (m, translation, after SE(3) alignment)")
    for i, (query, reference, wrong) in enumerate(closures):
        ends = xy[[query, reference]]
        color, ls, _ = CLOSURE_STYLES[wrong]
        # Hollow rings: the two poses of a closure are close (a revisit), the line between them short.
        style = {"color": color, "ls": ls, "marker": "o", "ms": 8, "mfc": "none", "mew": 1.5, "lw": 1.2}
        ax.plot(ends[:, 0], ends[:, 1], gid=f"closure {query}-{reference}", **style)
        # Closures of one return lie close together: their labels alternate sides.
        ax.annotate(
            f"{query}\u2194{reference}",
            ends.mean(axis=0),
            xytext=(6, 10 - 20 * (i % 2)),
            textcoords="offset points",
            fontsize="x-small",
            color=style["color"],
            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.7},
            gid=f"closure label {query}-{reference}",
        )
    for wrong, (color, ls, name) in CLOSURE_STYLES.items():
        count = sum(w == wrong for *_, w in closures)
        if count:
            label = f"{name} ({count}), frame ids"
            ax.plot([], [], color=color, ls=ls, marker="o", ms=8, mfc="none", mew=1.5, label=label)
    ax.autoscale_view()
    _finish(ax, title)
    return fig


def compare_figure(title: str, trajectories: Mapping[str, np.ndarray], gt: np.ndarray | None) -> Figure:
    """One sequence's SLAM trajectories (name -> (n,4,4) poses, each SE(3)-aligned onto the ground truth, or
    anchored at its first pose without one) of all preprocessors over the ground truth."""
    fig = Figure(figsize=(7, 7))
    ax = fig.add_subplot()
    if gt is not None:
        ax.plot(gt[:, 0, 3], gt[:, 1, 3], color="0.6", lw=4.0, alpha=0.6, label="ground truth")
    for i, (name, poses) in enumerate(trajectories.items()):
        ax.plot(poses[:, 0, 3], poses[:, 1, 3], color=COLORS[i % len(COLORS)], lw=1.2, label=name)
    _finish(ax, title)
    return fig


def ape_distance_figure(
    title: str, curves: Mapping[str, tuple[np.ndarray, np.ndarray]], closures_at_m: Sequence[float] = ()
) -> Figure:
    """APE along the drive: one curve per name -> (distance travelled along the ground truth (n,), metres;
    APE per frame (n,), metres), e.g. SLAM and odometry of one run, or every preprocessor of a sequence.
    `closures_at_m`: distances of the accepted closures' query frames, drawn as dotted vertical lines."""
    fig = Figure(figsize=(9, 4.5))
    ax = fig.add_subplot()
    for i, (name, (distance, ape)) in enumerate(curves.items()):
        # The first curve on top: the run's SLAM over its odometry, the reference over the others.
        style = {"color": COLORS[i % len(COLORS)], "lw": 1.2, "zorder": 3 - 0.01 * i}
        ax.plot(distance, ape, label=name, gid=f"ape {name}", **style)
    for i, at in enumerate(closures_at_m):
        label = "loop closure (query frame)" if i == 0 else None
        ax.axvline(at, color="black", ls=":", lw=0.8, label=label, gid=f"closure at {at}")
    ax.set_xlabel("distance travelled along the ground truth (m)")
    ax.set_ylabel("APE, translation (m)")
    ax.set_ylim(bottom=0.0)
    ax.set_title(title, fontsize="medium")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", fontsize="small")
    fig.tight_layout()
    return fig


def segment_errors_figure(title: str, errors: Mapping[str, Sequence[SegmentErrors]]) -> Figure:
    """KITTI's per-segment errors against the segment length, as the devkit plots them: translation (percent)
    and rotation (deg/100 m), one line per name -> its lengths' errors (metrics.segment_errors_by_length)."""
    fig = Figure(figsize=(10, 4.5))
    t_ax, r_ax = fig.subplots(1, 2)
    for i, (name, rows) in enumerate(errors.items()):
        lengths = [row.length_m for row in rows]
        style = {"color": COLORS[i % len(COLORS)], "marker": "o", "lw": 1.2, "label": name}
        style["zorder"] = 3 - 0.01 * i  # the first on top
        t_ax.plot(lengths, [row.t_err_pct for row in rows], gid=f"t_err {name}", **style)
        r_ax.plot(lengths, [row.r_err_deg_per_100m for row in rows], gid=f"r_err {name}", **style)
    for ax, ylabel in ((t_ax, "translation error (%)"), (r_ax, "rotation error (deg / 100 m)")):
        ax.set_xlabel("segment length (m)")
        ax.set_ylabel(ylabel)
        ax.set_ylim(bottom=0.0)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    fig.suptitle(title, fontsize="medium")
    fig.tight_layout()
    return fig


def spread_figure(
    title: str,
    groups: Mapping[str, Sequence[float]],
    notes: Mapping[str, str],
    ylabel: str,
) -> Figure:
    """One box per group of two or more values (name -> its trials' values, e.g. a preprocessor's ATE in m
    over traffic seeds): quartiles, median, whiskers to the farthest value within 1.5 IQR, and every trial as
    a dot (a group of one: the dot alone). `notes` (name -> text) go under the group's name on the x axis; a
    dashed line marks the first group's mean (the reference, ratio 1); the y axis starts at 0."""
    names = list(groups)
    fig = Figure(figsize=(max(6.0, 2.3 * len(names)), 5.5))
    ax = fig.add_subplot()
    data = [np.asarray(groups[name], dtype=np.float64) for name in names]
    boxed = [i for i, values in enumerate(data) if len(values) > 1]
    if boxed:
        ax.boxplot([data[i] for i in boxed], positions=boxed, widths=0.5, showfliers=False)
    for i, values in enumerate(data):
        offsets = np.linspace(-0.12, 0.12, len(values)) if len(values) > 1 else np.zeros(1)
        ax.plot(i + offsets, values, "o", color=COLORS[i % len(COLORS)], alpha=0.8, ms=5)
    mean = float(data[0].mean())
    ax.axhline(mean, color="gray", ls="--", lw=1.0, label=f"{names[0]} mean (ratio 1)", gid="reference")
    ax.set_xticks(range(len(names)), [f"{name}\n{notes.get(name, '')}" for name in names], fontsize="small")
    ax.set_xlim(-0.5, len(names) - 0.5)
    ax.set_ylim(0.0, 1.15 * max(float(values.max()) for values in data))  # headroom over the highest dot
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
