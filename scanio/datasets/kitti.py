"""The KITTI odometry / SemanticKITTI reader: ROOT/sequences/NN/velodyne/*.bin (scanio.kitti.KittiSequence),
sequence NN chosen by --seq, with labels, poses, calibration and times where the root has them."""

from __future__ import annotations

from pathlib import Path

from scanio.datasets.registry import DatasetReader, SourceRequest
from scanio.errors import InputError
from scanio.kitti import KittiSequence
from scanio.progress import Progress


def is_kitti_root(path: Path | None) -> bool:
    """Whether `path` is a folder with a sequences/ folder (the KITTI odometry layout)."""
    return path is not None and (Path(path) / "sequences").is_dir()


def open_kitti(request: SourceRequest, progress: Progress | None = None) -> KittiSequence:
    """Sequence `request.seq` of the KITTI root `request.path`."""
    if request.path is None:
        raise InputError("the kitti dataset needs --data ROOT (a folder holding sequences/NN/velodyne)")
    return KittiSequence(request.path, request.seq)


KITTI_READER = DatasetReader(
    name="kitti",
    summary="a KITTI root, sequences/NN/velodyne",
    claims=is_kitti_root,
    open=open_kitti,
)
