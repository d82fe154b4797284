"""SimTown's moving traffic: cars driving the right-hand lanes at varied speeds with stops, pedestrians on the
sidewalks (some standing), and the mesh of every movable object near the sensor over one sweep.

Town frame, metres, seconds; yaw in radians about z (0 = +x). Each mover follows a random walk over the road
graph (no U-turns) with a piecewise-constant speed schedule; a mover is labelled with its moving class
(252 moving-car, 254 moving-person) in the frames where it moves and its plain class (10, 30) otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel

from simtown.town import (
    CAR,
    CAR_TRIANGLES,
    MOVING_CAR,
    MOVING_PERSON,
    MOVING_TRUCK,
    PERSON,
    PERSON_TRIANGLES,
    TRUCK,
    Mesh,
    Objects,
    Town,
    car_models,
    lane_offset,
    person_models,
    smooth_path,
    truck_models,
)


class TrafficConfig(BaseModel):
    """How much traffic and how it moves: counts, speeds in m/s, durations in s."""

    cars: int = 40
    car_speed_mps: tuple[float, float] = (4.0, 13.0)
    drive_s: tuple[float, float] = (4.0, 15.0)
    car_stop_prob: float = 0.35
    car_stop_s: tuple[float, float] = (2.0, 10.0)
    lane_offset_m: float = 1.75
    pedestrians: int = 60
    walk_speed_mps: tuple[float, float] = (0.8, 1.7)
    standing_fraction: float = 0.25
    pedestrian_stop_prob: float = 0.2
    focus: float = 0.5  # share of movers whose walk starts at a node of the ego route


@dataclass(frozen=True)
class Movers:
    """Objects with a pose per frame: positions (T, n, 3) m (base centre), yaws (T, n) rad, moving (T, n)."""

    objects: Objects
    positions: np.ndarray
    yaws: np.ndarray
    moving: np.ndarray


def random_route(
    town: Town, rng: np.random.Generator, min_length_m: float, start: int | None = None
) -> np.ndarray:
    """Centreline (K, 2) m of a random walk over the road graph from node `start` (None: a random node),
    no U-turns, at least `min_length_m` long."""
    a = int(rng.integers(len(town.nodes))) if start is None else start
    prev = -1
    pieces: list[np.ndarray] = []
    length = 0.0
    while length < min_length_m:
        options = [b for b in town.neighbours(a) if b != prev] or town.neighbours(a)
        b = int(rng.choice(options))
        road = town.road_between(a, b)
        pieces.append(road if not pieces else road[1:])
        length += float(np.linalg.norm(np.diff(road, axis=0), axis=1).sum())
        prev, a = a, b
    return np.concatenate(pieces)


def _schedule(
    times: np.ndarray,
    rng: np.random.Generator,
    speed: tuple[float, float],
    drive_s: tuple[float, float],
    stop_prob: float,
    stop_s: tuple[float, float],
) -> tuple[np.ndarray, np.ndarray]:
    """Arc length (T,) m travelled at each time and whether moving (T,): drive / stop segments."""
    t_breaks, s_breaks, moving_seg = [times[0] - rng.uniform(0, 10)], [0.0], []
    while t_breaks[-1] <= times[-1]:
        v = rng.uniform(*speed)
        dt = rng.uniform(*drive_s)
        t_breaks.append(t_breaks[-1] + dt)
        s_breaks.append(s_breaks[-1] + v * dt)
        moving_seg.append(v > 0)
        if rng.random() < stop_prob:
            t_breaks.append(t_breaks[-1] + rng.uniform(*stop_s))
            s_breaks.append(s_breaks[-1])
            moving_seg.append(False)
    s = np.interp(times, t_breaks, s_breaks)
    seg = np.clip(np.searchsorted(t_breaks, times, side="right") - 1, 0, len(moving_seg) - 1)
    return s, np.asarray(moving_seg)[seg]


def _follow(path: np.ndarray, s: np.ndarray, town: Town, lift_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Positions (T, 3) and yaws (T,) at arc lengths s along a path (K, 2)."""
    cum = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))]
    xy = np.c_[np.interp(s, cum, path[:, 0]), np.interp(s, cum, path[:, 1])]
    tangent = np.gradient(path, axis=0)
    heading = np.unwrap(np.arctan2(tangent[:, 1], tangent[:, 0]))
    return np.c_[xy, town.terrain.base_height(xy) + lift_m], np.interp(s, cum, heading)


