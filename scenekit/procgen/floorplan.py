"""Apartment floor plans: a rectangle split recursively into rooms, walls and doors.

All coordinates are meters in the world frame (z up); a plan is 2-D (x, y) and
its walls stand on the floor z = 0.

How a plan is made
------------------
1. The footprint, a ``width x depth`` rectangle with its corner at the origin, is
   split recursively: a rectangle larger than a drawn threshold is cut across its
   longer side at 35-65% (both parts keep ``min_room_side``); the leaves are rooms.
2. Every cut is an interior wall spanning the rectangle it cut; the footprint's
   border gives four exterior walls. Rectangles are measured to wall center lines.
3. Every cut gets one door between a room on each side of it. Each subtree is
   connected by its own cuts, so the doors connect all rooms into one region
   (a spanning tree); extra doors add loops. A connection is sometimes a wide
   opening (open-plan living/kitchen) instead of a door.
4. Rooms get a kind (living, kitchen, bedroom, bathroom) that decides furniture.

Door centers keep ``wall_thickness / 2 + DOOR_JAMB_M`` plus half the door width
from the ends of the wall stretch shared by the two rooms, so a door never cuts
into a perpendicular wall.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Smallest solid wall between a door and a perpendicular wall's face, meters.
DOOR_JAMB_M = 0.05
#: Width range of a wide opening, meters.
OPENING_WIDTH_M = (1.2, 2.4)
#: Rooms below this interior area become bathrooms (when there are >= 3 rooms), m^2.
BATHROOM_MAX_AREA_M2 = 9.0
ROOM_KINDS = ("living", "kitchen", "bedroom", "bathroom")


class FloorPlanError(ValueError):
    """No valid floor plan exists for the requested numbers."""


@dataclass(frozen=True)
class Room:
    """One rectangular room.

    Attributes
    ----------
    bounds : (4,) tuple of float
        ``(x0, y0, x1, y1)`` of the wall center lines around the room, meters.
    interior : (4,) tuple of float
        ``(x0, y0, x1, y1)`` of the walls' inner faces (free floor), meters.
    kind : str
        One of :data:`ROOM_KINDS`.
    """

    bounds: tuple[float, float, float, float]
    interior: tuple[float, float, float, float]
    kind: str

    @property
    def area(self) -> float:
        """Interior floor area, m^2."""
        x0, y0, x1, y1 = self.interior
        return (x1 - x0) * (y1 - y0)


@dataclass(frozen=True)
class Wall:
    """A straight wall, axis-aligned, standing on the floor.

    ``axis`` is the direction it runs: 0 = along x (the wall sits at y = ``c``),
    1 = along y (at x = ``c``). It covers ``a0..a1`` along that axis (center line,
    meters) and is ``thickness`` thick, centered on the line.
    """

    axis: int
    c: float
    a0: float
    a1: float
    exterior: bool


@dataclass(frozen=True)
class Door:
    """A gap in a wall between two rooms.

    ``axis``/``c`` are those of its wall; the gap covers ``a0..a1`` along the wall,
    meters. ``lintel`` is False for a wide opening (gap to the ceiling), True for a
    door (wall above ``door_height``). ``rooms`` are the indices it connects.
    """

    axis: int
    c: float
    a0: float
    a1: float
    lintel: bool
    rooms: tuple[int, int]

    @property
    def width(self) -> float:
        return self.a1 - self.a0

    @property
    def center(self) -> np.ndarray:
        """(2,) float64: the gap's center on the wall line, meters (x, y)."""
        mid = 0.5 * (self.a0 + self.a1)
        return np.array([mid, self.c] if self.axis == 0 else [self.c, mid])


@dataclass(frozen=True)
class FloorPlan:
    """Rooms, walls and doors of one single-storey apartment (meters, z up)."""

    width: float
    depth: float
    wall_thickness: float
    wall_height: float
    door_height: float
    rooms: tuple[Room, ...]
    walls: tuple[Wall, ...]
    doors: tuple[Door, ...]

    @property
    def footprint_area(self) -> float:
        """Area inside the exterior walls' center lines, m^2."""
        return self.width * self.depth

    @property
    def interior_area(self) -> float:
        """Sum of the rooms' free floor areas (walls excluded), m^2."""
        return float(sum(room.area for room in self.rooms))


@dataclass
class _Cut:
    axis: int  # direction the new wall runs
    c: float
    a0: float
    a1: float
    side_a: list[int]
    side_b: list[int]


