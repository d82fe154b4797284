"""SimTown sequences: the catalogue of built-in ids and the generator that writes one in the KITTI layout.

Built-in ids (seeds are disjoint between roles):
- evaluation "00".."10" (seed 100 + NN), with KITTI-like roles: 00, 02, 05, 06, 07, 09 drive a loop and
  revisit its start (05, the default demo: loops and heavy traffic); 01 (a fast, sparse arterial), 03, 04,
  08, 10 drive open routes;
- training "train00".."train09" (seed 1000 + k): for the DSLR models, never evaluated on;
- target domain "uda00".."uda04" (seed 2000 + k): a different town style (suburb: low houses, many trees)
  seen through a noisier sensor, for the DSLR-UDA experiment.

Traffic variants: "<id>-t<K>" (K >= 1) is the same drive (town, route, parked cars, sensor noise) through
other moving traffic, drawn from traffic seed K; comparisons over K are paired (same drive, same traffic
for every preprocessor of one K).

Each sequence is written with `KittiSequenceWriter` (scans with labels, the static counterpart of every scan
at the identical pose in velodyne_static/, times, calib, poses) and a metadata.json holding the generator
version and every parameter. Training and UDA ids (any id, on request) also get a separate static run of
the same route (own sequence "<id>_static", a slightly different lateral line and speed profile, no movable
objects), the input of the paper's pairing algorithm. Poses (LiDAR frame) are relative to the first pose
of the dynamic run; both runs share that frame. metadata.json also holds the sequence's S% / SD% / MD%
("dynamism", the paper's static / stationary-dynamic / moving-dynamic shares). Same id + same
GENERATOR_VERSION = same bytes. Version 6 added the traffic variants and "dynamism" to version 5, whose scans,
labels, poses and times it writes unchanged. Version 7 sweeps: each scan is motion-distorted as a spinning
LiDAR's (see slameval.data.lidar) and its pose is the sensor's at the end of the sweep; with
`motion_distortion` off it writes version 6's scans, labels, poses and times.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import AfterValidator, BaseModel, Field

from scanio.errors import InputError
from scanio.kitti import (
    METADATA_FILE,
    SCAN_DIR,
    KittiSequenceWriter,
    frame_name,
    label_dir_name,
    read_labels,
    sequence_dir,
)
from scanio.progress import Progress
from slameval.data.dynamism import dynamism
from slameval.data.lidar import Lidar, LidarConfig, lidar_preset
from slameval.data.town import Town, TownStyle, generate_town, lane_offset, smooth_path
from slameval.data.traffic import (
    CrowdConfig,
    JunctionConfig,
    Movers,
    OvertakingConfig,
    PlatoonConfig,
    TrafficConfig,
    crowd,
    junction,
    overtaking,
    plan_traffic,
    platoon,
    swept_mesh,
)

GENERATOR = "simtown"
GENERATOR_VERSION = "7"

# KITTI odometry sequence 00's velodyne -> left camera calibration (Tr), written to every calib.txt.
KITTI_TR = np.array(
    [
        [4.276802385584e-04, -9.999672484946e-01, -8.084491683471e-03, -1.198459927713e-02],
        [-7.210626507497e-03, 8.081198471645e-03, -9.999413164504e-01, -5.403984729748e-02],
        [9.999738645903e-01, 4.859485810390e-04, -7.206933692422e-03, -2.921968648686e-01],
        [0.0, 0.0, 0.0, 1.0],
    ]
)

Role = Literal["eval", "train", "uda"]


class RouteConfig(BaseModel):
    """The ego vehicle's drive. Loop: around a rectangle of `blocks` (columns, rows) of the town grid from
    grid node `start`, `laps` times (1.3 = once round, then 30% of it again: the revisit). Open: from
    `start`, one grid step per letter of `moves` ("x" = +column, "y" = +row). Speeds in m/s."""

    kind: Literal["loop", "open"] = "loop"
    start: tuple[int, int] = (1, 1)
    blocks: tuple[int, int] = (2, 1)
    laps: float = 1.3
    moves: str = "xyxy"
    speed_mps: float = 8.0
    lateral_accel_mps2: float = 3.0
    accel_mps2: float = 2.5
    stops: int = 1
    stop_s: tuple[float, float] = (2.0, 5.0)


Scenario = Literal["none", "platoon", "overtaking", "junction", "crowd"]
SCENARIOS: dict[str, str] = {
    "platoon": "a platoon: three cars ahead in the ego lane (9-26 m) and three in the lane to its left "
    "(7 m behind to 12 m ahead), all at the ego car's speed for the whole drive, as in dense highway or "
    "arterial traffic; KISS-ICP sees them standing still relative to itself",
    "overtaking": "trucks and buses 10-15 m long overtaking in the lane to the left, one after another "
    "(1.5-3 m/s faster than the ego, three spread over 45 m behind to 60 m ahead), hiding that side",
    "junction": "waiting at two junctions for 15 s each behind a queued car while cross traffic passes "
    "13-18 m ahead in both lanes (a car every 1.5-3.5 s at 7-12 m/s), then creeping 12 m at 1.5 m/s "
    "with the queue and driving off; the ego's own stops are replaced by these",
    "crowd": "a crowded pedestrian street: 40 pedestrians per 100 m of the route walking along it both "
    "ways (a quarter standing) on the road beside the ego's path and on both sidewalks",
}


class SimTownConfig(BaseModel):
    """Everything that determines a SimTown sequence."""

    seq: str
    role: Role = "eval"
    seed: int = 0
    traffic_seed: int = Field(
        0,
        ge=0,
        description="seed of the moving traffic alone: another K is the same town, route, parked cars and "
        "sensor noise with other moving cars and pedestrians (0: the built-in sequence itself)",
    )
    traffic_density: float | None = Field(
        None,
        ge=0,
        description="moving cars and pedestrians per 100 m of the town's roads, split as `traffic` splits "
        "them; None: `traffic`'s own counts. 0: the drive and the parked cars with nothing moving",
    )
    scenario: Scenario = Field(
        "none",
        description="a traffic situation added to the drive (SCENARIOS): platoon = cars at the ego's speed",
    )
    platoon: PlatoonConfig = Field(default_factory=PlatoonConfig)
    overtaking: OvertakingConfig = Field(default_factory=OvertakingConfig)
    junction: JunctionConfig = Field(default_factory=JunctionConfig)
    crowd: CrowdConfig = Field(default_factory=CrowdConfig)
    style: TownStyle = Field(default_factory=TownStyle)
    traffic: TrafficConfig = Field(default_factory=TrafficConfig)
    route: RouteConfig = Field(default_factory=RouteConfig)
    sensor: LidarConfig = Field(default_factory=LidarConfig)
    frames: int | None = Field(None, gt=0, description="keep only the first N frames (None: the whole route)")
    static_run: bool = Field(False, description="also write the separate static run <seq>_static")
    static_run_offset_m: float = Field(0.3, description="max lateral offset of the static run from the route")
    object_keep_out_m: float = Field(3.5, description="movers closer than this to the sensor are left out")


_CITY = TownStyle(block_size_m=(65.0, 95.0), parked_side_prob=0.45)
_DENSE = TownStyle(
    block_size_m=(60.0, 85.0),
    building_height_m=(8.0, 32.0),
    building_gap_m=(0.5, 5.0),
    empty_lot_prob=0.08,
    street_tree_prob=0.35,
    park_trees=80,
    building_setback_m=(0.6, 5.0),
)
_ARTERIAL = TownStyle(
    block_size_m=(110.0, 150.0),
    building_height_m=(3.0, 12.0),
    empty_lot_prob=0.45,
    street_tree_prob=0.8,
    park_trees=300,
    parked_side_prob=0.1,
    fence_prob=0.8,
    road_half_width_m=6.5,
)
_SUBURB = TownStyle(
    block_size_m=(70.0, 95.0),
    building_height_m=(3.0, 8.0),
    building_frontage_m=(8.0, 16.0),
    building_depth_m=(8.0, 14.0),
    building_setback_m=(4.0, 12.0),
    building_gap_m=(4.0, 14.0),
    l_shape_prob=0.5,
    fence_prob=0.8,
    street_tree_prob=0.9,
    tree_spacing_m=(6.0, 11.0),
    park_trees=300,
    interior_buildings=80,
    building_reflectivity=(0.35, 0.8),
    relief_m=3.0,
    roughness_m=0.2,
)
_HEAVY = TrafficConfig(cars=80, pedestrians=160, focus=0.75)
_MEDIUM = TrafficConfig(cars=40, pedestrians=70, focus=0.3)
_LIGHT = TrafficConfig(cars=15, pedestrians=20, focus=0.2)
_NOISY_HDL64 = lidar_preset("hdl64").model_copy(
    update={"range_noise_m": 0.04, "dropout": 0.05, "intensity_noise": 0.06}
)

_EVAL: dict[str, dict] = {
    "00": dict(style=_CITY, traffic=_MEDIUM, route=RouteConfig(blocks=(1, 1), laps=1.25, speed_mps=10.0)),
    "01": dict(
        style=_ARTERIAL,
        traffic=TrafficConfig(cars=35, pedestrians=4, car_speed_mps=(9.0, 16.0)),
        route=RouteConfig(kind="open", start=(0, 2), moves="xxxx", speed_mps=14.0, stops=0),
    ),
    "02": dict(
        style=_CITY, traffic=_MEDIUM, route=RouteConfig(start=(1, 0), blocks=(1, 1), laps=1.3, speed_mps=11.0)
    ),
    "03": dict(
        style=_SUBURB,
        traffic=_LIGHT,
        route=RouteConfig(kind="open", start=(0, 0), moves="xyx", speed_mps=8.0),
    ),
    "04": dict(
        style=_CITY,
        traffic=TrafficConfig(cars=30, pedestrians=20),
        route=RouteConfig(kind="open", start=(0, 1), moves="xxx", speed_mps=10.0, stops=0),
    ),
    "05": dict(style=_DENSE, traffic=_HEAVY, route=RouteConfig(blocks=(2, 1), laps=1.08, speed_mps=12.0)),
    "06": dict(
        style=_CITY, traffic=_MEDIUM, route=RouteConfig(start=(2, 1), blocks=(1, 1), laps=1.2, speed_mps=10.0)
    ),
    "07": dict(
        style=_DENSE,
        traffic=TrafficConfig(cars=12, pedestrians=30),
        route=RouteConfig(start=(1, 2), blocks=(1, 1), laps=1.2, speed_mps=9.0, stops=1),
    ),
    "08": dict(
        style=_CITY,
        traffic=_MEDIUM,
        route=RouteConfig(kind="open", start=(0, 0), moves="xyxy", speed_mps=10.0),
    ),
    "09": dict(
        style=_CITY,
        traffic=_MEDIUM,
        route=RouteConfig(start=(2, 0), blocks=(1, 2), laps=1.05, speed_mps=12.0),
    ),
    "10": dict(
        style=_SUBURB,
        traffic=_LIGHT,
        route=RouteConfig(kind="open", start=(1, 0), moves="yxy", speed_mps=9.0),
    ),
}
_TRAIN_STYLES = (_CITY, _DENSE, _CITY, _ARTERIAL, _DENSE)
EVAL_IDS = tuple(_EVAL)
TRAIN_IDS = tuple(f"train{k:02d}" for k in range(10))
UDA_IDS = tuple(f"uda{k:02d}" for k in range(5))
BUILTIN_IDS = EVAL_IDS + TRAIN_IDS + UDA_IDS


def static_run_id(seq: str) -> str:
    """The sequence id of the separate static run of `seq`."""
    return f"{seq}_static"


# Moving-traffic densities by name: cars and pedestrians (walking or standing) per 100 m of the town's roads.
# 05's own heavy traffic is 7.6 (2.5 cars, 5.1 pedestrians), 00's medium 3.5, 07's light 1.5.
TRAFFIC_DENSITIES: dict[str, float] = {"none": 0.0, "light": 1.5, "normal": 3.5, "dense": 7.5, "jam": 15.0}

_VARIANT = re.compile(
    rf"^(?P<base>.+?)(?:-(?P<scenario>{'|'.join(SCENARIOS)}))?"
    rf"(?:-(?:(?P<name>{'|'.join(TRAFFIC_DENSITIES)})|d(?P<number>[0-9]+(?:\.[0-9]+)?)))?"
    r"(?:-t(?P<seed>[1-9][0-9]*))?$"
)


def traffic_density(name: str) -> float:
    """Movers per 100 m of road for a density name (none, light, normal, dense, jam) or a number ("4.2");
    InputError for anything else."""
    if name in TRAFFIC_DENSITIES:
        return TRAFFIC_DENSITIES[name]
    try:
        value = float(name)
    except ValueError:
        value = -1.0
    if not 0.0 <= value < 1000.0:
        raise InputError(
            f"--traffic {name!r}: not a density; use {', '.join(TRAFFIC_DENSITIES)} or a number of moving "
            "cars and pedestrians per 100 m of road"
        )
    return value


def variant_id(seq: str, density: str | None = None, traffic_seed: int = 0, scenario: str = "none") -> str:
    """The id of built-in sequence `seq` driven again in a scenario, at another traffic density and/or through
    other moving traffic: "<seq>[-<scenario>][-<density>][-t<K>]" ("05-platoon", "05-dense-t3", "05-d4.2",
    "05-t1"); the name stays when the density is a preset, a number becomes "d<number>". No scenario, no
    density and K = 0 is `seq` itself."""
    parts = [seq]
    if scenario != "none":
        if scenario not in SCENARIOS:
            raise InputError(f"--scenario {scenario!r}: not a scenario ({', '.join(SCENARIOS)})")
        parts.append(scenario)
    if density is not None:
        parts.append(density if density in TRAFFIC_DENSITIES else f"d{traffic_density(density):g}")
    if traffic_seed:
        parts.append(f"t{traffic_seed}")
    return "-".join(parts)


def split_variant(seq: str) -> tuple[str, str | None, int, str]:
    """(built-in id, density as given to variant_id or None for the id's own traffic, traffic seed, scenario)
    of a sequence id: "05-dense-t3" -> ("05", "dense", 3, "none"), "05-platoon-d4.2" -> ("05", "4.2", 0,
    "platoon"), "05" -> ("05", None, 0, "none")."""
    found = _VARIANT.match(seq)
    if found is None:  # an empty id: not a variant
        return seq, None, 0, "none"
    density = found["name"] or found["number"]
    return found["base"], density, int(found["seed"] or 0), found["scenario"] or "none"


def traffic_variant(seq: str, traffic_seed: int) -> str:
    """The id of `seq`'s drive, scenario and density through the moving traffic of `traffic_seed` (a seed in
    `seq` itself is replaced): ("05", 3) -> "05-t3", ("05-platoon-dense-t2", 0) -> "05-platoon-dense". At a
    density of no moving traffic every seed draws the same (none), so every seed gives the seed-0 id:
    ("05-none", 3) -> "05-none" (a scenario's own movers do not depend on the traffic seed)."""
    base, density, _, scenario = split_variant(seq)
    if density is not None and traffic_density(density) == 0:
        traffic_seed = 0
    return variant_id(base, density, traffic_seed, scenario)


def non_negative_seeds(seeds: list[int] | None) -> list[int] | None:
    """`seeds` when none is negative (a grid's traffic_seeds, checked with the config, before any sequence is
    generated); ValueError otherwise."""
    if seeds is not None and min(seeds, default=0) < 0:
        raise ValueError(f"traffic seeds are 0 (the sequence itself) or more, not {min(seeds)}")
    return seeds


# A grid's traffic seeds (compare, srt-sweep): None, or seeds 0 or more.
TrafficSeeds = Annotated[list[int] | None, AfterValidator(non_negative_seeds)]


def is_builtin(seq: str) -> bool:
    """Whether `seq` names a built-in SimTown sequence or a variant of one ("05", "05-t3", "05-jam")."""
    base = split_variant(seq)[0]
    return (base.zfill(2) if base.isdigit() else base) in BUILTIN_IDS


def builtin_config(
    seq: str,
    sensor: str = "hdl64",
    frames: int | None = None,
    static_run: bool | None = None,
    motion_distortion: bool = True,
) -> SimTownConfig:
    """The configuration of a built-in id (see the module docstring) or of a variant of it (see
    variant_id); `static_run` None: the role's default (on for train / uda, off for eval);
    `motion_distortion` False: instantaneous scans instead of the sweep. InputError for an unknown id."""
    seq, density, traffic_seed, scenario = split_variant(seq)
    if seq.isdigit():
        seq = seq.zfill(2)
    if seq in _EVAL:
        cfg = SimTownConfig(seq=seq, role="eval", seed=100 + int(seq), **_EVAL[seq])
    elif seq in TRAIN_IDS:
        k = int(seq[5:])
        route = (
            RouteConfig(start=(k % 3, 1), blocks=(1 + k % 2, 1), laps=1.2, speed_mps=7.0 + k % 4)
            if k % 3
            else RouteConfig(kind="open", start=(0, k % 3), moves="xyxy"[: 3 + k % 2] + "x")
        )
        cfg = SimTownConfig(
            seq=seq,
            role="train",
            seed=1000 + k,
            style=_TRAIN_STYLES[k % 5],
            traffic=_HEAVY if k % 2 else _MEDIUM,
            route=route,
        )
    elif seq in UDA_IDS:
        k = int(seq[3:])
        cfg = SimTownConfig(
            seq=seq,
            role="uda",
            seed=2000 + k,
            style=_SUBURB,
            traffic=_MEDIUM,
            route=RouteConfig(start=(k % 3, 1), blocks=(1, 1 + k % 2), laps=1.2),
            sensor=_NOISY_HDL64,
        )
    else:
        raise InputError(f"{seq!r} is not a built-in SimTown sequence (built-in: {', '.join(BUILTIN_IDS)})")
    update: dict = {
        "seq": variant_id(seq, density, traffic_seed, scenario),
        "scenario": scenario,
        "traffic_seed": traffic_seed,
        "traffic_density": None if density is None else traffic_density(density),
        "frames": frames,
        "static_run": cfg.role != "eval" if static_run is None else static_run,
    }
    if sensor != "hdl64":
        noisy = cfg.sensor.range_noise_m, cfg.sensor.dropout, cfg.sensor.intensity_noise
        update["sensor"] = lidar_preset(sensor).model_copy(
            update=dict(zip(("range_noise_m", "dropout", "intensity_noise"), noisy, strict=True))
        )
    if not motion_distortion:
        sensor_config = update.get("sensor", cfg.sensor)
        update["sensor"] = sensor_config.model_copy(update={"motion_distortion": False})
    return cfg.model_copy(update=update)


# --- the ego drive ----------------------------------------------------------------------------------------


def route_nodes(town: Town, route: RouteConfig) -> list[int]:
    """The town nodes the ego route passes, in order (a loop's first node is not repeated at its end)."""
    c0, r0 = route.start
    if route.kind == "loop":
        a, b = route.blocks
        ring = (
            [(c0 + i, r0) for i in range(a)]
            + [(c0 + a, r0 + j) for j in range(b)]
            + [(c0 + a - i, r0 + b) for i in range(a)]
            + [(c0, r0 + b - j) for j in range(b)]
        )
    else:
        ring = [(c0, r0)]
        for m in route.moves:
            c, r = ring[-1]
            ring.append((c + 1, r) if m == "x" else (c, r + 1))
    try:
        return [town.node_at(c, r) for c, r in ring]
    except IndexError:
        raise ValueError(f"route {route} leaves the town grid {town.style.grid_nodes}") from None


def route_centreline(town: Town, route: RouteConfig) -> np.ndarray:
    """The road centreline (K, 2) m the ego follows, corners rounded, laps unrolled, 1 m apart."""
    nodes = route_nodes(town, route)
    closed = route.kind == "loop"
    hops = list(
        zip(nodes if closed else nodes[:-1], nodes[1:] + nodes[:1] if closed else nodes[1:], strict=True)
    )
    path = np.concatenate(
        [town.road_between(p, q)[:-1] for p, q in hops] + ([] if closed else [town.nodes[nodes[-1:]]])
    )
    path = smooth_path(path, closed=closed, sigma_m=5.0)
    if closed:
        # Start halfway along the first block side, then unroll `laps` times round.
        start = len(path) // (2 * (route.blocks[0] + route.blocks[1]))
        path = np.roll(path, -start, axis=0)
        reps = int(np.ceil(route.laps))
        path = np.concatenate([path] * reps + [path[:1]])[: int(round(route.laps * len(path)))]
    return path


def junction_waits(
    town: Town, route: RouteConfig, lane: np.ndarray, config: JunctionConfig
) -> list[tuple[int, float]]:
    """(node, the ego's stop arc length m along `lane`) for the first `config.junctions` junctions that the
    route drives straight through (heading within 20 deg 25 m before and after), on its first pass; the ego
    stops behind the queue, whose first car stands `stop_line_m` before the junction's centre."""
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(lane, axis=0), axis=1))]
    heading = np.unwrap(np.arctan2(*np.gradient(lane, axis=0).T[::-1]))
    behind = config.stop_line_m + max(config.queue_gaps_m, default=0.0)
    first_lap = arc < arc[-1] / max(route.laps, 1.0)
    waits = []
    for node in route_nodes(town, route):
        at = int(np.argmin(np.where(first_lap, np.linalg.norm(lane - town.nodes[node], axis=1), np.inf)))
        turn = np.interp(arc[at] + 25.0, arc, heading) - np.interp(arc[at] - 25.0, arc, heading)
        if abs(turn) < np.deg2rad(20.0) and arc[at] - behind > 30.0 and len(town.neighbours(node)) == 4:
            waits.append((node, float(arc[at] - behind)))
    return sorted(waits, key=lambda wait: wait[1])[: config.junctions]


