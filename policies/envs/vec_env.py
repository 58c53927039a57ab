"""N navigation environments over worker processes, as an rsl-rl ``VecEnv``.

:class:`VecNavEnv` spreads ``num_envs`` Gymnasium-style environments (``reset(seed=, options=) ->
(obs, info)``, ``step(action) -> (obs, reward, terminated, truncated, info)``, e.g.
:class:`policies.envs.nav_env.NavEnv`) over ``num_workers`` processes, each stepping its contiguous
slice of envs one after the other. Workers write observations, rewards and flags into one shared
memory block; commands and the rare episode metrics go over one Pipe per worker, so no image is
ever pickled (protocol and buffer layout: :mod:`policies.envs.workers`). Workers start from a fork
server (or "spawn"), never by forking this process, whose torch threads would not survive it.

Observations (``TensorDict``, batch ``[num_envs]``, on ``device``, fresh tensors every step): one
entry per key of the env's observation dict, ``[B, *shape]`` with the env's dtype; for NavEnv
``depth`` [B, 1, H, W] float32 and ``state`` [B, 5] float32 (as :mod:`policies.envs.fake`).
Actions ``[B, num_actions]`` float32 go to each env unchanged (NavEnv clips them to [-1, 1]).

Episodes
--------
- Auto-reset: when a step ends an episode (terminated or truncated) the worker resets that env at
  once; the returned observation is the first of the new episode, while ``rewards``, ``dones`` and
  ``extras["time_outs"]`` describe the step that ended the old one.
- ``dones`` [B] bool = terminated | truncated; ``extras["time_outs"]`` [B] bool = truncated and not
  terminated (rsl-rl bootstraps the value there).
- Time limit: an episode is also truncated when ``episode_length_buf`` reaches
  ``max_episode_length``, so rsl-rl's ``init_at_random_ep_len`` staggers episode ends as intended.
- ``extras["log"]``: for every metric of ``info["episode"]`` of the episodes that ended at this step,
  a float32 tensor of their values, one per episode (``{}`` when none ended). rsl-rl 5.5.1's logger
  (which reads ``extras["episode"]`` instead when present) concatenates these tensors over the
  rollout and writes their mean as ``Episode/<metric>`` (keys without "/"): a mean over episodes,
  where per-step means would weight a step with one ended episode like a step with ten.
  ``policies.train`` reads the same tensors. Episodes cut at ``max_episode_length`` before the
  env ends them itself carry no ``info["episode"]`` and add no metrics.
- Seeds: episode ``e`` of env ``i`` is reset with a seed derived from ``(seed, i, e)``, so the same
  seed gives the same rollouts bit for bit for any ``num_workers``.

Failures
--------
An env that raises (or returns a bad observation, a NaN) or a worker process that dies (segfault,
``SIGKILL``, out of memory) or stays silent too long (``timeout``) raises :class:`EnvWorkerError`
naming the worker, the env and the original traceback or exit signal; the VecNavEnv then closes.
"""

from __future__ import annotations

import os
import pickle
import time
from multiprocessing import shared_memory
from multiprocessing.connection import wait
from typing import Callable, Sequence

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from policies.envs.workers import (
    FORKSERVER_PRELOAD,
    START_METHODS,
    EnvFailure,
    EnvSlice,
    array_views,
    env_slices,
    exit_cause,
    plan_layout,
    start_workers,
)


class VecNavEnvError(ValueError):
    """A bad VecNavEnv argument (count, action tensor, env index, factory); the message names it."""


class EnvWorkerError(RuntimeError):
    """An environment worker failed: ``worker`` (index, None in-process), ``env_index`` (None if
    unknown), ``details`` (the original exception and traceback, or the exit status)."""

    def __init__(
        self, message: str, worker: int | None = None, env_index: int | None = None, details: str = ""
    ) -> None:
        super().__init__(message)
        self.worker, self.env_index, self.details = worker, env_index, details


