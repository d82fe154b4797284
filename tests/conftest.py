"""Shared pytest fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

KITTI_HEAD = Path(__file__).resolve().parents[2] / "shared/data/kitti-00-head"
SEMANTICKITTI_FRAMES = Path(__file__).resolve().parents[2] / "shared/data/semantickitti-frames"
SEMANTICKITTI_MINI = Path(__file__).resolve().parents[2] / "shared/data/semantickitti-mini"


@pytest.fixture(scope="session")
def kitti_head() -> Path:
    """KITTI odometry root with the first 6 real scans of sequence 00 (poses, calib, times; no labels)."""
    if not (KITTI_HEAD / "sequences/00/velodyne").is_dir():
        pytest.skip(f"real KITTI scans not found at {KITTI_HEAD}")
    return KITTI_HEAD


@pytest.fixture(scope="session")
def semantickitti_frames() -> Path:
    """KITTI root with five real HDL-64 scans and their SemanticKITTI labels (sequences 00 and 08)."""
    if not (SEMANTICKITTI_FRAMES / "sequences/08/labels").is_dir():
        pytest.skip(f"real SemanticKITTI frames not found at {SEMANTICKITTI_FRAMES}")
    return SEMANTICKITTI_FRAMES


@pytest.fixture(scope="session")
def semantickitti_mini() -> Path:
    """KITTI root with real HDL-64 scans and SemanticKITTI labels: training sequences 01-10 but 04 and 08
    (5 frames each), measure-only 00 and 08 (10 frames each)."""
    if not (SEMANTICKITTI_MINI / "sequences/01/labels").is_dir():
        pytest.skip(f"real SemanticKITTI sequences not found at {SEMANTICKITTI_MINI}")
    return SEMANTICKITTI_MINI


@pytest.fixture(scope="session")
def run_folder():
    """run_folder(out, seq, readable) -> OUT/SEQ/READABLE-<config hash>, the one run folder of that readable
    name (asserted to be the only one)."""
    import re

    def find(out: Path, seq: str, readable: str) -> Path:
        pattern = re.compile(re.escape(readable) + r"-[0-9a-f]{8}")
        found = [p for p in (Path(out) / seq).iterdir() if pattern.fullmatch(p.name)]
        assert len(found) == 1, (readable, sorted(p.name for p in (Path(out) / seq).iterdir()))
        return found[0]

    return find


def _in_process(prog: str, main, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]):
    """run(*args) -> (exit code, stdout, stderr) of the console script `prog` (entry point `main`), in this
    process."""
    import sys

    def run(*args: str) -> tuple[int, str, str]:
        monkeypatch.setattr(sys, "argv", [prog, *args])
        with pytest.raises(SystemExit) as exit_info:
            main()
        out, err = capsys.readouterr()
        return exit_info.value.code, out, err

    return run


@pytest.fixture
def cli(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]):
    """Run `slameval ARGS...` in this process: cli(*args) -> (exit code, stdout, stderr)."""
    from slameval.cli import main

    return _in_process("slameval", main, monkeypatch, capsys)


@pytest.fixture
def dslr_cli(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]):
    """Run `dslr ARGS...` in this process: dslr_cli(*args) -> (exit code, stdout, stderr)."""
    from dslr.cli import main

    return _in_process("dslr", main, monkeypatch, capsys)


CAR, ROAD = 10, 40  # SemanticKITTI classes


@pytest.fixture(scope="session")
def labelled_kitti_head(kitti_head: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The real KITTI scans with made-up labels (points 4-9 m ahead are a parked car, the rest road) and a
    static counterpart per scan (the same scan without the car), written as a KITTI root with sequence 00."""
    import numpy as np

    from scanio.kitti import KittiSequence, KittiSequenceWriter
    from scanio.scan import Scan

    root = tmp_path_factory.mktemp("labelled-head")
    source = KittiSequence(kitti_head, "00")
    with KittiSequenceWriter(root, "00", source.Tr, metadata={"generator": "test", "version": "1"}) as writer:
        for i, scan in enumerate(source):
            car = (scan.points[:, 0] > 4) & (scan.points[:, 0] < 9)
            labels = np.where(car, CAR, ROAD).astype(np.uint32)
            static = Scan(scan.points[~car], scan.intensity[~car], labels[~car])
            writer.add(
                Scan(scan.points, scan.intensity, labels), source.poses[i], float(source.times[i]), static
            )
    return root


@pytest.fixture(scope="session")
def simtown_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A data root with SimTown 05 and its traffic variant 05-t1 (the same drive, other moving traffic), the
    first 30 frames of each."""
    from simtown.catalogue import builtin_config
    from simtown.generator import generate_sequence

    root = tmp_path_factory.mktemp("simtown")
    for seq in ("05", "05-t1"):
        generate_sequence(builtin_config(seq, frames=30), root)
    return root
