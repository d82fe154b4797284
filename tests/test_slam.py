"""The SLAM backend: KISS-ICP odometry on real KITTI scans, MapClosures + ICP verification, the pose graph."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from scanio.kitti import KittiSequence
from slameval.slam import (
    LoopClosureConfig,
    LoopDetector,
    PoseGraphConfig,
    SlamConfig,
    optimize_pose_graph,
    run_slam,
    seeding,
)
from slameval.slam.loops import LocalMap, proximity_candidates, structure_points, verify_maps


@pytest.fixture(scope="module")
def kitti_scans(kitti_head):
    sequence = KittiSequence(kitti_head, "00")
    return list(sequence), np.linalg.inv(sequence.poses[0]) @ sequence.poses


def _se3(rotvec, translation) -> np.ndarray:
    transform = np.eye(4)
    transform[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    transform[:3, 3] = translation
    return transform


def test_odometry_follows_real_kitti(kitti_scans):
    scans, gt = kitti_scans
    config = SlamConfig()
    config.loops.enabled = False
    frames = []
    result = run_slam(iter(scans), config, on_frame=lambda i, pose, frame: frames.append(i))
    assert frames == list(range(len(scans)))
    assert result.poses.shape == (6, 4, 4) and result.poses.dtype == np.float64
    np.testing.assert_allclose(result.poses[0], np.eye(4), atol=1e-12)
    np.testing.assert_array_equal(result.poses, result.odometry_poses)
    assert result.closures == []
    # Direction and rotation follow the ground truth closely.
    step = np.diff(result.poses[:, :3, 3], axis=0)
    gt_step = np.diff(gt[:, :3, 3], axis=0)
    cosine = np.sum(step * gt_step, axis=1) / np.linalg.norm(step, axis=1) / np.linalg.norm(gt_step, axis=1)
    assert cosine.min() > 0.995
    relative_rotation = np.einsum("nji,njk->nik", result.poses[:, :3, :3], gt[:, :3, :3])
    assert np.degrees(Rotation.from_matrix(relative_rotation).magnitude()).max() < 1.0
    # Speed: these six scans register ~0.70 m apart (KISS-ICP and Open3D point-to-plane ICP agree), while the
    # KITTI poses say 0.86 m; the odometry must match the scan geometry, i.e. 78-88% of the GT step.
    ratio = np.linalg.norm(step, axis=1) / np.linalg.norm(gt_step, axis=1)
    assert np.all((ratio > 0.78) & (ratio < 0.88)), ratio
    assert result.timings["frames_per_second"] > 0


def test_loop_detector_finds_and_verifies_revisit(kitti_scans):
    """A local map per scan (scans 0+1 make map 0): scan 5 (map 4) must close on map 0, 4.3 m back."""
    scans, gt = kitti_scans
    config = LoopClosureConfig(map_distance=0.01)
    detector = LoopDetector(config)
    closures = []
    for frame, scan in enumerate(scans):
        closures += detector.add_frame(frame, gt[frame], scan.points.astype(np.float64))
    closures += detector.finish()
    accepted = [c for c in closures if c.accepted]
    assert len(accepted) >= 1
    best = max(accepted, key=lambda c: c.fitness)
    assert (best.reference_frame, best.query_frame, best.reference_map, best.query_map) == (0, 5, 0, 4)
    assert best.inliers >= config.map_closures.inliers_threshold
    assert best.fitness >= config.min_fitness and best.overlap >= config.min_overlap
    # T_reference<-query: scan 5 seen from scan 0 lies ahead (+x) by the registered 0.81 x GT distance.
    translation = best.relative_pose[:3, 3]
    gt_translation = (np.linalg.inv(gt[0]) @ gt[5])[:3, 3]
    assert translation[0] > 0
    assert 0.75 < np.linalg.norm(translation) / np.linalg.norm(gt_translation) < 0.9


def _drive_map(anchor_xy: tuple[float, float], heading: float, start: float, length: float) -> LocalMap:
    """A local map of a straight drive: `length` m from anchor_xy (m) at `heading` (rad), kept scans every
    5 m, the run's odometer at `start` m when it begins; no points (proximity looks at poses only)."""
    steps = np.arange(0.0, length + 1e-9, 1.0)
    poses = np.stack([_se3([0, 0, 0], [s, 0, 0]) for s in steps])
    return LocalMap(
        points=np.empty((0, 3)),
        structure=np.empty((0, 3)),
        anchor=_se3([0, 0, heading], [*anchor_xy, 0]),
        frames=np.arange(len(steps)),
        poses=poses,
        travelled=start + steps,
        keyscans=np.arange(0, len(steps), 5),
        scans=[],
    )


