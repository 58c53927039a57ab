"""Hostile input to the ``policies`` commands: each case exits non-zero with one line naming the file or
option and the problem (no traceback), before any heavy work, and leaves every file as it was.

One parametrized corpus over ``policies train``, ``eval``, ``select`` and ``export``: corrupt and foreign
checkpoints, run folders and configs that are not what they claim, ``--out`` paths that cannot be
folders or files, and numeric options out of range. Each case runs on a fresh copy of a tiny run folder
(two PPO updates on the fake env, ``tests/policies/tiny_runs.py``).
"""

from __future__ import annotations

import shutil
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
import torch

import policies.train.runner
from policies.cli import _one_line_warning, main
from tests.policies.heavy_work import forbid_heavy_work
from tests.policies.tiny_runs import train_tiny_run

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/policies/conftest.py


@dataclass(frozen=True)
class Case:
    """``policies ARGV`` (``{run}``: a fresh copy of the tiny run, ``{tmp}``: the test's folder) after
    ``spoil(run, tmp)``; every string of ``message`` must be in the one error line."""

    name: str
    argv: list[str]
    message: list[str]
    spoil: Callable[[Path, Path], None] | None = None
    exit_status: int = 2


# ----- ways to spoil a run folder -----
def truncate(name: str):
    def spoil(run: Path, tmp: Path) -> None:
        path = run / "checkpoints" / name
        path.write_bytes(path.read_bytes()[:3000])

    return spoil


def random_bytes(name: str):
    def spoil(run: Path, tmp: Path) -> None:
        (run / "checkpoints" / name).write_bytes(np.random.default_rng(0).bytes(4000))

    return spoil


def tensor_file(name: str):
    def spoil(run: Path, tmp: Path) -> None:
        torch.save(torch.zeros(3), run / "checkpoints" / name)

    return spoil


def torchscript_file(name: str):
    def spoil(run: Path, tmp: Path) -> None:  # e.g. what `policies export` wrote
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # torch.jit's
            torch.jit.save(torch.jit.script(torch.nn.Linear(2, 2)), run / "checkpoints" / name)

    return spoil


def every_checkpoint(spoil_one):
    def spoil(run: Path, tmp: Path) -> None:
        for path in (run / "checkpoints").glob("model_*.pt"):
            spoil_one(path.name)(run, tmp)

    return spoil


def write(relative: str, text: str):
    def spoil(run: Path, tmp: Path) -> None:
        (tmp / relative).parent.mkdir(parents=True, exist_ok=True)
        (tmp / relative).write_text(text)

    return spoil


def both(*spoils):
    def spoil(run: Path, tmp: Path) -> None:
        for one in spoils:
            one(run, tmp)

    return spoil


A_FILE = write("afile", "not a folder\n")
TRIANGLE = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"  # resolving the scenes reads no mesh
CKPT2 = "{run}/checkpoints/model_0002.pt"
EVAL = ["--episodes", "1", "--workers", "0", "--quiet"]

