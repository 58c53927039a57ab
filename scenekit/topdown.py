"""Top-down maps of a navmesh: navigable area per island, obstacles, start/goal/path.

The image looks straight down the world -z axis with +x to the right and +y up.
Where several layers share a column (a bridge over a floor) the highest navigable
layer is shown, as seen from above.
"""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw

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


def island_map(navmesh) -> np.ndarray:
    """(ny, nx) int32: island id of the highest navigable layer of each column, -1 where none.

    Row ``j`` is world y = origin_y + (j + 0.5) * cell_size (row 0 is the lowest y).
    """
    grids = navmesh.layer_grids()
    height = np.where(np.isnan(grids.height), -np.inf, grids.height)
    top = np.argmax(height, axis=0)  # highest layer per column
    island = np.take_along_axis(grids.island, top[None], axis=0)[0]
    return np.where(np.isfinite(height.max(axis=0)), island, -1).astype(np.int32)


def render_topdown(navmesh, start=None, goal=None, path=None, pixels_per_meter: float = 40.0) -> Image.Image:
    """Draw the navmesh from above as an RGB ``PIL.Image``.

    Parameters
    ----------
    navmesh : scenekit.navmesh.NavMesh
    start, goal : (3,) or (2,) float, optional
        World positions, meters, drawn as a green and a red disc.
    path : (k, 3) or (k, 2) float, optional
        A polyline in world coordinates (e.g. ``navmesh.shortest_path``), drawn in blue.
    pixels_per_meter : float
        Output resolution.
    """
    if not pixels_per_meter > 0:
        raise ValueError(f"pixels_per_meter must be > 0, got {pixels_per_meter}")
    islands = island_map(navmesh)
    rgb = np.empty(islands.shape + (3,), dtype=np.uint8)
    rgb[:] = OBSTACLE_COLOR
    walkable = islands >= 0
    rgb[walkable] = ISLAND_COLORS[islands[walkable] % len(ISLAND_COLORS)]
    rgb = rgb[::-1]  # row 0 at the top of the image = highest y
    ny, nx = islands.shape
    scale = pixels_per_meter * navmesh.cell_size
    size = (max(1, int(round(nx * scale))), max(1, int(round(ny * scale))))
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
    return image
