"""One evaluation run: sequence -> preprocessor -> SLAM (KISS-ICP + loop closure) -> metrics -> run directory.

Scans are streamed: read, preprocessed and handed to the SLAM backend one at a time, so memory does not grow
with the sequence beyond what the backend keeps. Poses are LiDAR-frame 4x4 matrices throughout (metres);
the estimate's world is the first scan's frame, the ground truth's that of the sequence (the metrics align
or anchor them). See slameval.rundir for what a run directory holds.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, Field

from scanio.atomic_files import destination_lock, staged_dir
from scanio.datasets import ScanSequence
from scanio.errors import InputError, counted
from scanio.kitti import MIN_SCAN_POINTS
from scanio.progress import Progress
from scanio.scan import Scan, dynamic_mask
from slameval import rundir
from slameval.cleaned_map import ChunkedMap, MapConfig, transform, within_range, write_ply
from slameval.data.location import data_root
from slameval.data.sources import open_sequence
from slameval.dynamic_scores import RemovalScores, RemovalTally, SegmentationTally
from slameval.errors import warn
from slameval.metrics import TrajectoryMetrics, evo_results, relative_pose_error, trajectory_metrics
from slameval.output_folder import require_writable_folder
from slameval.preprocess import (
    PreprocessConfig,
    Preprocessor,
    Segmenting,
    make_preprocessor,
    plugin_source,
    preprocessor_class,
)
from slameval.reconstruction_error import sample_frames, static_chamfer
from slameval.slam import SlamConfig, SlamResult, run_slam
from slameval.slam.backend import BUILT_IN
from slameval.slam.loops import CandidateSource
from slameval.slam.registry import backend_version, installed_backend, scan_stamps, sensor_layout
from slameval.slam.returns import ReturnsConfig, closed_returns, closure_is_wrong, ground_truth_returns
from slameval.slam.seeding import ransac_is_seeded
from slameval.threads import limited_threads
from slameval.trajectory_files import write_kitti_trajectory, write_tum_trajectory


class RunConfig(BaseModel):
    """Everything one run depends on: the tree `slameval run --config` reads and config.json records."""

    seq: str = Field(
        "05",
        description="Sequence id: a KITTI odometry sequence under data (two digits, e.g. 05), or the id of a "
        "built-in SimTown sequence. Ignored for a folder of scans or a bag: that is one sequence, named "
        "after its folder or file.",
    )
    data: Path | None = Field(
        None,
        description="Where the scans are: a KITTI odometry root (sequences/NN/velodyne, poses/NN.txt), a "
        "folder of .bin/.ply/.pcd scans, or a ROS bag (.bag, .mcap, a ROS2 bag folder); the reader is picked "
        "from what is found there. null: $SLAMEVAL_DATA, else the per-user cache, where built-in SimTown "
        "sequences are generated on first use.",
    )
    dataset: str | None = Field(
        None,
        description="The reader of data, instead of the one picked from what is found there: simtown, "
        "kitti, folder or rosbag. null: picked.",
    )
    poses: Path | None = Field(
        None,
        description="Ground truth for a folder of scans or a bag: LiDAR poses in the world frame, one per "
        "scan, in KITTI (12 numbers per line, 3x4 row-major) or TUM format (t x y z qx qy qz qw), told apart "
        "by the first line. null: the run is written but not scored.",
    )
    topic: str | None = Field(
        None,
        description="The sensor_msgs/PointCloud2 topic of a bag to read. null: the bag's only one.",
    )
    rate_hz: float = Field(
        10.0,
        gt=0,
        description="The sensor's scan rate (Hz) where the source does not record one: a source without scan "
        "times (a folder of scans without --poses or with KITTI-format poses) has its poses stamped "
        "1 / rate apart from 0, and a backend's sweep lasts 1 / rate. The scan times of a source that has "
        "them (KITTI's times.txt, a TUM poses file, a bag's header stamps) and SimTown's recorded rate win; "
        "config.json's run.scan_times says which ('source' or 'rate').",
    )
    out: Path = Field(Path("runs"), description="Folder for run directories; each run goes to OUT/SEQ/NAME.")
    frames: int | None = Field(
        None, ge=2, description="Use only the first N frames (at least 2), for quick tries. null: all frames."
    )
    force: bool = Field(
        False, description="Recompute a run even when a finished run directory with the same config exists."
    )
    static_scans: bool = Field(
        False,
        description="Run the sequence's static counterparts (SimTown's velodyne_static/: every scan again "
        "with every movable object removed, at the same pose) instead of its scans: the reference for how "
        "much moving objects hurt a SLAM system. The run is named ...-static-scans.",
    )
    chamfer_frames: int = Field(
        10, ge=0, description="Frames sampled (seeded) for the Chamfer distance to the static ground truth."
    )
    threads: int = Field(
        1,
        ge=1,
        description="Threads of torch (the networks), Open3D and BLAS within the run, as in a grid's cells "
        "(KISS-ICP's and the verification ICP's are their own settings). On a loaded machine the networks "
        "ran 3-5x faster on one thread than on every core; the outputs are the same whatever the count.",
    )
    preprocess: PreprocessConfig = Field(default_factory=PreprocessConfig)
    slam: SlamConfig = Field(default_factory=SlamConfig)
    map: MapConfig = Field(
        default_factory=MapConfig,
        description="The cleaned map (map.ply) and its dynamic-point scores against the labels.",
    )
    returns: ReturnsConfig = Field(
        default_factory=ReturnsConfig,
        description="How the ground truth's returns are counted and when a closure is wrong.",
    )


class ClosureRecord(BaseModel):
    """One verified loop-closure candidate and its ground-truth error (a row of loop_closures.csv)."""

    query_frame: int
    reference_frame: int
    source: CandidateSource = Field(description="where the map pair's candidate came from")
    inliers: int | None = Field(description="MapClosures RANSAC inliers; None for a proximity candidate")
    fitness: float = Field(description="verification ICP fitness, [0, 1]")
    overlap: float = Field(description="voxel overlap after alignment, [0, 1]")
    structure_overlap: float = Field(
        description="voxel overlap of the maps' structure after alignment, [0, 1]"
    )
    rmse: float = Field(description="RMSE of the verification ICP's correspondences, metres")
    accepted: bool
    gt_translation_error_m: float | None = Field(description="|t| of gt_relative^-1 @ relative_pose, metres")
    gt_rotation_error_deg: float | None = Field(description="rotation angle of the same, degrees")
    wrong: bool | None = Field(
        description="an error above ReturnsConfig's max_translation_error or max_rotation_error"
    )


CLOSURE_COLUMNS = tuple(ClosureRecord.model_fields)


class RunMetrics(BaseModel):
    """metrics.json: the scores of a run (None where the sequence has no ground truth)."""

    sequence: str
    run: str = Field(
        description="run name, its folder's: preprocessor and options, then the hash of the config "
        "(rundir.config_tag)"
    )
    backend: str = Field("kiss-icp", description="the odometry backend (slam.odometry.backend)")
    frames: int
    seconds: float = Field(
        description="wall time of reading, preprocessing and SLAM (not the map and its scores'), seconds"
    )
    frames_per_second: float
    slam: TrajectoryMetrics | None
    odometry: TrajectoryMetrics | None
    closures_accepted: int
    closures_rejected: int
    closures_wrong: int | None = Field(
        description="accepted closures off the ground truth's relative pose by more than the tolerances "
        "(ReturnsConfig: max_translation_error m, max_rotation_error deg)"
    )
    gt_returns: int | None = Field(
        None,
        description="times the drive comes back to a place it passed earlier (ReturnsConfig); None without "
        "ground truth or without loop closure",
    )
    returns_closed: int | None = Field(
        None, description="ground-truth returns with a correct accepted closure whose query frame is in them"
    )
    ransac_seeded: bool | None = Field(
        None,
        description="whether map-closures' RANSAC ran seeded (repeatable candidates; slameval.slam.seeding); "
        "None without loop closure",
    )
    no_score_reason: str | None = None
    chamfer_m2: float | None = Field(
        None,
        description="mean Chamfer distance (dslr.metrics, reduction 'mean', m^2) of the preprocessed scans "
        "to their static counterparts on `chamfer_frames` sampled frames; None without static counterparts",
    )
    map_scores: RemovalScores | None = Field(
        None,
        description="the cleaned map's dynamic-point removal scores against the labels, "
        "DynamicMap_Benchmark's SA / DA / AA (slameval.dynamic_scores; both maps placed with the "
        "ground-truth poses); None without labels or ground-truth poses",
    )
    segmentation_iou: float | None = Field(
        None,
        description="point-wise IoU TP / (TP + FP + FN) of the U-Net's dynamic points against the labels' "
        "(dynamic_classes) over every scored scan, LiDAR-MOS's moving-object IoU; None unless the "
        "preprocessor segments with --seg model on a labelled sequence",
    )
    figures_left_out: dict[str, str] = Field(
        default_factory=dict,
        description="figures the run directory does not hold though it is scored, each with why "
        "(kitti-segments.png on a drive shorter than KITTI's shortest segment, 100 m)",
    )


class RunOutcome(BaseModel):
    """Where a run's results are, what they are, and whether an existing run was reused."""

    path: Path
    metrics: RunMetrics
    reused: bool
    not_reused_because: str | None = Field(
        None, description="why a finished run of this config was recomputed instead (package versions)"
    )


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


