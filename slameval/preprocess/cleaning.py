"""The preprocessors the study compares: Pure-Dynamic (the scan as it is) and the ones that clean dynamic
objects out of it: Detect & Delete, DSLR, DSLR-Seg, with the labels' or the U-Net's segmentation."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np

from scanio.errors import InputError
from scanio.scan import Scan, dynamic_mask
from slameval.preprocess.base import NETWORK_PASS_COST, Preprocessor
from slameval.preprocess.config import PreprocessConfig
from slameval.preprocess.registry import register


@register
class PureDynamic(Preprocessor):
    """The baseline: the raw scan, dynamic objects and all."""

    name = "pure-dynamic"
    title = "Pure-Dynamic"

    def __call__(self, scan: Scan) -> Scan:
        return scan


class Segmenting(Preprocessor):
    """Base of the preprocessors that need a dynamic/static segmentation: GT labels or the U-Net."""

    def __init__(self, config: PreprocessConfig) -> None:
        super().__init__(config)
        if config.seg == "model":
            _check_weights("seg", config.seg_weights, self.sensor)
        self._segmented: tuple[Scan, np.ndarray] | None = None  # the last scan the U-Net saw, its mask

    @property
    def needs_labels(self) -> bool:  # type: ignore[override]
        return self.config.seg == "gt"

    def settings(self) -> dict[str, Any]:
        settings = {"name": self.name, "seg": self.config.seg}
        if self.config.seg == "gt":
            settings["dynamic_classes"] = self.config.dynamic_classes
        else:
            settings["seg_weights"] = weights_tag("seg", self.config.seg_weights, self.sensor)
        return settings

    def revision(self) -> int:
        return network_revision() if self.config.seg == "model" else 1

    @classmethod
    def relative_cost(cls, config: PreprocessConfig) -> float:
        return 1.0 + (NETWORK_PASS_COST if config.seg == "model" else 0.0)

    def gt_dynamic(self, scan: Scan) -> np.ndarray:
        """(N,) bool: the points the labels call dynamic (`dynamic_classes`)."""
        if scan.labels is None:
            raise InputError(f"{self.name} --seg gt needs per-point labels, and a scan has none")
        return dynamic_mask(scan.labels, self.config.dynamic_classes)

    def dynamic(self, scan: Scan) -> np.ndarray:
        """(N,) bool: the points the chosen segmentation calls dynamic. The U-Net's mask of the last scan is
        kept: a run asks for it twice per scan (to clean the scan, then to score the segmentation)."""
        mask = self._segmentation_of(scan)
        if mask is None:
            from dslr.infer import segment

            mask = dslr_call(segment, scan.points, scan.rings, self.sensor, weights=self.config.seg_weights)
            self._segmented = (scan, mask)
        return mask

    def _segmentation_of(self, scan: Scan) -> np.ndarray | None:
        """The mask of `scan` (GT-Seg: its labels'; Model-Seg: the U-Net's if it already saw this scan, else
        None, for the caller to compute and keep in `_segmented`)."""
        if self.config.seg == "gt":
            return self.gt_dynamic(scan)
        if self._segmented is not None and self._segmented[0] is scan:
            return self._segmented[1]
        return None


# dslr (and torch) are imported where used: runs without a learned model should not pay torch's import.
def _check_weights(model: str, weights: Path | None, sensor: str) -> None:
    """Load `model`'s weights now, so a missing or incompatible file fails before any run starts."""
    from dslr.infer import WeightsError, load_model

    try:
        load_model(model, weights, sensor)
    except WeightsError as err:
        raise InputError(str(err)) from None


def network_revision() -> int:
    """The revision of dslr's inference code (what a network's output scan depends on besides its weights)."""
    from dslr import INFERENCE_REVISION

    return INFERENCE_REVISION


def weights_tag(model: str, weights: Path | None, sensor: str) -> str:
    """'<file stem>-<first 8 hex of its SHA-256>': names the weights a run used, so that a run made with other
    weights (a retrained file at the same path included) is never reused for this one."""
    from dslr.infer import weights_path

    path = weights_path(model, weights, sensor)
    return f"{path.stem}-{hashlib.sha256(path.read_bytes()).hexdigest()[:8]}"


def _ray_setting(config: PreprocessConfig) -> dict[str, str]:
    """`on_rays` as a setting (and run-name part): 'on-rays', or 'network-xyz' for the paper's output."""
    return {"points": "on-rays" if config.on_rays else "network-xyz"}


