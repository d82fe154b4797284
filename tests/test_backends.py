"""The odometry backends behind one interface: evalio's pipelines, the external program, installed ones."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from configtree import ConfigError, TreeSources, build_tree
from scanio.datasets.poses_file import read_pose_file
from simtown.catalogue import builtin_config
from simtown.generator import generate_sequence
from slameval.single_run.config import RunConfig
from slameval.single_run.evaluate import evaluate
from slameval.single_run.rundir import trajectory_path
from slameval.slam.backend import BackendFailure, SensorLayout, check_pose
from slameval.slam.evalio_pipelines import PARAMS, EvalioOdometry, organised_scan

BACKENDS = ["kiss-icp", "genz-icp", "mad-icp", "ct-icp", "loam", "form"]
FRAMES = 20
# ATE after SE(3) alignment on the first 20 instantaneous static scans of SimTown 05, measured 2026-12-22:
# kiss-icp 0.081 (its slow start), genz-icp 0.027, mad-icp 0.003, ct-icp 0.005, loam 0.013, form 0.013 m.
# The bound is well above each (the float kernels of another CPU move them) and far below what a backend
# fed a wrong grid gives (LOAM and FORM with the grid's empty cells taken for points: metres).
STATIC_ATE_BOUND_M = 0.5


@pytest.fixture(scope="module")
def static_drive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A data root with the first 20 instantaneous scans of SimTown 05 (and their static counterparts)."""
    root = tmp_path_factory.mktemp("instantaneous")
    generate_sequence(builtin_config("05", frames=FRAMES, motion_distortion=False), root)
    return root


def _run(root: Path, out: Path, backend: str, **fields: object):
    config = RunConfig.model_validate(
        {
            "seq": "05",
            "data": root,
            "out": out,
            "static_scans": True,
            "chamfer_frames": 0,
            "map": {"enabled": False},
            "slam": {"loops": {"enabled": False}, "odometry": {"backend": backend, **fields}},
        }
    )
    return evaluate(config)


@pytest.mark.parametrize("backend", BACKENDS)
def test_each_backend_gives_one_pose_per_scan_near_the_ground_truth(static_drive, tmp_path, backend):
    outcome = _run(static_drive, tmp_path, backend)
    poses = read_pose_file(trajectory_path(outcome.path, "poses", "tum")).poses
    assert len(poses) == FRAMES
    assert np.allclose(poses[0], np.eye(4), atol=1e-9)
    assert outcome.metrics.odometry.ate_m < STATIC_ATE_BOUND_M
    recorded = json.loads((outcome.path / "config.json").read_text())["run"]
    assert outcome.metrics.backend == backend
    if backend == "kiss-icp":
        assert "odometry_backend" not in recorded and "backend" not in recorded["slam"]["odometry"]
    else:
        assert re.fullmatch(rf"pure-dynamic-static-scans-{backend}-odometry-[0-9a-f]{{8}}", outcome.path.name)
        assert recorded["odometry_backend"]["name"] == backend
        assert recorded["odometry_backend"]["version"].startswith("evalio 0.6")
        # only the chosen backend's parameters are what the run depends on
        group = backend.replace("-", "_")
        odometry = recorded["slam"]["odometry"]
        assert group in odometry and ("loam" in odometry) == (backend == "loam")
        assert "registration" not in odometry  # KISS-ICP's own tree is not this run's


def test_a_parameter_the_backend_does_not_know_is_refused(cli, tmp_path):
    code, _, err = cli("run", "--set", "slam.odometry.loam.num_local_map_scan=5", "--out", str(tmp_path))
    assert code == 2
    assert "num_local_map_scan" in err and "slam.odometry.loam" in err
    code, _, err = cli("run", "--backend", "nosuch", "--out", str(tmp_path))
    assert code == 2 and "unknown odometry backend 'nosuch'" in err and "loam" in err


