"""Does the agent fail to stop because it drives on or because it turns? Its actions near the goal.

Runs a checkpoint deterministically (as ``policies eval``, the same fixed episodes) and prints, per
bin of goal distance, the figures of :func:`policies.evaluate.near_goal.near_goal_profile` as
``name: value`` lines (``near_goal_<bin>_<figure>``, bins ``0_0.2m``, ``0.2_0.5m``, ``0.5_1m``,
``1m_plus``), then the episode ends (``terminations_<why>``).

    .venv/bin/python tools/near_goal.py RUN [--checkpoint latest] [--split val2] [--episodes 20]
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter

from policies.errors import UsageError
from policies.evaluate.near_goal import near_goal_profile, record_steps
from policies.evaluate.request import EvalRequest
from policies.evaluate.run import bin_key, request_setup


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("target", help="run folder or checkpoint file")
    parser.add_argument("--checkpoint", default="latest", help="auto, selected, latest or model_XXXX (default latest)")
    parser.add_argument("--split", default="val", help="split of the run's scenes (default val)")
    parser.add_argument("--scenes", default=None, help="dataset card (default: the run's)")
    parser.add_argument("--episodes", type=int, default=20, help="episodes (default 20)")
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed (default 0)")
    parser.add_argument("--data-dir", default=None, help="scene data folder (default: the run's)")
    args = parser.parse_args(argv)
    fields = {"task": None, "baseline": None, "depth_size": None, "episodes_file": None, "pedestrians": None}
    fields |= {"workers": 1, "plots": 0, "video": 0, "out": None, "quiet": True, "sim": None, "on": None}
    try:
        request = EvalRequest.from_args(argparse.Namespace(**vars(args), **fields), select=False)
        spec, env_config = request_setup(request)
    except UsageError as error:
        print(f"near_goal: {error}", file=sys.stderr)
        return 2
    steps = record_steps(spec, env_config, range(request.episodes), request.seed)
    print(f"checkpoint: {request.checkpoint}")
    for name, figures in near_goal_profile(steps["distance"], steps["heading"], steps["actions"]).items():
        for figure, value in figures.items():
            text = f"{value:.3f}" if isinstance(value, float) else str(value)
            print(f"near_goal_{bin_key(name)}_{figure}: {text}")
    for why, count in sorted(Counter(steps["terminations"].tolist()).items()):
        print(f"terminations_{why}: {count}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