def plan_traffic(
    town: Town,
    config: TrafficConfig,
    times: np.ndarray,
    rng: np.random.Generator,
    first_instance: int,
    focus_nodes: list[int],
) -> list[Movers]:
    """Moving cars and pedestrians for the frame times (T,) s; a share config.focus of them start their
    walks at one of `focus_nodes` (the ego route's), the others anywhere; instance ids count up from
    first_instance."""
    style = town.style
    groups = []
    for kind in ("car", "person"):
        n = config.cars if kind == "car" else config.pedestrians
        positions = np.zeros((len(times), n, 3))
        yaws = np.zeros((len(times), n))
        moving = np.zeros((len(times), n), bool)
        for k in range(n):
            if kind == "car":
                s, mov = _schedule(
                    times, rng, config.car_speed_mps, config.drive_s, config.car_stop_prob, config.car_stop_s
                )
                offset, lift = config.lane_offset_m, 0.0
            elif rng.random() < config.standing_fraction:
                s, mov = np.zeros(len(times)), np.zeros(len(times), bool)
                offset, lift = style.road_half_width_m + rng.uniform(0.8, style.sidewalk_width_m - 0.6), 0.15
            else:
                s, mov = _schedule(
                    times, rng, config.walk_speed_mps, (5.0, 30.0), config.pedestrian_stop_prob, (2.0, 15.0)
                )
                offset, lift = style.road_half_width_m + rng.uniform(0.8, style.sidewalk_width_m - 0.6), 0.15
            start_node = int(rng.choice(focus_nodes)) if rng.random() < config.focus else None
            walk = random_route(town, rng, s[-1] + 300.0, start_node)
            path = lane_offset(smooth_path(walk, closed=False), offset)
            start = rng.uniform(0.0, 150.0)
            positions[:, k], yaws[:, k] = _follow(path, start + s, town, lift)
            moving[:, k] = mov
        groups.append(Movers(_objects(kind, rng, n, first_instance), positions, yaws, moving))
        first_instance += n
    return groups


_KINDS = {  # kind: (models, triangles, reflectivity range, class standing, class moving)
    "car": (car_models, CAR_TRIANGLES, (0.2, 0.8), CAR, MOVING_CAR),
    "person": (person_models, PERSON_TRIANGLES, (0.15, 0.45), PERSON, MOVING_PERSON),
    "truck": (truck_models, CAR_TRIANGLES, (0.3, 0.8), TRUCK, MOVING_TRUCK),
}


def _objects(kind: str, rng: np.random.Generator, n: int, first_instance: int) -> Objects:
    """`n` objects of one kind (car, person, truck) of random shape and reflectivity, instance ids from
    first_instance."""
    models, triangles, reflectivity, standing, moving = _KINDS[kind]
    return Objects(
        models(rng, n),
        triangles,
        rng.uniform(*reflectivity, n),
        np.arange(first_instance, first_instance + n, dtype=np.uint32),
        standing,
        moving,
    )


_NOWHERE_M = 1e7  # a position no sensor sees (m)


