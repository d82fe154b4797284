"""Trajectory error metrics, computed through evo (and KISS-ICP's port of the KITTI devkit).

All poses are 4x4 homogeneous matrices, metres, one per frame, in one common frame (we use the LiDAR frame
with world = first scan's frame). Estimate and ground truth must have the same number of poses, frame i of
one matching frame i of the other.

- ATE: RMSE of the translational APE after an SE(3) Umeyama alignment of the estimate onto the ground truth.
- Drift: mean translational APE with both trajectories anchored at their first pose, no other alignment.
- RPE: RMSE of the relative pose error between consecutive frames (delta = 1 frame), translation part in
  metres and rotation angle in degrees.
- KITTI segment errors: the benchmark's average over 100..800 m segments, t_err in percent and r_err in
  degrees per 100 m; None when the path is shorter than the shortest segment (100 m). The same errors per
  segment length (`segment_errors_by_length`) are what the devkit plots.

`evo_results` gives the APE and RPE as evo's own result objects (what `evo_ape` / `evo_rpe --save_results`
write, for `evo_res`), computed as above.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from pydantic import BaseModel, Field

from scanio.kitti import path_length

if TYPE_CHECKING:  # evo is imported where it computes: the commands that score nothing start without it
    from evo.core import metrics
    from evo.core.result import Result
    from evo.core.trajectory import PosePath3D, PoseTrajectory3D

# evo's Umeyama refuses a covariance of rank < 2 (a perfectly straight or a motionless trajectory).
ALIGNMENT_UMEYAMA = "umeyama"
ALIGNMENT_DEGENERATE = "degenerate"


class TrajectoryMetrics(BaseModel):
    """The scores of one estimated trajectory against ground truth."""

    frames: int = Field(description="number of poses scored")
    path_length_m: float = Field(description="length of the ground-truth path, metres")
    ate_m: float = Field(description="ATE: RMSE of translational APE after SE(3) Umeyama alignment, metres")
    drift_m: float = Field(description="mean translational APE, both anchored at the first pose, metres")
    rpe_trans_m: float = Field(description="RMSE of the per-frame relative translation error, metres")
    rpe_rot_deg: float = Field(description="RMSE of the per-frame relative rotation angle error, degrees")
    kitti_t_err_pct: float | None = Field(description="KITTI segment translational error, percent")
    kitti_r_err_deg_per_100m: float | None = Field(description="KITTI segment rotational error, deg/100 m")
    alignment: str = Field(
        description=f"'{ALIGNMENT_UMEYAMA}', or '{ALIGNMENT_DEGENERATE}' when the positions are collinear or "
        "motionless and the least-squares rotation is only fixed up to a twist about the line"
    )


def nearest_rotations(poses: np.ndarray) -> np.ndarray:
    """Poses (n, 4, 4) with each rotation replaced by the nearest rotation matrix (SVD projection onto SO(3)).

    Pose files store 6-17 significant digits; evo rejects a rotation that is off orthonormal by more than
    1e-6, so a file within the reader's tolerance (scanio.kitti.ROTATION_TOLERANCE) is projected."""
    poses = np.array(poses, dtype=np.float64)
    u, _, vt = np.linalg.svd(poses[:, :3, :3])
    flip = np.where(np.linalg.det(u @ vt) < 0, -1.0, 1.0)
    u[:, :, 2] *= flip[:, None]
    poses[:, :3, :3] = u @ vt
    return poses


