"""DSLR networks: shapes for the 64- and 16-beam windows, and save/load round trips."""

from __future__ import annotations

import pytest
import torch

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


@pytest.mark.parametrize("rows", [40, 16])
def test_unet_gives_one_logit_per_cell(rows: int) -> None:
    unet = UNet(UNetConfig(base_channels=4)).eval()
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
