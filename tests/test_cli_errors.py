"""Bad KITTI input through `slameval info`: exit code 2, one stderr line naming the file and the problem."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from slameval.cli import main
from slameval.data.kitti import KittiSequenceWriter, write_bin, write_labels
from slameval.data.scan import Scan

TR = np.array([[0.0, -1, 0, 0], [0, 0, -1, -0.08], [1, 0, 0, -0.27], [0, 0, 0, 1]])


@pytest.fixture
def root(tmp_path: Path) -> Path:
    """A small valid labelled sequence 04 (3 scans of 200 points, driving 1 m per scan along x)."""
    rng = np.random.default_rng(0)
    with KittiSequenceWriter(
        tmp_path, "04", TR, metadata={"generator": "test", "generator_version": "0"}
    ) as writer:
        for i in range(3):
            points = rng.uniform(-20, 20, size=(200, 3)).astype(np.float32)
            scan = Scan(
                points, rng.uniform(0, 1, 200).astype(np.float32), rng.integers(0, 260, 200, np.uint32)
            )
            pose = np.eye(4)
            pose[0, 3] = float(i)
            writer.add(scan, pose, 0.1 * i)
    return tmp_path


def run_info(root: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, *args: str):
    """Run `slameval info --data ROOT --seq 04 --check ARGS` in-process; (exit code, stdout, stderr)."""
    monkeypatch.setattr(
        sys, "argv", ["slameval", "info", "--data", str(root), "--seq", "04", "--check", *args]
    )
    with pytest.raises(SystemExit) as exit_info:
        main()
    out, err = capsys.readouterr()
    return exit_info.value.code, out, err


def seq_dir(root: Path) -> Path:
    return root / "sequences/04"


def append_bytes(root: Path) -> None:
    with open(seq_dir(root) / "velodyne/000001.bin", "ab") as f:
        f.write(b"\0" * 7)


def put_nan(root: Path) -> None:
    path = seq_dir(root) / "velodyne/000002.bin"
    data = np.fromfile(path, dtype=np.float32).reshape(-1, 4)
    data[5, 1] = np.nan
    write_bin(path, data[:, :3], data[:, 3])


def put_inf(root: Path) -> None:
    path = seq_dir(root) / "velodyne/000000.bin"
    data = np.fromfile(path, dtype=np.float32).reshape(-1, 4)
    data[0, 2] = -np.inf
    write_bin(path, data[:, :3], data[:, 3])


def short_labels(root: Path) -> None:
    write_labels(seq_dir(root) / "labels/000001.label", np.zeros(199, np.uint32))


def drop_line(path: Path) -> None:
    path.write_text("".join(path.read_text().splitlines(keepends=True)[:-1]))


def empty_velodyne(root: Path) -> None:
    for scan in (seq_dir(root) / "velodyne").iterdir():
        scan.unlink()


def bad_pose_line(root: Path) -> None:
    path = root / "poses/04.txt"
    lines = path.read_text().splitlines(keepends=True)
    path.write_text(lines[0] + "1 0 0 0 0 1 0 0 0 0 1\n" + lines[2])


CASES: dict[str, tuple[Callable[[Path], object], str, str]] = {
    # name: (corruption, file named in the message, problem named in the message)
    "bin-size": (append_bytes, "velodyne/000001.bin", "not a multiple of 16"),
    "nan": (put_nan, "velodyne/000002.bin", "NaN/inf"),
    "inf": (put_inf, "velodyne/000000.bin", "NaN/inf"),
    "label-count": (short_labels, "labels/000001.label", "199 labels but the scan has 200 points"),
    "missing-label": (lambda r: (seq_dir(r) / "labels/000002.label").unlink(), "labels", "no .label file"),
    "pose-count": (lambda r: drop_line(r / "poses/04.txt"), "poses/04.txt", "2 poses but 3 scans"),
    "pose-line": (bad_pose_line, "poses/04.txt:2", "expected 12 numbers"),
    "time-count": (lambda r: drop_line(seq_dir(r) / "times.txt"), "times.txt", "2 timestamps but 3 scans"),
    "no-calib": (lambda r: (seq_dir(r) / "calib.txt").unlink(), "calib.txt", "missing"),
    "calib-no-tr": (lambda r: drop_line(seq_dir(r) / "calib.txt"), "calib.txt", "no 'Tr:' line"),
    "empty-velodyne": (empty_velodyne, "sequences/04/velodyne", "empty scan folder"),
    "bad-metadata": (
        lambda r: (seq_dir(r) / "metadata.json").write_text("{"),
        "metadata.json",
        "not valid JSON",
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input_is_one_line_and_exit_2(
    case: str, root: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    corrupt, file_part, problem = CASES[case]
    corrupt(root)
    code, _, err = run_info(root, capsys, monkeypatch)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("slameval: error: ")
    assert file_part in lines[0] and problem in lines[0]
    assert "Traceback" not in err


@pytest.mark.parametrize(
    ("seq", "problem"),
    [("42", "'42' is not a built-in SimTown id"), ("9", "never write into a folder named by --data")],
)
def test_unknown_sequence_id(
    seq: str, problem: str, root: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A non-existent id: not built in, or built in but --data names the root (nothing generated)."""
    code, _, err = run_info(root, capsys, monkeypatch, "--seq", seq)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert err.startswith(f"slameval: error: no sequence {seq.zfill(2)} under {root}") and problem in err
    assert not (root / "sequences" / seq.zfill(2)).exists()


def test_valid_sequence_prints_its_summary(
    root: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    code, out, err = run_info(root, capsys, monkeypatch)
    assert code == 0 and err == ""
    assert "200 / 200 / 200" in out and "2.00" in out and "test 0" in out


def test_console_script_exit_code_and_stderr(root: Path) -> None:
    """The real entry point in a fresh interpreter: exit 2, one line, no traceback."""
    (seq_dir(root) / "calib.txt").unlink()
    result = subprocess.run(
        [sys.executable, "-m", "slameval", "info", "--data", str(root), "--seq", "04"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    assert result.stderr == f"slameval: error: {seq_dir(root) / 'calib.txt'}: missing calib.txt\n"
