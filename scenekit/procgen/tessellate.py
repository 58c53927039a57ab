"""Axis-aligned boxes and rectangles -> triangle grids, vectorized over all rectangles.

A rectangle is ``origin + s u + t v`` for s, t in [0, 1] (meters, world frame);
its triangles face ``u x v``. A rectangle cut into ``nu x nv`` cells gives
``2 nu nv`` triangles. :func:`edge_length_for` picks the cell size that makes a
set of rectangles come out at a requested triangle count.
"""

from __future__ import annotations

import numpy as np

#: Face bits of :func:`box_faces` masks: -x, +x, -y, +y, -z (bottom), +z (top).
FACE_BITS = {"-x": 1, "+x": 2, "-y": 4, "+y": 8, "-z": 16, "+z": 32}
ALL_FACES = 63
NO_BOTTOM = ALL_FACES & ~FACE_BITS["-z"]


def box_faces(boxes: np.ndarray, masks: np.ndarray) -> tuple[np.ndarray, ...]:
    """The outward-facing rectangles of axis-aligned boxes.

    Parameters
    ----------
    boxes : (k, 2, 3) float64
        Min and max corner of each box, meters.
    masks : (k,) int
        Which faces to emit, a sum of :data:`FACE_BITS`.

    Returns
    -------
    origins, u, v : (r, 3) float64
        Rectangles with ``u x v`` pointing out of the box.
    owner : (r,) int64
        Index of the box each rectangle belongs to.
    """
    lo, hi = boxes[:, 0], boxes[:, 1]
    d = hi - lo
    zero = np.zeros(len(boxes))
    ex = np.stack([d[:, 0], zero, zero], axis=1)
    ey = np.stack([zero, d[:, 1], zero], axis=1)
    ez = np.stack([zero, zero, d[:, 2]], axis=1)
    hi_x = lo + ex
    hi_y = lo + ey
    hi_z = lo + ez
    # (bit, origin, u, v) with u x v the outward normal
    spec = [
        (FACE_BITS["-x"], lo, ez, ey),
        (FACE_BITS["+x"], hi_x, ey, ez),
        (FACE_BITS["-y"], lo, ex, ez),
        (FACE_BITS["+y"], hi_y, ez, ex),
        (FACE_BITS["-z"], lo, ey, ex),
        (FACE_BITS["+z"], hi_z, ex, ey),
    ]
    masks = np.asarray(masks)
    origins, us, vs, owners = [], [], [], []
    for bit, origin, u, v in spec:
        keep = np.nonzero(masks & bit)[0]
        origins.append(origin[keep])
        us.append(u[keep])
        vs.append(v[keep])
        owners.append(keep)
    owner = np.concatenate(owners)
    order = np.argsort(owner, kind="stable")
    return (
        np.concatenate(origins)[order],
        np.concatenate(us)[order],
        np.concatenate(vs)[order],
        owner[order].astype(np.int64),
    )


def grid_counts(u: np.ndarray, v: np.ndarray, edge_length: float | None) -> tuple[np.ndarray, ...]:
    """Cells per rectangle side so that no cell side exceeds ``edge_length`` (None: 1 x 1)."""
    if edge_length is None:
        ones = np.ones(len(u), dtype=np.int64)
        return ones, ones.copy()
    lu, lv = np.linalg.norm(u, axis=1), np.linalg.norm(v, axis=1)
    nu = np.maximum(1, np.ceil(lu / edge_length - 1e-9)).astype(np.int64)
    nv = np.maximum(1, np.ceil(lv / edge_length - 1e-9)).astype(np.int64)
    return nu, nv


def edge_length_for(u: np.ndarray, v: np.ndarray, target: int) -> float | None:
    """Cell size (meters) whose grids give the triangle count closest to ``target``.

    Returns None when ``target`` is at most the unsubdivided count (2 per rectangle).
    """
    if target <= 2 * len(u):
        return None
    lu, lv = np.linalg.norm(u, axis=1), np.linalg.norm(v, axis=1)

    def count(h: float) -> int:
        nu = np.maximum(1, np.ceil(lu / h - 1e-9))
        nv = np.maximum(1, np.ceil(lv / h - 1e-9))
        return int(2 * (nu * nv).sum())

    big = float(max(lu.max(), lv.max()))
    small = big
    while count(small) < target:  # shrink until the count passes the target
        small *= 0.5
    for _ in range(60):  # count(big) <= target <= count(small), count falls with h
        mid = 0.5 * (small + big)
        if count(mid) >= target:
            small = mid
        else:
            big = mid
    return small if abs(count(small) - target) <= abs(count(big) - target) else big


def tessellate(
    origins: np.ndarray, u: np.ndarray, v: np.ndarray, nu: np.ndarray, nv: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cut every rectangle into its grid of triangles.

    Parameters
    ----------
    origins, u, v : (r, 3) float64
        Rectangles, meters.
    nu, nv : (r,) int64
        Cells along ``u`` and ``v``.

    Returns
    -------
    vertices : (n, 3) float64
        Grid corners, meters; corners shared by two rectangles appear twice.
    faces : (m, 3) int64
        Triangles facing ``u x v``, m = 2 sum(nu nv).
    face_rect : (m,) int64
        The rectangle of each triangle.
    """
    per_vertex = (nu + 1) * (nv + 1)
    vertex_start = np.concatenate([[0], np.cumsum(per_vertex)[:-1]])
    rect = np.repeat(np.arange(len(nu)), per_vertex)
    local = np.arange(per_vertex.sum()) - vertex_start[rect]
    row = nu[rect] + 1
    i, j = local % row, local // row
    s = (i / nu[rect])[:, None]
    t = (j / nv[rect])[:, None]
    vertices = origins[rect] + s * u[rect] + t * v[rect]

    per_cell = nu * nv
    cell_rect = np.repeat(np.arange(len(nu)), per_cell)
    cell = np.arange(per_cell.sum()) - np.concatenate([[0], np.cumsum(per_cell)[:-1]])[cell_rect]
    ci, cj = cell % nu[cell_rect], cell // nu[cell_rect]
    a = vertex_start[cell_rect] + cj * (nu[cell_rect] + 1) + ci
    b = a + 1
    c = a + nu[cell_rect] + 1
    d = c + 1
    faces = np.stack([np.stack([a, b, d], axis=1), np.stack([a, d, c], axis=1)], axis=1)
    return vertices, faces.reshape(-1, 3).astype(np.int64), np.repeat(cell_rect, 2)


def weld(vertices: np.ndarray, faces: np.ndarray, quantum: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices within ``quantum`` meters (on a grid) and drop unused ones."""
    q = np.round((vertices - vertices.min(axis=0)) / quantum).astype(np.int64)
    span = q.max(axis=0) + 1
    if float(span[0]) * float(span[1]) * float(span[2]) < 2.0**62:
        key = (q[:, 0] * span[1] + q[:, 1]) * span[2] + q[:, 2]
        _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    else:
        _, first, inverse = np.unique(q, axis=0, return_index=True, return_inverse=True)
    faces = inverse.reshape(-1)[faces]
    used, remap = np.unique(faces, return_inverse=True)
    return vertices[first][used], remap.reshape(faces.shape).astype(np.int64)
