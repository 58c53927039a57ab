"""The process's place under torchrun: read once from the environment, handed to whoever needs it."""

from __future__ import annotations

import os
from dataclasses import dataclass

__all__ = ["Distributed"]


@dataclass(frozen=True)
class Distributed:
    """Rank, local rank and world size of this process (0, 0, 1 without torchrun).

    ``torchrun --nproc_per_node=K -m policies train ...`` sets ``WORLD_SIZE``, ``RANK`` and
    ``LOCAL_RANK``; :meth:`from_env` reads them. Rank 0 logs and writes checkpoints.
    """

    rank: int = 0
    local_rank: int = 0
    world_size: int = 1

    @classmethod
    def from_env(cls) -> Distributed:
        """This process's torchrun variables (a single process when ``WORLD_SIZE`` is unset or 1)."""
        world = int(os.getenv("WORLD_SIZE", "1"))
        if world <= 1:
            return cls()
        return cls(int(os.getenv("RANK", "0")), int(os.getenv("LOCAL_RANK", "0")), world)

    @property
    def is_distributed(self) -> bool:
        """More than one process."""
        return self.world_size > 1

    def device(self, device: str) -> str:
        """The torch device of this process for a configured ``device``: "cuda" means the local GPU."""
        return f"cuda:{self.local_rank}" if device == "cuda" and self.is_distributed else device
