"""Returns in the ground truth (slameval.slam.returns) on constructed drives."""

from __future__ import annotations

import numpy as np
import pytest

from slameval.slam.returns import (
    Return,
    ReturnsConfig,
    closed_returns,
    closure_is_wrong,
    ground_truth_returns,
    travelled,
)


def _poses(xy: np.ndarray) -> np.ndarray:
    """(n, 4, 4) poses at the (n, 2) positions (m), z = 0, identity rotation."""
    poses = np.tile(np.eye(4), (len(xy), 1, 1))
    poses[:, :2, 3] = xy
    return poses


def _laps(laps: float, radius: float = 80.0, step: float = 1.0) -> np.ndarray:
    """A drive round a circle of `radius` m, `laps` times, one pose every `step` m."""
    angles = np.arange(0.0, 2 * np.pi * laps, step / radius)
    return _poses(radius * np.c_[np.cos(angles), np.sin(angles)])


def test_a_loop_driven_one_and_a_third_laps_returns_once() -> None:
    poses = _laps(1.3)
    returns = ground_truth_returns(poses, ReturnsConfig())
    assert len(returns) == 1
    # The return begins as the drive comes within 10 m of its start (a 503 m lap) and lasts to the end.
    distance = travelled(poses[:, :3, 3])
    lap = 2 * np.pi * 80.0
    assert distance[returns[0].first] == pytest.approx(lap - 10.0, abs=1.5)
    assert returns[0].last == len(poses) - 1


def test_each_lap_after_the_first_is_a_return() -> None:
    assert len(ground_truth_returns(_laps(2.3), ReturnsConfig())) == 2


def test_an_open_route_never_returns() -> None:
    # An L: 300 m east, then 300 m north; and a U whose legs stay 30 m apart.
    east = np.c_[np.arange(0.0, 300.0), np.zeros(300)]
    north = np.c_[np.full(300, 300.0), np.arange(0.0, 300.0)]
    assert ground_truth_returns(_poses(np.r_[east, north]), ReturnsConfig()) == []
    back = np.c_[np.arange(300.0, 0.0, -1.0), np.full(300, 30.0)]
    u_turn = np.c_[np.full(30, 300.0), np.arange(0.0, 30.0)]
    assert ground_truth_returns(_poses(np.r_[east, u_turn, back]), ReturnsConfig()) == []
    # The same U with its legs 8 m apart: the way back is one return (its first 100 m of driving excepted).
    near = ReturnsConfig()
    back_near = np.c_[np.arange(300.0, 0.0, -1.0), np.full(300, 8.0)]
    returns = ground_truth_returns(_poses(np.r_[east, u_turn[:8], back_near]), near)
    assert len(returns) == 1 and returns[0].last == 300 + 8 + 299


def test_a_short_gap_does_not_split_a_return() -> None:
    # Back along the outward street 6 m beside it, but 12 m off it for 5 frames (16 m of driving from the
    # last revisiting frame to the next): still one pass, unless passes may be at most 5 m apart.
    east = np.c_[np.arange(0.0, 300.0), np.zeros(300)]
    x = np.arange(300.0, 0.0, -1.0)
    back = np.c_[x, np.where(np.abs(x - 100.0) < 3.0, 12.0, 6.0)]
    returns = ground_truth_returns(_poses(np.r_[east, back]), ReturnsConfig())
    assert len(returns) == 1
    config = ReturnsConfig(merge_gap=5.0)
    assert len(ground_truth_returns(_poses(np.r_[east, back]), config)) == 2


def test_closed_returns_and_wrong_closures() -> None:
    returns = [Return(100, 150), Return(400, 420)]
    assert closed_returns(returns, [120, 300]) == [True, False]
    assert closed_returns(returns, []) == [False, False]
    config = ReturnsConfig()
    assert not closure_is_wrong(0.5, 1.0, config)
    assert closure_is_wrong(1.5, 1.0, config) and closure_is_wrong(0.1, 5.0, config)


def test_grazing_a_visited_place_is_no_return() -> None:
    # Round three sides of a block, then south past the start 9.7 m west of it: 4 m of driving within 10 m.
    east = np.c_[np.arange(0.0, 300.0), np.zeros(300)]
    north = np.c_[np.full(200, 300.0), np.arange(0.0, 200.0)]
    west = np.c_[np.arange(300.0, -9.7, -1.0), np.full(310, 200.0)]
    south = np.c_[np.full(300, -9.7), np.arange(200.0, -100.0, -1.0)]
    poses = _poses(np.r_[east, north, west, south])
    assert ground_truth_returns(poses, ReturnsConfig()) == []
    assert len(ground_truth_returns(poses, ReturnsConfig(min_length=0.0))) == 1


def test_only_a_correct_accepted_closure_closes_a_return() -> None:
    from slameval.single_run.results import ClosureRecord, returns_closed

    gt = _laps(1.3)  # one return, from about frame 493 to the end

    def record(query: int, accepted: bool, wrong: bool) -> ClosureRecord:
        return ClosureRecord(
            query_frame=query,
            reference_frame=5,
            source="proximity",
            inliers=None,
            fitness=0.8,
            overlap=0.6,
            structure_overlap=0.5,
            rmse=0.5,
            accepted=accepted,
            gt_translation_error_m=2.0 if wrong else 0.1,
            gt_rotation_error_deg=0.1,
            wrong=wrong,
        )

    config = ReturnsConfig()
    assert returns_closed(gt, [], config) == (1, 0)
    assert returns_closed(gt, [record(520, True, True), record(530, False, False)], config) == (1, 0)
    assert returns_closed(gt, [record(300, True, False)], config) == (1, 0)  # not in the return
    assert returns_closed(gt, [record(520, True, False)], config) == (1, 1)
