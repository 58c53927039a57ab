"""Voxel stages of the navmesh build (Recast style), on a 2.5-D grid of columns.

World frame: right-handed, z up, meters. The horizontal grid has ``nx x ny``
square columns of side ``cell_size``; column ``(i, j)`` covers
``[x0 + i*cs, x0 + (i+1)*cs) x [y0 + j*cs, y0 + (j+1)*cs)`` and its flat index is
``col = j * nx + i``. Heights are quantized to voxels of ``cell_height`` for span
merging and clearance; the floor height of a walkable span is kept in meters.

Stages, called in this order by ``scenekit.navmesh.mesh.build_navmesh``:

1. :func:`rasterize_triangles` - every triangle -> the columns it overlaps, with
   its height range there; fragments of one column that touch or overlap are
   merged into solid spans (Recast ``rcRasterizeTriangles``).
2. :func:`filter_walkable_spans` - a span is walkable where its top surface is
   walkable (slope) and the gap to the span above is at least the agent height.
3. :func:`link_neighbors` - each walkable span is linked to the span of each of
   its 4 neighbour columns whose floor is within ``max_climb`` and whose common
   headroom is at least the agent height (Recast compact heightfield).
4. :func:`erode_walkable` - spans closer than the agent radius to a boundary
   (a wall, a drop, a step too high, the grid edge) are removed.
5. :func:`label_islands` - connected components of the links = islands; floors
   above each other stay separate unless stairs or ramps join them.
6. :func:`drop_small_islands` - islands under ``min_island_area`` go; ids are
   renumbered by decreasing area (island 0 is the largest).
All stages are vectorized numpy/scipy; none loops over cells or triangles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse
from scipy.sparse import csgraph

#: The 4 link directions as (dx, dy) column steps; direction d's opposite is (d + 2) % 4.
DIRECTIONS = ((1, 0), (0, 1), (-1, 0), (0, -1))
#: Triangle/column overlap tolerance, cells: a triangle must overlap a column by more than this.
OVERLAP_EPS = 1e-4
#: A triangle whose horizontal projection has less area than this (cells^2) is vertical.
VERTICAL_AREA = 1e-6
#: Triangle/column pairs handled per vectorized chunk (bounds memory to ~200 MB).
CHUNK_PAIRS = 1_000_000
#: A downward-facing surface at most this far (meters) below a walkable surface of its span covers
#: it (the coplanar bottom of a closed solid resting on the floor); one lower is the underside of the
#: slab the floor lies on (the ceiling of the room below a thin floor, 2-10 cm in scans).
UNDERSIDE_TOLERANCE = 0.01


@dataclass(frozen=True)
class Heightfield:
    """Solid spans per column, sorted by (column, bottom).

    Attributes
    ----------
    column : (s,) int64
        Flat column index ``j * nx + i`` of each span.
    bottom, top : (s,) int64
        Span extent in voxels (``z / cell_height``, floored and ceiled).
    top_z : (s,) float64
        Highest point of the span's surface, meters.
    floor_z : (s,) float64
        Floor height at the column center, meters: the highest walkable surface
        near the top that covers the center (``top_z`` where none does).
    walkable : (s,) bool
        The surface on top is walkable (slope at most ``max_slope_deg``).
    """

    column: np.ndarray
    bottom: np.ndarray
    top: np.ndarray
    top_z: np.ndarray
    floor_z: np.ndarray
    walkable: np.ndarray


@dataclass(frozen=True)
class WalkableSpans:
    """Walkable spans (candidate navmesh cells), sorted by (column, height).

    Attributes
    ----------
    column : (n,) int64
        Flat column index.
    z : (n,) float64
        Floor height, meters.
    floor_voxel, ceiling_voxel : (n,) int64
        Top of the span and bottom of the span above (a large number if none), voxels.
    """

    column: np.ndarray
    z: np.ndarray
    floor_voxel: np.ndarray
    ceiling_voxel: np.ndarray


def rasterize_triangles(
    triangles: np.ndarray,
    x0: float,
    y0: float,
    nx: int,
    ny: int,
    cell_size: float,
    cell_height: float,
    max_slope_deg: float,
    max_climb: float,
    underside_tolerance: float = UNDERSIDE_TOLERANCE,
) -> Heightfield:
    """Stage 1: triangles -> merged solid spans per column.

    A triangle covers a column when their horizontal projections overlap by more
    than ``OVERLAP_EPS`` cells (separating-axis test); a vertical triangle (a wall,
    a segment seen from above) is first moved ``2 * OVERLAP_EPS`` cells to its back
    side, so a wall lying on a grid line blocks the column behind its face and leaves
    the one it faces free. Its height range over the column is the range of its
    plane over the column square, clipped to the triangle's own z range
    (conservative), and its height at the column center when it covers that.
    Fragments of one column that overlap or touch are merged into
    one span; the merged span is walkable when a walkable fragment reaches within
    ``max_climb`` of the span's top (Recast's flag-merge rule) and no downward-facing
    fragment reaches within ``UNDERSIDE_TOLERANCE`` (1 cm) below that walkable surface:
    an underside at the floor means the span is covered by a solid (the floor under a
    closed box resting on it). Undersides lower down are the slab under the floor (the
    ceiling of the room below, a few cm under an upper storey's floor) and do not
    matter: a floor is judged by its surface and the headroom above it only.

    Parameters
    ----------
    triangles : (m, 3, 3) float64
        Triangle corners, meters, world frame (z up).
    x0, y0 : float
        World position of the grid corner, meters.
    nx, ny : int
        Grid size in columns.
    cell_size, cell_height : float
        Column side and voxel height, meters.
    max_slope_deg : float
        Steepest walkable surface, degrees; only upward-facing triangles
        (counter-clockwise seen from above) are walkable, and a face as flat but
        facing down is an underside.
    max_climb : float
        Flag-merge threshold, meters.
    underside_tolerance : float
        How far (meters) below a walkable surface an underside still covers it
        (default ``UNDERSIDE_TOLERANCE``).
    """
    tri = np.asarray(triangles, dtype=np.float64)
    u = (tri[:, :, 0] - x0) / cell_size  # (m, 3) grid units
    v = (tri[:, :, 1] - y0) / cell_size
    z = tri[:, :, 2]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(normal, axis=1)
    nz = normal[:, 2] / np.maximum(length, 1e-300)
    walkable = nz >= np.cos(np.radians(max_slope_deg)) - 1e-9
    underside = nz <= -np.cos(np.radians(max_slope_deg)) + 1e-9
    area2d = 0.5 * np.abs((u[:, 1] - u[:, 0]) * (v[:, 2] - v[:, 0]) - (u[:, 2] - u[:, 0]) * (v[:, 1] - v[:, 0]))
    # a vertical triangle (a segment seen from above) moves 2 eps to its back side, so a
    # wall on a grid line blocks the column behind it, not the one it faces
    vertical = area2d < VERTICAL_AREA
    back = -normal[:, :2] / np.maximum(np.linalg.norm(normal[:, :2], axis=1, keepdims=True), 1e-300)
    u = u + np.where(vertical, 2 * OVERLAP_EPS * back[:, 0], 0.0)[:, None]
    v = v + np.where(vertical, 2 * OVERLAP_EPS * back[:, 1], 0.0)[:, None]
    half = 0.5 - OVERLAP_EPS

    # candidate columns: the triangle's bounding box against the shrunk cell squares
    i_lo = np.clip(np.ceil(_min3(u) - 0.5 - half), 0, nx).astype(np.int64)
    i_hi = np.clip(np.floor(_max3(u) - 0.5 + half), -1, nx - 1).astype(np.int64)
    j_lo = np.clip(np.ceil(_min3(v) - 0.5 - half), 0, ny).astype(np.int64)
    j_hi = np.clip(np.floor(_max3(v) - 0.5 + half), -1, ny - 1).astype(np.int64)
    width = np.maximum(i_hi - i_lo + 1, 0)
    count = width * np.maximum(j_hi - j_lo + 1, 0)

    # separating axes, the 3 edge normals: (axis x, axis y, middle of the triangle's interval,
    # its half width grown by the cell square's, its half width for the cell-center test)
    edge_tests = []
    for k in range(3):
        du = u[:, (k + 1) % 3] - u[:, k]
        dv = v[:, (k + 1) % 3] - v[:, k]
        ax, ay = -dv, du
        t_edge = ax * u[:, k] + ay * v[:, k]
        t_other = ax * u[:, (k + 2) % 3] + ay * v[:, (k + 2) % 3]
        grow = half * (np.abs(ax) + np.abs(ay))
        half_width = 0.5 * np.abs(t_other - t_edge)
        edge_tests.append((ax, ay, 0.5 * (t_edge + t_other), half_width + grow, half_width))

    # height of the plane over a column: z_c +- z_half, clipped to the triangle's z range
    z_min, z_max = _min3(z), _max3(z)
    steep = np.abs(normal[:, 2]) < 1e-3 * np.maximum(length, 1e-300)
    safe_nz = np.where(steep, 1.0, normal[:, 2])
    gu = np.where(steep, 0.0, -normal[:, 0] / safe_nz * cell_size)  # dz per cell along x
    gv = np.where(steep, 0.0, -normal[:, 1] / safe_nz * cell_size)
    z_ref = np.where(steep, 0.5 * (z_min + z_max), z[:, 0] - gu * u[:, 0] - gv * v[:, 0])
    z_half = np.where(steep, 0.5 * (z_max - z_min), 0.5 * (np.abs(gu) + np.abs(gv)))

    pieces = []
    ends = np.cumsum(count)
    start = 0
    while start < len(tri):
        stop = int(np.searchsorted(ends, ends[start] - count[start] + CHUNK_PAIRS, side="right"))
        stop = max(stop, start + 1)
        pieces.append(
            _rasterize_chunk(
                np.arange(start, stop),
                count,
                width,
                i_lo,
                j_lo,
                j_hi,
                nx,
                edge_tests,
                gu,
                gv,
                z_ref,
                z_half,
                z_min,
                z_max,
                walkable,
                underside,
                cell_height,
            )
        )
        start = stop
    if not pieces:  # no triangles, no fragments: _merge_spans returns the empty heightfield
        return _merge_spans(*(np.zeros(0, dtype=np.int64),) * 7, max_climb, underside_tolerance)
    return _merge_spans(*(np.concatenate(parts) for parts in zip(*pieces)), max_climb, underside_tolerance)


def _ramp(n: np.ndarray) -> np.ndarray:
    """0, 1, .., n[0]-1, 0, 1, .., n[1]-1, ... as int64."""
    return np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)


def _min3(a: np.ndarray) -> np.ndarray:
    """Row minimum of an (m, 3) array (pairwise, much faster than ``min(axis=1)``)."""
    return np.minimum(np.minimum(a[:, 0], a[:, 1]), a[:, 2])


def _max3(a: np.ndarray) -> np.ndarray:
    return np.maximum(np.maximum(a[:, 0], a[:, 1]), a[:, 2])


def _rasterize_chunk(
    idx,
    count,
    width,
    i_lo,
    j_lo,
    j_hi,
    nx,
    edge_tests,
    gu,
    gv,
    z_ref,
    z_half,
    z_min,
    z_max,
    walkable,
    underside,
    cell_height,
):
    """Fragments (triangle/column overlaps) of the triangles ``idx``: column, low and high
    voxel, high z, walkable, underside, z at the column center (-inf if not covered)."""
    idx = idx[count[idx] > 0]
    rows = j_hi[idx] - j_lo[idx] + 1  # bounding box rows, then columns of each row
    row_tri = np.repeat(idx, rows)
    j = j_lo[row_tri] + _ramp(rows)
    cols = width[row_tri]
    tri = np.repeat(row_tri, cols)
    j = np.repeat(j, cols)
    i = i_lo[tri] + _ramp(cols)
    cu, cv = i + 0.5, j + 0.5
    inside = np.ones(len(tri), dtype=bool)
    center_in = np.ones(len(tri), dtype=bool)
    for ax, ay, mid, reach, half_width in edge_tests:
        t = np.abs(ax[tri] * cu + ay[tri] * cv - mid[tri])
        inside &= t <= reach[tri]
        center_in &= t <= half_width[tri]
    tri, cu, cv, center_in = tri[inside], cu[inside], cv[inside], center_in[inside]
    zc = z_ref[tri] + gu[tri] * cu + gv[tri] * cv
    low = np.maximum(zc - z_half[tri], z_min[tri])
    high = np.minimum(zc + z_half[tri], z_max[tri])
    # the surface height at the column center, where the triangle covers it
    center_z = np.where(center_in, np.clip(zc, z_min[tri], z_max[tri]), -np.inf)
    column = j[inside] * nx + i[inside]
    low_v = np.floor(low / cell_height + 1e-6).astype(np.int64)
    high_v = np.maximum(np.ceil(high / cell_height - 1e-6).astype(np.int64), low_v)
    return column, low_v, high_v, high, walkable[tri], underside[tri], center_z


def _merge_spans(column, low, high, high_z, flag, under, center_z, max_climb, underside_tolerance) -> Heightfield:
    """Union of overlapping or touching fragments per column (see rasterize_triangles)."""
    if len(column) == 0:
        empty = np.zeros(0, dtype=np.int64)
        return Heightfield(empty, empty, empty, np.zeros(0), np.zeros(0), np.zeros(0, dtype=bool))
    base = low.min()
    span_range = int(high.max() - base) + 2
    key = column * span_range + (low - base)
    order = np.argsort(key, kind="stable")
    key, column, low, high, high_z, flag, under, center_z = (
        a[order] for a in (key, column, low, high, high_z, flag, under, center_z)
    )
    reach = np.maximum.accumulate(column * span_range + (high - base))
    starts = np.ones(len(key), dtype=bool)
    starts[1:] = key[1:] > reach[:-1]
    first = np.flatnonzero(starts)
    span_id = np.cumsum(starts) - 1
    top_z = np.maximum.reduceat(high_z, first)
    top = np.maximum.reduceat(high, first)
    near_top = flag & (high_z >= top_z[span_id] - max_climb - 1e-9)
    # covered: an underside at (or just under) the walkable surface; one lower is the bottom of the slab
    surface_z = np.maximum.reduceat(np.where(near_top, high_z, -np.inf), first)
    covered = under & (high_z >= surface_z[span_id] - underside_tolerance)
    walkable = (np.bincount(span_id, weights=near_top, minlength=len(first)) > 0) & (
        np.bincount(span_id, weights=covered, minlength=len(first)) == 0
    )
    floor_z = np.maximum.reduceat(np.where(near_top, center_z, -np.inf), first)
    floor_z = np.where(np.isfinite(floor_z), floor_z, top_z)
    return Heightfield(
        column=column[first], bottom=low[first], top=top, top_z=top_z, floor_z=floor_z, walkable=walkable
    )


def span_headroom(hf: Heightfield, cell_height: float) -> np.ndarray:
    """(s,) float64: free height above each span's top to the bottom of the next span of its column,
    meters (``inf`` for the highest span of a column)."""
    headroom = np.full(len(hf.column), np.inf)
    same = hf.column[1:] == hf.column[:-1]
    headroom[:-1][same] = (hf.bottom[1:][same] - hf.top[:-1][same]) * cell_height
    return headroom


def filter_walkable_spans(hf: Heightfield, agent_height: float, cell_height: float) -> WalkableSpans:
    """Stage 2: keep spans with a walkable top and headroom of at least ``agent_height``.

    Headroom is measured in voxels from the span's top to the bottom of the next
    span of the column: at least ``ceil(agent_height / cell_height)`` voxels.
    """
    need = int(np.ceil(agent_height / cell_height - 1e-6))
    unbounded = np.iinfo(np.int64).max // 4
    ceiling = np.full(len(hf.column), unbounded, dtype=np.int64)
    same = hf.column[1:] == hf.column[:-1]
    ceiling[:-1][same] = hf.bottom[1:][same]
    keep = hf.walkable & (ceiling - hf.top >= need)
    column = hf.column[keep]
    return WalkableSpans(
        column=column,
        z=hf.floor_z[keep],
        floor_voxel=hf.top[keep],
        ceiling_voxel=ceiling[keep],
    )


def column_rank(column: np.ndarray) -> np.ndarray:
    """(n,) int64: position of each entry within its run of equal ``column`` values (sorted input)."""
    n = len(column)
    new = np.ones(n, dtype=bool)
    new[1:] = column[1:] != column[:-1]
    first = np.maximum.accumulate(np.where(new, np.arange(n), 0))
    return np.arange(n) - first


def link_neighbors(
    spans: WalkableSpans, nx: int, ny: int, max_climb: float, agent_height: float, cell_height: float
) -> np.ndarray:
    """Stage 3: links between walkable spans of 4-neighbour columns.

    Span ``s`` links to span ``t`` of the neighbour column in direction ``d`` when
    ``|z_s - z_t| <= max_climb`` and the headroom shared by both,
    ``min(ceilings) - max(floors)``, is at least ``ceil(agent_height / cell_height)``
    voxels. At most one span per direction qualifies.

    Returns
    -------
    (n, 4) int64
        Index of the linked span per direction of ``DIRECTIONS``, -1 where none.
    """
    n = len(spans.column)
    count = np.bincount(spans.column, minlength=nx * ny)
    first = np.concatenate([[0], np.cumsum(count)[:-1]])
    need = int(np.ceil(agent_height / cell_height - 1e-6))
    i, j = spans.column % nx, spans.column // nx
    links = np.full((n, 4), -1, dtype=np.int64)
    for d, (dx, dy) in enumerate(DIRECTIONS):
        ni, nj = i + dx, j + dy
        inside = (ni >= 0) & (ni < nx) & (nj >= 0) & (nj < ny)
        src = np.flatnonzero(inside)
        ncol = nj[src] * nx + ni[src]
        for k in range(int(count.max(initial=0))):
            ok = count[ncol] > k
            s, t = src[ok], first[ncol[ok]] + k
            climb = np.abs(spans.z[s] - spans.z[t]) <= max_climb + 1e-9
            room = (
                np.minimum(spans.ceiling_voxel[s], spans.ceiling_voxel[t])
                - np.maximum(spans.floor_voxel[s], spans.floor_voxel[t])
            ) >= need
            hit = climb & room
            links[s[hit], d] = t[hit]
    return links


def erode_walkable(column: np.ndarray, links: np.ndarray, nx: int, cell_size: float, agent_radius: float) -> np.ndarray:
    """Stage 4: which spans stay after eroding by the agent radius.

    Boundary spans are those missing any of their 4 links (their outer edge is a
    wall, a drop, a step too high or the grid edge). A span is removed when the
    horizontal distance from its center to the center of the nearest boundary span
    is less than ``agent_radius`` (Recast's rule: every point of a kept cell is at
    least ``agent_radius`` from the boundary edge). Distances are measured along
    the surface: a multi-source Dijkstra on the 8-neighbour span graph picks the
    nearest boundary span, then the straight distance to it is used.

    Returns
    -------
    (n,) bool
        True for spans that stay.
    """
    n = len(column)
    boundary = (links < 0).any(axis=1)
    if agent_radius <= 0 or n == 0:
        return np.ones(n, dtype=bool)
    graph = _eight_neighbour_graph(links, cell_size)
    limit = 1.1 * agent_radius + 2 * cell_size
    _, _, source = csgraph.dijkstra(
        graph,
        directed=True,
        indices=np.flatnonzero(boundary),
        min_only=True,
        return_predecessors=True,
        limit=limit,
    )
    reached = source >= 0
    src = np.where(reached, source, 0)
    dx = (column % nx - column[src] % nx).astype(np.float64)
    dy = (column // nx - column[src] // nx).astype(np.float64)
    distance = np.hypot(dx, dy) * cell_size
    return ~reached | (distance >= agent_radius - 1e-9)


def _eight_neighbour_graph(links: np.ndarray, cell_size: float) -> scipy.sparse.csr_matrix:
    """Directed graph of 4-links (weight cs) and diagonals reachable both ways round (cs*sqrt2)."""
    n = len(links)
    pad = np.vstack([links, np.full((1, 4), -1, dtype=links.dtype)])  # index -1 -> no link
    rows, cols, weights = [], [], []
    for d in range(4):
        t = links[:, d]
        ok = t >= 0
        rows.append(np.flatnonzero(ok))
        cols.append(t[ok])
        weights.append(np.full(int(ok.sum()), cell_size))
        e = (d + 1) % 4
        a = pad[pad[:n, d], e]
        b = pad[pad[:n, e], d]
        ok = (a >= 0) & (a == b)
        rows.append(np.flatnonzero(ok))
        cols.append(a[ok])
        weights.append(np.full(int(ok.sum()), cell_size * np.sqrt(2.0)))
    return scipy.sparse.csr_matrix(
        (np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    )


def label_islands(links: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Stage 5: (n,) int64 connected-component id per span over links between kept spans, -1 if removed."""
    n = len(keep)
    src = np.repeat(np.arange(n), 4)
    dst = links.reshape(-1)
    ok = (dst >= 0) & keep[src] & keep[np.maximum(dst, 0)]
    graph = scipy.sparse.csr_matrix((np.ones(int(ok.sum()), dtype=np.int8), (src[ok], dst[ok])), shape=(n, n))
    _, labels = csgraph.connected_components(graph, directed=False)
    return np.where(keep, labels, -1).astype(np.int64)


def drop_small_islands(labels: np.ndarray, cell_area: float, min_island_area: float) -> np.ndarray:
    """Stage 6: -1 for spans of islands under ``min_island_area`` m^2; ids renumbered by decreasing area.

    Ties in area keep the order of the islands' first span, so ids are deterministic.
    """
    valid = labels >= 0
    if not valid.any():
        return labels
    ids, first, counts = np.unique(labels[valid], return_index=True, return_counts=True)
    big = counts * cell_area >= min_island_area - 1e-9
    order = np.lexsort((first[big], -counts[big]))
    new_id = np.full(int(ids.max()) + 1, -1, dtype=np.int64)
    new_id[ids[big][order]] = np.arange(int(big.sum()))
    return np.where(valid, new_id[np.maximum(labels, 0)], -1)
