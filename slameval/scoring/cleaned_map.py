"""The cleaned aggregated map of a run: the preprocessed scans as SLAM registered them, voxelised, in the
world frame of the estimated (SLAM) poses, written as map.ply.

Scans are not kept. The registered scans (KISS-ICP's deskewed, range-cropped frames, sensor frame) of every
`chunk_frames` consecutive frames are gathered into one local map in the frame of the chunk's first scan,
placed with the odometry poses, and reduced to voxel centroids when the chunk is complete. The SLAM poses are
only known once the pose graph is optimised, at the end: then each local map is placed rigidly with the SLAM
pose of its first scan and all of them are reduced onto one voxel grid. Memory grows with the local maps (one
voxelised chunk each), not with the scans; within a chunk the loop-closure correction is taken as rigid (on
SimTown 05 it bends the trajectory by centimetres over hundreds of metres).

Voxels: a point at world position p lies in voxel floor(p / voxel_size_m) (integers per axis, packed into one
int64 key, 20 bits per axis: +-2^19 voxels, +-100 km at 0.2 m); a voxel's map point is the centroid of
the points that fell into it, weighted by their number.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydantic import BaseModel, Field

_AXIS_BITS = 20  # 60 bits per key: slameval.scoring.dynamic_scores adds two bits of its own
_OFFSET = 1 << (_AXIS_BITS - 1)


class MapConfig(BaseModel):
    """The cleaned map (map.ply) and the map-level dynamic-point scores (slameval.scoring.dynamic_scores)."""

    enabled: bool = Field(
        True,
        description="Gather the cleaned map, write it as map.ply and score it against the labels (SA / DA / "
        "AA). Off: neither, for grids whose maps nobody reads (they take a fifth of a run: 38 s with, 31 s "
        "without, for 200 frames of 05 with detect-delete); a finished run with a map is reused by a run "
        "without one.",
    )
    voxel_size_m: float = Field(
        0.2,
        gt=0.0,
        description="Voxel edge of the cleaned map written as map.ply (each voxel: the centroid of its "
        "points) and of the map-level scores' matching (a labelled point counts as kept when the cleaned "
        "map has a point in its voxel), metres.",
    )
    max_range_m: float = Field(
        50.0,
        gt=0.0,
        description="Points farther than this from the sensor are left out of the map and of its scores, "
        "metres (the DynamicMap benchmark crops its KITTI maps at 50 m).",
    )
    chunk_frames: int = Field(
        20,
        ge=1,
        description="Scans per local map of map.ply: each is gathered with the odometry poses and placed "
        "rigidly with the SLAM pose of its first scan once the pose graph is solved.",
    )


def within_range(points: np.ndarray, max_range_m: float) -> np.ndarray:
    """(N,) bool: the points (N, 3) of a sensor-frame scan no farther than `max_range_m` from the sensor."""
    return np.einsum("ij,ij->i", points, points) <= max_range_m * max_range_m


def transform(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N, 3) float64: `points` (N, 3) moved by the 4x4 `pose` (sensor -> world)."""
    # einsum, not a BLAS matmul: BLAS starts a thread per core for this thin product, 7x slower at load.
    return np.einsum("ij,kj->ik", np.asarray(points, np.float64), pose[:3, :3]) + pose[:3, 3]


def voxel_keys(points: np.ndarray, voxel_size_m: float) -> np.ndarray:
    """(N,) int64: the packed voxel index of each point (N, 3), metres. ValueError for a point beyond the
    grid's reach (2^19 voxels from the origin on an axis)."""
    index = np.floor(np.asarray(points, np.float64) / voxel_size_m).astype(np.int64) + _OFFSET
    if index.size and (index.min() < 0 or index.max() >= 1 << _AXIS_BITS):
        reach = _OFFSET * voxel_size_m
        raise ValueError(f"a map point lies more than {reach:.0f} m from the origin, beyond the voxel grid")
    return (index[:, 0] << (2 * _AXIS_BITS)) | (index[:, 1] << _AXIS_BITS) | index[:, 2]


