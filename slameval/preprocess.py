"""Scan preprocessors: what is done to each scan before SLAM sees it, one small class each, in a registry.

A preprocessor has a `name`, takes a `Scan` and returns a `Scan` (points stay in the sensor frame, metres).
It is built from `PreprocessConfig` (the command-line choices) and reports in `settings()` the part of the
config its output depends on (what a run directory records). A new preprocessor registers itself with
`@register` and every command that takes `--preproc` offers it.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

from pydantic import BaseModel, Field

from slameval.data.scan import Scan, dynamic_mask
from slameval.errors import InputError

SegSource = Literal["gt", "model"]
DynamicClasses = Literal["moving", "movable"]


class PreprocessConfig(BaseModel):
    """Which preprocessor, and the options the ones that segment use."""

    name: str = Field("pure-dynamic", description="registered preprocessor name, see `preprocessor_names()`")
    seg: SegSource = Field(
        "gt", description="where the dynamic/static segmentation comes from: 'gt' labels or a 'model'"
    )
    dynamic_classes: DynamicClasses = Field(
        "movable",
        description="which labels count as dynamic: 'moving' (252-259) or 'movable' (also parked cars etc.)",
    )
    noise_sigma_m: float = Field(
        0.0, ge=0.0, description="corruption gaussian-noise: noise std on each coordinate, metres"
    )
    static_keep_fraction: float = Field(
        1.0, ge=0.0, le=1.0, description="corruption static-subsample: fraction of static points kept, [0, 1]"
    )
    corruption_seed: int = Field(0, description="seed of the corruptions' random numbers")


class Preprocessor:
    """Base of all preprocessors: `name`, `needs_labels`, `settings()` and `__call__(scan) -> scan`."""

    name: ClassVar[str]
    needs_labels: ClassVar[bool] = False
    # A corruption degrades scans on purpose (the sweeps); `preprocessor_names()` and `all` leave it out.
    corruption: ClassVar[bool] = False

    def __init__(self, config: PreprocessConfig) -> None:
        self.config = config

    def settings(self) -> dict[str, Any]:
        """The options this preprocessor's output depends on (recorded with every run)."""
        return {"name": self.name}

    def __call__(self, scan: Scan) -> Scan:
        raise NotImplementedError


_REGISTRY: dict[str, type[Preprocessor]] = {}


def register(cls: type[Preprocessor]) -> type[Preprocessor]:
    """Class decorator: make `cls` available under `cls.name`."""
    _REGISTRY[cls.name] = cls
    return cls


def preprocessor_names(include_corruptions: bool = False) -> list[str]:
    """The registered preprocessor names, in registration order (corruptions only if asked for)."""
    return [name for name, cls in _REGISTRY.items() if include_corruptions or not cls.corruption]


def make_preprocessor(config: PreprocessConfig) -> Preprocessor:
    """Build the preprocessor `config.name`; InputError for an unknown name or an unavailable option."""
    cls = _REGISTRY.get(config.name)
    if cls is None:
        raise InputError(
            f"unknown preprocessor {config.name!r}; available: {', '.join(preprocessor_names())}"
        )
    return cls(config)


@register
class PureDynamic(Preprocessor):
    """The baseline: the raw scan, dynamic objects and all."""

    name = "pure-dynamic"

    def __call__(self, scan: Scan) -> Scan:
        return scan


@register
class DetectDelete(Preprocessor):
    """Detect & Delete: drop every point the segmentation marks dynamic (the paper's second baseline)."""

    name = "detect-delete"
    needs_labels = True

    def __init__(self, config: PreprocessConfig) -> None:
        super().__init__(config)
        if config.seg == "model":
            raise InputError(
                "--seg model is not available yet (the segmentation U-Net comes in a later issue); "
                "use --seg gt"
            )

    def settings(self) -> dict[str, Any]:
        return {"name": self.name, "seg": self.config.seg, "dynamic_classes": self.config.dynamic_classes}

    def __call__(self, scan: Scan) -> Scan:
        if scan.labels is None:
            raise InputError("detect-delete --seg gt needs per-point labels, and a scan has none")
        return scan.select(~dynamic_mask(scan.labels, self.config.dynamic_classes))
