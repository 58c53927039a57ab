"""PointNav episodes: Habitat's generator rules and Habitat's json.gz dataset layout.

Layout (read and written faithfully, so users can bring their own episodes)::

    {"episodes": [{"episode_id": "0", "scene_id": "apt_000.glb",
                   "start_position": [x, y, z], "start_rotation": [x, y, z, w],
                   "goals": [{"position": [x, y, z], "radius": 0.2}],
                   "info": {"geodesic_distance": d}}]}

Habitat positions are y-up with the agent looking along -z; dynnav's world frame is
z-up with yaw 0 looking along +x. The conversion happens here, at the boundary only:
world (x, y, z) = habitat (x_h, -z_h, y_h), and a Habitat rotation of theta about +y
is a dynnav yaw of theta + pi/2.

Generator rules (Habitat's ``pointnav_generator``): geodesic distance in
[1, 30] m; start and goal within 0.5 m in height; an episode whose geodesic /
euclidean ratio r is below 1.1 is kept only with probability 20 (r - 0.98)^2
(so most straight-line episodes are dropped); the start's island radius is at
least 1.5 m; uniform random start yaw.
"""

from __future__ import annotations

import gzip
import json
import math
import os
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scenekit.settings import check_int, check_real, checked_keys


class EpisodeError(ValueError):
    """Episodes cannot be generated, read or used; the message says which file/episode and why."""


@dataclass(frozen=True)
class EpisodeSettings:
    """Habitat PointNav generator rules.

    Attributes
    ----------
    min_geodesic, max_geodesic : float
        Accepted geodesic start-goal distance, meters (Habitat: 1 and 30).
    max_height_difference : float
        Largest start-goal floor height difference, meters (Habitat: 0.5, same floor).
    ratio_threshold : float
        Geodesic/euclidean ratio below which an episode is kept only with probability
        20 (r - 0.98)^2 (Habitat: 1.1). Must be > 1.
    min_island_radius : float
        Smallest island radius the start may lie on, meters (Habitat: 1.5).
    goal_radius : float
        Success radius written with each goal, meters (the paper: 0.2).
    retries_per_goal : int
        Starts tried for one sampled goal before a new goal is drawn (Habitat: 10).
    max_attempts_per_episode : int
        Goals drawn per requested episode before giving up on the scene.
    """

    min_geodesic: float = 1.0
    max_geodesic: float = 30.0
    max_height_difference: float = 0.5
    ratio_threshold: float = 1.1
    min_island_radius: float = 1.5
    goal_radius: float = 0.2
    retries_per_goal: int = 10
    max_attempts_per_episode: int = 200

    def __post_init__(self):
        # (name, low, low end open): meters except the ratio; no upper bound
        for name, low, low_open in (
            ("min_geodesic", 0.0, False),
            ("max_geodesic", 0.0, False),
            ("max_height_difference", 0.0, False),
            ("ratio_threshold", 1.0, False),
            ("min_island_radius", 0.0, False),
            ("goal_radius", 0.0, True),
        ):
            check_real(
                "EpisodeSettings",
                name,
                getattr(self, name),
                low,
                math.inf,
                EpisodeError,
                low_open=low_open,
                high_open=True,
            )
        for name in ("retries_per_goal", "max_attempts_per_episode"):
            check_int("EpisodeSettings", name, getattr(self, name), 1, math.inf, EpisodeError)
        if not self.min_geodesic < self.max_geodesic:
            raise EpisodeError(
                f"EpisodeSettings: need min_geodesic < max_geodesic, got {self.min_geodesic}, {self.max_geodesic}"
            )

    @classmethod
    def from_dict(cls, d: dict) -> "EpisodeSettings":
        """Settings from a dict (e.g. YAML); unknown keys raise EpisodeError listing the valid ones."""
        return cls(**checked_keys(d, cls, EpisodeError))


