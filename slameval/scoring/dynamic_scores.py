"""How well a preprocessor finds and removes the dynamic points, against the labels: the map-level scores of
KTH's DynamicMap_Benchmark (SA, DA, AA) and the point-wise moving-object IoU of LiDAR-MOS / 4DMOS.

Map level (Zhang et al., "A Dynamic Points Removal Benchmark in Point Cloud Maps", ITSC 2023;
github.com/KTH-RPL/DynamicMap_Benchmark). The benchmark's ground-truth map is every labelled input point
within 50 m of the sensor, placed with the ground-truth poses (scripts/py/data/extract_semkitti.py); its
scripts/cpp/export_eval_pcd.cpp looks up each ground-truth point's nearest neighbour in the method's cleaned
map (a PCL KD-tree) and calls the point removed when that neighbour is farther than 0.05 m ("all voxel-based
methods' resolution is 0.1 / 2", scripts/sh/1_export_eval_pcd.sh), kept otherwise; scripts/py/eval/
evaluate_all.py then scores, in percent:

    SA = static points kept / static points          (static accuracy)
    DA = dynamic points removed / dynamic points     (dynamic accuracy)
    AA = sqrt(SA * DA)                               (associated accuracy: the geometric mean)
    HA = 2 SA DA / (SA + DA)                         (the harmonic mean, printed beside it)

Here a point is matched by voxel instead of by radius: a labelled input point counts as kept when the cleaned
map (the preprocessed scans, placed with the same poses) has a point in its voxel of the map grid
(slameval.scoring.cleaned_map, `voxel_size_m`, 0.2 m by default), removed otherwise. That is the
benchmark's test
with a grid cell instead of its 0.05 m sphere (half its voxel methods' 0.1 m cell), and it lets both maps be
counted scan by scan in memory that grows with the map, not with the scans (a KD-tree would hold every point
of the drive: 39 million within 50 m on SimTown 05). Both maps are placed with the ground-truth poses, as in
the benchmark: every preprocessor is then scored against the same labelled map, and a SLAM error cannot move
a kept point out of its voxel (estimated poses would mix the trajectory's error into the removal score).
"Dynamic" follows the run's `dynamic_classes`; the benchmark's labels are the moving classes 252-259
(`--dynamic-classes moving`).

Point level (Chen et al., LiDAR-MOS, RA-L 2021; Mersch et al., 4DMOS, RA-L 2022): the segmentation's dynamic
points against the labels' over all points of all scored scans, IoU = TP / (TP + FP + FN).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, Field

from slameval.scoring.cleaned_map import VoxelSums, voxel_keys

# Codes are voxel key * 4 + channel: the labelled input's static and dynamic points, the cleaned map's points.
_STATIC, _DYNAMIC, _CLEANED = 0, 1, 2
_MERGE_EVERY = 1_000_000  # pending codes gathered before they are merged into the totals (bounds memory)


class RemovalScores(BaseModel):
    """The map-level scores of DynamicMap_Benchmark (see the module docstring), percent."""

    sa_pct: float | None = Field(description="static accuracy: labelled static points kept, percent")
    da_pct: float | None = Field(description="dynamic accuracy: labelled dynamic points removed, percent")
    aa_pct: float | None = Field(description="associated accuracy sqrt(SA * DA), percent")
    ha_pct: float | None = Field(description="harmonic mean 2 SA DA / (SA + DA), percent")
    static_points: int = Field(description="labelled static points in the map (within max_range_m)")
    dynamic_points: int = Field(description="labelled dynamic points in the map (within max_range_m)")


def removal_scores(static_kept: int, static: int, dynamic_removed: int, dynamic: int) -> RemovalScores:
    """SA, DA, AA and HA from the point counts (None where a class has no points)."""
    sa = 100.0 * static_kept / static if static else None
    da = 100.0 * dynamic_removed / dynamic if dynamic else None
    aa = ha = None
    if sa is not None and da is not None:
        aa = math.sqrt(sa * da)
        ha = 2.0 * sa * da / (sa + da) if sa + da > 0 else 0.0
    return RemovalScores(
        sa_pct=sa, da_pct=da, aa_pct=aa, ha_pct=ha, static_points=static, dynamic_points=dynamic
    )


class RemovalTally:
    """Counts, scan by scan, the labelled input points per voxel (static, dynamic) and the voxels the cleaned
    map occupies, both in one world frame; `scores()` gives SA / DA / AA of everything added."""

    def __init__(self, voxel_size_m: float) -> None:
        self.voxel_size_m = voxel_size_m
        self._totals = VoxelSums(width=1)  # points per code
        self._pending: list[tuple[np.ndarray, np.ndarray]] = []
        self._pending_size = 0

    def add(self, labelled: np.ndarray, dynamic: np.ndarray, cleaned: np.ndarray) -> None:
        """Add one scan: its labelled input points (N, 3) with `dynamic` (N,) bool from the labels, and the
        preprocessor's output points (M, 3), both in the world frame, metres."""
        codes = np.concatenate(
            [
                voxel_keys(labelled, self.voxel_size_m) * 4 + np.where(dynamic, _DYNAMIC, _STATIC),
                voxel_keys(cleaned, self.voxel_size_m) * 4 + _CLEANED,
            ]
        )
        unique, counts = np.unique(codes, return_counts=True)
        self._pending.append((unique, counts))
        self._pending_size += len(unique)
        if self._pending_size > _MERGE_EVERY:
            self._merge()

    def _merge(self) -> None:
        if self._pending:
            codes, counts = (np.concatenate(parts) for parts in zip(*self._pending, strict=True))
            self._totals.add(codes, counts[:, None].astype(np.float64))
        self._pending, self._pending_size = [], 0

    def scores(self) -> RemovalScores:
        """SA, DA, AA and HA of the scans added (see the module docstring for the matching)."""
        self._merge()
        codes, counts = self._totals.keys, self._totals.sums[:, 0]
        voxels, channel = codes >> 2, codes & 3
        cleaned = voxels[channel == _CLEANED]  # sorted, as the codes are
        at = np.minimum(np.searchsorted(cleaned, voxels), max(len(cleaned) - 1, 0))
        occupied = cleaned[at] == voxels if len(cleaned) else np.zeros(len(voxels), bool)
        static, dynamic = channel == _STATIC, channel == _DYNAMIC
        return removal_scores(
            static_kept=int(counts[static & occupied].sum()),
            static=int(counts[static].sum()),
            dynamic_removed=int(counts[dynamic & ~occupied].sum()),
            dynamic=int(counts[dynamic].sum()),
        )


class SegmentationTally:
    """Point-wise true and false positives and false negatives of a dynamic-point segmentation, summed over
    scans; `iou()` is LiDAR-MOS's moving-object IoU TP / (TP + FP + FN)."""

    def __init__(self) -> None:
        self.true_positives = self.false_positives = self.false_negatives = 0

    def add(self, predicted: np.ndarray, truth: np.ndarray) -> None:
        """Add one scan: (N,) bool dynamic per point, from the segmentation and from the labels."""
        predicted, truth = np.asarray(predicted, bool), np.asarray(truth, bool)
        self.true_positives += int(np.count_nonzero(predicted & truth))
        self.false_positives += int(np.count_nonzero(predicted & ~truth))
        self.false_negatives += int(np.count_nonzero(~predicted & truth))

    def iou(self) -> float | None:
        """TP / (TP + FP + FN); None when neither the segmentation nor the labels have a dynamic point."""
        union = self.true_positives + self.false_positives + self.false_negatives
        return self.true_positives / union if union else None
