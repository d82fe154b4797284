"""The package's folders are its layers: no module imports a name from the package face `slameval` (which
imports the API, and through it everything), the imports between subpackages and modules run one way (no
circle), and the old module paths still import, warning that they moved."""

from __future__ import annotations

import ast
import importlib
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


def test_no_module_imports_a_name_from_the_package_face() -> None:
    modules = _modules()
    face = sorted(
        name for name, path in modules.items() if name != "slameval" and "slameval" in _imports(path, modules)
    )
    assert face == []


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
        ("slameval.run_figures", "run_dir_figures", "slameval.figures.run_figures"),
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


def test_the_grids_figures_and_report_modules_stay_short() -> None:
    modules = _modules()
    layered = [name for name in modules if name.split(".")[1:2] in (["grids"], ["figures"], ["report"])]
    assert len(layered) > 15
    long = {name: n for name in layered if (n := len(modules[name].read_text().splitlines())) > 450}
    assert long == {}
