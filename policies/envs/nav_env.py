"""NavEnv: one visual navigation environment (scenes, pybullet world, depth camera, pedestrians, task).

Built from a picklable :class:`NavEnvConfig` (``NavEnv(config)``, e.g. inside a
:class:`policies.envs.vec_env.VecNavEnv` worker); Gymnasium-style ``reset`` / ``step``.
World frame: right-handed, z up, meters, seconds, radians.
"""

from __future__ import annotations

import math

import numpy as np

from crowd.pedestrians import Crowd
from policies.config import INT_RANGES
from policies.envs.config import DEPTH_SOURCES, Box, NavEnvConfig, NavEnvError
from policies.envs.episode_source import EpisodeSource
from policies.envs.tasks import StepFacts, make_task
from policies.envs.world import World
from scenekit.render.depth import DepthSensor
from scenekit.seeding import episode_stream_rng

__all__ = ["NavEnvError", "NavEnvConfig", "NavEnv", "Box", "DEPTH_SOURCES"]


class NavEnv:
    """PointGoal navigation with a LoCoBot-sized agent, a depth camera and optional pedestrians.

    Action space
    ------------
    ``(2,)`` float in [-1, 1] (clipped): linear velocity x ``robot.max_linear_speed`` (0.5 m/s; negative
    drives backwards) and angular velocity x ``robot.max_angular_speed`` (90 deg/s, counter-clockwise),
    held for ``step_seconds`` (0.1 s) as an exact unicycle arc. Both |values| below
    ``stop_threshold`` (0.1, strictly) is the stop action: the agent does not move and the episode
    ends (unless :meth:`set_stop_enabled` turned the stop off: a training warm-up, when such an
    action drives slowly like any other). Motion slides along the static scene (:mod:`policies.envs.world`).

    Observations (dict of numpy arrays, as :mod:`policies.envs.fake`)
    ----------------------------------------------------------------
    =========  ===============  ===============================================================
    key        shape / dtype    meaning
    =========  ===============  ===============================================================
    ``depth``  (1, H, W) f32    z-depth in [0, 1] (0-10 m normalized, 1 = farther or no hit) of
                                the egocentric camera (``config.depth``, default 128 x 128)
    ``state``  (5,) f32         [0] goal distance, m (horizontal); [1], [2] cos / sin of the goal
                                heading (rad, agent frame, counter-clockwise from forward);
                                [3], [4] previous linear and angular action in [-1, 1] (0 at
                                reset)
    =========  ===============  ===============================================================

    The goal is known relative to the start; its agent-relative distance and heading come from the
    start-relative goal and integrated egomotion (odometry of the actual motion, exact unless
    ``egomotion_noise`` > 0), as in the paper. :attr:`observation_space` gives the shapes.

    Reward
    ------
    ``-delta_geodesic - 0.002 - 0.02 (I_back + I_col) + 10 I_success`` (:mod:`policies.envs.tasks`),
    geodesic from the episode's navmesh distance field (one lookup per step).

    Episode end
    -----------
    ``terminated``: stop (success within 0.2 m, else a failure) or a pedestrian within 0.3 m;
    ``truncated``: 500 steps. ``info["termination"]`` says which, ``info["episode"]`` holds the
    metrics (success, SPL, ...) on the last step. Calling ``step`` after the end raises.

    InteractiveNav (``task="interactivenav"``): movable objects are placed along the shortest path at
    reset (:mod:`policies.envs.placement`), drawn by the camera and pushed by the agent through
    pybullet dynamics (:mod:`policies.envs.push_world`); observations, reward and success are
    PointNav's, ``info["episode"]`` adds the disturbance metrics, Effort Efficiency and INS, and each
    step's ``info`` has ``object_positions`` (k, 3), ``object_contact_force`` (N) and
    ``object_displacement`` (sum of mass x 2-D displacement, kg m).

    Motion models (``config.sim``): "kinematic" (above, Habitat-like sliding) or "dynamic" (the iGibson
    side, :mod:`policies.envs.dynamic_world`): the action is the commanded velocity of a wheeled
    pybullet LoCoBot, tracked by torque-limited wheel motors over 4 physics steps; it accelerates, keeps
    its momentum and stops or turns against walls (I_col: it touched the static scene); odometry and
    ``travelled`` follow its actual motion. ``config.camera="challenge"`` renders the iGibson 2021
    camera and resizes it to the observation.

    Pedestrians move before the agent acts, are drawn by the camera and end the episode on a
    collision. ``config.pedestrian_model="orca"``: :class:`crowd.orca.OrcaCrowd`, steered by ORCA
    around each other, the static scene (the proxy's boxes) and the agent (its position and last
    velocity); SocialNav then adds ``stl`` and ``socialnav_score`` (:mod:`policies.envs.challenge`;
    the paper's walkers get the free-space oracle). Per-step ``info``: ``position`` (3,) and ``yaw``
    of the agent, ``collided``, ``backward``, ``stopped``, ``geodesic_distance``, ``step``,
    ``scene_id``, ``episode_id`` and, with pedestrians, ``pedestrian_positions`` (n, 3), ``pedestrian_collision``,
    ``min_pedestrian_distance``.

    The same reset seed in the same scene replays the same episode bit for bit (pedestrians and
    objects included); which scene a reset uses follows the config's scene schedule (episode_source).

    Attributes
    ----------
    config : NavEnvConfig
    observation_space : dict
        ``{"depth": Box((1, H, W), float32, 0, 1), "state": Box((5,), float32, ...)}``.
    action_space : Box
        ``Box((2,), float32, -1, 1)``.
    task : policies.envs.tasks.NavTask
    world : policies.envs.world.World
    objects : policies.envs.push_world.PushWorld or None
        InteractiveNav's objects and their physics (None for the other tasks).
    source : policies.envs.episode_source.EpisodeSource
    assets, episode, proxy
        The current scene's :class:`~policies.envs.episode_source.SceneAssets`, the current
        ``PointNavEpisode`` and its island's collision proxy (after the first reset).
    """

    def __init__(self, config: NavEnvConfig):
        if not isinstance(config, NavEnvConfig):
            raise NavEnvError(f"NavEnv expects a NavEnvConfig, got {type(config).__name__}")
        self.config = c = config
        self.task = make_task(c.task, c.task_settings, c.robot)
        self._pedestrians = self.task.default_pedestrians if c.pedestrians is None else int(c.pedestrians)
        self._stop_enabled = True
        self._view = c.depth  # what the camera sees (the render's settings, and the objects' view culling)
        if c.camera == "challenge":
            from policies.envs.challenge import CHALLENGE_CAMERA

            self._view = CHALLENGE_CAMERA
        self.source = EpisodeSource(
            c.scenes,
            c.episodes,
            self._make_depth,
            c.navmesh,
            c.navmesh_dir,
            c.episode_settings,
            c.scene_order,
            c.episode_order,
            c.episodes_per_scene,
            c.scene_cache_size,
            c.seed,
            c.scene_dir,
            c.scene_up,
            c.scene_scale,
        )
        self.world = World(c.robot.radius, c.robot.height, c.world)
        self.objects = self.dynamic = None
        if c.sim == "dynamic":
            from policies.envs.dynamic_world import DynamicWorld

            self.dynamic = DynamicWorld(c.robot, c.step_seconds, c.dynamic, c.interactive)
            if self.task.movable_objects:
                self.objects = self.dynamic
        elif self.task.movable_objects:
            from policies.envs.push_world import PushWorld

            self.objects = PushWorld(c.robot.radius, c.robot.height, c.robot.mass, c.step_seconds, c.interactive)
        h, w = c.depth.height, c.depth.width
        self.observation_space = {
            "depth": Box((1, h, w), np.float32, (0.0,), (1.0,)),
            "state": Box((5,), np.float32, (0.0, -1.0, -1.0, -1.0, -1.0), (math.inf, 1.0, 1.0, 1.0, 1.0)),
        }
        self.action_space = Box((2,), np.float32, (-1.0, -1.0), (1.0, 1.0))
        self._counter, self._seed, self._index = -1, int(c.seed), -1
        self._crowd = self._checker = None
        self._push = None  # InteractiveNav: the last step's PushStep
        self._velocity = (0.0, 0.0)  # the agent's world-frame velocity over the last step, m/s (ORCA's input)
        self._oracle = None  # SocialNav: the STL oracle's steps
        self._done = True
        self.assets = self.episode = None

    def _make_depth(self, scene):
        c = self.config
        if c.depth_source == "pybullet":
            from policies.envs.pybullet_camera import PybulletDepthCamera

            source = PybulletDepthCamera(scene, self._view)
        else:
            source = DepthSensor(scene, self._view)
        if c.camera == "challenge":
            from policies.envs.challenge import ChallengeCamera

            return ChallengeCamera(source, c.depth.width, c.depth.height, c.depth_noise)
        return source

    # ----------------------------------------------------------------- public
    @property
    def pedestrian_count(self) -> int:
        """Pedestrians of the next episodes."""
        return self._pedestrians

    def set_pedestrian_count(self, count: int) -> None:
        """Pedestrians from the next reset on (0..100, ``policies.config.INT_RANGES["pedestrians"]``; a
        curriculum's knob)."""
        low, high = INT_RANGES["pedestrians"]
        if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or not low <= count <= high:
            raise NavEnvError(f"set_pedestrian_count: expected an int in [{low}, {high}], got {count!r}")
        self._pedestrians = int(count)

    @property
    def stop_enabled(self) -> bool:
        """Whether an action inside the stop box ends the episode (True unless :meth:`set_stop_enabled`)."""
        return self._stop_enabled

    def set_stop_enabled(self, enabled: bool) -> None:
        """Turn the stop action on or off from the next step on (a training warm-up's knob,
        ``TrainConfig.stop_box_warmup_steps``). Off, an action inside the stop box is a slow drive:
        the agent moves by it, pays the backward penalty for a negative linear value, and the
        episode goes on (success then needs the stop back on)."""
        if not isinstance(enabled, (bool, np.bool_)):
            raise NavEnvError(f"set_stop_enabled: expected True or False, got {enabled!r}")
        self._stop_enabled = bool(enabled)

    @property
    def episode_count(self) -> int:
        """Episodes in the episodes file (0 when sampled on the fly); ``options={"episode_index": k}``."""
        return self.source.episode_count

    def close(self) -> None:
        """Release the pybullet clients (the world's, the objects' and any pybullet cameras')."""
        self.world.close()
        for physics in {id(w): w for w in (self.objects, self.dynamic) if w is not None}.values():
            physics.close()
        for assets in self.source.loaded():
            close = getattr(assets.depth, "close", None)
            if close is not None:
                close()

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode; returns ``(observation, info)``.

        Parameters
        ----------
        seed : int or None
            >= 0: the episode (and its pedestrians) is drawn from (seed, scene, 0); None continues the
            last seed's sequence (index + 1); the first reset without a seed uses ``config.seed``.
        options : dict or None
            ``{"episode_index": k}``: episode k of the episodes file; ``{"episode": PointNavEpisode}``:
            that episode (its scene must be configured). Otherwise the scene schedule decides.
        """
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise NavEnvError(f"reset: seed must be an int >= 0 or None, got {seed!r}")
            self._seed, self._index = int(seed), 0
        else:
            self._index += 1
        self._counter += 1
        options = dict(options or {})
        unknown = sorted(set(options) - {"episode_index", "episode"})
        if unknown:
            raise NavEnvError(f"reset: unknown options {unknown}; valid: episode_index, episode")
        if "episode" in options:
            assets, episode = self.source.by_episode(options["episode"])
        elif "episode_index" in options:
            assets, episode = self.source.by_index(options["episode_index"])
        else:
            assets, episode = self.source.select(self._counter, self._seed, self._index)
        self._start(assets, episode)
        return self._observe(self._actors()), self._info()

    def _start(self, assets, episode) -> None:
        navmesh = assets.navmesh
        island = int(navmesh.island_of(episode.start_position))
        proxy = assets.proxy(island, self.config.world.proxy_subdivision)
        self.world.use(proxy)
        self.assets, self.episode, self.proxy = assets, episode, proxy
        xy, self.start_free = self.world.place(episode.start_position[:2])
        self._xy, self._yaw = xy, float(episode.start_yaw)
        self._z = proxy.floor_z(xy[0], xy[1])
        self._position = np.array([xy[0], xy[1], self._z])
        self._field = navmesh.distance_field(episode.goal_position)
        geodesic = self._field.distance(self._position)
        self._check_geodesic(geodesic, "start")
        # egomotion: the goal in the start frame, the agent's integrated pose in the same frame
        cos0, sin0 = math.cos(self._yaw), math.sin(self._yaw)
        gx, gy = episode.goal_position[0] - xy[0], episode.goal_position[1] - xy[1]
        self._goal_start = (cos0 * gx + sin0 * gy, -sin0 * gx + cos0 * gy)
        self._odometry = [0.0, 0.0, 0.0]
        seed, scene_id, index = self._seed, assets.scene_id, self._index
        self._noise_rng = (
            episode_stream_rng(seed, scene_id, index, "egomotion") if self.config.egomotion_noise else None
        )
        count = self._pedestrians
        c = self.config
        orca = c.pedestrian_model == "orca"
        self._velocity = (0.0, 0.0)
        if count:
            if self._crowd is None or self._crowd.navmesh is not navmesh or self._crowd.count != count:
                if orca:
                    from crowd.orca import OrcaCrowd

                    self._crowd = OrcaCrowd(navmesh, count, robot=c.robot, settings=c.crowd, orca=c.orca)
                else:
                    self._crowd = Crowd(navmesh, count, robot=c.robot, settings=c.crowd)
                self._checker = self._crowd.collision_checker()
            rng = episode_stream_rng(seed, scene_id, index, "pedestrians")
            if orca:
                self._crowd.reset(rng, self._position, island, obstacles=proxy.rectangles)
            else:
                self._crowd.reset(rng, self._position, island)
            self._checker.update(xy, self._crowd.positions[:, :2])
            self._ped = self._checker.check()
        self._active = self._crowd if count else None
        self._oracle = None
        if self.task.name == "socialnav":
            from policies.envs.challenge import free_space_oracle_steps

            s = self.task.settings
            if count and orca:
                found = self._crowd.oracle_steps(episode.goal_position, s.success_radius, s.max_steps, c.step_seconds)
                self._oracle = s.max_steps if found is None else found
            else:
                shortest = episode.geodesic_distance if math.isfinite(episode.geodesic_distance) else geodesic
                speed = c.robot.max_linear_speed if c.orca.max_speed is None else c.orca.max_speed
                self._oracle = free_space_oracle_steps(shortest, s.success_radius, speed, c.step_seconds)
        if hasattr(assets.depth, "rng"):  # the challenge camera's depth noise: a child of the egomotion stream
            noise = episode_stream_rng(seed, scene_id, index, "egomotion").spawn(1)[0] if c.depth_noise else None
            assets.depth.rng = noise
        objects = self.objects
        placement = None
        if objects is not None:
            from policies.envs.placement import place_objects

            shortest = episode.geodesic_distance if math.isfinite(episode.geodesic_distance) else geodesic
            placement = place_objects(
                navmesh,
                episode.start_position,
                episode.goal_position,
                island,
                float(shortest),
                episode_stream_rng(seed, scene_id, index, "objects"),
                self.config.interactive,
                xy,
                self.config.robot.radius,
            )
            if objects is not self.dynamic:
                objects.use(proxy)
                objects.reset(placement, xy, self._yaw)
            self._push = None
        if self.dynamic is not None:
            from policies.envs.dynamic_world import EMPTY_PLACEMENT

            self.dynamic.use(proxy)
            self.dynamic.reset(EMPTY_PLACEMENT if placement is None else placement, xy, self._yaw)
        self.task.begin(geodesic, episode.geodesic_distance, count, 0 if objects is None else objects.count)
        if self._oracle is not None:
            self.task.set_oracle_steps(self._oracle)
        self._previous_action = (0.0, 0.0)
        self._flags = (False, False, False)
        self._geodesic = geodesic
        self._done = False

    def step(self, action):
        """Advance 0.1 s; returns ``(observation, reward, terminated, truncated, info)`` (class docstring)."""
        if self._done:
            raise NavEnvError("step() called before reset() or after the episode ended; call reset()")
        try:
            linear, angular = action
            linear, angular = float(linear), float(angular)
        except (TypeError, ValueError):
            linear = angular = math.nan
        if not (math.isfinite(linear) and math.isfinite(angular)):
            raise NavEnvError(f"step: action must be 2 finite numbers (linear, angular) in [-1, 1], got {action!r}")
        c = self.config
        linear, angular = min(max(linear, -1.0), 1.0), min(max(angular, -1.0), 1.0)
        crowd = self._active
        if crowd is not None:
            if c.pedestrian_model == "orca":
                crowd.step(c.step_seconds, self._xy, self._velocity)
            else:
                crowd.step(c.step_seconds)
        stopped = self._stop_enabled and abs(linear) < c.stop_threshold and abs(angular) < c.stop_threshold
        x0, y0, yaw0 = self._xy[0], self._xy[1], self._yaw
        collided = backward = False
        self._push = None
        if not stopped and self.dynamic is not None:
            self._xy, self._yaw, collided, push = self.dynamic.drive(
                linear * c.robot.max_linear_speed, angular * c.robot.max_angular_speed
            )
            if self.objects is not None:
                self._push = push
            backward = linear < 0
            self._integrate(self._xy[0] - x0, self._xy[1] - y0, yaw0, math.remainder(self._yaw - yaw0, 2 * math.pi))
        elif not stopped:
            turn = angular * c.robot.max_angular_speed * c.step_seconds
            half = 0.5 * turn
            chord = linear * c.robot.max_linear_speed * c.step_seconds * (math.sin(half) / half if half else 1.0)
            heading = yaw0 + half
            delta = (chord * math.cos(heading), chord * math.sin(heading))
            if self.objects is None:
                self._xy, collided = self.world.move(self._xy, delta)
            else:
                self._xy, collided, self._push = self.objects.move(self.world, self._xy, delta, yaw0, turn)
            self._yaw = math.remainder(yaw0 + turn, 2 * math.pi)
            backward = linear < 0
            self._integrate(self._xy[0] - x0, self._xy[1] - y0, yaw0, turn)
        x, y = self._xy[0], self._xy[1]
        self._velocity = ((x - x0) / c.step_seconds, (y - y0) / c.step_seconds)
        z = self.proxy.floor_z(x, y)
        travelled = math.sqrt((x - x0) ** 2 + (y - y0) ** 2 + (z - self._z) ** 2)
        self._z = z
        self._position = position = np.array([x, y, z])
        ped_collided, ped_distance = False, math.inf
        if crowd is not None:
            self._checker.update(self._xy, crowd.positions[:, :2])
            self._ped = self._checker.check()
            ped_collided, ped_distance = self._ped.collided, self._ped.min_center_distance
        geodesic = self._field.distance(position)
        self._check_geodesic(geodesic, "step")
        goal = self.episode.goal_position
        push = self._push
        outcome = self.task.step(
            StepFacts(
                stopped,
                backward,
                collided,
                geodesic,
                math.hypot(goal[0] - x, goal[1] - y),
                travelled,
                ped_collided,
                ped_distance,
                push.displacement if push else 0.0,
                push.force if push else 0.0,
            )
        )
        self._geodesic = geodesic
        self._previous_action = (linear, angular)
        self._flags = (collided, backward, stopped)
        self._done = outcome.terminated or outcome.truncated
        actors = self._actors()
        obs = self._observe(actors)
        info = self._info()
        if self._done:
            info["termination"] = outcome.termination
            info["episode"] = self.task.metrics()
        return obs, outcome.reward, outcome.terminated, outcome.truncated, info

    # ----------------------------------------------------------------- internals
    def _actors(self):
        """The moving actors the camera draws: pedestrians and InteractiveNav's objects (None if neither)."""
        people = self._active.actors() if self._active is not None else None
        things = None if self.objects is None else self.objects.actors(self._position, self._yaw, self._view)
        if people is None or things is None:
            return people if things is None else things
        return people.merged(things)

    def _integrate(self, dx: float, dy: float, yaw0: float, turn: float) -> None:
        """Odometry: this step's motion in the previous agent frame, accumulated in the start frame."""
        c0, s0 = math.cos(yaw0), math.sin(yaw0)
        forward, left = c0 * dx + s0 * dy, -s0 * dx + c0 * dy
        if self._noise_rng is not None:
            scale = 1.0 + self.config.egomotion_noise * self._noise_rng.standard_normal(3)
            forward, left, turn = forward * scale[0], left * scale[1], turn * scale[2]
        odo = self._odometry
        ct, st = math.cos(odo[2]), math.sin(odo[2])
        odo[0] += ct * forward - st * left
        odo[1] += st * forward + ct * left
        odo[2] += turn

    def goal_from_egomotion(self) -> tuple[float, float]:
        """(distance m, heading rad) of the goal in the agent frame, from the start-relative goal and odometry."""
        odo = self._odometry
        gx, gy = self._goal_start[0] - odo[0], self._goal_start[1] - odo[1]
        ct, st = math.cos(odo[2]), math.sin(odo[2])
        lx, ly = ct * gx + st * gy, -st * gx + ct * gy
        return math.hypot(lx, ly), math.atan2(ly, lx)

    def _observe(self, actors) -> dict:
        depth = self.assets.depth.render(self._position, self._yaw, actors)
        distance, heading = self.goal_from_egomotion()
        state = np.array([distance, math.cos(heading), math.sin(heading), *self._previous_action], dtype=np.float32)
        if math.isnan(depth.min()) or not math.isfinite(distance + heading):
            raise NavEnvError(
                f"scene {self.assets.scene_id!r} episode {self.episode.episode_id}: NaN/inf in the "
                f"observation (depth NaN: {bool(np.isnan(depth).any())}, state {state.tolist()}) at "
                f"position {self._position.tolist()}, yaw {self._yaw}"
            )
        return {"depth": depth.reshape(1, *depth.shape), "state": state}

    def _info(self) -> dict:
        collided, backward, stopped = self._flags
        info = {
            "position": self._position.copy(),
            "yaw": self._yaw,
            "collided": collided,
            "backward": backward,
            "stopped": stopped,
            "geodesic_distance": self._geodesic,
            "step": self.task.steps,
            "scene_id": self.assets.scene_id,
            "episode_id": self.episode.episode_id,
        }
        if self.objects is not None:
            push = self._push
            info["object_positions"] = self.objects.positions
            info["object_contact_force"] = push.force if push else 0.0
            info["object_displacement"] = push.displacement if push else 0.0
        if self._active is not None:
            info["pedestrian_positions"] = self._active.positions.copy()
            info["pedestrian_collision"] = self._ped.collided
            info["min_pedestrian_distance"] = self._ped.min_center_distance
        return info

    def _check_geodesic(self, value: float, when: str) -> None:
        if not math.isfinite(value):
            raise NavEnvError(
                f"scene {self.assets.scene_id!r} episode {self.episode.episode_id}: no geodesic distance "
                f"to the goal at the {when} position {self._position.tolist()} (off the goal's island)"
            )
