"""Training and evaluation data: SimTown sequences (KITTI layout) as range-image tensors.

Read with scanio.kitti, the reader slameval uses too (dslr never imports slameval):

    ROOT/sequences/NN/velodyne/000000.bin         float32 x y z reflectance (metres, sensor frame)
    ROOT/sequences/NN/velodyne_static/000000.bin  the same pose's static counterpart (no movable object)
    ROOT/sequences/NN/labels/000000.label         uint32 SemanticKITTI labels (low 16 bits class)
    ROOT/sequences/NN/metadata.json               the generator's record, with the sensor preset

Each frame becomes, in the network window (dslr.range_image: rows 17..56 of 64 for hdl64, rows 8..15 of 16
for vlp16), normalised (metres / 120) with holes filled by the nearest occupied cell:
dynamic image (3, R, C), static image (3, R, C), their occupancy masks (R, C), and the dynamic mask (R, C):
True where the dynamic scan's cell holds at least one point of a movable class (parked cars too, matching
velodyne_static, which removes every movable object). Per-sequence results are cached as .npz (float16
images) under the cache directory, keyed by the sequence, its metadata and the range-image settings. The cache
is only a speed-up: a cache file that cannot be read is recomputed, one that cannot be written is logged (a
warning) and skipped.
"""

from __future__ import annotations

import hashlib
import json
import logging
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from pydantic import BaseModel, Field

from dslr.pairs import PairingConfig, match_poses, transform_points
from dslr.range_image import (
    RangeImageConfig,
    RangeImageError,
    fill_holes,
    infer_rings,
    network_window,
    normalise,
    project,
    to_range_image,
)
from scanio.atomic_files import atomic_file
from scanio.errors import InputError
from scanio.kitti import METADATA_FILE, read_bin, read_labels, read_lidar_poses, read_metadata, sensor_preset
from scanio.scan import dynamic_mask

CACHE_VERSION = 1
_log = logging.getLogger(__name__)


class DataConfig(BaseModel):
    """Which frames of a sequence become range images."""

    stride: int = Field(1, ge=1, description="use every stride-th frame (consecutive 10 Hz scans are alike)")
    max_frames: int | None = Field(
        None, ge=1, description="at most this many frames per sequence (None: all)"
    )
    sensor: str | None = Field(None, description="hdl64 or vlp16; None: read from metadata.json")
    pairing: Literal["same-pose", "static-run"] = Field(
        "same-pose",
        description="static partner of each dynamic scan: 'same-pose' = velodyne_static/ (rendered at the "
        "identical pose); 'static-run' = the paper's algorithm on the separate static run <seq>_static "
        "(dslr.pairs: nearest static pose within the thresholds, moved into the dynamic sensor frame; "
        "dynamic frames without a partner are dropped)",
    )
    thresholds: PairingConfig = PairingConfig()
    rows: Literal["window", "all"] = Field(
        "window",
        description="which range-image rows become images: window = the autoencoder's network window; all = "
        "every beam (for a U-Net that sees all of them, dslr.models.UNetConfig.rows)",
    )


def read_json_object(path: Path, error: type[Exception] = InputError, name: str | None = None) -> dict:
    """A JSON file holding an object; `error` (a one-line message starting with `name`, default the path)
    when it cannot be read, is not UTF-8, not valid JSON or not an object."""
    name = str(path) if name is None else name
    try:
        content = json.loads(Path(path).read_text())
    except OSError as err:
        raise error(f"{name}: cannot read it ({err.strerror})") from None
    except UnicodeDecodeError:
        raise error(f"{name}: not valid JSON (not UTF-8 text)") from None
    except json.JSONDecodeError as err:
        raise error(f"{name}: not valid JSON ({err.msg}, line {err.lineno})") from None
    if not isinstance(content, dict):
        raise error(f"{name}: not a JSON object")
    return content


def range_config_for(sensor: str) -> RangeImageConfig:
    """The range-image geometry for a sensor preset (ring inference by elevation: SimTown rays are exact)."""
    try:
        return RangeImageConfig.for_sensor(sensor, ring_method="elevation")  # type: ignore[arg-type]
    except ValueError as err:
        raise InputError(str(err)) from None


def scan_image(points: np.ndarray, config: RangeImageConfig) -> tuple[np.ndarray, np.ndarray]:
    """A scan (N, 3) metres -> network image (3, R, C) float32 (normalised, holes filled) and mask (R, C)."""
    projection = project(points, None, config)
    grid, mask = network_window(projection.grid, projection.mask, config)
    return normalise(fill_holes(grid, mask), config), mask


