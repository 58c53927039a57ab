"""Dataset cards: the shipped cards, validation errors, splits, materialize."""

import textwrap

import numpy as np
import pytest

from scenekit.procgen.dataset_card import CARDS_DIR, DatasetCard, DatasetCardError, card_from_dict, load_card, partition
from scenekit.scene import load_scene

TINY = """\
name: tiny
description: two cad scenes
style: cad
seed: 5
count: 3
recipe:
  settings: {footprint_area_m2: [45, 50]}
splits:
  train: [apt_000, apt_001]
  val: [apt_002]
"""


def write(tmp_path, text, name="card.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_procgen_scan_is_split_like_gibson_4plus():
    card = load_card(CARDS_DIR / "procgen-scan.yaml")
    assert (card.style, card.count) == ("scan", 86)
    train, val = set(card.scene_ids("train")), set(card.scene_ids("val"))
    val1, val2 = set(card.scene_ids("val1")), set(card.scene_ids("val2"))
    assert (len(train), len(val), len(val1), len(val2)) == (72, 14, 7, 7)
    assert not train & val and not val1 & val2
    assert val1 | val2 == val
    assert train | val == set(card.scene_ids())


def test_procgen_scan_splits_are_the_documented_random_draw():
    card = load_card("procgen-scan")
    drawn = partition(card.scene_ids(), {"train": 72, "val1": 7, "val2": 7}, seed=4)
    for name in ("train", "val1", "val2"):
        assert list(card.scene_ids(name)) == drawn[name]
    assert list(card.scene_ids("val")) == sorted(drawn["val1"] + drawn["val2"])


def test_procgen_cad_holds_eight_test_scenes_also_used_for_training():
    card = load_card("procgen-cad")
    assert (card.style, card.count) == ("cad", 8)
    assert card.scene_ids("test") == card.scene_ids("train") == card.scene_ids()


def test_procgen_mini_is_tiny_and_small():
    card = load_card("procgen-mini")
    assert card.style == "scan"
    assert [len(card.scene_ids(s)) for s in ("train", "val1", "val2")] == [4, 1, 1]
    low, high = card.settings.footprint_area_m2
    assert high <= 50.0
    scene = card.scene("apt_000")
    assert low <= scene.stats["footprint_m2"] <= high


def test_a_card_reads_back_its_fields(tmp_path):
    card = load_card(write(tmp_path, TINY))
    assert isinstance(card, DatasetCard)
    assert (card.name, card.description, card.style, card.seed, card.count) == ("tiny", "two cad scenes", "cad", 5, 3)
    assert card.recipe.target_triangles is None
    assert card.settings.footprint_area_m2 == (45.0, 50.0)
    assert card.settings.furniture_per_m2 == 0.18  # the cad preset elsewhere
    assert card.scene_ids() == ("apt_000", "apt_001", "apt_002")
    assert card.split("val").scene_ids == ("apt_002",)
    with pytest.raises(Exception):
        card.seed = 6  # frozen


@pytest.mark.parametrize(
    "change, message",
    [
        ({"colour": "red"}, "unknown key.* colour.* valid: name"),
        ({"seed": None, "drop": "seed"}, "missing key.* seed"),
        ({"style": "photoreal"}, "unknown apartment style 'photoreal'; valid styles: scan, cad"),
        ({"seed": -2}, "seed must be an int >= 0"),
        ({"count": 0}, r"count must be an int in \[1, 100000\], got 0"),
        ({"count": 10**11}, r"count must be an int in \[1, 100000\], got 100000000000"),  # not listed whole
        ({"name": "a b"}, "name must be a word"),
        ({"recipe": {"target": 5}}, "unknown recipe key.* target.* valid: target_triangles"),
        ({"recipe": {"target_triangles": 0}}, "target_triangles must be an int >= 1"),
        ({"recipe": {"settings": {"walls": 3}}}, "recipe.settings: unknown apartment setting.* walls"),
        ({"recipe": {"settings": {"wall_height_m": [2, 9]}}}, "recipe.settings: .*wall_height_m"),
        ({"splits": {"training": ["apt_000"]}}, "unknown split name.* training.* valid: train, val"),
        ({"splits": {"train": ["apt_003"]}}, "split train: scene id.* apt_003 not in the dataset"),
        ({"splits": {"train": ["apt_000", "apt_000"]}}, "apt_000 listed twice"),
        ({"splits": {"train": []}}, "split train must be a non-empty list"),
        (
            {"splits": {"val": ["apt_001", "apt_002"], "val1": ["apt_001"], "val2": ["apt_001"]}},
            "val1 and val2 share apt_001",
        ),
        ({"splits": {"val": ["apt_001"], "val1": ["apt_002"]}}, "val1 holds apt_002, which are not"),
        (
            {"splits": {"train": ["apt_000", "apt_001", "apt_002"], "val": ["apt_002", "apt_001"]}},
            r"splits train and val share apt_001, apt_002 \(.*only test may repeat train\)",
        ),
        (
            {"splits": {"train": ["apt_000", "apt_001"], "val1": ["apt_001"]}},
            "splits train and val1 share apt_001",
        ),
        (
            {"splits": {"train": ["apt_000"], "val2": ["apt_001"], "test": ["apt_001", "apt_002"]}},
            "splits val2 and test share apt_001",
        ),
    ],
)
def test_bad_cards_raise_an_error_naming_the_file_and_the_problem(tmp_path, change, message):
    import yaml

    data = yaml.safe_load(TINY)
    drop = change.pop("drop", None)
    data.update(change)
    if drop:
        del data[drop]
    path = write(tmp_path, yaml.safe_dump(data), name="bad-card.yaml")
    with pytest.raises(DatasetCardError, match=message) as info:
        load_card(path)
    assert str(path) in str(info.value)


def test_test_may_repeat_train_but_no_other_splits_overlap(tmp_path):
    # procgen-cad's challenge setting: the 8 test scenes are also the training scenes
    card = card_from_dict(
        {"name": "c", "style": "cad", "seed": 1, "count": 2, "splits": {"train": ["apt_000"], "test": ["apt_000"]}}
    )
    assert card.scene_ids("train") == card.scene_ids("test") == ("apt_000",)


def test_unreadable_cards_raise_card_errors(tmp_path):
    with pytest.raises(DatasetCardError, match="cannot read the card: bad YAML"):
        load_card(write(tmp_path, "name: [unclosed\n"))
    with pytest.raises(DatasetCardError, match="must be a mapping"):
        load_card(write(tmp_path, "- a list\n"))
    with pytest.raises(DatasetCardError, match="no such card file .*procgen-mini"):
        load_card(tmp_path / "missing.yaml")


@pytest.mark.parametrize(
    "content, message",
    [
        (b"\x89PNG\r\n\x1a\n\xb3\xff", "cannot read the card: not a text file (byte 0 is no UTF-8)"),
        (
            b"name: [tiny\nstyle: cad\n",
            "cannot read the card: bad YAML: expected ',' or ']', but got ':' at line 2, column 6",
        ),
        (b"name: tiny\x00\n", "cannot read the card: bad YAML: unacceptable character #x0000"),
        (
            b"name:\ttiny\n",
            "cannot read the card: bad YAML: found character '\\t' that cannot start any token at line 1",
        ),
    ],
    ids=["binary", "unclosed-list", "nul-byte", "tab"],
)
def test_a_binary_or_bad_yaml_card_is_one_line_naming_the_file_and_the_problem(tmp_path, content, message):
    path = tmp_path / "card.yaml"
    path.write_bytes(content)
    with pytest.raises(DatasetCardError) as info:
        load_card(path)
    assert str(info.value).startswith(f"{path}: {message}") and "\n" not in str(info.value), str(info.value)


def test_an_unknown_split_lists_the_card_splits(tmp_path):
    card = load_card(write(tmp_path, TINY))
    with pytest.raises(DatasetCardError, match="no split 'test'; this card has train, val"):
        card.scene_ids("test")
    with pytest.raises(DatasetCardError, match="no scene 'apt_009'"):
        card.scene("apt_009")


def test_materialize_generates_missing_scenes_only(tmp_path):
    card = load_card(write(tmp_path, TINY))
    out = tmp_path / "scenes"
    paths = card.materialize(out, progress=False)
    assert sorted(paths) == ["apt_000", "apt_001", "apt_002"]
    assert all(p.is_file() and p.parent == out for p in paths.values())
    stamps = {sid: p.stat().st_mtime_ns for sid, p in paths.items()}
    again = card.materialize(out, progress=False)
    assert again == paths
    assert {sid: p.stat().st_mtime_ns for sid, p in again.items()} == stamps  # reused
    paths["apt_001"].unlink()
    card.materialize(out, progress=False)
    assert paths["apt_001"].is_file()
    for sid in ("apt_000", "apt_002"):
        assert paths[sid].stat().st_mtime_ns == stamps[sid]


def test_materialized_scenes_are_the_card_scenes(tmp_path):
    card = load_card(write(tmp_path, TINY))
    path = card.split("val").materialize(tmp_path / "val", progress=False)["apt_002"]
    assert sorted(p.name for p in (tmp_path / "val").glob("*.glb")) == ["apt_002.glb"]
    loaded, made = load_scene(path), card.scene("apt_002")
    assert loaded.triangle_count == made.triangle_count
    np.testing.assert_allclose(loaded.bounds, made.bounds, atol=1e-5)


def test_materialize_refuses_a_folder_of_another_recipe(tmp_path):
    card = load_card(write(tmp_path, TINY))
    card.split("val").materialize(tmp_path / "out", progress=False)
    other = load_card(write(tmp_path, TINY.replace("seed: 5", "seed: 6"), name="other.yaml"))
    with pytest.raises(DatasetCardError, match="other.yaml: .*another recipe .*seed"):
        other.split("val").materialize(tmp_path / "out", progress=False)


def test_card_from_dict_validates_without_a_file():
    with pytest.raises(DatasetCardError, match="<card>: missing key"):
        card_from_dict({"name": "x"})
