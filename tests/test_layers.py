"""The package's folders are its layers: no module imports a name from the package face `slameval` (which
imports the API, and through it everything), the imports between subpackages and modules run one way (no
circle), the layers below the one-trajectory run import nothing of it, the old module paths still import,
warning that they moved, and a module over about 450 lines holds one named concern."""

from __future__ import annotations

import ast
import importlib
import re
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "slameval"


def _modules() -> dict[str, Path]:
    """Module name -> file of every module of slameval."""
    modules = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return modules


def _imports(path: Path, modules: dict[str, Path]) -> set[str]:
    """The slameval modules `path` imports anywhere (inside functions too); `from slameval import NAME` of a
    name that is no module counts as importing the face `slameval`."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names if alias.name.split(".")[0] == "slameval"}
        elif (
            isinstance(node, ast.ImportFrom)
            and node.level == 0
            and (node.module or "").startswith("slameval")
        ):
            for alias in node.names:
                name = f"{node.module}.{alias.name}"
                found.add(name if name in modules else node.module)
    return found


def _layer(module: str) -> str:
    """The node of the layer graph: a subpackage of slameval as a whole, else the module itself."""
    parts = module.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 and (PACKAGE / parts[1]).is_dir() else module


def test_no_module_imports_an_old_module_path() -> None:
    modules = _modules()
    aliases = {name for name, path in modules.items() if "__getattr__ = moved_module(" in path.read_text()}
    assert {"slameval.comparison", "slameval.sweeps", "slameval.plots"} <= aliases
    importers = {name: sorted(_imports(path, modules) & aliases) for name, path in modules.items()}
    assert {name: found for name, found in importers.items() if found} == {}


def test_the_layers_import_one_way() -> None:
    modules = _modules()
    edges: dict[str, set[str]] = {}
    for name, path in modules.items():
        for target in _imports(path, modules):
            if _layer(target) != _layer(name):
                edges.setdefault(_layer(name), set()).add(_layer(target))
    done: set[str] = set()

    def circle(node: str, path: list[str]) -> list[str] | None:
        if node in path:
            return [*path[path.index(node) :], node]
        if node in done:
            return None
        for target in sorted(edges.get(node, ())):
            found = circle(target, [*path, node])
            if found:
                return found
        done.add(node)
        return None

    circles = [c for c in (circle(node, []) for node in sorted(edges)) if c]
    assert circles == []


@pytest.mark.parametrize(
    ("old", "name", "new"),
    [
        ("slameval.comparison", "run_comparison", "slameval.grids.compare"),
        ("slameval.comparison", "summarise", "slameval.grids.summary"),
        ("slameval.sweeps", "SweepConfig", "slameval.grids.srt_sweep"),
        ("slameval.sweeps", "first_crossing", "slameval.grids.summary"),
        ("slameval.dynamism_sweep", "DynamismSweepConfig", "slameval.grids.dynamism_sweep"),
        ("slameval.executors", "CellsFailed", "slameval.grids.executors"),
        ("slameval.paired_stats", "paired_comparison", "slameval.grids.paired_stats"),
        ("slameval.plots", "save_figure", "slameval.figures.plots"),
        ("slameval.run_figures", "run_dir_figures", "slameval.single_run.run_figures"),
        ("slameval.data.simtown", "builtin_config", "simtown.catalogue"),
        ("slameval.data.town", "generate_town", "simtown.town"),
        ("slameval.data.traffic", "plan_traffic", "simtown.traffic"),
        ("slameval.data.lidar", "Lidar", "simtown.lidar"),
        ("slameval.data.dynamism", "sequence_dynamism", "simtown.dynamism"),
        ("slameval.evaluate", "evaluate", "slameval.single_run.evaluate"),
        ("slameval.rundir", "config_tag", "slameval.single_run.rundir"),
        ("slameval.trajectory_files", "write_tum_trajectory", "slameval.single_run.trajectory_files"),
        ("slameval.metrics", "trajectory_metrics", "slameval.scoring.metrics"),
        ("slameval.dynamic_scores", "RemovalTally", "slameval.scoring.dynamic_scores"),
        ("slameval.reconstruction_error", "static_chamfer", "slameval.scoring.reconstruction_error"),
        ("slameval.cleaned_map", "ChunkedMap", "slameval.scoring.cleaned_map"),
    ],
)
def test_an_old_module_path_still_imports_and_warns(old: str, name: str, new: str) -> None:
    moved = importlib.import_module(new)  # its own imports' warnings before the alias's
    sys.modules.pop(old, None)  # the alias warns on its first import
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        alias = importlib.import_module(old)
    assert [str(w.message).split(":")[0] for w in caught if w.category is DeprecationWarning] == [
        f"{old} is deprecated"
    ]
    assert getattr(alias, name) is getattr(moved, name)
    with pytest.raises(AttributeError, match=f"module '{old}' has no attribute 'nothing'"):
        alias.nothing  # noqa: B018


def test_the_report_names_keep_their_module_path() -> None:
    from slameval.report import ReportConfig, report_html, write_report
    from slameval.report.page import ReportConfig as page_config

    assert ReportConfig is page_config and callable(report_html) and callable(write_report)


ROOT = Path(__file__).resolve().parents[1]


def _imported(package: str) -> dict[str, set[str]]:
    """For each module file of `package` (a folder under the repository root, or a module without its
    .py), every module it imports, at its top or inside a function."""
    found: dict[str, set[str]] = {}
    single = (ROOT / package).with_suffix(".py")
    for path in [single] if single.is_file() else sorted((ROOT / package).rglob("*.py")):
        names: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                names.add(node.module)
                names.update(f"{node.module}.{alias.name}" for alias in node.names)
        found[str(path.relative_to(ROOT))] = names
    return found


def test_simtown_imports_scanio_and_itself_only() -> None:
    for module, names in _imported("simtown").items():
        ours = {name.split(".")[0] for name in names} & {"slameval", "dslr", "configtree"}
        assert not ours, f"{module} imports {sorted(ours)}"


# The layers below the one-trajectory run (slameval.single_run): none of them imports it.
BELOW_THE_RUN = ("simtown", "slameval/data", "slameval/scoring", "slameval/slam", "slameval/preprocess")


@pytest.mark.parametrize("layer", BELOW_THE_RUN)
def test_the_layers_below_the_run_import_nothing_of_it(layer: str) -> None:
    for module, names in _imported(layer).items():
        up = sorted(name for name in names if name.startswith("slameval.single_run"))
        assert not up, f"{module} imports {up}"


def test_no_module_imports_the_package_face() -> None:
    """slameval's __init__ (slameval.__version__, slameval.run ...) is for users: a module inside the
    packages that imported a name from it, not a submodule, would run back up through every layer."""
    submodules = {path.stem for path in (ROOT / "slameval").iterdir() if path.suffix in (".py", "")}
    for package in ("slameval", "simtown", "dslr"):
        for path in sorted((ROOT / package).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.ImportFrom) and node.module == "slameval":
                    face = {alias.name for alias in node.names} - submodules
                    assert not face, f"{path.relative_to(ROOT)} imports {sorted(face)} from slameval's face"


def test_the_version_is_the_installed_metadata_or_a_marker_without_it() -> None:
    import importlib.metadata

    import dslr
    import slameval
    from slameval import version

    assert slameval.__version__ == version.__version__ == importlib.metadata.version("slameval")
    assert dslr.__version__ == slameval.__version__
    code = (
        "import importlib.metadata as m\n"
        "def missing(name): raise m.PackageNotFoundError(name)\n"
        "m.version = missing\n"
        "from slameval.version import __version__; print(__version__)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "0+unknown"


def test_no_dated_measurement_in_the_code() -> None:
    """A timing with its date goes stale unseen in a comment: docs/results/revisions.md holds them."""
    dated = re.compile(r"\b20[0-9]{2}-[01][0-9]-[0-3][0-9]\b")
    for package in ("slameval", "simtown", "dslr", "scanio", "configtree"):
        for path in sorted((ROOT / package).rglob("*.py")):
            for number, line in enumerate(path.read_text().splitlines(), start=1):
                assert not dated.search(line), f"{path.relative_to(ROOT)}:{number}: {line.strip()}"


def test_every_folder_of_modules_is_a_package_setuptools_installs() -> None:
    for package in ("slameval", "simtown", "scanio", "configtree", "dslr"):
        for folder in {path.parent for path in (ROOT / package).rglob("*.py")}:
            assert (folder / "__init__.py").is_file(), f"{folder.relative_to(ROOT)} has no __init__.py"


# The modules of these layers over about 450 lines, each with the one concern that makes it long.
LONG_MODULES = {
    "simtown/town.py": "the town's static world: terrain, roads, buildings, trees and parked cars as meshes",
    "simtown/traffic.py": "moving cars and pedestrians: their plans, the scenarios, their meshes per scan",
    "slameval/slam/loops.py": "loop closure: the candidates (proximity, MapClosures) and their verification",
    "scanio/kitti.py": "the KITTI / SemanticKITTI layout: scans, labels, poses, calib, times (read, write)",
    "dslr/train.py": "the DSLR training stages and the optimiser loop (checkpoints, resume, logs) they share",
}


@pytest.mark.parametrize(
    "layer",
    [
        *BELOW_THE_RUN,
        *("slameval/single_run", "slameval/grids", "slameval/figures", "slameval/report", "slameval/cli"),
        *("dslr", "scanio", "configtree"),
    ],
)
def test_a_module_over_450_lines_holds_one_named_concern(layer: str) -> None:
    for module in _imported(layer):
        lines = len((ROOT / module).read_text().splitlines())
        assert lines <= 450 or module in LONG_MODULES, f"{module}: {lines} lines"
