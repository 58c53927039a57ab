"""Mutation testing of the core modules (mutmut); prints ``name: value`` lines.

Each module of :data:`MODULES` (source files -> the test files that cover them) is mutated by mutmut
(the ``mutation`` extra, pinned in pyproject.toml) and its covering tests are run against every
mutant. A mutant is *killed* when a test fails (or the tests time out or crash), *survives* when
they all pass, and counts as surviving too when no selected test reaches the mutated function
("no tests"). Per module: ``mutation_mutants_<module>`` (generated), ``mutation_checked_<module>``,
``mutation_killed_<module>``, ``mutation_survived_<module>``, ``mutation_no_tests_<module>``,
``mutation_kill_rate_<module>`` = killed / checked, ``mutation_seconds_<module>``; last the pooled
``mutation_kill_rate`` over every checked mutant of the modules run. Surviving mutants (their diffs)
are written to ``<survivors-dir>/<module>.txt``; ``docs/mutation.md`` says what each one means.

mutmut's own run can report a mutant undetected that the mapped tests do fail on (seen for a
``@staticmethod`` that rsl-rl calls; mutmut picks the tests per mutant from its record of which tests
reach which function). So every mutant mutmut reports undetected is then *applied to the source text*
of a clean copy and the module's tests are run on it directly; one they fail on counts as killed, and
``mutation_tool_missed_<module>`` says how many there were. A survivor whose diff cannot be placed
in the source (it matches no single place) stays undetected.

The work tree is never touched: every module runs in a fresh copy of the packages, tests and
pyproject.toml under a temporary folder (``../shared`` linked beside it, as the tests expect), removed
afterwards, also after Ctrl-C, SIGTERM or a module time-out (mutmut runs in its own process group,
which is killed). A full run takes hours on 2 cores; it is a benchmark, not part of ``make test`` or
``make bench``. Run it at low priority (``make mutation`` uses ``nice -n 19``).

Usage::

    python bench/mutation.py [--module NAME ...] [--max-mutants N] [--seed S] [--timeout SECONDS]
                             [--jobs J] [--survivors-dir DIR] [--keep]

``--max-mutants N`` tests a seeded random sample of N mutants per module (a quick estimate; the same
seed picks the same mutants); ``--timeout`` stops a module after that many seconds and reports the
mutants checked so far; ``--keep`` leaves the temporary copy (``mutmut show NAME`` / ``mutmut browse``
work inside its folder).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
#: What each temporary copy holds (the import packages, the tests and the pytest settings).
COPIED = ("scenekit", "crowd", "augment", "policies", "dynnav", "tests", "pyproject.toml")
PACKAGES = ("scenekit", "crowd", "augment", "policies", "dynnav")
#: Seconds one direct run of a module's tests may take (the check of a mutmut survivor).
TEST_TIMEOUT = 900
MUTMUT_VERSION = "3.8.1"  # the pin of the ``mutation`` extra; the mutant sampling reads its files

#: mutmut exit status -> outcome (mutmut.stats.status_by_exit_code's names).
DETECTED = {"killed", "timeout", "segfault", "caught by type check"}
#: The outcome of an undetected mutant that the tests kill once its diff is applied to the source text.
KILLED_WHEN_APPLIED = "killed when applied to the source (mutmut's run missed it)"
UNDETECTED = {"survived", "no tests", "suspicious"}


@dataclass(frozen=True)
class Target:
    """One module of the benchmark: the files mutated and the tests run against them (files or pytest node ids)."""

    sources: tuple[str, ...]
    tests: tuple[str, ...]


#: Module name -> the source files it mutates and the test files that cover them.
MODULES: dict[str, Target] = {
    "tasks": Target(
        ("policies/envs/tasks.py", "policies/envs/challenge.py"),
        (
            "tests/policies/envs/test_tasks.py",
            "tests/policies/envs/test_reward_settings.py",
            "tests/policies/envs/test_challenge.py",
            "tests/policies/envs/test_metric_properties.py",
            # the challenge camera's resize, without the pybullet tests of that file
            "tests/policies/envs/test_dynamic_robot.py::test_the_challenge_camera_resizes_the_challenge_view",
        ),
    ),
    "crowd": Target(
        ("crowd/pedestrians.py", "crowd/collision.py", "crowd/orca.py"),
        ("tests/crowd/test_pedestrians.py", "tests/crowd/test_collision.py", "tests/crowd/test_orca.py"),
    ),
    "augment": Target(
        ("augment/image.py", "augment/stack.py", "augment/dynamic.py"),
        (
            "tests/augment/test_image.py",
            "tests/augment/test_stack.py",
            "tests/augment/test_dynamic.py",
            "tests/augment/test_operators.py",
            "tests/augment/test_properties.py",
        ),
    ),
    "navmesh": Target(
        (
            "scenekit/navmesh/heightfield.py",
            "scenekit/navmesh/mesh.py",
            "scenekit/navmesh/pathfinder.py",
            "scenekit/navmesh/geodesic.py",
        ),
        (
            "tests/scenekit/navmesh/test_navmesh.py",
            "tests/scenekit/navmesh/test_geodesic.py",
            "tests/scenekit/navmesh/test_pathfinder.py",
            "tests/scenekit/navmesh/test_properties.py",
        ),
    ),
    "episodes": Target(
        ("scenekit/episodes.py",),
        (
            "tests/scenekit/test_episodes_generation.py",
            "tests/scenekit/test_episodes_format.py",
            "tests/scenekit/test_episode_properties.py",
        ),
    ),
    "config": Target(
        ("policies/config.py", "policies/train/loop.py", "policies/train/ppo.py"),
        (
            "tests/policies/test_config.py",
            "tests/policies/train/test_settings_reach_rsl_rl.py",
            "tests/policies/train/test_training.py",  # the loop's finite checks, saves, resume
            "tests/policies/train/test_loop.py",
        ),
    ),
    "checkpoints": Target(
        ("policies/train/checkpoints.py",),
        (
            "tests/policies/train/test_checkpoints.py",
            "tests/policies/train/test_resume_equivalence.py",
            "tests/policies/train/test_training.py",
        ),
    ),
    "seeding": Target(
        ("scenekit/seeding.py", "policies/evaluate/episodes.py"),
        ("tests/scenekit/test_robot_and_seeding.py", "tests/policies/evaluate/test_episode_seeds.py"),
    ),
}

#: mutmut's command line (its console script's entry point, run by this interpreter).
MUTMUT = [sys.executable, "-c", "from mutmut.__main__ import cli; cli(prog_name='mutmut')"]
#: Writes the mutants of the copy without testing them (for --max-mutants to sample their names).
GENERATE = """
from pathlib import Path
from mutmut.__main__ import copy_also_copy_files, copy_src_dir, create_mutants, setup_source_paths
Path("mutants").mkdir(exist_ok=True)
copy_src_dir()
copy_also_copy_files()
setup_source_paths()
create_mutants(1)
"""


class MutationError(RuntimeError):
    """The benchmark could not run (mutmut missing, a mapped file missing, mutmut failed to start)."""


def copied_files() -> list[str]:
    """Tracked and untracked-but-not-ignored files of the work tree that a copy holds."""
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard", "--", *COPIED],
        cwd=REPO,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return sorted(name for name in listed.split("\0") if name and (REPO / name).is_file())


def make_workspace(root: Path, target: Target) -> Path:
    """A copy of the packages and tests under ``root`` with mutmut's settings for ``target``."""
    workspace = root / "project"
    for name in copied_files():
        destination = workspace / name
        destination.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / name, destination)
    # tests/conftest.py finds the meshes at <repo>/../shared; mutmut runs them from <copy>/mutants.
    (workspace / "shared").symlink_to(SHARED, target_is_directory=True)
    settings = {
        "source_paths": list(PACKAGES),
        "only_mutate": list(target.sources),
        "pytest_add_cli_args_test_selection": list(target.tests),
        "pytest_add_cli_args": ["-p", "no:cacheprovider"],
        # torch is not fork-safe once its thread pools run: fork each mutant from a clean server
        "process_isolation": "forkserver",
        "use_git_change_detection": False,
    }
    lines = ["", "[tool.mutmut]"] + [f"{key} = {json.dumps(value)}" for key, value in settings.items()]
    with open(workspace / "pyproject.toml", "a") as handle:
        handle.write("\n".join(lines) + "\n")
    return workspace


