"""Furniture and clutter for a floor plan, placed so that every room stays passable.

Pieces are unions of axis-aligned boxes, meters, world frame (z up), standing on
the floor z = 0 (clutter also stands on furniture tops). Sizes follow common
furniture (beds 0.9-1.8 x 2.0 m, tables 0.75 m high, wardrobes 0.6 m deep, ...).

Placement, room by room
-----------------------
A room's free floor is a grid of ``CELL_M`` cells. In front of every door a zone
``DOOR_ZONE_DEPTH_M`` deep stays empty. A candidate piece (against a wall, its
back ``WALL_GAP_M`` off the wall, or free-standing for tables and chairs) is
kept only if it overlaps nothing, and if afterwards the floor cells farther than
``clearance`` from any obstacle still form one region that reaches every door
and holds at least ``MIN_REACHABLE_FRACTION`` of such cells. So a robot of
radius < ``clearance`` can reach every door and almost all free floor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from scenekit.procgen.floorplan import FloorPlan

CELL_M = 0.05
DOOR_ZONE_DEPTH_M = 0.9
#: Extra width kept free on each side of a door's zone, meters.
DOOR_ZONE_SIDE_M = 0.1
WALL_GAP_M = 0.02
#: Smallest gap kept between two pieces, meters.
PIECE_GAP_M = 0.05
MIN_REACHABLE_FRACTION = 0.9
TRIES_PER_PIECE = 12

# room kind -> [(template, placement, weight)]; the first entry is placed first and once
_ROOM_CATALOG = {
    "living": [
        ("sofa", "wall", 3),
        ("table", "free", 2),
        ("shelf", "wall", 2),
        ("cabinet", "wall", 2),
        ("armchair", "free", 1),
        ("chair", "free", 1),
    ],
    "bedroom": [
        ("bed", "wall", 3),
        ("wardrobe", "wall", 2),
        ("desk", "wall", 1),
        ("cabinet", "wall", 2),
        ("chair", "free", 1),
        ("shelf", "wall", 1),
    ],
    "kitchen": [
        ("counter", "wall", 3),
        ("table", "free", 2),
        ("chair", "free", 2),
        ("cabinet", "wall", 1),
        ("fridge", "wall", 1),
    ],
    "bathroom": [("bathtub", "wall", 2), ("toilet", "wall", 2), ("cabinet", "wall", 1)],
}


@dataclass(frozen=True)
class Piece:
    """One furniture piece or clutter item.

    Attributes
    ----------
    kind : str
        Template name ("bed", "table", ..., "clutter").
    boxes : (k, 2, 3) float64
        Min and max corner of each box, meters, world frame.
    footprint : (4,) tuple of float
        ``(x0, y0, x1, y1)`` covered on the floor (or on its host), meters.
    on_floor : bool
        False for clutter standing on another piece.
    """

    kind: str
    boxes: np.ndarray
    footprint: tuple[float, float, float, float]
    on_floor: bool = True


def furnish(
    plan: FloorPlan,
    rng: np.random.Generator,
    furniture_per_m2: float,
    clutter_per_m2: float,
    clearance: float,
) -> tuple[list[Piece], float]:
    """Furnish every room of ``plan``.

    Parameters
    ----------
    plan : FloorPlan
    rng : numpy.random.Generator
        The only source of randomness.
    furniture_per_m2, clutter_per_m2 : float
        Mean pieces per m^2 of room floor (Poisson counts per room).
    clearance : float
        Radius that must still reach every door, meters (agent radius plus margin).

    Returns
    -------
    pieces : list of Piece
    free_area : float
        Floor not covered by walls or pieces, m^2.
    """
    pieces: list[Piece] = []
    free_area = 0.0
    for index, room in enumerate(plan.rooms):
        grid = _RoomGrid(room.interior, _door_zones(plan, index), clearance)
        tops: list[tuple[tuple[float, float, float, float], float]] = []
        catalog = _ROOM_CATALOG[room.kind]
        names = [c[0] for c in catalog]
        weights = np.array([c[2] for c in catalog[1:]], dtype=np.float64)
        count = int(rng.poisson(furniture_per_m2 * room.area))
        for k in range(count):  # the room's main piece once, then the others at random
            pick = 0 if k == 0 else 1 + int(rng.choice(len(names) - 1, p=weights / weights.sum()))
            name, mode, _ = catalog[pick]
            width, depth, parts, top = _TEMPLATES[name](rng)
            piece = _place(grid, rng, name, mode, width, depth, parts)
            if piece is not None:
                pieces.append(piece)
                if top is not None:
                    tops.append((piece.footprint, top))
        for _ in range(int(rng.poisson(clutter_per_m2 * room.area))):
            piece = _place_clutter(grid, rng, tops)
            if piece is not None:
                pieces.append(piece)
        free_area += float((~grid.blocked).sum()) * CELL_M**2
    return pieces, free_area


class _RoomGrid:
    """Occupancy of one room's free floor, ``CELL_M`` cells, row = y, column = x."""

    def __init__(self, interior, zones, clearance: float):
        self.x0, self.y0, x1, y1 = interior
        self.interior = interior
        self.nx = max(1, int(round((x1 - self.x0) / CELL_M)))
        self.ny = max(1, int(round((y1 - self.y0) / CELL_M)))
        self.blocked = np.zeros((self.ny, self.nx), dtype=bool)
        self.keep_free = np.zeros_like(self.blocked)
        self.clearance_cells = clearance / CELL_M
        self.seeds = []
        for rect, seed in zones:
            self.keep_free[self._slices(rect)] = True
            self.seeds.append(
                (
                    min(int((seed[1] - self.y0) / CELL_M), self.ny - 1),
                    min(int((seed[0] - self.x0) / CELL_M), self.nx - 1),
                )
            )

    def _slices(self, rect) -> tuple[slice, slice]:
        x0, y0, x1, y1 = rect
        c0 = max(0, int(np.floor((x0 - self.x0) / CELL_M)))
        c1 = min(self.nx, int(np.ceil((x1 - self.x0) / CELL_M)))
        r0 = max(0, int(np.floor((y0 - self.y0) / CELL_M)))
        r1 = min(self.ny, int(np.ceil((y1 - self.y0) / CELL_M)))
        return slice(r0, max(r0, r1)), slice(c0, max(c0, c1))

    def inside(self, rect) -> bool:
        ix0, iy0, ix1, iy1 = self.interior
        return rect[0] >= ix0 - 1e-9 and rect[1] >= iy0 - 1e-9 and rect[2] <= ix1 + 1e-9 and rect[3] <= iy1 + 1e-9

    def try_block(self, rect) -> bool:
        """Block ``rect`` if it overlaps nothing and the room stays passable."""
        if not self.inside(rect):
            return False
        g = PIECE_GAP_M
        grown = self._slices((rect[0] - g, rect[1] - g, rect[2] + g, rect[3] + g))
        if self.blocked[grown].any() or self.keep_free[self._slices(rect)].any():
            return False
        candidate = self.blocked.copy()
        candidate[self._slices(rect)] = True
        free = np.pad(~candidate, 1, constant_values=False)
        passable = ndimage.distance_transform_edt(free)[1:-1, 1:-1] > self.clearance_cells
        labels, _ = ndimage.label(passable)
        seed_labels = {int(labels[s]) for s in self.seeds}
        if 0 in seed_labels or len(seed_labels) > 1:
            return False
        if self.seeds:
            reached = int((labels == seed_labels.pop()).sum())
            if reached < MIN_REACHABLE_FRACTION * int(passable.sum()):
                return False
        self.blocked = candidate
        return True


