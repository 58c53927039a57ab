"""Navmesh queries on a coarse graph: distance fields and string-pulled shortest paths.

Positions are in grid units as in ``scenekit.navmesh.geodesic``; distances are meters.

Coarse graph (:class:`CoarseGraph`): the grid is cut into blocks of ``K = BLOCK_CELLS``
columns a side. Each connected piece of navmesh in a block (a floor and a bridge over
it are two) gets a node at its cell nearest the block's lattice point
``(K * bi + o, K * bj + o)``, ``o = (K - 1) // 2``; every cell at a convex obstacle
corner (``geodesic.corner_cells``) is a node too, since shortest paths bend there.
Two nodes are joined when the straight segment between their cells stays on the
navmesh (``geodesic.reach``, the exact test of the cell stencil graph): lattice nodes
by stencil moves of up to ``COARSE_RADIUS`` blocks (48 directions, 0.76 % angular
error as in ``scenekit.navmesh.geodesic``), other nodes to any node within ``NEAR_RADIUS``
blocks, corner nodes to corner nodes within ``CORNER_RADIUS`` blocks. Weights are
3-D lengths. With about ``K ** 2`` times fewer nodes than cells, a Dijkstra over a
whole island costs about a twentieth of the cell stencil graph's.

Distance fields (:meth:`PathFinder.field`): nodes within ``SEED_RADIUS`` cells that the goal
sees start at their exact distance and Dijkstra spreads it over the coarse graph
(:meth:`CoarseGraph.spread`). A cell takes the bilinear interpolation of the 4 lattice nodes
around it where its straight legs to them are clear, and the distance of its own node if it is
one and that is shorter; other cells (along walls) take the best node of the 3 x 3 blocks around
them plus the straight leg, then relax ``RELAX_STEPS`` times over straight moves to the 16 cells
around. Cells within ``EXACT_RADIUS`` cells that the goal sees get their 3-D Euclidean distance.
Paths (:meth:`PathFinder.path`): the coarse Dijkstra path, string-pulled with its corner nodes
as bend candidates and its bends tightened (``geodesic.string_pull``,
``geodesic.tighten_corners``); its length along the floor is the geodesic distance. Both stay
within 2 % of the true shortest path in the known-answer layouts of the tests; on the
200k-triangle apartment of ``bench/navmesh.py`` fields are within 1 % of the cell stencil
graph's for 99 % of the cells (up to 4 % in a few cells squeezed between corners). Islands the
coarse graph does not cover in one piece (slivers whose straight legs are all blocked) fall back
to the cell stencil graph (``geodesic.stencil_graph``)."""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
import scipy.sparse
from scipy.sparse import csgraph

from scenekit.navmesh.geodesic import (
    cached_move_chain,
    corner_cells,
    follow_chain,
    line_of_sight,
    predecessor_chain,
    reach,
    stencil_graph,
    stencil_moves,
    stencil_radius_for,
    string_pull,
    surface_length,
    tighten_corners,
    with_source_edges,
)

__all__ = ["BLOCK_CELLS", "COARSE_RADIUS", "CoarseGraph", "PathFinder"]

#: Block side of the coarse graph, cells (4: 0.2 m at Habitat's 5 cm cells).
BLOCK_CELLS = 4
#: Stencil radius of the lattice nodes' edges, blocks (4: 48 directions, 0.76 % angular error).
COARSE_RADIUS = 4
#: Edges of nodes off the lattice (corners, pieces without their lattice cell) reach this many blocks.
NEAR_RADIUS = 2
#: Edges between corner nodes reach this many blocks (paths run straight from corner to corner).
CORNER_RADIUS = 6
#: Cells off the interpolation relax this many times over straight moves to the 16 cells around.
RELAX_STEPS = 1
#: Coarse nodes within this many cells of a goal that it sees start at their exact distance.
SEED_RADIUS = 24
#: Cells within this many cells of a goal that it sees get their exact distance.
EXACT_RADIUS = 7
#: Source edges reserved in the coarse graph; more seeds keep the nearest.
SEED_SLOTS = 512
#: Dijkstra trees kept per PathFinder (each answers every path query rooted at its cell).
TREE_CACHE = 8


