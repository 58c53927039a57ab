"""InteractiveNav as the iGibson 2021 challenge ran it: placement retries (the challenge's density), light
and heavy objects under the dynamic robot, and Effort Efficiency counted from the robot's contacts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from policies.envs import NavEnv, NavEnvConfig
from policies.envs.dynamic_world import DynamicWorld
from policies.envs.interactive import (
    CATALOG,
    CHALLENGE_OBJECTS,
    CLUTTER,
    HEAVY,
    InteractiveError,
    InteractiveSettings,
)
from policies.envs.placement import Placement, place_objects
from policies.envs.proxy import build_collision_proxy
from scenekit.episodes import EpisodeSettings
from scenekit.navmesh import build_navmesh
from scenekit.render.depth import DepthSensorSettings
from scenekit.scene import load_scene
from tests.meshes import room_boxes as room
from tests.meshes import write_boxes

HALL = room(6.0, 4.0, inside=[(2.5, 1.6, 0.0, 3.5, 2.4, 0.7)])


@pytest.fixture(scope="module")
def hall(tmp_path_factory):
    folder = tmp_path_factory.mktemp("challenge")
    path = write_boxes(folder / "hall.ply", HALL)
    scene = load_scene(path, up="z")
    navmesh = build_navmesh(scene)
    return folder, path, navmesh, build_collision_proxy(scene, navmesh, 0)


def test_the_default_draw_is_the_light_clutter_and_the_challenge_adds_heavy_objects():
    assert InteractiveSettings().objects == CLUTTER and len(CLUTTER) == 13
    assert all(CATALOG[name].mass < 1.2 for name in CLUTTER)
    assert all(CATALOG[name].mass >= 18.0 for name in HEAVY)
    challenge = InteractiveSettings.challenge()
    assert challenge.objects == CHALLENGE_OBJECTS and challenge.placement == "retry" and challenge.max_tries == 100
    with pytest.raises(InteractiveError, match="placement must be one of filter, retry"):
        InteractiveSettings(placement="drop")


def place(navmesh, settings, seed, geodesic=8.0):
    start, goal = np.array([0.5, 0.5, 0.0]), np.array([5.5, 3.5, 0.0])
    return place_objects(
        navmesh, start, goal, 0, geodesic, np.random.default_rng(seed), settings, start[:2], 0.18
    ), start


def test_retries_keep_what_a_single_try_drops_and_every_kept_object_fits(hall):
    _, _, navmesh, proxy = hall
    filtered = retried = 0
    for seed in range(10):
        filtered += len(place(navmesh, InteractiveSettings(), seed)[0].kinds)
        placement, start = place(navmesh, InteractiveSettings(placement="retry"), seed)
        retried += len(placement.kinds)
        assert placement.candidates == 16 == len(placement.kinds) + placement.off_navmesh + placement.overlapping
        radii = np.array([kind.footprint for kind in placement.kinds])
        assert (np.hypot(*(placement.xy - start[:2]).T) >= 0.18 + radii + 0.01 - 1e-12).all()
        gaps = np.hypot(*(placement.xy[:, None] - placement.xy[None]).transpose(2, 0, 1))
        need = radii[:, None] + radii[None] + 0.01 - 1e-12
        np.fill_diagonal(gaps, np.inf)
        assert (gaps >= need).all()
        assert (navmesh.island_of(np.column_stack([placement.xy, np.zeros(len(radii))])) == 0).all()
    assert retried >= 0.95 * 160 > filtered  # iGibson's retries place (nearly) every candidate


def test_retried_placement_replays_and_keeps_heavy_objects_off_the_walls(hall):
    _, _, navmesh, proxy = hall
    settings = InteractiveSettings.challenge()
    one, two = place(navmesh, settings, 3)[0], place(navmesh, settings, 3)[0]
    assert one.kinds == two.kinds and np.array_equal(one.xy, two.xy) and np.array_equal(one.yaw, two.yaw)
    heavy = [k for k, kind in enumerate(one.kinds) if kind.name in HEAVY]
    for seed in range(4, 12):
        placement = place(navmesh, settings, seed)[0]
        for kind, (x, y) in zip(placement.kinds, placement.xy):
            r = proxy.rectangles  # every object's footprint circle stays out of the static boxes
            dx = np.maximum(np.maximum(r[:, 0] - x, x - r[:, 2]), 0.0)
            dy = np.maximum(np.maximum(r[:, 1] - y, y - r[:, 3]), 0.0)
            assert np.hypot(dx, dy).min() >= kind.footprint - 0.18 - 0.03  # the island's cell rounding
            heavy += [kind.name] if kind.name in HEAVY else []
    assert heavy  # the challenge mix does place heavy objects


def one_object(name, x, y) -> Placement:
    return Placement((CATALOG[name],), np.array([[x, y]]), np.zeros(1), np.zeros(1, dtype=np.int64), 1, 0, 0)


@pytest.mark.parametrize("name,pushed", [("cracker_box", True), ("book_crate", False)])
def test_the_dynamic_robot_pushes_light_objects_and_not_heavy_ones(hall, name, pushed):
    _, _, _, proxy = hall
    world = DynamicWorld()
    try:
        world.use(proxy)
        world.reset(one_object(name, 1.6, 0.6), (0.6, 0.6), 0.0)
        start = world.positions[0].copy()
        forces, displacement, robot = [], 0.0, []
        for _ in range(30):
            xy, _, _, step = world.drive(0.5, 0.0)
            forces.append(step.force)
            displacement += step.displacement
            robot.append(xy[0])
        moved = np.linalg.norm(world.positions[0] - start)
        assert max(forces) > 1.0  # contact forces are counted
        if pushed:
            assert moved > 0.4 and displacement == pytest.approx(CATALOG[name].mass * moved, rel=0.2)
            assert robot[-1] > 1.2
        else:
            assert moved < 0.02  # the wheels cannot move 30 kg
            half = CATALOG[name].half_extents[0]
            assert robot[-1] < 1.6 - half - 0.18 + 0.01  # held back at the crate's face
    finally:
        world.close()


def test_a_wall_contact_counts_force_but_no_object_displacement(hall):
    _, _, _, proxy = hall
    world = DynamicWorld()
    try:
        world.use(proxy)
        world.reset(one_object("mug", 4.5, 3.0), (5.3, 0.6), -math.pi / 2)  # drive at the wall y = 0
        steps = [world.drive(0.5, 0.0) for _ in range(20)]
        assert any(s[2] for s in steps)  # collided with the static scene
        assert max(s[3].force for s in steps) > 1.0 and sum(s[3].displacement for s in steps) == 0.0
    finally:
        world.close()


def test_navenv_interactivenav_in_the_dynamic_sim_reports_effort_efficiency(hall):
    folder, path, _, _ = hall
    config = NavEnvConfig(
        scenes=(path,),
        navmesh_dir=str(folder / "navmeshes"),
        depth=DepthSensorSettings(width=16, height=16, num_threads=1),
        scene_up="z",
        episode_settings=EpisodeSettings(ratio_threshold=1.0),
        task="interactivenav",
        sim="dynamic",
        interactive=InteractiveSettings.challenge(),
    )
    env = NavEnv(config)
    try:
        env.reset(seed=1)
        assert env.objects is env.dynamic and env.objects.count > 0
        for _ in range(150):
            _, _, terminated, truncated, info = env.step([1.0, 0.1])
            assert set(info["object_positions"].shape) <= {env.objects.count, 3}
            if terminated or truncated:
                break
        if not (terminated or truncated):
            _, _, terminated, _, info = env.step([0.0, 0.0])
        metrics = info["episode"]
        assert terminated and metrics["objects"] == env.objects.count
        assert 0.0 < metrics["effort_efficiency"] <= 1.0 and 0.0 <= metrics["ins"] <= 1.0
        assert metrics["contact_force_sum"] > 0.0  # it drove into walls and objects
    finally:
        env.close()
