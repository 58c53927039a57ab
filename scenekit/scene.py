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
``simple_room.glb``), and neither is "which axis has most horizontal area" (a
ScanNet room has no ceiling and walls as large as its floor). So "auto" reads the
geometry *after* node transforms both ways, y up and z up, and asks of each reading
what floors are (:func:`survey_reading`, a coarse heightfield of the reading):

- ``floor_m2``: upward-facing surface that is the lowest walkable surface of its
  column with at least the agent's height (LoCoBot, 0.8 m) of headroom above,
  one survey cell in from its edges (slivers do not count);
- ``open_sky_m2`` and ``walled``: the part of that floor with nothing above where the
  agent (radius 0.18 m) fits, and the fraction of its edge where something rises by
  the agent's height (walls);
- ``enclosed_empty_m2``: columns with no floor and nothing at the bottom of the scene
  that are enclosed by geometry - walls standing round a missing floor.

A room without ceiling is decisive: when exactly one reading has most of its floor
open to the sky (nothing above) and walled round (at least ``ROOFLESS_WALLED`` = 70 %
of that floor's edge rises by the agent's height; the other reading of such a scan
has a "ceiling" - the opposite wall - and an open side), it wins, with that walled
fraction as its confidence. Otherwise a reading's score is the sum of the two areas;
the higher score wins and ``confidence = 1 - runner-up / winner`` (0 = a tie, 1 =
only one reading has any floor). Below ``UP_REFUSE_CONFIDENCE`` (0.15) or when most
of the winner's score is missing floor (a mesh of walls only), :func:`load_scene`
raises a :class:`SceneError` naming the file and pointing at ``up=`` / ``--up``; below
``UP_WARN_CONFIDENCE`` (0.35) it warns (:class:`SceneWarning`) and, in such a close
call only, takes the file format's convention (y for glTF/OBJ, z for PLY/STL). The
evidence, the confidence and what decided are kept in ``Scene.info["up"]``.

A y-up file is converted with the rotation (x, y, z) -> (x, -z, y), which keeps
the frame right-handed and maps +y to +z.

How the unit is chosen
----------------------
``scale`` multiplies coordinates into meters. When None the file stays in meters
unless the evidence for another unit is unambiguous (:func:`choose_scale`):

- meters are implausible (largest extent over ``MAX_EXTENT_M`` = 10 km or height over
  ``MAX_HEIGHT_M`` = 1 km) and exactly one of centimeters / millimeters makes the
  scene plausible, or exactly one of them gives storeys (floors under a ceiling
  0.8 to ``STOREY_MAX_M`` = 6 m above); or
- meters are plausible but no floor has a ceiling at storey height, while exactly one
  of centimeters / millimeters puts most of the floor under storey-height ceilings
  and leaves a scene at least ``MIN_BUILDING_M`` = 2 m across.

A rescale always warns (:class:`SceneWarning`); an implausible scene with no
unambiguous unit raises a :class:`SceneError` asking for ``scale=`` / ``--scale``.
The decision and its evidence are kept in ``Scene.info["scale"]``. After scaling, a
largest extent under 0.5 m or over 10 km is rejected as absurd.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SUPPORTED_SUFFIXES = (".glb", ".gltf", ".obj", ".ply", ".stl")
UP_CHOICES = ("auto", "y", "z")

#: Accepted range of the largest extent after scaling, meters.
MIN_EXTENT_M = 0.5
MAX_EXTENT_M = 10_000.0
#: Tallest plausible scene in meters (vertical extent); a taller one suggests cm or mm.
MAX_HEIGHT_M = 1_000.0
#: Highest ceiling above a floor that still makes a storey, meters.
STOREY_MAX_M = 6.0
#: Smallest largest-extent a rescaled scene may have, meters (a room, not a toy).
MIN_BUILDING_M = 2.0
#: Units tried when ``scale`` is None: meters first, then centimeters and millimeters.
UNIT_SCALES = {"m": 1.0, "cm": 0.01, "mm": 0.001}
#: The agent whose headroom and width define a floor for the up/unit evidence (LoCoBot), meters.
SURVEY_AGENT_HEIGHT = 0.8
SURVEY_AGENT_RADIUS = 0.18
#: Highest step within one floor for the survey, meters (``NavMeshSettings.max_climb``).
SURVEY_MAX_CLIMB = 0.2
#: Columns along the longer horizontal side of the coarse survey grid.
SURVEY_COLUMNS = 200
#: Up-axis confidence below which loading refuses (a near tie), and below which it warns.
UP_REFUSE_CONFIDENCE = 0.15
UP_WARN_CONFIDENCE = 0.35
#: Walled fraction of a floor open to the sky that marks a room without ceiling (decides the up axis).
ROOFLESS_WALLED = 0.7

