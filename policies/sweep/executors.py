"""Where a sweep's trials run: :class:`LocalExecutor` (this machine) or :class:`RayExecutor` (a Ray cluster).

Both take :class:`TrialJob` objects (a runner, a trial, its folder; :func:`policies.sweep.trials.run_trial`
when called) and report each :class:`~policies.sweep.trials.TrialOutcome` to ``on_done`` as it
arrives, in the calling thread. A trial's own failure is an outcome, never an exception here.

- ``local`` runs ``max_parallel`` trials at once (default 1; each trial is its own processes), and
  needs nothing beyond the core install.
- ``ray`` runs each trial as a Ray task asking for the spec's ``resources`` (CPUs, GPUs), at most
  ``max_parallel`` in flight (default: as many as the cluster fits). Without ``address`` it starts
  a local Ray (``num_cpus`` CPUs, default all) or joins the one ``ray start`` runs on this machine;
  with ``address`` (``HOST:6379``, ``ray://HOST:10001`` or ``auto``) it joins that cluster, whose
  nodes must see the sweep folder and the data folder at the same paths (a shared file system) and
  have dynnav installed. The ``ray`` package is the optional extra ``dynnav[ray]``.
"""

from __future__ import annotations

import importlib.util
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Protocol, Sequence

from policies.errors import UsageError
from policies.sweep.spec import Resources, Trial
from policies.sweep.trials import StatusFile, TrialOutcome, TrialRunner, run_trial

__all__ = ["EXECUTORS", "Executor", "LocalExecutor", "RayExecutor", "TrialJob", "make_executor"]

EXECUTORS = ("local", "ray")


@dataclass(frozen=True)
class TrialJob:
    """One trial to run: calling it runs :func:`run_trial` (picklable, so Ray can send it)."""

    runner: TrialRunner
    trial: Trial
    folder: str

    def __call__(self) -> TrialOutcome:
        return run_trial(self.runner, self.trial, Path(self.folder))


class Executor(Protocol):
    """Runs jobs; calls ``on_done(outcome)`` in the caller's thread as each trial ends."""

    def run(self, jobs: Sequence[TrialJob], on_done: Callable[[TrialOutcome], None]) -> None: ...


class LocalExecutor:
    """Trials on this machine, ``max_parallel`` (>= 1) at a time."""

    def __init__(self, max_parallel: int = 1):
        if isinstance(max_parallel, bool) or not isinstance(max_parallel, int) or max_parallel < 1:
            raise UsageError(f"--max-parallel: expected an integer >= 1, got {max_parallel!r}")
        self.max_parallel = max_parallel

    def run(self, jobs: Sequence[TrialJob], on_done: Callable[[TrialOutcome], None]) -> None:
        if self.max_parallel == 1:
            for job in jobs:
                on_done(job())
            return
        with ThreadPoolExecutor(self.max_parallel, thread_name_prefix="trial") as pool:
            for future in as_completed([pool.submit(job) for job in jobs]):
                on_done(future.result())


def _call(job: TrialJob) -> TrialOutcome:
    return job()


class RayExecutor:
    """Trials as Ray tasks (module docstring).

    Parameters
    ----------
    resources : one trial's request (CPUs, GPUs).
    address : a running cluster to join; None: a local Ray.
    max_parallel : at most this many trials in flight (>= 1); None: as many as the cluster fits.
    num_cpus : CPUs of a local Ray (None: all of this machine's); ignored with ``address``.
    """

    def __init__(
        self,
        resources: Resources = Resources(),
        address: str | None = None,
        max_parallel: int | None = None,
        num_cpus: int | None = None,
    ):
        if importlib.util.find_spec("ray") is None:
            raise UsageError("--executor ray needs the ray package: pip install 'dynnav[ray]'")
        if max_parallel is not None and (isinstance(max_parallel, bool) or max_parallel < 1):
            raise UsageError(f"--max-parallel: expected an integer >= 1, got {max_parallel!r}")
        self.resources, self.address, self.max_parallel, self.num_cpus = resources, address, max_parallel, num_cpus

    def run(self, jobs: Sequence[TrialJob], on_done: Callable[[TrialOutcome], None]) -> None:
        import ray

        started = not ray.is_initialized()
        if started:
            if self.address:  # a running cluster (or a Ray Client address): its own settings apply
                ray.init(address=self.address, log_to_driver=False)
            else:
                ray.init(num_cpus=self.num_cpus, include_dashboard=False, log_to_driver=False, configure_logging=False)
        try:
            remote = ray.remote(num_cpus=self.resources.cpus, num_gpus=self.resources.gpus, max_retries=0)(_call)
            queue, pending = list(jobs), {}
            while queue or pending:
                while queue and (self.max_parallel is None or len(pending) < self.max_parallel):
                    job = queue.pop(0)
                    pending[remote.remote(job)] = job
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    job = pending.pop(ref)
                    try:
                        outcome = ray.get(ref)
                    except Exception as error:  # noqa: BLE001 - the task's worker died (OOM, node lost)
                        outcome = _lost(job, error)
                    on_done(outcome)
        finally:
            if started:
                ray.shutdown()


def _lost(job: TrialJob, error: Exception) -> TrialOutcome:
    """Record a trial whose Ray task died without reporting (its own status could not say so)."""
    message = f"the Ray task died: {type(error).__name__}: {str(error).splitlines()[0] if str(error) else ''}"
    status = StatusFile(job.folder, job.trial.id)
    status.fail(message)
    return TrialOutcome(job.trial.id, "failed", message)


def make_executor(
    name: str,
    resources: Resources,
    address: str | None = None,
    max_parallel: int | None = None,
    num_cpus: int | None = None,
) -> Executor:
    """The executor called ``name`` (one of :data:`EXECUTORS`); UsageError for a bad name or option."""
    if name not in EXECUTORS:
        raise UsageError(f"unknown --executor {name!r}; valid executors: {', '.join(EXECUTORS)}")
    if name == "local":
        if address is not None:
            raise UsageError("--address is for --executor ray (a Ray cluster to join)")
        return LocalExecutor(1 if max_parallel is None else max_parallel)
    return RayExecutor(resources, address, max_parallel, num_cpus)
