"""Scan preprocessors: what is done to each scan before SLAM sees it, one small class each, in a registry.

A preprocessor has a `name`, takes a `Scan` and returns a `Scan` (points stay in the sensor frame, metres).
It is built from `PreprocessConfig` (the command-line choices) and reports in `settings()` the part of the
config its output depends on (what a run directory records). A built-in preprocessor registers itself
with `@register` and every command that takes `--preproc` offers it; a user's own comes from an installed
package's entry point (group `slameval.preprocessors`) or as `--preproc package.module:Class`. Every built-in
one, the corruptions the sweeps use included, is defined and registered here, so the registry is complete
once this module is loaded.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import inspect
from collections.abc import Callable, Sequence
from dataclasses import replace
from importlib.metadata import EntryPoint, entry_points
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, Field

from scanio.errors import InputError
from scanio.scan import Scan, dynamic_mask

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
        "dynamic cells (docs/results/why-the-defaults.md).",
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


# A network pass per scan against a Pure-Dynamic run's time per frame, one rough figure for every network
# (docs/results/revisions.md: the runs it comes from). Only the order of a grid's runs uses it.
NETWORK_PASS_COST = 0.5


class Preprocessor:
    """Base of all preprocessors: `name`, `needs_labels`, `settings()` and `__call__(scan) -> scan`."""

    name: ClassVar[str]
    title: ClassVar[str] = ""  # as the paper names it, for tables and figures ("": the name)
    needs_labels: ClassVar[bool] = False
    # A corruption degrades scans on purpose (the sweeps); `preprocessor_names()` and `all` leave it out.
    corruption: ClassVar[bool] = False

    def __init__(self, config: PreprocessConfig) -> None:
        self.config = config

    def settings(self) -> dict[str, Any]:
        """The options this preprocessor's output depends on (recorded with every run)."""
        return {"name": self.name}

    def revision(self) -> int:
        """The revision of the code behind this preprocessor's output with these settings (recorded with every
        run): a fix that changes the output raises it, so that runs made before the fix are recomputed, not
        reused. A subclass that uses the dslr networks returns `network_revision()`."""
        return 1

    @classmethod
    def relative_cost(cls, config: PreprocessConfig) -> float:
        """A run's expected time per frame with `config` against Pure-Dynamic's (1.0): a grid starts its
        longest runs first (slameval.executors). Each network pass per scan adds NETWORK_PASS_COST."""
        return 1.0

    @property
    def sensor(self) -> str:
        """The LiDAR preset the range-image models assume."""
        return self.config.sensor or "hdl64"

    def __call__(self, scan: Scan) -> Scan:
        raise NotImplementedError


_REGISTRY: dict[str, type[Preprocessor]] = {}
# Installed packages offer preprocessors under this entry point group: `name = "package.module:Class"`.
PLUGIN_GROUP = "slameval.preprocessors"


def register(cls: type[Preprocessor]) -> type[Preprocessor]:
    """Class decorator: make `cls` available under `cls.name`."""
    _REGISTRY[cls.name] = cls
    return cls


def _plugins() -> dict[str, EntryPoint]:
    """The preprocessors installed packages declare (entry point group PLUGIN_GROUP), by name; looked up
    when a name is asked for, never at import."""
    return {ep.name: ep for ep in entry_points(group=PLUGIN_GROUP) if ep.name not in _REGISTRY}


def _loaded(name: str, load: Callable[[], object]) -> type[Preprocessor]:
    try:
        cls = load()
    except (ImportError, AttributeError, ValueError) as err:
        raise InputError(f"preprocessor {name!r}: cannot load it ({type(err).__name__}: {err})") from None
    if not (
        isinstance(cls, type)
        and issubclass(cls, Preprocessor)
        and isinstance(getattr(cls, "name", None), str)
    ):
        raise InputError(
            f"preprocessor {name!r}: {cls!r} is not a slameval.preprocess.Preprocessor subclass with a name"
        )
    return cls


def _from_module(spec: str) -> type[Preprocessor]:
    module, _, attr = spec.partition(":")
    return getattr(importlib.import_module(module), attr)


def preprocessor_class(name: str) -> type[Preprocessor]:
    """The preprocessor class `name` names: a built-in one, one an installed package declares (entry point
    group PLUGIN_GROUP), or 'package.module:Class' imported from the Python path. InputError otherwise."""
    if name in _REGISTRY:
        return _REGISTRY[name]
    plugin = _plugins().get(name)
    if plugin is not None:
        return _loaded(name, plugin.load)
    if ":" in name:
        return _loaded(name, lambda: _from_module(name))
    raise InputError(
        f"unknown preprocessor {name!r}; available: {', '.join(preprocessor_names())}, or "
        "'package.module:Class' (a slameval.preprocess.Preprocessor subclass)"
    )


def plugin_source(preprocessor: Preprocessor) -> str | None:
    """What a user's preprocessor is built from, for its runs' identity (an edited one is recomputed, never
    reused stale): the first 12 hex digits of a SHA-256 over its class's module file and, for one an
    installed package declares (entry point), that distribution's name, version and Python files. None for
    a built-in one (its revision() says when its output changed). InputError when the source is unreadable."""
    cls = type(preprocessor)
    if cls.__module__ == __name__:
        return None
    plugin = _plugins().get(preprocessor.config.name)
    return _source_digest(cls, None if plugin is None else plugin.name)


