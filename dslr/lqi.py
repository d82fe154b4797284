"""LQI, the DSLR paper's no-reference LiDAR scan Quality Index: a small CNN that regresses the noise level.

Architecture (appendix, after Kang et al.'s CNN-IQA): one convolution (50 filters, 7 x 5 kernel over rows x
columns, stride 1, no padding) on a normalised range image (3, H, W), a global max pool and a global min
pool of each feature map (100 values), two fully connected layers of 800 units (ReLU) and one linear output.
As in CNN-IQA, which the paper adapts, the network scores patches and an image's score is the mean over its
non-overlapping full-height patches of `patch_cols` columns (32: 16 patches of a 40 x 512 window; trailing
columns that do not fill a patch are ignored): global pooling over the whole image lets depth edges swamp
the noise (docs/results/why-the-defaults/).

Training (`train_lqi`): clean normalised range images (network units = metres / max_range, e.g. the
`range_image.normalise`d 40 x 512 window with holes filled); each step draws a noise level
sigma ~ U(0, max_sigma_m) metres per image, adds N(0, sigma^2) to every cell and coordinate (in network units,
sigma / range_scale_m) and regresses the variance sigma^2 with an L1 loss. Adam with the appendix's settings
(lr 1e-2, beta1 0.1) and its schedule (lr halved after each third of training, "every 3rd of 9 epochs").

Score (`lqi_score`): the predicted noise variance in m^2 (the variance of the Gaussian noise, in metres, that
would make a clean scan look like the input): lower is better, about 0 for a clean scan. The paper reports
LQI in its own unstated scale; compare our numbers only with each other.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from pydantic import BaseModel, Field
from torch import nn

from dslr.models import model_state

ARCHITECTURE = "lqi"


class LQIError(ValueError):
    """An LQI weights file that is missing, truncated or made for another architecture."""


class LQIConfig(BaseModel):
    """The LQI network, its noise model and its training loop."""

    channels: int = Field(3, ge=1, description="input channels (x, y, z)")
    filters: int = Field(50, ge=1, description="feature maps of the one convolution")
    kernel_rows: int = Field(7, ge=1, description="convolution kernel height, rows")
    kernel_cols: int = Field(5, ge=1, description="convolution kernel width, columns")
    hidden: int = Field(800, ge=1, description="units in each of the two fully connected layers")
    patch_cols: int = Field(32, ge=1, description="columns per scored patch (full height); image = mean")
    max_sigma_m: float = Field(1.0, gt=0, description="training noise sigma is drawn from U(0, this), metres")
    range_scale_m: float = Field(
        120.0, gt=0, description="metres per network unit (RangeImageConfig.max_range)"
    )
    lr: float = Field(1e-2, gt=0, description="Adam learning rate (the appendix's 1e-2)")
    beta1: float = Field(0.1, ge=0, lt=1, description="Adam beta1 (the appendix's 'momentum 0.1')")
    batch_size: int = Field(16, ge=1, description="noisy images per step")
    seed: int = Field(0, description="seeds initialisation, batches and noise")
    threads: int = Field(2, ge=1, description="torch CPU threads while training and scoring")


class LQINet(nn.Module):
    """Noise-variance regressor: (B, C, H, W) normalised range images -> (B,) variance in m^2, the mean
    of the scores of the image's (H, patch_cols) patches."""

    def __init__(self, config: LQIConfig) -> None:
        super().__init__()
        self.config = config
        self.conv = nn.Conv2d(config.channels, config.filters, (config.kernel_rows, config.kernel_cols))
        self.head = nn.Sequential(
            nn.Linear(2 * config.filters, config.hidden),
            nn.ReLU(inplace=True),
            nn.Linear(config.hidden, config.hidden),
            nn.ReLU(inplace=True),
            nn.Linear(config.hidden, 1),
        )

    def score_patches(self, patches: torch.Tensor) -> torch.Tensor:
        """(B, C, H, P) patches -> (B,) predicted variance, m^2."""
        features = self.conv(patches).flatten(2)  # (B, filters, H' * P')
        pooled = torch.cat([features.amax(dim=2), features.amin(dim=2)], dim=1)
        return self.head(pooled).squeeze(1)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        width = self.config.patch_cols
        batch, channels, height, _ = images.shape
        patches = images.unfold(3, width, width)  # (B, C, H, n, P)
        count = patches.shape[3]
        patches = patches.permute(0, 3, 1, 2, 4).reshape(batch * count, channels, height, width)
        return self.score_patches(patches).view(batch, count).mean(dim=1)


