"""Cost of the image augmentations per batch of 32 depth frames at 128x128 (1 channel).

Prints ``name: value`` lines for crop, cutout and crop+cutout on the CPU (and on
CUDA when available): milliseconds per batch and microseconds per frame (median
of repeated timed runs after warm-up; ``_best`` the fastest run), and each operator's cost per frame as a
share of one environment step per frame.

Reference env step: 1/340 s per 128x128 frame, the measured open3d depth render
cost per frame on the development machine. Goal: every share below 0.02 (2%).

On a machine shared with other busy processes, intra-op threads stall each
other; ``--threads 1`` gives steadier figures (a rollout worker would run the
augmentation on one thread anyway).

Usage: ``python bench/augment.py [--repeats N] [--threads T]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path and this file
# (bench/augment.py) would shadow the `augment` package; drop that entry.
sys.path = [entry for entry in sys.path if Path(entry or ".").resolve() != Path(__file__).resolve().parent]

import torch  # noqa: E402

from augment import Compose, Crop, Cutout, ImageOperator  # noqa: E402

BATCH, CHANNELS, HEIGHT, WIDTH = 32, 1, 128, 128
ENV_STEP_SECONDS_PER_FRAME = 1.0 / 340.0
GOAL_SHARE = 0.02


def operators() -> dict[str, ImageOperator]:
    return {"crop": Crop(), "cutout": Cutout(), "crop_cutout": Compose([Crop(), Cutout()])}


def seconds_per_batch(operator: ImageOperator, device: torch.device, repeats: int) -> tuple[float, float]:
    """(median, best) wall time of one training-mode call on a [32, 1, 128, 128] float32 batch.

    Each of ``repeats`` rounds times 10 calls; the median is the figure to quote,
    the best round shows the cost without interference from other processes.
    """
    generator = torch.Generator(device=device).manual_seed(0)
    frames = torch.rand(BATCH, CHANNELS, HEIGHT, WIDTH, device=device, generator=generator)
    operator.train()
    for _ in range(10):
        operator(frames, generator=generator)
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    times = []
    for _ in range(repeats):
        sync()
        start = time.perf_counter()
        for _ in range(10):
            operator(frames, generator=generator)
        sync()
        times.append((time.perf_counter() - start) / 10)
    return statistics.median(times), min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30, help="timed rounds of 10 calls each (default 30)")
    parser.add_argument(
        "--threads", type=int, default=0, help="torch CPU threads (default 0: torch's default for this machine)"
    )
    args = parser.parse_args()
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    devices = [torch.device("cpu")] + ([torch.device("cuda")] if torch.cuda.is_available() else [])
    print(f"augment_batch_shape: {BATCH}x{CHANNELS}x{HEIGHT}x{WIDTH}")
    print(f"augment_cpu_threads: {torch.get_num_threads()}")
    print(f"augment_load_average_1min: {os.getloadavg()[0]:.2f}")
    print(f"augment_env_step_ms_per_frame: {ENV_STEP_SECONDS_PER_FRAME * 1e3:.4f}")
    worst = 0.0
    for device in devices:
        suffix = "" if device.type == "cpu" else f"_{device.type}"
        for name, operator in operators().items():
            seconds, best = seconds_per_batch(operator, device, args.repeats)
            per_frame = seconds / BATCH
            share = per_frame / ENV_STEP_SECONDS_PER_FRAME
            worst = max(worst, share)
            print(f"augment_{name}_{device.type}_ms_per_batch: {seconds * 1e3:.4f}")
            print(f"augment_{name}_{device.type}_ms_per_batch_best: {best * 1e3:.4f}")
            print(f"augment_{name}_{device.type}_us_per_frame: {per_frame * 1e6:.3f}")
            print(f"augment_share_of_env_step_{name}{suffix}: {share:.5f}")
    print(f"augment_share_goal: {GOAL_SHARE}")
    print(f"augment_share_worst: {worst:.5f}")
    print(f"augment_share_below_goal: {worst < GOAL_SHARE}")


if __name__ == "__main__":
    main()
