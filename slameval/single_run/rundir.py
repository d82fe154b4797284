"""Run directories: everything one `slameval run` produced, published atomically.

    OUT/SEQ/NAME/
        config.json            what the numbers depend on ("run"), the config tree that repeats the run
                               ("config", a `slameval run --config` file) and the package versions
        metrics.json           scores of the SLAM and odometry-only trajectories (or why there are none)
        NAME_poses_kitti.txt   SLAM poses, KITTI format, camera frame (single_run.trajectory_files)
        NAME_poses_kitti_lidar.txt   SLAM poses, KITTI format, LiDAR frame
        NAME_poses_tum.txt     SLAM poses, TUM format, LiDAR frame
        NAME_odometry_kitti.txt, ..._kitti_lidar.txt, ..._tum.txt   odometry-only poses, the same formats
        NAME_gt_kitti.txt, ...     the ground truth of the scored frames, same formats (when it exists)
        loop_closures.csv      every verified closure candidate, accepted or not, with its ground-truth error
        trajectory.png         top view of the SLAM trajectory as scored (SE(3)-aligned, coloured by its APE)
                               over the ground truth, with odometry and the loop closures (frame ids)
        ape.zip, rpe.zip       evo's result files of the SLAM poses (what `evo_ape ... --save_results` and
                               `evo_rpe ... --save_results` write; `evo_res */ape.zip` compares runs), when
                               the sequence has ground-truth poses
        map.ply                the cleaned map: preprocessed scans, voxelised, in the SLAM poses' world frame
                               (slameval.scoring.cleaned_map)
        ape-distance.png       APE of SLAM and odometry along the distance travelled (when scored)
        kitti-segments.png     KITTI's translation / rotation errors per segment length (when scored, and
                               the drive is longer than 100 m: metrics.json's figures_left_out says so)

NAME is readable, preprocessor and options (detect-delete-gt-movable-odometry-first100), then a hash of
everything else the numbers depend on (`config_tag` of slameval.single_run.naming.run_identity: the SLAM,
map and returns settings, the data root, a plugin preprocessor's source, every other config field ...):
detect-delete-gt-movable-odometry-first100-3f9c0a12. Runs of different configs never share a folder.

A run is written into OUT/SEQ/.NAME.partial-*/ and renamed to OUT/SEQ/NAME only when complete, under
OUT/SEQ/NAME's lock (scanio.atomic_files.staged_dir): concurrent runs of one NAME take turns, and an
interrupted run leaves only a .partial folder, which the next run of the same name removes. A
finished run is reused only when it holds every file above but the last two figures (`run_files`; those are
drawn when a reused run lacks them, slameval.run_figures), was made with the same
configuration, and its recorded package versions are the installed ones (`version_changes`).
"""

from __future__ import annotations

import csv
import functools
import hashlib
import json
import subprocess
from collections.abc import Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from scanio.errors import InputError

CONFIG_FILE = "config.json"
METRICS_FILE = "metrics.json"
CLOSURES_FILE = "loop_closures.csv"
PLOT_FILE = "trajectory.png"
APE_PLOT_FILE = "ape-distance.png"
SEGMENTS_PLOT_FILE = "kitti-segments.png"
APE_RESULT_FILE = "ape.zip"
RPE_RESULT_FILE = "rpe.zip"
MAP_FILE = "map.ply"

# Packages whose versions change the numbers.
TRACKED_PACKAGES = (
    "slameval",
    "kiss-icp",
    "map-closures",
    "gtsam",
    "evo",
    "open3d",
    "numpy",
    "scipy",
    "torch",
)
TRAJECTORY_FORMATS = ("kitti", "kitti_lidar", "tum")


def package_versions() -> dict[str, str | None]:
    """Installed versions of the packages that decide a run's numbers (None when not installed)."""
    versions: dict[str, str | None] = {}
    for name in TRACKED_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


@functools.cache
def source_revision() -> str | None:
    """The git commit of the slameval source tree ('+dirty' when it has uncommitted changes), or None.

    Read when the first run is written (write_config), then cached: one process records one revision."""
    here = Path(__file__).resolve().parent

    def git(*args: str) -> str:
        result = subprocess.run(["git", *args], cwd=here, capture_output=True, text=True, check=True)
        return result.stdout.strip()

    try:
        commit = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", ".")
    except (OSError, subprocess.CalledProcessError):
        return None
    return commit + ("+dirty" if dirty else "")


