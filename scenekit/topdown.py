"""Top-down maps of a navmesh: navigable area per island, obstacles, start/goal/path, per floor.

The map looks straight down the world -z axis with +x to the right and +y up.
Where several layers share a column (a bridge over a floor, the storeys of a house)
the highest navigable layer is shown, as seen from above, unless one floor is asked
for: :func:`floor_levels` finds the storeys (heights with a large flat navigable
area, at least the agent's height apart) and ``render_topdown(..., floor=k)`` draws
the cells of storey ``k`` only (0 = the lowest).

:func:`render_topdown` adds a title band above the map and a legend with a scale bar
below it. The image size is checked before anything is drawn: a map over
``MAX_PIXELS`` raises :class:`TopdownError` naming ``pixels_per_meter`` and the
largest value that fits.
"""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw, ImageFont

#: Island colors (RGB), island k uses entry k % len.
ISLAND_COLORS = np.array(
    [
        [196, 222, 242],
        [200, 236, 196],
        [246, 222, 190],
        [226, 204, 238],
        [246, 238, 180],
        [190, 232, 228],
        [238, 200, 208],
        [214, 214, 214],
    ],
    dtype=np.uint8,
)
OBSTACLE_COLOR = (48, 52, 60)
START_COLOR = (30, 160, 60)
GOAL_COLOR = (220, 40, 40)
PATH_COLOR = (40, 90, 220)
TEXT_COLOR = (20, 20, 24)
BAND_COLOR = (250, 250, 250)
#: Largest map (pixels, width x height) render_topdown draws: 64 Mpixel, ~190 MB as RGB.
MAX_PIXELS = 64_000_000
#: Height of a text line in the title and legend bands, pixels.
LINE_PX = 16
#: Narrowest image, pixels: room for the title, legend and scale bar beside a small map.
MIN_WIDTH_PX = 360
#: Islands listed in the legend (the rest are summed up as "+N more").
LEGEND_ISLANDS = 6
#: Height bin for finding storeys, meters, and the share of the largest bin's area a storey needs.
LEVEL_BIN_M = 0.1
LEVEL_MIN_SHARE = 0.1


class TopdownError(ValueError):
    """A top-down map cannot be drawn as asked; the message names the option and the problem."""


def floor_levels(navmesh, min_area: float = 1.0) -> np.ndarray:
    """(k,) float64: floor heights of the storeys, meters, ascending (at least one).

    A storey is a height with a large flat navigable area: the cell heights are binned
    by ``LEVEL_BIN_M``; bins holding at least ``min_area`` m^2 and ``LEVEL_MIN_SHARE`` of
    the largest bin are candidates, and candidates less than the agent's height
    (``navmesh.settings.agent_height``) apart are one storey, at its largest bin. Stairs
    and ramps between storeys are too small per bin to count; rolling terrain gives
    one storey or a few.
    """
    z = navmesh.cell_z
    cell_area = navmesh.cell_size**2
    bins = np.floor((z - z.min()) / LEVEL_BIN_M).astype(np.int64)
    area = np.bincount(bins) * cell_area
    candidates = np.flatnonzero((area >= min_area) & (area >= LEVEL_MIN_SHARE * area.max()))
    if len(candidates) == 0:
        candidates = np.array([int(np.argmax(area))])
    heights = z.min() + (candidates + 0.5) * LEVEL_BIN_M
    new_storey = np.concatenate([[True], np.diff(heights) >= navmesh.settings.agent_height])
    storey = np.cumsum(new_storey) - 1
    levels = []
    for k in range(int(storey[-1]) + 1):
        members = candidates[storey == k]
        top_bin = members[np.argmax(area[members])]
        levels.append(float(np.median(z[bins == top_bin])))
    return np.array(levels)


def cell_floors(navmesh, levels: np.ndarray | None = None) -> np.ndarray:
    """(n,) int64: the storey of each navigable cell (nearest of ``levels``, default :func:`floor_levels`)."""
    levels = floor_levels(navmesh) if levels is None else np.asarray(levels, dtype=np.float64)
    return np.argmin(np.abs(navmesh.cell_z[:, None] - levels[None, :]), axis=1).astype(np.int64)


