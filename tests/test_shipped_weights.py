"""The shipped weights (dslr/weights/ for the 64-beam sensor, dslr/weights/vlp16/ for the 16-beam one) load
for their sensor, find the dynamic points of a SimTown scan, and run through `slameval run`."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from dslr.infer import load_model, segment, shipped_weights_dir
from dslr.range_image import RangeImageConfig
from scanio.kitti import KittiSequence
from scanio.scan import dynamic_mask
from simtown.catalogue import builtin_config
from simtown.generator import generate_sequence
from slameval.cli import main

pytestmark = pytest.mark.torch

SENSORS = ["hdl64", "vlp16"]
FRAMES = 30


@pytest.fixture(scope="module", params=SENSORS)
def sensor_root(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    """(sensor, root holding the first FRAMES frames of SimTown 05 recorded with that sensor)."""
    root = tmp_path_factory.mktemp(f"simtown-{request.param}")
    generate_sequence(builtin_config("05", sensor=request.param, frames=FRAMES), root)
    return request.param, root


@pytest.mark.parametrize("sensor", SENSORS)
@pytest.mark.parametrize("model", ["dslr", "seg"])
def test_shipped_weights_fit_their_sensor_window(sensor: str, model: str) -> None:
    window = RangeImageConfig.for_sensor(sensor)  # type: ignore[arg-type]
    net = load_model(model, sensor=sensor)
    if model == "dslr":
        assert (net.config.rows, net.config.cols) == (window.window_rows, window.cols)
    assert (shipped_weights_dir(sensor) / f"{model}.pt").is_file()


def test_shipped_unet_finds_the_dynamic_points(sensor_root: tuple[str, Path]) -> None:
    """Intersection over union of the U-Net's dynamic points with the labels' movable points, on frames the
    networks never saw (05 is an evaluation sequence). A random mask of the same size scores under 0.1."""
    sensor, root = sensor_root
    sequence = KittiSequence(root, "05")
    ious = []
    for i in range(0, FRAMES, 6):
        scan = sequence[i]
        truth = dynamic_mask(scan.labels, "movable")
        found = segment(scan.points, scan.rings, sensor)
        ious.append((truth & found).sum() / (truth | found).sum())
    assert np.mean(ious) > 0.4, ious


def test_run_dslr_seg_model_on_each_sensor(sensor_root, tmp_path, monkeypatch, capsys) -> None:
    sensor, root = sensor_root
    out = tmp_path / "runs"
    args = ["run", "--preproc", "dslr-seg", "--seg", "model", "--seq", "05", "--data", str(root)]
    monkeypatch.setattr(sys, "argv", ["slameval", *args, "--out", str(out), "--no-loop-closure"])
    with pytest.raises(SystemExit) as exit_info:
        main()
    assert exit_info.value.code == 0, capsys.readouterr().err
    (metrics,) = out.rglob("metrics.json")
    scores = json.loads(metrics.read_text())
    assert scores["frames"] == FRAMES
    # about 25 m of driving: odometry on the cleaned scans stays within decimetres of the ground truth
    assert 0.0 < scores["slam"]["ate_m"] < 0.5
    config = json.loads((metrics.parent / "config.json").read_text())
    assert config["run"]["preprocessor"]["seg"] == "model"


def _pooled_scores(root: Path, seqs: tuple[str, ...]) -> tuple[float, float, float]:
    """The shipped U-Net's pooled IoU and precision of the movable points, and its marked share against the
    labels', over every scan of `seqs`."""
    tp = marked = movable = 0
    for seq in seqs:
        for scan in KittiSequence(root, seq):
            truth = dynamic_mask(scan.labels, "movable")
            found = segment(scan.points)
            tp, marked, movable = (
                tp + int((truth & found).sum()),
                marked + int(found.sum()),
                movable + int(truth.sum()),
            )
    return tp / (marked + movable - tp), tp / marked, marked / movable


def test_shipped_unet_on_real_semantickitti_frames(semantickitti_frames: Path) -> None:
    """The movable points of five real labelled KITTI scans (00 frames 0-2, 08 frames 720 and 1500), never
    trained on: measured pooled IoU 0.50 with precision 0.73 (docs/results/seg-real-kitti/); the U-Net
    trained on SimTown alone scored 0.33 with precision 0.88, marking 0.4x the labels' share."""
    iou, precision, _ = _pooled_scores(semantickitti_frames, ("00", "08"))
    assert iou > 0.4 and precision > 0.6


def test_shipped_unet_on_the_measure_sequences_of_semantickitti_mini(semantickitti_mini: Path) -> None:
    """KITTI 00 and 08, ten scans each, never trained on nor chosen on: measured pooled IoU 0.45, precision
    0.62, 1.0x the labels' share (SimTown alone: 0.34, 0.49, 1.08x)."""
    iou, precision, share = _pooled_scores(semantickitti_mini, ("00", "08"))
    assert iou > 0.38 and precision > 0.5 and 0.67 < share < 1.5
