"""Paired comparisons of policies against a reference policy, tree by tree, with 95 % CIs.

Usage
-----
::

    python -m evaluation.paired results/results.csv --reference star
    python -m evaluation.paired a/results.csv b/results.csv --reference star-winner \\
        --group 'recipe=ppo:runs/s0.zip,ppo:runs/s1.zip,ppo:runs/s2.zip' \\
        --target 'success>=0.98' --target 'steps_diff<=0' --csv-out paired.csv --md paired.md

Contract
--------
* **Pairs.** The benchmark's episode seed fixes the initial positions and tree, so the
  episodes of two policies with the same ``(n, seed)`` start from the same tree. For every
  compared policy and every swarm size ``n`` it ran at, its episodes are paired with the
  reference's by seed. A seed on one side only, or an episode that raised (``error`` set), drops
  its pair; the count and the reason are reported (the ``dropped`` column, and on stderr), never
  silently. The two sides of a pair must agree on the run settings (:data:`PAIR_SETTINGS`) and
  on the initial state the env measured (:data:`PAIR_STATE`, relative tolerance
  :data:`STATE_RTOL`), else :class:`PairingError` names the seed and the column: pairs that
  did not start from the same tree are refused, not compared. Policies pursuing different
  targets (the ``target`` column, e.g. ``star`` against ``line``'s ``path``) are refused too,
  since their "steps to the topology" measure different things, unless
  ``allow_target_mismatch``.
* **Success** (the ``success`` column: the target reached with no link loss), over all pairs:
  each side's rate with a Wilson score interval (:func:`wilson_interval`); the paired
  difference *policy − reference* with Newcombe's square-and-add interval for paired
  proportions (:func:`newcombe_paired_interval`, Newcombe 1998, Stat. Med. 17:2635, method 10,
  as in Fagerland, Lydersen & Laake, *Statistical Analysis of Contingency Tables*, 2017, §8);
  McNemar's exact (conditional binomial) two-sided p (:func:`mcnemar_exact_p`).
* **Metric** (default ``steps`` = ``topology_step``; :data:`METRIC_ALIASES` or any numeric
  column), difference *policy − reference* per pair, in two sections:

  - *both*: the pairs where **both succeeded** and the metric is defined on both sides;
  - *all*: **every** pair, a failed episode (success 0) or an undefined value counted at
    ``fail_value``: ``"cap"`` (the default for step and time metrics: the episode's
    ``max_steps`` in steps, ``max_steps * step_duration`` in seconds), ``"recorded"`` (the
    value as recorded; pairs with an undefined value are left out and counted; the default for
    other metrics), or a number. Conditioning on both succeeding flatters a policy that fails
    the hard trees; the *all* section does not.

  Each: the number of pairs, the mean difference with a t-interval (:func:`t_interval`) and a
  percentile bootstrap interval, the median of the differences with a percentile bootstrap
  interval (:func:`bootstrap_intervals`: ``bootstrap`` = 10,000 resamples of the pairs from
  ``numpy.random.default_rng(bootstrap_seed)``, seed 0 by default, the same seed for every
  row, so a table is reproducible and independent of row order), the counts of pairs where the
  policy's value is smaller / equal / larger, and the two-sided sign test p over the untied
  pairs (:func:`sign_test`, ``scipy.stats.binomtest``).
* **Training seeds** (``groups``: name -> policy names, each a training seed of one recipe):
  one row per seed, every seed (never only the best), then a pooled row. The pooled estimate
  of a quantity is the mean of the per-seed values; its interval
  (:func:`two_level_interval`) adds the spread *between seeds* (the replication unit of a claim
  about a recipe) to the spread *between trees*, which every seed shares (they run on the same
  trees, so the spread of the seed means alone misses it), with Welch-Satterthwaite degrees of
  freedom: with 3 seeds the interval is wide, as it should be; with identical seeds it is the
  one-seed t-interval. With 3 seeds it is approximate (a simulation with a seed effect as
  large as the tree effect covers 92 %; the tests). A bootstrap over 3 seeds has only 10
  distinct resamples and would undercover. For the success rates and their difference the
  pooled interval is widened to cover every seed's own (Wilson / Newcombe) interval and kept in
  range, so that seeds all at 100 % do not pool to a zero-width interval. Counts are summed;
  medians and p-values are not pooled.
* **Targets** (``"NAME OP VALUE"``, ``OP`` one of ``>= <= > < ==``; NAME a numeric column of
  a result row, e.g. ``success``, ``success_diff``, ``success_diff_lo``, ``mean_diff``,
  ``mean_diff_all``, or ``<metric>_diff`` / ``<metric>_diff_all`` for ``mean_diff`` /
  ``mean_diff_all``, e.g. ``steps_diff``): each row says whether it meets every target; a
  pooled row also says how many of its seeds do.
* Bad input raises :class:`PairingError` (a ``ValueError``) naming the fault: an unknown
  policy or size, no common seed, a ``(policy, n, seed)`` present twice, a missing or
  non-numeric metric column, a success value that is not 0/1, mismatched targets or settings.

:func:`compare` returns the rows (dicts, also the CSV's rows); :func:`markdown` renders them;
:func:`main` is the CLI (exit status 2 with ``error: ...`` on bad input).
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import math
import operator
import re
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from evaluation.summary import read_csv, write_csv

__all__ = [
    "METRIC_ALIASES",
    "PAIR_SETTINGS",
    "PAIR_STATE",
    "STATE_RTOL",
    "PairingError",
    "Settings",
    "Target",
    "bootstrap_intervals",
    "compare",
    "load_rows",
    "main",
    "markdown",
    "mcnemar_exact_p",
    "newcombe_paired_interval",
    "sign_test",
    "t_interval",
    "two_level_interval",
    "wilson_interval",
]

#: Short metric names -> results.csv columns.
METRIC_ALIASES: dict[str, str] = {
    "steps": "topology_step",
    "time": "topology_time",
    "ops": "ops_committed_to_topology",
    "rounds": "topology_rounds",
    "coverage": "final_coverage",
}
#: Columns counted in env steps / simulated seconds: ``fail_value = "cap"`` applies to them.
_STEP_COLUMNS = ("topology_step", "arrangement_step", "steps")
_TIME_COLUMNS = ("topology_time", "arrangement_time", "rest_time", "sim_time")
#: Run settings both sides of a pair must share (when both CSVs have the column).
PAIR_SETTINGS = (
    "initial_tree",
    "distances",
    "max_steps",
    "R_range",
    "R_mission",
    "R_transfer",
    "step_duration",
)
#: The initial state as the env measured it: equal on both sides iff the same tree and positions.
#: (Not ``lower_bound``: it is the initial tree's bound for the policy's own target.)
PAIR_STATE = ("initial_lambda2_tree", "initial_lambda2_graph", "initial_hull_area")
STATE_RTOL = 1e-9


class PairingError(ValueError):
    """Input that cannot be compared honestly (the message names the fault)."""


# ------------------------------------------------------------------------------- statistics
def _z(confidence: float) -> float:
    _check_confidence(confidence)
    return float(stats.norm.ppf(0.5 + confidence / 2))


def _check_confidence(confidence: float) -> None:
    if not 0.0 < confidence < 1.0:
        raise PairingError(f"confidence must be in (0, 1), got {confidence}")


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a proportion ``k / n`` (``n >= 1``).

    ``(p + z²/2n ± z sqrt(p(1-p)/n + z²/4n²)) / (1 + z²/n)`` with ``z`` the normal quantile.
    """
    if n < 1 or not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n and n >= 1, got k = {k}, n = {n}")
    z = _z(confidence)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # At k = 0 or k = n the formula gives the bound exactly but for rounding.
    lo = 0.0 if k == 0 else centre - half
    hi = 1.0 if k == n else centre + half
    return lo, hi


