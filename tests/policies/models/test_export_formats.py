"""Exported policies (TorchScript, ONNX) replay recorded observations with the in-process network's actions,
in a process without dynnav or rsl-rl (and, for ONNX, without torch); ``policies export`` writes them.

Tolerances: TorchScript 1e-6 and ONNX (onnxruntime) 1e-5 absolute on actions of magnitude ~1; the stop
decisions (zero actions) must agree exactly.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from augment import Crop
from policies.cli import main
from policies.config import ModelConfig
from policies.envs.scenes import nav_env_config, prepare_scenes, resolve_scenes
from policies.models import DepthLSTMModel
from policies.models.export import export_onnx, export_policy
from tests.policies.tiny_runs import DEPTH_SIZE, train_tiny_run, write_room

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/policies/conftest.py

GROUPS = {"actor": ["depth", "state"], "critic": ["depth", "state"]}
SMALL = {"encoder_width": 8, "visual_features": 16, "state_features": 8, "rnn_hidden_dim": 16}
STEPS = 12
TOLERANCE = {"torchscript": 1e-6, "onnx": 1e-5}
#: Run in a fresh interpreter: these packages cannot be imported there.
BLOCKER = """
import sys
class Blocked:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {blocked!r}:
            raise ImportError(f"{{name}} is blocked: the exported file must run without it")
sys.meta_path.insert(0, Blocked())
"""
REPLAY = {
    "torchscript": """
import numpy as np, torch
torch.set_grad_enabled(False)
torch.set_num_threads(1)  # tiny tensors: one thread, as the in-process tests (tests/policies/conftest.py)
for path, data, out in zip(*[iter(sys.argv[1:])] * 3):
    data = np.load(data)
    policy = torch.jit.load(path)
    hidden = torch.from_numpy(data["hidden0"])
    actions = []
    for depth, state in zip(data["depth"], data["state"]):
        action, hidden = policy(torch.from_numpy(depth[None]), torch.from_numpy(state[None]), hidden)
        actions.append(action[0].numpy())
    np.save(out, np.stack(actions))
""",
    "onnx": """
import numpy as np, onnxruntime
options = onnxruntime.SessionOptions()
options.intra_op_num_threads = options.inter_op_num_threads = 1
for path, data, out in zip(*[iter(sys.argv[1:])] * 3):
    data = np.load(data)
    session = onnxruntime.InferenceSession(path, options, providers=["CPUExecutionProvider"])
    hidden = data["hidden0"]
    actions = []
    for depth, state in zip(data["depth"], data["state"]):
        feed = {"depth": depth[None], "state": state[None], "hidden": hidden}
        action, hidden = session.run(["action", "hidden_out"], feed)
        actions.append(action[0])
    np.save(out, np.stack(actions))
