"""`slameval report`: the page of a real small comparison and sweep, rendered in headless Chromium; the
comparison table read back from compare.csv; escaping; bad folders."""

from __future__ import annotations

import base64
import csv
import html
import json
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from slameval.grids.cells import CompareCell
from slameval.grids.compare_table import markdown_table
from slameval.grids.dynamism_sweep import DensityLevel, crossing
from slameval.grids.rows import CompareRow
from slameval.grids.summary import summarise
from slameval.report import report_html
from slameval.runs_folder import ComparisonResult, DynamismSweepFiles, RunsFolder, read_runs_folder
from slameval.single_run.results import RunMetrics

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def trial(seed: int, ate: float, name: str, label: str) -> CompareRow:
    return CompareRow(
        sequence="05" if seed == 0 else f"05-t{seed}", traffic_seed=seed, run=name, label=label, frames=30,
        ate_m=ate, odometry_ate_m=ate, drift_m=2 * ate, rpe_trans_m=0.01, rpe_rot_deg=0.05, loop_closures=1,
        wrong_closures=0, chamfer_m2=None, static_pct=90.0, stationary_dynamic_pct=7.0,
        moving_dynamic_pct=3.0,
    )  # fmt: skip


def as_csv_row(cell: CompareCell) -> dict[str, str]:
    """The cell as csv.DictReader reads back what write_comparison writes."""
    return {k: "" if v is None else str(v) for k, v in cell.csv_row("the method").items()}


def test_a_compare_csv_row_reads_back_as_its_cell() -> None:
    seeds = list(range(5))
    reference = [trial(k, 0.04 + 0.001 * k, "pure-dynamic", "Pure-Dynamic") for k in seeds]
    halved = [trial(k, 0.02 + 0.0007 * k, "dslr", "DSLR") for k in seeds]
    cells = [summarise("05", seeds, reference, None), summarise("05", seeds, halved, reference)]
    assert cells[1].verdict == "better" and cells[1].values["chamfer_m2"] is None
    assert [CompareCell.from_csv_row(as_csv_row(c)) for c in cells] == cells
    one = summarise("05", None, [trial(0, 0.02, "dslr", "DSLR")], reference[:1])
    assert CompareCell.from_csv_row(as_csv_row(one)) == one and one.versus_reference.ratio_ci is None
    # the column named `preprocessor` before its rename to `run`
    older = {("preprocessor" if k == "run" else k): v for k, v in as_csv_row(cells[1]).items()}
    assert CompareCell.from_csv_row(older) == cells[1]


def test_text_from_the_files_is_escaped() -> None:
    reference = [trial(0, 0.04, "pure-dynamic", "Pure-Dynamic")]
    cell = summarise("05", None, [trial(0, 0.02, "x", '<script>alert(1)</script> & "q"')], reference)
    comparison = ComparisonResult(folder=Path("a<b"), cells=[cell], rows=[], method="m <i>", figures=[])
    page = report_html(RunsFolder(root=Path("/r"), comparisons=[comparison]))
    assert "<script>alert" not in page and "&lt;script&gt;alert(1)&lt;/script&gt; &amp; &quot;q&quot;" in page
    assert "a&lt;b/compare.csv" in page and "m &lt;i&gt;" in page
    assert page.count("<script>") == 1  # the page's own


def test_a_missing_or_empty_folder_exits_2_with_one_line(tmp_path, cli) -> None:
    code, _, err = cli("report", str(tmp_path / "missing"), "-o", str(tmp_path / "pages"))
    assert code == 2 and err == f"slameval: error: {tmp_path / 'missing'}: no such folder\n"
    (tmp_path / "empty" / "sub").mkdir(parents=True)
    code, _, err = cli("report", str(tmp_path / "empty"), "-o", str(tmp_path / "pages"))
    assert code == 2 and err.count("\n") == 1 and "no results in it" in err and "Traceback" not in err
    assert not (tmp_path / "pages").exists()


