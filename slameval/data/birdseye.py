"""Bird's-eye PNGs: one scan coloured by semantic class (or by what a segmentation marks), and the whole route
over a map built from the scans.

Both are top views (x right, y up), metres. The route map accumulates every k-th scan at its ground-truth
pose (the world frame of the sequence's poses), keeps the highest point per 0.4 m cell, so that buildings,
trees and poles show over the ground, and draws the route on top, its start and the places it revisits.
Both carry a legend of the classes they show (slameval.data.class_colours).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from scanio.scan import Scan, semantic_class
from slameval.data.class_colours import CLASS_COLOURS, class_colours


def _class_handles(classes: np.ndarray) -> list[Patch]:
    """One legend patch per class of `classes` (semantic class ids) that the colour table names."""
    return [
        Patch(color=np.array(CLASS_COLOURS[c][1]) / 255.0, label=CLASS_COLOURS[c][0])
        for c in sorted(set(int(c) for c in classes) & set(CLASS_COLOURS))
    ]


def _legend(ax: Axes, handles: list) -> None:
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)


def _save(fig: Figure, out: Path) -> None:
    """Save as PNG atomically (temp file + rename)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.partial")
    fig.savefig(tmp, format="png", dpi=150, bbox_inches="tight")
    tmp.replace(out)


def _within(points: np.ndarray, extent_m: float) -> np.ndarray:
    """(N,) bool: the points inside the +-extent_m square around the sensor."""
    return (np.abs(points[:, 0]) < extent_m) & (np.abs(points[:, 1]) < extent_m)


def _save_scan_view(fig: Figure, ax: Axes, extent_m: float, title: str, out: Path) -> None:
    """The sensor's position, the square +-extent_m metres, axis labels and title, then the PNG."""
    ax.plot([0], [0], marker="^", color="black", markersize=6)
    ax.set_xlim(-extent_m, extent_m)
    ax.set_ylim(-extent_m, extent_m)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, forward)")
    ax.set_ylabel("y (m, left)")
    ax.set_title(title)
    _save(fig, out)


def scan_birdseye(scan: Scan, out: Path, extent_m: float = 60.0, title: str = "") -> None:
    """Write a PNG top view of one scan (sensor frame, +-extent_m metres around the sensor), points coloured
    by class when the scan has labels, by intensity otherwise."""
    fig = Figure(figsize=(8, 7))
    ax = fig.add_subplot()
    pts = scan.points
    keep = _within(pts, extent_m)
    order = np.argsort(pts[keep, 2])  # higher points drawn last
    xy = pts[keep][order]
    if scan.labels is not None:
        colours = class_colours(scan.labels[keep][order])
        _legend(ax, _class_handles(np.unique(semantic_class(scan.labels[keep]))))
        ax.scatter(xy[:, 0], xy[:, 1], c=colours, s=0.3, linewidths=0)
    else:
        ax.scatter(xy[:, 0], xy[:, 1], c=scan.intensity[keep][order], cmap="viridis", s=0.3, linewidths=0)
    _save_scan_view(fig, ax, extent_m, title, out)


def route_birdseye(
    scans: list[Scan], poses: np.ndarray, route: np.ndarray, out: Path, cell_m: float = 0.4, title: str = ""
) -> None:
    """Write a PNG map: `scans` placed at `poses` (4, 4) each (sensor -> world), the highest point per
    `cell_m` cell coloured by class, and the `route` (T, 4, 4) world poses drawn as a line."""
    xyz, colours = [], []
    for scan, pose in zip(scans, poses, strict=True):
        pts = np.einsum("ij,kj->ik", scan.points, pose[:3, :3]) + pose[:3, 3]
        xyz.append(pts)
        colours.append(
            class_colours(scan.labels)
            if scan.labels is not None
            else np.tile(np.array([0.3, 0.3, 0.3]), (len(pts), 1))
        )
    pts = np.concatenate(xyz)
    col = np.concatenate(colours)
    cells = np.floor(pts[:, :2] / cell_m).astype(np.int64)
    order = np.lexsort((-pts[:, 2], cells[:, 1], cells[:, 0]))
    first = np.r_[True, np.any(np.diff(cells[order], axis=0) != 0, axis=1)]
    top = order[first]
    fig = Figure(figsize=(10, 10))
    ax = fig.add_subplot()
    ax.scatter(pts[top, 0], pts[top, 1], c=col[top], s=0.15, linewidths=0)
    (line,) = ax.plot(route[:, 0, 3], route[:, 1, 3], color="black", lw=1.0, label="route")
    (start,) = ax.plot(route[0, 0, 3], route[0, 1, 3], marker="o", color="black", markersize=6, label="start")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    labelled = [semantic_class(scan.labels) for scan in scans if scan.labels is not None]
    classes = np.unique(np.concatenate(labelled)) if labelled else np.array([], dtype=np.uint32)
    _legend(ax, [line, start, *_class_handles(classes)])
    _save(fig, out)


# what a segmentation's marks are against the labels: (name, RGB 0-1), drawn in this order (the marks last)
MARK_COLOURS = {
    "unmarked": ("not marked", (0.75, 0.75, 0.75)),
    "missed": ("movable, not marked", (0.12, 0.47, 0.71)),
    "wrong": ("marked, not movable", (1.0, 0.5, 0.05)),
    "marked": ("marked", (0.84, 0.15, 0.16)),
    "hit": ("marked, movable", (0.84, 0.15, 0.16)),
}


def marks_birdseye(
    scan: Scan,
    marked: np.ndarray,
    movable: np.ndarray | None,
    out: Path,
    extent_m: float = 60.0,
    title: str = "",
) -> None:
    """Write a PNG top view of one scan (sensor frame, +-extent_m metres) coloured by `marked` (N,) bool,
    what a segmentation calls dynamic; with `movable` (N,) bool, the labels' movable points, marks that are
    right, wrong and missed in their own colours, each with its point count in the legend."""
    pts = scan.points
    keep = _within(pts, extent_m)
    if movable is None:
        kinds = {"unmarked": ~marked, "marked": marked}
    else:
        kinds = {"unmarked": ~marked & ~movable, "missed": ~marked & movable,
                 "wrong": marked & ~movable, "hit": marked & movable}  # fmt: skip
    fig = Figure(figsize=(8, 7))
    ax = fig.add_subplot()
    handles = []
    for kind, where in kinds.items():
        name, colour = MARK_COLOURS[kind]
        xy = pts[keep & where]
        ax.scatter(xy[:, 0], xy[:, 1], color=colour, s=0.3 if kind == "unmarked" else 1.0, linewidths=0)
        handles.append(Patch(color=colour, label=f"{name}: {int(where.sum()):,}"))
    _legend(ax, handles)
    if movable is not None:
        iou = (marked & movable).sum() / max(int((marked | movable).sum()), 1)
        title = f"{title}: marked {marked.mean():.1%} of the points, IoU {iou:.2f} with the movable ones"
    _save_scan_view(fig, ax, extent_m, title, out)
