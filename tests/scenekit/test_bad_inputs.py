"""Hostile input to the scenekit command line: each case fails with one line naming the file or option
and the problem, never a traceback, and leaves nothing (half-)written behind."""

import contextlib
import gzip
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest

from scenekit.cli import main
from scenekit.episodes import PointNavEpisode, save_episodes
from tests.meshes import room_boxes, write_boxes

#: A line the CLI reports a problem with: ``scenekit: error: ...``, ``scenekit: failed: ...`` (one scene of a
#: folder) or argparse's ``scenekit COMMAND: error: ...`` (after its usage line).
PROBLEM_LINE = re.compile(r"^scenekit(?: [a-z-]+)?: (?:error|failed): ")


def _key(name: str) -> str:
    return name.replace(".", "_")  # "garbage.glb" -> {garbage_glb} in CASES


def _inputs(d: Path) -> dict[str, str]:
    """Every input of the corpus under ``d``: a good room and the hostile files and folders."""
    (d / "rooms").mkdir()
    write_boxes(d / "rooms" / "room.ply", room_boxes(5.0, 4.0))
    (d / "garbage.glb").write_bytes(b"glTF\x02\x00\x00\x00" + b"\x00garbage" * 10)
    (d / "garbage.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n")
    (d / "zero.glb").write_bytes(b"")
    (d / "nan.obj").write_text("v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n")
    (d / "index.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
    (d / "line.obj").write_text("v 0 0 0\nv 1 0 0\n")
    (d / "notes.txt").write_text("not a mesh")
    (d / "empty").mkdir()
    (d / "linked").mkdir()
    (d / "linked" / "gone.glb").symlink_to(d / "deleted.glb")
    (d / "twins").mkdir()
    write_boxes(d / "twins" / "apt.ply", room_boxes(5.0, 4.0))
    write_boxes(d / "twins" / "apt.stl", room_boxes(4.0, 4.0))
    (d / "small").mkdir()
    write_boxes(d / "small" / "closet.ply", room_boxes(1.5, 1.5))  # no island of radius 1.5 m
    (d / "broken").mkdir()
    (d / "broken" / "line.obj").write_text("v 0 0 0\nv 1 0 0\n")
    navmesh = d / "bad.navmesh.npz"
    navmesh.write_bytes(b"PK not a zip")
    (d / "bad.navmesh.json").write_text("{}")
    raw = json.dumps({"episodes": [{"episode_id": str(k), "scene_id": "room.ply"} for k in range(300)]}).encode()
    (d / "truncated.json.gz").write_bytes(gzip.compress(raw)[:200])
    (d / "empty.json.gz").write_bytes(b"")
    (d / "noepisodes.json").write_text('{"episodes": []}')
    away = PointNavEpisode("4", "flat.glb", np.array([20.0, 20.0, 0.0]), 0.0, np.array([23.0, 20.0, 0.0]))
    save_episodes([away], d / "otherscene.json.gz")  # navigable in flat.glb, not in room.ply
    wrong = PointNavEpisode(
        "5", "room.ply", np.array([1.0, 2.0, 0.0]), 0.0, np.array([4.0, 2.0, 0.0]), geodesic_distance=9.0
    )
    save_episodes([wrong], d / "wronggeodesic.json.gz")  # 3 m straight across the room
    return {
        "room": str(d / "rooms" / "room.ply"),
        "rooms": str(d / "rooms"),
        **{_key(name): str(d / name) for name in ("garbage.glb", "garbage.ply", "zero.glb", "nan.obj", "index.obj")},
        **{_key(name): str(d / name) for name in ("line.obj", "notes.txt", "empty", "twins", "small", "broken")},
        "gone": str(d / "linked" / "gone.glb"),
        "linked": str(d / "linked"),
        "navmesh": str(navmesh),
        **{_key(name): str(d / name) for name in ("truncated.json.gz", "empty.json.gz", "noepisodes.json")},
        **{_key(name): str(d / name) for name in ("otherscene.json.gz", "wronggeodesic.json.gz")},
        "missing": str(d / "missing"),
        "file": str(d / "notes.txt"),
        "out": str(d / "out"),
        "eps": str(d / "out" / "eps.json.gz"),
        "png": str(d / "out" / "map.png"),
    }


def _episode_case(name: str, episodes: str, episode: int, problem: str, names: str | None = None) -> tuple:
    """A CASES row drawing episode ``episode`` of the input ``{episodes}`` on the room's map; the line
    names ``names`` (default: the episodes file)."""
    argv = f"topdown {{room}} --out {{png}} --episodes {{{episodes}}} --episode {episode}"
    return (f"topdown-{name}", argv, names or f"{{{episodes}}}", problem, 1)


#: (case id, argv with {input} placeholders, what the line must name, the problem it must state (regex),
#: problem lines expected)
CASES = [
    # build-navmesh
    ("navmesh-missing-folder", "build-navmesh {missing}", "{missing}", "no such file or folder", 1),
    ("navmesh-empty-folder", "build-navmesh {empty}", "{empty}", r"no mesh files \(.glb", 1),
    ("navmesh-garbage-glb", "build-navmesh {garbage_glb}", "{garbage_glb}", "cannot read mesh", 1),
    ("navmesh-garbage-ply", "build-navmesh {garbage_ply}", "{garbage_ply}", "cannot read mesh", 1),
    ("navmesh-zero-byte-glb", "build-navmesh {zero_glb}", "{zero_glb}", "cannot read mesh|empty", 1),
    ("navmesh-nan-vertex", "build-navmesh {nan_obj}", "{nan_obj}", "NaN or infinite", 1),
    ("navmesh-bad-face-index", "build-navmesh {index_obj}", "{index_obj}", "index 8 is out of bounds", 1),
    ("navmesh-no-triangles", "build-navmesh {line_obj}", "{line_obj}", "no triangles", 1),
    ("navmesh-not-a-mesh", "build-navmesh {notes_txt}", "{notes_txt}", "unknown mesh format '.txt'", 1),
    ("navmesh-broken-link", "build-navmesh {linked}", "{gone}", "broken link to", 1),
    ("navmesh-twin-names", "build-navmesh {twins}", "{twins}/apt.", "scene name 'apt' is also that of apt.", 2),
    ("navmesh-negative-radius", "build-navmesh {room} --agent-radius -1", "agent_radius", r"\[0, 5\], got -1", 1),
    ("navmesh-radius-not-a-number", "build-navmesh {room} --agent-radius abc", "--agent-radius", "invalid float", 1),
    ("navmesh-zero-scale", "build-navmesh {room} --scale 0", "{room}", "scale must be a positive finite", 1),
    ("navmesh-unknown-up", "build-navmesh {room} --up x", "--up", "invalid choice: 'x'", 1),
    ("navmesh-out-is-a-file", "build-navmesh {room} --out {file}", "--out {file}", "is a file, expected a folder", 1),
    # info
    ("info-missing-file", "info {missing}", "{missing}", "no such file", 1),
    ("info-garbage", "info {garbage_glb}", "{garbage_glb}", "cannot read mesh", 1),
    # topdown: file-level problems only
    ("topdown-missing-target", "topdown {missing}.glb --out {png}", "{missing}.glb", "no such file", 1),
    ("topdown-corrupt-navmesh", "topdown {navmesh} --out {png}", "bad.navmesh", "corrupt navmesh", 1),
    _episode_case("truncated-episodes", "truncated_json_gz", 1, "truncated or damaged gzip"),
    _episode_case("empty-episodes", "empty_json_gz", 1, "the file is empty"),
    _episode_case("no-episodes", "noepisodes_json", 1, "holds no episodes"),
    _episode_case(
        "episode-of-another-scene",
        "otherscene_json_gz",
        4,
        "belongs to scene 'flat', not 'room' \\(scene id mismatch",
        "{otherscene_json_gz}: episode 4 (scene flat.glb)",
    ),
    _episode_case(
        "episode-with-a-wrong-geodesic",
        "wronggeodesic_json_gz",
        5,
        "stored geodesic_distance 9 m contradicts the navmesh's 3.00 m",
        "{wronggeodesic_json_gz}: episode 5 (scene room.ply)",
    ),
    # episodes
    ("episodes-missing-folder", "episodes {missing} --per-scene 2 --out {eps}", "{missing}", "no such file", 1),
    ("episodes-empty-folder", "episodes {empty} --per-scene 2 --out {eps}", "{empty}", "no mesh files", 1),
    ("episodes-zero-per-scene", "episodes {rooms} --per-scene 0 --out {eps}", "--per-scene", "must be an int >= 1", 1),
    (
        "episodes-min-above-max",
        "episodes {rooms} --per-scene 2 --min-geodesic 5 --max-geodesic 2 --out {eps}",
        "min_geodesic",
        "need min_geodesic < max_geodesic",
        1,
    ),
    ("episodes-out-is-a-folder", "episodes {rooms} --per-scene 2 --out {empty}", "--out {empty}", "is a folder", 1),
    ("episodes-out-under-a-file", "episodes {rooms} --per-scene 2 --out {file}/e.json.gz", "{file}", "is a file", 1),
    (
        "episodes-navmesh-dir-is-a-file",
        "episodes {rooms} --per-scene 2 --out {eps} --navmesh-dir {file}",
        "--navmesh-dir {file}",
        "is a file, expected a folder",
        1,
    ),
    ("episodes-all-broken", "episodes {broken} --per-scene 2 --out {eps}", "{broken}/line.obj", "no triangles", 1),
    ("episodes-too-small", "episodes {small} --per-scene 2 --up z --out {eps}", "{small}/closet.ply", "no island", 1),
    ("episodes-broken-link", "episodes {linked} --per-scene 2 --out {eps}", "{gone}", "broken link to", 1),
    ("episodes-twin-names", "episodes {twins} --per-scene 2 --out {eps}", "{twins}/apt.", "scene name 'apt'", 2),
    # generate
    ("generate-zero-count", "generate --style cad --count 0 --out {out}", "--count", "must be an int >= 1", 1),
    ("generate-out-is-a-file", "generate --style cad --count 1 --out {file}", "--out {file}", "is a file", 1),
]


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.mark.parametrize("argv, names, problem, lines", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_hostile_input_fails_in_one_line_naming_the_input_and_writes_nothing(tmp_path, argv, names, problem, lines):
    inputs = _inputs(tmp_path)
    before = _tree(tmp_path)
    args = [part.format(**inputs) for part in argv.split()]
    args += ["--quiet"] if args[0] in ("build-navmesh", "episodes", "generate") else []
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            status = main(args)
        except SystemExit as exit_:  # argparse: a usage error
            status = exit_.code
    stderr = err.getvalue()
    assert status in (1, 2), (status, stderr, out.getvalue())
    assert "Traceback" not in stderr
    reported = [line for line in stderr.splitlines() if PROBLEM_LINE.match(line)]
    assert len(reported) == lines, stderr
    for line in reported:
        assert names.format(**inputs) in line, line
        assert re.search(problem, line), line
    assert _tree(tmp_path) == before, "files were written"