def newcombe_paired_interval(
    a: int, b: int, c: int, d: int, confidence: float = 0.95
) -> tuple[float, float]:
    """Newcombe's interval for ``p1 - p2`` of paired proportions (Newcombe 1998, method 10).

    ``a`` pairs where both succeed, ``b`` where only the first (the policy) does, ``c`` only
    the second (the reference), ``d`` neither; ``p1 = (a + b) / n``, ``p2 = (a + c) / n``.
    Square-and-add of the two Wilson intervals with the correlation estimate ``phi`` of
    Newcombe (``A = ad - bc``: ``(A - n/2) / sqrt(...)`` if ``A > n/2``, 0 if ``0 <= A <= n/2``,
    ``A / sqrt(...)`` if ``A < 0``; 0 if a margin is empty).
    """
    for name, v in (("a", a), ("b", b), ("c", c), ("d", d)):
        if v < 0:
            raise ValueError(f"cell {name} = {v} is negative")
    n = a + b + c + d
    if n < 1:
        raise ValueError("no pairs")
    p1, p2 = (a + b) / n, (a + c) / n
    l1, u1 = wilson_interval(a + b, n, confidence)
    l2, u2 = wilson_interval(a + c, n, confidence)
    margins = (a + b) * (c + d) * (a + c) * (b + d)
    phi = 0.0
    if margins > 0:
        big_a = a * d - b * c
        if big_a > n / 2:
            phi = (big_a - n / 2) / math.sqrt(margins)
        elif big_a < 0:
            phi = big_a / math.sqrt(margins)
    diff = p1 - p2
    lo = diff - math.sqrt(
        max(0.0, (p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2) + (u2 - p2) ** 2)
    )
    hi = diff + math.sqrt(
        max(0.0, (u1 - p1) ** 2 - 2 * phi * (u1 - p1) * (p2 - l2) + (p2 - l2) ** 2)
    )
    return lo, hi


def mcnemar_exact_p(b: int, c: int) -> float:
    """McNemar's exact two-sided p: ``binomtest(b, b + c, 1/2)`` on the discordant pairs (1 if
    there are none)."""
    if b < 0 or c < 0:
        raise ValueError(f"discordant counts must be >= 0, got {b}, {c}")
    if b + c == 0:
        return 1.0
    return float(stats.binomtest(b, b + c, 0.5).pvalue)


def t_interval(diffs: Sequence[float], confidence: float = 0.95) -> tuple[float, float]:
    """Student-t interval of the mean of ``diffs`` (NaN bounds for fewer than 2 values)."""
    _check_confidence(confidence)
    x = np.asarray(diffs, dtype=np.float64)
    if x.size < 2:
        return math.nan, math.nan
    m = float(x.mean())
    se = float(x.std(ddof=1)) / math.sqrt(x.size)
    if se == 0.0:
        return m, m
    q = float(stats.t.ppf(0.5 + confidence / 2, x.size - 1))
    return m - q * se, m + q * se


