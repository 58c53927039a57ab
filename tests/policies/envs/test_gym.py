"""policies.envs.gym: the registered Gymnasium environments pass Gymnasium's checker, seed through
reset(seed=...), end episodes as Gymnasium defines, render depth beside the map, and vectorize."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dynnav
from policies.envs.gym import ENV_IDS, GymNavEnv
from policies.errors import ConfigError
from tests.policies.tiny_runs import write_room

#: The one checker warning the envs are expected to raise: the goal distance has no upper bound.
UNBOUNDED_DISTANCE = "A Box observation space maximum value is infinity"


@pytest.fixture(scope="module")
def where(tmp_path_factory):
    """Keyword arguments of gymnasium.make for a scene folder with one room in its train split and its own
    data dir (a folder without split folders would warn that it is used for every split)."""
    root = tmp_path_factory.mktemp("gym")
    write_room(root / "scenes" / "train")
    return {"scenes": str(root / "scenes"), "split": "train", "data_dir": str(root / "data")}


def make(env_id="dynnav/PointNav-v0", where=None, **kwargs):
    return gymnasium.make(env_id, depth_size=32, **where, **kwargs)


def test_import_dynnav_registers_the_three_tasks():
    assert dynnav.ENV_IDS is ENV_IDS
    assert set(ENV_IDS) == {"dynnav/PointNav-v0", "dynnav/SocialNav-v0", "dynnav/InteractiveNav-v0"}
    for env_id, task in ENV_IDS.items():
        spec = gymnasium.spec(env_id)
        assert spec.entry_point == "policies.envs.gym:GymNavEnv" and spec.kwargs == {"task": task}
        assert spec.max_episode_steps is None  # the task's own 500-step limit truncates, no wrapper
    assert dynnav.register_envs() == tuple(ENV_IDS)  # registering again changes nothing


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_every_registered_env_passes_gymnasiums_env_checker(env_id, where):
    env = make(env_id, where)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env.unwrapped)  # spaces, reset seeding, determinism, no shared data, render, close
    finally:
        env.close()
    unexpected = [str(w.message) for w in caught if UNBOUNDED_DISTANCE not in str(w.message)]
    assert not unexpected, unexpected
    assert env.unwrapped.env.task.name == ENV_IDS[env_id]


def test_spaces_are_the_documented_boxes_and_crop_shrinks_the_depth(where):
    env = make(where=where)
    space = env.observation_space
    assert isinstance(space, gymnasium.spaces.Dict) and set(space) == {"depth", "state"}
    assert space["depth"].shape == (1, 32, 32) and space["depth"].dtype == np.float32
    assert (space["depth"].low == 0).all() and (space["depth"].high == 1).all()
    assert space["state"].shape == (5,) and space["state"].low.tolist() == [0, -1, -1, -1, -1]
    assert env.action_space == gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)
    cropped = make(where=where, augment="crop")
    assert cropped.observation_space["depth"].shape == (1, 29, 29)  # round(32 * 0.92)
    obs, _ = cropped.reset(seed=0)
    assert obs["depth"].shape == (1, 29, 29) and obs in cropped.observation_space
    env.close()
    cropped.close()


def test_the_same_seed_replays_the_episodes_and_another_seed_does_not(where):
    env = make("dynnav/SocialNav-v0", where)

    def episodes(seed):
        first = env.reset(seed=seed)
        later = [env.reset() for _ in range(2)]
        return [(obs["depth"].copy(), obs["state"].copy(), info["episode_id"]) for obs, info in [first, *later]]

    one, again, other = episodes(5), episodes(5), episodes(6)
    for (d1, s1, id1), (d2, s2, id2) in zip(one, again):
        assert id1 == id2 and np.array_equal(d1, d2) and np.array_equal(s1, s2)
    assert len({ep for _, _, ep in one}) == 3  # reset() goes on to new episodes
    assert [ep for _, _, ep in one] != [ep for _, _, ep in other]
    env.close()


def test_augment_dyn_n_sets_the_pedestrians_and_keeps_the_tasks_minimum(where):
    pointnav = make(where=where, augment="dyn:4")
    _, info = pointnav.reset(seed=0)
    assert info["pedestrian_positions"].shape == (4, 3)
    socialnav = make("dynnav/SocialNav-v0", where, augment="dyn:1")
    _, info = socialnav.reset(seed=0)
    assert info["pedestrian_positions"].shape == (3, 3)  # SocialNav's own 3
    plain = make(where=where)
    _, info = plain.reset(seed=0)
    assert "pedestrian_positions" not in info
    for env in (pointnav, socialnav, plain):
        env.close()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"augment": "dyn:0-6"}, "set_pedestrian_count"),
        ({"augment": "dyn:2", "pedestrians": 1}, "not both"),
        ({"augment": "blur"}, "'blur' is not an operator"),
        ({"render_mode": "human"}, "valid are None and 'rgb_array'"),
        ({"split": "val7", "scenes": "procgen-mini"}, "no split 'val7'"),
        ({"pedestrians": 101}, "pedestrians"),
    ],
)
def test_bad_arguments_fail_naming_the_value(where, kwargs, message):
    with pytest.raises(ConfigError, match=message):
        GymNavEnv(**{**where, "depth_size": 32, **kwargs})


def test_episodes_come_from_a_habitat_file_when_given(where, tmp_path):
    from policies.envs.scenes import evaluation_episodes, prepare_scenes, resolve_scenes
    from scenekit.episodes import load_episodes

    scenes = prepare_scenes(resolve_scenes(where["scenes"], "train", where["data_dir"]), progress=False)
    path = evaluation_episodes(scenes, 3, seed=4, folder=tmp_path, progress=False)
    ids = [episode.episode_id for episode in load_episodes(path)]
    env = make(where=where, episodes=str(path))
    seen = {env.reset(seed=k)[1]["episode_id"] for k in range(8)}
    assert seen <= set(ids) and len(seen) > 1  # drawn from the file, more than one of them
    assert env.reset(options={"episode_index": 2})[1]["episode_id"] == ids[2]
    env.close()
    with pytest.raises(ConfigError, match="no such file"):
        GymNavEnv(**where, episodes=str(tmp_path / "none.json.gz"))


def test_the_500_step_limit_truncates_and_a_stop_terminates(where):
    env = make(where=where)
    env.reset(seed=1)
    for step in range(1, 501):
        obs, reward, terminated, truncated, info = env.step(np.array([0.0, 1.0], np.float32))  # turn in place
        assert isinstance(reward, float)
        if terminated or truncated:
            break
    assert (step, terminated, truncated, info["termination"]) == (500, False, True, "timeout")
    assert info["metrics"]["steps"] == 500.0 and "episode" not in info  # info["episode"] is left to wrappers
    env.reset(seed=1)
    _, _, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert terminated and not truncated and info["termination"] in ("success", "stopped_far")
    env.close()


def test_rgb_array_render_is_depth_beside_the_map_and_follows_the_agent(where):
    env = make("dynnav/SocialNav-v0", where, render_mode="rgb_array")
    obs, _ = env.reset(seed=2)
    first = env.render()
    assert first.shape == (256, 512, 3) and first.dtype == np.uint8
    grey = np.round(obs["depth"][0] * 255).astype(np.uint8)  # the left panel is the depth frame, scaled 8x
    assert np.array_equal(first[::8, :256:8, 0], grey) and np.array_equal(first[:, :256, 0], first[:, :256, 2])
    for _ in range(5):
        env.step(np.array([1.0, 0.0], np.float32))
    assert not np.array_equal(env.render()[:, 256:], first[:, 256:])  # the map shows the move
    env.close()
    quiet = make(where=where)
    quiet.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert quiet.render() is None
    quiet.close()


def test_a_sync_vector_env_of_two_tasks_steps_and_autoresets(where):
    envs = gymnasium.vector.SyncVectorEnv(
        [
            lambda: make("dynnav/PointNav-v0", where, max_episode_steps=4),
            lambda: make("dynnav/SocialNav-v0", where, max_episode_steps=4),
        ]
    )
    obs, _ = envs.reset(seed=0)
    assert obs["depth"].shape == (2, 1, 32, 32) and obs["state"].shape == (2, 5)
    action = np.array([[0.5, 0.5], [0.5, -0.5]], np.float32)
    steps = [envs.step(action) for _ in range(6)]
    for obs, rewards, terminated, truncated, infos in steps:
        assert obs in envs.observation_space and rewards.shape == (2,) and np.isfinite(rewards).all()
    assert [s[2].any() for s in steps] == [False] * 6  # no stop or pedestrian collision ended one early
    assert [s[3].tolist() for s in steps][3] == [True, True]  # the 4-step limit of gymnasium.make truncates
    obs, rewards, terminated, truncated, _ = steps[4]  # Gymnasium's next-step autoreset: a new episode
    assert rewards.tolist() == [0.0, 0.0] and not (terminated | truncated).any()
    assert (obs["state"][:, 3:] == 0).all()  # no previous action at an episode start
    assert np.allclose(steps[5][0]["state"][:, 3:], action)
    envs.close()
