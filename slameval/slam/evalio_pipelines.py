"""LiDAR odometry through evalio's compiled pipelines (package evalio): GenZ-ICP, MAD-ICP, CT-ICP, LOAM, FORM.

Each pipeline's parameters are a pydantic model made from the pipeline's own `default_params()`, so the
config tree holds exactly the names evalio uses (slam.odometry.loam.num_local_map_scans), refuses others, and
`slameval config dump` lists them. slameval's defaults differ from evalio's in three ways: one thread
(num_threads, ls_num_threads: evalio's 0 / 8 use every core, whose sums come in varying order, so runs would
not repeat), MAD-ICP's `realtime` off (on, it skips work by the wall clock: two runs of the same 40 scans
ended 7.3 m apart here), and `deskew` null, decided per sequence like KISS-ICP's.

A scan is handed over as evalio expects one (evalio.types.LidarMeasurement): a dense row-major grid of
`rows` x `columns` cells, a point's row its beam (Scan.rings, else inferred from the point order as the
range image does, dslr.range_image.infer_rings), its column its azimuth counter-clockwise from +x, empty
cells at the origin; the stamp at the start of the sweep and each point's time after it (seconds), from
Scan.times or the azimuth (scanio.scan.sweep_times) for a motion-distorted sequence, 0 otherwise.
Deskewing is the pipeline's own. CT-ICP is continuous-time and normalises the point times by their span, so
on instantaneous scans (every time 0) its default `motion_compensation` is NONE (CONTINUOUS divides by zero).
CT-ICP gives each scan's pose at the start of its sweep; slameval's poses are at the end (the ground truth's
convention), so on a sweep scan k's pose is taken from scan k + 1's start, the last one's extrapolated.

The pipeline runs in a child process (evalio itself runs each in one): a crash in native code ends the run
with one line naming the pipeline and the frame instead of taking slameval down, and a frame that takes
longer than `frame_timeout_s` ends it too, never a hang.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, create_model

from scanio.scan import Scan, sweep_times
from slameval.slam import evalio_process
from slameval.slam.backend import BackendFailure, OdometryBackend, SensorLayout, check_pose, cropped
from slameval.slam.evalio_process import GRID_FIELDS

# slameval's backend name -> evalio's pipeline class name
PIPELINES = {
    "genz-icp": "GenZICP",
    "mad-icp": "MadICP",
    "ct-icp": "CTICP",
    "loam": "LOAM",
    "form": "FORM",
}
# Where slameval's default differs from evalio's, and why (the module docstring).
_DEFAULTS: dict[str, dict[str, Any]] = {
    "mad-icp": {"num_threads": 1, "realtime": False},
    "form": {"num_threads": 1},
    "ct-icp": {"ls_num_threads": 1, "motion_compensation": None},
}
# The parameters whose null means "decided per sequence" (deskewing).
_PER_SEQUENCE = {"deskew", "motion_compensation"}


def _pipeline_class(name: str) -> Any:
    import evalio.pipelines

    return getattr(evalio.pipelines, PIPELINES[name])


def _params_model(name: str) -> type[BaseModel]:
    pipeline = _pipeline_class(name)
    fields: dict[str, Any] = {}
    for key, evalio_default in sorted(pipeline.default_params().items()):
        default = _DEFAULTS.get(name, {}).get(key, evalio_default)
        kind: Any = type(evalio_default)
        help_text = f"evalio's {pipeline.name()} parameter {key} (evalio's default: {evalio_default!r})."
        if key in _PER_SEQUENCE:
            kind = kind | None
            default = None
            help_text += (
                " null: decided per sequence (on for a motion-distorted sequence; CT-ICP: CONTINUOUS "
                "there, NONE on instantaneous scans)."
            )
        # evalio declares no bounds; a size, distance, count or threshold it sets positive is never
        # negative (those it sets to 0 or -1 may mean off or unlimited, and are left open)
        positive = type(evalio_default) in (int, float) and evalio_default > 0
        fields[key] = (kind, Field(default, ge=0 if positive else None, description=help_text))
    title = f"{PIPELINES[name]}Params"
    return create_model(title, __config__=ConfigDict(extra="forbid"), __module__=__name__, **fields)


PARAMS: dict[str, type[BaseModel]] = {name: _params_model(name) for name in PIPELINES}
# Module attributes under the models' own names, so that configs holding them pickle (grid workers).
GenZICPParams = PARAMS["genz-icp"]
MadICPParams = PARAMS["mad-icp"]
CTICPParams = PARAMS["ct-icp"]
LOAMParams = PARAMS["loam"]
FORMParams = PARAMS["form"]


def pipeline_version(name: str) -> str:
    """'evalio X / <pipeline> Y': the versions of evalio and of the pipeline it wraps."""
    import evalio

    return f"evalio {evalio.__version__} / {_pipeline_class(name).name()} {_pipeline_class(name).version()}"


def pipeline_params(name: str, params: BaseModel, deskew: bool) -> dict[str, bool | int | float | str]:
    """The parameters handed to evalio's set_params: `params` with the per-sequence ones decided."""
    values = params.model_dump()
    if "deskew" in values and values["deskew"] is None:
        values["deskew"] = deskew
    if "motion_compensation" in values and values["motion_compensation"] is None:
        values["motion_compensation"] = "CONTINUOUS" if deskew else "NONE"
    return values


