"""Apartment layout -> triangle mesh: boxes, grids, holes and scan noise.

World frame, meters, z up. The mesh is made of axis-aligned rectangles: the floor
(+z, z = 0) and ceiling (-z) sheets over the whole footprint, then the outward
faces of boxes - walls split at their door gaps, lintels above doors, furniture.
Each rectangle is cut into a grid of cells (:mod:`scenekit.procgen.tessellate`); scan-style
holes drop wall and ceiling triangles; scan noise moves vertices along their
faces' normals. Stages, in the order :func:`surface_mesh` calls them:
``tessellate -> cut_holes -> weld -> add_noise``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenekit.procgen.floorplan import FloorPlan
from scenekit.procgen.furnish import Piece
from scenekit.procgen.tessellate import ALL_FACES, FACE_BITS, NO_BOTTOM, box_faces, grid_counts, tessellate, weld

#: Surface kinds of the triangles, in code order (``Scene.stats["kind_counts"]`` keys).
KINDS = ("floor", "ceiling", "wall", "furniture", "clutter")
FLOOR, CEILING, WALL, FURNITURE, CLUTTER = range(5)
#: Holes in walls start above this height, meters (the navmesh sees walls intact).
HOLE_MIN_HEIGHT_M = 1.0


@dataclass(frozen=True)
class ApartmentLayout:
    """The 2-D plan and furniture an apartment mesh is built from."""

    plan: FloorPlan
    pieces: tuple[Piece, ...]
    free_area: float  #: floor not covered by walls or furniture, m^2


@dataclass(frozen=True)
class SurfaceMesh:
    """Result of :func:`surface_mesh`.

    Attributes
    ----------
    vertices : (n, 3) float64
        Meters, world frame, welded (shared corners merged).
    faces : (m, 3) int64
        Triangles, normals pointing out of solids (floor +z, ceiling -z).
    face_kind : (m,) int64
        Index into :data:`KINDS`.
    holes : int
        Holes cut.
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_kind: np.ndarray
    holes: int


def layout_rectangles(layout: ApartmentLayout) -> tuple[np.ndarray, ...]:
    """Every surface of the apartment as rectangles.

    Returns
    -------
    origins, u, v : (r, 3) float64
        Rectangles ``origin + s u + t v`` (meters) facing ``u x v``.
    kind : (r,) int64
        Index into :data:`KINDS`.
    """
    boxes, masks, box_kind = layout_boxes(layout)
    origins, u, v, owner = box_faces(boxes, masks)
    sheets = _floor_and_ceiling(layout.plan)
    return (
        np.concatenate([sheets[0], origins]),
        np.concatenate([sheets[1], u]),
        np.concatenate([sheets[2], v]),
        np.concatenate([[FLOOR, CEILING], box_kind[owner]]).astype(np.int64),
    )


def surface_mesh(
    origins: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    kind: np.ndarray,
    edge_length: float | None,
    rng: np.random.Generator,
    hole_count: int,
    hole_radius: tuple[float, float],
    wall_noise: float,
    floor_unevenness: float,
) -> SurfaceMesh:
    """Tessellate the rectangles, cut holes, weld and add noise.

    Parameters
    ----------
    origins, u, v, kind
        From :func:`layout_rectangles`.
    edge_length : float or None
        Largest cell side, meters; None = two triangles a rectangle.
    rng : numpy.random.Generator
    hole_count : int
        Holes to cut in walls (above ``HOLE_MIN_HEIGHT_M``) and the ceiling.
    hole_radius : (2,) float
        Hole radius range, meters.
    wall_noise, floor_unevenness : float
        Noise standard deviation off the floor and peak floor height deviation, meters.
    """
    vertices, faces, face_rect = tessellate(origins, u, v, *grid_counts(u, v, edge_length))
    face_kind = kind[face_rect]
    face_axis = np.argmax(np.abs(np.cross(u, v)), axis=1)[face_rect]  # normal axis 0/1/2
    keep = cut_holes(vertices, faces, face_kind, rng, hole_count, hole_radius)
    faces, face_kind, face_axis = faces[keep], face_kind[keep], face_axis[keep]
    vertices, faces = weld(vertices, faces)
    vertices = add_noise(vertices, faces, face_axis, rng, wall_noise, floor_unevenness)
    return SurfaceMesh(vertices, faces, face_kind, hole_count)


