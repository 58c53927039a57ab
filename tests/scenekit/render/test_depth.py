"""scenekit.DepthSensor: z-depth images against brute-force and analytic references, actors."""

import math

import numpy as np
import pytest
import trimesh

from scenekit.render.actors import ActorSet, composite_general, composite_level
from scenekit.render.depth import CameraPose, DepthSensor, DepthSensorError, DepthSensorSettings, DepthSource
from scenekit.scene import Scene, load_scene

# ----------------------------------------------------------------------------- helpers


def box_room() -> Scene:
    """A 6 x 5 x 2.5 m room (floor at z=0) with a 1.0 x 0.8 x 1.0 m box on the floor."""
    room = trimesh.creation.box(extents=[6.0, 5.0, 2.5])
    room.apply_translation([0.0, 0.0, 1.25])
    block = trimesh.creation.box(extents=[1.0, 0.8, 1.0])
    block.apply_translation([1.6, 0.7, 0.5])
    mesh = trimesh.util.concatenate([room, block])
    return Scene.from_arrays(mesh.vertices, mesh.faces, "box_room")


def wall_scene(distance: float, size: float = 200.0) -> Scene:
    """One square wall in the plane x = distance, centered on the camera axis."""
    h = size / 2
    v = [[distance, -h, -h], [distance, h, -h], [distance, h, h], [distance, -h, h]]
    return Scene.from_arrays(np.array(v, float), np.array([[0, 1, 2], [0, 2, 3]]), "wall")


def camera_rays(settings: DepthSensorSettings, position, yaw):
    """Eye (3,) and (H*W, 3) directions written from the documented camera convention."""
    f = settings.width / 2 / math.tan(math.radians(settings.hfov_deg) / 2)
    x = (np.arange(settings.width) + 0.5 - settings.width / 2) / f
    y = (settings.height / 2 - np.arange(settings.height) - 0.5) / f
    p = math.radians(settings.pitch_deg)
    forward = np.array([math.cos(yaw) * math.cos(p), math.sin(yaw) * math.cos(p), math.sin(p)])
    right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    up = np.cross(right, forward)
    dirs = forward + x[None, :, None] * right + y[:, None, None] * up
    eye = np.asarray(position, float) + [0, 0, settings.sensor_height]
    return eye, dirs.reshape(-1, 3)


def brute_force_depth(triangles, eye, dirs, chunk_pairs=2_000_000):
    """Nearest Moller-Trumbore hit parameter per ray (float64), inf if none.

    With direction forward components of 1 the parameter is the z-depth.
    """
    v0 = triangles[:, 0]
    e1 = triangles[:, 1] - v0
    e2 = triangles[:, 2] - v0
    s = eye - v0  # (m, 3)
    q = np.cross(s, e1)  # (m, 3)
    t_num = np.einsum("mk,mk->m", e2, q)
    out = np.full(len(dirs), np.inf)
    step = max(1, chunk_pairs // len(triangles))
    for start in range(0, len(dirs), step):
        d = dirs[start : start + step]
        p = np.cross(d[:, None, :], e2[None])  # (c, m, 3)
        det = np.einsum("mk,cmk->cm", e1, p)
        ok = np.abs(det) > 1e-12
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        u = np.einsum("mk,cmk->cm", s, p) * inv
        v = (d @ q.T) * inv
        t = t_num[None] * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9)
        out[start : start + step] = np.where(hit, t, np.inf).min(axis=1)
    return out


def normalize(z, settings):
    z = np.clip(z, settings.min_depth, settings.max_depth)
    return (z - settings.min_depth) / (settings.max_depth - settings.min_depth)


def cylinder_mesh(xy, base_z, height, radius, sections=96):
    m = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
    m.apply_translation([xy[0], xy[1], base_z + height / 2])
    return m


def box_mesh(center, half, yaw):
    transform = trimesh.transformations.rotation_matrix(yaw, [0, 0, 1])
    transform[:3, 3] = center
    return trimesh.creation.box(extents=2 * np.asarray(half), transform=transform)


def actor_meshes(actors: ActorSet):
    meshes = [
        cylinder_mesh(
            actors.cylinder_xy[i], actors.cylinder_base_z[i], actors.cylinder_height[i], actors.cylinder_radius[i]
        )
        for i in range(actors.cylinder_count)
    ]
    meshes += [
        box_mesh(actors.box_center[i], actors.box_half_extents[i], actors.box_yaw[i]) for i in range(actors.box_count)
    ]
    return meshes


