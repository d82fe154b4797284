"""The seg stage's augmentations (dslr.augment) keep the images real scans, and a U-Net that sees every beam
(UNetConfig.rows = "all") marks points outside the network window too."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from dslr.augment import SegAugmentConfig, augment
from dslr.infer import segment, segment_image, window_image
from dslr.models import UNet, UNetConfig, model_from_state, model_state
from dslr.range_image import RangeImageConfig
from scanio.kitti import KittiSequence

pytestmark = pytest.mark.torch

ROWS, COLS = 8, 64


def _scan_image(seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """(1, 3, ROWS, COLS) network units: each column at its own azimuth (the column's centre), ranges
    5-40 m; a mask of a few cells."""
    rng = np.random.default_rng(seed)
    azimuth = (np.arange(COLS) + 0.5) * 2 * np.pi / COLS - np.pi
    elevation = np.radians(np.linspace(2, -20, ROWS))[:, None]
    distance = rng.uniform(5, 40, (ROWS, COLS))
    xyz = np.stack(
        [distance * np.cos(elevation) * np.cos(azimuth), distance * np.cos(elevation) * np.sin(azimuth),
         distance * np.sin(elevation) * np.ones_like(azimuth)]
    )  # fmt: skip
    mask = np.zeros((ROWS, COLS), bool)
    mask[3:6, 10:14] = True
    return torch.tensor(xyz[None] / 120.0, dtype=torch.float32), torch.tensor(mask[None])


def _column_azimuth(image: torch.Tensor) -> np.ndarray:
    return np.arctan2(image[0, 1].numpy(), image[0, 0].numpy())


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_mirror_and_rotate_keep_every_point_in_its_column(seed: int) -> None:
    image, mask = _scan_image()
    config = SegAugmentConfig(mirror=True, rotate=True, range_noise_m=0.0, clutter_max=0)
    out, out_mask = augment(image, mask, config, torch.Generator().manual_seed(seed))
    centre = (np.arange(COLS) + 0.5) * 2 * np.pi / COLS - np.pi
    error = np.angle(np.exp(1j * (_column_azimuth(out) - centre[None, :])))
    assert np.abs(error).max() < 1e-4  # each point lies on its column's azimuth
    np.testing.assert_allclose(
        np.sort(out.norm(dim=1).ravel()), np.sort(image.norm(dim=1).ravel()), rtol=1e-5
    )
    assert int(out_mask.sum()) == int(mask.sum())
    # the masked cells moved with their points: their ranges are the masked input cells' ranges
    np.testing.assert_allclose(
        np.sort(out.norm(dim=1)[out_mask].numpy()), np.sort(image.norm(dim=1)[mask].numpy()), rtol=1e-5
    )
    assert torch.equal(image, _scan_image()[0]) and torch.equal(mask, _scan_image()[1])  # inputs untouched


def test_range_noise_moves_points_along_their_rays_by_about_its_sd() -> None:
    image, mask = _scan_image()
    batch = image.repeat(64, 1, 1, 1)
    out, _ = augment(
        batch, mask.repeat(64, 1, 1), SegAugmentConfig(range_noise_m=0.05, clutter_max=0), torch.Generator()
    )
    moved = (out.norm(dim=1) - batch.norm(dim=1)) * 120.0
    assert 0.045 < float(moved.std()) < 0.055 and abs(float(moved.mean())) < 0.005
    cosine = (out * batch).sum(dim=1) / (out.norm(dim=1) * batch.norm(dim=1))
    assert float(cosine.min()) > 1 - 1e-6


def test_clutter_only_brings_cells_nearer_and_hides_the_cars_behind_it() -> None:
    image, mask = _scan_image()
    batch, masks = image.repeat(32, 1, 1, 1), mask.repeat(32, 1, 1)
    config = SegAugmentConfig(clutter_max=4, clutter_depth_m=(3.0, 6.0), range_noise_m=0.0)
    out, out_mask = augment(batch, masks, config, torch.Generator().manual_seed(0))
    before, after = batch.norm(dim=1), out.norm(dim=1)
    assert bool((after <= before + 1e-7).all())
    nearer = after < before - 0.2 / 120
    assert 0.01 < float(nearer.float().mean()) < 0.5  # blobs cover some cells, never the whole image
    assert not bool((out_mask & ~masks).any())  # no cell becomes dynamic
    assert not bool((out_mask & nearer).any())  # a blob in front of a car hides it


def _constant_unet(rows: str, path: Path) -> Path:
    """A U-Net that marks every cell (its head's bias +50), saved as a seg weights file."""
    unet = UNet(UNetConfig(base_channels=2, levels=3, rows=rows))
    with torch.no_grad():
        for p in unet.parameters():
            p.zero_()
        unet.head.bias.fill_(50.0)
    torch.save({"models": {"unet": model_state(unet, "unet")}}, path)
    return path


def test_a_unet_of_every_row_marks_points_outside_the_window(kitti_head: Path, tmp_path: Path) -> None:
    points = KittiSequence(kitti_head, "00")[0].points
    distance = np.linalg.norm(points, axis=1)
    in_range = (distance >= 1.0) & (distance <= 120.0)
    window = segment(points, weights=_constant_unet("window", tmp_path / "window.pt"))
    every_row = segment(points, weights=_constant_unet("all", tmp_path / "all.pt"))
    config = RangeImageConfig.for_sensor("hdl64")
    share = config.window_rows / config.rows
    # the window's 40 of 64 beams hold well under all of a scan's points, the 64 beams all in range
    assert 0.3 < window.mean() < share + 0.1
    assert bool(every_row[in_range].all()) and not bool(every_row[~in_range].any())
    assert bool((window <= every_row).all())
    assert math.isclose(every_row.mean(), in_range.mean())


def test_segment_image_pads_images_its_levels_do_not_divide() -> None:
    from dslr.infer import segment_image

    unet = UNet(UNetConfig(base_channels=2, levels=4, rows="all")).eval()
    image = torch.rand(1, 3, 40, 512)  # the hdl64 window: 40 rows, not a multiple of 16
    with pytest.raises(ValueError, match="divisible by 16"):
        unet(image)
    cells = segment_image(unet, image, 0.5)
    assert cells.shape == (1, 40, 512)
    padded = torch.cat([image, image[..., -1:, :].expand(1, 3, 8, 512)], dim=-2)
    with torch.no_grad():
        assert torch.equal(cells, (torch.sigmoid(unet(padded)) > 0.5)[..., :40, :])


def test_beam_dropout_gives_a_missing_beam_the_values_and_labels_of_the_beam_above() -> None:
    gen = torch.Generator().manual_seed(0)
    images = torch.randn(4, 3, 16, 32)
    masks = torch.rand(4, 16, 32) < 0.3
    config = SegAugmentConfig(range_noise_m=0.0, clutter_max=0, beam_dropout=0.5)
    x, m = augment(images, masks, config, gen)
    kept = [(b, r) for b in range(4) for r in range(16) if torch.equal(x[b, :, r], images[b, :, r])]
    assert 10 < len(kept) < 54  # about half of the 60 droppable rows, and every top row
    for b in range(4):
        for r in range(1, 16):
            if (b, r) not in kept:  # a dropped row repeats the row above as it is after the augmentation
                assert torch.equal(x[b, :, r], x[b, :, r - 1]) and torch.equal(m[b, r], m[b, r - 1])
    assert all((b, 0) in kept for b in range(4))


def test_real_labelled_scans_become_the_images_the_unet_sees_at_inference(semantickitti_mini: Path) -> None:
    from dslr.data import DataConfig, load_labelled_sequence
    from scanio.kitti import KittiSequence
    from scanio.scan import dynamic_mask

    images = load_labelled_sequence(semantickitti_mini, "07", DataConfig())
    assert images.images.shape == (5, 3, 64, 512) and images.masks.shape == (5, 64, 512)
    # the masks, read back per point through the inference's projection, are the labels' movable points
    config = RangeImageConfig.for_sensor("hdl64").all_rows()
    hit = union = 0
    for k, frame in enumerate(images.frames):
        scan = KittiSequence(semantickitti_mini, "07")[int(frame)]
        win = window_image(scan.points, None, config)
        marked = win.point_mask(images.masks[k].ravel())
        movable = dynamic_mask(scan.labels, "movable")
        hit, union = hit + (marked & movable).sum(), union + (marked | movable).sum()
    assert hit / union > 0.8  # measured 0.90 over the training sequences (cells shared with other points)


def test_render_colours_a_real_scan_by_what_the_unet_marks(
    semantickitti_frames: Path, tmp_path: Path
) -> None:
    from PIL import Image
    from typer.testing import CliRunner

    from slameval.cli.app import _register_commands, app

    _register_commands()
    out = tmp_path / "pics"
    args = ["render", str(semantickitti_frames), "-s", "08", "--frame", "1", "--seg", "model", "-o", str(out)]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "no route map" in result.output  # the frames have no poses: the scan is drawn all the same
    with Image.open(out / "08_unet000001.png") as img:
        pixels = np.asarray(img.convert("RGB")).reshape(-1, 3).astype(int)
    # marked movable points red, movable ones it missed blue (tab10's colours)
    for colour in ((214, 39, 40), (31, 120, 180)):
        assert (np.abs(pixels - colour).sum(axis=1) < 30).sum() > 50, colour


def test_the_unet_cuts_at_its_own_threshold_unless_told_another() -> None:
    torch.manual_seed(0)
    image = torch.randn(1, 3, 16, 32)
    low, high = (
        UNet(UNetConfig(levels=2, threshold=0.2)).eval(),
        UNet(UNetConfig(levels=2, threshold=0.8)).eval(),
    )
    high.load_state_dict(low.state_dict())
    with torch.no_grad():
        probability = torch.sigmoid(low(image))
    assert torch.equal(segment_image(low, image), probability > 0.2)
    assert torch.equal(segment_image(high, image), probability > 0.8)
    assert torch.equal(segment_image(high, image, threshold=0.2), probability > 0.2)
    # the threshold travels with the weights; weights saved before it existed cut at 0.5
    state = model_state(high, "unet")
    assert model_from_state(state).config.threshold == 0.8
    del state["config"]["threshold"]
    assert model_from_state(state).config.threshold == 0.5
