"""Bird's-eye PNGs: one scan coloured by semantic class, and the whole route over a map built from the scans.

Both are top views (x right, y up), metres. The route map accumulates every k-th scan at its ground-truth
pose (the world frame of the sequence's poses), keeps the highest point per 0.4 m cell, so that buildings,
trees and poles show over the ground, and draws the route on top, its start and the places it revisits.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from scanio.scan import Scan, semantic_class

# SemanticKITTI's colour map (RGB), for the classes SimTown writes and the common KITTI ones.
CLASS_COLOURS: dict[int, tuple[str, tuple[int, int, int]]] = {
    0: ("unlabeled", (0, 0, 0)),
    10: ("car", (100, 150, 245)),
    11: ("bicycle", (100, 230, 245)),
    18: ("truck", (80, 30, 180)),
    20: ("other-vehicle", (0, 0, 255)),
    30: ("person", (255, 30, 30)),
    40: ("road", (255, 0, 255)),
    44: ("parking", (255, 150, 255)),
    48: ("sidewalk", (75, 0, 75)),
    49: ("other-ground", (175, 0, 75)),
    50: ("building", (255, 200, 0)),
    51: ("fence", (255, 120, 50)),
    70: ("vegetation", (0, 175, 0)),
    71: ("trunk", (135, 60, 0)),
    72: ("terrain", (150, 240, 80)),
    80: ("pole", (255, 240, 150)),
    81: ("traffic-sign", (255, 0, 0)),
    99: ("other-object", (255, 255, 50)),
    252: ("moving-car", (245, 150, 100)),
    254: ("moving-person", (200, 40, 255)),
    258: ("moving-truck", (180, 30, 80)),
}
_UNKNOWN = (128, 128, 128)


def class_colours(labels: np.ndarray) -> np.ndarray:
    """RGB colours (N, 3) in [0, 1] for SemanticKITTI labels (N,); grey for classes not in the map."""
    cls = semantic_class(labels)
    lut = np.tile(np.array(_UNKNOWN, dtype=np.float64), (max(CLASS_COLOURS) + 1, 1))
    for c, (_, rgb) in CLASS_COLOURS.items():
        lut[c] = rgb
    out = np.tile(np.array(_UNKNOWN, dtype=np.float64), (len(cls), 1))
    inside = cls < len(lut)
    out[inside] = lut[cls[inside]]
    return out / 255.0


def _legend(fig_ax, classes: np.ndarray) -> None:
    handles = [
        Patch(color=np.array(CLASS_COLOURS[c][1]) / 255.0, label=CLASS_COLOURS[c][0])
        for c in sorted(set(int(c) for c in classes) & set(CLASS_COLOURS))
    ]
    fig_ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)


def _save(fig: Figure, out: Path) -> None:
    """Save as PNG atomically (temp file + rename)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.partial")
    fig.savefig(tmp, format="png", dpi=150, bbox_inches="tight")
    tmp.replace(out)


def scan_birdseye(scan: Scan, out: Path, extent_m: float = 60.0, title: str = "") -> None:
    """Write a PNG top view of one scan (sensor frame, +-extent_m metres around the sensor), points coloured
    by class when the scan has labels, by intensity otherwise."""
    fig = Figure(figsize=(8, 7))
    ax = fig.add_subplot()
    pts = scan.points
    keep = (np.abs(pts[:, 0]) < extent_m) & (np.abs(pts[:, 1]) < extent_m)
    order = np.argsort(pts[keep, 2])  # higher points drawn last
    xy = pts[keep][order]
    if scan.labels is not None:
        colours = class_colours(scan.labels[keep][order])
        _legend(ax, np.unique(semantic_class(scan.labels[keep])))
        ax.scatter(xy[:, 0], xy[:, 1], c=colours, s=0.3, linewidths=0)
    else:
        ax.scatter(xy[:, 0], xy[:, 1], c=scan.intensity[keep][order], cmap="viridis", s=0.3, linewidths=0)
    ax.plot([0], [0], marker="^", color="black", markersize=6)
    ax.set_xlim(-extent_m, extent_m)
    ax.set_ylim(-extent_m, extent_m)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, forward)")
    ax.set_ylabel("y (m, left)")
    ax.set_title(title)
    _save(fig, out)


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
    ax.plot(route[:, 0, 3], route[:, 1, 3], color="black", lw=1.0, label="route")
    ax.plot(route[0, 0, 3], route[0, 1, 3], marker="o", color="black", markersize=6, label="start")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.legend(loc="lower right", fontsize=8)
    _save(fig, out)
