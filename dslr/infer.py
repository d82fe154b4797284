"""Inference with trained DSLR networks: load weights, reconstruct a scan's static counterpart, segment it.

Weights files are what `dslr train` writes per stage (`<stage>.pt`) and what ships in dslr/weights/ (the
64-beam hdl64 networks) and dslr/weights/vlp16/ (the 16-beam ones):
``{"models": {role: dslr.models state}, "meta": {...}}``, read with ``torch.load(..., weights_only=True)``.
`MODELS` names the shipped ones; `shipped_weights_dir(sensor)` says where a sensor's are. Scans are (N, 3)
float32 metres in the sensor frame; outputs too.

- `reconstruct(points)`: DSLR. The scan's network window (rows 17..56 of 64 for hdl64, all 16 for vlp16) is
  reconstructed by the autoencoder; the output holds one point per window cell the input occupied (the
  reconstruction's x, y, z there), plus, with `outer_rows`, the input's own points of the rows outside the
  window.
- `segment(points)`: the U-Net's dynamic mask per input point (points outside the rows it sees, the network
  window or every beam, its config's `rows`: False).
- `reconstruct_seg(points)`: DSLR-Seg, the paper's composition in the range image:
  mask * reconstruction + (1 - mask) * input, mask = the U-Net's (or a given per-point mask's) cells; it
  returns the per-point mask with the points.

`on_rays` (default True): a reconstructed cell's point is put on the mean ray of the input points in that cell
(the cell's centre ray where it has none) at the range the network gives, instead of the decoder's own
x, y, z, which blurs directions between neighbouring cells (docs/results/why-the-defaults/).
`on_rays=False` gives the paper's network output.
"""

from __future__ import annotations

import functools
import pickle
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from dslr.lqi import LQIError, lqi_from_state
from dslr.models import model_from_state
from dslr.packed import packed_for_inference
from dslr.range_image import (
    Projection,
    RangeImageConfig,
    denormalise,
    fill_holes,
    network_window,
    normalise,
    project,
)
from scanio.scan import SENSOR_PRESETS, unknown_sensor

WEIGHTS_DIR = Path(__file__).parent / "weights"
# shipped model name -> (file in WEIGHTS_DIR, role of the network in it)
MODELS: dict[str, tuple[str, str]] = {
    "dslr": ("dslr.pt", "autoencoder"),
    "dslr++": ("dslr_pp.pt", "autoencoder"),
    "dslr-uda": ("dslr_uda.pt", "autoencoder"),
    "chcp-ae": ("chcp_ae.pt", "autoencoder"),
    "disc-ae": ("disc.pt", "autoencoder"),
    "disc": ("disc.pt", "discriminator"),
    "seg": ("seg.pt", "unet"),
    "lqi": ("lqi.pt", "lqi"),
}
STAGE_FILES: dict[str, str] = {
    "adv": "dslr.pt",
    "dslr++": "dslr_pp.pt",
    "uda": "dslr_uda.pt",
    "chcp-ae": "chcp_ae.pt",
    "disc": "disc.pt",
    "seg": "seg.pt",
    "lqi": "lqi.pt",
}


class WeightsError(ValueError):
    """A weights file that is missing, unreadable (e.g. truncated) or made for another network."""


def shipped_weights_dir(sensor: str = "hdl64") -> Path:
    """The folder of the shipped weights for a sensor preset: dslr/weights/ for hdl64 (KITTI's 64 beams, the
    paper's 40 x 512 window), dslr/weights/<sensor>/ for any other (vlp16: 8 x 512, its beams below the
    horizon). Raises WeightsError naming the preset for an unknown one."""
    if sensor not in SENSOR_PRESETS:
        raise WeightsError(unknown_sensor(sensor))
    return WEIGHTS_DIR if sensor == "hdl64" else WEIGHTS_DIR / sensor


def weights_path(name: str, weights: Path | None = None, sensor: str = "hdl64") -> Path:
    """The file holding model `name` (a key of MODELS): `weights` when given, else the shipped file for the
    sensor preset."""
    if name not in MODELS:
        raise WeightsError(f"unknown model {name!r}; known: {', '.join(MODELS)}")
    return Path(weights) if weights is not None else shipped_weights_dir(sensor) / MODELS[name][0]


