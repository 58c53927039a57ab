"""Mesh builders shared by the tests: quads, boxes and box scenes on disk (z up, meters)."""

from __future__ import annotations

import numpy as np
import trimesh

from scenekit.scene import Scene


def quad(x0, y0, x1, y1, z=0.0, up=True) -> tuple[np.ndarray, np.ndarray]:
    """(4, 3) vertices and (2, 3) faces of the horizontal rectangle [x0, x1] x [y0, y1] at height
    ``z``, facing up (or down with ``up=False``)."""
    v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], dtype=np.float64)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    return v, (f if up else f[:, ::-1])


def box(lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """(8, 3) vertices and (12, 3) outward-wound faces of the axis-aligned box from ``lo`` to ``hi``."""
    mesh = trimesh.creation.box(bounds=np.array([lo, hi], dtype=np.float64))
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces)


def scene_of(*parts, name: str = "test") -> Scene:
    """One :class:`~scenekit.scene.Scene` from (vertices, faces) parts such as :func:`quad` and :func:`box`."""
    offsets = np.cumsum([0] + [len(v) for v, _ in parts[:-1]])
    return Scene.from_arrays(
        np.concatenate([v for v, _ in parts]), np.concatenate([f + o for (_, f), o in zip(parts, offsets)]), name=name
    )


def walled_room(name: str = "walled_room") -> Scene:
    """A 6 x 4 m floor split by a 0.2 m wall from y = 0 to y = 3 at x = 3: one island, and the geodesic
    between the two halves goes round the wall's end (up to 4x the straight line)."""
    return scene_of(quad(0, 0, 6, 4), box((3.0, 0.0, 0.0), (3.2, 3.0, 2.0)), name=name)


def write_boxes(path, boxes) -> str:
    """A mesh file (format from the suffix, e.g. .ply) of axis-aligned boxes
    (x_min, y_min, z_min, x_max, y_max, z_max), z up; returns the path as a string."""
    meshes = [trimesh.creation.box(bounds=np.array([b[:3], b[3:]], dtype=np.float64)) for b in boxes]
    trimesh.util.concatenate(meshes).export(path)
    return str(path)


def room_boxes(width: float, depth: float, inside=(), x: float = 0.0, wall: float = 0.1, height: float = 2.5):
    """Boxes ``(x0, y0, z0, x1, y1, z1)`` of a closed room [x, x + width] x [0, depth] m: a floor slab
    whose top is z = 0, four walls ``wall`` thick and ``height`` high, then the ``inside`` boxes."""
    return [
        (x - wall, -wall, -0.1, x + width + wall, depth + wall, 0.0),
        (x - wall, -wall, 0.0, x, depth + wall, height),
        (x + width, -wall, 0.0, x + width + wall, depth + wall, height),
        (x, -wall, 0.0, x + width, 0.0, height),
        (x, depth, 0.0, x + width, depth + wall, height),
        *inside,
    ]


def closed_room(width: float, depth: float, z: float = 0.0, height: float = 2.5, wall: float = 0.1, ceiling=True):
    """(vertices, faces) parts of a room [0, width] x [0, depth] m as a scan meshes it: an upward-facing
    floor sheet at ``z``, four wall boxes ``wall`` thick and ``height`` high and, with ``ceiling``, a
    downward-facing ceiling sheet at ``z + height`` (no slab: scans mesh surfaces, not solids)."""
    w, d, t, top = width, depth, wall, z + height
    parts = [
        quad(0, 0, w, d, z=z),
        box((-t, -t, z), (0, d + t, top)),
        box((w, -t, z), (w + t, d + t, top)),
        box((0, -t, z), (w, 0, top)),
        box((0, d, z), (w, d + t, top)),
    ]
    if ceiling:
        parts.append(quad(0, 0, w, d, z=top, up=False))
    return parts


def two_storey(width: float, depth: float, slab: float, height: float = 2.43) -> list:
    """Parts of a two-storey house: a :func:`closed_room` on the ground (floor z = 0, ceiling at
    ``height``) and the same room above whose floor is ``slab`` m above that ceiling (a thin slab,
    as in Matterport/Gibson meshes). The default height is off the 5 cm voxel grid on purpose."""
    return closed_room(width, depth, 0.0, height) + closed_room(width, depth, height + slab, height)


#: z up -> y up, the inverse of ``scenekit.orientation.as_z_up``: a file written with it is y up.
Z_TO_Y = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def write_parts(path, parts, up: str = "z", scale: float = 1.0) -> str:
    """A mesh file (format from the suffix) of (vertices, faces) parts given z up in meters, written
    with ``up`` ("z" or "y") as the file's up axis and coordinates in units of ``1 / scale`` m
    (``scale=100`` writes centimeters); returns the path as a string."""
    offsets = np.cumsum([0] + [len(v) for v, _ in parts[:-1]])
    v = np.concatenate([v for v, _ in parts]) * scale
    f = np.concatenate([f + o for (_, f), o in zip(parts, offsets)])
    if up == "y":
        v = v @ Z_TO_Y.T
    trimesh.Trimesh(v, f, process=False).export(path)
    return str(path)


def write_draco_stub(path) -> str:
    """A minimal .glb whose one triangle primitive is declared Draco-compressed
    (``KHR_draco_mesh_compression``) over a buffer of junk bytes: what a loader without a Draco
    decoder sees of a Draco file. Returns the path as a string."""
    import json
    import struct

    blob = b"\x00" * 16
    header = {
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_draco_mesh_compression"],
        "extensionsRequired": ["KHR_draco_mesh_compression"],
        "buffers": [{"byteLength": len(blob)}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": len(blob)}],
        "accessors": [
            {"componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]},
            {"componentType": 5125, "count": 3, "type": "SCALAR"},
        ],
        "meshes": [
            {
                "primitives": [
                    {
                        "attributes": {"POSITION": 0},
                        "indices": 1,
                        "extensions": {"KHR_draco_mesh_compression": {"bufferView": 0, "attributes": {"POSITION": 0}}},
                    }
                ]
            }
        ],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
        "scene": 0,
    }
    text = json.dumps(header).encode()
    text += b" " * (-len(text) % 4)
    body = struct.pack("<I4s", len(text), b"JSON") + text + struct.pack("<I4s", len(blob), b"BIN\x00") + blob
    with open(path, "wb") as f:
        f.write(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)
    return str(path)
