"""Nightly runs: a fixed list of jobs, a dated report, and a comparison with the last one.

The config (YAML) names the jobs and the tolerance::

    tolerance: 0.05          # relative: a best f worse by more than 5 % is a regression
    jobs:
      - name: serial-gamma
        request: {kind: optimize, system: serial,
                  options: {particles: 12, iterations: 4, seed: 3}}

:func:`run_nightly` runs every job (in this process with :func:`relocate.tasks.run_task`,
or on a relocate server through :class:`relocate.client.Client`), writes
``<out>/<YYYY-MM-DD>/report.md``, ``report.json`` and each job's figures, and compares
with the newest earlier report in ``<out>``: a changed verdict, a failed job that
succeeded before, a result status that was ``ok`` and is not (an inversion that now
diverges or fails), or a metric (the criterion ``best_cost``, the errors
``max_e_inverse_m`` and ``max_e_abs_m``) worse than the previous one by more than the
tolerance is a regression, for every kind of job. An invert job with ``verify: true`` is
also replayed in the independent engine (kind ``verify``): its errors there and their gap
to the project's prediction (``engine_open_loop_m``, ``engine_pid_m``,
``engine_gap_m``) are compared the same way, so a growing gap is a regression.
A job with ``check: [NAMES]`` (or ``[all]``) instead of a request runs ``relocate cases
--check`` on those entries in this process (relocate.cases.check: the long reproductions
against their stored references); a mismatch fails the job, naming every mismatch.

Each entry records the model its result was computed on (``model``: the fidelity note's
deformation kinematics, reduction, shape functions per body, elastic coordinates and
reference, the largest frequency error against it, and the relocate version). When the
model of a job differs from the previous report's, the job is reported as a change of
model (``model_changes``), and its numbers are not compared: they describe another
model, not a regression of this one.

The package: :mod:`.config` (the jobs and the tolerance), :mod:`.compare` (what is
compared night to night) and :mod:`.run` (running the jobs, the dated report).
"""

from __future__ import annotations

from .compare import (
    METRICS,
    MODEL_FIELDS,
    compare_reports,
    cost_of,
    metrics_of,
    model_changes,
    model_of,
    verdict_of,
)
from .config import DEFAULT_TOLERANCE, NightlyConfig, NightlyJob, load_config
from .run import NightlyOutcome, previous_report, run_nightly

__all__ = ["NightlyConfig", "NightlyJob", "NightlyOutcome", "load_config", "run_nightly",
           "compare_reports", "model_changes", "model_of", "previous_report", "cost_of",
           "metrics_of", "verdict_of", "METRICS", "MODEL_FIELDS", "DEFAULT_TOLERANCE"]
