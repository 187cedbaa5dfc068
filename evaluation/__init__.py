"""Evaluation: measure policies in the swarm env and reproduce the paper's experiments.

* :mod:`evaluation.metrics` -- per-step recording and the episode measurements (topology
  transformed, arrangement finished, operation counts and rounds, λ2, coverage, link losses).
* :mod:`evaluation.runner` -- one measured episode of a named policy (:func:`run_episode`) or
  of any policy object (:func:`run_policy`); the policy registry.
* :mod:`evaluation.benchmark` -- ``python -m evaluation.benchmark``: policies × sizes × seeds
  in parallel, ``results.csv``, ``summary.md`` and plots.
* :mod:`evaluation.summary`, :mod:`evaluation.plots` -- the table and the figures
  (matplotlib is imported only when plotting).
* :mod:`evaluation.paired` -- ``python -m evaluation.paired``: paired-by-seed comparisons
  against a reference policy with 95 % intervals, per training seed and pooled.

Definitions and usage: ``docs/evaluation.md``.
"""

from evaluation.metrics import ArrangementCriteria, EpisodeRecord, EpisodeRecorder, Target
from evaluation.runner import (
    POLICIES,
    EpisodeSpec,
    PolicyEntry,
    register_prefix,
    resolve_policy,
    run_episode,
    run_policy,
)

__all__ = [
    "POLICIES",
    "ArrangementCriteria",
    "EpisodeRecord",
    "EpisodeRecorder",
    "EpisodeSpec",
    "PolicyEntry",
    "Target",
    "register_prefix",
    "resolve_policy",
    "run_episode",
    "run_policy",
]
