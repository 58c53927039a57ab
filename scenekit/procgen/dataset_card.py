"""Dataset cards: YAML files in ``datasets/`` that define a procedural scene dataset.

A card names a style, a seed, a scene count, the recipe passed to
:func:`scenekit.procgen.generate_apartment` and the splits (lists of scene ids
``apt_000``, ``apt_001``, ...). Scene ``i`` is ``generate_apartment(style,
procgen_scene_seed(seed, i), recipe.target_triangles, settings)``, so a card is a few
lines of YAML and its scenes are made on demand by :meth:`DatasetCard.materialize`.
See ``datasets/README.md`` for the format::

    name: procgen-mini
    description: Six small scan-style apartments for the demo and tests.
    style: scan            # scan | cad
    seed: 2
    count: 6
    recipe:                # optional
      target_triangles: null
      settings: {footprint_area_m2: [40, 50]}   # ApartmentSettings fields
    splits:                # train | val | val1 | val2 | test
      train: [apt_000, apt_001, apt_002, apt_003]
      val1: [apt_004]
      val2: [apt_005]
"""

from __future__ import annotations

import re
import types
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from scenekit.procgen.generator import (
    ApartmentSettings,
    ProcgenError,
    apartment_settings,
    generate_apartment,
    generate_dataset,
    scene_id,
)
from scenekit.scene import Scene
from scenekit.seeding import dataset_split_rng, procgen_scene_seed
from scenekit.settings import yaml_read_problem

SPLIT_NAMES = ("train", "val", "val1", "val2", "test")
#: Split pairs that must not share a scene: a scene trained on cannot validate, nor choose the checkpoint
#: reported on test. train and test may overlap (procgen-cad's challenge setting trains on its test scenes).
DISJOINT_SPLITS = (
    ("train", "val"),
    ("train", "val1"),
    ("train", "val2"),
    ("val1", "val2"),
    ("val", "test"),
    ("val1", "test"),
    ("val2", "test"),
)
#: The most scenes a card may hold (its scene ids are listed whole when it is checked).
MAX_COUNT = 100_000
REQUIRED_KEYS = ("name", "style", "seed", "count", "splits")
OPTIONAL_KEYS = ("description", "recipe")
RECIPE_KEYS = ("target_triangles", "settings")
#: The cards shipped with dynnav (``datasets/`` at the repository root).
CARDS_DIR = Path(__file__).resolve().parents[2] / "datasets"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


class DatasetCardError(ValueError):
    """A dataset card is invalid or cannot be used; the message names the file."""


@dataclass(frozen=True)
class Recipe:
    """What every scene of a card is generated with.

    Attributes
    ----------
    target_triangles : int or None
        Passed to ``generate_apartment`` (None: the style's cell size).
    settings : Mapping[str, object]
        :class:`~scenekit.procgen.ApartmentSettings` fields that replace the style preset.
    """

    target_triangles: int | None = None
    settings: Mapping[str, object] = field(default_factory=lambda: types.MappingProxyType({}))


@dataclass(frozen=True)
class DatasetSplit:
    """The scenes of one split of a card."""

    card: "DatasetCard"
    name: str
    scene_ids: tuple[str, ...]

    def materialize(self, out_dir: str | Path, progress: bool = True) -> dict[str, Path]:
        """Generate this split's missing scenes in ``out_dir``; scene id -> .glb path."""
        return self.card._materialize(self.scene_ids, out_dir, progress)


