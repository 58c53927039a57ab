"""Mesh-scene ingestion: any supported mesh file -> one triangle soup in meters, z up.

World frame (the whole project): right-handed, z up, meters.

``load_scene`` reads .glb/.gltf/.obj/.ply/.stl through trimesh, flattens a scene
graph with its node transforms, converts the up axis and the unit, cleans
degenerate and duplicate geometry and checks the result. Every problem raises a
:class:`SceneError` that names the file and what is wrong.

How ``up="auto"`` decides
-------------------------
File-format conventions are not enough (glTF is y-up by specification, but a node
transform may already have rotated the content to z-up, as in Habitat's
``simple_room.glb``). So "auto" looks at the geometry *after* node transforms:
indoor scenes and terrain are dominated by floors (and ceilings), whose normals are
parallel to the up axis. For each candidate axis (y and z) it sums the area of
triangles whose normal is within 25 degrees of that axis; the axis with the larger
sum is up. If the two sums are within 10% of each other (a cube-like object) the
format's convention decides: y for glTF/OBJ, z for PLY/STL.

A y-up file is converted with the rotation (x, y, z) -> (x, -z, y), which keeps
the frame right-handed and maps +y to +z.

How the unit is chosen
----------------------
``scale`` multiplies coordinates into meters. When None, the largest horizontal
extent decides: above 5,000 units the file is taken as millimeters (x0.001),
above 500 units as centimeters (x0.01), else meters. After scaling, a largest
extent under 0.5 m or over 10 km is rejected as absurd.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SUPPORTED_SUFFIXES = (".glb", ".gltf", ".obj", ".ply", ".stl")
UP_CHOICES = ("auto", "y", "z")

#: Largest extent (file units) above which a file is taken to be in millimeters.
MILLIMETER_EXTENT = 5000.0
#: Largest extent (file units) above which a file is taken to be in centimeters.
CENTIMETER_EXTENT = 500.0
#: Accepted range of the largest extent after scaling, meters.
MIN_EXTENT_M = 0.5
MAX_EXTENT_M = 10_000.0

_FORMAT_UP = {".glb": "y", ".gltf": "y", ".obj": "y", ".ply": "z", ".stl": "z"}
_Y_TO_Z = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


class SceneError(ValueError):
    """A scene file cannot be used; the message names the file and the problem."""


@dataclass(frozen=True, eq=False)
class Scene:
    """A static scene as one triangle mesh.

    Attributes
    ----------
    vertices : (n, 3) float64
        Vertex positions, meters, world frame (z up).
    faces : (m, 3) int64
        Triangles as indices into ``vertices``; no degenerate or duplicate faces.
    name : str
        Scene id, the file stem for loaded files (``"apt_003"`` for ``apt_003.glb``).
    source : Path or None
        The file it was loaded from.
    source_hash : str
        SHA-256 hex digest of the source file's bytes (or of the arrays when built in
        memory); a navmesh stores it to detect a stale build.
    up_axis : str
        The file's up axis as chosen ("y" or "z").
    scale : float
        Factor applied to file units to get meters.
    """

    vertices: np.ndarray
    faces: np.ndarray
    name: str = "scene"
    source: Path | None = None
    source_hash: str = ""
    up_axis: str = "z"
    scale: float = 1.0
    stats: dict = field(default_factory=dict)

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) float64: min and max corner, meters."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    @property
    def extent(self) -> np.ndarray:
        """(3,) float64: size of the bounding box, meters."""
        b = self.bounds
        return b[1] - b[0]

    @property
    def triangle_count(self) -> int:
        return int(len(self.faces))

    @property
    def triangles(self) -> np.ndarray:
        """(m, 3, 3) float64: the corners of every triangle, meters."""
        return self.vertices[self.faces]

    def face_normals(self) -> np.ndarray:
        """(m, 3) float64: unit normals (right-hand rule on the face winding)."""
        tri = self.triangles
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        length = np.linalg.norm(n, axis=1, keepdims=True)
        return n / np.maximum(length, 1e-300)

    def to_trimesh(self):
        """The scene as a ``trimesh.Trimesh`` (no processing)."""
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False)

    @classmethod
    def from_arrays(cls, vertices, faces, name: str = "scene") -> "Scene":
        """Build a scene from arrays already in meters and z up (tests, generators).

        The arrays are cleaned and checked like a loaded file.
        """
        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        label = f"<arrays {name}>"
        _check_arrays(vertices, faces, label)
        vertices, faces = _clean(vertices, faces, label)
        digest = hashlib.sha256(vertices.tobytes() + faces.tobytes()).hexdigest()
        _check_extent(vertices, label)
        return cls(vertices, faces, name=name, source=None, source_hash=digest)


def file_hash(path: str | Path) -> str:
    """SHA-256 hex digest of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def load_scene(path: str | Path, up: str = "auto", scale: float | None = None) -> Scene:
    """Load a mesh file as a :class:`Scene` in meters, z up.

    Parameters
    ----------
    path : str or Path
        A .glb, .gltf, .obj, .ply or .stl file.
    up : {"auto", "y", "z"}
        The file's up axis; "auto" decides from the geometry (module docstring).
    scale : float or None
        File units to meters (0.01 for centimeters); None detects mm/cm/m from the extent.

    Raises
    ------
    SceneError
        Missing file, unknown format, unreadable content, no triangles, NaN/inf
        vertices, or an absurd extent; the message names the file.
    """
    path = Path(path)
    if up not in UP_CHOICES:
        raise SceneError(f"{path}: up must be one of {', '.join(UP_CHOICES)}, got {up!r}")
    if scale is not None and not (np.isfinite(scale) and scale > 0):
        raise SceneError(f"{path}: scale must be a positive finite number, got {scale!r}")
    if not path.exists():
        raise SceneError(f"{path}: no such file")
    if not path.is_file():
        raise SceneError(f"{path}: not a file")
    suffix = path.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise SceneError(
            f"{path}: unknown mesh format {suffix or '(no suffix)'!r}; supported: {', '.join(SUPPORTED_SUFFIXES)}"
        )
    vertices, faces = _read_flat(path)
    _check_arrays(vertices, faces, str(path))
    vertices, faces = _clean(vertices, faces, str(path))

    up_axis = _choose_up(vertices, faces, suffix) if up == "auto" else up
    if up_axis == "y":
        vertices = vertices @ _Y_TO_Z.T
    if scale is None:
        scale = _detect_scale(vertices)
    vertices = vertices * scale
    _check_extent(vertices, str(path))
    return Scene(
        vertices=np.ascontiguousarray(vertices),
        faces=np.ascontiguousarray(faces),
        name=path.name.split(".")[0],
        source=path.resolve(),
        source_hash=file_hash(path),
        up_axis=up_axis,
        scale=float(scale),
    )


