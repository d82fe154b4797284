"""What one run yields: its metrics (metrics.json), its loop closures (loop_closures.csv) and the outcome
`slameval.run` returns."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydantic import BaseModel, Field

from slameval.scoring.dynamic_scores import RemovalScores
from slameval.scoring.metrics import TrajectoryMetrics, relative_pose_error
from slameval.slam import SlamResult
from slameval.slam.loops import CandidateSource
from slameval.slam.returns import ReturnsConfig, closed_returns, closure_is_wrong, ground_truth_returns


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
        "DynamicMap_Benchmark's SA / DA / AA (slameval.scoring.dynamic_scores; both maps placed with the "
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