def layout_boxes(layout: ApartmentLayout) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Walls (split at door gaps, lintels above doors) and furniture as boxes.

    Returns
    -------
    boxes : (k, 2, 3) float64
        Min and max corners, meters.
    masks : (k,) int
        Faces to emit (:data:`scenekit.procgen.tessellate.FACE_BITS`): no bottoms on the floor.
    kind : (k,) int64
        WALL, FURNITURE or CLUTTER.
    """
    plan = layout.plan
    half, height = 0.5 * plan.wall_thickness, plan.wall_height
    boxes, masks, kinds = [], [], []

    def wall_box(axis, c, a0, a1, z0, z1):
        if axis == 0:
            return [[a0, c - half, z0], [a1, c + half, z1]]
        return [[c - half, a0, z0], [c + half, a1, z1]]

    for wall in plan.walls:
        gaps = sorted(
            (
                d
                for d in plan.doors
                if d.axis == wall.axis
                and abs(d.c - wall.c) < 1e-9
                and wall.a0 - 1e-9 <= d.a0
                and d.a1 <= wall.a1 + 1e-9
            ),
            key=lambda d: d.a0,
        )
        start = wall.a0
        for door in gaps + [None]:
            end = wall.a1 if door is None else door.a0
            if end - start > 1e-6:
                boxes.append(wall_box(wall.axis, wall.c, start, end, 0.0, height))
                masks.append(NO_BOTTOM)
                kinds.append(WALL)
            if door is not None:
                if door.lintel:
                    ends = FACE_BITS["-x"] | FACE_BITS["+x"] if wall.axis == 0 else FACE_BITS["-y"] | FACE_BITS["+y"]
                    boxes.append(wall_box(wall.axis, wall.c, door.a0, door.a1, plan.door_height, height))
                    masks.append(ALL_FACES & ~ends)
                    kinds.append(WALL)
                start = door.a1
    for piece in layout.pieces:
        for box in piece.boxes:
            boxes.append(box)
            masks.append(NO_BOTTOM if box[0, 2] <= 1e-9 or not piece.on_floor else ALL_FACES)
            kinds.append(CLUTTER if piece.kind == "clutter" else FURNITURE)
    return (np.asarray(boxes, dtype=np.float64).reshape(-1, 2, 3), np.asarray(masks), np.asarray(kinds, dtype=np.int64))


def _floor_and_ceiling(plan: FloorPlan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Floor (+z, z = 0) and ceiling (-z) sheets over the outer footprint."""
    half = 0.5 * plan.wall_thickness
    w, d = plan.width + 2 * half, plan.depth + 2 * half
    origins = np.array([[-half, -half, 0.0], [-half, -half, plan.wall_height]])
    u = np.array([[w, 0.0, 0.0], [0.0, d, 0.0]])
    v = np.array([[0.0, d, 0.0], [w, 0.0, 0.0]])
    return origins, u, v


def cut_holes(vertices, faces, face_kind, rng, count: int, radius: tuple[float, float]) -> np.ndarray:
    """(m,) bool faces to keep: ``count`` holes drop wall (above ``HOLE_MIN_HEIGHT_M``)
    and ceiling triangles whose centroid lies within a drawn radius of a random
    (area-weighted) wall or ceiling point. Never floor triangles."""
    keep = np.ones(len(faces), dtype=bool)
    if count == 0:
        return keep
    candidates = np.nonzero((face_kind == CEILING) | (face_kind == WALL))[0]
    tri = vertices[faces[candidates]]
    centroid = tri.mean(axis=1)
    high = (face_kind[candidates] == CEILING) | (centroid[:, 2] > HOLE_MIN_HEIGHT_M)
    candidates, tri, centroid = candidates[high], tri[high], centroid[high]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    picks = rng.choice(len(candidates), size=count, p=area / area.sum())
    radii = rng.uniform(*radius, size=count)
    for center, r in zip(centroid[picks], radii):
        offset = centroid - center
        keep[candidates[np.einsum("ij,ij->i", offset, offset) < r**2]] = False
    return keep


def add_noise(vertices, faces, face_axis, rng, wall_noise: float, floor_unevenness: float) -> np.ndarray:
    """Scan-like surface noise; ``face_axis`` (m,) is each face's normal axis (0, 1, 2).

    Floor-level vertices follow a smooth height field (peak ``floor_unevenness``).
    Every other vertex moves by white noise (``wall_noise``) along the normal axes
    of the faces it belongs to only, like depth-sensor noise: a wall vertex moves
    across the wall, a ceiling vertex up or down, and edges keep their extent.
    """
    if wall_noise == 0 and floor_unevenness == 0:
        return vertices
    out = vertices.copy()
    floor = np.abs(vertices[:, 2]) < 1e-9
    # a sum of 4 plane waves (wavelength 1.5-6 m), peak <= floor_unevenness_m
    waves = 4
    angle = rng.uniform(0, 2 * np.pi, waves)
    wavenumber = 2 * np.pi / rng.uniform(1.5, 6.0, waves)
    phase = rng.uniform(0, 2 * np.pi, waves)
    k = np.stack([np.cos(angle), np.sin(angle)], axis=1) * wavenumber[:, None]
    xy = vertices[floor, :2]
    out[floor, 2] = floor_unevenness / waves * np.cos(xy @ k.T + phase).sum(axis=1)
    along = np.zeros(vertices.shape, dtype=bool)
    for corner in range(3):
        along[faces[:, corner], face_axis] = True
    noise = rng.normal(0.0, wall_noise, size=vertices.shape) * along
    out[~floor] += noise[~floor]
    return out
