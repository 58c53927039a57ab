"""Top-down episode plots (the paper's Figure 2) and depth-frame GIFs.

:func:`plot_episode` draws the navmesh from above (world +x right, +y up, meters): the
agent's island light, other islands grey, obstacles and non-navigable space dark (from
``navmesh.layer_grids()`` via ``scenekit.topdown.island_map``: the highest navigable
layer of each column), every pedestrian's trajectory in red, the agent's in blue, the
start as a green disc and the goal as a gold star inside its 0.2 m success circle.

matplotlib runs through its Agg canvas on a private ``Figure`` (no pyplot, no global
state), so plots can be written from worker processes without a display.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["AGENT_COLOR", "PEDESTRIAN_COLOR", "EpisodePlotError", "plot_episode", "save_depth_gif"]

#: RGB in [0, 1].
AGENT_COLOR = (0.10, 0.25, 0.95)
PEDESTRIAN_COLOR = (0.90, 0.10, 0.10)
START_COLOR = (0.10, 0.65, 0.25)
GOAL_COLOR = (1.00, 0.80, 0.10)
ISLAND_COLOR = (0.94, 0.94, 0.92)
OTHER_ISLAND_COLOR = (0.70, 0.70, 0.70)
OBSTACLE_COLOR = (0.18, 0.19, 0.22)
SUCCESS_RADIUS_M = 0.2
MARGIN_M = 0.5


class EpisodePlotError(ValueError):
    """Bad plot input: the message names the argument, the expected and the received shape."""


def _points(value, name: str, ndim: int, optional: bool = False):
    if value is None and optional:
        return None
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise EpisodePlotError(f"{name} must be numeric, got {value!r}") from None
    want = {1: "(2,) or (3,)", 2: "(T, 2) or (T, 3)", 3: "(T, n, 2) or (T, n, 3)"}[ndim]
    if arr.ndim != ndim or arr.shape[-1] not in (2, 3) or (ndim > 1 and arr.shape[0] == 0):
        raise EpisodePlotError(f"{name} must have shape {want} (meters, world frame), got {arr.shape}")
    if ndim < 3 and not np.isfinite(arr).all():
        raise EpisodePlotError(f"{name} must be finite")
    return arr[..., :2]


def plot_episode(
    navmesh,
    agent_xy,
    pedestrian_xy,
    goal_xy,
    out_png,
    start_xy=None,
    title=None,
    island: int | None = None,
    size_px: tuple[int, int] = (640, 640),
    dpi: int = 100,
    legend: bool = True,
) -> Path:
    """Write a top-down PNG of one episode.

    Parameters
    ----------
    navmesh : scenekit.navmesh.NavMesh
    agent_xy : (T, 2) or (T, 3) float
        Agent positions per step, meters, world frame (z ignored).
    pedestrian_xy : (T, n, 2) or (T, n, 3) float, or None
        Pedestrian positions per step (``Crowd.history``); None = no pedestrians. NaN
        entries (a pedestrian absent at that step) break its line.
    goal_xy : (2,) or (3,) float
        The goal, meters.
    out_png : str or Path
        Output file (parent folders are created).
    start_xy : (2,) or (3,) float, optional
        The start; default ``agent_xy[0]``.
    title : str, optional
    island : int, optional
        Island drawn light; default the island under the start (all navigable cells when
        the start lies on none).
    size_px : (width, height)
        Image size, pixels, each 64..4096.
    dpi : int
        Resolution used to lay out fonts and lines, 20..600.
    legend : bool
        Draw the legend (placed where it hides the least).

    Returns
    -------
    Path of the written PNG.

    Raises
    ------
    EpisodePlotError
        Malformed arrays or sizes.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    from scenekit.topdown import island_map

    agent = _points(agent_xy, "agent_xy", 2)
    peds = _points(pedestrian_xy, "pedestrian_xy", 3, optional=True)
    goal = _points(goal_xy, "goal_xy", 1)
    start = agent[0] if start_xy is None else _points(start_xy, "start_xy", 1)
    if peds is not None and peds.shape[0] != agent.shape[0]:
        raise EpisodePlotError(f"pedestrian_xy must hold T = {agent.shape[0]} steps like agent_xy, got {peds.shape[0]}")
    width, height = (int(v) for v in size_px)
    if not (64 <= width <= 4096 and 64 <= height <= 4096) or not 20 <= int(dpi) <= 600:
        raise EpisodePlotError(
            f"size_px must be (width, height) in 64..4096 pixels and dpi in 20..600, got {size_px!r}, {dpi!r}"
        )

    islands = island_map(navmesh)  # (ny, nx), row 0 = lowest y
    cs, (x0, y0) = navmesh.cell_size, navmesh.origin
    if island is None:
        i, j = np.floor((start - (x0, y0)) / cs).astype(int)
        inside = 0 <= j < islands.shape[0] and 0 <= i < islands.shape[1]
        island = int(islands[j, i]) if inside else -1
    rgb = np.empty(islands.shape + (3,))
    rgb[:] = OBSTACLE_COLOR
    rgb[islands >= 0] = OTHER_ISLAND_COLOR
    mine = islands == island if island >= 0 else islands >= 0
    rgb[mine] = ISLAND_COLOR
    extent = (x0, x0 + islands.shape[1] * cs, y0, y0 + islands.shape[0] * cs)

    figure = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    FigureCanvasAgg(figure)
    axes = figure.add_axes((0.1, 0.08, 0.87, 0.84 if title else 0.88))
    axes.imshow(rgb, origin="lower", extent=extent, interpolation="nearest")
    if peds is not None:
        for k in range(peds.shape[1]):
            axes.plot(peds[:, k, 0], peds[:, k, 1], color=PEDESTRIAN_COLOR, linewidth=1.5, solid_capstyle="round")
        axes.plot(peds[0, :, 0], peds[0, :, 1], "o", color=PEDESTRIAN_COLOR, markersize=3)
    axes.plot(agent[:, 0], agent[:, 1], color=AGENT_COLOR, linewidth=2.2, solid_capstyle="round")
    axes.add_patch(Circle(tuple(goal), SUCCESS_RADIUS_M, fill=False, edgecolor="black", linewidth=1))
    axes.plot(*start, "o", color=START_COLOR, markersize=9, markeredgecolor="black")
    axes.plot(*goal, "*", color=GOAL_COLOR, markersize=15, markeredgecolor="black")

    # frame the light island plus everything drawn
    js, is_ = np.nonzero(mine)
    xs = [agent[:, 0], [start[0], goal[0]]]
    ys = [agent[:, 1], [start[1], goal[1]]]
    if len(js):
        xs.append(x0 + np.array([is_.min(), is_.max() + 1]) * cs)
        ys.append(y0 + np.array([js.min(), js.max() + 1]) * cs)
    if peds is not None and np.isfinite(peds).any():
        xs.append(peds[..., 0][np.isfinite(peds[..., 0])])
        ys.append(peds[..., 1][np.isfinite(peds[..., 1])])
    xs, ys = np.concatenate(xs), np.concatenate(ys)
    axes.set_xlim(xs.min() - MARGIN_M, xs.max() + MARGIN_M)
    axes.set_ylim(ys.min() - MARGIN_M, ys.max() + MARGIN_M)
    axes.set_aspect("equal", adjustable="box")
    axes.set_facecolor(OBSTACLE_COLOR)
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    if title:
        axes.set_title(title)
    handles = [
        Line2D([], [], color=AGENT_COLOR, linewidth=2.2, label="agent"),
        Line2D([], [], marker="o", linestyle="", color=START_COLOR, markeredgecolor="black", label="start"),
        Line2D(
            [], [], marker="*", linestyle="", color=GOAL_COLOR, markeredgecolor="black", markersize=12, label="goal"
        ),
    ]
    if peds is not None:
        handles.insert(1, Line2D([], [], color=PEDESTRIAN_COLOR, linewidth=1.5, label="pedestrians"))
    if legend:
        axes.legend(handles=handles, loc="best", fontsize="small", framealpha=0.85)

    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, dpi=dpi, format="png")
    return out


