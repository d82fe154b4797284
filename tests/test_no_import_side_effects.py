"""Importing the library sets nothing up behind the caller's back: no git call at import, and the registry
knows every built-in preprocessor (the sweeps' corruptions included) without the sweeps being imported."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path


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

    imported = _python("import slameval.evaluate", env)
    assert imported.returncode == 0, imported.stderr
    assert not marker.exists()

    # the same fake git is found where the revision is read: the check above can see a call
    recorded = _python("from slameval import rundir; print(rundir.source_revision())", env)
    assert recorded.returncode == 0, recorded.stderr
    assert marker.exists() and recorded.stdout.strip() == "None"


def test_evaluate_with_a_corruption_from_a_fresh_interpreter(kitti_head: Path, tmp_path: Path) -> None:
    code = f"""
from pathlib import Path
from slameval.evaluate import RunConfig, evaluate
from slameval.preprocess import PreprocessConfig
noise = PreprocessConfig(name="gaussian-noise", noise_sigma_m=0.01)
config = RunConfig(seq="00", data=Path({str(kitti_head)!r}), out=Path({str(tmp_path)!r}), frames=3,
                   chamfer_frames=0, preprocess=noise)
print(evaluate(config).metrics.run)
"""
    result = _python(code)
    assert result.returncode == 0, result.stderr
    assert re.fullmatch(r"gaussian-noise-0\.01-0-first3-[0-9a-f]{8}", result.stdout.strip())
