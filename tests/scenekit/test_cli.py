"""The scenekit command line, end to end on tiny scenes."""

import numpy as np
import pytest
import trimesh
from PIL import Image

from scenekit.cli import main
from scenekit.episodes import load_episodes
from scenekit.navmesh import NavMesh
from scenekit.scene import SceneWarning, load_scene
from tests.meshes import closed_room, write_parts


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


def test_info_prints_how_the_up_axis_and_the_unit_were_decided(tmp_path, capsys):
    """A y-up room in centimeters: both decisions, what made them and their evidence, as Scene.info has them."""
    path = write_parts(tmp_path / "room_cm.obj", closed_room(8.0, 6.0, height=2.5), up="y", scale=100.0)
    with pytest.warns(SceneWarning, match="read as cm"):
        info = load_scene(path).info
    with pytest.warns(SceneWarning, match="read as cm"):
        assert main(["info", path, "--no-navmesh"]) == 0
    lines = capsys.readouterr().out.splitlines()
    up = info["up"]
    assert up["axis"] == "y" and up["decided_by"] == "floor area"
    y, z = up["evidence"]["y"], up["evidence"]["z"]
    assert lines[2] == f"up axis:    y (auto; decided by floor area, confidence {up['confidence']:.2f})"
    assert y["floor_m2"] > 40 > 2 * z["floor_m2"]  # 8 x 6 m of floor with y up; an 8 x 2.5 m wall with z up
    assert lines[3].startswith(f"  evidence: y up: floor {y['floor_m2']:g} m^2, open sky {y['open_sky_m2']:g} m^2")
    assert f"; z up: floor {z['floor_m2']:g} m^2, open sky {z['open_sky_m2']:g} m^2" in lines[3]
    cm = info["scale"]["evidence"]["cm"]
    assert cm["storey_m2"] > 0.9 * cm["floor_m2"] > 36  # under the 2.5 m ceiling once read as cm
    assert lines[4] == "scale:      0.01 (auto; read as cm, rescaled)"
    assert f"cm: floor {cm['floor_m2']:g} m^2, {cm['storey_m2']:g} m^2 under storey-height ceilings" in lines[5]
    assert lines[5].startswith("  evidence: m: ")