def _escorts(
    town: Town,
    lane: np.ndarray,
    s: np.ndarray,
    gaps_m: np.ndarray,
    offsets_m: tuple[float, ...],
    objects: Objects,
) -> tuple[np.ndarray, np.ndarray]:
    """Positions (T, n, 3) and yaws (T, n) of vehicles kept at gaps_m (T, n) m along the ego lane (K, 2)
    from the ego arc lengths s (T,) m, offsets_m (n,) m to the right of it (negative: left)."""
    positions, yaws = np.zeros((len(s), len(objects), 3)), np.zeros((len(s), len(objects)))
    length = float(np.linalg.norm(np.diff(lane, axis=0), axis=1).sum())
    for k, offset in enumerate(offsets_m):
        at = s + gaps_m[:, k]
        positions[:, k], yaws[:, k] = _follow(lane_offset(lane, offset), at, town, 0.0)
        # before the lane's start or past its end there is no road to drive on: out of every scan
        positions[(at < 0) | (at > length), k, :2] = _NOWHERE_M
    return positions, yaws


class PlatoonConfig(BaseModel):
    """Cars that drive with the ego car for the whole drive, at its speed (a platoon on a two-lane street):
    each at a fixed gap along the ego lane (m, positive: ahead) and a lateral offset from it (m, negative:
    to the left, the neighbouring lane)."""

    gaps_m: tuple[float, ...] = (9.0, 17.0, 26.0, 3.0, 12.0, -7.0)
    # 3.6 m: a lane over, and outside the 3.5 m within which an object would overlap the ego car (left out)
    offsets_m: tuple[float, ...] = (0.0, 0.0, 0.0, -3.6, -3.6, -3.6)


def platoon(
    town: Town,
    lane: np.ndarray,
    s: np.ndarray,
    times: np.ndarray,
    config: PlatoonConfig,
    rng: np.random.Generator,
    first_instance: int,
) -> Movers:
    """The platoon's cars at the ego arc lengths s (T,) m along `lane` (K, 2) at `times` (T,) s: moving while
    the ego moves."""
    objects = _objects("car", rng, len(config.gaps_m), first_instance)
    gaps = np.broadcast_to(np.asarray(config.gaps_m), (len(s), len(objects)))
    positions, yaws = _escorts(town, lane, s, gaps, config.offsets_m, objects)
    moving = np.repeat((np.gradient(s, times) > 0.1)[:, None], len(objects), axis=1)  # faster than 0.1 m/s
    return Movers(objects, positions, yaws, moving)


class OvertakingConfig(BaseModel):
    """Trucks and buses (10-15 m) overtaking the ego car in the lane to its left, one after another: each
    passes at `relative_speed_mps` (m/s faster than the ego), from `window_m[0]` m behind to `window_m[1]` m
    ahead, and the next one follows (the trucks are spread evenly over the window)."""

    trucks: int = 3
    relative_speed_mps: tuple[float, float] = (1.5, 3.0)
    offset_m: float = -3.6
    window_m: tuple[float, float] = (-45.0, 60.0)


def overtaking(
    town: Town,
    lane: np.ndarray,
    s: np.ndarray,
    times: np.ndarray,
    config: OvertakingConfig,
    rng: np.random.Generator,
    first_instance: int,
) -> Movers:
    """The overtaking trucks at the ego arc lengths s (T,) m along `lane` (K, 2) at `times` (T,) s; always
    moving (they pass a stopped ego too)."""
    objects = _objects("truck", rng, config.trucks, first_instance)
    low, high = config.window_m
    start = low + (high - low) * np.arange(config.trucks) / config.trucks
    speed = rng.uniform(*config.relative_speed_mps, config.trucks)
    gaps = low + np.mod(start - low + speed * times[:, None], high - low)
    positions, yaws = _escorts(town, lane, s, gaps, (config.offset_m,) * config.trucks, objects)
    return Movers(objects, positions, yaws, np.ones((len(s), config.trucks), bool))


_JUMP_M = 10.0  # farther than any mover goes between two frames (100 m/s)


