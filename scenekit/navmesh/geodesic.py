"""Geodesics on a navmesh's cells: stencils, straight moves, line of sight, string pulling, distance fields.

A navmesh cell is a navigable span of one grid column (``scenekit.navmesh``); cells
are linked to 4-neighbour cells (``links``, see ``scenekit.navmesh.heightfield.DIRECTIONS``).
Positions here are in grid units ``(u, v) = ((x - x0) / cs, (y - y0) / cs)``: cell
``(i, j)`` covers ``[i, i+1) x [j, j+1)`` and its center is ``(i + 0.5, j + 0.5)``.

Straight moves: the segment between two cell centers ``(a, b)`` cells apart is
followed through the cells it passes (exact supercover, :func:`move_chain`; through
a grid corner both ways round must be linked): :func:`follow_chain`, and
:func:`reach` for many moves at once. The stencil graph (:func:`stencil_graph`)
joins each cell to the cells reached by moves ``(a, b)`` with
``max(|a|, |b|) <= STENCIL_RADIUS`` (48 neighbours for radius 4); weights are 3-D
lengths. In open space its Dijkstra distances overestimate the Euclidean distance
by at most ``1 / cos(delta / 2) - 1`` for the widest angle ``delta`` between
neighbouring stencil directions: 0.76 % for radius 4 (32-neighbour radius 3: 1.3 %,
16-neighbour radius 2: 2.7 %). Navmeshes too big for ``MAX_GRAPH_EDGES`` with
radius 4 (over 1.25 M cells) get radius 3 or 2 (:func:`stencil_radius_for`).
``scenekit.navmesh.pathfinder`` runs its queries on a coarser graph built from the same
straight moves and keeps this one as a fallback.

Line of sight (:func:`line_of_sight`) samples a segment under a cell apart and
checks that consecutive samples are the same or linked cells (a diagonal step
through the cell it actually crosses). Paths: a polyline of cell centers is
string-pulled (:func:`string_pull`: from each kept vertex the farthest later vertex
in line of sight is kept next), then bends move to the corners of their cells where
that is shorter (:func:`tighten_corners`); every segment of the result passes
:func:`line_of_sight`, so paths never leave the navmesh. Remaining error: the navmesh
keeps whole cells, so obstacles are in effect inflated by
``ceil(radius / cell_size) * cell_size`` instead of the radius (0.2 m for 0.18 m): a
path turning by an angle ``a`` round obstacles is about ``0.02 * a`` meters too long
(0.5 % in the wall-end layout of the tests).

Distance fields (:class:`DistanceField`): the geodesic distance from every cell center
to one goal (computed by ``scenekit.navmesh.pathfinder.PathFinder.field``), looked up
per point by :func:`bilinear` interpolation; ``NavMesh.distance_field(goal)`` builds one.
"""

from __future__ import annotations

from functools import lru_cache
from math import floor, isfinite

import numpy as np
import scipy.sparse

from scenekit.navmesh.heightfield import DIRECTIONS

__all__ = [
    "STENCIL_RADIUS",
    "MAX_GRAPH_EDGES",
    "stencil_radius_for",
    "stencil_moves",
    "move_chain",
    "cached_move_chain",
    "follow_chain",
    "reach",
    "corner_cells",
    "stencil_graph",
    "with_source_edges",
    "line_of_sight",
    "surface_length",
    "bilinear",
    "predecessor_chain",
    "string_pull",
    "tighten_corners",
    "DistanceField",
]

#: Largest |a|, |b| of a stencil move (cells); see the module docstring for the error.
STENCIL_RADIUS = 4
#: Graph size budget (directed edges, ~16 bytes each): bigger navmeshes get a smaller stencil.
MAX_GRAPH_EDGES = 60_000_000
#: Surface-length samples per cell of segment length (>= 2 keeps steps under half a cell).
SAMPLES_PER_CELL = 2.0
#: Line-of-sight samples per cell along the segment's major axis (``floor(x) + 2`` samples for x cells):
#: steps under one cell in x and y never skip a column (a diagonal step is resolved by where it crosses
#: the grid lines), with a margin of 1 / (x + 1) cell far above rounding.
LOS_SAMPLES_PER_CELL = 1.0
#: Segments' samples handled per vectorized chunk.
CHUNK_SAMPLES = 2_000_000
#: String pulling tests line of sight to this many later vertices at a time.
PULL_WINDOW = 6

