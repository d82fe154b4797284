"""Your own SLAM program as the odometry backend: slameval writes the (preprocessed) scans into a temporary
folder, runs the command, reads the poses it wrote and scores them as any run's.

The command is a template: `{scans}` is replaced by the folder of scans (000000.bin, 000001.bin, ...:
KITTI's float32 x y z intensity; or 000000.ply, ... binary PLY), `{poses}` by the file the program must
write: one LiDAR pose per scan, in scan order, in KITTI (12 numbers per line, 3x4 row-major) or TUM format
(`t x y z qx qy qz qw`), told apart by the first line; `{times}` by a file of the scans' stamps (seconds,
one per line). The poses are T_world_lidar in any world frame (run_slam takes them relative to the first).
"""

from __future__ import annotations

import hashlib
import shlex
import shutil
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from scanio.datasets.poses_file import read_pose_file
from scanio.errors import InputError, counted
from scanio.kitti import write_bin
from scanio.scan import Scan
from slameval.slam.backend import BackendFailure, OdometryBackend, SensorLayout, check_pose, cropped

STDERR_LINES = 5  # of the program's stderr quoted when it fails


class ExternalConfig(BaseModel):
    """Your own SLAM program (slam.odometry.backend: external)."""

    model_config = ConfigDict(extra="forbid")

    command: str = Field(
        "",
        description="The command line, with {scans} (the folder of scans it reads), {poses} (the file it "
        "writes: one LiDAR pose per scan, KITTI or TUM format) and optionally {times} (a file of the scan "
        "stamps, s); e.g. 'my_slam --scans {scans} --out {poses}'. Split like a shell line, run without a "
        "shell.",
    )
    scan_format: Literal["bin", "ply"] = Field(
        "bin", description="How the scans are written: KITTI .bin (float32 x y z intensity) or binary .ply."
    )
    timeout_s: float = Field(
        3600.0, gt=0, description="The program is stopped after this long (s), and the run fails."
    )


def command_version(command: str) -> str:
    """What identifies the program: its command template and, where its first word is a file (a script, a
    binary on PATH), a hash of that file, so that a changed program is not taken for the same one."""
    words = shlex.split(command)
    digest = hashlib.sha256(command.encode())
    program = shutil.which(words[0]) if words else None
    for word in words[:2]:  # `python my_slam.py ...`: the script is the second word
        path = Path(program if word == words[0] and program else word)
        if path.is_file():
            digest.update(path.read_bytes())
    return f"external {digest.hexdigest()[:12]}"


class ExternalOdometry(OdometryBackend):
    """A program run once over the whole sequence: `register` writes each scan, `finish` runs the command
    and gives every scan's pose (as the program wrote it) with the scan as written, cropped to the range."""

    name = "external"

    def __init__(self, config: ExternalConfig, layout: SensorLayout, max_step_m: float) -> None:
        if "{scans}" not in config.command or "{poses}" not in config.command:
            raise InputError(
                f"slam.odometry.external.command {config.command!r}: needs {{scans}} and {{poses}} "
                "(the folder of scans it reads, the poses file it writes)"
            )
        self.config = config
        self.layout = layout
        self.max_step_m = max_step_m
        self._folder = Path(tempfile.mkdtemp(prefix="slameval-external-"))
        self._scans = self._folder / "scans"
        self._scans.mkdir()
        self._stamps: list[float] = []

    def version(self) -> str:
        return command_version(self.config.command)

    def _scan_path(self, index: int) -> Path:
        return self._scans / f"{index:06d}.{self.config.scan_format}"

    def register(self, scan: Scan, stamp: float) -> None:
        path = self._scan_path(len(self._stamps))
        if self.config.scan_format == "bin":
            write_bin(path, scan.points, scan.intensity)
        else:
            from slameval.scoring.cleaned_map import write_ply

            write_ply(path, scan.points)
        self._stamps.append(float(stamp))
        return None

    def _run(self) -> Path:
        poses = self._folder / "poses.txt"
        times = self._folder / "times.txt"
        times.write_text("".join(f"{t!r}\n" for t in self._stamps))
        values = {"scans": str(self._scans), "poses": str(poses), "times": str(times)}
        argv = [word.format(**values) for word in shlex.split(self.config.command)]
        try:
            done = subprocess.run(argv, capture_output=True, text=True, timeout=self.config.timeout_s)
        except FileNotFoundError:
            raise BackendFailure(
                f"external: {argv[0]!r} not found (slam.odometry.external.command)"
            ) from None
        except subprocess.TimeoutExpired:
            raise BackendFailure(
                f"external: {shlex.join(argv)} ran longer than {self.config.timeout_s:g} s "
                "(slam.odometry.external.timeout_s); stopped"
            ) from None
        if done.returncode != 0:
            raise BackendFailure(
                f"external: {shlex.join(argv)} exited with code {done.returncode}{self._stderr(done.stderr)}"
            )
        if not poses.is_file():
            raise BackendFailure(f"external: {shlex.join(argv)} wrote no {poses}{self._stderr(done.stderr)}")
        self._stderr_text = done.stderr
        return poses

    @staticmethod
    def _stderr(stderr: str) -> str:
        lines = [line for line in stderr.strip().splitlines() if line.strip()][-STDERR_LINES:]
        return "" if not lines else "; its stderr ends: " + " | ".join(lines)

    def finish(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        from scanio.kitti import read_bin

        path = self._run()
        try:
            poses = read_pose_file(path).poses
        except InputError as err:
            raise BackendFailure(
                f"external: unreadable poses: {err}{self._stderr(self._stderr_text)}"
            ) from None
        if len(poses) != len(self._stamps):
            raise BackendFailure(
                f"external: {path} holds {counted(len(poses), 'pose')} for "
                f"{counted(len(self._stamps), 'scan')}"
                f"{self._stderr(self._stderr_text)}"
            )
        previous = None
        for index, pose in enumerate(poses):
            check_pose(self.name, index, pose, previous, self.max_step_m)
            previous = pose
            if self.config.scan_format == "bin":
                points, _ = read_bin(self._scan_path(index))
            else:
                import open3d as o3d

                points = np.asarray(o3d.io.read_point_cloud(str(self._scan_path(index))).points)
            yield pose, cropped(points, self.layout.min_range, self.layout.max_range)

    def close(self) -> None:
        shutil.rmtree(self._folder, ignore_errors=True)
