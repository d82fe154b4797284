"""LiDAR odometry: the configuration of every backend (slam.odometry), and KISS-ICP (package kiss-icp), the
default backend, one scan at a time."""

from __future__ import annotations

from typing import Any

import numpy as np
from kiss_icp.config import KISSConfig
from kiss_icp.config.config import (
    AdaptiveThresholdConfig,
    DataConfig,
    MappingConfig,
    RegistrationConfig,
)
from pydantic import BaseModel, Field, field_validator, model_validator

from scanio.scan import Scan, sweep_times
from slameval.slam.backend import OdometryBackend, check_backend_name
from slameval.slam.evalio_pipelines import (
    PARAMS,
    PIPELINES,
    CTICPParams,
    FORMParams,
    GenZICPParams,
    LOAMParams,
    MadICPParams,
)
from slameval.slam.external import ExternalConfig


# KISS-ICP's own config models declare no bounds: a negative range or voxel size would run the whole SLAM
# and fail (or score nonsense) at the end. These subclasses keep its fields and defaults, bounded.
class OdometryData(DataConfig):
    """KISS-ICP's DataConfig, bounded, with deskew also left open to the sequence."""

    max_range: float = Field(100.0, gt=0, description="Points farther from the sensor are dropped (m).")
    min_range: float = Field(
        0.0, ge=0, description="Points nearer to the sensor are dropped (m); below max_range."
    )

    deskew: bool | None = Field(  # type: ignore[assignment]
        None,
        description="Motion-compensate each scan (KISS-ICP's constant-velocity deskewing) with its per-point "
        "times, or with times from each point's azimuth when the scan has none (scanio.scan."
        "sweep_times, KISS-ICP's KITTI-raw convention). null: on for sequences whose metadata says the "
        "scans are motion-distorted (SimTown from version 7), off otherwise (KITTI odometry's scans come "
        "motion-compensated). A run that differs from the sequence's need is named ...-deskew / "
        "...-no-deskew.",
    )

    @model_validator(mode="after")
    def _ranges_ordered(self) -> OdometryData:
        if self.min_range >= self.max_range:
            raise ValueError(f"min_range ({self.min_range} m) must be below max_range ({self.max_range} m)")
        return self


class OdometryMapping(MappingConfig):
    """KISS-ICP's MappingConfig, bounded."""

    voxel_size: float | None = Field(
        None, gt=0, description="Voxel size of the local map (m). null: max_range / 100."
    )
    max_points_per_voxel: int = Field(20, ge=1, description="Points kept per voxel of the local map.")


class OdometryRegistration(RegistrationConfig):
    """KISS-ICP's RegistrationConfig, bounded."""

    max_num_iterations: int = Field(500, ge=1, description="ICP iterations per scan at most.")
    convergence_criterion: float = Field(
        0.0001, gt=0, description="ICP stops when its correction is smaller than this."
    )
    max_num_threads: int = Field(0, ge=0, description="Threads of KISS-ICP's registration (0: all cores).")


class OdometryAdaptiveThreshold(AdaptiveThresholdConfig):
    """KISS-ICP's AdaptiveThresholdConfig, bounded."""

    fixed_threshold: float | None = Field(
        None, gt=0, description="Correspondence distance threshold (m). null: adaptive."
    )
    initial_threshold: float = Field(
        2.0, gt=0, description="The adaptive threshold before the motion is known (m)."
    )
    min_motion_th: float = Field(
        0.1, ge=0, description="Motions below this do not update the adaptive threshold (m)."
    )


def _evalio_group(name: str) -> Any:
    return Field(
        default_factory=PARAMS[name],
        description=f"{name}'s parameters, as evalio's {PIPELINES[name]} pipeline names them (used when "
        f"backend is {name}).",
    )