def _reporting(scans: Iterable[Scan], total: int, task: str, progress: Progress) -> Iterator[Scan]:
    """`scans`, telling `progress` of each one the consumer has finished with."""
    progress(task, 0, total)
    for done, scan in enumerate(scans, start=1):
        yield scan
        progress(task, done, total)


def check_names(config: RunConfig, preprocessors: Iterable[PreprocessConfig] = ()) -> None:
    """InputError for a preprocessor (`config`'s and `preprocessors`) or an odometry backend that is not
    known or does not import: checked before any work, a SimTown sequence generated on first use
    included."""
    for preprocess in (config.preprocess, *preprocessors):
        preprocessor_class(preprocess.name)
    if config.slam.odometry.backend not in BUILT_IN:
        installed_backend(config.slam.odometry.backend)


def open_run_sequence(config: RunConfig, progress: Progress | None = None) -> ScanSequence:
    """The sequence `config` reads (its seq, data, dataset, poses and topic; slameval.data.sources), or its
    static counterparts with `config.static_scans` (InputError when it has none); its first `config.frames`
    frames, when SimTown generates it. Its preprocessor and backend are checked first (check_names)."""
    check_names(config)
    sequence = open_sequence(
        config.seq,
        config.data,
        progress,
        dataset=config.dataset,
        poses=config.poses,
        topic=config.topic,
        frames=config.frames,
    )
    if not config.static_scans:
        return sequence
    static = sequence.static()
    if static is None:
        raise InputError(
            f"{sequence.path}: sequence {sequence.seq} has no static counterparts (--static-scans needs "
            "SimTown's velodyne_static/)"
        )
    return static