def child_environment() -> dict[str, str]:
    """One thread per math library: the benchmark shares the machine with other work."""
    env = dict(os.environ)
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        env[name] = "1"
    env.pop("MUTANT_UNDER_TEST", None)
    return env


def run_group(
    command: list[str], cwd: Path, log: Path, timeout: float | None, env: dict[str, str] | None = None
) -> int | None:
    """Run ``command`` in its own process group, output to ``log``; its exit status, None on a ``timeout``.

    ``env``: variables set on top of :func:`child_environment`. The group is killed on a time-out and
    on any exception in this process (Ctrl-C, SIGTERM).
    """
    with open(log, "a") as output:
        process = subprocess.Popen(
            command,
            cwd=cwd,
            stdout=output,
            stderr=subprocess.STDOUT,
            env={**child_environment(), **(env or {})},
            start_new_session=True,
        )
        try:
            return process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None
        finally:
            if process.poll() is None:
                stop_group(process)


def log_tail(log: Path, lines: int = 40) -> str:
    """The last ``lines`` lines of a mutmut log, without its spinner redraws."""
    text = log.read_text(errors="replace") if log.is_file() else ""
    kept = [line.rpartition("\r")[2] for line in text.splitlines()]
    return "\n".join([line for line in kept if line.strip()][-lines:])


