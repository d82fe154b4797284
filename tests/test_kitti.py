"""KITTI odometry + SemanticKITTI I/O: real scans, round trips, KISS-ICP's own loader, atomic writes."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from evo.tools import file_interface
from kiss_icp.datasets.kitti import KITTIOdometryDataset
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from scanio import kitti
from scanio.errors import InputError
from scanio.kitti import (
    KittiSequence,
    KittiSequenceWriter,
    camera_to_lidar,
    lidar_to_camera,
    normalize_sequence_id,
    read_bin,
    read_calib,
    read_labels,
    read_poses,
    read_times,
    sensor_preset,
    summarize,
    write_bin,
    write_calib,
    write_labels,
    write_poses,
    write_times,
)
from scanio.scan import Scan

# Tr (velodyne -> camera) of KITTI sequences 00-02, as in kitti-00-head's calib.txt.
KITTI_00_TR_ROW0 = [4.276802385584e-04, -9.999672484946e-01, -8.084491683471e-03, -1.198459927713e-02]


def overlap(points: np.ndarray, reference: np.ndarray, radius: float) -> float:
    """Fraction of `points` within `radius` (m) of some point of `reference`."""
    dist, _ = cKDTree(reference).query(points, distance_upper_bound=radius)
    return float(np.mean(dist <= radius))


def transform(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ pose[:3, :3].T + pose[:3, 3]


def labelled(scan: Scan, seed: int) -> Scan:
    """The scan with random SemanticKITTI labels (class in the low, instance in the high 16 bits)."""
    rng = np.random.default_rng(seed)
    classes = rng.choice(np.array([40, 50, 10, 252, 30], dtype=np.uint32), size=len(scan))
    instances = rng.integers(0, 70000, size=len(scan)).astype(np.uint32) & 0xFFFF
    return Scan(points=scan.points, intensity=scan.intensity, labels=classes | (instances << 16))


@pytest.fixture(scope="module")
def real(kitti_head: Path) -> KittiSequence:
    return KittiSequence(kitti_head, "00")


def test_real_sequence_layout(real: KittiSequence) -> None:
    assert len(real) == 6
    assert real.Tr.shape == (4, 4)
    np.testing.assert_allclose(real.Tr[0], KITTI_00_TR_ROW0)
    assert real.poses is not None and real.poses.shape == (6, 4, 4)
    assert real.times is not None and real.times[1] == pytest.approx(0.1037359)
    assert not real.has_labels and real.static() is None and real.metadata is None
    scan = real[0]
    assert scan.points.dtype == np.float32 and scan.points.shape == (len(scan), 3)
    assert 123_000 < len(scan) < 125_000 and scan.labels is None
    # The car drives forward: in the LiDAR frame (x forward) the 5 frames cover about 4.3 m along +x.
    assert real.poses[-1][0, 3] == pytest.approx(4.3, abs=0.1)


def test_lidar_poses_register_consecutive_real_scans(real: KittiSequence) -> None:
    assert real.poses is not None
    scan0, scan1 = real[0], real[1]
    relative = np.linalg.inv(real.poses[0]) @ real.poses[1]
    registered = overlap(transform(relative, scan1.points), scan0.points, 0.2)
    identity = overlap(scan1.points, scan0.points, 0.2)
    assert registered >= 0.85
    assert 0.6 < identity < 0.75
    # Camera-frame poses used directly as LiDAR poses are wrong, and the overlap shows it.
    cam = read_poses(real.root / "poses/00.txt")
    wrong = overlap(transform(np.linalg.inv(cam[0]) @ cam[1], scan1.points), scan0.points, 0.2)
    assert wrong < 0.3


def test_frame_conversions_invert(real: KittiSequence) -> None:
    assert real.poses is not None
    back = camera_to_lidar(lidar_to_camera(real.poses, real.Tr), real.Tr)
    np.testing.assert_allclose(back, real.poses, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        lidar_to_camera(real.poses[2], real.Tr), read_poses(real.root / "poses/00.txt")[2], rtol=0, atol=1e-12
    )


def write_copy(real: KittiSequence, root: Path, n: int = 3, metadata: dict | None = None) -> list[Scan]:
    """Write the first n real scans (labelled, with a thinned 'static' counterpart) to root/sequences/00."""
    assert real.poses is not None and real.times is not None
    scans = [labelled(real[i], seed=i) for i in range(n)]
    with KittiSequenceWriter(root, "00", real.Tr, metadata=metadata) as writer:
        for i, scan in enumerate(scans):
            writer.add(scan, real.poses[i], real.times[i], static_scan=scan.select(slice(0, None, 2)))
    return scans


@pytest.mark.parametrize(
    ("metadata", "preset"),
    [
        (None, "hdl64"),
        ({"sensor": "vlp16"}, "vlp16"),
        ({"sensor": {"preset": "vlp16", "name": "hdl64"}}, "vlp16"),
        ({"sensor": {"name": "vlp16"}}, "vlp16"),
    ],
)
def test_sensor_preset_takes_preset_then_name(metadata: dict | None, preset: str) -> None:
    assert sensor_preset(metadata, Path("metadata.json")) == preset


def test_unknown_sensor_preset_names_the_metadata_file() -> None:
    with pytest.raises(InputError, match=r"^meta/metadata.json: unknown sensor preset 'ouster128'"):
        sensor_preset({"sensor": {"name": "ouster128"}}, Path("meta/metadata.json"))


def test_round_trip_is_bit_identical(real: KittiSequence, tmp_path: Path) -> None:
    assert real.poses is not None and real.times is not None
    meta = {"generator": "simtown", "version": "1.2", "seed": 5}
    scans = write_copy(real, tmp_path, metadata=meta)
    back = KittiSequence(tmp_path, "00")
    assert len(back) == 3 and back.has_labels and back.metadata == meta
    np.testing.assert_array_equal(back.Tr, real.Tr)
    for scan, read in zip(scans, back, strict=True):
        np.testing.assert_array_equal(read.points, scan.points)
        np.testing.assert_array_equal(read.intensity, scan.intensity)
        np.testing.assert_array_equal(read.labels, scan.labels)
        assert read.labels is not None and read.labels.dtype == np.uint32
    # Times and camera-frame poses are written as exact float64 text; LiDAR poses pass a frame change.
    np.testing.assert_array_equal(back.times, real.times[:3])
    np.testing.assert_array_equal(
        read_poses(tmp_path / "poses/00.txt"), lidar_to_camera(real.poses[:3], real.Tr)
    )
    np.testing.assert_allclose(back.poses, real.poses[:3], rtol=0, atol=1e-12)

    static = back.static()
    assert static is not None and len(static) == 3 and static.has_labels
    np.testing.assert_array_equal(static[1].points, scans[1].points[::2])
    np.testing.assert_array_equal(static[1].labels, scans[1].labels[::2])
    np.testing.assert_array_equal(static.poses, back.poses)


def test_kiss_icp_kitti_loader_reads_what_we_write(real: KittiSequence, tmp_path: Path) -> None:
    assert real.poses is not None and real.times is not None
    scans = write_copy(real, tmp_path)
    dataset = KITTIOdometryDataset(str(tmp_path), "00")
    dataset.correct_kitti_scan = lambda frame: frame  # compare raw points, without its 0.205 deg correction
    assert len(dataset) == 3
    for i, scan in enumerate(scans):
        points, _ = dataset[i]
        np.testing.assert_array_equal(points, scan.points.astype(np.float64))
    # KISS-ICP parses calib.txt in float32, so its LiDAR poses agree with ours to float32 precision.
    np.testing.assert_allclose(dataset.gt_poses, real.poses[:3], rtol=0, atol=1e-5)
    np.testing.assert_allclose(dataset.get_frames_timestamps().ravel(), real.times[:3])
    assert set(dataset.calibration) == {"P0", "P1", "P2", "P3", "Tr"}


def test_evo_reads_written_poses(real: KittiSequence, tmp_path: Path) -> None:
    assert real.poses is not None
    write_copy(real, tmp_path, n=3)
    trajectory = file_interface.read_kitti_poses_file(str(tmp_path / "poses/00.txt"))
    np.testing.assert_array_equal(np.array(trajectory.poses_se3), lidar_to_camera(real.poses[:3], real.Tr))


def test_calib_round_trip(tmp_path: Path) -> None:
    rotation = np.array([[0.0, -1, 0], [0, 0, -1], [1, 0, 0]])
    tr = np.eye(4)
    tr[:3, :3], tr[:3, 3] = rotation, [0.1, -0.2, 0.3]
    write_calib(tmp_path / "calib.txt", tr)
    np.testing.assert_array_equal(read_calib(tmp_path / "calib.txt"), tr)
    lines = (tmp_path / "calib.txt").read_text().splitlines()
    assert [line.split(":")[0] for line in lines] == ["P0", "P1", "P2", "P3", "Tr"]
    assert all(len(line.split()) == 13 for line in lines)


def test_writer_replaces_an_old_sequence_and_leaves_no_temp_folders(
    real: KittiSequence, tmp_path: Path
) -> None:
    write_copy(real, tmp_path, n=3)
    write_copy(real, tmp_path, n=2, metadata={"generator": "second"})
    back = KittiSequence(tmp_path, "00")
    assert len(back) == 2 and back.metadata == {"generator": "second"}
    assert sorted(p.name for p in (tmp_path / "sequences").iterdir()) == ["00"]
    assert sorted(p.name for p in (tmp_path / "poses").iterdir()) == ["00.txt"]


def test_writer_failure_leaves_nothing(real: KittiSequence, tmp_path: Path) -> None:
    assert real.poses is not None
    with pytest.raises(RuntimeError, match="simulated crash"):
        with KittiSequenceWriter(tmp_path, "07", real.Tr) as writer:
            writer.add(real[0], real.poses[0], 0.0)
            raise RuntimeError("simulated crash")
    assert not (tmp_path / "sequences").exists()  # nor the folder the writer made for it
    assert not (tmp_path / "poses").exists()


def test_failed_background_write_is_raised_and_publishes_nothing(
    real: KittiSequence, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Scans are written on the writer's thread: a write that fails there still fails the sequence."""
    assert real.poses is not None
    calls = []

    def failing_write_bin(path: Path, points: np.ndarray, intensity: np.ndarray) -> None:
        calls.append(path.name)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")

    monkeypatch.setattr(kitti, "write_bin", failing_write_bin)
    with pytest.raises(OSError, match="No space left"):
        with KittiSequenceWriter(tmp_path, "07", real.Tr) as writer:
            for k in range(3):
                writer.add(real[k], real.poses[k], 0.1 * k)
    assert calls == ["000000.bin", "000001.bin"]  # the error stops the writing at the next scan
    assert not (tmp_path / "sequences").exists()  # nor the folder the writer made for it
    assert not (tmp_path / "poses").exists()


