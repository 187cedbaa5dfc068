"""Aggregate benchmark rows (one per episode) into mean ± std per policy × size, as Markdown.

Contract
--------
* :func:`summarise` ``(rows)`` groups rows (dicts as :meth:`EpisodeRecord.row` gives them, or
  as read back from ``results.csv`` by :func:`read_csv`) by ``(policy, n)`` in first-seen order
  and returns one dict per group: ``episodes``, ``errors``, and for every quantity of
  :data:`QUANTITIES` a :class:`Stat` (mean, sample std, count of finite values). Undefined
  values (NaN, empty) are left out of a statistic, never counted as zero: time to topology is
  averaged over the episodes that reached it; ``count`` says over how many.
* :func:`markdown_table` renders the groups as a GitHub Markdown table (``mean ± std``,
  ``n/a`` where no episode defines the quantity, rates as ``k/m``); :func:`write_summary`
  writes ``summary.md`` with the table and the definitions it rests on.
* :func:`write_csv` / :func:`read_csv` write and read ``results.csv`` (header = union of the
  rows' keys in first-seen order; floats in ``repr`` precision; ``nan`` for undefined).
  :func:`write_csv` replaces the file atomically (a temporary file, then ``os.replace``), so a
  reader or a crash never sees half a file.
* :class:`RowJournal` appends rows to a CSV file one by one as they come, each flushed to the
  OS before :meth:`RowJournal.append` returns, so a process killed at any point leaves every
  appended row on disk as valid CSV (the benchmark's ``results.partial.csv``).
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "QUANTITIES",
    "RowJournal",
    "Stat",
    "markdown_table",
    "read_csv",
    "summarise",
    "write_csv",
    "write_summary",
]

#: Column of the summary table -> (row key, number format). Rates are handled separately.
QUANTITIES: dict[str, tuple[str, str]] = {
    "t topology [s]": ("topology_time", ".1f"),
    "steps topology": ("topology_step", ".0f"),
    "rounds topology": ("topology_rounds", ".1f"),
    "t arrangement [s]": ("arrangement_time", ".1f"),
    "t at rest [s]": ("rest_time", ".1f"),
    "formation error at rest": ("rest_formation_error", ".3f"),
    "ops committed": ("ops_committed_to_topology", ".1f"),
    "lower bound": ("lower_bound", ".1f"),
    "ops / bound": ("ops_ratio", ".2f"),
    "started": ("ops_started", ".1f"),
    "aborted": ("ops_aborted", ".1f"),
    "rejected": ("ops_rejected", ".1f"),
    "final λ2 tree": ("final_lambda2_tree", ".4f"),
    "final λ2 graph": ("final_lambda2_graph", ".3f"),
    "final coverage [m²]": ("final_coverage", ".1f"),
    "min λ2 tree": ("min_lambda2_tree", ".4f"),
    "link losses": ("link_losses", ".0f"),
}
_RATES = {"success": "success", "arranged": "arranged"}


@dataclass(frozen=True)
class Stat:
    """Mean, sample standard deviation (``ddof = 1``; 0 for one value) and count of values."""

    mean: float
    std: float
    count: int

    @classmethod
    def of(cls, values: Iterable[Any]) -> Stat:
        """The statistic of the finite values among ``values`` (NaN mean and std if none)."""
        v = np.array([_num(x) for x in values], dtype=np.float64)
        v = v[np.isfinite(v)]
        if v.size == 0:
            return cls(math.nan, math.nan, 0)
        return cls(float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0, int(v.size))

    def format(self, spec: str) -> str:
        """``"mean ± std"`` in ``spec``, ``"mean"`` for one value, ``"n/a"`` for none."""
        if self.count == 0:
            return "n/a"
        if self.count == 1:
            return format(self.mean, spec)
        return f"{format(self.mean, spec)} ± {format(self.std, spec)}"


def _num(x: Any) -> float:
    if x is None or x == "":
        return math.nan
    if isinstance(x, bool):
        return float(x)
    if isinstance(x, str):
        if x in ("True", "False"):
            return float(x == "True")
        return float(x)
    return float(x)


def summarise(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Group ``rows`` by ``(policy, n)`` and compute every statistic (see the module doc)."""
    groups: dict[tuple[str, int], list[Mapping[str, Any]]] = {}
    for r in rows:
        if "policy" not in r or "n" not in r:
            raise ValueError(f"row lacks 'policy' or 'n': {sorted(r)}")
        groups.setdefault((str(r["policy"]), int(_num(r["n"]))), []).append(r)
    out = []
    for (policy, n), rs in groups.items():
        ok = [r for r in rs if not r.get("error")]
        g: dict[str, Any] = {
            "policy": policy,
            "n": n,
            "target": str(rs[0].get("target", "")),
            "episodes": len(rs),
            "errors": len(rs) - len(ok),
        }
        for name, key in _RATES.items():
            g[name] = Stat.of(r.get(key, math.nan) for r in ok)
        for _, (key, _fmt) in QUANTITIES.items():
            g[key] = Stat.of(r.get(key, math.nan) for r in ok)
        out.append(g)
    return out