def _path(poses: np.ndarray) -> PosePath3D:
    from evo.core.trajectory import PosePath3D

    return PosePath3D(poses_se3=list(nearest_rotations(poses)))


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector a onto unit vector b."""
    axis = np.cross(a, b)
    sin, cos = np.linalg.norm(axis), float(np.dot(a, b))
    if sin < 1e-12:
        if cos > 0:
            return np.eye(3)
        # Antiparallel: a half turn about any axis perpendicular to a.
        perpendicular = np.cross(a, np.eye(3)[np.argmin(np.abs(a))])
        perpendicular /= np.linalg.norm(perpendicular)
        return 2.0 * np.outer(perpendicular, perpendicular) - np.eye(3)
    k = axis / sin
    skew = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + sin * skew + (1.0 - cos) * skew @ skew


def degenerate_alignment(ref_xyz: np.ndarray, est_xyz: np.ndarray) -> np.ndarray:
    """Least-squares SE(3) (4x4) taking est_xyz (n,3) onto ref_xyz (n,3) when their covariance has rank <= 1.

    With rank 1 (one of them collinear) the optimum maps the covariance's right singular vector onto its left
    one; any twist about that line scores the same, we take the smallest rotation. With rank 0 (one of them
    motionless) only the centroids are matched.
    """
    mean_ref, mean_est = ref_xyz.mean(axis=0), est_xyz.mean(axis=0)
    cov = (ref_xyz - mean_ref).T @ (est_xyz - mean_est) / len(ref_xyz)
    u, d, vt = np.linalg.svd(cov)
    rotation = np.eye(3) if d[0] <= 1e-12 else _rotation_between(vt[0], u[:, 0])
    from evo.core import lie_algebra

    return lie_algebra.se3(rotation, mean_ref - rotation @ mean_est)


def align_se3(ref: PosePath3D, est: PosePath3D) -> str:
    """Align `est` onto `ref` in place with SE(3) Umeyama (evo); returns which alignment was used."""
    from evo.core import geometry

    try:
        est.align(ref, correct_scale=False)
    except geometry.GeometryException:
        est.transform(degenerate_alignment(ref.positions_xyz, est.positions_xyz))
        return ALIGNMENT_DEGENERATE
    return ALIGNMENT_UMEYAMA


def _ape(ref: PosePath3D, est: PosePath3D) -> metrics.APE:
    from evo.core import metrics

    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    return ape


class AlignedTrajectory(BaseModel):
    """An estimate as ATE scores it: SE(3)-aligned onto the ground truth, and its per-frame error."""

    model_config = {"arbitrary_types_allowed": True}

    poses: np.ndarray = Field(description="(n, 4, 4) aligned poses, in the ground truth's world frame")
    ape_m: np.ndarray = Field(description="(n,) translational APE per frame, metres; ATE is its RMSE")
    alignment: str = Field(description=f"'{ALIGNMENT_UMEYAMA}' or '{ALIGNMENT_DEGENERATE}' (align_se3)")

    @property
    def ate_m(self) -> float:
        """RMSE of the per-frame APE, metres."""
        return float(np.sqrt(np.mean(self.ape_m**2)))


def aligned_trajectory(gt: np.ndarray, est: np.ndarray) -> AlignedTrajectory:
    """`est` (n,4,4) SE(3)-aligned onto `gt` (n,4,4) as ATE aligns it (align_se3), with its per-frame APE."""
    ref, aligned = _path(gt), _path(est)
    alignment = align_se3(ref, aligned)
    ape = _ape(ref, aligned)
    return AlignedTrajectory(
        poses=np.array(aligned.poses_se3), ape_m=np.asarray(ape.error, np.float64), alignment=alignment
    )


def distance_travelled(poses: np.ndarray) -> np.ndarray:
    """(n,) metres along the polyline through the translations of poses (n,4,4), 0 at the first pose."""
    steps = np.linalg.norm(np.diff(np.asarray(poses)[:, :3, 3], axis=0), axis=1)
    return np.r_[0.0, np.cumsum(steps)]


KITTI_SEGMENT_LENGTHS_M = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)
KITTI_STEP_FRAMES = 10  # the devkit starts a segment every 10th frame (1 s at 10 Hz)


class SegmentErrors(BaseModel):
    """The KITTI errors of the segments of one length (the devkit's evaluate_odometry.cpp)."""

    length_m: float = Field(description="segment length along the ground truth, metres")
    segments: int = Field(description="segments of this length: one per start frame (every 10th) with one")
    t_err_pct: float = Field(description="mean translational error, percent of the length")
    r_err_deg_per_100m: float = Field(description="mean rotational error, degrees per 100 m")


def segment_errors_by_length(
    gt: np.ndarray, est: np.ndarray, lengths_m: tuple[float, ...] = KITTI_SEGMENT_LENGTHS_M
) -> list[SegmentErrors]:
    """KITTI's errors per segment length, for the lengths the drive has a segment of (shorter than the
    ground truth's path).

    As the devkit: a segment starts at every KITTI_STEP_FRAMES-th frame f and ends at the first frame l
    whose distance travelled exceeds f's by the length; its error is E = (est_f^-1 est_l)^-1 (gt_f^-1 gt_l),
    t_err = |t(E)| / length, r_err = angle(E) / length; averaged per length. `gt`, `est`: (n,4,4), no
    alignment needed (segments are relative)."""
    gt, est = np.asarray(gt, np.float64), np.asarray(est, np.float64)
    dist = distance_travelled(gt)
    starts = np.arange(0, len(gt), KITTI_STEP_FRAMES)
    out = []
    for length in lengths_m:
        ends = np.searchsorted(dist, dist[starts] + length, side="right")
        first, last = starts[ends < len(gt)], ends[ends < len(gt)]
        if len(first) == 0:
            continue
        delta_gt = np.linalg.inv(gt[first]) @ gt[last]
        delta_est = np.linalg.inv(est[first]) @ est[last]
        error = np.linalg.inv(delta_est) @ delta_gt
        cos = np.clip((np.trace(error[:, :3, :3], axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
        out.append(
            SegmentErrors(
                length_m=length,
                segments=len(first),
                t_err_pct=float(np.mean(np.linalg.norm(error[:, :3, 3], axis=1)) / length * 100.0),
                r_err_deg_per_100m=float(np.degrees(np.mean(np.arccos(cos))) / length * 100.0),
            )
        )
    return out


def _rpe(ref: PosePath3D, est: PosePath3D, relation: metrics.PoseRelation) -> metrics.RPE:
    from evo.core import metrics

    rpe = metrics.RPE(relation, delta=1, delta_unit=metrics.Unit.frames, all_pairs=False)
    rpe.process_data((ref, est))
    return rpe


def _rpe_rmse(ref: PosePath3D, est: PosePath3D, relation: metrics.PoseRelation) -> float:
    from evo.core import metrics

    return float(_rpe(ref, est, relation).get_statistic(metrics.StatisticsType.rmse))


def kitti_segment_errors(gt: np.ndarray, est: np.ndarray) -> tuple[float | None, float | None]:
    """KITTI segment errors (t_err percent, r_err deg/100 m), or (None, None) below 100 m of path."""
    from kiss_icp.metrics import sequence_error

    t_err_pct, r_err_deg_per_m = sequence_error(np.asarray(gt, np.float64), np.asarray(est, np.float64))
    if not (np.isfinite(t_err_pct) and np.isfinite(r_err_deg_per_m)):
        return None, None
    return float(t_err_pct), float(r_err_deg_per_m) * 100.0


def relative_pose_error(
    gt: np.ndarray, query: int, target: int, relative_pose: np.ndarray
) -> tuple[float, float]:
    """How far a measured relative pose (4,4) = pose_reference^-1 @ pose_query is from the ground truth `gt`.

    Returns (translation error in metres, rotation error in degrees) of gt_relative^-1 @ relative_pose.
    """
    gt_relative = np.linalg.inv(gt[target]) @ gt[query]
    error = np.linalg.inv(gt_relative) @ np.asarray(relative_pose, np.float64)
    angle = np.degrees(np.arccos(np.clip((np.trace(error[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)))
    return float(np.linalg.norm(error[:3, 3])), float(angle)


def trajectory_metrics(gt: np.ndarray, est: np.ndarray) -> TrajectoryMetrics:
    """Score an estimated trajectory `est` (n,4,4) against ground truth `gt` (n,4,4), both in one frame."""
    from evo.core import metrics

    gt, est = np.asarray(gt, np.float64), np.asarray(est, np.float64)
    if gt.shape != est.shape or gt.ndim != 3 or gt.shape[1:] != (4, 4):
        raise ValueError(f"need two (n,4,4) pose arrays of equal length, got {gt.shape} and {est.shape}")
    if len(gt) < 2:
        raise ValueError(f"need at least 2 poses to score a trajectory, got {len(gt)}")
    ref = _path(gt)
    aligned = aligned_trajectory(gt, est)

    anchored = _path(est)
    anchored.align_origin(ref)
    drift = float(_ape(ref, anchored).get_statistic(metrics.StatisticsType.mean))

    unaligned = _path(est)
    t_err, r_err = kitti_segment_errors(gt, est)
    return TrajectoryMetrics(
        frames=len(gt),
        path_length_m=path_length(gt),
        ate_m=aligned.ate_m,
        drift_m=drift,
        rpe_trans_m=_rpe_rmse(ref, unaligned, metrics.PoseRelation.translation_part),
        rpe_rot_deg=_rpe_rmse(ref, unaligned, metrics.PoseRelation.rotation_angle_deg),
        kitti_t_err_pct=t_err,
        kitti_r_err_deg_per_100m=r_err,
        alignment=aligned.alignment,
    )


def _trajectory(poses: np.ndarray, stamps: np.ndarray) -> PoseTrajectory3D:
    from evo.core.trajectory import PoseTrajectory3D

    return PoseTrajectory3D(
        poses_se3=list(nearest_rotations(poses)), timestamps=np.asarray(stamps, np.float64)
    )


def _with_time_axes(
    result: Result, stamps: np.ndarray, ref: PoseTrajectory3D, est: PoseTrajectory3D
) -> Result:
    """The arrays evo_ape / evo_rpe add for timed trajectories (evo_res indexes errors by them); a relative
    error has one value fewer than the poses and, as in evo_rpe, starts at the second pose."""
    skip = len(stamps) - len(result.np_arrays["error_array"])
    result.add_np_array("seconds_from_start", stamps[skip:] - stamps[0])
    result.add_np_array("timestamps", stamps[skip:])
    result.add_np_array("distances_from_start", ref.distances[skip:])
    result.add_np_array("distances", est.distances[skip:])
    return result


def evo_results(gt: np.ndarray, est: np.ndarray, stamps: np.ndarray, name: str) -> tuple[Result, Result]:
    """evo's result objects of `est` (n,4,4) against `gt` (n,4,4), what `evo_ape tum gt est -a
    --save_results` and `evo_rpe tum gt est --delta 1 --delta_unit f --save_results` hold: the APE of the
    translation after SE(3) Umeyama alignment (its rmse is TrajectoryMetrics.ate_m) and the RPE of the
    translation between consecutive frames (its rmse is rpe_trans_m), each with both trajectories (the
    estimate aligned for the APE) and the time axes evo_res reads. `stamps` (n,) seconds; `name` labels the
    estimate (evo_res needs it unique among the results it compares)."""
    from evo.core import metrics

    stamps = np.asarray(stamps, np.float64)
    ref = _trajectory(gt, stamps)
    aligned = _trajectory(est, stamps)
    alignment = align_se3(ref, aligned)
    ape = _ape(ref, aligned).get_result("ground truth", name)
    ape.info["title"] = f"{ape.info['title']}\n(with SE(3) Umeyama alignment)"
    ape.info["alignment"] = alignment
    ape.add_trajectory("ground truth", ref)
    ape.add_trajectory(name, aligned)

    unaligned = _trajectory(est, stamps)
    rpe = _rpe(ref, unaligned, metrics.PoseRelation.translation_part).get_result("ground truth", name)
    rpe.add_trajectory("ground truth", ref)
    rpe.add_trajectory(name, unaligned)
    return _with_time_axes(ape, stamps, ref, aligned), _with_time_axes(rpe, stamps, ref, unaligned)