def stop_group(process: subprocess.Popen) -> None:
    """SIGTERM the process group, SIGKILL it after 10 s."""
    for sig, wait in ((signal.SIGTERM, 10), (signal.SIGKILL, 10)):
        try:
            os.killpg(process.pid, sig)
        except ProcessLookupError:
            return
        try:
            process.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


def mutant_names(workspace: Path, target: Target) -> list[str]:
    """Every mutant mutmut generated for ``target`` (read from its ``.meta`` files), sorted."""
    names: list[str] = []
    for source in target.sources:
        meta = workspace / "mutants" / (source + ".meta")
        if meta.is_file():
            names += json.loads(meta.read_text())["exit_code_by_key"]
    return sorted(names)


def outcomes(workspace: Path) -> dict[str, str]:
    """Mutant name -> outcome, from ``mutmut results --all true``."""
    listed = subprocess.run(
        [*MUTMUT, "results", "--all", "true"],
        cwd=workspace,
        capture_output=True,
        text=True,
        env=child_environment(),
    ).stdout
    result = {}
    for line in listed.splitlines():
        name, colon, status = line.strip().rpartition(": ")
        if colon and name:
            result[name] = status
    return result


def show(workspace: Path, name: str) -> str:
    """The diff of mutant ``name`` (``mutmut show``)."""
    return subprocess.run(
        [*MUTMUT, "show", name],
        cwd=workspace,
        capture_output=True,
        text=True,
        env=child_environment(),
    ).stdout


def check_targets(names: list[str]) -> None:
    """Raise MutationError naming every mapped source or test file of ``names`` missing from the work tree."""
    for name in names:
        target = MODULES[name]
        files = target.sources + tuple(test.partition("::")[0] for test in target.tests)
        missing = [path for path in files if not (REPO / path).is_file()]
        if missing:
            raise MutationError(f"module {name!r}: mapped files missing from the work tree: {', '.join(missing)}")


