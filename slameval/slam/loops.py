"""Loop closures: local maps every N metres, MapClosures candidates, geometric verification by ICP.

Frames of reference: a local map is stored in the LiDAR frame of its first scan (its anchor frame).
MapClosures (package map-closures) matches a completed local map against all earlier ones (except the 3
most recent) by their ground-aligned density images and returns the reference map's points -> query map
transform; each candidate is refined with point-to-plane ICP (Open3D) on the voxelised maps and accepted
when the ICP fitness and the voxel overlap after alignment are high enough.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import open3d as o3d
from map_closures.config import MapClosuresConfig
from map_closures.map_closures import MapClosures
from map_closures.voxel_map import VoxelMap
from pydantic import BaseModel, Field

from slameval.slam.seeding import seeded_ransac


class LoopClosureConfig(BaseModel):
    """Loop-closure detection (local maps + MapClosures) and verification (ICP fitness, voxel overlap)."""

    enabled: bool = Field(True, description="Detect loop closures; False: odometry alone.")
    detector: Literal["map-closures"] = Field("map-closures", description="Candidate detector.")
    map_distance: float = Field(
        100.0, gt=0, description="A local map is completed every this many metres of travel (m)."
    )
    map_max_range: float = Field(
        100.0, gt=0, description="Points farther than this from the map's anchor are dropped (m)."
    )
    density_resolution: float = Field(
        0.5, gt=0, description="Local-map voxel size and density-image cell size of MapClosures (m)."
    )
    density_threshold: float = Field(0.05, ge=0, le=1, description="MapClosures density-image threshold.")
    hamming_distance_threshold: int = Field(
        50, ge=0, description="MapClosures: ORB descriptor matches farther than this are dropped (bits)."
    )
    min_inliers: int = Field(
        5, ge=1, description="A candidate needs at least this many RANSAC inliers (density-image keypoints)."
    )
    verify_voxel_size: float = Field(
        1.0, gt=0, description="Voxel size of the maps that verification ICP and the overlap test use (m)."
    )
    icp_max_distance: float = Field(
        2.0, gt=0, description="Verification ICP: correspondences farther than this are ignored (m)."
    )
    icp_max_iterations: int = Field(50, ge=1, description="Verification ICP iterations at most.")
    min_fitness: float = Field(
        0.3,
        ge=0,
        le=1,
        description="Accept only if this fraction of the reference map's voxels has a query-map point "
        "within icp_max_distance after ICP.",
    )
    min_overlap: float = Field(
        0.4,
        ge=0,
        le=1,
        description="Accept only if this fraction of the smaller map's voxels is occupied in both maps "
        "after alignment.",
    )
    seed: int = Field(0, description="Seed of MapClosures' RANSAC, so that runs repeat exactly.")


@dataclass
class LoopClosure:
    """One loop-closure candidate between two local maps, expressed between their anchor frames.

    relative_pose: (4, 4) float64 T_target<-query in the LiDAR frame, i.e. pose_target^-1 @ pose_query as
    estimated (after ICP). inliers: MapClosures RANSAC inliers. fitness, overlap: verification scores
    in [0, 1].
    """

    query_frame: int
    target_frame: int
    relative_pose: np.ndarray
    inliers: int
    fitness: float
    overlap: float
    accepted: bool
    query_map: int
    target_map: int


def _cloud(points: np.ndarray) -> o3d.geometry.PointCloud:
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))


def _voxel_keys(points: np.ndarray, voxel_size: float) -> np.ndarray:
    return np.unique(np.floor(points / voxel_size).astype(np.int64), axis=0)


def voxel_overlap(points_a: np.ndarray, points_b: np.ndarray, voxel_size: float) -> float:
    """Fraction of the smaller cloud's occupied voxels (edge voxel_size, m) the other cloud occupies too."""
    keys_a = _voxel_keys(points_a, voxel_size)
    keys_b = _voxel_keys(points_b, voxel_size)
    if len(keys_a) == 0 or len(keys_b) == 0:
        return 0.0
    both = np.concatenate([keys_a, keys_b])
    shared = len(both) - len(np.unique(both, axis=0))
    return shared / min(len(keys_a), len(keys_b))


