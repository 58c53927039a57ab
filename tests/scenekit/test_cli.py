"""The scenekit command line, end to end on tiny scenes."""

import numpy as np
import pytest
import trimesh
from PIL import Image

from scenekit.cli import main
from scenekit.episodes import load_episodes
from scenekit.navmesh import NavMesh


def _room(path, size=(6.0, 4.0), pillar=True):
    """A z-up floor with a pillar, written as a mesh file."""
    floor = trimesh.creation.box(extents=[size[0], size[1], 0.1])
    floor.apply_translation([0, 0, -0.05])
    parts = [floor]
    if pillar:
        p = trimesh.creation.box(extents=[0.6, 0.6, 2.0])
        p.apply_translation([0, 0, 1.0])
        parts.append(p)
    trimesh.util.concatenate(parts).export(path)
    return path


@pytest.fixture()
def scans(tmp_path):
    root = tmp_path / "scans"
    (root / "sub").mkdir(parents=True)
    _room(root / "a.stl")
    _room(root / "sub" / "b.ply", size=(5.0, 5.0))
    return root


def test_build_navmesh_builds_every_mesh_and_prints_a_table(scans, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["build-navmesh", str(scans), "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "navigable m^2" in text and "2 built, 0 failed" in text
    assert (out / "a.navmesh.npz").is_file() and (out / "sub" / "b.navmesh.json").is_file()
    nm = NavMesh.load(out / "a")
    assert 10 < nm.navigable_area < 24  # 6 x 4 m floor minus the pillar and the eroded rim


def test_build_navmesh_reports_a_bad_file_and_fails(scans, tmp_path, capsys):
    (scans / "broken.obj").write_text("v 0 0 0\nv 1 0 0\n")
    assert main(["build-navmesh", str(scans), "--out", str(tmp_path / "o"), "--quiet"]) == 1
    captured = capsys.readouterr()
    assert "2 built, 1 failed" in captured.out
    assert "broken.obj" in captured.err and "no triangles" in captured.err


def test_build_navmesh_agent_radius_changes_area(scans, tmp_path):
    main(["build-navmesh", str(scans / "a.stl"), "--out", str(tmp_path / "r1"), "--quiet"])
    main(["build-navmesh", str(scans / "a.stl"), "--out", str(tmp_path / "r2"), "--quiet", "--agent-radius", "0.5"])
    assert NavMesh.load(tmp_path / "r2" / "a").navigable_area < NavMesh.load(tmp_path / "r1" / "a").navigable_area


def test_missing_folder_is_a_clear_error(tmp_path, capsys):
    assert main(["build-navmesh", str(tmp_path / "nope")]) == 1
    assert "no such file or folder" in capsys.readouterr().err


def test_info_prints_scene_and_navmesh_stats(scans, capsys):
    assert main(["info", str(scans / "a.stl")]) == 0
    text = capsys.readouterr().out
    assert "triangles:" in text and "up axis:    z" in text and "island 0:" in text
    assert not list(scans.glob("*.navmesh.*")), "info must not write next to the source"


def test_episodes_then_topdown_with_an_episode(scans, tmp_path, capsys):
    eps = tmp_path / "eps.json.gz"
    assert main(["episodes", str(scans), "--per-scene", "3", "--seed", "4", "--out", str(eps), "--quiet"]) == 0
    episodes = load_episodes(eps)
    assert len(episodes) == 6
    assert {e.scene_id for e in episodes} == {"a.stl", "sub/b.ply"}
    assert all(1.0 <= e.geodesic_distance <= 30.0 for e in episodes)
    # same seed, same file
    eps2 = tmp_path / "eps2.json.gz"
    main(["episodes", str(scans), "--per-scene", "3", "--seed", "4", "--out", str(eps2), "--quiet"])
    assert eps.read_bytes() == eps2.read_bytes()

    png = tmp_path / "map.png"
    first = episodes[0]
    assert (
        main(
            [
                "topdown",
                str(scans / first.scene_id),
                "--out",
                str(png),
                "--episodes",
                str(eps),
                "--episode",
                first.episode_id,
            ]
        )
        == 0
    )
    image = np.asarray(Image.open(png).convert("RGB"))
    assert image.shape[0] > 100 and image.shape[1] > 100
    # start (green) and goal (red) markers are drawn
    assert ((image[..., 1] > 140) & (image[..., 0] < 60)).any()
    assert ((image[..., 0] > 200) & (image[..., 1] < 60)).any()


def test_generate_writes_loadable_scenes(tmp_path, capsys):
    out = tmp_path / "gen"
    assert main(["generate", "--style", "cad", "--count", "1", "--seed", "3", "--out", str(out), "--quiet"]) == 0
    assert len(list(out.glob("*.glb"))) == 1


def test_bad_style_is_rejected(capsys):
    with pytest.raises(SystemExit):
        main(["generate", "--style", "lidar", "--count", "1", "--out", "x"])
    assert "invalid choice" in capsys.readouterr().err
