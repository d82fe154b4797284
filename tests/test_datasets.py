"""The scan sources behind one interface: folders of .bin / .ply / .pcd scans with KITTI or TUM poses, ROS1
and ROS2 (mcap) bags, the registry that picks the reader, the one-line errors, and the same ATE from the
same real scans read as KITTI, as a PLY folder and from a bag."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
from evo.tools import file_interface
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore

from scanio.datasets import FILE_READERS, DatasetRegistry, ScanSequence, SourceRequest
from scanio.datasets.pointcloud2 import decode_points
from scanio.errors import InputError
from scanio.kitti import KittiSequence, write_bin, write_poses
from scanio.scan import Scan
from simtown.reader import simtown_reader
from slameval.data.sources import dataset_registry, open_sequence
from slameval.single_run.rundir import CONFIG_FILE, METRICS_FILE, trajectory_path
from slameval.single_run.trajectory_files import write_tum_trajectory

TOPIC = "/velodyne_points"
FLOAT32 = 7  # sensor_msgs/PointField


def drive(n: int = 4, points: int = 300) -> tuple[list[Scan], np.ndarray, np.ndarray]:
    """n random scans, LiDAR poses 1 m apart along x with a little yaw, times 0.1 s apart."""
    rng = np.random.default_rng(0)
    scans = [
        Scan(
            rng.uniform(-20, 20, (points, 3)).astype(np.float32), rng.uniform(0, 1, points).astype(np.float32)
        )
        for _ in range(n)
    ]
    poses = np.tile(np.eye(4), (n, 1, 1))
    for i, yaw in enumerate(np.linspace(0, 0.3, n)):
        poses[i, :2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
        poses[i, 0, 3] = float(i)
    return scans, poses, 100.0 + 0.1 * np.arange(n)


def write_cloud(path: Path, scan: Scan) -> None:
    """A .ply or .pcd file of the scan's points and intensity (float32), through Open3D."""
    cloud = o3d.t.geometry.PointCloud()
    cloud.point.positions = o3d.core.Tensor(scan.points)
    cloud.point.intensity = o3d.core.Tensor(scan.intensity.reshape(-1, 1))
    assert o3d.t.io.write_point_cloud(str(path), cloud)


def write_folder(folder: Path, scans: list[Scan], suffix: str) -> Path:
    """The scans as folder/scan_<i><suffix>; names not zero-padded, so name order must compare numbers."""
    folder.mkdir(parents=True)
    for i, scan in enumerate(scans):
        path = folder / f"scan_{i}{suffix}"
        if suffix == ".bin":
            write_bin(path, scan.points, scan.intensity)
        else:
            write_cloud(path, scan)
    return folder


def write_pose_file(path: Path, poses: np.ndarray, times: np.ndarray, fmt: str) -> Path:
    if fmt == "kitti":
        write_poses(path, poses)
    else:
        write_tum_trajectory(path, poses, times)
    return path