def _door_zones(plan: FloorPlan, index: int):
    """(rect, seed point) in front of each door of room ``index``, clipped to the room."""
    room = plan.rooms[index]
    ix0, iy0, ix1, iy1 = room.interior
    center = ((ix0 + ix1) / 2, (iy0 + iy1) / 2)
    depth, side = DOOR_ZONE_DEPTH_M, DOOR_ZONE_SIDE_M
    zones = []
    for door in plan.doors:
        if index not in door.rooms:
            continue
        mid = 0.5 * (door.a0 + door.a1)
        lo, hi = door.a0 - side, door.a1 + side
        if door.axis == 0:  # wall along x at y = c
            if center[1] > door.c:
                rect, inward = (lo, iy0, hi, iy0 + depth), (mid, iy0 + depth / 2)
            else:
                rect, inward = (lo, iy1 - depth, hi, iy1), (mid, iy1 - depth / 2)
        else:
            if center[0] > door.c:
                rect, inward = (ix0, lo, ix0 + depth, hi), (ix0 + depth / 2, mid)
            else:
                rect, inward = (ix1 - depth, lo, ix1, hi), (ix1 - depth / 2, mid)
        zones.append((rect, inward))
    return zones


def _transform(parts: np.ndarray, origin, side: str, width: float, depth: float) -> np.ndarray:
    """Map template boxes (local x along the wall, y away from it) into the world."""
    lo, hi = parts[:, 0], parts[:, 1]
    ox, oy = origin
    if side == "south":  # back against the wall at low y
        xs, ys = (ox + lo[:, 0], ox + hi[:, 0]), (oy + lo[:, 1], oy + hi[:, 1])
    elif side == "north":  # back against the wall at high y
        xs, ys = (ox + width - hi[:, 0], ox + width - lo[:, 0]), (oy - hi[:, 1], oy - lo[:, 1])
    elif side == "west":
        xs, ys = (ox + lo[:, 1], ox + hi[:, 1]), (oy + lo[:, 0], oy + hi[:, 0])
    else:  # east
        xs, ys = (ox - hi[:, 1], ox - lo[:, 1]), (oy + lo[:, 0], oy + hi[:, 0])
    out = np.empty_like(parts)
    out[:, 0, 0], out[:, 1, 0] = xs
    out[:, 0, 1], out[:, 1, 1] = ys
    out[:, :, 2] = parts[:, :, 2]
    return out


