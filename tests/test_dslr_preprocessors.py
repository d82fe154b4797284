"""dslr, dslr-seg and detect-delete --seg model in the SLAM pipeline, and the compare table's extra rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from dslr.models import Autoencoder, AutoencoderConfig, UNet, UNetConfig, model_state
from scanio.kitti import KittiSequence
from scanio.scan import dynamic_mask
from slameval.cli import main
from slameval.grids.compare import compare_runs
from slameval.preprocess import PreprocessConfig, make_preprocessor, preprocess_variants
from slameval.single_run.config import RunConfig
from slameval.slam import LoopClosureConfig, SlamConfig

pytestmark = pytest.mark.torch


@pytest.fixture(scope="module")
def weights(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An untrained tiny autoencoder + U-Net in the shipped weights format (enough to test the plumbing)."""
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("weights") / "tiny.pt"
    g = Autoencoder(AutoencoderConfig(rows=40, base_channels=4))
    unet = UNet(UNetConfig(base_channels=4))
    models = {"autoencoder": model_state(g, "autoencoder"), "unet": model_state(unet, "unet")}
    torch.save({"models": models, "meta": {}}, path)
    return path


def _rows(points: np.ndarray) -> set[bytes]:
    return {row.tobytes() for row in np.ascontiguousarray(points, dtype=np.float32)}


def test_full_resolution_dslr_seg_keeps_every_static_point_and_fills_the_dynamic_cells(
    labelled_kitti_head, weights
) -> None:
    scan = KittiSequence(labelled_kitti_head, "00")[0]
    dynamic = dynamic_mask(scan.labels)
    config = PreprocessConfig(name="dslr-seg", seg="gt", weights=weights, composition="full-resolution")
    out = make_preprocessor(config)(scan)
    static_in = scan.points[~dynamic]
    assert _rows(static_in) <= _rows(out.points)
    added = len(out) - len(static_in)
    # one reconstructed point per 40 x 512 window cell that held a car point: far fewer than the car's points
    assert 0 < added < dynamic.sum()
    paper = make_preprocessor(config.model_copy(update={"composition": "range-image"}))(scan)
    # the paper's composition has one point per occupied 40 x 512 window cell (plus the rows outside the
    # window): the full-resolution one keeps the ~3 input points per cell that it averages away
    assert len(paper) < 0.7 * len(out)


def test_dslr_seg_without_dynamic_points_returns_the_scan(labelled_kitti_head, weights) -> None:
    scan = KittiSequence(labelled_kitti_head, "00")[1]
    config = PreprocessConfig(
        name="dslr-seg", seg="gt", dynamic_classes="moving", weights=weights, composition="full-resolution"
    )
    out = make_preprocessor(config)(scan)  # nothing is 'moving' in these labels
    np.testing.assert_array_equal(out.points, scan.points)


def test_dslr_reconstructs_the_window_and_keeps_the_outer_rows(labelled_kitti_head, weights) -> None:
    scan = KittiSequence(labelled_kitti_head, "00")[0]
    out = make_preprocessor(PreprocessConfig(name="dslr", weights=weights))(scan)
    assert 20_000 < len(out) < len(scan)
    assert np.isfinite(out.points).all() and out.intensity.shape == (len(out),)


def test_detect_delete_with_the_model_mask_deletes_what_the_unet_marks(labelled_kitti_head, weights) -> None:
    from dslr.infer import segment

    scan = KittiSequence(labelled_kitti_head, "00")[0]
    out = make_preprocessor(PreprocessConfig(name="detect-delete", seg="model", seg_weights=weights))(scan)
    expected = segment(scan.points, weights=weights)
    assert len(out) == len(scan) - expected.sum()


@pytest.mark.parametrize("name", ["detect-delete", "dslr-seg"])
def test_a_model_seg_run_segments_each_scan_once(
    labelled_kitti_head, weights, tmp_path, monkeypatch, name
) -> None:
    """The run cleans each scan with the U-Net's mask and scores that same mask (its IoU): one U-Net pass."""
    import dslr.infer
    from slameval.single_run.evaluate import evaluate

    calls = []
    segment_image = dslr.infer.segment_image
    monkeypatch.setattr(
        dslr.infer, "segment_image", lambda *a, **k: calls.append(1) or segment_image(*a, **k)
    )
    preprocess = PreprocessConfig(name=name, seg="model")  # the shipped networks: they leave points to track
    slam = SlamConfig(loops=LoopClosureConfig(enabled=False))
    config = RunConfig(
        seq="00", data=labelled_kitti_head, out=tmp_path, preprocess=preprocess, slam=slam, chamfer_frames=0
    )
    outcome = evaluate(config)
    assert outcome.metrics.segmentation_iou is not None
    assert len(calls) == outcome.metrics.frames == len(KittiSequence(labelled_kitti_head, "00"))


