"""SimTown: the synthetic town, its LiDAR, the built-in sequences and the simulate / render commands."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from scanio.errors import InputError
from scanio.kitti import KittiSequence, path_length
from scanio.scan import MOVABLE_CLASSES, MOVING_CLASSES, instance_id, semantic_class
from simtown.catalogue import (
    BUILTIN_IDS,
    EVAL_IDS,
    GENERATOR_VERSION,
    TRAIN_IDS,
    UDA_IDS,
    builtin_config,
    is_builtin,
    static_run_id,
    variant_id,
)
from simtown.dynamism import dynamism, scan_shares, sequence_dynamism
from simtown.generator import generate_sequence
from simtown.lidar import Lidar, lidar_preset
from simtown.town import CAR_TRIANGLES, Mesh, box_vertices
from slameval.cli.app import _register_commands, app
from slameval.data.sources import open_sequence
from slameval.scoring.metrics import kitti_segment_errors
from slameval.slam.odometry import KissIcpOdometry, OdometryConfig

SHORT = 60  # frames of 05 generated once for the module (about 50 m of driving)


@pytest.fixture(scope="module")
def root05(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("simtown")
    generate_sequence(builtin_config("05", frames=SHORT), root)
    return root


def test_catalogue_roles_and_disjoint_seeds() -> None:
    assert EVAL_IDS == tuple(f"{k:02d}" for k in range(11))
    configs = [builtin_config(s) for s in BUILTIN_IDS]
    assert len({c.seed for c in configs}) == len(configs)
    assert {c.role for c in configs if c.seq in TRAIN_IDS} == {"train"}
    assert {c.role for c in configs if c.seq in UDA_IDS} == {"uda"}
    loops = {c.seq for c in configs if c.role == "eval" and c.route.kind == "loop"}
    assert loops == {"00", "02", "05", "06", "07", "09"}
    assert all(c.route.laps > 1.0 for c in configs if c.route.kind == "loop")  # every loop revisits
    uda = builtin_config("uda00")
    assert uda.sensor.range_noise_m > builtin_config("05").sensor.range_noise_m
    assert uda.style != builtin_config("05").style
    assert builtin_config("5").seq == "05"
    with pytest.raises(InputError, match="not a built-in SimTown sequence.*00, 01"):
        builtin_config("99")


def test_presets() -> None:
    hdl = lidar_preset("hdl64")
    assert len(hdl.elevations_deg) == 64 and hdl.azimuth_steps == 1024 and hdl.max_range_m == 120
    assert hdl.elevations_deg[0] == pytest.approx(2.0) and hdl.elevations_deg[-1] == pytest.approx(-24.8)
    vlp = lidar_preset("vlp16")
    assert len(vlp.elevations_deg) == 16 and max(vlp.elevations_deg) == 15 and min(vlp.elevations_deg) == -15


def test_scans_labels_and_static_counterpart(root05: Path) -> None:
    seq = KittiSequence(root05, "05")
    assert len(seq) == SHORT
    meta = seq.metadata
    assert meta["generator"] == "simtown" and meta["generator_version"] == GENERATOR_VERSION
    assert meta["role"] == "eval" and meta["seq"] == "05"
    assert meta["sensor"]["elevations_deg"] == lidar_preset("hdl64").elevations_deg
    assert meta["config"]["seed"] == builtin_config("05").seed
    np.testing.assert_allclose(seq.poses[0], np.eye(4), atol=1e-9)
    assert np.allclose(np.diff(seq.times), 0.1)
    static = seq.static()
    scan, still = seq[30], static[30]
    assert 50_000 < len(scan) <= 64 * 1024 and 50_000 < len(still) <= 64 * 1024
    r = np.linalg.norm(scan.points, axis=1)
    assert r.min() >= 0.9 and r.max() <= 120.2
    # Every point lies on one of the 64 beams (Gaussian range noise only moves it along the ray).
    elevation = np.degrees(np.arctan2(scan.points[:, 2], np.hypot(scan.points[:, 0], scan.points[:, 1])))
    beams = np.asarray(meta["sensor"]["elevations_deg"])
    assert np.abs(elevation[:, None] - beams[None, :]).min(axis=1).max() < 0.01
    cls = semantic_class(scan.labels)
    assert {40, 48, 50, 72}.issubset(set(np.unique(cls)))
    movable = np.isin(cls, list(MOVABLE_CLASSES | MOVING_CLASSES))
    assert movable.any() and np.isin(cls, list(MOVING_CLASSES)).any()
    assert (instance_id(scan.labels)[movable] > 0).all() and (instance_id(scan.labels)[~movable] == 0).all()
    assert not np.isin(semantic_class(still.labels), list(MOVABLE_CLASSES | MOVING_CLASSES)).any()
    assert 0.0 <= scan.intensity.min() and scan.intensity.max() <= 1.0 and scan.intensity.std() > 0.05
    # Rays that miss every movable object give the same point in the scan and its static counterpart.
    still_points = {p.tobytes() for p in still.points}
    same = np.mean([p.tobytes() in still_points for p in scan.points[~movable]])
    assert same > 0.97


def test_same_id_same_bytes_and_static_run(tmp_path: Path) -> None:
    """Same id, same version: the same bytes; and a --frames version is the start of the longer one."""
    generate_sequence(builtin_config("05", frames=3, static_run=True), tmp_path / "a")
    generate_sequence(builtin_config("05", frames=4, static_run=True), tmp_path / "b")
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file())
    scans = [f for f in files if f.suffix in (".bin", ".label")]
    assert len(scans) == (4 + 2) * 3  # (scan, labels, static scan and labels) + the static run's scan, labels
    for f in scans:
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
    for f in (Path("poses/05.txt"), Path("sequences/05/times.txt"), Path("poses/05_static.txt")):
        longer = (tmp_path / "b" / f).read_text().splitlines()
        assert (tmp_path / "a" / f).read_text().splitlines() == longer[:3], f
    run = KittiSequence(tmp_path / "a", static_run_id("05"))
    dyn = KittiSequence(tmp_path / "a", "05")
    assert run.metadata["static_run_of"] == "05" and dyn.metadata["static_run"] == "05_static"
    assert not np.isin(semantic_class(run[1].labels), list(MOVABLE_CLASSES | MOVING_CLASSES)).any()
    offset = np.linalg.norm(run.poses[:, :3, 3] - dyn.poses[:, :3, 3], axis=1)
    assert 0.0 < offset.max() < 1.5  # the same route, poses slightly different


def test_a_traffic_variant_is_the_same_drive_through_other_traffic(root05: Path, tmp_path: Path) -> None:
    generate_sequence(builtin_config("05-t2", frames=4), tmp_path)
    base, variant = KittiSequence(root05, "05"), KittiSequence(tmp_path, "05-t2")
    assert variant.metadata["config"]["traffic_seed"] == 2 and variant.metadata["seq"] == "05-t2"
    np.testing.assert_array_equal(variant.poses, base.poses[:4])  # the same route, frame for frame
    for k in range(4):
        # the same town, parked cars and sensor noise: identical static counterparts; other moving traffic
        assert variant.static()[k].points.tobytes() == base.static()[k].points.tobytes()
    moving_points = [
        [int(np.count_nonzero(semantic_class(q[k].labels) >= 252)) for k in range(4)] for q in (base, variant)
    ]
    assert moving_points[0] != moving_points[1]
    # S% / SD% / MD% recorded at generation: the shares the labels give
    recorded = variant.metadata["dynamism"]
    measured = sequence_dynamism(variant)
    assert recorded["moving_dynamic_pct"] == pytest.approx(measured.moving_dynamic_pct)
    assert recorded["static_pct"] == pytest.approx(measured.static_pct)
    assert builtin_config("5-t2").seq == "05-t2" and builtin_config("05").traffic_seed == 0


def test_traffic_densities_and_their_ids(root05: Path, tmp_path: Path) -> None:
    assert builtin_config("05-dense-t3").traffic_density == 7.5 and builtin_config("05-d4.2").seq == "05-d4.2"
    assert variant_id("05", "4.20", 2) == "05-d4.2-t2" and not is_builtin("05-t0")
    with pytest.raises(InputError, match="--traffic 'fast': not a density"):
        variant_id("05", "fast")
    generate_sequence(builtin_config("05-none", frames=3), tmp_path)
    quiet, base = KittiSequence(tmp_path, "05-none"), KittiSequence(root05, "05")
    classes = np.concatenate([semantic_class(scan.labels) for scan in quiet])
    assert not np.isin(classes, list(MOVING_CLASSES)).any()  # nothing moves ...
    assert quiet.metadata["dynamism"]["stationary_dynamic_pct"] > 5.0  # ... and the parked cars stay
    assert quiet.static()[2].points.tobytes() == base.static()[2].points.tobytes()


def test_the_platoon_drives_with_the_ego_car(root05: Path, tmp_path: Path) -> None:
    """Cars stay ahead of and beside the sensor, moving, in every frame; the static scene is 05's."""
    generate_sequence(builtin_config("05-platoon", frames=8), tmp_path)
    platoon, base = KittiSequence(tmp_path, "05-platoon"), KittiSequence(root05, "05")
    for k in range(8):
        scan = platoon[k]
        moving_car = semantic_class(scan.labels) == 252
        ahead = (
            moving_car & (scan.points[:, 0] > 5) & (scan.points[:, 0] < 30) & (np.abs(scan.points[:, 1]) < 2)
        )
        left = (
            moving_car & (np.abs(scan.points[:, 0]) < 15) & (scan.points[:, 1] > 2) & (scan.points[:, 1] < 6)
        )
        assert np.count_nonzero(ahead) > 200 and np.count_nonzero(left) > 200, k
        assert platoon.static()[k].points.tobytes() == base.static()[k].points.tobytes()
    assert platoon.metadata["config"]["scenario"] == "platoon"
    assert (
        platoon.metadata["dynamism"]["moving_dynamic_pct"]
        > KittiSequence(root05, "05").metadata["dynamism"]["moving_dynamic_pct"]
    )