CASES = [
    # 1. corrupt checkpoints: "corrupt", the file named, no "does not fit"
    Case("eval-truncated", ["eval", "{run}", "--split", "val2", *EVAL], [CKPT2, "corrupt"], truncate("model_0002.pt")),
    Case(
        "eval-random-bytes",
        ["eval", "{run}", "--split", "val2", *EVAL],
        [CKPT2, "corrupt"],
        random_bytes("model_0002.pt"),
    ),
    Case(
        "eval-checkpoint-file-of-a-tensor",
        ["eval", CKPT2, "--split", "val2", *EVAL],
        [CKPT2, "corrupt", "a torch file holding a Tensor"],
        tensor_file("model_0002.pt"),
    ),
    Case(
        "select-one-truncated",
        ["select", "{run}", *EVAL],
        ["{run}/checkpoints/model_0001.pt", "corrupt"],
        truncate("model_0001.pt"),
    ),
    Case(
        "export-truncated",
        ["export", "{run}", "--format", "torchscript", "--out", "{tmp}/policy.pt"],
        [CKPT2, "corrupt"],
        truncate("model_0002.pt"),
    ),
    Case(
        "resume-with-every-checkpoint-corrupt",
        ["train", "--out", "{run}", "--resume", "--quiet"],
        ["no readable checkpoint", "{run}/checkpoints/model_0001.pt: corrupt", CKPT2 + ": corrupt"],
        every_checkpoint(truncate),
    ),
    Case(  # 2. the half-written checkpoint of a killed run stays until the checks have passed
        "resume-with-every-checkpoint-corrupt-and-a-dead-writers-temporary",
        ["train", "--out", "{run}", "--resume", "--quiet"],
        ["no readable checkpoint", CKPT2 + ": corrupt"],
        both(every_checkpoint(truncate), write("run/checkpoints/.model_0003.pt.999999999.tmp", "partial")),
    ),
    Case(
        "selected-json-not-json",
        ["eval", "{run}", "--split", "val2", *EVAL],
        ["{run}/selected.json: cannot read it"],
        write("run/selected.json", '{"checkp'),
    ),
    Case(
        "selected-json-names-a-missing-checkpoint",
        ["eval", "{run}", "--split", "val2", *EVAL],
        ["{run}/selected.json names checkpoints/model_0009.pt, which is missing"],
        write("run/selected.json", '{"checkpoint": "checkpoints/model_0009.pt", "split": "val1"}'),
    ),
    Case(
        "eval-a-file-that-is-no-checkpoint",
        ["eval", "{run}/config.yaml", *EVAL],
        ["{run}/config.yaml: expected a run folder or a checkpoint file RUN/checkpoints/model_XXXX.pt"],
    ),  # 3. --out / --data-dir where a file is in the way: refused before anything is set up
    Case("train-out-is-a-file", ["train", "--out", "{tmp}/afile"], ["--out {tmp}/afile: is a file"], A_FILE),
    Case(
        "train-out-inside-a-file",
        ["train", "--out", "{tmp}/afile/run"],
        ["--out {tmp}/afile/run: lies inside {tmp}/afile, which is a file"],
        A_FILE,
    ),
    Case("train-out-empty", ["train", "--out", ""], ["--out: expected a folder, got an empty name"]),
    Case(
        "train-data-dir-is-a-file",
        ["train", "--out", "{tmp}/new", "--data-dir", "{tmp}/afile"],
        ["--data-dir {tmp}/afile: is a file"],
        A_FILE,
    ),
    Case(
        "eval-out-is-a-file",
        ["eval", "{run}", "--split", "val2", "--out", "{tmp}/afile", *EVAL],
        ["--out {tmp}/afile: is a file"],
        A_FILE,
    ),
    Case(
        "eval-baseline-out-inside-a-file",
        ["eval", "--baseline", "random", "--out", "{tmp}/afile/e", *EVAL],
        ["--out {tmp}/afile/e: lies inside {tmp}/afile"],
        A_FILE,
    ),
    Case("select-data-dir-is-a-file", ["select", "{run}", "--data-dir", "{tmp}/afile", *EVAL], ["--data-dir"], A_FILE),
    Case(
        "export-out-is-a-folder",
        ["export", "{run}", "--format", "torchscript", "--out", "{run}"],
        ["--out {run}: is a folder; give a file name"],
    ),
    Case(
        "export-out-inside-a-file",
        ["export", "{run}", "--format", "onnx", "--out", "{tmp}/afile/policy.onnx"],
        ["--out {tmp}/afile/policy.onnx: lies inside {tmp}/afile, which is a file"],
        A_FILE,
    ),
]


# 4. every numeric option, out of its range or no number: the message names the option and the range
NUMERIC_OPTIONS = {
    # command: {option: (accepted range as printed, bad values)}
    "train": {
        "--steps": ("[1, 1e12]", ["0", "-5", "1e30", "2.5", "nan", "inf", "many"]),
        "--envs": ("[1, 1024]", ["0", "100000", "2.5", "nan"]),
        "--seed": ("[0, 4294967295]", ["-1", "99999999999999999999999", "inf"]),
        "--num-train-scenes": ("[1, 1e6]", ["0", "-3", "1e9"]),
        "--workers": ("[0, 1024]", ["-1", "5000", "two"]),
        "--depth-size": ("[36, 1024]", ["0", "20", "5000", "64.5"]),
        "--threads": ("[1, 1024]", ["0", "-2", "nan"]),
        "--checkpoint-every": ("[1, 1e9]", ["0", "1e10", "inf"]),
        "--stop-warmup": ("[0, 1e12]", ["-1", "1e40", "nan"]),
        "--stop-prob": ("[0, 1)", ["1", "-0.1", "nan", "inf"]),
        "--goal-proximity": ("[0, inf)", ["-0.2", "nan", "inf", "near"]),
        "--max-minutes": ("(0, 1e6]", ["0", "-1", "inf", "nan"]),
        "--max-geodesic": ("(1, inf)", ["1", "0.5", "-3", "nan", "inf", "far"]),
    },
    "eval": {
        "--episodes": ("[1, 1e6]", ["0", "-1", "1e7", "nan"]),
        "--pedestrians": ("[0, 100]", ["-2", "101"]),
        "--seed": ("[0, 4294967295]", ["-1", "4294967296"]),
        "--workers": ("[0, 1024]", ["-1", "2000"]),
        "--plots": ("[0, 1e6]", ["-1", "1.5"]),
        "--video": ("[0, 1e6]", ["-1", "1e3"]),
        "--depth-size": ("[36, 1024]", ["35", "2048"]),
        "--max-geodesic": ("(1, inf)", ["1", "inf"]),
    },
    "select": {
        "--episodes": ("[1, 1e6]", ["0"]),
        "--pedestrians": ("[0, 100]", ["1000"]),
        "--seed": ("[0, 4294967295]", ["-1"]),
        "--workers": ("[0, 1024]", ["-1"]),
        "--max-geodesic": ("(1, inf)", ["0"]),
    },
}
TARGETS = {"train": ["train", "--out", "{tmp}/new"], "eval": ["eval", "{run}"], "select": ["select", "{run}"]}
CASES += [
    Case(
        f"{command}{option}={value}",
        [*TARGETS[command], f"{option}={value}"],
        [f"argument {option}: expected", f" in {accepted}", repr(value)],
    )
    for command, options in NUMERIC_OPTIONS.items()
    for option, (accepted, values) in options.items()
    for value in values
]