def pointcloud2(typestore, scan: Scan, stamp: float):
    """A PointCloud2 message of the scan (x y z intensity float32, 16 bytes a point) with header `stamp`."""
    types = typestore.types
    header_fields = {"seq": 0} if "seq" in types["std_msgs/msg/Header"].__dataclass_fields__ else {}
    data = np.empty((len(scan), 4), dtype="<f4")
    data[:, :3], data[:, 3] = scan.points, scan.intensity
    fields = [
        types["sensor_msgs/msg/PointField"](name=name, offset=4 * k, datatype=FLOAT32, count=1)
        for k, name in enumerate(("x", "y", "z", "intensity"))
    ]
    sec = int(stamp)
    time = types["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((stamp - sec) * 1e9))
    return types["sensor_msgs/msg/PointCloud2"](
        header=types["std_msgs/msg/Header"](stamp=time, frame_id="velodyne", **header_fields),
        height=1,
        width=len(scan),
        fields=fields,
        is_bigendian=False,
        point_step=16,
        row_step=16 * len(scan),
        data=np.frombuffer(data.tobytes(), dtype=np.uint8),
        is_dense=True,
    )


def write_bag(
    path: Path, scans: list[Scan], times: np.ndarray, kind: str, topics: tuple[str, ...] = (TOPIC,)
):
    """The scans as PointCloud2 messages on each of `topics`: kind "ros1" a .bag file, "mcap" a ROS2 bag
    folder with mcap storage. Returns what --data names: the .bag file or the ROS2 folder."""
    msgtype = "sensor_msgs/msg/PointCloud2"
    if kind == "ros1":
        typestore = get_typestore(Stores.ROS1_NOETIC)
        writer, serialize = Ros1Writer(path), typestore.serialize_ros1
    else:
        typestore = get_typestore(Stores.ROS2_HUMBLE)
        writer = Ros2Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        serialize = typestore.serialize_cdr
    with writer:
        connections = [writer.add_connection(topic, msgtype, typestore=typestore) for topic in topics]
        for scan, stamp in zip(scans, times, strict=True):
            raw = serialize(pointcloud2(typestore, scan, float(stamp)), msgtype)
            for connection in connections:
                writer.write(connection, int(round(stamp * 1e9)), raw)
    return path


def assert_same_scans(sequence: ScanSequence, scans: list[Scan]) -> None:
    assert len(sequence) == len(scans)
    for read, written in zip(sequence, scans, strict=True):
        np.testing.assert_array_equal(read.points, written.points)
        np.testing.assert_array_equal(read.intensity, written.intensity)
        assert read.labels is None


@pytest.mark.parametrize("suffix", [".bin", ".ply", ".pcd"])
@pytest.mark.parametrize("fmt", ["kitti", "tum"])
def test_a_folder_of_scans_reads_back_identical_points_and_poses(
    tmp_path: Path, suffix: str, fmt: str
) -> None:
    scans, poses, times = drive(n=11)  # scan_10 sorts after scan_9
    folder = write_folder(tmp_path / "drive", scans, suffix)
    pose_path = write_pose_file(tmp_path / "poses.txt", poses, times, fmt)
    sequence = open_sequence("05", folder, poses=pose_path)
    assert isinstance(sequence, ScanSequence)
    assert sequence.seq == "drive" and not sequence.has_labels and sequence.static() is None
    assert_same_scans(sequence, scans)
    np.testing.assert_allclose(sequence.poses, poses, atol=1e-12)
    if fmt == "tum":
        np.testing.assert_allclose(sequence.times, times)
    else:
        assert sequence.times is None
    assert sequence.metadata["poses_format"] == fmt and sequence.frame_location(10).endswith(
        f"scan_10{suffix}"
    )


def test_a_folder_without_poses_has_no_ground_truth(tmp_path: Path) -> None:
    scans, _, _ = drive(n=2)
    sequence = open_sequence("05", write_folder(tmp_path / "d", scans, ".pcd"))
    assert sequence.poses is None and sequence.times is None


def test_the_real_kitti_raw_pcd_folder_reads(kitti_head: Path) -> None:
    folder = kitti_head.parent / "kitti-raw-pcd-22" / "pcd"
    if not folder.is_dir():
        pytest.skip(f"{folder} not found")
    sequence = open_sequence("05", folder)
    assert len(sequence) == 22 and sequence.seq == "pcd"
    scan = sequence[21]
    assert len(scan) > 100_000 and 0 <= scan.intensity.min() and scan.intensity.max() <= 1


@pytest.mark.parametrize("kind", ["ros1", "mcap", "mcap-file"])
def test_a_bag_reads_back_identical_points_poses_and_stamps(tmp_path: Path, kind: str) -> None:
    scans, poses, times = drive()
    bag = write_bag(tmp_path / ("drive.bag" if kind == "ros1" else "drive"), scans, times, kind.split("-")[0])
    if kind == "mcap-file":
        bag = next(bag.glob("*.mcap"))
    pose_path = write_pose_file(tmp_path / "poses.tum", poses, times, "tum")
    sequence = open_sequence("05", bag, poses=pose_path)
    assert sequence.seq.startswith("drive") and sequence.metadata["topic"] == TOPIC
    assert_same_scans(sequence, scans)
    assert_same_scans(sequence, scans)  # read again, out of order: scans are looked up by recording time
    np.testing.assert_array_equal(sequence[2].points, scans[2].points)
    np.testing.assert_allclose(sequence.poses, poses, atol=1e-12)
    np.testing.assert_allclose(sequence.times, times, atol=1e-9)


def test_pointcloud2_layout_big_endian_padded_rows_and_no_intensity() -> None:
    """Fields at their offsets in a padded point, big-endian, rows longer than their points."""
    from types import SimpleNamespace as Msg

    points = np.arange(12, dtype=np.float32).reshape(2, 2, 3)  # 2 rows of 2 points
    point = np.dtype({"names": ["x", "y", "z"], "formats": [">f4"] * 3, "offsets": [8, 0, 4], "itemsize": 20})
    row_step = 2 * 20 + 7
    data = np.zeros((2, row_step), dtype=np.uint8)
    for r in range(2):
        cells = np.zeros(2, dtype=point)
        cells["x"], cells["y"], cells["z"] = points[r].T
        data[r, :40] = np.frombuffer(cells.tobytes(), np.uint8)
    fields = [
        Msg(name=name, offset=off, datatype=FLOAT32, count=1)
        for name, off in zip("xyz", (8, 0, 4), strict=True)
    ]
    msg = Msg(
        fields=fields,
        is_bigendian=True,
        point_step=20,
        row_step=row_step,
        width=2,
        height=2,
        data=data.ravel(),
    )
    decoded, intensity = decode_points(msg, "test")
    np.testing.assert_array_equal(decoded, points.reshape(-1, 3))
    np.testing.assert_array_equal(intensity, np.zeros(4, np.float32))


def test_the_registry_picks_the_reader_from_what_it_finds(kitti_head: Path, tmp_path: Path) -> None:
    scans, _, times = drive(n=2)
    registry = dataset_registry()
    assert registry.names == ("simtown", "kitti", "folder", "rosbag")
    found = {
        "kitti": kitti_head,
        "folder": write_folder(tmp_path / "ply", scans, ".ply"),
        "rosbag": write_bag(tmp_path / "a.bag", scans, times, "ros1"),
        "simtown": tmp_path / "not-yet",
    }
    found["rosbag-folder"] = write_bag(tmp_path / "ros2", scans, times, "mcap")
    for name, path in found.items():
        assert registry.reader(path).name == name.split("-")[0], name
    assert registry.reader(None).name == "simtown"
    assert DatasetRegistry(FILE_READERS).reader(kitti_head).name == "kitti"
    with pytest.raises(InputError, match="not a scan source"):
        registry.reader(write_pose_file(tmp_path / "x.txt", np.eye(4)[None], times[:1], "kitti"))
    with pytest.raises(InputError, match="unknown dataset 'velodyne'; available: simtown, kitti"):
        registry.reader(kitti_head, "velodyne")
    with pytest.raises(ValueError, match="registered already"):
        registry.register(FILE_READERS[0])
    # --dataset names the reader: the KITTI root read as plain KITTI, a folder of scans as a folder
    _, sequence = registry.open(SourceRequest(kitti_head, "0"), "kitti")
    assert isinstance(sequence, KittiSequence) and sequence.seq == "00"


def write_garbage(path: Path) -> Path:
    path.write_bytes(b"not a point cloud\n")
    return path


def float64_frame(kitti_head: Path, folder: Path) -> Path:
    """A copy of the real KITTI root with scan 3 written as float64 x y z r: still a whole number of float32
    points (twice as many), so only its values show it (ATE 0.240 -> 1.293 m when it was read)."""
    root = folder / "kitti"
    shutil.copytree(kitti_head, root)
    scan = root / "sequences/00/velodyne/000003.bin"
    scan.write_bytes(np.fromfile(scan, dtype="<f4").astype("<f8").tobytes())
    return root


def cut_in_half(path: Path) -> Path:
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])
    return path


