"""scenekit.settings: the key check (checked_keys) and the range checks (check_int, check_real, check_choice)."""

import math
from dataclasses import dataclass

import numpy as np
import pytest

from scenekit.settings import check_choice, check_int, check_real, checked_keys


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