#: Each format's usual up axis: decides only a close call (``UP_WARN_CONFIDENCE``), with a warning.
_FORMAT_UP = {".glb": "y", ".gltf": "y", ".obj": "y", ".ply": "z", ".stl": "z"}
_Y_TO_Z = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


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
        the module docstring. Empty for scenes built from arrays.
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
        vertices = _as_vertices(vertices, label)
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
        The file's up axis; "auto" decides from the floors of the geometry (module docstring).
    scale : float or None
        File units to meters (0.01 for centimeters); None keeps meters unless another
        unit is unambiguous (module docstring).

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
        readings = {axis: survey_reading(_as_z_up(vertices, axis), faces, axis) for axis in ("y", "z")}
        up_axis, up_info = choose_up(readings, label, scale, _FORMAT_UP[suffix])
    else:
        up_axis, up_info = up, {"axis": up, "requested": up}
    up_info["format_convention"] = _FORMAT_UP[suffix]
    vertices = _as_z_up(vertices, up_axis)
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


def _as_z_up(vertices: np.ndarray, axis: str) -> np.ndarray:
    """``vertices`` read with ``axis`` ("y" or "z") up, turned to z up (module docstring)."""
    return vertices @ _Y_TO_Z.T if axis == "y" else vertices


# ----------------------------------------------------------------- evidence: floors of a reading
@dataclass(frozen=True)
class Survey:
    """A coarse heightfield of one reading of a file (its vertices turned so that ``axis`` is up),
    in file units, from which floors are measured at any candidate unit (:func:`floor_evidence`).

    Attributes
    ----------
    axis : str
        The file axis read as up ("y" or "z").
    shape : (ny, nx)
        Grid size in columns.
    cell : float
        Column side, file units.
    walk_column : (w,) int64
        Flat column index ``j * nx + i`` of each span with a walkable top, sorted by (column, height).
    walk_top : (w,) float64
        Height of that top above the scene's bottom, file units.
    walk_headroom : (w,) float64
        Free height above that top, file units (inf when nothing is above).
    lowest_bottom, column_top : (ny * nx,) float64
        Bottom of the lowest and top of the highest span of each column above the scene's bottom,
        file units (inf and -inf for an empty column).
    extent : (3,) float64
        Bounding box size in the reading (x, y horizontal, z up), file units.
    """

    axis: str
    shape: tuple
    cell: float
    walk_column: np.ndarray
    walk_top: np.ndarray
    walk_headroom: np.ndarray
    lowest_bottom: np.ndarray
    column_top: np.ndarray
    extent: np.ndarray


def survey_reading(vertices: np.ndarray, faces: np.ndarray, axis: str) -> Survey:
    """Rasterize one reading of a mesh on a coarse grid (``SURVEY_COLUMNS`` along its longer side).

    Parameters
    ----------
    vertices : (n, 3) float64
        Vertex positions in file units, already turned so that the reading's up is +z.
    faces : (m, 3) int64
    axis : str
        The file axis this reading takes as up, kept for reports.
    """
    from scenekit.navmesh.heightfield import rasterize_triangles, span_headroom

    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    extent = hi - lo
    cell = max(float(extent[:2].max()) / SURVEY_COLUMNS, 1e-9 * max(float(extent.max()), 1e-300))
    nx = int(np.ceil(extent[0] / cell)) + 3
    ny = int(np.ceil(extent[1] / cell)) + 3
    cell_height = cell / 2
    tri = (vertices - lo)[faces]  # corner at the origin: voxel indices stay small
    tri[:, :, :2] += cell  # one empty column round the scene
    hf = rasterize_triangles(
        tri, 0.0, 0.0, nx, ny, cell, cell_height, 45.0, cell_height, underside_tolerance=cell_height / 4
    )
    headroom = span_headroom(hf, cell_height)
    lowest = np.full(nx * ny, np.inf)
    np.minimum.at(lowest, hf.column, hf.bottom * cell_height)
    highest = np.full(nx * ny, -np.inf)
    np.maximum.at(highest, hf.column, hf.top * cell_height)
    return Survey(
        axis=axis,
        shape=(ny, nx),
        cell=cell,
        walk_column=hf.column[hf.walkable],
        walk_top=hf.top[hf.walkable] * cell_height,
        walk_headroom=headroom[hf.walkable],
        lowest_bottom=lowest,
        column_top=highest,
        extent=extent,
    )