def _load_failure(err: Exception) -> str:
    """What a torch.load(weights_only=True) failure means, in words."""
    text = str(err)
    if isinstance(err, pickle.UnpicklingError) and text.startswith("Weights only load failed"):
        found = re.search(r"GLOBAL \S+", text)  # the object the pickle asks for, e.g. GLOBAL posix.system
        if found:
            return (
                f"refused: it asks for a Python object ({found.group(0)}), not only tensors; weights files "
                "are read with weights_only=True, which never runs code"
            )
        return "not a torch weights file (a pickle that the safe weights_only loader cannot read)"
    return f"not a readable weights file, truncated or corrupt ({type(err).__name__})"


def read_weights(path: Path) -> dict:
    """The dict a weights or checkpoint file holds, read with torch.load(weights_only=True), so nothing in the
    file can run code. Raises WeightsError naming the file when it is missing, unreadable, truncated, not a
    torch file, or holds anything but tensors and plain values."""
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"{path}: weights file not found")
    try:
        file = path.open("rb")  # opened here: an OSError from torch.load below means a damaged file
    except OSError as err:
        raise WeightsError(f"{path}: cannot read it ({err.strerror})") from None
    with file, warnings.catch_warnings():
        # torch warns (two lines) about a foreign pickle protocol before failing; the error says enough
        warnings.simplefilter("ignore")
        try:
            state = torch.load(file, map_location="cpu", weights_only=True)
        # torch raises UnpicklingError, RuntimeError, OSError, EOFError, KeyError ... for damaged files
        except Exception as err:
            raise WeightsError(f"{path}: {_load_failure(err)}") from None
    if not isinstance(state, dict):
        raise WeightsError(f"{path}: holds a {type(state).__name__}, not a dict of networks")
    return state


def network_from_weights(state: dict, role: str, path: Path) -> nn.Module:
    """Network `role` (autoencoder, discriminator, unet, lqi) of a weights file's dict (`read_weights`), in
    eval mode. Raises WeightsError naming `path` when the file has no such network or it does not fit."""
    models = state.get("models")
    if not isinstance(models, dict) or role not in models:
        found = ", ".join(map(str, models)) if isinstance(models, dict) else "none"
        raise WeightsError(f"{path}: holds no {role} network (found: {found})")
    try:
        net = lqi_from_state(models[role]) if role == "lqi" else model_from_state(models[role])
    except (KeyError, TypeError, ValueError, RuntimeError, LQIError) as err:
        raise WeightsError(
            f"{path}: the {role} weights do not fit the architecture ({str(err).splitlines()[0]})"
        ) from None
    return net.eval()


@functools.lru_cache(maxsize=16)
def _load(path: Path, role: str, mtime: float, packed: bool) -> nn.Module:
    network = network_from_weights(read_weights(path), role, path)
    return packed_for_inference(network) if packed else network


def load_model(
    name: str, weights: Path | None = None, sensor: str = "hdl64", packed: bool = True
) -> nn.Module:
    """Network `name` (see MODELS) in eval mode from `weights` or the sensor's shipped file, cached per file.
    `packed`: an autoencoder as a copy whose convolutions run prepacked (dslr.packed), for inference only;
    False: the eager torch network (to time against, or to re-estimate its batch norms on a copy). Raises
    WeightsError naming the file when it is missing, truncated, corrupt or of another architecture, and
    naming the preset for an unknown sensor."""
    path = weights_path(name, weights, sensor)
    mtime = path.stat().st_mtime if path.exists() else 0.0
    role = MODELS[name][1]
    # only autoencoders are packed: another network is one cached eager copy whatever `packed` says
    return _load(path.resolve(), role, mtime, packed and role == "autoencoder")


