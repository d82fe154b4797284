"""One evaluation run: sequence -> preprocessor -> SLAM (KISS-ICP + loop closure) -> metrics -> run directory.

evaluate() is six named steps, each a function below, passing one RunPlan along: resolve the config against
the sequence (resolve_config), the run's identity and folder (plan_run), reuse a finished run or say why not
(reuse_finished), run the scans through the preprocessor and SLAM (run_scans), score the result
(score_run), write the run directory (write_run).

Scans are streamed: read, preprocessed and handed to the SLAM backend one at a time, so memory does not grow
with the sequence beyond what the backend keeps. Poses are LiDAR-frame 4x4 matrices throughout (metres);
the estimate's world is the first scan's frame, the ground truth's that of the sequence (the metrics align
or anchor them). See slameval.single_run.rundir for what a run directory holds.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from scanio.atomic_files import destination_lock, staged_dir
from scanio.datasets import ScanSequence
from scanio.errors import InputError, counted
from scanio.progress import Progress
from scanio.scan import Scan
from slameval.data.location import data_root
from slameval.errors import warn
from slameval.output_folder import require_writable_folder
from slameval.preprocess import Preprocessor, make_preprocessor, plugin_source
from slameval.scoring.cleaned_map import write_ply
from slameval.scoring.metrics import evo_results, trajectory_metrics
from slameval.scoring.reconstruction_error import sample_frames, static_chamfer
from slameval.single_run import rundir
from slameval.single_run.config import RunConfig
from slameval.single_run.inputs import open_run_sequence, preprocessed_scans, reported_scans, run_frames
from slameval.single_run.naming import run_identity, run_name
from slameval.single_run.recorder import MapRecorder
from slameval.single_run.results import (
    CLOSURE_COLUMNS,
    ClosureRecord,
    RunMetrics,
    RunOutcome,
    closure_records,
    returns_closed,
)
from slameval.single_run.trajectory_files import write_kitti_trajectory, write_tum_trajectory
from slameval.slam import SlamResult, run_slam
from slameval.slam.backend import SensorLayout
from slameval.slam.registry import backend_version, scan_stamps, sensor_layout
from slameval.slam.seeding import ransac_is_seeded
from slameval.threads import limited_threads


@dataclass(frozen=True)
class RunPlan:
    """What one run is, decided before a scan is read, and handed from step to step of evaluate(): the
    config resolved against the sequence (every default the sequence decides filled in, the preprocessor's
    sensor and deskewing, and absolute data and poses paths: config.json's "config"), the sequence, its
    preprocessor, the frames run, the sensor's layout, config.json's "run" (`record`: what the run's numbers
    depend on), the run folder's name (readable start, then the hash of its identity) and its path."""

    config: RunConfig
    sequence: ScanSequence
    preprocessor: Preprocessor
    frames: int
    layout: SensorLayout
    record: dict[str, Any]
    name: str
    path: Path

    @property
    def gt(self) -> np.ndarray | None:
        """The ground-truth poses of the run's frames (n, 4, 4), None without them."""
        return None if self.sequence.poses is None else self.sequence.poses[: self.frames]


@dataclass(frozen=True)
class SlamRun:
    """The scans run through the preprocessor and SLAM: the result, its poses' stamps, the run's own time
    (s, not the scoring's) and what was recorded along the way (the cleaned map, the dynamic points)."""

    result: SlamResult
    stamps: np.ndarray
    seconds: float
    recorder: MapRecorder


def resolve_config(
    config: RunConfig, progress: Progress | None = None
) -> tuple[RunConfig, ScanSequence, Preprocessor, int]:
    """Step 1: the sequence `config` reads and the config with what the sequence decides filled in, its
    preprocessor made, and the run's frame count; InputError before any work for a sequence that cannot be
    run (missing labels the preprocessor needs, under 2 scans)."""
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
    frames = run_frames(config, sequence)
    if frames < 2:
        raise InputError(f"{sequence.path}: holds {counted(frames, 'scan')}; a run needs at least 2")
    slam = config.slam
    if slam.odometry.data.deskew is None:
        slam = slam.model_copy(deep=True)
        slam.odometry.data.deskew = sequence.motion_distorted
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
    return resolved, sequence, preprocessor, frames


def run_record(
    config: RunConfig, sequence: ScanSequence, preprocessor: Preprocessor, frames: int, layout: SensorLayout
) -> dict[str, Any]:
    """config.json's "run" of the resolved `config`: what the run's numbers depend on, the part of its
    identity that the config alone does not say (the sequence's metadata, the preprocessor's settings)."""
    slam, preprocess = config.slam, config.preprocess
    return {
        "sequence": sequence.seq,
        "data_root": str(config.data),
        "sequence_metadata": sequence.metadata,
        "frames": frames,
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


def plan_run(config: RunConfig, progress: Progress | None = None) -> RunPlan:
    """Steps 1 and 2: the config resolved against its sequence (resolve_config), then the run's identity:
    config.json's "run" (run_record), the folder name that hashes both, and the folder OUT/SEQ/NAME."""
    resolved, sequence, preprocessor, frames = resolve_config(config, progress)
    layout = sensor_layout(sequence, resolved.slam.odometry, resolved.rate_hz)
    record = run_record(resolved, sequence, preprocessor, frames, layout)
    readable = run_name(
        preprocessor, resolved.slam, config.frames, sequence.motion_distorted, config.static_scans
    )
    name = f"{readable}-{rundir.config_tag(run_identity(resolved, record))}"
    path = rundir.run_dir_path(config.out, sequence.seq, name)
    return RunPlan(resolved, sequence, preprocessor, frames, layout, record, name, path)


def reuse_finished(plan: RunPlan) -> tuple[RunOutcome | None, str | None]:
    """Step 3: (the finished run of the same identity at plan.path, reused, None) when there is one made
    with the installed package versions and the preprocessor's current revision (its missing figures drawn);
    else (None, why it is recomputed: None when there is no finished run or config.force)."""
    if plan.config.force:
        return None, None
    files = rundir.run_files(
        plan.name, ground_truth=plan.sequence.poses is not None, cleaned_map=plan.config.map.enabled
    )
    # the finished run whatever revision made it: a changed one is named below
    request = {key: value for key, value in plan.record.items() if key != "revision"}
    recorded = rundir.finished_config(plan.path, request, files, extras=("map", "revision"))
    if recorded is None:
        return None, None
    changes = rundir.version_changes(recorded)
    revision = plan.preprocessor.revision()
    if not changes and recorded["run"].get("revision", 1) == revision:
        metrics = RunMetrics.model_validate(rundir.read_json(plan.path / rundir.METRICS_FILE))
        from slameval.single_run.run_figures import write_missing_figures

        try:
            write_missing_figures(plan.path)
        except InputError as err:  # an older run's files: its scores stay reusable without them
            warn(f"figures not drawn: {err}")
        return RunOutcome(path=plan.path, metrics=metrics, reused=True), None
    not_reused_because = (
        f"package versions differ from the finished run's: {', '.join(changes)}"
        if changes
        else f"made by revision {recorded['run'].get('revision', 1)} of {plan.preprocessor.name}'s code, "
        f"which a fix that changes its output replaced (now revision {revision})"
    )
    # evaluate warns itself: run, compare and the sweeps' workers all reach the user this way
    warn(f"recomputing the finished run {plan.path}: {not_reused_because}")
    return None, not_reused_because


def run_scans(plan: RunPlan, progress: Progress | None = None) -> SlamRun:
    """Step 4: the run's scans, read and preprocessed one at a time (scored against the labels on the
    way), through SLAM; `progress` hears of each frame."""
    recorder = MapRecorder(plan.config.map, plan.preprocessor, plan.gt, plan.sequence.has_labels)
    scans: Iterable[Scan] = preprocessed_scans(
        plan.sequence, plan.preprocessor, plan.frames, recorder.observe
    )
    if progress is not None:
        scans = reported_scans(scans, plan.frames, f"{plan.sequence.seq} {plan.preprocessor.name}", progress)
    stamps = scan_stamps(plan.sequence, plan.frames, plan.layout)
    start = time.perf_counter()
    result = run_slam(scans, plan.config.slam, recorder.registered, layout=plan.layout, stamps=stamps)
    seconds = time.perf_counter() - start - recorder.seconds  # the run's own time, not the scoring's
    if len(result.poses) != plan.frames:
        raise RuntimeError(f"SLAM returned {len(result.poses)} poses for {plan.frames} scans")
    return SlamRun(result, stamps, seconds, recorder)


def score_run(plan: RunPlan, done: SlamRun) -> tuple[RunMetrics, list[ClosureRecord]]:
    """Step 5: metrics.json's scores (None where the sequence has no ground truth) and the loop closures
    with their ground-truth errors."""
    config, gt, n = plan.config, plan.gt, plan.frames
    closures = closure_records(done.result, gt, config.returns)
    accepted = [c for c in closures if c.accepted]
    judged = gt is not None and config.slam.loops.enabled
    returns, closed = returns_closed(gt, closures, config.returns) if judged else (None, None)
    from slameval.single_run.run_figures import left_out_figures  # matplotlib: imported where a run is scored

    recorder = done.recorder
    metrics = RunMetrics(
        sequence=plan.sequence.seq,
        run=plan.name,
        backend=config.slam.odometry.backend,
        frames=n,
        seconds=done.seconds,
        frames_per_second=n / done.seconds,
        slam=None if gt is None else trajectory_metrics(gt, done.result.poses),
        odometry=None if gt is None else trajectory_metrics(gt, done.result.odometry_poses),
        closures_accepted=len(accepted),
        closures_rejected=len(closures) - len(accepted),
        closures_wrong=None if gt is None else sum(bool(c.wrong) for c in accepted),
        gt_returns=returns,
        returns_closed=closed,
        ransac_seeded=ransac_is_seeded() if config.slam.loops.enabled else None,
        no_score_reason=None if gt is not None else f"no ground-truth poses for sequence {plan.sequence.seq}",
        chamfer_m2=static_chamfer(
            plan.sequence, plan.preprocessor, sample_frames(n, config.chamfer_frames, seed=0)
        ),
        map_scores=None if recorder.removal is None else recorder.removal.scores(),
        segmentation_iou=None if recorder.segmentation is None else recorder.segmentation.iou(),
        figures_left_out=left_out_figures(gt),
    )
    return metrics, closures


def write_run(
    folder: Path, plan: RunPlan, done: SlamRun, metrics: RunMetrics, closures: list[ClosureRecord]
) -> None:
    """Step 6: the run directory's files into `folder` (the staging folder published as plan.path): evo's
    results, the cleaned map, the trajectories, the closures, the figures, metrics.json, config.json.
    InputError naming plan.path when a file cannot be written (a full disk, say)."""
    from evo.tools import file_interface  # evo and matplotlib are imported where a run is written

    from slameval.single_run.run_figures import run_figures, write_run_figures

    config, gt, result = plan.config, plan.gt, done.result
    try:
        if gt is not None:
            results = evo_results(gt, result.poses, done.stamps, f"{metrics.sequence} {metrics.run}")
            for file, evo_result in zip(
                (rundir.APE_RESULT_FILE, rundir.RPE_RESULT_FILE), results, strict=True
            ):
                file_interface.save_res_file(folder / file, evo_result)
        if config.map.enabled:
            write_ply(folder / rundir.MAP_FILE, done.recorder.map.points(result.poses))
        named = {"poses": result.poses, "odometry": result.odometry_poses}
        if gt is not None:
            named["gt"] = gt
        for name, poses in named.items():
            write_kitti_trajectory(
                folder / rundir.trajectory_file(metrics.run, name, "kitti"), poses, plan.sequence.Tr
            )
            write_kitti_trajectory(
                folder / rundir.trajectory_file(metrics.run, name, "kitti_lidar"), poses, np.eye(4)
            )
            write_tum_trajectory(
                folder / rundir.trajectory_file(metrics.run, name, "tum"), poses, done.stamps
            )
        rundir.write_csv(folder / rundir.CLOSURES_FILE, closures, CLOSURE_COLUMNS)
        accepted = [(c.query_frame, c.reference_frame, bool(c.wrong)) for c in closures if c.accepted]
        title = f"sequence {metrics.sequence}, {metrics.run} ({metrics.backend})"
        write_run_figures(folder, run_figures(title, result.poses, result.odometry_poses, gt, accepted))
        rundir.write_json(folder / rundir.METRICS_FILE, metrics)
        rundir.write_config(folder, plan.record, config.model_dump(mode="json", exclude={"force"}))
    except OSError as err:  # a full disk, say: the staged folder vanishes, nothing is published
        raise InputError(f"{plan.path}: cannot write the run ({err.strerror or err})") from None


def evaluate(config: RunConfig, progress: Progress | None = None) -> RunOutcome:
    """Run one sequence through one preprocessor and the SLAM backend, score it, write its run directory.

    Reuses a finished run directory made with the same configuration unless `config.force`; not one that
    lacks a file or was computed with other package versions (recomputed, the reason in the outcome's
    `not_reused_because`). An identical run already writing the directory is waited for, then reused. Raises
    InputError for an unknown sequence or preprocessor, missing labels, or mismatched counts; a sequence
    without ground-truth poses runs and is written, with `no_score_reason` set instead of scores.
    `progress` hears of a SimTown sequence generated on first use and of each frame of the run.
    """
    plan = plan_run(config, progress)
    # Held from the reuse check to the publication: an identical run started meanwhile waits, then reuses.
    with destination_lock(plan.path, on_wait=lambda: warn(f"waiting for another run writing {plan.path}")):
        reused, not_reused_because = reuse_finished(plan)
        if reused is not None:
            return reused
        with limited_threads(plan.config.threads), staged_dir(plan.path) as staging:
            done = run_scans(plan, progress)
            metrics, closures = score_run(plan, done)
            write_run(staging, plan, done, metrics, closures)
    return RunOutcome(path=plan.path, metrics=metrics, reused=False, not_reused_because=not_reused_because)
