"""The worker processes of :class:`policies.envs.vec_env.VecNavEnv`: shared buffers, the command
protocol, the worker loop (:func:`worker_main` over an :class:`EnvSlice`) and how workers start.

Workers never import torch for themselves (the fork server preloads it only so that factories
defined next to torch code unpickle fast) and run no learner thread.

Shared buffers
--------------
One ``multiprocessing.shared_memory`` block, created by the main process, holds every per-step array
(:func:`plan_layout`); rows are environment indices (``B = num_envs``):

==================  ====================  ===================================================
name                shape / dtype         written by / meaning
==================  ====================  ===================================================
``obs/<key>``       [B, *shape] env dtype worker: current observation (of the new episode after
                                          an auto-reset)
``reward``          [B] float32           worker: reward of the step just taken
``terminated``      [B] bool              worker: the step ended the episode (success, failure)
``truncated``       [B] bool              worker: the step hit a time limit (the env's own, or
                                          ``force_truncate``)
``action``          [B, A] float32        main: actions for the next step
``force_truncate``  [B] bool              main: end this episode after the next step (a time-out
                                          at ``max_episode_length``)
``progress``        [W] int64             worker ``w``: the env index it is running now, -1 idle
                                          (names the env when a worker dies or hangs)
==================  ====================  ===================================================

Command protocol (``multiprocessing`` Pipe, one per worker; small pickled tuples, no images)
-------------------------------------------------------------------------------------------
At start the worker builds its environments with ``make_env(index)``, resets each (episode 0) and
sends ``("spec", {key: (shape, dtype_str)})``; the main process allocates the block and sends
``("attach", block_name, layout)``; the worker writes its first observations and answers. Then:

==================================  =========================================================
main -> worker                      worker -> main (after writing the shared buffers)
==================================  =========================================================
``("step",)``                       ``("ok", [(env_index, {metric: float}), ...])`` episodes
                                    that ended at this step (``info["episode"]``)
``("reset",)``                      ``("ok", None)``: every env started a new episode
``("call", name, args, indices)``   ``("ok", {env_index: result})``
``("get_attr", name, indices)``     ``("ok", {env_index: value})``
``("close",)``                      ``("ok", None)``, then the process exits
==================================  =========================================================

Any failure answers ``("error", env_index or None, summary, traceback text or "")``,
after which the worker waits for ``close``. Seeds: episode ``e`` of env ``i`` is reset with
:func:`scenekit.seeding.training_episode_seed` ``(seed, i, e)``, so a rollout does not depend on how envs
are spread over workers.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import signal
import sys
import traceback
from multiprocessing import shared_memory
from multiprocessing.connection import Connection
from typing import Callable, Mapping, Sequence

import numpy as np

from scenekit.seeding import training_episode_seed

ALIGNMENT = 64
"""Byte alignment of each array in the shared block."""

_SUM = np.add.reduce  # ndarray.sum without its Python wrapper (the finiteness check of every observation)


START_METHODS = ("forkserver", "spawn")
"""Worker start methods; no "fork": pybullet, open3d and the learner's torch threads do not survive it."""

FORKSERVER_PRELOAD = ("numpy", "torch", "tensordict", "trimesh", "open3d", "pybullet", "policies.envs.workers")
"""Default ``preload``: modules the fork server imports once before it forks any worker, so workers
start with them loaded (shared copy-on-write; NavEnv's stack imports trimesh and open3d lazily, and
they and torch take seconds each to import). Import only: none of them starts a thread at import
but OpenBLAS's idle pool, which is fork-safe, and the server runs nothing, so forking it is safe for
pybullet and open3d. The module defining ``make_env`` is added when it is importable from the
default ``sys.path`` (Python 3.11's fork server ignores the parent's ``sys.path`` and ``__main__``:
a factory in a script or a pytest module is imported by each worker). Missing modules are skipped."""


