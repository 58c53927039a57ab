"""A sweep spec (``sweeps/*.yaml``): its axes, fixed settings and protocol, and the trials they make.

::

    name: smoke                     # the default output folder is sweeps/NAME
    description: ...
    fixed:                          # every trial's `policies train` settings
      scenes: procgen-mini          # dataset card (name or .yaml) or mesh folder
      preset: cpu
      steps: 512                    # environment steps per trial: a budget in steps, not minutes
      envs: 2                       # optional, as the train flags: envs, workers, checkpoint_every,
      workers: 0                    #   depth_size, device, threads (default: the preset's)
      data_dir: runs/data
      max_geodesic: 15              # optional: routes of at most 15 m (default Habitat's 30) in training,
                                    #   the val1 selection and every evaluation that sets none of its own
      config: {train: {...}}        # optional run-config overrides (`policies train --config`)
    resources: {cpus: 2, gpus: 0}   # what one trial asks Ray for
    protocol:
      candidates: 6                 # checkpoints spread over the run (the last included); null: all
      val1_episodes: 100            # selection on val1 (`policies select`)
      val2_episodes: 100            # the report on val2 (`policies eval`): evaluation "val2"
      eval_workers: 2
      evaluations:                  # extra evaluations of the selected checkpoint, by name
        socialnav: {task: socialnav, pedestrians: 3}          # split val2, the trial's scenes card
        transfer-interactivenav: {task: interactivenav, scenes: procgen-cad, split: test, sim: dynamic}
        transfer-interactivenav-kinematic: {task: interactivenav, scenes: procgen-cad, split: test}
        train: {scenes: trial, split: train}                  # the trial's own training scenes
    estimate: {train_steps_per_second: 650, evaluation_episodes_per_second: 0.9,
               dynamic_evaluation_episodes_per_second: 0.3}   # optional; default 0.34 x the kinematic speed
    grids:                          # trials: the product of each grid's axes (a trial in two grids runs once)
      - name: table1
        task: [pointnav]
        num_train_scenes: [1, 2]
        pedestrians: [0, 6]         # training pedestrians (dyn:N); a task's own (socialnav 3) adds none
        augment: [none, crop]       # image augmentation stack (no dyn: pedestrians are their own axis)
        seed: [0, 1, 2]
        evaluations: [train]        # names of protocol.evaluations this grid's trials get (default: all)

An evaluation's ``sim`` (``kinematic`` | ``dynamic``) and ``pedestrian_model`` (``paper`` | ``orca``)
are ``policies eval``'s ``--sim`` and ``--pedestrian-model``; left out, the training's (``fixed.config``'s
``sim`` / ``pedestrian_model``, else kinematic and paper), as is ``val2``'s. Every eval command names
both, and the results record them.

Relative paths (``data_dir``, a mesh folder) are relative to the folder the sweep runs from. The
findings of :mod:`policies.sweep.findings` read the evaluations named ``val2``, ``socialnav``,
``transfer-pointnav``, ``transfer-interactivenav`` (sim dynamic: the paper's sim-to-sim transfer) and
``train``; the report also reads ``transfer-pointnav-kinematic`` and ``transfer-interactivenav-kinematic``
(the same CAD-like episodes in the training's simulator), which split a transfer's drop into its
scene-style part and its simulator part.
"""

from __future__ import annotations

import itertools
import math
import re
from dataclasses import asdict, dataclass, field, fields, is_dataclass, replace
from pathlib import Path
from typing import Mapping

import yaml

from policies.config import check_max_geodesic
from policies.errors import ConfigError
from scenekit.settings import check_choice, check_int, check_real, checked_keys

__all__ = [
    "AXES",
    "PRIMARY",
    "Arm",
    "Estimate",
    "EvaluationSpec",
    "FixedSettings",
    "Grid",
    "Protocol",
    "Resources",
    "SpecError",
    "SweepSpec",
    "Trial",
    "load_spec",
]

AXES = ("task", "num_train_scenes", "pedestrians", "augment", "seed")
"""The axes of a grid, in trial-id order."""

PRIMARY = "val2"
"""The evaluation every trial gets: its own task on val2 (the paper's report split)."""

LATER_SETTINGS = ("max_geodesic",)
"""Evaluation settings added after sweep folders existed: left unset, :meth:`SweepSpec.comparable` omits them."""

