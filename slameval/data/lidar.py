"""A spinning multi-beam LiDAR, ray-cast with Open3D's RaycastingScene.

Sensor frame (as Velodyne / KITTI): x forward, y left, z up, metres; the origin is the optical centre.
Scans are instantaneous (no motion distortion). The static town is one scene built once; the movable objects
of a frame are a small scene of their own, and each ray keeps the nearer of its two hits, so the same cast
also gives the static counterpart (the town hit alone) at the identical pose with the identical noise.
"""

from __future__ import annotations

import numpy as np
import open3d as o3d
from pydantic import BaseModel, Field

from slameval.data.scan import Scan
from slameval.data.town import Mesh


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


LIDAR_PRESETS = ("hdl64", "vlp16")


def ray_directions(config: LidarConfig) -> tuple[np.ndarray, np.ndarray]:
    """Unit ray directions (R, 3) in the sensor frame and their ring (beam) index (R,) int16, ring-major:
    all azimuths of ring 0, then ring 1, ...; azimuth runs from +x counter-clockwise."""
    el = np.deg2rad(np.asarray(config.elevations_deg))[:, None]
    az = (np.arange(config.azimuth_steps) * 2 * np.pi / config.azimuth_steps)[None, :]
    dirs = np.stack(np.broadcast_arrays(np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)), -1)
    rings = np.repeat(np.arange(len(config.elevations_deg), dtype=np.int16), config.azimuth_steps)
    return dirs.reshape(-1, 3), rings


def _scene(mesh: Mesh) -> o3d.t.geometry.RaycastingScene:
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(mesh.vertices), o3d.core.Tensor(mesh.triangles))
    return scene


class Lidar:
    """The sensor in a fixed static world; `scan` casts one revolution at a pose."""

    def __init__(self, config: LidarConfig, static: Mesh):
        self.config = config
        self.static = static
        self._scene = _scene(static)
        self.directions, self.rings = ray_directions(config)

    def scan(self, pose: np.ndarray, movable: Mesh | None, rng: np.random.Generator) -> tuple[Scan, Scan]:
        """One scan at `pose` (4, 4) T_world_sensor: (the scan with the movable objects, its static
        counterpart without them), both in the sensor frame, same rays and the same per-ray noise.

        Labels come from the hit triangles; intensity = reflectivity x (0.35 + 0.65 |cos incidence|) + noise.
        """
        cfg = self.config
        n = len(self.directions)
        # einsum, not `@`: a threaded BLAS call on a busy machine costs tens of ms here.
        world_dirs = np.einsum("ij,kj->ik", self.directions, pose[:3, :3]).astype(np.float32)
        rays = np.empty((n, 6), np.float32)
        rays[:, :3] = pose[:3, 3]
        rays[:, 3:] = world_dirs
        hit = self._scene.cast_rays(o3d.core.Tensor(rays))
        t = hit["t_hit"].numpy()
        prim = np.where(np.isfinite(t), hit["primitive_ids"].numpy(), 0)
        labels = self.static.labels[prim]
        refl = self.static.reflectivity[prim]
        normals = hit["primitive_normals"].numpy()
        range_noise = rng.standard_normal(n, dtype=np.float32) * np.float32(cfg.range_noise_m)
        kept = rng.random(n, dtype=np.float32) >= cfg.dropout
        intensity_noise = rng.standard_normal(n, dtype=np.float32) * np.float32(cfg.intensity_noise)

        def finish(t: np.ndarray, labels: np.ndarray, refl: np.ndarray, normals: np.ndarray) -> Scan:
            valid = np.flatnonzero(kept & (t >= cfg.min_range_m) & (t <= cfg.max_range_m))
            r = t[valid] + range_noise[valid]
            cos = np.abs(np.einsum("ij,ij->i", normals[valid], world_dirs[valid]))
            inten = np.clip(refl[valid] * (0.35 + 0.65 * cos) + intensity_noise[valid], 0.0, 1.0)
            points = (self.directions[valid] * r[:, None]).astype(np.float32)
            return Scan(points, inten.astype(np.float32), labels[valid], rings=self.rings[valid])

        static_scan = finish(t, labels, refl, normals)
        if movable is None or len(movable.triangles) == 0:
            return static_scan, static_scan
        hit_mov = _scene(movable).cast_rays(o3d.core.Tensor(rays))
        t_mov = hit_mov["t_hit"].numpy()
        nearer = t_mov < t
        idx, prim_mov = np.flatnonzero(nearer), hit_mov["primitive_ids"].numpy()[nearer]
        t, labels, refl, normals = t.copy(), labels.copy(), refl.copy(), normals.copy()
        t[idx] = t_mov[nearer]
        labels[idx] = movable.labels[prim_mov]
        refl[idx] = movable.reflectivity[prim_mov]
        normals[idx] = hit_mov["primitive_normals"].numpy()[nearer]
        return finish(t, labels, refl, normals), static_scan
