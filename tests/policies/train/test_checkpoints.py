"""policies.train.checkpoints on files made by hand: why a file is refused, where its tensors go, that no
code is unpickled, where the resume warning points, and how corrupt files are set aside."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

from policies.errors import CheckpointError, ConfigError
from policies.train import checkpoints
from policies.train.checkpoints import CHECKPOINT_KEYS, read_checkpoint, resume_checkpoint, set_aside_after


def checkpoint(path, iteration=1):
    """A file with every key a training checkpoint holds (tensors and plain data)."""
    saved = {key: {"w": torch.zeros(2)} for key in CHECKPOINT_KEYS}
    saved["iter"] = iteration
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(saved, path)
    return path


class Unsafe:
    """Pickled code: a weights-only load must refuse it."""

    def __reduce__(self):
        return (print, ("unpickled code ran",))


def spoil(path, kind):
    good = checkpoint(path).read_bytes()
    if kind == "empty":
        path.write_bytes(b"")
    elif kind == "truncated":
        path.write_bytes(good[:300])
    elif kind == "random bytes":
        path.write_bytes(np.random.default_rng(0).bytes(5000))
    elif kind == "a list":
        torch.save([1, 2], path)
    elif kind == "a dict without keys":
        torch.save({"iter": 1}, path)
    elif kind == "TorchScript":
        with warnings.catch_warnings():  # torch.jit's deprecation note
            warnings.simplefilter("ignore", DeprecationWarning)
            torch.jit.save(torch.jit.script(torch.nn.Linear(2, 2)), str(path))
    elif kind == "pickled code":
        torch.save({**torch.load(path, weights_only=True), "extra": Unsafe()}, path)


@pytest.mark.parametrize(
    "kind, reason",
    [
        ("empty", "the file is empty or ends early"),
        ("truncated", "truncated, or not a torch file"),
        ("random bytes", "not a torch file of tensors"),
        ("a list", "a torch file holding a list"),
        ("a dict without keys", "a torch file holding a dict without actor_state_dict, critic_state_dict, "),
        ("TorchScript", "a TorchScript file, e.g. from policies export, not a training checkpoint"),
        ("pickled code", "not a torch file of tensors"),
    ],
)
def test_a_refused_file_gets_the_reason_that_fits_it(tmp_path, kind, reason, capsys):
    path = tmp_path / "model_0001.pt"
    spoil(path, kind)
    with pytest.raises(CheckpointError) as caught:
        read_checkpoint(path)
    assert str(caught.value).startswith(f"{path}: corrupt or unreadable checkpoint ({reason}")
    assert "unpickled code ran" not in capsys.readouterr().out  # weights only: nothing was executed


@pytest.mark.parametrize(
    "error, reason",
    [(RuntimeError(""), "RuntimeError: no details"), (ValueError("first line\nsecond"), "ValueError: first line")],
)
def test_any_other_load_error_is_named_by_its_type_and_first_line(tmp_path, monkeypatch, error, reason):
    path = checkpoint(tmp_path / "model_0001.pt")

    def failing(*args, **kwargs):
        raise error

    monkeypatch.setattr(torch, "load", failing)
    with pytest.raises(CheckpointError, match=rf"corrupt or unreadable checkpoint \({reason}\)$"):
        read_checkpoint(path)


def test_tensors_are_loaded_where_map_location_says(tmp_path):
    path = checkpoint(tmp_path / "model_0001.pt")
    assert read_checkpoint(path)["actor_state_dict"]["w"].device.type == "cpu"
    assert read_checkpoint(path, map_location="meta")["actor_state_dict"]["w"].device.type == "meta"


def test_only_torchs_user_warnings_are_hidden_while_loading(tmp_path, monkeypatch):
    """torch's UserWarning on a TorchScript file is replaced by the error; any other warning passes."""
    path = checkpoint(tmp_path / "model_0001.pt")
    real = torch.load

    def noisy(*args, **kwargs):
        warnings.warn("a user note", UserWarning)
        warnings.warn("the disk is slow", ResourceWarning)
        return real(*args, **kwargs)

    monkeypatch.setattr(torch, "load", noisy)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        read_checkpoint(path)
    assert [type(w.message) for w in caught] == [ResourceWarning]


