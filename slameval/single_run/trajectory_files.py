"""Trajectory files that evo and the KITTI devkit read: KITTI poses and TUM trajectories.

Frames (what a run directory holds, files named by slameval.single_run.rundir.trajectory_file):
- KITTI format (`*_kitti.txt`): 3x4 row-major per line, in the KITTI *camera* frame, Tr @ T_lidar @ inv(Tr),
  exactly as ROOT/poses/NN.txt is written, so `evo_ape kitti ROOT/poses/NN.txt RUN_poses_kitti.txt` and the
  KITTI devkit compare them directly with the benchmark's ground truth.
- KITTI format in the *LiDAR* frame (`*_kitti_lidar.txt`): the same poses with Tr = identity, as kiss-icp
  writes them for a folder of scans (its generic loader), so the two compare directly.
- TUM format (`*_tum.txt`): `timestamp tx ty tz qx qy qz qw` per line (seconds, metres, unit quaternion) in
  the *LiDAR* frame, the frame the metrics are computed in.
A source without a camera (a folder, a bag) has Tr = identity: its three files hold the same poses.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from scanio.errors import InputError
from scanio.kitti import lidar_to_camera, write_poses


def write_kitti_trajectory(path: Path, poses_lidar: np.ndarray, tr: np.ndarray) -> None:
    """Write LiDAR-frame poses (n,4,4) as a KITTI poses file in the camera frame given by Tr (4,4; identity:
    the LiDAR frame)."""
    write_poses(path, lidar_to_camera(poses_lidar, tr))


def write_tum_trajectory(path: Path, poses: np.ndarray, stamps: np.ndarray) -> None:
    """Write poses (n,4,4) with timestamps (n,) seconds as a TUM trajectory (through evo's writer)."""
    from evo.core.trajectory import PoseTrajectory3D
    from evo.tools import file_interface

    poses = np.asarray(poses, np.float64)
    trajectory = PoseTrajectory3D(poses_se3=list(poses), timestamps=np.asarray(stamps, np.float64))
    file_interface.write_tum_trajectory_file(str(path), trajectory)


def read_tum_trajectory(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Poses (n,4,4) and timestamps (n,) seconds from a TUM trajectory file; InputError if unreadable."""
    from evo.tools import file_interface

    try:
        trajectory = file_interface.read_tum_trajectory_file(str(path))
    except (OSError, file_interface.FileInterfaceException) as err:
        raise InputError(f"{path}: not a readable TUM trajectory ({err})") from None
    return np.array(trajectory.poses_se3), np.asarray(trajectory.timestamps)