def floor_evidence(
    survey: Survey,
    scale: float,
    agent_height: float = SURVEY_AGENT_HEIGHT,
    agent_radius: float = SURVEY_AGENT_RADIUS,
) -> dict:
    """What floors a reading has when its file unit is ``scale`` meters.

    Returns
    -------
    dict
        ``floor_m2``: the lowest walkable surface of each column with at least ``agent_height``
        (meters) of headroom, one survey cell in from its edges; ``storey_m2``: the part of it
        under a ceiling at most ``STOREY_MAX_M`` above; ``open_sky_m2``: the part with nothing
        above, where an agent of ``agent_radius`` fits (not wall tops); ``walled``: the fraction of the open-sky
        floor's edge where something rises at least ``agent_height`` above it (1.0 for a room
        without ceiling, 0 for terrain); ``enclosed_empty_m2``: columns with no floor and nothing
        within ``agent_height`` of the scene's bottom, enclosed by other columns (walls round a
        missing floor). Areas in m^2, rounded to 0.01.
    """
    from scipy import ndimage

    ny, nx = survey.shape
    need = agent_height / scale
    ok = survey.walk_headroom >= need
    columns, first = np.unique(survey.walk_column[ok], return_index=True)
    floor = np.zeros(ny * nx, dtype=bool)
    floor[columns] = True
    headroom = np.zeros(ny * nx)
    headroom[columns] = survey.walk_headroom[ok][first]
    top = np.full(ny * nx, -np.inf)
    top[columns] = survey.walk_top[ok][first]
    inner = ndimage.binary_erosion(floor.reshape(ny, nx)).reshape(-1)
    # open sky where the agent fits (an opening by its radius drops wall tops); its edge is walled
    # where the next column rises agent_height above the floor
    reach = max(1, int(np.ceil(agent_radius / (survey.cell * scale) - 1e-9)))
    climb = SURVEY_MAX_CLIMB / scale + survey.cell  # a step, or a slope up to 45 degrees
    sky = (floor & np.isinf(headroom)).reshape(ny, nx)
    level = np.where(sky, top.reshape(ny, nx), 0.0)
    flat = sky.copy()  # open to the sky, and so are its 4 neighbours at the same level (within a step)
    for axis in (0, 1):
        for step in (1, -1):
            same = np.roll(sky, step, axis) & (np.abs(np.roll(level, step, axis) - level) <= climb)
            flat &= same
    core = ndimage.binary_erosion(flat, iterations=reach)  # where the agent fits: no wall tops
    sky = ndimage.binary_dilation(core, iterations=reach + 1) & sky  # back out to the floor's edge
    edge = ndimage.binary_dilation(sky) & ~sky
    near_level = ndimage.maximum_filter(np.where(sky, level, -np.inf), size=3)
    walls = edge & (survey.column_top.reshape(ny, nx) >= near_level + need)
    # walls round a missing floor
    empty = (~floor & (survey.lowest_bottom >= need)).reshape(ny, nx)
    labels, _ = ndimage.label(empty)
    outside = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    enclosed = empty & ~np.isin(labels, outside)
    cell_m2 = (survey.cell * scale) ** 2
    return {
        "floor_m2": round(float(inner.sum() * cell_m2), 2),
        "storey_m2": round(float((inner & (headroom <= STOREY_MAX_M / scale)).sum() * cell_m2), 2),
        "open_sky_m2": round(float(sky.sum() * cell_m2), 2),
        "walled": round(float(walls.sum() / max(int(edge.sum()), 1)), 3),
        "enclosed_empty_m2": round(float(enclosed.sum() * cell_m2), 2),
    }