def bootstrap_intervals(
    diffs: Sequence[float], *, resamples: int = 10_000, seed: int = 0, confidence: float = 0.95
) -> dict[str, tuple[float, float]]:
    """Percentile bootstrap intervals of the mean and the median of ``diffs``.

    ``resamples`` resamples of the values with replacement, drawn from
    ``numpy.random.default_rng(seed)`` (both statistics from the same resamples); the bounds
    are the ``(1 ± confidence) / 2`` quantiles (numpy's linear interpolation) of the resampled
    statistic. NaN bounds for fewer than 2 values. Returns ``{"mean": ..., "median": ...}``.
    """
    _check_confidence(confidence)
    if resamples < 1:
        raise ValueError(f"resamples must be >= 1, got {resamples}")
    x = np.asarray(diffs, dtype=np.float64)
    if x.size < 2:
        return {"mean": (math.nan, math.nan), "median": (math.nan, math.nan)}
    rng = np.random.default_rng(seed)
    means = np.empty(resamples)
    medians = np.empty(resamples)
    chunk = max(1, 2_000_000 // x.size)  # bounds the index array's memory
    for start in range(0, resamples, chunk):
        stop = min(resamples, start + chunk)
        sample = x[rng.integers(0, x.size, size=(stop - start, x.size))]
        means[start:stop] = sample.mean(axis=1)
        medians[start:stop] = np.median(sample, axis=1)
    q = [(1 - confidence) / 2, (1 + confidence) / 2]
    m_lo, m_hi = np.quantile(means, q)
    d_lo, d_hi = np.quantile(medians, q)
    return {"mean": (float(m_lo), float(m_hi)), "median": (float(d_lo), float(d_hi))}


def sign_test(diffs: Sequence[float]) -> tuple[int, int, int, float]:
    """``(fewer, equal, more, p)``: values below / at / above 0 and the two-sided sign test p
    over the untied ones (``binomtest(fewer, fewer + more, 1/2)``; 1 if all are tied)."""
    x = np.asarray(diffs, dtype=np.float64)
    fewer, equal, more = int((x < 0).sum()), int((x == 0).sum()), int((x > 0).sum())
    p = 1.0 if fewer + more == 0 else float(stats.binomtest(fewer, fewer + more, 0.5).pvalue)
    return fewer, equal, more, p


def two_level_interval(
    values: Mapping[Any, Mapping[Any, float]], confidence: float = 0.95
) -> tuple[float, float, float]:
    """Pooled estimate and interval over training seeds × trees: ``(estimate, lo, hi)``.

    ``values[seed][tree]`` is one pair's value (a seed may lack some trees). The estimate is
    the mean over seeds of each seed's mean over its trees. Its variance is estimated as
    ``s²_seeds / k + s²_trees / T``: the sample variance of the ``k`` per-seed means, plus
    that of the ``T`` per-tree means (over the seeds that have the tree) -- the tree effect
    every seed shares, which the seed means' spread does not show (their common interaction
    part is counted twice, so the variance errs large). The interval is ``estimate ± t · se``
    with Welch-Satterthwaite degrees of freedom. NaN bounds if neither variance can be
    estimated (one seed and one tree).
    """
    _check_confidence(confidence)
    seed_means = []
    by_tree: dict[Any, list[float]] = {}
    for per_tree in values.values():
        vals = [float(v) for v in per_tree.values()]
        if not vals:
            continue
        seed_means.append(float(np.mean(vals)))
        for tree, v in per_tree.items():
            by_tree.setdefault(tree, []).append(float(v))
    if not seed_means:
        return math.nan, math.nan, math.nan
    est = float(np.mean(seed_means))
    k, t = len(seed_means), len(by_tree)
    tree_means = [float(np.mean(v)) for v in by_tree.values()]
    comp = []  # (variance component, its degrees of freedom)
    if k >= 2:
        comp.append((float(np.var(seed_means, ddof=1)) / k, k - 1))
    if t >= 2:
        comp.append((float(np.var(tree_means, ddof=1)) / t, t - 1))
    if not comp:
        return est, math.nan, math.nan
    var = sum(c for c, _ in comp)
    if var == 0.0:
        return est, est, est
    df = var**2 / sum(c**2 / nu for c, nu in comp if c > 0)
    half = float(stats.t.ppf(0.5 + confidence / 2, df)) * math.sqrt(var)
    return est, est - half, est + half


# ---------------------------------------------------------------------------------- input
@dataclass(frozen=True)
class _Episode:
    seed: int
    row: Mapping[str, str]
    where: str  # "FILE:LINE", for messages


def _float(text: Any) -> float:
    if text is None or text == "":
        return math.nan
    if text in ("True", "False"):
        return float(text == "True")
    return float(text)


def load_rows(paths: Iterable[str | Path]) -> list[dict[str, str]]:
    """The rows of every results CSV, each with ``_where`` = ``"FILE:LINE"`` added."""
    rows: list[dict[str, str]] = []
    for path in paths:
        path = Path(path)
        if not path.is_file():
            raise PairingError(f"no results CSV at {str(path)!r}")
        got = read_csv(path)
        if not got:
            raise PairingError(f"{str(path)!r} holds no rows")
        for col in ("policy", "n", "seed"):
            if col not in got[0]:
                raise PairingError(f"{str(path)!r} has no {col!r} column: not a results.csv")
        for i, r in enumerate(got):
            rows.append({**r, "_where": f"{path}:{i + 2}"})  # line 1 is the header
    return rows


@dataclass(frozen=True)
class Target:
    """``NAME OP VALUE``, e.g. ``success>=0.98`` (see the module doc)."""

    name: str
    op: str
    value: float

    _OPS = {
        ">=": operator.ge,
        "<=": operator.le,
        ">": operator.gt,
        "<": operator.lt,
        "==": operator.eq,
    }

    @classmethod
    def parse(cls, text: str) -> Target:
        m = re.fullmatch(r"\s*([A-Za-z_][A-Za-z0-9_]*)\s*(>=|<=|==|>|<)\s*(\S+)\s*", text)
        if not m:
            raise PairingError(
                f"target {text!r} is not NAME OP VALUE (OP one of >= <= > < ==), e.g. success>=0.98"
            )
        try:
            value = float(m.group(3))
        except ValueError:
            raise PairingError(f"target {text!r}: {m.group(3)!r} is not a number") from None
        return cls(m.group(1), m.group(2), value)

    def __str__(self) -> str:
        return f"{self.name}{self.op}{self.value:g}"

    def met(self, row: Mapping[str, Any], metric: str) -> bool:
        """Whether ``row`` meets it (an undefined or absent value does not)."""
        v = row.get(self.column(metric))
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and not math.isnan(v)
        return bool(ok and self._OPS[self.op](v, self.value))

    def column(self, metric: str) -> str:
        """The row column the target reads (``<metric>_diff[_all]`` -> ``mean_diff[_all]``)."""
        for suffix, col in (("_diff_all", "mean_diff_all"), ("_diff", "mean_diff")):
            if self.name.endswith(suffix) and self.name[: -len(suffix)] in _names_of(metric):
                return col
        return self.name

    def check(self, row: Mapping[str, Any], metric: str) -> None:
        """Raise :class:`PairingError` unless it reads a numeric column of ``row``."""
        v = row.get(self.column(metric))
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            numeric = sorted(
                k for k, x in row.items() if isinstance(x, (int, float)) and not isinstance(x, bool)
            )
            raise PairingError(
                f"target {str(self)!r}: {self.name!r} is not a numeric result column (known: "
                f"{', '.join(numeric)}; or {metric_alias(metric)}_diff / "
                f"{metric_alias(metric)}_diff_all)"
            )


def metric_alias(column: str) -> str:
    """The short name of a metric column (the column itself if it has none)."""
    return next((k for k, v in METRIC_ALIASES.items() if v == column), column)


def _names_of(column: str) -> set[str]:
    return {column, metric_alias(column)}


@dataclass(frozen=True)
class Settings:
    """How :func:`compare` compares (see the module doc)."""

    reference: str
    metric: str = "steps"
    fail_value: str | float | None = None  # None: "cap" for step/time metrics, else "recorded"
    confidence: float = 0.95
    bootstrap: int = 10_000
    bootstrap_seed: int = 0
    allow_target_mismatch: bool = False
    targets: tuple[Target, ...] = ()
    policies: tuple[str, ...] | None = None  # None: every policy but the reference
    sizes: tuple[int, ...] | None = None  # None: every size of the compared policies
    groups: Mapping[str, tuple[str, ...]] = field(default_factory=dict)

    @property
    def column(self) -> str:
        return METRIC_ALIASES.get(self.metric, self.metric)

    @property
    def fail_mode(self) -> str | float:
        if self.fail_value is not None:
            return self.fail_value
        return "cap" if self.column in _STEP_COLUMNS + _TIME_COLUMNS else "recorded"


def _cap(row: Mapping[str, str], column: str) -> float:
    steps = _float(row.get("max_steps", ""))
    if math.isnan(steps):
        raise PairingError(f"{row['_where']}: no max_steps value, so there is no cap to count at")
    if column in _STEP_COLUMNS:
        return steps
    duration = _float(row.get("step_duration", ""))
    if math.isnan(duration):
        raise PairingError(f"{row['_where']}: no step_duration value, so no cap in seconds")
    return steps * duration


def _success(ep: _Episode) -> float:
    try:
        s = _float(ep.row.get("success", ""))
    except ValueError:
        s = -1.0
    if not (math.isnan(s) or s in (0.0, 1.0)):
        raise PairingError(f"{ep.where}: success = {ep.row.get('success')!r} is not 0 or 1")
    return s


def _metric(ep: _Episode, column: str) -> float:
    text = ep.row.get(column, "")
    try:
        return _float(text)
    except ValueError:
        raise PairingError(f"{ep.where}: {column} = {text!r} is not a number") from None


def _index(
    rows: Sequence[Mapping[str, str]], policies: Iterable[str]
) -> dict[tuple[str, int], dict[int, _Episode]]:
    """``(policy, n) -> seed -> episode`` for ``policies``; a duplicate seed is refused."""
    wanted = set(policies)
    out: dict[tuple[str, int], dict[int, _Episode]] = {}
    for r in rows:
        if r["policy"] not in wanted:
            continue
        try:
            n, seed = int(r["n"]), int(r["seed"])
        except ValueError:
            raise PairingError(
                f"{r['_where']}: n / seed {r['n']!r} / {r['seed']!r} not integers"
            ) from None
        eps = out.setdefault((r["policy"], n), {})
        if seed in eps:
            raise PairingError(
                f"policy {r['policy']!r} at N = {n} has seed {seed} twice ({eps[seed].where} and "
                f"{r['_where']}): each seed must be one episode; give each run once"
            )
        eps[seed] = _Episode(seed, r, r["_where"])
    return out


def _seed_span(seeds: Iterable[int]) -> str:
    s = sorted(seeds)
    if not s:
        return "none"
    return f"{s[0]}" if len(s) == 1 else f"{s[0]}-{s[-1]} ({len(s)})"


def _check_pair(pol: _Episode, ref: _Episode, policy: str, reference: str, n: int) -> None:
    for col in PAIR_SETTINGS:
        a, b = pol.row.get(col), ref.row.get(col)
        if a is None or b is None:
            continue
        same = a == b
        if not same:
            try:
                same = _float(a) == _float(b)
            except ValueError:
                same = False
        if not same:
            raise PairingError(
                f"{policy!r} and reference {reference!r} at N = {n}, seed {pol.seed}: {col} "
                f"differs ({a!r} at {pol.where}, {b!r} at {ref.where}); pair only runs with the "
                "same settings"
            )
    for col in PAIR_STATE:
        a, b = pol.row.get(col), ref.row.get(col)
        if a is None or b is None or a == b:
            continue
        try:
            fa, fb = _float(a), _float(b)
        except ValueError:
            fa, fb = math.nan, 0.0
        if not (math.isnan(fa) and math.isnan(fb)) and not math.isclose(fa, fb, rel_tol=STATE_RTOL):
            raise PairingError(
                f"{policy!r} and reference {reference!r} at N = {n}, seed {pol.seed} do not start "
                f"from the same state: {col} {a} ({pol.where}) vs {b} ({ref.where})"
            )


# ------------------------------------------------------------------------------ comparison
@dataclass
class _Pairs:
    """The paired values of one policy × N against the reference."""

    seeds: list[int]
    s_pol: np.ndarray  # success, NaN if the pair has no target
    s_ref: np.ndarray
    v_pol: np.ndarray  # metric, as recorded
    v_ref: np.ndarray
    cap_pol: np.ndarray
    cap_ref: np.ndarray
    dropped: dict[str, list[int]]


def _pairs(
    pol: Mapping[int, _Episode], ref: Mapping[int, _Episode], policy: str, n: int, st: Settings
) -> _Pairs:
    dropped: dict[str, list[int]] = {}
    for seed in sorted(set(pol) - set(ref)):
        dropped.setdefault("seed not in the reference", []).append(seed)
    for seed in sorted(set(ref) - set(pol)):
        dropped.setdefault(f"seed not in {policy}", []).append(seed)
    common = sorted(set(pol) & set(ref))
    if not common:
        raise PairingError(
            f"{policy!r} and reference {st.reference!r} at N = {n} share no seed (policy seeds "
            f"{_seed_span(pol)}, reference seeds {_seed_span(ref)})"
        )
    seeds = []
    for seed in common:
        errs = [
            w for w, ep in (("policy", pol[seed]), ("reference", ref[seed])) if ep.row.get("error")
        ]
        if errs:
            dropped.setdefault(f"episode raised ({' and '.join(errs)})", []).append(seed)
        else:
            seeds.append(seed)
    if not seeds:
        raise PairingError(f"{policy!r} vs {st.reference!r} at N = {n}: every common seed raised")
    tp, tr = pol[seeds[0]].row.get("target", ""), ref[seeds[0]].row.get("target", "")
    if tp != tr and not st.allow_target_mismatch:
        raise PairingError(
            f"{policy!r} pursues target {tp!r} but the reference {st.reference!r} pursues {tr!r}: "
            "their success and steps to the topology measure different things (pass "
            "--allow-target-mismatch to compare them anyway)"
        )
    for seed in seeds:
        _check_pair(pol[seed], ref[seed], policy, st.reference, n)
    col = st.column
    s_pol = np.array([_success(pol[s]) for s in seeds])
    s_ref = np.array([_success(ref[s]) for s in seeds])
    if len(set(np.isnan(s_pol).tolist()) | set(np.isnan(s_ref).tolist())) > 1:
        raise PairingError(
            f"{policy!r} vs {st.reference!r} at N = {n}: success is defined for one side's "
            "episodes and not the other's (a policy without a target against one with)"
        )
    capped = st.fail_mode == "cap"
    return _Pairs(
        seeds=seeds,
        s_pol=s_pol,
        s_ref=s_ref,
        v_pol=np.array([_metric(pol[s], col) for s in seeds]),
        v_ref=np.array([_metric(ref[s], col) for s in seeds]),
        cap_pol=np.array([_cap(pol[s].row, col) if capped else math.nan for s in seeds]),
        cap_ref=np.array([_cap(ref[s].row, col) if capped else math.nan for s in seeds]),
        dropped=dropped,
    )


def _all_values(p: _Pairs, st: Settings) -> tuple[np.ndarray, np.ndarray]:
    """Metric values for the *all* section (failures / undefined at the fail value)."""
    mode = st.fail_mode
    out = []
    for v, s, cap in ((p.v_pol, p.s_pol, p.cap_pol), (p.v_ref, p.s_ref, p.cap_ref)):
        bad = (s == 0) | np.isnan(v)
        if mode == "recorded":
            out.append(v)  # undefined stays undefined (left out, counted)
            continue
        fill = cap if mode == "cap" else np.full_like(v, float(mode))
        out.append(np.where(bad, fill, v))
    return out[0], out[1]


def _metric_block(
    diffs: np.ndarray, pv: np.ndarray, rv: np.ndarray, st: Settings, sfx: str
) -> dict[str, Any]:
    t_lo, t_hi = t_interval(diffs, st.confidence)
    boot = bootstrap_intervals(
        diffs, resamples=st.bootstrap, seed=st.bootstrap_seed, confidence=st.confidence
    )
    fewer, equal, more, p = sign_test(diffs)
    nan = math.nan
    return {
        f"metric_pairs{sfx}": int(diffs.size),
        f"policy_mean{sfx}": float(pv.mean()) if pv.size else nan,
        f"ref_mean{sfx}": float(rv.mean()) if rv.size else nan,
        f"mean_diff{sfx}": float(diffs.mean()) if diffs.size else nan,
        f"mean_diff_t_lo{sfx}": t_lo,
        f"mean_diff_t_hi{sfx}": t_hi,
        f"mean_diff_boot_lo{sfx}": boot["mean"][0],
        f"mean_diff_boot_hi{sfx}": boot["mean"][1],
        f"median_diff{sfx}": float(np.median(diffs)) if diffs.size else nan,
        f"median_diff_boot_lo{sfx}": boot["median"][0],
        f"median_diff_boot_hi{sfx}": boot["median"][1],
        f"fewer{sfx}": fewer,
        f"equal{sfx}": equal,
        f"more{sfx}": more,
        f"sign_p{sfx}": p,
    }


def _row(
    policy: str, n: int, p: _Pairs, st: Settings
) -> tuple[dict[str, Any], dict[str, dict[int, float]]]:
    """One result row, and the per-tree values the pooled rows need."""
    nan = math.nan
    m = len(p.seeds)
    row: dict[str, Any] = {
        "group": "",
        "policy": policy,
        "n": n,
        "reference": st.reference,
        "target": "",
        "ref_target": "",
        "metric": st.column,
        "seeds": _seed_span(p.seeds),
        "pairs": m,
        "dropped": sum(len(v) for v in p.dropped.values()),
        "dropped_why": "; ".join(
            f"{len(v)} {why} ({_seed_span(v)})" for why, v in p.dropped.items()
        ),
    }
    per_tree: dict[str, dict[int, float]] = {}
    has_success = not np.isnan(p.s_pol).any()
    if has_success:
        a = int(((p.s_pol == 1) & (p.s_ref == 1)).sum())
        b = int(((p.s_pol == 1) & (p.s_ref == 0)).sum())
        c = int(((p.s_pol == 0) & (p.s_ref == 1)).sum())
        d = m - a - b - c
        k_pol, k_ref = a + b, a + c
        lo, hi = wilson_interval(k_pol, m, st.confidence)
        rlo, rhi = wilson_interval(k_ref, m, st.confidence)
        dlo, dhi = newcombe_paired_interval(a, b, c, d, st.confidence)
        row.update(
            success=k_pol / m, success_lo=lo, success_hi=hi,
            ref_success=k_ref / m, ref_success_lo=rlo, ref_success_hi=rhi,
            success_diff=(k_pol - k_ref) / m, success_diff_lo=dlo, success_diff_hi=dhi,
            both_succeed=a, policy_only=b, ref_only=c, neither=d,
            mcnemar_p=mcnemar_exact_p(b, c),
        )  # fmt: skip
        per_tree["success"] = dict(zip(p.seeds, p.s_pol.tolist(), strict=True))
        per_tree["ref_success"] = dict(zip(p.seeds, p.s_ref.tolist(), strict=True))
        per_tree["success_diff"] = dict(zip(p.seeds, (p.s_pol - p.s_ref).tolist(), strict=True))
        both = (p.s_pol == 1) & (p.s_ref == 1)
        undefined = both & (np.isnan(p.v_pol) | np.isnan(p.v_ref))
        ok = both & ~undefined
        row["metric_undefined"] = int(undefined.sum())
        diffs = p.v_pol[ok] - p.v_ref[ok]
        row.update(_metric_block(diffs, p.v_pol[ok], p.v_ref[ok], st, ""))
        per_tree["mean_diff"] = dict(
            zip(np.array(p.seeds)[ok].tolist(), diffs.tolist(), strict=True)
        )
    else:
        for key in ("success", "success_lo", "success_hi", "ref_success", "ref_success_lo",
                    "ref_success_hi", "success_diff", "success_diff_lo", "success_diff_hi",
                    "mcnemar_p"):  # fmt: skip
            row[key] = nan
        for key in ("both_succeed", "policy_only", "ref_only", "neither", "metric_undefined"):
            row[key] = 0
        row.update(_metric_block(np.zeros(0), np.zeros(0), np.zeros(0), st, ""))
    pv, rv = _all_values(p, st)
    ok_all = ~(np.isnan(pv) | np.isnan(rv))
    row["metric_undefined_all"] = int((~ok_all).sum())
    diffs_all = pv[ok_all] - rv[ok_all]
    row.update(_metric_block(diffs_all, pv[ok_all], rv[ok_all], st, "_all"))
    per_tree["mean_diff_all"] = dict(
        zip(np.array(p.seeds)[ok_all].tolist(), diffs_all.tolist(), strict=True)
    )
    row["fail_value"] = _fail_text(st)
    return row, per_tree


def _fail_text(st: Settings) -> str:
    mode = st.fail_mode
    if mode == "cap":
        return (
            "cap (max_steps)" if st.column in _STEP_COLUMNS else "cap (max_steps × step_duration)"
        )
    if mode == "recorded":
        return "recorded value"
    return f"{float(mode):g}"


#: Counts a pooled row sums over its seeds.
_SUMMED = (
    "pairs", "dropped", "both_succeed", "policy_only", "ref_only", "neither", "metric_pairs",
    "metric_undefined", "fewer", "equal", "more", "metric_pairs_all", "metric_undefined_all",
    "fewer_all", "equal_all", "more_all",
)  # fmt: skip
#: Quantities of a pooled row (each also a column of the seed rows' per-tree values).
_POOLED = ("success", "ref_success", "success_diff", "mean_diff", "mean_diff_all")


def _pooled_row(
    name: str,
    n: int,
    members: Sequence[tuple[dict[str, Any], dict[str, dict[int, float]]]],
    st: Settings,
) -> dict[str, Any]:
    rows = [r for r, _ in members]
    out: dict[str, Any] = {
        "group": name,
        "policy": f"pooled ({len(rows)} seeds)",
        "n": n,
        "reference": st.reference,
        "target": rows[0]["target"],
        "ref_target": rows[0]["ref_target"],
        "metric": st.column,
        "seeds": "; ".join(sorted({r["seeds"] for r in rows})),
    }
    for key in _SUMMED:
        out[key] = sum(int(r[key]) for r in rows)
    out["dropped_why"] = "; ".join(
        f"{r['policy']}: {r['dropped_why']}" for r in rows if r["dropped_why"]
    )
    for q in _POOLED:
        values = {r["policy"]: pt.get(q, {}) for r, pt in members}
        # Undefined unless every seed has a value: a mean over some seeds is not the recipe's.
        if all(values.values()):
            est, lo, hi = two_level_interval(values, st.confidence)
        else:
            est, lo, hi = math.nan, math.nan, math.nan
        out[q] = est
        if q in ("success", "ref_success", "success_diff"):
            # A proportion: the interval also covers every seed's own (Wilson / Newcombe) one,
            # so that seeds all at 100 % do not give a zero-width interval, and stays in range.
            if not math.isnan(est):
                lo = min([lo, *(r[f"{q}_lo"] for r in rows)])
                hi = max([hi, *(r[f"{q}_hi"] for r in rows)])
                floor = -1.0 if q == "success_diff" else 0.0
                lo, hi = max(floor, lo), min(1.0, hi)
            out[f"{q}_lo"], out[f"{q}_hi"] = lo, hi
        else:
            sfx = q[len("mean_diff") :]
            out[f"mean_diff_t_lo{sfx}"], out[f"mean_diff_t_hi{sfx}"] = lo, hi
    out["fail_value"] = rows[0]["fail_value"]
    return out


def compare(rows: Sequence[Mapping[str, str]], settings: Settings) -> list[dict[str, Any]]:
    """Every result row (see the module doc): standalone policies first, then each group's
    seed rows and its pooled row, per N ascending. Raises :class:`PairingError`."""
    st = settings
    _check_confidence(st.confidence)
    if st.bootstrap < 1:
        raise PairingError(f"bootstrap resamples must be >= 1, got {st.bootstrap}")
    if isinstance(st.fail_mode, str) and st.fail_mode not in ("cap", "recorded"):
        raise PairingError(f"fail value {st.fail_mode!r} is not 'cap', 'recorded' or a number")
    if st.fail_mode == "cap" and st.column not in _STEP_COLUMNS + _TIME_COLUMNS:
        raise PairingError(
            f"metric {st.column!r} has no cap (only step and time columns do): give "
            "--fail-value recorded or a number"
        )
    known = list(dict.fromkeys(r["policy"] for r in rows))
    if st.reference not in known:
        raise PairingError(f"unknown reference policy {st.reference!r}: the CSVs hold {known}")
    groups: dict[str, list[str]] = {}
    for gname, pats in st.groups.items():
        members: list[str] = []
        for pat in pats:
            if _is_glob(pat):
                hit = [p for p in known if fnmatch.fnmatchcase(p, pat)]
            else:
                hit = [pat] if pat in known else []
            if not hit:
                raise PairingError(
                    f"group {gname!r}: {pat!r} matches no policy of the CSVs ({known})"
                )
            members += [p for p in hit if p not in members]
        if st.reference in members:
            raise PairingError(f"group {gname!r} contains the reference {st.reference!r}")
        if len(members) < 2:
            raise PairingError(
                f"group {gname!r} has {len(members)} member ({members}): a group is >= 2 "
                "training seeds"
            )
        for other, om in groups.items():
            if set(om) & set(members):
                raise PairingError(
                    f"policy {sorted(set(om) & set(members))[0]!r} is in groups {other!r} and "
                    f"{gname!r}"
                )
        groups[gname] = members
    grouped = {p for m in groups.values() for p in m}
    if st.policies is not None:
        for p in st.policies:
            if p not in known:
                raise PairingError(f"unknown policy {p!r}: the CSVs hold {known}")
            if p == st.reference:
                raise PairingError(f"policy {p!r} is the reference")
        standalone = [p for p in st.policies if p not in grouped]
    else:
        standalone = [p for p in known if p != st.reference and p not in grouped]
    if not standalone and not groups:
        raise PairingError(f"nothing to compare: the CSVs hold only the reference {st.reference!r}")
    involved = [st.reference, *standalone, *grouped]
    index = _index(rows, involved)
    col = st.column
    for r in rows:
        if r["policy"] not in involved:
            continue
        for need in (col, "success"):
            if need not in r:
                numeric = [k for k, v in r.items() if not k.startswith("_") and _is_number(v)]
                raise PairingError(
                    f"{r['_where']} ({r['policy']}): no {need!r} column (metric aliases "
                    f"{METRIC_ALIASES}; numeric columns there: {', '.join(numeric)})"
                )
    ref_sizes = sorted(n for p, n in index if p == st.reference)

    def sizes_of(policy: str) -> list[int]:
        have = sorted(n for p, n in index if p == policy)
        if st.sizes is None:
            return have
        for n in st.sizes:
            if n not in have:
                raise PairingError(f"policy {policy!r} has no episodes at N = {n} (has {have})")
        return sorted(st.sizes)

    def one(policy: str, n: int) -> tuple[dict[str, Any], dict[str, dict[int, float]]]:
        if n not in ref_sizes:
            raise PairingError(
                f"reference {st.reference!r} has no episodes at N = {n} (has {ref_sizes}); "
                "restrict with --sizes"
            )
        ref = index[(st.reference, n)]
        pol = index[(policy, n)]
        p = _pairs(pol, ref, policy, n, st)
        row, pt = _row(policy, n, p, st)
        row["target"] = pol[p.seeds[0]].row.get("target", "")
        row["ref_target"] = ref[p.seeds[0]].row.get("target", "")
        return row, pt

    out: list[dict[str, Any]] = []
    for policy in standalone:
        out += [one(policy, n)[0] for n in sizes_of(policy)]
    for gname, members in groups.items():
        sizes = sorted(set().union(*(sizes_of(m) for m in members)))
        for n in sizes:
            missing = [m for m in members if (m, n) not in index]
            if missing:
                raise PairingError(f"group {gname!r}: {missing[0]!r} has no episodes at N = {n}")
            got = [one(m, n) for m in members]
            for r, _ in got:
                r["group"] = gname
            out += [r for r, _ in got]
            out.append(_pooled_row(gname, n, got, st))
    for t in st.targets:  # against a seed row: a pooled row lacks the per-pair columns
        t.check(out[0], st.column)
    for r in out:
        _apply_targets(r, st)
    for gname in groups:  # pooled rows: how many seeds meet every target
        for r in out:
            if r["group"] == gname and r["policy"].startswith("pooled"):
                seeds = [s for s in out if s["group"] == gname and s["n"] == r["n"] and s is not r]
                r["seeds_meeting"] = sum(bool(s["meets"]) for s in seeds)
    return out


def _is_glob(pattern: str) -> bool:
    return any(ch in pattern for ch in "*?[")


def _is_number(text: Any) -> bool:
    try:
        _float(text)
    except (TypeError, ValueError):
        return False
    return True


def _apply_targets(row: dict[str, Any], st: Settings) -> None:
    if not st.targets:
        row["meets"] = ""
        row["missed"] = ""
        return
    missed = [str(t) for t in st.targets if not t.met(row, st.column)]
    row["meets"] = not missed
    row["missed"] = " ".join(missed)


# ---------------------------------------------------------------------------------- output
def _f(v: Any, spec: str) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    return format(v, spec)


def _ci(row: Mapping[str, Any], est: str, lo: str, hi: str, spec: str) -> str:
    if est not in row or (isinstance(row[est], float) and math.isnan(row[est])):
        return "n/a"
    bounds = (
        "" if math.isnan(row.get(lo, math.nan)) else f" [{_f(row[lo], spec)}, {_f(row[hi], spec)}]"
    )
    return f"{_f(row[est], spec)}{bounds}"


def _p(v: Any) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    return f"{v:.2g}" if v < 0.01 else f"{v:.2f}"


def markdown(rows: Sequence[Mapping[str, Any]], settings: Settings) -> str:
    """The rows as Markdown: a preamble saying what was compared, and one table."""
    st = settings
    if not rows:
        return ""
    name = metric_alias(st.column)
    pct = f"{st.confidence:.0%}"
    head = [
        "policy", "N", "pairs (dropped)", f"success [{pct} CI]", f"ref success [{pct} CI]",
        f"Δ success [{pct} CI]", "McNemar p",
        f"both succeeded: Δ {name} mean [t CI] [bootstrap CI]",
        f"Δ {name} median [bootstrap CI]", "fewer / equal / more", "sign p",
        f"all pairs: Δ {name} mean [t CI]", "fewer / equal / more (all)",
    ]  # fmt: skip
    if st.targets:
        head.append("meets " + ", ".join(map(str, st.targets)))
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for r in rows:
        pooled = bool(r["group"]) and str(r["policy"]).startswith("pooled")
        label = f"{r['group']}: {r['policy']}" if r["group"] else str(r["policy"])
        if r["target"] != r["ref_target"]:
            label += f" (target {r['target'] or 'none'})"
        both = _ci(r, "mean_diff", "mean_diff_t_lo", "mean_diff_t_hi", "+.2f")
        if not pooled and not math.isnan(r["mean_diff_boot_lo"]):
            both += f" [{r['mean_diff_boot_lo']:+.2f}, {r['mean_diff_boot_hi']:+.2f}]"
        fem = f"{r['fewer']} / {r['equal']} / {r['more']}"
        fem_all = f"{r['fewer_all']} / {r['equal_all']} / {r['more_all']}"
        cells = [
            label, str(r["n"]), f"{r['pairs']}" + (f" ({r['dropped']})" if r["dropped"] else ""),
            _ci(r, "success", "success_lo", "success_hi", ".3f"),
            _ci(r, "ref_success", "ref_success_lo", "ref_success_hi", ".3f"),
            _ci(r, "success_diff", "success_diff_lo", "success_diff_hi", "+.3f"),
            "–" if pooled else _p(r["mcnemar_p"]),
            f"{both} (n = {r['metric_pairs']})",
            "–" if pooled else _ci(r, "median_diff", "median_diff_boot_lo",
                                   "median_diff_boot_hi", "+.1f"),
            fem, "–" if pooled else _p(r["sign_p"]),
            _ci(r, "mean_diff_all", "mean_diff_t_lo_all", "mean_diff_t_hi_all", "+.2f")
            + f" (n = {r['metric_pairs_all']})",
            fem_all,
        ]  # fmt: skip
        if st.targets:
            verdict = "yes" if r["meets"] else f"no ({r['missed']})"
            if pooled:
                members = sum(1 for s in rows if s["group"] == r["group"] and s["n"] == r["n"]) - 1
                verdict = f"{r['seeds_meeting']}/{members} seeds; pooled {verdict}"
            cells.append(verdict)
        lines.append("| " + " | ".join(cells) + " |")
    seeds = sorted({str(r["seeds"]) for r in rows if not str(r["policy"]).startswith("pooled")})
    dropped = [
        f"{r['policy']} N = {r['n']}: {r['dropped_why']}"
        for r in rows
        if r["dropped"] and not (r["group"] and str(r["policy"]).startswith("pooled"))
    ]
    pre = [
        f"Paired by seed (the same initial tree) against **{st.reference}**; differences are "
        f"policy − {st.reference} (target {rows[0]['ref_target'] or 'none'}). Seeds: "
        f"{', '.join(seeds)}.",
        f"Success: Wilson {pct} intervals; Δ success: Newcombe's paired interval; McNemar exact p.",
        f"Metric **{name}** (`{st.column}`). *Both succeeded*: the pairs where both reached the "
        f"target (n = pairs used); mean with a t-interval and a percentile bootstrap interval, "
        f"median with a bootstrap interval (B = {st.bootstrap:,}, numpy default_rng seed "
        f"{st.bootstrap_seed}); fewer / equal / more = pairs where the policy's value is "
        "smaller / equal / larger; two-sided sign test over the untied pairs.",
        f"*All pairs*: every pair, a failure counted at {rows[0]['fail_value']}.",
    ]
    if any(r["group"] for r in rows):
        pre.append(
            "Groups: one row per training seed, then a pooled row: the mean of the seeds' values "
            "with an interval over seeds and trees (seed-level plus shared tree-level variance, "
            "Welch-Satterthwaite df); its counts are sums, its medians and p-values omitted."
        )
    pre.append("Dropped pairs: " + ("; ".join(dropped) if dropped else "none") + ".")
    return "\n".join(pre) + "\n\n" + "\n".join(lines)


# ------------------------------------------------------------------------------------- CLI
def _parse_group(text: str) -> tuple[str, tuple[str, ...]]:
    name, sep, rest = text.partition("=")
    items = tuple(s.strip() for s in rest.split(",") if s.strip())
    if not sep or not name.strip() or not items:
        raise argparse.ArgumentTypeError(
            f"expected NAME=POLICY,POLICY,... (names or glob patterns), got {text!r}"
        )
    return name.strip(), items


def _parse_fail(text: str) -> str | float:
    if text in ("cap", "recorded"):
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected cap, recorded or a number, got {text!r}"
        ) from None


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m evaluation.paired",
        description="Compare policies with a reference policy, paired by seed (the same initial "
        "tree), with 95 % confidence intervals; multi-seed groups get a pooled row.",
    )
    ap.add_argument("csv", nargs="+", help="results.csv files of python -m evaluation.benchmark")
    ap.add_argument("--reference", required=True, help="the reference policy, e.g. star")
    ap.add_argument("--policies", nargs="+", default=None, help="policies to compare (all others)")
    ap.add_argument("--sizes", nargs="+", type=int, default=None, help="swarm sizes (all)")
    ap.add_argument(
        "--metric",
        default="steps",
        help=f"{', '.join(f'{k} ({v})' for k, v in METRIC_ALIASES.items())}, or any numeric "
        "column (steps)",
    )
    ap.add_argument(
        "--fail-value",
        type=_parse_fail,
        default=None,
        help="what a failure counts as in the all-pairs section: cap (default for step/time "
        "metrics), recorded (default otherwise) or a number",
    )
    ap.add_argument(
        "--group",
        action="append",
        type=_parse_group,
        default=[],
        metavar="NAME=P1,P2,...",
        help="training seeds of one recipe: policy names or glob patterns (repeatable)",
    )
    ap.add_argument(
        "--target",
        action="append",
        default=[],
        metavar="EXPR",
        help="per-row target, e.g. 'success>=0.98' or 'steps_diff<=0' (repeatable)",
    )
    ap.add_argument("--confidence", type=float, default=0.95, help="interval level (0.95)")
    ap.add_argument("--bootstrap", type=int, default=10_000, help="bootstrap resamples (10000)")
    ap.add_argument("--bootstrap-seed", type=int, default=0, help="bootstrap generator seed (0)")
    ap.add_argument(
        "--allow-target-mismatch",
        action="store_true",
        help="compare policies whose targets differ (e.g. star against line)",
    )
    ap.add_argument("--csv-out", dest="csv_out", default=None, help="write the rows as CSV")
    ap.add_argument("--md", default=None, help="write the Markdown (also printed)")
    ap.add_argument("--json", default=None, help="write settings and rows as JSON")
    return ap


