"""The figures that show error: what they draw is what the metrics score."""

from __future__ import annotations

from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from scanio.errors import InputError
from scanio.scan import Scan
from slameval.data import birdseye
from slameval.data.class_colours import (
    CLASS_COLOURS,
    MIN_DELTA_E,
    cielab,
    closest_pair,
    delta_e_2000,
)
from slameval.figures.plots import spread_figure
from slameval.grids.compare_figures import trajectory_figures
from slameval.grids.rows import CompareRow
from slameval.scoring.metrics import (
    aligned_trajectory,
    kitti_segment_errors,
    segment_errors_by_length,
    trajectory_metrics,
)
from slameval.single_run import rundir
from slameval.single_run.results import CLOSURE_COLUMNS
from slameval.single_run.run_figures import (
    left_out_figures,
    read_closures,
    run_figures,
    write_missing_figures,
)
from slameval.single_run.trajectory_files import write_tum_trajectory


def se3(yaw: float, xyz) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    pose = np.eye(4)
    pose[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    pose[:3, 3] = xyz
    return pose


def loop(n: int = 400, radius: float = 40.0) -> np.ndarray:
    """A closed circular drive, 2 pi 40 m = 251 m, facing along the circle."""
    angles = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.array([se3(a + np.pi / 2, (radius * np.cos(a), radius * np.sin(a), 0.0)) for a in angles])


def drifting(gt: np.ndarray, yaw_per_step: float, offset: np.ndarray) -> np.ndarray:
    """gt's steps with a small yaw error each and a wobble, started from `offset` (another world frame)."""
    est = [offset]
    for i in range(1, len(gt)):
        step = np.linalg.inv(gt[i - 1]) @ gt[i]
        est.append(est[-1] @ step @ se3(yaw_per_step, (0.0, 0.02 * np.sin(i / 7), 0.0)))
    return np.array(est)


@pytest.fixture(scope="module")
def drive() -> dict[str, np.ndarray]:
    gt = loop()
    offset = se3(0.7, (5.0, -3.0, 1.0))
    return {
        "gt": gt,
        "slam": drifting(gt, 1e-5, offset),
        "odometry": drifting(gt, 2e-4, offset),
    }


CLOSURES = [(380, 2, False), (395, 10, True)]


def by_gid(fig: Figure, gid: str):
    found = [a for ax in fig.axes for a in [*ax.lines, *ax.collections, *ax.texts] if a.get_gid() == gid]
    assert len(found) == 1, f"{gid}: {len(found)} artists"
    return found[0]


def test_the_trajectory_is_drawn_as_ate_scores_it(drive) -> None:
    figures = run_figures("sequence 05", drive["slam"], drive["odometry"], drive["gt"], CLOSURES)
    assert list(figures) == [rundir.PLOT_FILE, rundir.APE_PLOT_FILE, rundir.SEGMENTS_PLOT_FILE]
    fig = figures[rundir.PLOT_FILE]
    scored = aligned_trajectory(drive["gt"], drive["slam"])
    # The metric's own alignment: its RMSE is the ATE of metrics.json, and the alignment moved the estimate
    # from its own world (offset by metres) onto the ground truth.
    ate = trajectory_metrics(drive["gt"], drive["slam"]).ate_m
    assert scored.ate_m == pytest.approx(ate, rel=1e-12) and 0.01 < ate < 1.0
    line = by_gid(fig, "estimate")
    assert isinstance(line, LineCollection)
    segments = np.array(line.get_segments())
    xy = scored.poses[:, :2, 3]
    np.testing.assert_allclose(segments[:, 0], xy[:-1], atol=1e-9, rtol=0)
    np.testing.assert_allclose(segments[:, 1], xy[1:], atol=1e-9, rtol=0)
    np.testing.assert_allclose(line.get_array(), 0.5 * (scored.ape_m[:-1] + scored.ape_m[1:]), atol=1e-12)
    assert line.get_cmap().name == "viridis"  # perceptually uniform, not evo's jet
    # The odometry lies above SLAM's line, dashed, in a colour viridis lacks: visible where they coincide.
    odometry = by_gid(fig, "odometry")
    assert odometry.get_zorder() > line.get_zorder() and odometry.get_linestyle() == "--"
    assert odometry.get_color() == "tab:red"
    np.testing.assert_allclose(by_gid(fig, "gt").get_xydata(), drive["gt"][:, :2, 3], atol=1e-12)
    assert f"ATE {ate:.3f} m" in fig.axes[0].get_title()
    assert any("APE" in ax.get_ylabel() for ax in fig.axes[1:])  # the colour bar
    # Each closure: a line between its two aligned poses, labelled with both frame ids.
    for query, reference, wrong in CLOSURES:
        marker = by_gid(fig, f"closure {query}-{reference}")
        np.testing.assert_allclose(marker.get_xydata(), xy[[query, reference]], atol=1e-9)
        assert marker.get_color() == ("magenta" if wrong else "black")
        assert by_gid(fig, f"closure label {query}-{reference}").get_text() == f"{query}\u2194{reference}"


def test_ape_along_the_drive_and_the_kitti_segments(drive) -> None:
    gt, slam = drive["gt"], drive["slam"]
    figures = run_figures("seq", slam, drive["odometry"], gt, CLOSURES)
    scored = aligned_trajectory(gt, slam)
    ape = by_gid(figures[rundir.APE_PLOT_FILE], f"ape SLAM (ATE {scored.ate_m:.3f} m)")
    distance = ape.get_xdata()
    assert distance[0] == 0.0 and distance[-1] == pytest.approx(2 * np.pi * 40 * 399 / 400, rel=1e-3)
    np.testing.assert_allclose(ape.get_ydata(), scored.ape_m, atol=1e-12)
    assert by_gid(figures[rundir.APE_PLOT_FILE], f"closure at {distance[380]}")

    # A 251 m drive: segments of 100 and 200 m only, the values of segment_errors_by_length.
    errors = segment_errors_by_length(gt, slam)
    t_err = by_gid(figures[rundir.SEGMENTS_PLOT_FILE], "t_err SLAM")
    assert list(t_err.get_xdata()) == [100.0, 200.0] == [e.length_m for e in errors]
    np.testing.assert_allclose(t_err.get_ydata(), [e.t_err_pct for e in errors])
    r_err = by_gid(figures[rundir.SEGMENTS_PLOT_FILE], "r_err odometry")
    odometry_errors = segment_errors_by_length(gt, drive["odometry"])
    np.testing.assert_allclose(r_err.get_ydata(), [e.r_err_deg_per_100m for e in odometry_errors])
    # 2e-4 rad of yaw per 0.63 m step: about 1.8 deg per 100 m, as the devkit measures it.
    assert odometry_errors[0].r_err_deg_per_100m == pytest.approx(np.degrees(2e-4) / 0.628 * 100, rel=0.05)


def test_a_drive_shorter_than_the_shortest_segment_has_no_segments_figure(drive, tmp_path: Path) -> None:
    short = {name: poses[:100] for name, poses in drive.items()}  # 62 m
    figures = run_figures("seq", short["slam"], short["odometry"], short["gt"], [])
    assert list(figures) == [rundir.PLOT_FILE, rundir.APE_PLOT_FILE]
    assert left_out_figures(short["gt"]) == {
        rundir.SEGMENTS_PLOT_FILE: "the 62.2 m drive is shorter than KITTI's shortest segment (100 m)"
    }
    assert left_out_figures(drive["gt"]) == {} and left_out_figures(None) == {}
    run = tmp_path / "05" / "pure-dynamic"
    write_run(run, short, closures=((90, 2, True),))
    assert write_missing_figures(run) == [rundir.PLOT_FILE, rundir.APE_PLOT_FILE]
    assert write_missing_figures(run) == []  # complete without it: nothing drawn again


def test_the_spread_of_one_trial_is_dots_from_zero_and_of_several_boxes() -> None:
    notes = {"ref": "", "other": "×1.10"}
    one = spread_figure("t", {"ref": [0.5], "other": [0.55]}, notes, "ATE (m)").axes[0]
    # Two dots and the reference's mean: no box, whisker or median line of a single value.
    assert [len(line.get_xdata()) for line in one.lines] == [1, 1, 2]
    assert one.get_ylim() == pytest.approx((0.0, 1.15 * 0.55))
    assert one.get_legend().get_texts()[0].get_text() == "ref mean (ratio 1)"
    several = spread_figure("t", {"ref": [0.5, 0.6, 0.7], "other": [0.55]}, notes, "ATE (m)").axes[0]
    assert len(several.lines) > 3 and several.get_ylim()[0] == 0.0  # the reference's box


def test_segment_errors_average_to_kiss_icps_port_of_the_devkit(drive) -> None:
    gt, odometry = drive["gt"], drive["odometry"]
    errors = segment_errors_by_length(gt, odometry)
    n = sum(e.segments for e in errors)
    t_err, r_err = kitti_segment_errors(gt, odometry)
    assert sum(e.t_err_pct * e.segments for e in errors) / n == pytest.approx(t_err, rel=1e-4)
    assert sum(e.r_err_deg_per_100m * e.segments for e in errors) / n == pytest.approx(r_err, rel=1e-3)
    # Frames 0, 10, ... with more than 100 m (200 m) of the 250.7 m ahead: 0-230 (0-80).
    assert [e.segments for e in errors] == [24, 9]
    assert segment_errors_by_length(gt[:100], odometry[:100]) == []  # 62 m: no segment


def write_run(
    folder: Path, drive, label_run: str = "pure-dynamic", closures=((380, 2, True), (390, 5, False))
) -> None:
    folder.mkdir(parents=True)
    stamps = np.arange(len(drive["gt"])) * 0.1
    for name, poses in (("poses", drive["slam"]), ("odometry", drive["odometry"]), ("gt", drive["gt"])):
        write_tum_trajectory(rundir.trajectory_path(folder, name, "tum"), poses, stamps)
    rows = [
        {c: None for c in CLOSURE_COLUMNS}
        | {"query_frame": q, "reference_frame": r, "accepted": accepted, "wrong": False}
        for q, r, accepted in closures
    ]
    rundir.write_csv(folder / rundir.CLOSURES_FILE, rows, CLOSURE_COLUMNS)
    rundir.write_json(folder / rundir.METRICS_FILE, {"sequence": "05", "run": label_run})


def test_a_finished_run_without_the_figures_gets_them(drive, tmp_path: Path) -> None:
    run = tmp_path / "05" / "pure-dynamic"
    write_run(run, drive)
    assert read_closures(run / rundir.CLOSURES_FILE) == [(380, 2, False)]  # the accepted one
    written = write_missing_figures(run)
    assert written == [rundir.PLOT_FILE, rundir.APE_PLOT_FILE, rundir.SEGMENTS_PLOT_FILE]
    for name in written:
        assert matplotlib.image.imread(run / name).shape[2] in (3, 4)
        assert not list(run.glob(f".{name}*"))  # no temp file left
    assert write_missing_figures(run) == []


def test_the_comparison_overlays_the_ape_under_readable_names(drive, tmp_path, monkeypatch) -> None:
    runs = {
        "pure-dynamic": "Pure-Dynamic",
        "dslr-seg-gt-movable-range-image-dslr-41200002-on-rays": "DSLR-Seg (GT-Seg)",
    }
    rows = []
    for i, (run, label) in enumerate(runs.items()):
        write_run(tmp_path / "05" / run, drive if i == 0 else drive | {"slam": drive["odometry"]}, run)
        row = dict.fromkeys(CompareRow.model_fields) | {"sequence": "05", "run": run, "label": label}
        rows.append(
            CompareRow.model_validate(row | {"frames": 400, "loop_closures": 0, "backend": "kiss-icp"})
        )
    drawn: dict[str, Figure] = {}
    # compare_figures imports save_figure from slameval.figures.plots where it draws
    monkeypatch.setattr(
        "slameval.figures.plots.save_figure", lambda fig, path: drawn.setdefault(path.name, fig)
    )
    paths = trajectory_figures(tmp_path, rows)
    assert [p.name for p in paths] == ["compare.png", "compare-ape.png"]
    legend = [t.get_text() for t in drawn["compare-ape.png"].axes[0].get_legend().get_texts()]
    ates = [aligned_trajectory(drive["gt"], drive[k]).ate_m for k in ("slam", "odometry")]
    assert legend == [f"Pure-Dynamic (ATE {ates[0]:.3f} m)", f"DSLR-Seg (GT-Seg) (ATE {ates[1]:.3f} m)"]
    # compare.png draws the trajectories aligned as they are scored.
    lines = drawn["compare.png"].axes[0].lines
    np.testing.assert_allclose(
        lines[1].get_xydata(), aligned_trajectory(drive["gt"], drive["slam"]).poses[:, :2, 3], atol=1e-6
    )


def test_delta_e_2000_matches_the_published_test_pairs() -> None:
    # Sharma, Wu and Dalal (2005), table 1: pairs 1, 7, 17 and 34.
    pairs = [
        ((50.0, 2.6772, -79.7751), (50.0, 0.0, -82.7485), 2.0425),
        ((50.0, 0.0, 0.0), (50.0, -1.0, 2.0), 2.3669),
        ((50.0, 2.5, 0.0), (73.0, 25.0, -18.0), 27.1492),
        ((2.0776, 0.0795, -1.135), (0.9033, -0.0636, -0.5514), 0.9082),
    ]
    for lab1, lab2, expected in pairs:
        assert delta_e_2000(np.array(lab1), np.array(lab2)) == pytest.approx(expected, abs=1e-4)
    np.testing.assert_allclose(cielab(np.array([255, 255, 255])), [100.0, 0.0, 0.0], atol=1e-3)


def test_no_two_class_colours_look_alike() -> None:
    distance, first, second = closest_pair()
    assert distance >= MIN_DELTA_E, f"{first} and {second} are {distance:.1f} apart"
    names = {name: rgb for name, rgb in CLASS_COLOURS.values()}
    person, sign = cielab(np.array(names["person"])), cielab(np.array(names["traffic-sign"]))
    assert delta_e_2000(person, sign) > 40  # both red in SemanticKITTI's map


def test_the_route_map_has_a_class_legend(monkeypatch, tmp_path: Path) -> None:
    drawn: list[Figure] = []
    monkeypatch.setattr(birdseye, "_save", lambda fig, out: drawn.append(fig))
    rng = np.random.default_rng(0)
    points = rng.uniform(-10, 10, (200, 3)).astype(np.float32)
    labels = np.repeat(np.array([40, 30, 81, 252], dtype=np.uint32), 50)
    scans = [Scan(points, np.zeros(200, np.float32), labels)] * 2
    poses = np.array([np.eye(4), se3(0.1, (2.0, 0.0, 0.0))])
    birdseye.route_birdseye(scans, poses, poses, tmp_path / "route.png")
    texts = [t.get_text() for t in drawn[0].axes[0].get_legend().get_texts()]
    assert texts == ["route", "start", "person", "road", "traffic-sign", "moving-car"]


def test_a_closures_file_of_another_layout_is_an_input_error_naming_it(tmp_path: Path) -> None:
    path = tmp_path / rundir.CLOSURES_FILE
    path.write_text("query_frame,target_frame,accepted,wrong\n597,0,True,False\n")  # an older layout
    with pytest.raises(InputError, match=f"{path}: not a loop_closures.csv of this version"):
        read_closures(path)
