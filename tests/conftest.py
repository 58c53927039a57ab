"""Shared fixtures: where the real test meshes live."""

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_SCENES = REPO.parent / "shared" / "scenes"


@pytest.fixture(scope="session")
def shared_scenes() -> Path:
    """The folder of real meshes made by others (../shared/scenes, read only)."""
    if not SHARED_SCENES.is_dir():
        raise RuntimeError(f"test meshes not found at {SHARED_SCENES}")
    return SHARED_SCENES