# 4. and 5. config files: unknown keys listed with the valid ones, values out of range, not a mapping
CONFIG = ["train", "--out", "{tmp}/new", "--config", "{tmp}/run.yaml"]
CASES += [
    Case(
        "config-unknown-key",
        CONFIG,
        ["RunConfig: unknown key(s) ['num_env']; valid keys: ['train', 'task'"],
        write("run.yaml", "num_env: 4\n"),
    ),
    Case(
        "config-unknown-nested-key",
        CONFIG,
        ["TrainConfig.ppo: unknown key(s) ['clip']; valid keys: ['clip_param'"],
        write("run.yaml", "train: {ppo: {clip: 0.1}}\n"),
    ),
    Case(
        "config-steps-out-of-range",
        CONFIG,
        ["TrainConfig.total_steps: expected an int in [1, 1000000000000], got 10000000000000000000000"],
        write("run.yaml", "train: {total_steps: 10000000000000000000000}\n"),
    ),
    Case(
        "config-seed-out-of-range",
        CONFIG,
        ["TrainConfig.seed: expected an int in [0, 4294967295], got -3"],
        write("run.yaml", "train: {seed: -3}\n"),
    ),
    Case(
        "config-infinite-learning-rate",
        CONFIG,
        ["PPOConfig.learning_rate: expected a finite number, got inf"],
        write("run.yaml", "train: {ppo: {learning_rate: .inf}}\n"),
    ),
    Case(
        "config-route-cap-below-habitats-shortest-route",
        CONFIG,
        ["RunConfig.max_geodesic: expected a number in (1, inf), got 0.5"],
        write("run.yaml", "max_geodesic: 0.5\n"),
    ),
    Case(
        "config-nan-init-std",
        CONFIG,
        ["ModelConfig.init_std: expected a finite number, got nan"],
        write("run.yaml", "train: {model: {init_std: .nan}}\n"),
    ),
    Case(
        "config-rollout-too-long",
        CONFIG,
        ["PPOConfig.num_steps_per_env: expected an int in [1, 1000000]"],
        write("run.yaml", "train: {ppo: {num_steps_per_env: 10000000}}\n"),
    ),
    Case(
        "config-a-list",
        CONFIG,
        ["{tmp}/run.yaml: expected a mapping of run config keys, got list"],
        write("run.yaml", "- task\n- pointnav\n"),
    ),
    Case(
        "config-train-not-a-mapping",
        CONFIG,
        ["{tmp}/run.yaml: train: expected a mapping of TrainConfig settings, got 5"],
        write("run.yaml", "train: 5\n"),
    ),
    Case(
        "config-model-not-a-mapping",
        [*CONFIG, "--preset", "cpu"],
        ["{tmp}/run.yaml: train.model: expected a mapping of ModelConfig settings, got 'small'"],
        write("run.yaml", "train: {model: small}\n"),
    ),
    Case(
        "config-depth-size-a-string",
        CONFIG,
        ["RunConfig.depth_size: expected an int in [36, 1024], got '64'"],
        write("run.yaml", 'depth_size: "64"\n'),
    ),
    Case(
        "config-bad-yaml-in-one-line",
        CONFIG,
        ["{tmp}/run.yaml: cannot read the config: bad YAML: expected ',' or ']'", "at line 2, column 1"],
        write("run.yaml", "train: [1, 2\n"),
    ),
    Case(
        "config-binary",
        CONFIG,
        ["{tmp}/run.yaml: cannot read the config: not a text file"],
        lambda run, tmp: (tmp / "run.yaml").write_bytes(b"\x89PNG\r\n\x1a\n\xb3\xff"),
    ),
    Case("config-a-folder", [*CONFIG[:-1], "{tmp}"], ["{tmp}: cannot read the config: [Errno 21] Is a directory"]),
    Case(
        "stored-config-yaml-garbage",
        ["eval", "{run}", *EVAL],
        ["{run}/config.yaml: cannot read the config: bad YAML"],
        write("run/config.yaml", "task: [pointnav\n"),
    ),
    Case(
        "stored-config-yaml-unknown-key",
        ["export", "{run}", "--format", "torchscript", "--out", "{tmp}/p.pt"],
        ["{run}/config.yaml: RunConfig: unknown key(s) ['colour']"],
        lambda run, tmp: (run / "config.yaml").write_text((run / "config.yaml").read_text() + "colour: red\n"),
    ),
]

