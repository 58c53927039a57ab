"""Command-line tests of policies: make any heavy work (training, scene preparation, evaluation,
selection) fail the test, so a bad argument is shown to be refused before it starts."""

from __future__ import annotations

import policies.envs.scenes
import policies.evaluate.run
import policies.train.runner


def forbid_heavy_work(monkeypatch) -> None:
    """Replace the heavy entry points the CLI calls by ones that raise AssertionError."""

    def heavy(*args, **kwargs):
        raise AssertionError("heavy work started before the arguments were checked")

    for module, name in (
        (policies.train.runner, "run_training"),
        (policies.envs.scenes, "prepare_scenes"),
        (policies.evaluate.run, "run_evaluation"),
        (policies.evaluate.run, "run_selection"),
    ):
        monkeypatch.setattr(module, name, heavy)
