"""``python -m policies.sweep.child ARGS``: ``python -m policies ARGS`` that dies with the sweep that started it.

A trial's stages run as this module so that ``kill -9`` of the sweep also ends its running
``policies train`` (Linux: ``prctl(PR_SET_PDEATHSIG, SIGKILL)``; the training's env workers then
see their pipe close and exit). The sweep passes its process id in ``DYNNAV_SWEEP_PARENT``; a child
whose parent is already gone exits at once. Elsewhere than Linux it is plain ``python -m policies``.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys

PARENT_VARIABLE = "DYNNAV_SWEEP_PARENT"
PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """Ask the kernel for SIGKILL when the parent exits; exit now if it already has (Linux only)."""
    if not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    parent = os.environ.get(PARENT_VARIABLE)
    if parent is not None and os.getppid() != int(parent):
        os._exit(137)  # the sweep died between the fork and the prctl


def main() -> int:
    die_with_parent()
    from policies.cli import main as policies_main

    return policies_main(sys.argv[1:])


if __name__ == "__main__":
    sys.exit(main())