TRIAL_SCENES = "trial"
"""``EvaluationSpec.scenes`` / ``task`` value meaning the trial's own (training scenes, task)."""


class SpecError(ConfigError):
    """A bad sweep spec: the message names the file, the key and the valid values."""


@dataclass(frozen=True)
class FixedSettings:
    """The `policies train` settings every trial shares.

    Attributes
    ----------
    scenes : dataset card name or file, or a folder of meshes (the trials' training scenes).
    steps : environment steps per trial, >= 1.
    preset : a key of :data:`policies.config.PRESETS`, default "cpu".
    envs, workers, checkpoint_every, depth_size, device, threads : the train flags of those names;
        None: the preset's.
    data_dir : generated scenes and navmesh caches, default "runs/data".
    max_geodesic : longest start-goal geodesic, meters (> 1), of the training episodes (``policies train
        --max-geodesic``), of the val1 selection's and of each evaluation's that names none
        (:class:`EvaluationSpec`); None: Habitat's 30 m.
    config : run-config overrides as a nested mapping (written as ``policies train --config``).
    """

    scenes: str
    steps: int
    preset: str = "cpu"
    envs: int | None = None
    workers: int | None = None
    checkpoint_every: int | None = None
    depth_size: int | None = None
    device: str | None = None
    threads: int | None = None
    data_dir: str = "runs/data"
    max_geodesic: float | None = None
    config: Mapping = field(default_factory=dict)

    def __post_init__(self) -> None:
        from policies.config import PRESETS

        check_int("fixed", "steps", self.steps, 1, math.inf, SpecError)
        if self.max_geodesic is not None:
            check_max_geodesic("fixed", self.max_geodesic, SpecError)
        for name in ("envs", "checkpoint_every", "depth_size", "threads"):
            if getattr(self, name) is not None:
                check_int("fixed", name, getattr(self, name), 1, math.inf, SpecError)
        if self.workers is not None:
            check_int("fixed", "workers", self.workers, 0, math.inf, SpecError)
        check_choice("fixed", "preset", self.preset, PRESETS, SpecError)
        if not isinstance(self.config, Mapping):
            raise SpecError(f"fixed.config: expected a mapping of run-config keys, got {self.config!r}")
        check_choice("fixed.config", "sim", self.sim, _sims(), SpecError)
        check_choice("fixed.config", "pedestrian_model", self.pedestrian_model, _pedestrian_models(), SpecError)

    @property
    def sim(self) -> str:
        """The training's motion model (``config``'s ``sim``, default kinematic)."""
        return self.config.get("sim", "kinematic")

    @property
    def pedestrian_model(self) -> str:
        """The training's pedestrians (``config``'s ``pedestrian_model``, default paper)."""
        return self.config.get("pedestrian_model", "paper")


@dataclass(frozen=True)
class EvaluationSpec:
    """One evaluation of a trial's selected checkpoint (``policies eval``).

    Attributes
    ----------
    name : names the output folder and the results' ``evaluation`` field.
    task : a task of :data:`policies.envs.tasks.TASKS`, or "trial" (the trial's own; default).
    scenes : card or folder; None: ``fixed.scenes``; "trial": the first K training scenes the trial
        trained on (a folder of links, :func:`policies.sweep.stages.trial_scenes`).
    split : split of ``scenes``, default "val2".
    pedestrians : pedestrians per episode, >= 0; None: the task's own (socialnav 3).
    episodes : >= 1; None: ``protocol.val2_episodes``.
    sim : ``policies eval --sim``: "kinematic" (the Habitat-like sliding agent; default) or "dynamic"
        (the iGibson-like LoCoBot with the challenge camera). A spec file's default is the training's.
    pedestrian_model : ``--pedestrian-model``: "paper" (default) or "orca"; in a spec file, the training's.
    max_geodesic : ``--max-geodesic``: longest start-goal geodesic of the episodes, meters (> 1); None:
        Habitat's 30 m. In a spec file, ``fixed.max_geodesic`` unless given.
    """

    name: str
    task: str = TRIAL_SCENES
    scenes: str | None = None
    split: str = PRIMARY
    pedestrians: int | None = None
    episodes: int | None = None
    sim: str = "kinematic"
    pedestrian_model: str = "paper"
    max_geodesic: float | None = None

    def __post_init__(self) -> None:
        from policies.envs.tasks import TASKS

        if not isinstance(self.name, str) or not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", self.name):
            raise SpecError(f"evaluation name {self.name!r}: expected letters, digits, '-', '_' or '.'")
        if self.task != TRIAL_SCENES and self.task not in TASKS:
            valid = ["trial", *TASKS]
            raise SpecError(f"evaluations.{self.name}.task: expected one of {valid}, got {self.task!r}")
        if self.pedestrians is not None:
            check_int(f"evaluations.{self.name}", "pedestrians", self.pedestrians, 0, math.inf, SpecError)
        if self.episodes is not None:
            check_int(f"evaluations.{self.name}", "episodes", self.episodes, 1, math.inf, SpecError)
        check_choice(f"evaluations.{self.name}", "sim", self.sim, _sims(), SpecError)
        check_choice(
            f"evaluations.{self.name}", "pedestrian_model", self.pedestrian_model, _pedestrian_models(), SpecError
        )
        if self.max_geodesic is not None:
            check_max_geodesic(f"evaluations.{self.name}", self.max_geodesic, SpecError)


