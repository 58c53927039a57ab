"""policies.envs.NavEnv on tiny hand-built scenes: observations, the paper's reward on scripted moves,
episode ends, determinism, egomotion, pedestrians, episode sources, scene switching and bad input."""

from __future__ import annotations

import dataclasses
import hashlib
import math
import pickle

import numpy as np
import pytest

from policies.envs import NavEnv, NavEnvConfig, NavEnvError
from scenekit.episodes import EpisodeError, EpisodeSettings, PointNavEpisode, generate_episodes, save_episodes
from scenekit.navmesh import NavMeshSettings
from scenekit.render.depth import DepthSensor, DepthSensorSettings
from scenekit.robot import RobotSpec
from tests.meshes import room_boxes as room
from tests.meshes import write_boxes

DEPTH = DepthSensorSettings(width=32, height=32, num_threads=1)
EASY = EpisodeSettings(ratio_threshold=1.0)  # keep straight episodes too: tiny rooms have few others


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("scenes")
    return {
        "corridor": write_boxes(folder / "corridor.ply", room(8.0, 1.2)),
        "narrow": write_boxes(folder / "narrow.ply", room(8.0, 0.9)),
        "room": write_boxes(folder / "room.ply", room(5.0, 4.0, inside=[(2.0, 1.5, 0.0, 2.8, 2.3, 0.7)])),
        "two_rooms": write_boxes(folder / "two_rooms.ply", room(3.0, 3.0) + room(3.0, 3.0, x=4.0)),
        "folder": folder,
    }


def config(scenes, names=("corridor",), **changes) -> NavEnvConfig:
    base = NavEnvConfig(
        scenes=tuple(scenes[n] for n in names),
        navmesh_dir=str(scenes["folder"] / "navmeshes"),
        depth=DEPTH,
        scene_up="z",
        episode_settings=EASY,
    )
    return dataclasses.replace(base, **changes)


def corridor_episode(start_x, goal_x, yaw=0.0, y=0.6, episode_id="scripted") -> PointNavEpisode:
    return PointNavEpisode(
        episode_id,
        "corridor.ply",
        np.array([start_x, y, 0.0]),
        yaw,
        np.array([goal_x, y, 0.0]),
        geodesic_distance=abs(goal_x - start_x),
    )


@pytest.fixture(scope="module")
def corridor_env(scenes):
    env = NavEnv(config(scenes))
    yield env
    env.close()


def run(env, actions):
    return [env.step(a) for a in actions]


# ------------------------------------------------------------------ observations
def test_observations_match_the_model_contract(corridor_env):
    obs, info = corridor_env.reset(options={"episode": corridor_episode(1.0, 6.0)})
    assert set(obs) == {"depth", "state"}
    assert obs["depth"].shape == (1, 32, 32) and obs["depth"].dtype == np.float32
    assert obs["state"].shape == (5,) and obs["state"].dtype == np.float32
    assert 0.0 <= obs["depth"].min() and obs["depth"].max() <= 1.0
    assert obs["state"][0] == pytest.approx(5.0, abs=1e-5)  # goal 5 m straight ahead
    assert obs["state"][1:3] == pytest.approx([1.0, 0.0], abs=1e-6)
    assert list(obs["state"][3:]) == [0.0, 0.0]  # no previous action at reset
    space = corridor_env.observation_space
    assert space["depth"].shape == (1, 32, 32) and space["state"].shape == (5,)
    obs, *_ = corridor_env.step(np.array([0.7, -2.0]))
    assert obs["state"][3:] == pytest.approx([0.7, -1.0])  # the clipped action
    assert obs["state"][1] ** 2 + obs["state"][2] ** 2 == pytest.approx(1.0, abs=1e-6)
    assert info["position"] == pytest.approx([1.0, 0.6, 0.0]) and info["yaw"] == 0.0


def test_info_reports_pose_flags_and_ids(corridor_env):
    corridor_env.reset(options={"episode": corridor_episode(1.0, 6.0, episode_id="e7")})
    _, _, _, _, info = corridor_env.step([1.0, 0.0])
    assert info["position"] == pytest.approx([1.05, 0.6, 0.0]) and info["yaw"] == 0.0
    assert info["collided"] is False and info["backward"] is False and info["stopped"] is False
    assert info["scene_id"] == "corridor" and info["episode_id"] == "e7" and info["step"] == 1
    assert "pedestrian_positions" not in info