class VecNavEnv(VecEnv):
    """``num_envs`` environments from ``make_env`` over worker processes (module docstring).

    Parameters
    ----------
    make_env : picklable callable, ``make_env(index: int) -> env``, e.g. ``functools.partial(NavEnv,
        config)`` wrapped to take the index, or a module-level function; called once per env, in
        the env's worker.
    num_envs : number of environments, >= 1.
    num_workers : worker processes, >= 0; None: ``os.cpu_count()``; never more than ``num_envs``.
        0 steps every env in this process (debugging, tests).
    seed : base seed of every episode seed, int >= 0.
    device : torch device of observations, rewards, dones and extras.
    max_episode_length : steps after which an episode is truncated, >= 1.
    num_actions : action size, >= 1 (2 for NavEnv: linear and angular velocity in [-1, 1]).
    timeout : seconds to wait for a worker's answer to one step / reset / call before raising
        :class:`EnvWorkerError`, > 0; None waits as long as the worker lives.
    startup_timeout : the same for building and first resetting the envs (scene loading, navmesh
        builds), > 0 or None.
    start_method : one of :data:`START_METHODS`.
    preload : modules the fork server imports before forking workers ("forkserver" only; effective
        when this process starts its fork server, i.e. at the first forkserver VecNavEnv), see
        :data:`FORKSERVER_PRELOAD`.
    """

    def __init__(
        self,
        make_env: Callable,
        num_envs: int,
        num_workers: int | None = None,
        seed: int = 0,
        device: str | torch.device = "cpu",
        max_episode_length: int = 500,
        num_actions: int = 2,
        timeout: float | None = 300.0,
        startup_timeout: float | None = 1800.0,
        start_method: str = "forkserver",
        preload: Sequence[str] = FORKSERVER_PRELOAD,
    ) -> None:
        self._closed = True  # until the workers run; close() and __del__ rely on it
        self._workers: list = []
        self._conns: list = []
        self._block = None
        self._arrays: dict[str, np.ndarray] = {}
        self._local: EnvSlice | None = None
        for name, value, low in (
            ("num_envs", num_envs, 1),
            ("seed", seed, 0),
            ("max_episode_length", max_episode_length, 1),
            ("num_actions", num_actions, 1),
        ):
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < low:
                raise VecNavEnvError(f"VecNavEnv {name}: expected an int >= {low}, got {value!r}")
        if num_workers is None:
            num_workers = os.cpu_count() or 1
        if not isinstance(num_workers, (int, np.integer)) or num_workers < 0:
            raise VecNavEnvError(f"VecNavEnv num_workers: expected None or an int >= 0, got {num_workers!r}")
        for name, value in (("timeout", timeout), ("startup_timeout", startup_timeout)):
            if value is not None and not value > 0:
                raise VecNavEnvError(f"VecNavEnv {name}: expected None or seconds > 0, got {value!r}")
        if start_method not in START_METHODS:
            raise VecNavEnvError(f"VecNavEnv start_method {start_method!r}: valid choices are {list(START_METHODS)}")
        if not callable(make_env):
            raise VecNavEnvError(f"VecNavEnv make_env: expected a callable make_env(index) -> env, got {make_env!r}")
        if num_workers:
            try:
                pickle.dumps(make_env)
            except Exception as error:
                raise VecNavEnvError(
                    f"VecNavEnv make_env {make_env!r} cannot be pickled for the worker processes "
                    f"({error}); use a module-level function or class instance, or a "
                    "functools.partial of one"
                ) from error
        self.num_envs = int(num_envs)
        self.num_workers = min(int(num_workers), self.num_envs)
        self.num_actions = int(num_actions)
        self.max_episode_length = int(max_episode_length)
        self.seed = int(seed)
        self.device = torch.device(device)
        self.timeout, self.startup_timeout = timeout, startup_timeout
        self.cfg = {
            "num_envs": self.num_envs,
            "num_workers": self.num_workers,
            "seed": self.seed,
            "max_episode_length": self.max_episode_length,
            "num_actions": self.num_actions,
            "make_env": repr(make_env),
        }
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        self.slices = env_slices(self.num_envs, max(self.num_workers, 1))
        """Env index range of each worker."""
        self._closed = False
        try:
            if self.num_workers == 0:
                self._start_in_process(make_env)
            else:
                self._start_workers(make_env, start_method, preload)
        except BaseException:
            self.close()
            raise
        self._obs = self._observations()

    # ----- rsl-rl VecEnv -----
    def get_observations(self) -> TensorDict:
        """The current observations, ``TensorDict`` batch ``[num_envs]`` (module docstring)."""
        self._check_open()
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Step every env once (auto-resetting ended episodes).

        Parameters
        ----------
        actions : [num_envs, num_actions] float, finite.

        Returns
        -------
        observations (TensorDict [num_envs]), rewards [num_envs] float32, dones [num_envs] bool,
        extras ``{"time_outs": [num_envs] bool, "log": {metric: [episodes ended] float32}}``.
        """
        self._check_open()
        actions = torch.as_tensor(actions)
        if tuple(actions.shape) != (self.num_envs, self.num_actions):
            raise VecNavEnvError(
                f"VecNavEnv.step: expected actions of shape ({self.num_envs}, {self.num_actions}), "
                f"got {tuple(actions.shape)}"
            )
        actions = actions.detach().to("cpu", torch.float32).numpy()
        if not np.isfinite(actions).all():
            bad = np.flatnonzero(~np.isfinite(actions).all(axis=1)).tolist()
            raise VecNavEnvError(f"VecNavEnv.step: non-finite actions for envs {bad}")
        self._arrays["action"][:] = actions
        limit = (self.episode_length_buf + 1 >= self.max_episode_length).cpu().numpy()
        self._arrays["force_truncate"][:] = limit
        ended = self._command(("step",), "step")
        terminated = torch.from_numpy(self._arrays["terminated"].copy())
        truncated = torch.from_numpy(self._arrays["truncated"].copy())
        rewards = torch.from_numpy(self._arrays["reward"].copy()).to(self.device)
        dones = (terminated | truncated).to(self.device)
        time_outs = (truncated & ~terminated).to(self.device)
        self.episode_length_buf = torch.where(dones, 0, self.episode_length_buf.to(self.device) + 1)
        self._obs = self._observations()
        return self._obs, rewards, dones, {"time_outs": time_outs, "log": self._episode_log(ended)}

    # ----- extras -----
    def reset(self) -> TensorDict:
        """Start a new episode in every env (each env's next episode seed); returns the observations."""
        self._check_open()
        self._command(("reset",), "reset")
        self.episode_length_buf = torch.zeros_like(self.episode_length_buf)
        self._obs = self._observations()
        return self._obs

    def call(self, method_name: str, args: Sequence = (), env_indices: Sequence[int] | None = None) -> list:
        """Call ``env.<method_name>(*args)`` on the envs ``env_indices`` (None: all), between steps.

        Returns the results in env index order. A curriculum changes the pedestrian count this way
        (:meth:`set_pedestrian_count`; NavEnv applies it from each env's next episode).
        """
        return self._gather(("call", method_name, tuple(args)), env_indices, f"call({method_name!r})")

    def get_attr(self, name: str, env_indices: Sequence[int] | None = None) -> list:
        """``env.<name>`` of the envs ``env_indices`` (None: all), in env index order (e.g. ``timings``)."""
        return self._gather(("get_attr", name), env_indices, f"get_attr({name!r})")

    def _gather(self, command: tuple, env_indices: Sequence[int] | None, what: str) -> list:
        self._check_open()
        indices = range(self.num_envs) if env_indices is None else [int(i) for i in env_indices]
        bad = [i for i in indices if not 0 <= i < self.num_envs]
        if bad:
            raise VecNavEnvError(f"VecNavEnv.{what}: env indices {bad} outside [0, {self.num_envs})")
        chosen = None if env_indices is None else sorted(set(indices))
        replies = self._command((*command, chosen), what)
        results = {index: value for reply in replies for index, value in reply.items()}
        return [results[index] for index in (range(self.num_envs) if chosen is None else chosen)]

    def set_pedestrian_count(self, count: int) -> None:
        """``env.set_pedestrian_count(count)`` in every env (pedestrians per episode, >= 0)."""
        if not isinstance(count, (int, np.integer)) or count < 0:
            raise VecNavEnvError(f"VecNavEnv.set_pedestrian_count: expected an int >= 0, got {count!r}")
        self.call("set_pedestrian_count", (int(count),))

    def set_stop_enabled(self, enabled: bool) -> None:
        """``env.set_stop_enabled(enabled)`` in every env (the stop box ends episodes, or not: a warm-up)."""
        if not isinstance(enabled, (bool, np.bool_)):
            raise VecNavEnvError(f"VecNavEnv.set_stop_enabled: expected True or False, got {enabled!r}")
        self.call("set_stop_enabled", (bool(enabled),))

    @property
    def worker_pids(self) -> list[int]:
        """Process id of each worker (empty in-process)."""
        return [process.pid for process in self._workers]

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Stop the workers (politely, then terminate / kill) and free the shared memory. Idempotent."""
        self._shutdown(grace=5.0)

    def _shutdown(self, grace: float) -> None:
        """``close()``, waiting at most ``grace`` seconds for workers to exit before terminating them."""
        if not hasattr(self, "_block"):
            return  # __init__ failed before any resource existed
        self._closed = True
        for conn, process in zip(self._conns, self._workers):
            if process.is_alive():
                try:
                    conn.send(("close",))
                except (OSError, ValueError):
                    pass
        deadline = time.monotonic() + grace
        for process in self._workers:
            process.join(max(0.0, deadline - time.monotonic()))
            if process.is_alive():
                process.terminate()
                process.join(1.0)
            if process.is_alive():
                process.kill()
                process.join(1.0)
        for conn in self._conns:
            conn.close()
        if self._local is not None:
            self._local.close()
            self._local = None
        self._workers, self._conns = [], []
        self._arrays = {}
        if self._block is not None:
            try:
                self._block.close()
            except BufferError:
                pass  # a view still exists somewhere; unlinking frees the memory once it goes
            try:
                self._block.unlink()
            except FileNotFoundError:
                pass
            self._block = None

    def __enter__(self) -> VecNavEnv:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - never raise from a finalizer
            pass

    # ----- internals -----
    def _start_in_process(self, make_env: Callable) -> None:
        try:
            self._local = EnvSlice(make_env, range(self.num_envs), self.seed, 0)
        except EnvFailure as failure:
            raise self._env_error(None, failure.env_index, failure.summary, failure.trace, "start") from failure
        layout = plan_layout(self.num_envs, 1, self.num_actions, self._local.spec)
        self._arrays = array_views(memoryview(bytearray(layout["nbytes"])), layout)
        self._local.attach(self._arrays)
        self._spec = self._local.spec

    def _start_workers(self, make_env: Callable, start_method: str, preload: Sequence[str]) -> None:
        start_workers(make_env, self.slices, self.seed, start_method, preload, self._workers, self._conns)
        specs = self._collect("start")
        for worker, spec in enumerate(specs):
            if spec != specs[0]:
                raise self._fail(
                    EnvWorkerError(
                        f"VecNavEnv worker {worker}: env {self.slices[worker][0]} observes {spec}, but env 0 observes "
                        f"{specs[0]}; every env must have the same observation keys, shapes and dtypes",
                        worker=worker,
                        env_index=self.slices[worker][0],
                    )
                )
        self._spec = specs[0]
        layout = plan_layout(self.num_envs, self.num_workers, self.num_actions, self._spec)
        self._block = shared_memory.SharedMemory(create=True, size=layout["nbytes"])
        self._arrays = array_views(self._block.buf, layout)
        self._arrays["progress"][:] = -1
        self._command(("attach", self._block.name, layout), "attach")

    def _observations(self) -> TensorDict:
        # numpy's single-threaded memcpy: torch's parallel copy is 10-50x slower on a busy machine
        data = {key: torch.from_numpy(self._arrays[f"obs/{key}"].copy()).to(self.device) for key in self._spec}
        return TensorDict(data, batch_size=[self.num_envs], device=self.device)

    def _episode_log(self, ended: list) -> dict[str, torch.Tensor]:
        values: dict[str, list[float]] = {}
        for reply in ended:
            for _, metrics in reply:
                for key, value in metrics.items():
                    values.setdefault(key, []).append(value)
        return {key: torch.tensor(vals, dtype=torch.float32, device=self.device) for key, vals in values.items()}

    def _command(self, command: tuple, what: str) -> list:
        """Send ``command`` to every worker (or run it in-process); their replies, in worker order."""
        if self._local is not None:
            try:
                return [self._local.handle(command)]
            except EnvFailure as failure:
                error = self._env_error(None, failure.env_index, failure.summary, failure.trace, what)
                raise self._fail(error) from failure
        for worker, conn in enumerate(self._conns):
            try:
                conn.send(command)
            except (OSError, ValueError) as error:
                raise self._fail(self._death(worker, what, f"its pipe is closed ({error})")) from None
        try:
            return self._collect(what)
        except KeyboardInterrupt:
            self._shutdown(grace=0.5)  # replies are still pending: this VecNavEnv cannot go on
            raise

    def _collect(self, what: str, workers: Sequence[int] | None = None) -> list:
        """Wait for one reply per worker (of ``workers``, default all), watching deaths and the timeout;
        the replies in that order."""
        timeout = self.startup_timeout if what in ("start", "attach") else self.timeout
        workers = range(len(self._conns)) if workers is None else list(workers)
        replies: dict[int, object] = {}
        waiting = {self._conns[worker]: worker for worker in workers}
        sentinels = {self._workers[worker].sentinel: worker for worker in waiting.values()}
        deadline = None if timeout is None else time.monotonic() + timeout
        while waiting:
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            ready = wait([*waiting, *sentinels], timeout=remaining)
            if not ready:
                silent = sorted(waiting.values())
                names = ", ".join(f"{w} ({_where(self._current_env(w), self.slices[w])})" for w in silent)
                raise self._fail(
                    EnvWorkerError(
                        f"VecNavEnv worker{'s' * (len(silent) > 1)} {names} did not answer {what} within {timeout} s "
                        "(hung; if the env is only slow, raise VecNavEnv's timeout / startup_timeout)",
                        worker=silent[0],
                        env_index=self._current_env(silent[0]),
                    )
                )
            for item in ready:
                if item in waiting:
                    worker = waiting[item]
                    try:
                        reply = item.recv()
                    except (EOFError, OSError):
                        raise self._fail(self._death(worker, what)) from None
                    if reply[0] == "error":
                        raise self._fail(self._env_error(worker, *reply[1:], what=what))
                    replies[worker] = reply[1]
                    del waiting[item]
                    sentinels = {s: w for s, w in sentinels.items() if w != worker}
                elif item in sentinels and not self._conns[sentinels[item]].poll():
                    raise self._fail(self._death(sentinels[item], what))
        return [replies[worker] for worker in workers]

    def _current_env(self, worker: int) -> int | None:
        progress = self._arrays.get("progress")
        index = int(progress[worker]) if progress is not None else -1
        return index if index >= 0 else None

    def _death(self, worker: int, what: str, cause: str = "") -> EnvWorkerError:
        process = self._workers[worker]
        cause = cause or exit_cause(process)
        env_index = self._current_env(worker)
        return EnvWorkerError(
            f"VecNavEnv worker {worker} (pid {process.pid}, {_where(env_index, self.slices[worker])}) "
            f"died during {what}: {cause}",
            worker=worker,
            env_index=env_index,
            details=cause,
        )

    def _env_error(
        self, worker: int | None, env_index: int | None, summary: str, trace: str, what: str
    ) -> EnvWorkerError:
        place = "in-process" if worker is None else f"worker {worker}"
        if env_index is None:
            summary = f"{what} failed: {summary}"
        message = f"VecNavEnv {place}: {summary}" + (f"\n\nOriginal traceback:\n{trace}" if trace else "")
        return EnvWorkerError(message, worker=worker, env_index=env_index, details=trace or summary)

    def _fail(self, error: EnvWorkerError) -> EnvWorkerError:
        """Close everything (a failed VecNavEnv cannot go on) and hand back ``error`` to raise."""
        self._shutdown(grace=0.5)  # a hung worker does not get 5 s to read its close command
        return error

    def _check_open(self) -> None:
        if self._closed:
            raise EnvWorkerError("VecNavEnv is closed (close() was called or a worker failed)")


def _where(env_index: int | None, indices: range) -> str:
    """ "in env 3" when the env is known, else the worker's envs: "env 2" / "envs 2-3"."""
    if env_index is not None:
        return f"in env {env_index}"
    return f"envs {indices.start}-{indices.stop - 1}" if len(indices) > 1 else f"env {indices.start}"