_DIR_OF = {step: d for d, step in enumerate(DIRECTIONS)}


def stencil_radius_for(cells: int) -> int:
    """The largest stencil radius, at most ``STENCIL_RADIUS``, whose graph fits ``MAX_GRAPH_EDGES``."""
    for radius in range(STENCIL_RADIUS, 1, -1):
        if 2 * len(stencil_moves(radius)) * cells <= MAX_GRAPH_EDGES:
            return radius
    return 1


def stencil_moves(radius: int = STENCIL_RADIUS) -> list[tuple[int, int]]:
    """Half of the move stencil: (a, b) with gcd 1, |a|, |b| <= radius, a > 0 or (a == 0, b > 0)."""
    moves = []
    for a in range(0, radius + 1):
        for b in range(-radius, radius + 1):
            if (a > 0 or b > 0) and np.gcd(a, b) == 1:
                moves.append((a, b))
    return moves


def move_chain(a: int, b: int) -> list[tuple[int, ...]]:
    """Unit steps the segment between two cell centers (a, b) apart passes through.

    Returns a list of steps: ``(d,)`` one link in direction ``d``, or ``(dx_d, dy_d)``
    a pass through a grid corner, which needs both ways round linked to one cell.
    """
    sx, sy = int(np.sign(a)), int(np.sign(b))
    crossings = [(abs(2 * k - 1) / (2 * abs(a)), "x") for k in range(1, abs(a) + 1)] if a else []
    crossings += [(abs(2 * k - 1) / (2 * abs(b)), "y") for k in range(1, abs(b) + 1)] if b else []
    crossings.sort()
    chain, k = [], 0
    while k < len(crossings):
        t, axis = crossings[k]
        if k + 1 < len(crossings) and abs(crossings[k + 1][0] - t) < 1e-12:
            chain.append((_DIR_OF[(sx, 0)], _DIR_OF[(0, sy)]))
            k += 2
            continue
        chain.append((_DIR_OF[(sx, 0)],) if axis == "x" else (_DIR_OF[(0, sy)],))
        k += 1
    return chain


def follow_chain(padded_links: np.ndarray, cells: np.ndarray, chain) -> np.ndarray:
    """(n,) int64: the cell reached from each of ``cells`` along ``chain``, -1 where blocked.

    ``padded_links`` is the (n + 1, 4) link table with a last row of -1 (so -1 maps to -1).
    """
    flat = padded_links.reshape(-1)
    cur = np.asarray(cells, dtype=np.int64)
    for step in chain:
        if len(step) == 1:
            cur = flat[cur * 4 + step[0]]
        else:
            first = flat[flat[cur * 4 + step[0]] * 4 + step[1]]
            second = flat[flat[cur * 4 + step[1]] * 4 + step[0]]
            cur = np.where(first == second, first, -1)
    return cur


@lru_cache(maxsize=4096)
def cached_move_chain(a: int, b: int) -> tuple[tuple[int, ...], ...]:
    """:func:`move_chain` ``(a, b)`` as a tuple, memoized (4096 moves): for callers that follow
    the same few moves over and over (``scenekit.navmesh.pathfinder``'s coarse graph)."""
    return tuple(move_chain(a, b))