def _sims() -> tuple[str, ...]:
    from policies.envs.dynamic_robot import SIMS

    return SIMS


def _pedestrian_models() -> tuple[str, ...]:
    from crowd.orca import PEDESTRIAN_MODELS

    return PEDESTRIAN_MODELS


@dataclass(frozen=True)
class Protocol:
    """Selection and evaluation of every trial (the paper: best of val1, reported on val2).

    Attributes
    ----------
    candidates : checkpoints evaluated on val1, spread evenly over the run with the last included,
        >= 1; None: every checkpoint. Default 6.
    val1_episodes, val2_episodes : fixed episodes of the selection and of the report, >= 1 (100).
    eval_workers : evaluation processes, >= 0 (2).
    plots : trajectory plots per evaluation, >= 0 (0).
    evaluations : the extra evaluations (:class:`EvaluationSpec`), by name.
    """

    candidates: int | None = 6
    val1_episodes: int = 100
    val2_episodes: int = 100
    eval_workers: int = 2
    plots: int = 0
    evaluations: tuple[EvaluationSpec, ...] = ()

    def __post_init__(self) -> None:
        if self.candidates is not None:
            check_int("protocol", "candidates", self.candidates, 1, math.inf, SpecError)
        for name in ("val1_episodes", "val2_episodes"):
            check_int("protocol", name, getattr(self, name), 1, math.inf, SpecError)
        for name in ("eval_workers", "plots"):
            check_int("protocol", name, getattr(self, name), 0, math.inf, SpecError)
        names = [e.name for e in self.evaluations]
        if PRIMARY in names:
            raise SpecError(f"protocol.evaluations: {PRIMARY!r} is every trial's own evaluation; name it otherwise")

    def evaluation(self, name: str) -> EvaluationSpec:
        """The extra evaluation called ``name`` (SpecError listing the valid names)."""
        for evaluation in self.evaluations:
            if evaluation.name == name:
                return evaluation
        raise SpecError(f"evaluation {name!r}: not in protocol.evaluations {[e.name for e in self.evaluations]}")


@dataclass(frozen=True)
class Resources:
    """What one trial asks a Ray cluster for: ``cpus`` > 0 (default 2), ``gpus`` >= 0 (default 0)."""

    cpus: float = 2
    gpus: float = 0

    def __post_init__(self) -> None:
        check_real("resources", "cpus", self.cpus, 0, math.inf, SpecError, low_open=True)
        check_real("resources", "gpus", self.gpus, 0, math.inf, SpecError)


@dataclass(frozen=True)
class Estimate:
    """Measured speeds a spec's cost estimate is computed from (:mod:`policies.sweep.cost`); None: unknown.

    Attributes
    ----------
    train_steps_per_second : training environment steps per wall second, > 0.
    evaluation_episodes_per_second : evaluation episodes per wall second (all eval workers), > 0, in the
        kinematic simulator.
    dynamic_evaluation_episodes_per_second : the same with ``sim: dynamic``, > 0; None:
        :data:`policies.sweep.cost.DYNAMIC_SPEED` x ``evaluation_episodes_per_second``.
    """

    train_steps_per_second: float | None = None
    evaluation_episodes_per_second: float | None = None
    dynamic_evaluation_episodes_per_second: float | None = None

    def __post_init__(self) -> None:
        for item in fields(self):
            if getattr(self, item.name) is not None:
                check_real("estimate", item.name, getattr(self, item.name), 0, math.inf, SpecError, low_open=True)


