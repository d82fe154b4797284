"""The configuration of one run: RunConfig, the tree `slameval run --config` reads and config.json
records."""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, Field

from slameval.data.location import data_root
from slameval.preprocess import PreprocessConfig
from slameval.scoring.cleaned_map import MapConfig
from slameval.slam import SlamConfig
from slameval.slam.returns import ReturnsConfig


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


def absolute_paths(config: RunConfig) -> RunConfig:
    """`config` with its data root, poses file and output folder as absolute paths: a run handed to another
    process or node (slameval.executors) reads and writes the same folders whatever its working directory
    and $SLAMEVAL_DATA."""
    poses = None if config.poses is None else config.poses.resolve()
    return config.model_copy(
        update={"data": data_root(config.data).resolve(), "poses": poses, "out": config.out.resolve()}
    )
