"""Random changes to the U-Net's training images that keep them real scans of the same scene, so that the
network learns what a moving object looks like and not SimTown's particulars.

Images are (B, 3, R, C) network units (sensor-frame x, y, z / max_range, dslr.range_image), columns the
azimuth bins, the masks (B, R, C) bool (dynamic cells):
- mirror: y -> -y, the columns reversed (the street seen in a mirror: traffic on the other side);
- rotate: the scan turned about the sensor's z axis by a whole number of columns (x, y rotated, the columns
  rolled), so no heading or street layout is tied to an image position;
- range noise: each cell moved along its ray by Gaussian noise (metres), as a real sensor's range error;
- beam dropout: a beam (row) missing, its cells given the row above's values and labels, as the hole filling
  gives a real scan's missing or sparse beams;
- clutter: static blobs in front of the scene (vegetation, fences, poles, which SimTown draws smooth and
  sparse): a patch of cells brought nearer, to a depth with rough per-cell variation; occluded dynamic
  cells become static (what hides a car is not the car).
"""

from __future__ import annotations

import math

import torch
from pydantic import BaseModel, Field


class SegAugmentConfig(BaseModel):
    """Which augmentations the seg stage applies to each batch (dslr.augment)."""

    mirror: bool = Field(False, description="mirror half of the images (y -> -y, columns reversed)")
    rotate: bool = Field(False, description="turn each image about z by a random whole number of columns")
    range_noise_m: float = Field(0.03, ge=0, description="sd of the Gaussian range noise per cell, metres")
    clutter_max: int = Field(
        8, ge=0, description="at most this many static clutter blobs per image (0: none); uniform 0..max"
    )
    clutter_depth_m: tuple[float, float] = Field(
        (3.0, 20.0), description="range of a blob's front, metres (uniform)"
    )
    clutter_rough_m: tuple[float, float] = Field(
        (0.05, 0.6), description="sd range of a blob's per-cell depth variation, metres (uniform)"
    )
    beam_dropout: float = Field(
        0.0, ge=0, lt=1, description="chance that each beam (row but the top one) of an image is missing"
    )
    max_range_m: float = Field(120.0, gt=0, description="the images' normalisation constant, metres")


def _uniform(lo: float, hi: float, gen: torch.Generator) -> float:
    return lo + (hi - lo) * float(torch.rand(1, generator=gen))


def _int(lo: int, hi: int, gen: torch.Generator) -> int:
    """Uniform integer in lo..hi-1."""
    return int(torch.randint(lo, hi, (1,), generator=gen))


def augment(
    images: torch.Tensor, masks: torch.Tensor, config: SegAugmentConfig, gen: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    """New (images, masks) from a batch, as the module docstring describes; the inputs are not changed."""
    x, m = images.clone(), masks.clone()
    batch, _, rows, cols = x.shape
    if config.mirror:
        flip = torch.rand(batch, generator=gen) < 0.5
        x[flip] = torch.flip(x[flip], dims=[-1])
        x[flip, 1] = -x[flip, 1]
        m[flip] = torch.flip(m[flip], dims=[-1])
    if config.rotate:
        for b in range(batch):
            shift = _int(0, cols, gen)
            # column c holds azimuth (c + 0.5) * 2 pi / C - pi: rolling by `shift` adds shift * 2 pi / C
            angle = 2 * math.pi * shift / cols
            cos, sin = math.cos(angle), math.sin(angle)
            px, py = x[b, 0].clone(), x[b, 1].clone()
            x[b, 0], x[b, 1] = cos * px - sin * py, sin * px + cos * py
            x[b] = torch.roll(x[b], shift, dims=-1)
            m[b] = torch.roll(m[b], shift, dims=-1)
    if config.beam_dropout > 0:
        # top to bottom, so that a run of missing beams all take the last beam above them
        for row in range(1, rows):
            drop = torch.rand(batch, generator=gen) < config.beam_dropout
            x[drop, :, row] = x[drop, :, row - 1]
            m[drop, row] = m[drop, row - 1]
    distance = x.norm(dim=1, keepdim=True).clamp_min(1e-6)
    if config.range_noise_m > 0:
        noise = torch.randn(distance.shape, generator=gen) * (config.range_noise_m / config.max_range_m)
        x = x * (1 + noise / distance)
        distance = x.norm(dim=1, keepdim=True).clamp_min(1e-6)
    for b in range(batch):
        for _ in range(_int(0, config.clutter_max + 1, gen) if config.clutter_max else 0):
            _add_clutter(x[b], m[b], distance[b, 0], config, gen)
    return x, m


def _add_clutter(
    image: torch.Tensor,
    mask: torch.Tensor,
    distance: torch.Tensor,
    config: SegAugmentConfig,
    gen: torch.Generator,
) -> None:
    """One static blob, in place: a patch of the lower three quarters of the rows (where the ground and
    what stands on it are) brought to a rough depth in front of what it covers."""
    rows, cols = mask.shape
    height, width = _int(2, max(3, rows // 4), gen), _int(3, max(4, cols // 12), gen)
    top, left = _int(rows // 4, max(rows // 4 + 1, rows - height), gen), _int(0, cols - width, gen)
    patch = (slice(top, top + height), slice(left, left + width))
    behind = distance[patch]
    scale = config.max_range_m
    front = _uniform(*config.clutter_depth_m, gen) / scale
    rough = _uniform(*config.clutter_rough_m, gen) / scale
    depth = torch.minimum(front + rough * torch.randn(behind.shape, generator=gen).abs(), behind)
    image[:, patch[0], patch[1]] *= depth / behind
    # a cell brought more than 0.2 m nearer shows the blob, not what was there
    mask[patch] &= ~(depth < behind - 0.2 / scale)
    distance[patch] = depth
