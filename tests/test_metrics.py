"""Trajectory metrics: agreement with evo's command-line tools, known answers on built trajectories."""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from slameval.scoring.metrics import (
    ALIGNMENT_DEGENERATE,
    ALIGNMENT_UMEYAMA,
    kitti_segment_errors,
    relative_pose_error,
    trajectory_metrics,
)
from slameval.single_run.trajectory_files import (
    read_tum_trajectory,
    write_kitti_trajectory,
    write_tum_trajectory,
)

EVO_BIN = Path(sys.executable).parent


def poses_from(xyz: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    poses = np.tile(np.eye(4), (len(xyz), 1, 1))
    poses[:, :3, :3] = Rotation.from_rotvec(np.outer(yaw, [0.0, 0.0, 1.0])).as_matrix()
    poses[:, :3, 3] = xyz
    return poses


def curved_pair(n: int = 120, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """A ground-truth arc (about 100 m) and a noisy, drifting, rotated estimate of it."""
    rng = np.random.default_rng(seed)
    theta = np.linspace(0.0, 1.2 * np.pi, n)
    gt_xyz = np.column_stack([40 * np.cos(theta), 25 * np.sin(theta), 0.5 * np.sin(3 * theta)])
    gt = poses_from(gt_xyz, theta + np.pi / 2)
    est_xyz = gt_xyz * 1.01 + rng.normal(0.0, 0.2, gt_xyz.shape)
    est = poses_from(est_xyz, theta + np.pi / 2 + rng.normal(0.0, 0.01, n))
    world = np.eye(4)
    world[:3, :3] = Rotation.from_euler("xyz", [0.02, -0.01, 0.7]).as_matrix()
    world[:3, 3] = [5.0, -3.0, 1.0]
    return gt, world @ est


def evo_stats(*args: str, cwd: Path) -> dict[str, float]:
    result_zip = cwd / f"result-{len(list(cwd.glob('result-*')))}.zip"
    subprocess.run(
        [str(EVO_BIN / args[0]), *args[1:], "--save_results", str(result_zip), "--no_warnings"],
        cwd=cwd,
        check=True,
        capture_output=True,
    )
    with zipfile.ZipFile(result_zip) as z:
        return json.loads(z.read("stats.json"))


def test_ate_and_rpe_agree_with_evo_command_line(tmp_path: Path) -> None:
    gt, est = curved_pair()
    stamps = np.arange(len(gt)) * 0.1
    write_tum_trajectory(tmp_path / "gt_tum.txt", gt, stamps)
    write_tum_trajectory(tmp_path / "est_tum.txt", est, stamps)
    write_kitti_trajectory(tmp_path / "gt_kitti.txt", gt, np.eye(4))
    write_kitti_trajectory(tmp_path / "est_kitti.txt", est, np.eye(4))
    ours = trajectory_metrics(gt, est)
    assert ours.alignment == ALIGNMENT_UMEYAMA

    ape_tum = evo_stats("evo_ape", "tum", "gt_tum.txt", "est_tum.txt", "-a", cwd=tmp_path)
    ape_kitti = evo_stats("evo_ape", "kitti", "gt_kitti.txt", "est_kitti.txt", "-a", cwd=tmp_path)
    rpe_t = evo_stats(
        "evo_rpe", "tum", "gt_tum.txt", "est_tum.txt", "-r", "trans_part", "-d", "1", "-u", "f", cwd=tmp_path
    )
    rpe_r = evo_stats(
        "evo_rpe", "tum", "gt_tum.txt", "est_tum.txt", "-r", "angle_deg", "-d", "1", "-u", "f", cwd=tmp_path
    )
    assert ours.ate_m > 0.2  # the estimate is really off; agreement is not 0 == 0
    assert ours.ate_m == pytest.approx(ape_tum["rmse"], rel=1e-6)
    assert ours.ate_m == pytest.approx(ape_kitti["rmse"], rel=1e-6)
    assert ours.rpe_trans_m == pytest.approx(rpe_t["rmse"], rel=1e-6)
    assert ours.rpe_rot_deg == pytest.approx(rpe_r["rmse"], rel=1e-6)


def test_tum_round_trip_keeps_poses_and_stamps(tmp_path: Path) -> None:
    gt, _ = curved_pair(n=10)
    stamps = np.arange(10) * 0.1037
    write_tum_trajectory(tmp_path / "t.txt", gt, stamps)
    poses, read_stamps = read_tum_trajectory(tmp_path / "t.txt")
    np.testing.assert_allclose(poses, gt, atol=1e-12)
    np.testing.assert_array_equal(read_stamps, stamps)


def test_straight_trajectory_is_aligned_without_evo_failing() -> None:
    n = 50
    gt = poses_from(np.column_stack([np.arange(n) * 1.0, np.zeros(n), np.zeros(n)]), np.zeros(n))
    # The same straight drive, seen from a world frame that is rotated and shifted.
    world = np.eye(4)
    world[:3, :3] = Rotation.from_euler("xyz", [0.1, 0.2, 0.9]).as_matrix()
    world[:3, 3] = [3.0, 4.0, -1.0]
    m = trajectory_metrics(gt, world @ gt)
    assert m.alignment == ALIGNMENT_DEGENERATE
    assert m.ate_m < 1e-9
    assert m.rpe_trans_m < 1e-9 and m.rpe_rot_deg < 1e-6


def test_motionless_estimate_scores_the_spread_of_the_ground_truth() -> None:
    gt, _ = curved_pair(n=40)
    still = np.tile(np.eye(4), (40, 1, 1))
    m = trajectory_metrics(gt, still)
    assert m.alignment == ALIGNMENT_DEGENERATE
    centred = gt[:, :3, 3] - gt[:, :3, 3].mean(axis=0)
    assert m.ate_m == pytest.approx(np.sqrt((centred**2).sum(axis=1).mean()), rel=1e-9)


def test_drift_is_unaligned_and_ate_aligned() -> None:
    """A heading error after the first frame: right in shape (small ATE) but ending up far off (drift)."""
    n = 101
    gt = poses_from(np.column_stack([np.arange(n) * 1.0, np.zeros(n), np.zeros(n)]), np.zeros(n))
    turn = np.eye(4)
    turn[:3, :3] = Rotation.from_euler("z", 0.1).as_matrix()
    est = turn @ gt
    est[0] = gt[0]
    m = trajectory_metrics(gt, est)
    distances = np.arange(n) * 2 * np.sin(0.05)  # chord between a point and its turned copy
    assert m.drift_m == pytest.approx(distances.mean(), rel=1e-9)
    assert m.ate_m < m.drift_m / 20


def test_kitti_segment_errors_on_a_one_percent_scale_error() -> None:
    n = 301
    gt = poses_from(np.column_stack([np.arange(n) * 1.0, np.zeros(n), np.zeros(n)]), np.zeros(n))
    est = gt.copy()
    est[:, :3, 3] *= 1.01
    t_err, r_err = kitti_segment_errors(gt, est)
    assert t_err == pytest.approx(1.0, abs=0.02)  # the devkit takes segments just over each length
    assert r_err == pytest.approx(0.0, abs=1e-6)
    assert kitti_segment_errors(gt[:50], est[:50]) == (None, None)
    m = trajectory_metrics(gt[:50], est[:50])
    assert m.kitti_t_err_pct is None and m.kitti_r_err_deg_per_100m is None


def test_relative_pose_error_of_a_closure() -> None:
    gt, _ = curved_pair(n=20)
    exact = np.linalg.inv(gt[2]) @ gt[15]
    assert relative_pose_error(gt, 15, 2, exact) == pytest.approx((0.0, 0.0), abs=1e-6)
    off = exact.copy()
    off[:3, 3] += [1.5, 0.0, 0.0]
    t_err, _ = relative_pose_error(gt, 15, 2, off)
    assert t_err == pytest.approx(1.5, rel=1e-9)


def test_mismatched_lengths_are_refused() -> None:
    gt, est = curved_pair(n=20)
    with pytest.raises(ValueError, match="equal length"):
        trajectory_metrics(gt, est[:-1])
