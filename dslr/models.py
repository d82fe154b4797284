"""The DSLR networks: the range-image autoencoder G, the pair discriminator DI and the U-Net segmenter.

All networks work on range-image tensors in network units (B, C, rows, cols): channel 0..2 are the
normalised x, y, z of a cell (sensor frame, metres divided by the range-image normalisation constant;
see dslr.range_image), rows are beams of the network window (40 for the 64-beam sensor), columns are
azimuth bins (512). Every network has a pydantic config with defaults that work; a saved model is the
pair (config dict, state_dict) so that it loads with ``torch.load(..., weights_only=True)``.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Literal

import torch
from pydantic import BaseModel, Field, PositiveInt
from torch import nn


class AutoencoderConfig(BaseModel):
    """DCGAN-style autoencoder G (Caccia et al. 2018, as adapted by DSLR): encoder to a latent, decoder back.

    The encoder halves the width at every layer and the height while it is even and at least
    2 * min_rows; a last convolution spanning the remaining grid gives the latent vector. The decoder
    mirrors it with transposed convolutions.
    """

    rows: int = Field(40, ge=4, description="input rows (beams of the network window)")
    cols: int = Field(512, ge=16, description="input columns (azimuth bins)")
    channels: int = Field(3, ge=1, description="input/output channels (normalised x, y, z)")
    base_channels: int = Field(
        16, ge=1, description="Channels of the autoencoder's first conv layer; doubled per layer."
    )
    max_channels_factor: int = Field(4, ge=1, description="channel growth stops at base_channels * this")
    depth: int = Field(5, ge=1, le=8, description="number of stride-2 conv layers (width / 2**depth remains)")
    min_rows: int = Field(4, ge=1, description="the height is halved only while it stays >= this")
    latent_dim: int = Field(160, ge=1, description="bottleneck size (the paper: 160)")


class DiscriminatorConfig(BaseModel):
    """Pair discriminator DI: an MLP on two concatenated latents, the paper's 320-160-80-40-20-1."""

    latent_dim: int = Field(160, ge=1, description="size of one latent vector (input is twice this)")
    hidden: tuple[PositiveInt, ...] = Field((160, 80, 40, 20), description="hidden layer widths")


class UNetConfig(BaseModel):
    """U-Net (Ronneberger et al. 2015) that labels each range-image cell dynamic (1) or static (0)."""

    channels: int = Field(3, ge=1, description="input channels (normalised x, y, z)")
    base_channels: int = Field(8, ge=1, description="channels at full resolution; doubled per level")
    levels: int = Field(
        4,
        ge=1,
        le=5,
        description="number of 2x2 down-samplings (images are padded to a multiple of 2**levels)",
    )
    rows: Literal["window", "all"] = Field(
        "all",
        description="the range-image rows it sees: window = the autoencoder's network window (40 of 64 "
        "beams for hdl64, the paper's); all = every beam, so points above and below the window are marked "
        "too (on real KITTI scans 20-70 % of the movable points lie outside the window rows)",
    )
    threshold: float = Field(
        0.5,
        gt=0,
        lt=1,
        description="probability above which a cell is dynamic, part of the trained network (chosen on "
        "held-out training sequences: scripts/select_seg.py)",
    )


@contextmanager
def one_thread() -> Iterator[None]:
    """torch on one intra-op thread within the block, then as many as before: for the layers whose kernels
    sum in an order that depends on the thread count, so that a network's output does not. Found by
    comparing every layer's output at 1 and 2 threads: oneDNN's transposed convolutions pick their blocking
    by the thread count (2e-7 network units apart), and ATen computes a 1 x 1 convolution (the U-Net's head)
    with its own kernel on one thread and with oneDNN's on more (1.4e-6 apart)."""
    threads = torch.get_num_threads()
    if threads == 1:
        yield
        return
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def _layer_strides(config: AutoencoderConfig) -> list[tuple[int, int]]:
    """(row stride, col stride) of every encoder layer, and a check that the grid divides."""
    if config.cols % (2**config.depth):
        raise ValueError(f"cols={config.cols} is not divisible by 2**depth={2**config.depth}")
    strides, rows = [], config.rows
    for _ in range(config.depth):
        row_stride = 2 if rows % 2 == 0 and rows // 2 >= config.min_rows else 1
        rows //= row_stride
        strides.append((row_stride, 2))
    return strides


def _channels(config: AutoencoderConfig) -> list[int]:
    cap = config.base_channels * config.max_channels_factor
    return [min(config.base_channels * 2**i, cap) for i in range(config.depth)]


def _conv(c_in: int, c_out: int, stride: tuple[int, int]) -> nn.Conv2d:
    # Kernel 4, padding 1 halves a dimension with stride 2; kernel 3, padding 1 keeps it with stride 1.
    kernel = (4 if stride[0] == 2 else 3, 4)
    return nn.Conv2d(c_in, c_out, kernel, stride=stride, padding=1, bias=False)


def _deconv(c_in: int, c_out: int, stride: tuple[int, int], bias: bool = False) -> nn.ConvTranspose2d:
    kernel = (4 if stride[0] == 2 else 3, 4)
    return nn.ConvTranspose2d(c_in, c_out, kernel, stride=stride, padding=1, bias=bias)


