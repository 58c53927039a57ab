"""The iGibson 2021 challenge's camera and SocialNav metrics (STL, PSC, the SocialNav score).

Sources: the challenge's starter repository (``StanfordVL/iGibsonChallenge2021``: ``README.md``,
``Parameters.md``) and iGibson's ``cvpr21_challenge`` code (``examples/configs/locobot_social_nav.yaml``,
``tasks/social_nav_random_task.py``, the episode sampler that records ``orca_timesteps``).

The camera (:data:`CHALLENGE_CAMERA`, :class:`ChallengeCamera`)
----------------------------------------------------------------
The LoCoBot's Intel RealSense D435 as the challenge configured it: 160 x 90 pixels
(``image_width`` / ``image_height``), vertical field of view 42.5 deg (so 69.3 deg horizontal at
16:9; ``Parameters.md`` lists the same 69.4 deg at 320 x 180), depth 0.1-10 m (``depth_low`` /
``depth_high``), 0.88 m above the floor, tilted 20 deg down (``Parameters.md``), no depth noise
(``depth_noise_rate: 0.0``; iGibson's noise drops pixels, set here with ``noise_rate``).
:class:`ChallengeCamera` renders that camera with any :class:`~scenekit.render.depth.DepthSource`
and resizes it bilinearly to the policy's observation size, so a trained run sees the challenge's
view through its own input layer. Left as in dynnav: out-of-range depth reads 1 (the challenge
zeroes it), a dropped pixel reads 0 as in the challenge's normalized depth.

The SocialNav metrics (pure functions)
--------------------------------------
- ``psc`` = 1 - (steps with a pedestrian closer than the personal space, 0.5 m) / ``max_steps``
  (500) -- :class:`policies.envs.tasks.NavTask` counts the steps;
- ``stl`` = success x min(1, oracle / steps): ``steps`` the robot's steps, ``oracle`` iGibson's
  ``orca_timesteps``, the 0-based index of the step in which an ORCA agent following the shortest
  path at the pedestrians' speed, among the same pedestrians, came within the success radius
  (:meth:`crowd.orca.OrcaCrowd.oracle_steps`); iGibson kept only episodes the oracle finishes in
  time, here an unfinished oracle counts as ``max_steps`` (STL = success). Without ORCA pedestrians
  (the paper's walkers, or none) the oracle walks alone: :func:`free_space_oracle_steps`;
- ``socialnav_score`` = (STL + PSC) / 2, the challenge's ranking.
"""

from __future__ import annotations

import math

import numpy as np

from scenekit.render.depth import DepthSensorSettings
from scenekit.robot import LOCOBOT

__all__ = [
    "CAMERAS",
    "CHALLENGE_CAMERA",
    "ChallengeCamera",
    "free_space_oracle_steps",
    "psc",
    "socialnav_score",
    "stl",
]

#: ``NavEnvConfig.camera`` values: the config's own ``depth`` settings, or the challenge's camera.
CAMERAS = ("config", "challenge")

_VFOV = 42.5  # deg, iGibson's vertical_fov
_WIDTH, _HEIGHT = 160, 90
#: The challenge's depth camera (module docstring), one render thread (a worker process).
CHALLENGE_CAMERA = DepthSensorSettings(
    width=_WIDTH,
    height=_HEIGHT,
    hfov_deg=math.degrees(2.0 * math.atan(math.tan(math.radians(_VFOV) / 2.0) * _WIDTH / _HEIGHT)),
    sensor_height=LOCOBOT.camera_height,
    pitch_deg=-20.0,
    min_depth=0.1,
    max_depth=10.0,
    num_threads=1,
)


