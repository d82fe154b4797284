"""Shared pytest fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

KITTI_HEAD = Path(__file__).resolve().parents[2] / "shared/data/kitti-00-head"


@pytest.fixture(scope="session")
def kitti_head() -> Path:
    """KITTI odometry root with the first 6 real scans of sequence 00 (poses, calib, times; no labels)."""
    if not (KITTI_HEAD / "sequences/00/velodyne").is_dir():
        pytest.skip(f"real KITTI scans not found at {KITTI_HEAD}")
    return KITTI_HEAD
