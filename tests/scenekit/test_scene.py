"""scenekit.load_scene: formats, up axis, units, cleaning and bad input."""

import importlib.util
import sys
import warnings

import numpy as np
import pytest
import trimesh

from scenekit.scene import Scene, SceneError, SceneWarning, gltf_extensions, load_scene
from tests.meshes import box, closed_room, quad, scene_of, write_draco_stub, write_parts

# (file, up axis chosen, (min, max) of the z-up bounds in meters, roughly)
REAL_SCENES = [
    ("dungeon.obj", "y", ([-25, -9, 0], [49, 90, 40])),
    ("nav_test.obj", "y", ([-29, -31, -5], [62, 46, 17])),
    ("undulating.obj", "y", ([4999, -5099, -4], [5098, -5000, 7])),
    ("simple_room.glb", "z", ([-5.3, -5.4, -0.1], [5.3, 5.5, 2.2])),
    ("stage_floor1.glb", "y", ([-10, -10, -0.8], [10, 10, 1.1])),
    ("van-gogh-room.mesh.ply", "z", ([-0.8, -1.9, 0], [6.0, 1.7, 3.8])),
]


#: Real scenes whose up axis is a close call on geometry alone (a furnished room taller than deep,
#: a third of its floor missing): loading warns and takes the format's convention.
CLOSE_CALLS = ("van-gogh-room.mesh.ply",)


@pytest.mark.parametrize("name,up,bounds", REAL_SCENES)
def test_real_scenes_load_z_up_in_meters(shared_scenes, name, up, bounds):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = load_scene(shared_scenes / name)
    close = [w for w in caught if issubclass(w.category, SceneWarning)]
    assert bool(close) == (name in CLOSE_CALLS)
    if close:
        assert "close call" in str(close[0].message) and "--up" in str(close[0].message)
    assert scene.info["up"]["axis"] == up and scene.info["scale"]["rescaled"] is False
    assert scene.up_axis == up
    assert scene.scale == 1.0
    assert scene.triangle_count > 50
    np.testing.assert_allclose(scene.bounds, np.array(bounds, dtype=float), atol=1.0)
    assert scene.name == name.split(".")[0]
    assert len(scene.source_hash) == 64


def test_auto_up_follows_geometry_not_format(tmp_path):
    """A glTF whose content is already z up (as simple_room.glb) is not rotated again."""
    floor = trimesh.creation.box(extents=[8.0, 6.0, 0.1])  # wide, flat in z
    path = tmp_path / "zup.glb"
    floor.export(path)
    scene = load_scene(path)
    assert scene.up_axis == "z"
    assert scene.extent[2] == pytest.approx(0.1, abs=1e-6)


def test_y_up_conversion_is_right_handed(tmp_path):
    # a single upward-facing triangle in a y-up file, plus a marker at +x
    v = np.array([[0, 0, 0], [4, 0, 0], [0, 0, -3]], dtype=float)  # floor in x/z plane, normal +y
    path = tmp_path / "tri.obj"
    trimesh.Trimesh(v, [[0, 1, 2]], process=False).export(path)
    scene = load_scene(path, up="y")
    normal = scene.face_normals()[0]
    np.testing.assert_allclose(normal, [0, 0, 1], atol=1e-9)
    # file -z (into the screen, "forward") becomes world +y
    assert scene.vertices[:, 1].max() == pytest.approx(3.0)


def test_centimeter_room_with_a_ceiling_is_rescaled_with_a_warning(tmp_path):
    path = write_parts(tmp_path / "room_cm.stl", closed_room(8.0, 6.0, height=2.5), scale=100.0)
    with pytest.warns(SceneWarning, match=r"room_cm.stl: read as cm \(x0.01\).*--scale 1"):
        scene = load_scene(path)
    assert scene.scale == 0.01 and scene.info["scale"]["unit"] == "cm" and scene.info["scale"]["rescaled"]
    np.testing.assert_allclose(scene.extent, [8.2, 6.2, 2.5], atol=1e-6)
    assert load_scene(path, scale=0.001).extent[0] == pytest.approx(0.82)