def test_the_resume_warning_points_at_the_checkpoints_module(tmp_path):
    """stacklevel 1: whoever calls resume_checkpoint (the command's checks, then the run), the warning
    comes from one place, so Python's default filter shows it once."""
    out = tmp_path / "run"
    checkpoint(out / "checkpoints" / "model_0001.pt", 1)
    spoil(out / "checkpoints" / "model_0002.pt", "truncated")
    with pytest.warns(UserWarning, match="skipping .*model_0002.pt") as caught:
        assert resume_checkpoint(out, True).name == "model_0001.pt"
    assert [w.filename for w in caught] == [checkpoints.__file__]


def test_corrupt_files_set_aside_twice_get_numbered_names(tmp_path):
    out = tmp_path / "run"
    start = checkpoint(out / "checkpoints" / "model_0001.pt", 1)
    names = []
    for _ in range(3):
        spoil(out / "checkpoints" / "model_0002.pt", "truncated")
        names += [p.name for p in set_aside_after(out, start)]
    assert names == ["model_0002.pt.corrupt", "model_0002.pt.corrupt2", "model_0002.pt.corrupt3"]
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["model_0001.pt", *names]


def test_only_numbered_checkpoint_files_count(tmp_path):
    out = tmp_path / "run"
    for name in ("model_0002.pt", "model_0010.pt", "model_best.pt", "model_0003.pt.corrupt", "model_0004.txt"):
        checkpoint(out / "checkpoints" / name)
    assert [p.name for p in checkpoints.checkpoints(out)] == ["model_0002.pt", "model_0010.pt"]


def test_a_run_folder_with_checkpoints_and_no_resume_names_the_newest_and_the_ways_out(tmp_path):
    from policies.errors import ConfigError

    out = tmp_path / "run"
    checkpoint(out / "checkpoints" / "model_0001.pt")
    checkpoint(out / "checkpoints" / "model_0002.pt")
    with pytest.raises(ConfigError) as caught:
        resume_checkpoint(out, False)
    assert str(caught.value) == (
        f"{out} already holds checkpoints (newest model_0002.pt); add --resume to continue it or pick another --out"
    )


def test_only_corrupt_checkpoints_are_each_named_with_the_way_out(tmp_path):
    out = tmp_path / "run"
    for name in ("model_0001.pt", "model_0002.pt"):
        spoil(out / "checkpoints" / name, "empty")
    with pytest.raises(CheckpointError) as caught:
        resume_checkpoint(out, True)
    folder = out / "checkpoints"
    reason = "corrupt or unreadable checkpoint (the file is empty or ends early)"
    assert str(caught.value) == (
        f"--resume: no readable checkpoint in {folder}: {folder / 'model_0002.pt'}: {reason}; "
        f"{folder / 'model_0001.pt'}: {reason}; move them away to train this run folder afresh"
    )


def test_an_os_error_without_a_system_message_keeps_its_own(tmp_path, monkeypatch):
    path = checkpoint(tmp_path / "model_0001.pt")

    def failing(*args, **kwargs):
        raise OSError("the network share went away")

    monkeypatch.setattr(torch, "load", failing)
    with pytest.raises(CheckpointError, match=r"checkpoint \(the network share went away\)$"):
        read_checkpoint(path)


def test_a_writer_of_another_user_counts_as_alive(monkeypatch):
    import os

    def denied(pid, signal):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "kill", denied)
    assert checkpoints._process_alive(12345) is True