def config_tag(identity: Mapping[str, Any]) -> str:
    """The first 8 hex digits of the SHA-256 of `identity`'s canonical JSON (sorted keys, no spaces): the end
    of a run's folder name, so that runs of different configs never share a folder."""
    canonical = json.dumps(identity, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()[:8]


def run_dir_path(out: Path, seq: str, name: str) -> Path:
    """OUT/SEQ/NAME."""
    return Path(out) / seq / name


def trajectory_file(run: str, name: str, fmt: str) -> str:
    """The file of run `run`'s trajectory `name` ('poses': SLAM, 'odometry', 'gt') in format `fmt` (one of
    TRAJECTORY_FORMATS): RUN_NAME_FMT.txt. It starts with the run's name because evo names a trajectory
    after its file: two runs' files stay apart in evo_traj's legend (as kiss-icp's SEQ_poses_kitti.txt)."""
    return f"{run}_{name}_{fmt}.txt"


def trajectory_path(run_dir: Path, name: str, fmt: str) -> Path:
    """The trajectory_file of the finished run directory `run_dir` (OUT/SEQ/RUN)."""
    return Path(run_dir) / trajectory_file(Path(run_dir).name, name, fmt)


def trajectory_files(run: str, name: str) -> tuple[str, ...]:
    """Run `run`'s files of trajectory `name`, one per format (trajectory_file)."""
    return tuple(trajectory_file(run, name, fmt) for fmt in TRAJECTORY_FORMATS)


def run_files(run: str, ground_truth: bool, cleaned_map: bool = True) -> tuple[str, ...]:
    """Every file the finished run `run` holds; the gt files and evo's results only when the sequence has
    ground-truth poses, map.ply only with `cleaned_map`."""
    names = ("poses", "odometry", *(("gt",) if ground_truth else ()))
    trajectories = tuple(file for name in names for file in trajectory_files(run, name))
    results = (APE_RESULT_FILE, RPE_RESULT_FILE) if ground_truth else ()
    maps = (MAP_FILE,) if cleaned_map else ()
    return (*trajectories, *results, CLOSURES_FILE, PLOT_FILE, *maps, METRICS_FILE, CONFIG_FILE)


def is_complete(path: Path, files: Sequence[str]) -> bool:
    """Whether `path` is a finished run directory holding every one of `files` (see run_files)."""
    return all((Path(path) / name).is_file() for name in files)


def read_json(path: Path) -> Any:
    """A JSON file's content; InputError naming the file when it is missing or malformed."""
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise InputError(f"{path}: missing") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"{path}: not a readable JSON file ({err})") from None


def finished_config(
    path: Path, run_config: dict[str, Any], files: Sequence[str], extras: Sequence[str] = ()
) -> dict[str, Any] | None:
    """config.json of the run at `path` if it is complete (holds `files`) and was made with exactly
    `run_config` (config.json's "run" part), but for the parts named in `extras` that `run_config` lacks
    (what the finished run computed beyond the request, e.g. its cleaned map); else None."""
    if not is_complete(path, files):
        return None
    try:
        recorded = read_json(path / CONFIG_FILE)
    except InputError:
        return None
    if not isinstance(recorded, dict) or not isinstance(recorded.get("run"), dict):
        return None
    ignored = {key for key in extras if key not in run_config}
    made_with = {key: value for key, value in recorded["run"].items() if key not in ignored}
    return recorded if made_with == run_config else None


def version_changes(recorded: dict[str, Any]) -> list[str]:
    """'NAME RECORDED -> INSTALLED' for each tracked package whose version in config.json's "versions"
    differs from the installed one ('none': not recorded or not installed). The source revision
    (slameval_source) is recorded only, not compared: it changes with every commit."""
    versions = recorded.get("versions")
    versions = versions if isinstance(versions, dict) else {}
    return [
        f"{name} {versions.get(name) or 'none'} -> {installed or 'none'}"
        for name, installed in package_versions().items()
        if versions.get(name) != installed
    ]


def write_json(path: Path, content: Any) -> None:
    """Write `content` as indented JSON (pydantic models through model_dump)."""
    if isinstance(content, BaseModel):
        content = content.model_dump(mode="json")
    Path(path).write_text(json.dumps(content, indent=2, sort_keys=False) + "\n")


def write_config(path: Path, run_config: dict[str, Any], config: dict[str, Any]) -> None:
    """config.json: what the run depends on ("run", compared for reuse), the configuration tree that repeats
    it ("config", what `slameval run --config config.json` reads) and the versions of the packages (and
    source) that computed it."""
    versions = {**package_versions(), "slameval_source": source_revision()}
    write_json(path / CONFIG_FILE, {"run": run_config, "config": config, "versions": versions})


def write_csv(path: Path, rows: Sequence[BaseModel | Mapping[str, Any]], columns: Sequence[str]) -> None:
    """A CSV file with a header of `columns` and one line per row, a pydantic model or a mapping (None as an
    empty cell)."""
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        for row in rows:
            values = row.model_dump() if isinstance(row, BaseModel) else row
            writer.writerow(["" if values[c] is None else values[c] for c in columns])
