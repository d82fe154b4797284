"""Bad input through the CLI: exit code 2, one stderr line naming the file and the problem, no traceback,
checked before the work; and nothing in a folder the user named is written unless they asked for it."""

from __future__ import annotations

import errno
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from scanio.atomic_files import PARTIAL_MARK
from scanio.kitti import KittiSequenceWriter, write_bin, write_labels
from scanio.scan import Scan
from slameval.cli import main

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


def put_nan_into(path: Path) -> None:
    data = np.fromfile(path, dtype=np.float32).reshape(-1, 4)
    data[5, 1] = np.nan
    write_bin(path, data[:, :3], data[:, 3])


def put_nan(root: Path) -> None:
    put_nan_into(seq_dir(root) / "velodyne/000002.bin")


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


def scale_a_rotation(root: Path) -> None:
    path = root / "poses/04.txt"
    lines = path.read_text().splitlines()
    values = [float(v) for v in lines[1].split()]
    values[0] *= 1.05  # a 5 % stretch along x: not a rigid motion
    lines[1] = " ".join(repr(v) for v in values)
    path.write_text("\n".join(lines) + "\n")


def swap_times(root: Path) -> None:
    path = seq_dir(root) / "times.txt"
    lines = path.read_text().splitlines()
    lines[1], lines[2] = lines[2], lines[1]
    path.write_text("\n".join(lines) + "\n")


def renumber_last_frame(root: Path) -> None:
    for folder, suffix in (("velodyne", "bin"), ("labels", "label")):
        (seq_dir(root) / folder / f"000002.{suffix}").rename(seq_dir(root) / folder / f"000003.{suffix}")


def truncate_scan(points: int) -> Callable[[Path], None]:
    def corrupt(root: Path) -> None:
        path = seq_dir(root) / "velodyne/000001.bin"
        path.write_bytes(path.read_bytes()[: 16 * points])
        write_labels(seq_dir(root) / "labels/000001.label", np.zeros(points, np.uint32))

    return corrupt


def corrupt_static_scan(root: Path) -> None:
    shutil.copytree(seq_dir(root) / "velodyne", seq_dir(root) / "velodyne_static")
    put_nan_into(seq_dir(root) / "velodyne_static/000001.bin")


