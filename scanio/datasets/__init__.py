"""Scan sources behind one interface (`ScanSequence`) and a registry that picks the reader for a path.

scanio's readers, one per module: `kitti` (a KITTI odometry / SemanticKITTI root), `folder` (a folder of
.bin / .ply / .pcd scans) and `rosbag` (a ROS1 / ROS2 bag or .mcap file with a PointCloud2 topic). A program
builds its registry from FILE_READERS and its own readers (slameval adds SimTown first, in
slameval.data.sources); nothing is registered on import.
"""

from scanio.datasets.folder import FOLDER_READER, FolderSequence
from scanio.datasets.kitti import KITTI_READER
from scanio.datasets.registry import DatasetReader, DatasetRegistry, SourceRequest
from scanio.datasets.rosbag import ROSBAG_READER, BagSequence
from scanio.datasets.sequence import ScanSequence

# scanio's readers in the order --data is matched against them: a KITTI root (sequences/) before a folder
# of scans, a bag folder (metadata.yaml) claimed by no other.
FILE_READERS: tuple[DatasetReader, ...] = (KITTI_READER, FOLDER_READER, ROSBAG_READER)

__all__ = [
    "FILE_READERS",
    "FOLDER_READER",
    "KITTI_READER",
    "ROSBAG_READER",
    "BagSequence",
    "DatasetReader",
    "DatasetRegistry",
    "FolderSequence",
    "ScanSequence",
    "SourceRequest",
]
