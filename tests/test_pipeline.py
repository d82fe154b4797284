"""`slameval run` / `compare` end to end on real KITTI scans; bad input: exit 2, no finished run."""

from __future__ import annotations

import json
import shutil
import sys
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
from evo.core import metrics as evo_metrics
from evo.core import sync
from evo.tools import file_interface

from configtree import spread_multi_values
from scanio.errors import InputError
from scanio.kitti import KittiSequence, KittiSequenceWriter, poses_file
from scanio.scan import Scan
from slameval.cli import main
from slameval.preprocess import PreprocessConfig, make_preprocessor, preprocessor_names
from slameval.single_run.config import RunConfig
from slameval.single_run.naming import run_identity
from slameval.single_run.rundir import (
    APE_PLOT_FILE,
    CLOSURES_FILE,
    CONFIG_FILE,
    METRICS_FILE,
    PLOT_FILE,
    SEGMENTS_PLOT_FILE,
    trajectory_files,
    trajectory_path,
)

RUN_FILES = (CONFIG_FILE, METRICS_FILE, CLOSURES_FILE, PLOT_FILE, APE_PLOT_FILE)
CAR, MOVING_CAR, ROAD = 10, 252, 40


def car_labels(points: np.ndarray) -> np.ndarray:
    """Made-up labels: a parked 'car' box ahead-left, a 'moving car' box ahead-right, road elsewhere."""
    labels = np.full(len(points), ROAD, np.uint32)
    x, y = points[:, 0], points[:, 1]
    labels[(x > 4) & (x < 9) & (y > 2) & (y < 5)] = CAR
    labels[(x > 4) & (x < 9) & (y < -2) & (y > -5)] = MOVING_CAR
    return labels


