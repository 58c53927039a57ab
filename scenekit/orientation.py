"""Which way is up and what unit a mesh file is in, from its floors.

Units: meters, except where a name or docstring says *file units* (a :class:`Survey` is
measured in the file's own units, before any scale is known). Frames: the project's world
frame, right-handed, z up; a *reading* of a file is its vertices (node transforms applied)
turned so that one file axis, y or z, becomes +z.

:func:`scenekit.scene.load_scene` calls this module: :func:`survey_reading` for each reading,
:func:`choose_up` to pick one, :func:`as_z_up` to turn the file, then :func:`choose_scale`.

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
of the winner's score is missing floor (a mesh of walls only), :func:`~scenekit.scene.load_scene`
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
The decision and its evidence are kept in ``Scene.info["scale"]``. After scaling,
:func:`~scenekit.scene.load_scene` rejects a largest extent under ``MIN_EXTENT_M`` = 0.5 m
or over ``MAX_EXTENT_M`` = 10 km as absurd.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from scenekit.scene import MAX_EXTENT_M, MIN_EXTENT_M, SceneError, SceneWarning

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
FORMAT_UP = {".glb": "y", ".gltf": "y", ".obj": "y", ".ply": "z", ".stl": "z"}
_Y_TO_Z = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def as_z_up(vertices: np.ndarray, axis: str) -> np.ndarray:
    """``vertices`` read with ``axis`` ("y" or "z") up, turned to z up (module docstring).

    Parameters
    ----------
    vertices : (n, 3) float64
        Vertex positions, any unit, the file's frame.
    axis : {"y", "z"}
        The file axis that is up.
    """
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


def _decide_unit(survey: Survey) -> tuple[str | None, dict]:
    """The unit :func:`choose_scale` takes ("m", "cm" or "mm"; None where it refuses) and the
    evidence of every unit."""
    wins, evidence = _unit_candidates(survey)
    if len(wins) == 1:
        return wins[0], evidence
    if not wins and evidence["m"]["plausible"]:
        return "m", evidence
    return None, evidence


def _guess_scale(survey: Survey) -> float | None:
    """The scale :func:`choose_scale` would pick, or None where it would refuse (no warnings)."""
    unit, _ = _decide_unit(survey)
    return None if unit is None else UNIT_SCALES[unit]


def choose_scale(survey: Survey, label: str) -> tuple[float, dict]:
    """File units to meters for the chosen reading, and its report for ``Scene.info``.

    Meters unless another unit is unambiguous (module docstring); a rescale warns.

    Raises
    ------
    SceneError
        When meters are implausible and no single other unit fits; the message names the
        file, the extent and what each unit would give, and asks for ``scale=``.
    """
    unit, evidence = _decide_unit(survey)
    size = float(survey.extent.max())
    if unit is None:
        options = ", ".join(
            f"{u}: {size * UNIT_SCALES[u]:.3g} m across, {evidence[u]['storey_m2']:g} m^2 under storey ceilings"
            for u in UNIT_SCALES
        )
        raise SceneError(
            f"{label}: cannot tell the unit: {size:g} units across and {float(survey.extent[2]):g} high is "
            f"implausible in meters and no single other unit fits ({options}); pass scale= (scenekit --scale 0.01 "
            f"for centimeters, 0.001 for millimeters)"
        )
    scale = UNIT_SCALES[unit]
    info = {"requested": None, "evidence": evidence, "value": scale, "unit": unit, "rescaled": unit != "m"}
    if unit != "m":
        e = evidence[unit]
        warnings.warn(
            SceneWarning(
                f"{label}: read as {unit} (x{scale:g}): {size:g} units across is {size * scale:.3g} m "
                f"with {e['storey_m2']:g} of {e['floor_m2']:g} m^2 of floor under storey-height ceilings; "
                f"pass scale=1 (scenekit --scale 1) if the file is in meters"
            ),
            stacklevel=3,
        )
    return scale, info
