"""Loop closures: local maps every N metres, two sources of candidates, ICP verification, scan constraints.

Frames of reference: a local map is stored in the LiDAR frame of its first scan (its anchor frame); the
odometry's world is the first scan's frame. Each completed local map gets candidate earlier maps from two
sources. Proximity: every earlier map, at least proximity_min_travel metres of driving back, whose kept
scans' odometry positions come within proximity_radius of the new map's; the odometry gives the initial
alignment. Descriptors: MapClosures (package map-closures) matches the map against all earlier ones (except
the 3 most recent) by their ground-aligned density images and returns the reference map's points -> query
map transform, with its RANSAC inlier count. The proximity candidates come first: they do not hinge on a
few RANSAC inliers (whose count changes with the float results of the scans' preprocessing, e.g. torch's
CPU kernels), and MapClosures still proposes revisits the odometry has drifted too far to see.

Each map pair is verified until one of its candidates is accepted: registered whole with point-to-plane ICP
(Open3D) on the voxelised maps and kept when the ICP fitness, the voxel overlap and the structure overlap
after alignment are high enough. The structure overlap is the voxel overlap of the maps' structure alone
(walls, poles, trunks, vehicles: voxels whose normal is far from vertical). A map pair aligned 5-20 m
along the street or turned 180 degrees still shares most of its road surface, so its ICP fitness and voxel
overlap can stay as high as a correct alignment's; its structure overlap cannot. It is no proof: where
buildings stand in one plane along the street, walls shifted along it still meet walls. The ICP's RMSE
separates nothing and is recorded, not tested (the numbers: docs/results/why-the-defaults/). The
constraints themselves are then measured scan to scan: each map keeps a voxelised
copy of one scan every keyscan_distance metres, and where the two drives meet, one pair of those scans every
closure_spacing metres is registered directly. The odometry's error inside a map (e.g. KISS-ICP's slow
start) so never enters a constraint. A scan of the new map is constrained once: where two of its accepted
map pairs pick the same scan, the first wins.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
from map_closures.config import MapClosuresConfig
from pydantic import BaseModel, Field

from slameval.slam.seeding import seeded_ransac

if TYPE_CHECKING:  # Open3D is imported where it computes: the config tree needs none of it
    import open3d as o3d

CandidateSource = Literal["proximity", "map-closures"]


class BoundedMapClosuresConfig(MapClosuresConfig):
    """MapClosures' own MapClosuresConfig, its fields and defaults, bounded (it declares none: a resolution
    of 0 or a negative threshold would run and fail, or find nothing, deep in the run)."""

    density_map_resolution: float = Field(
        0.5, gt=0, description="Density-image cell size, also the local maps' voxel size (m)."
    )
    density_threshold: float = Field(
        0.05, ge=0, le=1, description="Density-image cells below this share of the densest are left out."
    )
    hamming_distance_threshold: int = Field(
        50, ge=0, le=256, description="ORB descriptors match at most this many bits apart (of 256)."
    )
    inliers_threshold: int = Field(5, ge=1, description="RANSAC inliers a candidate needs.")


class LoopClosureConfig(BaseModel):
    """Loop-closure detection (local maps; proximity and MapClosures candidates), verification (ICP
    fitness, voxel and structure overlap) and the scan-to-scan constraints."""

    enabled: bool = Field(True, description="Detect loop closures; False: odometry alone.")
    candidates: tuple[CandidateSource, ...] = Field(
        ("proximity", "map-closures"),
        min_length=1,
        description="Where candidate map pairs come from, in the order they are verified: 'proximity' (the "
        "odometry trajectory comes back near an earlier map) and 'map-closures' (density-image "
        "descriptors, RANSAC).",
    )
    proximity_radius: float = Field(
        15.0,
        gt=0,
        description="Proximity candidate: an earlier map one of whose kept scans lies this near one of the "
        "new map's, by the odometry (m). Above the ground-truth return radius (10 m) by the odometry's "
        "drift on a loop; the verification ICP then has to converge from the odometry's alignment.",
    )
    proximity_min_travel: float = Field(
        100.0,
        gt=0,
        description="Proximity candidate: the earlier map ends at least this much driving before the new "
        "map begins (m), so that a street driven on is no revisit.",
    )
    map_distance: float = Field(
        50.0,
        gt=0,
        description="A local map is completed every this many metres of travel (m). kiss-slam uses 100 m "
        "for KITTI's km-long loops; SimTown's 300-600 m laps need 50 m (docs/results/why-the-defaults/).",
    )
    map_max_range: float = Field(
        100.0, gt=0, description="Points farther than this from the map's anchor are dropped (m)."
    )
    map_closures: BoundedMapClosuresConfig = Field(
        default_factory=BoundedMapClosuresConfig,
        description="MapClosures' own configuration (map_closures.config.MapClosuresConfig): density-image "
        "cell size (m, also the local maps' voxel size), density threshold, ORB descriptor Hamming distance "
        "(bits), and inliers_threshold, the RANSAC inliers (density-image keypoints) a candidate needs.",
    )
    keyframe_distance: float = Field(
        2.0, ge=0, description="A scan enters the local map only this far from the last one that did (m)."
    )
    verify_voxel_size: float = Field(
        1.0, gt=0, description="Voxel size of the maps that verification ICP and the overlap test use (m)."
    )
    icp_max_distance: float = Field(
        2.0, gt=0, description="Verification ICP: correspondences farther than this are ignored (m)."
    )
    icp_max_iterations: int = Field(50, ge=1, description="ICP iterations at most (maps and scans).")
    min_fitness: float = Field(
        0.3,
        ge=0,
        le=1,
        description="Accept only if this fraction of the reference map's voxels has a query-map point "
        "within icp_max_distance after ICP (and likewise for each scan pair).",
    )
    min_overlap: float = Field(
        0.4,
        ge=0,
        le=1,
        description="Accept only if this fraction of the smaller map's voxels is occupied in both maps "
        "after alignment.",
    )
    structure_normal_z: float = Field(
        0.8,
        gt=0,
        le=1,
        description="A map voxel whose unit normal has a vertical component (anchor frame, z up) below this "
        "is structure; above, ground-like (road, roofs). 0.8: tilted more than 37 deg.",
    )
    min_structure_overlap: float = Field(
        0.25,
        ge=0,
        le=1,
        description="Accept only if this fraction of the smaller map's structure voxels is occupied by "
        "structure of both maps after alignment (wrong alignments on SimTown: at most 0.12; correct: at "
        "least 0.40).",
    )
    keyscan_distance: float = Field(
        5.0, gt=0, description="Each local map keeps one voxelised scan every this many metres (m)."
    )
    scan_voxel_size: float = Field(0.5, gt=0, description="Voxel size of the kept scans (m).")
    pair_max_distance: float = Field(
        5.0, gt=0, description="Kept scans of two aligned maps this near each other make a closure (m)."
    )
    closure_spacing: float = Field(
        20.0,
        gt=0,
        description="One closure every this many metres along the stretch where two maps meet (m).",
    )
    scan_icp_max_distance: float = Field(
        1.0, gt=0, description="Scan-to-scan ICP: correspondences farther than this are ignored (m)."
    )
    seed: int = Field(0, description="Seed of MapClosures' RANSAC, so that runs repeat exactly.")
    num_threads: int = Field(
        1,
        ge=0,
        description="Threads for Open3D's verification ICP. 1 (default): runs repeat exactly; 0: all cores, "
        "whose sums come in varying order (closure poses differ at 1e-17, SLAM poses at 1e-14 m).",
    )


@dataclass
class LoopClosure:
    """One loop closure between two scans: query_frame (in the newer local map, id query_map) and
    reference_frame (in the older one, reference_map).

    relative_pose: (4, 4) float64 T_reference<-query in the LiDAR frame, i.e. pose_reference^-1 @ pose_query
    as measured by scan-to-scan ICP. source: where the map pair's candidate came from; inliers: MapClosures
    RANSAC inliers of the map pair (None for a proximity candidate). fitness, overlap, structure_overlap:
    scores in [0, 1] of the two maps registered whole, rmse (m) the RMSE of their ICP correspondences;
    scan_fitness: of the two scans. A map pair that agrees gives one closure every closure_spacing metres
    along the stretch where the drives meet; one that does not, a single rejected closure.
    """

    query_frame: int
    reference_frame: int
    relative_pose: np.ndarray
    source: CandidateSource
    inliers: int | None
    fitness: float
    overlap: float
    structure_overlap: float
    rmse: float
    accepted: bool
    query_map: int
    reference_map: int
    scan_fitness: float


@dataclass
class Candidate:
    """A map pair to verify: the earlier map reference_id, the new one query_id, and initial, the 4x4 guess
    of T_query<-reference (anchor frames). inliers: MapClosures' RANSAC inliers, None for proximity."""

    reference_id: int
    query_id: int
    initial: np.ndarray
    source: CandidateSource
    inliers: int | None