def voxel_centroids(
    points: np.ndarray, voxel_size_m: float, weights: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(centroids (M, 3) float64, weights (M,) int64): one point per occupied voxel, the weighted mean of the
    `points` (N, 3) in it (`weights` (N,) point counts, default 1 each), and the summed weight."""
    weights = np.ones(len(points), np.int64) if weights is None else np.asarray(weights, np.int64)
    _, inverse = np.unique(voxel_keys(points, voxel_size_m), return_inverse=True)
    total = np.bincount(inverse, weights=weights)
    sums = np.stack([np.bincount(inverse, weights=points[:, k] * weights) for k in range(3)], axis=1)
    return sums / total[:, None], total.astype(np.int64)


class VoxelSums:
    """Per-key sums of `width` values, kept sorted by key. Merging a batch costs one copy of the totals (not
    a sort of totals and batch together), so memory stays near twice the occupied keys."""

    def __init__(self, width: int) -> None:
        self.keys = np.empty(0, np.int64)
        self.sums = np.empty((0, width), np.float64)

    def add(self, keys: np.ndarray, values: np.ndarray) -> None:
        """Add `values` (N, width) at `keys` (N,) int64."""
        new, inverse = np.unique(keys, return_inverse=True)
        batch = np.stack([np.bincount(inverse, weights=column, minlength=len(new)) for column in values.T], 1)
        at = np.searchsorted(self.keys, new)
        found = at < len(self.keys)
        found[found] = self.keys[at[found]] == new[found]
        self.sums[at[found]] += batch[found]
        self.keys = np.insert(self.keys, at[~found], new[~found])
        self.sums = np.insert(self.sums, at[~found], batch[~found], axis=0)


class ChunkedMap:
    """The cleaned map, built from registered scans as they come (see the module docstring)."""

    def __init__(self, config: MapConfig) -> None:
        self.config = config
        self._anchors: list[tuple[int, np.ndarray]] = []  # (first frame, its odometry pose) per chunk
        self._chunks: list[tuple[np.ndarray, np.ndarray]] = []  # (centroids in the anchor frame, weights)
        self._pending: list[tuple[np.ndarray, np.ndarray]] = []  # the open chunk's scans, voxelised

    def add(self, index: int, pose: np.ndarray, frame: np.ndarray) -> None:
        """Add frame `index`: its registered points (M, 3), sensor frame, and its odometry pose (4x4)."""
        if index % self.config.chunk_frames == 0:
            self._close_chunk()
            self._anchors.append((index, np.asarray(pose, np.float64)))
        anchor_from_sensor = np.linalg.inv(self._anchors[-1][1]) @ pose
        kept = frame[within_range(frame, self.config.max_range_m)]
        self._pending.append(voxel_centroids(transform(anchor_from_sensor, kept), self.config.voxel_size_m))

    def _close_chunk(self) -> None:
        if self._pending:
            points, counts = (np.concatenate(parts) for parts in zip(*self._pending, strict=True))
            centroids, weights = voxel_centroids(points, self.config.voxel_size_m, counts)
            # float32 within max_range_m + a chunk's travel of the anchor: micrometres, half the memory
            self._chunks.append((centroids.astype(np.float32), weights.astype(np.int32)))
        self._pending = []

    def points(self, poses: np.ndarray) -> np.ndarray:
        """(M, 3) float32 voxel centroids of the whole map in the world frame of `poses` (n, 4, 4), the SLAM
        poses of the frames added."""
        self._close_chunk()
        if not self._chunks:
            return np.empty((0, 3), np.float32)
        world = VoxelSums(width=4)  # x, y, z sums weighted by point counts, and the counts
        for (first, _), (centroids, weights) in zip(self._anchors, self._chunks, strict=True):
            placed = transform(poses[first], centroids)
            world.add(voxel_keys(placed, self.config.voxel_size_m), np.c_[placed * weights[:, None], weights])
        return (world.sums[:, :3] / world.sums[:, 3:]).astype(np.float32)


def write_ply(path: Path, points: np.ndarray) -> None:
    """A binary PLY file of `points` (M, 3) float32, by Open3D (CloudCompare, Open3D, MeshLab read it)."""
    import open3d as o3d

    cloud = o3d.t.geometry.PointCloud(o3d.core.Tensor(np.ascontiguousarray(points, np.float32)))
    if not o3d.t.io.write_point_cloud(str(path), cloud, write_ascii=False):
        raise OSError(f"Open3D could not write {path}")