# ------------------------------------------------------------------ reward on scripted moves
def test_driving_straight_at_the_goal_earns_the_distance_minus_the_slack(corridor_env):
    corridor_env.reset(options={"episode": corridor_episode(1.0, 6.0)})
    for _, reward, terminated, truncated, info in run(corridor_env, [[1.0, 0.0]] * 10):
        assert reward == pytest.approx(0.05 - 0.002, abs=1e-3)
        assert not (terminated or truncated or info["collided"])
    assert info["position"][0] == pytest.approx(1.5)


def test_driving_backwards_pays_the_backward_penalty(corridor_env):
    corridor_env.reset(options={"episode": corridor_episode(3.0, 6.0)})
    _, reward, _, _, info = corridor_env.step([-1.0, 0.0])
    assert info["backward"] and not info["collided"]
    assert reward == pytest.approx(-0.05 - 0.002 - 0.02, abs=1e-3)


def test_hitting_the_end_wall_pays_the_collision_penalty(corridor_env):
    corridor_env.reset(options={"episode": corridor_episode(7.3, 3.0)})
    results = run(corridor_env, [[1.0, 0.0]] * 15)
    last = results[-1]
    assert last[4]["collided"] and last[4]["position"][0] < 8.0 - 0.18
    assert last[1] == pytest.approx(-0.002 - 0.02, abs=1e-6)  # stuck: no progress, slack + collision
    assert not results[0][4]["collided"]


def test_stopping_within_0_2_m_succeeds_with_the_bonus(corridor_env):
    corridor_env.reset(options={"episode": corridor_episode(5.5, 6.0)})
    run(corridor_env, [[1.0, 0.0]] * 7)  # 0.35 m: 0.15 m short of the goal
    _, reward, terminated, truncated, info = corridor_env.step([0.0, 0.0])
    assert terminated and not truncated and info["stopped"]
    assert info["termination"] == "success"
    assert reward == pytest.approx(10.0 - 0.002, abs=1e-6)
    metrics = info["episode"]
    assert metrics["success"] == 1.0 and metrics["spl"] == pytest.approx(1.0) and metrics["steps"] == 8.0
    with pytest.raises(NavEnvError, match="reset"):
        corridor_env.step([1.0, 0.0])


def test_stopping_farther_than_0_2_m_fails(corridor_env):
    corridor_env.reset(options={"episode": corridor_episode(5.5, 6.0)})
    run(corridor_env, [[1.0, 0.0]] * 5)  # 0.25 m short
    _, reward, terminated, _, info = corridor_env.step([0.05, -0.05])
    assert terminated and info["termination"] == "stopped_far"
    assert reward == pytest.approx(-0.002, abs=1e-6)
    assert info["episode"]["success"] == 0.0 and info["episode"]["distance_to_goal"] == pytest.approx(0.25, abs=0.02)


def test_the_stop_threshold_is_exactly_10_percent(corridor_env):
    corridor_env.reset(options={"episode": corridor_episode(2.0, 6.0)})
    _, _, terminated, _, info = corridor_env.step([0.1, 0.0])  # exactly 10%: still a move
    assert not terminated and not info["stopped"] and info["position"][0] == pytest.approx(2.005)
    _, _, terminated, _, info = corridor_env.step([-0.1, 0.0999])
    assert not terminated and info["backward"]
    _, _, terminated, _, info = corridor_env.step([0.0999, -0.0999])
    assert terminated and info["stopped"]


def test_with_the_stop_off_a_box_action_drives_slowly_and_the_episode_goes_on(corridor_env):
    assert corridor_env.stop_enabled
    corridor_env.reset(options={"episode": corridor_episode(5.5, 6.0)})
    run(corridor_env, [[1.0, 0.0]] * 7)  # 0.15 m short of the goal: a stop here would succeed
    corridor_env.set_stop_enabled(False)
    try:
        _, reward, terminated, truncated, info = corridor_env.step([0.05, 0.0])
        assert not (terminated or truncated) and not info["stopped"]
        assert info["position"][0] == pytest.approx(5.85 + 0.0025)  # 5% of 0.05 m per step
        assert reward == pytest.approx(0.0025 - 0.002, abs=1e-4)  # progress - slack, no bonus (field: 5 cm cells)
        _, reward, terminated, _, info = corridor_env.step([-0.05, 0.05])
        assert not terminated and info["backward"]
        assert reward == pytest.approx(-0.0025 - 0.002 - 0.02, abs=1e-4)
        with pytest.raises(NavEnvError, match="set_stop_enabled: expected True or False, got 1"):
            corridor_env.set_stop_enabled(1)
    finally:
        corridor_env.set_stop_enabled(True)
    _, reward, terminated, _, info = corridor_env.step([0.0, 0.0])  # on again: the same action stops
    assert terminated and info["termination"] == "success" and reward == pytest.approx(10.0 - 0.002, abs=1e-6)


