"""ORCA pedestrians as the iGibson 2021 challenge ran them (``SocialNavRandomTask``), on pyrvo (RVO2).

World frame: right-handed, z up, meters, seconds, radians; positions are points on the floor.

Per episode (:meth:`OrcaCrowd.reset`), all draws from the episode's ``rng`` in this order
-----------------------------------------------------------------------------------------
1. Starts, pedestrian by pedestrian: up to ``max_tries`` navigable points of the agent's island
   (``NavMesh.sample_navigable``) until one is at least ``start_clearance`` from the agent's
   start, ``2 radius`` from every earlier pedestrian and ``radius`` from the static scene
   (iGibson redraws until ``orca_radius`` from the robot and the others; the scene clearance is
   ours: the scene's walls are ORCA obstacles here, see below); else the try farthest from
   violating them.
2. One goal seed per pedestrian (``rng.integers``): pedestrian i's goals come from its own stream,
   so a second run of the episode (the STL oracle) draws the same goal sequence, as iGibson's
   pre-sampled ``target_pos`` lists do.
3. Each pedestrian's first goal: a navigable point of the island, uniform; its waypoints are the
   navmesh shortest path to it, first point dropped (iGibson ``sample_new_target_pos`` and
   ``shortest_path_to_waypoints``; our paths are string-pulled, so already without collinear points).

Motion (:meth:`OrcaCrowd.step`, iGibson's ``step``)
---------------------------------------------------
- A pedestrian without waypoints, or stopped for ``stop_steps`` (20) steps in a row, gets a new goal.
- Preferred velocity: towards its next waypoint at ``max_speed`` (the robot's 0.5 m/s); it faces
  that way (its yaw).
- One RVO2 step of ``dt`` (neighbor distance 5 m, time horizons 2 s, iGibson's); each pedestrian
  an agent of ``radius``, the robot (``avoid_robot``) an agent of its own radius at its position
  and velocity: pedestrians do their half of avoiding it, and do not yield.
- Back-off (iGibson's ``detect_backoff``): a pedestrian whose new motion points more than
  ``backoff_angle_deg`` (135) from its yaw stops, and so does every pedestrian within
  ``neighbor_stop_radius`` (1 m) of it: they stay where they were (in RVO2 too) and count a stop.
  Beyond iGibson: a pedestrian that moved less than ``stall_distance`` (1 mm) counts a stop as
  well, so one wedged in a gap it cannot pass gets a new goal instead of standing there forever;
  and one whose new position would be within ``2 radius`` of a stopped one stops too (repeated
  until none is), so stops never make pedestrians overlap (iGibson's did: by up to 14% of their
  spacing over 100 s with 6-8 pedestrians in a 8 x 6 m room).
- A waypoint within ``goal_threshold`` (0.3 m) is reached and dropped.

The static scene: RVO2 polygons, one per rectangle of the obstacle boxes the caller passes (the
environment's collision proxy: walls and furniture together, as one scene mesh has no object
labels; iGibson passes furniture only and relies on its eroded map for walls). ORCA keeps each
pedestrian's centre ``radius`` from them and ``2 radius`` from the others, within the limits of
its linear programs (tests/crowd/test_orca.py measures it over long rollouts). ``radius`` is 0.3 m,
not iGibson's 0.5: with the walls as obstacles a 0.5 m pedestrian cannot pass the procedural
apartments' 0.8-1.0 m doors.

The STL oracle (:meth:`OrcaCrowd.oracle_steps`): iGibson's ``orca_timesteps``: the same episode run
again with the robot replaced by an ORCA agent (of the robot's radius: iGibson's has the
pedestrians' and a success radius larger than it, 0.36 m) that follows the shortest path to the
goal at the pedestrians' speed; the index (0-based) of the step after which it is within the success radius,
or None when it does not get there in ``max_steps``.

Same rng state, same robot motion -> the same trajectories, bit for bit (RVO2 computes in float32
but deterministically).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from crowd.collision import CrowdError
from crowd.pedestrians import Crowd, CrowdSettings
from scenekit.robot import LOCOBOT, RobotSpec
from scenekit.settings import check_int, check_real, checked_keys

__all__ = ["OrcaCrowd", "OrcaSettings", "PEDESTRIAN_MODELS", "rectangle_clearance"]

#: ``--pedestrian-model`` values: the paper's back-and-forth walkers, or ORCA as the challenge ran it.
PEDESTRIAN_MODELS = ("paper", "orca")
_PARKED = (1.0e6, 1.0e6)  # m: where an agent not in use waits, far beyond every neighbor distance


@dataclass(frozen=True)
class OrcaSettings:
    """ORCA pedestrians (module docstring); defaults from iGibson's ``SocialNavRandomTask``.

    Attributes
    ----------
    radius : float
        ORCA radius of a pedestrian, m, (0, 2]; 0.3 (iGibson 0.5, module docstring).
    max_speed : float or None
        m/s, (0, 5]; None = the robot's ``max_linear_speed`` (iGibson: the same as the robot, 0.5).
    neighbor_distance : float
        Other agents considered within this distance, m, (0, 100]; 5.0.
    time_horizon, time_horizon_obstacles : float
        ORCA's horizons for agents and for the static scene, s, (0, 100]; 2.0 each.
    goal_threshold : float
        A waypoint closer than this is reached, m, (0, 10]; 0.3.
    stop_steps : int
        Steps stopped in a row before a new goal, 1..10000; 20 (2 s).
    neighbor_stop_radius : float
        Pedestrians this close to one backing off stop too, m, [0, 100]; 1.0.
    backoff_angle_deg : float
        A motion this far from the pedestrian's yaw is backing off, degrees, (0, 180]; 135.
    stall_distance : float
        Moving less than this in a step counts as stopped (ours), m, [0, 1]; 0.001.
    start_clearance : float
        Starts at least this far from the agent's start, m, [0, 100]; 0.5 (iGibson's orca_radius).
    avoid_robot : bool
        The robot is an ORCA agent the pedestrians avoid (not yielding); True (iGibson).
    max_tries : int
        Start draws per pedestrian, 1..100000; 100.
    """

    radius: float = 0.3
    max_speed: float | None = None
    neighbor_distance: float = 5.0
    time_horizon: float = 2.0
    time_horizon_obstacles: float = 2.0
    goal_threshold: float = 0.3
    stop_steps: int = 20
    neighbor_stop_radius: float = 1.0
    backoff_angle_deg: float = 135.0
    stall_distance: float = 0.001
    start_clearance: float = 0.5
    avoid_robot: bool = True
    max_tries: int = 100

    def __post_init__(self):
        for name, low, high, low_open in (
            ("radius", 0.0, 2.0, True),
            ("neighbor_distance", 0.0, 100.0, True),
            ("time_horizon", 0.0, 100.0, True),
            ("time_horizon_obstacles", 0.0, 100.0, True),
            ("goal_threshold", 0.0, 10.0, True),
            ("neighbor_stop_radius", 0.0, 100.0, False),
            ("backoff_angle_deg", 0.0, 180.0, True),
            ("stall_distance", 0.0, 1.0, False),
            ("start_clearance", 0.0, 100.0, False),
        ):
            value = check_real("OrcaSettings", name, getattr(self, name), low, high, CrowdError, low_open=low_open)
            object.__setattr__(self, name, value)
        if self.max_speed is not None:
            speed = check_real("OrcaSettings", "max_speed", self.max_speed, 0.0, 5.0, CrowdError, low_open=True)
            object.__setattr__(self, "max_speed", speed)
        for name, low, high in (("stop_steps", 1, 10_000), ("max_tries", 1, 100_000)):
            check_int("OrcaSettings", name, getattr(self, name), low, high, CrowdError)
        if not isinstance(self.avoid_robot, bool):
            raise CrowdError(f"OrcaSettings.avoid_robot must be True or False, got {self.avoid_robot!r}")

    @classmethod
    def from_dict(cls, values: dict) -> "OrcaSettings":
        """Settings from a mapping (YAML); unknown keys raise CrowdError listing the valid ones."""
        return cls(**checked_keys(values, cls, CrowdError))

    def to_dict(self) -> dict:
        return asdict(self)


def rectangle_clearance(points, rectangles) -> np.ndarray:
    """(n,) float64: 2-D distance from each point (n, 2+) to the nearest rectangle (k, 4) (x0, y0, x1,
    y1), meters; 0 inside one, inf without rectangles."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, np.shape(points)[-1])[:, :2]
    r = np.asarray(rectangles, dtype=np.float64).reshape(-1, 4)
    if not len(r):
        return np.full(len(p), math.inf)
    dx = np.maximum(np.maximum(r[None, :, 0] - p[:, None, 0], p[:, None, 0] - r[None, :, 2]), 0.0)
    dy = np.maximum(np.maximum(r[None, :, 1] - p[:, None, 1], p[:, None, 1] - r[None, :, 3]), 0.0)
    return np.hypot(dx, dy).min(axis=1)