def run_module(name: str, args: argparse.Namespace) -> dict[str, int]:
    """Mutate one module in a temporary copy; returns its counts and writes its survivors' diffs."""
    target = MODULES[name]
    start = time.perf_counter()
    root = Path(tempfile.mkdtemp(prefix=f"dynnav-mutation-{name}-"))
    try:
        workspace = make_workspace(root, target)
        log = root / "mutmut.log"
        selected: list[str] = []
        if args.max_mutants is not None:
            code = run_group([sys.executable, "-c", GENERATE], workspace, log, args.timeout)
            generated = mutant_names(workspace, target)
            if code != 0 or not generated:
                raise MutationError(
                    f"module {name!r}: mutmut generated no mutants (exit {code}); the end of its output:\n"
                    + log_tail(log)
                )
            count = min(args.max_mutants, len(generated))
            selected = sorted(random.Random(f"{args.seed}:{name}").sample(generated, count))
        elapsed = time.perf_counter() - start
        remaining = None if args.timeout is None else max(1.0, args.timeout - elapsed)
        command = [*MUTMUT, "run", "--max-children", str(args.jobs), *selected]
        code = run_group(command, workspace, log, remaining)
        if code is not None and code != 0:
            raise MutationError(f"module {name!r}: mutmut failed (exit {code}), its last lines:\n{log_tail(log)}")
        results = outcomes(workspace)
        generated = mutant_names(workspace, target)
        wanted = selected or generated
        status = {mutant: results.get(mutant, "not checked") for mutant in wanted}
        undetected = sorted(mutant for mutant, outcome in status.items() if outcome in UNDETECTED)
        if undetected and run_tests(workspace, target, root / "clean.log") == 0:  # a failing suite confirms nothing
            for mutant in undetected:
                if killed_when_applied(workspace, target, show(workspace, mutant), root / "applied.log"):
                    status[mutant] = KILLED_WHEN_APPLIED
        survivors = sorted(mutant for mutant, outcome in status.items() if outcome in UNDETECTED)
        write_survivors(name, workspace, survivors, status, args)
        counts = {
            "mutants": len(generated),
            "sampled": len(wanted),
            "checked": sum(outcome in DETECTED | UNDETECTED | {KILLED_WHEN_APPLIED} for outcome in status.values()),
            "killed": sum(outcome in DETECTED | {KILLED_WHEN_APPLIED} for outcome in status.values()),
            "survived": sum(outcome in ("survived", "suspicious") for outcome in status.values()),
            "no_tests": sum(outcome == "no tests" for outcome in status.values()),
            "timeout": sum(outcome == "timeout" for outcome in status.values()),
            "tool_missed": sum(outcome == KILLED_WHEN_APPLIED for outcome in status.values()),
            "finished": int(code is not None),
        }
        if args.keep:
            print(f"mutation_workspace_{name}: {workspace}")
        return counts
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)
        print(f"mutation_seconds_{name}: {time.perf_counter() - start:.0f}", flush=True)


def apply_diff(source: str, diff: str) -> str | None:
    """``source`` with a ``mutmut show`` diff applied, or None when a hunk fits no single place.

    mutmut's hunks are numbered within the mutated function and show a method's body dedented, so
    each hunk's old lines (context and removed) are looked up as text at the indentations 0, 4, 8.
    """
    hunks: list[tuple[list[str], list[str]]] = []
    for line in diff.splitlines():
        if line.startswith("@@"):
            hunks.append(([], []))
        elif hunks and not line.startswith(("---", "+++")):
            mark, text = (line[:1], line[1:]) if line[:1] in "+- " and line else (" ", "")
            if mark in " -":
                hunks[-1][0].append(text)
            if mark in " +":
                hunks[-1][1].append(text)
    if not hunks:
        return None
    for old, new in hunks:
        for indent in ("", "    ", "        "):
            before = "\n".join(indent + text if text else text for text in old)
            if source.count(before) == 1:
                source = source.replace(before, "\n".join(indent + text if text else text for text in new))
                break
        else:
            return None
    return source


