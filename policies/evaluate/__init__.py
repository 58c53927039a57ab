"""Deterministic evaluation of policies on fixed episodes, checkpoint selection and reports.

- :mod:`policies.evaluate.request` - :class:`EvalRequest` (``policies eval`` / ``select`` arguments, checked);
- :mod:`policies.evaluate.episodes` - :class:`PolicySpec` (checkpoint or baseline), running episodes in workers;
- :mod:`policies.evaluate.run` - :func:`run_evaluation`, :func:`run_selection`, :func:`evaluate`,
  :func:`select_checkpoint`, :func:`summarize`;
- :mod:`policies.evaluate.report` - metric tables, learning curves, comparison reports;
- :mod:`policies.evaluate.plots` - trajectory maps and depth GIFs;
- :mod:`policies.evaluate.near_goal` - a policy's actions by goal distance (``tools/near_goal.py``);
- :mod:`policies.evaluate.video` - episode videos (depth beside the top-down map, MP4 / GIF) and the frames
  of the Gymnasium envs' ``render()``.

Names are imported on first use.
"""

from scenekit.lazy import lazy_exports

_LAZY = {
    "EvalRequest": "policies.evaluate.request",
    "pick_checkpoint": "policies.evaluate.request",
    "BASELINES": "policies.evaluate.episodes",
    "PolicySpec": "policies.evaluate.episodes",
    "evaluation_pool": "policies.evaluate.episodes",
    "run_all": "policies.evaluate.episodes",
    "run_episodes": "policies.evaluate.episodes",
    "split_evenly": "policies.evaluate.episodes",
    "evaluate": "policies.evaluate.run",
    "file_sha256": "policies.evaluate.run",
    "pedestrians_of": "policies.evaluate.run",
    "run_evaluation": "policies.evaluate.run",
    "run_selection": "policies.evaluate.run",
    "select_checkpoint": "policies.evaluate.run",
    "summarize": "policies.evaluate.run",
    "ReportError": "policies.evaluate.report",
    "metrics_table": "policies.evaluate.report",
    "plot_learning_curve": "policies.evaluate.report",
    "read_progress": "policies.evaluate.report",
    "smooth": "policies.evaluate.report",
    "write_comparison_report": "policies.evaluate.report",
    "write_metrics_markdown": "policies.evaluate.report",
    "EpisodePlotError": "policies.evaluate.plots",
    "plot_episode": "policies.evaluate.plots",
    "save_depth_gif": "policies.evaluate.plots",
    "EpisodeFrames": "policies.evaluate.video",
    "EpisodeRecorder": "policies.evaluate.video",
    "VideoError": "policies.evaluate.video",
    "VideoWriter": "policies.evaluate.video",
}
__all__ = sorted(_LAZY)

__getattr__ = lazy_exports(__name__, _LAZY)