class Encoder(nn.Module):
    """E_phi: (B, channels, rows, cols) network units -> (B, latent_dim) latent vector r(x)."""

    def __init__(self, config: AutoencoderConfig) -> None:
        super().__init__()
        strides, chans = _layer_strides(config), _channels(config)
        layers: list[nn.Module] = []
        c_in = config.channels
        for i, (stride, c_out) in enumerate(zip(strides, chans, strict=True)):
            layers.append(_conv(c_in, c_out, stride))
            if i > 0:  # DCGAN: no batch norm on the first layer
                layers.append(nn.BatchNorm2d(c_out))
            layers.append(nn.LeakyReLU(0.2, inplace=True))
            c_in = c_out
        rows = config.rows // int(torch.tensor([s[0] for s in strides]).prod())
        cols = config.cols // 2**config.depth
        layers.append(nn.Conv2d(c_in, config.latent_dim, (rows, cols)))
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).flatten(1)


class Decoder(nn.Module):
    """D_theta: (B, latent_dim) -> (B, channels, rows, cols) network units (linear output)."""

    def __init__(self, config: AutoencoderConfig) -> None:
        super().__init__()
        strides, chans = _layer_strides(config), _channels(config)
        rows = config.rows // int(torch.tensor([s[0] for s in strides]).prod())
        cols = config.cols // 2**config.depth
        layers: list[nn.Module] = [
            nn.ConvTranspose2d(config.latent_dim, chans[-1], (rows, cols), bias=False),
            nn.BatchNorm2d(chans[-1]),
            nn.ReLU(inplace=True),
        ]
        for i in range(config.depth - 1, 0, -1):
            layers += [_deconv(chans[i], chans[i - 1], strides[i]), nn.BatchNorm2d(chans[i - 1])]
            layers.append(nn.ReLU(inplace=True))
        layers.append(_deconv(chans[0], config.channels, strides[0], bias=True))
        self.net = nn.Sequential(*layers)
        self.latent_dim = config.latent_dim

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.net(z.view(z.shape[0], self.latent_dim, 1, 1))


class Autoencoder(nn.Module):
    """G = D_theta(E_phi(x)): a range image to its latent vector and back."""

    def __init__(self, config: AutoencoderConfig | None = None) -> None:
        super().__init__()
        self.config = config or AutoencoderConfig()
        self.encoder = Encoder(self.config)
        self.decoder = Decoder(self.config)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.decoder(self.encoder(x))


class PairDiscriminator(nn.Module):
    """DI(r(x1), r(x2)) -> logit of "both scans are static" (sigmoid gives the probability)."""

    def __init__(self, config: DiscriminatorConfig | None = None) -> None:
        super().__init__()
        self.config = config or DiscriminatorConfig()
        widths = [2 * self.config.latent_dim, *self.config.hidden]
        layers: list[nn.Module] = []
        for w_in, w_out in zip(widths[:-1], widths[1:], strict=True):
            layers += [nn.Linear(w_in, w_out), nn.LeakyReLU(0.2, inplace=True)]
        layers.append(nn.Linear(widths[-1], 1))
        self.net = nn.Sequential(*layers)

    def forward(self, z1: torch.Tensor, z2: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([z1, z2], dim=1)).squeeze(1)


def _double_conv(c_in: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, padding=1, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
        nn.Conv2d(c_out, c_out, 3, padding=1, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


class UNet(nn.Module):
    """U-Net segmenter: (B, channels, rows, cols) -> (B, rows, cols) logits of "dynamic cell"."""

    def __init__(self, config: UNetConfig | None = None) -> None:
        super().__init__()
        self.config = config or UNetConfig()
        c, n = self.config.base_channels, self.config.levels
        widths = [c * 2**i for i in range(n + 1)]
        self.down = nn.ModuleList([_double_conv(self.config.channels, widths[0])])
        self.down.extend(_double_conv(widths[i], widths[i + 1]) for i in range(n))
        self.up = nn.ModuleList(nn.ConvTranspose2d(widths[i + 1], widths[i], 2, stride=2) for i in range(n))
        self.merge = nn.ModuleList(_double_conv(2 * widths[i], widths[i]) for i in range(n))
        self.head = nn.Conv2d(widths[0], 1, 1)
        self.pool = nn.MaxPool2d(2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        size = 2**self.config.levels
        if x.shape[-2] % size or x.shape[-1] % size:
            raise ValueError(f"U-Net of {self.config.levels} levels needs rows and cols divisible by {size}")
        skips = [self.down[0](x)]
        for block in self.down[1:]:
            skips.append(block(self.pool(skips[-1])))
        y = skips.pop()
        for i in range(self.config.levels - 1, -1, -1):
            y = self.merge[i](torch.cat([self.up[i](y), skips.pop()], dim=1))
        with one_thread():
            return self.head(y).squeeze(1)


ARCHITECTURES: dict[str, tuple[type[nn.Module], type[BaseModel]]] = {
    "autoencoder": (Autoencoder, AutoencoderConfig),
    "discriminator": (PairDiscriminator, DiscriminatorConfig),
    "unet": (UNet, UNetConfig),
}


def model_state(model: nn.Module, kind: str) -> dict:
    """A network as plain tensors and primitives (loadable with weights_only=True): the architecture name,
    its config and the state_dict with floating tensors stored as float16 (half the size on disk)."""
    tensors = {k: (v.half() if v.is_floating_point() else v).clone() for k, v in model.state_dict().items()}
    return {"architecture": kind, "config": model.config.model_dump(mode="json"), "state_dict": tensors}


def model_from_state(state: dict) -> nn.Module:
    """Rebuild a network saved by `model_state` (float32, eval mode). Raises KeyError for an unknown
    architecture, ValueError for a bad config, RuntimeError when the tensors do not fit the architecture."""
    module_cls, config_cls = ARCHITECTURES[state["architecture"]]
    model = module_cls(config_cls.model_validate(state["config"]))
    tensors = state["state_dict"]
    model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in tensors.items()})
    return model.eval()