@dataclass(frozen=True)
class DatasetCard:
    """A validated dataset card (see :func:`load_card`).

    Attributes
    ----------
    name, description : str
    style : str
        "scan" or "cad".
    seed : int
        Dataset seed; scene ``i`` uses ``scenekit.seeding.procgen_scene_seed(seed, i)``.
    count : int
        Scenes ``apt_000`` .. ``apt_{count-1}``.
    recipe : Recipe
    splits : Mapping[str, tuple[str, ...]]
        Split name (one of :data:`SPLIT_NAMES`) -> scene ids.
    path : Path or None
        The card file.
    """

    name: str
    description: str
    style: str
    seed: int
    count: int
    recipe: Recipe
    splits: Mapping[str, tuple[str, ...]]
    path: Path | None = None

    @property
    def settings(self) -> ApartmentSettings:
        """The style preset with the recipe's settings applied."""
        return apartment_settings(self.style, self.recipe.settings)

    def scene_ids(self, split: str | None = None) -> tuple[str, ...]:
        """All scene ids (``split`` None) or those of one split."""
        if split is None:
            return tuple(scene_id(i) for i in range(self.count))
        return self.split(split).scene_ids

    def split(self, split_name: str) -> DatasetSplit:
        """One split; an unknown name raises :class:`DatasetCardError` listing the card's splits."""
        if split_name not in self.splits:
            raise DatasetCardError(f"{self._label()}: no split {split_name!r}; this card has {', '.join(self.splits)}")
        return DatasetSplit(self, split_name, self.splits[split_name])

    def scene(self, scene_id_: str) -> Scene:
        """Generate one scene in memory (no file)."""
        index = self._index(scene_id_)
        return generate_apartment(
            self.style,
            procgen_scene_seed(self.seed, index),
            self.recipe.target_triangles,
            self.settings,
            name=scene_id_,
        )

    def materialize(self, out_dir: str | Path, progress: bool = True) -> dict[str, Path]:
        """Generate the missing scenes of the card in ``out_dir`` (existing files are reused).

        Returns
        -------
        dict
            Scene id -> path of its .glb, for every scene of the card.

        Raises
        ------
        DatasetCardError
            ``out_dir`` holds scenes of another recipe (``procgen.json`` differs).
        """
        return self._materialize(self.scene_ids(), out_dir, progress)

    def _materialize(self, ids: Sequence[str], out_dir, progress: bool) -> dict[str, Path]:
        try:
            paths = generate_dataset(
                self.style,
                self.count,
                self.seed,
                out_dir,
                progress,
                self.recipe.target_triangles,
                self.settings,
                scene_ids=ids,
                reuse_existing=True,
            )
        except ProcgenError as exc:
            raise DatasetCardError(f"{self._label()}: {exc}") from None
        return {path.stem: path for path in paths}

    def _index(self, scene_id_: str) -> int:
        ids = self.scene_ids()
        if scene_id_ not in ids:
            raise DatasetCardError(f"{self._label()}: no scene {scene_id_!r} (apt_000..{ids[-1]})")
        return ids.index(scene_id_)

    def _label(self) -> str:
        return str(self.path) if self.path is not None else f"<card {self.name}>"


def load_card(path: str | Path) -> DatasetCard:
    """Read and validate a card file.

    Parameters
    ----------
    path : str or Path
        A .yaml file, or the name of a card in :data:`CARDS_DIR` ("procgen-mini").

    Raises
    ------
    DatasetCardError
        Missing file, a file that is no text or bad YAML (one line: the problem and where),
        unknown or missing keys, bad style/seed/count/recipe,
        unknown split names, scene ids not in the dataset, repeated ids, overlapping splits
        (:data:`DISJOINT_SPLITS`: train, val/val1/val2 and test; test may repeat train), or
        val1/val2 lying outside val. The message names the file and the shared scenes.
    """
    path = Path(path)
    if not path.exists() and path.suffix == "" and (CARDS_DIR / f"{path}.yaml").is_file():
        path = CARDS_DIR / f"{path}.yaml"
    if not path.is_file():
        shipped = sorted(p.stem for p in CARDS_DIR.glob("*.yaml"))
        raise DatasetCardError(f"{path}: no such card file (cards in {CARDS_DIR}: {', '.join(shipped) or 'none'})")
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise DatasetCardError(f"{path}: cannot read the card: {yaml_read_problem(exc)}") from None
    return card_from_dict(data, path)


def card_from_dict(data: object, path: Path | None = None) -> DatasetCard:
    """Validate a card already parsed from YAML (``path`` only labels errors)."""
    label = str(path) if path is not None else "<card>"

    def fail(problem: str):
        raise DatasetCardError(f"{label}: {problem}")

    if not isinstance(data, dict):
        fail(f"a card must be a mapping of keys, got {type(data).__name__}")
    unknown = sorted(set(data) - set(REQUIRED_KEYS) - set(OPTIONAL_KEYS), key=str)
    if unknown:
        fail(f"unknown key(s) {', '.join(map(str, unknown))}; valid: {', '.join(REQUIRED_KEYS + OPTIONAL_KEYS)}")
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        fail(f"missing key(s) {', '.join(missing)}")
    name, description = data["name"], data.get("description", "")
    if not isinstance(name, str) or not _NAME.match(name):
        fail(f"name must be a word of letters, digits, '-', '_' or '.', got {name!r}")
    if not isinstance(description, str):
        fail(f"description must be text, got {description!r}")
    style = data["style"]
    try:
        apartment_settings(style)
    except ProcgenError as exc:
        fail(str(exc))
    seed, count = data["seed"], data["count"]
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        fail(f"seed must be an int >= 0, got {seed!r}")
    if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= MAX_COUNT:
        fail(f"count must be an int in [1, {MAX_COUNT}], got {count!r}")
    recipe = _recipe(data.get("recipe") or {}, style, fail)
    splits = _splits(data["splits"], count, fail)
    return DatasetCard(name, description.strip(), style, seed, count, recipe, types.MappingProxyType(splits), path)