@dataclass
class WindowImage:
    """A scan in the network window: image (1, 3, R, C) network units (holes filled), occupancy (R, C),
    and each point's window cell (N,) as a flat index, -1 for points outside the window or range."""

    image: torch.Tensor
    valid: np.ndarray
    cell: np.ndarray
    points: np.ndarray  # (N, 3) float32 metres, the projected scan
    config: RangeImageConfig

    def rays(self, cells: np.ndarray) -> np.ndarray:
        """(3, K) float32 unit direction of each of `cells` (K,) flat window indices: the mean direction of
        its points, else its centre ray. Only the points in those cells are read: a DSLR-Seg output needs
        the rays of its dynamic cells alone."""
        size = self.valid.size
        wanted = np.zeros(size + 1, dtype=bool)  # the last entry stands for cell -1, never wanted
        wanted[cells] = True
        picked = wanted[self.cell]
        points, cell = self.points[picked], self.cell[picked]
        directions = points / np.maximum(np.linalg.norm(points, axis=1), 1e-9)[:, None]
        total = np.stack(
            [np.bincount(cell, weights=directions[:, k], minlength=size)[cells] for k in range(3)], 1
        )
        length = np.linalg.norm(total, axis=1, keepdims=True)
        centre = _centre_rays(
            self.config.elevations_deg().tobytes(), self.config.window_start, *self.valid.shape
        )
        rays = np.where(length > 0, total / np.maximum(length, 1e-12), centre[cells])
        return np.ascontiguousarray(rays.T, dtype=np.float32)

    def on_rays(self, output: torch.Tensor, cells: np.ndarray) -> torch.Tensor:
        """Network output (1, 3, R, C) with the point of each of `cells` (flat window indices) moved onto the
        cell's ray at the same range: a return in a cell lies on the rays of that cell's beams, whatever the
        decoder's blur. The other cells keep the network's x, y, z."""
        moved = output.numpy().copy()
        flat = moved.reshape(3, -1)
        picked = flat[:, cells]
        flat[:, cells] = self.rays(cells) * np.sqrt(
            picked[0] * picked[0] + picked[1] * picked[1] + picked[2] * picked[2]
        )
        return torch.from_numpy(moved)

    def point_mask(self, cells: np.ndarray) -> np.ndarray:
        """(N,) bool per point from a (R * C,) bool per window cell (points outside the window: False)."""
        return np.where(self.cell >= 0, cells[np.maximum(self.cell, 0)], False)

    def cell_mask(self, points: np.ndarray) -> np.ndarray:
        """(R * C,) bool per window cell: True where a point with `points` (N,) bool True falls."""
        cells = np.zeros(self.valid.size, dtype=bool)
        cells[self.cell[(self.cell >= 0) & np.asarray(points, bool)]] = True
        return cells


def window_image(points: np.ndarray, rings: np.ndarray | None, config: RangeImageConfig) -> WindowImage:
    """Project a scan (N, 3) metres (rings (N,) 0 = top beam, or None to infer them) into the network window.
    Each point's window cell is the cell its x, y, z were averaged into. Raises
    dslr.range_image.RangeImageError for a scan with too few points."""
    points = _scan_points(points)
    return _window(points, project(points, rings, config), config)


def _scan_points(points: np.ndarray) -> np.ndarray:
    """(N, 3) float32 metres: the x, y, z columns of a scan."""
    return np.asarray(points, dtype=np.float32)[:, :3]


def _window(points: np.ndarray, projection: Projection, config: RangeImageConfig) -> WindowImage:
    """The network window of `config` cut from a scan's projection (any window of the same sensor: the
    projection does not depend on it); points (N, 3) float32 metres, the projected scan."""
    grid, mask = network_window(projection.grid, projection.mask, config)
    image = torch.from_numpy(normalise(fill_holes(grid, mask), config)).unsqueeze(0)
    first = config.window_start * config.cols
    inside = (projection.cell >= first) & (projection.cell < first + config.window_rows * config.cols)
    cell = np.where(inside, projection.cell - first, -1)
    return WindowImage(image, mask, cell, points, config)


@functools.lru_cache(maxsize=4)
def _centre_rays(elevations_deg: bytes, window_start: int, rows: int, cols: int) -> np.ndarray:
    """(rows * cols, 3) float64 unit centre ray of each window cell: its beam's elevation (`elevations_deg`,
    float64 bytes of all beams, top first), its column's middle azimuth."""
    elevation = np.deg2rad(np.frombuffer(elevations_deg)[window_start : window_start + rows])
    azimuth = (np.arange(cols) + 0.5) * (2 * np.pi / cols) - np.pi
    el, az = np.meshgrid(elevation, azimuth, indexing="ij")
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1).reshape(-1, 3)


