"""PointNav episode generation with Habitat's rules on a real navmesh."""

import hashlib

import numpy as np
import pytest

from scenekit.episodes import (
    EpisodeError,
    EpisodeSettings,
    PointNavEpisode,
    generate_episodes,
    load_episodes,
    save_episodes,
    validate_episode,
    validate_episodes,
)
from scenekit.navmesh import build_navmesh
from scenekit.seeding import episode_generation_rng, scene_sequence
from tests.meshes import box, scene_of


def _scene(boxes, name="rooms"):
    return scene_of(*(box(lo, hi) for lo, hi in boxes), name=name)


@pytest.fixture(scope="module")
def two_rooms():
    """Two 6 x 6 m rooms joined by a door in a wall, plus a separate 3 x 3 m platform far away."""
    return build_navmesh(
        _scene(
            [
                ((0, 0, -0.1), (13, 6, 0)),  # floor of both rooms
                ((6, 0, 0), (6.2, 2.5, 2.5)),
                ((6, 3.5, 0), (6.2, 6, 2.5)),  # wall with a 1 m door
                ((30, 0, -0.1), (33, 3, 0)),  # an island of its own
            ]
        )
    )


def test_episodes_follow_habitat_rules(two_rooms):
    s = EpisodeSettings()
    eps = generate_episodes(two_rooms, "rooms.glb", 40, np.random.default_rng(0), s)
    assert len(eps) == 40
    for e in eps:
        assert 1.0 <= e.geodesic_distance <= 30.0
        assert abs(e.start_position[2] - e.goal_position[2]) <= 0.5
        assert two_rooms.island_of(e.start_position) == two_rooms.island_of(e.goal_position) >= 0
        assert two_rooms.geodesic_distance(e.start_position, e.goal_position) == pytest.approx(e.geodesic_distance)
        assert 0 <= e.start_yaw < 2 * np.pi
        assert e.goal_radius == 0.2
        validate_episode(e, two_rooms)
    ratios = [e.geodesic_distance / np.linalg.norm(e.start_position - e.goal_position) for e in eps]
    # straight-line episodes are mostly rejected: many episodes pass through the door
    assert np.mean(np.array(ratios) >= 1.1) > 0.3
    # the small platform (radius < 1.5 m) never hosts an episode
    assert all(e.start_position[0] < 20 for e in eps)


def test_episode_seed_recipe_is_fixed():
    # (seed, first 8 bytes of sha256(scene id), little endian): the recipe episode files were drawn with
    digest = int.from_bytes(hashlib.sha256(b"rooms.glb").digest()[:8], "little")
    assert scene_sequence(7, "rooms.glb").entropy == np.random.SeedSequence([7, digest]).entropy
    expected = np.random.default_rng(np.random.SeedSequence([7, digest])).random(4)
    np.testing.assert_array_equal(episode_generation_rng(7, "rooms.glb").random(4), expected)


def test_same_seed_same_episodes(two_rooms):
    a = generate_episodes(two_rooms, "rooms.glb", 10, episode_generation_rng(7, "rooms.glb"))
    b = generate_episodes(two_rooms, "rooms.glb", 10, episode_generation_rng(7, "rooms.glb"))
    c = generate_episodes(two_rooms, "rooms.glb", 10, episode_generation_rng(8, "rooms.glb"))
    assert a == b
    assert a != c


def test_too_small_scene_is_a_clear_error(two_rooms):
    with pytest.raises(EpisodeError, match="found only 0 of 3 episodes"):
        generate_episodes(
            two_rooms,
            "rooms.glb",
            3,
            np.random.default_rng(0),
            EpisodeSettings(min_geodesic=25.0, max_geodesic=30.0, max_attempts_per_episode=20),
        )


def test_goal_on_another_island_is_rejected(two_rooms):
    start = two_rooms.snap([2.0, 2.0, 0.0])
    goal = two_rooms.snap([31.5, 1.5, 0.0])
    ep = PointNavEpisode("9", "rooms.glb", start, 0.0, goal)
    with pytest.raises(EpisodeError, match="episode 9.*goal is on island .* but the start is on island"):
        validate_episode(ep, two_rooms)
    off = PointNavEpisode("10", "rooms.glb", start, 0.0, np.array([50.0, 50.0, 0.0]))
    with pytest.raises(EpisodeError, match="goal .* is not navigable"):
        validate_episode(off, two_rooms)


