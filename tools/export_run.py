"""Write a training run's per-update log as JSON lines (small enough to commit under ``results/``).

Each line is one PPO update: ``progress.csv``'s columns joined with the run's TensorBoard scalars
``Episode/*`` and ``Diagnostics/*`` (:func:`policies.evaluate.report.run_log`).

    .venv/bin/python tools/export_run.py RUN OUT.jsonl [--prefix Loss/ ...]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from policies.evaluate.report import ReportError, run_log


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="training run folder (progress.csv, tensorboard/)")
    parser.add_argument("out", type=Path, help="JSON lines file to write")
    parser.add_argument(
        "--prefix",
        action="append",
        default=None,
        help="TensorBoard tag prefixes to keep (repeatable; default Episode/ and Diagnostics/)",
    )
    args = parser.parse_args(argv)
    try:
        rows = run_log(args.run, tuple(args.prefix) if args.prefix else ("Episode/", "Diagnostics/"))
    except ReportError as error:
        print(f"export_run: {error}", file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "w") as handle:
        for row in rows:
            handle.write(json.dumps(row) + "\n")
    print(f"{args.out}: {len(rows)} updates")
    return 0


if __name__ == "__main__":
    sys.exit(main())
