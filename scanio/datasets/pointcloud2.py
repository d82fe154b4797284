"""Points and intensity out of a sensor_msgs/PointCloud2 message, by its layout: `fields` (name, offset,
datatype), `point_step`, `row_step`, `width` x `height` and `is_bigendian`. Coordinates are in the message's
frame (the LiDAR's), metres; intensity is kept as stored (KITTI's is in [0, 1], most drivers' 0-255)."""

from __future__ import annotations

from typing import Any

import numpy as np

from scanio.errors import InputError

# sensor_msgs/PointField datatype constants -> numpy type codes (byte order added per message).
POINT_FIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
COORDINATES = ("x", "y", "z")
INTENSITY = "intensity"


def point_layout(msg: Any, where: str) -> np.dtype:
    """The numpy record type of one point of `msg` (x, y, z and intensity when present, at their offsets,
    itemsize point_step); InputError naming `where` for a message without x, y, z or of unknown types."""
    fields = {field.name: field for field in msg.fields}
    missing = [name for name in COORDINATES if name not in fields]
    if missing:
        raise InputError(
            f"{where}: PointCloud2 without field {', '.join(missing)} (fields: {', '.join(fields)})"
        )
    names = [*COORDINATES, *([INTENSITY] if INTENSITY in fields else [])]
    unknown = [name for name in names if fields[name].datatype not in POINT_FIELD_TYPES]
    if unknown:
        raise InputError(
            f"{where}: PointCloud2 field {unknown[0]} has unknown datatype {fields[unknown[0]].datatype}"
        )
    order = ">" if msg.is_bigendian else "<"
    try:
        return np.dtype(
            {
                "names": names,
                "formats": [order + POINT_FIELD_TYPES[fields[name].datatype] for name in names],
                "offsets": [fields[name].offset for name in names],
                "itemsize": msg.point_step,
            }
        )
    except ValueError:
        raise InputError(f"{where}: PointCloud2 fields do not fit in point_step {msg.point_step}") from None


def decode_points(msg: Any, where: str) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 3) float32 and intensity (N,) float32 (0 without an intensity field) of a PointCloud2
    message, N = width * height, rows of row_step bytes; InputError naming `where` when data is short."""
    layout = point_layout(msg, where)
    data = np.asarray(msg.data, dtype=np.uint8)
    row_bytes = msg.width * msg.point_step
    if msg.row_step < row_bytes or data.size < msg.height * msg.row_step:
        raise InputError(
            f"{where}: PointCloud2 data of {data.size} bytes is short of {msg.height} rows of {msg.row_step} "
            f"bytes ({msg.width} points of {msg.point_step} bytes each)"
        )
    rows = data[: msg.height * msg.row_step].reshape(msg.height, msg.row_step)[:, :row_bytes]
    cloud = np.frombuffer(np.ascontiguousarray(rows), dtype=layout)
    points = np.stack([cloud[name] for name in COORDINATES], axis=1).astype(np.float32)
    if INTENSITY in layout.names:
        intensity = cloud[INTENSITY].astype(np.float32)
    else:
        intensity = np.zeros(len(cloud), dtype=np.float32)
    return points, intensity