# 5. what a new user types: unknown names, bad augment specs, files of the wrong kind
CASES += [
    Case("train-unknown-task", ["train", "--out", "{tmp}/new", "--task", "objectnav"], ["unknown task 'objectnav'"]),
    Case("eval-unknown-task", ["eval", "{run}", "--task", "Pointnav", *EVAL], ["unknown task 'Pointnav'; valid tasks"]),
    Case(
        "train-unknown-scenes",
        ["train", "--out", "{tmp}/new", "--scenes", "gibson"],
        ["--scenes 'gibson': no such folder or dataset card"],
    ),
    Case("eval-unknown-split", ["eval", "{run}", "--split", "test", *EVAL], ["no split 'test'"]),
    Case(
        "augment-too-many-pedestrians",
        ["train", "--out", "{tmp}/new", "--augment", "dyn:999"],
        ["augment 'dyn:999': at most 100 pedestrians an episode", "got up to 999"],
    ),
    Case(
        "augment-curriculum-too-many-pedestrians",
        ["train", "--out", "{tmp}/new", "--augment", "dyn:0-500+crop"],
        ["at most 100 pedestrians", "got up to 500"],
    ),
    Case("augment-trailing-plus", ["train", "--out", "{tmp}/new", "--augment", "dyn:6+"], ["is an empty part"]),
    Case("augment-crop-of-2", ["train", "--out", "{tmp}/new", "--augment", "crop:2"], ["'crop:2' has a bad fraction"]),
    Case("augment-nan-crop", ["train", "--out", "{tmp}/new", "--augment", "crop:nan"], ["'crop:nan' needs a fraction"]),
    Case("augment-twice", ["train", "--out", "{tmp}/new", "--augment", "crop+crop"], ["repeats 'crop'"]),
    Case(
        "augment-reversed-cutout",
        ["train", "--out", "{tmp}/new", "--augment", "cutout:0.5-0.1"],
        ["has a bad area range"],
    ),
    Case(
        "episodes-file-not-episodes",
        ["eval", "--baseline", "random", "--episodes-file", "{tmp}/episodes.json.gz", *EVAL[2:]],
        ["--episodes-file {tmp}/episodes.json.gz: not a Habitat episodes file"],
        write("episodes.json.gz", "not gzip, not json\n"),
    ),
    Case(  # --episodes would be ignored: the file's episodes are all run
        "eval-episodes-and-episodes-file",
        ["eval", "--baseline", "random", "--episodes-file", "{tmp}/episodes.json.gz", *EVAL],
        ["--episodes 1 and --episodes-file {tmp}/episodes.json.gz: give one"],
        write("episodes.json.gz", "any\n"),
    ),
    Case(  # the cap would be ignored: a file's episodes are run as they are
        "eval-route-cap-and-episodes-file",
        ["eval", "--baseline", "random", "--episodes-file", "{tmp}/episodes.json.gz", "--max-geodesic", "15"],
        ["--max-geodesic 15 and --episodes-file {tmp}/episodes.json.gz: give one"],
        write("episodes.json.gz", "any\n"),
    ),
    Case(
        "select-episodes-and-episodes-file",
        ["select", "{run}", "--episodes-file", "{tmp}/episodes.json.gz", "--episodes", "7", "--workers", "0"],
        ["--episodes 7 and --episodes-file {tmp}/episodes.json.gz: give one"],
        write("episodes.json.gz", "any\n"),
    ),
    Case(
        "train-scenes-card-binary",
        ["train", "--out", "{tmp}/new", "--scenes", "{tmp}/card.yaml"],
        ["{tmp}/card.yaml: cannot read the card: not a text file (byte 0 is no UTF-8)"],
        lambda run, tmp: (tmp / "card.yaml").write_bytes(b"\x89PNG\r\n\x1a\n\xb3\xff"),
    ),
    Case(
        "eval-scenes-card-bad-yaml",
        ["eval", "{run}", "--scenes", "{tmp}/card.yaml", *EVAL],
        ["{tmp}/card.yaml: cannot read the card: bad YAML: expected ',' or ']'", "at line 2, column 6"],
        write("card.yaml", "name: [tiny\nstyle: cad\n"),
    ),
    Case(
        "train-scenes-folder-with-two-meshes-of-one-name",
        ["train", "--out", "{tmp}/new", "--scenes", "{tmp}/scans"],
        ["{tmp}/scans/train/apt.obj: scene name 'apt' is also that of apt.ply in the same folder"],
        both(write("scans/train/apt.obj", TRIANGLE), write("scans/train/apt.ply", "ply\n")),
    ),
    Case(
        "eval-a-torchscript-export-as-checkpoint",
        ["eval", "{run}/checkpoints/model_0003.pt", *EVAL],
        ["{run}/checkpoints/model_0003.pt: corrupt or unreadable checkpoint (a TorchScript file"],
        torchscript_file("model_0003.pt"),
    ),
    Case(
        "eval-a-checkpoint-of-another-model",
        ["eval", "{run}", *EVAL],
        [CKPT2 + ": checkpoint does not fit the run's model"],
        lambda run, tmp: (run / "config.yaml").write_text(
            (run / "config.yaml").read_text().replace("rnn_hidden_dim: 16", "rnn_hidden_dim: 24")
        ),
    ),
    Case(
        "export-onnx-to-a-folder",
        ["export", "{run}", "--format", "onnx", "--out", "{tmp}"],
        ["--out {tmp}: is a folder"],
    ),
]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    return train_tiny_run(tmp_path_factory.mktemp("bad-inputs"))