def test_evalio_parameters_are_evalio_s_names_with_slameval_s_thread_defaults():
    import evalio.pipelines

    loam = PARAMS["loam"]()
    assert loam.model_dump() == evalio.pipelines.LOAM.default_params()
    assert PARAMS["mad-icp"]().num_threads == 1 and PARAMS["ct-icp"]().ls_num_threads == 1
    with pytest.raises(ValueError, match="bogus"):
        PARAMS["form"](bogus=1)


def test_organised_scan_puts_each_point_in_its_beam_and_azimuth_cell():
    layout = SensorLayout("hdl64", 4, 8, 10.0, 0.0, 100.0, False)
    azimuth = np.arange(8) * 2 * np.pi / 8
    points = np.stack([10 * np.cos(azimuth), 10 * np.sin(azimuth), np.zeros(8)], axis=1)
    rows = np.array([0, 1, 2, 3, 0, 1, 2, 3])
    grid = organised_scan(points, np.ones(8, np.float32), rows, np.linspace(0, 0.1, 8), layout)
    assert grid.shape == (32, 6)
    cells = rows * 8 + np.arange(8)
    assert np.allclose(grid[cells, :3], points, atol=1e-5)
    assert np.allclose(grid[cells, 4], np.linspace(0, 0.1, 8), atol=1e-6)
    empty = np.setdiff1d(np.arange(32), cells)
    assert np.all(grid[empty, :3] == 0) and np.all(grid[:, 5] == np.repeat(np.arange(4), 8))
    # two points in one cell: the first is kept
    twice = organised_scan(
        points[[0, 0]] * [[1], [2]], np.ones(2, np.float32), np.zeros(2, int), np.zeros(2), layout
    )
    assert twice[0, 0] == pytest.approx(10.0)


def test_a_backend_that_crashes_in_native_code_ends_the_run_with_one_line(static_drive):
    from scanio.kitti import KittiSequence

    layout = SensorLayout("hdl64", 64, 1024, 10.0, 0.0, 100.0, False)
    odometry = EvalioOdometry("genz-icp", PARAMS["genz-icp"](), layout, False, 10.0, 60.0)
    scan = KittiSequence(static_drive, "05")[0]
    odometry.register(scan, 0.1)
    os.kill(odometry._process.pid, signal.SIGSEGV)
    # the pipeline works on a scan while the next one is read: the crash is frame 0's or frame 1's
    with pytest.raises(
        BackendFailure,
        match=r"genz-icp: frame [01]: the pipeline crashed in native code "
        r"\(killed by signal SIGSEGV\)",
    ):
        odometry.register(scan, 0.2)
        list(odometry.finish())
    odometry.close()


def test_a_diverged_or_non_finite_pose_names_the_backend_and_the_frame():
    far = np.eye(4)
    far[0, 3] = 50.0
    with pytest.raises(BackendFailure, match="loam: diverged at frame 7 .moved 50.0 m"):
        check_pose("loam", 7, far, np.eye(4), 10.0)
    with pytest.raises(BackendFailure, match="form: a non-finite pose at frame 3"):
        check_pose("form", 3, np.full((4, 4), np.nan), None, 10.0)


GT_WRITER = """
import sys
from pathlib import Path
scans, poses, source = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
n = len(list(scans.glob("*.bin")))
print("wrote", n, "poses", file=sys.stderr)
poses.write_text("".join(source.read_text().splitlines(keepends=True)[:n]))
"""