def _interpolated(g: Movers, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions (S, n, 3), yaws (S, n) and moving flags (S, n) at fractional frame indices (S,), clamped to
    the frames planned: positions and yaws interpolated linearly between two frames (a mover that jumps
    more than _JUMP_M between them is at the nearer one), the flags the nearer frame's."""
    at = np.clip(np.asarray(frames, dtype=np.float64), 0.0, len(g.positions) - 1.0)
    i = at.astype(np.int64)
    j = np.minimum(i + 1, len(g.positions) - 1)
    a = (at - i)[:, None]
    # A mover that reappears elsewhere (an overtaking truck starting its next pass) is not swept across.
    jumps = np.linalg.norm(g.positions[j] - g.positions[i], axis=-1) > _JUMP_M
    a = np.where(jumps, np.round(a), a)
    turn = np.mod(g.yaws[j] - g.yaws[i] + np.pi, 2 * np.pi) - np.pi
    positions = (1 - a)[..., None] * g.positions[i] + a[..., None] * g.positions[j]
    return positions, g.yaws[i] + a * turn, g.moving[np.round(at).astype(np.int64)]


def _posed_mesh(
    obj: Objects, which: np.ndarray, positions: np.ndarray, yaws: np.ndarray, moving: np.ndarray
) -> Mesh:
    """The mesh of copies of objects of `obj`: object index (P,) of each copy, its position (P, 3) m, yaw (P,)
    rad and moving flag (P,) choosing its class."""
    c, s = np.cos(yaws), np.sin(yaws)
    rot = np.zeros((len(which), 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = c, -s, s, c, 1.0
    verts = np.einsum("nij,nvj->nvi", rot, obj.local_vertices[which]) + positions[:, None, :]
    n_v, n_f = obj.local_vertices.shape[1], len(obj.triangles)
    tris = obj.triangles[None] + (np.arange(len(which)) * n_v)[:, None, None]
    cls = np.where(moving, obj.moving_class, obj.static_class).astype(np.uint32)
    labels = cls | (obj.instance[which].astype(np.uint32) << 16)
    return Mesh(
        verts.reshape(-1, 3).astype(np.float32),
        tris.reshape(-1, 3).astype(np.uint32),
        np.repeat(labels, n_f),
        np.repeat(obj.reflectivity[which], n_f).astype(np.float32),
    )


def _near(positions: np.ndarray, center_xy: np.ndarray, radius_m: float, keep_out_m: float) -> np.ndarray:
    """Indices of the objects (positions (n, 3) m) within radius_m of center_xy and beyond keep_out_m."""
    d = np.linalg.norm(positions[:, :2] - center_xy, axis=1)
    return np.flatnonzero((d < radius_m) & (d > keep_out_m))


# Added to an object's own size when choosing the slices of a sweep that can see it: how far it and the
# sensor's heading can move in one revolution.
_SWEEP_MARGIN_M = 2.5


def swept_mesh(
    groups: list[Movers],
    frames: np.ndarray,
    offsets: np.ndarray,
    sensor_pose: np.ndarray,
    slice_azimuths: np.ndarray,
    radius_m: float,
    keep_out_m: float,
) -> Mesh:
    """One mesh of the movers at each of the fractional frame indices `frames` (S,), the copy at frames[j]
    shifted by offsets[j] (S, 3) m (a sensor casts the rays of slice j shifted alike, so that they meet that
    copy alone). Only the objects within radius_m and beyond keep_out_m of the sensor (sensor_pose (4, 4)
    T_town_sensor) at the last of `frames` are kept, each copied only into the slices whose azimuths can see
    it (slice_azimuths (S,) rad: the middle of each of S equal slices, sensor frame)."""
    half_slice = np.pi / len(frames)
    parts = []
    for g in groups:
        positions, yaws, moving = _interpolated(g, frames)
        sel = _near(positions[-1], sensor_pose[:2, 3], radius_m, keep_out_m)
        if not len(sel):
            continue
        local = (positions[-1, sel] - sensor_pose[:3, 3]) @ sensor_pose[:3, :3]
        distance = np.linalg.norm(local[:, :2], axis=1)
        size = np.linalg.norm(g.objects.local_vertices[sel, :, :2], axis=2).max(axis=1) + _SWEEP_MARGIN_M
        reach = np.arcsin(np.minimum(1.0, size / distance)) + half_slice
        off = np.arctan2(local[:, 1], local[:, 0])[None, :] - slice_azimuths[:, None]
        seen = np.abs(np.mod(off + np.pi, 2 * np.pi) - np.pi) <= reach[None, :]
        slot, obj = np.nonzero(seen)
        parts.append(
            _posed_mesh(
                g.objects,
                sel[obj],
                positions[slot, sel[obj]] + offsets[slot],
                yaws[slot, sel[obj]],
                moving[slot, sel[obj]],
            )
        )
    return _joined(parts)


def _joined(parts: list[Mesh]) -> Mesh:
    """The parts as one mesh; an empty mesh for no parts."""
    if not parts:
        return Mesh(
            np.zeros((0, 3), np.float32),
            np.zeros((0, 3), np.uint32),
            np.zeros(0, np.uint32),
            np.zeros(0, np.float32),
        )
    return Mesh.concat(parts)


class JunctionConfig(BaseModel):
    """The ego car waiting at junctions in a queue while cross traffic passes in front, then creeping off:
    at up to `junctions` of the route's straight-through junctions it stops behind `queue_gaps_m` (m ahead
    in its lane: the cars it queues behind, the first at the stop line) for `wait_s` s, while cars cross on
    the other road in both lanes at `cross_speed_mps` every `headway_s` s; then the queue creeps at
    `creep_mps` for `creep_m` m and drives off (the queue accelerating away at 1.5 m/s^2)."""

    junctions: int = 2
    wait_s: float = 15.0
    queue_gaps_m: tuple[float, ...] = (6.5,)
    stop_line_m: float = 8.0
    cross_speed_mps: tuple[float, float] = (7.0, 12.0)
    headway_s: tuple[float, float] = (1.5, 3.5)
    creep_m: float = 12.0
    creep_mps: float = 1.5


def _wait_window(s: np.ndarray, times: np.ndarray, stop_m: float) -> tuple[float, float]:
    """The first and last time (s) at which the ego (arc lengths s (T,) m) stands near arc length stop_m."""
    near = np.flatnonzero(np.abs(s - stop_m) < 3.0)  # braking at 2.5 m/s^2 stops within a metre or two
    still = near[np.gradient(s, times)[near] < 0.05]
    hold = still if len(still) else near
    return float(times[hold[0]]), float(times[hold[-1]])


def junction(
    town: Town,
    lane: np.ndarray,
    s: np.ndarray,
    times: np.ndarray,
    waits: list[tuple[int, float]],
    config: JunctionConfig,
    rng: np.random.Generator,
    first_instance: int,
) -> Movers:
    """The queues and the cross traffic of the ego's waits: `waits` holds (junction node, the ego's stop arc
    length m along `lane`) each; s (T,) m the ego's arc lengths at `times` (T,) s."""
    columns: list[tuple[np.ndarray, np.ndarray]] = []  # per car: positions (T, 3), yaws (T,)
    length = float(np.linalg.norm(np.diff(lane, axis=0), axis=1).sum())
    for node, stop in waits:
        t_stop, t_go = _wait_window(s, times, stop)
        released = s >= stop + config.creep_m
        t_release = times[np.argmax(released)] if released.any() else np.inf
        for gap in config.queue_gaps_m:
            at = np.where(s < stop, stop + gap, s + gap)
            at = at + 0.75 * np.clip(times - t_release, 0.0, None) ** 2
            pos, yaw = _follow(lane, at, town, 0.0)
            seen = (s > stop - 150.0) & (at < stop + gap + 200.0) & (at <= length)
            pos[~seen, :2] = _NOWHERE_M
            columns.append((pos, yaw))
        heading = np.gradient(lane, axis=0)[int(np.argmin(np.linalg.norm(lane - town.nodes[node], axis=1)))]
        cross = [
            b
            for b in town.neighbours(node)
            if abs(np.dot(town.nodes[b] - town.nodes[node], heading))
            < 0.5 * np.linalg.norm(town.nodes[b] - town.nodes[node]) * np.linalg.norm(heading)
        ]
        if len(cross) < 2:
            continue
        a, b = cross[:2]
        road = smooth_path(
            np.concatenate([town.road_between(a, node), town.road_between(node, b)[1:]]), False
        )
        arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(road, axis=0), axis=1))]
        middle = float(arc[np.argmin(np.linalg.norm(road - town.nodes[node], axis=1))])
        t = t_stop - 5.0
        while t < t_go - 2.0:
            forward = rng.integers(2) == 0
            path = lane_offset(road if forward else road[::-1], 1.75)
            total = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
            centre = middle if forward else total - middle
            at = centre + rng.uniform(*config.cross_speed_mps) * (times - t)
            pos, yaw = _follow(path, at, town, 0.0)
            pos[(at < 0) | (at > total), :2] = _NOWHERE_M
            columns.append((pos, yaw))
            t += rng.uniform(*config.headway_s)
    objects = _objects("car", rng, len(columns), first_instance)
    positions = np.stack([c[0] for c in columns], axis=1) if columns else np.zeros((len(s), 0, 3))
    yaws = np.stack([c[1] for c in columns], axis=1) if columns else np.zeros((len(s), 0))
    moving = np.gradient(positions, times, axis=0)[..., :2]
    return Movers(objects, positions, yaws, np.linalg.norm(moving, axis=-1) > 0.1)


