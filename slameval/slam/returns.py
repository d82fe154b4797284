"""Returns in the ground truth: where a drive comes back to a place it visited earlier, and which closed.

A frame revisits when its ground-truth position lies within `radius` metres of an earlier frame at least
`min_travel` metres of driving back. A return is one pass through visited places: a maximal run of
revisiting frames, with runs less than `merge_gap` metres of driving apart joined, and a new return begun
where the pass reaches a lap it had not been driving along (the earliest earlier frame it is near jumps
back by more than min_travel: each lap after the first of a drive round one loop is its own return). A
return is closed by an accepted loop closure whose query frame lies in the return and whose relative pose
agrees with the ground truth's within the tolerances; a closure outside them is wrong.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, Field


class ReturnsConfig(BaseModel):
    """How returns are found in the ground-truth poses, and when a loop closure agrees with them."""

    radius: float = Field(
        10.0, gt=0, description="A frame revisits a place when it is this near an earlier frame (m)."
    )
    min_travel: float = Field(
        100.0,
        gt=0,
        description="The earlier frame must be at least this much driving back (m), so that driving on "
        "along one street is no revisit.",
    )
    merge_gap: float = Field(
        20.0,
        ge=0,
        description="Runs of revisiting frames less than this much driving apart are one return (m).",
    )
    min_length: float = Field(
        5.0,
        ge=0,
        description="A return spans at least this much driving (m); shorter runs (grazing a visited place "
        "for a frame or two) are not counted.",
    )
    max_translation_error: float = Field(
        1.0, gt=0, description="A closure off the ground truth's relative pose by more is wrong (m)."
    )
    max_rotation_error: float = Field(
        3.0,
        gt=0,
        description="A closure rotated off the ground truth's relative pose by more is wrong (deg).",
    )


@dataclass(frozen=True)
class Return:
    """One return: frames first..last (inclusive) revisit places the drive passed at least min_travel
    metres earlier."""

    first: int
    last: int


def travelled(positions: np.ndarray) -> np.ndarray:
    """Distance driven (m) from the first of (n, 3) positions (m) to each: (n,) float64."""
    steps = np.linalg.norm(np.diff(np.asarray(positions, np.float64), axis=0), axis=1)
    return np.r_[0.0, np.cumsum(steps)]


def _earliest_visits(positions: np.ndarray, distance: np.ndarray, config: ReturnsConfig) -> np.ndarray:
    """Per frame, the earliest frame within `radius` at least `min_travel` back; -1 where there is none."""
    from scipy.spatial import cKDTree

    tree = cKDTree(positions)
    earliest = np.full(len(positions), -1)
    for i, near in enumerate(tree.query_ball_point(positions, config.radius)):
        earlier = [j for j in near if distance[j] <= distance[i] - config.min_travel]
        if earlier:
            earliest[i] = min(earlier)
    return earliest


def ground_truth_returns(poses: np.ndarray, config: ReturnsConfig) -> list[Return]:
    """The returns of a drive, in order, from its (n, 4, 4) ground-truth poses (any fixed world frame, m)."""
    positions = np.asarray(poses, np.float64)[:, :3, 3]
    distance = travelled(positions)
    earliest = _earliest_visits(positions, distance, config)
    runs: list[list[int]] = []
    for i in np.flatnonzero(earliest >= 0):
        if runs:
            previous = runs[-1][-1]
            same_pass = distance[i] - distance[previous] < config.merge_gap or i == previous + 1
            same_lap = distance[earliest[i]] > distance[earliest[previous]] - config.min_travel
            if same_pass and same_lap:
                runs[-1].append(int(i))
                continue
        runs.append([int(i)])
    return [
        Return(first=run[0], last=run[-1])
        for run in runs
        if distance[run[-1]] - distance[run[0]] >= config.min_length
    ]


def closure_is_wrong(translation_error: float, rotation_error: float, config: ReturnsConfig) -> bool:
    """Whether a closure's ground-truth errors (m, deg) exceed the tolerances."""
    return translation_error > config.max_translation_error or rotation_error > config.max_rotation_error


def closed_returns(returns: list[Return], correct_query_frames: list[int]) -> list[bool]:
    """Per return, whether one of the correct accepted closures has its query frame in it."""
    frames = np.asarray(correct_query_frames, dtype=np.int64)
    return [bool(np.any((frames >= r.first) & (frames <= r.last))) for r in returns]