def test_report_out_is_a_folder_as_in_every_command(tmp_path, cli) -> None:
    code, _, err = cli("report", str(tmp_path), "--out", str(tmp_path / "page.html"))
    assert code == 2 and "--out" in err and "names a folder (the page is OUT/report.html)" in err
    (tmp_path / "file").write_text("")
    code, _, err = cli("report", str(tmp_path / "missing"), "-o", str(tmp_path / "file"))
    assert code == 2 and err.startswith(f"slameval: error: --out {tmp_path / 'file'}: cannot write there")


@pytest.fixture(scope="module")
def runs_dir(simtown_root: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real small comparison (05 over traffic seeds 0 1, Detect & Delete against Pure-Dynamic, 6 frames,
    odometry), a one-level noise sweep on it, and a `dslr eval --json`-shaped report."""
    from slameval.api import compare
    from slameval.grids.srt_sweep import SweepConfig, run_sweep
    from slameval.single_run.config import RunConfig

    out = tmp_path_factory.mktemp("report") / "runs"
    run = {"data": simtown_root, "out": out, "frames": 6, "chamfer_frames": 2, "slam.loops.enabled": False}
    compare(seqs=["05"], traffic_seeds=[0, 1], preprocessors=["detect-delete"], run=run)
    loops = {"slam": {"loops": {"enabled": False}}}
    base = RunConfig(seq="05", data=simtown_root, out=out, frames=6, chamfer_frames=2, **loops)
    run_sweep(SweepConfig(run=base, levels=[0.3], jobs=1, chamfer_frames=2))
    table = {"DSLR": {"chamfer_m2": 0.05, "chamfer_sum": 1.2, "emd_m": 0.3}, "CHCP-AE": {"chamfer_m2": 0.2}}
    (out / "eval.json").write_text(json.dumps({"frames": 3, "table": table, "lqi": {"spearman_noise": 0.9}}))
    return out


class PageParser(HTMLParser):
    """The tables (rows of (text, class) cells) and the img elements' attributes of an HTML page."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: list[list[list[tuple[str, str]]]] = []
        self.images: list[dict[str, str]] = []
        self._cell: list[str] | None = None
        self._class = ""

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        attributes = {k: v or "" for k, v in attrs}
        if tag == "table":
            self.tables.append([])
        elif tag == "tr":
            self.tables[-1].append([])
        elif tag in ("td", "th"):
            self._cell, self._class = [], attributes.get("class", "")
        elif tag == "img":
            self.images.append(attributes)

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)

    def handle_endtag(self, tag: str) -> None:
        if tag in ("td", "th") and self._cell is not None:
            self.tables[-1][-1].append(("".join(self._cell), self._class))
            self._cell = None