def test_proximity_candidate_is_an_earlier_map_the_odometry_comes_back_near():
    config = LoopClosureConfig()
    maps = [
        _drive_map((0, 0), 0.0, 0.0, 50),  # east from the origin
        _drive_map((50, 0), np.pi / 2, 51, 50),  # north, away
        _drive_map((50, 50), np.pi, 102, 50),  # west, 50 m north of map 0: not near
        _drive_map((12, 48), -np.pi / 2, 153, 40),  # south to (12, 8): its last kept scan 8 m from map 0's
    ]
    candidates = proximity_candidates(maps, config)
    assert [(c.reference_id, c.query_id, c.source, c.inliers) for c in candidates] == [
        (0, 3, "proximity", None)
    ]
    # The initial alignment is the odometry's: map 0's anchor (the origin) seen from map 3's anchor.
    np.testing.assert_allclose(candidates[0].initial, np.linalg.inv(maps[3].anchor) @ maps[0].anchor)
    # Farther than proximity_radius, or too little driving back: no candidate.
    assert proximity_candidates(maps, LoopClosureConfig(proximity_radius=7.0)) == []
    assert proximity_candidates(maps, LoopClosureConfig(proximity_min_travel=160.0)) == []


def _street_map(rng: np.random.Generator) -> LocalMap:
    """A 100 m street (x) of flat road (z = -1.7 m) between buildings as SimTown builds them (3-6 m fronts
    2-12 m high, 9-14 m from the street's axis, 6-14 m apart) and poles at irregular x: points on a 1 m
    lattice, as a verification map is voxelised."""
    x, y = np.meshgrid(np.arange(0.0, 100.0), np.arange(-14.0, 14.5))
    parts = [np.c_[x.ravel(), y.ravel(), np.full(x.size, -1.7)]]
    for side in (-1.0, 1.0):
        start = rng.uniform(0.0, 10.0)
        while start < 100.0:
            front = np.arange(start, start + rng.uniform(3.0, 6.0))
            wx, wz = np.meshgrid(front, np.arange(-1.7, rng.uniform(2.0, 12.0)))
            parts.append(
                np.c_[wx.ravel(), np.full(wx.size, side * round(rng.uniform(9.0, 14.0))), wz.ravel()]
            )
            start = front[-1] + rng.uniform(6.0, 14.0)
    for pole_x in np.cumsum(rng.uniform(6.0, 17.0, 8)):
        parts.append(np.c_[np.full(7, pole_x), np.full(7, rng.choice([-6.0, 6.0])), np.arange(-1.7, 5.0)])
    points = np.concatenate(parts)
    points = points[points[:, 0] < 100.0] + [0.5, 0.5, 0.0]  # off the voxel borders
    return LocalMap(
        points=points,
        structure=structure_points(points, 1.0, LoopClosureConfig().structure_normal_z),
        anchor=np.eye(4),
        frames=np.arange(1),
        poses=np.eye(4)[None],
        travelled=np.zeros(1),
        keyscans=np.arange(1),
        scans=[],
    )


@pytest.mark.parametrize("seed", range(5))
def test_structure_overlap_rejects_a_map_pair_aligned_along_the_street(seed):
    """Started 10 m along the street, ICP aligns two copies of one map road on road: fitness and voxel
    overlap pass; only the structure overlap tells that the buildings and poles no longer meet."""
    config = LoopClosureConfig()
    street = _street_map(np.random.default_rng(seed))
    assert 0.1 < len(street.structure) / len(street.points) < 0.3  # buildings and poles, not the road
    registration, overlap, structure = verify_maps(street, street, np.eye(4), config)
    np.testing.assert_allclose(registration.transform, np.eye(4), atol=1e-6)
    assert (registration.fitness, overlap, structure) == pytest.approx((1.0, 1.0, 1.0))
    registration, overlap, structure = verify_maps(street, street, _se3([0, 0, 0], [10, 0, 0]), config)
    assert abs(registration.transform[0, 3]) > 5.0  # ICP stays near the wrong guess
    assert registration.fitness >= config.min_fitness and overlap >= config.min_overlap
    assert structure < config.min_structure_overlap


