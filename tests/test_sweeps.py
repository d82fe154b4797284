"""Corruption preprocessors, the threshold rule, and `slameval srt-sweep` end to end on real KITTI scans."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from scanio.errors import InputError
from scanio.scan import Scan
from slameval.cli import main
from slameval.grids.srt_sweep import (
    CSV_FILE,
    JSON_FILE,
    PLOT_FILE,
    TRIALS_FILE,
    SweepConfig,
    SweepLevel,
    SweepPoint,
    estimate_threshold,
    first_crossing,
    run_sweep,
    summarise_level,
    sweep_levels,
)
from slameval.preprocess import (
    GaussianNoise,
    PreprocessConfig,
    StaticSubsample,
    make_preprocessor,
    preprocessor_names,
)
from slameval.single_run.config import RunConfig
from slameval.single_run.rundir import METRICS_FILE

ROAD, CAR, MOVING_CAR = 40, 10, 252


def labelled_scan(n: int = 20_000, seed: int = 1) -> Scan:
    """Random points: 60% road, 30% parked car, 10% moving car."""
    rng = np.random.default_rng(seed)
    labels = rng.choice(np.array([ROAD, CAR, MOVING_CAR], np.uint32), size=n, p=[0.6, 0.3, 0.1])
    points = rng.uniform(-50, 50, size=(n, 3)).astype(np.float32)
    return Scan(points, rng.uniform(0, 1, n).astype(np.float32), labels, rings=np.arange(n, dtype=np.int16))


def test_gaussian_noise_has_the_right_sigma_and_is_seeded() -> None:
    scan = labelled_scan()
    config = PreprocessConfig(name="gaussian-noise", noise_sigma_m=0.1, corruption_seed=3)
    noisy = make_preprocessor(config)(scan)
    delta = (noisy.points - scan.points).astype(np.float64)
    assert noisy.points.dtype == np.float32 and noisy.points.shape == scan.points.shape
    assert np.std(delta, axis=0) == pytest.approx([0.1, 0.1, 0.1], rel=0.03)
    assert np.abs(delta.mean(axis=0)).max() < 0.005
    assert np.array_equal(noisy.labels, scan.labels) and np.array_equal(noisy.intensity, scan.intensity)
    again = GaussianNoise(config)(scan)
    assert np.array_equal(again.points, noisy.points)  # same seed, same noise
    other = GaussianNoise(config.model_copy(update={"corruption_seed": 4}))(scan)
    assert not np.array_equal(other.points, noisy.points)
    assert GaussianNoise(PreprocessConfig(name="gaussian-noise"))(scan) is scan  # sigma 0: untouched


@pytest.mark.parametrize("dynamic_classes", ["movable", "moving"])
def test_static_subsample_keeps_the_fraction_of_static_points_and_every_dynamic_one(dynamic_classes) -> None:
    scan = labelled_scan()
    config = PreprocessConfig(
        name="static-subsample", static_keep_fraction=0.3, dynamic_classes=dynamic_classes, corruption_seed=5
    )
    kept = StaticSubsample(config)(scan)
    dynamic = {MOVING_CAR} if dynamic_classes == "moving" else {CAR, MOVING_CAR}
    is_dynamic = np.isin(scan.labels, list(dynamic))
    kept_dynamic = np.isin(kept.labels, list(dynamic))
    assert kept_dynamic.sum() == is_dynamic.sum()
    assert np.array_equal(kept.points[kept_dynamic], scan.points[is_dynamic])  # untouched, in order
    assert (~kept_dynamic).sum() == round(0.3 * (~is_dynamic).sum())
    assert np.all(np.diff(kept.rings.astype(np.int64)) > 0)  # original order kept
    assert np.array_equal(StaticSubsample(config)(scan).points, kept.points)  # seeded


def test_static_subsample_extremes_and_missing_labels() -> None:
    scan = labelled_scan(2_000)
    everything = StaticSubsample(PreprocessConfig(name="static-subsample", static_keep_fraction=1.0))(scan)
    assert np.array_equal(everything.points, scan.points)
    nothing = StaticSubsample(PreprocessConfig(name="static-subsample", static_keep_fraction=0.0))(scan)
    assert set(np.unique(nothing.labels)) == {CAR, MOVING_CAR}
    with pytest.raises(InputError, match="needs per-point labels"):
        StaticSubsample(PreprocessConfig(name="static-subsample"))(Scan(scan.points, scan.intensity))


def test_corruptions_are_registered_but_left_out_of_all() -> None:
    assert "gaussian-noise" not in preprocessor_names() and "static-subsample" not in preprocessor_names()
    assert {"gaussian-noise", "static-subsample"} <= set(preprocessor_names(include_corruptions=True))
    assert make_preprocessor(PreprocessConfig(name="static-subsample")).needs_labels


def test_first_crossing_interpolates_and_reports_no_crossing() -> None:
    # Rising curve: crosses 2.0 between (1, 1.5) and (2, 3.0), at 1 + 0.5 / 1.5.
    assert first_crossing([0, 1, 2, 3], [1.0, 1.5, 3.0, 4.0], 2.0) == pytest.approx(4 / 3)
    # Only the first crossing counts, even if the curve falls back later.
    assert first_crossing([0, 1, 2, 3], [1.0, 2.5, 1.0, 5.0], 2.0) == pytest.approx(2 / 3)
    # Walking x downwards (fractions kept 1 -> 0.25): crosses between 0.5 and 0.25.
    assert first_crossing([1.0, 0.5, 0.25], [1.0, 1.5, 2.5], 2.0) == pytest.approx(0.375)
    assert first_crossing([0, 1, 2], [1.0, 1.9, 2.0], 2.0) is None  # reaching the threshold is not exceeding
    assert first_crossing([0, 1], [3.0, 4.0], 2.0) == 0.0


def _trial(level: float, chamfer: float | None, ate: float, seed: int | None = None) -> SweepPoint:
    return SweepPoint(
        level=level, traffic_seed=seed, corruption_seed=seed or 0, chamfer=chamfer, ate_m=ate,
        odometry_ate_m=ate, drift_m=ate, rpe_trans_m=0.1, rpe_rot_deg=0.1, closures=0, wrong_closures=0,
        run=Path("r"), reused=False,
    )  # fmt: skip


def _point(level: float, chamfer: float | None, ate: float) -> SweepLevel:
    return summarise_level([_trial(level, chamfer, ate)])


def test_a_level_is_the_mean_and_sd_of_its_trials() -> None:
    level = summarise_level([_trial(0.1, 0.02, 0.5, 0), _trial(0.1, 0.04, 0.7, 1), _trial(0.1, 0.03, 0.9, 2)])
    assert level.n == 3 and level.ate_m == pytest.approx(0.7) and level.sd["ate_m"] == pytest.approx(0.2)
    assert level.chamfer == pytest.approx(0.03) and level.wrong_closures == 0
    assert _point(0.0, None, 0.5).sd["ate_m"] is None and _point(0.0, None, 0.5).chamfer is None


def test_threshold_rule_on_synthetic_sweeps() -> None:
    noise = [_point(0.0, 0.0, 0.5), _point(0.1, 0.06, 0.6), _point(0.5, 1.5, 2.0), _point(1.0, 6.0, 3.0)]
    srt = estimate_threshold(noise, "noise", k=2.0)
    assert srt.crossed and srt.threshold_ate_m == pytest.approx(1.0)
    assert srt.value == pytest.approx(0.06 + (1.0 - 0.6) / (2.0 - 0.6) * (1.5 - 0.06))
    assert estimate_threshold(noise, "noise", k=10.0).value is None
    assert not estimate_threshold(noise, "noise", k=10.0).crossed
    fractions = [_point(1.0, None, 0.2), _point(0.5, None, 0.3), _point(0.2, None, 0.6)]
    half = estimate_threshold(fractions, "static-fraction", k=2.0)
    assert half.value == pytest.approx(0.5 - (0.4 - 0.3) / (0.6 - 0.3) * 0.3)


def test_sweep_levels_add_the_clean_level_and_reject_bad_ones() -> None:
    assert sweep_levels(SweepConfig(levels=[0.5, 0.1])) == [0.0, 0.1, 0.5]
    assert sweep_levels(SweepConfig(mode="static-fraction", levels=[0.2, 0.5])) == [1.0, 0.5, 0.2]
    assert sweep_levels(SweepConfig())[0] == 0.0 and len(sweep_levels(SweepConfig())) == 9
    with pytest.raises(InputError, match=r"in \[0, 1\]"):
        sweep_levels(SweepConfig(mode="static-fraction", levels=[1.5]))
    with pytest.raises(InputError, match=">= 0 m"):
        sweep_levels(SweepConfig(levels=[-0.1]))


def slameval(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], *args: str):
    monkeypatch.setattr(sys, "argv", ["slameval", *args])
    with pytest.raises(SystemExit) as exit_info:
        main()
    out, err = capsys.readouterr()
    return exit_info.value.code, out, err


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_noise_sweep_writes_csv_and_figure_and_resumes(kitti_head, tmp_path, monkeypatch, capsys) -> None:
    out = tmp_path / "runs"
    args = ["srt-sweep", "--seq", "00", "--data", str(kitti_head), "--out", str(out), "--levels", "0.3"]
    args += ["--frames", "4", "--jobs", "2", "--chamfer-frames", "2", "--mark", "dslr=0.01", "chcp-ae=0.4"]
    report = tmp_path / "eval.json"  # the shape `dslr eval --json` writes
    report.write_text(json.dumps({"frames": 3, "table": {"DSLR-Seg": {"chamfer_m2": 0.02, "emd_m": 0.1}}}))
    args += ["--marks-from", str(report)]
    code, stdout, err = slameval(monkeypatch, capsys, *args)
    assert code == 0, err
    assert "sigma" in stdout and "rule: SRT" in stdout and "dslr: CD 0.01 m²" in stdout
    assert "DSLR-Seg: CD 0.02 m²" in stdout
    folder = out / "00" / "sweep-noise-first4"
    rows = read_csv(folder / CSV_FILE)
    assert list(rows[0])[:5] == ["sigma_m", "n", "chamfer_mean_sq_m2", "chamfer_mean_sq_m2_sd", "ate_m"]
    assert [float(r["sigma_m"]) for r in rows] == [0.0, 0.3]
    assert float(rows[0]["chamfer_mean_sq_m2"]) == 0.0
    assert all(r["n"] == "1" and r["ate_m_sd"] == "" for r in rows)  # one trial per level: no sd
    # Dense real scans: nearest neighbours sit closer than the noise, so CD is below 2 x 3 sigma^2.
    assert 0.01 < float(rows[1]["chamfer_mean_sq_m2"]) < 6 * 0.3**2
    trials = read_csv(folder / TRIALS_FILE)
    assert [t["traffic_seed"] for t in trials] == ["", ""]
    runs = [out / t["run"] for t in trials]
    for row, run in zip(rows, runs, strict=True):
        assert float(row["ate_m"]) == pytest.approx(
            json.loads((run / METRICS_FILE).read_text())["slam"]["ate_m"]
        )
    assert matplotlib.image.imread(folder / PLOT_FILE).shape[2] in (3, 4)
    assert (folder / JSON_FILE).is_file()

    stamps = [(run / METRICS_FILE).stat().st_mtime_ns for run in runs]
    again = run_sweep(
        SweepConfig(
            run=RunConfig(seq="00", data=kitti_head, out=out, frames=4),
            levels=[0.3],
            executor={"jobs": 1},
            chamfer_frames=2,
        )
    )
    assert all(p.reused for p in again.points)
    assert [p.run for p in again.points] == runs
    assert [(run / METRICS_FILE).stat().st_mtime_ns for run in runs] == stamps
    assert [p.ate_m for p in again.points] == pytest.approx([float(r["ate_m"]) for r in rows])


def test_static_fraction_sweep_end_to_end(labelled_kitti_head, tmp_path) -> None:
    config = SweepConfig(
        mode="static-fraction",
        run=RunConfig(seq="00", data=labelled_kitti_head, out=tmp_path, frames=4),
        levels=[0.5],
        executor={"jobs": 1},
    )
    result = run_sweep(config)
    rows = read_csv(result.csv)
    assert list(rows[0])[:3] == ["static_fraction_kept", "n", "ate_m"]
    assert [float(r["static_fraction_kept"]) for r in rows] == [1.0, 0.5]
    assert result.folder == tmp_path / "00" / "sweep-static-fraction-first4"
    assert result.threshold.reference_ate_m == pytest.approx(float(rows[0]["ate_m"]))
    assert result.threshold.crossed == (result.threshold.value is not None)


def test_sweep_bad_input_exits_2(kitti_head, tmp_path, monkeypatch, capsys) -> None:
    base = ["srt-sweep", "--seq", "00", "--data", str(kitti_head), "--out", str(tmp_path)]
    code, _, err = slameval(monkeypatch, capsys, *base, "--mode", "static-fraction")
    assert code == 2 and "has no labels" in err and "Traceback" not in err
    code, _, err = slameval(monkeypatch, capsys, *base, "--mode", "static-fraction", "--levels", "1.5")
    assert code == 2 and "[0, 1]" in err
    code, _, err = slameval(monkeypatch, capsys, *base, "--mark", "dslr")
    assert code == 2 and "NAME=CD" in err
    code, _, err = slameval(monkeypatch, capsys, *base, "--k", "1")
    assert code == 2 and err.startswith("slameval: error: --k 1.0: k: Input should be greater than 1")
    report = tmp_path / "not-a-report.json"
    report.write_text('{"frames": 3}')
    code, _, err = slameval(monkeypatch, capsys, *base, "--marks-from", str(report))
    assert code == 2 and f"{report}: not a `dslr eval --json` report" in err
    code, _, err = slameval(monkeypatch, capsys, *base, "--marks-from", str(tmp_path / "missing.json"))
    assert code == 2 and "missing.json: missing" in err
    assert not list(tmp_path.rglob(CSV_FILE))


def test_a_seeded_sweep_runs_each_level_per_traffic_seed(simtown_root, tmp_path) -> None:
    run = RunConfig(seq="05", data=simtown_root, out=tmp_path, frames=8, slam={"loops": {"enabled": False}})
    config = SweepConfig(
        run=run, levels=[0.3], executor={"jobs": 1}, chamfer_frames=2, traffic_seeds=[0, 1], seed=5,
    )  # fmt: skip
    result = run_sweep(config)
    assert result.folder == tmp_path / "05" / "sweep-noise-odometry-first8-seeds-0-1"
    trials = read_csv(result.trials_csv)
    assert [(t["sigma_m"], t["traffic_seed"], t["corruption_seed"]) for t in trials] == [
        ("0.0", "0", "5"), ("0.0", "1", "6"), ("0.3", "0", "5"), ("0.3", "1", "6"),
    ]  # fmt: skip
    assert [t["run"].split("/")[0] for t in trials] == ["05", "05-t1", "05", "05-t1"]
    levels = read_csv(result.csv)
    assert [r["n"] for r in levels] == ["2", "2"]
    noisy = [float(t["ate_m"]) for t in trials[2:]]
    assert float(levels[1]["ate_m"]) == pytest.approx(np.mean(noisy))
    assert float(levels[1]["ate_m_sd"]) == pytest.approx(np.std(noisy, ddof=1))
    assert result.threshold.reference_ate_m == pytest.approx(np.mean([float(t["ate_m"]) for t in trials[:2]]))
    assert matplotlib.image.imread(result.figure).shape[2] in (3, 4)