class CrowdConfig(BaseModel):
    """A crowded pedestrian street: `per_100m` pedestrians per 100 m of the ego's route walking along it in
    both directions at `walk_mps` (a share `standing` of them standing), on the road beside the ego's lane
    and on both sidewalks, from `clearance_m` m beside the ego's path to the sidewalks' far edge."""

    per_100m: float = 40.0
    walk_mps: tuple[float, float] = (0.8, 1.7)
    standing: float = 0.25
    clearance_m: float = 2.5


def crowd(
    town: Town,
    lane: np.ndarray,
    s: np.ndarray,
    times: np.ndarray,
    config: CrowdConfig,
    rng: np.random.Generator,
    first_instance: int,
) -> Movers:
    """The crowd along the ego lane (K, 2) m (the ego at arc lengths s (T,) m at `times` (T,) s)."""
    style = town.style
    length = float(np.linalg.norm(np.diff(lane, axis=0), axis=1).sum())
    n = int(round(config.per_100m * length / 100.0))
    # The ego lane lies lane_offset_m right of the centreline: the street spans these offsets from it.
    edge = style.road_half_width_m + style.sidewalk_width_m - 0.4
    left, right = -(edge + 1.75), edge - 1.75
    side = rng.random(n) < 0.5
    offsets = np.where(
        side, rng.uniform(config.clearance_m, right, n), -rng.uniform(config.clearance_m, -left, n)
    )
    speed = rng.uniform(*config.walk_mps, n) * rng.choice([-1.0, 1.0], n)
    speed[rng.random(n) < config.standing] = 0.0
    start = rng.uniform(0.0, length, n)
    positions, yaws = np.zeros((len(s), n, 3)), np.zeros((len(s), n))
    for k in range(n):
        at = start[k] + speed[k] * times
        positions[:, k], yaws[:, k] = _follow(lane_offset(lane, offsets[k]), at, town, 0.15)
        yaws[:, k] += np.pi if speed[k] < 0 else 0.0
        positions[(at < 0) | (at > length), k, :2] = _NOWHERE_M
    moving = np.broadcast_to(speed != 0.0, (len(s), n)).copy()
    return Movers(_objects("person", rng, n, first_instance), positions, yaws, moving)
