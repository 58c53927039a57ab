"""Settings dataclasses from plain mappings (YAML sections): the one check of their keys and ranges.

Every settings class of dynnav (``NavMeshSettings``, ``EpisodeSettings``, ``DepthSensorSettings``,
``CrowdSettings``, ``TaskSettings``, ``NavEnvConfig``, ``TrainConfig``, ...) is a dataclass whose
defaults come from the paper. Its ``from_dict`` calls :func:`checked_keys` first, so a typo in a YAML
file fails the same way everywhere, naming where, the bad keys and the valid ones::

    TaskSettings: unknown key(s) ['succes_radius']; valid keys: ['success_radius', ...]
    TrainConfig.ppo: unknown key(s) ['clip']; valid keys: ['clip_param', ...]

Field values are checked with :func:`check_int`, :func:`check_real` and :func:`check_choice`, so a
bad value fails the same way everywhere: ``RobotSpec.radius: expected a number in (0, 5], got -1``.
A settings file that cannot be read is named in one line by :func:`yaml_read_problem`.

(scenekit is the bottom of the package graph, so crowd and policies use it from here.)
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from dataclasses import fields

import numpy as np

__all__ = ["check_choice", "check_int", "check_numbers", "check_real", "checked_keys", "yaml_read_problem"]


def checked_keys(
    values: object, cls: type, error: type[Exception], where: str | None = None, extra: Collection[str] = ()
) -> dict:
    """``dict(values)`` if ``values`` is a mapping whose keys are all fields of dataclass ``cls``.

    Parameters
    ----------
    values : the mapping to check (e.g. a YAML section).
    cls : the settings dataclass it is meant for.
    error : exception type to raise (the calling package's own, e.g. ``NavMeshError``).
    where : how messages name the place, default ``cls.__name__`` (nested: ``"TrainConfig.ppo"``).
    extra : keys accepted besides the fields (e.g. ``"preset"``).

    Raises
    ------
    error
        ``values`` is not a mapping, or has keys that are neither fields nor ``extra``.
    """
    where = cls.__name__ if where is None else where
    if not isinstance(values, Mapping):
        raise error(f"{where}: expected a mapping of {cls.__name__} fields, got {type(values).__name__}")
    valid = [*(item.name for item in fields(cls)), *extra]
    unknown = sorted(str(key) for key in values if key not in valid)
    if unknown:
        raise error(f"{where}: unknown key(s) {unknown}; valid keys: {valid}")
    return dict(values)


def check_int(owner: str, name: str, value: object, low: int, high: int | float, error: type[Exception]) -> int:
    """``int(value)`` if ``value`` is an integer (not a bool) in ``[low, high]`` (``high = math.inf``: no bound).

    Raises ``error("OWNER.NAME: expected an int in [LOW, HIGH], got VALUE")`` otherwise.
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= value <= high:
        raise error(f"{owner}.{name}: expected an int in [{low}, {high}], got {value!r}")
    return int(value)


def check_real(
    owner: str,
    name: str,
    value: object,
    low: float,
    high: float,
    error: type[Exception],
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """``float(value)`` if ``value`` is a finite number (not a bool) in the interval from low to high.

    ``low_open`` / ``high_open`` exclude the ends. Raises ``error("OWNER.NAME: expected a number
    in (LOW, HIGH], got VALUE")`` otherwise (NaN and inf included).
    """
    ok = not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))
    ok = ok and math.isfinite(value)
    ok = ok and (value > low if low_open else value >= low) and (value < high if high_open else value <= high)
    if not ok:
        interval = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
        raise error(f"{owner}.{name}: expected a number in {interval}, got {value!r}")
    return float(value)


def check_choice(owner: str, name: str, value: object, choices: Collection, error: type[Exception]) -> object:
    """``value`` if it is one of ``choices``; else ``error("OWNER.NAME: expected one of [...], got VALUE")``."""
    if value not in choices:
        raise error(f"{owner}.{name}: expected one of {list(choices)}, got {value!r}")
    return value


def check_numbers(where: str, name: str, value: object, expected: str, error: type[Exception]) -> np.ndarray:
    """``np.asarray(value)`` if it is an array of ints or floats (any shape; bools, strings, objects and ragged
    nests are not); else ``error("WHERE: NAME must be EXPECTED, got TYPE (why)")``, not numpy's own error.

    The one numeric-array check of scenekit's public arrays (``Scene.from_arrays`` raises SceneError,
    the ``NavMesh`` queries NavMeshError).
    """
    try:
        array = np.asarray(value)
        if array.dtype == object or array.dtype.kind not in "iuf":
            raise TypeError(f"dtype {array.dtype}")
    except (TypeError, ValueError) as exc:
        raise error(f"{where}: {name} must be {expected}, got {type(value).__name__} ({exc})") from None
    return array


def yaml_read_problem(error: Exception) -> str:
    """One line on why a YAML file could not be read (PyYAML's own message spans several lines).

    ``error`` is what reading and ``yaml.safe_load`` raised: OSError, UnicodeDecodeError or a YAMLError.
    The policies run configs and the dataset cards both say it so: ``not a text file (byte 0 is no
    UTF-8)``, ``bad YAML: expected ',' or ']', but got ':' at line 2, column 6``.
    """
    import yaml

    if isinstance(error, UnicodeDecodeError):
        return f"not a text file (byte {error.start} is no UTF-8)"
    mark, problem = getattr(error, "problem_mark", None), getattr(error, "problem", None)
    if problem and mark is not None:
        return f"bad YAML: {problem} at line {mark.line + 1}, column {mark.column + 1}"
    if isinstance(error, yaml.YAMLError):
        return f"bad YAML: {' '.join(str(error).split())}"
    return " ".join(str(error).split())
