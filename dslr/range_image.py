"""Points <-> range image: the 64 x 512 grid of the DSLR paper, its 40-row network window, and back.

Frames and units: points are (N, 3) metres in the sensor frame (x forward, y left, z up). A range image
`grid` is (rows, cols, 3) float32 metres holding the mean x, y, z of the points that fall in each cell, with a
bool `mask` (rows, cols) marking the cells that received at least one point.

- Rows are beams, row 0 = the top beam (highest elevation), the same convention as `Scan.rings`.
- Columns are azimuth bins of 360 / cols degrees: column c covers azimuth atan2(y, x) in
  [-pi + c * 2 pi / cols, -pi + (c + 1) * 2 pi / cols), so the column cols / 2 looks straight ahead (+x)
  and columns 0 and cols - 1 both look backwards.
- The network sees rows [window_start, window_start + window_rows): by default rows 17..56 of the 64 beams.
  The paper keeps 40 of the 64 rings to "discard the outer circles ... which contain the most noise and have
  least information" and defers to Caccia et al. (2019) for the details. Their published preprocessing
  orders KITTI rings from the lowest beam up, drops the 2 lowest rings and the top ring, then keeps rings
  5..44 of what remains: counted from the top beam that is rows 17..56. The 17 upper beams (elevation above
  about -4 deg on the HDL-64) are the outer circles of a top view: they reach 30-120 m, are the sparsest and
  noisiest and hit mostly far facades or nothing; the 7 lowest beams are the ground ring just around the car
  (Caccia et al. also mask points within 2.6 m). For the 16-beam VLP-16 the window is its 8 beams below the
  horizon (rows 8..15, -1 to -15 deg), for the same reason: with all 16 rows the autoencoders' error lay
  in the 8 beams above the horizon (facades and trees at 15-30 m, 87 % of the static cells' error; the
  beams below -4 deg were reconstructed as well as the HDL-64's window, docs/results/vlp16-window/).
- Network units (`normalise`): metres / max_range (the official code divides by 120 m), channels first
  (..., 3, rows, cols), so every coordinate of a point within max_range lies in [-1, 1].
- Holes (`fill_holes`): an empty cell takes the x, y, z of the nearest non-empty cell in the image (Euclidean
  distance in cell units, azimuth wrapping around). The official code fills holes by repeated 5 x 5
  max-pooling; that is defined on its polar (distance, z) channels, where taking the maximum distance means
  "use the background". On x, y, z channels a max-pool is sign-dependent (it drags holes towards +x, +y,
  +z), so we copy a measured point instead: done in one pass, it never creates a coordinate that no
  neighbour has, and filling a hole next to valid cells changes them not at all. The mask is kept so
  losses can ignore or down-weight filled cells.

Round trip on real data (KITTI 00 frames 0-5, HDL-64E, about 124k points -> about 30k occupied cells of
64 x 512, 95% of the window's cells occupied): rings by point order find 64 rings in every frame; the Chamfer
distance between the raw points and `to_points(to_range_image(...))` is 0.12-0.14 m^2
(`chamfer_distance(..., reduction="mean")`: the sum of both directions' mean squared nearest-neighbour
distances; 7,200-8,700 m^2 in the paper's summed convention). Median nearest-neighbour distances are
3.6 cm (raw -> cells) and 1.5 cm (cells -> raw); the mean of squares is dominated by cells that straddle a
depth edge, whose mean lands between foreground and background (at 1024 columns it falls to 0.06 m^2, at
2048 to 0.018).
tests/test_range_image.py checks these figures.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise
from typing import Literal

import numpy as np
from pydantic import BaseModel, Field, model_validator
from scipy import ndimage


class RangeImageError(ValueError):
    """A scan that cannot become a range image (too few points in range, mismatched arrays)."""


def hdl64_elevations_deg() -> tuple[float, ...]:
    """KITTI's HDL-64E beam elevations, degrees, top beam first: an upper block of 32 beams from +2 deg,
    1/3 deg apart (to -8.33), and a lower block of 32 from -8.83 to -24.8 deg (about 1/2 deg apart); the
    same angles as SimTown's hdl64 sensor."""
    upper = 2.0 - np.arange(32) / 3.0
    lower = np.linspace(-8.83, -24.8, 32)
    return tuple(round(float(a), 4) for a in np.r_[upper, lower])


