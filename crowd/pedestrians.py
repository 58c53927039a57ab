"""Episode-seeded pedestrians walking back and forth on navmesh shortest paths (the paper's crowd).

World frame: right-handed, z up, meters, seconds, radians. Positions are points ON the
floor (the navmesh convention); a heading is the yaw about +z, 0 = +x, pi/2 = +y.

Per episode (:meth:`Crowd.reset`), for each pedestrian in order
---------------------------------------------------------------
1. Endpoints. Up to ``max_tries`` times: draw two points uniformly over the agent's
   island (``NavMesh.sample_navigable``). A try whose endpoints are not both at least
   ``min_start_clearance`` (2-D) from the agent start is redrawn. Otherwise the shortest
   obstacle-free path between them is planned (``NavMesh.shortest_path``; its length is
   the geodesic distance) and accepted when it is at least the current threshold long.
   The threshold starts at ``min_endpoint_distance`` (3 m) and, as the authors did, is
   multiplied by ``relax_factor`` (0.95) after each try that was too short, never below
   ``min_relaxed_distance``. It never loops forever: when ``max_tries`` tries are spent
   (a tiny scene), the longest path found is used (valid, possibly short); when no try
   had both endpoints clear of the agent start, the pedestrian stands still for the
   episode at the drawn point farthest from the agent start (its path is that one
   point; it may then be closer than the clearance, there was no better point).
2. Speed factor ``f`` uniform in [``speed_factor_min``, ``speed_factor_max``]: the
   pedestrian walks at ``robot.max_linear_speed * f`` and turns at ``robot.max_angular_speed * f``
   (the robot given to :class:`Crowd`, LoCoBot by default: 0.5 m/s and pi/2 rad/s).
3. Start (``start_position``): ``"endpoint"`` (default) starts at the first endpoint
   heading along the first segment; ``"along_path"`` starts at a uniformly random
   arc length of the path, walking towards a random end (up to 8 draws must keep it
   ``min_start_clearance`` from the agent start, else the first endpoint).

All draws come from the ``rng`` given to :meth:`Crowd.reset`, in that order; the same
generator state gives bit-identical trajectories.

Motion (:meth:`Crowd.step`)
---------------------------
Ping-pong along the path polyline: at a waypoint the pedestrian turns in place at its
angular speed until it faces the next segment (the short way round; at an end of the
path it turns back by pi, counterclockwise), then walks at its linear speed. It lands exactly on each
waypoint, never past it; time left within a step carries on (turn, then walk, possibly
through several short segments). Pedestrians are not in the navmesh and pass through
each other, as in the paper.

As the motion is fixed for the episode, :meth:`Crowd.reset` writes one period of each
pedestrian's cycle as a table of intervals (walk segment 0, turn at waypoint 1, walk
segment 1, ..., turn back at the far end, walk back, ..., turn back at the first
endpoint), each with its start time, duration, start point, velocity, start heading and
turn rate. A pedestrian's state is its phase in the cycle (seconds, ``Crowd.phase``);
``step(dt)`` adds ``dt`` modulo the period and evaluates all pedestrians at once: one
``searchsorted`` over the concatenated time axes, one gather, a multiply-add. There is no
loop over pedestrians nor over the waypoints crossed within a step, leftover time is
carried exactly, positions while turning are the waypoint itself (bit for bit), and a
walk is clamped to its segment's duration, so a pedestrian never overshoots a waypoint.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from crowd.collision import COLLISION_DISTANCE, CrowdError, PedestrianCollisions
from scenekit.render.actors import HUMAN_PARTS, ActorSet
from scenekit.robot import LOCOBOT, RobotSpec
from scenekit.settings import check_choice, check_int, check_real, checked_keys

__all__ = ["ACTOR_SHAPES", "START_POSITIONS", "Crowd", "CrowdSettings", "CrowdError"]

#: Valid ``CrowdSettings.start_position`` values.
START_POSITIONS = ("endpoint", "along_path")
#: Valid ``CrowdSettings.actor_shape`` values (see :meth:`Crowd.actors`).
ACTOR_SHAPES = ("human", "cylinder")
#: Float field -> (low, high) ranges of CrowdSettings (meters or factors; inclusive unless in _OPEN_LOW).
_RANGES = {
    "min_endpoint_distance": (0.0, 1000.0),
    "relax_factor": (0.0, 1.0),
    "min_relaxed_distance": (0.0, 1000.0),
    "min_start_clearance": (0.0, 100.0),
    "speed_factor_min": (0.0, 10.0),
    "speed_factor_max": (0.0, 10.0),
    "human_height": (0.0, 5.0),
    "human_radius": (0.0, 2.0),
    "collision_distance": (0.0, 10.0),
}
_OPEN_LOW = {
    "relax_factor",
    "speed_factor_min",
    "speed_factor_max",
    "human_height",
    "human_radius",
    "collision_distance",
}
#: Range of CrowdSettings.max_tries.
_MAX_TRIES = (1, 100_000)
_MIN_SEGMENT = 1e-6  # m; shorter path segments are merged away
_ALONG_PATH_DRAWS = 8
_REVERSAL = 1e-9  # rad; turns this close to pi are made counterclockwise
#: Columns of the motion tables: start time, duration (s), start point (m, 3), velocity
#: (m/s, 3), start heading (rad), turn rate (rad/s).
_T0, _DUR, _P0, _VEL, _H0, _RATE, _COLUMNS = 0, 1, 2, 5, 8, 9, 10


@dataclass(frozen=True)
class CrowdSettings:
    """How pedestrians are placed and drawn (defaults: the paper and the authors' code).

    Attributes
    ----------
    min_endpoint_distance : float
        Geodesic distance wanted between a pedestrian's two endpoints, meters, [0, 1000];
        paper 3.0.
    relax_factor : float
        The threshold is multiplied by this after each too-short try, (0, 1]; authors 0.95.
    min_relaxed_distance : float
        Floor of the relaxed threshold, meters, [0, min_endpoint_distance]; 1.0 (ours: the
        paper gives none).
    min_start_clearance : float
        Both endpoints and the starting position are at least this far (2-D) from the
        agent start, meters, [0, 100]; authors 0.5.
    speed_factor_min, speed_factor_max : float
        Per-episode, per-pedestrian speed factor range, (0, 10], min <= max; paper [0.9, 1.0].
    max_tries : int
        Endpoint tries per pedestrian, 1..100000; 200.
    start_position : {"endpoint", "along_path"}
        Where a pedestrian starts (module docstring); "endpoint".
    human_height : float
        Height of the drawn standing human, meters, (0, 5]; 1.7.
    human_radius : float
        Shoulder half-width of the drawn human (visual only), meters, (0, 2]; 0.25.
    actor_shape : {"human", "cylinder"}
        "human": legs, torso and head cylinders (``ActorSet.from_humans``, 3 per person);
        "cylinder": one ``human_height`` x ``human_radius`` cylinder (cheaper to render).
    collision_distance : float
        The agent collides when its center is within this 2-D distance of a pedestrian's,
        meters, (0, 10]; the paper's 0.3 (``crowd.collision.COLLISION_DISTANCE``). The
        pedestrian body radius is this minus the robot radius (0.12 for LoCoBot).
    """

    min_endpoint_distance: float = 3.0
    relax_factor: float = 0.95
    min_relaxed_distance: float = 1.0
    min_start_clearance: float = 0.5
    speed_factor_min: float = 0.9
    speed_factor_max: float = 1.0
    max_tries: int = 200
    start_position: str = "endpoint"
    human_height: float = 1.7
    human_radius: float = 0.25
    actor_shape: str = "human"
    collision_distance: float = COLLISION_DISTANCE

    def __post_init__(self):
        for name, (low, high) in _RANGES.items():
            value = check_real(
                "CrowdSettings", name, getattr(self, name), low, high, CrowdError, low_open=name in _OPEN_LOW
            )
            object.__setattr__(self, name, value)
        object.__setattr__(
            self, "max_tries", check_int("CrowdSettings", "max_tries", self.max_tries, *_MAX_TRIES, CrowdError)
        )
        if self.speed_factor_min > self.speed_factor_max:
            raise CrowdError(
                f"CrowdSettings.speed_factor_min ({self.speed_factor_min:g}) must not exceed "
                f"speed_factor_max ({self.speed_factor_max:g})"
            )
        if self.min_relaxed_distance > self.min_endpoint_distance:
            raise CrowdError(
                f"CrowdSettings.min_relaxed_distance ({self.min_relaxed_distance:g} m) must not "
                f"exceed min_endpoint_distance ({self.min_endpoint_distance:g} m)"
            )
        for name, choices in (("start_position", START_POSITIONS), ("actor_shape", ACTOR_SHAPES)):
            check_choice("CrowdSettings", name, getattr(self, name), choices, CrowdError)

    @classmethod
    def from_dict(cls, values: dict) -> "CrowdSettings":
        """Settings from a dict (e.g. YAML); unknown keys raise CrowdError listing the valid ones."""
        return cls(**checked_keys(values, cls, CrowdError))

    @classmethod
    def from_yaml(cls, path) -> "CrowdSettings":
        """Settings from a YAML mapping file (keys as :meth:`from_dict`)."""
        import yaml

        path = Path(path)
        try:
            values = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise CrowdError(f"{path}: cannot read crowd settings ({type(exc).__name__}: {exc})") from None
        return cls.from_dict(values or {})

    def to_dict(self) -> dict:
        return asdict(self)


def _wrap(angle):
    """Angle(s) wrapped into [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _clean_path(path: np.ndarray) -> np.ndarray:
    """Drop waypoints within _MIN_SEGMENT of the previous one (zero-length segments)."""
    keep = np.ones(len(path), dtype=bool)
    last = path[0]
    for k in range(1, len(path)):
        if np.linalg.norm(path[k] - last) < _MIN_SEGMENT:
            keep[k] = False
        else:
            last = path[k]
    if not keep[-1] and keep.sum() > 1:  # keep the exact end point
        keep[np.flatnonzero(keep)[-1]] = False
        keep[-1] = True
    return path[keep]


def _cycle(path: np.ndarray, speed: float, omega: float) -> np.ndarray:
    """One period of ping-pong motion along ``path`` as (M, _COLUMNS) intervals.

    Intervals alternate walk, turn: walk segment 0, turn at waypoint 1, ..., walk the last
    segment, turn back at the far end, walk back segment k-2, ..., walk back segment 0,
    turn back at the first endpoint: M = 4 (k - 1). A path of one point (standing still)
    is one endless interval.
    """
    if len(path) < 2:
        row = np.zeros(_COLUMNS)
        row[_DUR] = np.inf
        row[_P0 : _P0 + 3] = path[0]
        return row[None]
    seg = np.diff(path, axis=0)
    length = np.linalg.norm(seg, axis=1)
    forward = np.arctan2(seg[:, 1], seg[:, 0])
    backward = np.arctan2(-seg[:, 1], -seg[:, 0])
    legs = [(path[s], seg[s], length[s], forward[s]) for s in range(len(seg))]
    legs += [(path[s + 1], -seg[s], length[s], backward[s]) for s in reversed(range(len(seg)))]
    rows, t = [], 0.0
    for m, (origin, vector, size, heading) in enumerate(legs):
        walk = np.zeros(_COLUMNS)
        walk[_T0], walk[_DUR], walk[_H0] = t, size / speed, heading
        walk[_P0 : _P0 + 3] = origin
        walk[_VEL : _VEL + 3] = vector * (speed / size)
        t += walk[_DUR]
        next_origin, _, _, next_heading = legs[(m + 1) % len(legs)]
        delta = float(_wrap(next_heading - heading))
        if abs(abs(delta) - math.pi) < _REVERSAL:  # a turn back: to the left, whatever the rounding
            delta = math.pi
        turn = np.zeros(_COLUMNS)
        turn[_T0], turn[_DUR], turn[_H0] = t, abs(delta) / omega, heading
        turn[_RATE] = math.copysign(omega, delta)
        turn[_P0 : _P0 + 3] = next_origin  # the waypoint, exactly
        t += turn[_DUR]
        rows += [walk, turn]
    return np.array(rows)


class Crowd:
    """The pedestrians of one environment, re-seeded every episode (module docstring).

    Parameters
    ----------
    navmesh : scenekit.navmesh.NavMesh
        The scene's navmesh (pedestrians stay on it but are not part of it).
    count : int
        Number of pedestrians, >= 0 (the paper: 3 to 18).
    robot : scenekit.robot.RobotSpec
        The agent: pedestrians walk at its ``max_linear_speed`` (m/s) and turn at its
        ``max_angular_speed`` (rad/s) times their speed factor, and :meth:`collision_checker`
        uses its body. Default ``LOCOBOT`` (0.5 m/s, pi/2 rad/s, radius 0.18 m).
    settings : CrowdSettings

    Attributes (after :meth:`reset`)
    --------------------------------
    positions : (n, 3) float64
        Current points on the floor, meters, world frame (a new array after each step,
        so a reference kept by the caller is not overwritten).
    headings : (n,) float64
        Current yaw about +z, radians in [-pi, pi), 0 = +x.
    island : int
        The navmesh island they walk on.
    paths : list of n (k_i, 3) float64
        Each pedestrian's path, meters; k_i >= 2, or 1 for one standing still.
    endpoints : (n, 2, 3) float64
        The two endpoints (first and last waypoint) of each path.
    speed_factors : (n,) float64
        This episode's speed factors.
    history : (T + 1, n, 3) float64 or None
        Positions after reset and after each step, when reset with ``record=True``.
    cycle_periods : (n,) float64
        Seconds of one full back-and-forth cycle (walks both ways and all turns).
    phase : (n,) float64
        Seconds into the current cycle, in [0, cycle_periods).
    """

    def __init__(self, navmesh, count: int, robot: RobotSpec = LOCOBOT, settings: CrowdSettings = CrowdSettings()):
        if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
            raise CrowdError(f"Crowd count must be an int >= 0, got {count!r}")
        if not isinstance(robot, RobotSpec):
            raise CrowdError(f"Crowd robot must be a scenekit RobotSpec, got {type(robot).__name__}")
        if not isinstance(settings, CrowdSettings):
            raise CrowdError(f"Crowd settings must be CrowdSettings, got {type(settings).__name__}")
        for attr in ("sample_navigable", "shortest_path", "island_of", "islands"):
            if not hasattr(navmesh, attr):
                raise CrowdError(
                    f"Crowd navmesh must be a scenekit NavMesh (no {attr!r}), got {type(navmesh).__name__}"
                )
        self.navmesh = navmesh
        self.count = int(count)
        self.robot = robot
        self.settings = settings
        self.island = None
        self._set_paths([np.zeros((1, 3))] * self.count, np.ones(self.count))  # standing until reset
        self._ready = False
        self._history = None

    def __repr__(self) -> str:
        return f"Crowd(navmesh={getattr(self.navmesh, 'scene_name', '?')!r}, count={self.count}, robot={self.robot!r})"

    # ---------------------------------------------------------------- episode
    def reset(self, rng: np.random.Generator, agent_start, island: int | None = None, record: bool = False) -> None:
        """Draw this episode's pedestrians (module docstring) and put them at their starts.

        Parameters
        ----------
        rng : numpy.random.Generator
            Source of every draw (derive it from seed, scene and episode ids).
        agent_start : (3,) float
            The agent's start on the floor, meters, world frame.
        island : int or None
            Navmesh island to walk on; None = the island of ``agent_start``.
        record : bool
            Keep the positions of every step in :attr:`history`.

        Raises
        ------
        CrowdError
            ``rng`` is not a Generator, ``agent_start`` is malformed, not navigable (with
            ``island=None``), or ``island`` is not a valid id.
        """
        if not isinstance(rng, np.random.Generator):
            raise CrowdError(f"Crowd.reset: rng must be a numpy.random.Generator, got {type(rng).__name__}")
        try:
            start = np.asarray(agent_start, dtype=np.float64)
        except (TypeError, ValueError):
            start = None
        if start is None or start.shape != (3,) or not np.isfinite(start).all():
            raise CrowdError(
                f"Crowd.reset: agent_start must be a finite (3,) point on the floor "
                f"(x, y, z meters), got {agent_start!r}"
            )
        islands = len(self.navmesh.islands)
        if island is None:
            island = int(self.navmesh.island_of(start))
            if island < 0:
                raise CrowdError(
                    f"Crowd.reset: agent_start {start.tolist()} is not navigable in navmesh "
                    f"{getattr(self.navmesh, 'scene_name', '')!r}; snap it or pass island="
                )
        elif isinstance(island, bool) or not isinstance(island, (int, np.integer)) or not 0 <= island < islands:
            raise CrowdError(f"Crowd.reset: island must be an int in 0..{islands - 1} or None, got {island!r}")
        self.island = int(island)
        s = self.settings
        paths, factors, starts = [], np.empty(self.count), []
        for k in range(self.count):
            paths.append(self._draw_path(rng, start))
            factors[k] = rng.uniform(s.speed_factor_min, s.speed_factor_max)
            starts.append(self._draw_start(rng, paths[k], start))
        self._set_paths(paths, factors, starts)
        self._ready = True
        self._history = [self.positions.copy()] if record else None

    def _draw_path(self, rng: np.random.Generator, start: np.ndarray) -> np.ndarray:
        """(k, 3) path between two endpoints (module docstring, step 1)."""
        s = self.settings
        threshold = s.min_endpoint_distance
        best, best_length = None, -1.0
        farthest, farthest_gap = None, -1.0
        for _ in range(s.max_tries):
            a = self.navmesh.sample_navigable(rng, self.island)
            b = self.navmesh.sample_navigable(rng, self.island)
            gap_a, gap_b = math.hypot(*(a[:2] - start[:2])), math.hypot(*(b[:2] - start[:2]))
            for point, gap in ((a, gap_a), (b, gap_b)):
                if gap > farthest_gap:
                    farthest, farthest_gap = point, gap
            if min(gap_a, gap_b) < s.min_start_clearance:
                continue
            path = _clean_path(np.asarray(self.navmesh.shortest_path(a, b), dtype=np.float64))
            length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
            if length >= threshold:
                return path
            if length > best_length:
                best, best_length = path, length
            threshold = max(threshold * s.relax_factor, s.min_relaxed_distance)
        if best is not None:
            return best
        return farthest[None].copy()

    def _draw_start(self, rng: np.random.Generator, path: np.ndarray, start: np.ndarray):
        """(segment, fraction, direction) of the starting point on ``path`` (step 3)."""
        if self.settings.start_position == "endpoint" or len(path) < 2:
            return 0, 0.0, 1
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        cumulative = np.concatenate([[0.0], np.cumsum(seg)])
        for _ in range(_ALONG_PATH_DRAWS):
            arc = rng.uniform(0.0, cumulative[-1])
            direction = 1 if rng.random() < 0.5 else -1
            k = int(min(np.searchsorted(cumulative, arc, side="right") - 1, len(seg) - 1))
            fraction = (arc - cumulative[k]) / seg[k]
            point = path[k] + fraction * (path[k + 1] - path[k])
            if math.hypot(*(point[:2] - start[:2])) >= self.settings.min_start_clearance:
                return k, float(fraction), direction
        return 0, 0.0, 1

    def _set_paths(self, paths: list, factors: np.ndarray, starts: list | None = None) -> None:
        """Build the cycle tables (module docstring, Motion) and put each pedestrian at its start."""
        n = len(paths)
        self.paths = paths
        self.speed_factors = np.asarray(factors, dtype=np.float64)
        speed = self.robot.max_linear_speed * self.speed_factors
        omega = self.robot.max_angular_speed * self.speed_factors
        tables = [_cycle(p, v, w) for p, v, w in zip(paths, speed, omega)]
        self.cycle_periods = np.array(
            [t[-1, _T0] + t[-1, _DUR] if len(p) >= 2 else 1.0 for t, p in zip(tables, paths)], dtype=np.float64
        )
        sizes = np.array([len(t) for t in tables], dtype=np.int64)
        self._first = np.cumsum(sizes) - sizes  # (n,) first table row of each pedestrian
        self._last = self._first + sizes - 1
        self._table = np.concatenate(tables) if n else np.zeros((0, _COLUMNS))
        # one sorted time axis: pedestrian i's cycle is shifted by the periods before it
        self._offset = np.cumsum(self.cycle_periods) - self.cycle_periods
        self._search = self._table[:, _T0] + np.repeat(self._offset, sizes)
        self._actor_parts(n)
        self.phase = np.zeros(n)
        for i, (k, fraction, direction) in enumerate(starts or []):
            if len(paths[i]) >= 2:  # walk interval of segment k: 2k forward, 4(k_i-1)-2-2k backward
                m = 2 * k if direction > 0 else 4 * (len(paths[i]) - 1) - 2 - 2 * k
                row = tables[i][m]
                self.phase[i] = row[_T0] + (fraction if direction > 0 else 1.0 - fraction) * row[_DUR]
        self._evaluate()

    def _actor_parts(self, n: int) -> None:
        """Per-episode cylinder sizes of :meth:`actors`: ``HUMAN_PARTS`` of ``from_humans``, or one cylinder."""
        s = self.settings
        parts = np.asarray(HUMAN_PARTS, dtype=np.float64) if s.actor_shape == "human" else np.array([[0.0, 1.0, 1.0]])
        self._part_base = s.human_height * parts[:, 0]  # (p,) offset of each part above the floor
        self._part_height = np.tile(s.human_height * (parts[:, 1] - parts[:, 0]), n)  # (n p,)
        self._part_radius = np.tile(s.human_radius * parts[:, 2], n)

    # ------------------------------------------------------------------ motion
    def step(self, dt: float) -> None:
        """Advance every pedestrian by ``dt`` seconds (> 0) of ping-pong motion (module docstring)."""
        if not (
            isinstance(dt, (int, float, np.integer, np.floating))
            and not isinstance(dt, bool)
            and math.isfinite(dt)
            and dt > 0
        ):
            raise CrowdError(f"Crowd.step: dt must be a finite number > 0 (seconds), got {dt!r}")
        if not self._ready:
            raise CrowdError("Crowd.step: call reset(rng, agent_start) first")
        self.phase += dt
        np.remainder(self.phase, self.cycle_periods, out=self.phase)
        self._evaluate()
        if self._history is not None:
            self._history.append(self.positions.copy())

    def _evaluate(self) -> None:
        """Positions and headings at the current cycle phases (vectorized, no loop)."""
        row = np.searchsorted(self._search, self._offset + self.phase, side="right") - 1
        np.maximum(row, self._first, out=row)  # rounding at a cycle's ends stays in the cycle
        np.minimum(row, self._last, out=row)
        values = self._table[row]  # (n, _COLUMNS)
        tau = self.phase - values[:, _T0]
        np.minimum(tau, values[:, _DUR], out=tau)  # never past the interval's end
        np.maximum(tau, 0.0, out=tau)
        self.positions = values[:, _P0 : _P0 + 3] + values[:, _VEL : _VEL + 3] * tau[:, None]
        self._heading_terms = (values[:, _H0], values[:, _RATE], tau)  # headings on demand

    @property
    def headings(self) -> np.ndarray:
        """(n,) float64: current yaw about +z, radians in [-pi, pi), 0 = +x (computed on access)."""
        start, rate, tau = self._heading_terms
        return _wrap(start + rate * tau)

    # ----------------------------------------------------------------- outputs
    @property
    def endpoints(self) -> np.ndarray:
        """(n, 2, 3) float64: first and last waypoint of each path, meters."""
        if not self.count:
            return np.zeros((0, 2, 3))
        return np.stack([np.stack([p[0], p[-1]]) for p in self.paths])

    @property
    def history(self) -> np.ndarray | None:
        """(T + 1, n, 3) float64 positions since reset (``record=True``), else None."""
        return None if self._history is None else np.stack(self._history)

    def actors(self) -> ActorSet:
        """Standing humans at the current positions, for ``DepthSensor.render(..., actors=)``.

        ``settings.actor_shape`` "human": legs + torso + head cylinders within a
        ``human_height`` x ``human_radius`` envelope; "cylinder": one such cylinder each.
        Rigid (no walking animation) and rotation-free, so headings do not matter.
        """
        if not self._ready:
            raise CrowdError("Crowd.actors: call reset(rng, agent_start) first")
        xy, base = self.positions[:, :2], self.positions[:, 2]
        parts = len(self._part_base)
        if parts > 1:  # the from_humans layout, built from per-episode constants (3x cheaper)
            xy = np.repeat(xy, parts, axis=0)
            base = (base[:, None] + self._part_base).ravel()
        # positions come from the crowd's own finite tables, sizes from the checked settings
        return ActorSet.unchecked(
            cylinder_xy=xy, cylinder_base_z=base, cylinder_height=self._part_height, cylinder_radius=self._part_radius
        )

    def collision_checker(self, backend: str = "analytic") -> PedestrianCollisions:
        """A :class:`~crowd.collision.PedestrianCollisions` for the crowd's robot, sized to ``count``.

        The agent body is ``robot.radius`` x ``robot.height`` (meters) and it collides within
        ``settings.collision_distance`` (the paper's 0.3 m, center to center) of a pedestrian;
        the pedestrian body radius is their difference (0.12 m for LoCoBot).
        """
        checker = PedestrianCollisions.for_robot(self.robot, self.settings.collision_distance, backend)
        checker.reset(self.count)
        return checker
