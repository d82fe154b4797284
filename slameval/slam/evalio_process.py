"""The process an evalio pipeline runs in (slameval.slam.evalio_pipelines starts it): it reads the set-up,
then answers each organised scan with the pipeline's pose, over two pipes.

It imports nothing of slameval (only numpy and evalio), so that it starts in about a second instead of the
package's many; run as `serve(read_fd, write_fd)` by runpy from the parent. The messages are plain
pickled values: ("setup", evalio pipeline class name, parameters, layout fields as a dict), then per scan
its stamp (the sweep's start, s) and its grid's raw bytes ((cells, 6) float32, GRID_FIELDS; not pickled: the
bytes go to evalio as they arrive), then None.
The answers: ("ready", None), ("pose", (4x4 float64 or None, seconds in add_lidar)), or ("error", one line).
"""

from __future__ import annotations

import signal
import sys
import time
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

# The organised scan's columns, one float32 each (evalio's PointCloud2 reader casts a float ring to its row).
GRID_FIELDS = ("x", "y", "z", "intensity", "t", "ring")
# The organised grid's empty cells lie at the origin; a pipeline's min_range of at least this keeps them out
# of its features (KISS-ICP's default min_range, 0, would take them for points).
EMPTY_CELL_RANGE = 0.1


def measurement(grid: bytes, stamp: float, rows: int, columns: int) -> Any:
    """The evalio LidarMeasurement of an organised scan, its grid's bytes (rows x columns x GRID_FIELDS,
    float32; its columns filled in from the row-major order)."""
    from evalio._cpp import helpers
    from evalio.types import Stamp

    size = np.dtype(np.float32).itemsize
    step = size * len(GRID_FIELDS)
    fields = [
        helpers.Field(name=name, datatype=helpers.DataType.FLOAT32, offset=i * size)
        for i, name in enumerate(GRID_FIELDS)
    ]
    meta = helpers.PointCloudMetadata(
        stamp=Stamp.from_sec(stamp),
        width=columns,
        height=rows,
        point_step=step,
        row_step=step * columns,
        is_bigendian=0,
        is_dense=0,
    )
    scan = helpers.pc2_to_evalio(meta, fields, grid)
    helpers.fill_col_row_major(scan)
    return scan


class Pipeline:
    """An evalio pipeline set up for a sensor layout (SensorLayout's fields as a dict)."""

    def __init__(self, pipeline: str, params: dict[str, Any], layout: dict[str, Any]) -> None:
        import evalio.pipelines
        from evalio.types import SE3, ImuParams, LidarParams

        self.rows, self.columns = int(layout["rows"]), int(layout["columns"])
        self.pipe = getattr(evalio.pipelines, pipeline)()
        unused = self.pipe.set_params(params)
        if unused:
            raise ValueError(f"evalio did not use the parameters {', '.join(sorted(unused))}")
        self.pipe.set_imu_params(ImuParams())
        self.pipe.set_lidar_params(
            LidarParams(
                num_rows=self.rows,
                num_columns=self.columns,
                min_range=max(float(layout["min_range"]), EMPTY_CELL_RANGE),
                max_range=float(layout["max_range"]),
                rate=float(layout["rate_hz"]),
            )
        )
        self.pipe.set_imu_T_lidar(SE3.identity())
        self.pipe.initialize()

    def register(self, grid: bytes, stamp: float) -> tuple[np.ndarray | None, float]:
        """The pose after the scan whose grid's bytes are `grid` (None: the pipeline gave none) and the
        seconds the pipeline's own add_lidar took (its time without slameval's conversion and transport)."""
        scan = measurement(grid, stamp, self.rows, self.columns)
        start = time.perf_counter()
        self.pipe.add_lidar(scan)
        seconds = time.perf_counter() - start
        estimates = self.pipe.saved_estimates()
        pose = None if not estimates else np.asarray(estimates[-1][1].to_mat(), dtype=np.float64)
        return pose, seconds


def serve(read_fd: int, write_fd: int) -> None:
    """Set the pipeline up from the first message, then answer each scan until None (module docstring)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    requests = Connection(read_fd, writable=False)
    answers = Connection(write_fd, readable=False)
    try:
        _, pipeline, params, layout = requests.recv()
        running = Pipeline(pipeline, params, layout)
        answers.send(("ready", None))
    except Exception as err:  # noqa: BLE001 - any set-up error goes back as its one line
        answers.send(("error", f"{type(err).__name__}: {err}"))
        return
    while True:
        try:
            stamp = requests.recv()
            if stamp is None:
                return
            grid = requests.recv_bytes()
        except EOFError:  # the parent is gone
            return
        try:
            answers.send(("pose", running.register(grid, stamp)))
        except Exception as err:  # noqa: BLE001
            answers.send(("error", f"{type(err).__name__}: {err}"))
            return


if __name__ == "__main__":
    serve(int(sys.argv[1]), int(sys.argv[2]))
