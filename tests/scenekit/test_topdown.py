"""scenekit.topdown: storeys, per-floor maps, title/legend/scale bar, and the image-size bound."""

import numpy as np
import pytest
from PIL import Image

from scenekit.cli import main
from scenekit.navmesh import build_navmesh
from scenekit.topdown import (
    BAND_COLOR,
    ISLAND_COLORS,
    LINE_PX,
    MAX_PIXELS,
    OBSTACLE_COLOR,
    TopdownError,
    floor_levels,
    island_map,
    map_size,
    render_topdown,
)
from tests.meshes import closed_room, quad, scene_of, write_parts

#: Ground floor 6 x 4 m; the upper storey (floor 2.48 m up, on a 5 cm slab) covers only x < 3 m.
HOUSE = closed_room(6.0, 4.0, 0.0, 2.43) + closed_room(3.0, 4.0, 2.48, 2.43)


@pytest.fixture(scope="module")
def house():
    return build_navmesh(scene_of(*HOUSE, name="house"))


def test_floor_levels_finds_both_storeys_and_one_for_a_flat_room(house):
    np.testing.assert_allclose(floor_levels(house), [0.0, 2.48], atol=0.01)
    assert len(floor_levels(build_navmesh(scene_of(quad(0, 0, 5, 5))))) == 1


def test_island_map_of_one_floor_holds_only_its_cells(house):
    cells = {k: int((island_map(house, floor=k) >= 0).sum()) for k in (0, 1)}
    cell = house.cell_size**2
    assert cells[0] * cell == pytest.approx(5.6 * 3.6, rel=0.02)
    assert cells[1] * cell == pytest.approx(2.6 * 3.6, rel=0.02)
    both = island_map(house)  # every floor, the highest on top
    assert int((both >= 0).sum()) == cells[0]


def _pixel(image, navmesh, x, y, ppm=40.0):
    """RGB of the map pixel over world (x, y); the map starts below the title band."""
    u = int((x - navmesh.origin[0]) * ppm)
    v = LINE_PX + 12 + int(navmesh.shape[0] * navmesh.cell_size * ppm - (y - navmesh.origin[1]) * ppm)
    return tuple(int(c) for c in np.asarray(image)[v, u])


def test_render_one_floor_draws_only_that_floor(house):
    ground, upper = render_topdown(house, floor=0), render_topdown(house, floor=1)
    island_color = {tuple(int(c) for c in color) for color in ISLAND_COLORS}
    assert _pixel(ground, house, 4.5, 2.0) in island_color  # ground floor under the open roof
    assert _pixel(upper, house, 4.5, 2.0) == OBSTACLE_COLOR  # no upper floor there
    assert _pixel(upper, house, 1.5, 2.0) in island_color
    with pytest.raises(TopdownError, match=r"floor must be an int in 0..1 \(0: z 0.00 m, 1: z 2.48 m\), got 2"):
        render_topdown(house, floor=2)


def test_render_has_a_title_a_legend_and_a_scale_bar(house):
    ppm = 40.0
    image = render_topdown(house, start=[1.0, 1.0, 0.0], goal=[5.0, 3.0, 0.0], pixels_per_meter=ppm, floor=0)
    width, height = map_size(house, ppm)
    rgb = np.asarray(image)
    assert image.width >= width and image.height > height + 3 * LINE_PX
    title = rgb[: LINE_PX + 12]
    assert (title != BAND_COLOR).any(axis=2).any()  # text in the title band
    legend = rgb[LINE_PX + 12 + height :]
    swatch = tuple(int(c) for c in ISLAND_COLORS[0])
    assert (legend == swatch).all(axis=2).any() and (legend == OBSTACLE_COLOR).all(axis=2).any()
    # the scale bar: the longest dark run, 1, 2 or 5 x 10^k m near a quarter of the map: 0.25 x 6.3 m -> 1 m
    dark = np.pad((legend < 40).all(axis=2), ((0, 0), (1, 1))).astype(np.int8)
    edges = np.diff(dark, axis=1)
    run = max((np.flatnonzero(row < 0) - np.flatnonzero(row > 0)).max(initial=0) for row in edges)
    assert run == int(1.0 * ppm) + 1  # inclusive rectangle ends


def test_a_huge_resolution_is_refused_before_any_pixel_is_drawn(house):
    with pytest.raises(
        TopdownError, match=r"pixels_per_meter 100000 would make a 630,000 x 430,000 pixel map.*use at most"
    ):
        render_topdown(house, pixels_per_meter=1e5)
    fits = float(str(pytest.raises(TopdownError, map_size, house, 1e5).value).rsplit(" ", 1)[1])
    width, height = map_size(house, fits)
    assert width * height <= MAX_PIXELS
    for bad in (0.0, -1.0, float("nan"), "40"):
        with pytest.raises(TopdownError, match="pixels_per_meter must be a"):
            map_size(house, bad)


@pytest.fixture()
def house_file(tmp_path):
    return write_parts(tmp_path / "house.ply", HOUSE)


def test_cli_refuses_a_huge_map_naming_the_option_and_writes_nothing(house_file, tmp_path, capsys):
    out = tmp_path / "maps" / "map.png"
    args = ["topdown", house_file, "--up", "z", "--out", str(out), "--pixels-per-meter", "1e5"]
    assert main(args) == 1
    err = capsys.readouterr().err
    assert "scenekit: error: --pixels-per-meter 100000 would make a" in err and "use at most" in err
    assert not out.parent.exists()


def test_cli_writes_one_image_per_floor(house_file, tmp_path, capsys):
    out = tmp_path / "map.png"
    assert main(["topdown", house_file, "--up", "z", "--out", str(out), "--floor", "each"]) == 0
    written = sorted(p.name for p in tmp_path.glob("map*.png"))
    assert written == ["map_floor0.png", "map_floor1.png"]
    ground = np.asarray(Image.open(tmp_path / "map_floor0.png").convert("RGB"))
    upper = np.asarray(Image.open(tmp_path / "map_floor1.png").convert("RGB"))
    assert (ground == OBSTACLE_COLOR).all(axis=2).sum() < (upper == OBSTACLE_COLOR).all(axis=2).sum()
    assert main(["topdown", house_file, "--up", "z", "--out", str(tmp_path / "one.png"), "--floor", "1"]) == 0
    assert np.array_equal(np.asarray(Image.open(tmp_path / "one.png").convert("RGB")), upper)


def test_cli_names_the_floors_there_are(house_file, tmp_path, capsys):
    out = tmp_path / "map.png"
    assert main(["topdown", house_file, "--up", "z", "--out", str(out), "--floor", "3"]) == 1
    assert "--floor 3: 'house' has 2 floor(s): 0 (z 0.00 m), 1 (z 2.48 m)" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(SystemExit):
        main(["topdown", house_file, "--out", str(out), "--floor", "upstairs"])
    assert "expected all, each or a floor index" in capsys.readouterr().err
