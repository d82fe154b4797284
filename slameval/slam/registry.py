"""Building the odometry backend a config names: KISS-ICP, an evalio pipeline, the external program or an
installed one (entry point group slameval.odometry_backends)."""

from __future__ import annotations

import hashlib
import importlib
import inspect
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from scanio.datasets import ScanSequence
from scanio.errors import InputError
from slameval.slam.backend import OdometryBackend, SensorLayout, installed_backends
from slameval.slam.evalio_pipelines import PIPELINES, EvalioOdometry, pipeline_version
from slameval.slam.external import ExternalOdometry, command_version
from slameval.slam.odometry import KissIcpOdometry, OdometryConfig


def installed_backend(name: str) -> type[OdometryBackend]:
    """The class an installed package registered as backend `name`, or 'package.module:Class' imported from
    the Python path; InputError when it cannot be imported or is not an OdometryBackend."""
    if ":" in name:
        module, _, attribute = name.partition(":")
        try:
            backend = getattr(importlib.import_module(module), attribute)
        except (ImportError, AttributeError) as err:
            raise InputError(f"odometry backend {name!r}: {type(err).__name__}: {err}") from None
    else:
        backend = installed_backends()[name].load()
    if not (isinstance(backend, type) and issubclass(backend, OdometryBackend)):
        raise InputError(f"odometry backend {name!r} is not a subclass of slameval.slam.OdometryBackend")
    return backend


def make_odometry(config: OdometryConfig, layout: SensorLayout) -> OdometryBackend:
    """The backend `config.backend` names, set up for `layout`; config.data.deskew must be decided (not
    None). InputError for parameters an installed backend's Params model refuses."""
    deskew = bool(config.data.deskew)
    if config.backend == "kiss-icp":
        return KissIcpOdometry(config)
    if config.backend in PIPELINES:
        return EvalioOdometry(
            config.backend,
            config.backend_params(),  # type: ignore[arg-type]
            layout,
            deskew,
            config.max_step_m,
            config.frame_timeout_s,
        )
    if config.backend == "external":
        return ExternalOdometry(config.external, layout, config.max_step_m)
    backend = installed_backend(config.backend)
    try:
        params = None if backend.Params is None else backend.Params(**config.options)
    except ValidationError as err:
        problems = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in err.errors())
        raise InputError(f"slam.odometry.options for backend {config.backend!r}: {problems}") from None
    return backend(params, layout)  # type: ignore[call-arg]


# Azimuth bins of a sensor preset's organised scan when the sequence does not say (SimTown's metadata does):
# about KITTI's HDL-64E horizontal resolution (0.17 deg), a VLP-16's at 10 Hz (0.2 deg).
PRESET_ROWS_COLUMNS = {"hdl64": (64, 2048), "vlp16": (16, 1800)}


def sensor_layout(sequence: ScanSequence, config: OdometryConfig, rate_hz: float) -> SensorLayout:
    """The layout of `sequence`'s scans: beams, azimuth steps and rate from its metadata's sensor (SimTown
    writes them), else its sensor preset's at `rate_hz` (RunConfig.rate_hz); the range crop from
    config.data; motion-distorted as config.data.deskew decides (None: as the sequence says)."""
    sensor = (sequence.metadata or {}).get("sensor")
    sensor = sensor if isinstance(sensor, dict) else {}
    rows, columns = PRESET_ROWS_COLUMNS.get(sequence.sensor_preset, PRESET_ROWS_COLUMNS["hdl64"])
    deskew = config.data.deskew
    return SensorLayout(
        preset=sequence.sensor_preset,
        rows=int(sensor.get("beams", rows)),
        columns=int(sensor.get("azimuth_steps", columns)),
        rate_hz=float(sensor.get("rate_hz", rate_hz)),
        min_range=float(config.data.min_range),
        max_range=float(config.data.max_range),
        motion_distorted=sequence.motion_distorted if deskew is None else bool(deskew),
    )


def scan_stamps(sequence: ScanSequence, n: int, layout: SensorLayout) -> np.ndarray:
    """(n,) seconds: the sequence's scan times, else one sweep apart from 0."""
    if sequence.times is not None:
        return np.asarray(sequence.times[:n], dtype=np.float64)
    return np.arange(n, dtype=np.float64) * layout.sweep_s


def backend_version(config: OdometryConfig) -> str:
    """The version of the backend `config.backend` names, without setting it up: the package's (evalio's and
    its pipeline's), a hash of the external program's command and file, of a package.module:Class
    backend's module file, or an installed backend's distribution version."""
    if config.backend == "kiss-icp":
        return f"kiss-icp {version('kiss-icp')}"
    if config.backend in PIPELINES:
        return pipeline_version(config.backend)
    if config.backend == "external":
        return command_version(config.external.command)
    if ":" in config.backend:  # its module's source: an edited backend is not taken for the same one
        source = inspect.getsourcefile(installed_backend(config.backend)) or ""
        return f"{config.backend} {hashlib.sha256(Path(source).read_bytes()).hexdigest()[:12]}"
    entry = installed_backends()[config.backend]
    try:
        distribution = entry.dist.name if entry.dist is not None else entry.module
        return f"{distribution} {version(distribution)}"
    except PackageNotFoundError:
        return f"{entry.value} (no distribution version)"
