"""scenekit.load_scene: formats, up axis, units, cleaning and bad input."""

import numpy as np
import pytest
import trimesh

from scenekit.scene import Scene, SceneError, load_scene

# (file, up axis chosen, (min, max) of the z-up bounds in meters, roughly)
REAL_SCENES = [
    ("dungeon.obj", "y", ([-25, -9, 0], [49, 90, 40])),
    ("nav_test.obj", "y", ([-29, -31, -5], [62, 46, 17])),
    ("undulating.obj", "y", ([4999, -5099, -4], [5098, -5000, 7])),
    ("simple_room.glb", "z", ([-5.3, -5.4, -0.1], [5.3, 5.5, 2.2])),
    ("stage_floor1.glb", "y", ([-10, -10, -0.8], [10, 10, 1.1])),
    ("van-gogh-room.mesh.ply", "z", ([-0.8, -1.9, 0], [6.0, 1.7, 3.8])),
]


@pytest.mark.parametrize("name,up,bounds", REAL_SCENES)
def test_real_scenes_load_z_up_in_meters(shared_scenes, name, up, bounds):
    scene = load_scene(shared_scenes / name)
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


def test_centimeter_file_is_scaled(tmp_path):
    box = trimesh.creation.box(extents=[800.0, 600.0, 250.0])  # an 8 x 6 m room in cm, z up
    path = tmp_path / "room_cm.stl"
    box.export(path)
    scene = load_scene(path)
    assert scene.scale == 0.01
    np.testing.assert_allclose(scene.extent, [8.0, 6.0, 2.5], atol=1e-9)
    assert load_scene(path, scale=0.001).extent[0] == pytest.approx(0.8)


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


def test_bad_options(shared_scenes):
    with pytest.raises(SceneError, match="up must be one of auto, y, z"):
        load_scene(shared_scenes / "simple_room.glb", up="x")
    with pytest.raises(SceneError, match="scale must be a positive"):
        load_scene(shared_scenes / "simple_room.glb", scale=-1.0)