def test_trucks_overtake_on_the_left(tmp_path: Path) -> None:
    generate_sequence(builtin_config("05-overtaking", frames=30), tmp_path)
    seq = KittiSequence(tmp_path, "05-overtaking")
    for k in (0, 29):
        scan = seq[k]
        truck = semantic_class(scan.labels) == 258
        assert np.count_nonzero(truck & (scan.points[:, 1] > 2)) > 500, k  # on the left ...
        assert not np.any(truck & (scan.points[:, 1] < -1)), k  # ... only
        assert scan.points[truck, 2].max() > 0.5  # above any car roof (the sensor is 1.73 m up)
    first = seq[0].labels[semantic_class(seq[0].labels) == 258]
    truck = np.bincount(instance_id(first)).argmax()  # the best-seen truck: it passes the ego
    ahead = [float(np.mean(seq[k].points[instance_id(seq[k].labels) == truck, 0])) for k in (0, 29)]
    assert ahead[1] - ahead[0] > 3.0  # 2.9 s at 1.5-3 m/s faster than the ego


def test_the_ego_waits_at_junctions_while_cross_traffic_passes() -> None:
    """05-junction: two stops of 15 s, each 14.5 m before a straight-through junction's centre, behind a
    queued car; cars cross in front (ahead, moving sideways) during the wait; then the ego creeps."""
    from simtown.drive import junction_waits, route_centreline, speed_profile
    from simtown.town import generate_town, lane_offset
    from simtown.traffic import junction

    cfg = builtin_config("05-junction")
    town = generate_town(cfg.style, cfg.seed)
    lane = lane_offset(route_centreline(town, cfg.route), cfg.traffic.lane_offset_m)
    waits = junction_waits(town, cfg.route, lane, cfg.junction)
    assert len(waits) == 2 and waits[0][1] < waits[1][1]
    s = speed_profile(
        lane,
        cfg.route,
        10.0,
        np.random.default_rng([cfg.seed, 2]),
        [(w, 15.0) for _, w in waits],
        (12.0, 1.5),
    )
    times = np.arange(len(s)) / 10.0
    speed = np.gradient(s, times)
    cars = junction(town, lane, s, times, waits, cfg.junction, np.random.default_rng(8), 1)
    for node, stop in waits:
        standing = np.flatnonzero((np.abs(s - stop) < 3.0) & (speed < 0.05))
        assert 14.0 < len(standing) / 10.0 < 16.0
        ego = lane[
            np.argmin(np.abs(np.r_[0, np.cumsum(np.linalg.norm(np.diff(lane, axis=0), axis=1))] - stop))
        ]
        assert 12.0 < np.linalg.norm(ego - town.nodes[node]) < 16.0
        k = standing[len(standing) // 2]
        near = np.linalg.norm(cars.positions[k, :, :2] - ego, axis=1) < 25.0
        assert np.count_nonzero(near & cars.moving[k]) >= 1  # cross traffic in front while the ego waits
        after = np.flatnonzero(s > stop + 1.0)[:40]
        assert np.all(speed[after[5:]] < 1.6)  # creeping off at 1.5 m/s
    assert len(s) > 1.3 * len(speed_profile(lane, cfg.route, 10.0, np.random.default_rng([cfg.seed, 2])))


def test_a_crowd_walks_along_the_street() -> None:
    """05-crowd: about 40 pedestrians per 100 m of the route, none within 2.5 m of the ego's path, a
    quarter standing."""
    from simtown.drive import route_centreline, speed_profile
    from simtown.town import generate_town, lane_offset
    from simtown.traffic import crowd

    cfg = builtin_config("05-crowd")
    town = generate_town(cfg.style, cfg.seed)
    lane = lane_offset(route_centreline(town, cfg.route), cfg.traffic.lane_offset_m)
    s = speed_profile(lane, cfg.route, 10.0, np.random.default_rng([cfg.seed, 2]))
    times = np.arange(len(s)) / 10.0
    people = crowd(town, lane, s, times, cfg.crowd, np.random.default_rng(8), 1)
    length = float(np.linalg.norm(np.diff(lane, axis=0), axis=1).sum())
    assert len(people.objects.instance) == pytest.approx(0.4 * length, abs=2)
    seen = people.positions[0, :, 0] < 1e6
    gap = np.array([np.linalg.norm(lane - xy, axis=1).min() for xy in people.positions[0, seen, :2]])
    assert gap.min() > 2.3 and gap.max() < 11.0
    assert 0.15 < 1.0 - people.moving[0].mean() < 0.35
    assert people.objects.moving_class == 254


def test_cli_simulate_writes_each_traffic_variant(tmp_path: Path) -> None:
    _register_commands()
    args = ["simulate", "--seq", "05", "--data", str(tmp_path), "--frames", "2"]
    result = CliRunner().invoke(app, [*args, "--traffic", "none", "jam", "--traffic-seed", "0", "1"])
    assert result.exit_code == 0, result.output
    written = sorted(p.name for p in (tmp_path / "sequences").iterdir())
    assert written == ["05-jam", "05-jam-t1", "05-none", "05-none-t1"]
    assert KittiSequence(tmp_path, "05-jam-t1").metadata["config"]["traffic_density"] == 15.0
    result = CliRunner().invoke(app, [*args, "--traffic", "fast"])
    assert isinstance(result.exception, InputError) and "not a density" in str(result.exception)
    assert KittiSequence(tmp_path, "05-jam").motion_distorted
    instant = tmp_path / "instant"
    result = CliRunner().invoke(
        app, [*args[:3], "--data", str(instant), "--frames", "2", "--no-motion-distortion"]
    )
    assert result.exit_code == 0, result.output
    assert not KittiSequence(instant, "05").motion_distorted


def test_static_scans_odometry_does_not_drift(root05: Path) -> None:
    """The world is not degenerate: KISS-ICP on the static scans follows the ground truth (the full 05
    gives well under 1 %; here about 50 m, so a looser bound)."""
    seq = KittiSequence(root05, "05")
    assert seq.motion_distorted  # the sweeping sensor: scans need deskewing
    gt = seq.poses
    length = path_length(gt)
    assert length > 30.0
    final = {}
    for deskew in (True, False):
        odometry = KissIcpOdometry(OdometryConfig(data={"max_range": 120.0, "deskew": deskew}))
        est = np.stack([odometry.register(scan)[0] for scan in seq.static()])
        final[deskew] = np.linalg.norm(est[-1, :3, 3] - gt[-1, :3, 3]) / length
    assert final[True] < 0.01
    # Deskewing the sweep lowers the error; leaving it off raises it (the full 05: ATE 0.07 vs 0.66 m).
    assert final[True] < 0.5 * final[False]
    assert kitti_segment_errors(gt, est) == (None, None)  # segments need 100 m


def test_dynamism_shares() -> None:
    labels = np.array([40] * 90 + [10] * 6 + [252 | (3 << 16)] * 3 + [254], dtype=np.uint32)
    assert scan_shares(labels) == pytest.approx((90.0, 6.0, 4.0))
    d = dynamism([labels, np.full(10, 50, np.uint32)])
    assert (d.static_pct, d.stationary_dynamic_pct, d.moving_dynamic_pct) == pytest.approx((95.0, 3.0, 2.0))


def test_open_sequence_sources(root05: Path, tmp_path: Path) -> None:
    assert len(open_sequence("05", root05)) == SHORT  # exists: opened, not regenerated
    with pytest.raises(InputError, match="not a built-in SimTown id.*train00"):
        open_sequence("42", root05)
    kitti_root = tmp_path / "kitti"
    (kitti_root / "sequences" / "00" / "velodyne").mkdir(parents=True)
    with pytest.raises(InputError, match=f"no sequence 05 under {kitti_root}"):
        open_sequence("05", kitti_root)
    assert not (kitti_root / "sequences" / "05").exists()


def test_interrupted_generation_leaves_no_sequence(tmp_path: Path) -> None:
    def interrupt(task: str, done: int, total: int | None, status: str = "") -> None:
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        generate_sequence(builtin_config("05", frames=4), tmp_path, interrupt)
    assert not (tmp_path / "sequences" / "05").exists()
    assert not (tmp_path / "poses" / "05.txt").exists()


def test_cli_simulate_stats_and_render(root05: Path, tmp_path: Path) -> None:
    _register_commands()
    runner = CliRunner()
    args = ["simulate", "--seq", "05", "--data", str(root05), "--frames", str(SHORT), "--stats"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert (
        "exists" in result.output
        and "wrote" not in result.output
        and "S%" in result.output
        and "05" in result.output
    )
    out = tmp_path / "pics"
    result = runner.invoke(
        app,
        ["render", "--seq", "05", "--data", str(root05), "--frame", "5", "--out", str(out), "--every", "20"],
    )
    assert result.exit_code == 0, result.output
    for name in ("05_scan000005.png", "05_route.png"):
        with Image.open(out / name) as img:
            assert img.format == "PNG" and img.size[0] > 500
    assert not list(out.glob(".*partial*"))


def test_cli_bad_id_exits_2(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "slameval", "simulate", "--seq", "77", "--data", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "not a built-in SimTown sequence" in proc.stderr
    assert "Traceback" not in proc.stderr


def _plane_world() -> tuple[Mesh, Mesh]:
    """A 400 m ground square (road, reflectivity 0.1), a wall at x = 20 m (building, 0.5) and, as the
    movable mesh, a 2 m box (car, instance 7, 0.8) at x = 10 m."""
    ground = Mesh(
        np.array([[-200, -200, 0], [200, -200, 0], [200, 200, 0], [-200, 200, 0]], np.float32),
        np.array([[0, 1, 2], [0, 2, 3]], np.uint32),
        np.full(2, 40, np.uint32),
        np.full(2, 0.1, np.float32),
    )
    wall = Mesh(
        np.array([[20, -50, -1], [20, 50, -1], [20, 50, 30], [20, -50, 30]], np.float32),
        np.array([[0, 1, 2], [0, 2, 3]], np.uint32),
        np.full(2, 50, np.uint32),
        np.full(2, 0.5, np.float32),
    )
    car = box_vertices(np.array([10.0, 0.0, 0.0]), (2.0, 2.0, 2.0), 0.0).astype(np.float32)
    box = Mesh(car, CAR_TRIANGLES[:12], np.full(12, 10 | (7 << 16), np.uint32), np.full(12, 0.8, np.float32))
    return Mesh.concat([ground, wall]), box


def test_lidar_noise_dropout_intensity_and_nearer_hit() -> None:
    static, movable = _plane_world()
    pose = np.eye(4)
    pose[2, 3] = 1.73
    clean = lidar_preset("hdl64").model_copy(update={"dropout": 0.0, "motion_distortion": False})
    lidar = Lidar(clean, static)
    dynamic, still = lidar.scan(pose, movable, np.random.default_rng(0))
    wall = semantic_class(still.labels) == 50
    # Range noise: N(0, 2 cm) along each ray; on the wall x = 20 m that is about 2 cm in x.
    assert np.std(still.points[wall, 0] - 20.0) == pytest.approx(0.02, rel=0.2)
    assert abs(np.mean(still.points[wall, 0] - 20.0)) < 0.003
    # Intensity: reflectivity x (0.35 + 0.65 |cos incidence|): about 0.5 on the wall seen head-on.
    head_on = wall & (np.abs(still.points[:, 1]) < 2.0) & (np.abs(still.points[:, 2]) < 1.0)
    assert np.mean(still.intensity[head_on]) == pytest.approx(0.5, abs=0.02)
    assert np.mean(still.intensity[semantic_class(still.labels) == 40]) < 0.1
    # The box hides part of the wall in the dynamic scan; the static counterpart sees the wall there.
    car = semantic_class(dynamic.labels) == 10
    assert car.sum() > 200 and (instance_id(dynamic.labels[car]) == 7).all()
    assert np.all(np.abs(dynamic.points[car, 0] - 10.0) < 1.1)
    assert wall.sum() - (semantic_class(dynamic.labels) == 50).sum() > 100
    assert len(dynamic) == len(still)  # every ray returns in both
    dropped = Lidar(clean.model_copy(update={"dropout": 0.1}), static)
    fewer, _ = dropped.scan(pose, movable, np.random.default_rng(0))
    assert len(fewer) / len(dynamic) == pytest.approx(0.9, abs=0.01)
    vlp = Lidar(lidar_preset("vlp16"), static).scan(pose, None, np.random.default_rng(0))[0]
    elevation = np.degrees(np.arctan2(vlp.points[:, 2], np.hypot(vlp.points[:, 0], vlp.points[:, 1])))
    assert (
        set(np.unique(vlp.rings)) <= set(range(16)) and elevation.max() < 15.05 and elevation.min() > -15.05
    )


def test_the_sweep_distorts_as_kiss_icp_deskews() -> None:
    """Driving at 10 m/s towards a wall 20 m ahead, each column fires from where the car is then; the scan's
    pose is the one at the end of the sweep. KISS-ICP's own deskewing (its per-point times from the azimuth,
    scanio.scan.sweep_times) with the true motion of one scan moves the wall back to where the end pose
    sees it."""
    from kiss_icp.pybind import kiss_icp_pybind

    from scanio.scan import sweep_times
    from simtown.drive import sweep_poses

    static, _ = _plane_world()
    config = lidar_preset("hdl64").model_copy(update={"dropout": 0.0, "range_noise_m": 0.0})
    lidar = Lidar(config, static)
    poses = np.tile(np.eye(4), (2, 1, 1))
    poses[:, 2, 3] = 1.73
    poses[1, 0, 3] = 1.0  # 1 m in the scan's 0.1 s
    scan, _ = lidar.scan(sweep_poses(poses, 1, lidar.column_times), None, np.random.default_rng(0))
    times = sweep_times(scan.points.astype(np.float64))
    wall = (semantic_class(scan.labels) == 50) & (np.abs(scan.points[:, 1]) < 15.0)
    # Ahead (azimuth 0) fires half-way through the sweep, 0.5 m before the end pose: the wall looks 0.5 m
    # farther than from the end pose (19 m); at 30 deg left, earlier, farther still; at 30 deg right, nearer.
    ahead = wall & (np.abs(scan.points[:, 1]) < 0.5)
    assert np.median(scan.points[ahead, 0]) == pytest.approx(19.5, abs=0.02)
    assert np.median(times[ahead]) == pytest.approx(0.5, abs=0.01)
    azimuth = np.degrees(np.arctan2(scan.points[:, 1], scan.points[:, 0]))
    left, right = wall & (np.abs(azimuth - 30) < 1), wall & (np.abs(azimuth + 30) < 1)
    assert np.median(scan.points[left, 0]) > 19.55 and np.median(scan.points[right, 0]) < 19.45
    delta = np.eye(4)
    delta[0, 3] = 1.0
    preprocessor = kiss_icp_pybind._Preprocessor(1000.0, 0.0, True, 1)  # keeps every point, in order
    points = scan.points.astype(np.float64)
    deskewed = np.asarray(preprocessor._preprocess(kiss_icp_pybind._Vector3dVector(points), times, delta))
    assert np.abs(deskewed[wall, 0] - 19.0).max() < 0.02
    still = Lidar(config.model_copy(update={"motion_distortion": False}), static)
    instant, _ = still.scan(poses[1], None, np.random.default_rng(0))
    assert np.abs(instant.points[semantic_class(instant.labels) == 50, 0] - 19.0).max() < 1e-3


def test_moving_objects_are_copied_only_into_the_slices_that_see_them() -> None:
    """swept_mesh copies each mover into the slices of the sweep whose azimuths can see it; the scan is the
    one every mover copied into every slice gives, point for point."""
    from simtown.traffic import Movers, _objects, swept_mesh

    static, _ = _plane_world()
    lidar = Lidar(lidar_preset("hdl64").model_copy(update={"dropout": 0.0}), static)
    rng = np.random.default_rng(3)
    n = 12
    start = np.c_[rng.uniform(-40, 40, (n, 2)), np.zeros(n)]
    start[np.linalg.norm(start[:, :2], axis=1) < 6.0] += 8.0
    velocity = np.c_[rng.uniform(-12, 12, (n, 2)), np.zeros(n)]
    positions = np.stack([start, start + 0.1 * velocity])
    yaws = np.tile(np.arctan2(velocity[:, 1], velocity[:, 0]), (2, 1))
    movers = Movers(_objects("car", rng, n, 1), positions, yaws, np.ones((2, n), bool))
    pose = np.eye(4)
    pose[2, 3] = 1.73
    when = lidar.slice_times
    culled = swept_mesh([movers], when, lidar.slice_offsets, pose, lidar.slice_azimuths, 130.0, 3.5)
    every = Mesh.concat(
        [
            swept_mesh(
                [movers],
                when[j : j + 1],
                lidar.slice_offsets[j : j + 1],
                pose,
                lidar.slice_azimuths[j : j + 1],
                130.0,
                3.5,
            )
            for j in range(len(when))
        ]
    )
    assert len(culled.triangles) < 0.4 * len(every.triangles)
    a, _ = lidar.scan(pose, culled, np.random.default_rng(0))
    b, _ = lidar.scan(pose, every, np.random.default_rng(0))
    moving = np.isin(semantic_class(a.labels), list(MOVING_CLASSES))
    assert moving.sum() > 1000
    assert np.array_equal(a.points, b.points) and np.array_equal(a.labels, b.labels)


def _files(seq_dir: Path, root: Path, seq: str) -> dict[str, bytes]:
    """Every file of a sequence folder (relative name -> bytes) and its poses file."""
    files = {str(p.relative_to(seq_dir)): p.read_bytes() for p in seq_dir.rglob("*") if p.is_file()}
    return {**files, "poses": (root / "poses" / f"{seq}.txt").read_bytes()}


def test_a_run_generates_only_its_frames_and_a_longer_run_extends_them_to_the_whole_bytes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A run of the first frames of a missing sequence generates only those; a run of more extends it
    (the first frames kept, not cast again) to exactly the files of the longer sequence generated at once."""
    from slameval.single_run.config import RunConfig
    from slameval.single_run.inputs import open_run_sequence

    root = tmp_path / "default"
    monkeypatch.setenv("SLAMEVAL_DATA", str(root))
    assert len(open_run_sequence(RunConfig(seq="05", frames=3))) == 3
    first = root / "sequences" / "05" / "velodyne" / "000000.bin"
    first_inode = first.stat().st_ino
    assert len(open_run_sequence(RunConfig(seq="05", frames=2))) == 3  # holds enough: read as it is
    assert first.stat().st_ino == first_inode
    assert len(open_run_sequence(RunConfig(seq="05", frames=6))) == 6
    assert first.stat().st_ino == first_inode  # carried over, not written again
    whole = tmp_path / "whole"
    generate_sequence(builtin_config("05", frames=6), whole)
    extended = _files(root / "sequences" / "05", root, "05")
    assert extended == _files(whole / "sequences" / "05", whole, "05")
    assert not list((root / "sequences").glob(".*"))  # no staged or moved-aside folder left behind
