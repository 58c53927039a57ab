"""scenekit.settings.checked_keys: the key check every settings class's from_dict uses."""

from dataclasses import dataclass

import pytest

from scenekit.settings import checked_keys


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
