"""LQI: architecture, learning to rank noise levels on real scans, save/load, bad weights files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.stats import spearmanr

from dslr.lqi import (
    LQIConfig,
    LQIError,
    LQINet,
    add_noise,
    lqi_from_state,
    lqi_score,
    lqi_state,
    train_lqi,
)
from dslr.range_image import (
    RangeImageConfig,
    fill_holes,
    infer_rings,
    network_window,
    normalise,
    to_range_image,
)

pytestmark = pytest.mark.torch

TINY = LQIConfig(filters=16, hidden=64, batch_size=16, threads=1)


@pytest.fixture(scope="module")
def kitti_images(kitti_head: Path) -> np.ndarray:
    """(6, 3, 40, 512) normalised, hole-filled network windows of the six real KITTI scans."""
    config = RangeImageConfig()
    images = []
    for path in sorted((kitti_head / "sequences" / "00" / "velodyne").glob("*.bin")):
        points = np.fromfile(path, dtype=np.float32).reshape(-1, 4)[:, :3]
        grid, mask = network_window(*to_range_image(points, infer_rings(points, config), config), config)
        images.append(normalise(fill_holes(grid, mask), config))
    return np.stack(images)


def test_paper_architecture_and_shapes() -> None:
    model = LQINet(LQIConfig())
    assert model.conv.out_channels == 50 and model.conv.kernel_size == (7, 5) and model.conv.stride == (1, 1)
    linear = [m for m in model.head if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linear] == [(100, 800), (800, 800), (800, 1)]
    for rows in (40, 16):  # the HDL-64 window and a VLP-16 image
        assert lqi_score(model, torch.zeros(3, 3, rows, 512)).shape == (3,)
    with pytest.raises(ValueError, match=r"images must be \(B, 3, H, W\)"):
        lqi_score(model, torch.zeros(3, 40, 512))
    with pytest.raises(ValueError, match="smaller than the kernel"):
        lqi_score(model, torch.zeros(1, 3, 40, 16))


def test_image_score_is_the_mean_of_its_patch_scores() -> None:
    model = LQINet(TINY).eval()
    images = torch.randn(2, 3, 40, 96)
    with torch.no_grad():
        patches = [model.score_patches(images[:, :, :, k : k + 32]) for k in (0, 32, 64)]
        expected = torch.stack(patches, dim=1).mean(dim=1)
    np.testing.assert_allclose(lqi_score(model, images), expected.numpy(), rtol=1e-5)


def test_tiny_lqi_ranks_held_out_noise_levels(kitti_images: np.ndarray) -> None:
    losses: list[float] = []
    model = train_lqi(kitti_images[:4], TINY, steps=300, progress=lambda step, loss: losses.append(loss))
    assert len(losses) == 300 and np.mean(losses[-30:]) < 0.5 * np.mean(losses[:30])
    sigmas = np.array([0.0, 0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0])  # metres, not seen as such in training
    generator = torch.Generator().manual_seed(123)
    held_out = torch.as_tensor(kitti_images[4:])
    noisy = torch.cat([add_noise(held_out, torch.full((2,), s), generator, TINY) for s in sigmas])
    scores = lqi_score(model, noisy)
    assert spearmanr(scores, np.repeat(sigmas, 2)).statistic > 0.8
    per_level = scores.reshape(-1, 2).mean(axis=1)
    assert per_level[0] < 0.1 and per_level[-1] > 0.5  # variances in m^2: 0 and 1 true


def test_state_round_trip(tmp_path: Path) -> None:
    """What training writes (lqi_state, torch.save) loads back with weights_only=True as the same network."""
    model = LQINet(TINY)
    path = tmp_path / "lqi.pt"
    torch.save(lqi_state(model), path)
    loaded = lqi_from_state(torch.load(path, map_location="cpu", weights_only=True))
    assert loaded.config == TINY
    images = torch.randn(2, 3, 40, 64) * 0.1
    # stored as float16 tensors: scores agree to half precision
    np.testing.assert_allclose(lqi_score(loaded, images), lqi_score(model, images), rtol=0.02, atol=1e-3)


def test_bad_states() -> None:
    with pytest.raises(LQIError, match="not LQI weights \\(architecture 'autoencoder'\\)"):
        lqi_from_state({"architecture": "autoencoder", "config": {}, "state_dict": {}})
    state = lqi_state(LQINet(TINY))
    state["config"]["filters"] = 50
    with pytest.raises(LQIError, match="LQI weights do not fit the LQI network"):
        lqi_from_state(state)