def dslr_call(function: Any, *args: Any, **kwargs: Any) -> Any:
    """Call a dslr.infer function; its ValueErrors (bad weights, a scan too small) become InputErrors."""
    try:
        return function(*args, **kwargs)
    except ValueError as err:
        raise InputError(str(err).splitlines()[0]) from None


def _reconstructed_scan(points: np.ndarray, kept: Scan | None = None) -> Scan:
    """A scan of `kept`'s points (if any) followed by reconstructed `points`, which have intensity 0."""
    points = np.asarray(points, dtype=np.float32)
    if kept is None:
        return Scan(points=points, intensity=np.zeros(len(points), np.float32))
    return Scan(
        points=np.concatenate([kept.points, points]),
        intensity=np.concatenate([kept.intensity, np.zeros(len(points), np.float32)]),
    )


@register
class DetectDelete(Segmenting):
    """Detect & Delete: drop every point the segmentation marks dynamic (the paper's second baseline)."""

    name = "detect-delete"
    title = "Detect & Delete"

    def __call__(self, scan: Scan) -> Scan:
        return scan.select(~self.dynamic(scan))


@register
class Dslr(Preprocessor):
    """DSLR: the scan's network window replaced by the autoencoder's static reconstruction; the rows outside
    the window keep their input points. Needs no segmentation."""

    name = "dslr"
    title = "DSLR"

    def __init__(self, config: PreprocessConfig) -> None:
        super().__init__(config)
        _check_weights("dslr", config.weights, self.sensor)

    def settings(self) -> dict[str, Any]:
        weights = weights_tag("dslr", self.config.weights, self.sensor)
        return {"name": self.name, "weights": weights, **_ray_setting(self.config)}

    def revision(self) -> int:
        return network_revision()

    @classmethod
    def relative_cost(cls, config: PreprocessConfig) -> float:
        return 1.0 + NETWORK_PASS_COST

    def __call__(self, scan: Scan) -> Scan:
        from dslr.infer import reconstruct

        points = dslr_call(
            reconstruct,
            scan.points,
            scan.rings,
            self.sensor,
            weights=self.config.weights,
            outer_rows=True,
            on_rays=self.config.on_rays,
        )
        return _reconstructed_scan(points)


@register
class DslrSeg(Segmenting):
    """DSLR-Seg: the reconstruction only where the segmentation finds dynamic points (paper's DSLR-Seg).

    composition 'full-resolution': every static input point kept, reconstructed points added in the window
    cells that held dynamic points. 'range-image': the paper's mask * reconstruction + (1 - mask) * input on
    the 40-row window (one point per occupied cell), the rows outside the window kept.
    """

    name = "dslr-seg"
    title = "DSLR-Seg"

    def __init__(self, config: PreprocessConfig) -> None:
        super().__init__(config)
        _check_weights("dslr", config.weights, self.sensor)

    def settings(self) -> dict[str, Any]:
        weights = weights_tag("dslr", self.config.weights, self.sensor)
        composition = {"composition": self.config.composition, "weights": weights}
        return {**super().settings(), **composition, **_ray_setting(self.config)}

    def revision(self) -> int:
        return network_revision()

    @classmethod
    def relative_cost(cls, config: PreprocessConfig) -> float:
        return super().relative_cost(config) + NETWORK_PASS_COST

    def __call__(self, scan: Scan) -> Scan:
        from dslr.infer import inpaint_dynamic, reconstruct_seg

        # Model-Seg: the U-Net runs inside, on the same projection as the reconstruction; its mask is kept
        given = self._segmentation_of(scan)
        network = {
            "weights": self.config.weights,
            "seg_weights": self.config.seg_weights,
            "on_rays": self.config.on_rays,
        }
        if self.config.composition == "range-image":
            dynamic, points = dslr_call(
                reconstruct_seg, scan.points, scan.rings, self.sensor, given, outer_rows=True, **network
            )
            out = _reconstructed_scan(points)
        else:
            dynamic, added = dslr_call(
                inpaint_dynamic, scan.points, scan.rings, self.sensor, given, **network
            )
            out = _reconstructed_scan(added, kept=scan.select(~dynamic))
        if self.config.seg == "model":
            self._segmented = (scan, dynamic)
        return out