def test_the_external_backend_round_trips_a_known_trajectory(static_drive, tmp_path):
    gt_tum = tmp_path / "gt_tum.txt"
    reference = _run(static_drive, tmp_path / "reference", "kiss-icp")
    gt_tum.write_text(trajectory_path(reference.path, "gt", "tum").read_text())
    program = tmp_path / "my_slam.py"
    program.write_text(GT_WRITER)
    command = f"{sys.executable} {program} {{scans}} {{poses}} {gt_tum}"
    outcome = _run(static_drive, tmp_path / "runs", "external", external={"command": command})
    assert outcome.metrics.odometry.ate_m < 1e-6
    assert len(read_pose_file(trajectory_path(outcome.path, "poses", "tum")).poses) == FRAMES
    version = json.loads((outcome.path / "config.json").read_text())["run"]["odometry_backend"]["version"]
    # a changed program is another backend version: the finished run is not reused for it
    program.write_text(GT_WRITER + "\n# changed\n")
    assert _run(static_drive, tmp_path / "runs", "external", external={"command": command}).reused is False
    assert (
        json.loads((outcome.path / "config.json").read_text())["run"]["odometry_backend"]["version"]
        != version
    )


def test_an_external_program_that_fails_or_writes_too_few_poses_is_one_clear_error(static_drive, tmp_path):
    failing = tmp_path / "fail.py"
    failing.write_text("import sys\nprint('my_slam: cannot open the map', file=sys.stderr)\nsys.exit(3)\n")
    with pytest.raises(BackendFailure, match="exited with code 3; its stderr ends: my_slam: cannot open"):
        _run(
            static_drive,
            tmp_path,
            "external",
            external={"command": f"{sys.executable} {failing} {{scans}} {{poses}}"},
        )
    short = tmp_path / "short.py"
    short.write_text("import sys\nopen(sys.argv[2], 'w').write('0 0 0 0 0 0 0 1\\n1 0 0 0 0 0 0 1\\n')\n")
    with pytest.raises(BackendFailure, match=f"holds 2 poses for {FRAMES} scans"):
        _run(
            static_drive,
            tmp_path,
            "external",
            external={"command": f"{sys.executable} {short} {{scans}} {{poses}}"},
        )
    with pytest.raises(ConfigError, match="commandd"):
        build_tree(RunConfig, TreeSources(sets=["slam.odometry.external.commandd=x"]))


README = Path(__file__).resolve().parents[1] / "README.md"


def readme_backend_example() -> str:
    """The Python block of the README's "Your own class" paragraph: my_odometry.py."""
    section = README.read_text().split("**Your own class**", 1)[1]
    return section.split("```python\n", 1)[1].split("```", 1)[0]