def test_500_steps_truncate_the_episode(corridor_env):
    corridor_env.reset(options={"episode": corridor_episode(2.0, 6.0)})
    for k in range(1, 501):
        _, _, terminated, truncated, info = corridor_env.step([0.0, 1.0])  # turning in place
        assert not terminated and truncated == (k == 500)
    assert info["termination"] == "timeout" and info["episode"]["timeout"] == 1.0
    assert info["episode"]["steps"] == 500.0


def test_spl_is_the_shortest_path_over_the_travelled_path(corridor_env):
    obs, info = corridor_env.reset(options={"episode": corridor_episode(2.0, 5.0)})
    positions = [info["position"]]
    for k in range(300):  # weave towards the goal using the observed goal heading, stop within 0.15 m
        distance, heading = float(obs["state"][0]), math.atan2(obs["state"][2], obs["state"][1])
        turn = float(np.clip(2.0 * heading + 1.5 * math.sin(k / 4.0), -1.0, 1.0))
        obs, _, done, _, info = corridor_env.step([0.0, 0.0] if distance < 0.15 else [1.0, turn])
        positions.append(info["position"])
        if done:
            break
    metrics = info["episode"]
    travelled = np.linalg.norm(np.diff(np.array(positions), axis=0), axis=1).sum()
    assert metrics["success"] == 1.0 and metrics["path_length"] == pytest.approx(travelled)
    assert travelled > 3.05
    assert metrics["spl"] == pytest.approx(3.0 / max(3.0, travelled))


# ------------------------------------------------------------------ determinism and egomotion
def test_the_same_seed_replays_the_same_episode_bit_for_bit(scenes):
    cfg = config(scenes, ("room",), task="socialnav", pedestrians=2)
    actions = np.random.default_rng(1).uniform(-1, 1, (50, 2))
    runs = []
    for attempt in range(3):
        env = NavEnv(cfg) if attempt < 2 else runs[0][0]
        obs, info = env.reset(seed=42)
        frames, rewards, crowds = [obs], [], [info["pedestrian_positions"]]
        for a in actions:
            obs, reward, terminated, truncated, info = env.step(a)
            frames.append(obs)
            rewards.append(reward)
            crowds.append(info["pedestrian_positions"])
            if terminated or truncated:
                break
        runs.append((env, frames, rewards, crowds))
    (_, f0, r0, c0), *others = runs
    for _, frames, rewards, crowd in others:
        assert len(frames) == len(f0) and rewards == r0
        assert all(
            np.array_equal(a["depth"], b["depth"]) and np.array_equal(a["state"], b["state"])
            for a, b in zip(frames, f0)
        )
        assert all(np.array_equal(a, b) for a, b in zip(crowd, c0))
    assert len(r0) >= 10
    other = NavEnv(cfg)
    _, info = other.reset(seed=43)
    assert not np.array_equal(info["pedestrian_positions"], c0[0])


#: sha256 of rollout_record's 150 steps on the room, recorded before issue 18's env-step work (the depth
#: sensor's ray fill, the world's clearance skip, the workers' transfer): the same seed must keep giving
#: these rewards, flags, poses, states and pedestrians bit for bit. Re-record only for a deliberate change.
ROLLOUT_DIGESTS = {
    "pointnav": "0c0cd64a2c3e14240bc0c05ee28843de6c4e0b00681324e5b57247b359a8b026",
    "socialnav": "918d863c7cf23ab37adc46976d076b13f8ca0260300c63b4cdc6d26b801c8b42",
}


