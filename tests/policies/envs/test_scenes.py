"""policies.envs.scenes.resolve_scenes on folders of meshes: split sub-folders, a folder used whole (warned),
two meshes of one scene name (refused, both named)."""

from __future__ import annotations

import warnings

import pytest

from policies.cli import _one_line_warning
from policies.envs.scenes import resolve_scenes
from policies.errors import ConfigError
from tests.meshes import room_boxes, write_boxes


def write_room(path, width: float) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_boxes(path, room_boxes(width, 4.0))


def test_a_folder_without_split_folders_is_used_whole_with_a_one_line_warning(tmp_path):
    for name, width in (("flat", 5.0), ("loft", 6.0)):
        write_room(tmp_path / "scans" / f"{name}.ply", width)
    with pytest.warns(UserWarning, match=r"scans: no split sub-folders .*all its 2 scenes are used for split 'val1'"):
        scenes = resolve_scenes(str(tmp_path / "scans"), "val1", tmp_path / "data")
    assert scenes.scene_ids == ("flat", "loft")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        resolve_scenes(str(tmp_path / "scans"), "train", tmp_path / "data")
    line = _one_line_warning(caught[0].message, caught[0].category, caught[0].filename, caught[0].lineno)
    assert line.startswith("policies: warning: scenes folder ") and line.count("\n") == 1, line


def test_split_folders_are_used_without_a_warning(tmp_path):
    write_room(tmp_path / "scans" / "train" / "flat.ply", 5.0)
    write_room(tmp_path / "scans" / "val1" / "loft.ply", 6.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert resolve_scenes(str(tmp_path / "scans"), "val1", tmp_path / "data").scene_ids == ("loft",)


def test_two_meshes_of_one_name_in_a_folder_are_refused_naming_both(tmp_path):
    write_room(tmp_path / "scans" / "train" / "apt.ply", 5.0)
    write_room(tmp_path / "scans" / "train" / "apt.stl", 4.0)
    with pytest.raises(
        ConfigError, match=r"train/apt.ply: scene name 'apt' is also that of apt.stl in the same folder"
    ):
        resolve_scenes(str(tmp_path / "scans"), "train", tmp_path / "data")


def test_two_meshes_of_one_name_in_different_folders_are_refused_naming_both(tmp_path):
    write_room(tmp_path / "scans" / "Adrian" / "mesh.ply", 5.0)
    write_room(tmp_path / "scans" / "Bolton" / "mesh.ply", 4.0)
    with pytest.raises(ConfigError) as raised:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # no split folders
            resolve_scenes(str(tmp_path / "scans"), "train", tmp_path / "data")
    message = str(raised.value)
    assert "Adrian/mesh.ply" in message and "Bolton/mesh.ply" in message and "scene name 'mesh'" in message, message
    assert "\n" not in message