class RangeImageConfig(BaseModel):
    """Geometry of the range image and of the network window. Defaults: a KITTI-like HDL-64 scan."""

    rows: int = Field(64, ge=1, description="beams (image rows); row 0 is the top beam")
    cols: int = Field(512, ge=8, description="azimuth bins (image columns), 360/cols degrees each")
    window_start: int = Field(17, ge=0, description="first row of the network window (0 = top beam)")
    window_rows: int = Field(40, ge=1, description="rows in the network window")
    max_range: float = Field(
        120.0, gt=0, description="metres; points farther are dropped; the normalisation scale"
    )
    min_range: float = Field(1.0, ge=0, description="metres; nearer points (the ego vehicle) are dropped")
    fov_up_deg: float = Field(2.0, description="top beam elevation, degrees (when beams are evenly spaced)")
    fov_down_deg: float = Field(-24.8, description="bottom beam elevation, degrees (when evenly spaced)")
    beam_elevations_deg: tuple[float, ...] | None = Field(
        default_factory=hdl64_elevations_deg,
        description="per-beam elevations, degrees, top beam first (default: KITTI's HDL-64E); "
        "None = `rows` beams evenly spaced from fov_up_deg to fov_down_deg",
    )
    ring_method: Literal["auto", "order", "elevation"] = Field(
        "auto",
        description="ring inference: 'order' (raw scan order, a ring per azimuth sweep), 'elevation' "
        "(nearest beam angle), 'auto' (order when it finds `rows` rings, else elevation)",
    )
    min_points: int = Field(100, ge=1, description="fewest in-range points a scan needs to make an image")

    @model_validator(mode="after")
    def _consistent(self) -> RangeImageConfig:
        if self.window_start + self.window_rows > self.rows:
            raise ValueError(
                f"window rows {self.window_start}..{self.window_start + self.window_rows - 1} "
                f"do not fit in {self.rows} rows"
            )
        if self.fov_up_deg <= self.fov_down_deg:
            raise ValueError(f"fov_up_deg {self.fov_up_deg} must exceed fov_down_deg {self.fov_down_deg}")
        if self.min_range >= self.max_range:
            raise ValueError(f"min_range {self.min_range} must be below max_range {self.max_range}")
        if self.beam_elevations_deg is not None:
            elev = np.asarray(self.beam_elevations_deg)
            if elev.size != self.rows or np.any(np.diff(elev) >= 0):
                raise ValueError(
                    f"beam_elevations_deg needs {self.rows} strictly decreasing angles (None: evenly spaced)"
                )
        return self

    @classmethod
    def for_sensor(cls, sensor: Literal["hdl64", "vlp16"], **overrides: object) -> RangeImageConfig:
        """The preset for a sensor: 'hdl64' (the defaults: KITTI's 64 beams, +2..-24.8 deg, 40-row window
        rows 17..56) or 'vlp16' (16 beams evenly spaced over +15..-15 deg, an 8-row window: rows 8..15, the
        beams below the horizon)."""
        presets: dict[str, dict[str, object]] = {
            "hdl64": {},
            "vlp16": {
                "rows": 16,
                "window_start": 8,
                "window_rows": 8,
                "fov_up_deg": 15.0,
                "fov_down_deg": -15.0,
                "beam_elevations_deg": None,
            },
        }
        if sensor not in presets:
            raise ValueError(f"unknown sensor {sensor!r}; choose one of {sorted(presets)}")
        return cls(**{**presets[sensor], **overrides})

    def all_rows(self) -> RangeImageConfig:
        """The same geometry with the network window spanning every beam (rows 0..rows-1)."""
        return self.model_copy(update={"window_start": 0, "window_rows": self.rows})

    def elevations_deg(self) -> np.ndarray:
        """(rows,) float64 beam elevations in degrees, top beam first."""
        if self.beam_elevations_deg is not None:
            return np.asarray(self.beam_elevations_deg, dtype=np.float64)
        return np.linspace(self.fov_up_deg, self.fov_down_deg, self.rows)