def killed_when_applied(workspace: Path, target: Target, diff: str, log: Path) -> bool:
    """Whether the module's tests fail with ``diff`` applied to the copy's source text (restored after)."""
    header = next((line for line in diff.splitlines() if line.startswith("--- ")), "")
    path = workspace / header[4:].strip()
    if not header or path.suffix != ".py" or not path.is_file():
        return False
    original = path.read_text()
    mutated = apply_diff(original, diff)
    if mutated is None or mutated == original:
        return False
    path.write_text(mutated)
    try:
        return run_tests(workspace, target, log) not in (0, None)
    finally:
        path.write_text(original)


def run_tests(workspace: Path, target: Target, log: Path) -> int | None:
    """Exit status of pytest over the module's tests in the copy (stopping at the first failure)."""
    command = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *target.tests]
    return run_group(command, workspace, log, TEST_TIMEOUT, {"PYTHONPATH": str(workspace)})


def write_survivors(name: str, workspace: Path, survivors: list[str], status: dict, args) -> None:
    out = Path(args.survivors_dir)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / f"{name}.txt", "w") as handle:
        handle.write(f"# {name}: {len(survivors)} undetected of {len(status)} mutants\n")
        for mutant in survivors:
            handle.write(f"\n## {mutant}: {status[mutant]}\n{show(workspace, mutant)}")


def kill_rate(counts: dict[str, int]) -> float:
    return counts["killed"] / counts["checked"] if counts["checked"] else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--module", action="append", choices=sorted(MODULES), help="run only this module (repeatable)")
    parser.add_argument("--max-mutants", type=int, help="a seeded random sample of at most N mutants per module")
    parser.add_argument("--seed", type=int, default=0, help="seed of the --max-mutants sample (0)")
    parser.add_argument("--timeout", type=float, help="seconds per module; report what was checked by then")
    parser.add_argument("--jobs", type=int, default=1, help="mutants tested at once (1)")
    parser.add_argument("--survivors-dir", default=str(REPO / "runs" / "mutation"), help="where <module>.txt go")
    parser.add_argument("--keep", action="store_true", help="keep the temporary copies (their paths are printed)")
    args = parser.parse_args()
    if args.max_mutants is not None and args.max_mutants < 1:
        parser.error(f"--max-mutants must be >= 1, got {args.max_mutants}")
    if args.jobs < 1:
        parser.error(f"--jobs must be >= 1, got {args.jobs}")
    try:
        import mutmut
    except ImportError:
        raise MutationError("mutmut is not installed: pip install -e '.[mutation]' (make mutation does)") from None
    if mutmut.__version__ != MUTMUT_VERSION:
        raise MutationError(f"mutmut {MUTMUT_VERSION} expected (the mutation extra's pin), found {mutmut.__version__}")
    # SIGTERM unwinds like Ctrl-C, so the temporary copy and mutmut's process group go too.
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum))
    print(f"mutation_tool: mutmut {mutmut.__version__}")
    print(f"mutation_sample: {'all' if args.max_mutants is None else args.max_mutants} (seed {args.seed})")
    names = args.module or list(MODULES)
    check_targets(names)  # before hours of work, not after
    total = {"killed": 0, "checked": 0}
    for name in names:
        counts = run_module(name, args)
        for key in ("mutants", "sampled", "checked", "killed", "survived", "no_tests", "timeout", "tool_missed"):
            print(f"mutation_{key}_{name}: {counts[key]}")
        if not counts["finished"]:
            print(f"mutation_timed_out_{name}: True")
        print(f"mutation_kill_rate_{name}: {kill_rate(counts):.3f}", flush=True)
        total["killed"] += counts["killed"]
        total["checked"] += counts["checked"]
    print(f"mutation_kill_rate: {kill_rate(total):.3f}")


if __name__ == "__main__":
    try:
        main()
    except MutationError as error:
        sys.exit(f"bench/mutation.py: {error}")