def test_unfinished_write_is_never_taken_for_a_sequence(real: KittiSequence, tmp_path: Path) -> None:
    """A killed writer leaves only sequences/.NN.partial-*/, which the reader does not accept as NN."""
    assert real.poses is not None
    writer = KittiSequenceWriter(tmp_path, "07", real.Tr).__enter__()
    writer.add(real[0], real.poses[0], 0.0)
    partials = list((tmp_path / "sequences").iterdir())
    assert len(partials) == 1 and partials[0].name.startswith(".07.partial-")
    with pytest.raises(InputError, match="no sequence 07 under"):
        KittiSequence(tmp_path, "07")
    writer.__exit__(None, None, None)
    assert len(KittiSequence(tmp_path, "07")) == 1


def test_writer_rejects_inconsistent_scans(real: KittiSequence, tmp_path: Path) -> None:
    assert real.poses is not None
    scan = real[0].select(slice(0, 100))
    with pytest.raises(ValueError, match="differ from the first scan"):
        with KittiSequenceWriter(tmp_path, "01", real.Tr) as writer:
            writer.add(scan, np.eye(4), 0.0)
            writer.add(labelled(scan, seed=0), np.eye(4), 0.1)
    with pytest.raises(ValueError, match="no scans were added"):
        with KittiSequenceWriter(tmp_path, "01", real.Tr):
            pass
    assert not (tmp_path / "sequences").exists()