def run_frames(config: RunConfig, sequence: ScanSequence) -> int:
    """How many frames a run of `config` covers: the sequence's first `config.frames`, or all of them."""
    return len(sequence) if config.frames is None else min(config.frames, len(sequence))


def absolute_paths(config: RunConfig) -> RunConfig:
    """`config` with its data root, poses file and output folder as absolute paths: a run handed to another
    process or node (slameval.executors) reads and writes the same folders whatever its working directory
    and $SLAMEVAL_DATA."""
    poses = None if config.poses is None else config.poses.resolve()
    return config.model_copy(
        update={"data": data_root(config.data).resolve(), "poses": poses, "out": config.out.resolve()}
    )


def preprocessed_scans(
    sequence: ScanSequence,
    preprocessor: Preprocessor,
    n: int,
    observe: Callable[[int, Scan, Scan], None] | None = None,
) -> Iterator[Scan]:
    """The first n scans through the preprocessor, one at a time; `observe(i, scan, output)` sees each input
    scan and its output before it is passed on. InputError naming the scan's location and frame when the
    preprocessor fails on it or leaves fewer than MIN_SCAN_POINTS points (an empty scan would silently bend
    the trajectory)."""
    for i in range(n):
        where = f"{sequence.frame_location(i)} (frame {i})"
        raw = sequence[i]
        try:
            scan = preprocessor(raw)
        except InputError as err:
            raise InputError(f"{where}: {err}") from None
        if len(scan) < MIN_SCAN_POINTS:
            raise InputError(
                f"{where}: {preprocessor.name} left {counted(len(scan), 'point')}, fewer than the "
                f"{MIN_SCAN_POINTS} a scan needs for odometry"
            )
        if observe is not None:
            observe(i, raw, scan)
        yield scan