def _as_images(images: np.ndarray | torch.Tensor, config: LQIConfig) -> torch.Tensor:
    tensor = torch.as_tensor(images, dtype=torch.float32)
    if tensor.ndim != 4 or tensor.shape[1] != config.channels:
        raise ValueError(f"images must be (B, {config.channels}, H, W), got shape {tuple(tensor.shape)}")
    if tensor.shape[2] < config.kernel_rows or tensor.shape[3] < max(config.kernel_cols, config.patch_cols):
        raise ValueError(
            f"images {tuple(tensor.shape[2:])} are smaller than the kernel "
            f"({config.kernel_rows} x {config.kernel_cols}) or a patch ({config.patch_cols} columns)"
        )
    return tensor


def add_noise(
    images: torch.Tensor, sigma_m: torch.Tensor, generator: torch.Generator, config: LQIConfig
) -> torch.Tensor:
    """Images (B, C, H, W) in network units plus N(0, sigma_m^2) noise, sigma_m (B,) in metres."""
    scale = (sigma_m / config.range_scale_m).view(-1, 1, 1, 1)
    return images + torch.randn(images.shape, generator=generator) * scale


def train_lqi(
    images: np.ndarray | torch.Tensor,
    config: LQIConfig,
    steps: int,
    progress: Callable[[int, float], None] | None = None,
) -> LQINet:
    """Train an LQI network on clean normalised range images (B, C, H, W) for `steps` steps.

    Each step samples `config.batch_size` patches (H x patch_cols at a random image and column, with
    replacement), a sigma per patch from U(0, max_sigma_m) metres, adds the noise and takes one Adam step
    on the L1 error of the predicted variance (m^2). `progress(step, loss)` is called after every step
    (step counts from 1). Returns the network in eval mode.
    """
    if steps < 1:
        raise ValueError(f"steps must be at least 1, got {steps}")
    clean = _as_images(images, config)
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    generator = torch.Generator().manual_seed(config.seed)
    model = LQINet(config)
    optimiser = torch.optim.Adam(model.parameters(), lr=config.lr, betas=(config.beta1, 0.999))
    milestones = sorted({max(1, steps // 3), max(1, 2 * steps // 3)})
    schedule = torch.optim.lr_scheduler.MultiStepLR(optimiser, milestones=milestones, gamma=0.5)
    n, channels, height, width = clean.shape
    columns = torch.arange(config.patch_cols)
    model.train()
    for step in range(1, steps + 1):
        which = torch.randint(n, (config.batch_size,), generator=generator)
        start = torch.randint(width - config.patch_cols + 1, (config.batch_size, 1), generator=generator)
        index = (start + columns).view(-1, 1, 1, config.patch_cols).expand(-1, channels, height, -1)
        batch = torch.gather(clean[which], 3, index)
        sigma = torch.rand(config.batch_size, generator=generator) * config.max_sigma_m
        predicted = model.score_patches(add_noise(batch, sigma, generator, config))
        loss = nn.functional.l1_loss(predicted, sigma**2)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        schedule.step()
        if progress is not None:
            progress(step, loss.item())
    return model.eval()


def lqi_score(model: LQINet, images: np.ndarray | torch.Tensor, batch_size: int = 32) -> np.ndarray:
    """(B,) float64 LQI of normalised range images (B, C, H, W): predicted noise variance, m^2."""
    tensor = _as_images(images, model.config)
    torch.set_num_threads(model.config.threads)
    model.eval()
    with torch.no_grad():
        scores = [model(tensor[k : k + batch_size]) for k in range(0, len(tensor), batch_size)]
    return torch.cat(scores).double().numpy()


def lqi_state(model: LQINet) -> dict:
    """The network as plain tensors and primitives (`dslr.models` format, loadable with weights_only)."""
    return model_state(model, ARCHITECTURE)


def lqi_from_state(state: dict) -> LQINet:
    """Rebuild a network from `lqi_state`. Raises LQIError for another architecture or mismatched tensors."""
    if not isinstance(state, dict) or state.get("architecture") != ARCHITECTURE:
        found = state.get("architecture") if isinstance(state, dict) else type(state).__name__
        raise LQIError(f"not LQI weights (architecture {found!r})")
    try:
        model = LQINet(LQIConfig.model_validate(state["config"]))
        tensors = state["state_dict"]
        model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in tensors.items()})
    except (KeyError, ValueError, RuntimeError) as err:
        raise LQIError(f"LQI weights do not fit the LQI network: {str(err).splitlines()[0]}") from None
    return model.eval()