@dataclass(frozen=True, eq=False)
class PointNavEpisode:
    """One PointNav episode in dynnav's world frame.

    Attributes
    ----------
    episode_id : str
    scene_id : str
        The scene file as written in the dataset (e.g. ``"apt_000.glb"``).
    start_position : (3,) float64
        Start on the floor, meters, world frame (z up).
    start_yaw : float
        Start heading about +z, radians, 0 = looking along +x.
    goal_position : (3,) float64
        Goal on the floor, meters, world frame.
    goal_radius : float
        Success radius, meters.
    geodesic_distance : float
        Shortest navigable path length start -> goal, meters.
    info : dict
        Any other per-episode fields of the file, kept for round trips.
    """

    episode_id: str
    scene_id: str
    start_position: np.ndarray
    start_yaw: float
    goal_position: np.ndarray
    goal_radius: float = 0.2
    geodesic_distance: float = float("nan")
    info: dict = field(default_factory=dict)

    def __eq__(self, other) -> bool:
        if not isinstance(other, PointNavEpisode):
            return NotImplemented
        return (
            self.episode_id == other.episode_id
            and self.scene_id == other.scene_id
            and np.array_equal(self.start_position, other.start_position)
            and self.start_yaw == other.start_yaw
            and np.array_equal(self.goal_position, other.goal_position)
            and self.goal_radius == other.goal_radius
            and (
                self.geodesic_distance == other.geodesic_distance
                or (math.isnan(self.geodesic_distance) and math.isnan(other.geodesic_distance))
            )
        )


# ---------------------------------------------------------------- frame conversion
def world_to_habitat(p) -> list[float]:
    """World (x, y, z), z up -> Habitat (x, y, z), y up."""
    x, y, z = (float(c) for c in p)
    return [x, z, -y]


def habitat_to_world(p) -> np.ndarray:
    """Habitat (x, y, z), y up -> world (3,) float64, z up."""
    x, y, z = (float(c) for c in p)
    return np.array([x, -z, y], dtype=np.float64)


def yaw_to_habitat_rotation(yaw: float) -> list[float]:
    """dynnav yaw (radians about +z, 0 = +x) -> Habitat quaternion [x, y, z, w] about +y."""
    theta = yaw - math.pi / 2
    return [0.0, math.sin(theta / 2), 0.0, math.cos(theta / 2)]


def habitat_rotation_to_yaw(q) -> float:
    """Habitat quaternion [x, y, z, w] -> dynnav yaw in (-pi, pi]: the heading of its forward (-z) axis."""
    x, y, z, w = (float(c) for c in q)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not norm > 0:
        raise EpisodeError(f"rotation {list(q)} is not a unit quaternion")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    # third column of the rotation matrix, negated: the image of (0, 0, -1)
    fx = -(2 * (x * z + w * y))
    fz = -(1 - 2 * (x * x + y * y))
    return math.atan2(-fz, fx)  # world forward = (fx_h, -fz_h)


# ---------------------------------------------------------------- json.gz layout
def episodes_to_dict(episodes: list[PointNavEpisode]) -> dict:
    """Habitat's dataset dictionary for ``episodes``."""
    out = []
    for ep in episodes:
        info = dict(ep.info)
        info["geodesic_distance"] = float(ep.geodesic_distance)
        out.append(
            {
                "episode_id": str(ep.episode_id),
                "scene_id": ep.scene_id,
                "start_position": world_to_habitat(ep.start_position),
                "start_rotation": yaw_to_habitat_rotation(ep.start_yaw),
                "goals": [{"position": world_to_habitat(ep.goal_position), "radius": float(ep.goal_radius)}],
                "info": info,
            }
        )
    return {"episodes": out}


