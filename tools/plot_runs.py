"""Plot the training diagnostics of several exported run logs in one PNG (e.g. a recipe's seeds).

Panels: training success, timeout and stopped-far shares, the linear action std, the stop
probability near the goal and the value's explained variance, each binned over PPO updates
(:func:`policies.evaluate.report.plot_run_diagnostics`).

    .venv/bin/python tools/plot_runs.py "R seed 0=results/learning/R_seed0.jsonl" ... --out runs.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from policies.evaluate.report import ReportError, plot_run_diagnostics, read_run_log


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("logs", nargs="+", help="LABEL=FILE.jsonl or FILE.jsonl (labelled by its name)")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    parser.add_argument("--bin", type=int, default=24, help="PPO updates per plotted point (default 24)")
    parser.add_argument("--title", default="", help="figure title")
    args = parser.parse_args(argv)
    try:
        logs = {}
        for item in args.logs:
            label, _, path = item.rpartition("=") if "=" in item else (Path(item).stem, "", item)
            logs[label] = read_run_log(path)
        png = plot_run_diagnostics(logs, args.out, args.bin, args.title)
    except ReportError as error:
        print(f"plot_runs: {error}", file=sys.stderr)
        return 2
    print(f"{png}: {len(logs)} runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