def island_map(navmesh, floor: int | None = None) -> np.ndarray:
    """(ny, nx) int32: island id of the highest navigable layer of each column, -1 where none.

    With ``floor`` (a storey index of :func:`floor_levels`) only that storey's cells count.
    Row ``j`` is world y = origin_y + (j + 0.5) * cell_size (row 0 is the lowest y).
    """
    grids = navmesh.layer_grids()
    height = np.where(np.isnan(grids.height), -np.inf, grids.height)
    if floor is not None:
        mine = np.zeros(grids.height.shape, dtype=bool)
        on_floor = cell_floors(navmesh) == floor
        mine[navmesh.cell_layer[on_floor], navmesh.cell_j[on_floor], navmesh.cell_i[on_floor]] = True
        height = np.where(mine, height, -np.inf)
    top = np.argmax(height, axis=0)  # highest layer per column
    island = np.take_along_axis(grids.island, top[None], axis=0)[0]
    return np.where(np.isfinite(height.max(axis=0)), island, -1).astype(np.int32)


def map_size(navmesh, pixels_per_meter: float, option: str = "pixels_per_meter") -> tuple[int, int]:
    """(width, height) in pixels of the map part of :func:`render_topdown`.

    Raises
    ------
    TopdownError
        When ``pixels_per_meter`` is not a positive number or the map would exceed
        ``MAX_PIXELS``; the message names ``option`` (the argument, or a command-line
        flag), the size the map would have and the largest value that fits.
    """
    if isinstance(pixels_per_meter, bool) or not isinstance(pixels_per_meter, (int, float, np.integer, np.floating)):
        raise TopdownError(f"{option} must be a number > 0, got {pixels_per_meter!r}")
    if not (np.isfinite(pixels_per_meter) and pixels_per_meter > 0):
        raise TopdownError(f"{option} must be a finite number > 0, got {pixels_per_meter!r}")
    ny, nx = navmesh.shape
    width_m, height_m = nx * navmesh.cell_size, ny * navmesh.cell_size
    width, height = max(1, round(width_m * pixels_per_meter)), max(1, round(height_m * pixels_per_meter))
    if width * height > MAX_PIXELS:
        fits = np.sqrt(MAX_PIXELS / (width_m * height_m))
        raise TopdownError(
            f"{option} {pixels_per_meter:g} would make a {width:,} x {height:,} pixel map of the "
            f"{width_m:.1f} x {height_m:.1f} m navmesh ({width * height * 3 / 1e9:.3g} GB as RGB), over the "
            f"{MAX_PIXELS / 1e6:g} Mpixel limit; use at most {np.floor(fits * 10) / 10:g}"
        )
    return width, height


def render_topdown(
    navmesh, start=None, goal=None, path=None, pixels_per_meter: float = 40.0, floor: int | None = None
) -> Image.Image:
    """Draw the navmesh from above as an RGB ``PIL.Image``, with a title, legend and scale bar.

    Parameters
    ----------
    navmesh : scenekit.navmesh.NavMesh
    start, goal : (3,) or (2,) float, optional
        World positions, meters, drawn as a green and a red disc.
    path : (k, 3) or (k, 2) float, optional
        A polyline in world coordinates (e.g. ``navmesh.shortest_path``), drawn in blue.
    pixels_per_meter : float
        Map resolution; the map may have at most ``MAX_PIXELS`` pixels (:func:`map_size`).
    floor : int or None
        Draw only storey ``floor`` of :func:`floor_levels` (0 = lowest); None draws every
        storey, the highest on top.

    Raises
    ------
    TopdownError
        A bad or too large ``pixels_per_meter``, or a ``floor`` the navmesh does not have.
    """
    size = map_size(navmesh, pixels_per_meter)
    levels = floor_levels(navmesh)
    if floor is not None and not (isinstance(floor, (int, np.integer)) and 0 <= floor < len(levels)):
        raise TopdownError(f"floor must be an int in 0..{len(levels) - 1} ({_levels_text(levels)}), got {floor!r}")
    islands = island_map(navmesh, floor)
    rgb = np.empty(islands.shape + (3,), dtype=np.uint8)
    rgb[:] = OBSTACLE_COLOR
    walkable = islands >= 0
    rgb[walkable] = ISLAND_COLORS[islands[walkable] % len(ISLAND_COLORS)]
    rgb = rgb[::-1]  # row 0 at the top of the image = highest y
    image = Image.fromarray(rgb).resize(size, Image.NEAREST)

    def to_px(points) -> list[tuple[float, float]]:
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))[:, :2]
        u = (p[:, 0] - navmesh.origin[0]) * pixels_per_meter
        v = size[1] - (p[:, 1] - navmesh.origin[1]) * pixels_per_meter
        return list(zip(u.tolist(), v.tolist()))

    draw = ImageDraw.Draw(image)
    radius = max(3.0, 0.2 * pixels_per_meter)
    if path is not None and len(path) >= 2:
        draw.line(to_px(path), fill=PATH_COLOR, width=max(2, int(0.06 * pixels_per_meter)))
    for point, color in ((start, START_COLOR), (goal, GOAL_COLOR)):
        if point is not None:
            ((u, v),) = to_px(point)
            draw.ellipse([u - radius, v - radius, u + radius, v + radius], fill=color, outline=(0, 0, 0))
    if floor is None:
        title = f"{navmesh.scene_name}: " + (
            f"{len(levels)} floors, highest on top (floor=K / --floor K: one; {_levels_text(levels)})"
            if len(levels) > 1
            else f"floor at z {levels[0]:.2f} m"
        )
    else:
        title = f"{navmesh.scene_name}: floor {floor} of {len(levels)} (z {levels[floor]:.2f} m)"
    shown = np.unique(islands[walkable])
    markers = [(c, n) for c, n, p in ((START_COLOR, "start", start), (GOAL_COLOR, "goal", goal)) if p is not None]
    markers += [(PATH_COLOR, "path")] if path is not None and len(path) >= 2 else []
    return _annotate(image, navmesh, title, shown, markers, pixels_per_meter)