def rollout_record(env, steps: int = 150, reference=None) -> str:
    """Hex sha256 of a fixed-seed rollout of ``env`` (random actions, auto-resets with seeds 0, 1, ...): per
    step the reward, flags, termination, position, yaw, state observation and pedestrians (not the depth:
    its last bits are open3d's CPU's). ``reference``: a DepthSensor each depth frame must equal exactly."""
    digest = hashlib.sha256()
    actions = np.random.default_rng(7).uniform((-0.3, -1.0), (1.0, 1.0), (steps, 2))  # mostly forward: into walls
    episode = 0
    obs, info = env.reset(seed=episode)
    for k in range(steps + 1):
        digest.update(obs["state"].tobytes() + info["position"].tobytes() + repr(float(info["yaw"])).encode())
        if "pedestrian_positions" in info:
            digest.update(info["pedestrian_positions"].tobytes())
        if reference is not None:
            assert obs["depth"][0].tobytes() == reference.render(info["position"], info["yaw"]).tobytes()
        if k == steps:
            break
        obs, reward, terminated, truncated, info = env.step(actions[k])
        digest.update(repr((float(reward), terminated, truncated, info.get("termination"))).encode())
        if terminated or truncated:
            episode += 1
            obs, info = env.reset(seed=episode)
    return digest.hexdigest()


@pytest.mark.parametrize("task", ["pointnav", "socialnav"])
def test_a_fixed_seed_rollout_replays_its_recorded_digest(scenes, task):
    env = NavEnv(config(scenes, ("room",), task=task))
    try:
        # the env's level camera fills one image row of rays; a pitch of 1e-300 deg (the same float32 camera
        # basis) takes the full (right, up, forward) product: the frames must be the same bit for bit
        tilted = dataclasses.replace(DEPTH, pitch_deg=1e-300)
        reference = DepthSensor(env.source.assets("room").scene, tilted) if task == "pointnav" else None
        assert rollout_record(env, reference=reference) == ROLLOUT_DIGESTS[task]
    finally:
        env.close()


def test_the_egomotion_goal_matches_the_true_relative_goal(scenes):
    env = NavEnv(config(scenes, ("room",)))
    obs, info = env.reset(seed=5)
    rng = np.random.default_rng(2)
    for _ in range(200):
        goal = env.episode.goal_position
        offset = goal[:2] - info["position"][:2]
        c, s = math.cos(info["yaw"]), math.sin(info["yaw"])
        local = np.array([c * offset[0] + s * offset[1], -s * offset[0] + c * offset[1]])
        distance, heading = env.goal_from_egomotion()
        assert distance == pytest.approx(np.hypot(*local), abs=1e-9)
        assert obs["state"][0] == pytest.approx(np.hypot(*local), abs=1e-5)
        if distance > 1e-3:
            assert obs["state"][1:3] == pytest.approx(local / np.hypot(*local), abs=1e-5)
            assert math.remainder(heading - math.atan2(local[1], local[0]), 2 * math.pi) == pytest.approx(0, abs=1e-9)
        obs, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 2))
        if terminated or truncated:
            obs, info = env.reset()


def test_egomotion_noise_drifts_but_stays_deterministic(scenes):
    cfg = config(scenes, ("room",), egomotion_noise=0.1)
    states = []
    for _ in range(2):
        env = NavEnv(cfg)
        env.reset(seed=9)
        for _ in range(40):
            obs, *_ = env.step([1.0, 0.3])
        states.append(obs["state"])
    assert np.array_equal(states[0], states[1])
    true = np.linalg.norm(env.episode.goal_position[:2] - env._position[:2])
    assert abs(float(states[0][0]) - true) > 1e-3


# ------------------------------------------------------------------ pedestrians
def test_pedestrians_are_visible_to_the_depth_camera(scenes):
    env = NavEnv(config(scenes, ("room",), task="socialnav"))
    obs, info = env.reset(seed=3)
    assert info["pedestrian_positions"].shape == (3, 3)
    nearer = 0
    for _ in range(40):  # a full turn in place
        static = env.assets.depth.render(info["position"], info["yaw"])
        assert (obs["depth"][0] <= static + 1e-6).all()  # people only add nearer surfaces
        nearer += int((obs["depth"][0] < static - 0.01).any())
        obs, _, terminated, _, info = env.step([0.0, 1.0])
        if terminated:
            break
    assert nearer >= 3
    plain = NavEnv(config(scenes, ("room",)))
    obs, info = plain.reset(seed=3)
    assert np.array_equal(obs["depth"][0], plain.assets.depth.render(info["position"], info["yaw"]))


