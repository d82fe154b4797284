"""`slameval simulate`: (re)generate built-in SimTown sequences; `slameval render`: bird's-eye PNGs."""

from __future__ import annotations

import signal
import sys
from enum import Enum
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from scanio.errors import InputError
from scanio.kitti import KittiSequence, sequence_dir
from scanio.progress import ProgressBars
from scanio.scan import SENSOR_PRESETS, Scan, dynamic_mask
from simtown.catalogue import SCENARIOS, builtin_config, variant_id
from simtown.dynamism import Dynamism, sequence_dynamism
from slameval.cli.app import app
from slameval.cli.options import (
    DataArgument,
    DataOption,
    FramesOption,
    SeqOption,
    SlamevalCommand,
    data_path,
)
from slameval.data.location import data_root
from slameval.data.sources import open_sequence, write_simtown
from slameval.output_folder import require_writable_folder
from slameval.preprocess import PreprocessConfig
from slameval.preprocess.cleaning import dslr_call

Sensor = Enum("Sensor", {name: name for name in SENSOR_PRESETS}, type=str)


def _exit_on_sigterm() -> None:
    """Turn SIGTERM into SystemExit so that a killed run removes its temporary folders on the way out."""
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum))


def dynamism_table(rows: dict[str, Dynamism]) -> Table:
    """The paper's S% / SD% / MD% table, one row per sequence."""
    table = Table(title="dynamism (average percent of a scan's points)")
    for name in ("sequence", "S%", "SD%", "MD%"):
        table.add_column(name, justify="right")
    for seq, d in rows.items():
        table.add_row(
            seq, f"{d.static_pct:.2f}", f"{d.stationary_dynamic_pct:.2f}", f"{d.moving_dynamic_pct:.2f}"
        )
    return table