def save_episodes(episodes: list[PointNavEpisode], path: str | Path) -> Path:
    """Write ``episodes`` as a Habitat PointNav ``.json.gz`` (or plain ``.json``) file.

    The file is written as ``.NAME.PID.tmp`` beside ``path`` and renamed into place, so a
    failed or killed write leaves the old file (or none), never a truncated one.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(episodes_to_dict(episodes))
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        if path.name.endswith(".gz"):
            # mtime=0 keeps the bytes identical for identical episodes
            with open(temporary, "wb") as raw, gzip.GzipFile(filename="", fileobj=raw, mode="wb", mtime=0) as f:
                f.write(text.encode())
        else:
            temporary.write_text(text)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)
    return path


def load_episodes(path: str | Path, navmesh=None) -> list[PointNavEpisode]:
    """Read a Habitat PointNav dataset (``.json.gz`` or ``.json``) into world-frame episodes.

    Parameters
    ----------
    path : str or Path
    navmesh : scenekit.navmesh.NavMesh or None
        When given, the file's episodes of its scene (``scene_name(scene_id) ==
        navmesh.scene_name``) are validated against it (:func:`validate_episodes`).

    Every episode is checked on its own (:func:`check_episode`: finite positions, start !=
    goal, a goal radius > 0 that does not reach the start, a stored geodesic distance >= the
    straight line); a goal ``radius`` of null means Habitat's default, 0.2 m. Checks that need
    the scene's navmesh are :func:`validate_episodes`'.

    Raises
    ------
    EpisodeError
        Missing, empty, truncated or non-JSON file, a file with no episodes, or an episode
        lacking a required field or holding a bad value; the message names the file, the
        episode (index and id) and the problem.
    """
    path = Path(path)
    if not path.is_file():
        raise EpisodeError(f"{path}: no such episodes file")
    try:
        if path.stat().st_size == 0:
            raise EpisodeError(f"{path}: the file is empty (expected a Habitat episodes file)")
        if path.name.endswith(".gz"):
            with gzip.open(path, "rt") as f:
                text = f.read()
        else:
            text = path.read_text()
        if not text.strip():
            raise EpisodeError(f"{path}: the file is empty (expected a Habitat episodes file)")
        data = json.loads(text)
    except EOFError:
        raise EpisodeError(f"{path}: not a Habitat episodes file (truncated or damaged gzip: it ends early)") from None
    except (OSError, zlib.error, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise EpisodeError(f"{path}: not a Habitat episodes file ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("episodes"), list):
        raise EpisodeError(f"{path}: expected a JSON object with an 'episodes' list")
    if not data["episodes"]:
        raise EpisodeError(f"{path}: the file holds no episodes")
    episodes = []
    for i, raw in enumerate(data["episodes"]):
        where = f"{path}: episode #{i} (id {raw.get('episode_id', '?') if isinstance(raw, dict) else '?'})"
        episode = _episode_from_dict(raw, where)
        problem = check_episode(episode)
        if problem:
            raise EpisodeError(f"{where}: {problem}")
        episodes.append(episode)
    if navmesh is not None:
        from scenekit.navmesh.cache import scene_name

        mine = [e for e in episodes if scene_name(e.scene_id) == navmesh.scene_name]
        validate_episodes(mine, navmesh, label=f"{path}: ")
    return episodes


def _episode_from_dict(raw, where: str) -> PointNavEpisode:
    """One Habitat episode dict -> PointNavEpisode; a missing or malformed field raises, naming ``where``."""
    try:
        goals = raw["goals"]
        if not goals:
            raise EpisodeError(f"{where}: has no goals")
        info = dict(raw.get("info") or {})
        geodesic = float(info.pop("geodesic_distance", float("nan")))
        radius = goals[0].get("radius")
        rotation = raw["start_rotation"]
        try:
            yaw = habitat_rotation_to_yaw(rotation)
        except EpisodeError:
            raise EpisodeError(f"{where}: start_rotation {list(rotation)} is not a unit quaternion") from None
        return PointNavEpisode(
            episode_id=str(raw["episode_id"]),
            scene_id=str(raw["scene_id"]),
            start_position=habitat_to_world(raw["start_position"]),
            start_yaw=yaw,
            goal_position=habitat_to_world(goals[0]["position"]),
            goal_radius=0.2 if radius is None else float(radius),
            geodesic_distance=geodesic,
            info=info,
        )
    except EpisodeError:
        raise
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        raise EpisodeError(f"{where}: missing or malformed field ({type(exc).__name__}: {exc})") from None


def check_episode(episode: PointNavEpisode) -> str | None:
    """What is wrong with an episode on its own (no navmesh needed), or None.

    Positions must be finite and differ, the goal radius must be > 0 m and smaller than the
    start-goal straight-line distance (else the episode is won before it starts), and a stored
    geodesic distance (NaN: not stored) must be >= 0 and not shorter than the straight line
    (within :data:`GEODESIC_TOLERANCE`).
    """
    start, goal = episode.start_position, episode.goal_position
    for name, p in (("start_position", start), ("goal position", goal)):
        if not np.isfinite(p).all():
            return f"{name} {p.tolist()} is not finite"
    euclid = float(np.linalg.norm(goal - start))
    if euclid == 0.0:
        return f"start == goal ({start.tolist()}): nothing to navigate"
    radius = episode.goal_radius
    if not (math.isfinite(radius) and radius > 0):
        return f"goal radius {radius} m must be > 0"
    if radius >= euclid:
        return f"goal radius {radius} m reaches the start ({euclid:.2f} m away): the episode is won at the start"
    geodesic = episode.geodesic_distance
    if not math.isnan(geodesic):
        if not (math.isfinite(geodesic) and geodesic >= 0):
            return f"info.geodesic_distance {geodesic} m must be a number >= 0"
        if geodesic < euclid - _tolerance(euclid):
            return f"info.geodesic_distance {geodesic} m is shorter than the straight line {euclid:.2f} m"
    return None


#: (relative, absolute meters): a stored geodesic distance may differ this much from the navmesh's
#: (``|stored - navmesh| <= relative * navmesh + absolute``) before it counts as a contradiction
#: (another tool's navmesh or cell size measures a few percent differently).
GEODESIC_TOLERANCE = (0.05, 0.2)


def _tolerance(distance: float) -> float:
    relative, absolute = GEODESIC_TOLERANCE
    return relative * distance + absolute


# ---------------------------------------------------------------- generation
def _ratio_sample_rate(ratio: float) -> float:
    return 20.0 * (ratio - 0.98) ** 2


def generate_episodes(
    navmesh,
    scene_id: str,
    count: int,
    rng: np.random.Generator,
    settings: EpisodeSettings = EpisodeSettings(),
    first_id: int = 0,
) -> list[PointNavEpisode]:
    """Sample ``count`` PointNav episodes on ``navmesh`` with Habitat's rules.

    Parameters
    ----------
    navmesh : scenekit.navmesh.NavMesh
    scene_id : str
        Written into each episode (the scene file name relative to the scenes folder).
    count : int
        Episodes to generate.
    rng : numpy.random.Generator
        The only source of randomness: same generator state -> same episodes.
    first_id : int
        Episode ids are ``str(first_id + k)``.

    Raises
    ------
    EpisodeError
        When the scene cannot supply ``count`` episodes within the attempt budget
        (e.g. no island of radius >= ``min_island_radius``).
    """
    if count < 0:
        raise EpisodeError(f"count must be >= 0, got {count}")
    big_islands = [isl.id for isl in navmesh.islands if isl.radius_m >= settings.min_island_radius]
    if count and not big_islands:
        raise EpisodeError(
            f"scene {scene_id!r}: no island with radius >= {settings.min_island_radius} m "
            f"(islands: {[round(i.radius_m, 2) for i in navmesh.islands]})"
        )
    areas = np.array([navmesh.islands[i].area_m2 for i in big_islands], dtype=np.float64)
    episodes: list[PointNavEpisode] = []
    attempts = 0
    budget = settings.max_attempts_per_episode * max(count, 1)
    while len(episodes) < count:
        if attempts >= budget:
            raise EpisodeError(
                f"scene {scene_id!r}: found only {len(episodes)} of {count} episodes in {attempts} "
                f"tries (geodesic {settings.min_geodesic}-{settings.max_geodesic} m); "
                "the scene may be too small for these settings"
            )
        attempts += 1
        island = big_islands[int(rng.choice(len(big_islands), p=areas / areas.sum()))]
        goal = navmesh.sample_navigable(rng, island=island)
        for _ in range(settings.retries_per_goal):
            start = navmesh.sample_navigable(rng, island=island)
            geodesic = _compatible(navmesh, start, goal, rng, settings)
            if geodesic is None:
                continue
            yaw = float(rng.uniform(0.0, 2.0 * math.pi))
            episodes.append(
                PointNavEpisode(
                    episode_id=str(first_id + len(episodes)),
                    scene_id=scene_id,
                    start_position=np.asarray(start, dtype=np.float64),
                    start_yaw=yaw,
                    goal_position=np.asarray(goal, dtype=np.float64),
                    goal_radius=settings.goal_radius,
                    geodesic_distance=float(geodesic),
                )
            )
            break
    return episodes


def _compatible(navmesh, start, goal, rng, settings: EpisodeSettings) -> float | None:
    """Habitat's ``is_compatible_episode``: the geodesic distance, or None to reject."""
    if abs(float(start[2]) - float(goal[2])) > settings.max_height_difference:
        return None
    geodesic = navmesh.geodesic_distance(start, goal)
    if not math.isfinite(geodesic):
        return None
    if not settings.min_geodesic <= geodesic <= settings.max_geodesic:
        return None
    euclid = float(np.linalg.norm(np.asarray(start) - np.asarray(goal)))
    if euclid <= settings.goal_radius:  # won at the start (check_episode refuses it); draws nothing
        return None
    ratio = geodesic / max(euclid, 1e-9)
    if ratio < settings.ratio_threshold and rng.random() > _ratio_sample_rate(ratio):
        return None
    return geodesic


