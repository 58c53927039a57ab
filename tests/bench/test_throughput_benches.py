"""bench/learner_throughput.py's --sizes: each frame side is measured and compared with the first,
and a bad list is refused naming the option."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).parents[2] / "bench"


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(BENCH / "learner_throughput.py"), *args], capture_output=True, text=True, timeout=300
    )


def figures(stdout: str) -> dict[str, str]:
    return dict(line.split(": ", 1) for line in stdout.splitlines() if ": " in line)


def test_sizes_measure_each_side_and_print_the_ratio():
    done = run("--cases", "cpu", "--sizes", "64,48", "--envs", "2", "--updates", "1", "--warmup", "0")
    assert done.returncode == 0, done.stderr
    lines = figures(done.stdout)
    fast, base = float(lines["cpu_48px_2envs_steps_per_s"]), float(lines["cpu_64px_2envs_steps_per_s"])
    assert fast > 0 and base > 0
    assert abs(float(lines["cpu_ratio_48px_vs_64px"]) - fast / base) < 0.006  # printed with 2 decimals


def test_a_bad_size_list_names_the_option():
    done = run("--cases", "cpu", "--sizes", "64,x")
    assert (
        done.returncode == 2
        and "argument --sizes: expected an integer in [36, 1024], got 'x' (in '64,x')" in done.stderr
    )
    done = run("--cases", "cpu", "--sizes", "64,8")
    assert done.returncode == 2 and "argument --sizes: expected an integer in [36, 1024], got '8'" in done.stderr
    done = run("--cases", "cpu", "--envs", "0")
    assert done.returncode == 2 and "argument --envs: expected an integer in [1, 1024], got '0'" in done.stderr