def save_depth_gif(frames, path, fps: float = 10.0) -> Path:
    """Write depth frames as a looping grey-scale GIF (white = far).

    Parameters
    ----------
    frames : (T, H, W) float in [0, 1]
        Normalized depth images (``DepthSensor.render``), T >= 1.
    path : str or Path
        Output ``.gif`` file (parent folders are created).
    fps : float
        Frames per second, (0, 100]; 10 = the agent's control rate.

    Raises
    ------
    EpisodePlotError
        Wrong shape, values outside [0, 1] or NaN, bad fps.
    """
    from PIL import Image

    frames = np.asarray(frames, dtype=np.float32)
    if frames.ndim != 3 or frames.shape[0] == 0:
        raise EpisodePlotError(f"frames must have shape (T, H, W) with T >= 1, got {frames.shape}")
    if not np.isfinite(frames).all() or frames.min() < 0.0 or frames.max() > 1.0:
        raise EpisodePlotError("frames must be finite normalized depth in [0, 1]")
    if not (isinstance(fps, (int, float)) and 0 < fps <= 100):
        raise EpisodePlotError(f"fps must be in (0, 100], got {fps!r}")
    images = [Image.fromarray(frame) for frame in np.round(frames * 255).astype(np.uint8)]
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(out, format="GIF", save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0)
    return out