@dataclass(frozen=True)
class Grid:
    """A product of axis values (:data:`AXES`); ``evaluations`` None: all of the protocol's."""

    name: str
    task: tuple[str, ...] = ("pointnav",)
    num_train_scenes: tuple[int, ...] = (1,)
    pedestrians: tuple[int, ...] = (0,)
    augment: tuple[str, ...] = ("none",)
    seed: tuple[int, ...] = (0,)
    evaluations: tuple[str, ...] | None = None


@dataclass(frozen=True, order=True)
class Arm:
    """A training configuration (a trial without its seed): the unit the tables and findings compare."""

    task: str
    num_train_scenes: int
    pedestrians: int
    augment: str

    @property
    def label(self) -> str:
        return f"{self.task}, {scenes_text(self.num_train_scenes)}, {self.pedestrians} ppl, {self.augment}"


@dataclass(frozen=True)
class Trial:
    """One training run of a sweep and its evaluations (``evaluations[0]`` is :data:`PRIMARY`)."""

    task: str
    num_train_scenes: int
    pedestrians: int
    augment: str
    seed: int
    grids: tuple[str, ...] = ()
    evaluations: tuple[EvaluationSpec, ...] = (EvaluationSpec(PRIMARY),)

    @property
    def id(self) -> str:
        """Folder name: ``pointnav-k2-p6-crop+cutout-seed0``."""
        augment = re.sub(r"[^A-Za-z0-9+.-]", "_", self.augment)
        return f"{self.task}-k{self.num_train_scenes}-p{self.pedestrians}-{augment}-seed{self.seed}"

    @property
    def arm(self) -> Arm:
        return Arm(self.task, self.num_train_scenes, self.pedestrians, self.augment)

    @property
    def augment_stack(self) -> str:
        """The ``--augment`` of the trial: ``dyn:P`` (above the task's own pedestrians) + the image stack."""
        from policies.envs.tasks import TASKS

        parts = [f"dyn:{self.pedestrians}"] if self.pedestrians > TASKS[self.task].default_pedestrians else []
        parts += [] if self.augment == "none" else [self.augment]
        return "+".join(parts) or "none"

    def axes(self) -> dict:
        return {name: getattr(self, name) for name in AXES}

    def train_argv(self, fixed: FixedSettings, run_dir: str | Path) -> list[str]:
        """``policies train`` arguments of the trial (without ``--config`` / ``--resume``)."""
        argv = ["train", "--task", self.task, "--scenes", fixed.scenes, "--split", "train"]
        argv += ["--num-train-scenes", str(self.num_train_scenes), "--augment", self.augment_stack]
        argv += ["--preset", fixed.preset, "--steps", str(fixed.steps), "--seed", str(self.seed)]
        for name in ("envs", "workers", "checkpoint_every", "depth_size", "device", "threads", "max_geodesic"):
            value = getattr(fixed, name)
            if value is not None:
                argv += [f"--{name.replace('_', '-')}", str(value)]
        return [*argv, "--data-dir", fixed.data_dir, "--out", str(run_dir), "--quiet"]


