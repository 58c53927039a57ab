"""InteractiveNav's movable objects (iGibson 2021): the catalog, the settings and what the depth camera
draws of them; their placement along the shortest path is :mod:`policies.envs.placement`.

World frame: right-handed, z up, meters, kilograms, radians. The physics that pushes the objects is
:mod:`policies.envs.push_world`; the disturbance metrics are :class:`policies.envs.tasks.InteractiveNavTask`'s.

Catalog (:data:`CATALOG`)
-------------------------
Small household objects as simple solids with the sizes and masses of YCB objects (Calli et al.
2015, the object set the paper's InteractiveNav used), rounded: boxes (extents x, y, z) and upright
cylinders (diameter, height). Simple shapes keep the collision cheap and the depth camera draws
them exactly (:class:`scenekit.render.actors.ActorSet` boxes and cylinders).

=====================  ========  =========================  =======
name                   shape     size, m                    mass kg
=====================  ========  =========================  =======
``master_chef_can``    cylinder  0.102 dia x 0.139          0.414
``cracker_box``        box       0.160 x 0.060 x 0.210      0.411
``sugar_box``          box       0.089 x 0.038 x 0.175      0.514
``tomato_soup_can``    cylinder  0.066 dia x 0.101          0.349
``mustard_bottle``     box       0.085 x 0.050 x 0.175      0.603
``tuna_fish_can``      cylinder  0.085 dia x 0.033          0.171
``pudding_box``        box       0.110 x 0.089 x 0.035      0.187
``gelatin_box``        box       0.085 x 0.073 x 0.028      0.097
``potted_meat_can``    box       0.097 x 0.050 x 0.082      0.370
``bleach_cleanser``    box       0.098 x 0.065 x 0.250      1.131
``bowl``               cylinder  0.159 dia x 0.053          0.147
``mug``                cylinder  0.080 dia x 0.082          0.118
``wood_block``         box       0.085 x 0.085 x 0.200      0.729
=====================  ========  =========================  =======

These are :data:`CLUTTER`, the default draw. :data:`HEAVY` adds objects the challenge's robot cannot
push (its wheels push with at most about 53 N, ``policies.envs.dynamic_robot``; these need 70-120 N
against the floor's 0.4 friction), for the challenge's mix of light and heavy obstacles
(:data:`CHALLENGE_OBJECTS`, ``InteractiveSettings.challenge()``):

=====================  ========  =========================  =======
``paint_bucket``       cylinder  0.300 dia x 0.360          25.0
``water_pack``         box       0.400 x 0.270 x 0.300      18.0
``book_crate``         box       0.450 x 0.330 x 0.300      30.0
=====================  ========  =========================  =======

Placement
---------
The objects of an episode, along its shortest path (``InteractiveSettings.placement``, ``spacing``,
``jitter``, ``max_tries``, ``clearance``): :mod:`policies.envs.placement`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from scenekit.render.actors import ActorSet
from scenekit.settings import check_int, check_real, checked_keys

__all__ = [
    "InteractiveError",
    "ObjectKind",
    "CATALOG",
    "CLUTTER",
    "HEAVY",
    "CHALLENGE_OBJECTS",
    "PLACEMENTS",
    "InteractiveSettings",
    "object_actors",
    "in_view",
]


class InteractiveError(ValueError):
    """Bad InteractiveNav settings or placement input; the message names the value and the valid choices."""


class ObjectKind(NamedTuple):
    """One catalog entry.

    Attributes
    ----------
    name : str
    shape : str
        "box" or "cylinder" (upright: axis along the body's z).
    half_extents : (3,) tuple of float
        Half sizes along the body axes, meters; a cylinder's are (radius, radius, half height).
    mass : float
        Kilograms.
    """

    name: str
    shape: str
    half_extents: tuple
    mass: float

    @property
    def footprint(self) -> float:
        """Radius of the smallest circle about the center holding the upright object's footprint, meters."""
        hx, hy, _ = self.half_extents
        return hx if self.shape == "cylinder" else math.hypot(hx, hy)

    @property
    def reach(self) -> float:
        """Radius of its bounding sphere, meters: the farthest it reaches from its center in any pose."""
        hx, hy, hz = self.half_extents
        return math.hypot(hx, hz) if self.shape == "cylinder" else math.sqrt(hx * hx + hy * hy + hz * hz)


def _box(name, x, y, z, mass):
    return ObjectKind(name, "box", (x / 2, y / 2, z / 2), mass)


def _cylinder(name, diameter, height, mass):
    return ObjectKind(name, "cylinder", (diameter / 2, diameter / 2, height / 2), mass)


#: The YCB-like objects (module docstring), by name.
CATALOG = {
    kind.name: kind
    for kind in (
        _cylinder("master_chef_can", 0.102, 0.139, 0.414),
        _box("cracker_box", 0.160, 0.060, 0.210, 0.411),
        _box("sugar_box", 0.089, 0.038, 0.175, 0.514),
        _cylinder("tomato_soup_can", 0.066, 0.101, 0.349),
        _box("mustard_bottle", 0.085, 0.050, 0.175, 0.603),
        _cylinder("tuna_fish_can", 0.085, 0.033, 0.171),
        _box("pudding_box", 0.110, 0.089, 0.035, 0.187),
        _box("gelatin_box", 0.085, 0.073, 0.028, 0.097),
        _box("potted_meat_can", 0.097, 0.050, 0.082, 0.370),
        _box("bleach_cleanser", 0.098, 0.065, 0.250, 1.131),
        _cylinder("bowl", 0.159, 0.053, 0.147),
        _cylinder("mug", 0.080, 0.082, 0.118),
        _box("wood_block", 0.085, 0.085, 0.200, 0.729),
        _cylinder("paint_bucket", 0.300, 0.360, 25.0),
        _box("water_pack", 0.400, 0.270, 0.300, 18.0),
        _box("book_crate", 0.450, 0.330, 0.300, 30.0),
    )
}
#: The heavy objects (module docstring): the challenge's robot cannot push them.
HEAVY = ("paint_bucket", "water_pack", "book_crate")
#: The YCB-like clutter, light enough to push: the default draw.
CLUTTER = tuple(name for name in CATALOG if name not in HEAVY)
#: The challenge's mix (``InteractiveSettings.challenge()``): the clutter and the heavy objects.
CHALLENGE_OBJECTS = CLUTTER + HEAVY
#: ``InteractiveSettings.placement`` values (:mod:`policies.envs.placement`).
PLACEMENTS = ("filter", "retry")


@dataclass(frozen=True)
class InteractiveSettings:
    """Placement and physics of InteractiveNav's objects (``NavEnvConfig.interactive``).

    Attributes
    ----------
    spacing : float
        One object per ``spacing`` of geodesic, placed every ``spacing`` along the shortest path,
        meters, (0, 10]; 0.5 (iGibson, the paper).
    jitter : float
        Each object's offset from its path point, uniform in [-jitter, jitter] in x and in y,
        meters, [0, 5]; 0.5 (iGibson).
    objects : tuple of str
        Catalog names drawn from (uniformly, with replacement); default :data:`CLUTTER`.
    placement : str
        "filter" (one try per candidate) or "retry" (iGibson's retries), :mod:`policies.envs.placement`;
        "filter".
    max_tries : int
        Tries per object with ``placement="retry"``, 1..10000; 100 (iGibson).
    clearance : float
        Smallest gap between footprints at placement (objects, the agent's start), meters, [0, 1]; 0.01.
    substeps : int
        Physics steps per control step (``step_seconds / substeps`` each), 1..100; 6 (60 Hz at 10 Hz
        control; 4 or fewer let pushed cans wobble).
    solver_iterations : int
        pybullet constraint solver iterations per physics step, 1..200; 10.
    traction : float
        The most the agent pushes with, as a fraction of its weight (the wheels' friction), (0, 10];
        0.7 (rubber on a hard floor).
    floor_friction, object_friction, agent_friction : float
        Coulomb friction coefficients, [0, 10]; pybullet multiplies the two of a contact: floor 0.5
        (pybullet's default), objects 0.8 (iGibson's clutter objects), agent 0.5 -> object on floor
        0.4, agent on object 0.4.
    freeze_at_rest : bool
        The physics is not stepped while every object rests (none moved 0.1 mm in the last control
        step) and none is within reach of the agent's motion; True. False steps it every control
        step (slower; resting objects then creep by micrometers). pybullet's own deactivation
        (sleeping) stays off: sleeping bodies made an episode's physics depend, in the last digits,
        on the episodes before it.
    """

    spacing: float = 0.5
    jitter: float = 0.5
    objects: tuple = CLUTTER
    clearance: float = 0.01
    substeps: int = 6
    solver_iterations: int = 10
    traction: float = 0.7
    floor_friction: float = 0.5
    object_friction: float = 0.8
    agent_friction: float = 0.5
    freeze_at_rest: bool = True
    placement: str = "filter"
    max_tries: int = 100

    def __post_init__(self):
        for name, low, high, low_open in (
            ("spacing", 0.0, 10.0, True),
            ("jitter", 0.0, 5.0, False),
            ("clearance", 0.0, 1.0, False),
            ("traction", 0.0, 10.0, True),
            ("floor_friction", 0.0, 10.0, False),
            ("object_friction", 0.0, 10.0, False),
            ("agent_friction", 0.0, 10.0, False),
        ):
            value = check_real(
                "InteractiveSettings", name, getattr(self, name), low, high, InteractiveError, low_open=low_open
            )
            object.__setattr__(self, name, value)
        for name, low, high in (("substeps", 1, 100), ("solver_iterations", 1, 200), ("max_tries", 1, 10_000)):
            check_int("InteractiveSettings", name, getattr(self, name), low, high, InteractiveError)
        if self.placement not in PLACEMENTS:
            raise InteractiveError(
                f"InteractiveSettings.placement must be one of {', '.join(PLACEMENTS)}; got {self.placement!r}"
            )
        if isinstance(self.objects, str) or not isinstance(self.objects, (tuple, list)) or not self.objects:
            raise InteractiveError(
                f"InteractiveSettings.objects must be a non-empty list of catalog names, "
                f"got {self.objects!r}; valid: {', '.join(CATALOG)}"
            )
        unknown = [name for name in self.objects if name not in CATALOG]
        if unknown:
            raise InteractiveError(
                f"InteractiveSettings.objects: unknown objects {unknown}; valid: {', '.join(CATALOG)}"
            )
        object.__setattr__(self, "objects", tuple(self.objects))
        if not isinstance(self.freeze_at_rest, bool):
            raise InteractiveError(
                f"InteractiveSettings.freeze_at_rest must be True or False, got {self.freeze_at_rest!r}"
            )

    @classmethod
    def challenge(cls, **changes) -> "InteractiveSettings":
        """The iGibson 2021 challenge's objects: iGibson's placement retries and light and heavy objects."""
        return cls(**{"placement": "retry", "objects": CHALLENGE_OBJECTS, **changes})

    @classmethod
    def from_dict(cls, values: dict) -> "InteractiveSettings":
        """Settings from a mapping (YAML); unknown keys raise, listing the valid ones."""
        values = checked_keys(values, cls, InteractiveError)
        if isinstance(values.get("objects"), list):
            values["objects"] = tuple(values["objects"])
        return cls(**values)


def object_actors(cylinder, half_extents, position, quaternion, floor_z) -> ActorSet:
    """What the depth camera draws of the objects at their current poses (:func:`drawing`'s actors)."""
    return drawing(cylinder, half_extents, position, quaternion, floor_z)[0]


def drawing(cylinder, half_extents, position, quaternion, floor_z) -> tuple[ActorSet, np.ndarray]:
    """What the depth camera draws of the objects at their current poses, and (k,) int64: which object
    each actor is (the set's cylinders first, then its boxes, as in :class:`~scenekit.render.actors.ActorSet`).

    Upright objects are drawn exactly: a box as a box (its yaw), a cylinder as a cylinder. A tipped
    object is drawn as the upright box bounding it (a cylinder's about its axis's horizontal
    direction, a box's about its most horizontal axis), so a toppled can still occludes.

    Parameters
    ----------
    cylinder : (k,) bool
        Which objects are cylinders (else boxes).
    half_extents : (k, 3) float64
        Half sizes along the body axes, meters (cylinders: radius, radius, half height).
    position : (k, 3) float64
        Body centers in the flat physics world (floor at z = 0), meters.
    quaternion : (k, 4) float64
        Body orientations (x, y, z, w).
    floor_z : (k,) float64
        Floor height of the scene under each object, meters (added to the physics z).
    """
    q = np.asarray(quaternion, dtype=np.float64)
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    k = len(q)
    rotation = np.empty((k, 3, 3))  # columns: the body axes in the world
    rotation[:, 0, 0] = 1 - 2 * (y * y + z * z)
    rotation[:, 0, 1] = 2 * (x * y - z * w)
    rotation[:, 0, 2] = 2 * (x * z + y * w)
    rotation[:, 1, 0] = 2 * (x * y + z * w)
    rotation[:, 1, 1] = 1 - 2 * (x * x + z * z)
    rotation[:, 1, 2] = 2 * (y * z - x * w)
    rotation[:, 2, 0] = 2 * (x * z - y * w)
    rotation[:, 2, 1] = 2 * (y * z + x * w)
    rotation[:, 2, 2] = 1 - 2 * (x * x + y * y)
    half = np.asarray(half_extents, dtype=np.float64)
    cylinder = np.asarray(cylinder, dtype=bool)
    upright = np.abs(rotation[:, 2, 2]) > math.cos(math.radians(2.0))
    as_cylinder = cylinder & upright
    # the drawing box's yaw: along the most horizontal body axis (a cylinder's own axis when tipped)
    flat = np.hypot(rotation[:, 0, :], rotation[:, 1, :])  # (k, 3) horizontal length of each body axis
    axis = np.where(flat[:, 0] >= flat[:, 1], 0, 1)
    axis = np.where(cylinder & ~upright, 2, axis)
    rows = np.arange(k)
    yaw = np.arctan2(rotation[rows, 1, axis], rotation[rows, 0, axis])
    cos, sin = np.cos(yaw), np.sin(yaw)
    frame = np.zeros((k, 3, 3))  # rows: the drawing box's axes u, v and the world's z
    frame[:, 0, 0], frame[:, 0, 1], frame[:, 1, 0], frame[:, 1, 1], frame[:, 2, 2] = cos, sin, -sin, cos, 1.0
    along = np.abs(frame @ rotation)  # (k, 3, 3): |frame axis a . body axis j|
    extent = (along @ half[:, :, None])[:, :, 0]  # a box's half extent along u, v, z
    tilt = along[:, :, 2]  # a cylinder's: half height |d . axis| + radius sqrt(1 - (d . axis)^2)
    round_extent = half[:, 2:3] * tilt + half[:, 0:1] * np.sqrt(np.maximum(1.0 - tilt * tilt, 0.0))
    extent = np.where(cylinder[:, None], round_extent, extent)
    center = np.array(position, dtype=np.float64)
    center[:, 2] += np.asarray(floor_z, dtype=np.float64)
    boxes = ~as_cylinder
    rise = extent[as_cylinder, 2]
    actors = ActorSet(
        cylinder_xy=center[as_cylinder, :2],
        cylinder_base_z=center[as_cylinder, 2] - rise,
        cylinder_height=2.0 * rise,
        cylinder_radius=half[as_cylinder, 0],
        box_center=center[boxes],
        box_half_extents=np.maximum(extent[boxes], 1e-6),
        box_yaw=yaw[boxes],
    )
    return actors, np.concatenate([np.flatnonzero(as_cylinder), np.flatnonzero(boxes)])


def in_view(center, radius, position, yaw: float, settings) -> np.ndarray:
    """(k,) bool: which spheres may show in the depth camera's image (the others cannot change it).

    A sphere is out when it lies wholly behind one of the view frustum's four side planes, behind
    the camera, or beyond ``max_depth`` along the optical axis (the image clips there).

    Parameters
    ----------
    center : (k, 3) float64, meters, world frame; radius : (k,) float64, meters.
    position : (3,) float64, the agent's floor point, meters; yaw : radians.
    settings : scenekit.render.depth.DepthSensorSettings (camera height, pitch, field of view, size).
    """
    pitch = math.radians(settings.pitch_deg)
    cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    forward = np.array([cy * cp, sy * cp, sp])
    right = np.array([sy, -cy, 0.0])
    up = np.array([-cy * sp, -sy * sp, cp])
    half_x = math.tan(math.radians(settings.hfov_deg) / 2.0)
    half_y = half_x * settings.height / settings.width
    offset = np.asarray(center, dtype=np.float64) - np.array(
        [position[0], position[1], position[2] + settings.sensor_height]
    )
    r = np.asarray(radius, dtype=np.float64)
    # inward normals of the far plane (negated forward), the near one and the four side planes through
    # the eye at slopes half_x, half_y, each scaled to unit length
    scale_x, scale_y = math.sqrt(1.0 + half_x * half_x), math.sqrt(1.0 + half_y * half_y)
    normals = np.stack(
        [
            -forward,
            forward,
            (half_x * forward - right) / scale_x,
            (half_x * forward + right) / scale_x,
            (half_y * forward - up) / scale_y,
            (half_y * forward + up) / scale_y,
        ],
        axis=1,
    )  # (3, 6)
    limits = np.array([-settings.max_depth, 0.0, 0.0, 0.0, 0.0, 0.0])
    return ((offset @ normals) - limits > -r[:, None]).all(axis=1)
