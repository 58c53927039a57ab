"""Navigation tasks: reward, success, episode end and per-episode metrics (the paper's definitions).

A task sees only what the environment measured in a step (:class:`StepFacts`) and answers with the
reward and whether the episode ended (:class:`StepOutcome`); it owns no simulator state, so a new
task subclasses :class:`NavTask` and adds its own facts and metrics (:class:`InteractiveNavTask`:
pushed objects, Effort Efficiency, INS).

Reward (paper, "Reward Function")::

    r = -delta_geodesic - slack_penalty - backward_penalty * I_back - collision_penalty * I_col
        + success_reward * I_success        (0.002, 0.02, 0.02, 10.0)

``delta_geodesic`` is the change of the geodesic distance to the goal (meters) since the previous
step; I_back: the agent drove backwards (linear action < 0, not on a stop step); I_col: it hit the
static scene (its motion was cut short, :mod:`policies.envs.world`); I_success below.

Episode end
-----------
==========================  ==========  ===================================================
``termination``             kind        when
==========================  ==========  ===================================================
``"success"``               terminated  stop called with the goal within ``success_radius``
                                        (0.2 m, horizontal euclidean distance, the distance
                                        the agent observes)
``"stopped_far"``           terminated  stop called farther away (a failure)
``"pedestrian_collision"``  terminated  a pedestrian within the collision distance (0.3 m,
                                        2-D center distance; SocialNav, and PointNav with
                                        dynamic obstacle augmentation), when
                                        ``end_on_pedestrian_collision``
``"timeout"``               truncated   ``max_steps`` (500) steps without any of the above
==========================  ==========  ===================================================

Metrics (:meth:`NavTask.metrics`, floats, at the episode end)
------------------------------------------------------------
``success`` (0/1), ``spl`` = S * l / max(l, p) (l: the episode's geodesic distance, p: the path
actually travelled), ``distance_to_goal`` (geodesic, m, at the end), ``path_length`` (m),
``geodesic_distance`` (l, m), ``collisions`` (steps with I_col), ``steps``, ``timeout`` and
``stopped_far`` (0/1). With pedestrians in the episode also ``pedestrian_collisions`` (steps
with a collision; at most 1 when they end the episode), ``min_pedestrian_distance`` (m, 2-D
center distance over the episode) and ``psc`` = 1 - (steps with a pedestrian within
``personal_space`` = 0.5 m) / ``max_steps`` (iGibson 2021).

InteractiveNav adds iGibson's (2021, ``InteractiveNavRandomTask``) metrics, computed by the pure
functions :func:`kinematic_disturbance`, :func:`dynamic_disturbance`, :func:`effort_efficiency` and
:func:`interactive_navigation_score`, with M = the robot's mass (``RobotSpec.mass``, LoCoBot 2.4 kg),
p = ``path_length``, T the
steps and g = 9.8 m/s^2:

- ``kinematic_disturbance`` = M p / (M p + sum_i m_i d_i), d_i the 2-D distance object i moved over
  the episode (the sum of its per-step displacements), m_i its mass (1 when nothing moved at all,
  where iGibson divides 0 by 0);
- ``dynamic_disturbance`` = T M g / (T M g + sum_t F_t), F_t the agent-object contact force of step
  t (N, :mod:`policies.envs.push_world`);
- ``effort_efficiency`` = the mean of the two; ``ins`` = 0.5 SPL + 0.5 effort_efficiency;
- ``objects`` (placed in the episode), ``object_mass_displacement`` (sum_i m_i d_i, kg m),
  ``contact_force_sum`` (sum_t F_t, N) and ``contact_steps`` (steps touching an object).

Reward, success and episode end are PointNav's (the paper trained with the PointNav reward only);
pushing an object is no collision (I_col counts the static scene only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from scenekit.robot import LOCOBOT, RobotSpec
from scenekit.settings import check_int, check_real, checked_keys

__all__ = [
    "TaskError",
    "TaskSettings",
    "StepFacts",
    "StepOutcome",
    "NavTask",
    "PointNavTask",
    "SocialNavTask",
    "InteractiveNavTask",
    "TASKS",
    "TERMINATIONS",
    "make_task",
    "kinematic_disturbance",
    "dynamic_disturbance",
    "effort_efficiency",
    "interactive_navigation_score",
]

TERMINATIONS = ("success", "stopped_far", "pedestrian_collision", "timeout")
#: kg: the LoCoBot's main body (its Kobuki base link in the public LoCoBot / Kobuki URDFs, "2.4/2.6 kg
#: for small/big battery pack"). iGibson's metric reads the mass of one link of its LoCoBot URDF
#: m/s^2 in the dynamic disturbance (iGibson's 9.8).
GRAVITY = 9.8


class TaskError(ValueError):
    """Bad task settings or name; the message lists the valid choices."""


@dataclass(frozen=True)
class TaskSettings:
    """Reward weights and episode limits (defaults: the paper).

    Attributes
    ----------
    success_radius : float
        Goal radius for success, meters, (0, 10]; 0.2.
    max_steps : int
        Steps before a time-out, >= 1; 500.
    slack_penalty : float
        w1, paid every step, >= 0; 0.002.
    backward_penalty : float
        w2 for I_back, >= 0; 0.02.
    collision_penalty : float
        w2 for I_col, >= 0; 0.02.
    success_reward : float
        w3, >= 0; 10.0.
    personal_space : float
        PSC radius (2-D center distance to a pedestrian), meters, (0, 10]; 0.5.
    end_on_pedestrian_collision : bool
        A pedestrian collision ends the episode as a failure; True (the paper).
    """

    success_radius: float = 0.2
    max_steps: int = 500
    slack_penalty: float = 0.002
    backward_penalty: float = 0.02
    collision_penalty: float = 0.02
    success_reward: float = 10.0
    personal_space: float = 0.5
    end_on_pedestrian_collision: bool = True

    def __post_init__(self):
        for name in ("success_radius", "personal_space"):
            _number(self, name, 0.0, 10.0, low_open=True)
        for name in ("slack_penalty", "backward_penalty", "collision_penalty", "success_reward"):
            _number(self, name, 0.0, 1e6)
        check_int("TaskSettings", "max_steps", self.max_steps, 1, 10**9, TaskError)
        if not isinstance(self.end_on_pedestrian_collision, bool):
            raise TaskError(
                f"TaskSettings.end_on_pedestrian_collision must be True or False, "
                f"got {self.end_on_pedestrian_collision!r}"
            )

    @classmethod
    def from_dict(cls, values: dict) -> "TaskSettings":
        """Settings from a mapping; unknown keys raise TaskError listing the valid ones."""
        return cls(**checked_keys(values, cls, TaskError))


def _number(settings, name: str, low: float, high: float, low_open: bool = False) -> None:
    value = check_real("TaskSettings", name, getattr(settings, name), low, high, TaskError, low_open=low_open)
    object.__setattr__(settings, name, value)


class StepFacts(NamedTuple):
    """What the environment measured in one step (a NamedTuple: built every step, so cheap).

    Attributes
    ----------
    stopped : bool
        The action was a stop (both magnitudes below 10% of their maxima).
    backward : bool
        The agent drove backwards (linear action < 0, not a stop).
    collided : bool
        The motion was cut short by the static scene.
    geodesic : float
        Geodesic distance to the goal after the step, meters.
    euclidean : float
        Horizontal distance to the goal after the step, meters.
    travelled : float
        Distance moved in this step, meters.
    pedestrian_collided : bool
        A pedestrian is within the collision distance after the step.
    pedestrian_distance : float
        Smallest 2-D center distance to a pedestrian, meters; inf without pedestrians.
    object_displacement : float
        InteractiveNav: ``sum_i mass_i * |delta xy_i|`` of the objects in this step, kg m; 0 otherwise.
    contact_force : float
        InteractiveNav: the agent-object contact force of this step, N; 0 otherwise.
    """

    stopped: bool
    backward: bool
    collided: bool
    geodesic: float
    euclidean: float
    travelled: float
    pedestrian_collided: bool = False
    pedestrian_distance: float = math.inf
    object_displacement: float = 0.0
    contact_force: float = 0.0


class StepOutcome(NamedTuple):
    """The task's answer to one step: reward, end flags and, at the end, why (one of TERMINATIONS)."""

    reward: float
    terminated: bool
    truncated: bool
    termination: str | None
    success: bool


