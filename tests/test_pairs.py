"""Paired-correspondence generation: relative poses, thresholds, nearest/all, static scans moved."""

from __future__ import annotations

import numpy as np
import pytest

from dslr.metrics import chamfer_distance
from dslr.pairs import PairingConfig, match_poses, rotation_angle_deg, transform_points


def pose(x: float, y: float, yaw_deg: float, z: float = 0.0) -> np.ndarray:
    yaw = np.radians(yaw_deg)
    out = np.eye(4)
    out[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    out[:3, 3] = (x, y, z)
    return out


def test_relative_pose_is_in_the_dynamic_sensor_frame() -> None:
    # dynamic sensor faces +y (yaw 90); the static one stands 0.8 m further along +y, 3 deg more yaw
    matches = match_poses(np.array([pose(2, 3, 90)]), np.array([pose(2, 3.8, 93)]), PairingConfig())
    assert len(matches) == 1
    np.testing.assert_allclose(matches.relative_pose[0], pose(0.8, 0, 3), atol=1e-12)  # 0.8 m straight ahead
    assert matches.translation_m[0] == pytest.approx(0.8)
    assert matches.rotation_deg[0] == pytest.approx(3.0)
    np.testing.assert_allclose(rotation_angle_deg(pose(0, 0, -170)[:3, :3]), 170.0)


def test_thresholds_nearest_and_all() -> None:
    static = np.array([pose(x, 0, 0) for x in np.arange(0.0, 10.0, 1.0)])
    dynamic = np.array(
        [
            pose(3.3, 0.1, 1),  # nearest static 3 (0.32 m), also 4 (0.71 m)
            pose(6.5, 0, 8),  # within 1 m of 6 and 7 but rotated 8 deg: no pair at 5 deg
            pose(5.0, 4.0, 0),  # 4 m off the route: no pair
            pose(9.0, 0.05, -2),  # 5 cm beside static 9 (and just over 1 m from static 8)
        ]
    )
    nearest = match_poses(dynamic, static, PairingConfig())
    np.testing.assert_array_equal(nearest.dynamic_index, [0, 3])
    np.testing.assert_array_equal(nearest.static_index, [3, 9])
    np.testing.assert_allclose(nearest.translation_m, [np.hypot(0.3, 0.1), 0.05], atol=1e-12)
    everything = match_poses(dynamic, static, PairingConfig(match="all"))
    np.testing.assert_array_equal(everything.dynamic_index, [0, 0, 3])
    np.testing.assert_array_equal(everything.static_index, [3, 4, 9])
    loose = match_poses(dynamic, static, PairingConfig(max_rotation_deg=10))
    np.testing.assert_array_equal(loose.dynamic_index, [0, 1, 3])
    np.testing.assert_array_equal(loose.static_index, [3, 6, 9])
    assert len(match_poses(dynamic, static[:0], PairingConfig())) == 0


def test_paired_static_scan_overlays_the_dynamic_scan() -> None:
    rng = np.random.default_rng(0)
    world = rng.uniform([-30, -20, -2], [40, 20, 6], size=(5000, 3))
    static_poses = np.array([pose(x, 0.2 * np.sin(x), 2 * x) for x in np.arange(0, 10, 1.0)])
    dynamic_poses = np.array([pose(x + 0.4, 0.3, 2 * x + 1.5) for x in np.arange(0, 10, 2.0)])

    def scans_at(poses: np.ndarray) -> list[np.ndarray]:  # the whole world seen from each sensor pose
        return [transform_points(world, np.linalg.inv(p)) for p in poses]

    dynamic_scans, static_scans = scans_at(dynamic_poses), scans_at(static_poses)
    matches = match_poses(dynamic_poses, static_poses, PairingConfig())
    assert list(zip(matches.dynamic_index, matches.static_index, strict=True)) == [
        (0, 0),
        (1, 2),
        (2, 4),
        (3, 6),
        (4, 8),
    ]
    for i, j, relative in zip(
        matches.dynamic_index, matches.static_index, matches.relative_pose, strict=True
    ):
        moved = transform_points(static_scans[j], relative)
        assert moved.dtype == np.float32
        np.testing.assert_allclose(moved, dynamic_scans[i], atol=1e-4)
        # without the relative pose the same static scan is far off
        assert chamfer_distance(static_scans[j], dynamic_scans[i], reduction="mean") > 100 * chamfer_distance(
            moved, dynamic_scans[i], reduction="mean"
        )


def test_bad_inputs() -> None:
    with pytest.raises(ValueError, match=r"dynamic poses must be \(N, 4, 4\)"):
        match_poses(np.eye(4), np.eye(4)[None], PairingConfig())
    with pytest.raises(ValueError, match="non-finite"):
        match_poses(np.full((1, 4, 4), np.nan), np.eye(4)[None], PairingConfig())
