"""Settings dataclasses from plain mappings (YAML sections): the one check of their keys.

Every settings class of dynnav (``NavMeshSettings``, ``EpisodeSettings``, ``DepthSensorSettings``,
``CrowdSettings``, ``TaskSettings``, ``NavEnvConfig``, ``TrainConfig``, ...) is a dataclass whose
defaults come from the paper. Its ``from_dict`` calls :func:`checked_keys` first, so a typo in a YAML
file fails the same way everywhere, naming where, the bad keys and the valid ones::

    TaskSettings: unknown key(s) ['succes_radius']; valid keys: ['success_radius', ...]
    TrainConfig.ppo: unknown key(s) ['clip']; valid keys: ['clip_param', ...]

(scenekit is the bottom of the package graph, so crowd and policies use it from here.)
"""
from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import fields

__all__ = ["checked_keys"]


def checked_keys(values: object, cls: type, error: type[Exception], where: str | None = None,
                 extra: Collection[str] = ()) -> dict:  # fmt: skip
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