class OdometryConfig(KISSConfig):
    """The odometry backend and its parameters. `backend` picks the system; KISS-ICP's own configuration
    tree (kiss_icp.config.KISSConfig: data, registration, mapping, adaptive_threshold; a kiss-icp YAML
    file's content fits here) is the default backend's, and data.min_range / max_range / deskew apply to
    every backend. Each evalio pipeline's parameters are a group of their own (genz_icp, mad_icp, ct_icp,
    loam, form), the external program's is `external`, an installed backend's go in `options`.

    KISS-ICP with two defaults of slameval's: data.deskew null, decided per sequence (OdometryData);
    registration.max_num_threads 1, so that two identical runs write identical bytes (0: all cores, whose
    sums come in varying order: poses differ at 1e-14 m run to run); KISS-ICP applies the first value a
    process uses to the whole process. mapping.voxel_size null: max_range / 100, as KISS-ICP's load_config
    chooses. out_dir is kiss_icp_pipeline's and unused here."""

    backend: str = Field(
        "kiss-icp",
        description="The odometry system: kiss-icp (package kiss-icp), genz-icp, mad-icp, ct-icp, loam, form "
        "(evalio's compiled pipelines), external (your own program: `external.command`), or the name of a "
        "backend an installed package offers under the entry point group slameval.odometry_backends.",
    )
    max_step_m: float = Field(
        10.0,
        gt=0,
        description="A backend whose pose moves more than this between two consecutive scans has diverged: "
        "the run stops, naming the backend and the frame (m; 10 m per scan is 360 km/h at 10 Hz).",
    )
    frame_timeout_s: float = Field(
        300.0,
        gt=0,
        description="An evalio pipeline that takes longer than this over one scan has hung: the run stops, "
        "naming it and the frame (s).",
    )
    genz_icp: GenZICPParams = _evalio_group("genz-icp")
    mad_icp: MadICPParams = _evalio_group("mad-icp")
    ct_icp: CTICPParams = _evalio_group("ct-icp")
    loam: LOAMParams = _evalio_group("loam")
    form: FORMParams = _evalio_group("form")
    external: ExternalConfig = Field(
        default_factory=ExternalConfig, description="Your own SLAM program (used when backend is external)."
    )
    options: dict[str, Any] = Field(
        default_factory=dict,
        description="The parameters of an installed backend (entry point group slameval.odometry_backends), "
        "checked by its own Params model.",
    )
    data: OdometryData = Field(default_factory=OdometryData)
    registration: OdometryRegistration = Field(
        default_factory=lambda: OdometryRegistration(max_num_threads=1)
    )
    mapping: OdometryMapping = Field(default_factory=OdometryMapping)
    adaptive_threshold: OdometryAdaptiveThreshold = Field(default_factory=OdometryAdaptiveThreshold)

    @field_validator("backend")
    @classmethod
    def _known_backend(cls, name: str) -> str:
        return check_backend_name(name)

    def backend_params(self) -> BaseModel | dict[str, Any] | None:
        """The parameter group of the chosen backend (None for kiss-icp, whose tree is the config itself)."""
        group = BACKEND_GROUPS.get(self.backend)
        if group is not None:
            return getattr(self, group)
        return None if self.backend == "kiss-icp" else self.options

    def active(self) -> dict[str, Any]:
        """The config as JSON with only the chosen backend's parameters: what a run depends on (the other
        backends' groups, and KISS-ICP's own tree for another backend, change nothing but the min / max range
        and deskewing in data)."""
        others = set(BACKEND_GROUPS.values()) | {"external", "options"}
        keep = BACKEND_GROUPS.get(self.backend, "options" if self.backend != "kiss-icp" else None)
        exclude: set[str] = others - {keep}
        if self.backend != "kiss-icp":
            exclude |= {"registration", "mapping", "adaptive_threshold", "out_dir"}
        dumped = self.model_dump(mode="json", exclude=exclude)
        if self.backend == "kiss-icp":
            dumped.pop("backend")  # the default: runs made before backends existed stay reusable
            for name in ("max_step_m", "frame_timeout_s"):
                dumped.pop(name)
        return dumped


# The backend name -> its parameter group in OdometryConfig.
BACKEND_GROUPS: dict[str, str] = {
    **{name: name.replace("-", "_") for name in PIPELINES},
    "external": "external",
}


def kiss_config(config: OdometryConfig, deskew: bool) -> KISSConfig:
    """The KISSConfig KissICP runs with: `config` with deskewing decided and the voxel size filled in (as
    load_config fills it)."""
    kiss = KISSConfig.model_validate(
        config.model_dump(include=set(KISSConfig.model_fields), exclude={"data": {"deskew"}})
    )
    kiss.data.deskew = deskew
    if kiss.mapping.voxel_size is None:
        kiss.mapping.voxel_size = kiss.data.max_range / 100.0
    return kiss


# The num_threads of this process's first KissICP: KISS-ICP sets TBB's thread limit once per process (a
# static tbb::global_control), so a later, different value would be silently ignored.
_process_threads: dict[str, int] = {}


class KissIcpOdometry(OdometryBackend):
    """KISS-ICP odometry (the default backend, in this process). Poses are 4x4 float64 LiDAR poses in the
    first scan's frame (pose 0 = identity).

    ValueError when `config.registration.max_num_threads` differs from the one this process's first
    KissIcpOdometry used."""

    name = "kiss-icp"

    def __init__(self, config: OdometryConfig) -> None:
        threads = config.registration.max_num_threads
        first = _process_threads.setdefault("num_threads", threads)
        if threads != first:
            raise ValueError(
                f"num_threads={threads}: KISS-ICP runs with num_threads={first} in this process "
                "(it keeps the first value a process uses); use a new process"
            )
        from kiss_icp.kiss_icp import KissICP  # its compiled core, imported by a run, not the config tree

        self.config = config
        self.deskew = bool(config.data.deskew)
        self._kiss = KissICP(kiss_config(config, self.deskew))
        self._no_times = np.empty(0, dtype=np.float64)

    @property
    def voxel_size(self) -> float:
        """The local-map voxel size in use (m)."""
        return float(self._kiss.config.mapping.voxel_size)

    def version(self) -> str:
        from importlib.metadata import version

        return f"kiss-icp {version('kiss-icp')}"

    def register(self, scan: Scan, stamp: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Register one scan (its stamp is not used: KISS-ICP models no time between scans).

        scan.points: (N, 3) metres, sensor frame. scan.times: (N,) per-point time in [0, 1] or None (then,
        when deskewing, from the azimuths). Returns the scan's pose (4x4 float64, sensor -> world, at the
        end of the sweep when deskewing) and the scan as registered: (M, 3) float64, sensor frame, deskewed
        when deskewing, cropped to [min_range, max_range].
        """
        points = np.asarray(scan.points, dtype=np.float64)
        if not self.deskew:
            stamps = self._no_times
        elif scan.times is None:
            stamps = sweep_times(points)
        else:
            stamps = np.asarray(scan.times, dtype=np.float64)
        frame, _ = self._kiss.register_frame(points, stamps)
        return self._kiss.last_pose.copy(), frame
