"""Each evaluation episode gets its own seed, derived from (base seed, episode index) only.

``policies.evaluate.episodes.run_episodes`` resets episode ``k`` with
``scenekit.seeding.evaluation_episode_seed(seed, k)`` (its pedestrians and the random baseline's
actions come from it), so an episode's result depends neither on the other episodes nor on how the
episodes are spread over worker processes. The first tests replace the NavEnv by a recording stub
(no scene, milliseconds); the last runs a real NavEnv in a tiny room with pedestrians.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from policies.envs import NavEnvConfig
from policies.envs.tasks import TaskSettings
from policies.evaluate import PolicySpec, evaluate
from policies.evaluate.episodes import run_all, run_episodes, split_evenly
from scenekit.episodes import EpisodeSettings, PointNavEpisode, save_episodes
from scenekit.render.depth import DepthSensorSettings
from scenekit.seeding import evaluation_episode_seed
from tests.meshes import room_boxes, write_boxes

BASE_SEED = 5
#: evaluation_episode_seed(5, k) for k = 0..3, pinned: a change of the derivation (the recipe, its
#: arguments, their order) changes every evaluation's pedestrians and random-baseline actions.
PINNED = [36127972902307485, 8152901633504795606, 6928048032730308468, 1561583422746209997]


class StubEnv:
    """Stands in for NavEnv in ``run_episodes``: records each reset and the actions of each episode;
    every episode lasts ``STEPS`` steps."""

    STEPS = 3
    made: list = []

    def __init__(self, config):
        self.resets, self.actions = [], []
        StubEnv.made.append(self)

    def reset(self, seed=None, options=None):
        self.resets.append((seed, dict(options or {})))
        self.actions.append([])
        self.index = options["episode_index"]
        return self._obs(), self._info()

    def step(self, action):
        self.actions[-1].append(np.asarray(action, dtype=np.float64).tolist())
        done = len(self.actions[-1]) == self.STEPS
        info = self._info()
        if done:
            info.update(termination="timeout", episode={"success": 0.0, "steps": float(self.STEPS)})
        return self._obs(), 0.0, False, done, info

    def close(self):
        pass

    def _obs(self):
        return {"depth": np.zeros((1, 4, 4), np.float32), "state": np.zeros(5, np.float32)}

    def _info(self):
        return {"position": np.zeros(3), "episode_id": f"ep{self.index}", "scene_id": "stub"}


@pytest.fixture
def stub_env(monkeypatch):
    """run_episodes imports ``policies.envs.NavEnv`` when it runs: the stub takes its place."""
    StubEnv.made = []
    monkeypatch.setattr("policies.envs.NavEnv", StubEnv)
    return StubEnv


def resets_of(stub) -> dict[int, int]:
    """Episode index -> the seed it was reset with, over every stub env made; each index reset once."""
    pairs = [(options["episode_index"], seed) for env in stub.made for seed, options in env.resets]
    indices = [index for index, _ in pairs]
    assert len(indices) == len(set(indices))
    return dict(pairs)


FORWARD, RANDOM = PolicySpec("forward"), PolicySpec("random")


def test_each_episode_is_reset_with_its_pinned_derived_seed(stub_env):
    """Catches: a change of the recipe in scenekit/seeding.py or of its call in run_episodes (arguments
    swapped, the base seed or the index dropped, ``derive_seed`` instead), the reset given no seed (the
    env's own sequence) or the episode index not passed as ``episode_index``."""
    records = run_episodes(FORWARD, None, range(4), BASE_SEED)
    assert [evaluation_episode_seed(BASE_SEED, k) for k in range(4)] == PINNED
    (env,) = stub_env.made
    assert env.resets == [(PINNED[k], {"episode_index": k}) for k in range(4)]
    assert [r["seed"] for r in records] == PINNED  # recorded in episodes.jsonl as used
    assert [r["index"] for r in records] == [0, 1, 2, 3]


def test_different_episodes_and_different_base_seeds_get_different_seeds():
    """Catches: a derivation that ignores the episode index or the base seed, or folds them into a few
    values (e.g. the index mod something, a sum of the two)."""
    count = 200
    for seed in (0, BASE_SEED):
        seeds = [evaluation_episode_seed(seed, k) for k in range(count)]
        assert len(set(seeds)) == count and all(0 <= s < 2**63 for s in seeds)
    assert not {evaluation_episode_seed(0, k) for k in range(count)} & {
        evaluation_episode_seed(1, k) for k in range(count)
    }
    assert evaluation_episode_seed(2, 3) != evaluation_episode_seed(3, 2)  # not symmetric in its arguments
    assert evaluation_episode_seed(0, 1) != evaluation_episode_seed(1, 0)


@pytest.mark.parametrize("workers", [1, 2, 3, 4])
def test_an_episode_gets_the_same_seed_however_the_episodes_are_split_over_workers(stub_env, workers):
    """Catches: a seed from the episode's position inside a worker's chunk (``enumerate``), from a
    per-worker counter or from the worker's first index, instead of from the episode's own index.

    Each worker of ``run_all`` runs ``run_episodes`` on one chunk of ``split_evenly``; here the chunks
    run in this process, in reverse order too, so only the episode index can decide the seed.
    """
    count = 7
    expected = {k: evaluation_episode_seed(BASE_SEED, k) for k in range(count)}
    chunks = split_evenly(count, workers)
    assert len(chunks) == min(workers, count) and sorted(k for c in chunks for k in c) == list(range(count))
    records = [r for chunk in reversed(chunks) for r in run_episodes(FORWARD, None, list(chunk), BASE_SEED)]
    assert resets_of(stub_env) == expected
    assert {r["index"]: r["seed"] for r in records} == expected
    stub_env.made.clear()
    single = run_all(FORWARD, None, count, BASE_SEED, workers=0)  # workers=0: one chunk, this process
    assert [r["seed"] for r in single] == [expected[k] for k in range(count)]
    assert resets_of(stub_env) == expected


def test_the_random_baseline_draws_each_episodes_actions_from_that_episodes_seed(stub_env):
    """Catches: the policy begun with the base seed (every episode the same actions), not begun per
    episode (actions depending on the episodes before), or begun with another seed than the reset's."""
    run_episodes(RANDOM, None, range(4), BASE_SEED)
    together = stub_env.made[-1].actions
    alone = []
    for k in (2, 0, 3, 1):
        run_episodes(RANDOM, None, [k], BASE_SEED)
        alone.append((k, stub_env.made[-1].actions[0]))
    for k, actions in alone:
        assert actions == together[k], k
        expected = np.random.default_rng(PINNED[k]).uniform(-1.0, 1.0, (StubEnv.STEPS, 2))
        assert np.array_equal(np.array(actions), expected)
    assert len({tuple(map(tuple, a)) for a in together}) == 4


def test_evaluate_hands_its_seed_to_every_episode(stub_env, tmp_path):
    """Catches: evaluate dropping its ``seed`` on the way to the episodes (a fixed 0, the env config's
    seed) or recording another seed than the one used."""
    path = save_episodes([fixed_episode(f"e{k}") for k in range(3)], tmp_path / "episodes.json.gz")
    config = NavEnvConfig(episodes=str(path), scene_dir=str(tmp_path), episode_order="sequential", seed=11)
    summary = evaluate(FORWARD, config, tmp_path / "out", seed=BASE_SEED, workers=0, plots=0)
    assert summary["seed"] == BASE_SEED and summary["episodes"] == 3
    assert resets_of(stub_env) == {k: PINNED[k] for k in range(3)}
    lines = (tmp_path / "out" / "episodes.jsonl").read_text().splitlines()
    assert [json.loads(line)["seed"] for line in lines] == PINNED[:3]


# ------------------------------------------------------------------ a real NavEnv with pedestrians
def fixed_episode(episode_id, scene="room.ply") -> PointNavEpisode:
    """One fixed episode: the same start and goal for every id."""
    return PointNavEpisode(episode_id, scene, np.array([1.0, 1.0, 0.0]), 0.0, np.array([4.0, 3.0, 0.0]), 0.2)


@pytest.fixture(scope="module")
def room_config(tmp_path_factory):
    """SocialNav with 2 pedestrians on a file of 3 copies of one episode (only the seed tells them apart)."""
    folder = tmp_path_factory.mktemp("seed_room")
    scene = write_boxes(folder / "room.ply", room_boxes(5.0, 4.0))
    episodes = save_episodes([fixed_episode(f"copy{k}") for k in range(3)], folder / "episodes.json.gz")
    return NavEnvConfig(
        scenes=(scene,),
        episodes=str(episodes),
        navmesh_dir=str(folder / "navmeshes"),
        depth=DepthSensorSettings(width=16, height=16, num_threads=1),
        scene_up="z",
        episode_settings=EpisodeSettings(ratio_threshold=1.0),
        task="socialnav",
        pedestrians=2,
        task_settings=TaskSettings(max_steps=4),
        episode_order="sequential",
        seed=0,
    )


def test_copies_of_one_episode_meet_different_pedestrians_and_each_repeats_alone(room_config):
    """Catches, end to end through NavEnv: the pedestrians not drawn from the episode's reset seed (the
    same crowd for every copy, or one depending on the episodes run before in the same env)."""
    together = run_episodes(FORWARD, room_config, [0, 1, 2], BASE_SEED, keep=[0, 1, 2])
    starts = [np.array(r["pedestrian_xy"][0]) for r in together]
    assert all(s.shape == (2, 2) for s in starts)
    assert not np.allclose(starts[0], starts[1]) and not np.allclose(starts[0], starts[2])
    assert not np.allclose(starts[1], starts[2])
    assert [r["seed"] for r in together] == PINNED[:3]
    for k in (2, 1):
        (alone,) = run_episodes(FORWARD, room_config, [k], BASE_SEED, keep=[k])
        assert alone == together[k]  # pedestrian tracks, agent track, metrics: bit for bit


def test_worker_processes_give_every_episode_the_same_seed_and_pedestrians_as_one_process(room_config):
    """Catches, with real worker processes (chunks [0, 1] and [2]): an episode's seed or pedestrians that
    depend on the worker it lands in, or records returned out of index order."""
    one = run_all(FORWARD, room_config, 3, BASE_SEED, workers=0, keep=[0, 1, 2])
    two = run_all(FORWARD, room_config, 3, BASE_SEED, workers=2, keep=[0, 1, 2])
    assert [r["index"] for r in two] == [0, 1, 2] and [r["seed"] for r in two] == PINNED[:3]
    assert two == one


class RecordingStubEnv(StubEnv):
    """The stub with an episode (its goal) and moving positions, for the records' trajectories."""

    def __init__(self, config):
        super().__init__(config)
        self.episode = type("Episode", (), {"goal_position": np.array([4.0, 5.0, 0.25])})()

    def _info(self):
        steps = len(self.actions[-1]) if self.actions else 0
        return {"position": np.array([0.1 * steps, 0.2, 0.0]), "episode_id": f"ep{self.index}", "scene_id": "stub"}


class FakeRecorder:
    made: list = []

    def __init__(self, env, path):
        self.path, self.added = path, []
        FakeRecorder.made.append(self)

    def add(self, obs, info):
        self.added.append(info)

    def close(self):
        return self.path.with_suffix(".mp4")


def test_records_carry_the_episode_its_metrics_trajectory_goal_and_video(monkeypatch, tmp_path):
    monkeypatch.setattr("policies.envs.NavEnv", RecordingStubEnv)
    monkeypatch.setattr("policies.evaluate.video.EpisodeRecorder", FakeRecorder)
    FakeRecorder.made = []
    records = run_episodes(FORWARD, None, [0, 1], BASE_SEED, keep=[1], video=[1], video_dir=str(tmp_path))
    first, second = records
    assert (first["episode_id"], second["episode_id"]) == ("ep0", "ep1")
    assert first["success"] == 0.0 and first["steps"] == float(StubEnv.STEPS)  # the task's metrics
    assert "agent_xy" not in first and "video" not in first
    assert second["agent_xy"] == [[0.1 * k, 0.2] for k in range(StubEnv.STEPS + 1)]
    assert second["goal_xy"] == [4.0, 5.0]
    assert second["video"] == "episode_0001.mp4"
    (recorder,) = FakeRecorder.made
    assert len(recorder.added) == StubEnv.STEPS + 1 and all(isinstance(info, dict) for info in recorder.added)


def test_an_unknown_policy_kind_lists_the_valid_ones():
    from policies.errors import ConfigError

    with pytest.raises(ConfigError, match=r"^unknown policy kind 'greedy'; valid: checkpoint, random, forward$"):
        PolicySpec("greedy")


def test_the_evaluation_pool_forks_its_workers_from_a_fork_server():
    from policies.evaluate.episodes import evaluation_pool

    pool = evaluation_pool(1)
    try:
        assert pool._mp_context.get_start_method() == "forkserver"
    finally:
        pool.shutdown()
    assert evaluation_pool(0) is None


class FrameStubEnv(StubEnv):
    """The stub with 40 x 40 depth frames, the size of the tiny training run's network."""

    def _obs(self):
        return {"depth": np.full((1, 40, 40), 0.5, np.float32), "state": np.array([3.0, 1, 0, 0, 0], np.float32)}


def test_a_checkpoint_policy_acts_deterministically_from_its_weights(monkeypatch, tmp_path):
    """kind "checkpoint" loads the run's network (model fields, augment, depth size) and starts each
    episode from a fresh recurrent state: the same episode gives the same actions, episode after episode."""
    from policies.envs.fake import FakeNavVecEnv
    from policies.train import checkpoint_path, train
    from tests.policies.tiny_runs import TINY_MODEL as model
    from tests.policies.tiny_runs import tiny_train_config

    cfg = tiny_train_config(tmp_path / "run", total_steps=32)
    train(FakeNavVecEnv(4, 40, 40, max_episode_length=6), cfg)
    spec = PolicySpec("checkpoint", checkpoint=str(checkpoint_path(cfg.out_dir, 1)), model=model, depth_size=40)
    monkeypatch.setattr("policies.envs.NavEnv", FrameStubEnv)
    StubEnv.made = []
    run_episodes(spec, None, [0, 1], BASE_SEED)
    (env,) = StubEnv.made
    first, second = env.actions
    assert len(first) == StubEnv.STEPS and first == second  # deterministic, a fresh state per episode
    assert all(len(action) == 2 and all(-1.0 <= a <= 1.0 for a in action) for action in first)
    assert first != [[1.0, 0.0]] * StubEnv.STEPS  # not the forward baseline