def _expand(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(owner, index) pairs for the ranges ``lo[k]:hi[k]``."""
    count = hi - lo
    owner = np.repeat(np.arange(len(count)), count)
    index = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count) + np.repeat(lo, count)
    return owner, index


class CoarseGraph:
    """Block nodes, corner nodes and their straight edges over one navmesh (module docstring).

    Parameters
    ----------
    padded_links : (n + 1, 4) int64
        Links with a last row of -1.
    cell_i, cell_j : (n,) int64
        Column of each cell.
    cell_z : (n,) float64
        Floor heights, meters.
    cell_island : (n,) int64
        Island of each cell.
    cell_size : float
        Meters per grid unit.

    Attributes
    ----------
    nodes : (m,) int64
        Cell of each node, sorted by (block, cell).
    node_at : (n + 1,) int64
        Node at each cell, -1 where none.
    graph : (m + 1, m + 1) csr_matrix
        Node edges, 3-D lengths in meters; node m is a source whose last ``SEED_SLOTS``
        entries are rewritten per query (self loops of weight 0 when unused).
    corner_cell : (n,) bool
        Cells at convex obstacle corners (``geodesic.corner_cells``).
    island_ok : (islands,) bool
        The island's cells all join the graph and its nodes are one component.
    """

    def __init__(
        self,
        padded_links,
        cell_i,
        cell_j,
        cell_z,
        cell_island,
        cell_size,
        block: int = BLOCK_CELLS,
        radius: int = COARSE_RADIUS,
    ):
        k, n = block, len(cell_z)
        self.block, self.radius, self.cell_size = k, radius, float(cell_size)
        self._links = padded_links
        self._i, self._j, self._z = cell_i, cell_j, cell_z
        bi, bj = cell_i // k, cell_j // k
        self._nbx, self._nby = int(bi.max()) + 1, int(bj.max()) + 1
        cell_block = bj * self._nbx + bi
        # pieces of navmesh inside each block, and the node cell of each
        src = np.repeat(np.arange(n), 4)
        dst = padded_links[:n].reshape(-1)
        inside = (dst >= 0) & (np.append(cell_block, -1)[dst] == cell_block[src])
        pieces = scipy.sparse.csr_matrix(
            (np.ones(int(inside.sum()), dtype=np.int8), (src[inside], dst[inside])), shape=(n, n)
        )
        _, piece = csgraph.connected_components(pieces, directed=False)
        o = (k - 1) // 2
        d2 = (cell_i - (bi * k + o)) ** 2 + (cell_j - (bj * k + o)) ** 2
        order = np.lexsort((d2, piece))  # ties keep the lower cell
        head = np.ones(n, dtype=bool)
        head[1:] = piece[order][1:] != piece[order][:-1]
        reps = order[head]
        corner = corner_cells(padded_links)
        nodes = np.union1d(reps, np.flatnonzero(corner))
        nodes = nodes[np.lexsort((nodes, cell_block[nodes]))]
        m = self.m = len(nodes)
        self.nodes = nodes
        self.node_at = np.full(n + 1, -1, dtype=np.int64)
        self.node_at[nodes] = np.arange(m)
        self._lattice = (np.mod(cell_i[nodes] - o, k) == 0) & (np.mod(cell_j[nodes] - o, k) == 0)
        self._corner = corner[nodes]
        self.corner_cell = corner
        self._node_block = cell_block[nodes]
        self._block_start = np.searchsorted(self._node_block, np.arange(self._nbx * self._nby + 1))
        self._interpolation(o)
        self._attach(bi, bj)
        self.graph = self._edges()
        self.island_ok = self._coverage(cell_island)

    # ------------------------------------------------------------ building
    def _nodes_in(self, qi: np.ndarray, qj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(query, node) pairs for the nodes of block (qi, qj) of each query (none outside the grid)."""
        ok = (qi >= 0) & (qi < self._nbx) & (qj >= 0) & (qj < self._nby)
        b = np.where(ok, qj * self._nbx + qi, 0)
        return _expand(np.where(ok, self._block_start[b], 0), np.where(ok, self._block_start[b + 1], 0))

    def _length(self, cell_a: np.ndarray, cell_b: np.ndarray) -> np.ndarray:
        """3-D distance between cell centers, meters."""
        flat = np.hypot(self._i[cell_a] - self._i[cell_b], self._j[cell_a] - self._j[cell_b]) * self.cell_size
        return np.hypot(flat, self._z[cell_a] - self._z[cell_b])

    def _interpolation(self, o: int) -> None:
        """Per cell, the 4 lattice nodes around it and bilinear weights, where all legs are clear."""
        k, n = self.block, len(self._z)
        x, y = self._i - o, self._j - o
        fx, fy = np.mod(x, k), np.mod(y, k)
        phase = fx * k + fy
        order = np.argsort(phase, kind="stable")
        bounds = np.searchsorted(phase[order], np.arange(k * k + 1))
        nodes = np.zeros((n, 4), dtype=np.int64)
        weights = np.zeros((n, 4))
        ok = np.ones(n, dtype=bool)
        for p in range(k * k):
            cells = order[bounds[p] : bounds[p + 1]]
            ox, oy = divmod(p, k)
            for c, (a, b) in enumerate(((0, 0), (1, 0), (0, 1), (1, 1))):
                w = (ox / k if a else 1 - ox / k) * (oy / k if b else 1 - oy / k)
                if w == 0 or len(cells) == 0:
                    continue
                node = self.node_at[follow_chain(self._links, cells, cached_move_chain(a * k - ox, b * k - oy))]
                ok[cells] &= node >= 0
                nodes[cells, c] = node
                weights[cells, c] = w
        self._interp_row = np.full(n, -1, dtype=np.int64)
        rows = np.flatnonzero(ok)
        self._interp_row[rows] = np.arange(len(rows))
        self._interp_cells = rows
        used = weights[rows] > 0
        self._interp_matrix = scipy.sparse.csr_matrix(
            (weights[rows][used], nodes[rows][used], np.append(0, np.cumsum(used.sum(axis=1)))),
            shape=(len(rows), self.m),
        )

    def _attach(self, bi: np.ndarray, bj: np.ndarray) -> None:
        """For the cells without interpolation: nodes of the 3 x 3 blocks around with a clear straight leg."""
        others = np.flatnonzero(self._interp_row < 0)
        src, dst = [], []
        for a in (-1, 0, 1):
            for b in (-1, 0, 1):
                q, node = self._nodes_in(bi[others] + a, bj[others] + b)
                src.append(others[q])
                dst.append(node)
        src, dst = np.concatenate(src), np.concatenate(dst)
        cell = self.nodes[dst]
        clear = reach(self._links, src, self._i[cell] - self._i[src], self._j[cell] - self._j[src]) == cell
        src, dst = src[clear], dst[clear]
        order = np.lexsort((dst, src))
        self._att_cell, self._att_node = src[order], dst[order]
        self._att_w = self._length(self._att_cell, self.nodes[self._att_node])
        self._att_ptr = np.searchsorted(self._att_cell, np.arange(len(self._z) + 1))
        # the same as (degree, cells) tables padded with node m (at inf), for a vectorized minimum
        degree = np.diff(self._att_ptr)
        self._att_cells = np.flatnonzero(degree > 0)
        rank = np.arange(len(self._att_cell)) - self._att_ptr[self._att_cell]
        column = np.searchsorted(self._att_cells, self._att_cell)
        self._att_to = np.full((int(degree.max(initial=0)), len(self._att_cells)), self.m, dtype=np.int64)
        self._att_leg = np.zeros(self._att_to.shape)
        self._att_to[rank, column] = self._att_node
        self._att_leg[rank, column] = self._att_w
        # their straight moves to the 16 cells around (unit, diagonal and knight moves), for relaxation
        moves = stencil_moves(2)
        dst = np.stack(
            [
                follow_chain(self._links, others, cached_move_chain(a, b))
                for a, b in moves + [(-a, -b) for a, b in moves]
            ]
        )
        self._relax_cells = others
        self._relax_to = np.where(dst >= 0, dst, len(self._z))
        self._relax_w = np.where(dst >= 0, self._length(others[None], np.maximum(dst, 0)), np.inf)

    def _edges(self) -> scipy.sparse.csr_matrix:
        """Lattice nodes: stencil moves up to ``radius`` blocks; others: any offset up to ``NEAR_RADIUS``;
        corners to corners up to ``CORNER_RADIUS``."""
        k, r, m = self.block, self.radius, self.m
        nbi, nbj = self._node_block % self._nbx, self._node_block // self._nbx
        ni, nj = self._i[self.nodes], self._j[self.nodes]
        lattice = self._lattice
        rows, cols, odd_rows, odd_cols = [], [], [], []
        for a, b in stencil_moves(r):
            q = np.flatnonzero(lattice)
            own, node = self._nodes_in(nbi[q] + a, nbj[q] + b)
            q = q[own]
            keep = lattice[node]
            q, node = q[keep], node[keep]
            hit = follow_chain(self._links, self.nodes[q], cached_move_chain(a * k, b * k)) == self.nodes[node]
            rows.append(q[hit])
            cols.append(node[hit])
        reach_out = max(NEAR_RADIUS, CORNER_RADIUS)
        corner = np.flatnonzero(self._corner)
        for a in range(0, reach_out + 1):
            for b in range(-reach_out, reach_out + 1):
                if a == 0 and b < 0:
                    continue
                if max(abs(a), abs(b)) <= NEAR_RADIUS:
                    q, node = self._nodes_in(nbi + a, nbj + b)
                    keep = ~(lattice[q] & lattice[node])
                else:  # corner to corner
                    own, node = self._nodes_in(nbi[corner] + a, nbj[corner] + b)
                    q = corner[own]
                    keep = self._corner[node]
                if (a, b) == (0, 0):
                    keep &= q < node
                odd_rows.append(q[keep])
                odd_cols.append(node[keep])
        q, node = np.concatenate(odd_rows), np.concatenate(odd_cols)
        hit = reach(self._links, self.nodes[q], ni[node] - ni[q], nj[node] - nj[q]) == self.nodes[node]
        rows, cols = np.concatenate(rows + [q[hit]]), np.concatenate(cols + [node[hit]])
        w = self._length(self.nodes[rows], self.nodes[cols])
        graph = scipy.sparse.coo_matrix(
            (np.concatenate([w, w]), (np.concatenate([rows, cols]), np.concatenate([cols, rows]))), shape=(m, m)
        ).tocsr()
        indptr = np.append(graph.indptr, graph.indptr[-1] + SEED_SLOTS).astype(np.int32)
        indices = np.concatenate([graph.indices, np.full(SEED_SLOTS, m)]).astype(np.int32)
        data = np.concatenate([graph.data, np.zeros(SEED_SLOTS)])
        return scipy.sparse.csr_matrix((data, indices, indptr), shape=(m + 1, m + 1))

    def _coverage(self, cell_island: np.ndarray) -> np.ndarray:
        islands = int(cell_island.max()) + 1
        joined = (self._interp_row >= 0) | (np.diff(self._att_ptr) > 0)
        ok = np.bincount(cell_island[~joined], minlength=islands) == 0
        inner = self.graph[: self.m, : self.m]
        _, comp = csgraph.connected_components(inner, directed=False)
        isl = cell_island[self.nodes]
        pairs = np.unique(np.stack([isl, comp], axis=1), axis=0)
        ok &= np.bincount(pairs[:, 0], minlength=islands) == 1
        return ok

    # ------------------------------------------------------------- queries
    def end_nodes(self, cell: int) -> tuple[np.ndarray, np.ndarray]:
        """(nodes, leg lengths in meters) joined to ``cell``'s center by a clear straight leg."""
        row = self._interp_row[cell]
        parts = [self._att_node[self._att_ptr[cell] : self._att_ptr[cell + 1]]]
        if row >= 0:
            parts.append(
                self._interp_matrix.indices[self._interp_matrix.indptr[row] : self._interp_matrix.indptr[row + 1]]
            )
        if self.node_at[cell] >= 0:
            parts.append(self.node_at[cell : cell + 1])
        nodes = np.unique(np.concatenate(parts))
        return nodes, self._length(np.full(len(nodes), cell), self.nodes[nodes])

    def dijkstra(self, seeds: np.ndarray, weights: np.ndarray, predecessors: bool = False):
        """Distances (m,) from the seed nodes, which start at ``weights`` meters (and predecessors,
        the source being node m)."""
        order = np.argsort(weights, kind="stable")[:SEED_SLOTS]
        g = self.graph
        g.indices[-SEED_SLOTS:] = self.m
        g.data[-SEED_SLOTS:] = 0.0
        g.indices[len(g.indices) - SEED_SLOTS :][: len(order)] = seeds[order]
        g.data[len(g.data) - SEED_SLOTS :][: len(order)] = weights[order]
        out = csgraph.dijkstra(g, directed=True, indices=self.m, return_predecessors=predecessors)
        return (out[0][:-1], out[1]) if predecessors else out[:-1]

    def spread(self, node_dist: np.ndarray) -> np.ndarray:
        """(n,) cell distances from (m,) node distances: interpolation, else the best attached node."""
        values = np.full(len(self._z), np.inf)
        values[self._interp_cells] = self._interp_matrix @ node_dist
        values[self.nodes] = np.minimum(values[self.nodes], node_dist)  # interpolation may bend less than a path
        if len(self._att_cells):
            best = (np.append(node_dist, np.inf)[self._att_to] + self._att_leg).min(axis=0)
            values[self._att_cells] = np.minimum(values[self._att_cells], best)
        if len(self._relax_cells):
            padded = np.append(values, np.inf)
            for _ in range(RELAX_STEPS):
                step = (padded[self._relax_to] + self._relax_w).min(axis=0)
                padded[self._relax_cells] = np.minimum(padded[self._relax_cells], step)
            values = padded[:-1]
        return values


def _ordered(uv_a: np.ndarray, cell_a: int, uv_b: np.ndarray, cell_b: int) -> bool:
    """Whether a path query is in canonical order (paths are pulled from the end with the larger cell)."""
    return (cell_a, *uv_a.tolist()) >= (cell_b, *uv_b.tolist())


class PathFinder:
    """Distance fields and string-pulled paths over one navmesh's cells (module docstring).

    Parameters
    ----------
    cell_index : (L, ny, nx) int
        Cell of each layer and column, -1 where none.
    links : (n, 4) int64
        Linked cell per direction, -1 where none.
    cell_u, cell_v : (n,) float64
        Cell centers, grid units.
    cell_z : (n,) float64
        Floor heights, meters.
    cell_size : float
        Meters per grid unit.
    cell_island : (n,) int64 or None
        Island of each cell (connected components of ``links`` when None).
    """

    def __init__(self, cell_index, links, cell_u, cell_v, cell_z, cell_size, cell_island=None):
        self.cell_index = cell_index
        self.padded_links = np.vstack([links, np.full((1, 4), -1, dtype=np.int64)])
        self.padded_z = np.append(cell_z, np.nan)
        self.cell_uv = np.stack([cell_u, cell_v], axis=1)
        self.cell_z = cell_z
        self.cell_size = cell_size
        if cell_island is None:
            n = len(cell_z)
            src, dst = np.repeat(np.arange(n), 4), np.asarray(links).reshape(-1)
            ok = dst >= 0
            adjacency = scipy.sparse.csr_matrix(
                (np.ones(int(ok.sum()), dtype=np.int8), (src[ok], dst[ok])), shape=(n, n)
            )
            cell_island = csgraph.connected_components(adjacency, directed=False)[1]
        self.cell_island = np.asarray(cell_island, dtype=np.int64)
        self._graph = None
        self._coarse = None
        self._trees = OrderedDict()

    @property
    def graph(self) -> scipy.sparse.csr_matrix:
        """The (n + 1)-node cell stencil graph (``geodesic.stencil_graph``), built on first use."""
        if self._graph is None:
            u, v = self.cell_uv.T
            self._graph = stencil_graph(self.padded_links, u, v, self.cell_z, self.cell_size, self.radius)
        return self._graph

    @property
    def radius(self) -> int:
        """Stencil radius of the cell graph (``geodesic.stencil_radius_for`` the cell count)."""
        return stencil_radius_for(len(self.cell_z))

    @property
    def coarse(self) -> CoarseGraph:
        """The :class:`CoarseGraph` the queries run on, built on first use."""
        if self._coarse is None:
            i, j = np.floor(self.cell_uv).astype(np.int64).T
            self._coarse = CoarseGraph(self.padded_links, i, j, self.cell_z, self.cell_island, self.cell_size)
        return self._coarse

    def _clear_from(self, uv: np.ndarray, cell: int, cells: np.ndarray) -> np.ndarray:
        return line_of_sight(
            self.cell_index,
            self.padded_links,
            self.padded_z,
            np.repeat(uv[None], len(cells), 0),
            np.full(len(cells), cell),
            self.cell_uv[cells],
            cells,
        )

    def _legs(self, uv: np.ndarray, cell: int, cells: np.ndarray) -> np.ndarray:
        flat = np.hypot(*(self.cell_uv[cells] - uv).T) * self.cell_size
        return np.hypot(flat, self.cell_z[cells] - self.cell_z[cell])

    def field(self, goal_uv: np.ndarray, goal_cell: int) -> np.ndarray:
        """(n,) float64 distance from every cell center to a goal point in ``goal_cell``, meters; inf off its island."""
        coarse = self.coarse
        if not coarse.island_ok[self.cell_island[goal_cell]]:
            return self._stencil_field(goal_uv, goal_cell)
        ci, cj = int(self.cell_uv[goal_cell, 0]), int(self.cell_uv[goal_cell, 1])
        window = self.cell_index[
            :, max(cj - SEED_RADIUS, 0) : cj + SEED_RADIUS + 1, max(ci - SEED_RADIUS, 0) : ci + SEED_RADIUS + 1
        ]
        near = window[window >= 0].astype(np.int64)
        flat = np.hypot(*(self.cell_uv[near] - goal_uv).T)
        near = near[((coarse.node_at[near] >= 0) & (flat <= SEED_RADIUS)) | (flat <= EXACT_RADIUS)]
        near = near[self._clear_from(goal_uv, goal_cell, near)]
        exact = self._legs(goal_uv, goal_cell, near)
        own, _ = coarse.end_nodes(goal_cell)
        seeds = np.concatenate([coarse.node_at[near], own])
        weights = np.concatenate([exact, self._legs(goal_uv, goal_cell, coarse.nodes[own])])
        keep = seeds >= 0
        values = coarse.spread(coarse.dijkstra(seeds[keep], weights[keep]))
        values[near] = np.minimum(values[near], exact)
        return values

    def path(self, uv_a: np.ndarray, cell_a: int, uv_b: np.ndarray, cell_b: int) -> tuple[np.ndarray, np.ndarray]:
        """String-pulled path between two points of one island.

        Returns ``(uv, cells)``: (k, 2) vertices in grid units from ``uv_a`` to ``uv_b``
        and (k,) their cells; every segment passes ``geodesic.line_of_sight``. The
        path from b to a is this one reversed.
        """
        if _ordered(uv_a, cell_a, uv_b, cell_b):
            return self._route(uv_a, cell_a, uv_b, cell_b)[:2]
        uv, cells, _ = self._route(uv_b, cell_b, uv_a, cell_a)
        return uv[::-1], cells[::-1]

    def length(self, uv_a: np.ndarray, cell_a: int, uv_b: np.ndarray, cell_b: int) -> float:
        """Geodesic distance between two points of one island, meters; symmetric in a and b.

        The shorter of two collision-free paths: the string-pulled path measured
        along the floor (``geodesic.surface_length``), and the graph path it was
        pulled from. They agree on flat floors; over hills the graph path, free to go
        round them, can be shorter.
        """
        if not _ordered(uv_a, cell_a, uv_b, cell_b):
            uv_a, cell_a, uv_b, cell_b = uv_b, cell_b, uv_a, cell_a
        uv, cells, graph_length = self._route(uv_a, cell_a, uv_b, cell_b)
        pulled = surface_length(self.cell_index, self.padded_links, self.padded_z, uv, cells, self.cell_size)
        return min(pulled, graph_length)

    def _route(self, uv_a, cell_a, uv_b, cell_b):
        """(uv, cells, graph path length) of the path from a to b: pulled from a, Dijkstra rooted at b."""
        ends = (uv_a[None], np.array([cell_a]), uv_b[None], np.array([cell_b]))
        if line_of_sight(self.cell_index, self.padded_links, self.padded_z, *ends)[0]:
            return np.stack([uv_a, uv_b]), np.array([cell_a, cell_b]), np.inf
        found = None
        if self.coarse.island_ok[self.cell_island[cell_b]]:
            found = self._coarse_chain(cell_a, cell_b)
        if found is None:
            dist, pred = self._tree(cell_b, coarse=False)
            chain, length = predecessor_chain(pred, cell_a, -1), dist[cell_a]
        else:
            chain, length = found
        cells = np.concatenate([[cell_a], chain, [cell_b]])
        uv = self.cell_uv[cells].copy()
        uv[0], uv[-1] = uv_a, uv_b
        length += np.hypot(*(uv[[1, -2]] - uv[[0, -1]]).T).sum() * self.cell_size
        kept = string_pull(self.cell_index, self.padded_links, self.padded_z, uv, cells, self.coarse.corner_cell[cells])
        tight = tighten_corners(self.cell_index, self.padded_links, self.padded_z, uv[kept], cells[kept])
        return tight, cells[kept], float(length)

    def _coarse_chain(self, cell_a: int, cell_b: int):
        """(cells from cell_a's center to cell_b's center, length in meters) on the coarse graph, or None."""
        coarse = self.coarse
        nodes, legs = coarse.end_nodes(cell_a)
        if len(nodes) == 0:
            return None
        dist, pred = self._tree(cell_b, coarse=True)
        total = dist[nodes] + legs
        best = int(np.argmin(total))
        if not np.isfinite(total[best]):
            return None
        chain = [int(nodes[best])]
        while pred[chain[-1]] != coarse.m:
            chain.append(int(pred[chain[-1]]))
        return np.concatenate([[cell_a], coarse.nodes[chain], [cell_b]]), float(total[best])

    def _tree(self, cell: int, coarse: bool) -> tuple[np.ndarray, np.ndarray]:
        """Dijkstra distances and predecessors toward ``cell`` on the coarse graph, or on the cell
        stencil graph (LRU of ``TREE_CACHE``)."""
        key = (cell, coarse)
        if key not in self._trees:
            if coarse:
                nodes, legs = self.coarse.end_nodes(cell)
                self._trees[key] = self.coarse.dijkstra(nodes, legs, predecessors=True)
            else:
                self._trees[key] = csgraph.dijkstra(self.graph, directed=True, indices=cell, return_predecessors=True)
            while len(self._trees) > TREE_CACHE:
                self._trees.popitem(last=False)
        self._trees.move_to_end(key)
        return self._trees[key]

    def _stencil_field(self, goal_uv: np.ndarray, goal_cell: int) -> np.ndarray:
        """The cell stencil graph's field: the goal point joins its cell and the 8 around it."""
        one = np.array([goal_cell])
        around = [follow_chain(self.padded_links, one, [(d, (d + 1) % 4)]) for d in range(4)]
        near = np.concatenate([one, self.padded_links[goal_cell], *around])
        near = np.unique(near[near >= 0])
        graph = with_source_edges(self.graph, near, self._legs(goal_uv, goal_cell, near))
        return csgraph.dijkstra(graph, directed=True, indices=graph.shape[0] - 1)[:-1]