@dataclass
class LocalMap:
    """A completed local map.

    points: (N, 3) voxelised map (m, anchor frame); structure: the (S, 3) of them that are structure (see
    LoopClosureConfig.structure_normal_z). anchor: (4, 4) the anchor scan's odometry pose (anchor
    -> world). frames: (k,) its scans' indices; poses: (k, 4, 4) their poses relative to the anchor
    (anchor^-1 @ pose); travelled: (k,) metres driven from the run's first scan to each. keyscans: indices
    into `frames` of the kept scans; scans: those scans, voxelised, (M_i, 3) float32 m in their own sensor
    frame.
    """

    points: np.ndarray
    structure: np.ndarray
    anchor: np.ndarray
    frames: np.ndarray
    poses: np.ndarray
    travelled: np.ndarray
    keyscans: np.ndarray
    scans: list[np.ndarray]

    def keyscan_positions(self) -> np.ndarray:
        """(K, 3) odometry positions of the kept scans in the world frame (m)."""
        return _transformed(self.poses[self.keyscans, :3, 3], self.anchor)


def _cloud(points: np.ndarray) -> o3d.geometry.PointCloud:
    import open3d as o3d

    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))


def _voxelised(points: np.ndarray, voxel_size: float) -> np.ndarray:
    return np.asarray(_cloud(points).voxel_down_sample(voxel_size).points)