class NavTask:
    """PointGoal navigation (module docstring); the base of every task.

    Parameters
    ----------
    settings : TaskSettings

    Usage: :meth:`begin` at reset, :meth:`step` every step, :meth:`metrics` at the end.
    """

    name = "pointnav"
    #: Pedestrians when the environment config leaves the count unset (PointNav evaluation: none).
    default_pedestrians = 0
    #: The episode has movable objects the agent pushes (the environment places and simulates them).
    movable_objects = False

    def __init__(self, settings: TaskSettings = TaskSettings(), robot: RobotSpec = LOCOBOT):
        if not isinstance(settings, TaskSettings):
            raise TaskError(f"task settings must be TaskSettings, got {type(settings).__name__}")
        if not isinstance(robot, RobotSpec):
            raise TaskError(f"task robot must be a scenekit.robot.RobotSpec, got {type(robot).__name__}")
        self.settings, self.robot = settings, robot
        self.begin(1.0, 1.0, 0)

    def begin(self, geodesic: float, episode_geodesic: float, pedestrians: int, objects: int = 0) -> None:
        """Start an episode.

        geodesic : float, geodesic distance start -> goal (m) from the distance field the env uses
            per step (the reward's reference).
        episode_geodesic : float, the episode's shortest-path length l (m) for SPL; NaN/inf: ``geodesic``.
        pedestrians : int, pedestrians in this episode.
        objects : int, movable objects in this episode (InteractiveNav).
        """
        self._previous = float(geodesic)
        self._shortest = float(episode_geodesic) if math.isfinite(episode_geodesic) else float(geodesic)
        self._pedestrians = int(pedestrians)
        self._objects = int(objects)
        self._steps = 0
        self._collisions = 0
        self._path = 0.0
        self._ped_collisions = 0
        self._ped_close = 0
        self._ped_min = math.inf
        self._ended: str | None = None

    def step(self, facts: StepFacts) -> StepOutcome:
        """Reward and episode end for one step (module docstring)."""
        s = self.settings
        if self._ended is not None:
            raise TaskError(f"{self.name}: step after the episode ended ({self._ended}); begin a new one")
        self._steps += 1
        self._path += facts.travelled
        self._collisions += bool(facts.collided)
        if self._pedestrians:
            self._ped_collisions += bool(facts.pedestrian_collided)
            self._ped_close += facts.pedestrian_distance < s.personal_space
            self._ped_min = min(self._ped_min, facts.pedestrian_distance)
        success = bool(facts.stopped and facts.euclidean < s.success_radius)
        reward = (
            self._previous
            - facts.geodesic
            - s.slack_penalty
            - s.backward_penalty * bool(facts.backward)
            - s.collision_penalty * bool(facts.collided)
            + s.success_reward * success
        )
        self._previous = facts.geodesic
        self._geodesic = facts.geodesic
        termination = None
        if facts.stopped:
            termination = "success" if success else "stopped_far"
        elif facts.pedestrian_collided and s.end_on_pedestrian_collision:
            termination = "pedestrian_collision"
        elif self._steps >= s.max_steps:
            termination = "timeout"
        self._ended = termination
        return StepOutcome(
            float(reward),
            termination is not None and termination != "timeout",
            termination == "timeout",
            termination,
            success,
        )

    @property
    def steps(self) -> int:
        """Steps taken in this episode."""
        return self._steps

    def metrics(self) -> dict[str, float]:
        """Per-episode metrics (module docstring), floats; valid once the episode has ended."""
        success = float(self._ended == "success")
        path, shortest = self._path, self._shortest
        out = {
            "success": success,
            "spl": success * shortest / max(shortest, path) if shortest > 0 else success,
            "distance_to_goal": float(getattr(self, "_geodesic", self._previous)),
            "path_length": path,
            "geodesic_distance": shortest,
            "collisions": float(self._collisions),
            "steps": float(self._steps),
            "timeout": float(self._ended == "timeout"),
            "stopped_far": float(self._ended == "stopped_far"),
        }
        if self._pedestrians:
            out["pedestrian_collisions"] = float(self._ped_collisions)
            out["min_pedestrian_distance"] = float(self._ped_min)
            out["psc"] = 1.0 - self._ped_close / self.settings.max_steps
        return out

    @property
    def termination(self) -> str | None:
        """Why the episode ended (one of TERMINATIONS), None while it runs."""
        return self._ended


