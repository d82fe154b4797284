"""The streaming SLAM run: odometry (any backend, slameval.slam.backend), loop closures between local maps, a
GTSAM pose graph."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np
from pydantic import BaseModel, Field

from scanio.scan import Scan
from slameval.slam.backend import OdometryBackend, SensorLayout
from slameval.slam.graph import PoseGraphConfig, optimize_pose_graph
from slameval.slam.loops import LoopClosure, LoopClosureConfig, LoopDetector
from slameval.slam.odometry import OdometryConfig
from slameval.slam.registry import make_odometry

# The layout of a KITTI-like HDL-64E scan at 10 Hz: what run_slam assumes when it is given none.
DEFAULT_LAYOUT = SensorLayout(
    preset="hdl64",
    rows=64,
    columns=2048,
    rate_hz=10.0,
    min_range=0.0,
    max_range=100.0,
    motion_distorted=False,
)


class SlamConfig(BaseModel):
    """The whole SLAM backend: odometry, loop closure, pose graph."""

    odometry: OdometryConfig = Field(
        default_factory=OdometryConfig,
        description="The odometry backend (kiss-icp by default) and the parameters of each: KISS-ICP's "
        "configuration tree (kiss_icp.config.KISSConfig; out_dir unused; data.deskew null: per sequence, "
        "registration.max_num_threads 1: repeatable runs), then one group per other backend.",
    )
    loops: LoopClosureConfig = Field(
        default_factory=LoopClosureConfig, description="Loop-closure detection, verification, constraints."
    )
    graph: PoseGraphConfig = Field(
        default_factory=PoseGraphConfig, description="The GTSAM pose graph's noise models and robust kernel."
    )


@dataclass
class SlamResult:
    """What a SLAM run estimated.

    odometry_poses, poses: (n, 4, 4) float64 LiDAR poses (sensor -> world, world = the first scan's frame);
    `poses` after the pose graph, equal to `odometry_poses` when no closure was accepted or loops are off.
    closures: every loop closure measured, accepted or not (see LoopClosure). timings: seconds spent per
    stage ("odometry", "loops", "graph", "total") and "frames_per_second".
    """

    odometry_poses: np.ndarray
    poses: np.ndarray
    closures: list[LoopClosure] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def accepted_closures(self) -> list[LoopClosure]:
        """The closures that entered the pose graph."""
        return [closure for closure in self.closures if closure.accepted]


def _registered(
    odometry: OdometryBackend,
    scans: Iterable[Scan],
    stamps: Sequence[float] | None,
    sweep_s: float,
    timings: dict[str, float],
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """(pose, registered scan) per scan, in order, the backend's time added to timings["odometry"]."""
    for index, scan in enumerate(scans):
        tick = time.perf_counter()
        registered = odometry.register(scan, index * sweep_s if stamps is None else float(stamps[index]))
        timings["odometry"] += time.perf_counter() - tick
        if registered is not None:
            yield registered
    tick = time.perf_counter()
    for registered in odometry.finish():
        timings["odometry"] += time.perf_counter() - tick
        yield registered
        tick = time.perf_counter()


def _from_first(
    registered: Iterator[tuple[np.ndarray, np.ndarray]],
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """The poses relative to the first one (pose 0 = identity), whatever world frame the backend uses; a
    first pose that is the identity already (KISS-ICP's) leaves every pose's bytes as they are."""
    inverse: np.ndarray | None = None
    for index, (pose, frame) in enumerate(registered):
        if index == 0 and not np.array_equal(pose, np.eye(4)):
            inverse = np.linalg.inv(pose)
        yield (pose if inverse is None else inverse @ pose), frame


def run_slam(
    scans: Iterable[Scan],
    config: SlamConfig,
    on_frame: Callable[[int, np.ndarray, np.ndarray], None] | None = None,
    layout: SensorLayout | None = None,
    stamps: Sequence[float] | None = None,
) -> SlamResult:
    """Run SLAM over `scans`, consumed one at a time (raw scans are not kept: see LoopDetector).

    Each scan is registered by the odometry backend (config.odometry.backend; config.odometry.data.deskew
    decided, not None) built for `layout` (None: DEFAULT_LAYOUT), at its stamp (seconds, the end of its
    sweep; None: one sweep apart); when loops are enabled it also goes into the current local map, and
    every completed local map is matched against the earlier ones. The pose graph is optimised once, at the
    end, if any closure was accepted. `on_frame(i, pose, frame)` is called after frame i with its odometry
    pose (4x4) and the scan as the backend registered it ((M, 3) metres, sensor frame; deskewed by
    KISS-ICP). BackendFailure (one line naming the backend and the frame) when the backend fails.
    """
    start = time.perf_counter()
    layout = DEFAULT_LAYOUT if layout is None else layout
    odometry = make_odometry(config.odometry, layout)
    detector = LoopDetector(config.loops) if config.loops.enabled else None
    poses: list[np.ndarray] = []
    closures: list[LoopClosure] = []
    timings = {"odometry": 0.0, "loops": 0.0, "graph": 0.0}
    try:
        registered = _from_first(_registered(odometry, scans, stamps, layout.sweep_s, timings))
        for index, (pose, frame) in enumerate(registered):
            poses.append(pose)
            if detector is not None:
                tick = time.perf_counter()
                closures += detector.add_frame(index, pose, frame)
                timings["loops"] += time.perf_counter() - tick
            if on_frame is not None:
                on_frame(index, pose, frame)
    finally:
        odometry.close()
    if detector is not None:
        tick = time.perf_counter()
        closures += detector.finish()
        timings["loops"] += time.perf_counter() - tick
    odometry_poses = np.stack(poses) if poses else np.empty((0, 4, 4))
    tick = time.perf_counter()
    edges = [(c.reference_frame, c.query_frame, c.relative_pose) for c in closures if c.accepted]
    optimised = optimize_pose_graph(odometry_poses, edges, config.graph)
    timings["graph"] = time.perf_counter() - tick
    timings["total"] = time.perf_counter() - start
    timings["frames_per_second"] = len(poses) / timings["total"] if timings["total"] > 0 else 0.0
    return SlamResult(odometry_poses=odometry_poses, poses=optimised, closures=closures, timings=timings)