def organised_scan(
    points: np.ndarray, intensity: np.ndarray, rows: np.ndarray, times_s: np.ndarray, layout: SensorLayout
) -> np.ndarray:
    """The scan as a dense row-major grid: (rows x columns, 6) float32, the columns GRID_FIELDS (x, y, z in
    metres, intensity, t in seconds after the sweep's start, ring = the cell's row). Each point's column is
    its azimuth counter-clockwise from +x in 1 / columns turns; where two points fall in one cell the first
    is kept; empty cells are at the origin."""
    cells_total = layout.rows * layout.columns
    grid = np.zeros((cells_total, len(GRID_FIELDS)), dtype=np.float32)
    grid[:, 5] = np.repeat(np.arange(layout.rows, dtype=np.float32), layout.columns)
    azimuth = np.arctan2(points[:, 1], points[:, 0])
    columns = np.rint(azimuth * (layout.columns / (2 * np.pi))).astype(np.int64) % layout.columns
    inside = np.flatnonzero((rows >= 0) & (rows < layout.rows))[::-1]  # reversed: the first point wins
    # each cell's point by one integer scatter, then one gather per field in cell order (3x faster here than
    # scattering the (N, 3) coordinates themselves)
    source = np.full(cells_total, -1, dtype=np.int64)
    source[rows[inside].astype(np.int64) * layout.columns + columns[inside]] = inside
    filled = source >= 0
    chosen = source[filled]
    grid[:, :3][filled] = np.take(points, chosen, axis=0)
    grid[filled, 3] = np.take(intensity, chosen)
    grid[filled, 4] = np.take(times_s, chosen)
    return grid


