"""LiDAR odometry: KISS-ICP (package kiss-icp), one scan at a time."""

from __future__ import annotations

import numpy as np
from kiss_icp.config import KISSConfig
from kiss_icp.config.config import DataConfig, RegistrationConfig
from kiss_icp.kiss_icp import KissICP
from pydantic import Field

from scanio.scan import sweep_times


class OdometryData(DataConfig):
    """KISS-ICP's DataConfig (max_range, min_range in m), with deskew also left open to the sequence."""

    deskew: bool | None = Field(  # type: ignore[assignment]
        None,
        description="Motion-compensate each scan (KISS-ICP's constant-velocity deskewing) with its per-point "
        "times, or with times from each point's azimuth when the scan has none (scanio.scan."
        "sweep_times, KISS-ICP's KITTI-raw convention). null: on for sequences whose metadata says the "
        "scans are motion-distorted (SimTown from version 7), off otherwise (KITTI odometry's scans come "
        "motion-compensated). A run that differs from the sequence's need is named ...-deskew / "
        "...-no-deskew.",
    )


class OdometryConfig(KISSConfig):
    """KISS-ICP's own configuration tree (kiss_icp.config.KISSConfig: data, registration, mapping,
    adaptive_threshold; a kiss-icp YAML file's content fits here), with two defaults of slameval's.

    data.deskew: null, decided per sequence (OdometryData). registration.max_num_threads: 1, so that two
    identical runs write identical bytes (0: all cores, whose sums come in varying order: poses differ at
    1e-14 m run to run); KISS-ICP applies the first value a process uses to the whole process.
    mapping.voxel_size null: max_range / 100, as KISS-ICP's load_config chooses. out_dir is
    kiss_icp_pipeline's and unused here."""

    data: OdometryData = Field(default_factory=OdometryData)
    registration: RegistrationConfig = Field(default_factory=lambda: RegistrationConfig(max_num_threads=1))


def kiss_config(config: OdometryConfig, deskew: bool) -> KISSConfig:
    """The KISSConfig KissICP runs with: `config` with deskewing decided and the voxel size filled in (as
    load_config fills it)."""
    kiss = KISSConfig.model_validate(config.model_dump(exclude={"data": {"deskew"}}))
    kiss.data.deskew = deskew
    if kiss.mapping.voxel_size is None:
        kiss.mapping.voxel_size = kiss.data.max_range / 100.0
    return kiss


# The num_threads of this process's first KissICP: KISS-ICP sets TBB's thread limit once per process (a
# static tbb::global_control), so a later, different value would be silently ignored.
_process_threads: dict[str, int] = {}


class Odometry:
    """KISS-ICP odometry. Poses are 4x4 float64 LiDAR poses in the first scan's frame (pose 0 = identity).

    ValueError when `config.registration.max_num_threads` differs from the one this process's first
    Odometry used."""

    def __init__(self, config: OdometryConfig) -> None:
        threads = config.registration.max_num_threads
        first = _process_threads.setdefault("num_threads", threads)
        if threads != first:
            raise ValueError(
                f"num_threads={threads}: KISS-ICP runs with num_threads={first} in this process "
                "(it keeps the first value a process uses); use a new process"
            )
        self.config = config
        self.deskew = bool(config.data.deskew)
        self._kiss = KissICP(kiss_config(config, self.deskew))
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
        if not self.deskew:
            stamps = self._no_times
        else:
            stamps = sweep_times(points) if times is None else np.asarray(times, dtype=np.float64)
        frame, _ = self._kiss.register_frame(points, stamps)
        return self._kiss.last_pose.copy(), frame