def test_the_report_of_a_comparison_and_a_sweep_in_headless_chromium(runs_dir, tmp_path, cli) -> None:
    page = tmp_path / "pages" / "report.html"
    code, _, err = cli("report", str(runs_dir), "-o", str(page.parent))
    assert code == 0, err
    text = page.read_text()
    assert not re.search(r'(src|href)="(?!data:|#)', text)  # nothing to fetch: every figure is embedded
    written = sorted(p.relative_to(runs_dir).as_posix() for p in runs_dir.rglob("*.png"))
    assert sum(p.endswith("/trajectory.png") for p in written) == 4 + 2  # the comparison runs, the sweep runs
    assert {"05/compare-ate.png", "05/compare.png", "05-t1/compare.png"} <= set(written)
    assert "05/sweep-noise-odometry-first6/sweep.png" in written
    pngs = {(runs_dir / p).read_bytes() for p in written}
    if CHROMIUM is None:
        pytest.skip("chromium is not installed (scripts/test.sh installs Debian's chromium)")
    browser = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars"]
    dom = subprocess.run(
        [*browser, "--dump-dom", page.as_uri()], capture_output=True, text=True, timeout=120, check=True
    ).stdout
    parsed = PageParser()
    parsed.feed(dom)

    # the comparison's cells, read from compare.csv: one row per preprocessor, verdict cells classed
    cells = [CompareCell.from_csv_row(r) for r in csv.DictReader(open(runs_dir / "compare.csv", newline=""))]
    header, *rows = parsed.tables[0]
    columns = [h for h, _ in header]
    assert columns[:8] == [
        "seq",
        "backend",
        "preprocessor",
        "N",
        "seeds",
        "ATE (m)",
        "ATE ratio [95% CI]",
        "verdict",
    ]
    assert [(r[2][0], r[3][0], r[4][0]) for r in rows] == [
        ("Pure-Dynamic", "2", "0 1"),
        ("Detect & Delete (GT-Seg)", "2", "0 1"),
    ]
    verdicts = [r[columns.index("verdict")] for r in rows]
    assert verdicts == [
        ("reference", "verdict verdict-reference"),
        ("no decision (N = 2 < 4 pairs)", "verdict verdict-no-decision"),
    ]
    ate = cells[1].values["ate_m"]
    assert rows[1][columns.index("ATE (m)")][0] == f"{ate.mean:.3f} ± {ate.sd:.3f}"
    assert markdown_table(cells) == (runs_dir / "compare.md").read_text()  # compare.csv holds the table
    # every trial, the reconstruction report, the sweep's levels, the runs' metrics
    trials = next(t for t in parsed.tables if t[0][0][0] == "sequence")
    assert len(trials) - 1 == 4
    reconstruction = next(t for t in parsed.tables if t[0][0][0] == "method")
    assert [r[0][0] for r in reconstruction[1:]] == ["DSLR", "CHCP-AE"] and reconstruction[1][1][0] == "0.05"
    sweep = next(t for t in parsed.tables if t[0][0][0] == "sigma_m")
    assert [r[0][0] for r in sweep[1:]] == ["0", "0.3"]
    runs = next(t for t in parsed.tables if t[0][0][0] == "run folder")
    assert len(runs) - 1 == 6 and "slam.ate_m" in [h for h, _ in runs[0]]

    # every PNG embedded once, decoded by the browser (the page's script records naturalWidth on load)
    embedded = [base64.b64decode(img["src"].split(",", 1)[1]) for img in parsed.images]
    assert all(img["src"].startswith("data:image/png;base64,") for img in parsed.images)
    assert all(png.startswith(PNG_SIGNATURE) for png in embedded)
    assert len(embedded) == len(pngs) and set(embedded) == pngs
    assert all(int(img["data-natural-width"]) > 100 for img in parsed.images)

    # a click on a header sorts by its column, a second click the other way (the page's script, run on a
    # copy of the page with the clicks added; each order recorded on <body>)
    clicked = tmp_path / "clicked.html"
    click = """<script>
const table = document.querySelector("table"), th = table.tHead.rows[0].cells[5];
const order = () => [...table.tBodies[0].rows].map((row) => row.cells[2].textContent).join("|");
th.click(); document.body.dataset.first = order(); th.click(); document.body.dataset.second = order();
</script>"""
    clicked.write_text(text.replace("</body>", click + "</body>"))
    dom = subprocess.run(
        [*browser, "--dump-dom", clicked.as_uri()], capture_output=True, text=True, timeout=120, check=True
    ).stdout
    orders = {k: html.unescape(v).split("|") for k, v in re.findall(r'data-(first|second)="([^"]*)"', dom)}
    by_ate = [c.label for c in sorted(cells, key=lambda c: c.values["ate_m"].mean)]
    assert orders == {"first": by_ate, "second": by_ate[::-1]}

    shot = tmp_path / "report.png"
    subprocess.run(
        [*browser, f"--screenshot={shot}", "--window-size=1280,1600", page.as_uri()],
        capture_output=True, timeout=120, check=True,
    )  # fmt: skip
    pixels = np.asarray(Image.open(shot).convert("L"), dtype=np.float64)
    assert pixels.shape == (1600, 1280)
    assert (pixels < 200).mean() > 0.02 and pixels.std() > 20  # text, table borders, figures: not blank