def _check_fits(model: nn.Module, image: torch.Tensor) -> None:
    rows, cols = model.config.rows, model.config.cols
    if image.shape[-2:] != (rows, cols):
        raise WeightsError(
            f"the weights expect {rows} x {cols} range images; this sensor's window is "
            f"{image.shape[-2]} x {image.shape[-1]} (train weights for it with `dslr train`)"
        )


def reconstruct_image(model: nn.Module, image: torch.Tensor) -> torch.Tensor:
    """An autoencoder's output for images (B, 3, R, C) in network units, without gradients."""
    _check_fits(model, image)
    with torch.inference_mode():
        return model(image)


def _reconstruction(model: nn.Module, win: WindowImage, on_rays: np.ndarray | None) -> torch.Tensor:
    """The autoencoder's output for one window image, with the point of each cell in `on_rays` (flat window
    indices: the cells the caller outputs) on the cell's ray; None: the network's x, y, z everywhere."""
    output = reconstruct_image(model, win.image)
    return output if on_rays is None else win.on_rays(output, on_rays)


def segment_image(unet: nn.Module, image: torch.Tensor, threshold: float | None = None) -> torch.Tensor:
    """(B, R, C) bool dynamic cells of images (B, 3, R, C): U-Net probability above `threshold` (None: the
    U-Net's own, UNetConfig.threshold). Images whose
    rows or columns its down-samplings do not divide are padded at the bottom and right by repeating the
    last row or column (e.g. the 40-row window for a 4-level U-Net of every beam), and cropped back."""
    rows, cols = image.shape[-2:]
    size = 2**unet.config.levels
    pad_rows, pad_cols = -rows % size, -cols % size
    with torch.inference_mode():
        if pad_rows or pad_cols:
            image = torch.nn.functional.pad(image, (0, pad_cols, 0, pad_rows), mode="replicate")
        cut = unet.config.threshold if threshold is None else threshold
        return torch.sigmoid(unet(image))[..., :rows, :cols] > cut