@pytest.mark.parametrize("task,pedestrians", [("socialnav", None), ("pointnav", 3)])
def test_a_pedestrian_collision_ends_the_episode(scenes, task, pedestrians):
    env = NavEnv(config(scenes, ("narrow",), task=task, pedestrians=pedestrians))
    episode = PointNavEpisode("wait", "narrow.ply", np.array([4.0, 0.45, 0.0]), 0.0, np.array([7.0, 0.45, 0.0]))
    collisions = 0
    for seed in range(6):
        env.reset(seed=seed, options={"episode": episode})
        for _ in range(250):  # turn in place until someone walks into the agent
            _, reward, terminated, truncated, info = env.step([0.0, 1.0])
            assert info["pedestrian_collision"] == (info["min_pedestrian_distance"] <= 0.3)
            if terminated:
                collisions += 1
                assert info["termination"] == "pedestrian_collision" and info["episode"]["success"] == 0.0
                assert info["episode"]["pedestrian_collisions"] == 1.0
                assert info["episode"]["min_pedestrian_distance"] <= 0.3
                assert reward == pytest.approx(-0.002, abs=1e-9)
                break
    assert collisions >= 2


def test_the_pedestrian_count_can_change_between_episodes(scenes):
    env = NavEnv(config(scenes, ("room",)))
    _, info = env.reset(seed=0)
    assert env.pedestrian_count == 0 and "pedestrian_positions" not in info
    env.set_pedestrian_count(2)
    _, info = env.reset()
    assert info["pedestrian_positions"].shape == (2, 3)
    _, _, _, _, info = env.step([1.0, 0.0])
    assert info["pedestrian_positions"].shape == (2, 3)
    with pytest.raises(NavEnvError, match="set_pedestrian_count"):
        env.set_pedestrian_count(-1)


# ------------------------------------------------------------------ episode sources and scenes
def test_episodes_from_a_json_gz_file(scenes, tmp_path):
    from scenekit.navmesh import NavMeshSettings
    from scenekit.navmesh.cache import ensure_navmesh

    _, navmesh = ensure_navmesh(scenes["room"], NavMeshSettings(), scenes["folder"] / "navmeshes", up="z")
    episodes = generate_episodes(navmesh, "room.ply", 5, np.random.default_rng(0), EASY)
    path = save_episodes(episodes, tmp_path / "room.json.gz")
    env = NavEnv(config(scenes, ("room",), episodes=str(path), episode_order="sequential"))
    assert env.episode_count == 5
    for k in range(6):
        _, info = env.reset()
        ep = episodes[k % 5]
        assert env.episode.episode_id == ep.episode_id
        assert info["position"][:2] == pytest.approx(ep.start_position[:2], abs=0.01)
    env.reset(options={"episode_index": 3})
    assert env.episode.episode_id == episodes[3].episode_id
    shuffled = NavEnv(config(scenes, ("room",), episodes=str(path)))
    shuffled.reset(seed=1)
    assert shuffled.episode.episode_id in {ep.episode_id for ep in episodes}


def test_episodes_sampled_on_the_fly_are_valid_and_seeded(scenes):
    env = NavEnv(config(scenes, ("room",)))
    seen = []
    for seed in (3, 3, 4):
        _, info = env.reset(seed=seed)
        ep = env.episode
        navmesh = env.assets.navmesh
        assert navmesh.island_of(ep.start_position) == navmesh.island_of(ep.goal_position) >= 0
        assert 1.0 <= ep.geodesic_distance <= 30.0
        seen.append((ep.start_position.tolist(), ep.goal_position.tolist(), ep.start_yaw))
    assert seen[0] == seen[1] and seen[0] != seen[2]


def test_scenes_switch_between_episodes_and_stay_cached(scenes):
    env = NavEnv(config(scenes, ("room", "corridor"), scene_order="sequential", episodes_per_scene=2))
    names, assets = [], []
    for _ in range(6):
        env.reset()
        names.append(env.assets.scene_id)
        assets.append(env.assets)
    assert names == ["room", "room", "corridor", "corridor", "room", "room"]
    assert assets[4] is assets[0]  # no reload
    shuffled = NavEnv(config(scenes, ("room", "corridor"), episodes_per_scene=1))
    order = []
    for _ in range(8):
        shuffled.reset()
        order.append(shuffled.assets.scene_id)
    assert sorted(order[:2]) == sorted(order[2:4]) == ["corridor", "room"]  # each cycle visits both