def test_millimeter_house_with_ceilings_is_rescaled_with_a_warning(tmp_path):
    path = write_parts(tmp_path / "house_mm.ply", closed_room(12.0, 9.0, height=2.6), scale=1000.0)
    with pytest.warns(SceneWarning, match="house_mm.ply: read as mm"):
        scene = load_scene(path)
    assert scene.scale == 0.001 and scene.up_axis == "z"


def test_a_6_km_terrain_stays_in_meters(tmp_path):
    """6,000 units across is not evidence of millimeters: flat ground with hills stays in meters, silently."""
    rng = np.random.default_rng(0)
    hills = [
        box((x, y, 0.0), (x + 40.0, y + 40.0, h))
        for x, y, h in zip(*rng.uniform(0, 5900, (2, 30)), rng.uniform(5, 60, 30))
    ]
    path = write_parts(tmp_path / "terrain.ply", [quad(0.0, 0.0, 6000.0, 6000.0), *hills])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        scene = load_scene(path)
    assert scene.scale == 1.0 and scene.up_axis == "z" and not scene.info["scale"]["rescaled"]
    assert scene.extent[0] == pytest.approx(6000.0)


def test_a_solid_block_of_unknown_unit_stays_in_meters(tmp_path):
    """800 x 600 x 250 units could be an 8 m room in cm, but a solid block has no storeys to show it."""
    path = tmp_path / "block.stl"
    trimesh.creation.box(extents=[800.0, 600.0, 250.0]).export(path)
    scene = load_scene(path)
    assert scene.scale == 1.0 and scene.info["scale"]["unit"] == "m"


def test_an_implausible_scene_with_no_single_unit_is_refused(tmp_path):
    """1,800 units high is implausible in meters; with no ceiling, cm (18 m walls) and mm (1.8 m) both fit."""
    path = write_parts(tmp_path / "scan_mm.obj", closed_room(5.0, 4.0, height=1.8, ceiling=False), scale=1000.0)
    with pytest.raises(SceneError, match=r"scan_mm.obj: cannot tell the unit.*--scale 0.01.*0.001"):
        load_scene(path)
    assert load_scene(path, scale=0.001).extent[2] == pytest.approx(1.8)


# ------------------------------------------------------------------------- up axis
@pytest.mark.parametrize("suffix", [".obj", ".glb", ".ply"])
@pytest.mark.parametrize("up", ["z", "y"])
@pytest.mark.parametrize("size", [(5.0, 4.0, 1.8), (4.0, 4.0, 2.0), (6.0, 3.0, 1.4), (1.3, 1.1, 1.8)])
def test_a_room_without_ceiling_is_read_the_right_way_up_in_every_format(tmp_path, suffix, up, size):
    """ScanNet-like: walls 1.4-2 m high and no ceiling; the walls are as large as the floor (larger in
    the 1.3 x 1.1 m closet), so only the open sky above a walled floor tells which way is up."""
    width, depth, height = size
    path = write_parts(tmp_path / f"scan{suffix}", closed_room(width, depth, height=height, ceiling=False), up=up)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        scene = load_scene(path)
    assert scene.up_axis == up
    np.testing.assert_allclose(scene.extent, [width + 0.2, depth + 0.2, height], atol=1e-6)
    report = scene.info["up"]
    assert report["axis"] == up and report["requested"] == "auto" and report["format_convention"] in "yz"
    assert report["decided_by"] == "walled floor open to the sky" and report["confidence"] >= 0.8
    right, wrong = report["evidence"][up], report["evidence"]["y" if up == "z" else "z"]
    assert right["open_sky_m2"] > (width - 0.4) * (depth - 0.4) and right["walled"] >= 0.8
    assert wrong["open_sky_m2"] == 0.0  # read sideways, the opposite wall is a ceiling over the "floor"


