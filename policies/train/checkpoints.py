"""Checkpoint files of a run folder, whether a run may start or resume there, and reading one.

``OUT/checkpoints/model_XXXX.pt``, XXXX = completed PPO updates, written atomically by
:meth:`policies.train.loop.NavRunner.save`. :func:`read_checkpoint` is the one place a checkpoint
file is read (torch imported there only): a corrupt or foreign file raises
:class:`policies.errors.CheckpointError` naming it. A resumed run skips corrupt checkpoints
(:func:`resume_checkpoint`) and keeps them under another name (:func:`set_aside_after`).

``OUT/checkpoints/model_XXXX_avgK.pt`` (:func:`average_checkpoints`) is the uniform average of the
weights of the K newest checkpoints up to ``model_XXXX``: a policy to evaluate and select like the
others (:data:`EVALUABLE_NAME`), never one to resume from (:func:`checkpoints` lists training
checkpoints only).
"""

from __future__ import annotations

import os
import pickle
import re
import warnings
from pathlib import Path

from policies.errors import CheckpointError, ConfigError

__all__ = [
    "AVERAGED_NAME",
    "CHECKPOINT_KEYS",
    "CHECKPOINT_NAME",
    "EVALUABLE_NAME",
    "average_checkpoints",
    "averaged_path",
    "checkpoint_iteration",
    "checkpoint_path",
    "checkpoints",
    "latest_checkpoint",
    "read_checkpoint",
    "remove_stale_temporaries",
    "resume_checkpoint",
    "set_aside_after",
]

CHECKPOINT_KEYS = ("actor_state_dict", "critic_state_dict", "optimizer_state_dict", "iter")
"""Entries every training checkpoint holds (rsl-rl's ``OnPolicyRunner.save``, plus ``infos``)."""

SET_ASIDE_SUFFIX = ".corrupt"
"""Appended to a corrupt checkpoint's name when a resumed run would otherwise overwrite it."""

CHECKPOINT_NAME = re.compile(r"model_(\d+)")
"""Checkpoint file stems: ``model_XXXX`` (XXXX = completed updates)."""

AVERAGED_NAME = re.compile(r"model_(\d+)_avg(\d+)")
"""Averaged checkpoint stems: ``model_XXXX_avgK`` (the average of the K checkpoints up to ``model_XXXX``)."""

EVALUABLE_NAME = re.compile(r"model_(\d+)(?:_avg(\d+))?")
"""Stems evaluation and selection accept: a training checkpoint's or an averaged one's."""

TEMPORARY_NAME = re.compile(r"\.model_\d+(?:_avg\d+)?\.pt\.(\d+)\.tmp")
"""A checkpoint being written: ``.model_XXXX.pt.PID.tmp`` (renamed onto ``model_XXXX.pt`` when complete)."""


def checkpoint_path(out_dir: str | Path, iteration: int) -> Path:
    """``OUT/checkpoints/model_XXXX.pt`` for ``iteration`` completed updates."""
    return Path(out_dir) / "checkpoints" / f"model_{iteration:04d}.pt"


def checkpoints(out_dir: str | Path) -> list[Path]:
    """The checkpoints ``model_XXXX.pt`` in ``OUT/checkpoints``, fewest updates first."""
    found = [
        (int(m.group(1)), p)
        for p in (Path(out_dir) / "checkpoints").glob("model_*.pt")
        if (m := CHECKPOINT_NAME.fullmatch(p.stem)) and p.suffix == ".pt"
    ]
    return [path for _, path in sorted(found)]


def checkpoint_iteration(path: str | Path) -> int:
    """The PPO updates XXXX of ``model_XXXX.pt`` or ``model_XXXX_avgK.pt`` (the newest averaged one).

    Raises
    ------
    ConfigError
        The name is neither.
    """
    match = EVALUABLE_NAME.fullmatch(Path(path).stem)
    if match is None or Path(path).suffix != ".pt":
        raise ConfigError(f"{path}: expected a checkpoint file model_XXXX.pt or model_XXXX_avgK.pt")
    return int(match.group(1))


def averaged_path(newest: str | Path, last: int) -> Path:
    """``.../model_XXXX_avgK.pt``: where :func:`average_checkpoints` writes the average of the ``last``
    = K checkpoints up to ``newest`` (``.../model_XXXX.pt``)."""
    newest = Path(newest)
    return newest.with_name(f"{newest.stem}_avg{last}.pt")