def test_loop_detector_verifies_proximity_candidates(kitti_scans):
    """Proximity alone (MapClosures' candidates off): scan 5 (map 4) closes on map 0, 4.3 m back."""
    scans, gt = kitti_scans
    config = LoopClosureConfig(map_distance=0.01, candidates=("proximity",), proximity_min_travel=3.0)
    detector = LoopDetector(config)
    closures = []
    for frame, scan in enumerate(scans):
        closures += detector.add_frame(frame, gt[frame], scan.points.astype(np.float64))
    closures += detector.finish()
    assert closures and all(c.source == "proximity" and c.inliers is None for c in closures)
    accepted = [c for c in closures if c.accepted]
    pairs = [(c.reference_map, c.query_map, c.reference_frame, c.query_frame) for c in accepted]
    assert pairs == [(0, 4, 0, 5)]
    assert accepted[0].fitness >= config.min_fitness and accepted[0].overlap >= config.min_overlap
    # The odometry (here the ground truth) was the initial guess; ICP moves it by the scans' 0.81 x GT scale.
    translation = accepted[0].relative_pose[:3, 3]
    gt_translation = (np.linalg.inv(gt[0]) @ gt[5])[:3, 3]
    assert 0.75 < np.linalg.norm(translation) / np.linalg.norm(gt_translation) < 0.9


def test_a_scan_is_constrained_once_when_several_map_pairs_agree(kitti_scans):
    """With 1.5 m of driving back enough, scan 5 (map 4) is near maps 0, 1 and 2: one closure for it."""
    scans, gt = kitti_scans
    config = LoopClosureConfig(map_distance=0.01, candidates=("proximity",), proximity_min_travel=1.5)
    detector = LoopDetector(config)
    closures = []
    for frame, scan in enumerate(scans):
        closures += detector.add_frame(frame, gt[frame], scan.points.astype(np.float64))
    closures += detector.finish()
    assert [c.reference_id for c in proximity_candidates(detector.maps, config)] == [0, 1, 2]
    assert [(c.reference_map, c.query_map) for c in closures if c.query_frame == 5] == [(0, 4)]
    assert all(c.accepted for c in closures) and len({c.query_frame for c in closures}) == len(closures)


def test_run_slam_with_loop_closure_on_real_scans(kitti_scans):
    scans, _ = kitti_scans
    config = SlamConfig()
    config.loops.map_distance = 0.5
    result = run_slam(iter(scans), config)
    assert result.accepted_closures, "expected a verified closure between the first and the last scans"
    for closure in result.accepted_closures:
        estimated = np.linalg.inv(result.poses[closure.reference_frame]) @ result.poses[closure.query_frame]
        np.testing.assert_allclose(estimated[:3, 3], closure.relative_pose[:3, 3], atol=0.1)
    assert np.abs(result.poses - result.odometry_poses).max() < 0.2


def _square_loop(rng: np.random.Generator, bias: float):
    """A 100-frame square of 25 m sides (1 m steps) and an odometry that drifts (yaw bias rad/frame)."""
    gt = [np.eye(4)]
    for _side in range(4):
        for step in range(25):
            if len(gt) == 100:
                break
            turn = np.pi / 2 if step == 24 else 0.0
            gt.append(gt[-1] @ _se3([0, 0, turn], [1, 0, 0]))
    gt = np.array(gt)
    odometry = [np.eye(4)]
    for i in range(1, len(gt)):
        noise = _se3([0, 0, bias] + rng.normal(0, 5e-4, 3), [0.01, 0, 0] + rng.normal(0, 0.01, 3))
        odometry.append(odometry[-1] @ np.linalg.inv(gt[i - 1]) @ gt[i] @ noise)
    return gt, np.array(odometry)