def reach(padded_links: np.ndarray, cells: np.ndarray, di: np.ndarray, dj: np.ndarray) -> np.ndarray:
    """(k,) int64: the cell reached going straight from each cell center by (di, dj) cells, -1 where blocked.

    :func:`follow_chain` of :func:`move_chain` for every element at once: in units of
    ``t * 2|di||dj|`` the segment crosses x lines at ``(2k - 1)|dj|`` and y lines at
    ``(2l - 1)|di|``, compared exactly in integers (equal: through a corner).
    """
    flat = padded_links.reshape(-1)
    out = np.array(cells, dtype=np.int64)
    di, dj = np.asarray(di, dtype=np.int64), np.asarray(dj, dtype=np.int64)
    idx = np.flatnonzero(((di != 0) | (dj != 0)) & (out >= 0))
    ax, ay = np.abs(di[idx]), np.abs(dj[idx])
    sx, sy = np.maximum(ay, 1), np.maximum(ax, 1)  # scales: x crossings at (2k - 1) sx, y at (2l - 1) sy
    # an axis without crossings starts beyond them all; a used-up axis lies beyond the other's crossings
    small = len(padded_links) * 4 < 2**31 and int(np.maximum(ax, ay).max(initial=0)) < 2**10
    dtype = np.int32 if small else np.int64  # half the memory traffic for the usual sizes
    huge = np.iinfo(dtype).max // 2
    state = np.stack(
        [
            idx,
            out[idx],
            np.where(ax > 0, sx, huge),
            np.where(ay > 0, sy, huge),
            (2 * ax - 1) * sx,
            (2 * ay - 1) * sy,
            2 * sx,
            2 * sy,
            np.where(di[idx] > 0, 0, 2),
            np.where(dj[idx] > 0, 1, 3),
        ]
    ).astype(dtype)
    return _reach_loop(flat.astype(dtype, copy=False) if small else flat, out, state)


def _reach_loop(flat: np.ndarray, out: np.ndarray, state: np.ndarray) -> np.ndarray:
    """Steps every column of ``state`` (index, cell, tx, ty, end_x, end_y, step_x, step_y, dx, dy) to its end."""
    alive = np.ones(state.shape[1], dtype=bool)
    while state.shape[1]:
        cur, tx, ty, end_x, end_y, step_x, step_y, dx, dy = state[1:]
        via_x, via_y = flat[cur * 4 + dx], flat[cur * 4 + dy]
        x_first, y_first = tx < ty, ty < tx
        new = np.where(x_first, via_x, via_y)
        corner = np.flatnonzero(~(x_first | y_first))
        if len(corner):
            both_x, both_y = flat[via_x[corner] * 4 + dy[corner]], flat[via_y[corner] * 4 + dx[corner]]
            new[corner] = np.where(both_x == both_y, both_x, -1)
        state[1] = new
        tx += np.where(y_first, 0, step_x)
        ty += np.where(x_first, 0, step_y)
        ended = alive & ((new < 0) | ((tx > end_x) & (ty > end_y)))
        out[state[0, ended]] = new[ended]
        alive &= ~ended
        if 4 * (len(alive) - np.count_nonzero(alive)) >= len(alive):  # compact once a quarter has ended
            state, alive = state[:, alive], np.ones(np.count_nonzero(alive), dtype=bool)
    return out


def corner_cells(padded_links: np.ndarray) -> np.ndarray:
    """(n,) bool: cells at a convex obstacle corner (linked along x and y, but not to a common diagonal cell).

    Shortest paths bend round obstacles only at such cells (or their corners).
    """
    flat = padded_links.reshape(-1)
    n = len(padded_links) - 1
    cells = np.arange(n, dtype=np.int64)
    corner = np.zeros(n, dtype=bool)
    for d in range(4):
        e = (d + 1) % 4
        x, y = flat[cells * 4 + d], flat[cells * 4 + e]
        via_x, via_y = flat[x * 4 + e], flat[y * 4 + d]
        corner |= (x >= 0) & (y >= 0) & ((via_x != via_y) | (via_x < 0))
    return corner


def stencil_graph(
    padded_links: np.ndarray,
    cell_u: np.ndarray,
    cell_v: np.ndarray,
    cell_z: np.ndarray,
    cell_size: float,
    radius: int = STENCIL_RADIUS,
) -> scipy.sparse.csr_matrix:
    """Symmetric (n + 1, n + 1) CSR graph of stencil moves; node n is a spare (goal) node.

    ``cell_u, cell_v`` : (n,) cell centers in grid units; ``cell_z`` : (n,) floor heights, meters.
    Weights are 3-D move lengths, meters.
    """
    n = len(cell_u)
    cells = np.arange(n)
    rows, cols = [], []
    for a, b in stencil_moves(radius):
        target = follow_chain(padded_links, cells, move_chain(a, b))
        ok = target >= 0
        rows += [cells[ok].astype(np.int32), target[ok].astype(np.int32)]
        cols += [target[ok].astype(np.int32), cells[ok].astype(np.int32)]
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    length = np.hypot(
        np.hypot(cell_u[rows] - cell_u[cols], cell_v[rows] - cell_v[cols]) * cell_size, cell_z[rows] - cell_z[cols]
    )
    graph = scipy.sparse.coo_matrix((length, (rows, cols)), shape=(n + 1, n + 1))
    del rows, cols, length
    return graph.tocsr()


