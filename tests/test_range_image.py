"""Range images: ring inference on real KITTI scans, projection, window, holes, normalisation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dslr.metrics import chamfer_distance, nearest_distances
from dslr.range_image import (
    RangeImageConfig,
    RangeImageError,
    denormalise,
    fill_holes,
    infer_rings,
    network_window,
    normalise,
    rings_from_elevation,
    rings_from_order,
    to_points,
    to_range_image,
)


def kitti_points(root: Path, frame: int) -> np.ndarray:
    """(N, 3) points of a real KITTI scan (the `kitti_head` fixture's root)."""
    path = root / "sequences" / "00" / "velodyne" / f"{frame:06d}.bin"
    return np.fromfile(path, dtype=np.float32).reshape(-1, 4)[:, :3]


def simulated_scan(config: RangeImageConfig, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Rays from one origin at the config's beam angles onto a cylinder of radius 20 m plus a ground plane
    at z = -1.7 m; returns points (beam by beam, each beam a full sweep starting at azimuth 0) and rings."""
    rng = np.random.default_rng(seed)
    per_beam = 2 * config.cols
    elevation = np.radians(np.repeat(config.elevations_deg(), per_beam))
    azimuth = np.tile(np.linspace(0.0, 2.0 * np.pi, per_beam, endpoint=False), config.rows)
    azimuth = azimuth + rng.uniform(0, 1e-3, azimuth.shape)
    direction = np.stack(
        [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)], axis=1
    )
    to_wall = 20.0 / np.cos(elevation)
    to_ground = np.where(direction[:, 2] < 0, -1.7 / np.minimum(direction[:, 2], -1e-9), np.inf)
    points = direction * np.minimum(to_wall, to_ground)[:, None]
    rings = np.repeat(np.arange(config.rows), per_beam)
    return points.astype(np.float32), rings


@pytest.mark.parametrize("frame", [0, 5])
def test_kitti_rings_from_point_order(kitti_head: Path, frame: int) -> None:
    points = kitti_points(kitti_head, frame)
    config = RangeImageConfig()
    rings = infer_rings(points, config)
    assert rings.max() + 1 == 64
    np.testing.assert_array_equal(rings, rings_from_order(points))
    elevation = np.degrees(np.arctan2(points[:, 2], np.hypot(points[:, 0], points[:, 1])))
    medians = np.array([np.median(elevation[rings == k]) for k in range(64)])
    assert np.all(np.diff(medians) < 0.3)  # top beam first, falling
    assert 1.5 < medians[0] < 3.5 and -25.5 < medians[-1] < -22.5


def test_kitti_round_trip_chamfer(kitti_head: Path) -> None:
    points = kitti_points(kitti_head, 0)
    config = RangeImageConfig()
    grid, mask = to_range_image(points, infer_rings(points, config), config)
    assert grid.shape == (64, 512, 3) and grid.dtype == np.float32 and mask.shape == (64, 512)
    assert 28_000 < mask.sum() < 32_000
    assert network_window(grid, mask, config)[1].mean() > 0.9
    cells = to_points(grid, mask)
    # measured 0.137 m^2 (mean convention); median NN distance 3.6 cm raw -> cells
    assert 0.08 < chamfer_distance(points, cells, reduction="mean") < 0.2
    assert np.median(nearest_distances(points, cells)) < 0.06


def test_shuffled_scan_falls_back_to_elevation() -> None:
    config = RangeImageConfig()
    points, rings = simulated_scan(config)
    np.testing.assert_array_equal(infer_rings(points, config), rings)  # ordered: by point order
    perm = np.random.default_rng(1).permutation(len(points))
    np.testing.assert_array_equal(infer_rings(points[perm], config), rings[perm])  # shuffled: by elevation
    np.testing.assert_array_equal(rings_from_elevation(points, config), rings)
    with pytest.raises(RangeImageError, match="rings, expected 64"):
        infer_rings(points[perm], config.model_copy(update={"ring_method": "order"}))


@pytest.mark.parametrize("sensor,rows,window", [("hdl64", 64, 40), ("vlp16", 16, 8)])
def test_shapes_per_sensor(sensor: str, rows: int, window: int) -> None:
    config = RangeImageConfig.for_sensor(sensor)
    points, rings = simulated_scan(config)
    grid, mask = to_range_image(points, rings, config)
    assert grid.shape == (rows, 512, 3) and mask.all()
    win, win_mask = network_window(grid, mask, config)
    assert win.shape == (window, 512, 3) and win_mask.shape == (window, 512)
    image = normalise(win, config)
    assert image.shape == (3, window, 512) and np.abs(image).max() <= 1.0


def test_cells_hold_the_mean_of_their_points() -> None:
    config = RangeImageConfig(
        rows=2, cols=8, window_start=0, window_rows=2, min_points=1, beam_elevations_deg=None
    )
    # two points in row 1 straight ahead (column 4), one in row 0 just behind (column 0)
    points = np.array([[10.0, 0.1, -1.0], [12.0, 0.3, -1.0], [-5.0, -0.01, 0.0]])
    grid, mask = to_range_image(points, np.array([1, 1, 0]), config)
    assert mask.sum() == 2 and mask[1, 4] and mask[0, 0]
    np.testing.assert_allclose(grid[1, 4], [11.0, 0.2, -1.0], rtol=1e-6)
    np.testing.assert_allclose(to_points(grid, mask), [[-5.0, -0.01, 0.0], [11.0, 0.2, -1.0]], rtol=1e-6)


def test_range_limits_and_too_few_points() -> None:
    config = RangeImageConfig(min_points=3)
    points = np.array([[0.5, 0, 0], [130.0, 0, 0], [10, 0, 0], [20, 0, 0], [30, 0, 0]], dtype=np.float32)
    grid, mask = to_range_image(points, np.zeros(5, int), config)
    assert mask.sum() == 1  # the three in-range points share one cell; 0.5 m and 130 m are dropped
    np.testing.assert_allclose(grid[mask], [[20.0, 0, 0]])
    message = "has 2 points within 1.0-120.0 m; a range image needs at least 3"
    with pytest.raises(RangeImageError, match=message):
        to_range_image(points[:4], np.zeros(4, int), config)
    with pytest.raises(RangeImageError, match="outside 0..63"):
        to_range_image(points, np.full(5, 64), config)
    with pytest.raises(RangeImageError, match="rings must be"):
        to_range_image(points, np.zeros(4, int), config)


def test_fill_holes_copies_nearest_cell_across_the_seam() -> None:
    grid = np.zeros((3, 8, 3), np.float32)
    mask = np.zeros((3, 8), bool)
    grid[1, 0], mask[1, 0] = (1.0, 2.0, 3.0), True
    grid[1, 4], mask[1, 4] = (7.0, 8.0, 9.0), True
    filled = fill_holes(grid, mask)
    np.testing.assert_array_equal(filled[mask], grid[mask])  # occupied cells unchanged
    np.testing.assert_array_equal(filled[1, 7], [1.0, 2.0, 3.0])  # column 7 neighbours column 0
    np.testing.assert_array_equal(filled[0, 5], [7.0, 8.0, 9.0])
    np.testing.assert_array_equal(filled[2, 1], [1.0, 2.0, 3.0])
    with pytest.raises(RangeImageError, match="no occupied cell"):
        fill_holes(grid, np.zeros((3, 8), bool))


def test_fill_holes_on_kitti_stays_on_the_surface(kitti_head: Path) -> None:
    points = kitti_points(kitti_head, 0)
    config = RangeImageConfig()
    grid, mask = to_range_image(points, infer_rings(points, config), config)
    win, win_mask = network_window(grid, mask, config)
    filled = fill_holes(win, win_mask)
    holes = ~win_mask
    assert holes.sum() > 100
    # a filled hole repeats a measured cell, so it lies (within float error) on the scanned cloud
    assert np.median(nearest_distances(filled[holes], points)) < 0.2


def test_normalise_round_trip_and_units() -> None:
    config = RangeImageConfig()
    grid = np.random.default_rng(0).uniform(-100, 100, (2, 40, 512, 3)).astype(np.float32)
    image = normalise(grid, config)
    assert image.shape == (2, 3, 40, 512) and image.dtype == np.float32
    np.testing.assert_allclose(image[1, 2, 5, 7], grid[1, 5, 7, 2] / 120.0, rtol=1e-6)
    np.testing.assert_allclose(denormalise(image, config), grid, rtol=1e-6, atol=1e-5)


def test_config_rejects_inconsistent_geometry() -> None:
    with pytest.raises(ValueError, match="do not fit"):
        RangeImageConfig(window_start=30, window_rows=40)
    with pytest.raises(ValueError, match="strictly decreasing"):
        RangeImageConfig(rows=2, window_start=0, window_rows=2, beam_elevations_deg=(1.0, 2.0))
    with pytest.raises(ValueError, match="unknown sensor"):
        RangeImageConfig.for_sensor("hdl32")  # type: ignore[arg-type]


@pytest.mark.parametrize("sensor", ["hdl64", "vlp16"])
def test_elevation_rings_are_exact_for_simtown_rays(sensor: str) -> None:
    from simtown.lidar import lidar_preset, ray_directions  # tests may use slameval; dslr may not

    lidar = lidar_preset(sensor)
    config = RangeImageConfig.for_sensor(sensor)  # type: ignore[arg-type]
    np.testing.assert_allclose(config.elevations_deg(), lidar.elevations_deg, atol=1e-3)
    directions, rings = ray_directions(lidar)
    ranges = np.random.default_rng(0).uniform(1.5, 100.0, len(directions))
    points = (directions * ranges[:, None]).astype(np.float32)
    np.testing.assert_array_equal(rings_from_elevation(points, config), rings)
    grid, mask = to_range_image(points, rings, config)
    assert grid.shape == (len(lidar.elevations_deg), 512, 3) and mask.all()
