"""Sweeps: the paper's grids of trials (train, select on val1, evaluate on val2 and more), their results and report.

- :mod:`~policies.sweep.spec` - a sweep spec (``sweeps/*.yaml``) and its trials: :func:`load_spec`,
  :class:`SweepSpec`, :class:`Trial`;
- :mod:`~policies.sweep.trials` - a trial's folder and status, :func:`run_trial` around a :class:`TrialRunner`;
- :mod:`~policies.sweep.stages` - the real runner, ``policies train`` / ``select`` / ``eval`` in subprocesses:
  :class:`CliTrialRunner`;
- :mod:`~policies.sweep.executors` - where trials run: :class:`LocalExecutor`, :class:`RayExecutor`;
- :mod:`~policies.sweep.run` - ``policies sweep`` as a function: :func:`run_sweep`;
- :mod:`~policies.sweep.results` - ``results.jsonl`` records and the per-episode :class:`OutcomeIndex`;
- :mod:`~policies.sweep.stats` - paired bootstrap comparisons: :func:`bootstrap`, :class:`Contrast`;
- :mod:`~policies.sweep.findings` - the paper's five findings as comparisons with computed verdicts;
- :mod:`~policies.sweep.tables`, :mod:`~policies.sweep.report` - ``policies report``: :func:`write_report`;
- :mod:`~policies.sweep.cost` - estimated and measured cost per trial and arm.
"""

from policies.sweep.executors import LocalExecutor, RayExecutor, TrialJob
from policies.sweep.findings import FINDINGS, evaluate
from policies.sweep.report import write_report
from policies.sweep.results import OutcomeIndex, assemble, load_results
from policies.sweep.run import SweepError, run_sweep
from policies.sweep.spec import Arm, SpecError, SweepSpec, Trial, load_spec
from policies.sweep.stages import CliTrialRunner
from policies.sweep.stats import Comparison, Contrast, bootstrap
from policies.sweep.trials import StatusFile, TrialRunner, run_trial

__all__ = [
    "FINDINGS",
    "Arm",
    "CliTrialRunner",
    "Comparison",
    "Contrast",
    "LocalExecutor",
    "OutcomeIndex",
    "RayExecutor",
    "SpecError",
    "StatusFile",
    "SweepError",
    "SweepSpec",
    "Trial",
    "TrialJob",
    "TrialRunner",
    "assemble",
    "bootstrap",
    "evaluate",
    "load_results",
    "load_spec",
    "run_sweep",
    "run_trial",
    "write_report",
]