def kinematic_disturbance(robot_mass: float, path_length: float, object_mass_displacement: float) -> float:
    """iGibson's kinematic disturbance, in [0, 1] (1: nothing moved but the robot).

    ``M p / (M p + D)`` with M = ``robot_mass`` (kg), p = ``path_length`` (m), D =
    ``object_mass_displacement`` = sum_i m_i d_i (kg m); 1 when M p + D is 0 (nothing moved at all).
    """
    robot = float(robot_mass) * float(path_length)
    total = robot + float(object_mass_displacement)
    return robot / total if total > 0 else 1.0


def dynamic_disturbance(robot_mass: float, steps: int, contact_force_sum: float, gravity: float = GRAVITY) -> float:
    """iGibson's dynamic disturbance, in [0, 1] (1: no contact force).

    ``T M g / (T M g + F)`` with T = ``steps``, M = ``robot_mass`` (kg), g = 9.8 m/s^2, F =
    ``contact_force_sum`` = sum over steps of the agent-object contact force (N); 1 when T M g + F is 0.
    """
    weight = float(steps) * float(robot_mass) * float(gravity)
    total = weight + float(contact_force_sum)
    return weight / total if total > 0 else 1.0


def effort_efficiency(kinematic: float, dynamic: float) -> float:
    """iGibson's Effort Efficiency: the mean of the kinematic and dynamic disturbances."""
    return 0.5 * (float(kinematic) + float(dynamic))