""",
}
BLOCKED = {
    "torchscript": ("policies", "scenekit", "crowd", "augment", "dynnav", "rsl_rl", "tensordict"),
    "onnx": ("policies", "scenekit", "crowd", "augment", "dynnav", "rsl_rl", "tensordict", "torch"),
}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """(depth [T, 1, 40, 40], state [T, 5]) float32 of a NavEnv episode driven by random actions."""
    from policies.envs import NavEnv

    root = tmp_path_factory.mktemp("export-env")
    scenes = prepare_scenes(resolve_scenes(str(write_room(root / "scenes")), "val", root / "data"), progress=False)
    env = NavEnv(nav_env_config(scenes, "pointnav", DEPTH_SIZE, seed=0))
    rng = np.random.default_rng(0)
    depth, state = [], []
    obs, _ = env.reset(seed=1)
    try:
        while len(depth) < STEPS:
            depth.append(obs["depth"])
            state.append(obs["state"])
            obs, _, terminated, truncated, _ = env.step(rng.uniform(0.2, 1.0, 2) * rng.choice([-1, 1], 2))
            if terminated or truncated:
                obs, _ = env.reset()
    finally:
        env.close()
    return np.stack(depth), np.stack(state)


def network(preset: str, recorded) -> DepthLSTMModel:
    """A small network of ``preset`` with the center crop, goal proximity and a learned stop head whose
    bias splits the recorded steps into stops and moves (so both branches are compared)."""
    obs = TensorDict({"depth": torch.zeros(1, 1, DEPTH_SIZE, DEPTH_SIZE), "state": torch.zeros(1, 5)}, [1])
    kwargs = {**ModelConfig(preset=preset, stop_prob=0.3, goal_proximity=1.0).model_kwargs(), **SMALL}
    torch.manual_seed(0)
    model = DepthLSTMModel(obs, GROUPS, "actor", 2, image_augment=Crop(), **kwargs).eval()
    with torch.no_grad():
        torch.nn.init.normal_(model.actor_head.weight, std=5.0)  # actions of magnitude ~1, not the init's ~0.01
        torch.nn.init.normal_(model.stop_head.weight, std=3.0)
        model.stop_head.bias.zero_()
        model.reset()
        latents = []
        model.stop_head.register_forward_hook(lambda module, args, out: latents.append(float(out)))
        for depth, state in zip(*recorded):
            model(TensorDict({"depth": torch.from_numpy(depth[None]), "state": torch.from_numpy(state[None])}, [1]))
        logits = np.sort(latents)
        middle = max(range(3, STEPS - 3), key=lambda k: logits[k + 1] - logits[k])  # the widest gap near the median
        model.stop_head.bias.fill_(
            -(logits[middle] + logits[middle + 1]) / 2 / model.stop_head.scale
        )  # logit = scale x (.)
    model._forward_hooks.clear()
    model.stop_head._forward_hooks.clear()
    return model


def in_process_actions(model: DepthLSTMModel, recorded) -> np.ndarray:
    """Actions of the network itself (rsl-rl's recurrent state, deterministic output), step by step."""
    model.reset()
    actions = []
    with torch.no_grad():
        for depth, state in zip(*recorded):
            obs = TensorDict({"depth": torch.from_numpy(depth[None]), "state": torch.from_numpy(state[None])}, [1])
            actions.append(model(obs, stochastic_output=False)[0].numpy())
    return np.stack(actions)


PRESETS = ("cpu", "paper")


@pytest.fixture(scope="module")
def replayed(recorded, tmp_path_factory):
    """kind -> preset -> (in-process actions, the exported file's actions replayed in a fresh interpreter
    that cannot import dynnav, rsl-rl or tensordict, nor torch for ONNX); one interpreter per kind."""
    folder = tmp_path_factory.mktemp("exported")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # module-scoped: runs before the one_torch_thread fixture
    try:
        return _replay(recorded, folder)
    finally:
        torch.set_num_threads(threads)


def _replay(recorded, folder) -> dict:
    out = {}
    for kind in ("torchscript", "onnx"):
        jobs, expected = [], {}
        for preset in PRESETS:
            model = network(preset, recorded)
            expected[preset] = in_process_actions(model, recorded)
            path = folder / f"{preset}.{'pt' if kind == 'torchscript' else 'onnx'}"
            (export_policy if kind == "torchscript" else export_onnx)(model, path, {"preset": preset})
            lstm = model.rnn.rnn
            data = folder / f"{preset}-recorded.npz"
            hidden0 = np.zeros((2, lstm.num_layers, 1, lstm.hidden_size), np.float32)
            np.savez(data, depth=recorded[0], state=recorded[1], hidden0=hidden0)
            jobs += [str(path), str(data), str(folder / f"{kind}-{preset}.npy")]
        script = BLOCKER.format(blocked=BLOCKED[kind]) + REPLAY[kind]
        done = subprocess.run([sys.executable, "-c", script, *jobs], cwd=folder, capture_output=True, text=True)
        assert done.returncode == 0, done.stderr[-3000:]
        out[kind] = {p: (expected[p], np.load(folder / f"{kind}-{p}.npy")) for p in PRESETS}
    return out


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("kind", ["torchscript", "onnx"])
def test_an_exported_file_replays_recorded_observations_with_the_networks_actions(kind, preset, replayed):
    expected, actions = replayed[kind][preset]
    stops = (expected == 0).all(axis=1)
    assert 0 < stops.sum() < STEPS and np.abs(expected[~stops]).max() > 0.1  # both branches, real actions
    assert actions.shape == (STEPS, 2)
    assert ((actions == 0).all(axis=1) == stops).all()
    np.testing.assert_allclose(actions, expected, rtol=0, atol=TOLERANCE[kind])


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return train_tiny_run(tmp_path_factory.mktemp("export-run"), augment="crop")


def metadata_of(path, kind: str) -> dict:
    if kind == "torchscript":
        extra = {"dynnav.json": ""}
        torch.jit.load(str(path), _extra_files=extra)
        return json.loads(extra["dynnav.json"])
    import onnxruntime

    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return json.loads(session.get_modelmeta().custom_metadata_map["dynnav.json"])


@pytest.mark.parametrize("kind, suffix", [("torchscript", "pt"), ("onnx", "onnx")])
def test_policies_export_writes_a_file_with_its_conversions(kind, suffix, run, tmp_path, capsys):
    out = tmp_path / f"policy.{suffix}"
    assert main(["export", str(run), "--format", kind, "--out", str(out), "--checkpoint", "model_0001"]) == 0
    assert f"wrote {out} ({kind}, model_0001.pt" in capsys.readouterr().out
    meta = metadata_of(out, kind)
    assert meta["checkpoint"] == "model_0001.pt" and meta["augment"] == "crop" and meta["preset"] == "cpu"
    assert meta["depth_shape"] == [1, 1, DEPTH_SIZE, DEPTH_SIZE] and meta["state_shape"] == [1, 5]
    assert meta["hidden_shape"] == [2, 1, 1, 16]  # the tiny run's 1-layer LSTM of 16
    assert (meta["max_depth_m"], meta["max_linear_speed_m_s"], meta["stop_threshold"]) == (10.0, 0.5, 0.1)
    assert meta["max_angular_speed_rad_s"] == pytest.approx(np.pi / 2)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--format", "tflite"], "unknown --format 'tflite'; valid formats: torchscript, onnx"),
        (["--format", "onnx", "--checkpoint", "model_0042"], "valid are auto, latest, selected"),
    ],
)
def test_bad_export_arguments_fail_in_one_line(args, message, run, tmp_path, capsys):
    assert main(["export", str(run), "--out", str(tmp_path / "x"), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("policies: error: ") and "\n" not in err and message in err, err
    assert not (tmp_path / "x").exists()
    assert main(["export", str(tmp_path / "none"), "--format", "onnx", "--out", str(tmp_path / "x")]) == 2
    assert "no such run folder or checkpoint file" in capsys.readouterr().err


def _interrupted_writer(real, monkeypatch):
    """A save that writes half a file at the path it is given, then is interrupted (Ctrl-C)."""

    def save(*args, **kwargs):
        target = next(a for a in args if isinstance(a, str))
        with open(target, "wb") as handle:
            handle.write(b"half an export")
        raise KeyboardInterrupt

    monkeypatch.setattr(*real, save)


@pytest.mark.parametrize("kind, suffix", [("torchscript", "pt"), ("onnx", "onnx")])
def test_an_interrupted_export_leaves_the_previous_file_whole_and_no_partial_file(
    kind, suffix, run, tmp_path, capsys, monkeypatch
):
    import onnx

    out = tmp_path / f"policy.{suffix}"
    assert main(["export", str(run), "--format", kind, "--out", str(out)]) == 0
    before = out.read_bytes()
    _interrupted_writer(
        (torch.jit.ScriptModule, "save") if kind == "torchscript" else (onnx, "save_model"), monkeypatch
    )
    assert main(["export", str(run), "--format", kind, "--out", str(out), "--checkpoint", "model_0001"]) == 130
    assert "policies: interrupted" in capsys.readouterr().err
    assert out.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]  # no temporary left behind
