"""Laws of PointNav episode generation for arbitrary seeds and counts (hypothesis), on a small room
whose wall makes geodesic and Euclidean distances differ: a seed replays its episodes bit for bit, a
shorter run is a prefix of a longer one, and every episode keeps Habitat's rules."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scenekit.episodes import EpisodeSettings, generate_episodes, validate_episode
from scenekit.navmesh import build_navmesh
from scenekit.seeding import episode_generation_rng
from tests.meshes import walled_room as walled_room_scene

FAST = settings(max_examples=25)
SEEDS = st.integers(0, 2**32 - 1)
RULES = EpisodeSettings(min_geodesic=1.0, max_geodesic=8.0, goal_radius=0.3)


@pytest.fixture(scope="module")
def walled_room():
    """The navmesh of tests.meshes.walled_room (6 x 4 m, a wall round whose end the halves connect)."""
    return build_navmesh(walled_room_scene())


@FAST
@given(seed=SEEDS, count=st.integers(1, 4), first_id=st.integers(0, 1000))
def test_a_seed_replays_its_episodes_and_every_episode_keeps_the_rules(walled_room, seed, count, first_id):
    episodes = generate_episodes(walled_room, "walled_room.glb", count, np.random.default_rng(seed), RULES, first_id)
    again = generate_episodes(walled_room, "walled_room.glb", count, np.random.default_rng(seed), RULES, first_id)
    assert episodes == again
    assert [e.episode_id for e in episodes] == [str(first_id + k) for k in range(count)]
    for episode in episodes:
        start, goal = episode.start_position, episode.goal_position
        assert RULES.min_geodesic <= episode.geodesic_distance <= RULES.max_geodesic
        assert episode.geodesic_distance >= np.linalg.norm(goal - start) > RULES.goal_radius
        assert episode.geodesic_distance == walled_room.geodesic_distance(start, goal)
        assert 0.0 <= episode.start_yaw < 2.0 * math.pi and episode.goal_radius == RULES.goal_radius
        assert episode.scene_id == "walled_room.glb"
        validate_episode(episode, walled_room)


@FAST
@given(seed=SEEDS, shorter=st.integers(1, 3), extra=st.integers(1, 2))
def test_fewer_episodes_from_one_seed_are_a_prefix_of_more(walled_room, seed, shorter, extra):
    longer = generate_episodes(walled_room, "walled_room.glb", shorter + extra, np.random.default_rng(seed), RULES)
    assert (
        generate_episodes(walled_room, "walled_room.glb", shorter, np.random.default_rng(seed), RULES)
        == (longer[:shorter])
    )


@settings(max_examples=10)
@given(seed=st.integers(0, 2**31 - 1))
def test_the_scene_generation_stream_replays_per_seed_and_scene(walled_room, seed):
    def episodes(scene_id: str):
        return generate_episodes(walled_room, "walled_room.glb", 2, episode_generation_rng(seed, scene_id), RULES)

    assert episodes("walled_room") == episodes("walled_room")
    assert episodes("walled_room") != episodes("other_room")  # another scene id, another stream
