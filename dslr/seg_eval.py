"""The U-Net's point-wise segmentation against SemanticKITTI labels, on any KITTI-layout sequence (real KITTI
frames or SimTown), as Detect & Delete uses it: every point of the scan, the points outside the network's
window rows counted as not marked.

Per frame and pooled over frames (sums of the counts, then the ratios):
- movable: the labels' movable classes (moving ones and parked cars, standing people: what the U-Net is
  trained to mark): IoU = TP / (TP + FP + FN) (LiDAR-MOS, 4DMOS), precision TP / (TP + FP), recall
  TP / (TP + FN);
- moving: the moving classes 252-259 alone: the share of their points the U-Net marks (its recall of them);
- marked %: the share of all points marked; true %: the labels' movable share. Without labels only marked %.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import BaseModel, Field

from dslr.infer import segment
from scanio.kitti import KittiSequence
from scanio.scan import dynamic_mask


def _ratio(num: int | None, den: int | None) -> float | None:
    return None if num is None or not den else num / den


class SegScores(BaseModel):
    """Point counts of one frame (or of several, summed) and the scores they give; None where undefined."""

    points: int = Field(description="points scored (the whole scan)")
    marked: int = Field(description="points the U-Net marks dynamic")
    movable: int | None = Field(None, description="points of a movable class (None: no labels)")
    true_positive: int | None = Field(None, description="marked points of a movable class")
    moving: int | None = Field(None, description="points of a moving class (252-259)")
    moving_marked: int | None = Field(None, description="marked points of a moving class")

    @property
    def marked_pct(self) -> float:
        return 100.0 * self.marked / max(self.points, 1)

    @property
    def movable_pct(self) -> float | None:
        return None if self.movable is None else 100.0 * self.movable / max(self.points, 1)

    @property
    def iou(self) -> float | None:
        tp, movable = self.true_positive, self.movable
        return None if tp is None or movable is None else _ratio(tp, self.marked + movable - tp)

    @property
    def precision(self) -> float | None:
        return _ratio(self.true_positive, self.marked)

    @property
    def recall(self) -> float | None:
        return _ratio(self.true_positive, self.movable)

    @property
    def moving_recall(self) -> float | None:
        return _ratio(self.moving_marked, self.moving)

    def summary(self) -> dict[str, float | int | None]:
        """The counts and the scores as one flat dict (JSON, tables)."""
        return {
            **self.model_dump(),
            "marked_pct": self.marked_pct,
            "movable_pct": self.movable_pct,
            "iou": self.iou,
            "precision": self.precision,
            "recall": self.recall,
            "moving_recall": self.moving_recall,
        }


def frame_scores(marked: np.ndarray, labels: np.ndarray | None) -> SegScores:
    """Scores of one scan: `marked` (N,) bool per point, `labels` (N,) uint32 SemanticKITTI labels or None."""
    marked = np.asarray(marked, dtype=bool)
    scores = SegScores(points=int(marked.size), marked=int(marked.sum()))
    if labels is None:
        return scores
    movable = dynamic_mask(labels, "movable")
    moving = dynamic_mask(labels, "moving")
    return scores.model_copy(
        update={
            "movable": int(movable.sum()),
            "true_positive": int((marked & movable).sum()),
            "moving": int(moving.sum()),
            "moving_marked": int((marked & moving).sum()),
        }
    )


def pooled(frames: list[SegScores]) -> SegScores:
    """The frames' counts summed (a label count is None when any frame has no labels)."""
    labelled = all(f.movable is not None for f in frames)
    total = SegScores(points=sum(f.points for f in frames), marked=sum(f.marked for f in frames))
    if not labelled:
        return total
    fields = ("movable", "true_positive", "moving", "moving_marked")
    return total.model_copy(update={k: sum(getattr(f, k) for f in frames) for k in fields})


@dataclass
class SequenceSegScores:
    """Every scored frame of one sequence (its frame indices) and their pooled scores."""

    seq: str
    frames: list[int]
    scores: list[SegScores]

    @property
    def total(self) -> SegScores:
        return pooled(self.scores)


def score_sequence(
    sequence: KittiSequence,
    frames: list[int],
    weights: Path | None = None,
    threshold: float | None = None,
    progress: Callable[[], None] | None = None,
) -> SequenceSegScores:
    """The U-Net (`weights`, else the shipped one for the sequence's sensor) on `frames` of `sequence`, each
    scan's rings inferred from its points as for any KITTI scan."""
    scores = []
    for i in frames:
        scan = sequence[i]
        marked = segment(scan.points, None, sequence.sensor_preset, weights, threshold)
        scores.append(frame_scores(marked, scan.labels))
        if progress is not None:
            progress()
    return SequenceSegScores(sequence.seq, frames, scores)