def _settings(args: argparse.Namespace) -> Settings:
    groups: dict[str, tuple[str, ...]] = {}
    for name, items in args.group:
        if name in groups:
            raise PairingError(f"group {name!r} given twice")
        groups[name] = items
    return Settings(
        reference=args.reference,
        metric=args.metric,
        fail_value=args.fail_value,
        confidence=args.confidence,
        bootstrap=args.bootstrap,
        bootstrap_seed=args.bootstrap_seed,
        allow_target_mismatch=args.allow_target_mismatch,
        targets=tuple(Target.parse(t) for t in args.target),
        policies=tuple(args.policies) if args.policies is not None else None,
        sizes=tuple(args.sizes) if args.sizes is not None else None,
        groups=groups,
    )


def _json_value(v: Any) -> Any:
    return None if isinstance(v, float) and math.isnan(v) else v


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point: 0, or 2 with ``error: ...`` on stderr for bad input."""
    args = _parser().parse_args(argv)
    try:
        st = _settings(args)
        rows = compare(load_rows(args.csv), st)
        text = markdown(rows, st)
    except PairingError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for r in rows:
        if r["dropped"] and not str(r["policy"]).startswith("pooled"):
            print(
                f"dropped {r['dropped']} pair(s) of {r['policy']} at N = {r['n']}: "
                f"{r['dropped_why']}",
                file=sys.stderr,
            )
    print(text)
    if args.csv_out:
        write_csv(rows, args.csv_out)
    if args.md:
        Path(args.md).write_text(text + "\n", encoding="utf-8")
    if args.json:
        doc = {
            "settings": {
                "csv": list(args.csv),
                "reference": st.reference,
                "metric": st.column,
                "fail_value": _fail_text(st),
                "confidence": st.confidence,
                "bootstrap": st.bootstrap,
                "bootstrap_seed": st.bootstrap_seed,
                "targets": [str(t) for t in st.targets],
                "groups": {k: list(v) for k, v in st.groups.items()},
            },
            "rows": [{k: _json_value(v) for k, v in r.items()} for r in rows],
        }
        Path(args.json).write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
