"""LiDAR odometry: KISS-ICP (package kiss-icp), one scan at a time."""

from __future__ import annotations

import numpy as np
from kiss_icp.config import KISSConfig, load_config
from kiss_icp.kiss_icp import KissICP
from pydantic import BaseModel, Field

from scanio.scan import sweep_times


class OdometryConfig(BaseModel):
    """KISS-ICP settings, taken from the sensor."""

    max_range: float = Field(
        100.0, gt=0, description="Points farther than this from the sensor are dropped (m)."
    )
    min_range: float = Field(0.0, ge=0, description="Points nearer than this to the sensor are dropped (m).")
    voxel_size: float | None = Field(
        None, gt=0, description="Local-map voxel size (m); None: max_range / 100, as KISS-ICP chooses."
    )
    deskew: bool | None = Field(
        None,
        description="Motion-compensate each scan (KISS-ICP's constant-velocity deskewing) with its per-point "
        "times, or with times from each point's azimuth when the scan has none (scanio.scan."
        "sweep_times, KISS-ICP's KITTI-raw convention). None: on for sequences whose metadata says the "
        "scans are motion-distorted (SimTown from version 7), off otherwise (KITTI odometry's scans come "
        "motion-compensated).",
    )
    max_points_per_voxel: int = Field(20, ge=1, description="Points kept per local-map voxel.")
    initial_threshold: float = Field(2.0, gt=0, description="Initial ICP correspondence threshold (m).")
    min_motion: float = Field(
        0.1, ge=0, description="Motion below which a frame does not update the adaptive threshold (m)."
    )
    max_iterations: int = Field(500, ge=1, description="ICP iterations per scan at most.")
    convergence: float = Field(1e-4, gt=0, description="ICP stops when the update is below this (m / rad).")
    num_threads: int = Field(
        1,
        ge=0,
        description="Threads for KISS-ICP's registration. 1 (default): two identical runs write identical "
        "bytes; 0: all cores, whose sums come in varying order (poses differ at 1e-14 m run to run). "
        "KISS-ICP applies the first value a process uses to the whole process.",
    )


def kiss_config(config: OdometryConfig) -> KISSConfig:
    """The KISSConfig for `config` (built through load_config, which fills defaults KISSConfig() lacks)."""
    kiss = load_config(None)
    kiss.data.max_range = config.max_range
    kiss.data.min_range = config.min_range
    kiss.data.deskew = bool(config.deskew)
    kiss.mapping.voxel_size = config.voxel_size if config.voxel_size is not None else config.max_range / 100.0
    kiss.mapping.max_points_per_voxel = config.max_points_per_voxel
    kiss.adaptive_threshold.initial_threshold = config.initial_threshold
    kiss.adaptive_threshold.min_motion_th = config.min_motion
    kiss.registration.max_num_iterations = config.max_iterations
    kiss.registration.convergence_criterion = config.convergence
    kiss.registration.max_num_threads = config.num_threads
    return kiss


# The num_threads of this process's first KissICP: KISS-ICP sets TBB's thread limit once per process (a
# static tbb::global_control), so a later, different value would be silently ignored.
_process_threads: dict[str, int] = {}


class Odometry:
    """KISS-ICP odometry. Poses are 4x4 float64 LiDAR poses in the first scan's frame (pose 0 = identity).

    ValueError when `config.num_threads` differs from the one this process's first Odometry used."""

    def __init__(self, config: OdometryConfig) -> None:
        first = _process_threads.setdefault("num_threads", config.num_threads)
        if config.num_threads != first:
            raise ValueError(
                f"num_threads={config.num_threads}: KISS-ICP runs with num_threads={first} in this process "
                "(it keeps the first value a process uses); use a new process"
            )
        self.config = config
        self._kiss = KissICP(kiss_config(config))
        self._no_times = np.empty(0, dtype=np.float64)

    @property
    def voxel_size(self) -> float:
        """The local-map voxel size in use (m)."""
        return float(self._kiss.config.mapping.voxel_size)

    def register(self, points: np.ndarray, times: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Register one scan.

        points: (N, 3) metres, sensor frame. times: (N,) per-point time in [0, 1] or None (then, when
        deskewing, from the azimuths). Returns the scan's pose (4x4 float64, sensor -> world, at the end of
        the sweep when deskewing) and the scan as registered: (M, 3) float64, sensor frame, deskewed when
        deskewing, cropped to [min_range, max_range].
        """
        points = np.asarray(points, dtype=np.float64)
        if not self.config.deskew:
            stamps = self._no_times
        else:
            stamps = sweep_times(points) if times is None else np.asarray(times, dtype=np.float64)
        frame, _ = self._kiss.register_frame(points, stamps)
        return self._kiss.last_pose.copy(), frame
