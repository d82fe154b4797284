"""A ROS bag, one sequence: a ROS1 `.bag`, a ROS2 bag folder (metadata.yaml) or a bare `.mcap` file, read
through the pure-Python `rosbags` package. The scans are the sensor_msgs/PointCloud2 messages of one topic
(--topic; needed only when the bag has several), in recording order, decoded by
scanio.datasets.pointcloud2; times are their header stamps (seconds). A bag carries no ground truth: poses
come from --poses (KITTI or TUM, LiDAR poses, one per message), else the run is not scored. The sequence is
named after the bag's file (without suffix) or folder; --seq is ignored.

Opening reads the topic once (header stamps and point counts, so that an empty cloud or a pose count that
does not match fails before the work); scan i is then read by its recording time (an indexed look-up).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from itertools import islice
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Connection
from rosbags.rosbag1 import ReaderError as Ros1ReaderError
from rosbags.rosbag2 import ReaderError as Ros2ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, TypesysError, get_typestore

from scanio.datasets.pointcloud2 import decode_points
from scanio.datasets.poses_file import read_scan_poses
from scanio.datasets.registry import DatasetReader, SourceRequest
from scanio.datasets.sequence import SingleSequence, finite_scan
from scanio.errors import InputError
from scanio.kitti import MIN_SCAN_POINTS, normalize_sequence_id
from scanio.progress import Progress
from scanio.scan import Scan

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
BAG_SUFFIXES = (".bag", ".mcap")
ROS2_METADATA = "metadata.yaml"
_BAG_ERRORS = (AnyReaderError, Ros1ReaderError, Ros2ReaderError, SerdeError, TypesysError, OSError, KeyError)


def is_bag(path: Path | None) -> bool:
    """Whether `path` is a .bag or .mcap file or a ROS2 bag folder."""
    if path is None:
        return False
    path = Path(path)
    return (path.is_file() and path.suffix.lower() in BAG_SUFFIXES) or (path / ROS2_METADATA).is_file()


@contextmanager
def _open_bag(bag: Path) -> Iterator[AnyReader]:
    """An open AnyReader of `bag` (ROS2 message definitions from the latest ROS2 release where the bag has
    none); InputError naming the bag when rosbags cannot read it."""
    try:
        reader = AnyReader([bag], default_typestore=get_typestore(Stores.LATEST))
        reader.open()
    except _BAG_ERRORS as err:
        raise InputError(f"{bag}: not a readable bag ({err})") from None
    try:
        yield reader
    except _BAG_ERRORS as err:
        raise InputError(f"{bag}: cannot read the bag ({err})") from None
    finally:
        reader.close()


def _topic_connections(reader: AnyReader, bag: Path, topic: str | None) -> list[Connection]:
    """The connections of the PointCloud2 topic `topic`, or of the bag's only PointCloud2 topic."""
    clouds = sorted({c.topic for c in reader.connections if c.msgtype == POINTCLOUD2})
    if topic is None:
        if len(clouds) != 1:
            found = f"{len(clouds)} PointCloud2 topics ({', '.join(clouds)}); choose one with --topic"
            raise InputError(f"{bag}: {found if clouds else 'no PointCloud2 topic'}")
        topic = clouds[0]
    elif topic not in clouds:
        others = {c.topic: c.msgtype for c in reader.connections}
        problem = f"is {others[topic]}, not PointCloud2" if topic in others else "not found"
        raise InputError(
            f"{bag}: topic {topic} {problem} (PointCloud2 topics: {', '.join(clouds) or 'none'})"
        )
    return [c for c in reader.connections if c.topic == topic]


class BagSequence(SingleSequence):
    """The PointCloud2 messages of one topic of a bag (see the module docstring), read one at a time."""

    def __init__(self, bag: Path, topic: str | None = None, poses: Path | None = None) -> None:
        bag = Path(bag)
        if not bag.exists():
            raise InputError(f"{bag}: missing bag")
        name = bag.resolve().name if bag.is_dir() else bag.stem
        super().__init__(bag, normalize_sequence_id(name))
        with _open_bag(bag) as reader:
            connections = _topic_connections(reader, bag, topic)
            self.topic = connections[0].topic
            log_times, stamps = [], []
            for connection, log_time, raw in reader.messages(connections):
                msg: Any = reader.deserialize(raw, connection.msgtype)
                where = self._where(len(log_times))
                if msg.width * msg.height < MIN_SCAN_POINTS:
                    raise InputError(
                        f"{where}: {msg.width * msg.height} points, fewer than the {MIN_SCAN_POINTS} a scan "
                        "needs (empty cloud)"
                    )
                log_times.append(log_time)
                stamps.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
        if not log_times:
            raise InputError(f"{bag}: topic {self.topic} has no messages")
        self._log_times = np.array(log_times, dtype=np.int64)
        self.times = np.array(stamps, dtype=np.float64)
        back = np.flatnonzero(np.diff(self.times) <= 0)
        if back.size:
            i = int(back[0]) + 1
            raise InputError(
                f"{self._where(i)}: header stamp {self.times[i]!r} s is not after the previous one's"
            )
        self.metadata = {"dataset": "rosbag", "topic": self.topic}
        if poses is not None:
            pose_file = read_scan_poses(poses, len(log_times), bag)
            self.poses = pose_file.poses
            self.metadata |= {"poses_file": str(Path(poses).resolve()), "poses_format": pose_file.format}

    def _where(self, i: int) -> str:
        return f"{self.path} topic {self.topic} message {i}"

    def __len__(self) -> int:
        return len(self._log_times)

    def frame_location(self, i: int) -> str:
        return self._where(i)

    def _read(self, i: int) -> Scan:
        log_time = int(self._log_times[i])
        # Messages recorded in the same nanosecond are told apart by their order.
        rank = i - int(np.searchsorted(self._log_times, log_time))
        with _open_bag(self.path) as reader:
            connections = [c for c in reader.connections if c.topic == self.topic]
            found = reader.messages(connections, start=log_time, stop=log_time + 1)
            connection, _, raw = next(islice(found, rank, None))
            msg = reader.deserialize(raw, connection.msgtype)
        return finite_scan(*decode_points(msg, self._where(i)), self._where(i))


def open_bag(request: SourceRequest, progress: Progress | None = None) -> BagSequence:
    """The bag `request.path`, its PointCloud2 topic `request.topic`, poses from `request.poses` (if any)."""
    if request.path is None:
        raise InputError("the rosbag dataset needs --data BAG (a .bag or .mcap file or a ROS2 bag folder)")
    return BagSequence(request.path, request.topic, request.poses)


ROSBAG_READER = DatasetReader(
    name="rosbag",
    summary="a .bag or .mcap file or a ROS2 bag folder",
    claims=is_bag,
    open=open_bag,
    accepts=frozenset({"poses", "topic"}),
)