def validate_episode(episode: PointNavEpisode, navmesh, label: str = "") -> None:
    """Check that an episode can be run on ``navmesh``; raise EpisodeError saying why not.

    In order: the episode on its own (:func:`check_episode`); its scene must be the navmesh's
    (scene id ``sub/apt.glb`` names scene ``apt``; another scene is a scene id mismatch, not an
    unnavigable start); start and goal must be navigable and on the same island (a goal on
    another island can never be reached); a stored geodesic distance must match the navmesh's
    within :data:`GEODESIC_TOLERANCE` (SPL uses it as the shortest path length).
    """
    from scenekit.navmesh.cache import scene_name

    where = f"{label}episode {episode.episode_id} (scene {episode.scene_id})"
    problem = check_episode(episode)
    if problem:
        raise EpisodeError(f"{where}: {problem}")
    if scene_name(episode.scene_id) != navmesh.scene_name:
        raise EpisodeError(
            f"{where}: belongs to scene {scene_name(episode.scene_id)!r}, not {navmesh.scene_name!r} "
            "(scene id mismatch: use that scene's navmesh)"
        )
    start_island = navmesh.island_of(episode.start_position)
    goal_island = navmesh.island_of(episode.goal_position)
    if start_island < 0:
        raise EpisodeError(f"{where}: start {episode.start_position.round(3).tolist()} is not navigable")
    if goal_island < 0:
        raise EpisodeError(f"{where}: goal {episode.goal_position.round(3).tolist()} is not navigable")
    if start_island != goal_island:
        raise EpisodeError(
            f"{where}: goal is on island {goal_island} but the start is on island {start_island}; "
            "it can never be reached"
        )
    stored = episode.geodesic_distance
    if not math.isnan(stored):
        actual = navmesh.geodesic_distance(episode.start_position, episode.goal_position)
        if abs(stored - actual) > _tolerance(actual):
            raise EpisodeError(
                f"{where}: stored geodesic_distance {stored:g} m contradicts the navmesh's {actual:.2f} m "
                "(SPL would use it as the shortest path)"
            )


def validate_episodes(episodes: list[PointNavEpisode], navmesh, label: str = "", shown: int = 5) -> None:
    """:func:`validate_episode` for every episode; one EpisodeError (one line) names the bad ones.

    Parameters
    ----------
    label : str
        Prefix of the message, e.g. ``"eps.json.gz: "``.
    shown : int
        The message quotes the problems of the first ``shown`` bad episodes and counts the rest.
    """
    problems = []
    for episode in episodes:
        try:
            validate_episode(episode, navmesh)
        except EpisodeError as exc:
            problems.append(str(exc))
    if problems:
        more = f"; ... and {len(problems) - shown} more" if len(problems) > shown else ""
        raise EpisodeError(
            f"{label}{len(problems)} of {len(episodes)} episodes cannot be used on the navmesh of "
            f"{navmesh.scene_name!r}: {'; '.join(problems[:shown])}{more}"
        )