def agreement(a, b, tol):
    """Fraction of pixels where two depth images agree within tol (inf == inf counts)."""
    both_inf = np.isinf(a) & np.isinf(b)
    with np.errstate(invalid="ignore"):
        close = np.abs(np.where(both_inf, 0, a - b)) <= tol
    return float(np.mean(both_inf | close))


ROOM_POSES = [([-2.1, -1.3, 0.0], 0.35), ([0.3, 1.7, 0.0], -1.2), ([2.2, -1.9, 0.0], 2.4)]
MIXED_ACTORS = ActorSet.from_cylinders(
    [[0.9, -0.4], [-0.6, 1.1], [1.9, -1.2]], [0.0, 0.0, 0.0], [1.7, 0.5, 1.2], [0.25, 0.3, 0.2]
).merged(ActorSet.from_boxes([[-1.2, -0.3, 0.3], [0.2, -1.6, 1.6]], [[0.3, 0.2, 0.3], [0.4, 0.25, 0.3]], [0.4, -0.9]))


@pytest.fixture(scope="module")
def room():
    return box_room()


# ----------------------------------------------------------------------------- settings


def test_default_settings_follow_habitat_and_locobot():
    s = DepthSensorSettings()
    assert (s.width, s.height, s.hfov_deg, s.pitch_deg) == (128, 128, 90.0, 0.0)
    assert (s.min_depth, s.max_depth, s.sensor_height) == (0.0, 10.0, 0.88)
    assert s.focal_px == pytest.approx(64.0)
    assert s.vfov_deg == pytest.approx(90.0)


def test_paper_preset_is_the_authors_tilted_camera():
    s = DepthSensorSettings.paper()
    assert (s.width, s.height, s.hfov_deg, s.pitch_deg) == (320, 180, 69.0, -20.0)
    assert s.vfov_deg == pytest.approx(42.3, abs=0.1)
    assert DepthSensorSettings.preset("habitat").width == 256


@pytest.mark.parametrize(
    "field,value",
    [
        ("width", 0),
        ("width", 12.5),
        ("height", 5000),
        ("height", True),
        ("hfov_deg", 0.0),
        ("hfov_deg", 180.0),
        ("pitch_deg", -90.0),
        ("sensor_height", 0.0),
        ("min_depth", -0.1),
        ("max_depth", float("nan")),
        ("max_depth", "10"),
        ("num_threads", -1),
        ("level_fast_path", "yes"),
    ],
)
def test_bad_settings_raise_naming_the_field(field, value):
    with pytest.raises(DepthSensorError, match=field):
        DepthSensorSettings(**{field: value})


def test_min_depth_must_be_below_max_depth():
    with pytest.raises(DepthSensorError, match="min_depth must be < max_depth"):
        DepthSensorSettings(min_depth=5.0, max_depth=5.0)
    assert issubclass(DepthSensorError, ValueError)


def test_settings_from_dict_and_yaml(tmp_path):
    s = DepthSensorSettings.from_dict({"preset": "paper", "width": 160, "height": 90})
    assert (s.width, s.height, s.pitch_deg) == (160, 90, -20.0)
    with pytest.raises(
        DepthSensorError,
        match=r"DepthSensorSettings: unknown key\(s\) \['widht'\]; "
        r"valid keys: \['width', .*'preset'\]",
    ):
        DepthSensorSettings.from_dict({"widht": 64})
    with pytest.raises(DepthSensorError, match="valid: default, habitat, paper"):
        DepthSensorSettings.preset("locobot")
    assert DepthSensorSettings.from_dict(s.to_dict()) == s
    assert isinstance(DepthSensorSettings(hfov_deg=90).hfov_deg, float)
    path = tmp_path / "depth.yaml"
    path.write_text("width: 64\nheight: 48\npitch_deg: -10\n")
    assert DepthSensorSettings.from_yaml(path) == DepthSensorSettings(width=64, height=48, pitch_deg=-10.0)
    path.write_text("width: 0\n")
    with pytest.raises(DepthSensorError, match="depth.yaml.*width"):
        DepthSensorSettings.from_yaml(path)


# ----------------------------------------------------------------------------- scene rendering