def garbage_body(path: Path, header_end: bytes) -> Path:
    """The file with its body (after the header line starting `header_end`) replaced by as many random
    bytes."""
    raw = path.read_bytes()
    body = raw.index(b"\n", raw.index(header_end)) + 1
    path.write_bytes(raw[:body] + np.random.default_rng(1).bytes(len(raw) - body))
    return path


def bad_sources(tmp_path: Path, kitti_head: Path) -> dict[str, tuple[dict, str]]:
    """Each bad input: the open_sequence arguments, and what its one-line error says."""
    scans, poses, times = drive(n=3)
    far = [scans[0], Scan(scans[1].points.copy(), scans[1].intensity), scans[2]]
    far[1].points[7] = [5000.0, 0.0, 1.0]  # 5 km from the sensor
    negative = [scans[0], scans[1], Scan(scans[2].points, -scans[2].intensity)]
    cut_ply = write_folder(tmp_path / "cut-ply", scans, ".ply")
    cut_in_half(cut_ply / "scan_2.ply")
    garbage_ply = write_folder(tmp_path / "garbage-ply", scans, ".ply")
    garbage_body(garbage_ply / "scan_1.ply", b"end_header")
    ascii_ply = tmp_path / "ascii-ply"
    ascii_ply.mkdir()
    for i, scan in enumerate(scans):
        cloud = o3d.t.geometry.PointCloud(o3d.core.Tensor(scan.points))
        assert o3d.t.io.write_point_cloud(str(ascii_ply / f"{i}.ply"), cloud, write_ascii=True)
    lines = (ascii_ply / "1.ply").read_text().splitlines(keepends=True)
    lines[lines.index("end_header\n") + 6] = "0.5 1e3x 2\n"
    (ascii_ply / "1.ply").write_text("".join(lines))
    cut_pcd = write_folder(tmp_path / "cut-pcd", scans, ".pcd")
    cut_in_half(cut_pcd / "scan_0.pcd")
    folder = write_folder(tmp_path / "pcd", scans, ".pcd")
    write_garbage(write_folder(tmp_path / "bad", scans, ".pcd") / "scan_1.pcd")
    few = write_folder(tmp_path / "few", [Scan(s.points[:50], s.intensity[:50]) for s in scans], ".ply")
    two_topics = write_bag(tmp_path / "two.bag", scans, times, "ros1", (TOPIC, "/other"))
    bag = write_bag(tmp_path / "one.bag", scans, times, "ros1")
    short = write_pose_file(tmp_path / "short.txt", poses[:2], times[:2], "kitti")
    wide = tmp_path / "wide.txt"
    wide.write_text("1 2 3\n")
    mixed = write_folder(tmp_path / "mixed", scans[:1], ".bin")
    write_cloud(mixed / "scan_9.ply", scans[0])
    return {
        "unreadable-scan": ({"data": tmp_path / "bad"}, "scan_1.pcd: no points read"),
        "empty-cloud": ({"data": few}, "scan_0.ply: 50 points with finite coordinates, fewer than the 100"),
        "pose-count": ({"data": folder, "poses": short}, f"{short}: 2 poses but 3 scans in {folder}"),
        "pose-width": ({"data": folder, "poses": wide}, "wide.txt:1: 3 numbers; a poses file has 12"),
        "missing-poses": ({"data": folder, "poses": tmp_path / "no.txt"}, "no.txt: missing poses file"),
        "mixed-folder": ({"data": mixed}, "holds .bin and .ply scans"),
        "topic-not-found": ({"data": bag, "topic": "/points"}, "one.bag: topic /points not found"),
        "several-topics": ({"data": two_topics}, "2 PointCloud2 topics (/other, /velodyne_points)"),
        "bag-pose-count": ({"data": bag, "poses": short}, "2 poses but 3 scans in"),
        "unreadable-bag": ({"data": write_garbage(tmp_path / "junk.bag")}, "junk.bag: not a readable bag"),
        "poses-for-kitti": ({"data": kitti_head, "poses": short}, "the kitti reader does not take it"),
        "topic-for-folder": ({"data": folder, "topic": TOPIC}, "the folder reader does not take it"),
        "float64-bin": (
            {"data": float64_frame(kitti_head, tmp_path)},
            "000003.bin: 103719 of 248334 points lie beyond 1000 m of the sensor",
        ),
        "far-point": (
            {"data": write_folder(tmp_path / "far", far, ".bin")},
            "scan_1.bin: 1 of 300 points lie beyond 1000 m of the sensor (first: 5000 0 1)",
        ),
        "negative-intensity": (
            {"data": write_folder(tmp_path / "negative", negative, ".pcd")},
            "scan_2.pcd: 300 of 300 points have an intensity outside 0-65535",
        ),
        "ply-cut-in-half": (
            {"data": cut_ply},
            "scan_2.ply: cut short: its header declares 300 points of 16 bytes (4800 bytes of binary data), "
            "the file holds 2316 bytes of them",
        ),
        "ply-garbage-body": ({"data": garbage_ply}, "scan_1.ply: 252 of 295 points lie beyond 1000 m"),
        "ascii-ply-garbage": ({"data": ascii_ply}, "1.ply:14: expected a point of 3 numbers"),
        "pcd-cut-in-half": ({"data": cut_pcd}, "scan_0.pcd: cut short: its header declares 300 points"),
    }


