"""How dynamic a sequence is, from its labels: the paper's S% / SD% / MD% (appendix, Table "static dynamic
points in each KITTI-64 run"): the average over scans of the percent of a scan's points that are static,
stationary-dynamic (a movable class standing still: parked cars, standing people) and moving-dynamic
(the moving classes 252-259)."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from pydantic import BaseModel, Field

from scanio.kitti import KittiSequence, read_labels
from scanio.scan import dynamic_mask


class Dynamism(BaseModel):
    """How dynamic a sequence is: percent of all points (the paper's S% / SD% / MD%)."""

    static_pct: float = Field(description="S%: points on static structure")
    stationary_dynamic_pct: float = Field(description="SD%: points on movable objects that stand still")
    moving_dynamic_pct: float = Field(description="MD%: points on moving objects")


def scan_shares(labels: np.ndarray) -> tuple[float, float, float]:
    """Percent of one scan's points (labels (N,) uint32) that are static, stationary-dynamic, moving."""
    n = max(len(labels), 1)
    moving = dynamic_mask(labels, "moving")
    movable = dynamic_mask(labels, "movable")
    md = 100.0 * np.count_nonzero(moving) / n
    sd = 100.0 * np.count_nonzero(movable & ~moving) / n
    return 100.0 - sd - md, sd, md


def dynamism(labels_per_scan: Iterable[np.ndarray]) -> Dynamism:
    """S% / SD% / MD%: the per-scan percentages averaged over the scans (the paper's convention)."""
    shares = np.array([scan_shares(labels) for labels in labels_per_scan]).reshape(-1, 3)
    if not len(shares):
        raise ValueError("no scans to measure")
    s, sd, md = shares.mean(axis=0)
    return Dynamism(static_pct=float(s), stationary_dynamic_pct=float(sd), moving_dynamic_pct=float(md))


def sequence_dynamism(sequence: KittiSequence, every: int = 1) -> Dynamism | None:
    """S% / SD% / MD% of a sequence from every `every`-th scan's labels; None if it has no labels."""
    if not sequence.has_labels:
        return None
    files = sequence.scan_files[::every]
    return dynamism(read_labels(sequence.label_dir / f"{f.stem}.label") for f in files)
