"""The navmesh cache on disk: atomic pairs, reuse only of a matching pair, names of a folder's meshes."""

import os
import subprocess
import sys
import textwrap

import pytest

from scenekit.navmesh import NavMesh, NavMeshError, NavMeshSettings
from scenekit.navmesh.cache import cached_navmesh, ensure_navmesh, navmesh_base, navmesh_files, save_navmesh
from scenekit.scene import load_scene
from tests.meshes import room_boxes, write_boxes

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
WIDE = NavMeshSettings(agent_radius=0.5)  # erodes 0.32 m more of every wall than the default 0.18 m


@pytest.fixture()
def room(tmp_path):
    """A closed 5 x 4 m room with a 1 m pillar, as a .ply (z up)."""
    return _room(tmp_path / "scans")


def _room(folder, name="room.ply", width=5.0):
    folder.mkdir(parents=True, exist_ok=True)
    return folder / os.path.basename(write_boxes(folder / name, room_boxes(width, 4.0, [(2, 1.5, 0, 3, 2.5, 2.0)])))


def _temporaries(folder):
    return sorted(p.name for p in folder.rglob("*.tmp.navmesh.*"))


def test_a_new_npz_beside_an_old_sidecar_is_rebuilt_not_reused(room, tmp_path):
    # what a kill between writing the npz and the sidecar left: the arrays of one build
    # (agent radius 0.5 m) under the sidecar of another (0.18 m)
    cache, other = tmp_path / "cache", tmp_path / "other"
    _, narrow = ensure_navmesh(room, NavMeshSettings(), cache)
    ensure_navmesh(room, WIDE, other)
    npz = navmesh_files(navmesh_base(room, cache))[0]
    npz.write_bytes(navmesh_files(navmesh_base(room, other))[0].read_bytes())
    _, again = ensure_navmesh(room, NavMeshSettings(), cache)
    assert again.navigable_area == pytest.approx(narrow.navigable_area)
    assert cached_navmesh(navmesh_base(room, cache), load_scene(room), NavMeshSettings()) is not None  # repaired


def test_a_pair_of_other_settings_or_without_npz_hash_is_not_reused(room, tmp_path):
    scene, base = load_scene(room), navmesh_base(room, tmp_path / "cache")
    _, wide = ensure_navmesh(room, WIDE, tmp_path / "cache")
    assert cached_navmesh(base, scene, WIDE) is not None
    assert cached_navmesh(base, scene, NavMeshSettings()) is None  # the agent radius differs
    wide.save(base)  # NavMesh.save alone records no npz hash: nothing vouches for the pair
    assert cached_navmesh(base, scene, WIDE) is None


def _killed_build(room, cache, settings: str, after: str):
    """Run ensure_navmesh in a child killed with SIGKILL right after it renames its ``after`` file."""
    script = textwrap.dedent(
        f"""
        import os, signal
        from scenekit.navmesh import NavMeshSettings
        from scenekit.navmesh.cache import ensure_navmesh
        real = os.replace
        def replace(src, dst):
            real(src, dst)
            if str(dst).endswith({after!r}):
                os.kill(os.getpid(), signal.SIGKILL)
        os.replace = replace
        ensure_navmesh({str(room)!r}, {settings}, {str(cache)!r})
        """
    )
    done = subprocess.run([sys.executable, "-c", script], cwd=REPO, capture_output=True, text=True)
    assert done.returncode == -9, done.stderr


def test_kill_9_between_the_npz_and_the_sidecar_leaves_no_usable_pair(room, tmp_path):
    cache = tmp_path / "cache"
    _, narrow = ensure_navmesh(room, NavMeshSettings(), cache)
    _killed_build(room, cache, "NavMeshSettings(agent_radius=0.5)", after=".npz")
    base = navmesh_base(room, cache)
    with pytest.raises(NavMeshError, match="no such navmesh file"):
        NavMesh.load(base)  # the old sidecar went first: the new npz is paired with nothing
    assert _temporaries(cache) != []  # the dead child's temporary sidecar
    _, again = ensure_navmesh(room, NavMeshSettings(), cache)
    assert again.navigable_area == pytest.approx(narrow.navigable_area)
    assert _temporaries(cache) == []  # removed by the next save


def test_save_navmesh_replaces_a_pair_whole(room, tmp_path):
    scene, base = load_scene(room), tmp_path / "out" / "room"
    _, wide = ensure_navmesh(room, WIDE, tmp_path / "cache")
    npz, meta = save_navmesh(wide, base)
    assert (npz.name, meta.name) == ("room.navmesh.npz", "room.navmesh.json")
    assert cached_navmesh(base, scene, WIDE).navigable_area == pytest.approx(wide.navigable_area)
    assert _temporaries(tmp_path / "out") == []


def test_a_navmesh_of_the_scene_read_another_way_is_not_reused(room, tmp_path):
    # same file, same settings: only --scale / --up differ, and so does the geometry
    base = navmesh_base(room, tmp_path / "cache")
    _, metres = ensure_navmesh(room, NavMeshSettings(), tmp_path / "cache")
    assert cached_navmesh(base, load_scene(room), NavMeshSettings()) is not None
    assert cached_navmesh(base, load_scene(room, scale=2.0), NavMeshSettings()) is None
    assert cached_navmesh(base, load_scene(room, up="y"), NavMeshSettings()) is None
    _, doubled = ensure_navmesh(room, NavMeshSettings(), tmp_path / "cache", scale=2.0)
    assert doubled.navigable_area > 3 * metres.navigable_area  # rebuilt at twice the size, not reused
