"""policies.evaluate.video: frames (depth beside the top-down map), MP4 and GIF files, and
``policies eval --video K``: a 20-step episode gives 21 frames of 256 x 512, linked from the report;
no frame is drawn without --video."""

from __future__ import annotations

import dataclasses
import json

import imageio.v2 as imageio
import numpy as np
import pytest
from PIL import Image

import policies.evaluate.video as video
from policies.cli import main
from policies.envs.scenes import evaluation_episodes, nav_env_config, prepare_scenes, resolve_scenes
from policies.envs.tasks import TaskSettings
from policies.evaluate import PolicySpec, evaluate
from policies.evaluate.plots import AGENT_COLOR, GOAL_COLOR, PEDESTRIAN_COLOR
from policies.evaluate.video import EpisodeFrames, VideoError, VideoWriter
from scenekit.navmesh import NavMeshSettings, ensure_navmesh
from tests.policies.tiny_runs import write_room

STEPS = 20


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    """(scene set, episodes file, navmesh) of the one-room folder, one fixed episode."""
    root = tmp_path_factory.mktemp("video")
    scenes = prepare_scenes(resolve_scenes(str(write_room(root / "scenes")), "val", root / "data"), progress=False)
    episodes = evaluation_episodes(scenes, 2, seed=0, folder=root / "episodes", progress=False)
    _, navmesh = ensure_navmesh(scenes.paths[0], NavMeshSettings(), scenes.navmesh_dir)
    return scenes, episodes, navmesh


def rgb(color):
    return tuple(int(round(255 * c)) for c in color)


def test_a_frame_is_the_depth_beside_the_map_with_agent_goal_and_pedestrians(room):
    _, _, navmesh = room
    frames = EpisodeFrames(navmesh, (1.0, 1.0), (4.0, 3.0), size=128)
    frames.add_position((1.0, 1.0, 0.0), 0.0)
    frames.add_position((1.5, 1.0, 0.0), 0.0)
    depth = np.full((1, 16, 16), 0.5, np.float32)
    depth[0, :, :8] = 1.0
    frame = frames.render(depth, pedestrian_xy=np.array([[2.5, 3.0, 0.0]]))
    assert frame.shape == (128, 256, 3) and frame.dtype == np.uint8
    assert (frame[:, :64] == 255).all() and (frame[:, 64:128] == 128).all()  # depth, nearest-scaled, white = far

    def color_at(xy):
        u, v = frames._pixels(xy)
        return tuple(frame[int(v), 128 + int(u)])

    assert color_at((1.45, 1.0)) == rgb(AGENT_COLOR)  # behind its center: the white heading tick points +x
    assert color_at((4.0, 3.0)) == rgb(GOAL_COLOR)
    assert color_at((2.5, 3.0)) == rgb(PEDESTRIAN_COLOR)
    frame = frames.render(depth)  # no pedestrians this time
    assert color_at((2.5, 3.0)) != rgb(PEDESTRIAN_COLOR)


def test_bad_frame_input_is_refused_naming_it(room):
    _, _, navmesh = room
    with pytest.raises(VideoError, match="multiple of 16"):
        EpisodeFrames(navmesh, (1, 1), (4, 3), size=100)
    frames = EpisodeFrames(navmesh, (1, 1), (4, 3), size=64)
    with pytest.raises(VideoError, match="call add_position first"):
        frames.render(np.zeros((8, 8)))
    frames.add_position((1, 1), 0.0)
    with pytest.raises(VideoError, match=r"in \[0, 1\]"):
        frames.render(np.full((8, 8), 2.0))
    with pytest.raises(VideoError, match="valid: auto, mp4, gif"):
        VideoWriter("x.avi", format="avi")


def first_record(folder):
    return json.loads((folder / "episodes.jsonl").read_text().splitlines()[0])


def twenty_step_config(room):
    scenes, episodes, _ = room
    config = nav_env_config(scenes, "pointnav", 48, seed=0, episodes=episodes)
    return dataclasses.replace(config, task_settings=TaskSettings(max_steps=STEPS))  # forward never stops


def test_eval_with_video_writes_one_frame_per_observation_and_links_it(room, tmp_path):
    summary = evaluate(PolicySpec("forward", depth_size=48), twenty_step_config(room), tmp_path, plots=0, video=1)
    assert summary["videos"] == ["videos/episode_0000.mp4"] and summary["episodes"] == 2
    record = first_record(tmp_path)
    assert record["video"] == "episode_0000.mp4" and record["steps"] == STEPS and record["termination"] == "timeout"
    path = tmp_path / "videos" / "episode_0000.mp4"
    with imageio.get_reader(path, format="FFMPEG") as reader:
        frames = [frame for frame in reader]  # not list(reader): the reader's len() is inf
    assert len(frames) == STEPS + 1  # the reset's observation and each step's
    assert frames[0].shape == (256, 512, 3)
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1.0  # the agent moved
    assert not (tmp_path / "videos" / "episode_0001.mp4").exists()  # one of the two episodes
    markdown = (tmp_path / "metrics.md").read_text()
    assert "## Videos" in markdown and "(videos/episode_0000.mp4)" in markdown


def test_without_an_encoder_the_video_is_a_gif_of_the_same_frames(room, tmp_path, monkeypatch):
    monkeypatch.setattr(video, "available_video_format", lambda: "gif")
    summary = evaluate(PolicySpec("forward", depth_size=48), twenty_step_config(room), tmp_path, plots=0, video=1)
    assert summary["videos"] == ["videos/episode_0000.gif"]
    with Image.open(tmp_path / "videos" / "episode_0000.gif") as gif:
        assert gif.n_frames == STEPS + 1 and gif.size == (512, 256)
        assert gif.info["duration"] == 100  # ms: the 0.1 s control period
    with pytest.raises(VideoError, match="pip install 'dynnav\\[video\\]'"):
        VideoWriter(tmp_path / "x", format="mp4")


def test_no_frame_is_drawn_without_video(room, tmp_path, monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("a frame was drawn although no video was asked for")

    monkeypatch.setattr(video.EpisodeFrames, "render", forbidden)
    config = twenty_step_config(room)
    summary = evaluate(PolicySpec("forward", depth_size=48), config, tmp_path / "plain", plots=1)
    assert "videos" not in summary and "video" not in first_record(tmp_path / "plain")
    assert "## Videos" not in (tmp_path / "plain" / "metrics.md").read_text()
    with pytest.raises(AssertionError, match="a frame was drawn"):  # the guard does catch frame drawing
        evaluate(PolicySpec("forward", depth_size=48), config, tmp_path / "filmed", plots=0, video=1)


def test_a_negative_video_count_fails_in_one_line(capsys, tmp_path):
    assert main(["eval", "--baseline", "forward", "--video", "-1", "--data-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("policies: error: ") and "\n" not in err, err
    assert "argument --video: expected an integer in [0, 1e6], got '-1'" in err, err