def _check_points(points: np.ndarray) -> np.ndarray:
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] < 3:
        raise RangeImageError(f"points must be (N, 3), got shape {points.shape}")
    return points[:, :3]


def rings_from_order(points: np.ndarray) -> np.ndarray:
    """(N,) int64 ring per point from the raw scan order, 0 = the first ring stored.

    A spinning LiDAR written beam by beam (KITTI's raw HDL-64 files) sweeps the azimuth once per ring; with
    the azimuth taken in [0, 2 pi) it grows through a ring and drops by more than pi where the next ring
    starts. KITTI stores the top beam first, so ring 0 is the top beam. Valid only for unfiltered,
    unshuffled scans: `infer_rings` checks the result.
    """
    pts = _check_points(points)
    return _rings_from_azimuth(np.arctan2(pts[:, 1], pts[:, 0]))


def _rings_from_azimuth(azimuth: np.ndarray) -> np.ndarray:
    """`rings_from_order` from each point's azimuth atan2(y, x) in radians."""
    starts = np.zeros(len(azimuth), dtype=np.int64)
    # atan2's [-pi, pi] into [0, 2 pi): np.mod's values (for |a| < 2 pi it adds 2 pi to a negative a), at a
    # third of its time (0.36 -> 0.14 ms on 64k points; the rings of 77 SimTown and KITTI scans identical)
    wrapped = np.where(azimuth < 0, azimuth + 2.0 * np.pi, azimuth)
    starts[1:] = np.diff(wrapped) < -np.pi
    return np.cumsum(starts)


def rings_from_elevation(points: np.ndarray, config: RangeImageConfig) -> np.ndarray:
    """(N,) int64 ring per point: the beam whose elevation angle is nearest the point's, 0 = top beam.

    Exact for a simulated sensor whose rays leave one origin at `config.elevations_deg()`; approximate on a
    real HDL-64, whose lasers sit at different heights and whose angles vary per unit.
    """
    pts = _check_points(points)
    elevation = np.degrees(np.arctan2(pts[:, 2], np.hypot(pts[:, 0], pts[:, 1])))
    beams = config.elevations_deg()
    if beams.size == 1:
        return np.zeros(len(pts), dtype=np.int64)
    midpoints = 0.5 * (beams[1:] + beams[:-1])
    # midpoints decrease; count how many lie above each elevation = the index of the nearest beam
    return np.searchsorted(-midpoints, -elevation, side="right").astype(np.int64)


def _order_is_plausible(points: np.ndarray, rings: np.ndarray, rows: int) -> bool:
    """True when point order gave exactly `rows` rings whose median elevations fall from top to bottom."""
    if len(rings) == 0 or rings[-1] + 1 != rows:
        return False
    # The medians of tan(elevation) = z / horizontal distance, then their arctangents: the median elevations
    # without an arctangent per point (arctan is monotonic; an even ring's middle pair averages in tangent
    # space, 3e-8 rad off on KITTI 00), half this check's time.
    radial = np.hypot(points[:, 0], points[:, 1])
    tangent = points[:, 2] / np.where(radial > 0, radial, np.inf)
    if not np.isfinite(tangent).all():  # a NaN median never falls: the check fails, as np.median's would
        return False
    bounds = np.searchsorted(rings, np.arange(rows + 1))  # order rings never decrease along the scan
    return bool(np.all(np.diff(np.arctan(_segment_medians(tangent, bounds))) < np.radians(0.3)))


