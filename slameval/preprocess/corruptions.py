"""Corruptions: preprocessors that degrade scans on purpose, for the sweeps (slameval.sweeps).

In the same registry, so each sweep point is an ordinary, resumable run directory, but with
`corruption = True`, which keeps them out of `preprocessor_names()` and `--preproc all`. Each owns one numpy
Generator seeded with `config.corruption_seed` and draws from it scan after scan, so a run (which feeds the
scans in frame order) is deterministic for a given seed.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from scanio.errors import InputError
from scanio.scan import Scan, dynamic_mask
from slameval.preprocess.base import Preprocessor
from slameval.preprocess.config import PreprocessConfig
from slameval.preprocess.registry import register


@register
class GaussianNoise(Preprocessor):
    """Add zero-mean Gaussian noise of std `noise_sigma_m` (metres) to each coordinate of every point.

    The noise is isotropic in the sensor frame (x, y, z independent); intensity, labels, times and rings
    are unchanged. Sigma 0 returns the scan as it is.
    """

    name = "gaussian-noise"
    corruption = True

    def __init__(self, config: PreprocessConfig) -> None:
        super().__init__(config)
        self.rng = np.random.default_rng(config.corruption_seed)

    def settings(self) -> dict[str, Any]:
        return {"name": self.name, "sigma_m": self.config.noise_sigma_m, "seed": self.config.corruption_seed}

    def __call__(self, scan: Scan) -> Scan:
        sigma = self.config.noise_sigma_m
        if sigma == 0.0:
            return scan
        noise = self.rng.normal(0.0, sigma, size=scan.points.shape)
        return replace(scan, points=(scan.points + noise).astype(scan.points.dtype))


@register
class StaticSubsample(Preprocessor):
    """Keep a random `static_keep_fraction` of each scan's static points and every dynamic point.

    Static / dynamic by the labels and `dynamic_classes` (scanio.scan.dynamic_mask). Exactly
    round(fraction x static count) static points are kept, drawn without replacement; the points keep
    their original order.
    """

    name = "static-subsample"
    corruption = True
    needs_labels = True

    def __init__(self, config: PreprocessConfig) -> None:
        super().__init__(config)
        self.rng = np.random.default_rng(config.corruption_seed)

    def settings(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "keep": self.config.static_keep_fraction,
            "dynamic_classes": self.config.dynamic_classes,
            "seed": self.config.corruption_seed,
        }

    def __call__(self, scan: Scan) -> Scan:
        if scan.labels is None:
            raise InputError("static-subsample needs per-point labels, and a scan has none")
        static = np.flatnonzero(~dynamic_mask(scan.labels, self.config.dynamic_classes))
        keep = round(self.config.static_keep_fraction * len(static))
        kept = np.ones(len(scan), dtype=bool)
        kept[static] = False
        kept[self.rng.choice(static, size=keep, replace=False)] = True
        return scan.select(kept)