def _voxel_keys(points: np.ndarray, voxel_size: float) -> np.ndarray:
    return np.unique(np.floor(points / voxel_size).astype(np.int64), axis=0)


def _transformed(points: np.ndarray, transform: np.ndarray) -> np.ndarray:
    return points @ transform[:3, :3].T + transform[:3, 3]


def voxel_overlap(points_a: np.ndarray, points_b: np.ndarray, voxel_size: float) -> float:
    """Fraction of the smaller cloud's occupied voxels (edge voxel_size, m) the other cloud occupies too."""
    keys_a = _voxel_keys(points_a, voxel_size)
    keys_b = _voxel_keys(points_b, voxel_size)
    if len(keys_a) == 0 or len(keys_b) == 0:
        return 0.0
    both = np.concatenate([keys_a, keys_b])
    shared = len(both) - len(np.unique(both, axis=0))
    return shared / min(len(keys_a), len(keys_b))


def structure_points(points: np.ndarray, voxel_size: float, max_normal_z: float) -> np.ndarray:
    """The points of an (N, 3) cloud voxelised at voxel_size (m, z up) whose local normal (fitted to the
    neighbours within 3 voxels) has a vertical component below max_normal_z: (S, 3), a subset."""
    import open3d as o3d

    cloud = _cloud(points)
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=3 * voxel_size, max_nn=20))
    return points[np.abs(np.asarray(cloud.normals)[:, 2]) < max_normal_z]