def with_source_edges(graph: scipy.sparse.csr_matrix, targets: np.ndarray, weights: np.ndarray):
    """A copy of ``graph`` whose last (spare) node has edges to ``targets`` with ``weights``."""
    indptr = graph.indptr.copy()
    indptr[-1] += len(targets)
    return scipy.sparse.csr_matrix(
        (np.concatenate([graph.data, weights]), np.concatenate([graph.indices, targets]), indptr),
        shape=graph.shape,
    )


def line_of_sight(
    cell_index: np.ndarray,
    padded_links: np.ndarray,
    padded_z: np.ndarray,
    start_uv: np.ndarray,
    start_cell: np.ndarray,
    end_uv: np.ndarray,
    end_cell: np.ndarray,
) -> np.ndarray:
    """Whether each straight segment stays on linked navmesh cells.

    The segment is sampled under a cell apart in x and y (``LOS_SAMPLES_PER_CELL``); each
    sample lies in the cell of its column whose floor is nearest the height
    interpolated between the end cells' floors, and consecutive samples must be the
    same cell or linked (a diagonal step through the cell it actually crosses;
    through a corner, both).

    Parameters
    ----------
    cell_index : (L, ny, nx) int
        Cell of each layer and column, -1 where none.
    padded_links : (n + 1, 4) int64
        Links with a last row of -1.
    padded_z : (n + 1,) float64
        Floor heights with a last entry of NaN.
    start_uv, end_uv : (s, 2) float64
        Segment ends, grid units, inside the grid.
    start_cell, end_cell : (s,) int64
        Cells containing the ends.

    Returns
    -------
    (s,) bool
    """
    start_uv, end_uv = np.reshape(start_uv, (-1, 2)), np.reshape(end_uv, (-1, 2))
    start_cell = np.asarray(start_cell, dtype=np.int64).reshape(-1)
    end_cell = np.asarray(end_cell, dtype=np.int64).reshape(-1)
    if len(start_uv) == 0:
        return np.ones(0, dtype=bool)
    count = (np.abs(end_uv - start_uv).max(axis=1) * LOS_SAMPLES_PER_CELL).astype(np.int64) + 2
    if int(count.sum()) <= CHUNK_SAMPLES or len(count) == 1:
        return _segments_clear(cell_index, padded_links, padded_z, start_uv, start_cell, end_uv, end_cell, count)
    result = np.empty(len(count), dtype=bool)
    ends = np.cumsum(count)
    lo = 0
    while lo < len(count):
        hi = max(int(np.searchsorted(ends, ends[lo] - count[lo] + CHUNK_SAMPLES, side="right")), lo + 1)
        sl = slice(lo, hi)
        result[sl] = _segments_clear(
            cell_index, padded_links, padded_z, start_uv[sl], start_cell[sl], end_uv[sl], end_cell[sl], count[sl]
        )
        lo = hi
    return result