def test_the_readme_s_backend_runs_installed_and_from_the_python_path(static_drive, tmp_path, run_folder):
    site = tmp_path / "site"
    info = site / "my_odometry-1.0.dist-info"
    info.mkdir(parents=True)
    (site / "my_odometry.py").write_text(readme_backend_example())
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: my-odometry\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(
        "[slameval.odometry_backends]\nstand-still = my_odometry:StandStill\n"
    )
    env = {**os.environ, "PYTHONPATH": f"{site}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    base = [
        sys.executable,
        "-m",
        "slameval",
        "run",
        "--data",
        str(static_drive),
        "--seq",
        "05",
        "--static-scans",
    ]
    base += ["--no-loop-closure", "--no-map", "--out", str(tmp_path / "runs"), "--backend", "stand-still"]
    done = subprocess.run(base, capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    run = run_folder(tmp_path / "runs", "05", "pure-dynamic-static-scans-stand-still-odometry")
    poses = read_pose_file(trajectory_path(run, "poses", "tum"))
    assert np.allclose(poses.poses, np.eye(4))
    refused = subprocess.run(
        [*base, "--set", "slam.odometry.options={offset: 1}"], capture_output=True, text=True, env=env
    )
    assert refused.returncode == 2
    assert "slam.odometry.options for backend 'stand-still': offset" in refused.stderr
    # the same class from the Python path, without installing it
    by_path = [*base[:-1], "my_odometry:StandStill", "--set", "slam.odometry.options={offset_m: 2.5}"]
    done = subprocess.run(by_path, capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    run = run_folder(tmp_path / "runs", "05", "pure-dynamic-static-scans-my_odometry.StandStill-odometry")
    # relative to the first
    assert np.allclose(read_pose_file(trajectory_path(run, "poses", "tum")).poses[:, 2, 3], 0.0)
    version = json.loads((run / "config.json").read_text())["run"]["odometry_backend"]["version"]
    assert version.startswith("my_odometry:StandStill ") and len(version.split()[1]) == 12


def test_static_scans_needs_static_counterparts(cli, kitti_head, tmp_path):
    code, _, err = cli(
        "run", "--data", str(kitti_head), "--seq", "00", "--static-scans", "--out", str(tmp_path)
    )
    assert code == 2 and "has no static counterparts" in err


KITTI_00_16 = Path(__file__).resolve().parents[2] / "shared/data/kitti-00-16"


@pytest.mark.parametrize("backend", BACKENDS)
def test_each_backend_on_real_kitti_scans_with_poses(tmp_path, backend):
    """KITTI 00 frames 0-15 (real HDL-64E scans, rings inferred, ground truth). ATE measured 2026-12-22:
    kiss-icp 0.363, genz-icp 0.368, mad-icp 0.371, ct-icp 0.376, loam 0.398, form 0.386 m (a slow start over
    16 frames); LOAM's and FORM's were near 4 m while the organised grid's empty cells (at the origin) passed
    for points."""
    if not (KITTI_00_16 / "sequences/00/velodyne").is_dir():
        pytest.skip(f"real KITTI scans not found at {KITTI_00_16}")
    config = RunConfig.model_validate(
        {
            "seq": "00",
            "data": KITTI_00_16,
            "out": tmp_path,
            "map": {"enabled": False},
            "slam": {"loops": {"enabled": False}, "odometry": {"backend": backend}},
        }
    )
    outcome = evaluate(config)
    assert outcome.metrics.frames == 16 and outcome.metrics.odometry.ate_m < 1.0


@pytest.mark.parametrize("backend", BACKENDS)
def test_each_backend_runs_on_a_folder_of_real_scans_without_poses(
    kitti_head, tmp_path, cli, backend, run_folder
):
    folder = kitti_head.parent / "kitti-raw-pcd-22" / "pcd"
    if not folder.is_dir():
        pytest.skip(f"real KITTI raw scans not found at {folder}")
    code, out, err = cli(
        "run", "--data", str(folder), "--frames", "6", "--backend", backend, "--out", str(tmp_path)
    )
    assert code == 0, err
    name = "pure-dynamic-first6" if backend == "kiss-icp" else f"pure-dynamic-{backend}-first6"
    poses = read_pose_file(trajectory_path(run_folder(tmp_path, "pcd", name), "poses", "tum")).poses
    # the car drives forward along +x, about 0.8 m per scan (KISS-ICP: 16.9 m over all 22)
    assert len(poses) == 6 and 2.0 < poses[-1][0, 3] < 8.0


@pytest.mark.parametrize("motion_distortion", [False, True])
def test_simtown_s_rings_are_recovered_exactly_from_its_scan_files(tmp_path, monkeypatch, motion_distortion):
    """The scan files (KITTI .bin) hold no ring; the backends' organised grids take each point's row from
    the point order, as on real KITTI scans: on SimTown it is each point's true beam (measured 2026-12-22:
    every point of 05-overtaking's first five scans, swept and instantaneous)."""
    from dslr.range_image import RangeImageConfig, infer_rings
    from scanio.kitti import KittiSequenceWriter

    config = RangeImageConfig.for_sensor("hdl64").all_rows()
    written = []
    add = KittiSequenceWriter.add
    monkeypatch.setattr(
        KittiSequenceWriter,
        "add",
        lambda self, scan, *a, **k: (written.append(scan), add(self, scan, *a, **k))[1],
    )
    generate_sequence(
        builtin_config("05-overtaking", frames=2, motion_distortion=motion_distortion), tmp_path
    )
    assert written and all(scan.rings is not None for scan in written)
    for scan in written:
        np.testing.assert_array_equal(infer_rings(scan.points, config), scan.rings)
