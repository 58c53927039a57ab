"""Every seed dynnav derives, in one place: each function says what it seeds.

All draws come from ``numpy.random.Generator`` / ``torch.Generator`` objects built from these, from
(run or dataset seed, scene id, episode index, process rank, ...) and never from global random state,
so the same seed gives the same scenes, episodes, pedestrians and actions, bit for bit. Each recipe
is fixed: changing one changes every seeded result that depends on it.

(scenekit is the bottom of the package graph, so crowd and policies take their seeds from here.)
"""

from __future__ import annotations

import hashlib

import numpy as np

__all__ = [
    "AUGMENT_STREAM",
    "augment_seed",
    "ENVIRONMENT_STREAM",
    "EPISODE_STREAMS",
    "dataset_split_rng",
    "derive_seed",
    "environment_seed",
    "episode_generation_rng",
    "episode_stream_rng",
    "env_shard_seed",
    "evaluation_episode_seed",
    "procgen_scene_seed",
    "scene_schedule_rng",
    "scene_sequence",
    "training_episode_seed",
]

ENVIRONMENT_STREAM = 7919
"""Key that separates a run's environment seeds from its weight / action-noise seeds."""

AUGMENT_STREAM = 104729
"""Key that separates a run's image-augmentation seeds from its other seeds."""

EPISODE_STREAMS = {"episode": 0, "pedestrians": 1, "egomotion": 2, "objects": 3}
"""Independent random streams of one episode (the spawn key's second entry)."""


def derive_seed(seed: int, *keys: int) -> int:
    """A 63-bit seed derived from ``seed`` and integer keys (process rank, update, ...).

    Seeds a run's network weights and action noise (keys: rank; on resume: rank, update).
    """
    state = np.random.SeedSequence([int(seed), *(int(k) for k in keys)]).generate_state(2, np.uint64)
    return int(state[0] >> np.uint64(1))


def environment_seed(run_seed: int, rank: int = 0) -> int:
    """The seed of process ``rank``'s training environments (scene schedules, episodes, pedestrians)."""
    return derive_seed(run_seed, ENVIRONMENT_STREAM, rank)


def augment_seed(run_seed: int, rank: int = 0, update: int = 0) -> int:
    """The seed of process ``rank``'s image-augmentation draws from update ``update`` on (0 at the start;
    a resumed run restarts them at its update count)."""
    return derive_seed(run_seed, AUGMENT_STREAM, rank, update)


def env_shard_seed(seed: int, index: int) -> int:
    """The seed of env ``index`` of a vectorized env whose config has ``seed`` (63 bits)."""
    return derive_seed(seed, index)


def training_episode_seed(seed: int, env_index: int, episode: int) -> int:
    """The ``reset(seed=...)`` of episode ``episode`` of training env ``env_index`` (63 bits)."""
    return derive_seed(seed, env_index, episode)


def evaluation_episode_seed(seed: int, index: int) -> int:
    """The ``reset(seed=...)`` of evaluation episode ``index`` (its pedestrians are drawn from it), 63 bits."""
    state = np.random.SeedSequence([int(seed), int(index)]).generate_state(2, np.uint32)
    return int((int(state[0]) << 31) ^ int(state[1])) & (2**63 - 1)


def procgen_scene_seed(dataset_seed: int, index: int) -> int:
    """The seed (64 bits) of procedural scene ``index`` of a dataset generated with ``dataset_seed``."""
    state = np.random.SeedSequence([int(dataset_seed), int(index)])
    return int(state.generate_state(1, dtype=np.uint64)[0])


def scene_sequence(seed: int, scene_id: str) -> np.random.SeedSequence:
    """The seed sequence of one scene's episode draws: (seed, a stable hash of the scene id)."""
    digest = int.from_bytes(hashlib.sha256(scene_id.encode()).digest()[:8], "little")
    return np.random.SeedSequence([int(seed), digest])


def episode_stream_rng(seed: int, scene_id: str, index: int, stream: str = "episode") -> np.random.Generator:
    """The generator of one stream of episode ``index`` of scene ``scene_id`` under ``seed``.

    Spawned from :func:`scene_sequence` with key ``(index, EPISODE_STREAMS[stream])`` (streams:
    "episode", "pedestrians", "egomotion", "objects"), so streams never share draws.
    """
    base = scene_sequence(seed, scene_id)
    return np.random.default_rng(np.random.SeedSequence(base.entropy, spawn_key=(int(index), EPISODE_STREAMS[stream])))


def scene_schedule_rng(seed: int, cycle: int) -> np.random.Generator:
    """The generator that shuffles an env's scene order in schedule cycle ``cycle``."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(cycle)]))


def episode_generation_rng(seed: int, scene_id: str) -> np.random.Generator:
    """The generator that draws scene ``scene_id``'s episode file (``scenekit.episodes.generate_episodes``,
    the ``scenekit episodes`` command): ``default_rng(scene_sequence(seed, scene_id))``."""
    return np.random.default_rng(scene_sequence(seed, scene_id))


def dataset_split_rng(seed: int) -> np.random.Generator:
    """The generator that draws a dataset card's splits (``scenekit.procgen.dataset_card.partition``)."""
    return np.random.default_rng(seed)
