"""The Python API: the README's example as it stands, config trees from keywords, a user's own preprocessor
from a module path and from an installed package's entry point."""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import slameval
from configtree import ConfigError
from scanio.scan import Scan
from slameval.preprocess import (
    PreprocessConfig,
    make_preprocessor,
    plugin_source,
    preprocessor_label,
    preprocessor_names,
)

README = Path(__file__).resolve().parents[1] / "README.md"

PLUGIN = '''
import numpy as np
import slameval

class FarCut(slameval.Preprocessor):
    """Drop every point farther than 10 m from the sensor."""
    name = "far-cut"

    def __call__(self, scan):
        return scan.select(np.linalg.norm(scan.points, axis=1) < 10.0)

class NotOne:
    name = "not-one"
'''


def readme_example() -> str:
    """The first Python block of the README's "Python API" section."""
    section = README.read_text().split("## Python API", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_readme_example_runs_as_a_script(tmp_path: Path) -> None:
    (tmp_path / "example.py").write_text(readme_example())
    env = {**os.environ, "PYTHONPATH": str(README.parent)}
    done = subprocess.run(
        [sys.executable, "example.py"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900
    )
    assert done.returncode == 0, done.stderr
    # printed once: the workers compare spawns import the script without running it
    match = re.fullmatch(r"ATE (\d+\.\d{3}) m, run folder (runs/05/detect-delete\S*)\n", done.stdout)
    assert match and 0.0 < float(match[1]) < 1.0
    assert json.loads((tmp_path / match[2] / "metrics.json").read_text())["frames"] == 40
    with open(tmp_path / "runs/compare.csv", newline="") as f:
        assert [cell["label"] for cell in csv.DictReader(f)] == ["Pure-Dynamic", "Detect & Delete (GT-Seg)"]
    assert (tmp_path / "runs/compare.md").read_text().count("\n") >= 3
    assert (tmp_path / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "Detect &amp; Delete (GT-Seg)" in (tmp_path / "report.html").read_text()


def test_keywords_nest_like_the_yaml_and_files_load(tmp_path: Path) -> None:
    tree = slameval.config_tree(
        slameval.RunConfig,
        seq="07",
        preprocess={"name": "dslr-seg", "seg": "model"},
        **{"slam.loops.enabled": False},
    )
    assert (tree.seq, tree.preprocess.name, tree.preprocess.seg, tree.slam.loops.enabled) == (
        "07",
        "dslr-seg",
        "model",
        False,
    )
    path = tmp_path / "config.json"
    path.write_text(json.dumps({"config": tree.model_dump(mode="json")}))  # as a run's config.json holds it
    again = slameval.config_tree(slameval.RunConfig, path, frames=12)
    assert again.model_copy(update={"frames": None}) == tree and again.frames == 12
    assert slameval.config_tree(slameval.RunConfig, tree) == tree
    with pytest.raises(ConfigError, match="frames=1: frames: Input should be greater than or equal to 2"):
        slameval.config_tree(slameval.RunConfig, frames=1)


MISSPELT = [
    ({"bogus": 1}, "bogus=1: bogus"),
    ({"slam": {"loops": {"enabeld": False}}}, "slam.loops.enabeld=False: slam.loops.enabeld"),
    ({"slam.odometry.data.max_rang": 80}, "slam.odometry.data.max_rang=80: slam.odometry.data.max_rang"),
]


def test_unknown_and_misspelt_fields_are_refused_as_the_command_line_refuses_them(
    tmp_path: Path, cli
) -> None:
    refused = ": no such field (`config dump` lists them)"
    for fields, where in MISSPELT:
        with pytest.raises(ConfigError, match=re.escape(where + refused)):
            slameval.config_tree(slameval.RunConfig, **fields)
    with pytest.raises(ConfigError, match=re.escape("run.bogus=1: run.bogus" + refused)):
        slameval.config_tree(slameval.CompareConfig, run={"bogus": 1})
    # the command line's message for the same field, in a file or in a group given to --set
    (tmp_path / "run.yaml").write_text("slam:\n  loops:\n    enabeld: false\n")
    code, _, err = cli("run", "--config", str(tmp_path / "run.yaml"), "--out", str(tmp_path))
    assert code == 2 and f"slam.loops.enabeld{refused}" in err
    code, _, err = cli("run", "--set", "slam.loops={enabeld: false}", "--out", str(tmp_path))
    assert code == 2 and f"slam.loops.enabeld{refused}" in err
    with pytest.raises(ConfigError, match=re.escape("bogus=1: bogus" + refused)):
        slameval.run(out=tmp_path, bogus=1)  # before any work


def scan(n: int = 200) -> Scan:
    rng = np.random.default_rng(0)
    points = rng.uniform(-20, 20, (n, 3)).astype(np.float32)
    return Scan(points, np.zeros(n, np.float32))


def test_preprocessor_from_a_module_path(
    kitti_head: Path, tmp_path: Path, monkeypatch, cli, run_folder
) -> None:
    (tmp_path / "plugin_mod.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    config = PreprocessConfig(name="plugin_mod:FarCut")
    s = scan()
    kept = make_preprocessor(config)(s)
    assert 0 < len(kept) < len(s) and np.linalg.norm(kept.points, axis=1).max() < 10.0
    assert preprocessor_label(config) == "far-cut"
    out = tmp_path / "runs"
    code, stdout, _ = cli(
        "run", "--preproc", "plugin_mod:FarCut", "--data", str(kitti_head), "--seq", "00", "--out", str(out)
    )
    assert code == 0 and "ATE" in stdout
    run = run_folder(out, "00", "far-cut")
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["run"] == run.name and metrics["slam"]["ate_m"] > 0

    # The plugin's source edited (10 m -> 20 m), as a new process imports it: a run of its own, not the
    # stale one reused; the old source again finds its finished run.
    args = ("run", "--preproc", "plugin_mod:FarCut", "--data", str(kitti_head), "--seq", "00")
    (tmp_path / "plugin_mod.py").write_text(PLUGIN.replace("< 10.0", "< 20.0"))
    monkeypatch.delitem(sys.modules, "plugin_mod")
    code, _, err = cli(*args, "--out", str(out))
    assert code == 0 and "reused" not in err
    edited = [p for p in (out / "00").iterdir() if p != run]
    assert len(edited) == 1 and edited[0].name.startswith("far-cut-")
    assert json.loads((edited[0] / "metrics.json").read_text())["slam"]["ate_m"] != metrics["slam"]["ate_m"]
    (tmp_path / "plugin_mod.py").write_text(PLUGIN)
    monkeypatch.delitem(sys.modules, "plugin_mod")
    stamp = (run / "metrics.json").stat().st_mtime_ns
    code, _, err = cli(*args, "--out", str(out))
    assert code == 0 and "reused the finished run" in err
    assert (run / "metrics.json").stat().st_mtime_ns == stamp and len(list((out / "00").iterdir())) == 2


@pytest.mark.parametrize(
    ("name", "message"),
    [
        (
            "no_such_module:FarCut",
            "preprocessor 'no_such_module:FarCut': cannot load it (ModuleNotFoundError",
        ),
        ("plugin_mod:Missing", "preprocessor 'plugin_mod:Missing': cannot load it (AttributeError"),
        ("plugin_mod:NotOne", "is not a slameval.preprocess.Preprocessor subclass with a name"),
    ],
)
def test_bad_module_paths_exit_2_with_one_line(
    kitti_head: Path, tmp_path: Path, monkeypatch, cli, name: str, message: str
) -> None:
    (tmp_path / "plugin_mod.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    code, _, err = cli(
        "run", "--preproc", name, "--data", str(kitti_head), "--seq", "00", "--out", str(tmp_path)
    )
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_preprocessor_from_an_installed_entry_point(tmp_path: Path, monkeypatch) -> None:
    """An installed distribution declaring `slameval.preprocessors` entry points (a dist-info on the path)."""
    (tmp_path / "plugin_ep.py").write_text(PLUGIN)
    info = tmp_path / "plugin_ep-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: plugin-ep\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[slameval.preprocessors]\nfar-cut-ep = plugin_ep:FarCut\n")
    assert "far-cut-ep" not in preprocessor_names()
    monkeypatch.syspath_prepend(str(tmp_path))
    assert preprocessor_names()[-1] == "far-cut-ep"
    s = scan()
    installed = make_preprocessor(PreprocessConfig(name="far-cut-ep"))
    assert len(installed(s)) < len(s)
    # its runs' identity holds its source and its distribution's (by path: the module file alone)
    by_path = make_preprocessor(PreprocessConfig(name="plugin_ep:FarCut"))
    assert type(by_path) is type(installed)
    assert re.fullmatch(r"[0-9a-f]{12}", plugin_source(installed)) and re.fullmatch(
        r"[0-9a-f]{12}", plugin_source(by_path)
    )
    assert plugin_source(installed) != plugin_source(by_path)
    assert plugin_source(make_preprocessor(PreprocessConfig())) is None