def test_summary_of_real_sequence(real: KittiSequence) -> None:
    quick = summarize(real)
    full = summarize(real, read_all_scans=True)
    assert quick.scans_read == 1 and full.scans_read == 6
    assert full.points_min == 123_924 and full.points_max == 124_668
    assert full.path_length_m == pytest.approx(4.3, abs=0.05)
    assert full.duration_s == pytest.approx(0.5184302)
    assert full.has_poses and not full.has_labels and not full.has_static and full.generator is None


def test_read_bin_real_scan_size(kitti_head: Path) -> None:
    path = kitti_head / "sequences/00/velodyne/000000.bin"
    points, intensity = read_bin(path)
    assert points.shape[0] * 16 == path.stat().st_size
    assert intensity.dtype == np.float32 and 0 <= intensity.min() and intensity.max() <= 1


def test_file_round_trips_are_exact_on_awkward_values(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    points = rng.normal(0, 50, size=(1000, 3)).astype(np.float32)
    points[:4, 0] = [
        -0.0,
        np.float32(1e-38),
        np.float32(999.99994),
        -np.finfo(np.float32).tiny,
    ]  # 1 km: no LiDAR
    intensity = rng.uniform(0, 1, 1000).astype(np.float32)
    labels = rng.integers(0, 2**32, 1000, dtype=np.uint64).astype(np.uint32)
    write_bin(tmp_path / "a.bin", points, intensity)
    write_labels(tmp_path / "a.label", labels)
    back_points, back_intensity = read_bin(tmp_path / "a.bin")
    assert back_points.tobytes() == points.tobytes() and back_intensity.tobytes() == intensity.tobytes()
    assert read_labels(tmp_path / "a.label", n_points=1000).tobytes() == labels.tobytes()

    poses = np.tile(np.eye(4), (50, 1, 1))
    poses[:, :3, :3] = Rotation.random(50, random_state=1).as_matrix()  # rigid, as the reader demands
    poses[:, :3, 3] = rng.normal(0, 1e3, size=(50, 3)) * 10.0 ** rng.integers(-12, 6, size=(50, 3))
    times = np.cumsum(rng.uniform(0.09, 0.11, 50)) + 1e9
    write_poses(tmp_path / "p.txt", poses)
    write_times(tmp_path / "t.txt", times)
    assert read_poses(tmp_path / "p.txt").tobytes() == poses.tobytes()
    assert read_times(tmp_path / "t.txt").tobytes() == times.tobytes()


def test_sequence_ids() -> None:
    assert normalize_sequence_id(5) == "05" and normalize_sequence_id("00") == "00"
    assert normalize_sequence_id("town-a") == "town-a"
    for bad in ("", "../00", ".05.partial-x"):
        with pytest.raises(InputError, match="is not a sequence id"):
            normalize_sequence_id(bad)


def test_written_files_and_folders_get_the_usual_permissions(tmp_path: Path) -> None:
    from scanio.atomic_files import atomic_file, staged_dir

    with atomic_file(tmp_path / "a.txt") as tmp:
        tmp.write_text("x")
    with staged_dir(tmp_path / "run") as staging:
        (staging / "f").write_text("y")
    mask = os.umask(0)
    os.umask(mask)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o666 & ~mask
    assert (tmp_path / "run").stat().st_mode & 0o777 == 0o777 & ~mask


def test_selecting_points_by_mask_index_or_slice_keeps_every_field_aligned(real: KittiSequence) -> None:
    scan = real[0]
    scan = Scan(scan.points, scan.intensity, np.arange(len(scan), dtype=np.uint32), None, None)
    mask = scan.points[:, 0] > 0
    for chosen in (mask, np.flatnonzero(mask), slice(3, 50, 7)):
        part = scan.select(chosen)
        assert np.array_equal(part.points, scan.points[chosen])
        assert np.array_equal(part.intensity, scan.intensity[chosen])
        assert np.array_equal(part.labels, scan.labels[chosen])  # each point keeps its own label
        assert part.times is None and part.rings is None
    with pytest.raises(IndexError, match="a boolean mask of shape"):
        scan.select(mask[:-1])