def _rmse(poses: np.ndarray, gt: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((poses[:, :3, 3] - gt[:, :3, 3]) ** 2, axis=1))))


@pytest.mark.parametrize("kernel", ["gnc", "cauchy", "huber", "dcs"])
def test_pose_graph_uses_good_closures_and_resists_a_wrong_one(kernel):
    gt, odometry = _square_loop(np.random.default_rng(0), bias=5e-4)
    good = [(0, 99, np.linalg.inv(gt[0]) @ gt[99]), (2, 97, np.linalg.inv(gt[2]) @ gt[97])]
    wrong = [(10, 60, _se3([0, 0, 1.0], [5.0, 3.0, 0.0]))]
    config = PoseGraphConfig(robust_kernel=kernel, kernel_parameter=3.0, startup_frames=0)
    odometry_error = _rmse(odometry, gt)
    assert odometry_error > 0.3
    corrected = optimize_pose_graph(odometry, good, config)
    np.testing.assert_allclose(corrected[0], odometry[0], atol=1e-6)
    assert _rmse(corrected, gt) < 0.65 * odometry_error
    with_wrong = optimize_pose_graph(odometry, good + wrong, config)
    assert _rmse(with_wrong, gt) < (0.65 if kernel in ("gnc", "cauchy", "dcs") else 2.5) * odometry_error
    gaussian = optimize_pose_graph(
        odometry, good + wrong, PoseGraphConfig(robust_kernel="none", startup_frames=0)
    )
    assert _rmse(gaussian, gt) > 10 * odometry_error


def test_pose_graph_lets_closures_fix_the_odometry_startup():
    """KISS-ICP's slow start: the first 10 steps measured at half length, the rest exact. Closures from the
    end back to the start frames must stretch the soft startup edges, not bend the whole loop."""
    gt, _ = _square_loop(np.random.default_rng(2), bias=0.0)
    steps = [np.linalg.inv(gt[i - 1]) @ gt[i] for i in range(1, len(gt))]
    for step in steps[:10]:
        step[:3, 3] *= 0.5
    odometry = [np.eye(4)]
    for step in steps:
        odometry.append(odometry[-1] @ step)
    odometry = np.stack(odometry)
    closures = [(t, q, np.linalg.inv(gt[t]) @ gt[q]) for t, q in ((0, 95), (5, 97), (12, 99))]
    soft = optimize_pose_graph(odometry, closures, PoseGraphConfig(startup_frames=10))
    stiff = optimize_pose_graph(odometry, closures, PoseGraphConfig(startup_frames=0))
    assert _rmse(soft, gt) < 0.05 < 0.3 * _rmse(stiff, gt)


def test_pose_graph_without_closures_returns_odometry():
    _, odometry = _square_loop(np.random.default_rng(1), bias=0.0)
    np.testing.assert_array_equal(optimize_pose_graph(odometry, [], PoseGraphConfig()), odometry)


def test_map_closures_ransac_is_seeded():
    """The seed hook is installed: map-closures draws its RANSAC seeds from libc rand()."""
    assert seeding.ransac_is_seeded()
    rand = ctypes.cast(ctypes.CDLL(None).rand, ctypes.c_void_p).value
    assert ctypes.c_void_p.from_address(seeding.seed_slot_address()).value == rand


def test_unseeded_ransac_is_said_once(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    """Where the seed hook cannot be installed, RANSAC runs unseeded and the user is told, once."""
    monkeypatch.setattr(seeding, "seed_slot_address", lambda: None)
    seeding._libc_seed.cache_clear()
    seeding._warn_unseeded.cache_clear()
    try:
        assert not seeding.ransac_is_seeded()
        for seed in (1, 2):
            with seeding.seeded_ransac(seed):
                pass
        assert capsys.readouterr().err == f"slameval: warning: {seeding.UNSEEDED}\n"
    finally:
        monkeypatch.undo()
        seeding._libc_seed.cache_clear()
        seeding._warn_unseeded.cache_clear()
    assert seeding.ransac_is_seeded()