def _segments_clear(cell_index, padded_links, padded_z, start_uv, start_cell, end_uv, end_cell, count):
    """line_of_sight for one chunk: ``count`` (s,) samples per segment, ends included."""
    layers, ny, nx = cell_index.shape
    last = np.cumsum(count) - 1
    first = last - (count - 1)
    t = np.arange(last[-1] + 1, dtype=np.float64)
    t -= np.repeat(first, count)
    t /= np.repeat(count - 1, count)
    uv = np.repeat(start_uv, count, axis=0)
    uv += t[:, None] * np.repeat(end_uv - start_uv, count, axis=0)
    uv[last] = end_uv  # exact ends: same columns as their cells
    ij = uv.astype(np.int64)  # uv >= 0 on the grid, so truncation floors
    np.minimum(ij, (nx - 1, ny - 1), out=ij)
    column = ij[:, 1] * nx + ij[:, 0]
    by_layer = cell_index.reshape(layers, -1)
    if layers == 1:
        cell = by_layer[0, column].astype(np.int64)
    else:
        candidates = by_layer[:, column]  # (L, S)
        z_line = np.repeat(padded_z[start_cell], count) * (1 - t) + np.repeat(padded_z[end_cell], count) * t
        gap = np.abs(padded_z[candidates] - z_line)
        gap[np.isnan(gap)] = np.inf
        cell = np.take_along_axis(candidates, np.argmin(gap, axis=0)[None], axis=0)[0].astype(np.int64)
    cell[first] = start_cell
    cell[last] = end_cell
    a, b = cell[:-1], cell[1:]
    step = np.diff(ij, axis=0)
    di, dj = step[:, 0], step[:, 1]
    flat = padded_links.reshape(-1)
    dir_x, dir_y = np.where(di > 0, 0, 2), np.where(dj > 0, 1, 3)
    a4 = a * 4
    step_x, step_y = flat[a4 + dir_x], flat[a4 + dir_y]
    move_y = dj != 0
    ok = np.where(di != 0, ~move_y & (step_x == b), np.where(move_y, step_y == b, a == b))
    diagonal = np.flatnonzero((di != 0) & move_y)
    if len(diagonal):
        k = diagonal
        p, q = uv[k], uv[k + 1]
        cross = np.maximum(ij[k], ij[k + 1])
        tx = (cross[:, 0] - p[:, 0]) / (q[:, 0] - p[:, 0])
        ty = (cross[:, 1] - p[:, 1]) / (q[:, 1] - p[:, 1])
        via_x = flat[step_x[k] * 4 + dir_y[k]]
        via_y = flat[step_y[k] * 4 + dir_x[k]]
        target = b[k]
        ok[k] = np.where(
            tx < ty - 1e-9,
            via_x == target,
            np.where(ty < tx - 1e-9, via_y == target, (via_x == target) & (via_y == target)),
        )
    ok &= b >= 0  # a run of missing cells is entered through a transition to -1
    ok[last[:-1]] = True  # a transition joining two segments belongs to neither
    clear = np.ones(len(count), dtype=bool)
    clear[np.searchsorted(last, np.flatnonzero(~ok))] = False
    return clear


def _sample_segments(cell_index, padded_z, start_uv, start_cell, end_uv, end_cell, count):
    """Samples of segments: (segment id, t, uv, column i, j, cell) per sample, ends forced to the end cells."""
    layers, ny, nx = cell_index.shape
    seg = np.repeat(np.arange(len(count)), count)
    first = np.cumsum(count) - count
    t = (np.arange(len(seg)) - first[seg]) / (count[seg] - 1)
    uv = start_uv[seg] + t[:, None] * (end_uv - start_uv)[seg]
    uv[first], uv[first + count - 1] = start_uv, end_uv  # exact ends: same columns as their cells
    i = np.floor(uv[:, 0]).astype(np.int64)
    j = np.floor(uv[:, 1]).astype(np.int64)
    inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
    z_line = padded_z[start_cell][seg] * (1 - t) + padded_z[end_cell][seg] * t
    candidates = cell_index[:, np.clip(j, 0, ny - 1), np.clip(i, 0, nx - 1)]  # (L, S)
    gap = np.abs(padded_z[candidates] - z_line)
    gap = np.where(np.isnan(gap), np.inf, gap)
    best = np.argmin(gap, axis=0)
    cell = np.where(inside, candidates[best, np.arange(len(seg))], -1)
    cell[first] = start_cell
    cell[first + count - 1] = end_cell
    return seg, first, t, uv, i, j, cell


def _sample_count(start_uv, end_uv):
    delta = end_uv - start_uv
    return np.maximum(np.ceil(np.hypot(delta[:, 0], delta[:, 1]) * SAMPLES_PER_CELL).astype(np.int64), 1) + 1


