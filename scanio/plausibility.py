"""What a LiDAR scan can hold: every scan reader checks the points it read against this envelope, so that a
file read wrongly (a float64 .bin read as float32, a point cloud with a garbage body) is refused, naming the
file, instead of silently bending the trajectory."""

from __future__ import annotations

import numpy as np

from scanio.errors import InputError

# Scans are in the sensor frame, and no LiDAR returns from beyond about 600 m (Luminar Iris's maximum; an
# Ouster OS2's is 400 m, the HDL-64E's 120 m): a coordinate beyond 1 km is no return. A float64 .bin read as
# float32 puts about 40 % of its points at ~1e19 m; scans in map or UTM coordinates are km away.
MAX_COORDINATE_M = 1000.0
# Drivers report intensity as 0-1 (KITTI), 0-255 (Velodyne, Livox, Hesai) or 0-65535 (Ouster), never below 0;
# a float64 .bin read as float32 gives a quarter of its points negative intensity.
MAX_INTENSITY = 65535.0


def check_plausible(points: np.ndarray, intensity: np.ndarray, where: str) -> None:
    """InputError naming `where` unless every point (N, 3) lies within MAX_COORDINATE_M of the sensor along
    each axis and every intensity (N,) is in [0, MAX_INTENSITY]. Points and intensity must be finite."""
    if len(points) == 0:
        return
    # min / max first: 0.7 ms on a KITTI scan (125k points), the per-point test 25-37 ms (loaded 2 cores)
    if points.min() < -MAX_COORDINATE_M or points.max() > MAX_COORDINATE_M:
        far = np.flatnonzero(np.abs(points).max(axis=1) > MAX_COORDINATE_M)
        x, y, z = (float(v) for v in points[far[0]])
        raise InputError(
            f"{where}: {far.size} of {len(points)} points lie beyond {MAX_COORDINATE_M:g} m of the sensor "
            f"(first: {x:.4g} {y:.4g} {z:.4g}), which no LiDAR measures: not float32 x y z in the sensor "
            "frame (written as float64?), or a corrupt file"
        )
    if intensity.min() < 0 or intensity.max() > MAX_INTENSITY:
        bad = np.flatnonzero((intensity < 0) | (intensity > MAX_INTENSITY))
        raise InputError(
            f"{where}: {bad.size} of {len(points)} points have an intensity outside 0-{MAX_INTENSITY:g} "
            f"(first: {float(intensity[bad[0]]):.4g}), which no LiDAR reports: written as float64?, or a "
            "corrupt file"
        )