def _levels_text(levels: np.ndarray) -> str:
    return ", ".join(f"{k}: z {z:.2f} m" for k, z in enumerate(levels))


def _annotate(image, navmesh, title, islands, markers, pixels_per_meter) -> Image.Image:
    """The map with a title band above it and a legend band (islands, markers, scale bar) below."""
    font = ImageFont.load_default()
    pad = 6
    entries = [
        (tuple(int(c) for c in ISLAND_COLORS[k % len(ISLAND_COLORS)]), _island_text(navmesh, k)) for k in islands
    ]
    if len(entries) > LEGEND_ISLANDS:
        entries = entries[:LEGEND_ISLANDS] + [(None, f"+{len(entries) - LEGEND_ISLANDS} more islands")]
    entries += [(OBSTACLE_COLOR, "not navigable")] + list(markers)
    width = max(image.width, MIN_WIDTH_PX)
    per_row = max(1, (width - 2 * pad) // 180)
    rows = -(-len(entries) // per_row)
    legend_h = (rows + 2) * LINE_PX + 2 * pad
    out = Image.new("RGB", (width, LINE_PX + 2 * pad + image.height + legend_h), BAND_COLOR)
    out.paste(image, (0, LINE_PX + 2 * pad))
    draw = ImageDraw.Draw(out)
    draw.text((pad, pad), _fit(draw, font, title, width - 2 * pad), fill=TEXT_COLOR, font=font)
    y0 = LINE_PX + 2 * pad + image.height + pad
    for n, (color, text) in enumerate(entries):
        x, y = pad + (n % per_row) * 180, y0 + (n // per_row) * LINE_PX
        if color is not None:
            draw.rectangle([x, y + 2, x + 10, y + 12], fill=color, outline=(0, 0, 0))
        draw.text((x + 14, y), text, fill=TEXT_COLOR, font=font)
    # scale bar: a round length near a quarter of the map's width
    meters = _nice_length(0.25 * image.width / pixels_per_meter)
    bar = meters * pixels_per_meter
    y = y0 + rows * LINE_PX + LINE_PX // 2
    draw.rectangle([pad, y, pad + bar, y + 4], fill=TEXT_COLOR)
    draw.text((pad + bar + 6, y - 5), f"{meters:g} m   ({pixels_per_meter:g} px/m)", fill=TEXT_COLOR, font=font)
    return out


def _island_text(navmesh, k: int) -> str:
    island = navmesh.islands[int(k)]
    return f"island {island.id}: {island.area_m2:.1f} m^2"


def _nice_length(meters: float) -> float:
    """The largest 1, 2 or 5 x 10^k not above ``meters`` (at least 1 mm)."""
    meters = max(meters, 1e-3)
    power = 10.0 ** np.floor(np.log10(meters))
    return float(max(m * power for m in (1, 2, 5) if m * power <= meters * (1 + 1e-9)))


def _fit(draw, font, text: str, width: int) -> str:
    """``text`` cut with an ellipsis to fit ``width`` pixels."""
    if draw.textlength(text, font=font) <= width:
        return text
    while text and draw.textlength(text + "...", font=font) > width:
        text = text[:-1]
    return text + "..."
