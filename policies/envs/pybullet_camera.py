"""A :class:`scenekit.render.depth.DepthSource` rendered by pybullet's ``getCameraImage`` (the benchmark baseline).

The whole scene mesh is one visual shape in a private pybullet DIRECT client (pybullet refuses
meshes this large through ``createVisualShape(vertices=...)``, so it is written to a temporary OBJ
file and loaded from there). In DIRECT mode pybullet renders with its CPU TinyRenderer, which is
what a pybullet/iGibson-style environment pays per frame without a GPU; ``bench/env_throughput.py``
compares it with the open3d ray caster.

Conventions are those of :mod:`scenekit.render.depth` (pose, camera axes, pinhole, z-depth clipped to
[min_depth, max_depth] and normalized to [0, 1], 1 = no hit). The OpenGL depth buffer value ``b``
becomes z-depth ``near * far / (far - (far - near) * b)`` with ``far = max_depth`` and
``near = max(min_depth, 0.01)`` m; anything nearer than ``near`` is clipped away by the rasterizer
(the ray caster would report it), a difference that does not matter for a speed baseline.

Actors (pedestrians) are drawn as pooled visual bodies: one cylinder or box body per actor of an
:class:`~scenekit.render.actors.ActorSet`, shapes created once per distinct size (rounded to 1 mm),
moved each frame; unused pool bodies are parked far below the scene.
"""

from __future__ import annotations

import math
import os
import tempfile

import numpy as np

from scenekit.render import ActorSet, DepthSensorError
from scenekit.render.depth import DepthSensorSettings, checked_sensor_inputs
from scenekit.scene import Scene

__all__ = ["PybulletDepthCamera"]

#: Nearest plane of the pybullet projection, meters (when min_depth is smaller).
MIN_NEAR_PLANE = 0.01
_PARKED = (0.0, 0.0, -1.0e4)