def test_info_says_an_up_axis_and_scale_given_on_the_command_line_were_requested(scans, capsys):
    assert main(["info", str(scans / "a.stl"), "--no-navmesh", "--up", "y", "--scale", "0.5"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[2:4] == ["up axis:    y (requested)", "scale:      0.5 (requested)"]
    assert not any("evidence" in line for line in lines)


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


# ------------------------------------------------------------------ folders of real-world scans
def test_meshes_of_one_folder_with_one_scene_name_are_refused_by_name(scans, tmp_path, capsys):
    _room(scans / "a.obj", size=(3.0, 3.0))  # beside a.stl: both would be scene "a", navmesh a.navmesh.*
    assert main(["build-navmesh", str(scans), "--quiet"]) == 1
    captured = capsys.readouterr()
    assert "1 built, 2 failed" in captured.out
    assert f"{scans / 'a.obj'}: scene name 'a' is also that of a.stl in the same folder" in captured.err
    assert f"{scans / 'a.stl'}: scene name 'a' is also that of a.obj" in captured.err
    assert not list(scans.glob("a.navmesh.*")) and (scans / "sub" / "b.navmesh.npz").is_file()
    eps = tmp_path / "eps.json.gz"
    assert main(["episodes", str(scans), "--per-scene", "2", "--out", str(eps), "--quiet"]) == 1
    captured = capsys.readouterr()
    assert "scene name 'a' is also that of a.stl" in captured.err
    assert "wrote 2 episodes from 1 of 3 scenes" in captured.out
    assert {e.scene_id for e in load_episodes(eps)} == {"sub/b.ply"}


def test_meshes_of_one_name_in_two_folders_get_two_navmeshes(tmp_path, capsys):
    root = tmp_path / "scans"
    for sub, size in (("x", (6.0, 4.0)), ("y", (5.0, 5.0))):
        (root / sub).mkdir(parents=True)
        _room(root / sub / "apt.ply", size=size)
    navmeshes = tmp_path / "nav"
    eps = tmp_path / "eps.json.gz"
    args = ["episodes", str(root), "--per-scene", "2", "--out", str(eps), "--navmesh-dir", str(navmeshes), "--quiet"]
    assert main(args) == 0
    assert {e.scene_id for e in load_episodes(eps)} == {"x/apt.ply", "y/apt.ply"}
    areas = {sub: NavMesh.load(navmeshes / sub / "apt").navigable_area for sub in ("x", "y")}
    assert areas["x"] != areas["y"]  # one navmesh each, as build-navmesh --out lays them out
    assert not list(navmeshes.glob("apt.navmesh.*"))


def test_an_unreadable_mesh_under_a_folder_is_counted_and_named(scans, tmp_path, capsys):
    (scans / "sub" / "gone.glb").symlink_to(tmp_path / "deleted.glb")
    assert main(["build-navmesh", str(scans), "--out", str(tmp_path / "o"), "--quiet"]) == 1
    captured = capsys.readouterr()
    assert "2 built, 1 failed" in captured.out
    assert f"{scans / 'sub' / 'gone.glb'}: broken link to {tmp_path / 'deleted.glb'}" in captured.err


def _no_rebuilds(monkeypatch):
    import scenekit.navmesh.cache
    import scenekit.navmesh.mesh

    def refuse(scene, settings=None):
        raise AssertionError(f"{scene.name}: rebuilt instead of reusing build-navmesh's navmesh")

    monkeypatch.setattr(scenekit.navmesh.mesh, "build_navmesh", refuse)
    monkeypatch.setattr(scenekit.navmesh.cache, "build_navmesh", refuse)


def test_episodes_reuse_the_navmeshes_build_navmesh_wrote_next_to_the_meshes(scans, tmp_path, monkeypatch):
    assert main(["build-navmesh", str(scans), "--quiet", "--agent-radius", "0.25"]) == 0
    _no_rebuilds(monkeypatch)
    eps = tmp_path / "eps.json.gz"
    args = ["episodes", str(scans), "--per-scene", "2", "--out", str(eps), "--quiet", "--agent-radius", "0.25"]
    assert main(args) == 0
    assert len(load_episodes(eps)) == 4


def test_episodes_reuse_build_navmesh_out_through_navmesh_dir(scans, tmp_path, monkeypatch):
    out = tmp_path / "navmeshes"
    assert main(["build-navmesh", str(scans), "--out", str(out), "--quiet"]) == 0
    _no_rebuilds(monkeypatch)
    eps = tmp_path / "eps.json.gz"
    args = ["episodes", str(scans), "--per-scene", "2", "--out", str(eps), "--navmesh-dir", str(out), "--quiet"]
    assert main(args) == 0
    assert len(load_episodes(eps)) == 4


def test_episodes_go_on_past_an_unusable_scene_and_fail_at_the_end(scans, tmp_path, capsys):
    (scans / "broken.obj").write_text("v 0 0 0\nv 1 0 0\n")
    _room(scans / "sub" / "tiny.ply", size=(1.5, 1.5), pillar=False)  # no island of radius 1.5 m
    eps = tmp_path / "eps.json.gz"
    assert main(["episodes", str(scans), "--per-scene", "2", "--out", str(eps), "--quiet"]) == 1
    captured = capsys.readouterr()
    assert f"scenekit: failed: {scans / 'broken.obj'}: " in captured.err and "no triangles" in captured.err
    assert f"scenekit: failed: {scans / 'sub' / 'tiny.ply'}: scene 'sub/tiny.ply': no island" in captured.err
    assert "wrote 4 episodes from 2 of 4 scenes" in captured.out and "2 failed, not in the file" in captured.out
    assert {e.scene_id for e in load_episodes(eps)} == {"a.stl", "sub/b.ply"}
    assert [e.episode_id for e in load_episodes(eps)] == ["0", "1", "2", "3"]
