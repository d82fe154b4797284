"""Bad input through the `dslr` CLI: exit code 2, one stderr line naming the file and the problem, no
traceback, checked before the work; the data root is never written (the range-image cache is per-user).

Tests run as root here (and maybe in CI), where permission bits do not count: a read-only place is a
read-only bind mount in a user + mount namespace (`unshare -rm`, skipped where it is not allowed), a path
below a regular file (ENOTDIR for everyone), or an injected OSError on the same code path."""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import torch

import dslr.cli.eval
import dslr.cli.options
import dslr.data
import scanio.atomic_files
import scanio.locations
import slameval.data.location
import slameval.output_folder
from dslr.cli import main
from dslr.infer import STAGE_FILES, WeightsError, load_model, read_weights
from dslr.range_image import RangeImageConfig
from scanio.scan import SENSOR_PRESETS

pytestmark = pytest.mark.torch

CAR, ROAD = 10, 40  # SemanticKITTI classes


def _write_sequence(root: Path, seq: str, frames: int = 3) -> None:
    """A labelled sequence with static counterparts: points over the hdl64 beams' elevations, a 'car' (the
    points 0.2-0.6 rad in azimuth nearer than 15 m) that velodyne_static leaves out."""
    seq_dir = root / "sequences" / seq
    for sub in ("velodyne", "velodyne_static", "labels"):
        (seq_dir / sub).mkdir(parents=True)
    rng = np.random.default_rng(0)
    for i in range(frames):
        n = 6000
        elevation, azimuth = np.deg2rad(rng.uniform(-24, 2, n)), rng.uniform(-np.pi, np.pi, n)
        distance = rng.uniform(5, 30, n)
        points = np.stack(
            [
                distance * np.cos(elevation) * np.cos(azimuth),
                distance * np.cos(elevation) * np.sin(azimuth),
                distance * np.sin(elevation),
                np.zeros(n),
            ],
            axis=1,
        ).astype(np.float32)
        car = (azimuth > 0.2) & (azimuth < 0.6) & (distance < 15)
        points.tofile(seq_dir / "velodyne" / f"{i:06d}.bin")
        points[~car].tofile(seq_dir / "velodyne_static" / f"{i:06d}.bin")
        np.where(car, CAR, ROAD).astype(np.uint32).tofile(seq_dir / "labels" / f"{i:06d}.label")
    metadata = {"generator": "test", "generator_version": "0", "sensor": {"preset": "hdl64"}}
    (seq_dir / "metadata.json").write_text(json.dumps(metadata))


@pytest.fixture(scope="module")
def clean_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("dslr-root")
    _write_sequence(root, "00")
    return root


@pytest.fixture
def root(clean_root: Path, tmp_path: Path) -> Path:
    """A fresh copy of the small labelled root (sequence 00, 3 frames), for a test to damage."""
    return Path(shutil.copytree(clean_root, tmp_path / "root"))


@pytest.fixture(autouse=True)
def user_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """$XDG_CACHE_HOME in the test's folder: the default range-image cache is <it>/slameval/dslr-cache."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv("SLAMEVAL_DATA", raising=False)
    return tmp_path / "xdg"


def eval_args(root: Path, *extra: str) -> list[str]:
    """`dslr eval` on the small root, quickly (no target-domain rows, 16-point EMD)."""
    return [
        "eval",
        "--data",
        str(root),
        "--seq",
        "00",
        "--uda-seq",
        "",
        "--emd-points",
        "16",
        "--stride",
        "1",
        *extra,
    ]


def run_dslr(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, *args: str
) -> tuple[int, str, str]:
    """`dslr ARGS` in-process through the console-script entry point; (exit code, stdout, stderr)."""
    monkeypatch.setattr(sys, "argv", ["dslr", *args])
    with pytest.raises(SystemExit) as exit_info:
        main()
    out, err = capsys.readouterr()
    return int(exit_info.value.code or 0), out, err


def assert_one_error(code: int, err: str, *parts: str) -> None:
    assert code == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("dslr: error: ")
    for part in parts:
        assert part in lines[0], (part, lines[0])


def listing(folder: Path) -> dict[str, tuple[int, int]]:
    """Every path below `folder` with its size and mtime (ns): equal before and after = nothing written."""
    return {str(p.relative_to(folder)): (p.lstat().st_size, p.lstat().st_mtime_ns) for p in folder.rglob("*")}


@pytest.fixture
def no_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail the test if the evaluation (the work) starts: a check that must come before it did not."""

    def evaluate(*args: object, **kwargs: object) -> None:
        raise AssertionError("the evaluation started before the bad option was reported")

    monkeypatch.setattr(dslr.cli.eval, "evaluate", evaluate)