CASES = [
    "unreadable-scan",
    "empty-cloud",
    "pose-count",
    "pose-width",
    "missing-poses",
    "mixed-folder",
    "topic-not-found",
    "several-topics",
    "bag-pose-count",
    "unreadable-bag",
    "poses-for-kitti",
    "topic-for-folder",
    "float64-bin",
    "far-point",
    "negative-intensity",
    "ply-cut-in-half",
    "ply-garbage-body",
    "ascii-ply-garbage",
    "pcd-cut-in-half",
]


def test_simtown_reads_the_root_and_warns_through_whoever_registers_its_reader(
    simtown_root: Path, tmp_path: Path
) -> None:
    warned: list[str] = []
    reader = simtown_reader(lambda: simtown_root, warned.append)
    assert reader.name == "simtown" and reader.claims(None) and not reader.claims(Path(__file__))
    sequence = reader.open(SourceRequest(path=None, seq="05", frames=30), None)
    assert (sequence.root, sequence.seq, len(sequence), warned) == (simtown_root, "05", 30, [])
    shutil.copytree(simtown_root / "sequences" / "05", tmp_path / "sequences" / "05")
    shutil.copytree(simtown_root / "poses", tmp_path / "poses")
    meta = tmp_path / "sequences" / "05" / "metadata.json"
    meta.write_text(json.dumps({**json.loads(meta.read_text()), "generator_version": "6"}))
    assert len(reader.open(SourceRequest(path=tmp_path, seq="05"), None)) == 30
    assert len(warned) == 1 and "written by SimTown version 6" in warned[0]
    assert dataset_registry().names == ("simtown", *(r.name for r in FILE_READERS))


