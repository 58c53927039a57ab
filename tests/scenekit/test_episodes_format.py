"""Habitat PointNav json.gz layout: frame conversion and round trips."""

import gzip
import json
import math

import numpy as np
import pytest

from scenekit.episodes import (
    EpisodeError,
    PointNavEpisode,
    habitat_rotation_to_yaw,
    habitat_to_world,
    load_episodes,
    save_episodes,
    world_to_habitat,
    yaw_to_habitat_rotation,
)


def _episode(i=0, yaw=0.3):
    return PointNavEpisode(
        episode_id=str(i),
        scene_id="apt_000.glb",
        start_position=np.array([1.0, 2.0, 0.05]),
        start_yaw=yaw,
        goal_position=np.array([-3.0, 4.5, 0.0]),
        goal_radius=0.2,
        geodesic_distance=6.25,
    )


def test_position_conversion_is_habitat_y_up():
    # world +z (up) is habitat +y; world +y is habitat -z
    assert world_to_habitat([1.0, 2.0, 3.0]) == [1.0, 3.0, -2.0]
    np.testing.assert_array_equal(habitat_to_world([1.0, 3.0, -2.0]), [1.0, 2.0, 3.0])


@pytest.mark.parametrize("yaw", [0.0, 0.5, math.pi / 2, 2.5, -2.0, -math.pi + 1e-3])
def test_rotation_round_trip(yaw):
    assert habitat_rotation_to_yaw(yaw_to_habitat_rotation(yaw)) == pytest.approx(yaw, abs=1e-12)


def test_identity_rotation_looks_along_habitat_minus_z():
    # Habitat's agent with the identity rotation looks along -z_h, which is world +y (yaw pi/2)
    assert habitat_rotation_to_yaw([0, 0, 0, 1]) == pytest.approx(math.pi / 2)


def test_save_load_round_trip_is_exact(tmp_path):
    episodes = [_episode(i, yaw=0.1 * i) for i in range(5)]
    path = save_episodes(episodes, tmp_path / "eps.json.gz")
    back = load_episodes(path)
    assert len(back) == 5
    for a, b in zip(episodes, back):
        assert a.episode_id == b.episode_id and a.scene_id == b.scene_id
        np.testing.assert_allclose(a.start_position, b.start_position, atol=1e-12)
        np.testing.assert_allclose(a.goal_position, b.goal_position, atol=1e-12)
        assert a.start_yaw == pytest.approx(b.start_yaw, abs=1e-12)
        assert a.geodesic_distance == b.geodesic_distance


def test_written_file_is_habitat_layout(tmp_path):
    path = save_episodes([_episode()], tmp_path / "eps.json.gz")
    data = json.loads(gzip.open(path, "rt").read())
    ep = data["episodes"][0]
    assert set(ep) == {"episode_id", "scene_id", "start_position", "start_rotation", "goals", "info"}
    assert ep["start_position"] == [1.0, 0.05, -2.0]
    assert ep["goals"] == [{"position": [-3.0, 0.0, -4.5], "radius": 0.2}]
    assert ep["info"] == {"geodesic_distance": 6.25}
    assert len(ep["start_rotation"]) == 4


def test_same_episodes_same_bytes(tmp_path):
    a = save_episodes([_episode()], tmp_path / "a.json.gz").read_bytes()
    b = save_episodes([_episode()], tmp_path / "b.json.gz").read_bytes()
    assert a == b


def test_reads_a_habitat_file_with_extra_fields(tmp_path):
    raw = {
        "episodes": [
            {
                "episode_id": 7,
                "scene_id": "data/scene_datasets/gibson/Adrian.glb",
                "start_position": [0.5, 0.1, 1.0],
                "start_rotation": [0, 0.7071068, 0, 0.7071068],
                "goals": [{"position": [2.0, 0.1, -1.0], "radius": None}],
                "info": {"geodesic_distance": 3.1, "difficulty": "easy"},
                "shortest_paths": None,
            }
        ]
    }
    path = tmp_path / "habitat.json"
    path.write_text(json.dumps(raw))
    (ep,) = load_episodes(path)
    assert ep.episode_id == "7"
    np.testing.assert_allclose(ep.start_position, [0.5, -1.0, 0.1])
    assert ep.goal_radius == 0.2
    assert ep.info == {"difficulty": "easy"}
    # 90 deg about +y turns habitat's -z forward into -x: world yaw pi
    assert abs(abs(ep.start_yaw) - math.pi) < 1e-6


def test_bad_files_name_file_and_episode(tmp_path):
    with pytest.raises(EpisodeError, match="no such episodes file"):
        load_episodes(tmp_path / "missing.json.gz")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(EpisodeError, match="bad.json: not a Habitat episodes file"):
        load_episodes(bad)
    nogoal = tmp_path / "nogoal.json"
    nogoal.write_text(
        json.dumps(
            {
                "episodes": [
                    {
                        "episode_id": "3",
                        "scene_id": "a.glb",
                        "start_position": [0, 0, 0],
                        "start_rotation": [0, 0, 0, 1],
                    }
                ]
            }
        )
    )
    with pytest.raises(EpisodeError, match=r"nogoal.json: episode #0 \(id 3\).*goals"):
        load_episodes(nogoal)