def snapshot(folder: Path) -> dict:
    """Every path under ``folder`` with its size and modification time."""
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(folder.rglob("*"))}


@pytest.mark.parametrize("case", CASES, ids=[case.name for case in CASES])
def test_hostile_input_fails_in_one_line_naming_the_problem_and_leaves_the_files_alone(
    case, tiny_run, tmp_path, capsys, monkeypatch
):
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    if case.spoil is not None:
        case.spoil(run, tmp_path)
    forbid_heavy_work(monkeypatch)
    monkeypatch.chdir(tmp_path)  # default outputs (runs/...) would land here
    before = snapshot(tmp_path)
    argv = [arg.format(run=run, tmp=tmp_path) for arg in case.argv]
    assert main(argv) == case.exit_status
    err = capsys.readouterr().err.strip()
    assert err.startswith("policies: error: ") and "\n" not in err, err
    for part in case.message:
        assert part.format(run=run, tmp=tmp_path) in err, err
    assert snapshot(tmp_path) == before  # nothing written, nothing half-written, nothing removed


def test_resume_past_a_corrupt_newest_checkpoint_warns_in_one_line_naming_it_and_trains_on(
    tiny_run, tmp_path, monkeypatch
):
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    truncate("model_0002.pt")(run, tmp_path)
    started = []
    monkeypatch.setattr(policies.train.runner, "run_training", lambda config, resume, **kwargs: started.append(resume))
    with pytest.warns(UserWarning, match="skipping .*model_0002.pt: corrupt.*resuming from model_0001.pt") as warned:
        assert main(["train", "--out", str(run), "--resume", "--quiet"]) == 0
    assert started == [True] and (run / "checkpoints" / "model_0002.pt").is_file()
    record = warned[0]
    line = _one_line_warning(record.message, record.category, record.filename, record.lineno)
    assert line.startswith("policies: warning: --resume: skipping ") and line.count("\n") == 1


def test_a_cuda_device_this_machine_lacks_is_refused_before_anything_heavy(tmp_path, capsys, monkeypatch):
    forbid_heavy_work(monkeypatch)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    assert main(["train", "--out", str(tmp_path / "new"), "--device", "cuda:2"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "policies: error: --device cuda:2: this machine has 2 CUDA device(s), cuda:0 to cuda:1", err
    assert not (tmp_path / "new").exists()