class PybulletDepthCamera:
    """Egocentric depth camera on a :class:`~scenekit.scene.Scene` through pybullet (a ``DepthSource``).

    Parameters
    ----------
    scene : Scene
        Static geometry, meters, z up.
    settings : DepthSensorSettings or None
        None = ``DepthSensorSettings()``; ``num_threads`` and ``level_fast_path`` do not apply.
    """

    def __init__(self, scene: Scene, settings: DepthSensorSettings | None = None):
        import pybullet

        from policies.envs.world import pybullet_client

        self.settings = settings = checked_sensor_inputs(scene, settings)
        self.scene_name = scene.name
        self._pb = pybullet
        self._client = pybullet_client()
        with tempfile.TemporaryDirectory(prefix="dynnav-pybullet-") as folder:
            path = os.path.join(folder, "scene.obj")
            _write_obj(path, scene.vertices, scene.faces)
            shape = self._client.createVisualShape(
                pybullet.GEOM_MESH, fileName=path, meshScale=[1.0, 1.0, 1.0], rgbaColor=[0.7, 0.7, 0.7, 1.0]
            )
            if shape < 0:
                raise DepthSensorError(
                    f"scene {scene.name!r}: pybullet could not load the mesh ({scene.triangle_count} triangles)"
                )
            self._scene_body = self._client.createMultiBody(baseMass=0.0, baseVisualShapeIndex=shape)
        self._near = max(settings.min_depth, MIN_NEAR_PLANE)
        self._far = settings.max_depth
        self._projection = self._client.computeProjectionMatrixFOV(
            fov=settings.vfov_deg, aspect=settings.width / settings.height, nearVal=self._near, farVal=self._far
        )
        self._pitch = math.radians(settings.pitch_deg)
        self._shapes: dict[tuple, int] = {}  # (kind, rounded size) -> visual shape id
        self._pool: dict[tuple, list[int]] = {}  # same key -> bodies

    def __repr__(self) -> str:
        s = self.settings
        return f"PybulletDepthCamera(scene={self.scene_name!r}, {s.width}x{s.height}, hfov={s.hfov_deg:g} deg)"

    def close(self) -> None:
        """Disconnect the private pybullet client (idempotent)."""
        from policies.envs.world import disconnect_client

        disconnect_client(self)

    # ------------------------------------------------------------------ public
    def render(self, position, yaw: float, actors: ActorSet | None = None) -> np.ndarray:
        """Normalized depth image (height, width) float32 in [0, 1] of one agent pose.

        position : (3,) float64 (x, y, z_floor), meters; yaw : radians about +z, 0 looks along +x;
        actors : ActorSet or None, drawn for this frame.
        """
        position = np.asarray(position, dtype=np.float64)
        if position.shape != (3,) or not np.isfinite(position).all():
            raise DepthSensorError(f"position must be a finite (3,) point, got {position!r}")
        if not math.isfinite(float(yaw)):
            raise DepthSensorError(f"yaw must be finite, got {yaw!r}")
        if actors is not None and not isinstance(actors, ActorSet):
            raise DepthSensorError(f"actors must be an ActorSet or None, got {type(actors).__name__}")
        self._place_actors(actors)
        s = self.settings
        cy, sy = math.cos(yaw), math.sin(yaw)
        cp, sp = math.cos(self._pitch), math.sin(self._pitch)
        eye = [position[0], position[1], position[2] + s.sensor_height]
        forward = (cy * cp, sy * cp, sp)
        up = (-cy * sp, -sy * sp, cp)
        view = self._client.computeViewMatrix(eye, [eye[k] + forward[k] for k in range(3)], up)
        image = self._client.getCameraImage(
            s.width,
            s.height,
            view,
            self._projection,
            renderer=self._pb.ER_TINY_RENDERER,
            flags=self._pb.ER_NO_SEGMENTATION_MASK,
        )
        buffer = np.asarray(image[3], dtype=np.float64).reshape(s.height, s.width)
        near, far = self._near, self._far
        depth = near * far / (far - (far - near) * buffer)
        depth = (np.clip(depth, s.min_depth, s.max_depth) - s.min_depth) / (s.max_depth - s.min_depth)
        return np.minimum(depth, 1.0).astype(np.float32)

    def render_batch(self, positions, yaws, actors=None) -> np.ndarray:
        """(B, height, width) float32: :meth:`render` of each pose (actors: None, one set, or one per frame)."""
        positions = np.asarray(positions, dtype=np.float64)
        yaws = np.asarray(yaws, dtype=np.float64)
        if positions.ndim != 2 or positions.shape[1] != 3 or yaws.shape != (len(positions),):
            raise DepthSensorError(f"positions must be (B, 3) and yaws (B,), got {positions.shape} and {yaws.shape}")
        per_frame = actors if isinstance(actors, (list, tuple)) else [actors] * len(positions)
        if len(per_frame) != len(positions):
            raise DepthSensorError(
                f"actors must hold one entry per frame: expected {len(positions)}, got {len(per_frame)}"
            )
        out = np.empty((len(positions), self.settings.height, self.settings.width), np.float32)
        for b in range(len(positions)):
            out[b] = self.render(positions[b], float(yaws[b]), per_frame[b])
        return out

    # ------------------------------------------------------------------ actors
    def _place_actors(self, actors: ActorSet | None) -> None:
        used: dict[tuple, int] = {}
        if actors is not None:
            for k in range(actors.cylinder_count):
                radius, height = float(actors.cylinder_radius[k]), float(actors.cylinder_height[k])
                key = ("cylinder", round(radius, 3), round(height, 3))
                x, y = actors.cylinder_xy[k]
                self._put(key, used, (x, y, actors.cylinder_base_z[k] + 0.5 * height), (0.0, 0.0, 0.0, 1.0))
            for k in range(actors.box_count):
                key = ("box",) + tuple(round(float(h), 3) for h in actors.box_half_extents[k])
                half_yaw = 0.5 * float(actors.box_yaw[k])
                self._put(key, used, tuple(actors.box_center[k]), (0.0, 0.0, math.sin(half_yaw), math.cos(half_yaw)))
        for key, bodies in self._pool.items():
            for body in bodies[used.get(key, 0) :]:
                self._client.resetBasePositionAndOrientation(body, _PARKED, (0.0, 0.0, 0.0, 1.0))

    def _put(self, key: tuple, used: dict, position, orientation) -> None:
        bodies = self._pool.setdefault(key, [])
        index = used.get(key, 0)
        if index == len(bodies):
            bodies.append(
                self._client.createMultiBody(baseMass=0.0, baseVisualShapeIndex=self._shape(key), basePosition=_PARKED)
            )
        used[key] = index + 1
        self._client.resetBasePositionAndOrientation(bodies[index], [float(v) for v in position], orientation)

    def _shape(self, key: tuple) -> int:
        shape = self._shapes.get(key)
        if shape is None:
            if key[0] == "cylinder":
                shape = self._client.createVisualShape(
                    self._pb.GEOM_CYLINDER, radius=key[1], length=key[2], rgbaColor=[0.8, 0.5, 0.4, 1.0]
                )
            else:
                shape = self._client.createVisualShape(
                    self._pb.GEOM_BOX, halfExtents=list(key[1:]), rgbaColor=[0.4, 0.5, 0.8, 1.0]
                )
            self._shapes[key] = shape
        return shape


def _write_obj(path: str, vertices: np.ndarray, faces: np.ndarray) -> None:
    """A minimal Wavefront OBJ (positions and triangles, 1-based) written in one go."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64) + 1
    with open(path, "w") as out:
        out.write(("v %.6f %.6f %.6f\n" * len(v)) % tuple(v.ravel()))
        out.write(("f %d %d %d\n" * len(f)) % tuple(f.ravel()))
