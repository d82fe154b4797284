"""DSLR networks: shapes for the 64- and 16-beam windows, save/load round trips, inference and its errors."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import torch

from dslr.cli import main
from dslr.infer import WeightsError, load_model, reconstruct, reconstruct_seg, segment
from dslr.models import (
    Autoencoder,
    AutoencoderConfig,
    DiscriminatorConfig,
    PairDiscriminator,
    UNet,
    UNetConfig,
    model_from_state,
    model_state,
)
from dslr.range_image import RangeImageConfig, RangeImageError

pytestmark = pytest.mark.torch


@pytest.mark.parametrize("rows", [40, 16])
def test_autoencoder_shapes_for_64_and_16_beam_windows(rows: int) -> None:
    g = Autoencoder(AutoencoderConfig(rows=rows, cols=512, base_channels=4)).eval()
    x = torch.randn(2, 3, rows, 512)
    with torch.no_grad():
        z = g.encoder(x)
        y = g.decoder(z)
    assert z.shape == (2, 160)
    assert y.shape == x.shape


def test_autoencoder_rejects_a_width_the_layers_cannot_halve() -> None:
    with pytest.raises(ValueError, match="not divisible"):
        Autoencoder(AutoencoderConfig(cols=100, depth=3))


def test_discriminator_is_the_papers_mlp() -> None:
    di = PairDiscriminator(DiscriminatorConfig())
    widths = [m.in_features for m in di.net if isinstance(m, torch.nn.Linear)] + [1]
    assert widths == [320, 160, 80, 40, 20, 1]
    assert di(torch.randn(5, 160), torch.randn(5, 160)).shape == (5,)


@pytest.mark.parametrize(
    ("rows", "levels"), [(64, 4), (16, 4), (40, 3)]
)  # every beam: hdl64, vlp16; a window
def test_unet_gives_one_logit_per_cell(rows: int, levels: int) -> None:
    unet = UNet(UNetConfig(base_channels=4, levels=levels)).eval()
    with torch.no_grad():
        assert unet(torch.randn(1, 3, rows, 512)).shape == (1, rows, 512)


def test_unet_names_the_divisibility_it_needs() -> None:
    with pytest.raises(ValueError, match="divisible by 8"):
        UNet(UNetConfig(levels=3))(torch.randn(1, 3, 12, 64))


def test_saved_networks_load_with_weights_only_and_give_the_same_output(tmp_path) -> None:
    torch.manual_seed(0)
    nets = {
        "autoencoder": Autoencoder(AutoencoderConfig(rows=16, cols=64, base_channels=4, depth=3)),
        "discriminator": PairDiscriminator(),
        "unet": UNet(UNetConfig(base_channels=4, levels=2)),
    }
    inputs = {
        "autoencoder": (torch.randn(2, 3, 16, 64),),
        "discriminator": (torch.randn(2, 160), torch.randn(2, 160)),
        "unet": (torch.randn(2, 3, 16, 64),),
    }
    path = tmp_path / "nets.pt"
    torch.save({k: model_state(m, k) for k, m in nets.items()}, path)
    loaded = torch.load(path, weights_only=True)
    for kind, net in nets.items():
        net.eval()
        again = model_from_state(loaded[kind])
        assert type(again) is type(net)
        with torch.no_grad():
            # weights are stored as float16: outputs agree to about 1e-3 relative
            torch.testing.assert_close(again(*inputs[kind]), net(*inputs[kind]), rtol=2e-2, atol=2e-3)


def test_weights_of_another_architecture_do_not_load() -> None:
    g = Autoencoder(AutoencoderConfig(rows=16, cols=64, base_channels=4, depth=3))
    state = model_state(g, "autoencoder")
    state["config"]["base_channels"] = 8
    with pytest.raises(RuntimeError, match="size mismatch"):
        model_from_state(state)


# --- inference: weights files, scans, the DSLR-Seg composition ---------------------------------------------


def _wall_scan(sensor: str, distance: float = 20.0) -> np.ndarray:
    """A scan (N, 3) metres of a cylinder wall `distance` m around a sensor's beams, 1024 azimuth steps."""
    elevation = np.radians(RangeImageConfig.for_sensor(sensor).elevations_deg())[:, None]
    azimuth = np.linspace(-np.pi, np.pi, 1024, endpoint=False)[None, :] + 1e-3
    xyz = [
        distance * np.cos(azimuth) + 0 * elevation,
        distance * np.sin(azimuth) + 0 * elevation,
        distance * np.tan(elevation) + 0 * azimuth,
    ]
    return np.stack([c.ravel() for c in xyz], axis=1).astype(np.float32)


def _weights_file(path, rows: int) -> None:
    g = Autoencoder(AutoencoderConfig(rows=rows, base_channels=4))
    unet = UNet(UNetConfig(base_channels=4))
    torch.save(
        {
            "models": {"autoencoder": model_state(g, "autoencoder"), "unet": model_state(unet, "unet")},
            "meta": {},
        },
        path,
    )