def test_camera_pose_axes_follow_the_documented_frame(room):
    sensor = DepthSensor(room, DepthSensorSettings(pitch_deg=-20.0))
    pose = sensor.camera_pose([1.0, 2.0, 0.5], math.pi / 2)
    assert isinstance(pose, CameraPose)
    np.testing.assert_allclose(pose.eye, [1.0, 2.0, 1.38])
    c, s = math.cos(math.radians(20)), math.sin(math.radians(20))
    np.testing.assert_allclose(pose.forward, [0, c, -s], atol=1e-12)  # yaw pi/2 looks along +y, down
    np.testing.assert_allclose(pose.right, [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(np.cross(pose.right, pose.up), -pose.forward, atol=1e-12)
    level = DepthSensor(room).camera_pose([0, 0, 0], 0.0)
    np.testing.assert_allclose(level.forward, [1, 0, 0])


@pytest.mark.parametrize("pitch,size,hfov", [(0.0, (64, 48), 90.0), (-20.0, (80, 45), 69.0)])
def test_scene_matches_brute_force_reference(room, pitch, size, hfov):
    settings = DepthSensorSettings(width=size[0], height=size[1], hfov_deg=hfov, pitch_deg=pitch)
    sensor = DepthSensor(room, settings)
    for position, yaw in ROOM_POSES:
        eye, dirs = camera_rays(settings, position, yaw)
        expected = normalize(brute_force_depth(room.triangles, eye, dirs), settings).reshape(size[1], size[0])
        image = sensor.render(position, yaw)
        assert image.shape == (size[1], size[0]) and image.dtype == np.float32
        assert agreement(image, expected, 1e-4) > 0.995


def test_real_scan_matches_brute_force_reference(shared_scenes):
    scene = load_scene(shared_scenes / "van-gogh-room.mesh.ply")
    settings = DepthSensorSettings(width=32, height=24, pitch_deg=-10.0)
    position = [scene.bounds[:, 0].mean(), scene.bounds[:, 1].mean(), scene.bounds[0, 2]]
    eye, dirs = camera_rays(settings, position, 0.7)
    expected = normalize(brute_force_depth(scene.triangles, eye, dirs), settings).reshape(24, 32)
    image = DepthSensor(scene, settings).render(position, 0.7)
    assert agreement(image, expected, 1e-4) > 0.995
    assert 0.02 < image.mean() < 0.98  # something in view, not everything clipped


@pytest.mark.parametrize("yaw", [0.0, 0.3])
def test_facing_wall_gives_constant_z_depth_not_ray_length(yaw):
    distance = 3.0
    sensor = DepthSensor(wall_scene(distance), DepthSensorSettings(width=33, height=21, pitch_deg=0.0))
    meters = sensor.render_meters([0.0, 0.0, 0.0], 0.0)
    np.testing.assert_allclose(meters, distance, rtol=1e-6)  # corners equal the center
    image = sensor.render([0.0, 0.0, 0.0], 0.0)
    np.testing.assert_allclose(image, distance / 10.0, rtol=1e-6)
    # turned by yaw, the wall is oblique: z-depth varies linearly across columns, equal in a column
    turned = sensor.render_meters([0.0, 0.0, 0.0], yaw)
    np.testing.assert_allclose(turned, turned[:1].repeat(21, axis=0), rtol=1e-6)
    f = sensor.settings.focal_px
    x = (np.arange(33) + 0.5 - 16.5) / f
    expected = distance / (math.cos(yaw) + x * math.sin(yaw))  # plane x = d in camera coordinates
    np.testing.assert_allclose(turned[10], expected, rtol=1e-5)


def test_normalization_and_clipping():
    settings = DepthSensorSettings(width=8, height=8, min_depth=1.0, max_depth=5.0)
    assert np.allclose(DepthSensor(wall_scene(3.0), settings).render([0, 0, 0], 0.0), 0.5)
    assert np.all(DepthSensor(wall_scene(7.0), settings).render([0, 0, 0], 0.0) == 1.0)  # beyond max
    assert np.all(DepthSensor(wall_scene(0.6), settings).render([0, 0, 0], 0.0) == 0.0)  # before min
    far = DepthSensor(wall_scene(12.0), DepthSensorSettings(width=8, height=8))
    assert np.all(far.render([0, 0, 0], 0.0) == 1.0)


@pytest.mark.parametrize("low,high", [(0.0, 1.7), (0.1, 2.2), (0.5, 1.2)])
def test_far_and_no_hit_pixels_are_exactly_one_for_any_range(low, high):
    """float32 rounding of (max - min) / (max - min) must not exceed 1."""
    sensor = DepthSensor(
        wall_scene(3.0, size=2.0), DepthSensorSettings(width=8, height=8, min_depth=low, max_depth=high)
    )
    assert np.all(sensor.render([0, 0, 0], 0.0) == 1.0)
    assert np.all(sensor.render([0, 0, 0], math.pi) == 1.0)


def test_no_hit_is_one():
    sensor = DepthSensor(wall_scene(3.0, size=2.0), DepthSensorSettings(width=16, height=16))
    away = sensor.render([0, 0, 0], math.pi)  # looking along -x, the wall is behind
    assert away.dtype == np.float32 and np.all(away == 1.0)
    assert np.isinf(sensor.render_meters([0, 0, 0], math.pi)).all()


def test_scene_far_from_origin_keeps_sub_millimeter_precision():
    offset = np.array([1e5 + 0.3137, -1e5 - 0.2718, 0.0])  # georeferenced scan (float32 spacing: 8 mm)
    wall = wall_scene(2.0021)
    scene = Scene.from_arrays(wall.vertices + offset, wall.faces, "far")
    sensor = DepthSensor(scene, DepthSensorSettings(width=16, height=16))
    np.testing.assert_allclose(sensor.render_meters(offset, 0.0), 2.0021, atol=1e-4)


# ----------------------------------------------------------------------------- actors


def test_cylinder_in_front_matches_analytic_depth_at_center_column():
    sensor = DepthSensor(wall_scene(8.0), DepthSensorSettings(width=65, height=33))
    actors = ActorSet.from_cylinders([[3.0, 0.0]], base_z=0.0, height=1.7, radius=0.25)
    meters = sensor.render_meters([0.0, 0.0, 0.0], 0.0, actors)
    assert meters[16, 32] == pytest.approx(3.0 - 0.25, abs=1e-5)  # odd width: column 32 is on axis
    # off-axis column: solve |t (1, x) - (3, 0)| = r for the entry t
    x = (34 + 0.5 - 32.5) / sensor.settings.focal_px
    a, b, c = 1 + x * x, -2 * 3.0, 9.0 - 0.25**2
    assert meters[16, 34] == pytest.approx((-b - math.sqrt(b * b - 4 * a * c)) / (2 * a), abs=1e-5)
    # the cylinder's top edge: rows above 1.7 m at the entry see the wall
    top_row = meters[:, 32] < 7.0
    heights = 0.88 + (33 / 2 - np.arange(33) - 0.5) / sensor.settings.focal_px * meters[:, 32]
    assert np.all(heights[top_row] <= 1.7 + 1e-6)
    assert sensor.render([0.0, 0.0, 0.0], 0.0, actors)[16, 32] == pytest.approx(0.275, abs=1e-6)


def test_actor_behind_wall_is_hidden_and_in_front_wins():
    sensor = DepthSensor(wall_scene(3.0), DepthSensorSettings(width=32, height=32))
    behind = ActorSet.from_cylinders([[4.0, 0.0]], 0.0)
    plain = sensor.render([0, 0, 0], 0.0)
    np.testing.assert_array_equal(sensor.render([0, 0, 0], 0.0, behind), plain)
    front = ActorSet.from_boxes([[2.0, 0.0, 0.9]], [0.2, 0.3, 0.9], 0.0)
    assert sensor.render_meters([0, 0, 0], 0.0, front)[16, 16] == pytest.approx(1.8, abs=1e-5)


def test_far_actors_are_in_metric_depth_on_both_paths():
    far = ActorSet.from_cylinders([[15.0, 0.0]], 0.0)  # beyond max_depth, in front of a 20 m wall
    for fast in (True, False):
        sensor = DepthSensor(wall_scene(20.0), DepthSensorSettings(width=17, height=9, level_fast_path=fast))
        assert sensor.render_meters([0, 0, 0], 0.0, far)[4, 8] == pytest.approx(15.0 - 0.22, abs=1e-4)
        assert sensor.render([0, 0, 0], 0.0, far)[4, 8] == 1.0


def test_camera_inside_an_actor_does_not_see_it():
    sensor = DepthSensor(wall_scene(3.0), DepthSensorSettings(width=16, height=16))
    around = ActorSet.from_cylinders([[0.0, 0.0]], 0.0, 1.7, 0.5)
    np.testing.assert_array_equal(sensor.render([0, 0, 0], 0.0, around), sensor.render([0, 0, 0], 0.0))


def test_level_fast_path_equals_general_path(room):
    fast = DepthSensor(room, DepthSensorSettings(width=96, height=72))
    general = DepthSensor(room, DepthSensorSettings(width=96, height=72, level_fast_path=False))
    humans = ActorSet.from_humans([[-1.0, 0.8], [1.2, -0.5]], 0.0)
    for position, yaw in ROOM_POSES:
        for actors in (MIXED_ACTORS, humans, MIXED_ACTORS.merged(humans)):
            a = fast.render_meters(position, yaw, actors)
            b = general.render_meters(position, yaw, actors)
            assert agreement(a, b, 1e-5) == 1.0
            assert (a < fast.render_meters(position, yaw)).sum() > 20  # the actors are in view


def test_kernels_agree_on_raw_images():
    """The two kernels alone, on an empty (inf) image, for random actors around the camera."""
    rng = np.random.default_rng(7)
    settings = DepthSensorSettings(width=40, height=30)
    sensor = DepthSensor(wall_scene(50.0), settings)
    n = 10
    actors = ActorSet.from_cylinders(
        rng.uniform(-4, 4, (n, 2)), rng.uniform(-0.5, 1.0, n), rng.uniform(0.2, 2.0, n), rng.uniform(0.1, 0.5, n)
    ).merged(
        ActorSet.from_boxes(
            np.c_[rng.uniform(-4, 4, (n, 2)), rng.uniform(0, 2, n)],
            rng.uniform(0.1, 0.6, (n, 3)),
            rng.uniform(-3, 3, n),
        )
    )
    x = (np.arange(40) + 0.5 - 20) / settings.focal_px
    y = (15 - np.arange(30) - 0.5) / settings.focal_px
    for yaw in np.linspace(0, 2 * math.pi, 7):
        pose = sensor.camera_pose([0.1, -0.2, 0.0], yaw)
        a = np.full((30, 40), np.inf, np.float32)
        b = a.copy()
        composite_level(a, actors, pose.eye, pose.forward, pose.right, x, y)
        composite_general(b, actors, pose.eye, pose.forward, pose.right, pose.up, x, y, settings.focal_px, 1e6)
        assert agreement(a, b, 1e-5) == 1.0


def test_level_kernel_culling_keeps_cylinders_at_the_view_edge():
    """Cylinders straddling, grazing and just outside the horizontal view wedge, near and far:
    the culled fast path draws exactly what the general per-ray path draws."""
    settings = DepthSensorSettings(width=48, height=32, hfov_deg=79.0)
    sensor = DepthSensor(wall_scene(50.0), settings)
    x = (np.arange(48) + 0.5 - 24) / settings.focal_px
    y = (16 - np.arange(32) - 0.5) / settings.focal_px
    pose = sensor.camera_pose([0.0, 0.0, 0.0], 0.0)  # looking along +x, right = -y
    edge = math.atan(abs(x[0]))  # the outermost column ray's angle
    radius = 0.3
    centers, drawn = [], 0
    for ahead in (0.5, 2.0, 6.0):
        for offset in (-1.2, -1.0, -0.98, -0.9, 0.0, 0.9, 0.98, 1.0, 1.2):  # edge-line distance / radius
            for side in (1, -1):
                # a point at perpendicular distance offset * radius outside the edge ray
                base = np.array([math.cos(edge), side * math.sin(edge)]) * ahead
                normal = np.array([-math.sin(edge), side * math.cos(edge)]) * side
                centers.append(base + normal * (offset * radius))
    for center in centers:
        actors = ActorSet.from_cylinders([center], -0.5, 2.0, radius)
        a = np.full((32, 48), np.inf, np.float32)
        b = a.copy()
        composite_level(a, actors, pose.eye, pose.forward, pose.right, x, y)
        composite_general(b, actors, pose.eye, pose.forward, pose.right, pose.up, x, y, settings.focal_px, 1e6)
        assert agreement(a, b, 1e-5) == 1.0, center
        drawn += np.isfinite(a).any()
    assert 0 < drawn < len(centers)  # some are in view, some are not


def test_level_kernel_candidate_rows_cover_every_hit():
    """The row pruning against the plain per-pixel test over all rows, actors above, below and
    around the camera height (caps seen from above and below), on a 127-row image (a level row)."""
    import scenekit.render.actors as kernels

    rng = np.random.default_rng(11)
    settings = DepthSensorSettings(width=64, height=127)
    sensor = DepthSensor(wall_scene(50.0), settings)
    x = (np.arange(64) + 0.5 - 32) / settings.focal_px
    y = (63.5 - np.arange(127) - 0.5) / settings.focal_px
    assert (y == 0.0).any()
    n = 40
    actors = ActorSet.from_cylinders(
        rng.uniform(-3, 3, (n, 2)), rng.uniform(-1.5, 1.5, n), rng.uniform(0.1, 1.0, n), rng.uniform(0.05, 0.5, n)
    )
    everything = lambda t0, t1, low, high, y_rows: (  # noqa: E731  every row of every pair
        np.repeat(np.arange(len(t0)), len(y_rows)),
        np.tile(np.arange(len(y_rows)), len(t0)),
    )
    for yaw in np.linspace(0, 2 * math.pi, 9):
        pose = sensor.camera_pose([0.0, 0.0, 0.0], yaw)
        pruned = np.full((127, 64), np.inf, np.float32)
        composite_level(pruned, actors, pose.eye, pose.forward, pose.right, x, y)
        full = np.full((127, 64), np.inf, np.float32)
        original, kernels._candidate_rows = kernels._candidate_rows, everything
        try:
            composite_level(full, actors, pose.eye, pose.forward, pose.right, x, y)
        finally:
            kernels._candidate_rows = original
        np.testing.assert_array_equal(pruned, full)
        assert np.isfinite(full).sum() > 50


def test_unchecked_actor_set_equals_the_checked_one():
    xy = np.array([[1.0, 2.0], [-0.5, 0.3]])
    checked = ActorSet.from_humans(xy, 0.1)
    fast = ActorSet.unchecked(
        cylinder_xy=checked.cylinder_xy,
        cylinder_base_z=checked.cylinder_base_z,
        cylinder_height=checked.cylinder_height,
        cylinder_radius=checked.cylinder_radius,
    )
    assert len(fast) == len(checked) == 6 and fast.box_count == 0
    for name in ("cylinder_xy", "cylinder_base_z", "box_center", "box_half_extents", "box_yaw", "z_low", "z_high"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(checked, name))
        assert getattr(fast, name).shape == getattr(checked, name).shape
    assert len(fast.merged(ActorSet.from_boxes([[0, 0, 0.5]], [0.1, 0.1, 0.1]))) == 7


def test_depth_frames_have_numpys_own_float32(room):
    """open3d's float32 dtype object is equivalent but not numpy's; ufunc.at (the actor kernels)
    is ~17x slower on it, so frames are handed out as plain float32 views."""
    sensor = DepthSensor(room, DepthSensorSettings(width=16, height=12))
    assert sensor.render_meters([0, 0, 0], 0.0).dtype is np.dtype(np.float32)
    assert sensor.render([0, 0, 0], 0.0, MIXED_ACTORS).dtype is np.dtype(np.float32)


@pytest.mark.parametrize("pitch", [0.0, -20.0])
def test_actors_match_brute_force_triangulated_reference(room, pitch):
    settings = DepthSensorSettings(width=64, height=48, pitch_deg=pitch, hfov_deg=80.0)
    sensor = DepthSensor(room, settings)
    triangles = np.concatenate([room.triangles] + [m.triangles for m in actor_meshes(MIXED_ACTORS)])
    for position, yaw in ROOM_POSES[:2]:
        eye, dirs = camera_rays(settings, position, yaw)
        expected = brute_force_depth(triangles, eye, dirs).reshape(48, 64)
        meters = sensor.render_meters(position, yaw, MIXED_ACTORS)
        assert agreement(meters, expected, 1e-3) > 0.995
        assert agreement(meters, sensor.render_meters(position, yaw), 1e-3) < 0.97  # actors visible


def test_paper_camera_actors_match_triangulated_actors_in_the_scene(room):
    """At the authors' 320 x 180 tilted camera: analytic actors == their meshes ray-cast by open3d."""
    settings = DepthSensorSettings.paper()
    meshes = [trimesh.Trimesh(room.vertices, room.faces)] + actor_meshes(MIXED_ACTORS)
    merged = trimesh.util.concatenate(meshes)
    with_meshes = DepthSensor(Scene.from_arrays(merged.vertices, merged.faces, "room+actors"), settings)
    analytic = DepthSensor(room, settings)
    for position, yaw in ROOM_POSES:
        expected = with_meshes.render(position, yaw)
        image = analytic.render(position, yaw, MIXED_ACTORS)
        assert agreement(image, expected, 1e-4) > 0.995


@pytest.mark.parametrize("pitch", [0.0, -20.0])
def test_actor_reaching_behind_the_camera_is_drawn(room, pitch):
    """A long box beside the agent, from behind the camera plane to in front of it."""
    side = ActorSet.from_boxes([[0.0, 0.6, 0.5]], [1.0, 0.2, 0.5], 0.1)
    settings = DepthSensorSettings(width=64, height=48, pitch_deg=pitch, level_fast_path=False)
    merged = trimesh.util.concatenate([trimesh.Trimesh(room.vertices, room.faces)] + actor_meshes(side))
    expected = DepthSensor(Scene.from_arrays(merged.vertices, merged.faces, "r"), settings).render_meters(
        [0, 0, 0], 0.0
    )
    image = DepthSensor(room, settings).render_meters([0, 0, 0], 0.0, side)
    assert agreement(image, expected, 1e-4) > 0.995
    assert (image[:, :16] < 0.6).mean() > 0.3  # the near part fills the left edge


def test_humans_are_legs_torso_and_head():
    humans = ActorSet.from_humans([[3.0, 0.0]], base_z=0.0, height=1.7, radius=0.22)
    assert humans.cylinder_count == 3
    assert humans.z_low.min() == 0.0 and humans.z_high.max() == pytest.approx(1.7)
    sensor = DepthSensor(wall_scene(8.0), DepthSensorSettings(width=128, height=128, pitch_deg=0.0, sensor_height=0.88))
    meters = sensor.render_meters([0, 0, 0], 0.0, humans)
    rows = 0.88 + (64 - np.arange(128) - 0.5) / 64 * 3.0  # approximate height seen in each row at 3 m
    width = (meters < 7.0).sum(axis=1)
    head, torso, legs = (
        width[np.argmin(np.abs(rows - 1.6))],
        width[np.argmin(np.abs(rows - 1.1))],
        width[np.argmin(np.abs(rows - 0.4))],
    )
    assert torso > legs > head > 0
    assert (meters[:, 64] < 7.0).sum() == pytest.approx(1.7 / 3.0 * 64, abs=3)


def test_render_batch_equals_single_renders(room):
    sensor = DepthSensor(room, DepthSensorSettings(width=48, height=40, pitch_deg=-20.0))
    positions = np.array([p for p, _ in ROOM_POSES])
    yaws = np.array([y for _, y in ROOM_POSES])
    batch = sensor.render_batch(positions, yaws, MIXED_ACTORS)
    assert batch.shape == (3, 40, 48) and batch.dtype == np.float32
    for i in range(3):
        np.testing.assert_array_equal(batch[i], sensor.render(positions[i], yaws[i], MIXED_ACTORS))
    per_frame = sensor.render_batch(positions, yaws, [MIXED_ACTORS, None, MIXED_ACTORS])
    np.testing.assert_array_equal(per_frame[1], sensor.render(positions[1], yaws[1]))
    np.testing.assert_array_equal(per_frame[2], batch[2])


@pytest.mark.parametrize("size", [(64, 64), (33, 17), (5, 1)])
def test_level_camera_rays_equal_the_full_product_bit_for_bit(size):
    """A level camera writes one image row of directions and the z column; a pitch of 1e-300 deg
    rounds to the same float32 camera basis but takes the full (right, up, forward) product."""
    scene = Scene.from_arrays(*_clutter(), "clutter")
    width, height = size
    level = DepthSensor(scene, DepthSensorSettings(width=width, height=height, min_depth=0.3, max_depth=6.0))
    full = DepthSensor(
        scene, DepthSensorSettings(width=width, height=height, min_depth=0.3, max_depth=6.0, pitch_deg=1e-300)
    )
    rng = np.random.default_rng(3)
    positions = np.column_stack([rng.uniform(-2.5, 2.5, (40, 2)), rng.uniform(0.0, 0.5, 40)])
    yaws = np.concatenate([rng.uniform(-4.0, 4.0, 36), [0.0, math.pi / 2, -math.pi, 1e-12]])
    frames = level.render_batch(positions, yaws)
    assert frames.tobytes() == full.render_batch(positions, yaws).tobytes()
    for k in range(0, 40, 13):
        assert level.render(positions[k], yaws[k]).tobytes() == frames[k].tobytes()
        assert (
            level.render_meters(positions[k], yaws[k]).tobytes() == full.render_meters(positions[k], yaws[k]).tobytes()
        )


def _clutter():
    """Vertices and faces of a 6 x 6 m room with 30 random boxes (walls, furniture at every height)."""
    rng = np.random.default_rng(11)
    room = trimesh.creation.box(extents=[6.0, 6.0, 2.5])
    room.apply_translation([0.0, 0.0, 1.25])
    parts = [room]
    for _ in range(30):
        block = trimesh.creation.box(extents=rng.uniform(0.1, 0.8, 3))
        block.apply_translation([*rng.uniform(-2.8, 2.8, 2), rng.uniform(0.0, 2.2)])
        parts.append(block)
    mesh = trimesh.util.concatenate(parts)
    return mesh.vertices, mesh.faces


def test_empty_batch_gives_empty_stack(room):
    sensor = DepthSensor(room, DepthSensorSettings(width=8, height=6))
    assert sensor.render_batch(np.zeros((0, 3)), np.zeros(0)).shape == (0, 6, 8)


def test_rendering_is_deterministic(room):
    settings = DepthSensorSettings(width=40, height=30)
    a = DepthSensor(room, settings).render(*ROOM_POSES[0], actors=MIXED_ACTORS)
    sensor = DepthSensor(room, settings)
    b = sensor.render(*ROOM_POSES[0], actors=MIXED_ACTORS)
    sensor.render(*ROOM_POSES[1])
    c = sensor.render(*ROOM_POSES[0], actors=MIXED_ACTORS)
    assert a.tobytes() == b.tobytes() == c.tobytes()


def test_depth_sensor_is_a_depth_source(room):
    sensor = DepthSensor(room, DepthSensorSettings(width=8, height=8))
    assert isinstance(sensor, DepthSource)
    assert "8x8" in repr(sensor)


# ----------------------------------------------------------------------------- bad input


def test_bad_render_inputs_raise_expected_vs_got(room):
    sensor = DepthSensor(room, DepthSensorSettings(width=8, height=8))
    with pytest.raises(DepthSensorError, match=r"position must have shape \(3,\), got \(2,\)"):
        sensor.render([0.0, 0.0], 0.0)
    with pytest.raises(DepthSensorError, match="position must be finite"):
        sensor.render([0.0, np.nan, 0.0], 0.0)
    with pytest.raises(DepthSensorError, match="position must be finite"):
        sensor.render(np.array([0.0, 0.0, np.inf]), 0.0)  # an env's own float64 pose
    with pytest.raises(DepthSensorError, match="yaw must be a number"):
        sensor.render([0.0, 0.0, 0.0], "north")
    with pytest.raises(DepthSensorError, match=r"positions must have shape \(n, 3\), got \(2, 2\)"):
        sensor.render_batch(np.zeros((2, 2)), np.zeros(2))
    with pytest.raises(DepthSensorError, match=r"yaws must have shape \(2,\), got \(3,\)"):
        sensor.render_batch(np.zeros((2, 3)), np.zeros(3))
    with pytest.raises(DepthSensorError, match="expected 2, got 1"):
        sensor.render_batch(np.zeros((2, 3)), np.zeros(2), [None])
    with pytest.raises(DepthSensorError, match="actors must be an ActorSet or None, got list"):
        sensor.render([0, 0, 0], 0.0, [[1.0, 2.0]])
    with pytest.raises(DepthSensorError, match="scene must be a scenekit.Scene"):
        DepthSensor("room.glb")
    with pytest.raises(DepthSensorError, match="settings must be DepthSensorSettings"):
        DepthSensor(room, {"width": 8})


def test_bad_actor_sets_raise():
    with pytest.raises(DepthSensorError, match=r"cylinder xy must have shape \(n, 2\), got \(3,\)"):
        ActorSet.from_cylinders([1.0, 2.0, 3.0], 0.0)
    with pytest.raises(DepthSensorError, match=r"cylinder_radius must be > 0"):
        ActorSet.from_cylinders([[1.0, 2.0]], 0.0, 1.7, -0.2)
    with pytest.raises(DepthSensorError, match=r"cylinder_height must have shape \(2,\), got \(3,\)"):
        ActorSet(
            cylinder_xy=np.zeros((2, 2)),
            cylinder_base_z=np.zeros(2),
            cylinder_height=np.ones(3),
            cylinder_radius=np.ones(2),
        )
    with pytest.raises(DepthSensorError, match=r"box_half_extents must have shape \(1, 3\)"):
        ActorSet(box_center=np.zeros((1, 3)), box_half_extents=np.ones((1, 2)), box_yaw=np.zeros(1))
    with pytest.raises(DepthSensorError, match="finite"):
        ActorSet.from_boxes([[np.inf, 0, 0]], [0.1, 0.1, 0.1])
    assert len(ActorSet()) == 0


def test_settings_mount_defaults_to_the_locobot_camera_and_for_robot_takes_another():
    from scenekit.robot import LOCOBOT, RobotSpec

    s = DepthSensorSettings()
    assert (s.sensor_height, s.pitch_deg) == (LOCOBOT.camera_height, LOCOBOT.camera_pitch_deg) == (0.88, 0.0)
    tilted = DepthSensorSettings.for_robot(RobotSpec(camera_height=1.2, camera_pitch_deg=-20.0), width=64)
    assert (tilted.sensor_height, tilted.pitch_deg, tilted.width, tilted.height) == (1.2, -20.0, 64, 128)
    with pytest.raises(DepthSensorError, match=r"DepthSensorSettings.width: expected an int in \[1, 4096\], got 0"):
        DepthSensorSettings(width=0)
    with pytest.raises(DepthSensorError, match=r"DepthSensorSettings.hfov_deg: expected a number in \(0, 170\], got 0"):
        DepthSensorSettings(hfov_deg=0)
