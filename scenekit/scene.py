"""Mesh-scene ingestion: any supported mesh file -> one triangle soup in meters, z up.

World frame (the whole project): right-handed, z up, meters.

``load_scene`` reads .glb/.gltf/.obj/.ply/.stl through trimesh, flattens a scene
graph with its node transforms, converts the up axis and the unit, cleans
degenerate and duplicate geometry and checks the result. Every problem raises a
:class:`SceneError` that names the file and what is wrong.

Which way is up (``up="auto"``) and what unit the file is in (``scale=None``) are decided
from the floors of the geometry by :mod:`scenekit.orientation`, whose docstring gives the
rules; the decisions and their evidence are kept in ``Scene.info``. After scaling, a
largest extent under ``MIN_EXTENT_M`` = 0.5 m or over ``MAX_EXTENT_M`` = 10 km is rejected
as absurd.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scenekit.settings import check_numbers

SUPPORTED_SUFFIXES = (".glb", ".gltf", ".obj", ".ply", ".stl")
UP_CHOICES = ("auto", "y", "z")

#: Accepted range of the largest extent after scaling, meters.
MIN_EXTENT_M = 0.5
MAX_EXTENT_M = 10_000.0


class SceneError(ValueError):
    """A scene file cannot be used; the message names the file and the problem."""


class SceneWarning(UserWarning):
    """A scene loaded, but a guess was made (unit rescaled, up axis not clear-cut); the message
    names the file, the guess and the option that overrides it."""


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
    stats : dict
        Free-form statistics of generated scenes (``kind_counts``, ...).
    info : dict
        How the file was read: ``info["up"]`` (axis, requested, confidence, per-reading
        evidence) and ``info["scale"]`` (value, unit, requested, rescaled, evidence); see
        :mod:`scenekit.orientation`. Empty for scenes built from arrays.
    """

    vertices: np.ndarray
    faces: np.ndarray
    name: str = "scene"
    source: Path | None = None
    source_hash: str = ""
    up_axis: str = "z"
    scale: float = 1.0
    stats: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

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
        if not isinstance(name, str) or not name:
            raise SceneError(f"Scene.from_arrays: name must be a non-empty str, got {name!r}")
        label = f"<arrays {name}>"
        expected = "an (n, 3) array of numbers (meters)"
        vertices = check_numbers(label, "vertices", vertices, expected, SceneError).astype(np.float64)
        faces = _as_faces(faces, label)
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
        The file's up axis; "auto" decides from the floors of the geometry
        (:mod:`scenekit.orientation`).
    scale : float or None
        File units to meters (0.01 for centimeters); None keeps meters unless another
        unit is unambiguous (:mod:`scenekit.orientation`).

    Raises
    ------
    SceneError
        Missing file, unknown format, unreadable content, no triangles, NaN/inf
        vertices, an up axis or unit that cannot be told, or an absurd extent; the
        message names the file.

    Warns
    -----
    SceneWarning
        When the unit was rescaled or the up axis was a close call.
    """
    from scenekit.orientation import FORMAT_UP, UNIT_SCALES, as_z_up, choose_scale, choose_up, survey_reading

    if not isinstance(path, (str, Path)):
        raise SceneError(f"load_scene: path must be a str or pathlib.Path of a mesh file, got {type(path).__name__}")
    path = Path(path)
    if not isinstance(up, str) or up not in UP_CHOICES:
        raise SceneError(f"{path}: up must be one of {', '.join(UP_CHOICES)}, got {up!r}")
    if scale is not None and (isinstance(scale, bool) or not isinstance(scale, (int, float, np.integer, np.floating))):
        raise SceneError(f"{path}: scale must be a positive finite number or None, got {scale!r}")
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
    label = str(path)
    vertices, faces = _read_flat(path)
    _check_arrays(vertices, faces, label)
    vertices, faces = _clean(vertices, faces, label)

    _check_extent(vertices, label, [scale] if scale is not None else list(UNIT_SCALES.values()))
    readings = {}
    if up == "auto":
        readings = {axis: survey_reading(as_z_up(vertices, axis), faces, axis) for axis in ("y", "z")}
        up_axis, up_info = choose_up(readings, label, scale, FORMAT_UP[suffix])
    else:
        up_axis, up_info = up, {"axis": up, "requested": up}
    up_info["format_convention"] = FORMAT_UP[suffix]
    vertices = as_z_up(vertices, up_axis)
    if scale is None:
        survey = readings.get(up_axis) or survey_reading(vertices, faces, up_axis)
        scale, scale_info = choose_scale(survey, label)
    else:
        scale_info = {"value": float(scale), "requested": float(scale), "rescaled": False}
    vertices = vertices * scale
    _check_extent(vertices, label)
    return Scene(
        vertices=np.ascontiguousarray(vertices),
        faces=np.ascontiguousarray(faces),
        name=path.name.split(".")[0],
        source=path.resolve(),
        source_hash=file_hash(path),
        up_axis=up_axis,
        scale=float(scale),
        info={"up": up_info, "scale": scale_info},
    )


#: The glTF extension of Draco-compressed meshes; trimesh decodes it through DracoPy.
DRACO_EXTENSION = "KHR_draco_mesh_compression"


def gltf_extensions(path: str | Path) -> set[str]:
    """Extensions a .glb/.gltf file uses (``extensionsUsed``, ``extensionsRequired`` and those of
    its mesh primitives); empty for other formats or a header that cannot be read."""
    import json
    import struct

    path = Path(path)
    try:
        if path.suffix.lower() == ".glb":
            with open(path, "rb") as f:
                head = f.read(20)
                if len(head) < 20 or head[:4] != b"glTF" or head[16:20] != b"JSON":
                    return set()
                header = json.loads(f.read(struct.unpack("<I", head[12:16])[0]))
        elif path.suffix.lower() == ".gltf":
            header = json.loads(path.read_text(encoding="utf-8"))
        else:
            return set()
        names = set(header.get("extensionsUsed", [])) | set(header.get("extensionsRequired", []))
        for mesh in header.get("meshes", []):
            for primitive in mesh.get("primitives", []):
                names |= set(primitive.get("extensions", {}))
        return {str(n) for n in names}
    except (OSError, ValueError, TypeError, AttributeError, struct.error):
        return set()  # not a readable glTF header: trimesh reports the file as corrupt


def _require_decoders(path: Path) -> set[str]:
    """The file's glTF extensions; raises when it is Draco-compressed and DracoPy is missing."""
    extensions = gltf_extensions(path)
    if DRACO_EXTENSION in extensions:
        try:
            import DracoPy  # noqa: F401
        except ImportError:
            raise SceneError(
                f"{path}: the meshes are Draco-compressed ({DRACO_EXTENSION}); decoding them needs "
                f"DracoPy: pip install dynnav[draco] (or pip install DracoPy)"
            ) from None
    return extensions


