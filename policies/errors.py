"""The errors of ``policies``: a bad setting, a bad checkpoint file and a bad command-line request.

Each ends ``policies ...`` with one line ``policies: error: MESSAGE`` and exit status 2; other
dynnav errors (a bad mesh, a failed episode) exit with 1 (``policies.cli.main``).
"""

from __future__ import annotations

__all__ = ["CheckpointError", "ConfigError", "UsageError"]


class ConfigError(ValueError):
    """A bad run, training or evaluation setting: the message names the key, the value and the valid choices."""


class CheckpointError(ConfigError):
    """A checkpoint file that cannot be used: corrupt or unreadable (truncated, random bytes, a torch file
    that is no training checkpoint) or of another model; the message names the file and which it is."""


class UsageError(ValueError):
    """A bad command-line argument or request (an eval target that is no run folder, a missing --out, ...)."""