def plan_floor(
    rng: np.random.Generator,
    footprint_area: float,
    max_aspect: float,
    max_room_area: float,
    min_room_side: float,
    wall_thickness: float,
    wall_height: float,
    door_height: float,
    door_width: tuple[float, float],
    opening_probability: float,
    extra_door_probability: float,
) -> FloorPlan:
    """Draw a floor plan (module docstring).

    Parameters
    ----------
    rng : numpy.random.Generator
        The only source of randomness.
    footprint_area : float
        Area inside the exterior walls' center lines, m^2.
    max_aspect : float
        Largest footprint side ratio (>= 1).
    max_room_area : float
        A rectangle above a threshold drawn in [0.5, 1] x this is split, m^2.
    min_room_side : float
        Smallest room side (center lines), meters.
    wall_thickness, wall_height, door_height : float
        Meters.
    door_width : (2,) tuple of float
        Door width range, meters.
    opening_probability, extra_door_probability : float
        Chance that a connection is a wide opening; chance of a loop door per
        further shared wall stretch, in [0, 1].

    Raises
    ------
    FloorPlanError
        When no door fits after 50 attempts (rooms far too small for the doors).
    """
    for _ in range(50):
        aspect = rng.uniform(1.0, max_aspect)
        width = float(np.sqrt(footprint_area * aspect))
        depth = float(footprint_area / width)
        leaves: list[tuple[float, float, float, float]] = []
        cuts: list[_Cut] = []
        _split((0.0, 0.0, width, depth), rng, max_room_area, min_room_side, leaves, cuts)
        doors = _place_doors(
            leaves,
            cuts,
            rng,
            wall_thickness,
            door_width,
            opening_probability,
            extra_door_probability,
        )
        if doors is not None:
            break
    else:
        raise FloorPlanError(
            f"no floor plan with doors of {door_width[0]}-{door_width[1]} m fits rooms of side "
            f">= {min_room_side} m and walls of {wall_thickness} m; raise min_room_side"
        )
    half = 0.5 * wall_thickness
    walls = [
        Wall(0, 0.0, -half, width + half, True),
        Wall(0, depth, -half, width + half, True),
        Wall(1, 0.0, -half, depth + half, True),
        Wall(1, width, -half, depth + half, True),
    ] + [Wall(cut.axis, cut.c, cut.a0, cut.a1, False) for cut in cuts]
    interiors = [(x0 + half, y0 + half, x1 - half, y1 - half) for x0, y0, x1, y1 in leaves]
    kinds = _room_kinds(interiors, rng)
    rooms = tuple(Room(b, i, k) for b, i, k in zip(leaves, interiors, kinds))
    return FloorPlan(width, depth, wall_thickness, wall_height, door_height, rooms, tuple(walls), tuple(doors))


def _split(rect, rng, max_room_area, min_side, leaves, cuts) -> list[int]:
    """Split ``rect`` recursively; append leaves and cuts; return this subtree's leaves."""
    x0, y0, x1, y1 = rect
    sides = (x1 - x0, y1 - y0)
    threshold = max_room_area * rng.uniform(0.5, 1.0)
    # the axis to cut across: the longer side, if it holds two rooms
    across = int(np.argmax(sides))
    if sides[across] * sides[1 - across] <= threshold or sides[across] < 2 * min_side:
        leaves.append(rect)
        return [len(leaves) - 1]
    length = sides[across]
    at = float(np.clip(length * rng.uniform(0.35, 0.65), min_side, length - min_side))
    if across == 0:  # cut at x = x0 + at; the new wall runs along y
        part_a, part_b = (x0, y0, x0 + at, y1), (x0 + at, y0, x1, y1)
        cut = _Cut(1, x0 + at, y0, y1, [], [])
    else:
        part_a, part_b = (x0, y0, x1, y0 + at), (x0, y0 + at, x1, y1)
        cut = _Cut(0, y0 + at, x0, x1, [], [])
    cuts.append(cut)
    cut.side_a = _split(part_a, rng, max_room_area, min_side, leaves, cuts)
    cut.side_b = _split(part_b, rng, max_room_area, min_side, leaves, cuts)
    return cut.side_a + cut.side_b


def _shared_stretches(cut: _Cut, leaves) -> list[tuple[float, float, int, int]]:
    """Wall stretches along ``cut`` shared by a room on each side: (a0, a1, room_a, room_b)."""
    lo, hi = (1, 3) if cut.axis == 0 else (0, 2)  # index of the coordinate across the wall
    along = (0, 2) if cut.axis == 0 else (1, 3)

    def touching(ids, edge):
        return [(leaves[i][along[0]], leaves[i][along[1]], i) for i in ids if abs(leaves[i][edge] - cut.c) < 1e-9]

    side_a = touching(cut.side_a, hi)  # rooms below/left end at the cut
    side_b = touching(cut.side_b, lo)
    out = []
    for a0, a1, i in side_a:
        for b0, b1, j in side_b:
            s0, s1 = max(a0, b0), min(a1, b1)
            if s1 > s0:
                out.append((s0, s1, i, j))
    return out


def _place_doors(leaves, cuts, rng, thickness, door_width, opening_p, extra_p):
    """One door per cut (spanning tree) plus loop doors; None when a door does not fit."""
    margin = 0.5 * thickness + DOOR_JAMB_M
    doors: list[Door] = []
    for cut in cuts:
        stretches = _shared_stretches(cut, leaves)
        usable = [s for s in stretches if s[1] - s[0] - 2 * margin >= door_width[0]]
        if not usable:
            return None
        order = rng.permutation(len(usable))
        first = True
        for k in order:
            if not first and rng.random() >= extra_p:
                continue
            s0, s1, i, j = usable[k]
            room = s1 - s0 - 2 * margin
            if rng.random() < opening_p and room >= OPENING_WIDTH_M[0]:
                width = rng.uniform(OPENING_WIDTH_M[0], min(OPENING_WIDTH_M[1], room))
                lintel = False
            else:
                width = min(rng.uniform(door_width[0], door_width[1]), room)
                lintel = True
            start = s0 + margin + rng.uniform(0.0, room - width)
            doors.append(Door(cut.axis, cut.c, start, start + width, lintel, (i, j)))
            first = False
    return doors


def _room_kinds(interiors, rng) -> list[str]:
    """Largest room living; with >= 3 rooms the small ones bathrooms and one kitchen."""
    areas = np.array([(x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in interiors])
    kinds = ["bedroom"] * len(areas)
    order = np.argsort(-areas, kind="stable")
    kinds[order[0]] = "living"
    if len(areas) >= 3:
        rest = [int(i) for i in order[1:]]
        small = [i for i in rest if areas[i] < BATHROOM_MAX_AREA_M2]
        for i in small[: max(1, len(areas) // 4)]:
            kinds[i] = "bathroom"
        others = [i for i in rest if kinds[i] == "bedroom"]
        if len(others) >= 2:
            kinds[others[int(rng.integers(len(others)))]] = "kitchen"
    return kinds
