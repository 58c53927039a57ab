"""Shared fixtures: where the real test meshes live; the hypothesis profile of the property tests."""

from pathlib import Path

import pytest
from hypothesis import settings

REPO = Path(__file__).resolve().parents[1]
SHARED_SCENES = REPO.parent / "shared" / "scenes"


@pytest.fixture(scope="session")
def shared_scenes() -> Path:
    """The folder of real meshes made by others (../shared/scenes, read only)."""
    if not SHARED_SCENES.is_dir():
        raise RuntimeError(f"test meshes not found at {SHARED_SCENES}")
    return SHARED_SCENES


# Property tests (hypothesis) are derandomized: `make test` draws the same examples on every run and
# machine, so a failure reproduces and a mutant is killed or not the same way each time; no example
# database is written into the work tree.
settings.register_profile("dynnav", derandomize=True, database=None, deadline=None)
settings.load_profile("dynnav")
