"""Sweep specs: the shipped ones and their trials, every setting reaching the trial's run config, the cost
estimate, and bad specs failing in one line before anything runs."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
import yaml

from policies.cli import build_parser, main
from policies.sweep.cost import estimate_arms, estimate_trial
from policies.sweep.run import check_trials, parse_only, select_trials
from policies.sweep.spec import SpecError, load_spec, spec_from_dict
from policies.sweep.stages import CliTrialRunner

SWEEPS = Path(__file__).resolve().parents[3] / "sweeps"


def test_the_smoke_spec_is_two_tiny_trials_on_procgen_mini():
    spec = load_spec(SWEEPS / "smoke.yaml")
    trials = spec.trials()
    assert [t.id for t in trials] == ["pointnav-k1-p0-none-seed0", "pointnav-k1-p1-none-seed0"]
    assert [t.augment_stack for t in trials] == ["none", "dyn:1"]
    assert spec.fixed.scenes == "procgen-mini" and spec.fixed.steps == 256
    assert [[e.name for e in t.evaluations] for t in trials] == [["val2", "train", "transfer-interactivenav"], ["val2"]]


def test_the_paper_spec_is_the_papers_grid():
    spec = load_spec(SWEEPS / "paper.yaml")
    trials = spec.trials()
    table1 = [t for t in trials if "table-1" in t.grids]
    assert len(table1) == 7 * 5 * 3 and {t.num_train_scenes for t in table1} == {1, 2, 4, 8, 16, 32, 72}
    assert {t.pedestrians for t in table1} == {0, 3, 6, 12, 18}
    table2 = [t for t in trials if "table-2" in t.grids]
    assert len(table2) == 7 * 4 * 3 and {t.pedestrians for t in table2} == {3, 6, 12, 18}
    study = [t for t in trials if "fig-4-pointnav" in t.grids or "fig-4-socialnav" in t.grids]
    assert len(study) == 2 * 2 * 4 * 3 and {t.num_train_scenes for t in study} == {8}
    assert len(trials) == 105 + 84 + 48 - 12  # the study's 8-scene, no-image-augmentation trials are in the tables
    transfer = next(t for t in trials if t.id == "pointnav-k8-p6-crop-seed0")
    assert [(e.name, e.sim) for e in transfer.evaluations] == [
        ("val2", "kinematic"),
        ("socialnav", "kinematic"),
        ("transfer-pointnav", "dynamic"),  # Table III / Finding 5: the iGibson-like robot on procgen-cad
        ("transfer-interactivenav", "dynamic"),
        ("transfer-pointnav-kinematic", "kinematic"),  # the same episodes in the training's simulator
        ("transfer-interactivenav-kinematic", "kinematic"),
        ("train", "kinematic"),
    ]
    assert all(e.scenes == "procgen-cad" for e in transfer.evaluations if e.name.startswith("transfer"))
    assert {e.pedestrian_model for e in transfer.evaluations} == {"paper"}
    assert transfer.augment_stack == "dyn:6+crop"
    assert next(t for t in trials if t.id == "socialnav-k8-p3-cutout-seed1").augment_stack == "cutout"
    assert spec.protocol.val1_episodes == spec.protocol.val2_episodes == 497 and spec.fixed.steps == 500_000_000


def test_the_cpu_spec_costs_under_13_hours_and_its_pilot_is_finding_1s_smallest_cell():
    spec = load_spec(SWEEPS / "cpu.yaml")
    trials = spec.trials()
    assert len(trials) == 24 and all(len({t.seed for t in trials if t.arm == a}) == 3 for a in {t.arm for t in trials})
    configs = check_trials(spec, trials)
    arms = estimate_arms(spec, trials, configs)
    # by hand: 800k steps at 650/s; 4 x 50 val1 + 100 val2 + 50 train (+ 100 kinematic transfer) episodes at
    # 0.93/s; + 100 transfer episodes with sim dynamic at 0.32/s (0.34 x 0.93: the challenge camera's speed)
    assert spec.estimate.dynamic_evaluation_episodes_per_second == pytest.approx(0.34 * 0.93, abs=0.005)
    small = 3 * (800_000 / 650 + (4 * 50 + 100 + 50 + 100) / 0.93 + 100 / 0.32)
    large = 3 * (800_000 / 650 + (4 * 50 + 100 + 50) / 0.93)
    for arm, entry in arms.items():
        assert entry["seconds"] == pytest.approx(small if arm.num_train_scenes == 2 else large, rel=1e-3)
    assert sum(e["seconds"] for e in arms.values()) / 3600 < 13
    pilot = select_trials(trials, parse_only(["num_train_scenes=2", "augment=none"]))
    assert [(t.pedestrians, t.seed) for t in pilot] == [(0, 0), (0, 1), (0, 2), (6, 0), (6, 1), (6, 2)]
    assert all(
        [(e.name, e.sim) for e in t.evaluations]
        == [
            ("val2", "kinematic"),
            ("train", "kinematic"),
            ("transfer-interactivenav", "dynamic"),
            ("transfer-interactivenav-kinematic", "kinematic"),
        ]
        for t in pilot
    )


def test_a_dynamic_evaluation_without_a_dynamic_speed_costs_0_34_of_the_kinematic_one():
    data = yaml.safe_load((SWEEPS / "cpu.yaml").read_text())
    del data["estimate"]["dynamic_evaluation_episodes_per_second"]
    spec = spec_from_dict(data)
    trial = next(t for t in spec.trials() if t.id == "pointnav-k2-p0-none-seed0")
    config = check_trials(spec, [trial])[trial.id]
    cost = estimate_trial(spec, trial, config)
    assert (cost["evaluation_episodes"], cost["dynamic_episodes"]) == (4 * 50 + 100 + 50 + 100 + 100, 100)
    assert cost["eval_seconds"] == pytest.approx(350 / 0.93 + 100 / 0.93 + 100 / (0.34 * 0.93))


def test_an_evaluation_sim_and_pedestrian_model_default_to_the_trainings_and_reach_the_eval_command(tmp_path):
    def spec(fixed_config: dict):
        return spec_from_dict(
            {
                "name": "sims",
                "fixed": {"scenes": "procgen-mini", "steps": 10, "config": fixed_config},
                "protocol": {
                    "evaluations": {
                        "cad": {"task": "interactivenav", "scenes": "procgen-cad", "split": "test", "sim": "dynamic"},
                        "crowd": {"task": "socialnav", "pedestrian_model": "orca"},
                        "plain": {},
                    }
                },
                "grids": [{"name": "g"}],
            }
        )

    (trial,) = spec({}).trials()
    assert [(e.name, e.sim, e.pedestrian_model) for e in trial.evaluations] == [
        ("val2", "kinematic", "paper"),
        ("cad", "dynamic", "paper"),
        ("crowd", "kinematic", "orca"),
        ("plain", "kinematic", "paper"),
    ]
    (trained_dynamic,) = spec({"sim": "dynamic", "pedestrian_model": "orca"}).trials()
    assert [(e.sim, e.pedestrian_model) for e in trained_dynamic.evaluations] == [
        ("dynamic", "orca"),  # val2 in the training's simulator, as `policies eval` would default to
        ("dynamic", "orca"),
        ("dynamic", "orca"),
        ("dynamic", "orca"),
    ]

    sweep = spec({})
    runner = CliTrialRunner(sweep.name, sweep.fixed, sweep.protocol)
    argv = {e.name: runner.eval_argv(trial, e, tmp_path / trial.id) for e in trial.evaluations}
    for name, sim, model in (
        ("val2", "kinematic", "paper"),
        ("cad", "dynamic", "paper"),
        ("crowd", "kinematic", "orca"),
    ):
        flags = argv[name]
        assert flags[flags.index("--sim") + 1] == sim and flags[flags.index("--pedestrian-model") + 1] == model
        assert flags[:2] == ["eval", str(tmp_path / trial.id / "candidates")]
    cad = argv["cad"]
    assert cad[cad.index("--scenes") + 1] == "procgen-cad" and cad[cad.index("--task") + 1] == "interactivenav"
    args = build_parser().parse_args(argv["cad"])  # the arguments `policies eval` takes
    assert (args.sim, args.pedestrian_model, args.split) == ("dynamic", "paper", "test")


def test_every_fixed_setting_and_axis_reaches_the_trials_run_config(tmp_path):
    spec = spec_from_dict(
        {
            "name": "reach",
            "fixed": {
                "scenes": "procgen-scan",
                "preset": "cpu",
                "steps": 40_960,
                "envs": 4,
                "workers": 1,
                "checkpoint_every": 3,
                "depth_size": 48,
                "threads": 2,
                "data_dir": str(tmp_path / "data"),
                "max_geodesic": 15,
                "config": {"train": {"ppo": {"entropy_coef": 0.003}, "model": {"rnn_hidden_dim": 24}}},
            },
            "grids": [{"name": "g", "task": ["socialnav"], "num_train_scenes": [5], "pedestrians": [12]}],
        }
    )
    (trial,) = spec.trials()
    trial = replace(trial, augment="crop+cutout", seed=7)
    config = check_trials(spec, [trial])[trial.id]
    assert (config.task, config.scenes, config.split, config.num_train_scenes) == (
        "socialnav",
        "procgen-scan",
        "train",
        5,
    )
    assert config.augment == "dyn:12+crop+cutout" and config.preset == "cpu"
    assert (config.depth_size, config.workers, config.learner_threads) == (48, 1, 2)
    assert (config.train.total_steps, config.train.num_envs, config.train.checkpoint_every) == (40_960, 4, 3)
    assert config.train.seed == 7 and config.train.ppo.entropy_coef == 0.003 and config.train.model.rnn_hidden_dim == 24
    assert config.data_dir == str(tmp_path / "data") and config.max_geodesic == 15.0


def test_a_route_cap_reaches_the_selection_and_every_evaluation_that_names_none(tmp_path, monkeypatch):
    def spec(fixed: dict):
        return spec_from_dict(
            {
                "name": "routes",
                "fixed": {"scenes": "procgen-mini", "steps": 10, **fixed},
                "protocol": {"evaluations": {"own": {}, "long": {"max_geodesic": 30}}},
                "grids": [{"name": "g"}],
            }
        )

    def cap(argv):
        return float(argv[argv.index("--max-geodesic") + 1]) if "--max-geodesic" in argv else None

    class Status:
        def stage_done(self, stage):
            return False

        def end_stage(self, stage, **details):
            pass

    for fixed, expected in (({"max_geodesic": 12.5}, (12.5, 12.5, 12.5, 30.0)), ({}, (None, None, None, 30.0))):
        sweep = spec(fixed)
        (trial,) = sweep.trials()
        runner = CliTrialRunner(sweep.name, sweep.fixed, sweep.protocol)
        commands = {}
        monkeypatch.setattr(
            CliTrialRunner, "_command", lambda self, stage, argv, *rest: commands.setdefault(stage, argv)
        )
        runner._select(tmp_path, Status())
        evals = [runner.eval_argv(trial, e, tmp_path) for e in trial.evaluations]
        assert [e.name for e in trial.evaluations] == ["val2", "own", "long"]
        assert (cap(commands["select"]), *(cap(argv) for argv in evals)) == expected
        assert cap(trial.train_argv(sweep.fixed, tmp_path / "run")) == expected[0]
        args = build_parser().parse_args(commands["select"])  # what `policies select` takes
        assert args.max_geodesic == expected[0]


BAD = [
    ({"fixed": {"scenes": "procgen-mini", "steps": 10, "stepz": 1}}, "unknown key(s) ['stepz']"),
    ({"fixed": {"scenes": "procgen-mini", "steps": 0}}, "fixed.steps: expected an int in [1, inf], got 0"),
    ({"fixed": {"scenes": "procgen-mini", "steps": 10, "preset": "gpu"}}, "fixed.preset: expected one of"),
    ({"grids": [{"name": "g", "augment": ["dyn:6"]}]}, "'dyn:6' holds 'dyn'; pedestrians are the 'pedestrians' axis"),
    ({"grids": [{"name": "g", "augment": ["blur"]}]}, "'blur' is not an operator"),
    ({"grids": [{"name": "g", "task": ["socialnav"], "pedestrians": [0]}]}, "whose episodes always hold 3"),
    ({"grids": [{"name": "g", "task": ["flynav"]}]}, "unknown task 'flynav'"),
    ({"grids": [{"name": "g", "evaluations": ["cad"]}]}, "evaluation 'cad': not in protocol.evaluations"),
    ({"grids": [{"name": "g", "seed": [-1]}]}, "grids[g].seed: expected an int in [0, inf], got -1"),
    ({"protocol": {"evaluations": {"val2": {}}}}, "'val2' is every trial's own evaluation"),
    ({"protocol": {"evaluations": {"x": {"task": "fly"}}}}, "evaluations.x.task: expected one of ['trial'"),
    ({"resources": {"cpus": 0}}, "resources.cpus: expected a number in (0, inf], got 0"),
    (
        {"fixed": {"scenes": "procgen-mini", "steps": 10, "max_geodesic": 1}},
        "fixed.max_geodesic: expected a number in (1, inf), got 1",
    ),
    (
        {"protocol": {"evaluations": {"x": {"max_geodesic": ".inf"}}}},
        "evaluations.x.max_geodesic: expected a number in (1, inf), got '.inf'",
    ),
    (
        {"estimate": {"train_steps_per_second": -1}},
        "estimate.train_steps_per_second: expected a number in (0, inf], got -1",
    ),
    ({"grids": []}, "grids: expected a non-empty list"),
    ({"fixed": {"scenes": "procgen-mini"}}, "fixed: missing 'steps'"),
    ({"protocol": {"evaluations": {"x": {"name": "y"}}}}, "evaluations.x: the key names the evaluation"),
    (
        {"protocol": {"evaluations": {"x": {"sim": "igibson"}}}},
        "evaluations.x.sim: expected one of ['kinematic', 'dynamic'], got 'igibson'",
    ),
    (
        {"protocol": {"evaluations": {"x": {"pedestrian_model": "sfm"}}}},
        "evaluations.x.pedestrian_model: expected one of ['paper', 'orca'], got 'sfm'",
    ),
    (
        {"fixed": {"scenes": "procgen-mini", "steps": 10, "config": {"sim": "habitat"}}},
        "fixed.config.sim: expected one of ['kinematic', 'dynamic'], got 'habitat'",
    ),
]


@pytest.mark.parametrize("change, message", BAD, ids=[m for _, m in BAD])
def test_a_bad_spec_names_the_key_and_what_was_expected(change, message):
    data = {"name": "bad", "fixed": {"scenes": "procgen-mini", "steps": 10}, "grids": [{"name": "g"}], **change}
    with pytest.raises(SpecError) as error:
        spec_from_dict(data)
    assert message in str(error.value)


def test_a_bad_evaluation_sim_in_a_spec_file_fails_in_one_line_naming_the_file(tmp_path, capsys):
    spec = yaml.safe_load((SWEEPS / "smoke.yaml").read_text())
    spec["protocol"]["evaluations"]["transfer-interactivenav"]["sim"] = "igibson"
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(spec))
    with pytest.raises(SpecError) as error:
        load_spec(tmp_path / "bad.yaml")
    assert str(error.value) == (
        f"{tmp_path / 'bad.yaml'}: evaluations.transfer-interactivenav.sim: expected one of "
        "['kinematic', 'dynamic'], got 'igibson'"
    )
    assert main(["sweep", str(tmp_path / "bad.yaml"), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(error.value) in err and not (tmp_path / "out").exists()


def test_the_sweep_command_checks_everything_before_running(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    spec = yaml.safe_load((SWEEPS / "smoke.yaml").read_text())
    spec["fixed"]["envs"] = 3  # not a multiple of the 2 minibatches: policies train refuses it
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(spec))
    assert main(["sweep", str(tmp_path / "bad.yaml"), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("policies: error: ") and "\n" not in err and "multiple of ppo.num_mini_batches" in err
    assert not (tmp_path / "out").exists() and not (tmp_path / "runs").exists()

    spec["fixed"]["envs"] = 2
    spec["grids"][0]["num_train_scenes"] = [9]
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(spec))
    assert main(["sweep", str(tmp_path / "bad.yaml")]) == 2
    assert "split 'train' of procgen-mini holds only 4 scenes" in capsys.readouterr().err

    assert main(["sweep", str(SWEEPS / "smoke.yaml"), "--executor", "slurm"]) == 2
    assert "unknown --executor 'slurm'; valid executors: local, ray" in capsys.readouterr().err
    assert main(["sweep", str(SWEEPS / "smoke.yaml"), "--address", "head:6379"]) == 2
    assert "--address is for --executor ray" in capsys.readouterr().err
    assert main(["sweep", str(SWEEPS / "smoke.yaml"), "--only", "seed=3"]) == 2
    assert "--only seed=3: no trial of" in capsys.readouterr().err
    assert main(["sweep", str(tmp_path / "none.yaml")]) == 2
    assert "cannot read the sweep spec" in capsys.readouterr().err
    assert not (tmp_path / "sweeps").exists()


def test_a_dry_run_lists_the_trials_and_their_cost_and_runs_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert (
        main(["sweep", str(SWEEPS / "cpu.yaml"), "--only", "num_train_scenes=2", "--only", "augment=none", "--dry-run"])
        == 0
    )
    out = capsys.readouterr().out
    assert "sweep cpu: 6 trials -> sweeps/cpu" in out
    assert "pointnav-k2-p6-none-seed2" in out and "pointnav-k2-p0-crop-seed0" not in out
    assert "val2, train, transfer-interactivenav (sim dynamic), transfer-interactivenav-kinematic" in out
    assert "pointnav, 2 scenes, 6 ppl, none                  3 trials  1.69 h" in out and "total: 3.38 h" in out
    assert not (tmp_path / "sweeps").exists() and not (tmp_path / "runs").exists()


def test_the_ray_executor_without_ray_installed_says_how_to_get_it(tmp_path, capsys, monkeypatch):
    import importlib.util

    import policies.sweep.executors

    real = importlib.util.find_spec
    monkeypatch.setattr(
        policies.sweep.executors.importlib.util, "find_spec", lambda name: None if name == "ray" else real(name)
    )
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", str(SWEEPS / "smoke.yaml"), "--executor", "ray"]) == 2
    assert "--executor ray needs the ray package: pip install 'dynnav[ray]'" in capsys.readouterr().err
    assert not (tmp_path / "sweeps").exists()
