"""The pose graph (GTSAM): odometry edges between consecutive frames plus robust loop-closure edges."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Literal

import numpy as np
from pydantic import BaseModel, Field

if TYPE_CHECKING:  # gtsam is imported where a graph is optimised: the config tree needs none of it
    import gtsam


class PoseGraphConfig(BaseModel):
    """Noise models and the robust kernel of the pose graph, optimised with Levenberg-Marquardt."""

    odometry_sigma_translation: float = Field(
        0.05, gt=0, description="Std. dev. of one frame-to-frame odometry edge, per axis (m)."
    )
    odometry_sigma_rotation: float = Field(
        0.002, gt=0, description="Std. dev. of one frame-to-frame odometry edge, per axis (rad)."
    )
    startup_frames: int = Field(
        15,
        ge=0,
        description="The first this many odometry edges get startup_sigma_scale times the sigmas: KISS-ICP's "
        "first registrations, against a map of one or a few scans, are unreliable, and loop closures may "
        "correct them (docs/results/why-the-defaults/).",
    )
    startup_sigma_scale: float = Field(100.0, ge=1, description="Sigma factor of the startup odometry edges.")
    loop_sigma_translation: float = Field(
        0.1, gt=0, description="Std. dev. of a loop-closure edge, per axis (m)."
    )
    loop_sigma_rotation: float = Field(
        0.01, gt=0, description="Std. dev. of a loop-closure edge, per axis (rad)."
    )
    robust_kernel: Literal["huber", "cauchy", "dcs", "gnc", "none"] = Field(
        "gnc",
        description="Robust kernel on loop-closure edges: huber / cauchy / dcs (M-estimators with parameter "
        "kernel_parameter) or gnc (graduated non-convexity, truncated least squares); none: Gaussian.",
    )
    kernel_parameter: float = Field(
        3.0,
        gt=0,
        description="Kernel width in sigmas (huber/cauchy k, dcs phi); for gnc the inlier threshold is "
        "kernel_parameter^2 / 2 on each edge's cost.",
    )
    max_iterations: int = Field(100, ge=1, description="Levenberg-Marquardt iterations at most.")


def _pose3(matrix: np.ndarray) -> gtsam.Pose3:
    import gtsam

    return gtsam.Pose3(np.asarray(matrix, dtype=np.float64))


def _diagonal(sigma_translation: float, sigma_rotation: float) -> gtsam.noiseModel.Diagonal:
    import gtsam

    # GTSAM orders Pose3 tangent vectors as (rotation, translation).
    return gtsam.noiseModel.Diagonal.Sigmas(np.array([sigma_rotation] * 3 + [sigma_translation] * 3))


def _loop_noise(config: PoseGraphConfig) -> gtsam.noiseModel.Base:
    import gtsam

    base = _diagonal(config.loop_sigma_translation, config.loop_sigma_rotation)
    k = config.kernel_parameter
    estimators = {
        "huber": gtsam.noiseModel.mEstimator.Huber,
        "cauchy": gtsam.noiseModel.mEstimator.Cauchy,
        "dcs": gtsam.noiseModel.mEstimator.DCS,
    }
    if config.robust_kernel in estimators:
        return gtsam.noiseModel.Robust.Create(estimators[config.robust_kernel].Create(k), base)
    return base


def optimize_pose_graph(
    odometry_poses: np.ndarray,
    loop_edges: Sequence[tuple[int, int, np.ndarray]],
    config: PoseGraphConfig,
) -> np.ndarray:
    """Poses after optimising the pose graph.

    odometry_poses: (n, 4, 4) sensor -> world poses from odometry (world = frame 0); they give the odometry
    edges (pose_i^-1 @ pose_{i+1}) and the initial estimate. loop_edges: (reference, query,
    T_reference<-query), T a 4x4 relative pose in the LiDAR frame (pose_reference^-1 @ pose_query). Frame 0
    is held fixed. Returns (n, 4, 4) float64; the odometry poses themselves when there are no loop edges.
    """
    poses = np.asarray(odometry_poses, dtype=np.float64)
    if len(loop_edges) == 0 or len(poses) < 2:
        return poses.copy()
    import gtsam

    graph = gtsam.NonlinearFactorGraph()
    initial = gtsam.Values()
    graph.add(gtsam.PriorFactorPose3(0, _pose3(poses[0]), gtsam.noiseModel.Isotropic.Sigma(6, 1e-6)))
    for i, pose in enumerate(poses):
        initial.insert(i, _pose3(pose))
        if i > 0:
            relative = np.linalg.inv(poses[i - 1]) @ pose
            scale = config.startup_sigma_scale if i <= config.startup_frames else 1.0
            noise = _diagonal(
                config.odometry_sigma_translation * scale, config.odometry_sigma_rotation * scale
            )
            graph.add(gtsam.BetweenFactorPose3(i - 1, i, _pose3(relative), noise))
    known_inliers = list(range(graph.size()))
    loop_noise = _loop_noise(config)
    for reference, query, relative in loop_edges:
        graph.add(gtsam.BetweenFactorPose3(int(reference), int(query), _pose3(relative), loop_noise))

    lm_params = gtsam.LevenbergMarquardtParams()
    lm_params.setMaxIterations(config.max_iterations)
    if config.robust_kernel == "gnc":
        params = gtsam.GncLMParams(lm_params)
        params.setLossType(gtsam.GncLossType.TLS)
        params.setKnownInliers(known_inliers)
        optimizer = gtsam.GncLMOptimizer(graph, initial, params)
        optimizer.setInlierCostThresholds(config.kernel_parameter**2 / 2.0)
    else:
        optimizer = gtsam.LevenbergMarquardtOptimizer(graph, initial, lm_params)
    result = optimizer.optimize()
    return np.stack([result.atPose3(i).matrix() for i in range(len(poses))])
