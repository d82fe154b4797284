"""The data model: one LiDAR scan, the SemanticKITTI class table and the LiDAR presets a sequence names."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

# SemanticKITTI classes that can move (car, bicycle, bus, motorcycle, on-rails, truck, other-vehicle,
# person, bicyclist, motorcyclist) and the moving-object classes 252-259.
MOVABLE_CLASSES = frozenset({10, 11, 13, 15, 16, 18, 20, 30, 31, 32})
MOVING_CLASSES = frozenset(range(252, 260))

# The LiDAR presets a sequence's metadata.json may name: their beam geometry is simtown.lidar's, their
# range-image window dslr.range_image's, their shipped weights dslr.infer's.
SENSOR_PRESETS: tuple[str, ...] = ("hdl64", "vlp16")


def unknown_sensor(sensor: str) -> str:
    """The message for a sensor preset that is not one of SENSOR_PRESETS."""
    return f"unknown sensor preset {sensor!r} (known presets: {', '.join(SENSOR_PRESETS)})"


@dataclass(frozen=True)
class Scan:
    """One LiDAR scan in the sensor frame.

    points:    (N, 3) float32, metres, sensor frame.
    intensity: (N,) float32 reflectance in [0, 1].
    labels:    (N,) uint32 SemanticKITTI labels (low 16 bits class, high 16 bits instance) or None.
    times:     (N,) float64 per-point time within the sweep, normalised to [0, 1], or None.
    rings:     (N,) int16 beam index (0 = top beam) when the sensor model knows it, or None.
    """

    points: np.ndarray
    intensity: np.ndarray
    labels: np.ndarray | None = None
    times: np.ndarray | None = None
    rings: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def select(self, mask: np.ndarray | slice) -> Scan:
        """The scan restricted to the points `mask` selects: bool (N,), an index array or a slice."""
        index = mask
        if isinstance(mask, np.ndarray) and mask.dtype == bool:
            if mask.shape != (len(self),):
                raise IndexError(f"a boolean mask of shape {mask.shape} for a scan of {len(self)} points")
            # one index array taken from every field: a boolean mask is searched again per field, 3x slower
            index = np.flatnonzero(mask)

        def pick(values: np.ndarray | None) -> np.ndarray | None:
            if values is None:
                return None
            return np.take(values, index, axis=0) if index is not mask else values[mask]

        return replace(
            self,
            points=pick(self.points),
            intensity=pick(self.intensity),
            labels=pick(self.labels),
            times=pick(self.times),
            rings=pick(self.rings),
        )


def sweep_times(points: np.ndarray) -> np.ndarray:
    """Per-point time within the sweep, in [0, 1], of a spinning LiDAR, from each point's azimuth in the
    sensor frame, as KISS-ICP's KITTI-raw loader derives it: the sensor turns clockwise seen from above, from
    behind (azimuth +-180 deg, time 0) through the left (+y, 0.25), the front (+x, 0.5) and the right (0.75)
    round to behind again (1). KISS-ICP's deskewing moves every point to the pose at time 1."""
    return 0.5 * (1.0 - np.arctan2(points[:, 1], points[:, 0]) / np.pi)


def semantic_class(labels: np.ndarray) -> np.ndarray:
    """The class part (low 16 bits) of SemanticKITTI labels."""
    return (labels & 0xFFFF).astype(np.uint32)


def instance_id(labels: np.ndarray) -> np.ndarray:
    """The instance part (high 16 bits) of SemanticKITTI labels."""
    return (labels >> 16).astype(np.uint32)


def dynamic_mask(labels: np.ndarray, dynamic: str = "movable") -> np.ndarray:
    """Bool (N,) mask of dynamic points.

    dynamic="moving": only the moving classes 252-259.
    dynamic="movable": moving classes plus every movable class (parked cars count as dynamic), as the paper.
    """
    if dynamic not in _DYNAMIC_BY_CLASS:
        raise ValueError(f"dynamic must be 'moving' or 'movable', not {dynamic!r}")
    return _DYNAMIC_BY_CLASS[dynamic][semantic_class(labels)]


def _class_table(classes: frozenset[int]) -> np.ndarray:
    """(65536,) bool, True at `classes`: looked up by a label's class part, a fifth of np.isin's time."""
    table = np.zeros(0x10000, dtype=bool)
    table[list(classes)] = True
    table.flags.writeable = False
    return table


_DYNAMIC_BY_CLASS = {
    "moving": _class_table(MOVING_CLASSES),
    "movable": _class_table(MOVING_CLASSES | MOVABLE_CLASSES),
}