class EvalioOdometry(OdometryBackend):
    """One of evalio's LiDAR-only pipelines (PIPELINES), run in a child process; its poses are the
    pipeline's, in its world frame."""

    pipelines: ClassVar[dict[str, str]] = PIPELINES

    def __init__(
        self,
        name: str,
        params: BaseModel,
        layout: SensorLayout,
        deskew: bool,
        max_step_m: float,
        frame_timeout_s: float,
    ) -> None:
        from dslr.range_image import RangeImageConfig

        self.name = name  # type: ignore[misc]
        self.layout = layout
        self.deskew = deskew
        self.max_step_m = max_step_m
        self.frame_timeout_s = frame_timeout_s
        self.params = pipeline_params(name, params, deskew)
        self._rings = RangeImageConfig.for_sensor(layout.preset).all_rows()
        self.pipeline_seconds = 0.0  # in the pipeline's own add_lidar, over every scan so far
        # CT-ICP reports each scan's pose at the start of its sweep (evalio's stamp), slameval's scans are at
        # its end: on a sweep, scan k's pose is the start of scan k + 1's
        self.pose_at_sweep_start = name == "ct-icp"
        self._held: tuple[np.ndarray, np.ndarray] | None = None
        self._in_flight: np.ndarray | None = None  # the cropped points of the scan the pipeline works on
        self._before_last: np.ndarray | None = None
        self._previous: np.ndarray | None = None
        self._frame = 0
        # A fresh interpreter, not multiprocessing's spawn: that one reruns the caller's __main__ module
        child_reads, to_child = os.pipe()
        from_child, child_writes = os.pipe()
        # the child's module by path: importing it through the package would import all of slameval
        script = Path(evalio_process.__file__)
        command = f"import runpy; runpy.run_path({str(script)!r}, run_name='__main__')"
        self._process = subprocess.Popen(
            [sys.executable, "-c", command, str(child_reads), str(child_writes)],
            pass_fds=(child_reads, child_writes),
        )
        os.close(child_reads)
        os.close(child_writes)
        self._requests = Connection(to_child, readable=False)
        self._connection = Connection(from_child, writable=False)
        self._requests.send(("setup", PIPELINES[name], self.params, dataclasses.asdict(layout)))
        self._answer("setting up")

    def version(self) -> str:
        return pipeline_version(self.name)

    def _answer(self, doing: str) -> Any:
        where = f"{self.name}: {doing}"
        if not self._connection.poll(self.frame_timeout_s):
            self.close()
            raise BackendFailure(
                f"{where}: no answer in {self.frame_timeout_s:g} s (slam.odometry.frame_timeout_s); stopped"
            )
        try:
            kind, value = self._connection.recv()
        except (EOFError, ConnectionError):
            try:
                code = self._process.wait(5)
            except subprocess.TimeoutExpired:
                code = None
            cause = (
                f"killed by signal {signal.Signals(-code).name}"
                if code is not None and code < 0
                else f"exit code {code}"
            )
            raise BackendFailure(f"{where}: the pipeline crashed in native code ({cause})") from None
        if kind == "error":
            self.close()
            raise BackendFailure(f"{where}: {value}")
        return value

    def register(self, scan: Scan, stamp: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Hands the scan to the pipeline and returns the previous scan's pose (None for the first): the
        pipeline registers scan k while the caller reads, cleans and loop-checks scan k + 1, and this process
        builds its grid; finish() collects the last."""
        from dslr.range_image import infer_rings

        points = np.asarray(scan.points, dtype=np.float32)
        rings = scan.rings if scan.rings is not None else infer_rings(points, self._rings)
        if self.layout.motion_distorted:
            times = sweep_times(points) if scan.times is None else np.asarray(scan.times)
            times_s = times * self.layout.sweep_s
        else:
            times_s = np.zeros(len(points))
        grid = organised_scan(points, scan.intensity, np.asarray(rings), times_s, self.layout)
        frame = cropped(points, self.layout.min_range, self.layout.max_range)
        previous = self._collect() if self._in_flight is not None else None
        try:
            self._requests.send(float(stamp) - self.layout.sweep_s)
            self._requests.send_bytes(grid)
        except (BrokenPipeError, OSError):
            pass  # the child is gone: _answer says why
        self._in_flight = frame
        return previous

    def _collect(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The pipeline's answer for the scan in flight: (its pose, its cropped points), or None while the
        poses lag a sweep (pose_at_sweep_start)."""
        pose, seconds = self._answer(f"frame {self._frame}")
        self.pipeline_seconds += seconds
        if pose is None:
            raise BackendFailure(f"{self.name}: no pose for frame {self._frame}")
        check_pose(self.name, self._frame, pose, self._previous, self.max_step_m)
        self._previous = pose
        self._frame += 1
        registered, self._in_flight = (pose, self._in_flight), None
        if not self.pose_at_sweep_start:
            return registered
        # the sweep's start is the previous sweep's end: this pose is the previous scan's
        held, self._held = self._held, registered
        self._before_last = None if held is None else held[0]
        return None if held is None else (pose, held[1])

    def finish(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """The scan still in flight, and then, when the poses lag a sweep (pose_at_sweep_start), the last
        scan's: its start pose moved on by the last scan-to-scan motion (constant velocity)."""
        if self._in_flight is not None:
            registered = self._collect()
            if registered is not None:
                yield registered
        if self._held is None:
            return
        pose, points = self._held
        if self._before_last is None:
            yield pose, points
            return
        yield pose @ (np.linalg.inv(self._before_last) @ pose), points

    def close(self) -> None:
        if self._process.poll() is None:
            try:
                self._requests.send(None)
            except (BrokenPipeError, OSError):
                pass
            try:
                self._process.wait(5)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()
        self._requests.close()
        self._connection.close()
