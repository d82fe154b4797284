"""The SLAM backend: KISS-ICP odometry, loop closure (proximity and MapClosures candidates, ICP-verified), a
GTSAM pose graph; slameval.slam.returns judges the closures against the ground truth."""

from slameval.slam.backend import BackendFailure, OdometryBackend, SensorLayout
from slameval.slam.graph import PoseGraphConfig, optimize_pose_graph
from slameval.slam.loops import LoopClosure, LoopClosureConfig, LoopDetector
from slameval.slam.odometry import KissIcpOdometry, OdometryConfig
from slameval.slam.slam import SlamConfig, SlamResult, run_slam

__all__ = [
    "LoopClosure",
    "LoopClosureConfig",
    "LoopDetector",
    "BackendFailure",
    "KissIcpOdometry",
    "OdometryBackend",
    "SensorLayout",
    "OdometryConfig",
    "PoseGraphConfig",
    "SlamConfig",
    "SlamResult",
    "optimize_pose_graph",
    "run_slam",
]