def average_checkpoints(out_dir: str | Path, last: int) -> Path:
    """Write the uniform average of the weights of the ``last`` newest checkpoints of a run.

    The file is ``OUT/checkpoints/model_XXXX_avgK.pt`` (XXXX: the newest's updates, K = ``last``):
    the mean of every floating-point tensor of the actor and critic state dicts, the newest
    checkpoint's integer tensors, optimizer state and ``iter``, and ``infos["averaged"]`` = the
    averaged names. Averaging the last checkpoints of one run smooths the checkpoint-to-checkpoint
    swings of PPO's final policy (weight averaging, as stochastic weight averaging does for SGD);
    it is a policy to evaluate, not a run state to resume (its optimizer state is the newest one's).

    Raises
    ------
    ConfigError
        ``last`` is not an int >= 2, or the run has fewer checkpoints.
    CheckpointError
        A checkpoint is unreadable, or its tensors do not match the newest one's (names, shapes).
    """
    import torch

    if isinstance(last, bool) or not isinstance(last, int) or last < 2:
        raise ConfigError(f"average_checkpoints: expected an int >= 2 (checkpoints to average), got {last!r}")
    found = checkpoints(out_dir)
    if last > len(found):
        raise ConfigError(
            f"{Path(out_dir) / 'checkpoints'}: {len(found)} checkpoint(s), fewer than the {last} to average"
        )
    paths = found[-last:]
    newest = read_checkpoint(paths[-1])
    sums = {
        key: {name: t.double() if torch.is_floating_point(t) else t for name, t in newest[key].items()}
        for key in ("actor_state_dict", "critic_state_dict")
    }
    for path in paths[:-1]:
        loaded = read_checkpoint(path)
        for key, total in sums.items():
            tensors = loaded[key]
            if tensors.keys() != total.keys():
                raise CheckpointError(f"{path}: its {key} names other tensors than {paths[-1].name}'s")
            for name, value in tensors.items():
                if value.shape != total[name].shape:
                    raise CheckpointError(
                        f"{path}: {key}[{name!r}] has shape {tuple(value.shape)}, {paths[-1].name} "
                        f"{tuple(total[name].shape)}"
                    )
                if torch.is_floating_point(value):
                    total[name] = total[name] + value.double()
    averaged = dict(newest)
    for key, total in sums.items():
        averaged[key] = {
            name: (value / last).to(newest[key][name].dtype) if torch.is_floating_point(value) else value
            for name, value in total.items()
        }
    infos = newest.get("infos") if isinstance(newest.get("infos"), dict) else {}
    averaged["infos"] = {**infos, "averaged": [path.stem for path in paths]}
    target = averaged_path(paths[-1], last)
    temporary = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    torch.save(averaged, temporary)
    os.replace(temporary, target)
    return target


def latest_checkpoint(out_dir: str | Path) -> Path | None:
    """The checkpoint with the most updates in ``OUT/checkpoints``, or None."""
    found = checkpoints(out_dir)
    return found[-1] if found else None


def read_checkpoint(path: str | Path, map_location: str | object = "cpu") -> dict:
    """The content of a training checkpoint file (tensors and plain data only: no code is unpickled).

    Raises
    ------
    CheckpointError
        The file cannot be read, is corrupt (truncated, random bytes) or is a torch file that is no
        training checkpoint (no :data:`CHECKPOINT_KEYS`); the message names the file.
    """
    import torch

    try:
        with warnings.catch_warnings():  # torch's note on a TorchScript file; the error below says it
            warnings.simplefilter("ignore", UserWarning)
            saved = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as error:  # noqa: BLE001 - any failure to decode these bytes means a corrupt file
        raise CheckpointError(f"{path}: corrupt or unreadable checkpoint ({_unreadable_reason(path, error)})") from None
    missing = [key for key in CHECKPOINT_KEYS if not isinstance(saved, dict) or key not in saved]
    if missing:
        held = f"a dict without {', '.join(missing)}" if isinstance(saved, dict) else f"a {type(saved).__name__}"
        raise CheckpointError(f"{path}: corrupt or unreadable checkpoint (a torch file holding {held})")
    return saved


def _unreadable_reason(path: str | Path, error: Exception) -> str:
    """A few words on why ``torch.load`` failed on ``path``."""
    if isinstance(error, OSError):
        return error.strerror or str(error)
    if isinstance(error, EOFError):
        return "the file is empty or ends early"
    if "TorchScript" in str(error):
        return "a TorchScript file, e.g. from policies export, not a training checkpoint"
    if "zip archive" in str(error):
        return "truncated, or not a torch file"
    if isinstance(error, pickle.UnpicklingError):
        return "not a torch file of tensors"
    return f"{type(error).__name__}: {str(error).splitlines()[0][:120] if str(error) else 'no details'}"


def resume_checkpoint(out_dir: str | Path, resume: bool) -> Path | None:
    """The checkpoint a run in ``out_dir`` starts from: the newest readable one with ``resume``, else None.

    A newer checkpoint that :func:`read_checkpoint` refuses is skipped with a warning naming it (the
    file is kept: :func:`set_aside_after`).

    Raises
    ------
    ConfigError
        ``out_dir`` already holds checkpoints and ``resume`` is False (a run is never overwritten).
    CheckpointError
        ``resume`` and every checkpoint is corrupt.
    """
    found = checkpoints(out_dir)
    if found and not resume:
        raise ConfigError(
            f"{out_dir} already holds checkpoints (newest {found[-1].name}); "
            "add --resume to continue it or pick another --out"
        )
    problems = []
    for path in reversed(found):
        try:
            read_checkpoint(path)
        except CheckpointError as error:
            problems.append(str(error))
            continue
        for problem in problems:
            warnings.warn(
                f"--resume: skipping {problem}; resuming from {path.name} (the corrupt file is kept, "
                f"renamed *.pt{SET_ASIDE_SUFFIX})",
                stacklevel=1,  # one place: the checks before the run and the run itself warn once
            )
        return path
    if problems:
        raise CheckpointError(
            f"--resume: no readable checkpoint in {Path(out_dir) / 'checkpoints'}: {'; '.join(problems)}; "
            "move them away to train this run folder afresh"
        )
    return None


def set_aside_after(out_dir: str | Path, start: Path) -> list[Path]:
    """Rename the checkpoints newer than ``start`` (the corrupt ones :func:`resume_checkpoint` skipped)
    to ``model_XXXX.pt.corrupt`` (numbered when taken), so that the resumed run does not overwrite them.

    Returns the new names.
    """
    first = int(CHECKPOINT_NAME.fullmatch(Path(start).stem).group(1))
    kept = []
    for path in checkpoints(out_dir):
        if int(CHECKPOINT_NAME.fullmatch(path.stem).group(1)) > first:
            target, number = path.with_name(path.name + SET_ASIDE_SUFFIX), 1
            while target.exists():
                number += 1
                target = path.with_name(f"{path.name}{SET_ASIDE_SUFFIX}{number}")
            os.replace(path, target)
            kept.append(target)
    return kept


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