def verify_closure(
    reference: np.ndarray, query: np.ndarray, initial: np.ndarray, config: LoopClosureConfig
) -> tuple[np.ndarray, float, float]:
    """Refine a candidate with point-to-plane ICP and score it.

    reference, query: (N, 3) voxelised local maps (m), each in its anchor frame. initial: 4x4 guess of
    T_query<-reference. Returns the refined T_query<-reference, the ICP fitness (fraction of reference points
    with a query point within icp_max_distance) and the voxel overlap after alignment.
    """
    source = _cloud(reference)
    target = _cloud(query)
    search = o3d.geometry.KDTreeSearchParamHybrid(radius=3 * config.verify_voxel_size, max_nn=20)
    target.estimate_normals(search)
    result = o3d.pipelines.registration.registration_icp(
        source,
        target,
        config.icp_max_distance,
        np.asarray(initial, dtype=np.float64),
        o3d.pipelines.registration.TransformationEstimationPointToPlane(),
        o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=config.icp_max_iterations),
    )
    transform = np.asarray(result.transformation)
    aligned = reference @ transform[:3, :3].T + transform[:3, 3]
    return transform, float(result.fitness), voxel_overlap(aligned, query, config.verify_voxel_size)


class LoopDetector:
    """Builds local maps from registered scans and finds verified loop closures between them (streaming).

    Feed every scan with `add_frame` in order; call `finish` after the last one. Only the voxelised local maps
    are kept (for verification), never the raw scans.
    """

    def __init__(self, config: LoopClosureConfig) -> None:
        self.config = config
        self._closures = MapClosures(
            MapClosuresConfig(
                density_map_resolution=config.density_resolution,
                density_threshold=config.density_threshold,
                hamming_distance_threshold=config.hamming_distance_threshold,
                inliers_threshold=config.min_inliers,
            )
        )
        self._anchor_frames: list[int] = []
        self._verification_maps: list[np.ndarray] = []
        self._map = VoxelMap(config.density_resolution, config.map_max_range)
        self._anchor_pose: np.ndarray | None = None
        self._anchor_frame = 0
        self._last_position: np.ndarray | None = None
        self._travelled = 0.0

    def add_frame(self, frame: int, pose: np.ndarray, points: np.ndarray) -> list[LoopClosure]:
        """Add one registered scan: its index, pose (4x4 sensor -> world) and points ((N, 3) m, sensor frame).

        Returns the loop-closure candidates (accepted and rejected) when this scan completes a local map.
        """
        if self._anchor_pose is None:
            self._anchor_pose = pose.copy()
            self._anchor_frame = frame
        if self._last_position is not None:
            self._travelled += float(np.linalg.norm(pose[:3, 3] - self._last_position))
        self._last_position = pose[:3, 3].copy()
        self._map.integrate_frame(points, np.linalg.inv(self._anchor_pose) @ pose)
        if self._travelled < self.config.map_distance:
            return []
        return self._complete_map()

    def finish(self) -> list[LoopClosure]:
        """Complete the last (partial) local map and return its loop-closure candidates."""
        if self._anchor_pose is None:
            return []
        return self._complete_map()

    def _complete_map(self) -> list[LoopClosure]:
        points = self._map.point_cloud()
        map_id = len(self._anchor_frames)
        with seeded_ransac(self.config.seed + map_id):
            candidates = self._closures.get_closures(map_id, points)
        voxelised = np.asarray(_cloud(points).voxel_down_sample(self.config.verify_voxel_size).points)
        self._anchor_frames.append(self._anchor_frame)
        self._verification_maps.append(voxelised)
        self._map.clear()
        self._anchor_pose = None
        self._travelled = 0.0
        closures = []
        for candidate in candidates:
            if candidate.number_of_inliers < self.config.min_inliers:
                continue
            reference_id, query_id = int(candidate.source_id), int(candidate.target_id)
            transform, fitness, overlap = verify_closure(
                self._verification_maps[reference_id],
                self._verification_maps[query_id],
                np.asarray(candidate.pose),
                self.config,
            )
            closures.append(
                LoopClosure(
                    query_frame=self._anchor_frames[query_id],
                    target_frame=self._anchor_frames[reference_id],
                    relative_pose=np.linalg.inv(transform),
                    inliers=int(candidate.number_of_inliers),
                    fitness=fitness,
                    overlap=overlap,
                    accepted=fitness >= self.config.min_fitness and overlap >= self.config.min_overlap,
                    query_map=query_id,
                    target_map=reference_id,
                )
            )
        return closures
