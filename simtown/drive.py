"""The ego vehicle's drive through a SimTown: the route's centreline, its speed along it, and the sensor's
poses (T_town_sensor, 4x4, metres), per frame and per column of a spinning LiDAR's sweep."""

from __future__ import annotations

import numpy as np

from simtown.catalogue import RouteConfig
from simtown.town import Town, smooth_path
from simtown.traffic import JunctionConfig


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


def speed_profile(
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