class EnvFailure(Exception):
    """An env raised or returned bad data: ``env_index`` (or None), a one-line ``summary`` and the
    original ``trace`` (formatted traceback, "" for bad data)."""

    def __init__(self, env_index: int | None, summary: str, trace: str = "") -> None:
        super().__init__(summary)
        self.env_index, self.summary, self.trace = env_index, summary, trace


def env_slices(num_envs: int, num_workers: int) -> list[range]:
    """Contiguous env index ranges, one per worker, sizes differing by at most one."""
    bounds = np.linspace(0, num_envs, num_workers + 1).round().astype(int)
    return [range(int(start), int(stop)) for start, stop in zip(bounds[:-1], bounds[1:])]


def plan_layout(num_envs: int, num_workers: int, num_actions: int, obs_spec: Mapping[str, tuple]) -> dict:
    """Offsets of the shared arrays: ``{name: (byte offset, shape, dtype str)}`` plus ``"nbytes"``."""
    arrays = {f"obs/{key}": ((num_envs, *shape), dtype) for key, (shape, dtype) in obs_spec.items()}
    arrays.update(
        {
            "reward": ((num_envs,), "float32"),
            "terminated": ((num_envs,), "bool"),
            "truncated": ((num_envs,), "bool"),
            "action": ((num_envs, num_actions), "float32"),
            "force_truncate": ((num_envs,), "bool"),
            "progress": ((num_workers,), "int64"),
        }
    )
    layout: dict = {}
    offset = 0
    for name, (shape, dtype) in arrays.items():
        layout[name] = (offset, tuple(int(n) for n in shape), dtype)
        nbytes = int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize
        offset += -(-nbytes // ALIGNMENT) * ALIGNMENT
    layout["nbytes"] = max(offset, ALIGNMENT)
    return layout


def array_views(buffer: memoryview, layout: Mapping) -> dict[str, np.ndarray]:
    """numpy views of ``buffer`` (the shared block) for every array of ``layout``."""
    return {
        name: np.ndarray(shape, dtype=np.dtype(dtype), buffer=buffer, offset=offset)
        for name, entry in layout.items()
        if name != "nbytes"
        for offset, shape, dtype in [entry]
    }


def observation_spec(obs: Mapping, env_index: int) -> dict[str, tuple]:
    """``{key: (shape, dtype str)}`` of one observation dict; raises :class:`EnvFailure` on a non-dict."""
    if not isinstance(obs, Mapping) or not obs:
        raise EnvFailure(
            env_index,
            f"env {env_index}: reset() returned observation {type(obs).__name__}, "
            "expected a non-empty dict of numpy arrays",
        )
    return {str(key): (np.shape(value), np.asarray(value).dtype.str) for key, value in obs.items()}


class EnvSlice:
    """Environments ``env_indices`` of a VecNavEnv, stepped one after the other (in a worker or in-process).

    Parameters
    ----------
    make_env : picklable callable, ``make_env(index) -> env`` (Gymnasium-style reset / step).
    env_indices : the global indices of this slice's envs.
    seed : the VecNavEnv seed (see :func:`scenekit.seeding.training_episode_seed`).
    worker : index of this slice's worker (its ``progress`` entry).
    """

    def __init__(self, make_env: Callable, env_indices: Sequence[int], seed: int, worker: int) -> None:
        self.indices = list(env_indices)
        if not self.indices or self.indices != list(range(self.indices[0], self.indices[0] + len(self.indices))):
            raise ValueError(f"EnvSlice: env indices must be a non-empty contiguous range, got {self.indices}")
        self.seed = seed
        self.worker = worker
        self.episodes = [0] * len(self.indices)
        self.arrays: dict[str, np.ndarray] = {}
        self.spec: dict[str, tuple] = {}
        self.envs = []
        self._obs_arrays: list[tuple[str, np.ndarray]] = []
        self._rows: list[dict[str, np.ndarray]] = []  # per slot: its row of each shared obs array
        try:
            for index in self.indices:
                with self._running(index, "make_env"):
                    self.envs.append(make_env(index))
            self._pending = [self._reset(slot) for slot in range(len(self.indices))]
            self.spec = observation_spec(self._pending[0], self.indices[0])
            # (key, shape, dtype, floating): what _check compares every observation with
            self._expected = [
                (key, shape, np.dtype(dtype), np.dtype(dtype).kind == "f") for key, (shape, dtype) in self.spec.items()
            ]
            for slot, obs in enumerate(self._pending):
                self._check(slot, obs, "reset")
        except BaseException:
            self.close()  # the envs built so far
            raise

    # ----- commands -----
    def attach(self, arrays: dict[str, np.ndarray]) -> None:
        """Start writing into ``arrays`` (the shared views); writes the first observations."""
        self.arrays = arrays
        self._obs_arrays = [(key, arrays[f"obs/{key}"]) for key in self.spec]
        self._rows = [{key: array[index] for key, array in self._obs_arrays} for index in self.indices]
        self._progress(-1)
        for slot, obs in enumerate(self._pending):
            self._store(slot, obs, "reset")
        self._pending = []

    def step(self) -> list[tuple[int, dict[str, float]]]:
        """Step every env with its ``action`` row; auto-reset ended episodes. Returns their metrics.

        The slice's action rows and force-truncate flags are read once (one copy: the main process
        writes the next ones only after this step's reply); each observation is checked and copied
        to its row as its env steps, the float rows' finiteness checked for the whole slice at the
        end (one sum per key), then rewards and flags written for the slice.
        """
        arrays = self.arrays
        progress, worker = arrays["progress"], self.worker
        first, last = self.indices[0], self.indices[-1] + 1  # a slice's envs are contiguous
        actions = arrays["action"][first:last].copy()
        forced = arrays["force_truncate"][first:last].tolist()
        rewards, terminations, truncations = [], [], []
        ended: list[tuple[int, dict[str, float]]] = []
        for slot, (index, env) in enumerate(zip(self.indices, self.envs)):
            progress[worker] = index
            try:
                obs, reward, terminated, truncated, info = env.step(actions[slot])
                reward, terminated = float(reward), bool(terminated)
                truncated = bool(truncated) or forced[slot]
                if not math.isfinite(reward):
                    raise ValueError(f"step() returned a non-finite reward {reward}")
                if terminated or truncated:
                    metrics = (info or {}).get("episode")
                    if metrics:
                        ended.append((index, {str(key): float(value) for key, value in metrics.items()}))
            except Exception as error:  # noqa: BLE001 - reported with the env index
                raise _failure(index, "step", error) from error
            if terminated or truncated:
                self.episodes[slot] += 1
                obs = self._reset(slot)
            self._store(slot, obs, "step", finite=False)
            rewards.append(reward)
            terminations.append(terminated)
            truncations.append(truncated)
        self._check_rows_finite("step")
        arrays["reward"][first:last] = rewards
        arrays["terminated"][first:last] = terminations
        arrays["truncated"][first:last] = truncations
        progress[worker] = -1
        return ended

    def reset(self) -> None:
        """Start a new episode in every env (the next episode seed of each)."""
        for slot in range(len(self.indices)):
            self.episodes[slot] += 1
            self._store(slot, self._reset(slot), "reset")
        self._progress(-1)

    def call(self, name: str, args: Sequence, indices: Sequence[int] | None) -> dict[int, object]:
        """``getattr(env, name)(*args)`` on the envs of ``indices`` (None: all) in this slice."""
        results = {}
        for index, env in zip(self.indices, self.envs):
            if indices is not None and index not in indices:
                continue
            with self._running(index, f"call({name!r})"):
                method = getattr(env, name, None)
                if not callable(method):
                    raise AttributeError(f"{type(env).__name__} has no method {name!r}")
                results[index] = method(*args)
        self._progress(-1)
        return results

    def get_attr(self, name: str, indices: Sequence[int] | None) -> dict[int, object]:
        """``getattr(env, name)`` of the envs of ``indices`` (None: all) in this slice."""
        results = {}
        for index, env in zip(self.indices, self.envs):
            if indices is None or index in indices:
                with self._running(index, f"get_attr({name!r})"):
                    results[index] = getattr(env, name)
        self._progress(-1)
        return results

    def handle(self, command: tuple) -> object:
        """Run a ``step`` / ``reset`` / ``call`` / ``get_attr`` command (module docstring); its reply."""
        if command[0] == "step":
            return self.step()
        if command[0] == "reset":
            return self.reset()
        if command[0] == "call":
            return self.call(command[1], command[2], command[3])
        if command[0] == "get_attr":
            return self.get_attr(command[1], command[2])
        raise ValueError(f"unknown worker command {command[0]!r}; valid: step, reset, call, get_attr")

    def close(self) -> None:
        """Close every env that has a ``close`` method (errors ignored: shutting down)."""
        for env in self.envs:
            try:
                getattr(env, "close", lambda: None)()
            except Exception:  # noqa: BLE001 - best effort at shutdown
                pass
        self.arrays, self._obs_arrays, self._rows = {}, [], []  # no view of the shared block left

    # ----- helpers -----
    def _reset(self, slot: int) -> Mapping:
        index = self.indices[slot]
        with self._running(index, "reset"):
            result = self.envs[slot].reset(seed=training_episode_seed(self.seed, index, self.episodes[slot]))
            if not (isinstance(result, tuple) and len(result) == 2):
                raise TypeError(f"reset() returned {type(result).__name__}, expected (obs, info)")
            return result[0]

    def _check(self, slot: int, obs: Mapping, where: str, finite: bool = True) -> None:
        """Raise :class:`EnvFailure` unless ``obs`` has the keys, shapes and dtypes of ``spec``, all finite
        (``finite=False``: the caller checks the values, :meth:`_check_rows_finite`)."""
        index = self.indices[slot]
        if type(obs) is not dict and not isinstance(obs, Mapping) or obs.keys() != self.spec.keys():
            keys = sorted(obs) if isinstance(obs, Mapping) else type(obs).__name__
            raise EnvFailure(
                index,
                f"env {index}: {where}() returned observation keys {keys}, "
                f"expected {sorted(self.spec)} (those of env {self.indices[0]}'s first reset)",
            )
        for key, shape, dtype, floating in self._expected:
            value = obs[key]
            if type(value) is not np.ndarray or value.shape != shape or value.dtype != dtype:
                got = (np.shape(value), np.asarray(value).dtype.str)
                raise EnvFailure(
                    index,
                    f"env {index}: {where}() returned obs[{key!r}] of shape/dtype {got}, expected {self.spec[key]}",
                )
            # the sum is finite when every value is (one pass, no temporary); else check exactly
            if finite and floating and not math.isfinite(_SUM(value, axis=None)) and not np.isfinite(value).all():
                raise self._not_finite(slot, key, where)

    def _check_rows_finite(self, where: str) -> None:
        """Raise :class:`EnvFailure` for the first env of the slice whose shared float observation rows hold
        a NaN or an infinity (one sum per key over the slice's rows; exact checks only where one is not finite)."""
        first, last = self.indices[0], self.indices[-1] + 1
        for key, _, _, floating in self._expected:
            if not floating:
                continue
            rows = self.arrays[f"obs/{key}"][first:last]
            sums = _SUM(rows.reshape(len(rows), -1), axis=1)
            if not np.isfinite(sums).all():
                for slot in np.flatnonzero(~np.isfinite(sums)).tolist():
                    if not np.isfinite(rows[slot]).all():
                        raise self._not_finite(slot, key, where)

    def _not_finite(self, slot: int, key: str, where: str) -> EnvFailure:
        index = self.indices[slot]
        return EnvFailure(
            index, f"env {index}: {where}() returned non-finite values in obs[{key!r}] (episode {self.episodes[slot]})"
        )

    def _store(self, slot: int, obs: Mapping, where: str, finite: bool = True) -> None:
        """Check ``obs`` (its values too unless ``finite=False``) and write it into its row of the shared arrays."""
        self._check(slot, obs, where, finite)
        for key, row in self._rows[slot].items():
            row[...] = obs[key]

    def _progress(self, index: int) -> None:
        if self.arrays:
            self.arrays["progress"][self.worker] = index

    def _running(self, index: int, what: str) -> _Running:
        self._progress(index)
        return _Running(index, what)


def _failure(index: int, what: str, error: BaseException) -> EnvFailure:
    """``error`` (raised by env ``index`` during ``what``) as an :class:`EnvFailure` with its traceback."""
    if isinstance(error, EnvFailure):
        return error
    trace = "".join(traceback.format_exception(error))
    return EnvFailure(index, f"env {index}: {what} raised {type(error).__name__}: {error}", trace)


class _Running:
    """Context turning any exception of env ``index`` into :class:`EnvFailure` with its traceback."""

    def __init__(self, index: int, what: str) -> None:
        self.index, self.what = index, what

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind, error, trace) -> bool:
        if error is None or isinstance(error, EnvFailure):
            return False
        raise _failure(self.index, self.what, error) from error


