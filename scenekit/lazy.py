"""Names a package exports without importing their modules until first use (PEP 562).

A package ``__init__`` that would otherwise pull in a heavy dependency (open3d, pybullet, torch)
maps each name to the module defining it and sets ``__getattr__ = lazy_exports(__name__, table)``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping

__all__ = ["lazy_exports"]


def lazy_exports(package: str, table: Mapping[str, str]) -> Callable[[str], object]:
    """A module ``__getattr__`` for ``package``: ``name`` -> ``getattr(import_module(table[name]), name)``."""

    def __getattr__(name: str):
        if name in table:
            return getattr(importlib.import_module(table[name]), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    return __getattr__
