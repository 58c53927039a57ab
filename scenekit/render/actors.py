"""Moving actors for the depth sensor: vertical cylinders and z-oriented boxes.

Pedestrians (crowd) and pushed objects (InteractiveNav) move every step, so they are
not part of the static ray-casting scene. Each step the caller builds an
:class:`ActorSet` from the current poses and passes it to
:meth:`scenekit.render.depth.DepthSensor.render`; the sensor intersects the camera rays with
the actors analytically and keeps, per pixel, the nearest of scene and actor hits.

Shapes (world frame: right-handed, z up, meters, radians)
---------------------------------------------------------
cylinder
    Vertical solid cylinder: axis through ``xy``, from ``base_z`` up to
    ``base_z + height``, ``radius``. Side and both caps are drawn.
box
    Solid box rotated about +z: ``center`` (x, y, z) of the box, ``half_extents``
    (hx, hy, hz) along its own axes, ``yaw`` from +x towards +y.
human
    :meth:`ActorSet.from_humans` stacks three coaxial cylinders per person (legs,
    torso, head) inside a ``height`` x ``radius`` envelope; a plain 1.7 m x 0.22 m
    cylinder (:meth:`ActorSet.from_cylinders`) is the cheaper standing-human proxy.

Every shape is the intersection of a vertical prism (disc or rectangle in the xy
plane) with the horizontal slab ``z_low <= z <= z_high``. A ray enters the solid at
the largest of its entry parameters and leaves at the smallest exit parameter; it hits
when entry <= exit and entry > 0. A camera *inside* an actor does not see that actor
(its surfaces are seen from behind), like back-face culling in a rasterizer.

The intersection kernels live here; :class:`~scenekit.render.depth.DepthSensor` calls them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

#: Human proxy proportions (fractions of the height / radius envelope): legs, torso, head.
#: Rough standing-adult anthropometry: crotch at ~0.48 h, shoulders at ~0.82 h,
#: legs together ~0.6 of the shoulder half-width, head ~0.45 of it.
HUMAN_PARTS = (
    # (bottom fraction of height, top fraction of height, fraction of radius)
    (0.00, 0.48, 0.60),
    (0.48, 0.82, 1.00),
    (0.82, 1.00, 0.45),
)
#: Standing-human proxy used by the paper's pedestrians: height ~1.7 m.
HUMAN_HEIGHT_M = 1.7
#: Half shoulder width of an adult, meters.
HUMAN_RADIUS_M = 0.22

_Z_AXIS = np.array([0.0, 0.0, 1.0])  # the camera's up axis at pitch 0
_TINY = 1e-12  # replaces a zero direction component in the slab method
_EPS_T = 1e-9  # an entry must be this far in front of the camera, meters


def _input_error(message: str) -> ValueError:
    """A :class:`~scenekit.render.depth.DepthSensorError` (the actors are the sensor's input).
    Imported on use: ``scenekit.render.depth`` imports this module."""
    from scenekit.render.depth import DepthSensorError

    return DepthSensorError(message)


def checked_array(value, name: str, shape: tuple) -> np.ndarray:
    """``value`` as a finite float64 array of ``shape`` (-1 = any length), else DepthSensorError."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise _input_error(f"{name} must be numeric with shape {_fmt(shape)}, got {value!r}") from None
    if arr.ndim != len(shape) or any(s != -1 and s != a for s, a in zip(shape, arr.shape)):
        raise _input_error(f"{name} must have shape {_fmt(shape)}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise _input_error(f"{name} must be finite, got NaN or infinite values")
    return arr


def _fmt(shape: tuple) -> str:
    return "(" + ", ".join("n" if s == -1 else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"


def _broadcast(value, name: str, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    return checked_array(arr, name, (n,))


@dataclass(frozen=True, eq=False)
class ActorSet:
    """The moving actors of one step, as arrays (build a new one each step; cheap).

    Attributes
    ----------
    cylinder_xy : (n, 2) float64
        Axis position of each cylinder, meters, world frame.
    cylinder_base_z : (n,) float64
        Bottom of each cylinder, meters (the floor height under a pedestrian).
    cylinder_height : (n,) float64
        Height, meters, > 0.
    cylinder_radius : (n,) float64
        Radius, meters, > 0.
    box_center : (k, 3) float64
        Box centers, meters, world frame.
    box_half_extents : (k, 3) float64
        Half sizes along the box's own x, y, z axes, meters, > 0.
    box_yaw : (k,) float64
        Rotation about +z, radians, from +x towards +y.

    Raises
    ------
    DepthSensorError
        Wrong shapes, mismatched lengths, non-finite values, non-positive sizes.
    """

    cylinder_xy: np.ndarray = None
    cylinder_base_z: np.ndarray = None
    cylinder_height: np.ndarray = None
    cylinder_radius: np.ndarray = None
    box_center: np.ndarray = None
    box_half_extents: np.ndarray = None
    box_yaw: np.ndarray = None

    def __post_init__(self):
        def field(name, shape):
            value = getattr(self, name)
            label = f"ActorSet.{name}"
            arr = np.zeros((0,) + shape[1:]) if value is None else checked_array(value, label, shape)
            object.__setattr__(self, name, arr)

        field("cylinder_xy", (-1, 2))
        n = len(self.cylinder_xy)
        for name in ("cylinder_base_z", "cylinder_height", "cylinder_radius"):
            field(name, (n,))
        field("box_center", (-1, 3))
        k = len(self.box_center)
        field("box_half_extents", (k, 3))
        field("box_yaw", (k,))
        for name in ("cylinder_height", "cylinder_radius", "box_half_extents"):
            if (getattr(self, name) <= 0).any():
                raise _input_error(f"ActorSet.{name} must be > 0, got {getattr(self, name)}")

    @classmethod
    def unchecked(
        cls,
        cylinder_xy=None,
        cylinder_base_z=None,
        cylinder_height=None,
        cylinder_radius=None,
        box_center=None,
        box_half_extents=None,
        box_yaw=None,
    ) -> "ActorSet":
        """An ActorSet from arrays the caller guarantees, with no checks (a per-step hot path).

        For library code that builds the arrays itself each step (the crowd, pushed
        objects): every given field must already be a float64 array of the documented
        shape, finite, sizes > 0; fields left out are empty. The checked constructor
        costs ~40 us for a crowd of 6; this one ~2 us. Use ``ActorSet(...)`` for
        anything that comes from users.
        """
        actors = object.__new__(cls)
        given = (cylinder_xy, cylinder_base_z, cylinder_height, cylinder_radius, box_center, box_half_extents, box_yaw)
        for name, value in zip(_FIELDS, given):
            object.__setattr__(actors, name, _EMPTY[name] if value is None else value)
        return actors

    @property
    def cylinder_count(self) -> int:
        return len(self.cylinder_xy)

    @property
    def box_count(self) -> int:
        return len(self.box_center)

    def __len__(self) -> int:
        return self.cylinder_count + self.box_count

    @classmethod
    def from_cylinders(cls, xy, base_z, height=HUMAN_HEIGHT_M, radius=HUMAN_RADIUS_M) -> "ActorSet":
        """Cylinders only; ``base_z``, ``height`` and ``radius`` may be scalars (shared).

        ``xy`` : (n, 2) meters; the rest (n,) or scalar, meters.
        """
        xy = checked_array(xy, "cylinder xy", (-1, 2))
        n = len(xy)
        return cls(
            cylinder_xy=xy,
            cylinder_base_z=_broadcast(base_z, "cylinder base_z", n),
            cylinder_height=_broadcast(height, "cylinder height", n),
            cylinder_radius=_broadcast(radius, "cylinder radius", n),
        )

    @classmethod
    def from_boxes(cls, center, half_extents, yaw=0.0) -> "ActorSet":
        """Boxes only. ``center`` (k, 3), ``half_extents`` (k, 3) or (3,), ``yaw`` (k,) or scalar."""
        center = checked_array(center, "box center", (-1, 3))
        k = len(center)
        half = np.asarray(half_extents, dtype=np.float64)
        if half.shape == (3,):
            half = np.broadcast_to(half, (k, 3))
        return cls(box_center=center, box_half_extents=half, box_yaw=_broadcast(yaw, "box yaw", k))

    @classmethod
    def from_humans(cls, xy, base_z, height=HUMAN_HEIGHT_M, radius=HUMAN_RADIUS_M) -> "ActorSet":
        """Standing people as legs + torso + head cylinders (3 per person, :data:`HUMAN_PARTS`).

        ``xy`` : (n, 2) meters; ``base_z`` (floor under each person), ``height`` and
        ``radius`` (the shoulder half-width envelope): (n,) or scalar, meters.
        """
        xy = checked_array(xy, "human xy", (-1, 2))
        n = len(xy)
        base = _broadcast(base_z, "human base_z", n)
        tall = _broadcast(height, "human height", n)
        wide = _broadcast(radius, "human radius", n)
        parts = np.asarray(HUMAN_PARTS)  # (3, 3)
        return cls(
            cylinder_xy=np.repeat(xy, len(parts), axis=0),
            cylinder_base_z=(base[:, None] + tall[:, None] * parts[None, :, 0]).ravel(),
            cylinder_height=(tall[:, None] * (parts[None, :, 1] - parts[None, :, 0])).ravel(),
            cylinder_radius=(wide[:, None] * parts[None, :, 2]).ravel(),
        )

    def merged(self, other: "ActorSet") -> "ActorSet":
        """One set holding the actors of both."""
        if not isinstance(other, ActorSet):
            raise _input_error(f"can merge only an ActorSet, got {type(other).__name__}")
        return ActorSet(*(np.concatenate([getattr(self, f), getattr(other, f)]) for f in _FIELDS))

    @cached_property
    def z_low(self) -> np.ndarray:
        """(len(self),) float64: bottom of each actor, meters (cylinders first, then boxes)."""
        return np.concatenate([self.cylinder_base_z, self.box_center[:, 2] - self.box_half_extents[:, 2]])

    @cached_property
    def z_high(self) -> np.ndarray:
        """(len(self),) float64: top of each actor, meters (cylinders first, then boxes)."""
        return np.concatenate(
            [
                self.cylinder_base_z + self.cylinder_height,
                self.box_center[:, 2] + self.box_half_extents[:, 2],
            ]
        )

    def bounding_corners(self, heading: float = 0.0) -> np.ndarray:
        """(len(self), 8, 3) float64: corners of a box enclosing each actor (cylinders first).

        A cylinder's enclosing square is turned to ``heading`` (radians about +z; the
        camera yaw gives the narrowest screen rectangle); a box's corners are its own.
        """
        center = np.concatenate(
            [np.c_[self.cylinder_xy, self.cylinder_base_z + 0.5 * self.cylinder_height], self.box_center]
        )
        half = np.concatenate(
            [
                np.c_[self.cylinder_radius, self.cylinder_radius, 0.5 * self.cylinder_height],
                self.box_half_extents,
            ]
        )
        yaw = np.concatenate([np.full(self.cylinder_count, float(heading)), self.box_yaw])
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
        local = signs[None] * half[:, None, :]  # (n, 8, 3)
        c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        corners = np.empty_like(local)
        corners[:, :, 0] = center[:, :1] + c * local[:, :, 0] - s * local[:, :, 1]
        corners[:, :, 1] = center[:, 1:2] + s * local[:, :, 0] + c * local[:, :, 1]
        corners[:, :, 2] = center[:, 2:] + local[:, :, 2]
        return corners


_FIELDS = (
    "cylinder_xy",
    "cylinder_base_z",
    "cylinder_height",
    "cylinder_radius",
    "box_center",
    "box_half_extents",
    "box_yaw",
)
#: Read-only empty arrays for the fields an ``ActorSet.unchecked`` call leaves out.
_EMPTY = {name: np.zeros(shape) for name, shape in zip(_FIELDS, ((0, 2), (0,), (0,), (0,), (0, 3), (0, 3), (0,)))}
for _array in _EMPTY.values():
    _array.flags.writeable = False


# --------------------------------------------------------------------------- kernels
# Rays are ``eye + t * d`` with d's forward component 1, so t is the z-depth. Every
# kernel writes min(depth, nearest actor entry) into a float32 depth image in place.


#: Box edges as corner index pairs (corners ordered as in ActorSet.bounding_corners).
_EDGES = np.array([(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1])
#: Near plane for the screen rectangles, meters; hits closer than this may be missed.
NEAR_M = 1e-4


def _screen_rectangles(actors, heading, eye, forward, right, up, focal, height, width, max_depth):
    """Pixel rectangle [r0, r1) x [c0, c1) covering each actor's bounding box, and a keep mask.

    The box is clipped to the near plane (corners in front plus the points where its
    edges cross the plane), so actors beside or behind the camera get small or empty
    rectangles. Actors entirely behind the camera or beyond ``max_depth`` are dropped.
    """
    corners = actors.bounding_corners(heading) - eye  # (n, 8, 3)
    z = corners @ forward  # (n, 8) distance along the optical axis
    za, zb = z[:, _EDGES[:, 0]], z[:, _EDGES[:, 1]]  # (n, 12)
    crossing = (za - NEAR_M) * (zb - NEAR_M) < 0
    frac = np.where(crossing, (NEAR_M - za) / np.where(crossing, zb - za, 1.0), 0.0)
    pa, pb = corners[:, _EDGES[:, 0]], corners[:, _EDGES[:, 1]]
    cut = pa + frac[..., None] * (pb - pa)  # (n, 12, 3) points on the near plane
    points = np.concatenate([corners, cut], axis=1)  # (n, 20, 3)
    valid = np.concatenate([z >= NEAR_M, crossing], axis=1)
    depth = np.maximum(points @ forward, NEAR_M)
    u = (points @ right) / depth * focal + width / 2.0 - 0.5  # column coordinate
    v = height / 2.0 - 0.5 - (points @ up) / depth * focal  # row coordinate
    big = 1e9
    c0 = np.floor(np.where(valid, u, big).min(axis=1))
    c1 = np.ceil(np.where(valid, u, -big).max(axis=1)) + 1
    r0 = np.floor(np.where(valid, v, big).min(axis=1))
    r1 = np.ceil(np.where(valid, v, -big).max(axis=1)) + 1
    keep = valid.any(axis=1) & (z.min(axis=1) < max_depth)
    clip = lambda x, n: np.clip(x, 0, n).astype(np.int64)  # noqa: E731
    return clip(r0, height), clip(r1, height), clip(c0, width), clip(c1, width), keep


def _slab(q, d, half):
    """Entry and exit of the 1-D ray q + t d in the slab |x| <= half."""
    inv = 1.0 / np.where(np.abs(d) < _TINY, _TINY, d)
    ta = (-half - q) * inv
    tb = (half - q) * inv
    return np.minimum(ta, tb), np.maximum(ta, tb)


def _box_axes(actors: ActorSet, eye, forward, right, up):
    """Per box (k,) and each of its horizontal axes e: the camera offset along e, the
    components of ``forward``, ``right`` and ``up`` along e, and the half size along e."""
    px = eye[0] - actors.box_center[:, 0]
    py = eye[1] - actors.box_center[:, 1]
    for axis in (0, 1):
        angle = actors.box_yaw + 0.5 * math.pi * axis
        ex, ey = np.cos(angle), np.sin(angle)
        yield (
            px * ex + py * ey,
            forward[0] * ex + forward[1] * ey,
            right[0] * ex + right[1] * ey,
            up[0] * ex + up[1] * ey,
            actors.box_half_extents[:, axis],
        )


def _flat_view(depth: np.ndarray) -> np.ndarray:
    """``depth`` (H, W) float32 as a flat view with numpy's own float32 dtype instance.

    Arrays from open3d's ``Tensor.numpy()`` carry an equivalent but distinct float32 dtype
    object, and ``np.minimum.at`` falls off its fast path for those (~17x slower).
    """
    return depth.reshape(-1).view(np.float32)


def composite_level(depth, actors: ActorSet, eye, forward, right, x_cols, y_rows, inv_y_rows=None) -> None:
    """Level-camera fast path: nearest actor z-depth into ``depth`` in place.

    With pitch 0 every ray of image column j has the same horizontal direction
    ``h_j = forward + x_cols[j] * right``, so the prism interval [t0, t1] is solved once
    per (actor, column). Cylinders outside the horizontal view wedge are culled first;
    the rows each (actor, column) pair can hit follow from [t0, t1] and the actor's slab
    (:func:`_candidate_rows`), and only those pixels get the exact vertical-slab test.
    The arrays are small (hundreds of pairs, a few thousand pixels for 6 pedestrians at
    128 x 128), so the cost is the number of numpy calls, which is what is kept low.

    Parameters
    ----------
    depth : (H, W) float32
        Scene z-depth in meters (inf = no hit), updated in place.
    actors : ActorSet
    eye : (3,) float64
        Camera position, meters, world frame.
    forward, right : (3,) float64
        Camera axes in the world; both horizontal (pitch 0).
    x_cols : (W,) float64
        Image-plane x of each column at unit forward distance.
    y_rows : (H,) float64
        Image-plane y (up) of each row at unit forward distance, evenly spaced and
        decreasing down the image (row 0 at the top), as a pinhole camera gives.
    inv_y_rows : (H,) float64 or None
        ``1 / y_rows`` (a zero row replaced by a tiny slope), precomputed by a caller
        that draws many frames; None computes it.
    """
    if len(actors) == 0:
        return
    height, width = depth.shape
    cols, t0, t1, lows, highs = [], [], [], [], []  # per actor kind, per (actor, column) pair
    if actors.cylinder_count:
        qx = eye[0] - actors.cylinder_xy[:, 0]
        qy = eye[1] - actors.cylinder_xy[:, 1]
        radius = actors.cylinder_radius
        along = qx * forward[0] + qy * forward[1]  # minus the axis' distance ahead of the camera
        across = qx * right[0] + qy * right[1]
        # cull: a column ray can reach the disc only if the disc meets the horizontal view
        # wedge |right offset| <= x_edge * ahead (edge-line distance <= radius); most frames
        # see few pedestrians or none, and this costs a few small-array calls
        x_edge = max(abs(x_cols[0]), abs(x_cols[-1]))
        seen = np.flatnonzero(np.abs(across) + x_edge * along <= radius * math.sqrt(1.0 + x_edge * x_edge))
        if len(seen):
            qx, qy, radius, along, across = qx[seen], qy[seen], radius[seen], along[seen], across[seen]
            c = qx * qx + qy * qy - radius * radius
            # |q + t h_j|^2 = r^2 with |h_j|^2 = 1 + x_j^2 (forward and right orthonormal)
            b = along[:, None] + across[:, None] * x_cols
            a = 1.0 + x_cols * x_cols
            disc = b * b - a * c[:, None]
            hit = np.flatnonzero((disc >= 0) & ((b < 0) | (c[:, None] < 0)))  # real roots and exit t1 > 0
            k, j = hit // width, hit % width
            bk, root, ak = b.ravel()[hit], np.sqrt(disc.ravel()[hit]), a[j]
            k = seen[k]
            cols.append(j)
            t0.append((-bk - root) / ak)
            t1.append((-bk + root) / ak)
            low = actors.cylinder_base_z[k] - eye[2]  # slab relative to the camera, meters
            lows.append(low)
            highs.append(low + actors.cylinder_height[k])
    if actors.box_count:
        bt0, bt1 = np.full((actors.box_count, width), -np.inf), np.full((actors.box_count, width), np.inf)
        for q, along_f, along_r, _, half in _box_axes(actors, eye, forward, right, _Z_AXIS):
            lo, hi = _slab(q[:, None], along_f[:, None] + x_cols * along_r[:, None], half[:, None])
            np.maximum(bt0, lo, out=bt0)
            np.minimum(bt1, hi, out=bt1)
        k, j = np.nonzero((bt1 > _EPS_T) & (bt0 <= bt1))
        cols.append(j)
        t0.append(bt0[k, j])
        t1.append(bt1[k, j])
        center, half = actors.box_center[k, 2] - eye[2], actors.box_half_extents[k, 2]
        lows.append(center - half)
        highs.append(center + half)
    if not cols:
        return
    if len(cols) == 1:
        cols, t0, t1, low, high = cols[0], t0[0], t1[0], lows[0], highs[0]
    else:
        cols, t0, t1 = np.concatenate(cols), np.concatenate(t0), np.concatenate(t1)
        low, high = np.concatenate(lows), np.concatenate(highs)
    # (K,) per (actor, column) pair: t1 > 0 (its rays leave the prism ahead), slab [low, high]
    pair, row = _candidate_rows(t0, t1, low, high, y_rows)
    if len(pair) == 0:
        return
    # the exact test on those pixels only: the ray height above the camera at t is t * y
    if inv_y_rows is None:
        inv_y_rows = inverse_slopes(y_rows)
    inv_y = inv_y_rows[row]
    sa = low[pair] * inv_y
    sb = high[pair] * inv_y
    enter = np.maximum(np.minimum(sa, sb), t0[pair])
    leave = np.minimum(np.maximum(sa, sb), t1[pair])
    t = np.where((enter <= leave) & (enter > _EPS_T), enter, np.inf).astype(np.float32)
    np.minimum.at(_flat_view(depth), row * width + cols[pair], t)


def inverse_slopes(y_rows) -> np.ndarray:
    """``1 / y_rows`` with an exactly level row (y = 0) given a tiny slope instead."""
    return 1.0 / np.where(y_rows == 0.0, _TINY, y_rows)


def _candidate_rows(t0, t1, low, high, y_rows):
    """(pair, row) index arrays of the pixels the (actor, column) pairs may hit.

    Pair k's rays are inside its actor's prism for t in [t0_k, t1_k] (t1_k > 0) and
    inside its slab where t * y is in [low_k, high_k] (meters, relative to the camera
    height). A row of slope y can hit only if some t in [max(t0, eps), t1] has
    t * y in [low, high], i.e. y in [min(low / t), max(high / t)]; the rows in that
    range, widened by one on each side against rounding, are the candidates: typically
    a few percent of the pairs x rows grid, which matters when the kernel runs with
    cold caches right after a ray cast. ``y_rows`` must be evenly spaced, decreasing.
    """
    height = len(y_rows)
    first = np.maximum(t0, _EPS_T)
    y_min = low / np.where(low >= 0, t1, first)
    y_max = high / np.where(high >= 0, first, t1)
    step = (y_rows[0] - y_rows[-1]) / max(height - 1, 1)  # y_rows[r] = y_rows[0] - r * step
    top = y_rows[0] / step
    start = np.maximum(np.floor(top - y_max / step), 0.0).astype(np.intp)  # one row above
    stop = np.minimum(np.floor(top - y_min / step) + 2.0, height).astype(np.intp)  # one below, exclusive
    count = np.maximum(stop - start, 0)
    pair = np.repeat(np.arange(len(count)), count)
    return pair, np.arange(len(pair)) + (start - np.cumsum(count) + count)[pair]


def composite_general(
    depth, actors: ActorSet, eye, forward, right, up, x_cols, y_rows, focal: float, max_depth: float
) -> None:
    """Any-pitch path: full per-ray solve over each actor's screen rectangle, in place.

    Each actor's bounding box is clipped to the near plane and projected; the rays in
    the projected rectangles are gathered for all actors at once and intersected
    analytically. Arguments as in :func:`composite_level`, plus ``up`` (3,),
    ``focal`` (focal length, pixels) and ``max_depth`` (meters; actors whose nearest
    corner is beyond it are skipped, they cannot change the clipped image).

    The ray of pixel (x, y) is ``d = forward + x right + y up``; its horizontal part is
    linear in (x, y), so each actor needs only the dot products of its offset from the
    camera with the three axes, and the vertical slab only ``1 / d_z`` per row.
    """
    if len(actors) == 0:
        return
    height, width = depth.shape
    heading = math.atan2(forward[1], forward[0]) if abs(forward[2]) < 1.0 else 0.0
    r0, r1, c0, c1, keep = _screen_rectangles(actors, heading, eye, forward, right, up, focal, height, width, max_depth)
    w = np.where(keep, np.maximum(c1 - c0, 0), 0)
    h = np.where(keep, np.maximum(r1 - r0, 0), 0)
    area = w * h
    total = int(area.sum())
    if total == 0:
        return
    ids = np.repeat(np.arange(len(actors)), area)  # cylinders' rays first, then boxes'
    offset = np.arange(total) - np.repeat(np.cumsum(area) - area, area)
    wi = w[ids]
    rows = r0[ids] + offset // wi
    cols = c0[ids] + offset % wi
    xs, ys = x_cols[cols], y_rows[rows]
    split = int(area[: actors.cylinder_count].sum())
    t0 = np.empty(total)
    t1 = np.empty(total)
    if split:
        k, x, y = ids[:split], xs[:split], ys[:split]
        qx = eye[0] - actors.cylinder_xy[:, 0]
        qy = eye[1] - actors.cylinder_xy[:, 1]
        # |q + t d_xy|^2 = r^2 with d_xy = F + x R + y U; F, U along the heading, R across
        flat = math.hypot(forward[0], forward[1])  # |F| = cos(pitch) > 0
        rise = (up[0] * forward[0] + up[1] * forward[1]) / flat  # U along the heading
        b = (
            (qx * forward[0] + qy * forward[1])[k]
            + x * (qx * right[0] + qy * right[1])[k]
            + y * (qx * up[0] + qy * up[1])[k]
        )
        along = flat + y * rise
        a = np.maximum(along * along + x * x, _TINY)
        disc = b * b - a * (qx * qx + qy * qy - actors.cylinder_radius**2)[k]
        root = np.sqrt(np.maximum(disc, 0.0))
        miss = disc < 0
        t0[:split] = np.where(miss, np.inf, (-b - root) / a)
        t1[:split] = np.where(miss, -np.inf, (-b + root) / a)
    if split < total:
        k, x, y = ids[split:] - actors.cylinder_count, xs[split:], ys[split:]
        enter, leave = np.full(total - split, -np.inf), np.full(total - split, np.inf)
        for q, along_f, along_r, along_u, half in _box_axes(actors, eye, forward, right, up):
            lo, hi = _slab(q[k], along_f[k] + x * along_r[k] + y * along_u[k], half[k])
            np.maximum(enter, lo, out=enter)
            np.minimum(leave, hi, out=leave)
        t0[split:], t1[split:] = enter, leave
    dz = forward[2] + y_rows * up[2]  # right is horizontal
    inv_dz = (1.0 / np.where(np.abs(dz) < _TINY, _TINY, dz))[rows]
    sa = (actors.z_low - eye[2])[ids] * inv_dz
    sb = (actors.z_high - eye[2])[ids] * inv_dz
    np.maximum(t0, np.minimum(sa, sb), out=t0)  # entry
    np.minimum(t1, np.maximum(sa, sb), out=t1)  # exit
    t = np.where((t0 <= t1) & (t0 > _EPS_T), t0, np.inf).astype(np.float32)
    np.minimum.at(_flat_view(depth), rows * width + cols, t)
