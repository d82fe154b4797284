"""A spinning multi-beam LiDAR, ray-cast with Open3D's RaycastingScene.

Sensor frame (as Velodyne / KITTI): x forward, y left, z up, metres; the origin is the optical centre.
The sensor sweeps: one revolution takes 1 / rate_hz s, turning clockwise from behind (see
`scanio.scan.sweep_times`), and each azimuth column fires at its own time from the pose the vehicle
has then, while the traffic moves on; each point is reported in the sensor frame of its own firing time, as
a real spinning LiDAR reports it (the scan is motion-distorted; KISS-ICP's deskewing undoes the ego part).
A scan's pose is the sensor's pose at the end of its sweep, the reference KISS-ICP deskews to.
`motion_distortion=False` gives instantaneous scans (every column at the end pose, generator version 6).

The static town is one scene built once; the movable objects are a small scene of their own per slice of
the revolution (their poses at the slice's time), and each ray keeps the nearer of its two hits, so the same
cast also gives the static counterpart (the town hit alone) from the identical poses with the identical
noise.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from pydantic import BaseModel, Field

from scanio.scan import Scan, sweep_times
from simtown.town import Mesh

if TYPE_CHECKING:  # Open3D is imported where a scene is cast: reading sequences needs none of it
    import open3d as o3d


def _hdl64_elevations() -> list[float]:
    # KITTI's HDL-64E: an upper block of 32 beams +2 .. -8.33 deg (1/3 deg apart), a lower block of 32
    # beams -8.83 .. -24.8 deg (about 1/2 deg apart).
    upper = 2.0 - np.arange(32) / 3.0
    lower = np.linspace(-8.83, -24.8, 32)
    return [round(float(a), 4) for a in np.r_[upper, lower]]


class LidarConfig(BaseModel):
    """A spinning LiDAR. Angles in degrees, ranges in metres, beams listed top (ring 0) to bottom."""

    preset: str = Field("hdl64", description="name of the preset this config came from")
    elevations_deg: list[float] = Field(default_factory=_hdl64_elevations)
    azimuth_steps: int = Field(1024, gt=0, description="rays per beam per revolution")
    rate_hz: float = Field(10.0, gt=0, description="revolutions (scans) per second")
    max_range_m: float = 120.0
    min_range_m: float = 1.0
    mount_height_m: float = Field(1.73, description="optical centre above the ground under the vehicle")
    range_noise_m: float = Field(0.02, ge=0, description="std. dev. of Gaussian range noise")
    dropout: float = Field(0.01, ge=0, lt=1, description="probability that a return is lost")
    intensity_noise: float = Field(0.03, ge=0, description="std. dev. of Gaussian intensity noise")
    motion_distortion: bool = Field(
        True,
        description="sweep: each azimuth column fires at its own time of the revolution from the vehicle's "
        "pose then, with the traffic where it is then; False: instantaneous scans",
    )
    sweep_slices: int = Field(
        16,
        gt=0,
        description="the moving objects are placed at the time of each of this many equal slices of the "
        "revolution (16 at 10 Hz: 6 ms, 9 cm at 15 m/s)",
    )


def lidar_preset(name: str) -> LidarConfig:
    """The named preset: "hdl64" (KITTI's HDL-64E, 64 beams +2..-24.8 deg) or "vlp16" (16 beams +-15 deg)."""
    if name == "hdl64":
        return LidarConfig()
    if name == "vlp16":
        return LidarConfig(
            preset="vlp16",
            elevations_deg=[round(float(a), 4) for a in np.linspace(15.0, -15.0, 16)],
            max_range_m=100.0,
            mount_height_m=1.2,
        )
    raise ValueError(f"unknown LiDAR preset {name!r} (known: hdl64, vlp16)")


def ray_directions(config: LidarConfig) -> tuple[np.ndarray, np.ndarray]:
    """Unit ray directions (R, 3) in the sensor frame and their ring (beam) index (R,) int16, ring-major:
    all azimuths of ring 0, then ring 1, ...; azimuth runs from +x counter-clockwise."""
    el = np.deg2rad(np.asarray(config.elevations_deg))[:, None]
    az = (np.arange(config.azimuth_steps) * 2 * np.pi / config.azimuth_steps)[None, :]
    dirs = np.stack(np.broadcast_arrays(np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)), -1)
    rings = np.repeat(np.arange(len(config.elevations_deg), dtype=np.int16), config.azimuth_steps)
    return dirs.reshape(-1, 3), rings