def surface_length(
    cell_index: np.ndarray,
    padded_links: np.ndarray,
    padded_z: np.ndarray,
    uv: np.ndarray,
    cells: np.ndarray,
    cell_size: float,
) -> float:
    """Length along the floor of a polyline on the navmesh, meters.

    Each segment is sampled at most half a cell apart and the floor height at each
    sample is interpolated (:func:`bilinear`) between cell centers: on flat floors
    this is the polyline's length, over hills and stairs it includes the climb.

    ``uv`` : (k, 2) vertices, grid units; ``cells`` : (k,) their cells.
    """
    start, end = uv[:-1], uv[1:]
    count = _sample_count(start, end)
    seg, first, _, uv_s, _, _, cell = _sample_segments(cell_index, padded_z, start, cells[:-1], end, cells[1:], count)
    z = bilinear(padded_links, padded_z, cell, uv_s)
    step = np.hypot(*(end - start).T) * cell_size / (count - 1)
    rise = np.diff(z)
    inner = seg[1:] == seg[:-1]
    return float(np.hypot(step[seg[1:][inner]], rise[inner]).sum())


def bilinear(padded_links: np.ndarray, padded_values: np.ndarray, cell: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(n,) values interpolated at ``uv`` between the centers of ``cell`` and its linked neighbours.

    Corners that are missing or not finite are left out and the weights renormalized;
    inf where ``cell`` is -1 or no corner is finite.
    """
    f = uv - (np.floor(uv) + 0.5)
    dx, dy = np.where(f[:, 0] >= 0, 0, 2), np.where(f[:, 1] >= 0, 1, 3)
    wx, wy = np.abs(f[:, 0]), np.abs(f[:, 1])
    cx, cy = padded_links[cell, dx], padded_links[cell, dy]
    cxy = np.where(cx >= 0, padded_links[cx, dy], padded_links[cy, dx])
    total = np.zeros(len(cell))
    weight = np.zeros(len(cell))
    for c, w in ((cell, (1 - wx) * (1 - wy)), (cx, wx * (1 - wy)), (cy, (1 - wx) * wy), (cxy, wx * wy)):
        d = padded_values[c]
        ok = (c >= 0) & np.isfinite(d)
        total += np.where(ok, w * np.where(ok, d, 0.0), 0.0)
        weight += np.where(ok, w, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where((cell >= 0) & (weight > 0), total / weight, np.inf)


def predecessor_chain(predecessors: np.ndarray, cell: int, stop: int) -> np.ndarray:
    """(k,) int64: cells from ``cell`` back along ``predecessors`` up to (excluding) ``stop``/-9999."""
    chain = [cell]
    pred = predecessors
    cur = int(pred[cell])
    while cur >= 0 and cur != stop:
        chain.append(cur)
        cur = int(pred[cur])
    return np.asarray(chain, dtype=np.int64)


def string_pull(
    cell_index: np.ndarray,
    padded_links: np.ndarray,
    padded_z: np.ndarray,
    uv: np.ndarray,
    cells: np.ndarray,
    bends: np.ndarray | None = None,
) -> np.ndarray:
    """Indices of the vertices kept when string-pulling a polyline on the navmesh.

    ``uv`` : (k, 2) vertex positions (grid units), ``cells`` : (k,) their cells; the
    polyline must be collision-free between consecutive vertices. From each kept
    vertex, the farthest later vertex in line of sight is kept next; candidates are
    the vertices where the polyline turns and those flagged in ``bends`` (k,) bool
    (e.g. obstacle corners on a straight run), tested ``PULL_WINDOW`` at a time while
    the last of a window is still in sight.
    """
    k = len(cells)
    # candidates: the ends and the vertices where the polyline turns
    step = np.diff(uv, axis=0)
    turn = np.ones(k, dtype=bool)
    if k > 2:
        cross = step[1:, 0] * step[:-1, 1] - step[1:, 1] * step[:-1, 0]
        dot = (step[1:] * step[:-1]).sum(axis=1)
        turn[1:-1] = (np.abs(cross) > 1e-9) | (dot <= 0)
    if bends is not None:
        turn |= bends
    candidates = np.flatnonzero(turn)
    # the first window of every candidate, in one batch
    c = len(candidates)
    rank = np.full(k, -1)
    rank[candidates] = np.arange(c)
    owner = np.repeat(np.arange(c), PULL_WINDOW)
    ahead = owner + np.tile(np.arange(1, PULL_WINDOW + 1), c)
    owner, ahead = owner[ahead < c], ahead[ahead < c]
    src, dst = candidates[owner], candidates[ahead]
    first = np.zeros((c, PULL_WINDOW), dtype=bool)
    first[owner, ahead - owner - 1] = line_of_sight(
        cell_index, padded_links, padded_z, uv[src], cells[src], uv[dst], cells[dst]
    )
    kept = [0]
    anchor = 0
    while anchor < k - 1:
        later = candidates[candidates > anchor]
        nxt = anchor + 1
        for lo in range(0, len(later), PULL_WINDOW):
            window = later[lo : lo + PULL_WINDOW]
            if lo == 0 and rank[anchor] >= 0:
                clear = first[rank[anchor], : len(window)]
            else:
                clear = line_of_sight(
                    cell_index,
                    padded_links,
                    padded_z,
                    np.repeat(uv[anchor][None], len(window), axis=0),
                    np.full(len(window), cells[anchor]),
                    uv[window],
                    cells[window],
                )
            if clear.any():
                nxt = max(nxt, int(window[clear].max()))
            if not clear[-1]:
                break
        kept.append(nxt)
        anchor = nxt
    return np.asarray(kept, dtype=np.int64)


def tighten_corners(
    cell_index: np.ndarray,
    padded_links: np.ndarray,
    padded_z: np.ndarray,
    uv: np.ndarray,
    cells: np.ndarray,
    passes: int = 2,
) -> np.ndarray:
    """(k, 2) the polyline's inner vertices moved within their cells to shorten it.

    String pulling bends at cell centers; the shortest path bends at the navigable
    region's corners, up to half a cell diagonal closer to the obstacle. Each inner
    vertex may move to a corner of its cell (inset by 1e-6 cells) when that shortens
    its two segments and both stay in :func:`line_of_sight`; odd and even vertices
    take turns so every check sees fixed neighbours. A turn is skipped when its
    neighbours have not moved since its last one (it would change nothing), and only
    corners that shorten the path are checked.
    """
    uv = uv.copy()
    k = len(uv)
    corners = np.array([[0, 0], [1, 0], [0, 1], [1, 1]]) * (1 - 2e-6) + 1e-6
    stale = {1: True, 2: True}
    for _ in range(passes):
        for parity in (1, 2):
            inner = np.arange(parity, k - 1, 2)
            if len(inner) == 0 or not stale[parity]:
                continue
            stale[parity] = False
            cand = np.floor(uv[inner])[:, None, :] + corners[None]  # (m, 4, 2)
            prev, here, nxt = uv[inner - 1], uv[inner], uv[inner + 1]
            to_cand, from_cand = cand - prev[:, None], nxt[:, None] - cand
            gain = (np.hypot(*(here - prev).T) + np.hypot(*(nxt - here).T))[:, None] - (
                np.hypot(to_cand[..., 0], to_cand[..., 1]) + np.hypot(from_cand[..., 0], from_cand[..., 1])
            )
            vertex, corner = np.nonzero(gain > 1e-9)
            if len(vertex) == 0:
                continue
            point, at = cand[vertex, corner], inner[vertex]
            clear = line_of_sight(
                cell_index,
                padded_links,
                padded_z,
                np.concatenate([uv[at - 1], point]),
                np.concatenate([cells[at - 1], cells[at]]),
                np.concatenate([point, uv[at + 1]]),
                np.concatenate([cells[at], cells[at + 1]]),
            )
            ok = np.zeros(gain.shape, dtype=bool)
            ok[vertex, corner] = clear[: len(vertex)] & clear[len(vertex) :]
            m = len(inner)
            best = np.argmax(np.where(ok, gain, -np.inf), axis=1)
            move = ok[np.arange(m), best]
            uv[inner[move]] = cand[np.arange(m), best][move]
            if move.any():
                stale[3 - parity] = True
    return uv


def _query_error(message: str) -> ValueError:
    """A ``NavMeshError`` for a bad query point. Imported on use: the navmesh module
    (``scenekit.navmesh.mesh``, where the error lives) imports this one."""
    from scenekit.navmesh.mesh import NavMeshError

    return NavMeshError(message)


class DistanceField:
    """Geodesic distance to one goal over the goal's island, precomputed on cells.

    Built by ``NavMesh.distance_field(goal)``; ``distance(p)`` is an O(1) lookup.

    Attributes
    ----------
    goal : (3,) float64
        The goal on the floor, meters, world frame.
    values : (n,) float64
        Distance from each navmesh cell center to the goal, meters; inf off the
        goal's island.
    """

    def __init__(self, goal, values, cell_index, padded_links, padded_z, origin, cell_size, z_tolerance):
        self.goal = np.asarray(goal, dtype=np.float64)
        self.values = values
        self._padded_values = np.append(values, np.inf)
        self._cell_index = cell_index
        self._links = padded_links
        self._z = padded_z
        self._x0, self._y0 = float(origin[0]), float(origin[1])
        self._cs = float(cell_size)
        self._tol = float(z_tolerance)
        self._layers, self._ny, self._nx = cell_index.shape

    def distance(self, p):
        """Geodesic distance from ``p`` to the goal, meters.

        Parameters
        ----------
        p : (3,) or (n, 3) float
            Points on the floor (z = floor height within ``max_climb``), meters.

        Returns
        -------
        float or (n,) float64
            Bilinear interpolation between the 4 nearest linked cell centers; inf
            where ``p`` is not navigable or on another island.
        """
        p = np.asarray(p, dtype=np.float64)
        if p.shape == (3,):
            x, y, z = float(p[0]), float(p[1]), float(p[2])
            if not (isfinite(x) and isfinite(y) and isfinite(z)):
                raise _query_error(f"distance: point must be finite, got {p.tolist()}")
            return self._distance_one(x, y, z)
        if p.ndim != 2 or p.shape[1] != 3:
            raise _query_error(f"distance: points must have shape (3,) or (n, 3), got {p.shape}")
        if not np.isfinite(p).all():
            raise _query_error(f"distance: points must be finite, got {p[~np.isfinite(p).all(axis=1)][0].tolist()}")
        return self._distance_many(p)

    def _distance_one(self, x: float, y: float, z: float) -> float:
        u = (x - self._x0) / self._cs
        v = (y - self._y0) / self._cs
        i, j = floor(u), floor(v)
        if not (0 <= i < self._nx and 0 <= j < self._ny):
            return float("inf")
        cell, gap = -1, self._tol
        for layer in range(self._layers):
            c = int(self._cell_index[layer, j, i])
            if c >= 0:
                g = abs(self._z[c] - z)
                if g <= gap:
                    cell, gap = c, g
        if cell < 0:
            return float("inf")
        fx, fy = u - i - 0.5, v - j - 0.5
        dx, dy = (0 if fx >= 0 else 2), (1 if fy >= 0 else 3)
        wx, wy = abs(fx), abs(fy)
        links, values = self._links, self._padded_values
        cx, cy = links[cell, dx], links[cell, dy]
        cxy = links[cx, dy] if cx >= 0 else links[cy, dx]
        total = weight = 0.0
        for c, w in ((cell, (1 - wx) * (1 - wy)), (cx, wx * (1 - wy)), (cy, (1 - wx) * wy), (cxy, wx * wy)):
            d = values[c]
            if c >= 0 and d < np.inf:
                total += w * d
                weight += w
        return total / weight if weight > 0 else float("inf")

    def _distance_many(self, p: np.ndarray) -> np.ndarray:
        u = (p[:, 0] - self._x0) / self._cs
        v = (p[:, 1] - self._y0) / self._cs
        i, j = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
        inside = (i >= 0) & (i < self._nx) & (j >= 0) & (j < self._ny)
        cand = self._cell_index[:, np.clip(j, 0, self._ny - 1), np.clip(i, 0, self._nx - 1)]
        gap = np.abs(self._z[cand] - p[:, 2])
        gap = np.where(np.isnan(gap) | (gap > self._tol), np.inf, gap)
        best = np.argmin(gap, axis=0)
        cell = cand[best, np.arange(len(p))]
        cell = np.where(inside & np.isfinite(gap.min(axis=0)), cell, -1)
        return bilinear(self._links, self._padded_values, cell, np.stack([u, v], axis=1))