def _speed_profile(
    path: np.ndarray,
    route: RouteConfig,
    rate_hz: float,
    rng: np.random.Generator,
    waits: list[tuple[float, float]] | None = None,
    creep: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    """Arc length (T,) m at each frame: cruise near route.speed_mps, slow for curves, `stops` stops (or,
    given `waits`, a stop at each (arc length m, seconds) instead), after each stop at most creep[1] m/s for
    creep[0] m (a queue moving off)."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    cum = np.r_[0.0, np.cumsum(seg)]
    heading = np.unwrap(np.arctan2(*np.gradient(path, axis=0).T[::-1]))
    curvature = np.abs(np.gradient(heading, cum))
    v_curve = np.sqrt(route.lateral_accel_mps2 / np.maximum(curvature, 1e-6))
    # Look 20 m ahead so that the car has slowed down before the curve.
    ahead = int(20 / max(np.mean(seg), 1e-3))
    v_curve = np.array([v_curve[i : i + ahead + 1].min() for i in range(len(v_curve))])
    stops = np.sort(rng.uniform(0.15, 0.85, route.stops)) * cum[-1]
    stop_len = rng.uniform(*route.stop_s, route.stops)
    if waits is not None:
        stops, stop_len = np.array([w[0] for w in waits]), np.array([w[1] for w in waits])
    dt = 1.0 / rate_hz
    s, v, out, stopped_for, k_stop = 0.0, 0.0, [], 0.0, 0
    phase = rng.uniform(0, 2 * np.pi)
    while s < cum[-1]:
        out.append(s)
        target = min(
            route.speed_mps * (1 + 0.12 * np.sin(s / 60.0 + phase)), float(np.interp(s, cum, v_curve))
        )
        if creep[0] > 0 and 0 < k_stop <= len(stops) and s < stops[k_stop - 1] + creep[0]:
            target = min(target, creep[1])
        if k_stop < len(stops) and s >= stops[k_stop] - v * v / (2 * route.accel_mps2):
            target = 0.0
            if v < 0.05:
                stopped_for += dt
                if stopped_for >= stop_len[k_stop]:
                    k_stop, stopped_for = k_stop + 1, 0.0
        step = np.clip(target - v, -route.accel_mps2 * dt, route.accel_mps2 * dt)
        v = max(v + step, 0.0)
        s += v * dt
    return np.asarray(out)


def ego_poses(
    town: Town,
    path: np.ndarray,
    s: np.ndarray,
    mount_height_m: float,
    rate_hz: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """T_town_sensor (T, 4, 4) at arc lengths s (m, one per frame at rate_hz) along the lane path: yaw along
    the path; pitch and roll follow the ground under the car plus the body's response to acceleration
    (0.4 deg per m/s^2, nose up when speeding up, leaning out of turns) and a small suspension sway (0.15 deg,
    1 cm at 1-2 Hz); the sensor `mount_height_m` above the ground."""
    from scipy.spatial.transform import Rotation  # SciPy where poses are made: reading needs none of it

    cum = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))]
    xy = np.c_[np.interp(s, cum, path[:, 0]), np.interp(s, cum, path[:, 1])]
    tangent = np.gradient(path, axis=0)
    yaw = np.interp(s, cum, np.unwrap(np.arctan2(tangent[:, 1], tangent[:, 0])))
    fwd = np.c_[np.cos(yaw), np.sin(yaw)]
    left = np.c_[-fwd[:, 1], fwd[:, 0]]
    h = town.terrain.base_height
    t = np.arange(len(s)) / rate_hz
    dt = 1.0 / rate_hz
    v = np.gradient(s, dt) if len(s) > 1 else np.zeros(len(s))
    accel = np.gradient(v, dt) if len(s) > 1 else np.zeros(len(s))
    lateral = v * (np.gradient(yaw, dt) if len(s) > 1 else np.zeros(len(s)))
    freq = rng.uniform(1.0, 2.0, 3)
    phase = rng.uniform(0, 2 * np.pi, 3)
    sway = np.deg2rad(0.15) * np.sin(2 * np.pi * freq[:2, None] * t[None, :] + phase[:2, None])
    pitch = np.arctan((h(xy + 1.5 * fwd) - h(xy - 1.5 * fwd)) / 3.0) + np.deg2rad(0.4) * accel + sway[0]
    roll = np.arctan((h(xy + 0.8 * left) - h(xy - 0.8 * left)) / 1.6) + np.deg2rad(0.4) * lateral + sway[1]
    bounce = 0.01 * np.sin(2 * np.pi * freq[2] * t + phase[2])
    poses = np.tile(np.eye(4), (len(s), 1, 1))
    poses[:, :3, :3] = Rotation.from_euler("ZYX", np.c_[yaw, -pitch, roll]).as_matrix()
    up = poses[:, :3, 2] * mount_height_m
    poses[:, :3, 3] = np.c_[xy, h(xy) + bounce] + up
    return poses


def sweep_poses(poses: np.ndarray, frame: int, column_times: np.ndarray | None) -> np.ndarray:
    """The poses (C, 4, 4) from which the columns of scan `frame` fire: a scan's pose is the one at the end of
    its sweep, so a column firing at time tau in [0, 1] of the revolution fires from the pose at fractional
    frame index frame - 1 + tau, between poses[frame - 1] and poses[frame] (translation linear, rotation
    along the geodesic; before frame 0 the first pose). Instantaneous scans (column_times None): poses[frame]
    (4, 4) itself."""
    from scipy.spatial.transform import Rotation

    if column_times is None:
        return poses[frame]
    at = np.clip(frame - 1 + column_times, 0.0, len(poses) - 1.0)
    i = at.astype(np.int64)
    j = np.minimum(i + 1, len(poses) - 1)
    a = at - i
    # the turn between the two poses a column lies between, once per pair of poses (a scan spans two pairs;
    # j follows from i)
    first, pair_of = np.unique(i, return_inverse=True)
    second = np.minimum(first + 1, len(poses) - 1)
    relative = np.einsum("mji,mjk->mik", poses[first, :3, :3], poses[second, :3, :3])
    turn = Rotation.from_matrix(relative).as_rotvec()[pair_of]
    out = np.tile(np.eye(4), (len(at), 1, 1))
    out[:, :3, :3] = np.einsum(
        "mij,mjk->mik", poses[i, :3, :3], Rotation.from_rotvec(turn * a[:, None]).as_matrix()
    )
    out[:, :3, 3] = (1 - a)[:, None] * poses[i, :3, 3] + a[:, None] * poses[j, :3, 3]
    return out


# --- writing a sequence -----------------------------------------------------------------------------------


def sensor_metadata(sensor: LidarConfig) -> dict:
    """What consumers (e.g. range-image code) need to know about the sensor."""
    return {
        "preset": sensor.preset,
        "beams": len(sensor.elevations_deg),
        "elevations_deg": sensor.elevations_deg,
        "azimuth_steps": sensor.azimuth_steps,
        "rate_hz": sensor.rate_hz,
        "max_range_m": sensor.max_range_m,
        "point_order": "ring-major: ring 0 (top beam), azimuths from +x counter-clockwise, then ring 1",
        "motion_distortion": sensor.motion_distortion,
        "sweep": "clockwise from behind (point time 0.5 * (1 - atan2(y, x) / pi) of the 1 / rate_hz s "
        "revolution), each point in the sensor frame of its own firing time; a scan's pose is the sensor's "
        "at the end of its sweep"
        if sensor.motion_distortion
        else "instantaneous: every point from the scan's pose",
    }


def _metadata(config: SimTownConfig, seq: str, frames: int, town_from_world: np.ndarray, **extra) -> dict:
    return {
        "generator": GENERATOR,
        "generator_version": GENERATOR_VERSION,
        "seq": seq,
        "role": config.role,
        "frames": frames,
        "sensor": sensor_metadata(config.sensor),
        "pose_frame": "LiDAR poses relative to the first pose of the dynamic run; town_from_world maps them "
        "into the town frame",
        "town_from_world": town_from_world.tolist(),
        "config": config.model_dump(mode="json"),
        **extra,
    }


def sequence_metadata(seq_dir: Path) -> dict:
    """A sequence folder's metadata.json ({} if it has none or it is unreadable)."""
    try:
        meta = json.loads((seq_dir / METADATA_FILE).read_text())
    except (OSError, ValueError):
        return {}
    return meta if isinstance(meta, dict) else {}


def written_frames(root: Path, seq: str, config: SimTownConfig) -> int:
    """How many first frames of sequence `seq` of `config` this SimTown version has written under root: the
    frames of a sequence it generated from `config` with another `frames` (a shorter run of the same drive,
    byte for byte its start); 0 when there is none."""
    meta = sequence_metadata(sequence_dir(root, seq))
    if (meta.get("generator"), meta.get("generator_version")) != (GENERATOR, GENERATOR_VERSION):
        return 0
    written, wanted = meta.get("config"), config.model_dump(mode="json")
    if not isinstance(written, dict) or {**written, "frames": None} != {**wanted, "frames": None}:
        return 0
    frames = meta.get("frames")
    return frames if isinstance(frames, int) and frames > 0 else 0


def traffic_at_density(traffic: TrafficConfig, density: float | None, town: Town) -> TrafficConfig:
    """`traffic` with its car and pedestrian counts set to `density` movers per 100 m of the town's roads
    (in `traffic`'s ratio of cars to pedestrians); `traffic` itself for density None."""
    if density is None:
        return traffic
    road_m = sum(float(np.linalg.norm(np.diff(road, axis=0), axis=1).sum()) for road in town.roads)
    movers = round(density * road_m / 100.0)
    cars = round(movers * traffic.cars / max(traffic.cars + traffic.pedestrians, 1))
    return traffic.model_copy(update={"cars": cars, "pedestrians": movers - cars})


def generate_sequence(
    config: SimTownConfig, root: Path, progress: Progress | None = None, extend: bool = True
) -> list[str]:
    """Write the sequence `config.seq` (and its static run if config.static_run) under `root` in the KITTI
    layout; `progress` hears of each frame written, as task "SimTown <seq>" (frames of both runs). Returns
    the sequence ids written. The frames an earlier, shorter generation of the same drive wrote there
    (written_frames) are kept and not cast again (`extend` False: every frame is): the sequence is
    extended, to the same bytes as one generated whole."""
    town = generate_town(config.style, config.seed)
    path = route_centreline(town, config.route)
    lane = lane_offset(path, config.traffic.lane_offset_m)
    rate = config.sensor.rate_hz
    # The whole route is planned (ego, traffic, static run) and then cut to config.frames, so that a short
    # version is the start of the full sequence, byte for byte.
    waits = junction_waits(town, config.route, lane, config.junction) if config.scenario == "junction" else []
    s = _speed_profile(
        lane,
        config.route,
        rate,
        np.random.default_rng([config.seed, 2]),
        [(stop, config.junction.wait_s) for _, stop in waits] if waits else None,
        (config.junction.creep_m, config.junction.creep_mps) if waits else (0.0, 0.0),
    )
    poses = ego_poses(
        town, lane, s, config.sensor.mount_height_m, rate, np.random.default_rng([config.seed, 7])
    )
    town_from_world = poses[0].copy()
    world_from_town = np.linalg.inv(town_from_world)
    times = np.arange(len(s)) / rate
    traffic = traffic_at_density(config.traffic, config.traffic_density, town)
    movers = plan_traffic(
        town,
        traffic,
        times,
        # traffic seed 0 keeps the stream every earlier version drew, so variant 0 is the sequence itself
        np.random.default_rng([config.seed, 3, *([config.traffic_seed] if config.traffic_seed else [])]),
        first_instance=len(town.parked.objects) + 1,
        focus_nodes=route_nodes(town, config.route),
    )
    if config.scenario != "none":
        first = len(town.parked.objects) + 1 + traffic.cars + traffic.pedestrians
        rng = np.random.default_rng([config.seed, 8])
        if config.scenario == "platoon":
            movers.append(platoon(town, lane, s, times, config.platoon, rng, first))
        elif config.scenario == "overtaking":
            movers.append(overtaking(town, lane, s, times, config.overtaking, rng, first))
        elif config.scenario == "junction":
            movers.append(junction(town, lane, s, times, waits, config.junction, rng, first))
        else:
            movers.append(crowd(town, lane, s, times, config.crowd, rng, first))
    lidar = Lidar(config.sensor, town.static)
    static_poses = None
    if config.static_run:
        rng = np.random.default_rng([config.seed, 4])
        cum = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(lane, axis=0), axis=1))]
        wiggle = config.static_run_offset_m * np.sin(cum / rng.uniform(40, 80) + rng.uniform(0, 2 * np.pi))
        static_lane = lane - wiggle[:, None] * np.c_[-np.gradient(lane[:, 1]), np.gradient(lane[:, 0])]
        route = config.route.model_copy(
            update={"speed_mps": config.route.speed_mps * rng.uniform(0.85, 1.1), "stops": 0}
        )
        s_static = _speed_profile(static_lane, route, rate, rng)
        static_poses = ego_poses(town, static_lane, s_static, config.sensor.mount_height_m, rate, rng)
        static_poses = static_poses[: config.frames]
    poses = poses[: config.frames]
    sid = static_run_id(config.seq)
    kept = min(written_frames(root, config.seq, config), len(poses)) if extend else 0
    kept_static = 0
    if static_poses is not None and extend:
        kept_static = min(written_frames(root, sid, config), len(static_poses))
    total = len(poses) - kept + (0 if static_poses is None else len(static_poses) - kept_static)
    done = 0
    meta_extra = {"static_run": sid if config.static_run else None}
    labels_dir = sequence_dir(root, config.seq) / label_dir_name(SCAN_DIR)
    labels = [read_labels(labels_dir / f"{frame_name(k)}.label") for k in range(kept)]
    with KittiSequenceWriter(
        root,
        config.seq,
        KITTI_TR,
        _metadata(config, config.seq, len(poses), town_from_world, **meta_extra),
        keep=kept,
    ) as writer:
        n_parked = len(town.parked.objects)
        parked = Movers(
            town.parked.objects,
            town.parked.positions[None],
            town.parked.yaws[None],
            np.zeros((1, n_parked), bool),
        )
        for k in range(kept, len(poses)):
            mesh = swept_mesh(
                [parked, *movers],
                k - 1 + lidar.slice_times,
                lidar.slice_offsets,
                poses[k],
                lidar.slice_azimuths,
                config.sensor.max_range_m + 10.0,
                config.object_keep_out_m,
            )
            rng = np.random.default_rng([config.seed, 5, k])
            dynamic, static = lidar.scan(sweep_poses(poses, k, lidar.column_times), mesh, rng)
            writer.add(dynamic, world_from_town @ poses[k], float(times[k]), static)
            labels.append(dynamic.labels)
            done += 1
            if progress:
                progress(f"SimTown {config.seq}", done, total)
        writer.metadata["dynamism"] = dynamism(labels).model_dump()  # written as the sequence is published
    written = [config.seq]
    if static_poses is not None:
        with KittiSequenceWriter(
            root,
            sid,
            KITTI_TR,
            _metadata(config, sid, len(static_poses), town_from_world, static_run_of=config.seq),
            keep=kept_static,
        ) as writer:
            for k in range(kept_static, len(static_poses)):
                rng = np.random.default_rng([config.seed, 6, k])
                _, static = lidar.scan(sweep_poses(static_poses, k, lidar.column_times), None, rng)
                writer.add(static, world_from_town @ static_poses[k], k / rate)
                done += 1
                if progress:
                    progress(f"SimTown {config.seq}", done, total)
        written.append(sid)
    return written
