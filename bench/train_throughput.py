"""End-to-end training throughput: rollouts in the REAL environment + PPO updates, per preset and device.

The same pieces ``policies train`` uses: a VecNavEnv of NavEnvs (PointNav, no pedestrians, open3d
depth on one thread per env) over worker processes, on one generated scan apartment (procgen-mini's
``apt_000``, cached under ``runs/bench/data``), driving policies.train's runner (rsl-rl 5.5.1
PPO, DD-PPO settings, 128 steps per rollout). Cases:

- ``cpu`` preset: its depth side (``PRESETS``; 64x64), 16 envs, 2 workers (the demo's settings);
- ``paper`` preset: ResNet-18 + 2x LSTM 512, its depth side (128x128), 8 envs, one worker per core (at most 8),
  few updates (on a CPU one update takes about a minute);

on the CPU and, when CUDA is available, with the learner on the GPU (the environments stay on CPU).
For the cpu preset the same case is also run with the bf16 encoder (``_bf16``,
``ModelConfig.precision``), and ``ratio_bf16_vs_fp32_cpu_preset`` compares the two (same process,
same machine load). ``--sizes 48`` adds the cpu preset at other frame sides (``_d48``, interleaved),
with ``ratio_d48_vs_d64_cpu_preset``.
``--repeats R`` runs R interleaved rounds of a case's variants and prints each variant's median round
(lower median for even R) plus ``..._min`` / ``..._max`` of its rate: this VM's speed drifts by
10-20% over minutes, more than the variants differ.

Prints ``name: value`` lines per case: ``train_steps_per_s_<case>`` (environment steps per second
of the measured updates, collection + update), ``collect_share_<case>`` / ``update_share_<case>``
(shares of that wall time), ``collect_s_per_update_<case>``, ``update_s_per_update_<case>``,
``env_only_steps_per_s_<case>`` (the same VecNavEnv stepped with random actions and no learner: the
simulator's ceiling), ``env_core_ms_per_step_<case>`` / ``learner_core_ms_per_step_<case>`` (CPU
time of the env workers / of the learner process, rollouts and updates together, per environment step
over the measured updates), ``core_bound_steps_per_s_<case>`` (cores * 1000 / the sum of the two: the
rate at which that work would just fill every core, whatever the overlap),
``share_of_core_bound_<case>`` (the measured rate over that bound) and
``learner_threads_collect/update_<case>`` (torch threads of the learner in each phase, as
``policies train``: the cores the workers leave during rollouts, every core during updates;
``--threads N``: N in both). ``loadavg_1min`` says how busy the machine was.

    .venv/bin/python bench/train_throughput.py [--cases cpu,paper] [--updates N] [--device cpu|cuda|all]
                                               [--sizes 48] [--repeats R]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time
from pathlib import Path

# bench/crowd.py would shadow the crowd package (a script's folder comes first on sys.path)
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import torch  # noqa: E402

from policies.cli import integer_list  # noqa: E402
from policies.config import PRESETS, ModelConfig, TrainConfig  # noqa: E402
from policies.envs.factory import ShardedEnvFactory  # noqa: E402
from policies.envs.scenes import nav_env_config, prepare_scenes, resolve_scenes  # noqa: E402
from policies.envs.vec_env import VecNavEnv  # noqa: E402
from policies.train.loop import PhaseThreads, build_runner  # noqa: E402

CASES = {
    "cpu": (PRESETS["cpu"]["run"]["depth_size"], 16, 2, 3),
    "paper": (PRESETS["paper"]["run"]["depth_size"], 8, min(8, os.cpu_count() or 1), 1),
}
"""preset -> (frame side px: the preset's ``depth_size``, envs, workers, measured updates by default)."""


def make_env(scenes, size: int, num_envs: int, workers: int) -> VecNavEnv:
    config = nav_env_config(scenes, "pointnav", size, seed=0)
    return VecNavEnv(ShardedEnvFactory(config, 0, num_envs), num_envs, num_workers=workers, seed=0)


def env_only(env: VecNavEnv, seconds: float) -> float:
    """Env steps/s of ``env`` under uniform random actions for about ``seconds``."""
    generator = torch.Generator().manual_seed(0)
    env.step(torch.rand(env.num_envs, 2, generator=generator) * 2 - 1)
    start, steps = time.perf_counter(), 0
    while time.perf_counter() - start < seconds:
        env.step(torch.rand(env.num_envs, 2, generator=generator) * 2 - 1)
        steps += env.num_envs
    return steps / (time.perf_counter() - start)


def measure(
    scenes,
    preset: str,
    device: str,
    updates: int,
    env_seconds: float,
    threads: int,
    precision: str = "fp32",
    size: int | None = None,
) -> dict:
    """The figures of one case (module docstring); ``size`` the frame side in px (default: the preset's)."""
    default_size, num_envs, workers, _ = CASES[preset]
    size = size or default_size
    cores = os.cpu_count() or 1
    collect_threads, update_threads = (threads, threads) if threads else (max(1, cores - workers), cores)
    torch.set_num_threads(update_threads)  # as policies train
    cfg = TrainConfig(
        num_envs=num_envs, device=device, log_interval=0, model=ModelConfig(preset=preset, precision=precision)
    )
    env = make_env(scenes, size, num_envs, workers)
    try:
        ceiling = env_only(env, env_seconds)
        with contextlib.redirect_stdout(sys.stderr):  # rsl-rl's construction messages stay off the figures
            runner = build_runner(
                PhaseThreads(env, cfg.ppo.num_steps_per_env, collect_threads, update_threads), cfg, None
            )
        runner.start(1 + updates)
        runner.run_iteration()  # warm-up: first scene loads, allocator, oneDNN kernels
        collect = update = 0.0
        workers_cpu, learner_cpu = cpu_seconds(env.worker_pids), time.process_time()
        for _ in range(updates):
            stats = runner.run_iteration()
            collect += stats.collect_seconds
            update += stats.update_seconds
        workers_cpu, learner_cpu = cpu_seconds(env.worker_pids) - workers_cpu, time.process_time() - learner_cpu
    finally:
        env.close()
    steps = updates * cfg.ppo.num_steps_per_env * num_envs
    total = collect + update
    env_ms, learner_ms = 1e3 * workers_cpu / steps, 1e3 * learner_cpu / steps
    bound = 1e3 * cores / (env_ms + learner_ms) if env_ms + learner_ms > 0 else float("nan")
    return {
        "train_steps_per_s": steps / total,
        "collect_share": collect / total,
        "update_share": update / total,
        "collect_s_per_update": collect / updates,
        "update_s_per_update": update / updates,
        "env_only_steps_per_s": ceiling,
        "env_core_ms_per_step": env_ms,
        "learner_core_ms_per_step": learner_ms,
        "core_bound_steps_per_s": bound,
        "share_of_core_bound": steps / total / bound,
        "learner_threads_collect": collect_threads,
        "learner_threads_update": update_threads,
    }


def figure_text(key: str, value) -> str:
    """A figure as printed: shares with 3 decimals, core-ms with 2, counts as they are, the rest with 1."""
    if "share" in key:
        return f"{value:.3f}"
    if "core_ms" in key:
        return f"{value:.2f}"
    return str(value) if isinstance(value, int) else f"{value:.1f}"


def cpu_seconds(pids) -> float:
    """CPU seconds (user + system) the processes ``pids`` have used so far (Linux /proc; 0 where unreadable)."""
    total = 0.0
    for pid in pids:
        try:
            with open(f"/proc/{pid}/stat") as handle:
                fields = handle.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return total


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", default="cpu,paper", help="comma-separated presets (default cpu,paper)")
    parser.add_argument("--updates", type=int, default=0, help="measured updates per case (default: cpu 3, paper 1)")
    parser.add_argument("--device", default="all", help="cpu, cuda or all (all: cpu, plus cuda when available)")
    parser.add_argument("--env-seconds", type=float, default=10.0, help="seconds of env-only stepping per case")
    parser.add_argument("--data-dir", default="runs/bench/data", help="where the apartment is generated")
    parser.add_argument("--no-variants", action="store_true", help="skip the cpu preset's bf16 variant")
    parser.add_argument(
        "--sizes",
        type=integer_list("depth_size"),
        default=[],
        help="more frame sides (px) to run the cpu preset at, comma separated, as variants _d<px> "
        "interleaved with the preset's own (e.g. 48)",
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=0,
        help="torch threads of the learner in both phases (default: per phase, as policies train)",
    )
    parser.add_argument(
        "--repeats",
        type=int,
        default=1,
        help="rounds over a case's variants, interleaved (default 1); figures of each variant's "
        "median round, with _min / _max of its rate",
    )
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error(f"--repeats must be >= 1, got {args.repeats}")
    devices = ["cpu", "cuda"] if args.device == "all" else [args.device]
    devices = [d for d in devices if d == "cpu" or torch.cuda.is_available()]
    scenes = prepare_scenes(resolve_scenes("procgen-mini", "train", args.data_dir, limit=1), progress=False)
    print(f"cpu_cores: {os.cpu_count()}")
    for preset in args.cases.split(","):
        for device in devices:
            name = f"{preset}_preset" + ("" if device == "cpu" else "_cuda")
            variants = [("", "fp32", None)]
            if preset == "cpu" and device == "cpu" and not args.no_variants:
                variants += [("_bf16", "bf16", None)]
            if preset == "cpu":
                variants += [(f"_d{px}", "fp32", px) for px in args.sizes if px != CASES[preset][0]]
            rounds = {tag: [] for tag, _, _ in variants}
            for _ in range(args.repeats):  # interleaved: a drift of the machine's speed hits every variant alike
                for tag, precision, px in variants:
                    rounds[tag].append(
                        measure(
                            scenes,
                            preset,
                            device,
                            args.updates or CASES[preset][3],
                            args.env_seconds,
                            args.threads,
                            precision,
                            px,
                        )
                    )
            rates = {}
            for tag, results in rounds.items():
                results = sorted(results, key=lambda figures: figures["train_steps_per_s"])
                figures = results[(len(results) - 1) // 2]
                rates[tag] = figures["train_steps_per_s"]
                for key, value in figures.items():
                    print(f"{key}_{name}{tag}: {figure_text(key, value)}", flush=True)
                if len(results) > 1:
                    print(f"train_steps_per_s_{name}{tag}_min: {results[0]['train_steps_per_s']:.1f}")
                    print(f"train_steps_per_s_{name}{tag}_max: {results[-1]['train_steps_per_s']:.1f}")
            if "_bf16" in rates:
                print(f"ratio_bf16_vs_fp32_{name}: {rates['_bf16'] / rates['']:.2f}", flush=True)
            for tag in rates:
                if tag.startswith("_d"):
                    print(f"ratio{tag}_vs_d{CASES[preset][0]}_{name}: {rates[tag] / rates['']:.2f}", flush=True)
    print(f"loadavg_1min: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
