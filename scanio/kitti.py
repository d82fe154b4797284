"""KITTI odometry + SemanticKITTI on disk: read and write scans, labels, calibration, times and poses.

Layout (as the KITTI odometry benchmark and SemanticKITTI lay it out):

    ROOT/sequences/NN/velodyne/000000.bin    float32 x y z reflectance per point (metres, LiDAR frame)
    ROOT/sequences/NN/labels/000000.label    uint32 per point: low 16 bits class, high 16 bits instance
    ROOT/sequences/NN/calib.txt              P0..P3 (3x4 camera projections) and Tr (velodyne -> camera)
    ROOT/sequences/NN/times.txt              one timestamp per scan, seconds
    ROOT/poses/NN.txt                        one 3x4 row-major pose per scan, left-camera frame

SimTown adds `velodyne_static/` (+ `labels_static/`): the static counterpart of each scan at the same pose,
and `metadata.json` (generator and version). Poses in memory are always LiDAR-frame 4x4 float64
(T_world_lidar, world = the first camera frame conjugated into the LiDAR frame): inv(Tr) @ T_cam @ Tr.

Text precision: poses and times are written with Python's shortest round-trip float repr, so a written
float64 reads back bit-identically; LiDAR-frame poses pass through the camera-frame conversion and come back
within about 1e-12 (metres / rotation entries). Scans and labels are binary and round-trip bit-identically.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import AbstractContextManager
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from scanio.atomic_files import atomic_file, staged_dir
from scanio.errors import InputError, counted
from scanio.plausibility import check_plausible
from scanio.scan import SENSOR_PRESETS, Scan, unknown_sensor

SCAN_DIR = "velodyne"
STATIC_SCAN_DIR = "velodyne_static"
CALIB_FILE = "calib.txt"
TIMES_FILE = "times.txt"
METADATA_FILE = "metadata.json"

# How far a pose's or Tr's rotation may be from orthonormal (max |R^T R - I| entry, |det R - 1|): KITTI
# writes 6-12 significant digits (errors ~1e-6); a scaled or sheared matrix is off by 1e-2 and more.
ROTATION_TOLERANCE = 1e-3

# Nominal rectified pinhole camera (KITTI sequence 00's left grey camera intrinsics), written as P0..P3 so
# that KITTI tools that expect all four projection lines (e.g. pykitti) can read our calib.txt.
NOMINAL_PROJECTION = np.array(
    [[718.856, 0.0, 607.1928, 0.0], [0.0, 718.856, 185.2157, 0.0], [0.0, 0.0, 1.0, 0.0]], dtype=np.float64
)


def label_dir_name(velodyne: str) -> str:
    """The label folder that goes with a scan folder: velodyne -> labels, velodyne_static -> labels_static."""
    return velodyne.replace("velodyne", "labels")


def frame_name(index: int) -> str:
    """The 6-digit zero-padded file stem KITTI uses for frame `index` (0 -> "000000")."""
    return f"{index:06d}"


def _fmt(values: np.ndarray) -> str:
    """Floats as one space-separated line in shortest round-trip repr (float64 reads back exactly)."""
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _atomic_write(path: Path, data: bytes) -> None:
    """Write `data` to `path` through a temp file beside it and a rename."""
    with atomic_file(path) as tmp:
        tmp.write_bytes(data)


def _read_bytes(path: Path, what: str) -> bytes:
    try:
        return Path(path).read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: missing {what}") from None
    except OSError as err:
        raise InputError(f"{path}: cannot read {what} ({err.strerror})") from None


def _read_text(path: Path, what: str) -> str:
    try:
        return _read_bytes(path, what).decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{path}: {what} is not a text file") from None


def _data_line_numbers(path: Path) -> list[int]:
    """1-based numbers of the non-empty lines of a text file (the lines _parse_rows returns, in order)."""
    lines = _read_text(path, "text file").splitlines()
    return [n for n, line in enumerate(lines, start=1) if line.strip()]


def _parse_rows(path: Path, what: str, width: int) -> np.ndarray:
    """Non-empty lines of a text file of numbers as (n, width) float64; InputError on any bad line."""
    rows = []
    for lineno, line in enumerate(_read_text(path, what).splitlines(), start=1):
        if not line.strip():
            continue
        try:
            row = [float(tok) for tok in line.split()]
        except ValueError:
            raise InputError(f"{path}:{lineno}: {what} line is not numbers") from None
        if len(row) != width:
            raise InputError(f"{path}:{lineno}: expected {width} numbers per {what} line, found {len(row)}")
        if not np.all(np.isfinite(row)):
            raise InputError(f"{path}:{lineno}: NaN/inf in {what}")
        rows.append(row)
    return np.array(rows, dtype=np.float64).reshape(-1, width)


# --- scans and labels -------------------------------------------------------------------------------------


def _bin_point_count(path: Path, size: int) -> int:
    """Points in a .bin scan of `size` bytes; InputError when the size is not whole points."""
    if size % 16:
        raise InputError(
            f"{path}: size {size} bytes is not a multiple of 16 (float32 x y z reflectance per point)"
        )
    return size // 16


def read_bin(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """A KITTI .bin scan: points (N, 3) float32 metres in the LiDAR frame and intensity (N,) float32;
    InputError naming the file for NaN/inf or values no LiDAR measures (scanio.plausibility)."""
    raw = _read_bytes(path, "scan")
    _bin_point_count(path, len(raw))
    data = np.frombuffer(raw, dtype="<f4").reshape(-1, 4)
    finite = np.isfinite(data)
    if not finite.all():
        bad = int(np.count_nonzero(~finite.all(axis=1)))
        raise InputError(f"{path}: NaN/inf coordinates or reflectance in {bad} of {len(data)} points")
    check_plausible(data[:, :3], data[:, 3], str(path))
    return np.ascontiguousarray(data[:, :3], dtype=np.float32), np.ascontiguousarray(data[:, 3], np.float32)


def write_bin(path: Path, points: np.ndarray, intensity: np.ndarray) -> None:
    """Write points (N, 3) metres and intensity (N,) as a KITTI .bin (float32 little-endian x y z r)."""
    points = np.asarray(points)
    intensity = np.asarray(intensity)
    if points.ndim != 2 or points.shape[1] != 3 or intensity.shape != (points.shape[0],):
        raise ValueError(f"points must be (N, 3), intensity (N,); got {points.shape}, {intensity.shape}")
    data = np.empty((points.shape[0], 4), dtype="<f4")
    data[:, :3] = points
    data[:, 3] = intensity
    _atomic_write(path, data.tobytes())


def read_labels(path: Path, n_points: int | None = None) -> np.ndarray:
    """SemanticKITTI labels (N,) uint32 (low 16 bits class, high 16 instance); checks N == n_points."""
    raw = _read_bytes(path, "label file")
    if len(raw) % 4:
        raise InputError(f"{path}: size {len(raw)} bytes is not a multiple of 4 (one uint32 per point)")
    labels = np.frombuffer(raw, dtype="<u4").astype(np.uint32)
    if n_points is not None:
        _check_label_count(path, labels.shape[0], n_points)
    return labels


def _check_label_count(path: Path, labels: int, points: int) -> None:
    if labels != points:
        raise InputError(f"{path}: {labels} labels but the scan has {points} points")


def write_labels(path: Path, labels: np.ndarray) -> None:
    """Write SemanticKITTI labels (N,) as a .label file (uint32 little-endian)."""
    labels = np.asarray(labels)
    if labels.ndim != 1:
        raise ValueError(f"labels must be (N,), got {labels.shape}")
    _atomic_write(path, labels.astype("<u4").tobytes())


# --- calibration, times, poses ----------------------------------------------------------------------------


def read_calib(path: Path) -> np.ndarray:
    """Tr (4, 4) float64 from a KITTI odometry calib.txt: maps LiDAR-frame points into the camera frame."""
    values: dict[str, str] = {}
    for line in _read_text(path, "calib.txt").splitlines():
        key, sep, rest = line.partition(":")
        if sep:
            values[key.strip()] = rest
    if "Tr" not in values:
        raise InputError(f"{path}: no 'Tr:' line (velodyne -> camera transform)")
    try:
        numbers = [float(tok) for tok in values["Tr"].split()]
    except ValueError:
        raise InputError(f"{path}: 'Tr:' line is not numbers") from None
    if len(numbers) != 12 or not np.all(np.isfinite(numbers)):
        raise InputError(f"{path}: 'Tr:' needs 12 finite numbers (3x4 row-major), found {len(numbers)}")
    tr = np.eye(4)
    tr[:3, :4] = np.reshape(numbers, (3, 4))
    if _rotation_errors(tr[:3, :3]) > ROTATION_TOLERANCE:
        raise InputError(f"{path}: 'Tr:' rotation part is not a rotation ({_rotation_problem(tr[:3, :3])})")
    return tr


def write_calib(path: Path, tr: np.ndarray, projections: np.ndarray | None = None) -> None:
    """Write calib.txt: P0..P3 (3x4 each; default NOMINAL_PROJECTION for all four) and Tr (4x4 or 3x4)."""
    tr = np.asarray(tr, dtype=np.float64)
    p = np.broadcast_to(NOMINAL_PROJECTION, (4, 3, 4)) if projections is None else np.asarray(projections)
    if p.shape != (4, 3, 4) or tr.shape not in ((4, 4), (3, 4)):
        raise ValueError(f"projections must be (4, 3, 4) and Tr (4, 4), got {p.shape} and {tr.shape}")
    lines = [f"P{i}: {_fmt(p[i])}" for i in range(4)] + [f"Tr: {_fmt(tr[:3, :4])}"]
    _atomic_write(path, ("\n".join(lines) + "\n").encode())


def read_times(path: Path) -> np.ndarray:
    """Scan timestamps (n,) float64 seconds from times.txt (one per line); they must strictly increase."""
    times = _parse_rows(path, "times.txt", 1)[:, 0]
    back = np.flatnonzero(np.diff(times) <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise InputError(
            f"{path}:{_data_line_numbers(path)[i]}: timestamp {float(times[i])!r} s is not after the "
            f"previous one ({float(times[i - 1])!r} s); scan times must increase"
        )
    return times


def write_times(path: Path, times: np.ndarray) -> None:
    """Write timestamps (n,) seconds to times.txt, one per line, exact float64 round trip."""
    times = np.asarray(times, dtype=np.float64).ravel()
    _atomic_write(path, "".join(repr(float(t)) + "\n" for t in times).encode())


def read_poses(path: Path) -> np.ndarray:
    """Poses (n, 4, 4) float64 from a KITTI poses file (3x4 row-major per line, in whatever frame written).

    Each rotation must be orthonormal with determinant +1 within ROTATION_TOLERANCE (InputError naming
    file:line otherwise); it is returned as written (metrics project it onto SO(3))."""
    rows = _parse_rows(path, "pose", 12)
    poses = np.tile(np.eye(4), (rows.shape[0], 1, 1))
    poses[:, :3, :4] = rows.reshape(-1, 3, 4)
    errors = _rotation_errors(poses[:, :3, :3])
    bad = np.flatnonzero(errors > ROTATION_TOLERANCE)
    if bad.size:
        i = int(bad[0])
        raise InputError(
            f"{path}:{_data_line_numbers(path)[i]}: pose rotation is not a rotation "
            f"({_rotation_problem(poses[i, :3, :3])})"
        )
    return poses


def _rotation_errors(rotations: np.ndarray) -> np.ndarray:
    """How far each (..., 3, 3) matrix is from a rotation: max(max |R^T R - I| entry, |det R - 1|)."""
    gram = np.abs(np.swapaxes(rotations, -1, -2) @ rotations - np.eye(3)).max(axis=(-1, -2))
    return np.maximum(gram, np.abs(np.linalg.det(rotations) - 1.0))


def _rotation_problem(rotation: np.ndarray) -> str:
    gram = np.abs(rotation.T @ rotation - np.eye(3)).max()
    det = np.linalg.det(rotation)
    return f"|R^T R - I| {gram:.2g}, det {det:.6g}; tolerance {ROTATION_TOLERANCE:g}"


def write_poses(path: Path, poses: np.ndarray) -> None:
    """Write poses (n, 4, 4) as KITTI 3x4 row-major lines, exact float64 round trip."""
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise ValueError(f"poses must be (n, 4, 4), got {poses.shape}")
    _atomic_write(path, "".join(_fmt(pose[:3, :4]) + "\n" for pose in poses).encode())


def camera_to_lidar(poses_cam: np.ndarray, tr: np.ndarray) -> np.ndarray:
    """LiDAR-frame poses inv(Tr) @ T @ Tr from camera-frame poses T ((4, 4) or (n, 4, 4))."""
    return np.linalg.inv(tr) @ np.asarray(poses_cam, dtype=np.float64) @ tr


def lidar_to_camera(poses_lidar: np.ndarray, tr: np.ndarray) -> np.ndarray:
    """Camera-frame poses Tr @ T @ inv(Tr) from LiDAR-frame poses T ((4, 4) or (n, 4, 4))."""
    return tr @ np.asarray(poses_lidar, dtype=np.float64) @ np.linalg.inv(tr)


# --- a sequence on disk -----------------------------------------------------------------------------------


# A scan with fewer points than this, or than this fraction of its sequence's median, is bad input: an
# empty or truncated scan gives KISS-ICP nothing to register and silently bends the trajectory.
MIN_SCAN_POINTS = 100
MIN_SCAN_FRACTION = 0.05


def _frame_files(scan_dir: Path) -> list[Path]:
    """The .bin files of a scan folder in frame order; InputError unless they are numbered 0, 1, 2, ...
    without gaps (KITTI's frame i is line i of the poses and times files)."""
    files = list(scan_dir.glob("*.bin"))
    if not files:
        raise InputError(f"{scan_dir}: empty scan folder (no .bin files)")
    named = [f for f in files if not f.stem.isdigit()]
    if named:
        raise InputError(f"{named[0]}: not a KITTI frame file name (digits only, e.g. 000000.bin)")
    files.sort(key=lambda f: int(f.stem))
    for i, f in enumerate(files):
        if int(f.stem) != i:
            after = f"after {files[i - 1].name}" if i else "first"
            raise InputError(
                f"{f}: frame {int(f.stem)} comes {after}, so frame {i} is missing "
                "(KITTI frames are numbered from 0 without gaps)"
            )
    return files


def _checked_point_counts(scan_files: list[Path]) -> np.ndarray:
    """Points per scan from the file sizes; InputError naming the first scan that is too small."""
    counts = np.array([_bin_point_count(f, f.stat().st_size) for f in scan_files])
    floor = max(MIN_SCAN_POINTS, MIN_SCAN_FRACTION * float(np.median(counts)))
    small = np.flatnonzero(counts < floor)
    if small.size:
        i = int(small[0])
        raise InputError(
            f"{scan_files[i]}: {counts[i]} points, too few for a scan (at least {MIN_SCAN_POINTS} and "
            f"{MIN_SCAN_FRACTION:.0%} of the sequence's median, {np.median(counts):.0f}): empty or truncated"
        )
    return counts


class SensorMetadata(BaseModel):
    """metadata.json's "sensor" object: the fields readers use (slameval.slam.registry.sensor_layout, the
    deskewing default), strictly typed: `"motion_distortion": "true"` is refused, not read as false."""

    model_config = ConfigDict(strict=True, extra="allow")

    preset: str | None = None
    name: str | None = None
    beams: int | None = Field(None, gt=0)
    azimuth_steps: int | None = Field(None, gt=0)
    rate_hz: float | None = Field(None, gt=0)
    max_range_m: float | None = Field(None, gt=0)
    motion_distortion: bool = False


class SequenceMetadata(BaseModel):
    """metadata.json: the fields readers use, strictly typed; any others are kept as written."""

    model_config = ConfigDict(strict=True, extra="allow")

    generator: str | None = None
    generator_version: str | int | None = None
    sensor: SensorMetadata | None = None

    @field_validator("sensor", mode="before")
    @classmethod
    def _preset_name(cls, value: Any) -> Any:
        """A preset name stands for {"preset": NAME}; anything but a name or an object is refused."""
        if isinstance(value, str):
            return {"preset": value}
        if value is not None and not isinstance(value, dict):
            raise ValueError("a sensor is a preset name or an object")
        return value


def read_metadata(seq_dir: Path) -> dict | None:
    """A sequence folder's metadata.json as a dict, None when it has none; InputError naming the file and the
    field when it is unreadable, not JSON, not an object or a field is not of SequenceMetadata's type."""
    path = Path(seq_dir) / METADATA_FILE
    if not path.is_file():
        return None
    try:
        metadata = json.loads(_read_text(path, METADATA_FILE))
    except json.JSONDecodeError as err:
        raise InputError(f"{path}: not valid JSON ({err.msg} at line {err.lineno})") from None
    if not isinstance(metadata, dict):
        raise InputError(f"{path}: not a JSON object")
    try:
        SequenceMetadata.model_validate(metadata)
    except ValidationError as err:
        raise InputError(f"{path}: {_first_problem(err)}") from None
    return metadata


def _first_problem(err: ValidationError) -> str:
    """'field: problem (got VALUE)' of a validation error's first problem."""
    first = err.errors()[0]
    problem = first["msg"].removeprefix("Value error, ")
    return f"{'.'.join(map(str, first['loc']))}: {problem} (got {json.dumps(first['input'])})"


def sensor_preset(metadata: dict | None, path: Path) -> str:
    """The LiDAR preset (one of SENSOR_PRESETS) a sequence's metadata names ("sensor": a preset name, or an
    object with "preset", else "name"), 'hdl64' (KITTI's HDL-64E) when it names none; InputError naming
    `path` (its metadata.json) for an unknown preset."""
    sensor = (metadata or {}).get("sensor", "hdl64")
    if isinstance(sensor, dict):
        sensor = sensor.get("preset", sensor.get("name", "hdl64"))
    if sensor not in SENSOR_PRESETS:
        raise InputError(f"{path}: {unknown_sensor(str(sensor))}")
    return str(sensor)


def read_lidar_poses(root: Path, seq: str | int) -> np.ndarray:
    """LiDAR-frame poses (n, 4, 4) float64 of ROOT/poses/NN.txt, through Tr of sequences/NN/calib.txt."""
    return camera_to_lidar(
        read_poses(poses_file(root, seq)), read_calib(sequence_dir(root, seq) / CALIB_FILE)
    )


def normalize_sequence_id(seq: str | int) -> str:
    """KITTI sequence ids are at least two digits: 5 / "5" -> "05"; other names are kept as given."""
    seq = str(seq)
    if not seq or seq.startswith(".") or "/" in seq or os.sep in seq:
        raise InputError(f"{seq!r} is not a sequence id (a folder name under sequences/, e.g. 05)")
    return seq.zfill(2) if seq.isdigit() else seq


def sequence_dir(root: Path, seq: str | int) -> Path:
    """ROOT/sequences/NN."""
    return Path(root) / "sequences" / normalize_sequence_id(seq)


def poses_file(root: Path, seq: str | int) -> Path:
    """ROOT/poses/NN.txt."""
    return Path(root) / "poses" / f"{normalize_sequence_id(seq)}.txt"


class KittiSequence:
    """A KITTI-layout sequence, read lazily: scans are read (and validated) one at a time on access.

    Cheap checks run at construction: the sequence folder exists, the scan folder holds .bin files,
    calib.txt parses, and poses / times / labels (when present) agree with the number of scans.
    `poses` are LiDAR-frame (n, 4, 4) float64 (None without poses/NN.txt), `times` (n,) seconds or None,
    `metadata` metadata.json's content or None, `sensor_preset` the LiDAR preset it names (`sensor_preset`).
    """

    def __init__(self, root: Path, seq: str | int, velodyne: str = SCAN_DIR) -> None:
        self.root = Path(root)
        self.seq = normalize_sequence_id(seq)
        self.path = sequence_dir(self.root, self.seq)
        self.velodyne = velodyne
        if not self.path.is_dir():
            raise InputError(f"no sequence {self.seq} under {self.root} ({self.path} is not a folder)")
        scan_dir = self.path / velodyne
        if not scan_dir.is_dir():
            raise InputError(f"{scan_dir}: missing scan folder")
        self.scan_files = _frame_files(scan_dir)
        self.Tr = read_calib(self.path / CALIB_FILE)
        counts = _checked_point_counts(self.scan_files)

        n = len(self.scan_files)
        self.label_dir = self.path / label_dir_name(velodyne)
        self.has_labels = self.label_dir.is_dir()
        if self.has_labels:
            missing = [f.stem for f in self.scan_files if not (self.label_dir / f"{f.stem}.label").is_file()]
            if missing:
                raise InputError(
                    f"{self.label_dir}: no .label file for {len(missing)} of {n} scans (first: {missing[0]})"
                )
            for scan_file, count in zip(self.scan_files, counts, strict=True):
                label_file = self.label_dir / f"{scan_file.stem}.label"
                _check_label_count(label_file, label_file.stat().st_size // 4, count)

        self.poses: np.ndarray | None = None
        pose_path = poses_file(self.root, self.seq)
        if pose_path.is_file():
            poses_cam = read_poses(pose_path)
            if len(poses_cam) != n:
                raise InputError(
                    f"{pose_path}: {counted(len(poses_cam), 'pose')} but {counted(n, 'scan')} in {scan_dir}"
                )
            self.poses = camera_to_lidar(poses_cam, self.Tr)

        self.times: np.ndarray | None = None
        times_path = self.path / TIMES_FILE
        if times_path.is_file():
            self.times = read_times(times_path)
            if len(self.times) != n:
                raise InputError(
                    f"{times_path}: {counted(len(self.times), 'timestamp')} but {counted(n, 'scan')} in "
                    f"{scan_dir}"
                )

        self.metadata = read_metadata(self.path)
        self.sensor_preset = sensor_preset(self.metadata, self.path / METADATA_FILE)

    def __len__(self) -> int:
        return len(self.scan_files)

    def __getitem__(self, i: int) -> Scan:
        """Scan i (points, intensity, and labels when the sequence has them), validated as it is read."""
        if not -len(self) <= i < len(self):
            raise IndexError(f"scan {i} out of range for {len(self)} scans")
        scan_file = self.scan_files[i]
        points, intensity = read_bin(scan_file)
        labels = None
        if self.has_labels:
            labels = read_labels(self.label_dir / f"{scan_file.stem}.label", n_points=points.shape[0])
        return Scan(points=points, intensity=intensity, labels=labels)

    def __iter__(self) -> Iterator[Scan]:
        return (self[i] for i in range(len(self)))

    def frame_location(self, i: int) -> str:
        """Where scan i is read from, for messages: its .bin file."""
        return str(self.scan_files[i])

    @property
    def motion_distorted(self) -> bool:
        """Whether metadata.json says the scans are motion-distorted (a sweeping sensor's, not deskewed:
        "sensor": {"motion_distortion": true}, as SimTown from version 7 writes); False without it (KITTI
        odometry's scans come motion-compensated)."""
        sensor = (self.metadata or {}).get("sensor")
        return isinstance(sensor, dict) and sensor.get("motion_distortion") is True

    def static(self) -> KittiSequence | None:
        """The same sequence reading velodyne_static/ (the static counterpart of each scan), if present."""
        if self.velodyne == STATIC_SCAN_DIR or not (self.path / STATIC_SCAN_DIR).is_dir():
            return None
        return KittiSequence(self.root, self.seq, velodyne=STATIC_SCAN_DIR)


class KittiSequenceWriter:
    """Streams a sequence to ROOT/sequences/NN in the KITTI layout and publishes it atomically.

    Use as a context manager and `add` one scan at a time (scans go to disk at once, nothing accumulates
    but poses and times). Everything is written into ROOT/sequences/.NN.partial-*/ first; on a clean exit
    calib.txt, times.txt, metadata.json and (atomically) poses/NN.txt, camera frame, are written, an old
    sequence NN is moved aside, the temp folder is renamed to sequences/NN and the old one deleted
    (scanio.atomic_files.staged_dir). On an exception the temp folder is removed; a killed process leaves only
    a .partial folder (or, killed while publishing, a .NN.old-* folder): neither is ever read as sequence NN.
    The KITTI layout has no place for per-point times or rings: Scan.times and Scan.rings are not written.
    A scan's files are written behind, on one thread, while the caller makes the next scan (at most one
    scan is pending; its error is raised by the next `add` or on exit): an added scan's arrays must not
    change.

    `keep`: the first `keep` frames of the sequence NN already published are carried over (their files hard
    links, or copies where the file system has none; their poses and times as written) and `add` goes on
    after them: a sequence is extended without writing its first frames again, and published as a whole
    the same way.
    """

    def __init__(
        self, root: Path, seq: str | int, Tr: np.ndarray, metadata: dict | None = None, keep: int = 0
    ) -> None:
        self.root = Path(root)
        self.seq = normalize_sequence_id(seq)
        self.Tr = np.asarray(Tr, dtype=np.float64)
        if self.Tr.shape != (4, 4):
            raise ValueError(f"Tr must be (4, 4), got {self.Tr.shape}")
        self.metadata = metadata
        self.path = sequence_dir(self.root, self.seq)
        self.keep = keep
        self._kept_poses = np.empty((0, 4, 4))  # camera frame, as the poses file holds them
        self._poses: list[np.ndarray] = []
        self._times: list[float] = []
        self._parts: dict[str, bool] | None = None  # which sub-folders every scan writes into
        self._tmp: Path | None = None
        self._staging: AbstractContextManager[Path] | None = None
        self._io: ThreadPoolExecutor | None = None
        self._pending: Future[None] | None = None

    def __enter__(self) -> KittiSequenceWriter:
        staging = staged_dir(self.path)
        tmp = staging.__enter__()
        try:
            (tmp / SCAN_DIR).mkdir()
            if self.keep:
                self._carry_over(tmp)
        except BaseException as err:
            staging.__exit__(type(err), err, err.__traceback__)  # the staged folder vanishes
            raise
        self._staging, self._tmp = staging, tmp
        self._io = ThreadPoolExecutor(1, thread_name_prefix="kitti-writer")
        return self

    def _carry_over(self, tmp: Path) -> None:
        """The first `keep` frames of the published sequence into the staged folder."""
        self._kept_poses = read_poses(poses_file(self.root, self.seq))[: self.keep]
        self._times = [float(t) for t in read_times(self.path / TIMES_FILE)[: self.keep]]
        if len(self._kept_poses) < self.keep or len(self._times) < self.keep:
            raise ValueError(f"sequence {self.seq} holds fewer than the {self.keep} frames to keep")
        folders = (SCAN_DIR, label_dir_name(SCAN_DIR), STATIC_SCAN_DIR, label_dir_name(STATIC_SCAN_DIR))
        self._parts = {name: (self.path / name).is_dir() for name in folders[1:]}
        for folder in (f for f in folders if f == SCAN_DIR or self._parts[f]):
            (tmp / folder).mkdir(exist_ok=True)
            suffix = ".bin" if folder.startswith(SCAN_DIR) else ".label"
            for i in range(self.keep):
                name = f"{frame_name(i)}{suffix}"
                try:
                    os.link(self.path / folder / name, tmp / folder / name)
                except OSError:
                    shutil.copyfile(self.path / folder / name, tmp / folder / name)

    def _wait(self) -> None:
        pending, self._pending = self._pending, None
        if pending is not None:
            pending.result()

    def add(self, scan: Scan, pose_lidar: np.ndarray, time: float, static_scan: Scan | None = None) -> None:
        """Write the next scan (and its static counterpart) with its LiDAR-frame pose (4, 4) and time (s)."""
        if self._tmp is None:
            raise RuntimeError("KittiSequenceWriter.add called outside its `with` block")
        pose = np.asarray(pose_lidar, dtype=np.float64)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise ValueError(f"pose_lidar must be a finite (4, 4) matrix, got shape {pose.shape}")
        parts = {
            label_dir_name(SCAN_DIR): scan.labels is not None,
            STATIC_SCAN_DIR: static_scan is not None,
            label_dir_name(STATIC_SCAN_DIR): static_scan is not None and static_scan.labels is not None,
        }
        if self._parts is None:
            self._parts = parts
            for name, present in parts.items():
                if present:
                    (self._tmp / name).mkdir()
        elif parts != self._parts:
            raise ValueError(f"scan parts {parts} differ from the first scan's {self._parts}")
        name = frame_name(self.keep + len(self._poses))
        writes = [(scan, SCAN_DIR)] + ([(static_scan, STATIC_SCAN_DIR)] if static_scan is not None else [])
        for part, _ in writes:
            if part.labels is not None and len(part.labels) != len(part):
                raise ValueError(f"scan {name}: {len(part.labels)} labels for {len(part)} points")
        self._wait()
        assert self._io is not None
        self._pending = self._io.submit(self._write_scans, self._tmp, writes, name)
        self._poses.append(pose)
        self._times.append(float(time))

    @staticmethod
    def _write_scans(tmp: Path, writes: list[tuple[Scan, str]], name: str) -> None:
        for scan, velodyne in writes:
            write_bin(tmp / velodyne / f"{name}.bin", scan.points, scan.intensity)
            if scan.labels is not None:
                write_labels(tmp / label_dir_name(velodyne) / f"{name}.label", scan.labels)

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        tmp, staging, self._tmp, self._staging = self._tmp, self._staging, None, None
        io, self._io = self._io, None
        if tmp is None or staging is None or io is None:
            return
        try:
            try:
                self._wait()
            except Exception:
                if exc_type is None:
                    raise  # a failed write; with another error under way, that one is reported
            finally:
                io.shutdown()
            if exc_type is None:
                self._finish(tmp)
        except BaseException as err:
            staging.__exit__(type(err), err, err.__traceback__)  # the staged folder vanishes
            raise
        staging.__exit__(exc_type, exc, tb)  # publishes the folder on a clean exit

    def _finish(self, tmp: Path) -> None:
        """Write what needs every scan (calib, times, metadata) into the staged folder and the poses file."""
        if not self._poses and not self.keep:
            raise ValueError(f"no scans were added to sequence {self.seq}")
        write_calib(tmp / CALIB_FILE, self.Tr)
        write_times(tmp / TIMES_FILE, np.array(self._times))
        if self.metadata is not None:
            _atomic_write(tmp / METADATA_FILE, (json.dumps(self.metadata, indent=2) + "\n").encode())
        added = lidar_to_camera(np.stack(self._poses), self.Tr) if self._poses else np.empty((0, 4, 4))
        write_poses(poses_file(self.root, self.seq), np.concatenate([self._kept_poses, added]))


# --- a summary of a sequence (what `slameval info` prints) -------------------------------------------------


class SequenceSummary(BaseModel):
    """What a sequence holds: counts, point statistics, trajectory length (m) and duration (s)."""

    path: str
    scans: int
    points_min: int
    points_mean: float
    points_max: int
    scans_read: int
    has_poses: bool
    path_length_m: float | None
    duration_s: float | None
    has_labels: bool
    has_static: bool
    generator: str | None


def path_length(poses: np.ndarray) -> float:
    """Length in metres of the polyline through the translations of poses (n, 4, 4)."""
    return float(np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1).sum())


def summarize(sequence: KittiSequence, read_all_scans: bool = False) -> SequenceSummary:
    """Summarise a sequence from its first scan, or from every scan (validating each) if read_all_scans."""
    scans = sequence if read_all_scans else [sequence[0]]
    counts = np.array([len(scan) for scan in scans])
    static = sequence.static()
    if read_all_scans and static is not None:
        for _ in static:  # reading validates: a corrupt static scan fails here, not after a whole run
            pass
    meta = sequence.metadata or {}
    generator = " ".join(str(meta[k]) for k in ("generator", "generator_version") if k in meta) or None
    return SequenceSummary(
        path=str(sequence.path),
        scans=len(sequence),
        points_min=int(counts.min()),
        points_mean=float(counts.mean()),
        points_max=int(counts.max()),
        scans_read=len(counts),
        has_poses=sequence.poses is not None,
        path_length_m=None if sequence.poses is None else path_length(sequence.poses),
        duration_s=None if sequence.times is None else float(sequence.times[-1] - sequence.times[0]),
        has_labels=sequence.has_labels,
        has_static=static is not None,
        generator=generator,
    )