@pytest.mark.parametrize("case", CASES)
def test_bad_input_is_one_input_error_naming_the_file(tmp_path: Path, kitti_head: Path, case: str) -> None:
    arguments, message = bad_sources(tmp_path, kitti_head)[case]
    with pytest.raises(InputError) as error:
        sequence = open_sequence("00", **arguments)
        for _ in sequence:  # a bad scan is found when it is read
            pass
    assert message in str(error.value) and "\n" not in str(error.value)


def test_messages_say_what_was_found_and_what_is_needed(tmp_path: Path, cli) -> None:
    scans, poses, times = drive(n=3)
    for n, found in ((10, "a cloud of 10 points"), (0, "an empty cloud (0 points)")):
        bag = write_bag(
            tmp_path / f"{n}.bag", [Scan(s.points[:n], s.intensity[:n]) for s in scans], times, "ros1"
        )
        with pytest.raises(InputError) as error:
            open_sequence("00", bag)
        assert str(error.value) == f"{bag} topic {TOPIC} message 0: {found}; a scan needs at least 100"
    folder = write_folder(tmp_path / "three", scans, ".bin")
    one_pose = write_pose_file(tmp_path / "one.txt", poses[:1], times[:1], "kitti")
    with pytest.raises(InputError, match=f"{one_pose}: 1 pose but 3 scans in {folder}$"):
        open_sequence("00", folder, poses=one_pose)
    one = write_folder(tmp_path / "one", scans[:1], ".bin")
    code, _, err = cli("run", "--data", str(one), "--out", str(tmp_path / "runs"))
    assert code == 2 and err == f"slameval: error: {one}: holds 1 scan; a run needs at least 2\n"