def _rate(s: Stat, episodes: int) -> str:
    if s.count == 0:
        return "n/a"
    return f"{round(s.mean * s.count)}/{episodes}"


def markdown_table(groups: Sequence[Mapping[str, Any]]) -> str:
    """The summary groups as one Markdown table (one line per policy × size)."""
    head = ["policy", "target", "N", "episodes", "success", "arranged", *QUANTITIES]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for g in groups:
        cells = [str(g["policy"]), str(g["target"]), str(g["n"])]
        ep = f"{g['episodes']}" + (f" ({g['errors']} failed)" if g["errors"] else "")
        cells.append(ep)
        cells += [_rate(g[k], g["episodes"]) for k in _RATES]
        cells += [g[key].format(fmt) for key, fmt in QUANTITIES.values()]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


_NOTES = """\
Definitions (docs/evaluation.md): *success* = the tree became the target topology with no link
loss; *arranged* = afterwards the formation was also geometrically done (path: every degree-2
robot within {straight} deg of 180 deg; star: every hub gap within {even:.0%} of 2pi/(N-1)) and
λ2 of the R_range disk graph changed by less than {eps:g} (relative) over {window:g} s; *at rest* =
the target tree, λ2 settled, and no robot moved more than {rest:g} R_range in that window (the
controller's equilibrium, met or not: *formation error at rest* is the path's worst angle
deviation in degrees or the star's worst relative gap deviation). Times are
simulated seconds after reset, averaged over the episodes that reached them; *rounds* is the
longest chain of committed operations that share robots (critical path). *ops committed* counts
operations committed up to the topology; *lower bound* is internal_nodes - 1 (star) or
excess_degree (path) of the initial tree. mean ± sample std over episodes; n/a = undefined for
every episode (e.g. no target)."""


def write_summary(
    rows: Sequence[Mapping[str, Any]],
    path: str | Path,
    *,
    title: str = "Benchmark summary",
    preamble: str = "",
) -> str:
    """Write ``summary.md`` (title, preamble, table, definitions) and return the table."""
    groups = summarise(rows)
    table = markdown_table(groups)
    first = rows[0] if rows else {}

    def crit(key: str, default: float) -> float:
        v = _num(first.get(key, default))
        return default if math.isnan(v) else v

    notes = _NOTES.format(
        straight=crit("crit_straight_tol_deg", 10.0),
        even=crit("crit_even_tol_rel", 0.2),
        eps=crit("crit_settle_eps", 0.01),
        window=crit("crit_settle_window_s", 5.0),
        rest=crit("crit_rest_tol_rel", 0.01),
    )
    text = f"# {title}\n\n" + (preamble.strip() + "\n\n" if preamble else "") + table
    text += "\n\n" + notes + "\n"
    Path(path).write_text(text, encoding="utf-8")
    return table


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else repr(v)
    if isinstance(v, np.floating):
        return _cell(float(v))
    if isinstance(v, np.integer):
        return str(int(v))
    return str(v)


def _header(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    header: list[str] = []
    seen: set[str] = set()
    for r in rows:
        for k in r:
            if k not in seen:
                seen.add(k)
                header.append(k)
    return header


def write_csv(rows: Sequence[Mapping[str, Any]], path: str | Path) -> list[str]:
    """Write ``rows`` as CSV, replacing ``path`` atomically; returns the header."""
    path = Path(path)
    header = _header(rows)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in rows:
            w.writerow([_cell(r.get(k, "")) for k in header])
    os.replace(tmp, path)
    return header


class RowJournal:
    """A CSV file that grows by one flushed row per :meth:`append` (see the module doc).

    Opening truncates (creates) ``path``, so an unwritable path raises ``OSError`` before any
    row exists. The header is the union of the appended rows' keys in first-seen order (as
    :func:`write_csv`); a row that brings a new key rewrites the file with the wider header
    (atomically), any other row is appended as one line.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.rows: list[Mapping[str, Any]] = []
        self._header: list[str] = []
        self._file: Any = open(self.path, "w", newline="", encoding="utf-8")

    def append(self, row: Mapping[str, Any]) -> None:
        """Add ``row`` to the file and flush it."""
        if self._file is None:
            raise ValueError(f"the journal {str(self.path)!r} is closed")
        self.rows.append(row)
        if any(k not in self._header for k in row):
            self._file.close()
            self._header = write_csv(self.rows, self.path)
            self._file = open(self.path, "a", newline="", encoding="utf-8")
        else:
            csv.writer(self._file).writerow([_cell(row.get(k, "")) for k in self._header])
        self._file.flush()

    def close(self) -> None:
        """Close the file (it stays on disk)."""
        if self._file is not None:
            self._file.close()
            self._file = None


def read_csv(path: str | Path) -> list[dict[str, str]]:
    """Read ``results.csv`` back as a list of string-valued dicts (:func:`summarise` takes them)."""
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))