@functools.cache
def _source_digest(cls: type[Preprocessor], entry_point: str | None) -> str:
    # Cached per class: a process runs the code it imported, whatever the file holds by the next run.
    digest = hashlib.sha256()
    try:
        digest.update(Path(inspect.getsourcefile(cls) or "").read_bytes())
    except (TypeError, OSError):
        try:  # a class without a file of its own (a notebook's cell) has its source in linecache
            digest.update(inspect.getsource(cls).encode())
        except (TypeError, OSError) as err:
            raise InputError(
                f"preprocessor {cls.name!r}: cannot read its source ({err}), which its runs' identity "
                "needs; define it in a module file"
            ) from None
    dist = None if entry_point is None else _plugins()[entry_point].dist
    if dist is not None:
        digest.update(f"{dist.name} {dist.version}".encode())
        for file in sorted(dist.files or (), key=str):
            path = Path(str(dist.locate_file(file)))
            if file.suffix == ".py" and path.is_file():
                digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def preprocessor_names(include_corruptions: bool = False) -> list[str]:
    """The built-in preprocessor names in registration order (corruptions only if asked for), then those of
    installed plugins."""
    builtin = [name for name, cls in _REGISTRY.items() if include_corruptions or not cls.corruption]
    return builtin + sorted(_plugins())


def preprocessor_label(config: PreprocessConfig) -> str:
    """The preprocessor of `config` as the paper names it, with its segmentation source where it segments:
    'Pure-Dynamic', 'DSLR-Seg (GT-Seg)', 'Detect & Delete (Model-Seg)'; an unknown name as it is."""
    try:
        cls = preprocessor_class(config.name)
    except InputError:
        return config.name
    title = cls.title or cls.name
    if issubclass(cls, Segmenting):
        return f"{title} ({'GT' if config.seg == 'gt' else 'Model'}-Seg)"
    return title


def make_preprocessor(config: PreprocessConfig) -> Preprocessor:
    """Build the preprocessor `config.name` (see `preprocessor_class`); InputError for an unknown name or an
    unavailable option."""
    return preprocessor_class(config.name)(config)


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

            mask = _dslr_call(segment, scan.points, scan.rings, self.sensor, weights=self.config.seg_weights)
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


def _dslr_call(function: Any, *args: Any, **kwargs: Any) -> Any:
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

        points = _dslr_call(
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
            dynamic, points = _dslr_call(
                reconstruct_seg, scan.points, scan.rings, self.sensor, given, outer_rows=True, **network
            )
            out = _reconstructed_scan(points)
        else:
            dynamic, added = _dslr_call(
                inpaint_dynamic, scan.points, scan.rings, self.sensor, given, **network
            )
            out = _reconstructed_scan(added, kept=scan.select(~dynamic))
        if self.config.seg == "model":
            self._segmented = (scan, dynamic)
        return out


ALL = "all"


# --- corruptions: degrade scans on purpose, for the sweeps (slameval.sweeps) -------------------------------
# In the same registry, so each sweep point is an ordinary, resumable run directory, but with
# `corruption = True`, which keeps them out of `preprocessor_names()` and `--preproc all`. Each owns one numpy
# Generator seeded with `config.corruption_seed` and draws from it scan after scan, so a run (which feeds the
# scans in frame order) is deterministic for a given seed.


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


def preprocess_variants(
    names: Sequence[str], segs: Sequence[SegSource], base: PreprocessConfig
) -> list[PreprocessConfig]:
    """`base` with each name (or every registered one for ['all']), once per segmentation source in `segs`
    for those that segment (the paper's Model-Seg and GT-Seg rows), once for the others. InputError for
    'all' among other names."""
    if ALL in names:
        if len(names) > 1:
            raise InputError(f"--preproc {ALL} cannot be combined with other names ({' '.join(names)})")
        names = preprocessor_names()
    variants = []
    for name in dict.fromkeys(names):
        segmenting = issubclass(preprocessor_class(name), Segmenting)
        for seg in dict.fromkeys(segs) if segmenting else [base.seg]:
            variants.append(base.model_copy(update={"name": name, "seg": seg}))
    return variants


class PreprocessorRows(BaseModel):
    """The rows of a table of runs: preprocessors x segmentation sources (compare and the dynamism sweep)."""

    preprocessors: list[str] = Field(
        default_factory=lambda: [ALL],
        description=f"Preprocessor names, or [{ALL}] (every registered one; those needing labels are skipped "
        "for unlabelled sequences). pure-dynamic, the reference, is always run.",
    )
    segs: list[SegSource] = Field(
        default_factory=lambda: ["gt"],
        description="Segmentation sources for the preprocessors that segment (detect-delete, dslr-seg), one "
        "or both: gt = the labels (GT-Seg), model = the U-Net (Model-Seg); one row per source.",
    )

    def variants(self, base: PreprocessConfig) -> list[PreprocessConfig]:
        """The preprocessor configs of the rows: `base` with each name and source (preprocess_variants)."""
        return preprocess_variants(self.preprocessors, self.segs, base)
