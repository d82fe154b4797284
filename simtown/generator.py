"""Writing a SimTown sequence in the KITTI layout: the town, the drive, the traffic, cast scan by scan.

Each sequence is written with `KittiSequenceWriter` (scans with labels, the static counterpart of every scan
at the identical pose in velodyne_static/, times, calib, poses) and a metadata.json holding the generator
version and every parameter. Training and UDA ids (any id, on request) also get a separate static run of
the same route (own sequence "<id>_static", a slightly different lateral line and speed profile, no movable
objects), the input of the paper's pairing algorithm. Poses (LiDAR frame) are relative to the first pose
of the dynamic run; both runs share that frame. metadata.json also holds the sequence's S% / SD% / MD%
("dynamism", the paper's static / stationary-dynamic / moving-dynamic shares). Each scan is motion-distorted
as a spinning LiDAR's (see simtown.lidar) and its pose is the sensor's at the end of the sweep.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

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
from simtown.catalogue import GENERATOR, GENERATOR_VERSION, KITTI_TR, SimTownConfig, static_run_id
from simtown.drive import ego_poses, junction_waits, route_centreline, route_nodes, speed_profile, sweep_poses
from simtown.dynamism import dynamism
from simtown.lidar import Lidar, LidarConfig
from simtown.town import Town, generate_town, lane_offset
from simtown.traffic import (
    Movers,
    TrafficConfig,
    crowd,
    junction,
    overtaking,
    plan_traffic,
    platoon,
    swept_mesh,
)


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
    s = speed_profile(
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
        s_static = speed_profile(static_lane, route, rate, rng)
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