def test_variants_give_one_row_per_segmentation_source() -> None:
    variants = preprocess_variants(
        ["pure-dynamic", "detect-delete", "dslr-seg"], ["gt", "model"], PreprocessConfig()
    )
    assert [(v.name, v.seg) for v in variants] == [
        ("pure-dynamic", "gt"),
        ("detect-delete", "gt"),
        ("detect-delete", "model"),
        ("dslr-seg", "gt"),
        ("dslr-seg", "model"),
    ]


def test_compare_reports_the_chamfer_distance_to_the_static_ground_truth(
    labelled_kitti_head, tmp_path
) -> None:
    base = RunConfig(
        seq="00",
        data=labelled_kitti_head,
        out=tmp_path,
        slam=SlamConfig(loops=LoopClosureConfig(enabled=False)),
    )
    variants = preprocess_variants(["pure-dynamic", "detect-delete"], ["gt"], base.preprocess)
    rows = compare_runs(["00"], variants, base).rows
    cd = {row.run.split("-")[0]: row.chamfer_m2 for row in rows}
    # deleting the (labelled) car leaves exactly the static counterpart: CD 0; the raw scan is farther
    assert cd["detect"] == pytest.approx(0.0, abs=1e-9)
    assert cd["pure"] > 0.01


def test_another_weights_file_is_another_run(labelled_kitti_head, weights, tmp_path) -> None:
    other = tmp_path / "other.pt"
    state = torch.load(weights, weights_only=True)
    state["meta"] = {"retrained": True}
    torch.save(state, other)
    names = {
        make_preprocessor(PreprocessConfig(name="dslr", weights=w)).settings()["weights"]
        for w in (weights, other)
    }
    assert len(names) == 2 and all("/" not in n for n in names)


def test_missing_weights_is_one_line_exit_2(labelled_kitti_head, tmp_path, monkeypatch, capsys) -> None:
    missing = tmp_path / "nope.pt"
    args = ["run", "--preproc", "dslr-seg", "--seg", "model", "--seg-weights", str(missing)]
    monkeypatch.setattr("sys.argv", ["slameval", *args, "--seq", "00", "--data", str(labelled_kitti_head)])
    with pytest.raises(SystemExit) as exit_info:
        main()
    err = capsys.readouterr().err
    assert exit_info.value.code == 2
    assert str(missing) in err and "not found" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_a_run_made_by_an_earlier_network_revision_is_recomputed(labelled_kitti_head, tmp_path, cli) -> None:
    import json

    import dslr

    out = tmp_path / "runs"
    base = ["run", "--seq", "00", "--data", str(labelled_kitti_head), "--out", str(out)]
    base += ["--frames", "3", "--no-loop-closure", "--no-map", "--preproc", "detect-delete"]
    assert cli(*base, "--seg", "gt")[0] == 0
    assert cli(*base, "--seg", "model")[0] == 0
    (gt_run,) = out.glob("00/detect-delete-gt-*")
    (model_run,) = out.glob("00/detect-delete-model-*")
    # labels need no network: no revision recorded, so runs from before revisions existed stay reusable
    assert "revision" not in json.loads((gt_run / "config.json").read_text())["run"]
    config = json.loads((model_run / "config.json").read_text())
    assert config["run"]["revision"] == dslr.INFERENCE_REVISION > 1

    code, _, err = cli(*base, "--seg", "model")
    assert code == 0 and "reused the finished run" in err
    del config["run"]["revision"]  # as a run made before the fix that raised the revision records it
    (model_run / "config.json").write_text(json.dumps(config))
    code, _, err = cli(*base, "--seg", "model")
    assert code == 0 and "reused" not in err
    assert f"recomputing the finished run {model_run}: made by revision 1 of detect-delete's code" in err
    assert json.loads((model_run / "config.json").read_text())["run"]["revision"] == dslr.INFERENCE_REVISION
    code, _, err = cli(*base, "--seg", "gt")
    assert code == 0 and "reused the finished run" in err
