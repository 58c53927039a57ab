"""Reports of training runs and evaluations: metric tables (markdown), learning curves, comparisons.

Inputs are plain files, so a report can be written long after the run:

- ``RUN/progress.csv`` (:data:`policies.train.callbacks.PROGRESS_COLUMNS`, one row per PPO update, written by
  :class:`policies.train.callbacks.ProgressLog`); when it is missing, the TensorBoard scalars in
  ``RUN/tensorboard`` (rsl-rl's ``Episode/success``, ``Train/mean_reward``) are read instead;
- ``metrics.json`` of evaluations (:func:`policies.evaluate.run.summarize`): per metric ``{"mean", "std"}``.

Figures are written with matplotlib's Agg backend (no display needed); trajectory maps come from
:mod:`policies.evaluate.plots`.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

#: Metrics shown in tables, in this order, with their column titles (others follow, by name).
TABLE_METRICS = {
    "success": "Success",
    "spl": "SPL",
    "psc": "PSC",
    "stl": "STL",
    "socialnav_score": "SocialNav score",
    "collisions": "Collisions",
    "pedestrian_collisions": "Ped. collisions",
    "effort_efficiency": "EE",
    "ins": "INS",
    "geodesic_distance": "Start geodesic (m)",
    "distance_to_goal": "Dist. to goal (m)",
    "path_length": "Path (m)",
    "steps": "Steps",
}


class ReportError(ValueError):
    """A report cannot be written from these inputs; the message names the file and the problem."""


# ----- progress log -----
def read_progress(run_dir: str | Path) -> dict[str, np.ndarray]:
    """Learning-curve series of a run: column -> (n,) float64 (NaN where a row has no value).

    Reads ``RUN/progress.csv``, else the TensorBoard scalars under ``RUN/tensorboard``
    (``env_steps``, ``success``, ``mean_return``, ``spl`` only).

    Raises
    ------
    ReportError
        When neither exists or they hold no rows.
    """
    run_dir = Path(run_dir)
    path = run_dir / "progress.csv"
    if path.is_file():
        with open(path, newline="") as handle:
            rows = list(csv.DictReader(handle))
        if not rows:
            raise ReportError(f"{path}: no rows yet (no update finished)")
        return {key: np.array([_float(row.get(key, "")) for row in rows]) for key in rows[0]}
    series = _tensorboard_series(run_dir / "tensorboard")
    if series is None:
        raise ReportError(f"{run_dir}: no progress.csv and no TensorBoard scalars; is it a training run folder?")
    return series


def _float(text: str | None) -> float:
    try:
        return float(text) if text not in (None, "") else math.nan
    except ValueError:
        return math.nan


def _tensorboard_series(folder: Path) -> dict[str, np.ndarray] | None:
    if not folder.is_dir():
        return None
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(folder), size_guidance={"scalars": 0})
    events.Reload()
    tags = set(events.Tags().get("scalars", []))
    wanted = {"success": "Episode/success", "spl": "Episode/spl", "mean_return": "Train/mean_reward"}
    found = {name: tag for name, tag in wanted.items() if tag in tags}
    if not found:
        return None
    iterations = sorted({event.step for tag in found.values() for event in events.Scalars(tag)})
    index = {it: k for k, it in enumerate(iterations)}
    series = {"iteration": np.array(iterations, dtype=np.float64) + 1}
    for name, tag in found.items():
        values = np.full(len(iterations), np.nan)
        for event in events.Scalars(tag):
            values[index[event.step]] = event.value
        series[name] = values
    return series


def run_log(run_dir: str | Path, prefixes: Sequence[str] = ("Episode/", "Diagnostics/")) -> list[dict[str, float]]:
    """A run's per-update log as rows: ``progress.csv``'s columns joined with its TensorBoard scalars.

    One dict per PPO update (``iteration`` from 1, as in ``progress.csv``), holding every
    ``progress.csv`` column (NaN cells left out) and every TensorBoard scalar whose tag starts with
    one of ``prefixes`` (rsl-rl's ``Episode/success``, the diagnostics' ``Diagnostics/std_linear``,
    ...), TensorBoard's step ``s`` being update ``s + 1``. Values are rounded to 5 significant
    digits, so a run's log is small enough to commit as JSON lines (``tools/export_run.py``).

    Raises
    ------
    ReportError
        When the run has no ``progress.csv`` (:func:`read_progress`'s errors).
    """
    run_dir = Path(run_dir)
    if not (run_dir / "progress.csv").is_file():
        raise ReportError(f"{run_dir / 'progress.csv'}: missing; is {run_dir} a training run folder?")
    series = read_progress(run_dir)
    rows: dict[int, dict[str, float]] = {}
    for k, iteration in enumerate(series["iteration"]):
        rows[int(iteration)] = {key: _rounded(values[k]) for key, values in series.items() if math.isfinite(values[k])}
    folder = run_dir / "tensorboard"
    if folder.is_dir():
        from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

        events = EventAccumulator(str(folder), size_guidance={"scalars": 0})
        events.Reload()
        for tag in sorted(events.Tags().get("scalars", [])):
            if not tag.startswith(tuple(prefixes)):
                continue
            for event in events.Scalars(tag):
                row = rows.get(event.step + 1)
                if row is not None and math.isfinite(event.value):
                    row[tag] = _rounded(event.value)
    return [rows[key] for key in sorted(rows)]


def read_run_log(path: str | Path) -> list[dict[str, float]]:
    """The rows of a run log written as JSON lines (``tools/export_run.py``), one dict per PPO update.

    Raises
    ------
    ReportError
        When the file is missing, empty, or a line is not a JSON object with ``env_steps``
        (the error names the file and the line).
    """
    import json

    path = Path(path)
    if not path.is_file():
        raise ReportError(f"{path}: no such run log (write one with tools/export_run.py RUN {path})")
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as error:
            raise ReportError(f"{path}:{number}: not JSON ({error.msg})") from None
        if not isinstance(row, dict) or not isinstance(row.get("env_steps"), (int, float)):
            raise ReportError(f"{path}:{number}: expected a JSON object with a numeric env_steps")
        rows.append(row)
    if not rows:
        raise ReportError(f"{path}: empty run log")
    return rows


#: The panels of :func:`plot_run_diagnostics`: (title, the log's key, y scale).
DIAGNOSTIC_PANELS = (
    ("training success", "success", "linear"),
    ("timeout share of the episodes", "Episode/timeout", "linear"),
    ("episodes stopped far from the goal", "Episode/stopped_far", "linear"),
    ("action std (linear)", "Diagnostics/std_linear", "linear"),
    ("P(stop) per step within 0.2 m of the goal", "Diagnostics/p_stop_near_goal", "log"),
    ("explained variance of the value", "Diagnostics/explained_variance", "linear"),
)


def binned(rows: Sequence[Mapping[str, float]], key: str, updates: int) -> tuple[np.ndarray, np.ndarray]:
    """``key``'s mean over consecutive bins of ``updates`` rows (NaN-free rows only), at each bin's last
    ``env_steps``; bins where no row has ``key`` are left out. Returns (env_steps, mean), both (n,)."""
    if updates < 1:
        raise ReportError(f"binned: updates must be >= 1, got {updates}")
    steps, means = [], []
    for start in range(0, len(rows), updates):
        chunk = rows[start : start + updates]
        values = [float(row[key]) for row in chunk if key in row and math.isfinite(float(row[key]))]
        if values:
            steps.append(float(chunk[-1]["env_steps"]))
            means.append(float(np.mean(values)))
    return np.asarray(steps), np.asarray(means)


def plot_run_diagnostics(
    logs: Mapping[str, Sequence[Mapping[str, float]]], out_png: str | Path, updates_per_bin: int = 24, title: str = ""
) -> Path:
    """The training diagnostics of several runs (e.g. the seeds of a recipe) against environment steps.

    One panel per :data:`DIAGNOSTIC_PANELS` entry that some log holds, one line per run, each point
    the mean over ``updates_per_bin`` PPO updates (:func:`binned`). ``logs``: label -> rows
    (:func:`run_log` or :func:`read_run_log`).

    Raises
    ------
    ReportError
        When no log is given or none holds any panel's key.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not logs:
        raise ReportError("plot_run_diagnostics: no run logs given")
    panels = [panel for panel in DIAGNOSTIC_PANELS if any(panel[1] in row for rows in logs.values() for row in rows)]
    if not panels:
        raise ReportError(f"plot_run_diagnostics: none of {[key for _, key, _ in DIAGNOSTIC_PANELS]} in the logs")
    columns = 2 if len(panels) > 1 else 1
    lines = -(-len(panels) // columns)
    fig, axes = plt.subplots(lines, columns, figsize=(6 * columns, 3.4 * lines), dpi=100, squeeze=False)
    for ax, (name, key, scale) in zip(axes.flat, panels):
        for label, rows in logs.items():
            x, y = binned(rows, key, updates_per_bin)
            if scale == "log":
                x, y = x[y > 0], y[y > 0]
            if len(x):
                ax.plot(x / 1e6, y, label=label)
        ax.set_yscale(scale)
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("env steps (M)", fontsize=8)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(panels) :]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    return _save(fig, out_png)


def _rounded(value: float) -> float:
    return float(f"{float(value):.5g}")


def smooth(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over the last ``window`` finite values at each position (NaN before the first)."""
    values = np.asarray(values, dtype=np.float64)
    out = np.full(values.shape, np.nan)
    kept: list[float] = []
    for k, value in enumerate(values):
        if math.isfinite(value):
            kept.append(value)
            kept = kept[-window:]
        if kept:
            out[k] = float(np.mean(kept))
    return out


def plot_learning_curve(
    run_dir: str | Path,
    out_png: str | Path,
    eval_points: Sequence[tuple[float, float]] = (),
    title: str | None = None,
) -> Path:
    """Training success and mean return against environment steps, as a PNG.

    Parameters
    ----------
    run_dir : a training run folder (``progress.csv`` or ``tensorboard/``).
    out_png : output file.
    eval_points : (env_steps, success) of evaluated checkpoints (e.g. on val1), drawn as markers.
    title : figure title (default: the run folder's name).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series = read_progress(run_dir)
    x = series.get("env_steps", series["iteration"])
    window = max(1, len(x) // 20)
    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    if "success" in series and np.isfinite(series["success"]).any():
        ax.plot(x, series["success"], color="tab:blue", alpha=0.25, linewidth=1)
        ax.plot(x, smooth(series["success"], window), color="tab:blue", label="train success (episodes ended)")
    if eval_points:
        steps, success = zip(*eval_points)
        ax.plot(steps, success, "o", color="tab:green", label="checkpoint success (evaluation)")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    if "mean_return" in series and np.isfinite(series["mean_return"]).any():
        twin = ax.twinx()
        twin.plot(x, smooth(series["mean_return"], window), color="tab:orange", label="mean return")
        twin.set_ylabel("mean episode return")
        more_handles, more_labels = twin.get_legend_handles_labels()
        handles, labels = handles + more_handles, labels + more_labels
    if handles:
        ax.legend(handles, labels, loc="upper left", fontsize=8)
    ax.set_title(title or Path(run_dir).name)
    return _save(fig, out_png)


def _save(fig, out_png: str | Path) -> Path:
    """Write ``fig`` to ``out_png`` (folders made) and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png)
    plt.close(fig)
    return out_png


def plot_learning_curves(runs: Mapping[str, str | Path], out_png: str | Path, title: str = "") -> Path:
    """Training success (smoothed) of several runs against environment steps, one line each, as a PNG.

    ``runs``: label -> run folder (``progress.csv`` or ``tensorboard/``), e.g. the seeds of a
    variant or the variants of an ablation at equal steps.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not runs:
        raise ReportError("plot_learning_curves: no runs given")
    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    for label, run_dir in runs.items():
        series = read_progress(run_dir)
        x = series.get("env_steps", series["iteration"])
        if "success" in series and np.isfinite(series["success"]).any():
            ax.plot(x, smooth(series["success"], max(1, len(x) // 20)), label=label)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("train success (smoothed)")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(title)
    return _save(fig, out_png)


# ----- metric tables -----
def metrics_table(
    rows: Mapping[str, Mapping[str, Mapping[str, float]]], episodes: Mapping[str, int] | None = None
) -> str:
    """A markdown table, one row per label: ``mean ± std`` of each metric.

    Parameters
    ----------
    rows : label -> metrics (``metrics.json``'s ``"metrics"``: name -> {"mean", "std"}).
    episodes : label -> number of episodes (an "Episodes" column), optional.
    """
    present = {name for metrics in rows.values() for name in metrics}
    names = [name for name in TABLE_METRICS if name in present]
    names += sorted(present - set(names) - {"timeout", "stopped_far", "min_pedestrian_distance"})
    header = ["", *(["Episodes"] if episodes else []), *(TABLE_METRICS.get(name, name) for name in names)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for label, metrics in rows.items():
        cells = [label, *([str(episodes.get(label, ""))] if episodes else [])]
        for name in names:
            value = metrics.get(name)
            cells.append("-" if value is None else f"{value['mean']:.3f} ± {value['std']:.3f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_metrics_markdown(
    path: str | Path, title: str, summary: Mapping, details: Mapping[str, object], videos: Mapping[str, str] = ()
) -> Path:
    """``metrics.md`` of one evaluation: a title, the settings (``details``), the metric table and links
    to the episode videos (``videos``: caption -> path relative to the file's folder)."""
    lines = [f"# {title}", ""]
    lines += [f"- {key}: {value}" for key, value in details.items()]
    lines += [
        "",
        metrics_table(
            {summary.get("label", "policy"): summary["metrics"]}, {summary.get("label", "policy"): summary["episodes"]}
        ),
    ]
    terminations = summary.get("terminations")
    if terminations:
        lines += ["Episode ends: " + ", ".join(f"{name} {count}" for name, count in terminations.items()), ""]
    bins = summary.get("by_geodesic")
    if bins:
        lines += ["By start geodesic distance:", "", "| Start geodesic | Episodes | Success | SPL |"]
        lines += ["|---|---|---|---|"]
        lines += [f"| {name} | {b['episodes']} | {b['success']:.3f} | {b['spl']:.3f} |" for name, b in bins.items()]
        lines += [""]
    if videos:
        lines += ["## Videos", "", *[f"- [{caption}]({link})" for caption, link in dict(videos).items()], ""]
    path = Path(path)
    path.write_text("\n".join(lines))
    return path


# ----- demo / benchmark report -----
def write_comparison_report(
    path: str | Path,
    title: str,
    intro: Sequence[str],
    results: Mapping[str, Mapping],
    images: Mapping[str, str | Path] = (),
    appendix: Sequence[str] = (),
) -> Path:
    """A markdown report comparing evaluations (trained agent vs baselines) with images.

    Parameters
    ----------
    results : label -> an evaluation summary (``metrics.json`` content).
    images : caption -> image path (written relative to the report's folder when inside it).
    intro : paragraphs / bullet lines written before the table.
    appendix : lines written after the images.
    """
    path = Path(path)
    lines = [f"# {title}", "", *intro, ""]
    lines.append(
        metrics_table(
            {label: summary["metrics"] for label, summary in results.items()},
            {label: summary["episodes"] for label, summary in results.items()},
        )
    )
    for caption, image in dict(images).items():
        image = Path(image)
        try:
            image = image.resolve().relative_to(path.parent.resolve())
        except ValueError:
            pass
        lines += [f"## {caption}", "", f"![{caption}]({image.as_posix()})", ""]
    lines += list(appendix)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))
    return path
