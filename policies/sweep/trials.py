"""One trial of a sweep: its folder, its status file, and :func:`run_trial` around a :class:`TrialRunner`.

A trial folder ``OUT/trials/<trial id>/`` holds ``status.json`` (:class:`TrialStatus`, written
atomically at every change), the runner's files (:mod:`policies.sweep.stages`: ``run/``,
``candidates/``, ``eval/``, ``logs/``) and, once done, ``results.jsonl`` (its records,
:mod:`policies.sweep.results`). States:

==========  ==================================================================================
pending     listed by a sweep, never started
running     started; a rerun finding it so (the sweep was killed) resumes it: the runner skips the
            stages recorded as done and training continues from its newest checkpoint
done        every stage done, ``results.jsonl`` written; a rerun skips it
failed      a stage raised: ``error`` holds the message, ``log`` the stage's log; a rerun retries it
==========  ==================================================================================

A trial runs under an exclusive lock on ``.lock`` in its folder, so two sweeps never run one trial
at once (the second reports it ``busy``).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Protocol

from policies.sweep.spec import Trial

__all__ = [
    "STATES",
    "StatusFile",
    "TrialOutcome",
    "TrialRunner",
    "TrialStatus",
    "read_status",
    "run_trial",
    "write_json_atomic",
]

STATES = ("pending", "running", "done", "failed")


@dataclass
class TrialStatus:
    """The content of ``status.json``.

    Attributes
    ----------
    trial : the trial id.
    state : one of :data:`STATES`.
    stage : the stage running or last run (e.g. "train", "select", "eval:val2").
    stages : stage name -> ``{"done": bool, "seconds": float (summed over attempts), ...}``.
    attempts : times the trial was started.
    error : the failure's message (state "failed").
    log : the failed stage's log file, relative to the trial folder.
    host, pid : where the last attempt ran; ``child`` the stage's subprocess id.
    updated : wall time of the last write (ISO 8601, UTC).
    """

    trial: str
    state: str = "pending"
    stage: str | None = None
    stages: dict = field(default_factory=dict)
    attempts: int = 0
    error: str | None = None
    log: str | None = None
    host: str | None = None
    pid: int | None = None
    child: int | None = None
    updated: str | None = None


def write_json_atomic(path: str | Path, data: object) -> None:
    """Write ``data`` as JSON to ``path`` through a temporary file and a rename (never half written)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    temporary.write_text(json.dumps(data, indent=2) + "\n")
    os.replace(temporary, path)


def read_status(folder: str | Path) -> TrialStatus | None:
    """``folder/status.json``, or None when there is none."""
    path = Path(folder) / "status.json"
    if not path.is_file():
        return None
    data = json.loads(path.read_text())
    return TrialStatus(**{k: v for k, v in data.items() if k in TrialStatus.__dataclass_fields__})


class StatusFile:
    """A trial's ``status.json``: every method changes the status and writes it at once."""

    def __init__(self, folder: str | Path, trial_id: str):
        self.folder = Path(folder)
        self.status = read_status(self.folder) or TrialStatus(trial_id)

    def write(self) -> None:
        self.status.updated = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        write_json_atomic(self.folder / "status.json", asdict(self.status))

    def start(self) -> None:
        self.status.state, self.status.error, self.status.log = "running", None, None
        self.status.attempts += 1
        self.status.host, self.status.pid = socket.gethostname(), os.getpid()
        self.write()

    def stage_done(self, name: str) -> bool:
        return bool(self.status.stages.get(name, {}).get("done"))

    def begin_stage(self, name: str) -> None:
        self.status.stage = name
        self.status.stages.setdefault(name, {"done": False, "seconds": 0.0})
        self.write()

    def set_child(self, pid: int | None) -> None:
        self.status.child = pid
        self.write()

    def add_seconds(self, name: str, seconds: float) -> None:
        entry = self.status.stages.setdefault(name, {"done": False, "seconds": 0.0})
        entry["seconds"] = round(entry.get("seconds", 0.0) + seconds, 3)
        self.write()

    def end_stage(self, name: str, **info) -> None:
        """Mark stage ``name`` done, with extra ``info`` (plain data) kept beside it."""
        entry = self.status.stages.setdefault(name, {"done": False, "seconds": 0.0})
        entry.update(info, done=True)
        self.status.child = None
        self.write()

    def finish(self) -> None:
        self.status.state, self.status.stage, self.status.child = "done", None, None
        self.write()

    def fail(self, error: str, log: str | None = None) -> None:
        self.status.state, self.status.error, self.status.log, self.status.child = "failed", error, log, None
        self.write()


class TrialRunner(Protocol):
    """Runs a trial's stages in its folder (:class:`policies.sweep.stages.CliTrialRunner`; tests: fakes).

    ``run`` must be resumable: called again on the folder of an interrupted or failed attempt it
    skips the stages ``status.stage_done`` reports and continues the rest. It returns the trial's
    result records (:mod:`policies.sweep.results`) and raises on failure; a failure may carry a
    ``log`` attribute (the stage's log file, relative to the folder). Picklable (Ray sends it).
    """

    def run(self, trial: Trial, folder: Path, status: StatusFile) -> list[dict]: ...


@dataclass(frozen=True)
class TrialOutcome:
    """What :func:`run_trial` reports: the trial id, its state afterwards ("done", "failed" or "busy"),
    the error (failed), the attempt's wall seconds and whether it resumed an earlier attempt."""

    trial: str
    state: str
    error: str | None = None
    seconds: float = 0.0
    resumed: bool = False


@contextlib.contextmanager
def trial_lock(folder: Path, name: str = ".lock"):
    """Hold the exclusive lock of ``folder/name``; yields False (without waiting) when another process holds it.

    A trial's lock is ``.lock`` in its folder; :mod:`policies.sweep.run` takes the sweep folder's
    ``.sweep.lock`` with it too.
    """
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / name, "w") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def run_trial(runner: TrialRunner, trial: Trial, folder: str | Path) -> TrialOutcome:
    """Run (or resume) ``trial`` in ``folder`` with ``runner``; record its status and results.

    A done trial is not run again. An exception of the runner marks the trial failed with its
    message (the sweep goes on with the others); KeyboardInterrupt leaves it "running" (resumed next
    time) and propagates.
    """
    from policies.sweep.results import write_trial_records

    folder = Path(folder)
    start = time.perf_counter()
    with trial_lock(folder) as locked:
        if not locked:
            return TrialOutcome(trial.id, "busy", "another process runs this trial")
        status = StatusFile(folder, trial.id)
        if status.status.state == "done":
            return TrialOutcome(trial.id, "done")
        resumed = status.status.attempts > 0
        status.start()
        try:
            records = runner.run(trial, folder, status)
            write_trial_records(folder, records)
        except Exception as error:  # noqa: BLE001 - recorded; the sweep goes on with the other trials
            message = f"{type(error).__name__}: {error}"
            (folder / "logs").mkdir(exist_ok=True)
            (folder / "logs" / "error.txt").write_text("".join(traceback.format_exception(error)))
            status.fail(message, getattr(error, "log", None) or "logs/error.txt")
            return TrialOutcome(trial.id, "failed", message, time.perf_counter() - start, resumed)
        status.finish()
        return TrialOutcome(trial.id, "done", None, time.perf_counter() - start, resumed)
