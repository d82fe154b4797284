"""The vectorised range-image path against straightforward references written here, on real scans (SimTown
05 and KITTI 00): the same range image to the bit, the same ring decision, the same filled holes, the same
cell rays. The references loop over points or cells in plain Python, so they share no code with dslr."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from dslr.infer import window_image
from dslr.range_image import (
    RangeImageConfig,
    _segment_medians,
    fill_holes,
    infer_rings,
    network_window,
    rings_from_order,
    to_range_image,
)
from scanio.kitti import KittiSequence


def reference_range_image(
    points: np.ndarray, rings: np.ndarray, config: RangeImageConfig
) -> tuple[np.ndarray, np.ndarray]:
    """The range image by its definition, point by point: float64 sums of x, y, z per (ring, column) cell
    in point order, divided by the count, stored as float32."""
    sums: dict[tuple[int, int], list[float]] = {}
    for (x, y, z), ring in zip(points.astype(np.float64).tolist(), rings.tolist(), strict=True):
        distance = math.sqrt(x * x + y * y + z * z)
        if not config.min_range <= distance <= config.max_range:
            continue
        col = math.floor((math.atan2(y, x) + math.pi) * (config.cols / (2.0 * math.pi)))
        cell = sums.setdefault((ring, min(max(col, 0), config.cols - 1)), [0.0, 0.0, 0.0, 0])
        cell[0] += x
        cell[1] += y
        cell[2] += z
        cell[3] += 1
    grid = np.zeros((config.rows, config.cols, 3), dtype=np.float32)
    mask = np.zeros((config.rows, config.cols), dtype=bool)
    for (row, col), (sx, sy, sz, n) in sums.items():
        grid[row, col] = (sx / n, sy / n, sz / n)
        mask[row, col] = True
    return grid, mask


KITTI_HEAD = Path(__file__).resolve().parents[2] / "shared/data/kitti-00-head"


@pytest.fixture(scope="module")
def scans(simtown_root: Path) -> list[np.ndarray]:
    """Two SimTown 05 scans (64-beam sweeps whose rays meet column edges) and, when present, a KITTI one."""
    scans = [KittiSequence(simtown_root, "05")[i].points for i in (0, 17)]
    if (KITTI_HEAD / "sequences/00/velodyne").is_dir():
        scans.append(KittiSequence(KITTI_HEAD, "00")[3].points)
    return scans


def test_range_image_is_bit_identical_to_the_point_by_point_definition(scans: list[np.ndarray]) -> None:
    config = RangeImageConfig()
    for points in scans:
        rings = infer_rings(points, config)
        grid, mask = to_range_image(points, rings, config)
        want_grid, want_mask = reference_range_image(points, rings, config)
        np.testing.assert_array_equal(mask, want_mask)
        assert grid.dtype == np.float32 and grid.tobytes() == want_grid.tobytes()
        assert mask.sum() > 20_000


def test_ring_medians_are_numpy_medians(scans: list[np.ndarray]) -> None:
    for points in scans:
        rings = rings_from_order(points)
        elevation = np.arctan2(points[:, 2], np.hypot(points[:, 0], points[:, 1]))
        bounds = np.searchsorted(rings, np.arange(rings[-1] + 2))
        want = [np.median(elevation[rings == k]) for k in range(rings[-1] + 1)]
        np.testing.assert_array_equal(_segment_medians(elevation, bounds), want)
    # odd and even lengths, one element and ties (-0.0 and 0.0 compare equal)
    values = np.array([3.0, 1.0, 2.0, 5.0, 5.0, 4.0, -0.0, 0.0, 7.0], np.float32)
    bounds = np.array([0, 3, 6, 8, 9])
    np.testing.assert_array_equal(_segment_medians(values, bounds), [2.0, 5.0, 0.0, 7.0])


def test_holes_take_a_nearest_cell_the_same_as_with_the_image_tiled_around(scans: list[np.ndarray]) -> None:
    """Against the transform on the window tiled three times (every wrap-around neighbour present), and
    each filled value from an occupied cell at the smallest wrapped distance."""
    from scipy import ndimage

    config = RangeImageConfig()
    for points in scans:
        grid, mask = network_window(*to_range_image(points, infer_rings(points, config), config), config)
        width = mask.shape[1]
        _, (rows, cols) = ndimage.distance_transform_edt(~np.tile(mask, 3), return_indices=True)
        want = grid[rows[:, width : 2 * width], cols[:, width : 2 * width] % width]
        filled = fill_holes(grid, mask)
        np.testing.assert_array_equal(filled, want)
        occupied = np.argwhere(mask)
        for row, col in np.argwhere(~mask)[:: max(1, (~mask).sum() // 40)]:
            dcol = np.abs(occupied[:, 1] - col)
            squared = (occupied[:, 0] - row) ** 2 + np.minimum(dcol, width - dcol) ** 2
            nearest = occupied[squared == squared.min()]
            assert any(np.array_equal(filled[row, col], grid[r, c]) for r, c in nearest)


def test_cell_rays_are_the_mean_direction_of_the_cell_points(scans: list[np.ndarray]) -> None:
    config = RangeImageConfig()
    for points in scans[:2]:
        win = window_image(points, None, config)
        cells = np.flatnonzero(win.valid)[::97]
        rays = win.rays(cells)
        for k, cell in enumerate(cells.tolist()):
            inside = points[win.cell == cell].astype(np.float64)
            direction = (inside / np.linalg.norm(inside, axis=1, keepdims=True)).sum(axis=0)
            np.testing.assert_allclose(rays[:, k], direction / np.linalg.norm(direction), atol=1e-6)


def test_a_point_window_cell_is_the_cell_its_coordinates_were_averaged_into(scans: list[np.ndarray]) -> None:
    """SimTown's rays meet column edges, where a float32 and a float64 azimuth fall on different sides: the
    cell a point is masked by must be the one its x, y, z went into."""
    config = RangeImageConfig()
    for points in scans:
        win = window_image(points, None, config)
        inside = win.cell >= 0
        size = win.valid.size
        counts = np.bincount(win.cell[inside], minlength=size)
        np.testing.assert_array_equal(counts > 0, win.valid.ravel())
        want = network_window(*to_range_image(points, infer_rings(points, config), config), config)[0]
        for k in range(3):
            coordinate = points[inside, k].astype(np.float64)
            mean = np.bincount(win.cell[inside], weights=coordinate, minlength=size) / np.maximum(counts, 1)
            np.testing.assert_array_equal(mean.astype(np.float32), want[..., k].ravel())