def _place(grid: _RoomGrid, rng, name, mode, width, depth, parts) -> Piece | None:
    ix0, iy0, ix1, iy1 = grid.interior
    sides = ("south", "north", "west", "east")
    lengths = np.array([ix1 - ix0, ix1 - ix0, iy1 - iy0, iy1 - iy0])
    for _ in range(TRIES_PER_PIECE):
        if mode == "free":
            side = ("south", "west")[int(rng.integers(2))]
            along_x = side == "south"
            fx, fy = (width, depth) if along_x else (depth, width)
            if fx > ix1 - ix0 or fy > iy1 - iy0:
                continue
            ox, oy = rng.uniform(ix0, ix1 - fx), rng.uniform(iy0, iy1 - fy)
        else:
            side = sides[int(rng.choice(4, p=lengths / lengths.sum()))]
            along = lengths[sides.index(side)]
            if width > along:
                continue
            s = rng.uniform(0.0, along - width)
            gap = WALL_GAP_M
            ox, oy = {
                "south": (ix0 + s, iy0 + gap),
                "north": (ix0 + s, iy1 - gap),
                "west": (ix0 + gap, iy0 + s),
                "east": (ix1 - gap, iy0 + s),
            }[side]
        boxes = _transform(parts, (ox, oy), side, width, depth)
        rect = (boxes[:, 0, 0].min(), boxes[:, 0, 1].min(), boxes[:, 1, 0].max(), boxes[:, 1, 1].max())
        if grid.try_block(rect):
            return Piece(name, boxes, tuple(float(v) for v in rect))
    return None


def _place_clutter(grid: _RoomGrid, rng, tops) -> Piece | None:
    """A small box on a furniture top (half the time, when there is one) or the floor."""
    sx, sy = rng.uniform(0.1, 0.45, size=2)
    height = rng.uniform(0.05, 0.5)
    if tops and rng.random() < 0.5:
        (x0, y0, x1, y1), z = tops[int(rng.integers(len(tops)))]
        if x1 - x0 <= sx or y1 - y0 <= sy:
            return None
        ox, oy = rng.uniform(x0, x1 - sx), rng.uniform(y0, y1 - sy)
        box = np.array([[[ox, oy, z], [ox + sx, oy + sy, z + height]]])
        return Piece("clutter", box, (ox, oy, ox + sx, oy + sy), on_floor=False)
    parts = np.array([[[0.0, 0.0, 0.0], [sx, sy, height]]])
    piece = _place(grid, rng, "clutter", "wall" if rng.random() < 0.6 else "free", sx, sy, parts)
    return piece


def _boxes(*rows) -> np.ndarray:
    """Template boxes from rows ``(x0, y0, z0, x1, y1, z1)``; returns (k, 2, 3)."""
    return np.array(rows, dtype=np.float64).reshape(-1, 2, 3)


