"""Paired-correspondence generation (the DSLR appendix's algorithm): a dynamic and a static run -> pairs.

A dynamic run (scans d_i at LiDAR poses P_i) and a separate static run of the same place (scans s_j at
poses Q_j) are paired where the relative pose between P_i and Q_j is under a threshold delta; the static scan
is then moved into the dynamic scan's sensor frame by the relative pose, so static structure overlaps:

    T_ij = inv(P_i) @ Q_j              (4 x 4; maps static-sensor coordinates to dynamic-sensor coordinates)
    pair = (d_i, T_ij applied to s_j)  when |t(T_ij)| <= max_translation_m
                                       and angle(R(T_ij)) <= max_rotation_deg

Poses are 4 x 4 LiDAR-to-world transforms in metres, one world frame for both runs (for KITTI-style files,
the LiDAR pose inv(Tr) @ T_cam @ Tr). The paper adds every static scan under the threshold; `match="nearest"`
(the default) keeps only the closest one per dynamic scan, so no dynamic scan dominates the training set.
Matching uses a KD-tree over static positions, so runs of many thousand scans pair in milliseconds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import BaseModel, Field
from scipy.spatial import cKDTree


class PairingConfig(BaseModel):
    """Threshold delta of the pairing algorithm and how many static scans each dynamic scan keeps."""

    max_translation_m: float = Field(1.0, gt=0, description="largest relative translation of a pair, metres")
    max_rotation_deg: float = Field(5.0, gt=0, description="largest relative rotation of a pair, degrees")
    match: Literal["nearest", "all"] = Field(
        "nearest",
        description="'nearest': the static scan with the smallest relative translation per dynamic scan; "
        "'all': every static scan under the threshold (the paper's loop)",
    )


@dataclass(frozen=True)
class Correspondences:
    """Matched scan indices and their relative poses, K pairs, sorted by dynamic then static index.

    dynamic_index, static_index: (K,) int64. relative_pose: (K, 4, 4) float64, inv(P_i) @ Q_j.
    translation_m: (K,) metres; rotation_deg: (K,) degrees, of relative_pose.
    """

    dynamic_index: np.ndarray
    static_index: np.ndarray
    relative_pose: np.ndarray
    translation_m: np.ndarray
    rotation_deg: np.ndarray

    def __len__(self) -> int:
        return int(self.dynamic_index.shape[0])


def _check_poses(poses: np.ndarray, name: str) -> np.ndarray:
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise ValueError(f"{name} must be (N, 4, 4) transforms, got shape {poses.shape}")
    if not np.all(np.isfinite(poses)):
        raise ValueError(f"{name} contain non-finite values")
    return poses


def rotation_angle_deg(rotations: np.ndarray) -> np.ndarray:
    """(...,) rotation angle in degrees of (..., 3, 3) rotation matrices, from the trace."""
    trace = np.trace(rotations, axis1=-2, axis2=-1)
    return np.degrees(np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0)))


def match_poses(
    dynamic_poses: np.ndarray, static_poses: np.ndarray, config: PairingConfig
) -> Correspondences:
    """Pairs (i, j) of dynamic pose P_i and static pose Q_j whose relative pose is within the threshold.

    dynamic_poses (N, 4, 4), static_poses (M, 4, 4): LiDAR-to-world, metres, one world frame.
    """
    dynamic = _check_poses(dynamic_poses, "dynamic poses")
    static = _check_poses(static_poses, "static poses")
    empty = Correspondences(
        np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 4, 4)), np.zeros(0), np.zeros(0)
    )
    if len(dynamic) == 0 or len(static) == 0:
        return empty
    # |t(inv(P) Q)| = |R_P^T (t_Q - t_P)| = |t_Q - t_P|: candidates are the static positions within radius
    neighbours = cKDTree(static[:, :3, 3]).query_ball_point(dynamic[:, :3, 3], r=config.max_translation_m)
    counts = np.fromiter((len(n) for n in neighbours), dtype=np.int64, count=len(dynamic))
    if counts.sum() == 0:
        return empty
    i = np.repeat(np.arange(len(dynamic)), counts)
    j = np.concatenate([np.asarray(n, dtype=np.int64) for n in neighbours if n])
    relative = np.linalg.inv(dynamic[i]) @ static[j]
    translation = np.linalg.norm(relative[:, :3, 3], axis=1)
    rotation = rotation_angle_deg(relative[:, :3, :3])
    keep = np.flatnonzero((translation <= config.max_translation_m) & (rotation <= config.max_rotation_deg))
    if config.match == "nearest":
        keep = keep[np.lexsort((j[keep], translation[keep], i[keep]))]
        keep = keep[np.r_[True, i[keep][1:] != i[keep][:-1]]]  # the first (closest) per dynamic scan
    else:
        keep = keep[np.lexsort((j[keep], i[keep]))]
    return Correspondences(i[keep], j[keep], relative[keep], translation[keep], rotation[keep])


def transform_points(points: np.ndarray, transform: np.ndarray) -> np.ndarray:
    """(N, 3) float32 points mapped by a 4 x 4 rigid transform: R @ p + t, metres."""
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] < 3:
        raise ValueError(f"points must be (N, 3), got shape {points.shape}")
    transform = np.asarray(transform, dtype=np.float64)
    return (points[:, :3] @ transform[:3, :3].T + transform[:3, 3]).astype(np.float32)