class MapRecorder:
    """What a run gathers beside SLAM, scan by scan: the cleaned map (ChunkedMap), its removal scores
    against the labels (RemovalTally, with the ground-truth poses), both only while the map is enabled, and
    the segmentation's IoU (SegmentationTally, --seg model only); `seconds` is the time spent on them."""

    def __init__(
        self, config: MapConfig, preprocessor: Preprocessor, gt: np.ndarray | None, labelled: bool
    ) -> None:
        self.config = config
        self.preprocessor = preprocessor
        self.gt = gt
        self.map = ChunkedMap(config)
        scored = config.enabled and labelled and gt is not None
        self.removal = RemovalTally(config.voxel_size_m) if scored else None
        segments = isinstance(preprocessor, Segmenting) and preprocessor.config.seg == "model"
        self.segmentation = SegmentationTally() if segments and labelled else None
        self.seconds = 0.0

    def observe(self, index: int, scan: Scan, output: Scan) -> None:
        """Score one input scan and the preprocessor's output of it (preprocessed_scans' observer)."""
        if scan.labels is None or (self.removal is None and self.segmentation is None):
            return
        start = time.perf_counter()
        dynamic = dynamic_mask(scan.labels, self.preprocessor.config.dynamic_classes)
        if self.removal is not None and self.gt is not None:
            near = within_range(scan.points, self.config.max_range_m)
            kept = output.points[within_range(output.points, self.config.max_range_m)]
            pose = self.gt[index]
            self.removal.add(transform(pose, scan.points[near]), dynamic[near], transform(pose, kept))
        if self.segmentation is not None and isinstance(self.preprocessor, Segmenting):
            self.segmentation.add(self.preprocessor.dynamic(scan), dynamic)
        self.seconds += time.perf_counter() - start

    def registered(self, index: int, pose: np.ndarray, frame: np.ndarray) -> None:
        """Add one registered scan to the map (run_slam's on_frame)."""
        if not self.config.enabled:
            return
        start = time.perf_counter()
        self.map.add(index, pose, frame)
        self.seconds += time.perf_counter() - start


def closure_records(result: SlamResult, gt: np.ndarray | None, config: ReturnsConfig) -> list[ClosureRecord]:
    """The SLAM result's closures with their ground-truth errors (None without ground truth)."""
    records = []
    for closure in result.closures:
        t_err = r_err = None
        wrong = None
        if gt is not None:
            t_err, r_err = relative_pose_error(
                gt, closure.query_frame, closure.reference_frame, closure.relative_pose
            )
            wrong = closure_is_wrong(t_err, r_err, config)
        records.append(
            ClosureRecord(
                query_frame=closure.query_frame,
                reference_frame=closure.reference_frame,
                source=closure.source,
                inliers=closure.inliers,
                fitness=closure.fitness,
                overlap=closure.overlap,
                structure_overlap=closure.structure_overlap,
                rmse=closure.rmse,
                accepted=closure.accepted,
                gt_translation_error_m=t_err,
                gt_rotation_error_deg=r_err,
                wrong=wrong,
            )
        )
    return records


def returns_closed(gt: np.ndarray, closures: list[ClosureRecord], config: ReturnsConfig) -> tuple[int, int]:
    """(ground-truth returns, how many of them a correct accepted closure closes); gt: (n, 4, 4) poses."""
    returns = ground_truth_returns(gt, config)
    correct = [c.query_frame for c in closures if c.accepted and c.wrong is False]
    return len(returns), sum(closed_returns(returns, correct))


def _write_run(
    path: Path,
    sequence: ScanSequence,
    stamps: np.ndarray,
    result: SlamResult,
    gt: np.ndarray | None,
    metrics: RunMetrics,
    closures: list[ClosureRecord],
    run_config: dict[str, Any],
    config: RunConfig,
    cleaned_map: ChunkedMap,
) -> None:
    from evo.tools import file_interface  # evo and matplotlib are imported where a run is written

    from slameval.figures.run_figures import run_figures, write_run_figures

    if gt is not None:
        results = evo_results(gt, result.poses, stamps, f"{metrics.sequence} {metrics.run}")
        for file, evo_result in zip((rundir.APE_RESULT_FILE, rundir.RPE_RESULT_FILE), results, strict=True):
            file_interface.save_res_file(path / file, evo_result)
    if config.map.enabled:
        write_ply(path / rundir.MAP_FILE, cleaned_map.points(result.poses))
    named = {"poses": result.poses, "odometry": result.odometry_poses}
    if gt is not None:
        named["gt"] = gt
    for name, poses in named.items():
        write_kitti_trajectory(path / rundir.trajectory_file(metrics.run, name, "kitti"), poses, sequence.Tr)
        write_kitti_trajectory(
            path / rundir.trajectory_file(metrics.run, name, "kitti_lidar"), poses, np.eye(4)
        )
        write_tum_trajectory(path / rundir.trajectory_file(metrics.run, name, "tum"), poses, stamps)
    rundir.write_csv(path / rundir.CLOSURES_FILE, closures, CLOSURE_COLUMNS)
    accepted = [(c.query_frame, c.reference_frame, bool(c.wrong)) for c in closures if c.accepted]
    title = f"sequence {metrics.sequence}, {metrics.run} ({metrics.backend})"
    write_run_figures(path, run_figures(title, result.poses, result.odometry_poses, gt, accepted))
    rundir.write_json(path / rundir.METRICS_FILE, metrics)
    rundir.write_config(path, run_config, config.model_dump(mode="json", exclude={"force"}))