def _recipe(raw, style: str, fail) -> Recipe:
    if not isinstance(raw, dict):
        fail(f"recipe must be a mapping, got {raw!r}")
    unknown = sorted(set(raw) - set(RECIPE_KEYS), key=str)
    if unknown:
        fail(f"unknown recipe key(s) {', '.join(map(str, unknown))}; valid: {', '.join(RECIPE_KEYS)}")
    target = raw.get("target_triangles")
    if target is not None and (isinstance(target, bool) or not isinstance(target, int) or target < 1):
        fail(f"recipe.target_triangles must be an int >= 1 or null, got {target!r}")
    settings = raw.get("settings") or {}
    if not isinstance(settings, dict):
        fail(f"recipe.settings must be a mapping of ApartmentSettings fields, got {settings!r}")
    try:
        apartment_settings(style, settings)
    except (ProcgenError, TypeError) as exc:
        fail(f"recipe.settings: {exc}")
    return Recipe(target, types.MappingProxyType(dict(settings)))


def _splits(raw, count: int, fail) -> dict[str, tuple[str, ...]]:
    if not isinstance(raw, dict) or not raw:
        fail(f"splits must be a non-empty mapping of split name -> scene ids, got {raw!r}")
    unknown = sorted(set(raw) - set(SPLIT_NAMES), key=str)
    if unknown:
        fail(f"unknown split name(s) {', '.join(map(str, unknown))}; valid: {', '.join(SPLIT_NAMES)}")
    valid = {scene_id(i) for i in range(count)}
    splits = {}
    for name in SPLIT_NAMES:
        if name not in raw:
            continue
        ids = raw[name]
        if not isinstance(ids, list) or not ids or not all(isinstance(i, str) for i in ids):
            fail(f"split {name} must be a non-empty list of scene ids, got {ids!r}")
        outside = [i for i in ids if i not in valid]
        if outside:
            fail(
                f"split {name}: scene id(s) {', '.join(outside)} not in the dataset "
                f"(apt_000..{scene_id(count - 1)} for count {count})"
            )
        repeated = sorted({i for i in ids if ids.count(i) > 1})
        if repeated:
            fail(f"split {name}: scene id(s) {', '.join(repeated)} listed twice")
        splits[name] = tuple(ids)
    for first, second in DISJOINT_SPLITS:
        if first in splits and second in splits:
            both = sorted(set(splits[first]) & set(splits[second]))
            if both:
                fail(
                    f"splits {first} and {second} share {', '.join(both)} "
                    "(train, val/val1/val2 and test must not overlap; only test may repeat train)"
                )
    for name in ("val1", "val2"):
        if name in splits and "val" in splits and not set(splits[name]) <= set(splits["val"]):
            extra = sorted(set(splits[name]) - set(splits["val"]))
            fail(f"split {name} holds {', '.join(extra)}, which are not in split val")
    return splits


def partition(scene_ids: Sequence[str], sizes: Mapping[str, int], seed: int) -> dict[str, list[str]]:
    """Disjoint random splits (without replacement) of the given sizes, each sorted.

    How the shipped cards' splits were drawn, e.g. Gibson-4+'s
    ``partition(ids, {"train": 72, "val1": 7, "val2": 7}, seed)`` with val = val1 + val2.
    """
    if sum(sizes.values()) > len(scene_ids):
        raise DatasetCardError(f"split sizes {dict(sizes)} exceed the {len(scene_ids)} scenes")
    order = dataset_split_rng(seed).permutation(len(scene_ids))
    out, start = {}, 0
    for name, size in sizes.items():
        out[name] = sorted(scene_ids[i] for i in order[start : start + size])
        start += size
    return out
