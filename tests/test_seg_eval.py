"""`dslr eval-seg`: the U-Net's point-wise scores against SemanticKITTI labels (dslr.seg_eval)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dslr.infer import segment
from dslr.seg_eval import frame_scores, pooled
from scanio.kitti import KittiSequence
from scanio.scan import dynamic_mask

CAR, MOVING_CAR, ROAD = 10, 252, 40  # SemanticKITTI classes


def test_frame_scores_count_what_the_formulas_say() -> None:
    labels = np.array([CAR, CAR, MOVING_CAR, MOVING_CAR, ROAD, ROAD, ROAD, ROAD], dtype=np.uint32)
    marked = np.array([1, 0, 1, 0, 1, 0, 0, 0], dtype=bool)  # TP 2, FN 2, FP 1
    scores = frame_scores(marked, labels)
    assert (scores.movable, scores.true_positive, scores.marked) == (4, 2, 3)
    assert scores.iou == pytest.approx(2 / 5)
    assert scores.precision == pytest.approx(2 / 3)
    assert scores.recall == pytest.approx(2 / 4)
    assert scores.moving_recall == pytest.approx(1 / 2)
    assert scores.marked_pct == pytest.approx(100 * 3 / 8)
    both = pooled([scores, frame_scores(np.zeros(8, bool), labels)])
    assert (both.points, both.movable, both.true_positive) == (16, 8, 2)
    assert both.iou == pytest.approx(2 / 9)
    unlabelled = frame_scores(marked, None)
    assert unlabelled.iou is None and unlabelled.marked_pct == pytest.approx(37.5)
    assert pooled([scores, unlabelled]).iou is None


@pytest.mark.torch
def test_eval_seg_on_real_frames_matches_the_segmenter(
    semantickitti_frames: Path,
    tmp_path: Path,
    dslr_cli,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("COLUMNS", "200")  # the table's rows unwrapped
    out = tmp_path / "seg.json"
    code, stdout, _ = dslr_cli(
        "eval-seg", "--data", str(semantickitti_frames), "--seq", "00", "08",
        "--json", str(out), "--no-progress",
    )  # fmt: skip
    assert code in (0, None)
    assert "08 (pooled)" in stdout and "all (pooled)" in stdout
    report = json.loads(out.read_text())
    assert list(report["sequences"]["08"]["frames"]) == ["000000", "000001"]
    scan = KittiSequence(semantickitti_frames, "08")[1]
    marked = segment(scan.points)
    movable = dynamic_mask(scan.labels)
    row = report["sequences"]["08"]["frames"]["000001"]
    assert row["marked"] == int(marked.sum()) and row["movable"] == int(movable.sum())
    assert row["iou"] == pytest.approx((marked & movable).sum() / (marked | movable).sum())
    frames = [f for seq in report["sequences"].values() for f in seq["frames"].values()]
    assert len(frames) == 5
    assert report["pooled"]["true_positive"] == sum(f["true_positive"] for f in frames)


@pytest.mark.torch
def test_eval_seg_without_labels_reports_the_marked_share(kitti_head: Path, dslr_cli, tmp_path: Path) -> None:
    out = tmp_path / "seg.json"
    code, stdout, _ = dslr_cli(
        "eval-seg", "--data", str(kitti_head), "--frames", "2", "--json", str(out),
        "--no-progress",
    )  # fmt: skip
    assert code in (0, None)
    pooled_row = json.loads(out.read_text())["pooled"]
    assert pooled_row["iou"] is None and 0 < pooled_row["marked_pct"] < 100


def test_eval_seg_missing_sequence_is_one_line(tmp_path: Path, dslr_cli) -> None:
    code, _, err = dslr_cli("eval-seg", "--data", str(tmp_path), "--seq", "03")
    assert code == 2
    assert err.strip().count("\n") == 0 and "no sequence 03" in err and "Traceback" not in err


@pytest.mark.torch
def test_eval_seg_reads_its_tree_the_flags_over_the_file(
    semantickitti_frames: Path, tmp_path: Path, dslr_cli
) -> None:
    config = tmp_path / "seg.yaml"
    config.write_text(
        f"data: {semantickitti_frames}\nseq: ['08']\nframes: 1\nthreshold: 0.9\nprogress: false\n"
    )
    out = tmp_path / "seg.json"
    code, _, err = dslr_cli("eval-seg", "--config", str(config), "--threshold", "0.3", "--json", str(out))
    assert code in (0, None), err
    report = json.loads(out.read_text())
    assert report["threshold"] == 0.3 and list(report["sequences"]["08"]["frames"]) == ["000000"]
    code, _, err = dslr_cli("eval-seg", "--config", str(config), "--set", "threshold=2")
    assert (code, err) == (
        2,
        "dslr: error: --set threshold=2: threshold: Input should be less than or equal to 1\n",
    )
