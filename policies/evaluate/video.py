"""Episode videos: what the agent saw beside where it went (``policies eval --video K``, and the frames
of the Gymnasium environments' ``render()``).

A frame (:class:`EpisodeFrames`) is ``(size, 2 * size, 3)`` uint8 RGB. Left: the depth frame the agent
saw (grey, white = far, as :func:`policies.evaluate.plots.save_depth_gif`), scaled to ``size`` x ``size``.
Right: the top-down map in the colors of :func:`policies.evaluate.plots.plot_episode` (world +x right,
+y up; the agent's island light, other islands grey, obstacles dark), framed on the agent's island with
a 0.5 m margin, with the trajectory so far (blue line), the agent (blue disc of the robot's radius and
a white heading tick), the pedestrians (red discs of their radius), InteractiveNav's objects (orange
squares), the start (green disc) and the goal (gold disc inside its 0.2 m success circle).

Files (:class:`VideoWriter`): MP4 (H.264, yuv420p) through imageio and its ffmpeg plugin (the ``video``
extra, ``pip install 'dynnav[video]'``), frames streamed to the encoder; where imageio-ffmpeg is not
installed, an animated GIF instead (frames kept as 8-bit palette images until the file is closed).
:class:`EpisodeRecorder` records one :class:`~policies.envs.nav_env.NavEnv` episode: one frame per
observation, the reset's and each step's, so an episode of T steps gives T + 1 frames at the control
rate (10 frames/s for 0.1 s steps).

Nothing here is imported unless a video or a rendered frame is asked for.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from policies.evaluate.plots import (
    AGENT_COLOR,
    GOAL_COLOR,
    ISLAND_COLOR,
    MARGIN_M,
    OBSTACLE_COLOR,
    OTHER_ISLAND_COLOR,
    PEDESTRIAN_COLOR,
    START_COLOR,
    SUCCESS_RADIUS_M,
)

__all__ = [
    "VIDEO_FORMATS",
    "VideoError",
    "EpisodeFrames",
    "VideoWriter",
    "EpisodeRecorder",
    "available_video_format",
    "episode_frames",
]

#: File formats of :class:`VideoWriter`: "mp4" needs imageio-ffmpeg, "gif" only Pillow.
VIDEO_FORMATS = ("mp4", "gif")
#: RGB in [0, 1] of InteractiveNav's movable objects.
OBJECT_COLOR = (0.95, 0.55, 0.10)
#: Side of an object's square on the map, meters.
OBJECT_SIDE_M = 0.2


class VideoError(ValueError):
    """Bad frame or video input: the message names the argument, the expected and the received value."""


def _rgb(color) -> tuple[int, int, int]:
    return tuple(int(round(255 * c)) for c in color)


def available_video_format() -> str:
    """ "mp4" where imageio and imageio-ffmpeg are installed (the ``video`` extra), else "gif"."""
    found = all(importlib.util.find_spec(name) is not None for name in ("imageio", "imageio_ffmpeg"))
    return "mp4" if found else "gif"


class EpisodeFrames:
    """Frames of one episode (module docstring): depth beside the top-down map with the track so far.

    Parameters
    ----------
    navmesh : scenekit.navmesh.NavMesh
        The episode's scene.
    start, goal : (2,) or (3,) float
        Start and goal positions, meters, world frame (z up; z ignored).
    size : int
        Side of each panel, pixels, a multiple of 16 in 64..1024 (video codecs want multiples of 16).
    robot_radius, pedestrian_radius : float
        Disc radii on the map, meters (LoCoBot 0.18; ``CrowdSettings.human_radius`` 0.25).
    success_radius : float
        Radius of the goal circle, meters (0.2, the task's).

    Call :meth:`add_position` for every position of the agent (the start is the first), then
    :meth:`render` for a frame of the current state.
    """

    def __init__(
        self,
        navmesh,
        start,
        goal,
        size: int = 256,
        robot_radius: float = 0.18,
        pedestrian_radius: float = 0.25,
        success_radius: float = SUCCESS_RADIUS_M,
    ) -> None:
        from scenekit.topdown import island_map

        if isinstance(size, bool) or not isinstance(size, int) or not 64 <= size <= 1024 or size % 16:
            raise VideoError(f"frame size must be a multiple of 16 in 64..1024 pixels, got {size!r}")
        start, goal = _xy(start, "start"), _xy(goal, "goal")
        self.size = size
        self._radii = (float(robot_radius), float(pedestrian_radius), float(success_radius))
        islands = island_map(navmesh)  # (ny, nx), row 0 = lowest y
        cs, (x0, y0) = navmesh.cell_size, navmesh.origin
        i, j = np.floor((start - (x0, y0)) / cs).astype(int)
        inside = 0 <= j < islands.shape[0] and 0 <= i < islands.shape[1]
        island = int(islands[j, i]) if inside else -1
        mine = islands == island if island >= 0 else islands >= 0
        rgb = np.empty(islands.shape + (3,), dtype=np.uint8)
        rgb[:] = _rgb(OBSTACLE_COLOR)
        rgb[islands >= 0] = _rgb(OTHER_ISLAND_COLOR)
        rgb[mine] = _rgb(ISLAND_COLOR)
        # the framed region: the light island, start and goal, plus the margin (meters)
        js, is_ = np.nonzero(mine)
        xs, ys = [start[0], goal[0]], [start[1], goal[1]]
        if len(js):
            xs += [x0 + is_.min() * cs, x0 + (is_.max() + 1) * cs]
            ys += [y0 + js.min() * cs, y0 + (js.max() + 1) * cs]
        low = np.array([min(xs), min(ys)]) - MARGIN_M
        high = np.array([max(xs), max(ys)]) + MARGIN_M
        self._scale = scale = size / float(max(high - low))  # pixels per meter
        self._offset = (size - (high - low) * scale) / 2  # centers the region in the panel
        self._low, self._high = low, high
        # the grid cells of the region, scaled to the panel (nearest), on an obstacle-colored canvas
        c0 = np.clip(np.floor((low - (x0, y0)) / cs).astype(int), 0, None)
        c1 = np.minimum(np.ceil((high - (x0, y0)) / cs).astype(int), islands.shape[::-1])
        canvas = Image.new("RGB", (size, size), _rgb(OBSTACLE_COLOR))
        if (c1 > c0).all():
            cells = rgb[c0[1] : c1[1], c0[0] : c1[0]][::-1]  # image row 0 = highest y
            (u0, v1), (u1, v0) = (
                self._pixels([x0 + c0[0] * cs, y0 + c0[1] * cs]),
                self._pixels([x0 + c1[0] * cs, y0 + c1[1] * cs]),
            )
            width, height = max(1, round(u1 - u0)), max(1, round(v1 - v0))
            canvas.paste(
                Image.fromarray(np.ascontiguousarray(cells)).resize((width, height), Image.NEAREST),
                (round(u0), round(v0)),
            )
        self._base = canvas
        self._start, self._goal = start, goal
        self._track: list[tuple[float, float]] = []
        self._yaw = 0.0

    def _pixels(self, xy) -> tuple[float, float]:
        """Panel pixel (u right, v down) of a world point (x, y), meters."""
        u = self._offset[0] + (xy[0] - self._low[0]) * self._scale
        v = self._offset[1] + (self._high[1] - xy[1]) * self._scale
        return float(u), float(v)

    def add_position(self, position, yaw: float) -> None:
        """Append the agent's position ((2,) or (3,), meters) and heading (rad, ccw from +x) to the track."""
        xy = _xy(position, "position")
        if not math.isfinite(yaw):
            raise VideoError(f"yaw must be a finite angle in radians, got {yaw!r}")
        self._track.append((float(xy[0]), float(xy[1])))
        self._yaw = float(yaw)

    @property
    def steps(self) -> int:
        """Positions in the track so far."""
        return len(self._track)

    def render(self, depth, pedestrian_xy=None, object_xy=None) -> np.ndarray:
        """The frame of the current state: ``(size, 2 * size, 3)`` uint8 RGB.

        Parameters
        ----------
        depth : (H, W) or (1, H, W) float in [0, 1]
            The normalized depth frame the agent saw (white = far).
        pedestrian_xy : (n, 2) or (n, 3) float, optional
            Pedestrian positions, meters, world frame.
        object_xy : (k, 2) or (k, 3) float, optional
            InteractiveNav's object centers, meters, world frame.
        """
        if not self._track:
            raise VideoError("render: no agent position yet; call add_position first")
        depth = np.asarray(depth, dtype=np.float32)
        if depth.ndim == 3 and depth.shape[0] == 1:
            depth = depth[0]
        if depth.ndim != 2 or not depth.size:
            raise VideoError(f"depth must have shape (H, W) or (1, H, W), got {np.shape(depth)}")
        if not np.isfinite(depth).all() or depth.min() < 0.0 or depth.max() > 1.0:
            raise VideoError("depth must be finite normalized depth in [0, 1]")
        size = self.size
        grey = Image.fromarray(np.round(depth * 255).astype(np.uint8)).resize((size, size), Image.NEAREST)
        panel = self._base.copy()
        draw = ImageDraw.Draw(panel)
        robot_r, person_r, goal_r = (r * self._scale for r in self._radii)

        def disc(xy, radius, fill, outline=(0, 0, 0)):
            u, v = self._pixels(xy)
            radius = max(radius, 2.0)
            draw.ellipse([u - radius, v - radius, u + radius, v + radius], fill=fill, outline=outline)

        u, v = self._pixels(self._goal)
        draw.ellipse([u - goal_r, v - goal_r, u + goal_r, v + goal_r], outline=(0, 0, 0), width=1)
        disc(self._goal, 0.5 * goal_r, _rgb(GOAL_COLOR))
        disc(self._start, 0.5 * robot_r, _rgb(START_COLOR))
        if object_xy is not None:
            half = 0.5 * OBJECT_SIDE_M * self._scale
            for point in _points(object_xy, "object_xy"):
                u, v = self._pixels(point)
                draw.rectangle([u - half, v - half, u + half, v + half], fill=_rgb(OBJECT_COLOR), outline=(0, 0, 0))
        if pedestrian_xy is not None:
            for point in _points(pedestrian_xy, "pedestrian_xy"):
                if np.isfinite(point).all():
                    disc(point, person_r, _rgb(PEDESTRIAN_COLOR))
        if len(self._track) > 1:
            width = max(2, round(0.05 * self._scale))
            draw.line([self._pixels(p) for p in self._track], fill=_rgb(AGENT_COLOR), width=width)
        here = self._track[-1]
        disc(here, robot_r, _rgb(AGENT_COLOR))
        u, v = self._pixels(here)
        tip = (u + max(robot_r, 3.0) * math.cos(self._yaw), v - max(robot_r, 3.0) * math.sin(self._yaw))
        draw.line([(u, v), tip], fill=(255, 255, 255), width=max(1, round(0.04 * self._scale)))
        frame = np.empty((size, 2 * size, 3), dtype=np.uint8)
        frame[:, :size] = np.asarray(grey)[..., None]
        frame[:, size:] = np.asarray(panel)
        return frame


def _xy(value, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise VideoError(f"{name} must be a (2,) or (3,) position in meters, got {value!r}") from None
    if arr.shape not in ((2,), (3,)) or not np.isfinite(arr).all():
        raise VideoError(f"{name} must be a finite (2,) or (3,) position in meters, got shape {arr.shape}")
    return arr[:2]


def _points(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise VideoError(f"{name} must have shape (n, 2) or (n, 3) (meters, world frame), got {arr.shape}")
    return arr[:, :2]


class VideoWriter:
    """Frames to a video file, MP4 or GIF (module docstring); also a context manager.

    Parameters
    ----------
    path : str or Path
        Output file; its suffix is replaced by the format's (``.mp4`` / ``.gif``); folders are made.
    fps : float
        Frames per second, (0, 100]; 10 = the control rate.
    format : "auto" (MP4 where imageio-ffmpeg is installed, else GIF) or one of :data:`VIDEO_FORMATS`.

    Attributes
    ----------
    path : Path, the file written.
    format : "mp4" or "gif".
    frames : int, frames appended so far.
    """

    def __init__(self, path: str | Path, fps: float = 10.0, format: str = "auto") -> None:
        if format not in ("auto", *VIDEO_FORMATS):
            raise VideoError(f"unknown video format {format!r}; valid: auto, {', '.join(VIDEO_FORMATS)}")
        if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not 0 < fps <= 100:
            raise VideoError(f"fps must be in (0, 100], got {fps!r}")
        self.format = available_video_format() if format == "auto" else format
        if self.format == "mp4" and available_video_format() != "mp4":
            raise VideoError("MP4 videos need imageio-ffmpeg: pip install 'dynnav[video]' (or use format='gif')")
        self.path = Path(path).with_suffix(f".{self.format}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fps = float(fps)
        self.frames = 0
        self._shape: tuple[int, ...] | None = None
        self._images: list[Image.Image] = []
        self._writer = None
        if self.format == "mp4":
            import imageio.v2 as imageio

            self._writer = imageio.get_writer(
                str(self.path),
                format="FFMPEG",
                fps=self.fps,
                codec="libx264",
                pixelformat="yuv420p",
                quality=8,
                macro_block_size=16,
                ffmpeg_log_level="error",
            )

    def append(self, frame: np.ndarray) -> None:
        """Add one ``(H, W, 3)`` uint8 RGB frame (every frame the size of the first; H, W multiples of 16)."""
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise VideoError(f"a frame must be (H, W, 3) uint8 RGB, got {frame.shape} {frame.dtype}")
        if self._shape is None:
            if frame.shape[0] % 16 or frame.shape[1] % 16:
                raise VideoError(f"frame height and width must be multiples of 16, got {frame.shape[:2]}")
            self._shape = frame.shape
        elif frame.shape != self._shape:
            raise VideoError(f"frame {self.frames} is {frame.shape}, the first was {self._shape}")
        if self._writer is not None:
            self._writer.append_data(frame)
        else:
            self._images.append(Image.fromarray(frame).quantize(colors=128, method=Image.Quantize.FASTOCTREE))
        self.frames += 1

    def close(self) -> Path:
        """Finish the file; returns its path (a writer without frames writes nothing and raises)."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.close()
        elif self._images:
            images, self._images = self._images, []
            duration = int(round(1000 / self.fps))
            images[0].save(self.path, format="GIF", save_all=True, append_images=images[1:], duration=duration, loop=0)
        if not self.frames:
            raise VideoError(f"{self.path}: no frames were appended")
        return self.path

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, *exc) -> None:
        if exc[0] is None:
            self.close()
        elif self._writer is not None:
            self._writer.close()


def episode_frames(env, size: int = 256) -> EpisodeFrames:
    """The :class:`EpisodeFrames` of a NavEnv's current episode (just reset): its scene, start and goal,
    the robot's and pedestrians' radii and the success radius of its config."""
    config = env.config
    return EpisodeFrames(
        env.assets.navmesh,
        env.episode.start_position,
        env.episode.goal_position,
        size=size,
        robot_radius=config.robot.radius,
        pedestrian_radius=config.crowd.human_radius,
        success_radius=config.task_settings.success_radius,
    )


class EpisodeRecorder:
    """One NavEnv episode as a video: :meth:`add` after the reset and after every step, then :meth:`close`.

    Parameters
    ----------
    env : policies.envs.nav_env.NavEnv
        Just reset (its ``assets.navmesh``, ``episode`` and config are read).
    path : str or Path
        Output file (the suffix follows the format, :class:`VideoWriter`).
    size : int
        Panel side, pixels (:class:`EpisodeFrames`).
    format : "auto", "mp4" or "gif".
    """

    def __init__(self, env, path: str | Path, size: int = 256, format: str = "auto") -> None:
        self.frames = episode_frames(env, size)
        self.writer = VideoWriter(path, fps=1.0 / env.config.step_seconds, format=format)

    def add(self, obs: dict, info: dict) -> None:
        """One frame of an observation and its ``info`` (position, yaw, pedestrians, objects)."""
        self.frames.add_position(info["position"], info["yaw"])
        frame = self.frames.render(obs["depth"], info.get("pedestrian_positions"), info.get("object_positions"))
        self.writer.append(frame)

    def close(self) -> Path:
        """Finish the file; returns its path."""
        return self.writer.close()
