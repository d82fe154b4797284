"""`slameval compare` over traffic seeds: cells, the paired comparison in Markdown and CSV, end to end."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import pytest
from rich.console import Console
from rich.table import Table

from slameval.cli.compare import terminal_table
from slameval.grids.cells import CELL_COLUMNS, REFERENCE_VERDICT
from slameval.grids.compare_table import markdown_table
from slameval.grids.rows import CompareRow
from slameval.grids.summary import summarise
from slameval.grids.trials import table_sequence, trial_sequences, with_reference
from slameval.preprocess import PreprocessConfig, preprocessor_label
from slameval.single_run.rundir import METRICS_FILE


def trial(seed: int, ate: float, name: str = "dslr-seg-gt") -> CompareRow:
    label = "Pure-Dynamic" if name == "pure-dynamic" else "DSLR-Seg (GT-Seg)"
    return CompareRow(
        sequence="05" if seed == 0 else f"05-t{seed}", traffic_seed=seed, run=name, label=label,
        frames=30,
        ate_m=ate, odometry_ate_m=ate, drift_m=2 * ate, rpe_trans_m=0.01, rpe_rot_deg=0.05,
        loop_closures=seed % 2, wrong_closures=0, chamfer_m2=0.5, static_pct=90.0, stationary_dynamic_pct=7.0,
        moving_dynamic_pct=3.0,
    )  # fmt: skip


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_trials_are_the_drives_traffic_variants() -> None:
    assert trial_sequences("05", None) == [(None, "05")]
    assert trial_sequences("05", [0, 2]) == [(0, "05"), (2, "05-t2")]
    assert trial_sequences("05-platoon-dense-t2", [0, 1]) == [
        (0, "05-platoon-dense"),
        (1, "05-platoon-dense-t1"),
    ]
    assert table_sequence("5-t3", [1, 2]) == "05" and table_sequence("5", None) == "05"
    # nothing moves at density none, whatever the seed: the seeds are one trial
    assert trial_sequences("05-none", [0, 1, 2]) == [(0, "05-none")]
    assert trial_sequences("05-platoon-d0-t2", [1, 2]) == [(1, "05-platoon-d0")]


def test_the_reference_runs_first_and_is_added_when_missing() -> None:
    seg = PreprocessConfig(name="dslr-seg", seg="model")
    assert [p.name for p in with_reference([seg])] == ["pure-dynamic", "dslr-seg"]
    assert [p.name for p in with_reference([seg, PreprocessConfig()])] == ["pure-dynamic", "dslr-seg"]
    assert preprocessor_label(seg) == "DSLR-Seg (Model-Seg)"
    assert preprocessor_label(PreprocessConfig(name="detect-delete")) == "Detect & Delete (GT-Seg)"


def test_cells_carry_n_spread_interval_and_verdict() -> None:
    seeds = list(range(8))
    reference = [trial(k, 0.04 + 0.005 * k, "pure-dynamic") for k in seeds]
    halved = [trial(k, (0.02 + 0.0025 * k) * (1.05 if k % 2 else 0.95)) for k in seeds]
    base = summarise("05", seeds, reference, None)
    cell = summarise("05", seeds, halved, reference)
    assert base.verdict == REFERENCE_VERDICT and base.versus_reference is None
    assert cell.n == 8 and cell.verdict == "better" and cell.versus_reference.ratio_ci[1] < 1
    assert cell.values["ate_m"].n == 8 and cell.values["ate_m"].sd > 0
    assert cell.wrong_closures == 0 and cell.values["loop_closures"].mean == pytest.approx(0.5)
    table = markdown_table([base, cell])
    lines = table.splitlines()
    assert lines[0].startswith("| seq | backend | preprocessor | N | ATE (m) |")
    assert "| 05 | kiss-icp | DSLR-Seg (GT-Seg) | 8 | 0.029 ± 0.007 |" in lines[3] and lines[3].endswith(
        "| better |"
    )
    assert "N = 8 traffic seeds (0 1 2 3 4 5 6 7)" in table and "percentile bootstrap" in table
    assert "better if the whole ratio interval is below 1" in table
    row = cell.csv_row("the method")
    assert set(row) == set(CELL_COLUMNS)
    assert row["n"] == 8 and row["traffic_seeds"] == "0 1 2 3 4 5 6 7" and row["ate_ratio_ci_high"] < 1


def printed(table: Table, width: int = 80) -> list[str]:
    out = io.StringIO()
    Console(file=out, width=width, color_system=None).print(table)
    return out.getvalue().splitlines()


def test_the_terminal_table_is_the_essentials_in_80_columns() -> None:
    seeds = list(range(8))
    reference = [trial(k, 0.04 + 0.005 * k, "pure-dynamic") for k in seeds]
    halved = [trial(k, (0.02 + 0.0025 * k) * (1.05 if k % 2 else 0.95)) for k in seeds]
    cells = [summarise("05", seeds, reference, None), summarise("05", seeds, halved, reference)]
    lines = printed(terminal_table(cells))
    headers = [h.strip() for h in lines[0].split("  ") if h.strip()]
    assert headers == ["seq", "preprocessor", "N", "ATE (m)", "ratio [95% CI]", "verdict"]
    assert len(lines) == 4  # header, rule, a row a line: nothing wrapped in 80 columns
    paired = cells[1].versus_reference
    low, high = paired.ratio_ci
    assert f"{paired.ratio:.2f} [{low:.2f}, {high:.2f}]" in lines[3] and lines[3].rstrip().endswith("better")
    assert "0.029 ± 0.007" in lines[3] and "DSLR-Seg (GT-Seg)" in lines[3]
    other = cells[1].model_copy(update={"backend": "mad-icp"})
    assert "backend" in printed(terminal_table([*cells, other]))[0]  # only with several backends


def test_one_trial_is_no_decision() -> None:
    reference = [trial(0, 0.04, "pure-dynamic")]
    cell = summarise("05", None, [trial(0, 0.02)], reference)
    assert cell.n == 1 and cell.verdict == "no decision (1 trial)" and cell.values["ate_m"].sd is None
    table = markdown_table([cell])
    assert "| 0.020 |" in table and "N = 1: one run per cell" in table


def test_compare_over_two_traffic_seeds_end_to_end(simtown_root, tmp_path, cli) -> None:
    out = tmp_path / "runs"
    args = ["compare", "--seq", "05", "--traffic-seeds", "0", "1", "--preproc", "detect-delete"]
    args += ["--data", str(simtown_root), "--out", str(out), "--no-loop-closure"]
    code, stdout, err = cli(*args)
    assert code == 0, err
    assert "N = 2 traffic seeds (0 1)" in (out / "compare.md").read_text()
    cells = read_csv(out / "compare.csv")
    assert list(cells[0]) == list(CELL_COLUMNS)
    assert [c["label"] for c in cells] == ["Pure-Dynamic", "Detect & Delete (GT-Seg)"]  # reference added
    assert all(c["n"] == "2" and c["traffic_seeds"] == "0 1" for c in cells)
    assert cells[0]["verdict"] == "reference"
    assert cells[1]["verdict"] == "no decision (N = 2 < 4 pairs)" and cells[1]["ate_ratio_ci_low"] == ""
    runs = read_csv(out / "compare-runs.csv")
    assert (
        sorted((r["sequence"], r["traffic_seed"]) for r in runs) == [("05", "0")] * 2 + [("05-t1", "1")] * 2
    )
    # the cell is the mean and the ratio the geometric mean of the trials
    ate = {(r["sequence"], r["run"].split("-")[0]): float(r["ate_m"]) for r in runs}
    assert float(cells[1]["ate_m"]) == pytest.approx((ate["05", "detect"] + ate["05-t1", "detect"]) / 2)
    ratio = (ate["05", "detect"] / ate["05", "pure"] * ate["05-t1", "detect"] / ate["05-t1", "pure"]) ** 0.5
    assert float(cells[1]["ate_ratio"]) == pytest.approx(ratio)
    assert (out / "05" / "compare-ate.png").stat().st_size > 10_000
    assert (out / "05-t1" / "compare.png").is_file()
    # a rerun reuses every run
    stamps = {p: p.stat().st_mtime_ns for p in out.glob(f"*/*/{METRICS_FILE}")}
    assert len(stamps) == 4
    code, _, _ = cli(*args)
    assert code == 0 and {p: p.stat().st_mtime_ns for p in stamps} == stamps


def test_seed_flags_exclude_each_other_and_missing_variants_fail_early(simtown_root, tmp_path, cli) -> None:
    base = ["compare", "--seq", "05", "--data", str(simtown_root), "--out", str(tmp_path), "--frames", "3"]
    code, _, err = cli(*base, "--traffic-seeds", "0", "1", "--seeds", "2")
    assert code == 2 and "exclude each other" in err and "Traceback" not in err
    code, _, err = cli(*base, "--seeds", "3")
    assert code == 2 and "no sequence 05-t2 under" in err
    assert not list(tmp_path.rglob(METRICS_FILE))