# ----- averaged checkpoints -----
def weights(path, iteration, scale, shape=(2, 3), extra=None):
    """A run's checkpoint whose float tensors are ``scale`` everywhere (and a step counter)."""
    actor = {"w": torch.full(shape, float(scale)), "steps": torch.tensor(iteration)}
    critic = {"v": torch.full((4,), float(scale), dtype=torch.float64), **(extra or {})}
    saved = {
        "actor_state_dict": actor,
        "critic_state_dict": critic,
        "optimizer_state_dict": {"lr": iteration},
        "iter": iteration,
        "infos": {"env_steps": 10 * iteration},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(saved, path)
    return path


def test_the_average_of_the_last_checkpoints_is_their_mean_in_a_file_resume_never_picks(tmp_path):
    for iteration, scale in ((1, 100.0), (2, 1.0), (3, 2.0), (4, 6.0)):
        weights(tmp_path / "checkpoints" / f"model_{iteration:04d}.pt", iteration, scale)
    path = checkpoints.average_checkpoints(tmp_path, 3)
    assert path == tmp_path / "checkpoints" / "model_0004_avg3.pt"
    saved = read_checkpoint(path)
    assert torch.equal(saved["actor_state_dict"]["w"], torch.full((2, 3), 3.0))  # (1 + 2 + 6) / 3
    assert saved["actor_state_dict"]["w"].dtype == torch.float32
    assert saved["critic_state_dict"]["v"].dtype == torch.float64 and torch.allclose(
        saved["critic_state_dict"]["v"], torch.full((4,), 3.0, dtype=torch.float64)
    )
    assert int(saved["actor_state_dict"]["steps"]) == 4  # integers: the newest's
    assert saved["optimizer_state_dict"] == {"lr": 4} and saved["iter"] == 4
    assert saved["infos"] == {"env_steps": 40, "averaged": ["model_0002", "model_0003", "model_0004"]}
    assert checkpoints.checkpoints(tmp_path)[-1].name == "model_0004.pt"  # training checkpoints only
    assert checkpoints.latest_checkpoint(tmp_path).name == "model_0004.pt"
    assert resume_checkpoint(tmp_path, resume=True).name == "model_0004.pt"
    assert not [p for p in (tmp_path / "checkpoints").iterdir() if p.name.startswith(".")]
    assert checkpoints.checkpoint_iteration(path) == 4 and checkpoints.checkpoint_iteration("model_0012.pt") == 12


@pytest.mark.parametrize(
    "last, message",
    [
        (1, "expected an int >= 2 \\(checkpoints to average\\), got 1"),
        (3, "2 checkpoint\\(s\\), fewer than the 3"),
        (True, "got True"),
    ],
)
def test_averaging_needs_two_to_all_of_the_checkpoints(tmp_path, last, message):
    for iteration in (1, 2):
        weights(tmp_path / "checkpoints" / f"model_{iteration:04d}.pt", iteration, 1.0)
    with pytest.raises(ConfigError, match=message):
        checkpoints.average_checkpoints(tmp_path, last)


@pytest.mark.parametrize(
    "shape, extra, message",
    [
        ((3, 2), None, r"model_0001.pt: actor_state_dict\['w'\] has shape \(3, 2\), model_0002.pt \(2, 3\)"),
        (
            (2, 3),
            {"b": torch.zeros(1)},
            r"model_0001.pt: its critic_state_dict names other tensors than model_0002.pt's",
        ),
    ],
)
def test_checkpoints_of_another_model_are_refused_naming_the_file(tmp_path, shape, extra, message):
    weights(tmp_path / "checkpoints" / "model_0001.pt", 1, 1.0, shape=shape, extra=extra)
    weights(tmp_path / "checkpoints" / "model_0002.pt", 2, 1.0)
    with pytest.raises(CheckpointError, match=message):
        checkpoints.average_checkpoints(tmp_path, 2)
    assert not (tmp_path / "checkpoints" / "model_0002_avg2.pt").exists()


@pytest.mark.parametrize("name", ["model_0003_avg.pt", "model_3_avg2.txt", "policy.pt"])
def test_checkpoint_iteration_refuses_other_names(name):
    with pytest.raises(ConfigError, match="expected a checkpoint file model_XXXX.pt or model_XXXX_avgK.pt"):
        checkpoints.checkpoint_iteration(name)
