"""Scoring as the run goes: the cleaned map and the dynamic points removed, fed one scan at a time."""

from __future__ import annotations

import time

import numpy as np

from scanio.scan import Scan, dynamic_mask
from slameval.preprocess import Preprocessor, Segmenting
from slameval.scoring.cleaned_map import ChunkedMap, MapConfig, transform, within_range
from slameval.scoring.dynamic_scores import RemovalTally, SegmentationTally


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
