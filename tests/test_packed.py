"""dslr.packed: the inference copies of the autoencoders give the eager network's output (within float
reassociation), keep its interface, leave the original trainable, and are what load_model hands out."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from dslr.infer import (
    load_model,
    reconstruct_image,
    window_image,
)
from dslr.models import Autoencoder, AutoencoderConfig
from dslr.packed import PackedConvolution, packed_for_inference
from dslr.range_image import RangeImageConfig
from scanio.kitti import KittiSequence

pytestmark = [
    pytest.mark.torch,
    pytest.mark.skipif(not torch.backends.mkldnn.is_available(), reason="this torch has no oneDNN"),
]

# Float reassociation (folded batch norm, oneDNN's inference kernels) moves the shipped autoencoder's output
# by about 4e-7 network units; a wrongly folded norm or a dropped activation moves it by 1e-2 and more.
TOLERANCE = 1e-5


def _with_running_statistics(model: nn.Module, seed: int) -> nn.Module:
    """`model` with batch-norm statistics and affine parameters far from the identity, so that folding them
    wrongly shows."""
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for module in model.modules():
            if isinstance(module, nn.BatchNorm2d) and module.track_running_stats:
                n = module.num_features
                module.running_mean.copy_(torch.randn(n, generator=generator) * 0.3)
                module.running_var.copy_(torch.rand(n, generator=generator) * 2 + 0.2)
                module.weight.copy_(torch.randn(n, generator=generator))
                module.bias.copy_(torch.randn(n, generator=generator) * 0.3)
    return model.eval()


def _window(root: Path) -> torch.Tensor:
    """The network window of a SimTown 05 scan, its rings inferred as for a KITTI file."""
    return window_image(KittiSequence(root, "05")[7].points, None, RangeImageConfig()).image


@pytest.mark.parametrize("batch", [1, 3])
def test_the_shipped_autoencoder_packed_gives_its_output_on_a_scan(batch, simtown_root) -> None:
    image = _window(simtown_root).repeat(batch, 1, 1, 1)
    plain = load_model("dslr", packed=False)
    with torch.inference_mode():
        expected = plain(image)
        got = packed_for_inference(plain)(image)
    assert got.shape == expected.shape and got.is_contiguous()
    assert float((got - expected).abs().max()) < TOLERANCE
    assert float(expected.abs().max()) > 0.05  # the comparison is of a real output, not of zeros


def test_folding_and_fusing_match_the_eager_layers_for_any_statistics() -> None:
    """Convolutions and transposed convolutions, with and without a batch norm and LeakyReLU / ReLU after
    them, and a bias: an autoencoder of 16 rows with randomised batch norms, in a batch of two."""
    model = _with_running_statistics(Autoencoder(AutoencoderConfig(rows=16, cols=128, base_channels=4)), 1)
    image = torch.randn(2, 3, 16, 128, generator=torch.Generator().manual_seed(2)) * 0.3
    packed = packed_for_inference(model)
    with torch.inference_mode():
        expected, got = model(image), packed(image)
        latent_expected, latent_got = model.encoder(image), packed.encoder(image)
    assert float((got - expected).abs().max()) < TOLERANCE * float(expected.abs().max())
    assert float((latent_got - latent_expected).abs().max()) < TOLERANCE * float(latent_expected.abs().max())
    with torch.inference_mode():
        decoded = packed.decoder(latent_got)
    assert decoded.is_contiguous() and float((decoded - got).abs().max()) == 0.0


def test_the_packed_copy_keeps_the_interface_and_leaves_the_original_trainable() -> None:
    model = Autoencoder(AutoencoderConfig(rows=16, cols=128, base_channels=4)).eval()
    before = {k: v.clone() for k, v in model.state_dict().items()}
    packed = packed_for_inference(model)
    assert packed.config == model.config
    packed_layers = [m for m in packed.modules() if isinstance(m, PackedConvolution)]
    assert len(packed_layers) == 12  # 6 encoder + 6 decoder convolutions, no norm or activation left alone
    left = (nn.BatchNorm2d, nn.Conv2d, nn.ConvTranspose2d, nn.ReLU, nn.LeakyReLU)
    assert not any(isinstance(m, left) for m in packed.modules())
    assert any(isinstance(m, nn.Conv2d) for m in model.modules())
    for key, value in model.state_dict().items():
        assert torch.equal(value, before[key]), key
    assert all(p.requires_grad for p in model.parameters())


def test_load_model_packs_the_autoencoders_only(simtown_root) -> None:
    autoencoder, unet = load_model("dslr"), load_model("seg")
    assert any(isinstance(m, PackedConvolution) for m in autoencoder.modules())
    assert not any(isinstance(m, PackedConvolution) for m in unet.modules())
    assert load_model("seg", packed=False) is unet  # one cached U-Net, whatever `packed` says
    image = _window(simtown_root)
    output = reconstruct_image(autoencoder, image)
    with torch.inference_mode():
        expected = load_model("dslr", packed=False)(image)
    np.testing.assert_allclose(output.numpy(), expected.numpy(), rtol=0, atol=TOLERANCE)


def test_layers_it_cannot_fold_stay_eager_and_give_their_output() -> None:
    """Circular padding, groups (of a convolution, and of a transposed one followed by a batch norm) and a
    batch norm without running statistics are left to torch; the convolutions around them are still packed,
    and the whole gives the eager output."""
    model = nn.Sequential(
        nn.Conv2d(3, 8, 3, padding=1, padding_mode="circular"),
        nn.BatchNorm2d(8),
        nn.ReLU(),
        nn.Conv2d(8, 8, 3, padding=1, groups=2),
        nn.Conv2d(8, 8, 3, padding=1),
        nn.BatchNorm2d(8, track_running_stats=False),
        nn.LeakyReLU(0.1),
        nn.ConvTranspose2d(8, 8, 4, stride=2, padding=1, groups=2),
        nn.BatchNorm2d(8),
        nn.ConvTranspose2d(8, 4, 3, padding=1, bias=True),
        nn.BatchNorm2d(4),
    )
    model = _with_running_statistics(model, 3)
    packed = packed_for_inference(model)
    kinds = [type(m).__name__ for m in packed]
    assert kinds == [
        "Conv2d", "BatchNorm2d", "ReLU", "Conv2d", "PackedConvolution", "BatchNorm2d", "LeakyReLU",
        "ConvTranspose2d", "BatchNorm2d", "PackedConvolution",
    ]  # fmt: skip
    image = torch.randn(2, 3, 8, 16, generator=torch.Generator().manual_seed(4))
    with torch.inference_mode():
        expected, got = model(image), packed(image)
    assert float((got - expected).abs().max()) < TOLERANCE * float(expected.abs().max())


def test_a_packed_network_refuses_to_be_trained_through() -> None:
    packed = packed_for_inference(Autoencoder(AutoencoderConfig(rows=16, cols=128, base_channels=4)).eval())
    with pytest.raises(RuntimeError, match="for inference"):
        packed(torch.randn(1, 3, 16, 128, requires_grad=True))


def test_the_networks_give_the_same_bits_on_one_and_two_threads(simtown_root) -> None:
    """Each thread count packs its own copy (oneDNN's choices are made when a primitive is made)."""
    image = _window(simtown_root)
    unet = load_model("seg")
    padded = torch.nn.functional.pad(image, (0, 0, 0, 8), mode="replicate")  # 40 rows -> 48 for 4 levels
    threads = torch.get_num_threads()
    outputs = []
    try:
        for count in (1, 2):
            torch.set_num_threads(count)
            autoencoder = packed_for_inference(load_model("dslr", packed=False))
            with torch.inference_mode():
                outputs.append((autoencoder(image), unet(padded)))
    finally:
        torch.set_num_threads(threads)
    (one_ae, one_unet), (two_ae, two_unet) = outputs
    assert torch.equal(one_ae, two_ae) and torch.equal(one_unet, two_unet)
    assert torch.get_num_threads() == threads
