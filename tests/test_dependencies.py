"""pyproject.toml gives version ranges (a user's newer packages are not refused); scripts/constraints.txt
pins the tested set, within those ranges, and scripts/setup.sh (so CI) installs with it."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

tomllib = pytest.importorskip("tomllib", reason="Python 3.10 has no tomllib")
ROOT = Path(__file__).resolve().parents[1]


def requirements() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = [r for group in project["optional-dependencies"].values() for r in group]
    return [Requirement(r) for r in [*project["dependencies"], *extras]]


def pins() -> dict[str, str]:
    lines = (ROOT / "scripts/constraints.txt").read_text().splitlines()
    pinned = [Requirement(line) for line in lines if line.strip() and not line.startswith("#")]
    assert all(len(r.specifier) == 1 and next(iter(r.specifier)).operator == "==" for r in pinned)
    return {canonicalize_name(r.name): next(iter(r.specifier)).version for r in pinned}


def test_pyproject_gives_ranges_and_the_constraints_pin_each_within_its_range() -> None:
    pinned = pins()
    for requirement in requirements():
        assert not any(s.operator in ("==", "===") for s in requirement.specifier), str(requirement)
        version = pinned.get(canonicalize_name(requirement.name))
        assert version is not None, f"{requirement.name}: not pinned in scripts/constraints.txt"
        assert requirement.specifier.contains(version, prereleases=True), (str(requirement), version)


def test_setup_installs_the_pinned_set_and_reinstalls_when_it_changes() -> None:
    script = (ROOT / "scripts/setup.sh").read_text()
    stamp = re.search(r"^want=\$\(cat ([^|]+)\|", script, re.M)
    assert stamp is not None and "scripts/constraints.txt" in stamp.group(1).split()
    installs = re.findall(r"^\s*pipi (.+)$", script, re.M)
    packages = [line for line in installs if line != "--upgrade pip"]
    assert packages and all(line.startswith("-c scripts/constraints.txt ") for line in packages), installs
