"""A run's name and identity: the readable start of its folder's name, what the hash that ends it covers,
and the folder names of studies over runs."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from slameval.preprocess import Preprocessor
from slameval.single_run.config import RunConfig
from slameval.slam import SlamConfig


def run_name(
    preprocessor: Preprocessor,
    slam: SlamConfig,
    frames: int | None,
    motion_distorted: bool = False,
    static_scans: bool = False,
) -> str:
    """The readable start of the run directory's name (the config's hash follows it): preprocessor and
    options, '-static-scans' on the static counterparts, the odometry backend unless it is kiss-icp,
    '-odometry' without loop closure, '-no-deskew' / '-deskew' where deskewing differs from what the scans
    need (`motion_distorted`), '-first<N>'."""
    settings = preprocessor.settings()
    parts = [settings["name"], *(str(v) for k, v in settings.items() if k != "name")]
    if static_scans:
        parts.append("static-scans")
    if slam.odometry.backend != "kiss-icp":
        parts.append(slam.odometry.backend.replace(":", "."))
    if not slam.loops.enabled:
        parts.append("odometry")
    deskew = slam.odometry.data.deskew
    if deskew is not None and deskew != motion_distorted:
        parts.append("deskew" if deskew else "no-deskew")
    if frames is not None:
        parts.append(f"first{frames}")
    return "-".join(parts)


# The parts of config.json's "run" a run's folder name does not hash (run_identity): the sequence read
# (OUT/SEQ names it, and the traffic variants of one drive share a run name: a grid finds its cells' runs by
# it), the frames (the readable name says -first<N>), and what a finished run is recomputed for in its own
# folder (a new code revision; a new backend version, like the package versions). "map" is hashed apart.
UNHASHED_PARTS = ("sequence", "sequence_metadata", "frames", "revision", "odometry_backend", "map")
# The RunConfig fields run_identity does not hash as they are: config.json's "run" holds what the run uses of
# them (the preprocessor's settings, the chosen backend's parameters ...), or they change no number (where
# the run goes, whether to recompute, the thread count: the outputs are the same whatever it is). Every other
# field is hashed as it is, one added later included.
UNHASHED_FIELDS = {"seq", "data", "frames", "preprocess", "slam", "map", "returns", "out", "force", "threads"}


def run_identity(resolved: RunConfig, run_config: dict[str, Any]) -> dict[str, Any]:
    """What a run's folder name hashes (rundir.config_tag): what its numbers depend on, config.json's "run"
    (`run_config`) but UNHASHED_PARTS, the fields of `resolved` (the config with the sequence's defaults
    and absolute paths) but UNHASHED_FIELDS (the reader, topic, ground-truth file, Chamfer sample ...), and
    the map's settings whether the map is made or not (a run without one reuses the finished run that has
    it)."""
    identity = {key: value for key, value in run_config.items() if key not in UNHASHED_PARTS}
    map_settings = resolved.map.model_dump(mode="json", exclude={"enabled"})
    return identity | {
        "config": resolved.model_dump(mode="json", exclude=UNHASHED_FIELDS),
        "map": {**map_settings, "dynamic_classes": resolved.preprocess.dynamic_classes},
    }


def study_name(study: str, config: RunConfig, seeds: Sequence[int] | None) -> str:
    """The folder name of a study over runs of `config` (a sweep): STUDY[-BACKEND][-odometry][-firstN]
    [-seeds-K-...], BACKEND the odometry backend unless it is kiss-icp."""
    name = study
    if config.slam.odometry.backend != "kiss-icp":
        name += "-" + config.slam.odometry.backend.replace(":", ".")
    if not config.slam.loops.enabled:
        name += "-odometry"
    if config.frames is not None:
        name += f"-first{config.frames}"
    if seeds is not None:
        name += "-seeds-" + "-".join(map(str, seeds))
    return name
