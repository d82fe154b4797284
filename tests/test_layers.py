"""The package's layers as its folders show them: a lower layer imports nothing of a higher one, the version
comes from the installed metadata, the module paths that moved still import, with a warning, and dated
measurements live in docs/results, not in the code."""

from __future__ import annotations

import ast
import importlib
import re
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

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

    import slameval
    from slameval import version

    assert slameval.__version__ == version.__version__ == importlib.metadata.version("slameval")
    code = (
        "import importlib.metadata as m\n"
        "def missing(name): raise m.PackageNotFoundError(name)\n"
        "m.version = missing\n"
        "from slameval.version import __version__; print(__version__)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "0+unknown"


MOVED = {
    "slameval.data.simtown": ("simtown.catalogue", "builtin_config"),
    "slameval.data.town": ("simtown.town", "generate_town"),
    "slameval.data.traffic": ("simtown.traffic", "plan_traffic"),
    "slameval.data.lidar": ("simtown.lidar", "Lidar"),
    "slameval.data.dynamism": ("simtown.dynamism", "sequence_dynamism"),
    "slameval.evaluate": ("slameval.single_run.evaluate", "evaluate"),
    "slameval.rundir": ("slameval.single_run.rundir", "config_tag"),
    "slameval.trajectory_files": ("slameval.single_run.trajectory_files", "write_tum_trajectory"),
    "slameval.metrics": ("slameval.scoring.metrics", "trajectory_metrics"),
    "slameval.dynamic_scores": ("slameval.scoring.dynamic_scores", "RemovalTally"),
    "slameval.reconstruction_error": ("slameval.scoring.reconstruction_error", "static_chamfer"),
    "slameval.cleaned_map": ("slameval.scoring.cleaned_map", "ChunkedMap"),
}


@pytest.mark.parametrize("old", sorted(MOVED))
def test_a_moved_module_path_still_imports_and_warns(old: str) -> None:
    new, name = MOVED[old]
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=rf"{old} moved to .*{new}"):
        alias = importlib.import_module(old)
    assert getattr(alias, name) is getattr(importlib.import_module(new), name)
    with warnings.catch_warnings(), pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        alias.no_such_name  # noqa: B018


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
}


@pytest.mark.parametrize("layer", [*BELOW_THE_RUN, "slameval/single_run"])
def test_a_module_over_450_lines_holds_one_named_concern(layer: str) -> None:
    for module in _imported(layer):
        lines = len((ROOT / module).read_text().splitlines())
        assert lines <= 450 or module in LONG_MODULES, f"{module}: {lines} lines"