def _read_flat(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """All triangle geometry of a file, node transforms applied, in file units."""
    import trimesh

    extensions = _require_decoders(path)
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
        used = f" (it uses glTF extensions {', '.join(sorted(extensions))}; one may be undecoded)" if extensions else ""
        raise SceneError(f"{path}: the file has no triangles{used}")
    vertices = np.concatenate(verts)
    if extensions and not np.any(vertices):
        raise SceneError(
            f"{path}: every vertex is at the origin: an extension was not decoded ({', '.join(sorted(extensions))})"
        )
    return vertices, np.concatenate(faces)


def _as_faces(faces, label: str) -> np.ndarray:
    """``faces`` as an int64 array; a SceneError for non-numbers, booleans and non-integer indices
    (which ``astype`` would silently truncate)."""
    array = check_numbers(label, "faces", faces, "an (m, 3) array of integer vertex indices", SceneError)
    if array.dtype.kind == "f":
        fractional = ~np.isfinite(array) | (array != np.round(array))
        if fractional.any():
            row = int(np.argwhere(fractional)[0][0]) if array.ndim > 1 else 0
            bad = array[row] if array.ndim > 1 else array
            raise SceneError(
                f"{label}: faces must be integer vertex indices, got {np.asarray(bad).tolist()} in row {row}"
            )
    return array.astype(np.int64)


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


def _check_extent(vertices: np.ndarray, label: str, scales=(1.0,)) -> None:
    """Raise unless the largest extent times one of ``scales`` lies in ``MIN_EXTENT_M..MAX_EXTENT_M``."""
    largest = float((vertices.max(axis=0) - vertices.min(axis=0)).max())
    if not any(MIN_EXTENT_M <= largest * s <= MAX_EXTENT_M for s in scales):
        meters = largest * scales[0] if len(scales) == 1 else largest
        raise SceneError(
            f"{label}: absurd extent {meters:.3g} m{' after scaling' if len(scales) == 1 else ' (as meters)'} "
            f"(expected {MIN_EXTENT_M}..{MAX_EXTENT_M:g} m; pass scale= or --scale)"
        )