def _read_flat(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """All triangle geometry of a file, node transforms applied, in file units."""
    import trimesh

    try:
        loaded = trimesh.load(str(path), force="scene", process=False)
    except Exception as exc:  # trimesh raises many types for corrupt files
        raise SceneError(f"{path}: cannot read mesh ({type(exc).__name__}: {exc})") from None
    verts, faces, offset = [], [], 0
    for node in loaded.graph.nodes_geometry:
        transform, geometry_name = loaded.graph[node]
        geometry = loaded.geometry.get(geometry_name)
        if not isinstance(geometry, trimesh.Trimesh) or len(geometry.faces) == 0:
            continue  # point clouds, paths, empty parts carry no triangles
        v = np.asarray(geometry.vertices, dtype=np.float64)
        v = v @ np.asarray(transform[:3, :3]).T + np.asarray(transform[:3, 3])
        verts.append(v)
        faces.append(np.asarray(geometry.faces, dtype=np.int64) + offset)
        offset += len(v)
    if not faces:
        raise SceneError(f"{path}: the file has no triangles")
    return np.concatenate(verts), np.concatenate(faces)


def _check_arrays(vertices: np.ndarray, faces: np.ndarray, label: str) -> None:
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise SceneError(f"{label}: vertices must have shape (n, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise SceneError(f"{label}: faces must have shape (m, 3), got {faces.shape}")
    if len(faces) == 0:
        raise SceneError(f"{label}: the mesh has no triangles")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise SceneError(f"{label}: face indices out of range 0..{len(vertices) - 1}")
    used = np.unique(faces)
    bad = ~np.isfinite(vertices[used]).all(axis=1)
    if bad.any():
        raise SceneError(f"{label}: {int(bad.sum())} vertices are NaN or infinite")


def _clean(vertices: np.ndarray, faces: np.ndarray, label: str) -> tuple[np.ndarray, np.ndarray]:
    """Merge coincident vertices, drop degenerate and duplicate faces and unused vertices."""
    # merge vertices that coincide to 0.1 mm
    keys = np.round(vertices / 1e-4).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    faces = inverse.reshape(-1)[faces]
    vertices = vertices[first]
    # degenerate: repeated index or (near) zero area
    tri = vertices[faces]
    area2 = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    keep = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2]) & (area2 > 1e-12)
    faces = faces[keep]
    # duplicates regardless of winding
    if len(faces):
        _, unique_idx = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
        faces = faces[np.sort(unique_idx)]
    if len(faces) == 0:
        raise SceneError(f"{label}: the mesh has no triangles with nonzero area")
    used, remap = np.unique(faces, return_inverse=True)
    return vertices[used], remap.reshape(-1, 3).astype(np.int64)


def _choose_up(vertices: np.ndarray, faces: np.ndarray, suffix: str) -> str:
    tri = vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(n, axis=1)
    unit = n / np.maximum(2 * area[:, None], 1e-300)
    cos25 = np.cos(np.radians(25.0))
    score_y = area[np.abs(unit[:, 1]) > cos25].sum()
    score_z = area[np.abs(unit[:, 2]) > cos25].sum()
    if abs(score_y - score_z) <= 0.1 * max(score_y, score_z, 1e-300):
        return _FORMAT_UP[suffix]
    return "y" if score_y > score_z else "z"


def _detect_scale(vertices: np.ndarray) -> float:
    extent = float((vertices.max(axis=0) - vertices.min(axis=0))[:2].max())
    if extent > MILLIMETER_EXTENT:
        return 0.001
    if extent > CENTIMETER_EXTENT:
        return 0.01
    return 1.0


def _check_extent(vertices: np.ndarray, label: str) -> None:
    largest = float((vertices.max(axis=0) - vertices.min(axis=0)).max())
    if not (MIN_EXTENT_M <= largest <= MAX_EXTENT_M):
        raise SceneError(
            f"{label}: absurd extent {largest:.3g} m after scaling "
            f"(expected {MIN_EXTENT_M}..{MAX_EXTENT_M:g} m; pass scale= or --scale)"
        )
