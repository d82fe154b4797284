"""The odometry interface every SLAM backend implements, the sensor layout it is handed, and its failures.

A backend registers scans one at a time and gives each one's pose: a 4x4 float64 LiDAR pose (sensor ->
world, metres; in any world frame: run_slam takes the poses relative to the first one), and the scan as it
registered it ((M, 3) float64 metres, sensor frame), which the loop closure and the cleaned map build on. The
pairs come in scan order, each when it is ready: a backend working on a scan while the caller reads the next
(evalio's pipelines) gives each one a scan late, and one that can only run over the whole sequence at once (a
user's own program, slameval.slam.external) returns None per scan; `finish` gives the pairs still due. The
loop closure and the pose graph (slameval.slam.slam) need nothing else, so they work on top of any backend.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from scanio.scan import Scan


class BackendFailure(RuntimeError):
    """A backend that diverged, returned a non-finite pose, crashed or hung; the message is one line naming
    the backend and the frame."""


@dataclass(frozen=True)
class SensorLayout:
    """What a backend that wants organised scans needs to know of the sensor.

    preset: the sensor preset (scanio.scan.SENSOR_PRESETS), whose beam angles infer a scan's rings when it
    does not carry them. rows: beams (row 0 = the top beam, Scan.rings' convention). columns: azimuth bins
    per revolution.
    rate_hz: revolutions per second (the sweep lasts 1 / rate_hz s). min_range, max_range: metres, the crop
    every backend applies. motion_distorted: the scans are a sweep that still needs deskewing (each point's
    time within it: Scan.times, or from its azimuth, scanio.scan.sweep_times); False: instantaneous or
    already motion-compensated scans, every point at the scan's time."""

    preset: str
    rows: int
    columns: int
    rate_hz: float
    min_range: float
    max_range: float
    motion_distorted: bool

    @property
    def sweep_s(self) -> float:
        """The duration of one sweep, seconds."""
        return 1.0 / self.rate_hz


class OdometryBackend(ABC):
    """One LiDAR odometry system. Subclasses set `name` (the config's slam.odometry.backend) and, when they
    take parameters, `Params` (a pydantic model; the backend is built with an instance of it)."""

    name: ClassVar[str]
    Params: ClassVar[type | None] = None

    @abstractmethod
    def register(self, scan: Scan, stamp: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Register one scan taken at `stamp` (seconds, the end of its sweep; increasing). Returns the pose
        (4x4) and the scan as registered ((M, 3) float64, sensor frame) of the earliest scan not given yet,
        this one's or an earlier one's, or None when none is ready (then `finish` gives it)."""

    def finish(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """The (pose, registered scan) of every scan `register` has not given yet, in order."""
        return iter(())

    def close(self) -> None:  # noqa: B027 - most backends hold nothing to release
        """Release what the backend holds (processes, temporary files)."""

    @abstractmethod
    def version(self) -> str:
        """The version of the odometry code (a package's version, or a hash of a program's own files)."""

    def record(self) -> dict[str, Any]:
        """What a run records of the backend: its name and version (config.json, metrics.json)."""
        return {"name": self.name, "version": self.version()}


def check_pose(
    backend: str, frame: int, pose: np.ndarray, previous: np.ndarray | None, max_step: float
) -> None:
    """BackendFailure naming `backend` and `frame` when `pose` is not a finite rigid transform, or moved
    more than `max_step` metres from `previous` (the backend diverged)."""
    if pose.shape != (4, 4) or not np.isfinite(pose).all():
        raise BackendFailure(f"{backend}: a non-finite pose at frame {frame}")
    if previous is not None:
        step = float(np.linalg.norm(pose[:3, 3] - previous[:3, 3]))
        if step > max_step:
            raise BackendFailure(
                f"{backend}: diverged at frame {frame} (moved {step:.1f} m in one scan, more than "
                f"slam.odometry.max_step_m = {max_step:g} m)"
            )


def cropped(points: np.ndarray, min_range: float, max_range: float) -> np.ndarray:
    """(M, 3) float64: the points within [min_range, max_range] metres of the sensor."""
    points = np.asarray(points, dtype=np.float64)
    distance = np.linalg.norm(points, axis=1)
    return points[(distance >= min_range) & (distance <= max_range)]


# Installed packages offer backends under this entry point group: `name = "package.module:Class"`, a
# subclass of OdometryBackend built as Class(Class.Params(**slam.odometry.options), layout).
ENTRY_POINT_GROUP = "slameval.odometry_backends"
BUILT_IN = ("kiss-icp", "genz-icp", "mad-icp", "ct-icp", "loam", "form", "external")


def installed_backends() -> dict[str, Any]:
    """The entry points of the installed backends, by name."""
    from importlib.metadata import entry_points

    return {entry.name: entry for entry in entry_points(group=ENTRY_POINT_GROUP)}


def check_backend_name(name: str) -> str:
    """`name` when it names a built-in or installed backend or is 'package.module:Class' (imported when the
    run starts); ValueError listing them otherwise."""
    if name in BUILT_IN or ":" in name:
        return name
    installed = installed_backends()
    if name not in installed:
        known = ", ".join([*BUILT_IN, *sorted(installed)])
        raise ValueError(
            f"unknown odometry backend {name!r} (known: {known}; or package.module:Class, a subclass of "
            "slameval.slam.OdometryBackend)"
        )
    return name