def _bilinear(size_in: int, size_out: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Source indices (lo, hi) and weights of hi for resizing one axis (pixel centers aligned)."""
    position = (np.arange(size_out) + 0.5) * (size_in / size_out) - 0.5
    position = np.clip(position, 0.0, size_in - 1)
    lo = np.floor(position).astype(np.int64)
    hi = np.minimum(lo + 1, size_in - 1)
    return lo, hi, (position - lo).astype(np.float32)


class ChallengeCamera:
    """A :class:`~scenekit.render.depth.DepthSource` that renders the challenge's camera with ``source``
    and resizes each frame to ``width`` x ``height`` (module docstring).

    Parameters
    ----------
    source : DepthSource
        Renders at :data:`CHALLENGE_CAMERA` (or any settings); its ``settings`` are the camera's.
    width, height : int
        The observation's size, pixels.
    noise_rate : float
        Fraction of the camera's pixels dropped to 0 per frame, [0, 1]; 0 (the challenge). Draws come
        from :attr:`rng`, which the environment sets per episode.

    Attributes
    ----------
    settings : DepthSensorSettings, the camera's (what it sees, e.g. for view culling).
    rng : numpy.random.Generator or None.
    """

    def __init__(self, source, width: int, height: int, noise_rate: float = 0.0):
        self.source, self.settings = source, source.settings
        self.width, self.height, self.noise_rate = int(width), int(height), float(noise_rate)
        self.rng = None
        self._rows = _bilinear(self.settings.height, self.height)
        self._cols = _bilinear(self.settings.width, self.width)

    def close(self) -> None:
        close = getattr(self.source, "close", None)
        if close is not None:
            close()

    def resize(self, image: np.ndarray) -> np.ndarray:
        """(H, W) float32 -> (height, width) float32, bilinear."""
        r0, r1, wr = self._rows
        c0, c1, wc = self._cols
        top, bottom = image[r0], image[r1]
        wc = wc[None, :]
        upper = top[:, c0] * (1 - wc) + top[:, c1] * wc
        lower = bottom[:, c0] * (1 - wc) + bottom[:, c1] * wc
        return (upper * (1 - wr[:, None]) + lower * wr[:, None]).astype(np.float32)

    def render(self, position, yaw: float, actors=None) -> np.ndarray:
        image = self.source.render(position, yaw, actors)
        if self.noise_rate > 0 and self.rng is not None:
            image = np.where(self.rng.random(image.shape) < self.noise_rate, np.float32(0.0), image)
        return self.resize(image)

    def render_batch(self, positions, yaws, actors=None) -> np.ndarray:
        if actors is None or not isinstance(actors, (list, tuple)):
            actors = [actors] * len(positions)
        return np.stack([self.render(p, y, a) for p, y, a in zip(positions, yaws, actors)])


def psc(violation_steps: int, max_steps: int) -> float:
    """Personal Space Compliance: ``1 - violation_steps / max_steps`` (iGibson divides by the step limit)."""
    return 1.0 - float(violation_steps) / float(max_steps)


def stl(success: float, oracle_steps: float, steps: int) -> float:
    """Success weighted by Time Length: ``success * min(1, oracle_steps / steps)`` (0 when ``steps`` is 0)."""
    if steps <= 0:
        return 0.0
    return float(success) * min(1.0, float(oracle_steps) / float(steps))


def socialnav_score(stl_value: float, psc_value: float) -> float:
    """The challenge's SocialNav score: the mean of STL and PSC."""
    return 0.5 * (float(stl_value) + float(psc_value))


def free_space_oracle_steps(geodesic: float, success_radius: float, speed: float, step_seconds: float) -> int:
    """The oracle's ``orca_timesteps`` with no pedestrians: the 0-based index of the step after which an
    agent walking the shortest path (``geodesic`` m) at ``speed`` m/s is within ``success_radius`` m.

    ``ceil((geodesic - radius) / (speed * step)) - 1``, at least 0 (ORCA's agent cuts corners by up to
    its 0.3 m waypoint threshold, so it can be a step or two faster on a winding path).
    """
    remaining = float(geodesic) - float(success_radius)
    if remaining <= 0:
        return 0
    return max(0, math.ceil(remaining / (float(speed) * float(step_seconds)) - 1e-9) - 1)
