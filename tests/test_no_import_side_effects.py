"""Importing the library sets nothing up behind the caller's back: no git call at import, and the registry
knows every built-in preprocessor (the sweeps' corruptions included) without the sweeps being imported."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest


def _python(code: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """`code` in a fresh interpreter (this one's executable), its output captured."""
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300, check=False
    )


def test_importing_evaluate_runs_no_git_but_writing_a_run_does(tmp_path: Path) -> None:
    marker = tmp_path / "git-was-called"
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    fake_git = bin_dir / "git"
    fake_git.write_text(f"#!/bin/sh\ntouch {marker}\nexit 1\n")
    fake_git.chmod(0o755)
    env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}"}

    imported = _python("import slameval.single_run.evaluate", env)
    assert imported.returncode == 0, imported.stderr
    assert not marker.exists()

    # the same fake git is found where the revision is read: the check above can see a call
    recorded = _python("from slameval import rundir; print(rundir.source_revision())", env)
    assert recorded.returncode == 0, recorded.stderr
    assert marker.exists() and recorded.stdout.strip() == "None"


def test_evaluate_with_a_corruption_from_a_fresh_interpreter(kitti_head: Path, tmp_path: Path) -> None:
    code = f"""
from pathlib import Path
from slameval.single_run.config import RunConfig
from slameval.single_run.evaluate import evaluate
from slameval.preprocess import PreprocessConfig
noise = PreprocessConfig(name="gaussian-noise", noise_sigma_m=0.01)
config = RunConfig(seq="00", data=Path({str(kitti_head)!r}), out=Path({str(tmp_path)!r}), frames=3,
                   chamfer_frames=0, preprocess=noise)
print(evaluate(config).metrics.run)
"""
    result = _python(code)
    assert result.returncode == 0, result.stderr
    assert re.fullmatch(r"gaussian-noise-0\.01-0-first3-[0-9a-f]{8}", result.stdout.strip())


# The libraries a command imports only where it computes (scores, networks, figures, the pose graph, the
# odometry's compiled core, ray casting): the light commands answer without loading them.
HEAVY_MODULES = ("torch", "open3d", "evo", "matplotlib", "gtsam", "kiss_icp.kiss_icp", "scipy", "dslr.infer")


def _modules_after(args: list[str]) -> tuple[subprocess.CompletedProcess[str], list[str]]:
    """`slameval ARGS` in a fresh interpreter; its result and which of HEAVY_MODULES it had loaded."""
    code = f"""
import json, sys
sys.argv = ["slameval", *{args!r}]
from slameval.cli import main
try:
    main()
except SystemExit as end:
    assert not end.code, end.code
print(json.dumps([name for name in {HEAVY_MODULES!r} if name in sys.modules]))
"""
    result = _python(code)
    assert result.returncode == 0, result.stderr
    return result, json.loads(result.stdout.splitlines()[-1])


def _kitti_root(root: Path) -> Path:
    """A KITTI root with sequence 00: three scans of a 20 m ring of 2000 points, 1 m apart, with poses."""
    from scanio.kitti import KittiSequenceWriter
    from scanio.scan import Scan

    angle = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
    points = np.c_[20 * np.cos(angle), 20 * np.sin(angle), np.sin(5 * angle)].astype(np.float32)
    with KittiSequenceWriter(root, "00", np.eye(4)) as writer:
        for i in range(3):
            pose = np.eye(4)
            pose[0, 3] = float(i)
            writer.add(Scan(points, np.zeros(len(points), np.float32)), pose, 0.1 * i)
    return root


@pytest.mark.parametrize("command", ["help", "config dump", "info"])
def test_the_light_commands_load_no_heavy_library(command: str, tmp_path: Path) -> None:
    args = {
        "help": ["--help"],
        "config dump": ["config", "dump"],
        "info": ["info", "--data", str(_kitti_root(tmp_path)), "--seq", "00"],
    }[command]
    result, loaded = _modules_after(args)
    assert loaded == []
    # the command did its work: the help, the tree, the sequence's summary
    assert {"help": "config", "config dump": "max_range", "info": "scans"}[command] in result.stdout