def _across_the_door(two_rooms, episode_id="5", scene_id="rooms.glb", **change):
    """An episode from the left room to the right one: its geodesic (via the door) is longer than the
    straight line, so a stored distance can be wrong in ways the straight line cannot reveal."""
    start, goal = two_rooms.snap([5.0, 0.5, 0.0]), two_rooms.snap([7.2, 0.5, 0.0])
    values = {"goal_radius": 0.2, "geodesic_distance": two_rooms.geodesic_distance(start, goal)} | change
    return PointNavEpisode(episode_id, scene_id, start, 0.0, goal, **values)


def test_a_stored_geodesic_that_contradicts_the_navmesh_is_rejected(two_rooms):
    good = _across_the_door(two_rooms)
    assert good.geodesic_distance > np.linalg.norm(good.goal_position - good.start_position) + 2.0
    validate_episode(good, two_rooms)
    short = _across_the_door(two_rooms, geodesic_distance=2.2)  # the straight line, not the way round
    with pytest.raises(
        EpisodeError, match=r"episode 5 \(scene rooms.glb\): stored geodesic_distance 2.2 m contradicts the navmesh"
    ):
        validate_episode(short, two_rooms)


def test_an_episode_of_another_scene_says_so(two_rooms):
    stray = PointNavEpisode("8", "sub/other.ply", np.array([50.0, 50.0, 0.0]), 0.0, np.array([52.0, 50.0, 0.0]))
    with pytest.raises(EpisodeError, match=r"episode 8 .*belongs to scene 'other', not 'rooms' \(scene id mismatch"):
        validate_episode(stray, two_rooms)


def test_an_episode_won_at_the_start_is_rejected_with_a_navmesh_too(two_rooms):
    wide = _across_the_door(two_rooms, goal_radius=3.0)
    with pytest.raises(EpisodeError, match=r"episode 5 .*goal radius 3.0 m reaches the start"):
        validate_episode(wide, two_rooms)


def test_validate_episodes_names_every_bad_episode(two_rooms):
    episodes = [
        _across_the_door(two_rooms, "0"),
        _across_the_door(two_rooms, "1", geodesic_distance=2 * _across_the_door(two_rooms).geodesic_distance),
        _across_the_door(two_rooms, "2"),
        PointNavEpisode("3", "rooms.glb", two_rooms.snap([2.0, 2.0, 0.0]), 0.0, np.array([50.0, 50.0, 0.0])),
    ]
    validate_episodes(episodes[::2], two_rooms, label="eps.json.gz: ")
    with pytest.raises(EpisodeError) as info:
        validate_episodes(episodes, two_rooms, label="eps.json.gz: ")
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith("eps.json.gz: 2 of 4 episodes cannot be used on the navmesh of 'rooms'")
    assert "episode 1 " in message and "contradicts" in message
    assert "episode 3 " in message and "is not navigable" in message
    assert "episode 0 " not in message and "episode 2 " not in message


def test_load_episodes_with_a_navmesh_validates_that_scene(two_rooms, tmp_path):
    wrong = _across_the_door(two_rooms, "1", geodesic_distance=40.0)
    path = save_episodes([_across_the_door(two_rooms, "0"), wrong], tmp_path / "eps.json.gz")
    assert len(load_episodes(path)) == 2  # no navmesh at hand: the file alone is consistent
    with pytest.raises(EpisodeError, match=r"eps.json.gz: 1 of 2 episodes .*episode 1 .*contradicts"):
        load_episodes(path, navmesh=two_rooms)


def test_bad_settings():
    with pytest.raises(EpisodeError, match="min_geodesic < max_geodesic"):
        EpisodeSettings(min_geodesic=5, max_geodesic=2)
    with pytest.raises(
        EpisodeError,
        match=r"EpisodeSettings: unknown key\(s\) \['max_geodesik'\]; "
        r"valid keys: .*'max_geodesic'",
    ):
        EpisodeSettings.from_dict({"max_geodesik": 3})