@pytest.mark.parametrize(("sensor", "rows"), [("hdl64", 40), ("vlp16", 8)])
def test_reconstruct_gives_a_point_per_occupied_window_cell(tmp_path, sensor: str, rows: int) -> None:
    path = tmp_path / "w.pt"
    _weights_file(path, rows)
    points = _wall_scan(sensor)
    recon = reconstruct(points, sensor=sensor, weights=path)
    assert recon.shape == (rows * 512, 3)  # the wall fills every window cell
    with_outer = reconstruct(points, sensor=sensor, weights=path, outer_rows=True)
    assert len(with_outer) == rows * 512 + {"hdl64": 24 * 1024, "vlp16": 8 * 1024}[sensor]
    assert segment(points, sensor=sensor, weights=path).shape == (len(points),)


def test_on_rays_keeps_the_network_range_on_the_rays_of_each_cell(tmp_path) -> None:
    path = tmp_path / "w.pt"
    _weights_file(path, 40)
    points = _wall_scan("hdl64")
    network = reconstruct(points, weights=path, on_rays=False)
    on_rays = reconstruct(points, weights=path)
    np.testing.assert_allclose(np.linalg.norm(on_rays, axis=1), np.linalg.norm(network, axis=1), rtol=1e-5)
    # the wall's cells each hold two points of one beam, 0.35 deg apart in azimuth: an on-ray point has
    # the beam's elevation and lies between the two; the untrained decoder's x, y, z has neither
    cfg = RangeImageConfig.for_sensor("hdl64")
    beams = cfg.elevations_deg()[cfg.window_start : cfg.window_start + cfg.window_rows]
    elevation = np.degrees(np.arcsin(on_rays[:, 2] / np.linalg.norm(on_rays, axis=1)))
    np.testing.assert_allclose(elevation, np.repeat(beams, 512), atol=1e-3)
    azimuth = np.degrees(np.arctan2(on_rays[:, 1], on_rays[:, 0]) + np.pi)
    wall = np.degrees(np.linspace(0, 2 * np.pi, 1024, endpoint=False) + 1e-3)  # from -pi, like `azimuth`
    np.testing.assert_allclose(azimuth, np.tile(wall.reshape(512, 2).mean(axis=1), 40), atol=0.01)
    network_elevation = np.degrees(np.arcsin(network[:, 2] / np.linalg.norm(network, axis=1)))
    assert np.abs(network_elevation - np.repeat(beams, 512)).max() > 1.0


def test_dslr_seg_with_an_empty_mask_returns_the_input_cells(tmp_path) -> None:
    path = tmp_path / "w.pt"
    _weights_file(path, 40)
    points = _wall_scan("hdl64")
    _, out = reconstruct_seg(points, dynamic=np.zeros(len(points), bool), weights=path)
    assert np.allclose(np.linalg.norm(out[:, :2], axis=1), 20.0, atol=1e-3)  # the wall itself, untouched
    _, everything = reconstruct_seg(points, dynamic=np.ones(len(points), bool), weights=path)
    np.testing.assert_allclose(everything, reconstruct(points, weights=path), atol=1e-6)


def test_weights_for_another_sensor_are_refused(tmp_path) -> None:
    path = tmp_path / "w.pt"
    _weights_file(path, 40)
    with pytest.raises(WeightsError, match="expect 40 x 512 range images; this sensor's window is 8 x 512"):
        reconstruct(_wall_scan("vlp16"), sensor="vlp16", weights=path)


def test_bad_weights_files_give_one_line_naming_the_file(tmp_path) -> None:
    with pytest.raises(WeightsError, match=r"missing\.pt: weights file not found"):
        load_model("dslr", tmp_path / "missing.pt")
    good = tmp_path / "good.pt"
    _weights_file(good, 40)
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good.read_bytes()[:5000])
    with pytest.raises(WeightsError, match=r"truncated\.pt: not a readable weights file"):
        load_model("dslr", truncated)
    other = tmp_path / "other.pt"
    torch.save({"models": {"discriminator": model_state(PairDiscriminator(), "discriminator")}}, other)
    with pytest.raises(
        WeightsError, match=r"other\.pt: holds no autoencoder network \(found: discriminator\)"
    ):
        load_model("dslr", other)
    resized = tmp_path / "resized.pt"
    state = torch.load(good, weights_only=True)
    state["models"]["autoencoder"]["config"]["base_channels"] = 8
    torch.save(state, resized)
    with pytest.raises(
        WeightsError, match=r"resized\.pt: the autoencoder weights do not fit the architecture"
    ):
        load_model("dslr", resized)


def test_a_scan_too_small_for_a_range_image_is_named(tmp_path) -> None:
    path = tmp_path / "w.pt"
    _weights_file(path, 40)
    with pytest.raises(RangeImageError, match="scan has 10 points"):
        reconstruct(_wall_scan("hdl64")[:10], weights=path)


def test_cli_errors_are_one_line_and_exit_2(tmp_path, monkeypatch, capsys) -> None:
    for argv, message in (
        (
            ["eval", "--weights-dir", str(tmp_path), "--data", str(tmp_path), "--seq", "05", "--uda-seq", ""],
            "no such sequence directory",
        ),
        (["train", "ae", "--data", str(tmp_path), "--seq", "train00"], "no such sequence directory"),
    ):
        monkeypatch.setattr(sys, "argv", ["dslr", *argv])
        with pytest.raises(SystemExit) as exit_info:
            main()
        assert exit_info.value.code == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("dslr: error: ") and message in err and "\n" not in err