def choose_up(
    readings: dict, label: str, scale: float | None = None, convention: str | None = None
) -> tuple[str, dict]:
    """The up axis ("y" or "z") from the floors of both readings, and its report for ``Scene.info``.

    Each reading is measured in its own likely unit (``scale`` when given, else
    :func:`choose_scale`'s guess, meters where that is unsure) and compared in file units.
    In a close call (``confidence < UP_WARN_CONFIDENCE``) the file format's ``convention``
    ("y" for glTF/OBJ, "z" for PLY/STL), when given, is taken, and the warning says so.

    Raises
    ------
    SceneError
        When neither reading has floors, when the readings nearly tie
        (``confidence < UP_REFUSE_CONFIDENCE``) or when the winner is mostly walls round a
        missing floor; the message names the file, gives the evidence and points at ``up=``.

    Warns
    -----
    SceneWarning
        When ``confidence < UP_WARN_CONFIDENCE``.
    """
    import warnings

    evidence, score = {}, {}
    for axis, survey in readings.items():
        s = scale if scale is not None else (_guess_scale(survey) or 1.0)
        evidence[axis] = {"unit_scale": s, **floor_evidence(survey, s)}
        # file units^2, so readings measured in different units compare
        score[axis] = (evidence[axis]["floor_m2"] + evidence[axis]["enclosed_empty_m2"]) / s**2
    best, other = sorted(score, key=lambda a: (-score[a], a))
    confidence = 1.0 - score[other] / score[best] if score[best] > 0 else 0.0
    decided_by = "floor area"
    roofless = [a for a, e in evidence.items() if _roofless_room(e)]
    if len(roofless) == 1:  # walls round a floor open to the sky: a room whose ceiling is missing
        best, other = roofless[0], next(a for a in evidence if a != roofless[0])
        confidence, decided_by = evidence[best]["walled"], "walled floor open to the sky"
    info = {
        "axis": best,
        "requested": "auto",
        "confidence": round(float(confidence), 3),
        "decided_by": decided_by,
        "evidence": evidence,
    }
    seen = "; ".join(
        f"{a} up: floor {e['floor_m2']:g} m^2, walled-in area without floor {e['enclosed_empty_m2']:g} m^2"
        for a, e in sorted(evidence.items())
    )
    fix = "pass up='y' or up='z' (scenekit --up y|z) to choose"
    if score[best] == 0:
        raise SceneError(
            f"{label}: cannot tell the up axis: neither reading has an upward-facing floor with "
            f"{SURVEY_AGENT_HEIGHT:g} m of headroom ({seen}); {fix}"
        )
    win = evidence[best]
    if win["floor_m2"] < win["enclosed_empty_m2"]:
        raise SceneError(
            f"{label}: no floor: with {best} up, walls enclose {win['enclosed_empty_m2']:g} m^2 with no floor "
            f"under them (only {win['floor_m2']:g} m^2 of floor; {seen}); a scan missing its floor, "
            f"or {fix}"
        )
    if confidence < UP_REFUSE_CONFIDENCE:
        raise SceneError(
            f"{label}: cannot tell the up axis: y up and z up give about as much floor "
            f"(confidence {confidence:.2f} < {UP_REFUSE_CONFIDENCE}; {seen}); {fix}"
        )
    if confidence < UP_WARN_CONFIDENCE:
        chosen = convention if convention in readings else best
        why = f"the floors favour {best} up" + (
            f" and the file format's convention is {convention} up" if convention in readings else ""
        )
        info.update(axis=chosen, note=f"close call (confidence {confidence:.2f}): {why}")
        warnings.warn(
            SceneWarning(
                f"{label}: took {chosen} as up, but it was a close call (confidence {confidence:.2f}, {why}; "
                f"{seen}); if the scene is on its side, {fix}"
            ),
            stacklevel=3,
        )
        return chosen, info
    return best, info


def _roofless_room(evidence: dict) -> bool:
    """A reading's floor is mostly open to the sky and walled round (a scan without ceiling)."""
    sky = evidence["open_sky_m2"]
    return sky > 0 and sky >= 0.5 * evidence["floor_m2"] and evidence["walled"] >= ROOFLESS_WALLED


# ------------------------------------------------------------------- evidence: the file's unit
def _plausible(survey: Survey, scale: float) -> bool:
    """The reading's extent makes sense in meters after ``scale``."""
    return (
        MIN_EXTENT_M <= float(survey.extent.max()) * scale <= MAX_EXTENT_M
        and float(survey.extent[2]) * scale <= MAX_HEIGHT_M
    )