def dynamic_cells(points: np.ndarray, labels: np.ndarray, config: RangeImageConfig) -> np.ndarray:
    """(R, C) bool: window cells holding at least one point of a movable or moving class."""
    moving = dynamic_mask(labels, "movable")
    if not moving.any():
        return np.zeros((config.window_rows, config.cols), dtype=bool)
    rings = infer_rings(points, config)
    # the cells of the dynamic points: a range image of the dynamic points alone
    dyn_config = config.model_copy(update={"min_points": 1})
    try:
        grid, mask = to_range_image(points[moving], rings[moving], dyn_config)
    except RangeImageError:  # all dynamic points out of range
        return np.zeros((config.window_rows, config.cols), dtype=bool)
    return network_window(grid, mask, config)[1]


@dataclass
class SequenceImages:
    """The frames of one sequence as network images; arrays are numpy, index k = frames[k]."""

    seq: str
    sensor: str
    frames: np.ndarray  # (N,) int frame indices
    dynamic: np.ndarray  # (N, 3, R, C) float32 network units
    static: np.ndarray  # (N, 3, R, C) float32 network units
    dynamic_valid: np.ndarray  # (N, R, C) bool occupied cells of the dynamic scan
    static_valid: np.ndarray  # (N, R, C) bool occupied cells of the static scan
    dynamic_mask: np.ndarray  # (N, R, C) bool dynamic cells
    version: str = "?"  # the generator and its version in metadata.json

    def __len__(self) -> int:
        return len(self.frames)


def _frame_list(seq_dir: Path, config: DataConfig) -> list[str]:
    scans = sorted(p.stem for p in (seq_dir / "velodyne").glob("*.bin"))
    if not scans:
        raise InputError(f"{seq_dir / 'velodyne'}: no .bin scans")
    scans = scans[:: config.stride]
    return scans[: config.max_frames] if config.max_frames else scans