@pytest.mark.parametrize(
    "values, message",
    [
        ({"goal_radius": 0.0}, r"EpisodeSettings.goal_radius: expected a number in \(0, inf\), got 0.0"),
        ({"ratio_threshold": 0.9}, r"EpisodeSettings.ratio_threshold: expected a number in \[1, inf\), got 0.9"),
        ({"retries_per_goal": 0}, r"EpisodeSettings.retries_per_goal: expected an int in \[1, inf\], got 0"),
        (
            {"min_geodesic": 5.0, "max_geodesic": 2.0},
            r"EpisodeSettings: need min_geodesic < max_geodesic, got 5.0, 2.0",
        ),
    ],
)
def test_bad_settings_name_the_field_range_and_value(values, message):
    with pytest.raises(EpisodeError, match=message):
        EpisodeSettings(**values)


def test_start_and_goal_are_drawn_on_one_big_island_chosen_by_area(two_rooms, monkeypatch):
    """Every draw names the island: the goal's island is drawn in proportion to the big islands'
    areas, and the starts tried for that goal come from the same island."""
    draws = []
    real = two_rooms.sample_navigable

    def recorded(rng, island=None):
        draws.append(island)
        return real(rng, island=island)

    monkeypatch.setattr(two_rooms, "sample_navigable", recorded)
    generate_episodes(two_rooms, "rooms.glb", 60, np.random.default_rng(3), EpisodeSettings())
    big = [isl.id for isl in two_rooms.islands if isl.radius_m >= EpisodeSettings().min_island_radius]
    assert len(big) == 2 and all(island in big for island in draws)
    share = np.mean([island == 1 for island in draws])  # the platform: ~9 % of the big islands' area
    area = two_rooms.islands[1].area_m2 / sum(two_rooms.islands[i].area_m2 for i in big)
    assert 0.3 * area < share < 3 * area


def test_an_episode_across_islands_says_it_can_never_be_reached(two_rooms):
    start, goal = two_rooms.snap([2.0, 2.0, 0.0]), two_rooms.snap([31.5, 1.5, 0.0])
    with pytest.raises(EpisodeError, match=r"but the start is on island \d+; it can never be reached$"):
        validate_episode(PointNavEpisode("9", "rooms.glb", start, 0.0, goal), two_rooms)


def test_validate_episodes_quotes_the_first_few_problems_and_counts_the_rest(two_rooms):
    off = [
        PointNavEpisode(str(k), "rooms.glb", np.array([50.0, 50.0 + k, 0.0]), 0.0, two_rooms.snap([2, 2, 0]))
        for k in range(8)
    ]
    with pytest.raises(EpisodeError) as caught:
        validate_episodes(off, two_rooms, shown=3)
    message = str(caught.value)
    assert message.startswith("8 of 8 episodes") and message.endswith("; ... and 5 more")
    assert "episode 2 " in message and "episode 3 " not in message


def test_equal_shortest_and_longest_geodesics_are_refused():
    with pytest.raises(EpisodeError, match=r"need min_geodesic < max_geodesic, got 3.0, 3.0"):
        EpisodeSettings(min_geodesic=3.0, max_geodesic=3.0)


def test_no_big_enough_island_lists_every_islands_radius_to_the_centimetre(two_rooms):
    radii = [round(i.radius_m, 2) for i in two_rooms.islands]
    assert any(round(i.radius_m, 3) != round(i.radius_m, 2) for i in two_rooms.islands)
    with pytest.raises(EpisodeError) as caught:
        generate_episodes(two_rooms, "rooms.glb", 2, np.random.default_rng(0), EpisodeSettings(min_island_radius=50.0))
    assert str(caught.value) == f"scene 'rooms.glb': no island with radius >= 50.0 m (islands: {radii})"


def test_an_island_radius_of_zero_admits_every_island():
    assert EpisodeSettings(min_island_radius=0.0).min_island_radius == 0.0