@dataclass(frozen=True)
class SweepSpec:
    """A whole spec file (module docstring)."""

    name: str
    fixed: FixedSettings
    protocol: Protocol = Protocol()
    grids: tuple[Grid, ...] = ()
    resources: Resources = Resources()
    estimate: Estimate = Estimate()
    description: str = ""
    path: str | None = None

    def trials(self) -> list[Trial]:
        """Every grid's trials in axis order; a trial in several grids appears once, with all their evaluations."""
        merged: dict[str, Trial] = {}
        for grid in self.grids:
            names = [e.name for e in self.protocol.evaluations] if grid.evaluations is None else grid.evaluations
            extra = tuple(self.protocol.evaluation(name) for name in names)
            primary = EvaluationSpec(
                PRIMARY,
                sim=self.fixed.sim,
                pedestrian_model=self.fixed.pedestrian_model,
                max_geodesic=self.fixed.max_geodesic,
            )
            for values in itertools.product(*(getattr(grid, axis) for axis in AXES)):
                trial = Trial(*values, grids=(grid.name,), evaluations=(primary, *extra))
                if trial.id in merged:
                    old = merged[trial.id]
                    known = {e.name for e in old.evaluations}
                    evaluations = old.evaluations + tuple(e for e in trial.evaluations if e.name not in known)
                    trial = Trial(*values, grids=(*old.grids, grid.name), evaluations=evaluations)
                merged[trial.id] = trial
        return sorted(merged.values(), key=lambda t: (t.task, t.num_train_scenes, t.pedestrians, t.augment, t.seed))

    def with_data_dir(self, data_dir: str) -> SweepSpec:
        """The spec with another ``fixed.data_dir`` (a setting that may change between runs)."""
        return replace(self, fixed=replace(self.fixed, data_dir=str(data_dir)))

    def resolved_paths(self, cwd: str | Path) -> SweepSpec:
        """The spec with ``data_dir`` and mesh-folder scenes made absolute from ``cwd`` (Ray workers run elsewhere)."""
        cwd = Path(cwd)

        def absolute(scenes: str | None) -> str | None:
            if scenes is None or scenes == TRIAL_SCENES or not (cwd / scenes).exists():
                return scenes
            return str((cwd / scenes).resolve())

        fixed = replace(self.fixed, scenes=absolute(self.fixed.scenes), data_dir=str((cwd / self.fixed.data_dir)))
        evaluations = tuple(replace(e, scenes=absolute(e.scenes)) for e in self.protocol.evaluations)
        return replace(self, fixed=fixed, protocol=replace(self.protocol, evaluations=evaluations))

    def comparable(self) -> dict:
        """The parts of the spec a rerun into the same folder must keep (``fixed`` but ``data_dir``, ``protocol``)."""
        fixed = {f.name: plain_data(getattr(self.fixed, f.name)) for f in fields(self.fixed) if f.name != "data_dir"}
        protocol = {f.name: plain_data(getattr(self.protocol, f.name)) for f in fields(self.protocol)}
        # a setting added later and left unset is not recorded: a folder made before it existed stays comparable
        protocol["evaluations"] = [
            {k: v for k, v in e.items() if not (k in LATER_SETTINGS and v is None)} for e in protocol["evaluations"]
        ]
        return {"fixed": fixed, "protocol": protocol}


def load_spec(path: str | Path) -> SweepSpec:
    """Read and check a spec file; every value is checked, augment stacks canonicalized.

    Raises
    ------
    SpecError
        Unreadable file, unknown keys, bad values (the message starts with the file name).
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise SpecError(f"{path}: cannot read the sweep spec: {error}") from None
    try:
        return spec_from_dict(data, str(path))
    except ConfigError as error:
        raise SpecError(f"{path}: {error}") from None


def spec_from_dict(data: object, path: str | None = None) -> SweepSpec:
    """A :class:`SweepSpec` from a mapping like a spec file's (module docstring)."""
    values = checked_keys(data, SweepSpec, SpecError, "sweep spec", extra=())
    values.pop("path", None)
    for required in ("name", "fixed", "grids"):
        if required not in values:
            raise SpecError(f"sweep spec: missing {required!r}")
    if not isinstance(values["name"], str) or not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", values["name"]):
        raise SpecError(f"name: expected letters, digits, '-', '_' or '.', got {values['name']!r}")
    fixed = checked_keys(values["fixed"], FixedSettings, SpecError, "fixed")
    for required in ("scenes", "steps"):
        if required not in fixed:
            raise SpecError(f"fixed: missing {required!r} (the training scenes card or folder, and steps per trial)")
    if not isinstance(fixed["scenes"], str):
        raise SpecError(f"fixed.scenes: expected a dataset card name or a folder, got {fixed['scenes']!r}")
    fixed = FixedSettings(**fixed)
    protocol = dict(checked_keys(values.get("protocol", {}), Protocol, SpecError, "protocol"))
    evaluations = protocol.pop("evaluations", None) or {}
    if not isinstance(evaluations, Mapping):
        raise SpecError("protocol.evaluations: expected a mapping of name -> {task, scenes, split, ...}")
    protocol["evaluations"] = tuple(_evaluation(name, spec, fixed) for name, spec in evaluations.items())
    protocol = Protocol(**protocol)
    grids = values["grids"]
    if not isinstance(grids, list) or not grids:
        raise SpecError("grids: expected a non-empty list of grids (name and axis value lists)")
    spec = SweepSpec(
        name=values["name"],
        fixed=fixed,
        protocol=protocol,
        grids=tuple(_grid(grid, k, protocol) for k, grid in enumerate(grids)),
        resources=Resources(**checked_keys(values.get("resources", {}), Resources, SpecError, "resources")),
        estimate=Estimate(**checked_keys(values.get("estimate", {}), Estimate, SpecError, "estimate")),
        description=str(values.get("description", "") or "").strip(),
        path=path,
    )
    spec.trials()  # every grid's evaluations exist
    return spec