def _segment_medians(values: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """np.median of each non-empty segment values[bounds[i]:bounds[i + 1]] (the mean of the middle pair for
    even lengths), each partitioned in place: np.median's own overhead per call is most of its time on the
    64 rings of a scan (0.5 ms here against 1.2 ms)."""
    medians = np.empty(len(bounds) - 1, dtype=values.dtype)
    for i, (start, stop) in enumerate(pairwise(bounds.tolist())):
        segment = values[start:stop].copy()
        low, high = (len(segment) - 1) // 2, len(segment) // 2
        segment.partition([low, high])
        medians[i] = (segment[low] + segment[high]) / 2
    return medians


def infer_rings(points: np.ndarray, config: RangeImageConfig) -> np.ndarray:
    """(N,) int64 beam index per point (0 = top beam) for scans that do not carry one.

    `config.ring_method`: 'order' uses `rings_from_order`, 'elevation' uses `rings_from_elevation`,
    'auto' takes the order result when it finds exactly `config.rows` rings with falling median elevation
    (real raw scans, e.g. KITTI: 64 rings found in each of kitti-00-head's frames) and elevation binning
    otherwise (simulated, filtered or shuffled scans).
    """
    pts = _check_points(points)
    return _infer_rings(pts, np.arctan2(pts[:, 1], pts[:, 0]), config)


def _infer_rings(points: np.ndarray, azimuth: np.ndarray, config: RangeImageConfig) -> np.ndarray:
    """`infer_rings` of (N, 3) points whose azimuths atan2(y, x) (N,) radians are known."""
    if config.ring_method == "elevation":
        return rings_from_elevation(points, config)
    rings = _rings_from_azimuth(azimuth)
    if config.ring_method == "order":
        if len(rings) and rings[-1] + 1 != config.rows:
            raise RangeImageError(
                f"point order gives {rings[-1] + 1} rings, expected {config.rows}; "
                "use ring_method 'elevation'"
            )
        return rings
    if _order_is_plausible(points, rings, config.rows):
        return rings
    return rings_from_elevation(points, config)


@dataclass(frozen=True)
class Projection:
    """A scan in the range image: grid (rows, cols, 3) float32 metres, the mean x, y, z of each cell's points
    (zeros where empty); mask (rows, cols) bool, True where a cell holds a point; rings (N,) int64 per
    point (0 = top beam); cell (N,) int64 per point, its flat cell index ring * cols + column, -1 for a
    point outside [min_range, max_range]. The grid is made from exactly these cells."""

    grid: np.ndarray
    mask: np.ndarray
    rings: np.ndarray
    cell: np.ndarray


def project(points: np.ndarray, rings: np.ndarray | None, config: RangeImageConfig) -> Projection:
    """Project points (N, 3) metres, sensor frame, into the range image, with each point's cell.

    rings: (N,) beam index, 0 = top beam (`Scan.rings`), or None to infer them (`infer_rings`). Points
    outside [min_range, max_range] metres are dropped. Azimuths and distances are computed once, in float64,
    for the rings, the grid and the cells alike. Raises RangeImageError when the arrays disagree, a ring is
    out of range, or fewer than `config.min_points` points are within range.
    """
    pts = _check_points(points)
    x, y, z = pts.T.astype(np.float64)  # one contiguous row per coordinate
    azimuth = np.arctan2(y, x)
    rings = _infer_rings(pts, azimuth, config) if rings is None else np.asarray(rings)
    if rings.shape != (len(pts),):
        raise RangeImageError(f"rings must be ({len(pts)},) for {len(pts)} points, got shape {rings.shape}")
    if len(rings) and (rings.min() < 0 or rings.max() >= config.rows):
        raise RangeImageError(f"rings span {rings.min()}..{rings.max()}, outside 0..{config.rows - 1}")
    distance = np.sqrt(x * x + y * y + z * z)
    keep = (distance >= config.min_range) & (distance <= config.max_range)
    if int(keep.sum()) < config.min_points:
        raise RangeImageError(
            f"scan has {int(keep.sum())} points within {config.min_range}-{config.max_range} m; "
            f"a range image needs at least {config.min_points}"
        )
    cols = np.floor((azimuth + np.pi) * (config.cols / (2.0 * np.pi))).astype(np.int64)
    np.clip(cols, 0, config.cols - 1, out=cols)
    size = config.rows * config.cols
    cell = rings.astype(np.int64) * config.cols + cols
    # points out of range go to one extra bin, dropped after counting: no copy of the kept points, and each
    # cell's sum adds the same values in the same order
    cell[~keep] = size
    counts = np.bincount(cell, minlength=size + 1)[:size]
    sums = np.stack([np.bincount(cell, weights=c, minlength=size + 1)[:size] for c in (x, y, z)], axis=1)
    mask = counts > 0
    grid = (sums / np.maximum(counts, 1)[:, None]).astype(np.float32)  # empty cells: 0 / 1
    cell[~keep] = -1
    return Projection(
        grid.reshape(config.rows, config.cols, 3), mask.reshape(config.rows, config.cols), rings, cell
    )


def to_range_image(
    points: np.ndarray, rings: np.ndarray, config: RangeImageConfig
) -> tuple[np.ndarray, np.ndarray]:
    """`project`'s grid (rows, cols, 3) float32 metres and mask (rows, cols) bool of points (N, 3) metres
    with rings (N,) (0 = top beam)."""
    projection = project(points, rings, config)
    return projection.grid, projection.mask


def to_points(grid: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(M, 3) float32 points of the cells where mask is True, row-major (top beam first), metres."""
    grid = np.asarray(grid)
    mask = np.asarray(mask, dtype=bool)
    if grid.shape[:-1] != mask.shape or grid.shape[-1] != 3:
        raise RangeImageError(f"grid {grid.shape} and mask {mask.shape} do not match")
    return grid[mask].astype(np.float32, copy=False)


def network_window(
    grid: np.ndarray, mask: np.ndarray, config: RangeImageConfig
) -> tuple[np.ndarray, np.ndarray]:
    """The rows the network sees: grid (window_rows, cols, 3) and mask (window_rows, cols), copies."""
    rows = slice(config.window_start, config.window_start + config.window_rows)
    return grid[rows].copy(), mask[rows].copy()


_SEAM_PAD = 16  # columns tiled across the azimuth seam for hole filling (more when a hole needs it)


def fill_holes(grid: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Grid (H, W, 3) with every empty cell set to the x, y, z of its nearest non-empty cell.

    Nearest is the Euclidean distance in cell units (rows and columns equal), with the azimuth wrapping
    around (column 0 neighbours column W - 1). Non-empty cells are unchanged. Raises RangeImageError when
    the mask has no non-empty cell.
    """
    grid = np.asarray(grid)
    mask = np.asarray(mask, dtype=bool)
    if grid.shape[:2] != mask.shape:
        raise RangeImageError(f"grid {grid.shape} and mask {mask.shape} do not match")
    if not mask.any():
        raise RangeImageError("range image has no occupied cell to fill holes from")
    width = mask.shape[1]
    # Tile a few columns of the other side onto each side so the nearest cell may lie across the azimuth
    # seam. A hole whose nearest cell is at most `pad` cells away cannot have a nearer one beyond the tiles,
    # and then the transform finds the cells (ties included) it finds with half an image tiled (checked on
    # 1,853 random masks of 2-40 x 16-512 cells, 2-99 % occupied); farther holes get the half image.
    for pad in dict.fromkeys((min(_SEAM_PAD, width // 2), width // 2)):
        padded = np.concatenate([mask[:, -pad:], mask, mask[:, :pad]], axis=1)
        distance, (rows, cols) = ndimage.distance_transform_edt(~padded, return_indices=True)
        if distance[:, pad : pad + width].max() <= pad:
            break
    flat = rows[:, pad : pad + width] * width + (cols[:, pad : pad + width] - pad) % width
    # one flat gather of whole cells (every trailing axis at once): faster than grid[rows, cols]
    cells = grid.reshape(mask.size, *grid.shape[2:])
    return np.take(cells, flat, axis=0).astype(np.float32, copy=False)


def normalise(grid: np.ndarray, config: RangeImageConfig) -> np.ndarray:
    """Metres (..., H, W, 3) -> network units (..., 3, H, W) float32: divided by max_range, channels first."""
    grid = np.asarray(grid, dtype=np.float32)
    return np.moveaxis(grid, -1, -3) / np.float32(config.max_range)


def denormalise(image: np.ndarray, config: RangeImageConfig) -> np.ndarray:
    """Network units (..., 3, H, W) -> metres (..., H, W, 3) float32; the inverse of `normalise`."""
    image = np.asarray(image, dtype=np.float32)
    return np.moveaxis(image, -3, -1) * np.float32(config.max_range)