def _cache_key(
    seq_dir: Path, metadata: dict, frames: list[str], ri: RangeImageConfig, config: DataConfig
) -> str:
    key = [CACHE_VERSION, str(seq_dir.resolve()), metadata, frames, ri.model_dump()]
    if config.pairing != "same-pose":
        key += [config.pairing, config.thresholds.model_dump()]
    text = json.dumps(key, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _static_partners(root: Path, seq: str, frames: list[str], config: DataConfig) -> dict:
    """Frame name -> a function reading its static partner's points (N, 3) in the dynamic sensor frame."""
    seq_dir = root / "sequences" / seq
    if config.pairing == "same-pose":
        return {
            name: (lambda name=name: read_bin(seq_dir / "velodyne_static" / f"{name}.bin")[0])
            for name in frames
        }
    static_seq = f"{seq}_static"
    dynamic_poses = read_lidar_poses(root, seq)
    static_poses = read_lidar_poses(root, static_seq)
    index = np.array([int(f) for f in frames])
    if index.max() >= len(dynamic_poses):
        raise InputError(f"{root / 'poses' / seq}.txt: {len(dynamic_poses)} poses for frame {index.max()}")
    matches = match_poses(dynamic_poses[index], static_poses, config.thresholds)
    static_dir = root / "sequences" / static_seq / "velodyne"
    return {
        frames[i]: (lambda j=j, pose=pose: transform_points(read_bin(static_dir / f"{j:06d}.bin")[0], pose))
        for i, j, pose in zip(matches.dynamic_index, matches.static_index, matches.relative_pose, strict=True)
    }


def load_sequence(root: Path, seq: str, config: DataConfig, cache_dir: Path | None = None) -> SequenceImages:
    """Range images of one SimTown sequence ROOT/sequences/SEQ (needs velodyne_static/ and labels/)."""
    seq_dir = Path(root) / "sequences" / seq
    if not seq_dir.is_dir():
        raise InputError(f"{seq_dir}: no such sequence directory")
    metadata = read_metadata(seq_dir) or {}
    sensor = config.sensor or sensor_preset(metadata, seq_dir / METADATA_FILE)
    version = f"{metadata.get('generator', '?')} {metadata.get('generator_version', '?')}"
    frames = _frame_list(seq_dir, config)
    ri = range_config_for(sensor)
    if config.rows == "all":
        ri = ri.all_rows()
    cache = None
    if cache_dir is not None:
        cache = Path(cache_dir) / f"{seq}-{_cache_key(seq_dir, metadata, frames, ri, config)}.npz"
        cached = _read_cache(cache, seq, sensor, version) if cache.exists() else None
        if cached is not None:
            return cached
    partners = _static_partners(Path(root), seq, frames, config)
    frames = [f for f in frames if f in partners]
    out: dict[str, list[np.ndarray]] = {k: [] for k in ("dynamic", "static", "dv", "sv", "dm")}
    for name in frames:
        points = read_bin(seq_dir / "velodyne" / f"{name}.bin")[0]
        static_points = partners[name]()
        labels = read_labels(seq_dir / "labels" / f"{name}.label", len(points))
        try:
            image, valid = scan_image(points, ri)
            static_image, static_valid = scan_image(static_points, ri)
        except RangeImageError as err:
            raise InputError(f"{seq_dir / 'velodyne' / name}.bin: {err}") from None
        values = (image, static_image, valid, static_valid, dynamic_cells(points, labels, ri))
        for key, value in zip(out, values, strict=True):
            out[key].append(value)
    images = SequenceImages(
        seq, sensor, np.array([int(f) for f in frames]), *(np.stack(v) for v in out.values()), version
    )
    if cache is not None:
        _save_cache(cache, images)
    return images


@dataclass
class LabelledImages:
    """The U-Net's images of real labelled scans (no static counterpart): images (N, 3, R, C) float32 network
    units of every beam, masks (N, R, C) bool their movable cells; index k = frames[k]."""

    seq: str
    frames: np.ndarray
    images: np.ndarray
    masks: np.ndarray

    def __len__(self) -> int:
        return len(self.frames)


def load_labelled_sequence(root: Path, seq: str, config: DataConfig) -> LabelledImages:
    """Every beam's range image and movable cells of the labelled scans ROOT/sequences/SEQ (velodyne/ and
    labels/, e.g. SemanticKITTI), each scan's rings inferred as the U-Net's inference infers them
    (dslr.infer.segment: scan order, else elevation), so training and use see the same images."""
    seq_dir = Path(root) / "sequences" / seq
    if not seq_dir.is_dir():
        raise InputError(f"{seq_dir}: no such sequence directory")
    if not (seq_dir / "labels").is_dir():
        raise InputError(f"{seq_dir / 'labels'}: no such folder (real training scans need their labels)")
    sensor = config.sensor or sensor_preset(read_metadata(seq_dir), seq_dir / METADATA_FILE)
    ri = RangeImageConfig.for_sensor(sensor).all_rows()  # type: ignore[arg-type]
    frames = _frame_list(seq_dir, config)
    images, masks = [], []
    for name in frames:
        points = read_bin(seq_dir / "velodyne" / f"{name}.bin")[0]
        labels = read_labels(seq_dir / "labels" / f"{name}.label", len(points))
        try:
            image, _ = scan_image(points, ri)
        except RangeImageError as err:
            raise InputError(f"{seq_dir / 'velodyne' / name}.bin: {err}") from None
        images.append(image)
        masks.append(dynamic_cells(points, labels, ri))
    return LabelledImages(seq, np.array([int(f) for f in frames]), np.stack(images), np.stack(masks))


def concat_sequences(sequences: list[SequenceImages]) -> SequenceImages:
    """The frames of several sequences as one (seq = their ids joined by '+'); all share one sensor."""
    if not sequences:
        raise InputError("no sequences given")
    if len({s.sensor for s in sequences}) > 1:
        raise InputError(f"sequences {', '.join(s.seq for s in sequences)} mix sensors")
    arrays = [
        np.concatenate([getattr(s, f) for s in sequences])
        for f in ("frames", "dynamic", "static", "dynamic_valid", "static_valid", "dynamic_mask")
    ]
    return SequenceImages("+".join(s.seq for s in sequences), sequences[0].sensor, *arrays)


def _read_cache(path: Path, seq: str, sensor: str, version: str) -> SequenceImages | None:
    """A cached sequence, or None (logged) when the file cannot be read: it is then recomputed."""
    try:
        with np.load(path) as z:
            return SequenceImages(
                seq,
                sensor,
                z["frames"],
                z["dynamic"].astype(np.float32),
                z["static"].astype(np.float32),
                z["dynamic_valid"],
                z["static_valid"],
                z["dynamic_mask"],
                version,
            )
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as err:
        _log.warning("%s: unreadable range-image cache file (%s); recomputing it", path, type(err).__name__)
        return None


def _save_cache(path: Path, images: SequenceImages) -> None:
    """Write the cache file atomically (never a half-written one); a failure is logged, not raised."""
    try:
        # the cache folder is ours to make (atomic_file need not create parents)
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_file(path) as tmp, open(tmp, "wb") as f:  # a file object: np.savez adds no suffix
            np.savez(
                f,
                frames=images.frames,
                dynamic=images.dynamic.astype(np.float16),
                static=images.static.astype(np.float16),
                dynamic_valid=images.dynamic_valid,
                static_valid=images.static_valid,
                dynamic_mask=images.dynamic_mask,
            )
    except OSError as err:
        _log.warning(
            "%s: cannot write the range-image cache (%s); going on without it", path, err.strerror or err
        )


@dataclass
class TrainingSet:
    """Paired training tensors: dynamic[k] and static[k] (N, 3, R, C) network units are one pair,
    dynamic_mask[k] (N, R, C) float its dynamic cells; target_dynamic (M, 3, R, C) unpaired target-domain
    dynamic scans for DSLR-UDA (or None); sources names the sequences; seg_dynamic (N, 3, R', C) and
    seg_mask (N, R', C) the U-Net's images and masks of the same frames when it sees other rows (or None:
    dynamic and dynamic_mask); real_images (K, 3, R', C) and real_masks (K, R', C) float real labelled scans
    for the U-Net (or None)."""

    dynamic: torch.Tensor
    static: torch.Tensor
    dynamic_mask: torch.Tensor
    target_dynamic: torch.Tensor | None = None
    sources: dict[str, list[str]] = field(default_factory=dict)
    seg_dynamic: torch.Tensor | None = None
    seg_mask: torch.Tensor | None = None
    real_images: torch.Tensor | None = None
    real_masks: torch.Tensor | None = None

    @classmethod
    def from_sequences(
        cls,
        train: list[SequenceImages],
        target: list[SequenceImages] | None = None,
        seg: list[SequenceImages] | None = None,
        real: list[LabelledImages] | None = None,
    ) -> TrainingSet:
        """Concatenate sequences' frames into one set (all must share the window size). `seg`: the U-Net's
        images of the same frames where it sees other rows than the autoencoder (DataConfig.rows); `real`:
        real labelled scans for the U-Net."""
        if not train:
            raise InputError("no training sequences given")
        target_images = torch.from_numpy(np.concatenate([t.dynamic for t in target])) if target else None
        return cls(
            dynamic=torch.from_numpy(np.concatenate([s.dynamic for s in train])),
            static=torch.from_numpy(np.concatenate([s.static for s in train])),
            dynamic_mask=torch.from_numpy(np.concatenate([s.dynamic_mask for s in train])).float(),
            target_dynamic=target_images,
            seg_dynamic=torch.from_numpy(np.concatenate([s.dynamic for s in seg])) if seg else None,
            seg_mask=torch.from_numpy(np.concatenate([s.dynamic_mask for s in seg])).float() if seg else None,
            real_images=torch.from_numpy(np.concatenate([r.images for r in real])) if real else None,
            real_masks=torch.from_numpy(np.concatenate([r.masks for r in real])).float() if real else None,
            sources={
                "train": [f"{s.seq} ({len(s)} frames, {s.version})" for s in train],
                "target": [f"{t.seq} ({len(t)} frames, {t.version})" for t in target or []],
                **({"real": [f"{r.seq} ({len(r)} frames)" for r in real]} if real else {}),
            },
        )

    def segmentation(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The U-Net's training images (N, 3, R, C) and dynamic-cell masks (N, R, C) float."""
        if self.seg_dynamic is not None and self.seg_mask is not None:
            return self.seg_dynamic, self.seg_mask
        return self.dynamic, self.dynamic_mask

    def real_segmentation(self) -> tuple[torch.Tensor, torch.Tensor] | None:
        """The real labelled images (K, 3, R, C) and movable-cell masks (K, R, C) float, or None."""
        if self.real_images is None or self.real_masks is None:
            return None
        return self.real_images, self.real_masks

    def describe(self) -> dict:
        """Sizes and sources, for logs and model cards."""
        seg_shape = {} if self.seg_dynamic is None else {"seg_image_shape": list(self.seg_dynamic.shape[1:])}
        return {
            "pairs": len(self.dynamic),
            "image_shape": list(self.dynamic.shape[1:]),
            **seg_shape,
            "dynamic_cell_fraction": round(float(self.dynamic_mask.mean()), 4),
            "target_scans": 0 if self.target_dynamic is None else len(self.target_dynamic),
            **self.sources,
        }