def test_larger_floors_decide_a_room_with_ceiling(tmp_path):
    path = write_parts(tmp_path / "flat.obj", closed_room(8.0, 6.0, height=2.5), up="z")
    scene = load_scene(path)
    report = scene.info["up"]
    assert scene.up_axis == "z" and report["decided_by"] == "floor area" and report["confidence"] >= 0.5
    assert report["evidence"]["z"]["storey_m2"] > 0.9 * report["evidence"]["z"]["floor_m2"]


def test_a_near_tie_warns_and_says_what_decided(tmp_path):
    """A closed empty 3 x 3 x 2.5 m box reads about as well on its side: the warning names the evidence."""
    path = write_parts(tmp_path / "cube.ply", closed_room(3.0, 3.0, height=2.5))
    with pytest.warns(SceneWarning, match=r"cube.ply: took z as up, but it was a close call.*convention is z.*--up"):
        scene = load_scene(path)
    assert scene.info["up"]["note"].startswith("close call")


def test_a_tie_is_refused_naming_the_file_and_up(tmp_path):
    """A closed empty 3 m cube has the same floor whichever way up: no guess, the user says."""
    path = write_parts(tmp_path / "cube.obj", closed_room(3.0, 3.0, height=3.0))
    with pytest.raises(SceneError, match=r"cube.obj: cannot tell the up axis.*confidence 0.0\d < 0.15.*--up y\|z"):
        load_scene(path)
    assert load_scene(path, up="z").up_axis == "z"


def test_a_mesh_of_walls_without_floor_is_refused(tmp_path):
    path = write_parts(tmp_path / "walls.glb", closed_room(5.0, 4.0, height=1.8, ceiling=False)[1:])
    with pytest.raises(SceneError, match=r"walls.glb: no floor: with z up, walls enclose 19.\d+ m\^2.*--up"):
        load_scene(path)
    assert load_scene(path, up="y").up_axis == "y"  # the user may still insist


def test_up_given_is_reported_and_not_guessed(tmp_path):
    path = write_parts(tmp_path / "room.obj", closed_room(5.0, 4.0))
    scene = load_scene(path, up="z")
    assert scene.info["up"] == {"axis": "z", "requested": "z", "format_convention": "y"}


def test_degenerate_and_duplicate_faces_are_removed():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [2, 0, 0]], dtype=float)
    f = np.array([[0, 1, 2], [0, 1, 2], [2, 1, 0], [1, 3, 2], [0, 1, 4]])  # dup, flipped dup, collinear
    # from_arrays rejects a tiny extent; scale the toy mesh up to a room
    scene = Scene.from_arrays(v * 3.0, f, name="t")
    assert scene.triangle_count == 2
    assert len(scene.vertices) == 4


def test_same_file_same_hash(shared_scenes):
    a = load_scene(shared_scenes / "simple_room.glb")
    b = load_scene(shared_scenes / "simple_room.glb")
    assert a.source_hash == b.source_hash
    np.testing.assert_array_equal(a.vertices, b.vertices)


def test_missing_file(tmp_path):
    with pytest.raises(SceneError, match="no such file"):
        load_scene(tmp_path / "nope.glb")


def test_unknown_format(tmp_path):
    path = tmp_path / "scene.fbx"
    path.write_text("not a mesh")
    with pytest.raises(SceneError, match=r"scene\.fbx.*unknown mesh format.*\.glb"):
        load_scene(path)


def test_corrupt_file(tmp_path):
    path = tmp_path / "broken.glb"
    path.write_bytes(b"glTF\x02\x00\x00\x00garbage")
    with pytest.raises(SceneError, match="broken.glb"):
        load_scene(path)


def test_no_triangles(tmp_path):
    path = tmp_path / "points.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(SceneError, match="points.obj.*no triangles"):
        load_scene(path)


def test_only_degenerate_triangles(tmp_path):
    path = tmp_path / "flat.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
    with pytest.raises(SceneError, match="flat.obj.*no triangles"):
        load_scene(path)


def test_nan_vertices(tmp_path):
    path = tmp_path / "nan.obj"
    path.write_text("v 0 0 0\nv 5 0 0\nv nan 5 0\nf 1 2 3\n")
    with pytest.raises(SceneError, match="nan.obj.*NaN or infinite"):
        load_scene(path)