def test_a_dynamism_sweep_shows_its_crossings_and_every_cell() -> None:
    seeds = [0, 1]
    levels = []
    for density, ate in (("none", 0.04), ("jam", 0.1)):
        md = 3.0 if density == "none" else 20.0
        rows = [
            trial(k, ate + 0.001 * k, "pure-dynamic", "Pure-Dynamic").model_copy(
                update={"moving_dynamic_pct": md}
            )
            for k in seeds
        ]
        cells = [summarise("05", seeds, rows, None)]
        levels.append(
            DensityLevel(density=density, movers_per_100m=0 if density == "none" else 8, sequence="05",
                         cells=cells, rows=rows)
        )  # fmt: skip
    crossings = [crossing(levels, 0, 2.0)]
    sweep = DynamismSweepFiles(folder=Path("05/dynamism-seeds-0-1"), config={"k": 2.0}, levels=levels,
                               crossings=crossings, figures=[])  # fmt: skip
    parsed = PageParser()
    parsed.feed(report_html(RunsFolder(root=Path("/r"), dynamism_sweeps=[sweep])))
    crossing_table, cell_table = parsed.tables
    assert crossing_table[1][0][0] == "Pure-Dynamic" and float(crossing_table[1][3][0]) == pytest.approx(
        crossings[0].md_pct, abs=0.05
    )
    assert [r[0][0] for r in cell_table[1:]] == ["none (0/100 m)", "jam (8/100 m)"]
    assert all(r[8] == ("reference", "verdict verdict-reference") for r in cell_table[1:])


def test_files_that_do_not_read_are_listed_not_fatal(runs_dir, tmp_path) -> None:
    broken = tmp_path / "runs"
    shutil.copytree(runs_dir, broken)
    (broken / "05" / "sweep-noise-odometry-first6" / "sweep.json").write_text('{"levels": 3}')
    (broken / "extra").mkdir()
    (broken / "extra" / "compare.csv").write_text("a,b\n1,2\n")
    found = read_runs_folder(broken)
    assert len(found.comparisons) == 1 and not found.srt_sweeps and len(found.reconstruction) == 1
    assert len(found.skipped) == 2
    assert any(s.startswith("extra/compare.csv: not a compare table") for s in found.skipped)
    assert "Files left out" in report_html(found)


def test_unreadable_runs_are_named_on_the_page_and_on_stderr_and_none_readable_exits_2(tmp_path, cli) -> None:
    """A run folder whose metrics.json is corrupt, is not RunMetrics' or has no config.json beside it."""
    metrics = RunMetrics(
        sequence="05", run="pure-dynamic", frames=6, seconds=1.0, frames_per_second=6.0, slam=None,
        odometry=None, closures_accepted=0, closures_rejected=0, closures_wrong=None,
    ).model_dump_json()  # fmt: skip
    runs = tmp_path / "runs"

    def run_folder(name: str, metrics: str, config: str | None = '{"run": {}}') -> None:
        folder = runs / "05" / name
        folder.mkdir(parents=True)
        (folder / "metrics.json").write_text(metrics)
        if config is not None:
            (folder / "config.json").write_text(config)

    run_folder("corrupt", '{"sequence": "05", ')
    run_folder("schema", json.dumps({**json.loads(metrics), "frames": "six"}))
    run_folder("no-config", metrics, config=None)
    reasons = [
        "05/corrupt: metrics.json: not a readable JSON file (Expecting property name",
        "05/no-config: no config.json beside metrics.json, so not a run folder of slameval",
        "05/schema: metrics.json: not the metrics of a run of this slameval (frames: Input should be a "
        "valid integer",
    ]
    code, _, err = cli("report", str(runs))
    lines = err.strip().splitlines()
    assert code == 2 and "Traceback" not in err and not (runs / "report.html").exists()
    assert lines[-1] == (
        f"slameval: error: {runs}: none of its results could be read (3 left out, named above); "
        "no report written"
    )
    prefix = "slameval: warning: left out of the report: "
    warned = [line.removeprefix(prefix) for line in lines if line.startswith(prefix)]
    assert len(warned) == 3 and all(any(w.startswith(r) for w in warned) for r in reasons), err
    run_folder("good", metrics)
    code, _, err = cli("report", str(runs))
    page = (runs / "report.html").read_text()
    assert code == 0 and err.count("slameval: warning: left out of the report: ") == 3
    assert "Runs (1)" in page and all(html.escape(r, quote=True) in page for r in reasons)