def _scene(mesh: Mesh) -> o3d.t.geometry.RaycastingScene:
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(mesh.vertices), o3d.core.Tensor(mesh.triangles))
    return scene


# Slice j of the sweep meets the moving objects in a copy of them shifted up by j x this (m): one ray cast
# then serves every slice, and no ray reaches another slice's copy within the sensor's range.
SLICE_SPACING_M = 1000.0


class Lidar:
    """The sensor in a fixed static world; `scan` casts one revolution.

    column_times: (C,) the time in [0, 1] of the revolution at which each azimuth column fires (None for
    instantaneous scans: every column at time 1); slice_times: (S,) the mid time of each slice of the
    revolution, at which the caller places the moving objects, slice_azimuths (S,) rad the azimuth in the
    sensor frame at those times, and slice_offsets (S, 3) m the shift of each slice's copy of them (see
    `scan`)."""

    def __init__(self, config: LidarConfig, static: Mesh):
        self.config = config
        self.static = static
        self._scene = _scene(static)
        self.directions, self.rings = ray_directions(config)
        columns = config.azimuth_steps
        self.column_times: np.ndarray | None = None
        self.slice_times = np.ones(1)
        self.slice_azimuths = np.zeros(1)
        ray_slice = np.zeros(len(self.directions), np.int64)
        if config.motion_distortion:
            self.column_times = sweep_times(self.directions[:columns])
            slices = config.sweep_slices
            self.slice_times = (np.arange(slices) + 0.5) / slices
            self.slice_azimuths = np.pi * (1.0 - 2.0 * self.slice_times)
            column_slice = np.minimum((self.column_times * slices).astype(np.int64), slices - 1)
            ray_slice = np.tile(column_slice, len(config.elevations_deg))
        self.slice_offsets = np.zeros((len(self.slice_times), 3))
        self.slice_offsets[:, 2] = np.arange(len(self.slice_times)) * SLICE_SPACING_M
        self._ray_offsets = self.slice_offsets[ray_slice].astype(np.float32)
        # the ray directions per coordinate, (3, beams, columns) float32: the sweep's per-column rotation then
        # runs over whole rows of columns (a loop over the last axis of 3 is most of its time otherwise)
        beams, columns = len(config.elevations_deg), config.azimuth_steps
        self._local_planes = np.ascontiguousarray(
            self.directions.reshape(beams, columns, 3).astype(np.float32).transpose(2, 0, 1)
        )

    def scan(
        self, column_poses: np.ndarray, movable: Mesh | None, rng: np.random.Generator
    ) -> tuple[Scan, Scan]:
        """One scan: (the scan with the movable objects, its static counterpart without them), both in the
        sensor frame of each point's firing time, same rays and the same per-ray noise.

        column_poses: (C, 4, 4) T_world_sensor when each azimuth column fires (at `column_times`), or one
        (4, 4) pose for every column. movable: the movable objects, a copy of them at each of `slice_times`
        shifted by its `slice_offsets` (traffic.swept_mesh), or None. Labels come from the hit triangles;
        intensity = reflectivity x (0.35 + 0.65 |cos incidence|) + noise.
        """
        import open3d as o3d

        cfg = self.config
        n = len(self.directions)
        beams, columns = len(cfg.elevations_deg), cfg.azimuth_steps
        poses = np.broadcast_to(column_poses, (columns, 4, 4))
        # einsum and elementwise products, not `@`: a threaded BLAS call on a busy machine costs tens of ms.
        if column_poses.ndim == 2:  # one pose: version 6's arithmetic, byte for byte
            world_dirs = np.einsum("ij,kj->ik", self.directions, column_poses[:3, :3]).astype(np.float32)
        else:
            # each column's float32 rotation R times its rays, coordinate k: x R[k, 0] + y R[k, 1] + z R[k, 2]
            rot = np.ascontiguousarray(poses[:, :3, :3].astype(np.float32).transpose(1, 2, 0))
            x, y, z = self._local_planes
            world = np.empty((beams, columns, 3), np.float32)
            for k in range(3):
                world[..., k] = x * rot[k, 0] + y * rot[k, 1] + z * rot[k, 2]
            world_dirs = world.reshape(n, 3)
        rays = np.empty((n, 6), np.float32)
        rays.reshape(beams, columns, 6)[..., :3] = poses[None, :, :3, 3]
        rays[:, 3:] = world_dirs
        hit = self._scene.cast_rays(o3d.core.Tensor(rays))
        t = hit["t_hit"].numpy()
        prim = np.where(np.isfinite(t), hit["primitive_ids"].numpy(), 0)
        labels = self.static.labels[prim]
        normals = hit["primitive_normals"].numpy()
        range_noise = rng.standard_normal(n, dtype=np.float32) * np.float32(cfg.range_noise_m)
        kept = rng.random(n, dtype=np.float32) >= cfg.dropout
        intensity_noise = rng.standard_normal(n, dtype=np.float32) * np.float32(cfg.intensity_noise)

        def returns(t: np.ndarray, refl: np.ndarray, normals: np.ndarray, rays: np.ndarray) -> tuple:
            """Range and intensity of the rays `rays` hitting at t, with reflectivity refl and normals."""
            cos = np.abs(np.einsum("ij,ij->i", normals, world_dirs[rays]))
            inten = np.clip(refl * (0.35 + 0.65 * cos) + intensity_noise[rays], 0.0, 1.0)
            return t + range_noise[rays], inten.astype(np.float32)

        # Every ray's return in the static scene; the scan with the movable objects differs only in the rays
        # they intercept, so only those are computed again.
        r, inten = returns(t, self.static.reflectivity[prim], normals, slice(None))

        def finish(t: np.ndarray, r: np.ndarray, inten: np.ndarray, labels: np.ndarray) -> Scan:
            valid = np.flatnonzero(kept & (t >= cfg.min_range_m) & (t <= cfg.max_range_m))
            # np.take and an in-place product: the float64 arithmetic of directions[valid] * r, without fancy
            # indexing's slower gather and a second large temporary
            points = np.take(self.directions, valid, axis=0)
            points *= r[valid, None]
            return Scan(points.astype(np.float32), inten[valid], labels[valid], rings=self.rings[valid])

        static_scan = finish(t, r, inten, labels)
        if movable is None or len(movable.triangles) == 0:
            return static_scan, static_scan
        shifted = rays.copy()
        shifted[:, :3] += self._ray_offsets
        hit_mov = _scene(movable).cast_rays(o3d.core.Tensor(shifted))
        t_mov = hit_mov["t_hit"].numpy()
        nearer = t_mov < t
        idx, prim_mov = np.flatnonzero(nearer), hit_mov["primitive_ids"].numpy()[nearer]
        t, r, inten, labels = t.copy(), r.copy(), inten.copy(), labels.copy()
        t[idx] = t_mov[idx]
        r[idx], inten[idx] = returns(
            t[idx], movable.reflectivity[prim_mov], hit_mov["primitive_normals"].numpy()[idx], idx
        )
        labels[idx] = movable.labels[prim_mov]
        return finish(t, r, inten, labels), static_scan
