"""Where the autoencoders' reconstruction error comes from: per-cell errors by kind of cell, and pictures.

    .venv/bin/python experiments/reconstruction_cells.py [--data ROOT] [--seq 05 00] [--frames 30]
        [--stride 10] [--weights-dir DIR] [--floor AE.pt ...] [--out docs/results/reconstruction/cells]

On held-out SimTown frames (the dynamic scan's network window and its static counterpart, as `dslr eval`
reads them), each method's output is compared with the static scan cell by cell: the squared distance (m^2)
between the output's x, y, z and the static scan's in every window cell both scans occupy, split into the
dynamic cells (cells holding a movable point: what DSLR is for) and the static cells (everything else: what
it should leave alone). Methods: the dynamic scan itself (identity), CHCP-AE, DSLR, DSLR++, and, as the
floor any of them could reach, the disc stage's autoencoder on the *static* scan (static -> static: how well
the decoder that DSLR keeps frozen can draw a static scene at all), and so any autoencoder file given with
--floor (e.g. a longer `dslr train ae` run's ae.pt). Prints a table (mean and median per cell,
and each kind's share of the output's total squared error), writes it as Markdown and JSON, and draws one
frame's range images and error maps (PNG).
"""

from __future__ import annotations

import argparse
import json
from itertools import pairwise
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import torch

from dslr.data import DataConfig, load_sequence, range_config_for
from dslr.infer import MODELS, load_model, network_from_weights, read_weights, reconstruct_image
from dslr.range_image import RangeImageConfig, denormalise
from slameval.data.location import data_root

METHODS = {"CHCP-AE": "chcp-ae", "DSLR": "dslr", "DSLR++": "dslr++"}
FLOOR = "disc-stage AE, static -> static"


def outputs(
    dynamic: torch.Tensor, static: torch.Tensor, weights_dir: Path | None, floors: list[Path], sensor: str
) -> dict[str, np.ndarray]:
    """Each method's output (N, R, C, 3) metres on the dynamic images; the floors (the disc stage's
    autoencoder, then each autoencoder file of `floors`) on the static ones. weights_dir None: the
    sensor's shipped weights."""
    ri = range_config_for(sensor)

    def run(model: torch.nn.Module, source: torch.Tensor) -> np.ndarray:
        image = torch.cat([reconstruct_image(model, source[k : k + 8]) for k in range(0, len(source), 8)])
        return denormalise(image.numpy(), ri)

    out = {"identity (the dynamic scan)": denormalise(dynamic.numpy(), ri)}
    for label, name in (*METHODS.items(), (FLOOR, "disc-ae")):
        model = load_model(name, None if weights_dir is None else weights_dir / MODELS[name][0], sensor)
        out[label] = run(model, static if label == FLOOR else dynamic)
    for path in floors:
        model = network_from_weights(read_weights(path), "autoencoder", path)
        out[f"{path}, static -> static"] = run(model, static)
    return out


def cell_errors(
    output: np.ndarray, target: np.ndarray, both: np.ndarray, dynamic: np.ndarray
) -> dict[str, float]:
    """Squared per-cell distance (m^2) of output to target (N, R, C, 3) over the cells `both` (N, R, C)
    occupies, by kind: dynamic (`dynamic` cells) and static; each kind's share of the total."""
    squared = ((output - target) ** 2).sum(-1)
    kinds = {"dynamic": both & dynamic, "static": both & ~dynamic}
    total = float(squared[both].sum())
    row: dict[str, float] = {}
    for kind, cells in kinds.items():
        values = squared[cells]
        row[f"{kind}_mean_m2"] = float(values.mean())
        row[f"{kind}_median_m2"] = float(np.median(values))
        row[f"{kind}_share"] = float(values.sum() / total) if total > 0 else 0.0
    return row