def evaluate(config: RunConfig, progress: Progress | None = None) -> RunOutcome:
    """Run one sequence through one preprocessor and the SLAM backend, score it, write its run directory.

    Reuses a finished run directory made with the same configuration unless `config.force`; not one that
    lacks a file or was computed with other package versions (recomputed, the reason in the outcome's
    `not_reused_because`). An identical run already writing the directory is waited for, then reused. Raises
    InputError for an unknown sequence or preprocessor, missing labels, or mismatched counts; a sequence
    without ground-truth poses runs and is written, with `no_score_reason` set instead of scores.
    `progress` hears of a SimTown sequence generated on first use and of each frame of the run.
    """
    require_writable_folder(config.out, "--out")
    sequence = open_run_sequence(config, progress)
    preprocess = config.preprocess
    if preprocess.sensor is None:
        preprocess = preprocess.model_copy(update={"sensor": sequence.sensor_preset})
    preprocessor = make_preprocessor(preprocess)
    if preprocessor.needs_labels and not sequence.has_labels:
        raise InputError(
            f"{sequence.path}: sequence {sequence.seq} has no labels, which {preprocessor.name} "
            f"--seg {config.preprocess.seg} needs (SemanticKITTI labels)"
        )
    n = run_frames(config, sequence)
    if n < 2:
        raise InputError(f"{sequence.path}: holds {counted(n, 'scan')}; a run needs at least 2")
    slam = config.slam
    if slam.odometry.data.deskew is None:
        slam = slam.model_copy(deep=True)
        slam.odometry.data.deskew = sequence.motion_distorted
    layout = sensor_layout(sequence, slam.odometry, config.rate_hz)
    run_config = {
        "sequence": sequence.seq,
        "data_root": str(data_root(config.data).resolve()),
        "sequence_metadata": sequence.metadata,
        "frames": n,
        # The poses' stamps: the source's scan times, else one sweep apart at the sensor rate.
        "scan_times": "source" if sequence.times is not None else "rate",
        "rate_hz": layout.rate_hz,
        **({"static_scans": True} if config.static_scans else {}),
        "preprocessor": preprocessor.settings(),
        **({"preprocessor_source": source} if (source := plugin_source(preprocessor)) is not None else {}),
        "chamfer_frames": config.chamfer_frames,
        # An odometry-only run depends on neither the loop-closure settings nor the returns' (it has no
        # closures to judge): it stays reusable when they change; nor on the parameters of other backends.
        "slam": {
            "odometry": slam.odometry.active(),
            **slam.model_dump(
                mode="json", exclude={"odometry"} if slam.loops.enabled else {"odometry", "loops"}
            ),
        },
        # kiss-icp's version is among the tracked packages (rundir.package_versions) already
        **(
            {"odometry_backend": {"name": slam.odometry.backend, "version": backend_version(slam.odometry)}}
            if slam.odometry.backend != "kiss-icp"
            else {}
        ),
        # The map's scores count the labels' dynamic points by dynamic_classes, whatever the preprocessor.
        **(
            {"map": {**config.map.model_dump(mode="json"), "dynamic_classes": preprocess.dynamic_classes}}
            if config.map.enabled
            else {}
        ),
        **({"returns": config.returns.model_dump(mode="json")} if slam.loops.enabled else {}),
        # Revision 1 is not written: the runs made before revisions existed stay reusable.
        **({"revision": revision} if (revision := preprocessor.revision()) > 1 else {}),
    }
    # What `--config` reads back to repeat this run: the config with every default the sequence decided
    # filled in, and the data root and poses file it was read from.
    resolved = config.model_copy(
        update={
            "data": data_root(config.data).resolve(),
            "poses": None if config.poses is None else config.poses.resolve(),
            "preprocess": preprocess,
            "slam": slam,
        }
    )
    readable = run_name(preprocessor, slam, config.frames, sequence.motion_distorted, config.static_scans)
    name = f"{readable}-{rundir.config_tag(run_identity(resolved, run_config))}"
    path = rundir.run_dir_path(config.out, sequence.seq, name)
    files = rundir.run_files(name, ground_truth=sequence.poses is not None, cleaned_map=config.map.enabled)
    # Held from the reuse check to the publication: an identical run started meanwhile waits, then reuses.
    with destination_lock(path, on_wait=lambda: warn(f"waiting for another run writing {path}")):
        not_reused_because = None
        recorded = None
        if not config.force:  # the finished run whatever revision made it: a changed one is named below
            request = {key: value for key, value in run_config.items() if key != "revision"}
            recorded = rundir.finished_config(path, request, files, extras=("map", "revision"))
        if recorded is not None:
            changes = rundir.version_changes(recorded)
            if not changes and recorded["run"].get("revision", 1) == revision:
                metrics = RunMetrics.model_validate(rundir.read_json(path / rundir.METRICS_FILE))
                from slameval.figures.run_figures import write_missing_figures

                try:
                    write_missing_figures(path)
                except InputError as err:  # an older run's files: its scores stay reusable without them
                    warn(f"figures not drawn: {err}")
                return RunOutcome(path=path, metrics=metrics, reused=True)
            not_reused_because = (
                f"package versions differ from the finished run's: {', '.join(changes)}"
                if changes
                else f"made by revision {recorded['run'].get('revision', 1)} of {preprocessor.name}'s code, "
                f"which a fix that changes its output replaced (now revision {revision})"
            )
            # evaluate warns itself: run, compare and the sweeps' workers all reach the user this way
            warn(f"recomputing the finished run {path}: {not_reused_because}")

        gt = None if sequence.poses is None else sequence.poses[:n]
        recorder = MapRecorder(config.map, preprocessor, gt, sequence.has_labels)
        scans: Iterable[Scan] = preprocessed_scans(sequence, preprocessor, n, recorder.observe)
        if progress is not None:
            scans = _reporting(scans, n, f"{sequence.seq} {preprocessor.name}", progress)
        stamps = scan_stamps(sequence, n, layout)
        with limited_threads(config.threads), staged_dir(path) as staging:
            start = time.perf_counter()
            result = run_slam(scans, slam, recorder.registered, layout=layout, stamps=stamps)
            seconds = time.perf_counter() - start - recorder.seconds  # the run's own time, not the scoring's
            if len(result.poses) != n:
                raise RuntimeError(f"SLAM returned {len(result.poses)} poses for {n} scans")
            closures = closure_records(result, gt, config.returns)
            accepted = [c for c in closures if c.accepted]
            judged = gt is not None and slam.loops.enabled
            returns, closed = returns_closed(gt, closures, config.returns) if judged else (None, None)
            from slameval.figures.run_figures import left_out_figures  # matplotlib: where a run is scored

            metrics = RunMetrics(
                sequence=sequence.seq,
                run=name,
                backend=slam.odometry.backend,
                frames=n,
                seconds=seconds,
                frames_per_second=n / seconds,
                slam=None if gt is None else trajectory_metrics(gt, result.poses),
                odometry=None if gt is None else trajectory_metrics(gt, result.odometry_poses),
                closures_accepted=len(accepted),
                closures_rejected=len(closures) - len(accepted),
                closures_wrong=None if gt is None else sum(bool(c.wrong) for c in accepted),
                gt_returns=returns,
                returns_closed=closed,
                ransac_seeded=ransac_is_seeded() if slam.loops.enabled else None,
                no_score_reason=None
                if gt is not None
                else f"no ground-truth poses for sequence {sequence.seq}",
                chamfer_m2=static_chamfer(
                    sequence, preprocessor, sample_frames(n, config.chamfer_frames, seed=0)
                ),
                map_scores=None if recorder.removal is None else recorder.removal.scores(),
                segmentation_iou=None if recorder.segmentation is None else recorder.segmentation.iou(),
                figures_left_out=left_out_figures(gt),
            )
            try:
                _write_run(
                    staging,
                    sequence,
                    stamps,
                    result,
                    gt,
                    metrics,
                    closures,
                    run_config,
                    resolved,
                    recorder.map,
                )
            except OSError as err:  # a full disk, say: the staged folder vanishes, nothing is published
                raise InputError(f"{path}: cannot write the run ({err.strerror or err})") from None
    return RunOutcome(path=path, metrics=metrics, reused=False, not_reused_because=not_reused_because)
