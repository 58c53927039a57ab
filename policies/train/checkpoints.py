"""Checkpoint files of a run folder, and whether a run may start or resume there (light: no torch import).

``OUT/checkpoints/model_XXXX.pt``, XXXX = completed PPO updates, written atomically by
:meth:`policies.train.loop.NavRunner.save`.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from policies.errors import ConfigError

__all__ = [
    "CHECKPOINT_NAME",
    "checkpoint_path",
    "latest_checkpoint",
    "remove_stale_temporaries",
    "resume_checkpoint",
]

CHECKPOINT_NAME = re.compile(r"model_(\d+)")
"""Checkpoint file stems: ``model_XXXX`` (XXXX = completed updates)."""

TEMPORARY_NAME = re.compile(r"\.model_\d+\.pt\.(\d+)\.tmp")
"""A checkpoint being written: ``.model_XXXX.pt.PID.tmp`` (renamed onto ``model_XXXX.pt`` when complete)."""


def checkpoint_path(out_dir: str | Path, iteration: int) -> Path:
    """``OUT/checkpoints/model_XXXX.pt`` for ``iteration`` completed updates."""
    return Path(out_dir) / "checkpoints" / f"model_{iteration:04d}.pt"


def latest_checkpoint(out_dir: str | Path) -> Path | None:
    """The checkpoint with the most updates in ``OUT/checkpoints``, or None."""
    found = [
        (int(m.group(1)), p)
        for p in (Path(out_dir) / "checkpoints").glob("model_*.pt")
        if (m := CHECKPOINT_NAME.fullmatch(p.stem)) and p.suffix == ".pt"
    ]
    return max(found)[1] if found else None


def resume_checkpoint(out_dir: str | Path, resume: bool) -> Path | None:
    """The checkpoint a run in ``out_dir`` starts from: the newest with ``resume``, else None.

    Raises
    ------
    ConfigError
        ``out_dir`` already holds checkpoints and ``resume`` is False (a run is never overwritten).
    """
    latest = latest_checkpoint(out_dir)
    if latest is not None and not resume:
        raise ConfigError(
            f"{out_dir} already holds checkpoints (newest {latest.name}); "
            "add --resume to continue it or pick another --out"
        )
    return latest


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


def remove_stale_temporaries(out_dir: str | Path) -> list[Path]:
    """Delete the half-written checkpoints a killed run left in ``OUT/checkpoints``; returns them.

    A temporary ``.model_XXXX.pt.PID.tmp`` is stale when process PID no longer runs (a live writer's
    file is kept). The complete checkpoints are never touched.
    """
    removed = []
    for path in sorted((Path(out_dir) / "checkpoints").glob(".model_*.tmp")):
        match = TEMPORARY_NAME.fullmatch(path.name)
        if match and int(match.group(1)) != os.getpid() and not _process_alive(int(match.group(1))):
            path.unlink(missing_ok=True)
            removed.append(path)
    return removed
