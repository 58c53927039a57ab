"""Egocentric depth camera: open3d ray casting of the static scene + analytic moving actors.

Frames and units
----------------
World: right-handed, z up, meters, radians. An agent pose is ``position = (x, y,
z_floor)`` (the floor point under the agent) and ``yaw`` about +z; yaw 0 looks along
+x, yaw pi/2 along +y. The camera sits at ``(x, y, z_floor + sensor_height)`` and is
pitched by ``pitch_deg`` about its right axis (negative = tilted down).

Camera axes in the world, for yaw psi and pitch theta::

    forward = ( cos psi cos theta,  sin psi cos theta,  sin theta)   optical axis
    right   = ( sin psi,           -cos psi,            0        )   image columns grow
    up      = (-cos psi sin theta, -sin psi sin theta,  cos theta)   image rows shrink

Pinhole with square pixels sampled at pixel centers: focal length
``f = (width / 2) / tan(hfov / 2)`` pixels; pixel (row i, column j) looks along
``forward + x_j right + y_i up`` with ``x_j = (j + 0.5 - width / 2) / f`` and
``y_i = (height / 2 - i - 0.5) / f``. Row 0 is the top of the image, column 0 the left.

Output
------
z-depth: the distance along the optical axis (not the ray length), so a wall facing the
camera at distance d reads d in every pixel. Clipped to [min_depth, max_depth] and
normalized to [0, 1]: 0 = min_depth (or closer), 1 = max_depth, farther, or no hit;
float32 (H, W). This is Habitat's depth sensor with ``normalize_depth=True``.

Speed
-----
The ray directions in the camera frame are computed once; a frame costs one 3x3
rotation of them (of one image row for a level camera, whose rows share their
horizontal directions: ``DepthSensor._fill_rays``), one ``cast_rays`` call (all frames
of a batch in one call), one clip and scale in place and the actor kernels
(:mod:`scenekit.render.actors`). The open3d cast is most of a frame's time.

Threads
-------
open3d parallelizes ``cast_rays`` with oneTBB, which ignores ``OMP_NUM_THREADS``.
``DepthSensorSettings.num_threads`` is passed to every ``cast_rays`` call (and to the
scene build): 0 = open3d's automatic choice (all cores), 1 = the calling thread only
(measured: CPU time / wall time 1.00 vs 1.9 on 2 cores). In an env worker process,
either give the sensor ``num_threads=1`` or call ``open3d.utility.set_max_threads(1)``
once at worker start (process-wide, open3d 0.20); with the installed open3d 0.20 the
environment variable ``TBB_NUM_THREADS=1`` had the same effect.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from scenekit.render.actors import ActorSet, checked_array, composite_general, composite_level, inverse_slopes
from scenekit.robot import LOCOBOT, RobotSpec
from scenekit.scene import Scene
from scenekit.settings import check_int, check_real, checked_keys

__all__ = [
    "ActorSet",
    "CameraPose",
    "DepthSensor",
    "DepthSensorError",
    "DepthSensorSettings",
    "DepthSource",
]

MAX_PIXELS_PER_SIDE = 4096


class DepthSensorError(ValueError):
    """Bad depth-sensor settings or inputs; the message says what was expected and what came."""


@dataclass(frozen=True)
class DepthSensorSettings:
    """Depth camera intrinsics, mounting and range.

    Attributes
    ----------
    width, height : int
        Image size, pixels, 1..4096. Default 128 x 128 (CPU training; Habitat's
        default is 256 x 256, see :meth:`preset`).
    hfov_deg : float
        Horizontal field of view, degrees, (0, 170]. Default 90 (Habitat). The
        vertical field of view follows from the aspect ratio (square pixels).
    sensor_height : float
        Camera height above the agent's floor point, meters, (0, 5]. Default
        ``LOCOBOT.camera_height``, 0.88:
        the LoCoBot camera height of Habitat's PointNav challenge 2021 config (agent
        height 0.88 m, radius 0.18 m, depth sensor at [0, 0.88, 0] tilted -20 deg,
        the tilt the authors' camera shares). The paper's 0.8 m is the LoCoBot body
        height (navmesh clearance), not the camera's.
    pitch_deg : float
        Camera tilt about its right axis, degrees, [-89, 89]; negative looks down
        (the authors: -20). Default ``LOCOBOT.camera_pitch_deg``, 0, which enables the
        per-column actor fast path.
    min_depth, max_depth : float
        Clipping range, meters; 0 <= min_depth < max_depth <= 1000. Default 0-10
        (Habitat and the paper).
    num_threads : int
        Threads per ``cast_rays`` call, >= 0; 0 = open3d's automatic choice, 1 for an
        env worker process (module docstring, "Threads").
    level_fast_path : bool
        Use the per-column actor solve when pitch is 0 (True, default); False forces
        the general per-ray solve (same image, for checks and timing).
    """

    width: int = 128
    height: int = 128
    hfov_deg: float = 90.0
    sensor_height: float = LOCOBOT.camera_height
    pitch_deg: float = LOCOBOT.camera_pitch_deg
    min_depth: float = 0.0
    max_depth: float = 10.0
    num_threads: int = 0
    level_fast_path: bool = True

    def __post_init__(self):
        for name in ("width", "height"):  # pixels
            check_int("DepthSensorSettings", name, getattr(self, name), 1, MAX_PIXELS_PER_SIDE, DepthSensorError)
        for name, low, high, low_open in _RANGES:
            value = check_real(
                "DepthSensorSettings", name, getattr(self, name), low, high, DepthSensorError, low_open=low_open
            )
            object.__setattr__(self, name, value)
        if not self.min_depth < self.max_depth:
            raise DepthSensorError(
                f"DepthSensorSettings: min_depth must be < max_depth, got {self.min_depth} >= {self.max_depth}"
            )
        if not _is_int(self.num_threads) or self.num_threads < 0:
            raise DepthSensorError(
                f"DepthSensorSettings.num_threads must be an integer >= 0 (0 = automatic), got {self.num_threads!r}"
            )
        if not isinstance(self.level_fast_path, (bool, np.bool_)):
            raise DepthSensorError(
                f"DepthSensorSettings.level_fast_path must be True or False, got {self.level_fast_path!r}"
            )

    def to_dict(self) -> dict:
        """The fields as a plain dict (``from_dict(to_dict())`` round-trips)."""
        return asdict(self)

    @classmethod
    def for_robot(cls, robot: RobotSpec, **fields) -> DepthSensorSettings:
        """Settings for ``robot``'s camera mount: ``sensor_height = robot.camera_height`` (meters)
        and ``pitch_deg = robot.camera_pitch_deg`` (degrees), the other fields from ``fields``."""
        if not isinstance(robot, RobotSpec):
            raise DepthSensorError(f"DepthSensorSettings.for_robot: expected a RobotSpec, got {type(robot).__name__}")
        return cls(sensor_height=robot.camera_height, pitch_deg=robot.camera_pitch_deg, **fields)

    @property
    def focal_px(self) -> float:
        """Focal length, pixels."""
        return 0.5 * self.width / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view, degrees (square pixels)."""
        return math.degrees(2.0 * math.atan(0.5 * self.height / self.focal_px))

    @classmethod
    def preset(cls, name: str) -> "DepthSensorSettings":
        """Named settings: one of :data:`PRESETS`.

        ``"default"``: 128 x 128, 90 deg, level. ``"habitat"``: 256 x 256, 90 deg, level
        (Habitat's default sensor, LoCoBot height). ``"paper"``: 320 x 180 at 69 deg
        HFOV (42.3 deg VFOV), tilted 20 deg down (the authors' code).
        """
        return cls(**_preset(name))

    @classmethod
    def paper(cls) -> "DepthSensorSettings":
        """The authors' camera: 320 x 180, HFOV 69 deg, tilted 20 deg down, 0-10 m."""
        return cls.preset("paper")

    @classmethod
    def from_dict(cls, values: Mapping) -> "DepthSensorSettings":
        """Settings from a mapping (a YAML section); an unknown key raises, listing the valid ones.

        ``{"preset": "paper", "width": 160}`` starts from a preset and overrides fields.
        """
        values = checked_keys(values, cls, DepthSensorError, extra=("preset",))
        base = _preset(values.pop("preset", "default"))
        base.update(values)
        return cls(**base)

    @classmethod
    def from_yaml(cls, path: str | Path) -> "DepthSensorSettings":
        """Settings from a YAML file holding one mapping (keys as in :meth:`from_dict`)."""
        import yaml

        path = Path(path)
        try:
            values = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise DepthSensorError(f"{path}: cannot read depth sensor settings ({exc})") from None
        try:
            return cls.from_dict(values or {})
        except DepthSensorError as exc:
            raise DepthSensorError(f"{path}: {exc}") from None


