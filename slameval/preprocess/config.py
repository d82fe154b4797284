"""PreprocessConfig: which preprocessor, and the options of the ones that segment, reconstruct or corrupt."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, Field

SegSource = Literal["gt", "model"]
DynamicClasses = Literal["moving", "movable"]
Composition = Literal["full-resolution", "range-image"]
Sensor = Literal["hdl64", "vlp16"]


class PreprocessConfig(BaseModel):
    """Which preprocessor, and the options the ones that segment use."""

    name: str = Field(
        "pure-dynamic",
        description="Preprocessor: a name in slameval.preprocess's registry (pure-dynamic, the scan as it "
        "is, and the cleaning ones), one an installed package declares (entry point group "
        "slameval.preprocessors), or package.module:Class, a slameval.Preprocessor subclass of your own; an "
        "unknown name is refused with the list of names.",
    )
    seg: SegSource = Field(
        "gt",
        description="Where detect-delete's and dslr-seg's dynamic/static segmentation comes from: gt = the "
        "per-point labels (GT-Seg), model = the shipped U-Net or seg_weights (Model-Seg).",
    )
    dynamic_classes: DynamicClasses = Field(
        "movable",
        description="Which labels count as dynamic: moving = the moving classes 252-259 only; movable = also "
        "every movable class (parked cars, standing people), as in the paper.",
    )
    noise_sigma_m: float = Field(
        0.0, ge=0.0, description="Corruption gaussian-noise: noise std on each coordinate (m)."
    )
    static_keep_fraction: float = Field(
        1.0,
        ge=0.0,
        le=1.0,
        description="Corruption static-subsample: fraction of static points kept, [0, 1].",
    )
    corruption_seed: int = Field(0, ge=0, description="Seed of the corruptions' random numbers.")
    weights: Path | None = Field(
        None,
        description="DSLR autoencoder weights file for dslr and dslr-seg (what `dslr train adv` writes). "
        "null: the shipped dslr/weights/dslr.pt (16-beam sequences: dslr/weights/vlp16/dslr.pt).",
    )
    seg_weights: Path | None = Field(
        None,
        description="U-Net weights file for seg model (what `dslr train seg` writes). null: the shipped "
        "dslr/weights/seg.pt (16-beam sequences: dslr/weights/vlp16/seg.pt).",
    )
    composition: Composition = Field(
        "full-resolution",
        description="dslr-seg output: range-image = the paper's mask * reconstruction + (1 - mask) * input "
        "on the network window (40 x 512 for hdl64, 8 x 512 for vlp16; rows outside it keep their "
        "points); full-resolution = every static input point kept, reconstructed points added only in the "
        "dynamic cells (docs/results/why-the-defaults/).",
    )
    on_rays: bool = Field(
        True,
        description="dslr, dslr-seg: put each reconstructed point on its range-image cell's ray (the mean "
        "direction of the scan's points there) at the network's range; false: keep the decoder's own x, y, "
        "z (the paper's output, blurred between cells).",
    )
    sensor: Sensor | None = Field(
        None,
        description="LiDAR preset the range-image models assume (hdl64 or vlp16). null: the sequence's "
        "metadata.json, else hdl64 (KITTI).",
    )