def sensor_metadata(sensor: object) -> Callable[[Path], None]:
    def corrupt(root: Path) -> None:
        path = seq_dir(root) / "metadata.json"
        path.write_text(json.dumps({**json.loads(path.read_text()), "sensor": sensor}))

    return corrupt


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
    "non-rigid-pose": (scale_a_rotation, "poses/04.txt:2", "pose rotation is not a rotation"),
    "times-decrease": (swap_times, "times.txt:3", "is not after the previous one"),
    "frame-gap": (renumber_last_frame, "velodyne/000003.bin", "frame 2 is missing"),
    "zero-byte-scan": (truncate_scan(0), "velodyne/000001.bin", "0 points, too few for a scan"),
    "three-point-scan": (truncate_scan(3), "velodyne/000001.bin", "3 points, too few for a scan"),
    "static-scan": (corrupt_static_scan, "velodyne_static/000001.bin", "NaN/inf"),
    "sensor-preset": (
        sensor_metadata({"preset": "ouster128"}),
        "metadata.json",
        "unknown sensor preset 'ouster128'",
    ),
    # a string for a bool once turned deskewing off silently
    "metadata-type": (
        sensor_metadata({"preset": "hdl64", "motion_distortion": "true"}),
        "metadata.json",
        'sensor.motion_distortion: Input should be a valid boolean (got "true")',
    ),
    "metadata-shape": (
        sensor_metadata(["hdl64"]),
        "metadata.json",
        'sensor: a sensor is a preset name or an object (got ["hdl64"])',
    ),
    "metadata-number": (
        sensor_metadata({"beams": 64.5}),
        "metadata.json",
        "sensor.beams: Input should be a valid integer (got 64.5)",
    ),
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
    [("42", "sequences/42 is not a folder"), ("9", "sequences/09 is not a folder")],
)
def test_unknown_sequence_id(
    seq: str, problem: str, root: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A non-existent id in a KITTI root SimTown did not write: nothing generated, built-in id or not."""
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


def cli(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    """Run `slameval ARGS` in-process; (exit code, stderr)."""
    monkeypatch.setattr(sys, "argv", ["slameval", *args])
    with pytest.raises(SystemExit) as exit_info:
        main()
    return exit_info.value.code, capsys.readouterr().err


def tree(folder: Path) -> dict[str, bytes]:
    """Every file under folder with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def one_error_line(err: str) -> str:
    """The last stderr line, checked to be the error (progress bars may come before it)."""
    assert "Traceback" not in err
    line = err.strip().splitlines()[-1]
    assert line.startswith("slameval: error: "), err
    return line


def test_simulate_never_overwrites_a_poses_download(
    kitti_head: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A root with only poses/ (KITTI's separate poses download) is the user's: simulate refuses it."""
    (tmp_path / "poses").mkdir()
    shutil.copy(kitti_head / "poses/00.txt", tmp_path / "poses/05.txt")
    before = tree(tmp_path)
    code, err = cli(monkeypatch, capsys, "simulate", "--data", str(tmp_path), "--seq", "05", "--frames", "3")
    assert code == 2 and "poses/05.txt, which SimTown did not write" in one_error_line(err)
    assert tree(tmp_path) == before


@pytest.mark.parametrize("command", ["info", "render", "run"])
def test_reading_commands_never_generate_into_a_named_folder(
    command: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "notes"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine\n")
    before = tree(folder)
    out = ["--out", str(tmp_path / "out")] if command != "info" else []
    code, err = cli(monkeypatch, capsys, command, "--data", str(folder), "--seq", "00", *out)
    line = one_error_line(err)
    assert code == 2 and f"{folder}: not a scan source" in line
    assert tree(folder) == before


def test_generation_into_the_default_root_refuses_foreign_content(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """$SLAMEVAL_DATA is where built-in sequences are generated on first use, unless it holds user data."""
    (tmp_path / "poses").mkdir()
    (tmp_path / "poses/05.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0\n")
    monkeypatch.setenv("SLAMEVAL_DATA", str(tmp_path))
    code, err = cli(monkeypatch, capsys, "info", "--seq", "05")
    assert code == 2 and "poses/05.txt, which SimTown did not write" in one_error_line(err)
    assert not (tmp_path / "sequences").exists()


@pytest.mark.parametrize(
    ("args", "problem"),
    [
        (["run", "--preproc", "nosuch"], "unknown preprocessor 'nosuch'"),
        (["run", "--backend", "nosuch:Odometry"], "odometry backend 'nosuch:Odometry'"),
        (["compare", "--backend", "nosuch:Odometry"], "odometry backend 'nosuch:Odometry'"),
        (["dynamism-sweep", "--preproc", "nosuch", "--traffic", "none"], "unknown preprocessor 'nosuch'"),
    ],
)
def test_a_bad_name_is_refused_before_a_missing_sequence_is_generated(
    args: list[str],
    problem: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    def generate(*_args: object, **_kwargs: object) -> None:
        raise AssertionError("SimTown generated a sequence before the arguments were checked")

    monkeypatch.setattr("simtown.reader.generate_sequence", generate)
    monkeypatch.setenv("SLAMEVAL_DATA", str(tmp_path / "data"))
    code, err = cli(monkeypatch, capsys, *args, "--seq", "07", "--out", str(tmp_path / "runs"))
    assert code == 2 and problem in one_error_line(err)
    assert not (tmp_path / "data" / "sequences").exists()


@pytest.mark.parametrize(
    ("args", "problem"),
    [
        (["run", "--out", "{file}"], "--out {file}: cannot write there ({file} is not a folder)"),
        (["render", "--out", "{file}"], "--out {file}: cannot write there ({file} is not a folder)"),
        (["run", "--out", "{file}/sub"], "--out {file}/sub: cannot write there ({file} is not a folder)"),
        (["info", "--data", "{file}", "--seq", "05"], "{file}: not a scan source"),
        (["run", "--data", "{file}", "--seq", "05"], "{file}: not a scan source"),
    ],
)
def test_output_and_data_paths_are_checked_before_the_work(
    args: list[str],
    problem: str,
    kitti_head: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    file = tmp_path / "a-file"
    file.write_text("not a folder")
    args = [a.replace("{file}", str(file)) for a in args]
    if "--data" not in args:
        args += ["--data", str(kitti_head), "--seq", "00"]
    code, err = cli(monkeypatch, capsys, *args)
    assert code == 2 and err.count("\n") == 1  # one line: nothing ran before the check
    assert problem.replace("{file}", str(file)) in one_error_line(err)


def _in_private_mount(tmp_path: Path, options: str, command: list[str]) -> subprocess.CompletedProcess[str]:
    """Run `command` with a fresh tmpfs mounted (with `options`) at tmp_path/mnt, in a private mount
    namespace (root ignores permission bits, so a read-only or full file system needs a real mount)."""
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    script = f'mount -t tmpfs -o {options} none "{mnt}" && exec "$@"'
    return subprocess.run(
        ["unshare", "-m", "sh", "-c", script, "sh", *command], capture_output=True, text=True, timeout=180
    )


def _can_mount(tmp_path: Path) -> bool:
    if shutil.which("unshare") is None:
        return False
    probe = tmp_path / "probe"
    probe.mkdir()
    return _in_private_mount(probe, "size=4k", ["true"]).returncode == 0


@pytest.mark.parametrize(
    ("options", "problem"),
    [
        ("ro,size=1m", "mnt: cannot write there (Read-only file system)"),
        ("size=8k", "No space left on device"),
    ],
)
def test_read_only_and_full_output_file_systems(
    options: str, problem: str, kitti_head: Path, tmp_path: Path
) -> None:
    if not _can_mount(tmp_path):
        pytest.skip("no private mount namespace here (unshare -m / mount tmpfs not permitted)")
    mnt = tmp_path / "mnt"
    result = _in_private_mount(
        tmp_path,
        options,
        [
            sys.executable,
            "-m",
            "slameval",
            "run",
            "--data",
            str(kitti_head),
            "--seq",
            "00",
            "--out",
            str(mnt),
        ],
    )
    assert result.returncode == 2, result.stderr
    assert problem in one_error_line(result.stderr)


def test_a_failed_write_publishes_nothing(
    kitti_head: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The disk fills up while the poses are written (wherever mounts are not possible, too)."""

    def full_disk(*args: object) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr("slameval.single_run.evaluate.write_tum_trajectory", full_disk)
    out = tmp_path / "out"
    code, err = cli(monkeypatch, capsys, "run", "--data", str(kitti_head), "--seq", "00", "--out", str(out))
    line = one_error_line(err)
    assert code == 2 and re.search(
        rf"{out / '00' / 'pure-dynamic'}-\w{{8}}: cannot write the run \(No space left", line
    )
    assert not out.exists()  # neither a run, its staging folder nor an empty OUT/00 it made


def test_an_error_exit_leaves_no_folder_it_made(
    root: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    put_nan(root)  # in frame 2: found when the run reads it
    out = tmp_path / "out"
    (out / "05").mkdir(parents=True)  # the user's: kept
    args = ["run", "--data", str(root), "--seq", "04", "--out", str(out), "--no-loop-closure"]
    code, err = cli(monkeypatch, capsys, *args)
    assert code == 2 and "velodyne/000002.bin: NaN/inf" in one_error_line(err)
    assert [p.name for p in out.iterdir()] == ["05"]


def test_ctrl_c_says_what_it_interrupted_and_publishes_nothing(tmp_path: Path) -> None:
    """The real entry point, interrupted while its run is being written: one line, exit 130, no OUT/SEQ."""
    rng = np.random.default_rng(0)
    with KittiSequenceWriter(tmp_path / "data", "04", TR) as writer:
        for i in range(300):
            scan = Scan(rng.uniform(-20, 20, (2000, 3)).astype(np.float32), np.zeros(2000, np.float32))
            writer.add(scan, np.eye(4), 0.1 * i)
    out = tmp_path / "out"
    args = ["--data", str(tmp_path / "data"), "--seq", "04", "--out", str(out), "--no-loop-closure"]
    command = [sys.executable, "-m", "slameval", "run", *args]
    with subprocess.Popen(command, stderr=subprocess.PIPE, text=True) as run:
        while run.poll() is None and not any(PARTIAL_MARK in p.name for p in out.glob("04/.*")):
            time.sleep(0.05)
        run.send_signal(signal.SIGINT)
        err = run.communicate(timeout=120)[1]
    assert run.returncode == 130 and "Traceback" not in err
    assert err.strip().splitlines()[-1] == (
        f"slameval: interrupted: `slameval run {' '.join(args)}` stopped before it finished; nothing "
        "unfinished was published"
    )
    assert not out.exists()


def test_a_scan_the_preprocessor_empties_names_its_file_and_frame(
    root: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    write_labels(seq_dir(root) / "labels/000001.label", np.full(200, 10, np.uint32))  # all of it a car
    args = ["run", "--data", str(root), "--seq", "04", "--out", str(tmp_path / "out"), "--preproc"]
    code, err = cli(monkeypatch, capsys, *args, "detect-delete", "--no-loop-closure")
    line = one_error_line(err)
    assert code == 2 and "velodyne/000001.bin (frame 1): detect-delete left 0 points" in line


@pytest.mark.torch
def test_a_scan_out_of_the_range_image_names_its_file_and_frame(
    kitti_head: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    data = tmp_path / "data"
    shutil.copytree(kitti_head, data)
    azimuth = np.random.default_rng(0).uniform(-np.pi, np.pi, 8000)
    far = np.stack([150 * np.cos(azimuth), 150 * np.sin(azimuth), np.zeros_like(azimuth)], axis=1)
    write_bin(data / "sequences/00/velodyne/000002.bin", far, np.zeros(len(far), np.float32))
    args = ["run", "--data", str(data), "--seq", "00", "--out", str(tmp_path / "out"), "--preproc", "dslr"]
    code, err = cli(monkeypatch, capsys, *args)
    line = one_error_line(err)
    assert code == 2 and "velodyne/000002.bin (frame 2): scan has 0 points within 1.0-120.0 m" in line


def test_a_poses_file_left_by_a_deleted_sequence_is_named_with_the_fix(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A deleted generated sequence leaves its poses file: the error says to delete it."""
    code, _ = cli(monkeypatch, capsys, "simulate", "--data", str(tmp_path), "--seq", "05", "--frames", "2")
    assert code == 0
    shutil.copy(tmp_path / "poses/05.txt", tmp_path / "poses/05-t1.txt")
    code, err = cli(monkeypatch, capsys, "simulate", "--data", str(tmp_path), "--seq", "07", "--frames", "2")
    line = one_error_line(err)
    assert code == 2 and "poses/05-t1.txt, which SimTown did not write" in line
    assert "delete this poses file too" in line
