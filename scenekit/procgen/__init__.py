"""scenekit.procgen: procedural apartments ("scan" and "cad" styles) and the dataset cards that name them.

World frame: z up, meters. Seeded by ``numpy.random.default_rng(seed)`` only; scene ``i`` of a
dataset uses ``scenekit.seeding.procgen_scene_seed(seed, i)``. Modules:

- :mod:`~scenekit.procgen.generator` - :func:`generate_apartment`, :func:`generate_dataset`,
  :class:`ApartmentSettings`, the style presets, :class:`ProcgenError`.
- :mod:`~scenekit.procgen.floorplan` - rooms, walls and doors (:class:`FloorPlan`, :class:`FloorPlanError`).
- :mod:`~scenekit.procgen.furnish` - furniture and clutter that keep every door reachable.
- :mod:`~scenekit.procgen.apartment_mesh`, :mod:`~scenekit.procgen.tessellate` - layout -> triangle mesh.
- :mod:`~scenekit.procgen.dataset_card` - YAML dataset cards (:class:`DatasetCard`, :func:`load_card`).
"""

from scenekit.procgen.dataset_card import (
    CARDS_DIR,
    DatasetCard,
    DatasetCardError,
    DatasetSplit,
    Recipe,
    card_from_dict,
    load_card,
    partition,
)
from scenekit.procgen.floorplan import FloorPlan, FloorPlanError, plan_floor
from scenekit.procgen.generator import (
    GENERATOR_VERSION,
    MANIFEST_NAME,
    STYLE_PRESETS,
    STYLES,
    ApartmentSettings,
    ProcgenError,
    apartment_settings,
    check_style,
    generate_apartment,
    generate_dataset,
    layout_apartment,
    scene_id,
    write_scene,
)

__all__ = [
    "ApartmentSettings",
    "GENERATOR_VERSION",
    "MANIFEST_NAME",
    "ProcgenError",
    "STYLES",
    "STYLE_PRESETS",
    "apartment_settings",
    "check_style",
    "generate_apartment",
    "generate_dataset",
    "layout_apartment",
    "scene_id",
    "write_scene",
    "FloorPlan",
    "FloorPlanError",
    "plan_floor",
    "CARDS_DIR",
    "DatasetCard",
    "DatasetCardError",
    "DatasetSplit",
    "Recipe",
    "card_from_dict",
    "load_card",
    "partition",
]