# --- where the cache goes, and read-only places ---


def test_eval_caches_in_the_user_cache_never_in_the_data_root(
    root: Path, user_cache: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    before = listing(root)
    code, out, err = run_dslr(capsys, monkeypatch, *eval_args(root))
    assert code == 0 and err == ""
    assert "Reconstruction on 3 held-out frames" in out
    assert listing(root) == before
    # one file per set of range images: the network window's, and every beam's for a U-Net that sees them all
    image_sets = 2 if load_model("seg").config.rows == "all" else 1
    assert len(list((user_cache / "slameval" / "dslr-cache").glob("00-*.npz"))) == image_sets


def _unshare_works() -> bool:
    if shutil.which("unshare") is None:
        return False
    return subprocess.run(["unshare", "-rm", "true"], capture_output=True).returncode == 0


@contextmanager
def read_only_runner(folder: Path) -> Iterator[Callable[..., subprocess.CompletedProcess[str]]]:
    """A function running `python -m dslr.cli ARGS` with `folder` a read-only bind mount (EROFS, root too)."""
    if not _unshare_works():
        pytest.skip(
            "unshare -rm (user + mount namespace) is not allowed here; test_*_injected cover the code path"
        )
    script = 'mount --bind "$0" "$0" && mount -o remount,bind,ro "$0" "$0" && exec "$@"'

    def run(*args: str) -> subprocess.CompletedProcess[str]:
        command = ["unshare", "-rm", "sh", "-c", script, str(folder), sys.executable, "-m", "dslr.cli", *args]
        return subprocess.run(command, capture_output=True, text=True, timeout=300)

    yield run


def test_eval_on_a_read_only_root_reads_it_and_refuses_json_there(root: Path, tmp_path: Path) -> None:
    before = listing(root)
    with read_only_runner(root) as run:
        ok = run(*eval_args(root))
        assert ok.returncode == 0 and ok.stderr == "", ok.stderr
        assert "Reconstruction on 3 held-out frames" in ok.stdout
        refused = run(*eval_args(root, "--json", str(root / "report.json")))
    assert_one_error(
        refused.returncode, refused.stderr, f"--json {root / 'report.json'}", "Read-only file system"
    )
    assert "Reconstruction" not in refused.stdout  # refused before the work
    assert listing(root) == before


def test_json_on_a_read_only_place_injected(
    root: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, no_work: None
) -> None:
    """The read-only-file-system path of the writability probe, as root too: the probe fails with EROFS."""

    def read_only(*args: object, **kwargs: object) -> None:
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    monkeypatch.setattr(scanio.atomic_files.tempfile, "TemporaryFile", read_only)
    code, _, err = run_dslr(capsys, monkeypatch, *eval_args(root, "--json", str(root / "r.json")))
    assert_one_error(code, err, "--json", "r.json", "cannot write there (Read-only file system)")


@pytest.mark.parametrize(
    ("where", "problem"),
    [("folder", "is a folder; name a file"), ("below-a-file", "metadata.json is not a folder")],
)
def test_json_at_an_unwritable_place_is_refused_before_the_work(
    where: str,
    problem: str,
    root: Path,
    user_cache: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    no_work: None,
) -> None:
    target = root / "sequences" if where == "folder" else root / "sequences/00/metadata.json/r.json"
    before = listing(root)
    code, out, err = run_dslr(capsys, monkeypatch, *eval_args(root, "--json", str(target)))
    assert_one_error(code, err, f"--json {target}", problem)
    assert out == "" and not user_cache.exists()  # nothing loaded, nothing cached
    assert listing(root) == before


def test_json_write_failing_during_the_work_is_one_line(
    root: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """A full disk when the report is written (after the check passed): the path and the OS's reason."""
    target = tmp_path / "out" / "report.json"

    @contextmanager
    def disk_full(path: Path) -> Iterator[Path]:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        yield path

    monkeypatch.setattr(dslr.cli.options, "atomic_file", disk_full)
    code, _, err = run_dslr(capsys, monkeypatch, *eval_args(root, "--json", str(target)))
    assert_one_error(code, err, str(target), "No space left on device")


def test_named_cache_that_cannot_be_written_is_refused_before_the_work(
    root: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, no_work: None
) -> None:
    cache = root / "sequences/00/metadata.json/cache"
    code, _, err = run_dslr(capsys, monkeypatch, *eval_args(root, "--cache", str(cache)))
    assert_one_error(code, err, f"--cache {cache}", "cannot write there", "metadata.json is not a folder")


def test_unwritable_default_cache_warns_once_and_goes_on(
    root: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    caplog: pytest.LogCaptureFixture,
) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))  # the default cache would be below a regular file
    before = listing(root)
    code, out, err = run_dslr(capsys, monkeypatch, *eval_args(root))
    assert code == 0 and "Reconstruction on 3 held-out frames" in out
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 1 and "cannot write the range-image cache" in warnings[0], warnings
    assert f"{blocker} is not a folder" in warnings[0] and "going on without it" in warnings[0]
    assert listing(root) == before