def test_run_on_a_folder_without_labels_or_poses(tmp_path: Path, kitti_head: Path, cli, run_folder) -> None:
    """No labels: --seg gt fails before the work, naming the folder; no poses: written, not scored."""
    folder = tmp_path / "head"
    folder.mkdir()
    for i, scan in enumerate(KittiSequence(kitti_head, "00")):
        if i < 3:
            write_cloud(folder / f"{i}.ply", scan)
    out = tmp_path / "runs"
    code, _, err = cli("run", "--data", str(folder), "--out", str(out), "--preproc", "detect-delete")
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert f"{folder}: sequence head has no labels, which detect-delete --seg gt needs" in err
    code, _, err = cli("run", "--data", str(folder), "--out", str(out), "--no-loop-closure")
    assert code == 0 and "no score possible" in err
    metrics = json.loads((run_folder(out, "head", "pure-dynamic-odometry") / METRICS_FILE).read_text())
    assert metrics["slam"] is None and metrics["frames"] == 3


def test_a_folder_without_scan_times_is_stamped_at_the_sensor_rate(
    tmp_path: Path, kitti_head: Path, cli, run_folder
):
    """Poses of a folder without scan times are one sweep apart at --rate (not 1 s); a TUM poses file's
    times win; config.json says which."""
    kitti = KittiSequence(kitti_head, "00")
    folder = write_folder(tmp_path / "head", [kitti[i] for i in range(3)], ".bin")
    tum = write_pose_file(tmp_path / "poses.tum", kitti.poses[:3], 100.0 + 0.1 * np.arange(3), "tum")
    fast = ["run", "--data", str(folder), "--no-loop-closure", "--no-map"]
    for args, stamps, source in (
        (["--rate", "20"], [0.0, 0.05, 0.1], "rate"),
        (["--poses", str(tum), "--rate", "20"], [100.0, 100.1, 100.2], "source"),
    ):
        out = tmp_path / source
        code, _, err = cli(*fast, *args, "--out", str(out))
        assert code == 0, err
        run = run_folder(out, "head", "pure-dynamic-odometry")
        written = file_interface.read_tum_trajectory_file(
            str(trajectory_path(run, "poses", "tum"))
        ).timestamps
        np.testing.assert_allclose(written, stamps, atol=1e-9)
        recorded = json.loads((run / CONFIG_FILE).read_text())
        assert (recorded["run"]["scan_times"], recorded["run"]["rate_hz"]) == (source, 20.0)
        assert recorded["config"]["rate_hz"] == 20.0


def test_the_same_scans_as_kitti_ply_folder_and_bag_give_the_same_ate(
    tmp_path: Path, kitti_head: Path, cli, run_folder
):
    """The acceptance check: the real KITTI frames, their LiDAR poses written as a KITTI poses file beside a
    PLY folder and as a TUM file beside a ROS1 bag: the same points (float32), the same ground truth, the
    same ATE."""
    kitti = KittiSequence(kitti_head, "00")
    scans = list(kitti)
    ply = write_folder(tmp_path / "ply", scans, ".ply")
    kitti_poses = write_pose_file(tmp_path / "lidar_poses.txt", kitti.poses, kitti.times, "kitti")
    bag = write_bag(tmp_path / "drive.bag", scans, kitti.times, "ros1")
    tum_poses = write_pose_file(tmp_path / "lidar_poses.tum", kitti.poses, kitti.times, "tum")
    out = tmp_path / "runs"
    sources = {
        "00": ["--data", str(kitti_head), "--seq", "00"],
        "ply": ["--data", str(ply), "--poses", str(kitti_poses)],
        "drive": ["--data", str(bag), "--poses", str(tum_poses)],
    }
    ate = {}
    for seq, args in sources.items():
        code, _, err = cli("run", *args, "--out", str(out))
        assert code == 0, err
        metrics = json.loads((run_folder(out, seq, "pure-dynamic") / METRICS_FILE).read_text())
        ate[seq] = metrics["slam"]["ate_m"]
    print(f"ATE (m): {ate}")
    # config.json names the source (data, poses) absolutely: it repeats the run, here reusing it
    code, _, err = cli("run", "--config", str(run_folder(out, "drive", "pure-dynamic") / "config.json"))
    assert code == 0 and "reused the finished run" in err
    assert ate["ply"] == pytest.approx(ate["00"], abs=1e-6)
    assert ate["drive"] == pytest.approx(ate["00"], abs=1e-6)