@contextmanager
def open3d_threads(count: int) -> Iterator[None]:
    """Within the block Open3D (process-wide) uses at most `count` threads; 0: as many as it likes."""
    import open3d as o3d

    previous = o3d.utility.get_max_threads()
    o3d.utility.set_max_threads(count)
    try:
        yield
    finally:
        o3d.utility.set_max_threads(previous)


@dataclass
class Registration:
    """An ICP result: transform (4x4 T_target<-source), fitness (fraction of source points with a target
    point within the correspondence distance), rmse (RMSE of those correspondences, m)."""

    transform: np.ndarray
    fitness: float
    rmse: float


def register(
    source: np.ndarray,
    target: np.ndarray,
    initial: np.ndarray,
    voxel_size: float,
    max_distance: float,
    max_iterations: int,
    num_threads: int,
) -> Registration:
    """Point-to-plane ICP (Open3D, on `num_threads` threads, 0: all) of `source` onto `target`, (N, 3)
    clouds voxelised at voxel_size (m), correspondences up to max_distance (m) apart.

    initial: 4x4 guess of T_target<-source.
    """
    import open3d as o3d

    with open3d_threads(num_threads):
        target_cloud = _cloud(target)
        target_cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=3 * voxel_size, max_nn=20))
        result = o3d.pipelines.registration.registration_icp(
            _cloud(source),
            target_cloud,
            max_distance,
            np.asarray(initial, dtype=np.float64),
            o3d.pipelines.registration.TransformationEstimationPointToPlane(),
            o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=max_iterations),
        )
    return Registration(
        np.asarray(result.transformation).copy(), float(result.fitness), float(result.inlier_rmse)
    )


def verify_maps(
    reference: LocalMap, query: LocalMap, initial: np.ndarray, config: LoopClosureConfig
) -> tuple[Registration, float, float]:
    """Register two local maps whole and score the result.

    initial: 4x4 guess of T_query<-reference (anchor frames). Returns the registration (T_query<-reference),
    the voxel overlap and the structure overlap after alignment.
    """
    registration = register(
        reference.points,
        query.points,
        initial,
        config.verify_voxel_size,
        config.icp_max_distance,
        config.icp_max_iterations,
        config.num_threads,
    )
    size = config.verify_voxel_size
    overlap = voxel_overlap(_transformed(reference.points, registration.transform), query.points, size)
    structure = voxel_overlap(
        _transformed(reference.structure, registration.transform), query.structure, size
    )
    return registration, overlap, structure


def meeting_pairs(
    reference: LocalMap, query: LocalMap, transform: np.ndarray, config: LoopClosureConfig
) -> list[tuple[int, int]]:
    """Where two aligned maps' drives meet: pairs (index into reference.keyscans, into query.keyscans).

    transform: T_query<-reference. Kept query scans whose nearest kept reference scan lies within
    pair_max_distance are taken, one every closure_spacing metres of the query drive; if none is that
    near, the nearest pair.
    """
    reference_xyz = _transformed(reference.poses[reference.keyscans, :3, 3], transform)
    query_xyz = query.poses[query.keyscans, :3, 3]
    distances = np.linalg.norm(query_xyz[:, None, :] - reference_xyz[None, :, :], axis=2)
    nearest = distances.argmin(axis=1)
    nearest_distance = distances[np.arange(len(query_xyz)), nearest]
    travelled = query.travelled[query.keyscans]
    pairs: list[tuple[int, int]] = []
    last = -np.inf
    for q in np.flatnonzero(nearest_distance < config.pair_max_distance):
        if travelled[q] - last >= config.closure_spacing:
            pairs.append((int(nearest[q]), int(q)))
            last = travelled[q]
    if not pairs:
        q = int(nearest_distance.argmin())
        pairs.append((int(nearest[q]), q))
    return pairs


