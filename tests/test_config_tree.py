"""The config tree: YAML round trips, the precedence of file, flags and --set, one-line errors naming the file
and the field, and a run's config.json fed back as --config repeating the run."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
import yaml
from pydantic import BaseModel

from configtree import ConfigError, TreeSources, build_tree, dump_yaml
from configtree.flags import field_help
from dslr.train import TrainConfig
from slameval.grids.compare import CompareConfig
from slameval.grids.dynamism_sweep import DynamismSweepConfig
from slameval.grids.srt_sweep import SweepConfig
from slameval.single_run.config import RunConfig
from slameval.single_run.rundir import CONFIG_FILE, METRICS_FILE

TREES = [RunConfig, CompareConfig, SweepConfig, DynamismSweepConfig, TrainConfig]


@pytest.mark.parametrize("model", TREES, ids=lambda m: m.__name__)
def test_dump_reads_back_to_the_same_tree(model: type[BaseModel], tmp_path: Path) -> None:
    file = tmp_path / "tree.yaml"
    file.write_text(dump_yaml(model()))
    assert build_tree(model, TreeSources(file=file)) == model()


def test_a_changed_tree_survives_the_round_trip_and_its_dump_carries_the_help(tmp_path: Path) -> None:
    tree = RunConfig(seq="07", frames=12, slam={"odometry": {"data": {"deskew": True}}})
    text = dump_yaml(tree)
    assert "# Use only the first N frames" in text  # the field's description, as a comment
    file = tmp_path / "run.yaml"
    file.write_text(text)
    assert build_tree(RunConfig, TreeSources(file=file)) == tree


def test_file_then_flags_then_set(tmp_path: Path) -> None:
    file = tmp_path / "run.yaml"
    file.write_text("frames: 5\nseq: '07'\nslam:\n  loops:\n    map_distance: 30\n")
    assert build_tree(RunConfig, TreeSources(file=file)).frames == 5
    flags = [("--frames 7", "frames", 7)]
    tree = build_tree(RunConfig, TreeSources(file=file, flags=flags))
    assert (tree.frames, tree.seq, tree.slam.loops.map_distance) == (7, "07", 30.0)
    sets = ["frames=9", "slam.odometry.data.deskew=false", "slam.loops.map_closures.inliers_threshold=8"]
    tree = build_tree(RunConfig, TreeSources(file=file, flags=flags, sets=sets))
    assert tree.frames == 9 and tree.slam.odometry.data.deskew is False
    assert tree.slam.loops.map_closures.inliers_threshold == 8
    assert tree.slam.loops.map_distance == 30.0  # what no later source touches stays as the file says


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "slam:\n  odometry:\n    data:\n      deskew: maybe\n",
            "slam.odometry.data.deskew: Input should be a valid boolean",
        ),
        (
            "slam:\n  odometry:\n    mapping:\n      voxl_size: 1\n",
            "slam.odometry.mapping.voxl_size: no such field",
        ),
        ("frames: 1\n", "frames: Input should be greater than or equal to 2"),
        (
            "slam:\n  odometry:\n    data:\n      max_range: -80\n",
            "slam.odometry.data.max_range: Input should be greater than 0",
        ),
        (
            "slam:\n  odometry:\n    data:\n      min_range: 120\n",
            "slam.odometry.data: Value error, min_range (120.0 m) must be below max_range (100.0 m)",
        ),
        (
            "slam:\n  odometry:\n    mapping:\n      voxel_size: 0\n",
            "slam.odometry.mapping.voxel_size: Input should be greater than 0",
        ),
        (
            "slam:\n  odometry:\n    adaptive_threshold:\n      initial_threshold: -1\n",
            "slam.odometry.adaptive_threshold.initial_threshold: Input should be greater than 0",
        ),
        (
            "slam:\n  loops:\n    map_closures:\n      density_map_resolution: 0\n",
            "slam.loops.map_closures.density_map_resolution: Input should be greater than 0",
        ),
        (
            "slam:\n  loops:\n    map_closures:\n      density_threshold: 1.5\n",
            "slam.loops.map_closures.density_threshold: Input should be less than or equal to 1",
        ),
        (
            "slam:\n  odometry:\n    genz_icp:\n      voxel_size: -0.3\n",
            "slam.odometry.genz_icp.voxel_size: Input should be greater than or equal to 0",
        ),
        (
            "preprocess:\n  corruption_seed: -1\n",
            "preprocess.corruption_seed: Input should be greater than or equal to 0",
        ),
        ("slam: [\n", "not valid YAML (line 2"),
        ("- 1\n- 2\n", "holds a list, not a mapping"),
    ],
)
def test_a_bad_file_is_one_line_naming_the_file_and_the_field(
    tmp_path: Path, text: str, message: str
) -> None:
    file = tmp_path / "run.yaml"
    file.write_text(text)
    with pytest.raises(ConfigError) as error:
        build_tree(RunConfig, TreeSources(file=file))
    assert str(error.value).startswith(f"{file}: ") and message in str(error.value)
    assert "\n" not in str(error.value)


@pytest.mark.parametrize("model", [CompareConfig, SweepConfig, DynamismSweepConfig], ids=lambda m: m.__name__)
def test_a_negative_traffic_seed_is_refused_with_the_tree(model: type[BaseModel], tmp_path: Path) -> None:
    file = tmp_path / "grid.yaml"
    file.write_text("traffic_seeds: [0, -1]\n")
    with pytest.raises(ConfigError) as error:
        build_tree(model, TreeSources(file=file))
    assert str(error.value) == (
        f"{file}: traffic_seeds: Value error, traffic seeds are 0 (the sequence itself) or more, not -1"
    )


def test_a_bad_set_names_the_set() -> None:
    with pytest.raises(
        ConfigError, match=r"^--set slam\.loops\.enbled=1: .*no field 'enbled' at slam\.loops"
    ):
        build_tree(RunConfig, TreeSources(sets=["slam.loops.enbled=1"]))
    with pytest.raises(ConfigError, match=r"^--set frames: expected PATH=VALUE"):
        build_tree(RunConfig, TreeSources(sets=["frames"]))
    with pytest.raises(ConfigError, match=r"^--set seq\.x=1: seq is a value"):
        build_tree(RunConfig, TreeSources(sets=["seq.x=1"]))


def test_flag_help_is_the_field_description_with_its_path_and_default() -> None:
    info = RunConfig.model_fields["chamfer_frames"]
    assert field_help(info, "chamfer_frames", 10) == f"{info.description} [chamfer_frames, default 10]"


def test_cli_errors_exit_2_in_one_line(cli, tmp_path: Path) -> None:
    file = tmp_path / "run.yaml"
    file.write_text("preprocess:\n  compostion: full-resolution\n")
    for command in ("run", "compare", "srt-sweep", "dynamism-sweep"):
        code, _, err = cli(command, "--config", str(file))
        tree_path = "preprocess.compostion" if command == "run" else "preprocess"
        assert code == 2 and err.startswith(f"slameval: error: {file}: ") and tree_path in err, (command, err)
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    code, _, err = cli("run", "--set", "slam.graph.robust_kernel=tukey")
    assert code == 2 and "slam.graph.robust_kernel: Input should be" in err
    # a value out of range is refused with the tree, before any scan is read
    out = tmp_path / "runs"
    code, _, err = cli("run", "--out", str(out), "--set", "slam.odometry.data.max_range=-80")
    assert err == (
        "slameval: error: --set slam.odometry.data.max_range=-80: slam.odometry.data.max_range: Input should "
        "be greater than 0\n"
    )
    assert code == 2 and not out.exists()


def test_config_dump_writes_a_tree_run_reads(cli, tmp_path: Path) -> None:
    code, out, _ = cli("config", "dump", "--preproc", "detect-delete", "--set", "frames=3")
    assert code in (0, None)
    tree = yaml.safe_load(out)
    assert tree["preprocess"]["name"] == "detect-delete" and tree["frames"] == 3
    assert tree["slam"]["odometry"]["registration"]["max_num_threads"] == 1
    code, out, _ = cli("config", "dump", "srt-sweep")
    assert yaml.safe_load(out)["mode"] == "noise"


def test_config_json_fed_back_repeats_the_run(cli, kitti_head: Path, tmp_path: Path) -> None:
    first = tmp_path / "a"
    args = ["--data", str(kitti_head), "--seq", "00", "--frames", "4", "--no-loop-closure"]
    code, _, err = cli("run", *args, "--out", str(first), "--set", "slam.odometry.data.max_range=60")
    assert code in (0, None), err
    (run,) = (first / "00").iterdir()
    recorded = json.loads((run / CONFIG_FILE).read_text())
    assert recorded["config"]["slam"]["odometry"]["data"]["max_range"] == 60.0

    again = tmp_path / "b"
    code, _, err = cli("run", "--config", str(run / CONFIG_FILE), "--out", str(again))
    assert code in (0, None), err
    repeat = again / "00" / run.name
    assert json.loads((repeat / CONFIG_FILE).read_text())["run"] == recorded["run"]
    metrics = [json.loads((d / METRICS_FILE).read_text()) for d in (run, repeat)]
    assert metrics[0]["slam"] == metrics[1]["slam"] and metrics[0]["odometry"] == metrics[1]["odometry"]

    # The same config into the first folder reuses the finished run.
    code, _, err = cli("run", "--config", str(run / CONFIG_FILE))
    assert code in (0, None) and "reused the finished run" in err


def test_dslr_train_reads_its_tree(tmp_path: Path, monkeypatch, capsys) -> None:
    from dslr.cli import main

    file = tmp_path / "train.yaml"
    file.write_text("steps:\n  ae: -1\n")
    monkeypatch.setattr(
        sys, "argv", ["dslr", "train", "ae", "--config", str(file), "--run-dir", str(tmp_path)]
    )
    with pytest.raises(SystemExit) as exit_info:
        main()
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and err.startswith(f"dslr: error: {file}: steps.ae: Input should be")


def test_dslr_train_refuses_values_out_of_range() -> None:
    for text, message in (
        ("mmd_bandwidths=[0.5, 0]", "mmd_bandwidths.1: Input should be greater than 0"),
        ("discriminator.hidden=[16, 0]", "discriminator.hidden.1: Input should be greater than 0"),
    ):
        with pytest.raises(ConfigError) as error:
            build_tree(TrainConfig, TreeSources(sets=[text]))
        assert str(error.value) == f"--set {text}: {message}"


def test_flag_help_keeps_bracketed_defaults_that_rich_markup_would_drop() -> None:
    from typer.testing import CliRunner

    from slameval.cli import app

    result = CliRunner().invoke(app, ["dynamism-sweep", "--help"], env={"COLUMNS": "400"})
    assert result.exit_code == 0, result.output
    assert "or [all] (every registered one;" in result.output
    assert "[densities, default [none, light, normal, dense, jam]]" in result.output
