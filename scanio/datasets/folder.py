"""A folder of scan files, one sequence: `.bin` (KITTI float32 x y z reflectance), `.ply` or `.pcd` (read by
Open3D, intensity kept when the file has an `intensity` field, else 0), all of one kind, in name order with
numbers compared as numbers (scan_2 before scan_10). Poses come from --poses (KITTI or TUM, LiDAR poses, one
per scan; scanio.datasets.poses_file), times from a TUM poses file; without --poses the run is not scored.
The sequence is named after the folder; --seq is ignored.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from scanio.datasets.cloud_body import check_cloud_body
from scanio.datasets.poses_file import read_scan_poses
from scanio.datasets.registry import DatasetReader, SourceRequest
from scanio.datasets.sequence import SingleSequence, finite_scan
from scanio.errors import InputError
from scanio.kitti import normalize_sequence_id, read_bin
from scanio.progress import Progress
from scanio.scan import Scan

SCAN_SUFFIXES = (".bin", ".ply", ".pcd")


def _name_order(path: Path) -> list[int | str]:
    """Sort key of a file name: digit runs as numbers, the rest as text."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", path.name)]


def scan_files(folder: Path) -> list[Path]:
    """The scan files directly in `folder`, in name order; InputError for none, or for a mix of kinds."""
    files = sorted(
        (f for f in Path(folder).iterdir() if f.suffix.lower() in SCAN_SUFFIXES and f.is_file()),
        key=_name_order,
    )
    if not files:
        raise InputError(f"{folder}: no scan files ({', '.join(SCAN_SUFFIXES)}) in the folder")
    kinds = sorted({f.suffix.lower() for f in files})
    if len(kinds) > 1:
        raise InputError(f"{folder}: holds {' and '.join(kinds)} scans; a folder of scans holds one kind")
    return files


def holds_scans(path: Path | None) -> bool:
    """Whether `path` is a folder with scan files directly in it."""
    return (
        path is not None
        and Path(path).is_dir()
        and any(f.suffix.lower() in SCAN_SUFFIXES for f in Path(path).iterdir())
    )


def read_point_cloud(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """A .ply or .pcd file's points (N, 3) float32 metres and intensity (N,) float32 (0 without an
    `intensity` field); InputError naming the file when its body holds fewer points than its header declares
    (scanio.datasets.cloud_body) or Open3D reads no points from it."""
    # Open3D takes about a second to import, and only PLY and PCD scans need it.
    import open3d as o3d

    if not path.is_file():
        raise InputError(f"{path}: missing scan")
    check_cloud_body(path)
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        cloud = o3d.t.io.read_point_cloud(str(path))
    if "positions" not in cloud.point or len(cloud.point.positions) == 0:
        raise InputError(f"{path}: no points read (not a readable {path.suffix} point cloud, or empty)")
    points = cloud.point.positions.numpy().astype(np.float32)
    if "intensity" in cloud.point:
        intensity = cloud.point.intensity.numpy().reshape(len(points), -1)[:, 0].astype(np.float32)
    else:
        intensity = np.zeros(len(points), dtype=np.float32)
    return points, intensity


class FolderSequence(SingleSequence):
    """The scans of a folder (see the module docstring), read one at a time."""

    def __init__(self, folder: Path, poses: Path | None = None) -> None:
        folder = Path(folder)
        if not folder.is_dir():
            raise InputError(f"{folder}: not a folder of scans")
        super().__init__(folder, normalize_sequence_id(folder.resolve().name))
        self.scan_files = scan_files(folder)
        self.metadata = {"dataset": "folder", "scan_format": self.scan_files[0].suffix.lower().lstrip(".")}
        if poses is not None:
            pose_file = read_scan_poses(poses, len(self.scan_files), folder)
            self.poses, self.times = pose_file.poses, pose_file.times
            self.metadata |= {"poses_file": str(Path(poses).resolve()), "poses_format": pose_file.format}

    def __len__(self) -> int:
        return len(self.scan_files)

    def frame_location(self, i: int) -> str:
        return str(self.scan_files[i])

    def _read(self, i: int) -> Scan:
        path = self.scan_files[i]
        points, intensity = read_bin(path) if path.suffix.lower() == ".bin" else read_point_cloud(path)
        return finite_scan(points, intensity, str(path))


def open_folder(request: SourceRequest, progress: Progress | None = None) -> FolderSequence:
    """The folder of scans `request.path` with the poses file `request.poses` (if any)."""
    if request.path is None:
        raise InputError("the folder dataset needs --data FOLDER (a folder of .bin, .ply or .pcd scans)")
    return FolderSequence(request.path, request.poses)


FOLDER_READER = DatasetReader(
    name="folder",
    summary="a folder of .bin, .ply or .pcd scans",
    claims=holds_scans,
    open=open_folder,
    accepts=frozenset({"poses"}),
)
