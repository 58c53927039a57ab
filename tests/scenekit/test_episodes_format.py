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


def _raw_episode(**change):
    raw = {
        "episode_id": "4",
        "scene_id": "a.glb",
        "start_position": [0.0, 0.0, 0.0],
        "start_rotation": [0, 0, 0, 1],
        "goals": [{"position": [3.0, 0.0, -4.0], "radius": 0.2}],
        "info": {"geodesic_distance": 5.5},
    }
    raw.update(change)
    return raw


def test_a_truncated_gzip_file_names_the_file(tmp_path):
    path = save_episodes([_episode(i) for i in range(200)], tmp_path / "eps.json.gz")
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(EpisodeError, match=r"eps.json.gz: not a Habitat episodes file \(truncated or damaged gzip"):
        load_episodes(path)
    path.write_bytes(b"\x1f\x8b not gzip at all")
    with pytest.raises(EpisodeError, match="eps.json.gz: not a Habitat episodes file"):
        load_episodes(path)


@pytest.mark.parametrize("name", ["empty.json", "empty.json.gz"])
def test_an_empty_file_names_the_file(tmp_path, name):
    path = tmp_path / name
    path.write_bytes(b"")
    with pytest.raises(EpisodeError, match=f"{name}: the file is empty"):
        load_episodes(path)


def test_a_file_without_episodes_names_the_file(tmp_path):
    path = save_episodes([], tmp_path / "none.json.gz")
    with pytest.raises(EpisodeError, match="none.json.gz: the file holds no episodes"):
        load_episodes(path)


@pytest.mark.parametrize(
    "change, problem",
    [
        ({"start_rotation": [0, 0, 0, 0]}, r"start_rotation \[0, 0, 0, 0\] is not a unit quaternion"),
        ({"start_position": [0.0, float("nan"), 0.0]}, r"start_position .* is not finite"),
        ({"goals": [{"position": [1.0, 0.0, float("inf")]}]}, r"goal position .* is not finite"),
        ({"goals": [{"position": [0.0, 0.0, 0.0], "radius": 0.2}]}, r"start == goal"),
        ({"goals": [{"position": [3.0, 0.0, -4.0], "radius": -0.2}]}, r"goal radius -0.2 m must be > 0"),
        ({"goals": [{"position": [3.0, 0.0, -4.0], "radius": 0}]}, r"goal radius 0.0 m must be > 0"),
        (
            {"goals": [{"position": [3.0, 0.0, -4.0], "radius": 6.0}]},
            r"goal radius 6.0 m reaches the start \(5.00 m away\)",
        ),
        ({"info": {"geodesic_distance": -1.0}}, r"info.geodesic_distance -1.0 m must be a number >= 0"),
        ({"info": {"geodesic_distance": 2.0}}, r"info.geodesic_distance 2.0 m is shorter than the straight line 5.00"),
        ({"start_position": [0.0, 0.0]}, r"missing or malformed field"),
    ],
)
def test_a_bad_episode_value_names_the_file_the_episode_and_the_problem(tmp_path, change, problem):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"episodes": [_raw_episode(episode_id="1"), _raw_episode(**change)]}))
    with pytest.raises(EpisodeError, match=rf"bad.json: episode #1 \(id 4\): {problem}"):
        load_episodes(path)


def test_a_failed_save_leaves_the_old_file_whole_and_no_temporary(tmp_path, monkeypatch):
    path = save_episodes([_episode(0)], tmp_path / "eps.json.gz")
    old = path.read_bytes()

    def disk_full(self, data):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(gzip.GzipFile, "write", disk_full)
    with pytest.raises(OSError, match="No space left"):
        save_episodes([_episode(i) for i in range(50)], path)
    assert path.read_bytes() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["eps.json.gz"]


def test_an_episode_without_a_stored_geodesic_loads_with_nan(tmp_path):
    """``info.geodesic_distance`` is optional in Habitat files: missing, it reads as NaN (unknown)."""
    raw = _raw_episode()
    del raw["info"]
    path = tmp_path / "bare.json"
    path.write_text(json.dumps({"episodes": [raw]}))
    (episode,) = load_episodes(path)
    assert math.isnan(episode.geodesic_distance) and episode.info == {}


@pytest.mark.parametrize("top", [[], {"episode": []}, {"episodes": {}}], ids=["list", "no-episodes", "not-a-list"])
def test_a_file_without_an_episodes_list_names_the_file_and_the_layout(tmp_path, top):
    path = tmp_path / "odd.json"
    path.write_text(json.dumps(top))
    with pytest.raises(EpisodeError) as caught:
        load_episodes(path)
    assert str(caught.value) == f"{path}: expected a JSON object with an 'episodes' list"