def scan_constraint(
    reference: LocalMap,
    query: LocalMap,
    transform: np.ndarray,
    pair: tuple[int, int],
    config: LoopClosureConfig,
) -> tuple[int, int, Registration]:
    """Register one pair of kept scans directly, starting from the maps' alignment.

    transform: T_query<-reference of the whole maps. Returns (reference frame, query frame, the scans'
    registration: T_reference_scan<-query_scan).
    """
    r, q = reference.keyscans[pair[0]], query.keyscans[pair[1]]
    initial = np.linalg.inv(reference.poses[r]) @ np.linalg.inv(transform) @ query.poses[q]
    registration = register(
        query.scans[pair[1]],
        reference.scans[pair[0]],
        initial,
        config.scan_voxel_size,
        config.scan_icp_max_distance,
        config.icp_max_iterations,
        config.num_threads,
    )
    return int(reference.frames[r]), int(query.frames[q]), registration


def proximity_candidates(maps: list[LocalMap], config: LoopClosureConfig) -> list[Candidate]:
    """The earlier maps the last map of `maps` comes back near, by the odometry, oldest first.

    An earlier map qualifies when it ends at least proximity_min_travel metres of driving before the last
    map begins and one of its kept scans lies within proximity_radius (m, world frame) of one of the last
    map's; the initial alignment is the odometry's, T_query<-reference = anchor_query^-1 @ anchor_reference.
    """
    query_id = len(maps) - 1
    query = maps[query_id]
    query_xyz = query.keyscan_positions()
    candidates = []
    for reference_id, reference in enumerate(maps[:query_id]):
        if reference.travelled[-1] > query.travelled[0] - config.proximity_min_travel:
            break
        reference_xyz = reference.keyscan_positions()
        gap = np.linalg.norm(query_xyz[:, None, :] - reference_xyz[None, :, :], axis=2).min()
        if gap <= config.proximity_radius:
            initial = np.linalg.inv(query.anchor) @ reference.anchor
            candidates.append(Candidate(reference_id, query_id, initial, "proximity", None))
    return candidates


