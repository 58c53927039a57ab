"""policies.episode_plot: the top-down episode PNG and the depth GIF."""

import numpy as np
import pytest
import trimesh
from PIL import Image

from policies.evaluate.plots import EpisodePlotError, plot_episode, save_depth_gif
from scenekit.navmesh import build_navmesh
from scenekit.scene import Scene


@pytest.fixture(scope="module")
def room():
    """8 x 8 m floor with a wall at x = 4 from y = 4 to 8 (the top half)."""
    parts = [((8, 8, 0.1), (4, 4, -0.05)), ((0.2, 4.0, 1.0), (4.0, 6.0, 0.5))]
    mesh = trimesh.util.concatenate([trimesh.creation.box(extents=e).apply_translation(c) for e, c in parts])
    return build_navmesh(Scene.from_arrays(mesh.vertices, mesh.faces, "room"))


def colored(rgb, color):
    """(H, W) bool: pixels of the pure-ish trajectory color."""
    r, g, b = (rgb[..., k].astype(int) for k in range(3))
    if color == "red":
        return (r > 180) & (g < 80) & (b < 80)
    return (b > 180) & (r < 80) & (g < 110)


def test_the_png_has_its_size_and_red_pedestrians_right_of_the_blue_agent(room, tmp_path):
    t = np.linspace(0, 1, 40)
    agent = np.stack([0.8 + 2.4 * t, 1.0 + 1.5 * t, np.zeros_like(t)], axis=1)  # left, lower half
    peds = np.stack([np.stack([5.0 + 2 * t, 1.0 + 0.5 * k + 0 * t], axis=1) for k in range(3)], axis=1)
    out = plot_episode(
        room,
        agent,
        peds,
        goal_xy=agent[-1, :2],
        out_png=tmp_path / "a" / "episode.png",
        title="episode 0",
        size_px=(500, 400),
        legend=False,
    )
    image = np.asarray(Image.open(out).convert("RGB"))
    assert image.shape == (400, 500, 3)
    red, blue = colored(image, "red"), colored(image, "blue")
    assert red.sum() > 100 and blue.sum() > 100
    red_cols, blue_cols = np.nonzero(red)[1], np.nonzero(blue)[1]
    assert red_cols.min() > blue_cols.max()  # pedestrians drawn at x >= 5 m, the agent at x <= 3.2 m
    red_rows, blue_rows = np.nonzero(red)[0], np.nonzero(blue)[0]
    assert red_rows.min() > image.shape[0] / 3 and blue_rows.min() > image.shape[0] / 3  # both at y <= 2.5 m
    # the map: light floor and dark obstacle/outside pixels are both present
    assert (image.min(axis=2) > 225).sum() > 1000 and (image.max(axis=2) < 70).sum() > 1000


def test_without_pedestrians_there_is_no_red(room, tmp_path):
    agent = np.array([[1.0, 1.0], [3.0, 2.0]])
    out = plot_episode(room, agent, None, goal_xy=[3.0, 2.0], out_png=tmp_path / "b.png", start_xy=[1.0, 1.0])
    image = np.asarray(Image.open(out).convert("RGB"))
    assert image.shape == (640, 640, 3)
    assert colored(image, "blue").sum() > 50 and colored(image, "red").sum() == 0  # legend included


def test_bad_plot_inputs_raise(room, tmp_path):
    with pytest.raises(EpisodePlotError, match="agent_xy"):
        plot_episode(room, np.zeros((5,)), None, [0, 0], tmp_path / "x.png")
    with pytest.raises(EpisodePlotError, match="steps"):
        plot_episode(room, np.zeros((5, 2)), np.zeros((4, 2, 2)), [0, 0], tmp_path / "x.png")
    with pytest.raises(EpisodePlotError, match="size_px"):
        plot_episode(room, np.zeros((5, 2)), None, [0, 0], tmp_path / "x.png", size_px=(10, 10))


def test_depth_gif_holds_every_frame(tmp_path):
    frames = np.linspace(0, 1, 6 * 16 * 20, dtype=np.float32).reshape(6, 16, 20)
    out = save_depth_gif(frames, tmp_path / "d" / "depth.gif", fps=5)
    with Image.open(out) as gif:
        assert gif.n_frames == 6 and gif.size == (20, 16)
    with pytest.raises(EpisodePlotError, match=r"\[0, 1\]"):
        save_depth_gif(frames * 2, tmp_path / "bad.gif")
