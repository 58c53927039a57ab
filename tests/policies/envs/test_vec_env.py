"""policies.envs.vec_env: VecNavEnv over worker processes with a numpy dummy env (and the real NavEnv)."""

from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass
from multiprocessing import shared_memory

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from policies.envs.vec_env import EnvWorkerError, VecNavEnv, VecNavEnvError
from policies.envs.workers import env_slices
from scenekit.seeding import training_episode_seed as episode_seed

SIZE = 8


class DummyEnv:
    """numpy-only env: env ``index`` ends its episodes after ``3 + index`` steps, terminated when the
    index is even, truncated when odd (unless ``horizon`` is set: truncated after ``horizon`` steps).

    Observation: ``depth`` (1, size, size) float32 noise from the episode's generator, ``state`` (5,)
    float32 = [step in episode, index, episode draw, last action 0, last action 1].
    Reward: 10 * step + index + action[0] (float). At an episode end ``info["episode"]`` =
    {"success": 1 if terminated else 0, "length": steps}.
    """

    def __init__(
        self, index: int, failure: str = "", fail_env: int = -1, fail_step: int = 2, horizon: int = 0, size: int = SIZE
    ) -> None:
        if failure == "make_env" and index == fail_env:
            raise RuntimeError(f"cannot build env {index}")
        if failure == "hang_make_env" and index == fail_env:
            time.sleep(60)
        self.index, self.failure, self.fail_env, self.fail_step = index, failure, fail_env, fail_step
        self.size = size + (failure == "shape" and index == fail_env)
        self.episode_steps = horizon or 3 + index
        self.truncates = bool(horizon) or index % 2 == 1
        self.pedestrians = 0
        self.total_steps = 0
        self.rng = np.random.default_rng(0)
        self.t = 0
        self.draw = 0.0
        self.last_action = np.zeros(2, np.float32)

    def reset(self, seed=None, options=None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.t = 0
        self.draw = float(self.rng.random())
        self.last_action[:] = 0
        return self._obs(), {}

    def step(self, action):
        self.t += 1
        self.total_steps += 1
        self.last_action = np.asarray(action, np.float32).copy()
        if self.index == self.fail_env and self.total_steps == self.fail_step:
            self._fail()
        done = self.t >= self.episode_steps
        terminated, truncated = done and not self.truncates, done and self.truncates
        info = {"episode": {"success": float(terminated), "length": self.t}} if done else {}
        obs = self._obs()
        if self.failure == "nan" and self.index == self.fail_env and self.total_steps == self.fail_step:
            obs["state"][0] = np.nan
        if self.failure == "huge" and self.index == self.fail_env:
            obs["depth"][:] = 3e38  # finite, but its sum overflows to inf
        return obs, 10.0 * self.t + self.index + float(action[0]), terminated, truncated, info

    def set_pedestrian_count(self, count):
        self.pedestrians = count

    def set_stop_enabled(self, enabled):
        self.stop_enabled = enabled

    def pedestrian_count(self):
        return self.pedestrians

    def _obs(self):
        depth = self.rng.random((1, self.size, self.size), dtype=np.float32)
        state = np.array([self.t, self.index, self.draw, *self.last_action], np.float32)
        return {"depth": depth, "state": state}

    def _fail(self):
        if self.failure == "raise":
            raise RuntimeError(f"boom in env {self.index}")
        if self.failure == "segfault":
            os.kill(os.getpid(), signal.SIGSEGV)
        if self.failure == "hang":
            time.sleep(60)


@dataclass(frozen=True)
class DummyFactory:
    """Picklable ``make_env(index)`` for :class:`DummyEnv`."""

    failure: str = ""
    fail_env: int = -1
    fail_step: int = 2
    horizon: int = 0
    size: int = SIZE

    def __call__(self, index: int) -> DummyEnv:
        return DummyEnv(index, self.failure, self.fail_env, self.fail_step, self.horizon, self.size)


def actions_for(step: int, num_envs: int) -> torch.Tensor:
    generator = torch.Generator().manual_seed(step)
    return torch.rand(num_envs, 2, generator=generator) * 2 - 1


def rollout(env: VecNavEnv, steps: int) -> list:
    frames = [env.get_observations().clone()]
    for step in range(steps):
        obs, rewards, dones, extras = env.step(actions_for(step, env.num_envs))
        frames.append((obs.clone(), rewards.clone(), dones.clone(), extras["time_outs"].clone()))
    return frames


def process_gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


# ----- layout, shapes -----
def test_env_slices_are_contiguous_and_balanced():
    assert env_slices(5, 2) == [range(0, 2), range(2, 5)] or env_slices(5, 2) == [range(0, 3), range(3, 5)]
    assert [len(s) for s in env_slices(7, 3)] in ([2, 3, 2], [3, 2, 2], [2, 2, 3])
    assert env_slices(3, 3) == [range(0, 1), range(1, 2), range(2, 3)]


def test_observations_are_a_tensordict_of_the_env_layout_and_step_returns_rsl_rl_types():
    with VecNavEnv(DummyFactory(), num_envs=3, num_workers=2, max_episode_length=50) as env:
        assert env.num_workers == 2 and env.num_actions == 2 and len(env.worker_pids) == 2
        obs = env.get_observations()
        assert isinstance(obs, TensorDict) and tuple(obs.batch_size) == (3,)
        assert obs["depth"].shape == (3, 1, SIZE, SIZE) and obs["depth"].dtype == torch.float32
        assert obs["state"].shape == (3, 5) and obs["state"].dtype == torch.float32
        assert obs["state"][:, 1].tolist() == [0.0, 1.0, 2.0]
        obs, rewards, dones, extras = env.step(torch.zeros(3, 2))
        assert rewards.shape == (3,) and rewards.dtype == torch.float32
        assert dones.shape == (3,) and dones.dtype == torch.bool
        assert extras["time_outs"].shape == (3,) and extras["time_outs"].dtype == torch.bool
        assert extras["log"] == {}
        assert env.episode_length_buf.tolist() == [1, 1, 1]
        # returned observations are copies: the next step does not change them
        before = obs["depth"].clone()
        env.step(torch.zeros(3, 2))
        assert torch.equal(obs["depth"], before)


def test_more_workers_than_envs_are_not_started():
    with VecNavEnv(DummyFactory(), num_envs=2, num_workers=8) as env:
        assert env.num_workers == 2 and len(env.worker_pids) == 2


# ----- episodes -----
def test_an_ended_episode_reports_its_last_step_and_returns_the_next_episodes_first_observation():
    # env 0 terminates after 3 steps, env 1 truncates after 4 steps
    with VecNavEnv(DummyFactory(), num_envs=2, num_workers=0, max_episode_length=100) as env:
        first_draws = env.get_observations()["state"][:, 2].clone()
        action = torch.tensor([[0.5, 0.0], [0.25, 0.0]])
        history = [env.step(action) for _ in range(4)]
        obs, rewards, dones, extras = history[2]  # step 3: env 0 terminated
        assert dones.tolist() == [True, False] and extras["time_outs"].tolist() == [False, False]
        assert rewards[0].item() == pytest.approx(30.5)  # the finished step's reward
        assert obs["state"][0, 0].item() == 0.0  # step counter of the new episode
        assert obs["state"][0, 2].item() != first_draws[0].item()  # a new episode seed
        assert obs["state"][1, 0].item() == 3.0
        assert extras["log"]["success"].tolist() == [1.0] and extras["log"]["length"].tolist() == [3.0]
        obs, rewards, dones, extras = history[3]  # step 4: env 1 truncated
        assert dones.tolist() == [False, True] and extras["time_outs"].tolist() == [False, True]
        assert rewards[1].item() == pytest.approx(41.25)
        assert extras["log"] == {"success": torch.tensor([0.0]), "length": torch.tensor([4.0])}
        assert env.episode_length_buf.tolist() == [1, 0]


def test_episode_log_holds_one_value_per_ended_episode_so_rsl_rl_averages_over_episodes():
    with VecNavEnv(DummyFactory(horizon=2), num_envs=3, num_workers=2) as env:
        env.step(torch.zeros(3, 2))
        _, _, dones, extras = env.step(torch.zeros(3, 2))
        assert dones.all() and extras["time_outs"].all()
        assert extras["log"]["success"].tolist() == [0.0, 0.0, 0.0]
        assert extras["log"]["length"].tolist() == [2.0, 2.0, 2.0]


def test_max_episode_length_truncates_and_follows_a_randomized_episode_length_buf():
    with VecNavEnv(DummyFactory(), num_envs=3, num_workers=2, max_episode_length=2) as env:
        env.episode_length_buf = torch.tensor([1, 0, 0])  # as rsl-rl's init_at_random_ep_len does
        _, _, dones, extras = env.step(torch.zeros(3, 2))
        assert dones.tolist() == [True, False, False] and extras["time_outs"].tolist() == [True, False, False]
        assert extras["log"] == {}  # DummyEnv reports no metrics for an episode it did not end
        assert env.get_observations()["state"][:, 0].tolist() == [0.0, 1.0, 1.0]
        _, _, dones, extras = env.step(torch.zeros(3, 2))
        assert dones.tolist() == [False, True, True] and extras["time_outs"].tolist() == [False, True, True]
        assert env.episode_length_buf.tolist() == [1, 0, 0]


def test_termination_at_the_time_limit_is_not_a_time_out():
    # env 0 terminates after 3 steps, exactly when max_episode_length cuts it
    with VecNavEnv(DummyFactory(), num_envs=1, num_workers=0, max_episode_length=3) as env:
        for _ in range(2):
            env.step(torch.zeros(1, 2))
        _, _, dones, extras = env.step(torch.zeros(1, 2))
        assert dones.tolist() == [True] and extras["time_outs"].tolist() == [False]


def test_reset_starts_new_episodes_everywhere():
    with VecNavEnv(DummyFactory(), num_envs=2, num_workers=1) as env:
        draws = env.get_observations()["state"][:, 2].clone()
        env.step(torch.zeros(2, 2))
        obs = env.reset()
        assert obs["state"][:, 0].tolist() == [0.0, 0.0] and env.episode_length_buf.tolist() == [0, 0]
        assert not torch.equal(obs["state"][:, 2], draws)


# ----- determinism -----
def test_same_seed_gives_bit_identical_rollouts_for_any_number_of_workers():
    runs = []
    for num_workers in (0, 1, 2, 3):
        with VecNavEnv(DummyFactory(), num_envs=3, num_workers=num_workers, seed=7, max_episode_length=5) as env:
            runs.append(rollout(env, 9))
    reference = runs[0]
    for run in runs[1:]:
        assert torch.equal(run[0]["depth"], reference[0]["depth"])
        for (obs, rewards, dones, time_outs), (obs0, rewards0, dones0, time_outs0) in zip(run[1:], reference[1:]):
            assert torch.equal(obs["depth"], obs0["depth"]) and torch.equal(obs["state"], obs0["state"])
            assert torch.equal(rewards, rewards0) and torch.equal(dones, dones0) and torch.equal(time_outs, time_outs0)


def test_different_seeds_and_envs_get_different_episodes():
    with (
        VecNavEnv(DummyFactory(), num_envs=2, num_workers=0, seed=1) as one,
        VecNavEnv(DummyFactory(), num_envs=2, num_workers=0, seed=2) as two,
    ):
        a, b = one.get_observations()["depth"], two.get_observations()["depth"]
        assert not torch.equal(a, b) and not torch.equal(a[0], a[1])
    assert len({episode_seed(0, env, episode) for env in range(4) for episode in range(4)}) == 16


# ----- curriculum -----
def test_call_and_set_pedestrian_count_reach_every_env():
    with VecNavEnv(DummyFactory(), num_envs=3, num_workers=2) as env:
        env.set_pedestrian_count(5)
        assert env.call("pedestrian_count") == [5, 5, 5]
        env.call("set_pedestrian_count", (9,), env_indices=[2, 0])
        assert env.call("pedestrian_count") == [9, 5, 9]
        assert env.call("pedestrian_count", env_indices=[2]) == [9]
        with pytest.raises(VecNavEnvError, match=r"env indices \[3\]"):
            env.call("pedestrian_count", env_indices=[3])


def test_set_stop_enabled_reaches_every_env_and_refuses_a_non_bool():
    with VecNavEnv(DummyFactory(), num_envs=3, num_workers=2) as env:
        env.set_stop_enabled(False)
        assert env.get_attr("stop_enabled") == [False, False, False]
        env.set_stop_enabled(True)
        assert env.get_attr("stop_enabled") == [True, True, True]
        with pytest.raises(VecNavEnvError, match="set_stop_enabled: expected True or False, got 0"):
            env.set_stop_enabled(0)


# ----- failures -----
@pytest.mark.parametrize("num_workers", [0, 2])
def test_an_env_exception_raises_env_worker_error_naming_the_env_and_the_traceback(num_workers):
    env = VecNavEnv(DummyFactory("raise", fail_env=2), num_envs=3, num_workers=num_workers)
    pids = env.worker_pids
    env.step(torch.zeros(3, 2))
    with pytest.raises(EnvWorkerError, match="env 2") as error:
        env.step(torch.zeros(3, 2))
    assert error.value.env_index == 2 and error.value.worker == (1 if num_workers else None)
    assert "boom in env 2" in str(error.value) and "Traceback" in error.value.details
    assert env.closed and all(map(process_gone, pids))
    with pytest.raises(EnvWorkerError, match="closed"):
        env.step(torch.zeros(3, 2))


def test_a_segfaulting_env_raises_env_worker_error_naming_the_env_and_signal():
    env = VecNavEnv(DummyFactory("segfault", fail_env=1), num_envs=3, num_workers=2)
    env.step(torch.zeros(3, 2))
    with pytest.raises(EnvWorkerError, match="SIGSEGV") as error:
        env.step(torch.zeros(3, 2))
    assert error.value.env_index == 1 and error.value.worker == 0 and "env 1" in str(error.value)
    assert env.closed


def test_a_killed_worker_raises_env_worker_error_instead_of_hanging():
    env = VecNavEnv(DummyFactory(), num_envs=4, num_workers=2, timeout=None)
    pid = env.worker_pids[1]
    os.kill(pid, signal.SIGKILL)
    with pytest.raises(EnvWorkerError, match="worker 1.*SIGKILL") as error:
        env.step(torch.zeros(4, 2))
    assert error.value.worker == 1 and "envs 2-3" in str(error.value)
    assert env.closed and process_gone(pid)


def test_a_hanging_env_raises_env_worker_error_after_the_timeout():
    env = VecNavEnv(DummyFactory("hang", fail_env=0), num_envs=2, num_workers=2, timeout=0.5)
    env.step(torch.zeros(2, 2))
    with pytest.raises(EnvWorkerError, match="did not answer step within 0.5 s") as error:
        env.step(torch.zeros(2, 2))
    assert error.value.env_index == 0 and error.value.worker == 0 and env.closed


def test_a_hanging_env_construction_raises_after_the_startup_timeout():
    with pytest.raises(EnvWorkerError, match="did not answer start within 2.0 s") as error:
        VecNavEnv(DummyFactory("hang_make_env", fail_env=1), num_envs=2, num_workers=2, startup_timeout=2.0)
    assert "1 (env 1)" in str(error.value)  # worker 0 is named too if it was slower than 2 s


@pytest.mark.parametrize("num_workers", [0, 2])
def test_an_env_that_cannot_be_built_fails_the_constructor_naming_it(num_workers):
    with pytest.raises(EnvWorkerError, match="env 1.*cannot build env 1") as error:
        VecNavEnv(DummyFactory("make_env", fail_env=1), num_envs=2, num_workers=num_workers)
    assert error.value.env_index == 1


@pytest.mark.parametrize("num_envs,num_workers", [(2, 2), (3, 1), (3, 0)])
def test_a_non_finite_observation_raises_naming_env_and_key(num_envs, num_workers):
    with VecNavEnv(DummyFactory("nan", fail_env=1, fail_step=1), num_envs=num_envs, num_workers=num_workers) as env:
        with pytest.raises(EnvWorkerError, match=r"env 1: step\(\) returned non-finite values in obs\['state'\]"):
            env.step(torch.zeros(num_envs, 2))


def test_a_finite_observation_whose_sum_overflows_is_accepted():
    with VecNavEnv(DummyFactory("huge", fail_env=1), num_envs=3, num_workers=0) as env:
        obs, *_ = env.step(torch.zeros(3, 2))
        assert torch.all(obs["depth"][1] == 3e38) and torch.all(obs["depth"][0] < 1)


@pytest.mark.parametrize("num_workers", [1, 2])
def test_envs_with_different_observation_shapes_are_refused(num_workers):
    with pytest.raises(EnvWorkerError, match="env 1") as error:
        VecNavEnv(DummyFactory("shape", fail_env=1), num_envs=2, num_workers=num_workers)
    assert "(1, 9, 9)" in str(error.value) and "(1, 8, 8)" in str(error.value)


def test_an_unpicklable_factory_is_refused_before_any_worker_starts():
    with pytest.raises(VecNavEnvError, match="cannot be pickled for the worker processes"):
        VecNavEnv(lambda index: DummyEnv(index), num_envs=2, num_workers=1)
    with VecNavEnv(lambda index: DummyEnv(index), num_envs=2, num_workers=0) as env:  # in-process: fine
        assert env.get_observations()["state"].shape == (2, 5)


def test_bad_arguments_raise_with_the_expected_values():
    with pytest.raises(VecNavEnvError, match="valid choices are \\['forkserver', 'spawn'\\]"):
        VecNavEnv(DummyFactory(), num_envs=2, start_method="fork")
    with pytest.raises(VecNavEnvError, match="num_envs: expected an int >= 1, got 0"):
        VecNavEnv(DummyFactory(), num_envs=0)
    with VecNavEnv(DummyFactory(), num_envs=2, num_workers=0) as env:
        with pytest.raises(VecNavEnvError, match=r"expected actions of shape \(2, 2\), got \(2, 3\)"):
            env.step(torch.zeros(2, 3))
        with pytest.raises(VecNavEnvError, match=r"non-finite actions for envs \[1\]"):
            env.step(torch.tensor([[0.0, 0.0], [float("nan"), 0.0]]))


# ----- shutdown -----
def test_close_stops_the_workers_and_frees_the_shared_memory():
    env = VecNavEnv(DummyFactory(), num_envs=2, num_workers=2)
    pids, name = env.worker_pids, env._block.name
    shared_memory.SharedMemory(name=name).close()  # exists while open
    env.close()
    assert all(map(process_gone, pids)) and env.closed
    with pytest.raises(FileNotFoundError):
        shared_memory.SharedMemory(name=name)
    env.close()  # idempotent
    with pytest.raises(EnvWorkerError, match="closed"):
        env.get_observations()


def test_dropping_the_last_reference_shuts_the_workers_down():
    env = VecNavEnv(DummyFactory(), num_envs=2, num_workers=1)
    pids = env.worker_pids
    del env
    assert all(map(process_gone, pids))


# ----- rsl-rl -----
@pytest.mark.filterwarnings("ignore::torch.jit.TracerWarning", "ignore:`torch.jit:DeprecationWarning")
def test_ppo_training_runs_on_worker_envs_and_logs_the_episode_metrics(tmp_path):
    from policies.config import TrainConfig
    from policies.train import train

    cfg = TrainConfig.from_dict(
        {
            "total_steps": 4 * 8,
            "num_envs": 4,
            "out_dir": str(tmp_path / "run"),
            "log_interval": 0,
            "ppo": {"num_steps_per_env": 8},
            "model": {"preset": "cpu", "encoder_width": 8, "visual_features": 16, "rnn_hidden_dim": 16},
        }
    )
    stats = []

    class Recorder:
        def on_iteration(self, iteration_stats):
            stats.append(iteration_stats)

        def close(self):
            pass

    # 36 px: the smallest frame the nature CNN takes
    with VecNavEnv(DummyFactory(size=36), num_envs=4, num_workers=2, max_episode_length=6) as env:
        train(env, cfg, callbacks=[Recorder()])
    assert [s.iteration for s in stats] == [1]
    assert all(np.isfinite(v) for s in stats for v in s.losses.values())
    assert set(stats[0].episode) == {"success", "length"} and stats[0].mean_return is not None
    events = b"".join(path.read_bytes() for path in (tmp_path / "run" / "tensorboard").glob("events.out.tfevents.*"))
    assert b"Episode/success" in events and b"Episode/length" in events


# ----- the real NavEnv -----
@dataclass(frozen=True)
class NavEnvFactory:
    """Picklable ``make_env(index)``: a NavEnv of ``config`` sharded for env ``index`` of ``count``."""

    config: object
    count: int

    def __call__(self, index: int):
        from policies.envs.nav_env import NavEnv

        return NavEnv(self.config.shard(index, self.count))


@pytest.fixture(scope="module")
def room_config(tmp_path_factory):
    import trimesh

    from policies.envs.nav_env import NavEnvConfig
    from scenekit.episodes import EpisodeSettings
    from scenekit.render.depth import DepthSensorSettings

    folder = tmp_path_factory.mktemp("room")
    boxes = [
        (-0.1, -0.1, -0.1, 5.1, 4.1, 0.0),
        (-0.1, -0.1, 0.0, 0.0, 4.1, 2.5),
        (5.0, -0.1, 0.0, 5.1, 4.1, 2.5),
        (0.0, -0.1, 0.0, 5.0, 0.0, 2.5),
        (0.0, 4.0, 0.0, 5.0, 4.1, 2.5),
        (2.0, 1.5, 0.0, 2.8, 2.3, 0.7),
    ]
    meshes = []
    for x0, y0, z0, x1, y1, z1 in boxes:
        box = trimesh.creation.box(extents=[x1 - x0, y1 - y0, z1 - z0])
        box.apply_translation([(x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2])
        meshes.append(box)
    trimesh.util.concatenate(meshes).export(folder / "room.ply")
    return NavEnvConfig(
        scenes=(str(folder / "room.ply"),),
        navmesh_dir=str(folder / "navmeshes"),
        scene_up="z",
        depth=DepthSensorSettings(width=32, height=32, num_threads=1),
        episode_settings=EpisodeSettings(ratio_threshold=1.0),
    )


@pytest.mark.slow
def test_two_real_nav_envs_step_in_workers_identically_to_one_process(room_config):
    runs = []
    for num_workers in (2, 0):
        with VecNavEnv(NavEnvFactory(room_config, 2), num_envs=2, num_workers=num_workers, seed=3) as env:
            obs = env.get_observations()
            assert obs["depth"].shape == (2, 1, 32, 32) and obs["state"].shape == (2, 5)
            assert obs["depth"].dtype == torch.float32 and 0 <= obs["depth"].min() <= obs["depth"].max() <= 1
            env.set_pedestrian_count(1)
            assert env.get_attr("pedestrian_count") == [1, 1]
            steps = [env.step(torch.tensor([[1.0, 0.3], [0.5, -0.5]])) for _ in range(4)]
            # the stop action ends both episodes: metrics arrive in extras["log"], next episodes start
            obs, rewards, dones, extras = env.step(torch.zeros(2, 2))
            assert dones.tolist() == [True, True] and extras["time_outs"].tolist() == [False, False]
            assert {"success", "spl"} <= set(extras["log"]) and extras["log"]["success"].shape == (2,)
            assert env.episode_length_buf.tolist() == [0, 0] and obs["state"][:, 3:].abs().sum() == 0
            runs.append([*steps, (obs, rewards, dones, extras)])
    for (obs, rewards, dones, _), (obs0, rewards0, dones0, _) in zip(*runs):
        assert torch.equal(obs["depth"], obs0["depth"]) and torch.equal(obs["state"], obs0["state"])
        assert torch.equal(rewards, rewards0) and torch.equal(dones, dones0)
