"""SimTown's procedural world: a road network with loops and the static town around it, as triangle meshes.

Everything is in the town (world) frame: metres, x east, y north, z up. A town is a jittered, rotated grid of
intersections joined by gently curved roads (so every block is a loop), a ground mesh (road / sidewalk /
undulating terrain), buildings of varied footprint, height, setback and orientation (some L-shaped), poles
(some with signs), street and park trees (trunk + crown), fences along empty lots, and parked cars. The
static meshes carry one SemanticKITTI label and one reflectivity per triangle; the parked cars are movable
objects, kept apart (`Town.parked`) so that the static scene is "the town without any movable object".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from pydantic import BaseModel

if TYPE_CHECKING:  # SciPy is imported where a town is built: reading sequences needs none of it
    from scipy.spatial import cKDTree

# SemanticKITTI classes used by SimTown.
CAR, PERSON, MOVING_CAR, MOVING_PERSON = 10, 30, 252, 254
TRUCK, MOVING_TRUCK = 18, 258
ROAD, SIDEWALK, BUILDING, FENCE = 40, 48, 50, 51
VEGETATION, TRUNK, TERRAIN, POLE, TRAFFIC_SIGN, OTHER_OBJECT = 70, 71, 72, 80, 81, 99


class TownStyle(BaseModel):
    """The look of a town: sizes and heights in metres, probabilities per lot or street side, counts."""

    grid_nodes: tuple[int, int] = (5, 5)
    block_size_m: tuple[float, float] = (75.0, 110.0)
    node_jitter_m: float = 12.0
    road_bow: float = 0.06
    road_half_width_m: float = 5.5
    sidewalk_width_m: float = 3.5
    building_height_m: tuple[float, float] = (4.0, 24.0)
    building_frontage_m: tuple[float, float] = (8.0, 28.0)
    building_depth_m: tuple[float, float] = (8.0, 22.0)
    building_setback_m: tuple[float, float] = (0.6, 9.0)
    building_gap_m: tuple[float, float] = (1.0, 9.0)
    building_yaw_jitter_deg: float = 6.0
    building_reflectivity: tuple[float, float] = (0.25, 0.6)
    interior_buildings: int = 60
    facade_recess_prob: float = 0.5
    empty_lot_prob: float = 0.15
    l_shape_prob: float = 0.3
    fence_prob: float = 0.5
    street_tree_prob: float = 0.6
    tree_spacing_m: tuple[float, float] = (7.0, 16.0)
    park_trees: int = 150
    pole_spacing_m: tuple[float, float] = (12.0, 25.0)
    clutter_spacing_m: tuple[float, float] = (6.0, 18.0)
    sign_prob: float = 0.3
    parked_side_prob: float = 0.55
    parked_gap_m: tuple[float, float] = (0.8, 9.0)
    relief_m: float = 1.5
    roughness_m: float = 0.12
    ground_cell_m: float = 1.5
    margin_m: float = 70.0


@dataclass(frozen=True)
class Mesh:
    """Triangles in the town frame: vertices (V, 3) float32 m, triangles (F, 3) uint32, and per triangle a
    SemanticKITTI label (F,) uint32 (class | instance << 16) and a reflectivity (F,) float32 in [0, 1]."""

    vertices: np.ndarray
    triangles: np.ndarray
    labels: np.ndarray
    reflectivity: np.ndarray

    @staticmethod
    def concat(parts: list[Mesh]) -> Mesh:
        """One mesh holding all `parts` (triangle indices shifted)."""
        offsets = np.cumsum([0] + [len(p.vertices) for p in parts[:-1]])
        return Mesh(
            np.concatenate([p.vertices for p in parts]).astype(np.float32),
            np.concatenate([p.triangles + o for p, o in zip(parts, offsets, strict=True)]).astype(np.uint32),
            np.concatenate([p.labels for p in parts]).astype(np.uint32),
            np.concatenate([p.reflectivity for p in parts]).astype(np.float32),
        )


# A unit box [-0.5, 0.5]^2 x [0, 1] and its 12 triangles; a unit icosphere for tree crowns.
_BOX_VERTS = np.array(
    [[x, y, z] for z in (0.0, 1.0) for y in (-0.5, 0.5) for x in (-0.5, 0.5)], dtype=np.float64
)
_BOX_TRIS = np.array(
    [
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ],
    dtype=np.uint32,
)


def _icosphere() -> tuple[np.ndarray, np.ndarray]:
    t = (1 + 5**0.5) / 2
    v = np.array(
        [
            [-1, t, 0],
            [1, t, 0],
            [-1, -t, 0],
            [1, -t, 0],
            [0, -1, t],
            [0, 1, t],
            [0, -1, -t],
            [0, 1, -t],
            [t, 0, -1],
            [t, 0, 1],
            [-t, 0, -1],
            [-t, 0, 1],
        ],
        dtype=np.float64,
    )
    f = np.array(
        [
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ],
        dtype=np.uint32,
    )
    # One subdivision: 80 triangles, round enough for a crown.
    verts = list(v / np.linalg.norm(v, axis=1, keepdims=True))
    mid: dict[tuple[int, int], int] = {}

    def midpoint(a: int, b: int) -> int:
        key = (min(a, b), max(a, b))
        if key not in mid:
            m = verts[a] + verts[b]
            verts.append(m / np.linalg.norm(m))
            mid[key] = len(verts) - 1
        return mid[key]

    faces = []
    for a, b, c in f:
        ab, bc, ca = midpoint(a, b), midpoint(b, c), midpoint(c, a)
        faces += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
    return np.array(verts), np.array(faces, dtype=np.uint32)


_SPHERE_VERTS, _SPHERE_TRIS = _icosphere()


def _rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def box_vertices(center: np.ndarray, size: tuple[float, float, float], yaw: float) -> np.ndarray:
    """The 8 corners (8, 3) of a box of size (length along yaw, width, height) with its base centre at
    `center` (x, y, z_base), rotated by `yaw` radians about z."""
    return (_BOX_VERTS * np.asarray(size)) @ _rot_z(yaw).T + np.asarray(center, dtype=np.float64)


def _part(verts: np.ndarray, tris: np.ndarray, label: int, refl: float) -> Mesh:
    n = len(tris)
    return Mesh(verts.astype(np.float32), tris, np.full(n, label, np.uint32), np.full(n, refl, np.float32))


def _box(center: np.ndarray, size: tuple[float, float, float], yaw: float, label: int, refl: float) -> Mesh:
    return _part(box_vertices(center, size, yaw), _BOX_TRIS, label, refl)


def _cylinder(
    base: np.ndarray, radius: float, height: float, label: int, refl: float, sides: int = 8
) -> Mesh:
    a = np.arange(sides) * 2 * np.pi / sides
    ring = np.c_[radius * np.cos(a), radius * np.sin(a)]
    verts = np.r_[np.c_[ring, np.zeros(sides)], np.c_[ring, np.full(sides, height)]] + base
    i = np.arange(sides)
    j = (i + 1) % sides
    tris = np.r_[np.c_[i, j, i + sides], np.c_[j, j + sides, i + sides]].astype(np.uint32)
    return _part(verts, tris, label, refl)


def _ellipsoid(
    center: np.ndarray, radii: tuple[float, float, float], label: int, refl: float, rng: np.random.Generator
) -> Mesh:
    """An ellipsoid with a bumpy surface (each vertex's radius scaled by 0.75-1.25), for foliage."""
    bumps = rng.uniform(0.75, 1.25, (len(_SPHERE_VERTS), 1))
    return _part(_SPHERE_VERTS * bumps * np.asarray(radii) + center, _SPHERE_TRIS, label, refl)


@dataclass(frozen=True)
class Terrain:
    """Ground height z(x, y) in metres: a gentle large-scale relief (what roads follow) plus, away from the
    streets, a small undulation."""

    slope: np.ndarray  # (2,) dz/dx, dz/dy
    relief_m: float
    wavelengths_m: np.ndarray  # (2,)
    phases: np.ndarray  # (4,)
    roughness_m: float

    def base_height(self, xy: np.ndarray) -> np.ndarray:
        """Street-level height (N,) at points xy (N, 2)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        kx, ky = 2 * np.pi / self.wavelengths_m
        return (
            xy[:, 0] * self.slope[0]
            + xy[:, 1] * self.slope[1]
            + self.relief_m * np.sin(kx * xy[:, 0] + self.phases[0]) * np.sin(ky * xy[:, 1] + self.phases[1])
        )

    def undulation(self, xy: np.ndarray) -> np.ndarray:
        """Small-scale terrain undulation (N,) in metres (added only off the streets)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return self.roughness_m * (
            np.sin(xy[:, 0] / 7.3 + self.phases[2]) * np.sin(xy[:, 1] / 9.1 + self.phases[3])
            + 0.5 * np.sin((xy[:, 0] + xy[:, 1]) / 3.7)
        )


@dataclass(frozen=True)
class Objects:
    """A set of movable objects of one kind, all with the same mesh topology.

    local_vertices: (n, V, 3) float64 m in each object's own frame (x forward, z up, base at z = 0);
    triangles (F, 3) shared; reflectivity (n,); instance (n,) ids unique within a sequence;
    static_class / moving_class: the SemanticKITTI class when standing still / moving.
    """

    local_vertices: np.ndarray
    triangles: np.ndarray
    reflectivity: np.ndarray
    instance: np.ndarray
    static_class: int
    moving_class: int

    def __len__(self) -> int:
        return len(self.local_vertices)


def car_models(rng: np.random.Generator, n: int) -> np.ndarray:
    """Local vertices (n, 16, 3) of `n` cars: a body box on 0.3 m of ground clearance and a cabin box."""
    length = rng.uniform(3.9, 4.9, n)
    width = rng.uniform(1.7, 1.95, n)
    body = rng.uniform(0.75, 0.95, n)
    cabin = rng.uniform(0.45, 0.65, n)
    out = np.empty((n, 16, 3))
    for k in range(n):
        out[k, :8] = box_vertices(np.array([0.0, 0.0, 0.3]), (length[k], width[k], body[k]), 0.0)
        cab_len = length[k] * rng.uniform(0.45, 0.6)
        out[k, 8:] = box_vertices(
            np.array([-0.08 * length[k], 0.0, 0.3 + body[k]]), (cab_len, width[k] - 0.12, cabin[k]), 0.0
        )
    return out


def truck_models(rng: np.random.Generator, n: int) -> np.ndarray:
    """Local vertices (n, 16, 3) of `n` trucks and buses 10-15 m long (the car topology, CAR_TRIANGLES): a
    cargo box (or bus body) 3.0-3.6 m high on 0.4 m of clearance and a 2.2 m cab in front."""
    length = rng.uniform(10.0, 15.0, n)
    width = rng.uniform(2.45, 2.55, n)
    height = rng.uniform(3.0, 3.6, n)
    out = np.empty((n, 16, 3))
    for k in range(n):
        cargo = length[k] - 2.4
        out[k, :8] = box_vertices(np.array([-1.2, 0.0, 0.4]), (cargo, width[k], height[k] - 0.4), 0.0)
        out[k, 8:] = box_vertices(
            np.array([(length[k] - 2.2) / 2.0, 0.0, 0.4]), (2.2, width[k] - 0.1, 2.4), 0.0
        )
    return out


def person_models(rng: np.random.Generator, n: int) -> np.ndarray:
    """Local vertices (n, 24, 3) of `n` pedestrians: legs, torso and head boxes (1.55-1.95 m tall)."""
    height = rng.uniform(1.55, 1.95, n)
    out = np.empty((n, 24, 3))
    for k in range(n):
        h = height[k]
        out[k, :8] = box_vertices(np.zeros(3), (0.25, 0.38, 0.47 * h), 0.0)
        out[k, 8:16] = box_vertices(np.array([0.0, 0.0, 0.47 * h]), (0.28, 0.46, 0.4 * h), 0.0)
        out[k, 16:] = box_vertices(np.array([0.0, 0.0, 0.87 * h]), (0.2, 0.18, 0.13 * h), 0.0)
    return out


CAR_TRIANGLES = np.r_[_BOX_TRIS, _BOX_TRIS + 8]
PERSON_TRIANGLES = np.r_[_BOX_TRIS, _BOX_TRIS + 8, _BOX_TRIS + 16]


@dataclass(frozen=True)
class Placed:
    """Objects with fixed poses: positions (n, 3) m of their base centres and yaws (n,) radians."""

    objects: Objects
    positions: np.ndarray
    yaws: np.ndarray


@dataclass(frozen=True)
class Town:
    """A generated town: road graph, street-level terrain, the static mesh and the parked cars.

    nodes (N, 2) m; edges (E, 2) node indices; roads: per edge its centreline polyline (K, 2) m from
    edges[e, 0] to edges[e, 1]; grid_index (N, 2) the (column, row) of each node in the jittered grid.
    """

    style: TownStyle
    nodes: np.ndarray
    grid_index: np.ndarray
    edges: np.ndarray
    roads: list[np.ndarray]
    terrain: Terrain
    static: Mesh
    parked: Placed

    def node_at(self, col: int, row: int) -> int:
        """The node index at grid position (col, row)."""
        return int(np.flatnonzero((self.grid_index[:, 0] == col) & (self.grid_index[:, 1] == row))[0])

    def road_between(self, a: int, b: int) -> np.ndarray:
        """The centreline (K, 2) from node a to node b (reversed if the edge is stored b -> a)."""
        for e, (i, j) in enumerate(self.edges):
            if (i, j) == (a, b):
                return self.roads[e]
            if (i, j) == (b, a):
                return self.roads[e][::-1]
        raise KeyError(f"no road between nodes {a} and {b}")

    def neighbours(self, a: int) -> list[int]:
        """Nodes joined to node a by a road."""
        return [int(j if i == a else i) for i, j in self.edges if a in (i, j)]


def _road_polyline(p: np.ndarray, q: np.ndarray, bow: float, step: float = 2.0) -> np.ndarray:
    """A gently curved road from p to q: a half-sine lateral bow of `bow` times the length."""
    length = float(np.linalg.norm(q - p))
    u = np.linspace(0.0, 1.0, max(int(length / step), 2) + 1)
    normal = np.array([-(q - p)[1], (q - p)[0]]) / length
    return p + np.outer(u, q - p) + np.outer(bow * length * np.sin(np.pi * u), normal)


def _frames_along(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cumulative arc length (K,), unit tangents (K, 2) and left normals (K, 2) of a polyline."""
    d = np.diff(poly, axis=0)
    s = np.r_[0.0, np.cumsum(np.linalg.norm(d, axis=1))]
    tangent = np.gradient(poly, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    return s, tangent, np.c_[-tangent[:, 1], tangent[:, 0]]


def _at(poly: np.ndarray, s_query: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Point, tangent and left normal of a polyline at arc length s_query."""
    s, tangent, normal = _frames_along(poly)
    p = np.c_[np.interp(s_query, s, poly[:, 0]), np.interp(s_query, s, poly[:, 1])][0]
    k = min(int(np.searchsorted(s, s_query)), len(s) - 1)
    return p, tangent[k], normal[k]


class _Occupancy:
    """A 1 m grid of the town marking what is taken (streets, buildings, trees) to keep objects apart."""

    def __init__(self, lo: np.ndarray, hi: np.ndarray, street_dist: cKDTree, street_clear_m: float):
        self.lo = lo
        self.shape = tuple(np.ceil(hi - lo).astype(int) + 1)
        gx, gy = np.meshgrid(
            np.arange(self.shape[0]) + lo[0], np.arange(self.shape[1]) + lo[1], indexing="ij"
        )
        d, _ = street_dist.query(np.c_[gx.ravel(), gy.ravel()])
        self.taken = (d < street_clear_m).reshape(self.shape)

    def _cells(self, center: np.ndarray, half: tuple[float, float], yaw: float) -> tuple[np.ndarray, ...]:
        r = float(np.hypot(*half)) + 1.0
        i0 = np.floor(center - r - self.lo).astype(int)
        i1 = np.ceil(center + r - self.lo).astype(int)
        if (i0 < 0).any() or i1[0] >= self.shape[0] or i1[1] >= self.shape[1]:
            return ()
        gx, gy = np.meshgrid(np.arange(i0[0], i1[0]), np.arange(i0[1], i1[1]), indexing="ij")
        rel = np.c_[gx.ravel(), gy.ravel()] + self.lo - center
        c, s = np.cos(yaw), np.sin(yaw)
        u, v = rel[:, 0] * c + rel[:, 1] * s, rel[:, 1] * c - rel[:, 0] * s
        inside = (np.abs(u) <= half[0]) & (np.abs(v) <= half[1])
        return gx.ravel()[inside], gy.ravel()[inside]

    def claim(self, center: np.ndarray, half: tuple[float, float], yaw: float) -> bool:
        """Take the rotated rectangle (half-extents in m) if it is free and inside the town; say whether."""
        cells = self._cells(center, half, yaw)
        if not cells or self.taken[cells].any():
            return False
        self.taken[cells] = True
        return True


def generate_town(style: TownStyle, seed: int) -> Town:
    """A town drawn from `style` with the random seed `seed` (same inputs, same town)."""
    rng = np.random.default_rng([seed, 1])
    nx, ny = style.grid_nodes
    xs = np.r_[0.0, np.cumsum(rng.uniform(*style.block_size_m, nx - 1))]
    ys = np.r_[0.0, np.cumsum(rng.uniform(*style.block_size_m, ny - 1))]
    gi = np.array([(i, j) for j in range(ny) for i in range(nx)])
    nodes = np.c_[xs[gi[:, 0]], ys[gi[:, 1]]] + rng.uniform(-1, 1, (len(gi), 2)) * style.node_jitter_m
    nodes = (nodes - nodes.mean(axis=0)) @ _rot_z(rng.uniform(0, 2 * np.pi))[:2, :2].T
    edges = np.array(
        [(k, k + 1) for k in range(len(gi)) if gi[k, 0] < nx - 1]
        + [(k, k + nx) for k in range(len(gi)) if gi[k, 1] < ny - 1]
    )
    roads = [_road_polyline(nodes[i], nodes[j], rng.uniform(-1, 1) * style.road_bow) for i, j in edges]
    terrain = Terrain(
        slope=rng.uniform(-0.008, 0.008, 2),
        relief_m=style.relief_m,
        wavelengths_m=rng.uniform(250, 450, 2),
        phases=rng.uniform(0, 2 * np.pi, 4),
        roughness_m=style.roughness_m,
    )
    from scipy.spatial import cKDTree

    dense = np.concatenate([_densify(r, 0.5) for r in roads])
    streets = cKDTree(dense)
    lo = nodes.min(axis=0) - style.margin_m
    hi = nodes.max(axis=0) + style.margin_m
    ground = _ground_mesh(style, terrain, streets, lo, hi, rng)
    occupancy = _Occupancy(lo, hi, streets, style.road_half_width_m + style.sidewalk_width_m + 0.3)
    blocks = nodes.reshape(ny, nx, 2)
    parts = _buildings(style, terrain, roads, blocks, occupancy, rng)
    parts += _street_furniture(style, terrain, roads, occupancy, rng)
    parts += _park_trees(style, terrain, blocks, occupancy, rng)
    parked = _parked_cars(style, terrain, roads, rng)
    return Town(style, nodes, gi, edges, roads, terrain, Mesh.concat([ground, *parts]), parked)


def _densify(poly: np.ndarray, step: float) -> np.ndarray:
    s, _, _ = _frames_along(poly)
    q = np.linspace(0, s[-1], max(int(s[-1] / step), 1) + 1)
    return np.c_[np.interp(q, s, poly[:, 0]), np.interp(q, s, poly[:, 1])]


def _ground_mesh(
    style: TownStyle,
    terrain: Terrain,
    streets: cKDTree,
    lo: np.ndarray,
    hi: np.ndarray,
    rng: np.random.Generator,
) -> Mesh:
    """The ground as a regular grid: road, then a 0.15 m curb up to the sidewalk, then undulating terrain.

    Terrain more than 3 m beyond the sidewalks is meshed 3x coarser (fewer triangles, faster ray casts)."""
    cell, block = style.ground_cell_m, 3
    gx = np.arange(lo[0], hi[0] + cell, cell)
    gy = np.arange(lo[1], hi[1] + cell, cell)
    xx, yy = np.meshgrid(gx, gy, indexing="ij")
    xy = np.c_[xx.ravel(), yy.ravel()]
    d, _ = streets.query(xy)
    half, side = style.road_half_width_m, style.sidewalk_width_m
    off_street = np.clip((d - half - side) / 6.0, 0.0, 1.0)
    z = terrain.base_height(xy) + 0.15 * (d > half) + off_street * terrain.undulation(xy)
    z += rng.normal(0.0, 0.01, len(z))  # surface roughness
    verts = np.c_[xy, z]
    n0, n1 = len(gx), len(gy)
    far_v = (d > half + side + 3.0).reshape(n0, n1)
    nb0, nb1 = (n0 - 1) // block, (n1 - 1) // block
    far_block = np.ones((nb0, nb1), bool)
    for a in range(block + 1):
        for b in range(block + 1):
            far_block &= far_v[a : a + nb0 * block : block, b : b + nb1 * block : block]
    ci, cj = np.meshgrid(np.arange(n0 - 1), np.arange(n1 - 1), indexing="ij")
    bi, bj = ci // block, cj // block
    in_far = (bi < nb0) & (bj < nb1)
    in_far[in_far] = far_block[bi[in_far], bj[in_far]]
    i = (ci * n1 + cj)[~in_far]
    k = (np.argwhere(far_block) * block) @ np.array([n1, 1])
    tris = np.r_[
        np.c_[i, i + n1, i + 1],
        np.c_[i + 1, i + n1, i + n1 + 1],
        np.c_[k, k + block * n1, k + block],
        np.c_[k + block, k + block * n1, k + block * (n1 + 1)],
    ].astype(np.uint32)
    dc, _ = streets.query(verts[tris].mean(axis=1)[:, :2])
    labels = np.where(dc < half, ROAD, np.where(dc < half + side, SIDEWALK, TERRAIN)).astype(np.uint32)
    base_refl = np.select([labels == ROAD, labels == SIDEWALK], [0.12, 0.3], 0.22)
    refl = np.clip(base_refl + rng.normal(0, 0.025, len(tris)), 0.02, 1.0)
    return Mesh(verts.astype(np.float32), tris, labels, refl.astype(np.float32))


def _in_a_block(grid: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A random point (2,) m inside a random block of the node grid (ny, nx, 2), away from its edges."""
    j, i = rng.integers(grid.shape[0] - 1), rng.integers(grid.shape[1] - 1)
    u, v = rng.uniform(0.12, 0.88, 2)
    return (
        (1 - u) * (1 - v) * grid[j, i]
        + u * (1 - v) * grid[j, i + 1]
        + (1 - u) * v * grid[j + 1, i]
        + u * v * grid[j + 1, i + 1]
    )


def _buildings(
    style: TownStyle,
    terrain: Terrain,
    roads: list[np.ndarray],
    grid: np.ndarray,
    occ: _Occupancy,
    rng: np.random.Generator,
) -> list[Mesh]:
    """Frontage buildings along both sides of every road (fences on some empty lots), then interior ones."""
    parts: list[Mesh] = []
    curb = style.road_half_width_m + style.sidewalk_width_m
    clear = curb + 4.0

    def building(center: np.ndarray, yaw: float, w: float, dep: float, front: float = 1.0) -> bool:
        """A building whose front (towards local -front * y) is articulated: bays 3-8 m wide, some
        recessed up to 1.5 m, of slightly different heights."""
        if not occ.claim(center, (w / 2 + 0.25, dep / 2 + 0.25), yaw):
            return False
        h = rng.uniform(*style.building_height_m)
        z0 = float(terrain.base_height(center)[0]) - 1.0
        refl = rng.uniform(*style.building_reflectivity)
        rot = _rot_z(yaw)[:2, :2]
        u = -w / 2
        while u < w / 2 - 0.5:
            bay = min(rng.uniform(3.0, 8.0), w / 2 - u)
            recess = rng.uniform(0.3, 1.5) if rng.random() < style.facade_recess_prob else 0.0
            bay_h = h * rng.uniform(0.85, 1.15) if rng.random() < 0.5 else h
            bay_c = center + rot @ np.array([u + bay / 2, front * recess / 2])
            parts.append(_box(np.r_[bay_c, z0], (bay, dep - recess, bay_h + 1.0), yaw, BUILDING, refl))
            u += bay
        if rng.random() < style.l_shape_prob:
            # A wing reaching back from one end (an L-shaped footprint), lower or taller than the front.
            wing_w, wing_d = w * rng.uniform(0.3, 0.5), dep * rng.uniform(1.2, 1.8)
            end = rng.choice([-1.0, 1.0]) * (w - wing_w) / 2
            back = wing_d - dep
            if occ.claim(
                center + rot @ np.array([end, front * (dep + back) / 2]), (wing_w / 2, back / 2), yaw
            ):
                wing_c = center + rot @ np.array([end, front * back / 2])
                hw = h * rng.uniform(0.5, 1.3)
                parts.append(_box(np.r_[wing_c, z0], (wing_w, wing_d, hw + 1.0), yaw, BUILDING, refl))
        return True

    for poly in roads:
        length = _frames_along(poly)[0][-1]
        for side in (1.0, -1.0):
            s = clear + rng.uniform(0, 5)
            while s < length - clear:
                w_lot = rng.uniform(*style.building_frontage_m)
                p, t, n = _at(poly, s + w_lot / 2)
                setback = rng.uniform(*style.building_setback_m)
                if rng.random() < style.empty_lot_prob:
                    if rng.random() < style.fence_prob:
                        fp = p + side * n * (curb + setback)
                        yaw = float(np.arctan2(t[1], t[0]))
                        if occ.claim(fp, (w_lot / 2, 0.2), yaw):
                            z0 = float(terrain.base_height(fp)[0]) - 0.3
                            parts.append(
                                _box(
                                    np.r_[fp, z0],
                                    (w_lot, 0.08, rng.uniform(1.3, 2.2)),
                                    yaw,
                                    FENCE,
                                    rng.uniform(0.2, 0.5),
                                )
                            )
                else:
                    dep = rng.uniform(*style.building_depth_m)
                    yaw = float(np.arctan2(t[1], t[0])) + np.deg2rad(
                        rng.normal(0, style.building_yaw_jitter_deg)
                    )
                    # Shrink the building until it fits the lot (deep blocks meet the other side's houses).
                    for shrink_w, shrink_d in ((1.0, 1.0), (1.0, 0.6), (0.7, 0.45)):
                        center = p + side * n * (curb + setback + shrink_d * dep / 2)
                        if building(center, yaw, shrink_w * w_lot, shrink_d * dep, side):
                            break
                s += w_lot + rng.uniform(*style.building_gap_m)
    placed = 0
    for _ in range(style.interior_buildings * 4):
        if placed >= style.interior_buildings:
            break
        placed += building(
            _in_a_block(grid, rng),
            rng.uniform(0, np.pi),
            rng.uniform(*style.building_frontage_m),
            rng.uniform(*style.building_depth_m),
        )
    return parts


def _tree(base: np.ndarray, rng: np.random.Generator) -> list[Mesh]:
    trunk_h = rng.uniform(1.8, 4.0)
    crown = rng.uniform(1.5, 3.5)
    return [
        _cylinder(base, rng.uniform(0.12, 0.35), trunk_h + 0.5, TRUNK, rng.uniform(0.25, 0.4), sides=7),
        _ellipsoid(
            base + [0, 0, trunk_h + 0.7 * crown],
            (crown, crown * rng.uniform(0.8, 1.2), crown * rng.uniform(0.7, 1.1)),
            VEGETATION,
            rng.uniform(0.35, 0.6),
            rng,
        ),
    ]


def _clutter(
    poly: np.ndarray, s: float, side: float, style: TownStyle, terrain: Terrain, rng: np.random.Generator
) -> Mesh:
    """One piece of sidewalk clutter at arc length s: a bin, a bench, a bollard or a utility box."""
    p, t, n = _at(poly, s)
    kind = rng.choice(["bin", "bench", "bollard", "box"])
    offset = style.road_half_width_m + (
        rng.uniform(0.3, 0.8) if kind == "bollard" else style.sidewalk_width_m - rng.uniform(0.4, 0.9)
    )
    xy = p + side * n * offset
    base = np.r_[xy, terrain.base_height(xy)[0] + 0.1]
    yaw = float(np.arctan2(t[1], t[0])) + rng.normal(0, 0.1)
    if kind == "bollard":
        return _cylinder(base, rng.uniform(0.06, 0.12), rng.uniform(0.7, 1.1), POLE, rng.uniform(0.4, 0.8))
    size = {
        "bin": (rng.uniform(0.5, 0.8), rng.uniform(0.5, 0.8), rng.uniform(0.9, 1.2)),
        "bench": (rng.uniform(1.5, 2.2), rng.uniform(0.45, 0.6), rng.uniform(0.45, 0.9)),
        "box": (rng.uniform(0.6, 1.4), rng.uniform(0.4, 0.7), rng.uniform(1.0, 1.6)),
    }[kind]
    return _box(base, size, yaw, OTHER_OBJECT, rng.uniform(0.2, 0.7))


def _street_furniture(
    style: TownStyle, terrain: Terrain, roads: list[np.ndarray], occ: _Occupancy, rng: np.random.Generator
) -> list[Mesh]:
    """Poles (some with a sign) and bollards at the curb, bins, benches and utility boxes on the sidewalk,
    street trees at its outer edge."""
    parts: list[Mesh] = []
    half, side_w = style.road_half_width_m, style.sidewalk_width_m
    clear = half + side_w + 2.0
    for poly in roads:
        length = _frames_along(poly)[0][-1]
        for side in (1.0, -1.0):
            s = clear + rng.uniform(0, 10)
            while s < length - clear:
                p, t, n = _at(poly, s)
                base = np.r_[p + side * n * (half + 0.45), 0.0]
                base[2] = terrain.base_height(base[:2])[0] + 0.1
                height = rng.uniform(4.5, 9.0)
                parts.append(_cylinder(base, rng.uniform(0.08, 0.16), height, POLE, rng.uniform(0.45, 0.7)))
                if rng.random() < style.sign_prob:
                    yaw = float(np.arctan2(n[1], n[0]))
                    sign_c = base + [0, 0, rng.uniform(2.2, 3.0)]
                    parts.append(
                        _box(
                            sign_c,
                            (0.05, rng.uniform(0.5, 0.9), rng.uniform(0.5, 0.9)),
                            yaw,
                            TRAFFIC_SIGN,
                            rng.uniform(0.8, 1.0),
                        )
                    )
                s += rng.uniform(*style.pole_spacing_m)
            s = clear + rng.uniform(0, 8)
            while s < length - clear:
                parts.append(_clutter(poly, s, side, style, terrain, rng))
                s += rng.uniform(*style.clutter_spacing_m)
            if rng.random() < style.street_tree_prob:
                s = clear + rng.uniform(0, 5)
                while s < length - clear:
                    p, _, n = _at(poly, s)
                    xy = p + side * n * (half + side_w + 1.0)
                    if occ.claim(xy, (1.0, 1.0), 0.0):
                        parts += _tree(np.r_[xy, terrain.base_height(xy)[0] - 0.3], rng)
                    s += rng.uniform(*style.tree_spacing_m)
    return parts


def _park_trees(
    style: TownStyle, terrain: Terrain, grid: np.ndarray, occ: _Occupancy, rng: np.random.Generator
) -> list[Mesh]:
    """Trees and bushes scattered over the free ground inside the blocks."""
    parts: list[Mesh] = []
    for _ in range(style.park_trees):
        xy = _in_a_block(grid, rng)
        if not occ.claim(xy, (1.5, 1.5), 0.0):
            continue
        z = terrain.base_height(xy)[0] + terrain.undulation(xy)[0] - 0.3
        if rng.random() < 0.3:
            r = rng.uniform(0.6, 1.4)
            parts.append(
                _ellipsoid(
                    np.r_[xy, z + 0.5 * r], (r * 1.3, r, r * 0.8), VEGETATION, rng.uniform(0.35, 0.6), rng
                )
            )
        else:
            parts += _tree(np.r_[xy, z], rng)
    return parts


def _parked_cars(
    style: TownStyle, terrain: Terrain, roads: list[np.ndarray], rng: np.random.Generator
) -> Placed:
    """Cars parked along the curb on some street sides (a parking strip inside the road edge)."""
    positions, yaws = [], []
    clear = style.road_half_width_m + style.sidewalk_width_m + 4.0
    for poly in roads:
        length = _frames_along(poly)[0][-1]
        for side in (1.0, -1.0):
            if rng.random() >= style.parked_side_prob:
                continue
            s = clear + rng.uniform(0, 6)
            while s < length - clear:
                p, t, n = _at(poly, s)
                xy = p + side * n * (style.road_half_width_m - 1.1)
                positions.append(np.r_[xy, terrain.base_height(xy)[0]])
                yaws.append(
                    float(np.arctan2(t[1], t[0])) + (np.pi if side > 0 else 0.0) + rng.normal(0, 0.03)
                )
                s += 5.0 + rng.uniform(*style.parked_gap_m)
    n = len(positions)
    objects = Objects(
        car_models(rng, n),
        CAR_TRIANGLES,
        rng.uniform(0.2, 0.8, n),
        np.arange(1, n + 1, dtype=np.uint32),
        CAR,
        MOVING_CAR,
    )
    return Placed(objects, np.array(positions).reshape(-1, 3), np.array(yaws))


def smooth_path(path: np.ndarray, closed: bool, step_m: float = 1.0, sigma_m: float = 4.0) -> np.ndarray:
    """A polyline (K, 2) resampled every `step_m` metres with its corners rounded by a Gaussian of
    `sigma_m` metres (a closed path wraps around)."""
    if closed:
        path = np.r_[path, path[:1]]
    dense = _densify(path, step_m)
    if closed:
        dense = dense[:-1]
    from scipy.ndimage import gaussian_filter1d

    return gaussian_filter1d(dense, sigma_m / step_m, axis=0, mode="wrap" if closed else "nearest")


def lane_offset(path: np.ndarray, offset_m: float) -> np.ndarray:
    """The polyline shifted `offset_m` metres to its right (negative: to its left)."""
    _, _, normal = _frames_along(path)
    return path - offset_m * normal
