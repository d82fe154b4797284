"""What every scan source gives a run: the `ScanSequence` interface, and the part the single-sequence sources
(a folder of scans, a bag) share.

Frames: scans are in the LiDAR frame (metres); poses are LiDAR poses T_world_lidar, (n, 4, 4) float64, in
the source's world frame; `Tr` is the LiDAR -> camera transform the KITTI-format trajectory files are written
in (identity for a source without a camera, so those files are then in the LiDAR frame too).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterator
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from scanio.errors import InputError, counted
from scanio.kitti import MIN_SCAN_POINTS
from scanio.plausibility import check_plausible
from scanio.scan import Scan


@runtime_checkable
class ScanSequence(Protocol):
    """A sequence of scans read one at a time, with what the source knows about them.

    seq: the id a run is filed under. path: where it was read from (for messages and records).
    poses: (n, 4, 4) LiDAR poses, or None without ground truth. times: (n,) seconds, increasing, or None.
    Tr: (4, 4) LiDAR -> camera. has_labels: every scan carries SemanticKITTI labels. metadata: the source's
    description (metadata.json for the KITTI layout), recorded with each run. sensor_preset: one of
    scanio.scan.SENSOR_PRESETS. KittiSequence satisfies it as it is.
    """

    seq: str
    path: Path
    poses: np.ndarray | None
    times: np.ndarray | None
    Tr: np.ndarray
    has_labels: bool
    metadata: dict | None
    sensor_preset: str

    @property
    def motion_distorted(self) -> bool:
        """Whether the scans still need deskewing (a sweeping sensor's, not motion-compensated)."""
        ...

    def __len__(self) -> int: ...

    def __getitem__(self, i: int) -> Scan: ...

    def __iter__(self) -> Iterator[Scan]: ...

    def static(self) -> ScanSequence | None:
        """The static counterpart of every scan at the same pose (SimTown's), or None."""
        ...

    def frame_location(self, i: int) -> str:
        """Where scan i is read from, for messages: its file, or the bag, topic and message."""
        ...


def finite_scan(points: np.ndarray, intensity: np.ndarray, where: str) -> Scan:
    """A Scan of the points with finite coordinates (an organised cloud's no-return cells are NaN), points
    (N, 3) float32 metres and intensity (N,) float32 as stored; InputError naming `where` when fewer than
    MIN_SCAN_POINTS remain (an empty or truncated scan gives odometry nothing to register) or for values no
    LiDAR measures (scanio.plausibility)."""
    finite = np.isfinite(points).all(axis=1)
    count = int(finite.sum())
    if count < MIN_SCAN_POINTS:
        raise InputError(
            f"{where}: {counted(count, 'point')} with finite coordinates, fewer than the {MIN_SCAN_POINTS} "
            f"a scan needs{' (an empty scan)' if count == 0 else ''}"
        )
    intensity = np.nan_to_num(intensity[finite], nan=0.0, posinf=0.0, neginf=0.0)
    check_plausible(points[finite], intensity, where)
    return Scan(
        points=np.ascontiguousarray(points[finite], dtype=np.float32),
        intensity=np.ascontiguousarray(intensity, dtype=np.float32),
    )


class SingleSequence(ABC):
    """A source that is one sequence (a folder of scans, a bag): named after its folder or file, without
    labels, static counterparts or camera (Tr = identity), its scans motion-compensated unless the run says
    --deskew, its sensor KITTI's HDL-64E unless the run names another (--sensor).

    Subclasses set `path`, `poses`, `times` and `metadata` and read scan i in `_read`."""

    Tr = np.eye(4)
    has_labels = False
    sensor_preset = "hdl64"
    motion_distorted = False

    def __init__(self, path: Path, seq: str) -> None:
        self.path = Path(path)
        self.seq = seq
        self.poses: np.ndarray | None = None
        self.times: np.ndarray | None = None
        self.metadata: dict | None = None

    @abstractmethod
    def __len__(self) -> int: ...

    @abstractmethod
    def _read(self, i: int) -> Scan:
        """Scan i, 0 <= i < len(self)."""

    @abstractmethod
    def frame_location(self, i: int) -> str: ...

    def __getitem__(self, i: int) -> Scan:
        """Scan i (points and intensity), validated as it is read."""
        if not -len(self) <= i < len(self):
            raise IndexError(f"scan {i} out of range for {len(self)} scans")
        return self._read(i % len(self))

    def __iter__(self) -> Iterator[Scan]:
        return (self[i] for i in range(len(self)))

    def static(self) -> None:
        """None: a recorded source has no static counterparts."""
        return None