def _legged(w, d, h, top=0.04, leg=0.05):
    return _boxes(
        (0, 0, h - top, w, d, h),
        (0, 0, 0, leg, leg, h - top),
        (w - leg, 0, 0, w, leg, h - top),
        (0, d - leg, 0, leg, d, h - top),
        (w - leg, d - leg, 0, w, d, h - top),
    )


def _bed(rng):
    w = rng.uniform(1.4, 1.8) if rng.random() < 0.7 else rng.uniform(0.9, 1.0)
    d, h = rng.uniform(1.95, 2.1), rng.uniform(0.45, 0.6)
    return w, d, _boxes((0, 0, 0, w, 0.08, 1.0), (0, 0.08, 0, w, d, h)), h


def _sofa(rng):
    w, d = rng.uniform(1.6, 2.4), rng.uniform(0.8, 0.95)
    return (
        w,
        d,
        _boxes(
            (0, 0, 0, w, 0.2, 0.85),
            (0.2, 0.2, 0, w - 0.2, d, 0.42),
            (0, 0.2, 0, 0.2, d, 0.6),
            (w - 0.2, 0.2, 0, w, d, 0.6),
        ),
        None,
    )


def _armchair(rng):
    w = rng.uniform(0.7, 0.9)
    return w, w, _boxes((0, 0, 0, w, 0.18, 0.8), (0, 0.18, 0, w, w, 0.42)), None


def _table(rng):
    w, d = rng.uniform(1.2, 1.8), rng.uniform(0.8, 1.0)
    return w, d, _legged(w, d, 0.75), 0.75


def _desk(rng):
    w, d = rng.uniform(1.0, 1.4), rng.uniform(0.55, 0.7)
    return w, d, _legged(w, d, 0.75), 0.75


def _chair(rng):
    w, h = rng.uniform(0.42, 0.5), 0.45
    return w, w, np.concatenate([_legged(w, w, h), _boxes((0, 0, h, w, 0.04, 0.9))]), None


def _shelf(rng):
    w, d, h = rng.uniform(0.6, 1.2), rng.uniform(0.3, 0.4), rng.uniform(1.5, 2.0)
    t = 0.02
    rows = [(0, 0, 0, t, d, h), (w - t, 0, 0, w, d, h), (t, 0, 0, w - t, t, h)]
    rows += [(t, t, z, w - t, d, z + t) for z in np.linspace(0.0, h - t, 5)]
    return w, d, _boxes(*rows), None


def _wardrobe(rng):
    w, d, h = rng.uniform(0.8, 1.6), rng.uniform(0.55, 0.65), rng.uniform(1.8, 2.2)
    return w, d, _boxes((0, 0, 0, w, d, h)), None


def _cabinet(rng):
    w, d, h = rng.uniform(0.5, 1.2), rng.uniform(0.4, 0.5), rng.uniform(0.5, 1.0)
    return w, d, _boxes((0, 0, 0, w, d, h)), h


def _counter(rng):
    w = rng.uniform(1.8, 3.0)
    return w, 0.6, _boxes((0, 0, 0, w, 0.6, 0.9), (0, 0, 1.45, w, 0.35, 2.1)), 0.9


def _fridge(rng):
    w = rng.uniform(0.6, 0.75)
    return w, 0.65, _boxes((0, 0, 0, w, 0.65, rng.uniform(1.7, 2.0))), None


def _bathtub(rng):
    w, d = rng.uniform(1.5, 1.7), rng.uniform(0.7, 0.8)
    return w, d, _boxes((0, 0, 0, w, d, 0.55)), None


def _toilet(rng):
    return 0.4, 0.7, _boxes((0, 0, 0, 0.4, 0.18, 0.8), (0.03, 0.18, 0, 0.37, 0.7, 0.42)), None


_TEMPLATES = {
    "bed": _bed,
    "sofa": _sofa,
    "armchair": _armchair,
    "table": _table,
    "desk": _desk,
    "chair": _chair,
    "shelf": _shelf,
    "wardrobe": _wardrobe,
    "cabinet": _cabinet,
    "counter": _counter,
    "fridge": _fridge,
    "bathtub": _bathtub,
    "toilet": _toilet,
}