def worker_main(conn: Connection, make_env: Callable, env_indices: Sequence[int], seed: int, worker: int) -> None:
    """Entry point of a worker process (module docstring: protocol)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the main process's to handle
    block = None
    envs: EnvSlice | None = None
    try:
        try:
            envs = EnvSlice(make_env, env_indices, seed, worker)
            conn.send(("spec", envs.spec))
        except Exception as error:  # noqa: BLE001 - reported to the main process
            conn.send(_error_reply(error))
        while (command := conn.recv())[0] != "close":
            try:
                if envs is None:
                    raise RuntimeError("the worker failed to start")
                if command[0] == "attach":
                    block = shared_memory.SharedMemory(name=command[1])
                    envs.attach(array_views(block.buf, command[2]))
                    conn.send(("ok", None))
                else:
                    conn.send(("ok", envs.handle(command)))
            except Exception as error:  # noqa: BLE001 - reported to the main process
                conn.send(_error_reply(error))
    except (EOFError, BrokenPipeError, KeyboardInterrupt):
        return  # the main process went away: exit quietly
    finally:
        if envs is not None:
            envs.close()
        if block is not None:
            try:
                block.close()
            except BufferError:
                pass
    # A clean close: skip interpreter teardown (seconds with torch loaded), everything is released.
    sys.stdout.flush()
    sys.stderr.flush()
    conn.send(("ok", None))
    os._exit(0)


def _error_reply(error: Exception) -> tuple:
    if isinstance(error, EnvFailure):
        return ("error", error.env_index, error.summary, error.trace)
    return ("error", None, f"{type(error).__name__}: {error}", "".join(traceback.format_exception(error)))


def start_workers(
    make_env: Callable,
    slices: Sequence[range],
    seed: int,
    start_method: str,
    preload: Sequence[str],
    processes: list,
    conns: list,
) -> None:
    """Start one worker process per env slice, appending each process and its Pipe end as it starts."""
    context = multiprocessing.get_context(start_method)
    if start_method == "forkserver":
        # Effective when this process starts its fork server (its first forkserver process).
        context.set_forkserver_preload([*preload, _factory_module(make_env)])
    for worker, indices in enumerate(slices):
        parent, child = context.Pipe()
        process = context.Process(
            target=worker_main,
            args=(child, make_env, list(indices), seed, worker),
            name=f"VecNavEnv-worker-{worker}",
            daemon=True,
        )
        process.start()
        child.close()
        processes.append(process)
        conns.append(parent)


def exit_cause(process) -> str:
    """Why a dead worker ``process`` ended: "killed by SIGSEGV", "exited with code 1 ..."."""
    process.join(1.0)
    code = process.exitcode
    if code is not None and code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with code {code} (its traceback, if any, is on stderr)"


def _factory_module(make_env: Callable) -> str:
    """Name of the module defining ``make_env`` (a function, a class instance or a functools.partial)."""
    target = getattr(make_env, "func", make_env)
    module = getattr(target, "__module__", None)
    return module if isinstance(module, str) else type(target).__module__
