"""SimTown's catalogue: what determines a sequence (SimTownConfig), the built-in ids and their variants.

Built-in ids (seeds are disjoint between roles):
- evaluation "00".."10" (seed 100 + NN), with KITTI-like roles: 00, 02, 05, 06, 07, 09 drive a loop and
  revisit its start (05, the default demo: loops and heavy traffic); 01 (a fast, sparse arterial), 03, 04,
  08, 10 drive open routes;
- training "train00".."train09" (seed 1000 + k): for the DSLR models, never evaluated on;
- target domain "uda00".."uda04" (seed 2000 + k): a different town style (suburb: low houses, many trees)
  seen through a noisier sensor, for the DSLR-UDA experiment.

Traffic variants: "<id>-t<K>" (K >= 1) is the same drive (town, route, parked cars, sensor noise) through
other moving traffic, drawn from traffic seed K; comparisons over K are paired (same drive, same traffic
for every preprocessor of one K). simtown.generator writes a sequence; same id + same GENERATOR_VERSION =
same bytes (docs/results/revisions.md: what each version changed).
"""

from __future__ import annotations

import re
from typing import Annotated, Literal

import numpy as np
from pydantic import AfterValidator, BaseModel, Field

from scanio.errors import InputError
from simtown.lidar import LidarConfig, lidar_preset
from simtown.town import TownStyle
from simtown.traffic import CrowdConfig, JunctionConfig, OvertakingConfig, PlatoonConfig, TrafficConfig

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
