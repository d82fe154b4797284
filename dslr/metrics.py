"""Reconstruction metrics between two point sets: Chamfer distance (KD-tree) and Earth Mover's distance.

Both take (N, 3) and (M, 3) arrays in one frame and one unit (metres, or network units = metres / 120 m;
squared Chamfer values scale with the unit squared, so a Chamfer in network units is 14,400 times smaller than
the same one in metres). Reported numbers must name the convention; the paper's is the default.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

Reduction = Literal["sum", "mean"]


def _as_points(points: np.ndarray, name: str) -> np.ndarray:
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"{name} must be (N, 3) points, got shape {points.shape}")
    if len(points) == 0:
        raise ValueError(f"{name} is empty: a distance between point sets needs points in both")
    return points


def nearest_distances(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(N,) Euclidean distance from each source point to its nearest target point (same units)."""
    source = _as_points(source, "source")
    target = _as_points(target, "target")
    from scipy.spatial import cKDTree  # SciPy where distances are computed: importers need none of it

    distances, _ = cKDTree(target).query(source, k=1, workers=-1)
    return distances


def chamfer_terms(a: np.ndarray, b: np.ndarray, squared: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The two directions of the Chamfer distance between a (N, 3) and b (M, 3): d_a (N,), each point of a
    to its nearest in b, and d_b (M,), each point of b to its nearest in a (squared if `squared`)."""
    forward, backward = nearest_distances(a, b), nearest_distances(b, a)
    return (forward**2, backward**2) if squared else (forward, backward)


def chamfer_distance(
    a: np.ndarray, b: np.ndarray, reduction: Reduction = "sum", squared: bool = True
) -> float:
    """Chamfer distance between point sets a (N, 3) and b (M, 3), in their units (squared if `squared`).

    With d_a(x) = min over y in b of ||x - y|| and d_b(y) = min over x in a of ||x - y|| (exact nearest
    neighbours from a KD-tree) and p = 2 if squared else 1:
      reduction="sum":  sum_x d_a(x)^p + sum_y d_b(y)^p   -- the paper's convention (DSLR appendix,
                        "sum over both directions of squared nearest-neighbour distances"; also Caccia et
                        al.'s code). It grows with the number of points.
      reduction="mean": mean_x d_a(x)^p + mean_y d_b(y)^p -- per-point, comparable across point counts
                        (the PyTorch3D / PCN convention: each direction averaged, then the two added).
    """
    if reduction not in ("sum", "mean"):
        raise ValueError(f"reduction must be 'sum' or 'mean', got {reduction!r}")
    forward, backward = chamfer_terms(a, b, squared)
    if reduction == "sum":
        return float(forward.sum() + backward.sum())
    return float(forward.mean() + backward.mean())


def earth_movers_distance(
    a: np.ndarray, b: np.ndarray, n: int = 1024, seed: int = 0, reduction: Reduction = "sum"
) -> float:
    """Earth Mover's distance between a (N, 3) and b (M, 3) on equal-size seeded random subsamples.

    Both sets are subsampled without replacement to k = min(n, N, M) points (default n = 1024), each
    with its own numpy Generator seeded with `seed` (so two sets of equal size get the same indices and
    identical inputs give exactly 0), and the exact optimal one-to-one
    assignment eta between the samples (scipy.optimize.linear_sum_assignment on the k x k Euclidean
    cost matrix) gives
      reduction="sum":  sum_x ||x - eta(x)||  -- the paper's formula, over the k sampled points;
      reduction="mean": the same divided by k (metres per point).
    Units are those of the inputs (not squared). About 0.1 s at k = 1024 on one core, growing as k^3.
    """
    if reduction not in ("sum", "mean"):
        raise ValueError(f"reduction must be 'sum' or 'mean', got {reduction!r}")
    if n < 1:
        raise ValueError(f"n must be at least 1, got {n}")
    a = _as_points(a, "a")
    b = _as_points(b, "b")
    k = min(n, len(a), len(b))
    a_sample = a[np.random.default_rng(seed).choice(len(a), size=k, replace=False)]
    b_sample = b[np.random.default_rng(seed).choice(len(b), size=k, replace=False)]
    cost = np.linalg.norm(a_sample[:, None, :] - b_sample[None, :, :], axis=2)
    from scipy.optimize import linear_sum_assignment

    rows, cols = linear_sum_assignment(cost)
    total = float(cost[rows, cols].sum())
    return total if reduction == "sum" else total / k