def test_a_bad_episodes_file_is_reported_with_its_name(scenes, tmp_path):
    bad = tmp_path / "broken.json.gz"
    bad.write_bytes(b"not gzip at all")
    with pytest.raises(EpisodeError, match="broken.json.gz"):
        NavEnv(config(scenes, ("room",), episodes=str(bad)))


def test_a_goal_on_another_island_names_the_episode(scenes, tmp_path):
    across = PointNavEpisode("17", "two_rooms.ply", np.array([1.5, 1.5, 0.0]), 0.0, np.array([5.5, 1.5, 0.0]))
    path = save_episodes([across], tmp_path / "across.json.gz")
    env = NavEnv(config(scenes, ("two_rooms",), episodes=str(path)))
    with pytest.raises(EpisodeError, match=r"episode 17 .*island.*never be reached"):
        env.reset()
    with pytest.raises(EpisodeError, match="episode 17"):
        NavEnv(config(scenes, ("two_rooms",))).reset(options={"episode": across})


def test_every_file_episode_whose_stored_geodesic_contradicts_the_navmesh_is_named(scenes, tmp_path):
    good = [corridor_episode(1.0, 6.0, episode_id="1"), corridor_episode(2.0, 4.0, episode_id="2")]
    long = dataclasses.replace(corridor_episode(1.0, 6.0, episode_id="7"), geodesic_distance=20.0)
    longer = dataclasses.replace(corridor_episode(1.0, 7.0, episode_id="9"), geodesic_distance=8.5)
    path = save_episodes([good[0], long, good[1], longer], tmp_path / "wrong.json.gz")
    env = NavEnv(config(scenes, episodes=str(path)))
    with pytest.raises(EpisodeError) as raised:
        env.reset()
    message = str(raised.value)
    assert message.startswith(f"{path}: 2 of 4 episodes cannot be used") and "\n" not in message, message
    assert "episode 7 (scene corridor.ply): stored geodesic_distance 20 m contradicts the navmesh's 5.00 m" in message
    assert "episode 9 (scene corridor.ply): stored geodesic_distance 8.5 m contradicts the navmesh's 6.00 m" in message
    assert "episode 1 " not in message and "episode 2 " not in message


def test_an_episode_of_an_unknown_scene_lists_the_configured_ones(scenes, tmp_path):
    stray = PointNavEpisode("3", "elsewhere.glb", np.zeros(3), 0.0, np.ones(3))
    path = save_episodes([stray], tmp_path / "stray.json.gz")
    with pytest.raises(EpisodeError, match=r"elsewhere.glb.*configured scenes \(room\)"):
        NavEnv(config(scenes, ("room",), episodes=str(path)))


def test_a_nan_observation_names_the_scene_and_episode(scenes, monkeypatch):
    env = NavEnv(config(scenes, ("room",)))
    env.reset(seed=0)
    monkeypatch.setattr(env.assets.depth, "render", lambda *args, **kwargs: np.full((32, 32), np.nan, np.float32))
    with pytest.raises(NavEnvError, match=r"scene 'room' episode s0-0: NaN"):
        env.step([1.0, 0.0])


def test_the_pybullet_camera_renders_like_the_ray_caster(scenes):
    images = []
    for source in ("raycast", "pybullet"):
        env = NavEnv(config(scenes, ("room",), depth_source=source))
        obs, _ = env.reset(seed=2)
        images.append(obs["depth"])
        env.close()
    assert np.median(np.abs(images[0] - images[1])) < 0.01


# ------------------------------------------------------------------ config
def test_the_config_round_trips_pickles_and_shards(scenes):
    cfg = config(scenes, ("room", "corridor"), task="socialnav", pedestrians=4)
    assert NavEnvConfig.from_dict(cfg.to_dict()) == cfg
    assert pickle.loads(pickle.dumps(cfg)) == cfg
    env = NavEnv(pickle.loads(pickle.dumps(cfg)))
    _, info = env.reset(seed=1)
    assert info["pedestrian_positions"].shape == (4, 3)
    shards = [cfg.shard(k, 2) for k in range(2)]
    assert [s.scenes for s in shards] == [(cfg.scenes[0],), (cfg.scenes[1],)]
    assert shards[0].seed != shards[1].seed
    assert cfg.shard(2, 3).scenes == cfg.scenes  # fewer scenes than envs: all of them


