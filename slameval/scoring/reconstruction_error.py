"""How far a preprocessor's output is from the static ground truth: Chamfer distance on sampled frames."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dslr.metrics import Reduction, chamfer_distance
from scanio.datasets import ScanSequence
from slameval.preprocess import Preprocessor


def sample_frames(n_frames: int, count: int, seed: int) -> list[int]:
    """A seeded sample of min(count, n_frames) distinct frame indices out of 0..n_frames-1, ascending."""
    chosen = np.random.default_rng(seed).choice(n_frames, size=min(count, n_frames), replace=False)
    return sorted(int(i) for i in chosen)


def static_chamfer(
    sequence: ScanSequence,
    preprocessor: Preprocessor,
    frames: Sequence[int],
    reduction: Reduction = "mean",
) -> float | None:
    """Mean over `frames` of chamfer_distance(preprocessor(scan), static counterpart, reduction), in m^2
    for 'mean' (see dslr.metrics for the conventions); None when the sequence has no static counterpart
    (velodyne_static/, which SimTown writes and real KITTI lacks)."""
    static = sequence.static()
    if static is None or not frames:
        return None
    distances = [
        chamfer_distance(preprocessor(sequence[i]).points, static[i].points, reduction=reduction)
        for i in frames
    ]
    return float(np.mean(distances))