class LoopDetector:
    """Builds local maps from registered scans and finds verified loop closures between them (streaming).

    Feed every scan with `add_frame` in order; call `finish` after the last one. Kept: the voxelised local
    maps, the scans' odometry poses and one voxelised scan every keyscan_distance metres, never all scans.
    """

    def __init__(self, config: LoopClosureConfig) -> None:
        from map_closures.map_closures import MapClosures
        from map_closures.voxel_map import VoxelMap

        self.config = config
        self._closures = MapClosures(config.map_closures)
        self.maps: list[LocalMap] = []
        self._map = VoxelMap(config.map_closures.density_map_resolution, config.map_max_range)
        self._anchor: np.ndarray | None = None
        self._frames: list[int] = []
        self._poses: list[np.ndarray] = []
        self._travelled: list[float] = []
        self._keyscans: list[int] = []
        self._scans: list[np.ndarray] = []
        self._last_position: np.ndarray | None = None
        self._last_keyframe: np.ndarray | None = None
        self._last_keyscan: np.ndarray | None = None
        self._distance = 0.0
        self._map_start = 0.0

    def add_frame(self, frame: int, pose: np.ndarray, points: np.ndarray) -> list[LoopClosure]:
        """Add one registered scan: its index, pose (4x4 sensor -> world) and points ((N, 3) m, sensor frame).

        Returns the loop closures (accepted and rejected) when this scan completes a local map.
        """
        if self._anchor is None:
            self._anchor = pose.copy()
        position = pose[:3, 3].copy()
        if self._last_position is not None:
            self._distance += float(np.linalg.norm(position - self._last_position))
        self._last_position = position
        relative = np.linalg.inv(self._anchor) @ pose
        if (
            self._last_keyscan is None
            or np.linalg.norm(position - self._last_keyscan) >= self.config.keyscan_distance
        ):
            self._keyscans.append(len(self._frames))
            self._scans.append(_voxelised(points, self.config.scan_voxel_size).astype(np.float32))
            self._last_keyscan = position
        self._frames.append(frame)
        self._poses.append(relative)
        self._travelled.append(self._distance)
        if (
            self._last_keyframe is None
            or np.linalg.norm(position - self._last_keyframe) >= self.config.keyframe_distance
        ):
            self._map.integrate_frame(points, relative)
            self._last_keyframe = position
        if self._distance - self._map_start < self.config.map_distance:
            return []
        return self._complete_map()

    def finish(self) -> list[LoopClosure]:
        """Complete the last (partial) local map and return its loop closures."""
        if self._anchor is None:
            return []
        return self._complete_map()

    def _complete_map(self) -> list[LoopClosure]:
        assert self._anchor is not None
        points = self._map.point_cloud()
        map_id = len(self.maps)
        with seeded_ransac(self.config.seed + map_id):
            found = self._closures.get_closures(map_id, points)
        voxelised = _voxelised(points, self.config.verify_voxel_size)
        self.maps.append(
            LocalMap(
                points=voxelised,
                structure=structure_points(
                    voxelised, self.config.verify_voxel_size, self.config.structure_normal_z
                ),
                anchor=self._anchor,
                frames=np.array(self._frames),
                poses=np.stack(self._poses),
                travelled=np.array(self._travelled),
                keyscans=np.array(self._keyscans),
                scans=self._scans,
            )
        )
        self._map.clear()
        self._anchor = None
        self._frames, self._poses, self._travelled, self._keyscans, self._scans = [], [], [], [], []
        self._last_keyframe = self._last_keyscan = None
        self._map_start = self._distance
        # MapClosures names the earlier map of a pair its source and the new one its target.
        descriptor = [
            Candidate(
                int(c.source_id),
                int(c.target_id),
                np.asarray(c.pose),
                "map-closures",
                int(c.number_of_inliers),
            )
            for c in found
            if c.number_of_inliers >= self.config.map_closures.inliers_threshold
        ]
        sources = {"proximity": proximity_candidates(self.maps, self.config), "map-closures": descriptor}
        closures: list[LoopClosure] = []
        closed: set[int] = set()
        constrained: set[int] = set()
        for source in self.config.candidates:
            for candidate in sources[source]:
                if candidate.reference_id in closed:
                    continue
                verified = self._verify(candidate)
                if any(closure.accepted for closure in verified):
                    closed.add(candidate.reference_id)
                    verified = [c for c in verified if c.query_frame not in constrained]
                    constrained.update(c.query_frame for c in verified)
                closures += verified
        return closures

    def _verify(self, candidate: Candidate) -> list[LoopClosure]:
        reference, query = self.maps[candidate.reference_id], self.maps[candidate.query_id]
        maps, overlap, structure = verify_maps(reference, query, candidate.initial, self.config)
        maps_agree = (
            maps.fitness >= self.config.min_fitness
            and overlap >= self.config.min_overlap
            and structure >= self.config.min_structure_overlap
        )
        closures = []
        for pair in meeting_pairs(reference, query, maps.transform, self.config):
            reference_frame, query_frame, scans = scan_constraint(
                reference, query, maps.transform, pair, self.config
            )
            closures.append(
                LoopClosure(
                    query_frame=query_frame,
                    reference_frame=reference_frame,
                    relative_pose=scans.transform,
                    source=candidate.source,
                    inliers=candidate.inliers,
                    fitness=maps.fitness,
                    overlap=overlap,
                    structure_overlap=structure,
                    rmse=maps.rmse,
                    accepted=maps_agree and scans.fitness >= self.config.min_fitness,
                    query_map=candidate.query_id,
                    reference_map=candidate.reference_id,
                    scan_fitness=scans.fitness,
                )
            )
            if not maps_agree:
                break
        return closures