def compose(reconstruction: torch.Tensor, image: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """DSLR-Seg: mask * reconstruction + (1 - mask) * input, images (B, 3, R, C), mask (B, R, C)."""
    m = mask.unsqueeze(1).to(image.dtype)
    return m * reconstruction + (1 - m) * image


def _points_out(
    output: torch.Tensor, win: WindowImage, points: np.ndarray, config: RangeImageConfig, outer_rows: bool
) -> np.ndarray:
    # the occupied cells of each channel (contiguous rows), then metres: denormalise's product, on fewer cells
    channels = output[0].numpy().reshape(3, -1)
    recon = (channels[:, win.valid.ravel()] * np.float32(config.max_range)).T
    if not outer_rows:
        return np.ascontiguousarray(recon)
    return np.concatenate([recon, np.asarray(points, np.float32)[win.cell < 0, :3]])


def reconstruct(
    points: np.ndarray,
    rings: np.ndarray | None = None,
    sensor: str = "hdl64",
    weights: Path | None = None,
    outer_rows: bool = False,
    model: str = "dslr",
    on_rays: bool = True,
) -> np.ndarray:
    """DSLR: the static reconstruction (M, 3) float32 metres of a dynamic scan (N, 3) metres, sensor frame.
    `model` picks the autoencoder (dslr, dslr++, dslr-uda, chcp-ae); the module docstring: which points."""
    config = RangeImageConfig.for_sensor(sensor)  # type: ignore[arg-type]
    win = window_image(points, rings, config)
    cells = np.flatnonzero(win.valid) if on_rays else None
    output = _reconstruction(load_model(model, weights, sensor), win, cells)
    return _points_out(output, win, points, config, outer_rows)


def segment(
    points: np.ndarray,
    rings: np.ndarray | None = None,
    sensor: str = "hdl64",
    weights: Path | None = None,
    threshold: float | None = None,
) -> np.ndarray:
    """(N,) bool: True for points the U-Net calls dynamic (probability above `threshold`, None: the U-Net's
    own) (outside the rows it sees, its config's `rows`:
    False)."""
    unet = load_model("seg", weights, sensor)
    config = RangeImageConfig.for_sensor(sensor)  # type: ignore[arg-type]
    points = _scan_points(points)
    return _segmented_points(unet, points, project(points, rings, config), config, None, threshold)


def _segmented_points(
    unet: nn.Module,
    points: np.ndarray,
    projection: Projection,
    config: RangeImageConfig,
    win: WindowImage | None,
    threshold: float | None = None,
) -> np.ndarray:
    """The U-Net's (N,) bool mask per point of a scan (N, 3) float32 metres and its projection: on `win`
    (the scan in `config`'s network window, when given) if the U-Net sees those rows, else on the window of
    the rows it sees."""
    if unet.config.rows == "all" and config.window_rows != config.rows:
        config, win = config.all_rows(), None
    if win is None:
        win = _window(points, projection, config)
    return win.point_mask(segment_image(unet, win.image, threshold)[0].numpy().ravel())


def reconstruct_seg(
    points: np.ndarray,
    rings: np.ndarray | None = None,
    sensor: str = "hdl64",
    dynamic: np.ndarray | None = None,
    weights: Path | None = None,
    seg_weights: Path | None = None,
    outer_rows: bool = False,
    on_rays: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """DSLR-Seg: (dynamic (N,) bool per input point, the output (M, 3) float32 metres: the reconstruction in
    the dynamic cells, the input elsewhere). The cells come from `dynamic` (N,) bool per point (from labels:
    GT-Seg) or, when None, the U-Net (Model-Seg; returned as its mask). One range-image projection."""
    config, win, dynamic, cells, recon = _seg_and_reconstruction(
        points, rings, sensor, dynamic, weights, seg_weights, on_rays
    )
    mask = torch.from_numpy(cells.reshape(1, config.window_rows, config.cols))
    return dynamic, _points_out(compose(recon, win.image, mask), win, points, config, outer_rows)


def inpaint_dynamic(
    points: np.ndarray,
    rings: np.ndarray | None = None,
    sensor: str = "hdl64",
    dynamic: np.ndarray | None = None,
    weights: Path | None = None,
    seg_weights: Path | None = None,
    on_rays: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Full-resolution DSLR-Seg, the parts: (dynamic (N,) bool per input point, added (M, 3) float32 metres).

    `dynamic` is the given per-point mask (GT-Seg) or, when None, the U-Net's (Model-Seg; points outside the
    rows it sees count as static). `added` is the DSLR reconstruction at the window cells that hold a dynamic
    point. The caller keeps every static input point as it is and adds `added`: no resolution is lost outside
    the dynamic regions; a dynamic point outside the network window is dropped (nothing reconstructs it).
    One range-image projection.
    """
    config, _, dynamic, cells, recon = _seg_and_reconstruction(
        points, rings, sensor, dynamic, weights, seg_weights, on_rays
    )
    grid = denormalise(recon[0].numpy(), config).reshape(-1, 3)
    return dynamic, grid[cells].astype(np.float32)


def _seg_and_reconstruction(
    points: np.ndarray,
    rings: np.ndarray | None,
    sensor: str,
    dynamic: np.ndarray | None,
    weights: Path | None,
    seg_weights: Path | None,
    on_rays: bool,
) -> tuple[RangeImageConfig, WindowImage, np.ndarray, np.ndarray, torch.Tensor]:
    """What both DSLR-Seg compositions need from one projection: the window, the dynamic mask (N,) bool per
    point (`dynamic` as given, or the U-Net's; points outside the rows it sees: static), the dynamic cells
    (R * C,) bool (those holding a dynamic point) and the reconstruction, on rays in those cells alone (the
    only ones either composition takes from it)."""
    config = RangeImageConfig.for_sensor(sensor)  # type: ignore[arg-type]
    points = _scan_points(points)
    projection = project(points, rings, config)
    win = _window(points, projection, config)
    if dynamic is None:
        unet = load_model("seg", seg_weights, sensor)
        dynamic = _segmented_points(unet, points, projection, config, win)
    dynamic = np.asarray(dynamic, dtype=bool)
    cells = win.cell_mask(dynamic)
    recon = _reconstruction(
        load_model("dslr", weights, sensor), win, np.flatnonzero(cells) if on_rays else None
    )
    return config, win, dynamic, cells, recon