def test_unwritable_default_cache_warning_is_one_stderr_line(root: Path, tmp_path: Path) -> None:
    """The same through the real entry point in a fresh interpreter: the warning is one line; it goes on."""
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    env = {**os.environ, "XDG_CACHE_HOME": str(blocker)}
    result = subprocess.run(
        [sys.executable, "-m", "dslr.cli", *eval_args(root)],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert result.stderr == (
        f"dslr: warning: cannot write the range-image cache {blocker}/slameval/dslr-cache "
        f"({blocker} is not a folder); going on without it (--cache names another)\n"
    )


def test_cache_write_failing_during_the_work_is_a_warning(
    root: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    caplog: pytest.LogCaptureFixture,
) -> None:
    @contextmanager
    def disk_full(path: Path) -> Iterator[Path]:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        yield path

    monkeypatch.setattr(dslr.data, "atomic_file", disk_full)
    code, out, _ = run_dslr(capsys, monkeypatch, *eval_args(root))
    assert code == 0 and "Reconstruction" in out
    messages = [r.getMessage() for r in caplog.records]
    assert any("cannot write the range-image cache (No space left on device)" in m for m in messages), (
        messages
    )


def test_damaged_cache_file_is_recomputed(
    root: Path,
    user_cache: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    caplog: pytest.LogCaptureFixture,
) -> None:
    first = run_dslr(capsys, monkeypatch, *eval_args(root))
    cache_files = list((user_cache / "slameval" / "dslr-cache").glob("00-*.npz"))
    assert cache_files
    for cache_file in cache_files:
        cache_file.write_bytes(cache_file.read_bytes()[:100])
    again = run_dslr(capsys, monkeypatch, *eval_args(root))
    assert again == first  # the same table, from recomputed images
    assert any("unreadable range-image cache file" in r.getMessage() for r in caplog.records)


def test_dslr_and_slameval_share_one_copy_of_the_folder_rules() -> None:
    """The data root and the writable-output checks: one copy, in scanio.locations (dslr imports no
    slameval)."""
    assert slameval.data.location.data_root is scanio.locations.data_root
    assert slameval.output_folder.require_writable_folder is scanio.locations.require_writable_folder
    dslr_sources = (Path(dslr.data.__file__).parent).rglob("*.py")
    assert [p.name for p in dslr_sources if "platformdirs" in p.read_text()] == []


def test_eval_and_export_read_their_trees(
    root: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    no_work: None,
) -> None:
    """--set and --config as train's: a value out of range is one line; export's stages from a file."""
    code, _, err = run_dslr(capsys, monkeypatch, *eval_args(root, "--set", "table.emd_points=8"))
    assert_one_error(
        code, err, "--set table.emd_points=8: table.emd_points: Input should be greater than or equal to 16"
    )
    run = tmp_path / "seg-run"
    run.mkdir()
    _stage_file(run / "seg.pt")
    (tmp_path / "export.yaml").write_text(f"run_dir: {run}\nstages: [seg]\ncommand: dslr train seg\n")
    out = tmp_path / "w"
    args = ["export", "--config", str(tmp_path / "export.yaml"), "--out", str(out)]
    code, stdout, _ = run_dslr(capsys, monkeypatch, *args)
    assert code in (0, None), stdout
    assert sorted(p.name for p in out.iterdir()) == ["seg.md", "seg.pt"]
    assert "- Training command: `dslr train seg`" in (out / "seg.md").read_text()


# --- bad data files ---


def _scan_is_a_folder(root: Path) -> None:
    (root / "sequences/00/velodyne/000009.bin").mkdir()


def _label_is_a_folder(root: Path) -> None:
    label = root / "sequences/00/labels/000001.label"
    label.unlink()
    label.mkdir()


def _nan_point(root: Path) -> None:
    scan = root / "sequences/00/velodyne/000002.bin"
    points = np.fromfile(scan, dtype=np.float32)
    points[0] = np.nan
    points.tofile(scan)


def _metadata(text: bytes) -> Callable[[Path], object]:
    return lambda root: (root / "sequences/00/metadata.json").write_bytes(text)


DATA_CASES: dict[str, tuple[Callable[[Path], object], str, str]] = {
    # name: (damage, file named in the message, problem named in the message)
    "scan-unreadable": (
        _scan_is_a_folder,
        "velodyne/000009.bin",
        "cannot read scan (Is a directory)",
    ),
    "label-unreadable": (
        _label_is_a_folder,
        "labels/000001.label",
        "cannot read label file (Is a directory)",
    ),
    "metadata-binary": (_metadata(b"\xff\xfe\x00"), "metadata.json", "metadata.json is not a text file"),
    "scan-nan": (_nan_point, "velodyne/000002.bin", "NaN/inf coordinates or reflectance in 1 of"),
    "metadata-list": (_metadata(b"[1, 2]"), "metadata.json", "not a JSON object"),
    "unknown-sensor": (
        _metadata(b'{"sensor": {"preset": "ouster128"}}'),
        "sequences/00/metadata.json",
        "unknown sensor preset 'ouster128' (known presets: hdl64, vlp16)",
    ),
}


@pytest.mark.parametrize("case", sorted(DATA_CASES))
def test_bad_data_file_is_one_line_naming_it(
    case: str, root: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, no_work: None
) -> None:
    damage, file_part, problem = DATA_CASES[case]
    damage(root)
    before = listing(root)
    code, _, err = run_dslr(capsys, monkeypatch, *eval_args(root))
    assert_one_error(code, err, file_part, problem)
    assert "weights file not found" not in err
    assert listing(root) == before


def test_unknown_sensor_preset_names_it_in_dslr_infer() -> None:
    """slameval's preprocessors call dslr.infer with the metadata.json preset: a WeightsError naming it."""
    with pytest.raises(
        WeightsError, match=r"unknown sensor preset 'ouster128' \(known presets: hdl64, vlp16\)"
    ):
        load_model("dslr", sensor="ouster128")
    for sensor in SENSOR_PRESETS:  # every preset has a range-image geometry
        RangeImageConfig.for_sensor(sensor)  # type: ignore[arg-type]


# --- bad weights and stage files ---


class _RunsCode:
    """Pickles to a call of os.system: what a malicious weights file holds."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[object, tuple[str]]:
        return os.system, (f"touch {self.marker}",)


def _stage_file(path: Path) -> None:
    torch.save({"models": {}, "meta": {"data": {"pairs": 3}, "config": {"seed": 0}}}, path)


def _malicious(path: Path) -> None:
    torch.save({"models": {}, "meta": _RunsCode(path.with_name("code-ran"))}, path)


def _truncated(path: Path) -> None:
    _stage_file(path)
    path.write_bytes(path.read_bytes()[:300])


BAD_WEIGHTS: dict[str, tuple[Callable[[Path], object], str]] = {
    # name: (write the bad file, problem named in the message)
    "malicious-pickle": (_malicious, "refused: it asks for a Python object (GLOBAL posix.system)"),
    "truncated": (_truncated, "not a readable weights file, truncated or corrupt"),
    "text-renamed": (lambda p: p.write_text("these are not weights\n"), "truncated or corrupt"),
    "empty": (lambda p: p.write_bytes(b""), "truncated or corrupt (EOFError)"),
    "not-a-dict": (lambda p: torch.save([1, 2], p), "holds a list, not a dict of networks"),
}


@pytest.fixture
def run_dir(tmp_path: Path) -> Path:
    """A run folder with every stage file export needs (tiny stand-ins: export copies them and reads meta)."""
    folder = tmp_path / "run"
    folder.mkdir()
    for stage in STAGE_FILES:
        _stage_file(folder / f"{stage}.pt")
    return folder


@pytest.mark.parametrize("case", sorted(BAD_WEIGHTS))
def test_export_with_a_bad_stage_file_exports_nothing(
    case: str,
    run_dir: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    write, problem = BAD_WEIGHTS[case]
    bad = run_dir / "seg.pt"  # late in STAGE_FILES: the earlier ones must not have been copied
    write(bad)
    out = tmp_path / "weights"
    code, _, err = run_dslr(capsys, monkeypatch, "export", "--run-dir", str(run_dir), "--out", str(out))
    assert_one_error(code, err, f"{bad}: ", problem)
    assert not out.exists()
    assert not (run_dir / "code-ran").exists()


def test_export_stage_file_without_training_record(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    torch.save({"models": {}}, run_dir / "adv.pt")
    code, _, err = run_dslr(
        capsys, monkeypatch, "export", "--run-dir", str(run_dir), "--out", str(tmp_path / "w")
    )
    assert_one_error(code, err, f"{run_dir / 'adv.pt'}: no training record")


def test_export_of_one_stage_copies_only_it_and_needs_only_its_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    run = tmp_path / "seg-run"
    run.mkdir()
    _stage_file(run / "seg.pt")  # a run of the seg stage alone
    out = tmp_path / "w"
    code, stdout, _ = run_dslr(
        capsys, monkeypatch, "export", "--run-dir", str(run), "--out", str(out), "--stages", "seg"
    )
    assert code in (0, None), stdout
    assert sorted(p.name for p in out.iterdir()) == ["seg.md", "seg.pt"]
    code, _, err = run_dslr(
        capsys, monkeypatch, "export", "--run-dir", str(run), "--out", str(out), "--stages", "segg"
    )
    assert_one_error(code, err, "--stages segg: not a stage with weights")


def test_the_seg_card_names_the_real_training_scans_and_their_licence(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    run = tmp_path / "seg-run"
    run.mkdir()
    real = {"data": "../shared/data/semantickitti-mini", "seq": ["01", "02"], "licence": "CC BY-NC-SA 3.0"}
    meta = {"data": {"pairs": 3}, "config": {"seed": 0, "seg": {"real": real}}}
    torch.save({"models": {}, "meta": meta}, run / "seg.pt")
    out = tmp_path / "w"
    code, stdout, _ = run_dslr(
        capsys, monkeypatch, "export", "--run-dir", str(run), "--out", str(out), "--stages", "seg"
    )
    assert code in (0, None), stdout
    card = (out / "seg.md").read_text()
    assert "trained on SimTown and real labelled scans (../shared/data/semantickitti-mini: 01, 02)" in card
    assert "- Licence of the real training scans and labels: CC BY-NC-SA 3.0" in card
    _stage_file(run / "seg.pt")  # SimTown alone: no licence line
    run_dslr(capsys, monkeypatch, "export", "--run-dir", str(run), "--out", str(out), "--stages", "seg")
    card = (out / "seg.md").read_text()
    assert "trained on SimTown\n" in card and "Licence" not in card


@pytest.mark.parametrize(
    ("option", "problem"),
    [("--out", "cannot write there"), ("--report", "not valid JSON"), ("--report-missing", "cannot read it")],
)
def test_export_bad_out_or_report_is_refused_before_copying(
    option: str,
    problem: str,
    run_dir: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("{")
    out = tmp_path / "weights"
    args = ["export", "--run-dir", str(run_dir), "--out", str(out)]
    if option == "--out":
        out = blocker / "weights"
        args[-1] = str(out)
    else:
        args += ["--report", str(blocker if option == "--report" else tmp_path / "missing.json")]
    code, _, err = run_dslr(capsys, monkeypatch, *args)
    assert_one_error(code, err, option.removesuffix("-missing"), problem)
    assert not out.exists()


def test_export_refuses_a_malicious_stage_file_in_a_fresh_interpreter(run_dir: Path, tmp_path: Path) -> None:
    """The real entry point (`python -m dslr.cli`): exit 2, exactly one stderr line, the code never ran."""
    _malicious(run_dir / "adv.pt")
    out = tmp_path / "weights"
    result = subprocess.run(
        [sys.executable, "-m", "dslr.cli", "export", "--run-dir", str(run_dir), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    assert result.stderr == (
        f"dslr: error: {run_dir / 'adv.pt'}: refused: it asks for a Python object (GLOBAL posix.system), not "
        "only tensors; weights files are read with weights_only=True, which never runs code\n"
    )
    assert not (run_dir / "code-ran").exists() and not out.exists()


@pytest.mark.parametrize("case", ["malicious-pickle", "truncated", "text-renamed"])
def test_eval_with_a_bad_weights_file_is_one_line(
    case: str, root: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    write, problem = BAD_WEIGHTS[case]
    weights = tmp_path / "weights"
    weights.mkdir()
    write(weights / "dslr.pt")
    code, _, err = run_dslr(capsys, monkeypatch, *eval_args(root, "--weights-dir", str(weights)))
    assert_one_error(code, err, f"{weights / 'dslr.pt'}: ", problem)
    assert not (weights / "code-ran").exists()


def test_read_weights_names_a_file_it_cannot_open(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "w.pt"
    _stage_file(path)

    def denied(self: Path, *args: object, **kwargs: object) -> None:
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(self))

    monkeypatch.setattr(Path, "open", denied)
    with pytest.raises(WeightsError, match=r"w\.pt: cannot read it \(Permission denied\)"):
        read_weights(path)


@pytest.mark.parametrize(
    ("file", "write", "problem"),
    [
        ("ae.pt", _truncated, "not a readable weights file, truncated or corrupt"),
        ("ae.pt", _malicious, "refused: it asks for a Python object (GLOBAL posix.system)"),
        (
            "ae.pt",
            lambda p: torch.save({"models": {"unet": {}}}, p),
            "holds no autoencoder network (found: unet)",
        ),
        ("lqi/checkpoint.pt", _truncated, "not a readable weights file, truncated or corrupt"),
    ],
)
def test_train_with_a_bad_stage_file_is_refused_before_loading_the_data(
    file: str,
    write: Callable[[Path], object],
    problem: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Any stage's file or checkpoint in the run folder, checked before the (here missing) data is read."""
    run = tmp_path / "run"
    (run / "lqi").mkdir(parents=True)
    write(run / file)
    args = ["train", "ae", "--data", str(tmp_path / "no-such-root"), "--run-dir", str(run)]
    code, _, err = run_dslr(capsys, monkeypatch, *args)
    assert_one_error(code, err, f"{run / file}: ", problem)
    assert not (run / "code-ran").exists()


def test_train_with_a_checkpoint_of_other_networks_names_it(
    root: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A readable checkpoint that does not fit the stage's networks shows only when they exist, after `dslr
    train` printed what it trains on (to stderr): the error is the last line and the only error line."""
    run = tmp_path / "run"
    (run / "ae").mkdir(parents=True)
    torch.save({"modules": {}, "optimizer": {}, "step": 3}, run / "ae/checkpoint.pt")
    args = ["train", "ae", "--data", str(root), "--seq", "00", "--run-dir", str(run), "--ae-steps", "2"]
    code, _, err = run_dslr(capsys, monkeypatch, *args, "--no-progress")
    assert code == 2 and "Traceback" not in err
    lines = err.strip().splitlines()
    assert [line for line in lines if line.startswith("dslr: error: ")] == lines[-1:], err
    assert lines[-1] == (
        f"dslr: error: {run / 'ae/checkpoint.pt'}: does not fit this stage's networks (KeyError: 'g'); "
        "delete it to train the stage afresh"
    )


def test_train_run_dir_that_cannot_be_written_is_refused_before_loading(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    args = ["train", "ae", "--data", str(tmp_path / "no-such-root"), "--run-dir", str(blocker / "run")]
    code, _, err = run_dslr(capsys, monkeypatch, *args)
    assert_one_error(code, err, f"--run-dir {blocker / 'run'}", f"{blocker} is not a folder")


@pytest.mark.parametrize(
    ("extra", "problem"),
    [
        ([], "--real-seq needs --real-data (seg.real.data)"),
        (["--real-data", "{tmp}"], "{tmp}/sequences/01: no such sequence directory"),
    ],
)
def test_train_with_real_scans_it_cannot_read_is_refused_before_loading_simtown(
    extra: list[str], problem: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    extra = [e.replace("{tmp}", str(tmp_path)) for e in extra]
    args = ["train", "seg", "--data", str(tmp_path / "no-such-root"), "--run-dir", str(tmp_path / "run")]
    code, _, err = run_dslr(capsys, monkeypatch, *args, "--real-seq", "01", *extra)
    assert_one_error(code, err, problem.replace("{tmp}", str(tmp_path)))
