"""A poses file given with a folder of scans or a bag: KITTI or TUM format, told apart by its first line.

- KITTI: 12 numbers per line, a 3x4 row-major pose (scanio.kitti.read_poses).
- TUM: 8 numbers per line, `t x y z qx qy qz qw` (seconds, metres, unit quaternion); `#` lines are comments.

Either way the poses are LiDAR poses T_world_lidar (metres), one per scan in scan order: no camera frame is
involved, unlike a KITTI root's poses/NN.txt.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scanio.errors import InputError, counted
from scanio.kitti import ROTATION_TOLERANCE, read_poses

KITTI_WIDTH = 12
TUM_WIDTH = 8


@dataclass(frozen=True)
class PoseFile:
    """The poses of a poses file: (n, 4, 4) float64 LiDAR poses, and (n,) seconds for a TUM file (else
    None); `format` is "kitti" or "tum"."""

    poses: np.ndarray
    times: np.ndarray | None
    format: str


def _data_lines(path: Path) -> list[tuple[int, str]]:
    """(1-based line number, text) of the lines that are neither blank nor `#` comments."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: missing poses file") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: the poses file is not a text file") from None
    except OSError as err:
        raise InputError(f"{path}: cannot read the poses file ({err.strerror})") from None
    lines = [(n, line) for n, line in enumerate(text.splitlines(), start=1) if line.strip()]
    return [(n, line) for n, line in lines if not line.lstrip().startswith("#")]


def _tum_poses(path: Path, lines: list[tuple[int, str]]) -> PoseFile:
    rows = []
    for lineno, line in lines:
        try:
            row = [float(tok) for tok in line.split()]
        except ValueError:
            raise InputError(f"{path}:{lineno}: TUM pose line is not numbers") from None
        if len(row) != TUM_WIDTH or not np.all(np.isfinite(row)):
            raise InputError(f"{path}:{lineno}: a TUM pose line is 8 finite numbers (t x y z qx qy qz qw)")
        norm = float(np.linalg.norm(row[4:]))
        if abs(norm - 1.0) > ROTATION_TOLERANCE:
            raise InputError(f"{path}:{lineno}: quaternion norm {norm:.6g} is not 1")
        rows.append(row)
    data = np.array(rows, dtype=np.float64).reshape(-1, TUM_WIDTH)
    back = np.flatnonzero(np.diff(data[:, 0]) <= 0)
    if back.size:
        raise InputError(f"{path}:{lines[int(back[0]) + 1][0]}: timestamp is not after the previous line's")
    poses = np.tile(np.eye(4), (len(data), 1, 1))
    poses[:, :3, :3] = quaternion_to_rotation(data[:, 4:])
    poses[:, :3, 3] = data[:, 1:4]
    return PoseFile(poses=poses, times=data[:, 0], format="tum")


def quaternion_to_rotation(xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) of quaternions (n, 4) in x y z w order (normalised first)."""
    x, y, z, w = (xyzw / np.linalg.norm(xyzw, axis=1, keepdims=True)).T
    return np.stack(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    ).transpose(2, 0, 1)


def read_pose_file(path: Path) -> PoseFile:
    """The LiDAR poses of a KITTI or TUM poses file (see the module docstring); InputError naming file:line
    for an empty file, a line of another width, or a pose that is not rigid."""
    lines = _data_lines(path)
    if not lines:
        raise InputError(f"{path}: empty poses file")
    lineno, first = lines[0]
    width = len(first.split())
    if width == KITTI_WIDTH:
        return PoseFile(poses=read_poses(path), times=None, format="kitti")
    if width == TUM_WIDTH:
        return _tum_poses(path, lines)
    raise InputError(
        f"{path}:{lineno}: {width} numbers; a poses file has 12 per line (KITTI 3x4) or 8 "
        "(TUM t x y z qx qy qz qw)"
    )


def read_scan_poses(path: Path, scans: int, source: Path) -> PoseFile:
    """read_pose_file, checked to hold one pose per scan of `source`; InputError naming both otherwise."""
    pose_file = read_pose_file(path)
    if len(pose_file.poses) != scans:
        raise InputError(
            f"{path}: {counted(len(pose_file.poses), 'pose')} but {counted(scans, 'scan')} in {source}"
        )
    return pose_file