def _evaluation(name: object, data: object, fixed: FixedSettings) -> EvaluationSpec:
    values = dict(checked_keys(data or {}, EvaluationSpec, SpecError, f"evaluations.{name}"))
    if "name" in values:
        raise SpecError(f"evaluations.{name}: the key names the evaluation; drop its 'name'")
    values.setdefault("sim", fixed.sim)
    values.setdefault("pedestrian_model", fixed.pedestrian_model)
    values.setdefault("max_geodesic", fixed.max_geodesic)
    return EvaluationSpec(name=name, **values)


def _grid(data: object, index: int, protocol: Protocol) -> Grid:
    from policies.envs.tasks import TASKS

    where = f"grids[{index}]"
    values = dict(checked_keys(data, Grid, SpecError, where))
    if not isinstance(values.get("name"), str) or not values["name"]:
        raise SpecError(f"{where}.name: expected a name")
    where = f"grids[{values['name']}]"
    for axis in AXES:
        if axis in values:
            items = values[axis] if isinstance(values[axis], list) else [values[axis]]
            if not items:
                raise SpecError(f"{where}.{axis}: expected at least one value")
            values[axis] = tuple(items)
    grid = Grid(**values)
    for task in grid.task:
        if task not in TASKS:
            raise SpecError(f"{where}.task: unknown task {task!r}; valid tasks: {', '.join(TASKS)}")
        for pedestrians in grid.pedestrians:
            check_int(where, "pedestrians", pedestrians, 0, math.inf, SpecError)
            low = TASKS[task].default_pedestrians
            if pedestrians < low:
                raise SpecError(
                    f"{where}.pedestrians: {pedestrians} for {task}, whose episodes always hold {low} "
                    f"(its baseline is {low}, not {pedestrians})"
                )
    for k in grid.num_train_scenes:
        check_int(where, "num_train_scenes", k, 1, math.inf, SpecError)
    for seed in grid.seed:
        check_int(where, "seed", seed, 0, math.inf, SpecError)
    augments = tuple(_image_stack(f"{where}.augment", a) for a in grid.augment)
    if grid.evaluations is not None:
        if not isinstance(grid.evaluations, (list, tuple)):
            raise SpecError(f"{where}.evaluations: expected a list of names of protocol.evaluations")
        for name in grid.evaluations:
            protocol.evaluation(name)
    evaluations = None if grid.evaluations is None else tuple(grid.evaluations)
    return replace(grid, augment=augments, evaluations=evaluations)


def _image_stack(where: str, spec: object) -> str:
    """The canonical image augmentation stack of ``spec`` (SpecError for a bad one or one with ``dyn``)."""
    from augment import AugmentSpecError, parse_stack

    try:
        stack = parse_stack(spec)
    except AugmentSpecError as error:
        raise SpecError(f"{where}: {str(error).splitlines()[0]}") from None
    if stack.dynamic is not None:
        raise SpecError(f"{where}: {spec!r} holds 'dyn'; pedestrians are the 'pedestrians' axis")
    return str(stack)


def scenes_text(count: int, what: str = "scenes") -> str:
    """``"1 scene"``, ``"16 scenes"`` (``what`` e.g. "training scenes")."""
    return f"{count} {what[:-1] if count == 1 else what}"


def plain_data(value: object) -> object:
    """Dataclasses, tuples and mappings as plain YAML data."""
    if is_dataclass(value):
        return {k: plain_data(v) for k, v in asdict(value).items()}
    if isinstance(value, (list, tuple)):
        return [plain_data(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): plain_data(v) for k, v in value.items()}
    return value