def _unit_candidates(survey: Survey) -> tuple[list[str], dict]:
    """Units other than meters whose evidence is unambiguous, and the evidence of every unit."""
    evidence = {
        unit: {"plausible": _plausible(survey, s), **floor_evidence(survey, s)} for unit, s in UNIT_SCALES.items()
    }

    def storeys(unit):  # most of the floor under storey-height ceilings
        e = evidence[unit]
        return e["floor_m2"] > 0 and e["storey_m2"] >= 0.5 * e["floor_m2"]

    others = [u for u in UNIT_SCALES if u != "m" and evidence[u]["plausible"]]
    if evidence["m"]["plausible"]:
        if evidence["m"]["storey_m2"] > 0.1 * evidence["m"]["floor_m2"]:
            return [], evidence  # storeys in meters: meters
        wins = [u for u in others if storeys(u) and float(survey.extent.max()) * UNIT_SCALES[u] >= MIN_BUILDING_M]
        return wins, evidence
    with_storeys = [u for u in others if storeys(u)]
    return (with_storeys if with_storeys else others), evidence


def _guess_scale(survey: Survey) -> float | None:
    """The unit :func:`choose_scale` would pick, or None where it would refuse (no warnings)."""
    wins, evidence = _unit_candidates(survey)
    if len(wins) == 1:
        return UNIT_SCALES[wins[0]]
    if not wins and evidence["m"]["plausible"]:
        return 1.0
    return None


def choose_scale(survey: Survey, label: str) -> tuple[float, dict]:
    """File units to meters for the chosen reading, and its report for ``Scene.info``.

    Meters unless another unit is unambiguous (module docstring); a rescale warns.

    Raises
    ------
    SceneError
        When meters are implausible and no single other unit fits; the message names the
        file, the extent and what each unit would give, and asks for ``scale=``.
    """
    import warnings

    wins, evidence = _unit_candidates(survey)
    info = {"requested": None, "evidence": evidence}
    size = float(survey.extent.max())
    if len(wins) == 1:
        unit = wins[0]
        scale = UNIT_SCALES[unit]
        e = evidence[unit]
        info.update(value=scale, unit=unit, rescaled=True)
        warnings.warn(
            SceneWarning(
                f"{label}: read as {unit} (x{scale:g}): {size:g} units across is {size * scale:.3g} m "
                f"with {e['storey_m2']:g} of {e['floor_m2']:g} m^2 of floor under storey-height ceilings; "
                f"pass scale=1 (scenekit --scale 1) if the file is in meters"
            ),
            stacklevel=3,
        )
        return scale, info
    if not wins and evidence["m"]["plausible"]:
        info.update(value=1.0, unit="m", rescaled=False)
        return 1.0, info
    options = ", ".join(
        f"{u}: {size * UNIT_SCALES[u]:.3g} m across, {evidence[u]['storey_m2']:g} m^2 under storey ceilings"
        for u in UNIT_SCALES
    )
    raise SceneError(
        f"{label}: cannot tell the unit: {size:g} units across and {float(survey.extent[2]):g} high is implausible "
        f"in meters and no single other unit fits ({options}); pass scale= (scenekit --scale 0.01 for "
        f"centimeters, 0.001 for millimeters)"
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


def _as_vertices(vertices, label: str) -> np.ndarray:
    """``vertices`` as a float64 array; a SceneError (not numpy's) for anything not numeric."""
    try:
        array = np.asarray(vertices)
        if array.dtype == object or array.dtype.kind not in "iuf":
            raise TypeError(f"dtype {array.dtype}")
        return array.astype(np.float64)
    except (TypeError, ValueError) as exc:
        raise SceneError(
            f"{label}: vertices must be an (n, 3) array of numbers (meters), got {type(vertices).__name__} ({exc})"
        ) from None


def _as_faces(faces, label: str) -> np.ndarray:
    """``faces`` as an int64 array; a SceneError for non-numbers, booleans and non-integer indices
    (which ``astype`` would silently truncate)."""
    try:
        array = np.asarray(faces)
        if array.dtype == object or array.dtype.kind not in "iuf":
            raise TypeError(f"dtype {array.dtype}")
    except (TypeError, ValueError) as exc:
        raise SceneError(
            f"{label}: faces must be an (m, 3) array of integer vertex indices, got {type(faces).__name__} ({exc})"
        ) from None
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