def test_absurd_extent(tmp_path):
    path = tmp_path / "tiny.stl"
    trimesh.creation.box(extents=[0.01, 0.01, 0.01]).export(path)
    with pytest.raises(SceneError, match="tiny.stl.*absurd extent"):
        load_scene(path)


V3 = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 3.0, 0.0]])


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: load_scene(None), r"load_scene: path must be a str or pathlib.Path of a mesh file, got NoneType"),
        (lambda: load_scene(3), r"path must be a str or pathlib.Path .*got int"),
        (lambda: Scene.from_arrays(None, [[0, 1, 2]]), r"<arrays scene>: vertices must be an \(n, 3\) array of num"),
        (lambda: Scene.from_arrays([["a", "b", "c"]] * 3, [[0, 1, 2]]), r"vertices must be .*numbers.*<U1"),
        (lambda: Scene.from_arrays([[0, 0], [1, 1, 1]], [[0, 1, 2]]), r"vertices must be an \(n, 3\) array"),
        (lambda: Scene.from_arrays(V3, [[0, 1, 2.5]]), r"faces must be integer vertex indices, got \[0.0, 1.0, 2.5\]"),
        (lambda: Scene.from_arrays(V3, [[0, 1, np.nan]]), r"faces must be integer vertex indices.*row 0"),
        (lambda: Scene.from_arrays(V3, np.array([[True, False, True]])), r"faces must be .*integer.*bool"),
        (lambda: Scene.from_arrays(V3, None), r"faces must be an \(m, 3\) array of integer .*got NoneType"),
        (lambda: Scene.from_arrays(V3, [[0, 1, 2]], name=None), r"Scene.from_arrays: name must be a non-empty str"),
    ],
    ids=[
        *("path-none", "path-int", "vertices-none", "vertices-str", "vertices-ragged"),
        *("face-2.5", "face-nan", "faces-bool", "faces-none", "name-none"),
    ],
)
def test_bad_python_arguments_raise_scene_errors_naming_the_argument(call, message):
    with pytest.raises(SceneError, match=message):
        call()


def test_whole_float_face_indices_are_accepted():
    scene = Scene.from_arrays(V3, np.array([[0.0, 1.0, 2.0]]))
    assert scene.faces.dtype == np.int64 and scene.triangle_count == 1


def test_bad_options(shared_scenes):
    with pytest.raises(SceneError, match="up must be one of auto, y, z"):
        load_scene(shared_scenes / "simple_room.glb", up="x")
    with pytest.raises(SceneError, match="scale must be a positive"):
        load_scene(shared_scenes / "simple_room.glb", scale=-1.0)


# ---------------------------------------------------------------------------- Draco
def test_draco_glb_without_dracopy_names_the_file_and_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "DracoPy", None)  # as if DracoPy were not installed
    path = write_draco_stub(tmp_path / "compressed.glb")
    with pytest.raises(SceneError, match=r"compressed.glb: .*Draco-compressed.*pip install dynnav\[draco\]"):
        load_scene(path)


def test_draco_glb_loads_when_dracopy_is_installed(tmp_path):
    """A real Draco file (encoded by DracoPy through trimesh) loads like the plain one; where the
    ``draco`` extra is not installed the same file is refused naming the extra."""
    parts = closed_room(5.0, 4.0, height=2.0)
    plain = load_scene(write_parts(tmp_path / "plain.glb", parts))
    if importlib.util.find_spec("DracoPy") is None:
        with pytest.raises(SceneError, match=r"dynnav\[draco\]"):
            load_scene(write_draco_stub(tmp_path / "room.glb"))
        return
    path = tmp_path / "room.glb"
    path.write_bytes(scene_of(*parts).to_trimesh().export(file_type="glb", extension_draco=True))
    assert "KHR_draco_mesh_compression" in gltf_extensions(path)
    scene = load_scene(path)
    assert scene.triangle_count == plain.triangle_count and scene.up_axis == plain.up_axis == "z"
    np.testing.assert_allclose(scene.bounds, plain.bounds, atol=1e-3)  # Draco quantizes positions
