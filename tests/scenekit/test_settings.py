"""scenekit.settings: the key check (checked_keys), the range checks (check_int, check_real, check_choice) and
the numeric-array check (check_numbers) and the one-line reason a YAML file cannot be read (yaml_read_problem)."""

import math
from dataclasses import dataclass

import numpy as np
import pytest
import yaml

from scenekit.settings import check_choice, check_int, check_numbers, check_real, checked_keys, yaml_read_problem


class SettingsError(ValueError):
    pass


@dataclass
class Example:
    radius: float = 0.2
    steps: int = 500


def test_known_keys_pass_as_a_new_dict():
    values = {"radius": 0.3}
    out = checked_keys(values, Example, SettingsError)
    assert out == values and out is not values
    assert checked_keys({}, Example, SettingsError) == {}
    assert checked_keys({"preset": "x", "steps": 3}, Example, SettingsError, extra=("preset",)) == {
        "preset": "x",
        "steps": 3,
    }


def test_unknown_keys_raise_the_callers_error_naming_them_and_the_valid_keys():
    with pytest.raises(SettingsError) as error:
        checked_keys({"radius": 1.0, "stpes": 3, "colour": 1}, Example, SettingsError)
    assert str(error.value) == "Example: unknown key(s) ['colour', 'stpes']; valid keys: ['radius', 'steps']"
    with pytest.raises(
        SettingsError,
        match=r"^Config\.task: unknown key\(s\) \['preset'\]; "
        r"valid keys: \['radius', 'steps', 'resolved'\]$",
    ):
        checked_keys({"preset": 1}, Example, SettingsError, where="Config.task", extra=("resolved",))
    with pytest.raises(SettingsError, match=r"unknown key\(s\) \['1'\]"):  # non-string YAML keys too
        checked_keys({1: 2}, Example, SettingsError)


def test_a_non_mapping_is_refused():
    for bad in ([("radius", 1.0)], "radius: 1", None, 3):
        with pytest.raises(SettingsError, match="^Example: expected a mapping of Example fields, got "):
            checked_keys(bad, Example, SettingsError)


# ----- range checks (check_int / check_real / check_choice)
class Bad(ValueError):
    pass


def test_check_int_takes_ints_in_range_and_names_owner_field_range_and_value():
    assert check_int("Owner", "count", np.int64(3), 0, 5, Bad) == 3
    for value in (-1, 6, 2.0, True, "3", None):
        with pytest.raises(Bad, match=r"^Owner\.count: expected an int in \[0, 5\], got "):
            check_int("Owner", "count", value, 0, 5, Bad)


def test_check_real_honours_open_ends_and_refuses_nan_inf_and_bools():
    assert check_real("Owner", "size", 5, 0, 5, Bad, low_open=True) == 5.0
    assert isinstance(check_real("Owner", "size", 1, 0, 5, Bad), float)
    with pytest.raises(Bad, match=r"Owner\.size: expected a number in \(0, 5\], got 0"):
        check_real("Owner", "size", 0, 0, 5, Bad, low_open=True)
    with pytest.raises(Bad, match=r"\[0, 1\), got 1"):
        check_real("Owner", "size", 1.0, 0, 1, Bad, high_open=True)
    for value in (math.nan, math.inf, True, "1"):
        with pytest.raises(Bad, match="Owner.size"):
            check_real("Owner", "size", value, 0, 5, Bad)


def test_check_choice_lists_the_valid_choices():
    assert check_choice("Owner", "mode", "a", ("a", "b"), Bad) == "a"
    with pytest.raises(Bad, match=r"Owner\.mode: expected one of \['a', 'b'\], got 'c'"):
        check_choice("Owner", "mode", "c", ("a", "b"), Bad)


def test_check_numbers_passes_int_and_float_arrays_and_raises_the_callers_error_for_the_rest():
    assert check_numbers("f", "xs", [1, 2], "numbers", SettingsError).dtype.kind == "i"
    assert check_numbers("f", "xs", np.zeros((2, 3), np.float32), "numbers", SettingsError).shape == (2, 3)
    for bad, why in ((None, "dtype object"), (["a"], "dtype <U1"), ([True], "dtype bool"), ([[1], [1, 2]], "")):
        with pytest.raises(
            SettingsError, match=rf"^f: xs must be an \(n, 3\) array, got {type(bad).__name__} \(.*{why}"
        ):
            check_numbers("f", "xs", bad, "an (n, 3) array", SettingsError)


def test_scenes_and_navmeshes_share_the_numeric_array_check(monkeypatch):
    import scenekit.navmesh.mesh
    import scenekit.scene
    from scenekit.navmesh import NavMeshError, NavMeshSettings, build_navmesh
    from scenekit.scene import Scene, SceneError
    from tests.meshes import box, room_boxes, scene_of

    calls = []

    def spy(where, name, value, expected, error):
        calls.append(error)
        return check_numbers(where, name, value, expected, error)

    monkeypatch.setattr(scenekit.scene, "check_numbers", spy)
    monkeypatch.setattr(scenekit.navmesh.mesh, "check_numbers", spy)
    with pytest.raises(SceneError, match=r"<arrays box>: vertices must be an \(n, 3\) array of numbers"):
        Scene.from_arrays("not numbers", [[0, 1, 2]], name="box")
    assert calls == [SceneError]
    navmesh = build_navmesh(scene_of(*(box(b[:3], b[3:]) for b in room_boxes(3.0, 3.0))), NavMeshSettings())
    calls.clear()
    with pytest.raises(NavMeshError, match=r"world_to_cell: points must be numbers \(meters\), got NoneType"):
        navmesh.world_to_cell(None)
    assert calls == [NavMeshError]


@pytest.mark.parametrize(
    "data, problem",
    [
        (b"\x89PNG\r\n\x1a\n\xb3\xff", "not a text file (byte 0 is no UTF-8)"),
        (b"a: 1\nb: [1, 2\n", "bad YAML: expected ',' or ']', but got '<stream end>' at line 3, column 1"),
        (b"name: tiny\x00\n", "bad YAML: unacceptable character #x0000: special characters are not allowed"),
    ],
)
def test_yaml_read_problem_says_in_one_line_why_a_file_is_no_yaml(tmp_path, data, problem):
    (tmp_path / "f.yaml").write_bytes(data)
    with pytest.raises((UnicodeDecodeError, yaml.YAMLError)) as raised:
        yaml.safe_load((tmp_path / "f.yaml").read_text())
    line = yaml_read_problem(raised.value)
    assert line.startswith(problem) and "\n" not in line, line


def test_yaml_read_problem_of_a_missing_file_is_the_os_error_in_one_line(tmp_path):
    with pytest.raises(OSError) as raised:
        (tmp_path / "none.yaml").read_text()
    assert yaml_read_problem(raised.value) == f"[Errno 2] No such file or directory: '{tmp_path / 'none.yaml'}'"