def test_bad_config_values_list_the_choices():
    with pytest.raises(NavEnvError, match="pointnav, socialnav"):
        NavEnvConfig(task="objectnav")
    with pytest.raises(NavEnvError, match="raycast, pybullet"):
        NavEnvConfig(depth_source="opengl")
    with pytest.raises(NavEnvError, match=r"NavEnvConfig: unknown key\(s\) \['scene'\]; valid keys: \['scenes'"):
        NavEnvConfig.from_dict({"scene": ["a.glb"]})
    with pytest.raises(NavEnvError, match=r"NavEnvConfig\.world: unknown key\(s\) \['speed'\]; valid keys: \["):
        NavEnvConfig.from_dict({"world": {"speed": 1.0}})
    with pytest.raises(NavEnvError, match="stop_threshold"):
        NavEnvConfig(stop_threshold=1.0)
    with pytest.raises(NavEnvError, match="pedestrians"):
        NavEnvConfig(pedestrians=-2)
    assert NavEnvConfig.from_dict({"depth": {"width": 64}, "task_settings": {"max_steps": 9}}).depth.width == 64


def test_the_pedestrian_limit_is_the_one_of_the_command_line_and_augment_specs(monkeypatch):
    from policies.config import INT_RANGES

    assert NavEnvConfig(pedestrians=100).pedestrians == 100
    with pytest.raises(NavEnvError, match=r"NavEnvConfig.pedestrians: expected an int in \[0, 100\], got 101"):
        NavEnvConfig(pedestrians=101)
    monkeypatch.setitem(INT_RANGES, "pedestrians", (0, 7))  # one table: a change reaches NavEnvConfig
    with pytest.raises(NavEnvError, match=r"NavEnvConfig.pedestrians: expected an int in \[0, 7\], got 8"):
        NavEnvConfig(pedestrians=8)


def test_the_pybullet_camera_draws_the_actors_it_is_given(scenes):
    from policies.envs.pybullet_camera import PybulletDepthCamera
    from scenekit.render.actors import ActorSet
    from scenekit.scene import load_scene

    camera = PybulletDepthCamera(load_scene(scenes["room"], up="z"), DEPTH)
    try:
        position = np.array([0.8, 0.8, 0.0])
        empty = camera.render(position, 0.0)
        person = ActorSet.from_humans(np.array([[2.0, 0.8]]), 0.0)
        seen = camera.render(position, 0.0, person)
        assert seen[16, 16] == pytest.approx((2.0 - 0.8 - 0.25) / 10.0, abs=0.02)  # the torso, 1.2 m - radius
        assert (seen <= empty + 1e-6).all() and seen[16, 16] < empty[16, 16] - 0.05
        assert np.array_equal(camera.render(position, 0.0), empty)  # the pool body is parked again
    finally:
        camera.close()


# ------------------------------------------------------------------ the robot
def test_the_env_drives_at_its_robots_speeds(scenes):
    env = NavEnv(config(scenes, robot=RobotSpec(max_linear_speed=0.25, max_angular_speed=math.pi)))
    try:
        env.reset(options={"episode": corridor_episode(1.0, 6.0)})
        for _, _, _, _, info in run(env, [[1.0, 0.0]] * 10):
            pass
        assert info["position"][0] == pytest.approx(1.25)  # 10 steps of 0.1 s at 0.25 m/s
        _, _, _, _, info = env.step([0.0, 1.0])
        assert info["yaw"] == pytest.approx(math.pi * 0.1)
    finally:
        env.close()


def test_a_navmesh_for_another_body_than_the_robots_is_refused(scenes):
    with pytest.raises(NavEnvError, match=r"agent_radius / agent_height 0.25 / 0.8 m differ from the robot's 0.18"):
        config(scenes, navmesh=NavMeshSettings(agent_radius=0.25))
    big = RobotSpec(radius=0.25)
    assert config(scenes, robot=big, navmesh=NavMeshSettings.for_robot(big)).robot is big
