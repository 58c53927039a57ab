"""bench/mutation.py's direct check of mutmut's survivors: a ``mutmut show`` diff applied to the source text."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location("mutation_bench", Path(__file__).parents[2] / "bench" / "mutation.py")
mutation = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = mutation  # its dataclasses look their module up
_spec.loader.exec_module(mutation)

SOURCE = """class Settings:
    @staticmethod
    def build(cfg):
        coef = 0.5 * cfg.get("coef", 1.0)

        return coef


def free(x):
    return x + 1
"""

METHOD_DIFF = """# mutant: survived
--- pkg/settings.py
+++ pkg/settings.py
@@ -1,4 +1,4 @@
 def build(cfg):
-    coef = 0.5 * cfg.get("coef", 1.0)
+    coef = 0.5 / cfg.get("coef", 1.0)

     return coef
"""


def test_a_methods_dedented_hunk_is_placed_at_the_methods_indentation():
    mutated = mutation.apply_diff(SOURCE, METHOD_DIFF)
    assert mutated == SOURCE.replace('0.5 * cfg.get("coef"', '0.5 / cfg.get("coef"')


def test_a_function_hunk_is_placed_as_it_is():
    diff = "--- pkg/settings.py\n+++ pkg/settings.py\n@@ -1,2 +1,2 @@\n"
    diff += " def free(x):\n-    return x + 1\n+    return x - 1\n"
    assert mutation.apply_diff(SOURCE, diff) == SOURCE.replace("x + 1", "x - 1")


@pytest.mark.parametrize(
    "diff",
    [
        "--- a.py\n+++ a.py\n@@ -1 +1 @@\n-    return y + 1\n+    return y - 1\n",  # nowhere
        "--- a.py\n+++ a.py\n@@ -1 +1 @@\n-        return\n+        pass\n",  # ambiguous: not one place
        "# no hunks at all\n",
    ],
    ids=["nowhere", "ambiguous", "no-hunk"],
)
def test_a_hunk_that_fits_no_single_place_gives_none(diff):
    source = SOURCE + "\ndef other():\n    if True:\n        return\n    else:\n        return\n"
    assert mutation.apply_diff(source, diff) is None