#: Float fields: (name, low, high, low end open); degrees for the angles, meters otherwise.
_RANGES = (
    ("hfov_deg", 0.0, 170.0, True),
    ("sensor_height", 0.0, 5.0, True),
    ("pitch_deg", -89.0, 89.0, False),
    ("min_depth", 0.0, 1000.0, False),
    ("max_depth", 0.0, 1000.0, True),
)

#: Named settings for :meth:`DepthSensorSettings.preset` (field -> value overrides).
PRESETS = {
    "default": {},
    "habitat": {"width": 256, "height": 256, "hfov_deg": 90.0},
    "paper": {"width": 320, "height": 180, "hfov_deg": 69.0, "pitch_deg": -20.0},
}


def _preset(name) -> dict:
    if name not in PRESETS:
        raise DepthSensorError(f"unknown depth sensor preset {name!r}; valid: {', '.join(PRESETS)}")
    return dict(PRESETS[name])


def _is_int(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def checked_sensor_inputs(scene, settings) -> "DepthSensorSettings":
    """The settings a depth source is built with (None -> defaults), after checking both arguments' types.

    Raises
    ------
    DepthSensorError
        ``scene`` is not a :class:`~scenekit.scene.Scene` or ``settings`` not DepthSensorSettings/None.
    """
    if not isinstance(scene, Scene):
        raise DepthSensorError(f"scene must be a scenekit.Scene, got {type(scene).__name__}")
    settings = DepthSensorSettings() if settings is None else settings
    if not isinstance(settings, DepthSensorSettings):
        raise DepthSensorError(f"settings must be DepthSensorSettings, got {type(settings).__name__}")
    return settings


class CameraPose(NamedTuple):
    """Camera position and axes in the world (module docstring); each (3,) float64."""

    eye: np.ndarray
    forward: np.ndarray
    right: np.ndarray
    up: np.ndarray


@runtime_checkable
class DepthSource(Protocol):
    """Anything that renders normalized egocentric depth images (open3d, pybullet, ...).

    ``settings`` is the backend's :class:`DepthSensorSettings`; both methods return the
    same image convention (module docstring): z-depth clipped to [min_depth, max_depth],
    normalized to [0, 1], 1 = no hit, float32. ``actors`` are drawn by the backend (the
    open3d sensor intersects them analytically, a pybullet camera places bodies); a
    backend that cannot draw them raises :class:`DepthSensorError` for anything but None.
    """

    settings: DepthSensorSettings

    def render(self, position, yaw: float, actors: ActorSet | None = None) -> np.ndarray:
        """One frame.

        position : (3,) float64, (x, y, z_floor), meters, world frame.
        yaw : float, radians about +z, 0 looks along +x.
        Returns (height, width) float32 in [0, 1].
        """
        ...

    def render_batch(self, positions, yaws, actors=None) -> np.ndarray:
        """B frames at once.

        positions : (B, 3) float64 meters; yaws : (B,) float64 radians; actors : None, one
        ActorSet for all frames, or a sequence of B (ActorSet or None).
        Returns (B, height, width) float32 in [0, 1].
        """
        ...


class DepthSensor:
    """Egocentric depth camera on a static :class:`~scenekit.scene.Scene` (a :class:`DepthSource`).

    Builds one open3d ``RaycastingScene`` for the scene (vertices shifted to the scene
    center, so float32 keeps sub-millimeter precision for scans far from the origin)
    and the per-pixel camera-frame ray directions once. Not thread-safe (one ray
    buffer per sensor): give each worker thread or process its own sensor.

    Parameters
    ----------
    scene : Scene
        Static geometry, meters, z up.
    settings : DepthSensorSettings or None
        None = ``DepthSensorSettings()``.

    Raises
    ------
    DepthSensorError
        ``scene`` is not a Scene, ``settings`` not DepthSensorSettings, or open3d
        is not installed.
    """

    def __init__(self, scene: Scene, settings: DepthSensorSettings | None = None):
        try:
            import open3d as o3d
        except ImportError:
            raise DepthSensorError(
                "DepthSensor needs open3d: pip install 'dynnav[render]' (open3d-cpu on x86_64)"
            ) from None
        self.settings = settings = checked_sensor_inputs(scene, settings)
        self.scene_name = scene.name
        self._o3d = o3d
        self._offset = scene.bounds.mean(axis=0)  # (3,) float64, meters
        self._raycaster = o3d.t.geometry.RaycastingScene(nthreads=settings.num_threads)
        self._raycaster.add_triangles(
            o3d.core.Tensor(np.ascontiguousarray(scene.vertices - self._offset, dtype=np.float32)),
            o3d.core.Tensor(np.ascontiguousarray(scene.faces, dtype=np.uint32)),
        )
        w, h, f = settings.width, settings.height, settings.focal_px
        self._focal = f
        self._x_cols = (np.arange(w) + 0.5 - w / 2.0) / f  # (W,) float64
        self._y_rows = (h / 2.0 - np.arange(h) - 0.5) / f  # (H,) float64
        self._inv_y_rows = inverse_slopes(self._y_rows)
        cam = np.empty((h, w, 3), np.float32)  # (right, up, forward) coefficients
        cam[:, :, 0] = self._x_cols[None, :]
        cam[:, :, 1] = self._y_rows[:, None]
        cam[:, :, 2] = 1.0  # forward component 1: the ray parameter is the z-depth
        self._cam_dirs = cam.reshape(-1, 3)
        self._rays = np.empty((0, h * w, 6), np.float32)  # ray buffer, grown to the largest batch
        self._pitch = math.radians(settings.pitch_deg)
        self._level = settings.pitch_deg == 0.0 and settings.level_fast_path
        # a level camera's ray directions: z component y_i whatever the yaw (_fill_rays)
        self._level_rays = settings.pitch_deg == 0.0
        self._y_column = self._cam_dirs[:, 1].reshape(h, w)[:, :1].copy()  # (H, 1) float32 y_i
        # (high - low) / (high - low) can round above 1 in float32: then the normalized image is capped
        low, high = np.float32(settings.min_depth), np.float32(settings.max_depth)
        self._depth_scale = np.float32(1.0 / (settings.max_depth - settings.min_depth))
        self._cap = bool((high - low) * self._depth_scale > np.float32(1.0))

    def __repr__(self) -> str:
        s = self.settings
        return (
            f"DepthSensor(scene={self.scene_name!r}, {s.width}x{s.height}, hfov={s.hfov_deg:g} deg, "
            f"pitch={s.pitch_deg:g} deg, height={s.sensor_height:g} m, "
            f"range={s.min_depth:g}-{s.max_depth:g} m)"
        )

    # ------------------------------------------------------------------ public
    def camera_pose(self, position, yaw: float) -> CameraPose:
        """Camera position and axes for an agent pose (see the module docstring).

        position : (3,) (x, y, z_floor) meters; yaw : radians about +z.
        """
        x, y, z, yaw = self._check_pose(position, yaw)
        return self._pose((x, y, z), yaw)

    def render(self, position, yaw: float, actors: ActorSet | None = None) -> np.ndarray:
        """Normalized depth image of one agent pose.

        Parameters
        ----------
        position : (3,) float64
            (x, y, z_floor), meters, world frame.
        yaw : float
            Radians about +z; 0 looks along +x.
        actors : ActorSet or None
            Moving actors of this step, composited with the scene (nearest wins).

        Returns
        -------
        (height, width) float32 in [0, 1]: 0 = min_depth, 1 = max_depth or no hit.
        """
        frames = [self._check_pose(position, yaw)]
        actors = self._check_actors(actors, "actors")
        return self._normalize(self._render(frames, [actors]))[0]

    def render_meters(self, position, yaw: float, actors: ActorSet | None = None) -> np.ndarray:
        """Like :meth:`render` but unclipped z-depth in meters, float32 (H, W); inf = no hit."""
        frames = [self._check_pose(position, yaw)]
        actors = self._check_actors(actors, "actors")
        return self._render(frames, [actors], cull_depth=math.inf)[0]

    def render_batch(self, positions, yaws, actors=None) -> np.ndarray:
        """Normalized depth images of B agent poses, all rays in one ``cast_rays`` call.

        Parameters
        ----------
        positions : (B, 3) float64
            (x, y, z_floor) per frame, meters, world frame.
        yaws : (B,) float64
            Radians about +z.
        actors : None, ActorSet, or sequence of B (ActorSet or None)
            One set for every frame, or one per frame.

        Returns
        -------
        (B, height, width) float32 in [0, 1].
        """
        positions = checked_array(positions, "positions", (-1, 3))
        yaws = checked_array(yaws, "yaws", (len(positions),))
        if isinstance(actors, ActorSet) or actors is None:
            per_frame = [self._check_actors(actors, "actors")] * len(positions)
        elif isinstance(actors, Sequence):
            if len(actors) != len(positions):
                raise DepthSensorError(
                    f"actors must hold one entry per frame: expected {len(positions)}, got {len(actors)}"
                )
            per_frame = [self._check_actors(a, f"actors[{i}]") for i, a in enumerate(actors)]
        else:
            raise DepthSensorError(
                f"actors must be None, an ActorSet or a sequence of them, got {type(actors).__name__}"
            )
        frames = [(x, y, z, yaw) for (x, y, z), yaw in zip(positions.tolist(), yaws.tolist())]
        return self._normalize(self._render(frames, per_frame))

    # ------------------------------------------------------------------ internals
    def _check_pose(self, position, yaw) -> tuple[float, float, float, float]:
        """``(x, y, z_floor, yaw)`` as floats (meters, radians) from a checked agent pose."""
        if type(position) is np.ndarray and position.dtype == np.float64 and position.shape == (3,):
            x, y, z = position.tolist()  # an env's own pose: only finiteness is left to check
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
                checked_array(position, "position", (3,))  # raises, with its message
        else:
            x, y, z = checked_array(position, "position", (3,)).tolist()
        try:
            yaw = float(yaw)
        except (TypeError, ValueError):
            raise DepthSensorError(f"yaw must be a number (radians), got {yaw!r}") from None
        if not math.isfinite(yaw):
            raise DepthSensorError(f"yaw must be finite, got {yaw}")
        return x, y, z, yaw

    @staticmethod
    def _check_actors(actors, label):
        if actors is not None and not isinstance(actors, ActorSet):
            raise DepthSensorError(f"{label} must be an ActorSet or None, got {type(actors).__name__}")
        return actors

    def _pose(self, position, yaw) -> CameraPose:
        cy, sy = math.cos(yaw), math.sin(yaw)
        cp, sp = math.cos(self._pitch), math.sin(self._pitch)
        eye = np.array([position[0], position[1], position[2] + self.settings.sensor_height])
        return CameraPose(
            eye=eye,
            forward=np.array([cy * cp, sy * cp, sp]),
            right=np.array([sy, -cy, 0.0]),
            up=np.array([-cy * sp, -sy * sp, cp]),
        )

    def _render(self, frames, actors, cull_depth: float | None = None) -> np.ndarray:
        """(B, H, W) float32 z-depth, meters, inf = no hit.

        ``frames``: B checked poses ``(x, y, z_floor, yaw)`` (floats: meters, radians); ``actors``:
        B entries (ActorSet or None). Actors wholly beyond ``cull_depth`` (default ``max_depth``:
        they cannot change the clipped image) may be skipped by the general path.
        """
        cull_depth = self.settings.max_depth if cull_depth is None else cull_depth
        count = len(frames)
        h, w = self.settings.height, self.settings.width
        if count == 0:
            return np.empty((0, h, w), np.float32)
        if len(self._rays) < count:
            self._rays = np.empty((count, h * w, 6), np.float32)
        rays = self._rays[:count]
        # The actors are drawn into their own frames *before* the cast and merged after it:
        # the kernels are many small numpy calls, ~2.5x slower right after a cast has
        # flushed the caches than after the caller's own (crowd, task) numpy work.
        drawn = {}
        for b, frame_actors in enumerate(actors):
            if frame_actors is None or len(frame_actors) == 0:
                continue
            x, y, z, yaw = frames[b]
            pose, frame = self._pose((x, y, z), yaw), np.full((h, w), np.inf, np.float32)
            if self._level:
                composite_level(
                    frame,
                    frame_actors,
                    pose.eye,
                    pose.forward,
                    pose.right,
                    self._x_cols,
                    self._y_rows,
                    self._inv_y_rows,
                )
            else:
                composite_general(
                    frame,
                    frame_actors,
                    pose.eye,
                    pose.forward,
                    pose.right,
                    pose.up,
                    self._x_cols,
                    self._y_rows,
                    self._focal,
                    cull_depth,
                )
            drawn[b] = frame
        self._fill_rays(rays, frames)
        hits = self._raycaster.cast_rays(self._o3d.core.Tensor.from_numpy(rays), nthreads=self.settings.num_threads)
        # open3d hands float32 back under its own dtype instance; numpy's ufunc.at takes its
        # fast path only for the canonical one (~17x slower otherwise): give callers that
        depth = hits["t_hit"].numpy().view(np.float32).reshape(count, h, w)
        for b, frame in drawn.items():
            np.minimum(depth[b], frame, out=depth[b])
        return depth

    def _fill_rays(self, rays: np.ndarray, frames) -> None:
        """Write the rays of ``frames`` into ``rays`` ((B, H * W, 6) float32, row-major pixels).

        Each ray: origin = the eye (:meth:`_pose`) minus the scene offset, meters, rounded to
        float32; direction = ``(x_j, y_i, 1) @ (right, up, forward)``, the camera axes in the world
        frame rounded to float32 and multiplied by ``np.matmul``. A level camera (pitch 0) has
        ``up = +z`` and a horizontal right and forward, so a ray's direction z component is exactly
        y_i and its x, y components depend on the column alone: one image row of the product
        (the same float32 values) is written to every row, then the z column (~4x cheaper than
        the full product, which it costs with a tilted camera).
        """
        count = len(frames)
        h, w = self.settings.height, self.settings.width
        cp, sp, lift = math.cos(self._pitch), math.sin(self._pitch), self.settings.sensor_height
        ox, oy, oz = self._offset.tolist()
        bases, origins = [], []
        for x, y, z, yaw in frames:  # the axes and eye of _pose, without its arrays
            cy, sy = math.cos(yaw), math.sin(yaw)
            bases.append(((sy, -cy, 0.0), (-cy * sp, -sy * sp, cp), (cy * cp, sy * cp, sp)))
            origins.append((x - ox, y - oy, z + lift - oz))  # float64, meters
        basis = np.array(bases, np.float32)  # (B, 3, 3): rows right, up, forward
        if self._level_rays:
            row = np.empty((count, w, 6), np.float32)  # image row 0's rays
            np.matmul(self._cam_dirs[None, :w], basis, out=row[:, :, 3:])
            row[:, :, :3] = np.array(origins, np.float32)[:, None, :]
            rays.reshape(count, h, w * 6)[:] = row.reshape(count, 1, w * 6)
            rays.reshape(count, h, w, 6)[:, :, :, 5] = self._y_column
        else:
            origins = np.array(origins)  # (B, 3) float64
            for axis in range(3):  # one strided fill per axis is ~3x faster than a (B, N, 3) broadcast
                rays[:, :, axis] = origins[:, axis : axis + 1]
            np.matmul(self._cam_dirs[None], basis, out=rays[:, :, 3:])

    def _normalize(self, depth: np.ndarray) -> np.ndarray:
        """Clip to [min_depth, max_depth] and map to [0, 1], in place (float32).

        ``(clip(d) - min_depth) * float32(1 / (max_depth - min_depth))``, capped at 1 where that
        product can round above 1 (``_cap``); the subtraction is skipped for ``min_depth`` 0
        (``d - 0`` is ``d``), so the image is the same bit for bit.
        """
        low = self.settings.min_depth
        depth.clip(low, self.settings.max_depth, out=depth)
        if low:
            depth -= np.float32(low)
        depth *= self._depth_scale
        if self._cap:
            np.minimum(depth, 1.0, out=depth)  # float32 rounding of (high - low) / (high - low)
        return depth