def interactive_navigation_score(spl: float, efficiency: float, balance: float = 0.5) -> float:
    """iGibson's Interactive Navigation Score: ``balance * SPL + (1 - balance) * effort efficiency`` (0.5)."""
    return float(balance) * float(spl) + (1.0 - float(balance)) * float(efficiency)


class PointNavTask(NavTask):
    """PointNav: no pedestrians at evaluation; with ``NavEnvConfig.pedestrians`` > 0 (dynamic obstacle
    augmentation in training) a pedestrian collision ends the episode as a failure."""

    name = "pointnav"
    default_pedestrians = 0


class SocialNavTask(NavTask):
    """SocialNav: 3 pedestrians at evaluation (the paper), pedestrian metrics (PSC, minimum distance) and
    the iGibson 2021 challenge's ``stl`` and ``socialnav_score`` (:mod:`policies.envs.challenge`) once
    the environment has given the episode's oracle steps (:meth:`set_oracle_steps`)."""

    name = "socialnav"
    default_pedestrians = 3

    def begin(self, geodesic: float, episode_geodesic: float, pedestrians: int, objects: int = 0) -> None:
        super().begin(geodesic, episode_geodesic, pedestrians, objects)
        self._oracle = None

    def set_oracle_steps(self, steps: int) -> None:
        """The STL oracle's steps of this episode (iGibson's ``orca_timesteps``), >= 0."""
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
            raise TaskError(f"{self.name}: oracle steps must be an int >= 0, got {steps!r}")
        self._oracle = steps

    def metrics(self) -> dict[str, float]:
        from policies.envs.challenge import socialnav_score, stl

        out = super().metrics()
        if self._oracle is not None:
            out["stl"] = stl(out["success"], self._oracle, self._steps)
            out["socialnav_score"] = socialnav_score(out["stl"], out.get("psc", 1.0))
        return out


class InteractiveNavTask(NavTask):
    """InteractiveNav (iGibson 2021): PointNav with movable objects along the shortest path (placed and
    pushed by the environment, :mod:`policies.envs.interactive`); PointNav's reward, success and episode
    end, plus the disturbance metrics, Effort Efficiency and INS (module docstring)."""

    name = "interactivenav"
    default_pedestrians = 0
    movable_objects = True

    def begin(self, geodesic: float, episode_geodesic: float, pedestrians: int, objects: int = 0) -> None:
        super().begin(geodesic, episode_geodesic, pedestrians, objects)
        self._displacement = 0.0
        self._force = 0.0
        self._contact_steps = 0

    def step(self, facts: StepFacts) -> StepOutcome:
        outcome = super().step(facts)
        self._displacement += facts.object_displacement
        self._force += facts.contact_force
        self._contact_steps += facts.contact_force > 0.0
        return outcome

    def metrics(self) -> dict[str, float]:
        out = super().metrics()
        mass = self.robot.mass
        kinematic = kinematic_disturbance(mass, out["path_length"], self._displacement)
        dynamic = dynamic_disturbance(mass, self._steps, self._force)
        efficiency = effort_efficiency(kinematic, dynamic)
        out.update(
            kinematic_disturbance=kinematic,
            dynamic_disturbance=dynamic,
            effort_efficiency=efficiency,
            ins=interactive_navigation_score(out["spl"], efficiency),
            objects=float(self._objects),
            object_mass_displacement=self._displacement,
            contact_force_sum=self._force,
            contact_steps=float(self._contact_steps),
        )
        return out


#: Task name (``NavEnvConfig.task``) -> class; each class's ``name`` attribute is its key.
TASKS = {cls.name: cls for cls in (PointNavTask, SocialNavTask, InteractiveNavTask)}


def make_task(name: str, settings: TaskSettings = TaskSettings(), robot: RobotSpec = LOCOBOT) -> NavTask:
    """The task called ``name`` (one of :data:`TASKS`) for ``robot`` (its mass enters InteractiveNav's metrics)."""
    if name not in TASKS:
        raise TaskError(f"unknown task {name!r}; valid: {', '.join(TASKS)}")
    return TASKS[name](settings, robot)