RANGE_BINS_M = (0.0, 20.0, 40.0, 80.0, np.inf)
# beam elevation bands, degrees, top first: above the horizon (facades, trees), the horizon to -4 (far
# facades, cars' sides), -4 to -10 (near walls and cars, far ground), below -10 (near ground)
ELEVATION_BANDS_DEG = (90.0, 0.0, -4.0, -10.0, -90.0)


def static_errors_by(
    output: np.ndarray,
    target: np.ndarray,
    both: np.ndarray,
    dynamic: np.ndarray,
    value: np.ndarray,
    bounds: tuple[float, ...],
) -> list[dict[str, float]]:
    """The static cells' mean squared distance (m^2) per bin of `value` (N, R, C) between consecutive
    `bounds` (ascending or descending), with each bin's share of the static cells and of their total error."""
    squared = ((output - target) ** 2).sum(-1)
    static = both & ~dynamic
    total = float(squared[static].sum())
    rows = []
    for first, second in pairwise(bounds):
        low, high = min(first, second), max(first, second)
        cells = static & (value >= low) & (value < high)
        values = squared[cells]
        rows.append(
            {
                "from": first,
                "to": second,
                "cells_share": float(cells.sum() / max(static.sum(), 1)),
                "mean_m2": float(values.mean()) if values.size else 0.0,
                "error_share": float(values.sum() / total) if total > 0 else 0.0,
            }
        )
    return rows


def binned_table(title: str, unit: str, by_bin: dict[str, list[dict[str, float]]]) -> list[str]:
    """Markdown lines: the static cells' error per bin (`static_errors_by`) of every method."""
    first = next(iter(by_bin.values()))
    bins = [f"{b['from']:g} to {b['to']:g} {unit}" for b in first]
    shares = " / ".join(f"{100 * b['cells_share']:.0f}" for b in first)
    lines = [
        "",
        f"Static cells by {title} ({', '.join(bins)}; {shares} % of the static cells): mean squared "
        "distance (m²), and the bin's share of the static cells' total error.",
        "",
        "| method | " + " | ".join(bins) + " |",
        "|---|" + "---:|" * len(bins),
    ]
    for name, row in by_bin.items():
        lines.append(
            f"| {name} | "
            + " | ".join(f"{b['mean_m2']:.2f} ({100 * b['error_share']:.0f} %)" for b in row)
            + " |"
        )
    return lines


