"""The cleaned map (map.ply), its DynamicMap_Benchmark scores SA / DA / AA, the segmentation's IoU and evo's
result zips, on hand-built maps and through `slameval run` on the real KITTI frames with made-up labels."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest

from scanio.kitti import KittiSequence
from scanio.scan import dynamic_mask
from slameval.preprocess import PreprocessConfig
from slameval.scoring import dynamic_scores
from slameval.scoring.cleaned_map import ChunkedMap, MapConfig, transform, voxel_centroids, write_ply
from slameval.scoring.dynamic_scores import RemovalTally, SegmentationTally, removal_scores
from slameval.single_run.config import RunConfig
from slameval.single_run.evaluate import evaluate
from slameval.single_run.rundir import APE_RESULT_FILE, MAP_FILE, METRICS_FILE, RPE_RESULT_FILE

VOXEL = 0.1


def grid_points(x0: float, count: int, z: float = 0.0) -> np.ndarray:
    """`count` x `count` points 0.1 m apart from (x0, 0, z), one per 0.1 m voxel (at the voxels' centres)."""
    i, j = np.meshgrid(np.arange(count), np.arange(count), indexing="ij")
    return np.stack([x0 + (i.ravel() + 0.5) * VOXEL, (j.ravel() + 0.5) * VOXEL, np.full(i.size, z)], axis=1)


@pytest.fixture
def hand_built_map() -> tuple[np.ndarray, np.ndarray]:
    """A labelled map: a 10 x 10 static patch (100 points) and, 2 m away, a 5 x 5 dynamic one (25 points)."""
    static, dynamic = grid_points(0.0, 10), grid_points(2.0, 5)
    return np.concatenate([static, dynamic]), np.r_[np.zeros(100, bool), np.ones(25, bool)]


def scores_of(points: np.ndarray, dynamic: np.ndarray, cleaned: np.ndarray) -> dynamic_scores.RemovalScores:
    tally = RemovalTally(VOXEL)
    tally.add(points, dynamic, cleaned)
    return tally.scores()


def test_every_static_point_kept_and_every_dynamic_one_removed_scores_100(hand_built_map) -> None:
    points, dynamic = hand_built_map
    scores = scores_of(points, dynamic, points[~dynamic])
    assert (scores.sa_pct, scores.da_pct, scores.aa_pct, scores.ha_pct) == (100.0, 100.0, 100.0, 100.0)
    assert (scores.static_points, scores.dynamic_points) == (100, 25)


def test_keeping_everything_or_dropping_static_points_scores_what_the_benchmark_defines(
    hand_built_map,
) -> None:
    points, dynamic = hand_built_map
    kept_all = scores_of(points, dynamic, points)
    assert (kept_all.sa_pct, kept_all.da_pct, kept_all.aa_pct) == (100.0, 0.0, 0.0)
    # Half the static patch (x < 0.5 m) and 10 of the 25 dynamic points gone; the other points kept, moved
    # within their voxels (voxel matching: a cleaned point anywhere in the voxel keeps it).
    gone = (points[:, 0] < 0.5) | (dynamic & (np.arange(len(points)) < 110))
    cleaned = points[~gone] + 0.04
    scores = scores_of(points, dynamic, cleaned)
    assert scores.sa_pct == pytest.approx(50.0) and scores.da_pct == pytest.approx(40.0)
    assert scores.aa_pct == pytest.approx(math.sqrt(50.0 * 40.0))  # the geometric mean, evaluate_all.py's AA
    assert scores.ha_pct == pytest.approx(2 * 50.0 * 40.0 / 90.0)


def test_a_dynamic_point_sharing_a_voxel_with_a_kept_point_counts_as_kept(hand_built_map) -> None:
    points, dynamic = hand_built_map
    ghost = points[dynamic][:1] + 0.01  # one output point in the first dynamic point's voxel
    scores = scores_of(points, dynamic, np.concatenate([points[~dynamic], ghost]))
    assert scores.da_pct == pytest.approx(100.0 * 24 / 25) and scores.sa_pct == 100.0


def test_scores_do_not_depend_on_how_scans_are_merged(hand_built_map, monkeypatch) -> None:
    points, dynamic = hand_built_map
    cleaned = points[points[:, 0] > 0.3]
    whole = scores_of(points, dynamic, cleaned)
    monkeypatch.setattr(dynamic_scores, "_MERGE_EVERY", 10)  # merge after nearly every scan
    tally = RemovalTally(VOXEL)
    for part in np.array_split(np.arange(len(points)), 7):
        in_part = np.isin(np.arange(len(cleaned)), part)  # the output split differently from the input
        tally.add(points[part], dynamic[part], cleaned[in_part])
    assert tally.scores() == whole


def test_no_dynamic_points_leaves_da_and_aa_undefined() -> None:
    scores = removal_scores(static_kept=3, static=4, dynamic_removed=0, dynamic=0)
    assert scores.sa_pct == 75.0 and scores.da_pct is None and scores.aa_pct is None


def test_segmentation_iou_is_tp_over_tp_fp_fn() -> None:
    tally = SegmentationTally()
    tally.add(np.array([1, 1, 0, 0, 1], bool), np.array([1, 0, 1, 0, 1], bool))  # TP 2, FP 1, FN 1
    tally.add(np.array([0, 1], bool), np.array([0, 1], bool))  # TP 1
    assert tally.iou() == pytest.approx(3 / 5)
    assert SegmentationTally().iou() is None


def test_voxel_centroids_average_each_voxel_with_weights() -> None:
    points = np.array([[0.01, 0.01, 0.01], [0.09, 0.09, 0.09], [0.55, 0.0, 0.0]])
    centroids, weights = voxel_centroids(points, VOXEL, weights=np.array([1, 3, 2]))
    order = np.argsort(centroids[:, 0])
    np.testing.assert_allclose(centroids[order], [[0.07, 0.07, 0.07], [0.55, 0.0, 0.0]])
    assert weights[order].tolist() == [4, 2]


def test_chunked_map_is_placed_by_the_slam_poses_and_opens_in_open3d(tmp_path) -> None:
    """Three scans of one patch, odometry poses 1 m apart; the SLAM poses move the second chunk by 5 m."""
    config = MapConfig(voxel_size_m=VOXEL, chunk_frames=2)
    patch = grid_points(0.0, 4, z=1.0)
    odometry = np.stack([np.eye(4)] * 3)
    odometry[:, 0, 3] = [0.0, 1.0, 2.0]
    chunked = ChunkedMap(config)
    for i, pose in enumerate(odometry):
        chunked.add(i, pose, patch - pose[:3, 3])  # every scan sees the patch at one place in the world
    slam = odometry.copy()
    slam[2, 0, 3] += 5.0  # the third frame starts the second chunk
    points = chunked.points(slam)
    path = tmp_path / "map.ply"
    write_ply(path, points)
    read = np.asarray(o3d.io.read_point_cloud(str(path)).points)
    expected = np.concatenate([patch, patch + [5.0, 0.0, 0.0]])
    np.testing.assert_allclose(read[np.lexsort(read.T)], expected[np.lexsort(expected.T)], atol=1e-6)


# --- through `slameval run` ------------------------------------------------------------------------------


def run(root: Path, out: Path, name: str, seg: str = "gt") -> Path:
    """One run on sequence 00 of `root` (slameval.single_run.evaluate, in this process); its run directory."""
    config = RunConfig(seq="00", data=root, out=out, preprocess=PreprocessConfig(name=name, seg=seg))
    return evaluate(config).path


@pytest.fixture(scope="module")
def two_runs(labelled_kitti_head: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Pure-Dynamic and Detect & Delete (GT-Seg) on the real frames whose points 4-9 m ahead are a 'car'."""
    out = tmp_path_factory.mktemp("map-runs")
    runs: dict[str, Path] = {}
    for name in ("pure-dynamic", "detect-delete"):
        runs[name] = run(labelled_kitti_head, out, name)
    return runs


def test_run_scores_its_cleaned_map_against_the_labels(two_runs, labelled_kitti_head) -> None:
    kept = json.loads((two_runs["pure-dynamic"] / METRICS_FILE).read_text())["map_scores"]
    assert (kept["sa_pct"], kept["da_pct"], kept["aa_pct"]) == (100.0, 0.0, 0.0)
    cleaned = json.loads((two_runs["detect-delete"] / METRICS_FILE).read_text())["map_scores"]
    assert cleaned["sa_pct"] == 100.0  # every static point is kept as it is
    assert cleaned["dynamic_points"] == kept["dynamic_points"] > 1000
    # DA recomputed from the definition: a labelled 'car' point is removed unless a static point of any scan
    # (placed with the ground-truth poses) lies in its 0.2 m voxel. The 'car' moves with the sensor over road
    # that other scans saw as static, so at map level part of it cannot be told from that road.
    sequence = KittiSequence(labelled_kitti_head, "00")
    static_voxels, car_voxels = set(), []
    for scan, pose in zip(sequence, sequence.poses, strict=True):
        near = np.linalg.norm(scan.points, axis=1) <= 50.0
        voxels = np.floor(transform(pose, scan.points[near]) / 0.2).astype(np.int64)
        car = dynamic_mask(scan.labels[near])
        static_voxels.update(map(tuple, voxels[~car]))
        car_voxels += map(tuple, voxels[car])
    removed = sum(v not in static_voxels for v in car_voxels)
    assert len(car_voxels) == cleaned["dynamic_points"]
    assert cleaned["da_pct"] == pytest.approx(100.0 * removed / len(car_voxels), abs=1e-9)
    assert 10.0 < cleaned["da_pct"] < 100.0


def test_run_writes_its_cleaned_map_as_a_ply_in_the_slam_frame(two_runs) -> None:
    cloud = o3d.io.read_point_cloud(str(two_runs["detect-delete"] / MAP_FILE))
    points = np.asarray(cloud.points)
    assert len(points) > 10_000
    # Within 50 m (max_range_m) of the SLAM trajectory, whose first pose is the origin.
    assert np.linalg.norm(points, axis=1).max() < 50.0 + 5.0
    # The car (4-9 m ahead of the first scans) is gone from the cleaned map, not from the raw one.
    ahead = (points[:, 0] > 5) & (points[:, 0] < 8) & (np.abs(points[:, 1]) < 1)
    raw = np.asarray(o3d.io.read_point_cloud(str(two_runs["pure-dynamic"] / MAP_FILE)).points)
    raw_ahead = (raw[:, 0] > 5) & (raw[:, 0] < 8) & (np.abs(raw[:, 1]) < 1)
    assert ahead.sum() < 0.2 * raw_ahead.sum()


def test_no_map_skips_the_map_and_its_scores_and_reuses_a_run_that_has_them(
    two_runs, labelled_kitti_head, cli, tmp_path
) -> None:
    with_map = json.loads((two_runs["detect-delete"] / METRICS_FILE).read_text())
    data = str(labelled_kitti_head)
    args = ("run", "--seq", "00", "--data", data, "--preproc", "detect-delete", "--seg", "gt")
    code, out, err = cli(*args, "--out", str(tmp_path), "--no-map")
    assert code == 0, err
    path = tmp_path / "00" / two_runs["detect-delete"].name
    without = json.loads((path / METRICS_FILE).read_text())
    assert without["map_scores"] is None and not (path / MAP_FILE).exists()
    assert without["slam"]["ate_m"] == with_map["slam"]["ate_m"]
    # the finished run with its map answers a request without one; the reverse is recomputed
    stamp = (two_runs["detect-delete"] / METRICS_FILE).stat().st_mtime_ns
    code, out, err = cli(*args, "--out", str(two_runs["detect-delete"].parents[1]), "--no-map")
    assert code == 0, err
    assert (two_runs["detect-delete"] / METRICS_FILE).stat().st_mtime_ns == stamp
    code, out, err = cli(*args, "--out", str(tmp_path))
    assert code == 0, err
    assert json.loads((path / METRICS_FILE).read_text())["map_scores"] == with_map["map_scores"]
    assert (path / MAP_FILE).is_file()


def test_evo_res_compares_two_runs_with_the_values_of_metrics_json(two_runs, tmp_path) -> None:
    evo_res = Path(sys.executable).parent / "evo_res"
    env = {**os.environ, "HOME": str(tmp_path)}  # evo's settings: its defaults, in a fresh ~/.evo
    for result_file, metric in ((APE_RESULT_FILE, "ate_m"), (RPE_RESULT_FILE, "rpe_trans_m")):
        table = tmp_path / f"{result_file}.csv"
        zips = [str(two_runs[name] / result_file) for name in ("pure-dynamic", "detect-delete")]
        done = subprocess.run(
            [str(evo_res), *zips, "--save_table", str(table), "--no_warnings"],
            capture_output=True,
            text=True,
            env=env,
            timeout=300,
        )
        assert done.returncode == 0, done.stderr + done.stdout
        rows = list(csv.DictReader(table.open()))
        assert len(rows) == 2
        for row, name in zip(rows, ("pure-dynamic", "detect-delete"), strict=True):
            expected = json.loads((two_runs[name] / METRICS_FILE).read_text())["slam"][metric]
            assert abs(float(row["rmse"]) - expected) < 1e-9


def test_model_seg_run_records_the_unets_point_iou(labelled_kitti_head, tmp_path) -> None:
    from dslr.infer import segment

    path = run(labelled_kitti_head, tmp_path, "detect-delete", seg="model")
    iou = json.loads((path / METRICS_FILE).read_text())["segmentation_iou"]
    sequence = KittiSequence(labelled_kitti_head, "00")
    tally = SegmentationTally()
    for scan in sequence:
        tally.add(segment(scan.points, scan.rings), dynamic_mask(scan.labels))
    assert iou == pytest.approx(tally.iou(), abs=1e-12) and 0.0 < iou < 1.0