@app.command(cls=SlamevalCommand)
def simulate(
    seq: Annotated[
        list[str],
        typer.Option(
            "--seq",
            "-s",
            help="Built-in SimTown ids, one or several: --seq 00 05 train03 uda00 "
            "(evaluation 00-10, training train00-train09, target domain uda00-uda04).",
        ),
    ] = ["05"],  # noqa: B006 (typer needs a list default; it is not mutated)
    data: DataArgument = None,
    data_option: DataOption = None,
    sensor: Annotated[
        Sensor,
        typer.Option(
            "--sensor",
            help="LiDAR preset: hdl64 (64 beams, +2..-24.8 deg, 1024 azimuth "
            "steps, 120 m) or vlp16 (16 beams, +-15 deg, 100 m); both 10 Hz.",
        ),
    ] = Sensor["hdl64"],
    frames: FramesOption = None,
    stats: Annotated[
        bool,
        typer.Option(
            "--stats",
            help="Print the dynamism table (S%, SD%, MD%: average percent of "
            "static, stationary-movable and moving points per scan) of each sequence.",
        ),
    ] = False,
    force: Annotated[
        bool, typer.Option("--force", help="Regenerate a sequence that already exists.")
    ] = False,
    scenario: Annotated[
        list[str] | None,
        typer.Option(
            "--scenario",
            help="Traffic situations, one or several, each written as <id>-<scenario>: "
            + "; ".join(f"{name} = {text}" for name, text in SCENARIOS.items())
            + ". Default: none.",
            show_default=False,
        ),
    ] = None,
    traffic_seed: Annotated[
        list[int],
        typer.Option(
            "--traffic-seed",
            min=0,
            help="Traffic seeds, one or several: --traffic-seed 0 1 2 3 4. Seed K >= 1 writes sequence "
            "<id>[-<density>]-t<K>: the same drive (town, route, parked cars, sensor noise) through other "
            "moving traffic, for paired comparisons; 0 is the built-in sequence itself. `run --seq 05-t3` "
            "reads it.",
        ),
    ] = [0],  # noqa: B006 (typer needs a list default; it is not mutated)
    traffic: Annotated[
        list[str] | None,
        typer.Option(
            "--traffic",
            help="Moving-traffic densities, one or several: none, light, normal, dense, jam (0, 1.5, 3.5, "
            "7.5, 15 moving cars and pedestrians per 100 m of road) or a number. Each writes "
            "<id>-<density> (a number as <id>-d<number>), the same drive with that much traffic; none keeps "
            "the parked cars, with nothing moving. Default: the id's own traffic.",
            show_default=False,
        ),
    ] = None,
    motion_distortion: Annotated[
        bool,
        typer.Option(
            "--motion-distortion/--no-motion-distortion",
            help="The sweeping sensor: each azimuth column fires at its own time of the 0.1 s revolution "
            "while the car and the traffic move (KISS-ICP deskews it; `run --deskew` is on for such scans). "
            "--no-motion-distortion writes instantaneous scans (SimTown version 6's).",
        ),
    ] = True,
    static_run: Annotated[
        bool | None,
        typer.Option(
            "--static-run/--no-static-run",
            help="Also write the separate static run <id>_static "
            "(same route, slightly different poses, no movable objects). Default: on for training "
            "and target-domain ids, off for evaluation ids.",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Generate built-in SimTown sequences into the data root in the KITTI layout (scans, labels, static
    counterparts in velodyne_static/, poses, times, calib, metadata.json). A sequence already written by
    this generator version with the same settings is kept unless --force. Never writes into a root holding
    anything SimTown did not write (another sequence, a poses file of its own, other files: exit code 2);
    the other commands never generate into a folder named by --data."""
    _exit_on_sigterm()
    root = data_root(data_path(data, data_option))
    console = Console(stderr=True)
    rows: dict[str, Dynamism] = {}
    densities = traffic or [None]
    variants = [
        variant_id(sid, d, k, c)
        for sid in seq
        for c in scenario or ["none"]
        for d in densities
        for k in traffic_seed
    ]
    for sid in dict.fromkeys(variants):
        config = builtin_config(
            sid,
            sensor=sensor.value,
            frames=frames,
            static_run=static_run,
            motion_distortion=motion_distortion,
        )
        with ProgressBars(console) as progress:
            written = write_simtown(config, root, force, progress)
        for w in written:
            console.print(f"wrote {sequence_dir(root, w)} ({len(KittiSequence(root, w))} scans)")
        if not written:
            console.print(
                f"{sequence_dir(root, config.seq)} exists, same generator and settings (--force regenerates)"
            )
        if stats:
            rows[config.seq] = sequence_dynamism(KittiSequence(root, config.seq))
    if stats:
        Console().print(dynamism_table(rows))


class RenderColours(str, Enum):
    CLASS = "class"
    MODEL = "model"


def unet_marks(scan: Scan, sensor: str, weights: Path | None) -> tuple[np.ndarray, np.ndarray | None]:
    """What the U-Net (`weights`, else the shipped one for `sensor`) marks dynamic in a scan, (N,) bool, and
    the labels' movable points (N,) bool, None without labels."""
    from dslr.infer import segment

    marked = dslr_call(segment, scan.points, scan.rings, sensor, weights=weights)
    movable = None if scan.labels is None else dynamic_mask(scan.labels, "movable")
    return marked, movable


@app.command()
def render(
    data: DataArgument = None,
    seq: SeqOption = "05",
    data_option: DataOption = None,
    frame: Annotated[int, typer.Option("--frame", help="The scan to draw (0-based index).")] = 0,
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for the PNGs.")] = Path("render"),
    extent: Annotated[
        float, typer.Option("--extent", help="Half-width of the scan picture, metres around the sensor.")
    ] = 60.0,
    every: Annotated[
        int, typer.Option("--every", min=1, help="Route map: place every N-th scan on the map.")
    ] = 10,
    seg: Annotated[
        RenderColours,
        typer.Option(
            "--seg",
            help="Colour the scan by: class = its labels (intensity without labels); model = what the U-Net "
            "marks dynamic (against the labels' movable points when it has labels), OUT/SEQ_unetNNNNNN.png.",
        ),
    ] = RenderColours.CLASS,
    seg_weights: Annotated[
        Path | None,
        typer.Option("--seg-weights", help=PreprocessConfig.model_fields["seg_weights"].description),
    ] = None,
) -> None:
    """Bird's-eye pictures: OUT/SEQ_scanNNNNNN.png (one scan coloured by class, or OUT/SEQ_unetNNNNNN.png by
    what the U-Net marks, --seg model) and OUT/SEQ_route.png (the static counterparts, or the scans, of every
    N-th frame at their poses, and the route drawn over them; none for a source without poses). Without
    --data, a missing built-in SimTown id is generated first into the default data root."""
    data = data_path(data, data_option)
    # matplotlib and torch are imported where they are used
    from slameval.data.birdseye import marks_birdseye, route_birdseye, scan_birdseye

    require_writable_folder(out, "--out")
    with ProgressBars() as progress:
        sequence = open_sequence(seq, data, progress)
    if not 0 <= frame < len(sequence):
        raise InputError(
            f"--frame {frame}: sequence {sequence.seq} has {len(sequence)} scans (0-{len(sequence) - 1})"
        )
    title = f"sequence {sequence.seq}, scan {frame}"
    scan = sequence[frame]
    if seg is RenderColours.MODEL:
        scan_png = Path(out) / f"{sequence.seq}_unet{frame:06d}.png"
        marks_birdseye(scan, *unet_marks(scan, sequence.sensor_preset, seg_weights), scan_png, extent, title)
    else:
        scan_png = Path(out) / f"{sequence.seq}_scan{frame:06d}.png"
        scan_birdseye(scan, scan_png, extent_m=extent, title=title)
    print(scan_png)
    if sequence.poses is None:
        print(f"no route map: {sequence.path} has no poses")
        return
    static = sequence.static() or sequence
    idx = list(range(0, len(sequence), every))
    route_png = Path(out) / f"{sequence.seq}_route.png"
    route_birdseye(
        [static[i] for i in idx],
        sequence.poses[idx],
        sequence.poses,
        route_png,
        title=f"sequence {sequence.seq}: route over the map of every {every}th scan",
    )
    print(route_png)