@pytest.fixture(scope="session")
def labelled_root(kitti_head: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The 6 real KITTI scans of sequence 00 rewritten with made-up labels (a labelled sequence 00)."""
    root = tmp_path_factory.mktemp("labelled")
    source = KittiSequence(kitti_head, "00")
    with KittiSequenceWriter(root, "00", source.Tr, metadata={"generator": "test", "version": "1"}) as writer:
        for i, scan in enumerate(source):
            labelled = Scan(scan.points, scan.intensity, car_labels(scan.points))
            writer.add(labelled, source.poses[i], float(source.times[i]))
    return root


def copy_root(root: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "data"
    shutil.copytree(root, copy)
    return copy


def slameval(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], *args: str):
    """Run `slameval ARGS` in-process: (exit code, stdout, stderr)."""
    monkeypatch.setattr(sys, "argv", ["slameval", *args])
    with pytest.raises(SystemExit) as exit_info:
        main()
    out, err = capsys.readouterr()
    return exit_info.value.code, out, err


def finished_runs(out: Path) -> list[Path]:
    return [p.parent for p in out.rglob(METRICS_FILE)]


def test_run_on_real_kitti_writes_a_complete_scored_run(
    kitti_head, tmp_path, monkeypatch, capsys, run_folder
) -> None:
    out = tmp_path / "runs"
    base = ["run", "--seq", "00", "--data", str(kitti_head), "--out", str(out)]
    code, stdout, _ = slameval(monkeypatch, capsys, *base)
    assert code == 0
    run = run_folder(out, "00", "pure-dynamic")
    trajectories = [file for name in ("poses", "odometry", "gt") for file in trajectory_files(run.name, name)]
    assert all((run / name).is_file() for name in (*RUN_FILES, *trajectories))
    # evo names a trajectory after its file: the run's
    assert f"{run.name}_poses_kitti.txt" in trajectories
    assert "ATE (m)" in stdout
    scores = json.loads((run / METRICS_FILE).read_text())
    # 4.3 m of real driving: KISS-ICP from a cold start is off by decimetres, not metres.
    assert 0.0 < scores["slam"]["ate_m"] < 1.0
    assert scores["frames"] == 6 and scores["slam"]["kitti_t_err_pct"] is None  # too short for segments
    # ... so no segments figure with empty axes, and metrics.json says why.
    assert not (run / SEGMENTS_PLOT_FILE).exists()
    assert scores["figures_left_out"] == {
        SEGMENTS_PLOT_FILE: "the 4.3 m drive is shorter than KITTI's shortest segment (100 m)"
    }
    # 4.3 m of driving straight on: no return to close, none closed, no closure wrong.
    assert (scores["gt_returns"], scores["returns_closed"], scores["closures_wrong"]) == (0, 0, 0)
    assert scores["ransac_seeded"] is True  # the seed hook works on Linux x86-64 glibc
    assert "ground-truth returns closed / all" in stdout
    config = json.loads((run / CONFIG_FILE).read_text())
    assert config["run"]["sequence"] == "00" and config["run"]["preprocessor"] == {"name": "pure-dynamic"}
    assert {"kiss-icp", "map-closures", "gtsam", "evo", "open3d", "numpy"} <= config["versions"].keys()
    assert config["versions"]["kiss-icp"] == "1.3.0"

    # evo reads the written files and gets the same ATE; the KITTI file is in the benchmark's camera frame.
    gt, est = sync.associate_trajectories(
        file_interface.read_tum_trajectory_file(str(trajectory_path(run, "gt", "tum"))),
        file_interface.read_tum_trajectory_file(str(trajectory_path(run, "poses", "tum"))),
    )
    est.align(gt)
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((gt, est))
    evo_ate = ape.get_statistic(evo_metrics.StatisticsType.rmse)
    assert evo_ate == pytest.approx(scores["slam"]["ate_m"], rel=1e-9)
    benchmark_gt = file_interface.read_kitti_poses_file(str(poses_file(kitti_head, "00")))
    ours_gt = file_interface.read_kitti_poses_file(str(trajectory_path(run, "gt", "kitti")))
    np.testing.assert_allclose(np.array(ours_gt.poses_se3), np.array(benchmark_gt.poses_se3), atol=1e-9)
    # The *_kitti_lidar.txt files are the TUM files' LiDAR poses in KITTI format (what kiss-icp writes for
    # a folder of scans); the camera-frame *_kitti.txt files differ from them by KITTI's Tr.
    for name in ("poses", "odometry", "gt"):
        lidar = file_interface.read_kitti_poses_file(str(trajectory_path(run, name, "kitti_lidar")))
        tum = file_interface.read_tum_trajectory_file(str(trajectory_path(run, name, "tum")))
        np.testing.assert_allclose(np.array(lidar.poses_se3), np.array(tum.poses_se3), atol=1e-6)
        camera = file_interface.read_kitti_poses_file(str(trajectory_path(run, name, "kitti")))
        assert not np.allclose(np.array(camera.poses_se3), np.array(lidar.poses_se3), atol=1e-3)

    # A second run with the same config reuses the finished one; --force recomputes it.
    stamp = (run / METRICS_FILE).stat().st_mtime_ns
    code, _, err = slameval(monkeypatch, capsys, *base)
    assert code == 0 and "reused" in err and (run / METRICS_FILE).stat().st_mtime_ns == stamp
    code, _, _ = slameval(monkeypatch, capsys, *base, "--frames", "3", "--no-loop-closure")
    assert code == 0
    short = json.loads((run_folder(out, "00", "pure-dynamic-odometry-first3") / METRICS_FILE).read_text())
    assert short["frames"] == 3 and short["closures_accepted"] == 0


def test_reuse_needs_every_file_and_the_installed_package_versions(
    kitti_head, tmp_path, monkeypatch, capsys, run_folder
) -> None:
    out = tmp_path / "runs"
    args = ["run", "--seq", "00", "--data", str(kitti_head), "--out", str(out), "--frames", "3"]
    args.append("--no-loop-closure")
    assert slameval(monkeypatch, capsys, *args)[0] == 0
    run = run_folder(out, "00", "pure-dynamic-odometry-first3")
    config = json.loads((run / CONFIG_FILE).read_text())
    installed = metadata.version("torch")
    assert config["versions"]["torch"] == installed

    # Recorded with another torch: recomputed, and the warning names the package and both versions.
    config["versions"]["torch"] = "0.0.1"
    (run / CONFIG_FILE).write_text(json.dumps(config))
    code, _, err = slameval(monkeypatch, capsys, *args)
    assert code == 0 and "reused" not in err
    assert f"slameval: warning: recomputing the finished run {run}" in err
    assert f"torch 0.0.1 -> {installed}" in err
    assert json.loads((run / CONFIG_FILE).read_text())["versions"]["torch"] == installed

    # A run that lacks one of its files is not finished: recomputed.
    trajectory_path(run, "odometry", "tum").unlink()
    code, _, err = slameval(monkeypatch, capsys, *args)
    assert code == 0 and "reused" not in err and trajectory_path(run, "odometry", "tum").is_file()
    code, _, err = slameval(monkeypatch, capsys, *args)
    assert code == 0 and "reused" in err and "warning" not in err

    # A finished run without one of the figures (written before they existed) is reused and gets it.
    (run / APE_PLOT_FILE).unlink()
    stamp = (run / METRICS_FILE).stat().st_mtime_ns
    code, _, err = slameval(monkeypatch, capsys, *args)
    assert code == 0 and "reused" in err and (run / APE_PLOT_FILE).is_file()
    assert (run / METRICS_FILE).stat().st_mtime_ns == stamp


def test_runs_of_different_settings_never_share_a_folder(kitti_head, tmp_path, monkeypatch, capsys) -> None:
    out = tmp_path / "runs"
    args = ["run", "--seq", "00", "--data", str(kitti_head), "--out", str(out), "--frames", "3"]
    args.append("--no-loop-closure")
    for max_range in (80, 100, 80):
        code, _, err = slameval(
            monkeypatch, capsys, *args, "--set", f"slam.odometry.data.max_range={max_range}"
        )
        assert code == 0, err
    assert "reused the finished run" in err  # 80 m again
    runs = sorted(finished_runs(out))
    assert len(runs) == 2 and all(r.name.startswith("pure-dynamic-odometry-first3-") for r in runs)
    recorded = [json.loads((r / CONFIG_FILE).read_text())["config"]["slam"]["odometry"] for r in runs]
    assert {c["data"]["max_range"] for c in recorded} == {80.0, 100.0}
    # A config file's field counts as --set's does; one the run does not depend on (loop closure is off)
    # finds the finished run; the Chamfer sample, which config.json's "run" did not record, is another run.
    file = tmp_path / "run.yaml"
    file.write_text("slam:\n  odometry:\n    data:\n      max_range: 80\n  loops:\n    map_distance: 30\n")
    code, _, err = slameval(monkeypatch, capsys, *args, "--config", str(file))
    assert code == 0 and "reused the finished run" in err
    code, _, err = slameval(monkeypatch, capsys, *args, "--config", str(file), "--set", "chamfer_frames=3")
    assert code == 0 and "reused" not in err and len(finished_runs(out)) == 3


def test_a_field_added_to_the_run_config_is_in_the_run_identity() -> None:
    class WithRate(RunConfig):
        rate_hz: float = 10.0

    assert run_identity(WithRate(rate_hz=5.0), {}) != run_identity(WithRate(), {})
    # where the run goes and whether it is recomputed are not
    assert run_identity(RunConfig(out=Path("elsewhere"), force=True), {}) == run_identity(RunConfig(), {})


def test_detect_delete_removes_the_chosen_dynamic_classes() -> None:
    points = np.array([[6, 3, 0], [6, -3, 0], [20, 0, 0]], np.float32)
    scan = Scan(points, np.zeros(3, np.float32), car_labels(points))
    movable = make_preprocessor(PreprocessConfig(name="detect-delete"))(scan)
    moving = make_preprocessor(PreprocessConfig(name="detect-delete", dynamic_classes="moving"))(scan)
    assert movable.points.tolist() == [[20, 0, 0]]
    assert moving.points.tolist() == [[6, 3, 0], [20, 0, 0]]
    assert make_preprocessor(PreprocessConfig())(scan) is scan
    assert preprocessor_names()[:2] == ["pure-dynamic", "detect-delete"]


def test_compare_table_and_figures(labelled_root, tmp_path, monkeypatch, capsys) -> None:
    out = tmp_path / "runs"
    args = ["compare", "--seq", "00", "--preproc", "pure-dynamic", "detect-delete"]
    args += ["--data", str(labelled_root), "--out", str(out), "--no-loop-closure", "--frames", "4"]
    code, stdout, _ = slameval(monkeypatch, capsys, *args)
    assert code == 0
    table = (out / "compare.md").read_text()
    lines = table.splitlines()
    # the terminal's table is the essentials, the file's every column
    assert "RPE" in lines[0] and "RPE" not in stdout and "ratio [95% CI]" in stdout
    printed = [line for line in stdout.splitlines() if "Pure-Dynamic" in line or "Detect" in line]
    assert "reference" in printed[0] and "no decision (1 trial)" in printed[1]
    assert len(lines) == 6 and "| Pure-Dynamic | 1 |" in lines[2] and lines[2].endswith("| reference |")
    assert "| Detect & Delete (GT-Seg) | 1 |" in lines[3] and lines[3].endswith("| no decision (1 trial) |")
    assert lines[5].startswith("N = 1: one run per cell")
    assert (out / "compare.csv").read_text().count("\n") == 3
    csv_lines = (out / "compare-runs.csv").read_text().splitlines()
    assert csv_lines[0].startswith("sequence,traffic_seed,backend,run,label,frames,ate_m")
    assert len(csv_lines) == 3 and "pure-dynamic-odometry-first4" in csv_lines[1]
    assert "detect-delete-gt-movable-odometry-first4" in csv_lines[2]
    # The made-up labels put a few percent of the points on a parked and a moving "car".
    row = dict(zip(csv_lines[0].split(","), csv_lines[1].split(","), strict=True))
    s, sd, md = (float(row[k]) for k in ("static_pct", "stationary_dynamic_pct", "moving_dynamic_pct"))
    assert 0 < sd < 20 and 0 < md < 20 and s + sd + md == pytest.approx(100.0)
    assert (out / "00" / "compare.png").stat().st_size > 10_000
    assert (out / "00" / "compare-ape.png").stat().st_size > 10_000
    assert len(finished_runs(out)) == 2
    # The runs exist now: a rerun (as after an interruption) reuses them.
    stamps = {p: (p / METRICS_FILE).stat().st_mtime_ns for p in finished_runs(out)}
    code, _, _ = slameval(monkeypatch, capsys, *args)
    assert code == 0 and {p: (p / METRICS_FILE).stat().st_mtime_ns for p in stamps} == stamps


def test_a_sequence_without_poses_runs_but_is_not_scored(
    kitti_head, tmp_path, monkeypatch, capsys, run_folder
) -> None:
    data = copy_root(kitti_head, tmp_path)
    poses_file(data, "00").unlink()
    out = tmp_path / "runs"
    code, _, err = slameval(
        monkeypatch, capsys, "run", "--seq", "00", "--data", str(data), "--out", str(out), "--frames", "3"
    )
    assert code == 0
    assert "no score possible" in err
    run = run_folder(out, "00", "pure-dynamic-first3")
    scores = json.loads((run / METRICS_FILE).read_text())
    assert scores["slam"] is None and "no ground-truth poses" in scores["no_score_reason"]
    assert scores["gt_returns"] is None and scores["returns_closed"] is None
    assert trajectory_path(run, "poses", "tum").is_file()


def drop_last_pose(root: Path) -> None:
    path = poses_file(root, "00")
    path.write_text("".join(path.read_text().splitlines(keepends=True)[:-1]))


def truncate_a_scan(root: Path) -> None:
    with open(root / "sequences/00/velodyne/000003.bin", "r+b") as f:
        f.truncate(1001)


@pytest.mark.parametrize(
    ("args", "damage", "message"),
    [
        (["--preproc", "dslr-magic"], None, "unknown preprocessor 'dslr-magic'; available: pure-dynamic"),
        (["--seq", "42"], None, "no sequence 42 under"),
        (["--preproc", "detect-delete"], None, "has no labels, which detect-delete --seg gt needs"),
        ([], drop_last_pose, "5 poses but 6 scans"),
        ([], truncate_a_scan, "000003.bin: size 1001 bytes is not a multiple of 16"),
    ],
    ids=["unknown-preproc", "unknown-seq", "no-labels", "pose-count", "bad-scan-mid-run"],
)
def test_bad_input_exits_2_with_one_line_and_no_finished_run(
    kitti_head, tmp_path, monkeypatch, capsys, args, damage, message
) -> None:
    data = copy_root(kitti_head, tmp_path) if damage else kitti_head
    if damage:
        damage(data)
    out = tmp_path / "runs"
    cli_args = ["run", "--seq", "00", "--data", str(data), "--out", str(out), *args]
    code, _, err = slameval(monkeypatch, capsys, *cli_args)
    assert code == 2
    # One error line (after the progress bar, when the run had started) naming the problem.
    errors = [line for line in err.splitlines() if line.startswith("slameval: error: ")]
    assert len(errors) == 1 and err.endswith(errors[0] + "\n") and message in errors[0]
    assert finished_runs(out) == [] if out.exists() else True


def test_compare_rejects_all_with_other_names(kitti_head, tmp_path, monkeypatch, capsys) -> None:
    code, _, err = slameval(
        monkeypatch, capsys, "compare", "--preproc", "all", "pure-dynamic", "--data", str(kitti_head)
    )
    assert code == 2 and "cannot be combined" in err


def test_multi_value_options_are_spread() -> None:
    args = ["--seq", "00", "05", "--frames", "3", "--preproc=a", "b", "--force"]
    spread = ["--seq", "00", "--seq", "05", "--frames", "3", "--preproc=a", "--preproc", "b", "--force"]
    assert spread_multi_values(args, ("--seq", "--preproc")) == spread


def test_preprocessor_without_labels_in_a_scan_is_an_input_error() -> None:
    scan = Scan(np.zeros((2, 3), np.float32), np.zeros(2, np.float32))
    with pytest.raises(InputError, match="needs per-point labels"):
        make_preprocessor(PreprocessConfig(name="detect-delete"))(scan)


def test_both_commands_print_their_version(cli, dslr_cli) -> None:
    assert cli("--version") == (0, f"slameval {metadata.version('slameval')}\n", "")
    assert dslr_cli("--version") == (0, f"dslr {metadata.version('slameval')}\n", "")


def test_a_run_is_planned_before_a_scan_is_read_then_reused(kitti_head: Path, tmp_path: Path) -> None:
    """evaluate()'s steps one by one: the plan names the folder the run then writes; a finished run of the
    plan is reused, a forced one is not, and neither reason nor outcome comes without a finished run."""
    from slameval.single_run.evaluate import evaluate, plan_run, reuse_finished

    config = RunConfig(seq="00", data=kitti_head, out=tmp_path, frames=3, chamfer_frames=0)
    plan = plan_run(config)
    assert plan.frames == 3 and plan.config.data == kitti_head.resolve()
    assert plan.record["frames"] == 3 and plan.record["preprocessor"] == {"name": "pure-dynamic"}
    assert not plan.path.exists() and reuse_finished(plan) == (None, None)
    outcome = evaluate(config)
    assert (outcome.path, outcome.metrics.run, outcome.reused) == (plan.path, plan.name, False)
    reused, reason = reuse_finished(plan)
    assert reused is not None and reused.reused and reused.metrics == outcome.metrics and reason is None
    assert reuse_finished(plan_run(config.model_copy(update={"force": True}))) == (None, None)