def draw(
    frame: int, dynamic: dict, static: np.ndarray, mask: np.ndarray, ri: RangeImageConfig, path: Path
) -> None:
    """Range (m) of the input, the target and each output on one frame, and the error maps (m)."""
    names = list(dynamic)
    fig, axes = plt.subplots(len(names) + 1, 2, figsize=(16, 1.3 * (len(names) + 1)), constrained_layout=True)
    target_range = np.linalg.norm(static, axis=-1)
    axes[0, 0].imshow(target_range, cmap="viridis", vmin=0, vmax=50, aspect="auto")
    axes[0, 0].set_title("static scan (the target): range, m", fontsize=9)
    axes[0, 1].imshow(mask, cmap="gray_r", aspect="auto")
    axes[0, 1].set_title("dynamic cells (movable points)", fontsize=9)
    for row, name in enumerate(names, start=1):
        image = dynamic[name]
        axes[row, 0].imshow(np.linalg.norm(image, axis=-1), cmap="viridis", vmin=0, vmax=50, aspect="auto")
        axes[row, 0].set_title(f"{name}: range, m", fontsize=9)
        error = np.linalg.norm(image - static, axis=-1)
        shown = axes[row, 1].imshow(error, cmap="magma", vmin=0, vmax=5, aspect="auto")
        axes[row, 1].set_title(f"{name}: distance to the static scan, m (0-5)", fontsize=9)
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
    fig.colorbar(shown, ax=axes[:, 1], shrink=0.6, label="m")
    rows = f"rows {ri.window_start}-{ri.window_start + ri.window_rows - 1} of {ri.rows}"
    fig.suptitle(
        f"SimTown frame {frame}: network window {static.shape[0]} x {static.shape[1]} ({rows})", fontsize=10
    )
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", type=Path, default=None, help="KITTI-layout root (default: SimTown's)")
    parser.add_argument("--seq", nargs="+", default=["05", "00"], help="held-out sequences")
    parser.add_argument("--frames", type=int, default=30, help="frames per sequence")
    parser.add_argument("--stride", type=int, default=10, help="every N-th frame")
    parser.add_argument("--weights-dir", type=Path, default=None, help="weights (default: the shipped ones)")
    parser.add_argument(
        "--floor", type=Path, nargs="*", default=[], help="more autoencoder files to run static -> static"
    )
    parser.add_argument("--out", type=Path, default=Path("docs/results/reconstruction/cells"))
    args = parser.parse_args()
    torch.set_num_threads(1)

    root = args.data or data_root()
    config = DataConfig(stride=args.stride, max_frames=args.frames)
    sequences = [load_sequence(root, seq, config) for seq in args.seq]
    dynamic = torch.from_numpy(np.concatenate([s.dynamic for s in sequences]))
    static_images = torch.from_numpy(np.concatenate([s.static for s in sequences]))
    both = np.concatenate([s.dynamic_valid & s.static_valid for s in sequences])
    mask = np.concatenate([s.dynamic_mask for s in sequences])
    sensor = sequences[0].sensor
    ri = range_config_for(sensor)
    target = denormalise(static_images.numpy(), ri)
    results = outputs(dynamic, static_images, args.weights_dir, args.floor, sensor)
    table = {name: cell_errors(out, target, both, mask) for name, out in results.items()}
    distance = np.linalg.norm(target, axis=-1)
    window = ri.elevations_deg()[ri.window_start : ri.window_start + ri.window_rows]
    elevation = np.broadcast_to(window[None, :, None], both.shape)
    by_range = {
        n: static_errors_by(o, target, both, mask, distance, RANGE_BINS_M) for n, o in results.items()
    }
    by_elevation = {
        n: static_errors_by(o, target, both, mask, elevation, ELEVATION_BANDS_DEG) for n, o in results.items()
    }

    header = (
        "| method | dynamic cells: mean / median (m²) | static cells: mean / median (m²) "
        "| dynamic cells' share |"
    )
    lines = [header, "|---|---:|---:|---:|"]
    for name, row in table.items():
        lines.append(
            f"| {name} | {row['dynamic_mean_m2']:.3f} / {row['dynamic_median_m2']:.4f} | "
            f"{row['static_mean_m2']:.3f} / {row['static_median_m2']:.4f} "
            f"| {100 * row['dynamic_share']:.1f} % |"
        )
    lines += binned_table("the static scan's range", "m", by_range)
    lines += binned_table("their beam's elevation", "deg", by_elevation)
    cells = int(both.sum())
    dynamic_cells = int((both & mask).sum())
    caption = (
        f"{len(dynamic)} held-out frames ({', '.join(args.seq)}; every {args.stride}th, at most "
        f"{args.frames} each), {cells} cells both scans occupy, {dynamic_cells} of them dynamic "
        f"({100 * dynamic_cells / cells:.1f} %)."
    )
    print(caption)
    print("\n".join(lines))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".md").write_text(caption + "\n\n" + "\n".join(lines) + "\n")
    args.out.with_suffix(".json").write_text(
        json.dumps(
            {
                "sequences": args.seq,
                "sensor": sensor,
                "frames": len(dynamic),
                "cells": cells,
                "table": table,
                "static_by_range": by_range,
                "static_by_elevation": by_elevation,
            },
            indent=2,
        )
        + "\n"
    )
    k = int(np.argmax(mask.reshape(len(mask), -1).mean(1)))  # the frame with the most dynamic cells
    draw(
        int(k),
        {name: out[k] for name, out in results.items()},
        target[k],
        mask[k],
        ri,
        args.out.with_suffix(".png"),
    )
    print(f"wrote {args.out.with_suffix('.md')}, .json, .png")


if __name__ == "__main__":
    main()