class _Run:
    """The state of one run of the episode's pedestrians (the real one, or the oracle's)."""

    def __init__(self, starts: np.ndarray, seeds: np.ndarray):
        self.xy = starts[:, :2].copy()
        self.z = starts[:, 2].copy()
        self.rngs = [np.random.default_rng(int(seed)) for seed in seeds]
        self.waypoints: list[list] = [[] for _ in range(len(starts))]
        self.stopped = np.zeros(len(starts), dtype=np.int64)
        self.yaw = np.zeros(len(starts))
        self.robot = None  # the robot's RVO2 agent (None when the pedestrians ignore it)
        self.agents: list[int] = []
        self.robot_z = 0.0  # the oracle's: its floor height and waypoints
        self.robot_waypoints: list = []


class OrcaCrowd(Crowd):
    """Pedestrians steered by ORCA among each other, the static scene and the robot (module docstring).

    Parameters
    ----------
    navmesh : scenekit.navmesh.NavMesh
    count : int
        Pedestrians, >= 0.
    robot : RobotSpec
        Its radius is the robot's ORCA radius, its ``max_linear_speed`` the pedestrians' default speed.
    settings : CrowdSettings
        How they are drawn (``actors``) and the collision rule (``collision_checker``), as :class:`Crowd`.
    orca : OrcaSettings

    Drawing (:meth:`actors`), collision checks (:meth:`collision_checker`) and ``positions`` /
    ``count`` / ``navmesh`` are :class:`Crowd`'s.
    """

    def __init__(
        self,
        navmesh,
        count: int,
        robot: RobotSpec = LOCOBOT,
        settings: CrowdSettings = CrowdSettings(),
        orca: OrcaSettings = OrcaSettings(),
    ):
        super().__init__(navmesh, count, robot, settings)
        if not isinstance(orca, OrcaSettings):
            raise CrowdError(f"OrcaCrowd orca settings must be OrcaSettings, got {type(orca).__name__}")
        try:
            import pyrvo
        except ImportError:
            raise CrowdError("pedestrian model 'orca' needs pyrvo (RVO2): pip install 'dynnav[orca]'") from None
        self._pyrvo = pyrvo
        self.orca = orca
        self.max_speed = float(robot.max_linear_speed if orca.max_speed is None else orca.max_speed)
        self._sims: dict = {}  # id(obstacles) -> (obstacles, RVOSimulator)
        self._floor: dict = {}  # island -> (z grid of the island, nearest-cell fill)

    # ---------------------------------------------------------------- episode
    def reset(self, rng: np.random.Generator, agent_start, island: int | None = None, obstacles=None, record=False):
        """Draw this episode's pedestrians (module docstring, steps 1-3).

        Parameters
        ----------
        rng : numpy.random.Generator
        agent_start : (3,) float, the agent's start on the floor, meters.
        island : int or None, the island (None: the agent start's).
        obstacles : (k, 4) float64 or None
            The static scene's rectangles (x0, y0, x1, y1), meters (``CollisionProxy.rectangles``);
            kept by reference: pass the same array for the same scene so its RVO2 obstacles are reused.
        record : bool, keep every step's positions in :attr:`history`.
        """
        if not isinstance(rng, np.random.Generator):
            raise CrowdError(f"OrcaCrowd.reset: rng must be a numpy.random.Generator, got {type(rng).__name__}")
        start = np.asarray(agent_start, dtype=np.float64)
        if start.shape != (3,) or not np.isfinite(start).all():
            raise CrowdError(f"OrcaCrowd.reset: agent_start must be a finite (3,) point, got {agent_start!r}")
        self.island = int(self.navmesh.island_of(start)) if island is None else int(island)
        if self.island < 0:
            raise CrowdError(f"OrcaCrowd.reset: agent_start {start.tolist()} is not navigable; pass island=")
        self.obstacles = np.zeros((0, 4)) if obstacles is None else obstacles
        self._sim = self._simulator(self.obstacles)
        starts = self._draw_starts(rng, start)
        self._starts, self._agent_start = starts, start.copy()
        self._seeds = rng.integers(2**63, size=self.count)
        self._run = self._begin(_Run(starts, self._seeds), robot_xy=start[:2])
        self.speed_factors = np.ones(self.count)
        self._ready = True
        self._publish()
        self._history = [self.positions.copy()] if record else None

    def _draw_starts(self, rng, start) -> np.ndarray:
        o = self.orca
        out = np.zeros((self.count, 3))
        for k in range(self.count):
            best, best_margin = None, -math.inf
            for _ in range(o.max_tries):
                point = self.navmesh.sample_navigable(rng, self.island)
                margin = min(
                    math.hypot(point[0] - start[0], point[1] - start[1]) - o.start_clearance,
                    float(rectangle_clearance(point[None], self.obstacles)[0]) - o.radius,
                    *(math.hypot(*(point[:2] - out[j, :2])) - 2 * o.radius for j in range(k)),
                )
                if margin > best_margin:
                    best, best_margin = point, margin
                if margin >= 0:
                    break
            out[k] = best
        return out

    def _simulator(self, obstacles):
        key = id(obstacles)
        entry = self._sims.get(key)
        if entry is None or entry[0] is not obstacles:
            o = self.orca
            sim = self._pyrvo.RVOSimulator(
                0.1, o.neighbor_distance, max(self.count, 1), o.time_horizon, o.time_horizon_obstacles,
                o.radius, self.max_speed,
            )  # fmt: skip
            for x0, y0, x1, y1 in np.asarray(obstacles, dtype=np.float64).reshape(-1, 4).tolist():
                sim.add_obstacle([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])  # counter-clockwise: a solid box
            sim.process_obstacles()
            # the agents, once: 0 the robot, then the pedestrians. Never cleared: pyrvo's clear_agents
            # leaves RVO2's agent k-d tree pointing at the deleted agents (a use after free); every run
            # sets every agent's position and velocities instead
            sim.add_agent(
                _PARKED, o.neighbor_distance, max(self.count, 1), o.time_horizon, o.time_horizon_obstacles,
                self.robot.radius, self.max_speed,
            )  # fmt: skip
            for k in range(self.count):
                sim.add_agent((_PARKED[0] + 10.0 * (k + 1), _PARKED[1]))
            entry = self._sims[key] = (obstacles, sim)
            while len(self._sims) > 8:
                self._sims.pop(next(iter(self._sims)))
        return entry[1]

    def _begin(self, run: _Run, robot_xy, oracle_goal=None) -> _Run:
        """Put ``run``'s pedestrians (and the robot's agent) into the simulator, first goals drawn."""
        sim, o = self._sim, self.orca
        # the robot's agent (the oracle's too: of the robot's radius, it gets wherever the robot can), or
        # parked far beyond every neighbor distance when the pedestrians ignore the robot
        run.robot = 0 if (o.avoid_robot or oracle_goal is not None) else None
        robot = (float(robot_xy[0]), float(robot_xy[1])) if run.robot is not None else _PARKED
        run.agents = list(range(1, self.count + 1))
        for agent, position in zip([0, *run.agents], [robot, *map(tuple, run.xy.tolist())]):
            sim.set_agent_position(agent, position)
            sim.set_agent_velocity(agent, (0.0, 0.0))
            sim.set_agent_pref_velocity(agent, (0.0, 0.0))
        for i in range(self.count):
            run.waypoints[i] = self._new_waypoints(run, i)
        if oracle_goal is not None:
            start = np.array([robot_xy[0], robot_xy[1], run.robot_z])
            run.robot_waypoints = [p[:2] for p in np.asarray(self.navmesh.shortest_path(start, oracle_goal))[1:]]
        return run

    def _new_waypoints(self, run: _Run, i: int) -> list:
        start = np.array([run.xy[i, 0], run.xy[i, 1], run.z[i]])
        if self.navmesh.island_of(start) != self.island:
            start = self.navmesh.snap(start)
        for _ in range(100):
            goal = self.navmesh.sample_navigable(run.rngs[i], self.island)
            path = np.asarray(self.navmesh.shortest_path(start, goal))
            if len(path) > 1:
                return [p for p in path[1:, :2]]
        return []

    # ------------------------------------------------------------------ motion
    def step(self, dt: float, robot_xy=None, robot_velocity=(0.0, 0.0)) -> None:
        """Advance every pedestrian by ``dt`` s (module docstring, Motion).

        robot_xy : (2,) float or None, the robot's position now (None: where it was at reset);
        robot_velocity : (2,) float, its world-frame velocity, m/s (what ORCA expects of it).
        """
        if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0):
            raise CrowdError(f"OrcaCrowd.step: dt must be a finite number > 0 (seconds), got {dt!r}")
        if not self._ready:
            raise CrowdError("OrcaCrowd.step: call reset(rng, agent_start) first")
        self._advance(self._run, dt, robot_xy, robot_velocity)
        self._publish()
        if self._history is not None:
            self._history.append(self.positions.copy())

    def _advance(self, run: _Run, dt: float, robot_xy, robot_velocity, robot_preferred=None) -> None:
        sim, o = self._sim, self.orca
        sim.set_time_step(float(dt))
        if run.robot is not None:
            if robot_xy is not None:
                sim.set_agent_position(run.robot, (float(robot_xy[0]), float(robot_xy[1])))
            velocity = (float(robot_velocity[0]), float(robot_velocity[1]))
            sim.set_agent_velocity(run.robot, velocity)
            sim.set_agent_pref_velocity(run.robot, velocity if robot_preferred is None else robot_preferred)
        for i, agent in enumerate(run.agents):
            if not run.waypoints[i] or run.stopped[i] >= o.stop_steps:
                run.waypoints[i] = self._new_waypoints(run, i)
                run.stopped[i] = 0
            if not run.waypoints[i]:
                sim.set_agent_pref_velocity(agent, (0.0, 0.0))
                continue
            dx, dy = run.waypoints[i][0][0] - run.xy[i, 0], run.waypoints[i][0][1] - run.xy[i, 1]
            run.yaw[i] = math.atan2(dy, dx)
            norm = math.hypot(dx, dy)
            scale = self.max_speed / norm if norm > 0 else 0.0
            sim.set_agent_pref_velocity(agent, (dx * scale, dy * scale))
        sim.do_step()
        new = np.array([sim.get_agent_position(agent).to_tuple() for agent in run.agents]).reshape(-1, 2)
        stop = np.zeros(self.count, dtype=bool)
        limit = math.radians(o.backoff_angle_deg)
        for i in range(self.count):
            mx, my = new[i, 0] - run.xy[i, 0], new[i, 1] - run.xy[i, 1]
            moved = math.hypot(mx, my)
            if moved > 0:
                cosine = (math.cos(run.yaw[i]) * mx + math.sin(run.yaw[i]) * my) / moved
                if math.acos(min(max(cosine, -1.0), 1.0)) >= limit:
                    near = np.hypot(*(run.xy - run.xy[i]).T) <= o.neighbor_stop_radius
                    stop |= near
            if moved < o.stall_distance:
                stop[i] = True
        # ours: one that would end within 2 radius of a stopped one stops too (until none does), so the
        # stops never make pedestrians overlap (iGibson's did, by up to 14% of their spacing)
        spacing = 2.0 * o.radius * (1.0 - 1e-6)
        while stop.any() and not stop.all():
            end = np.where(stop[:, None], run.xy, new)
            gaps = np.hypot(*(end[~stop][:, None] - end[stop][None]).transpose(2, 0, 1))
            crowded = (gaps < spacing).any(axis=1)
            if not crowded.any():
                break
            stop[np.flatnonzero(~stop)[crowded]] = True
        for i, agent in enumerate(run.agents):
            if stop[i]:
                run.stopped[i] += 1
                sim.set_agent_position(agent, (float(run.xy[i, 0]), float(run.xy[i, 1])))
                sim.set_agent_velocity(agent, (0.0, 0.0))
            else:
                run.stopped[i] = 0
                run.xy[i] = new[i]
                if run.waypoints[i] and math.hypot(*(run.waypoints[i][0] - run.xy[i])) <= o.goal_threshold:
                    run.waypoints[i].pop(0)
        run.z = self._floor_z(run.xy)

    def _publish(self) -> None:
        run = self._run
        self.positions = np.column_stack([run.xy, run.z]) if self.count else np.zeros((0, 3))

    @property
    def headings(self) -> np.ndarray:
        """(n,) float64: each pedestrian's yaw (towards its next waypoint), radians."""
        return self._run.yaw.copy()

    # ------------------------------------------------------------------ the STL oracle
    def oracle_steps(self, goal, success_radius: float, max_steps: int, dt: float) -> int | None:
        """iGibson's ``orca_timesteps`` of this episode (module docstring); the real run is untouched.

        goal : (3,) float, the episode's goal on the floor; success_radius : m; max_steps : int; dt : s.
        """
        if not self._ready:
            raise CrowdError("OrcaCrowd.oracle_steps: call reset(rng, agent_start) first")
        goal = np.asarray(goal, dtype=np.float64)
        saved, sim = self._run, self._sim
        state = [
            (sim.get_agent_position(a).to_tuple(), sim.get_agent_velocity(a).to_tuple(),
             sim.get_agent_pref_velocity(a).to_tuple())
            for a in range(self.count + 1)
        ]  # fmt: skip
        start = self._agent_start
        oracle = _Run(self._starts, self._seeds)
        oracle.robot_z = start[2]
        self._begin(oracle, start[:2], oracle_goal=goal)
        robot = np.array(start[:2], dtype=np.float64)
        answer = None
        try:
            for step in range(int(max_steps)):
                preferred = (0.0, 0.0)
                if oracle.robot_waypoints:
                    dx, dy = oracle.robot_waypoints[0] - robot
                    norm = math.hypot(dx, dy)
                    if norm > 0:
                        preferred = (dx / norm * self.max_speed, dy / norm * self.max_speed)
                self._advance(oracle, dt, None, self._sim.get_agent_velocity(oracle.robot).to_tuple(), preferred)
                robot = np.array(self._sim.get_agent_position(oracle.robot).to_tuple())
                waypoints = oracle.robot_waypoints
                if len(waypoints) > 1 and math.hypot(*(waypoints[0] - robot)) <= self.orca.goal_threshold:
                    waypoints.pop(0)  # the last one, the goal, is walked to
                if math.hypot(goal[0] - robot[0], goal[1] - robot[1]) <= success_radius:
                    answer = step
                    break
        finally:
            self._run = saved
            for agent, (position, velocity, preferred) in enumerate(state):  # the real run's agents back
                sim.set_agent_position(agent, position)
                sim.set_agent_velocity(agent, velocity)
                sim.set_agent_pref_velocity(agent, preferred)
        return answer

    # ------------------------------------------------------------------ floor heights
    def _floor_z(self, xy) -> np.ndarray:
        """(n,) floor height under each (x, y): the island's nearest cell's, meters."""
        grid = self._floor.get(self.island)
        nav = self.navmesh
        if grid is None:
            from scipy import ndimage

            ny, nx = nav.shape
            cells = nav.cell_island == self.island
            z = np.full((ny, nx), np.nan)
            z[nav.cell_j[cells], nav.cell_i[cells]] = nav.cell_z[cells]
            _, (jj, ii) = ndimage.distance_transform_edt(np.isnan(z), return_indices=True)
            grid = self._floor[self.island] = z[jj, ii]
        i = np.clip(np.floor((xy[:, 0] - nav.origin[0]) / nav.cell_size).astype(np.int64), 0, grid.shape[1] - 1)
        j = np.clip(np.floor((xy[:, 1] - nav.origin[1]) / nav.cell_size).astype(np.int64), 0, grid.shape[0] - 1)
        return grid[j, i]
