"""Per-step recording of an episode and the measurements taken from it.

Contract
--------
Pure functions of a tree and positions (no env, no policy), each tested on hand-built cases:

* Formation geometry. :func:`bearing_gaps` -- the counter-clockwise angular gaps between a
  robot's tree neighbours. :func:`straightness_error` -- the largest deviation (degrees) from
  180° of the angle at a degree-2 robot of a path. :func:`evenness_error` -- the largest
  relative deviation of the hub's gaps from ``2π / (N - 1)`` in a star.
  :func:`spread_error` -- the same relative measure at every robot of degree >= 2 of any tree
  (for a given target tree). Each raises ``ValueError`` if the tree is not of the kind asked.
* :class:`Target` -- what a policy is asked to reach (``"star"``, ``"path"``, or a labelled
  ``"tree"``): :meth:`Target.reached` ("topology transformed") and
  :meth:`Target.formation_error` / :meth:`Target.formation_done` (the geometric half of
  "arrangement finished") under :class:`ArrangementCriteria`.
* :func:`settled` -- λ2 of the disk graph has settled: over the trailing window every value is
  within ``eps`` (relative) of the latest one.
* :func:`operation_rounds` -- the critical path of committed operations: an operation's round
  is 1 + the largest round of the earlier-committed operations it shares a robot with.
* :func:`link_losses`, :func:`disk_graph_adjacency`, :func:`disk_graph_lambda2`,
  :func:`disk_graph_connected`, :func:`degree_counts`, :func:`star_lower_bound`,
  :func:`path_lower_bound`.

:class:`EpisodeRecorder` takes one sample per env step (tree, positions, time, cumulative
operation counters, operations committed in the step) and computes every measurement on the
fly; :meth:`EpisodeRecorder.finish` returns an :class:`EpisodeRecord` -- the per-step series,
the scalar measurements and :meth:`EpisodeRecord.row` (one CSV row).

Definitions (also in ``docs/evaluation.md``)
--------------------------------------------
* **Topology transformed** at the first sample whose tree is the target topology.
* **Arrangement finished** at the first sample at or after that at which (a) the tree is still
  the target, (b) its formation error is within tolerance -- a path: every degree-2 robot's
  angle within ``straight_tol_deg`` of 180°; a star: every gap at the hub within
  ``even_tol_rel * 2π/(N-1)`` of ``2π/(N-1)``; a given tree: every robot of degree ``d >= 2``
  has its gaps within ``even_tol_rel * 2π/d`` of ``2π/d`` (the controller's bearing spreading
  drives all three), and (c) λ2 of the ``R_range`` disk graph has settled over the last
  ``settle_window_s`` seconds.
* **Formation at rest** (secondary, always reported): the first sample at or after the topology
  at which the tree is the target, λ2 of the disk graph has settled and no robot moved more
  than ``rest_tol_rel * R_range`` over the settle window -- the controller's equilibrium,
  whether or not it meets the tolerance (``rest_formation_error`` says how close it came).
* **Rounds** of an operation: see :func:`operation_rounds`; rounds to topology is the largest
  round among the operations committed up to the topology sample.
* **Link loss**: a tree edge longer than ``R_range`` at a sample (the world also checks every
  tick and raises; the runner counts such a raise as one loss and ends the episode).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from swarm_env.tasks import Goal, goals
from swarm_env.tasks.coverage import convex_hull_area, coverage_area
from swarm_env.tasks.lambda2 import path_lower_bound, star_lower_bound
from swarm_env.topology.spectral import algebraic_connectivity, algebraic_connectivity_of
from swarm_env.topology.tree import Tree

__all__ = [
    "ARRANGEMENTS",
    "GEOMETRY_SERIES",
    "SERIES",
    "ArrangementCriteria",
    "EpisodeRecord",
    "EpisodeRecorder",
    "Target",
    "bearing_gaps",
    "degree_counts",
    "disk_graph_adjacency",
    "disk_graph_connected",
    "disk_graph_lambda2",
    "evenness_error",
    "link_losses",
    "operation_rounds",
    "path_lower_bound",
    "settled",
    "spread_error",
    "star_lower_bound",
    "straightness_error",
]

_TWO_PI = 2.0 * math.pi

#: Per-step series of an :class:`EpisodeRecord`, in column order (one sample per env step,
#: sample 0 is the state after ``reset``).
SERIES: tuple[str, ...] = (
    "time",  # simulated seconds
    "step",  # env steps since reset
    "lambda2_tree",
    "lambda2_graph",  # λ2 of the R_range disk graph
    "coverage",  # union of sensing disks, m^2
    "hull_area",  # convex hull of the positions, m^2
    "deg1",  # robots of degree 1
    "deg2",  # robots of degree 2
    "deg_ge2",  # robots of degree >= 2
    "deg_ge3",  # robots of degree >= 3
    "max_degree",
    "n_pending",
    "started",  # cumulative operation counters
    "committed",
    "aborted",
    "rejected",
    "illegal",
    "rounds",  # critical path of the operations committed so far
    "link_losses",  # tree edges longer than R_range at this sample
    "disk_connected",  # 1 if the R_range disk graph is connected
    "target_reached",  # 1 if the tree is the target topology (0 without a target)
    "formation_error",  # Target.formation_error while the target holds, NaN otherwise
)

#: The series that describe the swarm's geometry rather than its tree (the costly ones at
#: large N; see ``EpisodeRecorder.sample_geometry``).
GEOMETRY_SERIES: tuple[str, ...] = ("lambda2_graph", "disk_connected", "coverage", "hull_area")


# ---------------------------------------------------------------------------- validation
def _points(positions: Any, n: int | None = None) -> np.ndarray:
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise ValueError(f"positions must be an (N, 2) array, got shape {pos.shape}")
    if n is not None and pos.shape[0] != n:
        raise ValueError(f"positions has {pos.shape[0]} rows but the tree has {n} nodes")
    if not np.all(np.isfinite(pos)):
        raise ValueError("positions must be finite")
    return pos


def _positive(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.number):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} = {value!r} is invalid: {name} must be finite and > 0")
    return v


# ---------------------------------------------------------------------------- geometry
def bearing_gaps(positions: Any, center: int, neighbors: Sequence[int]) -> np.ndarray:
    """Counter-clockwise angular gaps (radians) between ``center``'s neighbours.

    Parameters
    ----------
    positions : (N, 2) array_like
    center : int
    neighbors : sequence of int
        At least one; none may sit exactly on ``center``.

    Returns
    -------
    (len(neighbors),) float64 ndarray
        Gaps between consecutive neighbours sorted by bearing, the last one wrapping around;
        they sum to ``2π``. One neighbour gives ``[2π]``.

    Raises
    ------
    ValueError
        If ``neighbors`` is empty or a neighbour coincides with ``center``.
    """
    pos = _points(positions)
    nb = np.asarray(neighbors, dtype=np.intp)
    if nb.size == 0:
        raise ValueError(f"robot {center} has no neighbours: its bearing gaps are undefined")
    d = pos[nb] - pos[center]
    if np.any((d[:, 0] == 0.0) & (d[:, 1] == 0.0)):
        raise ValueError(f"a neighbour of robot {center} is at its position: bearing undefined")
    ang = np.sort(np.arctan2(d[:, 1], d[:, 0]))
    gaps = np.empty_like(ang)
    gaps[:-1] = np.diff(ang)
    gaps[-1] = _TWO_PI - (ang[-1] - ang[0])
    return gaps


def _relative_gap_error(gaps: np.ndarray) -> float:
    ideal = _TWO_PI / len(gaps)
    return float(np.max(np.abs(gaps - ideal)) / ideal)


def straightness_error(tree: Tree, positions: Any) -> float:
    """Largest deviation (degrees) from 180° of the angle at a degree-2 robot of a path.

    The angle at robot ``i`` with neighbours ``a, b`` is the angle between ``a - i`` and
    ``b - i``, in ``[0°, 180°]``; a straight path has error 0. Paths with no degree-2 robot
    (``N <= 2``) give 0.

    Raises
    ------
    ValueError
        If ``tree`` is not a path, or ``positions`` does not match it.
    """
    pos = _points(positions, tree.n)
    deg = tree.degrees()
    if tree.n >= 2 and deg.max() > 2:
        raise ValueError(
            f"straightness is defined for a path; robot {int(deg.argmax())} has "
            f"degree {int(deg.max())}"
        )
    mids = np.flatnonzero(deg == 2)
    if mids.size == 0:
        return 0.0
    nb = np.array([tree.neighbors(int(i)) for i in mids], dtype=np.intp)
    u = pos[nb[:, 0]] - pos[mids]
    v = pos[nb[:, 1]] - pos[mids]
    # atan2(|u x v|, u . v) is accurate near 180°, where arccos of the cosine is not.
    ang = np.degrees(np.arctan2(np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]), np.sum(u * v, 1)))
    return float(np.max(180.0 - ang))


def _hub(tree: Tree) -> int:
    deg = tree.degrees()
    hub = int(deg.argmax())
    if tree.n >= 3 and deg[hub] != tree.n - 1:
        raise ValueError(
            f"evenness is defined for a star; the largest degree is {int(deg[hub])}, "
            f"not N - 1 = {tree.n - 1}"
        )
    return hub


def evenness_error(tree: Tree, positions: Any) -> float:
    """Largest relative deviation of the star hub's angular gaps from ``2π / (N - 1)``.

    ``max_g |g - 2π/(N-1)| / (2π/(N-1))`` over the hub's ``N - 1`` gaps (:func:`bearing_gaps`);
    0 for an even star and for ``N <= 2``.

    Raises
    ------
    ValueError
        If ``tree`` is not a star, or ``positions`` does not match it.
    """
    pos = _points(positions, tree.n)
    if tree.n <= 2:
        return 0.0
    hub = _hub(tree)
    return _relative_gap_error(bearing_gaps(pos, hub, tree.neighbors(hub)))


def spread_error(tree: Tree, positions: Any) -> float:
    """Largest relative gap deviation ``|g - 2π/d| / (2π/d)`` over every robot of degree ``d >= 2``.

    The evenness of any tree's layout: for a star it equals :func:`evenness_error`; for a path
    it is the straightness error in units of 180°. 0 when no robot has degree >= 2.
    """
    pos = _points(positions, tree.n)
    worst = 0.0
    for i in np.flatnonzero(tree.degrees() >= 2):
        worst = max(worst, _relative_gap_error(bearing_gaps(pos, int(i), tree.neighbors(int(i)))))
    return worst


# ---------------------------------------------------------------------------- targets
@dataclass(frozen=True)
class ArrangementCriteria:
    """Tolerances of "arrangement finished".

    Parameters
    ----------
    straight_tol_deg : float
        A path is straight when every degree-2 robot's angle is within this of 180° (10°).
    even_tol_rel : float
        A star (or a given tree) is even when every gap is within ``even_tol_rel`` times its
        ideal ``2π/d`` (0.2).
    settle_window_s : float
        λ2 of the disk graph must have settled over this many seconds (5.0).
    settle_eps : float
        ... to within this relative change (0.01). With unit weights the disk-graph λ2 changes
        only when a pair crosses ``R_range``, so this means "no pair crossed in the window".
    rest_tol_rel : float
        For the secondary "formation at rest" time: no robot moved more than
        ``rest_tol_rel * R_range`` over the settle window (0.01, 2.5 cm at ``R_range = 2.5``).
    """

    straight_tol_deg: float = 10.0
    even_tol_rel: float = 0.2
    settle_window_s: float = 5.0
    settle_eps: float = 0.01
    rest_tol_rel: float = 0.01

    def __post_init__(self) -> None:
        for name in (
            "straight_tol_deg",
            "even_tol_rel",
            "settle_window_s",
            "settle_eps",
            "rest_tol_rel",
        ):
            _positive(name, getattr(self, name))
        if self.straight_tol_deg >= 180:
            raise ValueError(f"straight_tol_deg = {self.straight_tol_deg} must be < 180")

    def window_steps(self, step_duration: float) -> int:
        """The settle window in env steps, ``ceil(settle_window_s / step_duration)``."""
        return max(
            1, math.ceil(self.settle_window_s / _positive("step_duration", step_duration) - 1e-9)
        )


#: Formation criteria by name (``Goal.arrangement``): the error and the
#: :class:`ArrangementCriteria` field that bounds it.
ARRANGEMENTS: dict[str, tuple[Any, str]] = {
    "straightness": (straightness_error, "straight_tol_deg"),
    "evenness": (evenness_error, "even_tol_rel"),
    "spread": (spread_error, "even_tol_rel"),
}


@dataclass(frozen=True)
class Target:
    """The topology a policy pursues.

    Parameters
    ----------
    kind : {"star", "path", "tree"}
        A task's goal kind (``"star"`` / ``"path"``: any star / path counts, the rules do not
        choose labels; its formation criterion and lower bound come from the
        :class:`~swarm_env.tasks.Goal`), or ``"tree"``: exactly ``tree`` (labelled), measured
        by :func:`spread_error`, no lower bound.
    tree : Tree or None
        Required for ``"tree"``; for a goal kind an optional labelled instance (e.g. the
        planner's goal), in which case only that one counts.
    """

    kind: str
    tree: Tree | None = None

    def __post_init__(self) -> None:
        kinds = (*goals(), "tree")  # read now: a task registered later counts too
        if self.kind not in kinds:
            raise ValueError(f"target kind {self.kind!r} is invalid: must be one of {kinds}")
        if self.tree is not None and not isinstance(self.tree, Tree):
            raise TypeError(f"target tree must be a Tree, got {type(self.tree).__name__}")
        if self.kind == "tree" and self.tree is None:
            raise ValueError("target kind 'tree' needs the target tree")
        if self.tree is not None and self.goal is not None and not self.goal.reached(self.tree):
            kind = self.kind
            raise ValueError(f"target kind {kind!r} was given a tree that is not a {kind}")

    @property
    def goal(self) -> Goal | None:
        """The task goal of this kind; ``None`` for ``"tree"``."""
        return goals().get(self.kind)

    @property
    def label(self) -> str:
        """``"star"``, ``"path"`` or ``"tree"``."""
        return self.kind

    def reached(self, tree: Tree) -> bool:
        """Whether ``tree`` is the target topology."""
        if self.tree is not None:
            return tree == self.tree
        assert self.goal is not None  # "tree" always has its tree
        return self.goal.reached(tree)

    def _arrangement(self) -> tuple[Any, str]:
        return ARRANGEMENTS[self.goal.arrangement if self.goal is not None else "spread"]

    def formation_error(self, tree: Tree, positions: Any) -> float:
        """The goal's formation error (straightness in degrees for a path, evenness for a
        star, both relative), or the spread for a given tree."""
        return self._arrangement()[0](tree, positions)

    def tolerance(self, criteria: ArrangementCriteria) -> float:
        """The bound on :meth:`formation_error` for this kind."""
        return getattr(criteria, self._arrangement()[1])

    def lower_bound(self, initial: Tree) -> int | None:
        """Operations any sequence needs from ``initial``: star ``internal_nodes - 1``, path
        ``excess_degree``; ``None`` for a given tree (no bound is known)."""
        return self.goal.lower_bound(initial) if self.goal is not None else None


# ---------------------------------------------------------------------------- time series
def settled(values: Sequence[float] | np.ndarray, window: int, eps: float) -> bool:
    """Whether the last ``window + 1`` values all lie within ``eps`` (relative) of the last one.

    ``max_{s in [t - window, t]} |v_s - v_t| <= eps * |v_t|``. Fewer than ``window + 1``
    values: not settled. A last value of 0 (a disconnected disk graph) is settled only if
    the whole window is exactly 0.

    Raises
    ------
    ValueError
        If ``window < 1`` or ``eps <= 0``.
    """
    if int(window) != window or window < 1:
        raise ValueError(f"window must be an integer >= 1, got {window!r}")
    _positive("eps", eps)
    if len(values) < window + 1:
        return False
    w = np.asarray(values[-(window + 1) :], dtype=np.float64)
    last = w[-1]
    return bool(np.max(np.abs(w - last)) <= eps * abs(last))


def operation_rounds(
    involved: Iterable[Iterable[int]], last: dict[int, int] | None = None
) -> np.ndarray:
    """Round of each committed operation, in commit order (the critical path).

    ``round(op) = 1 + max(round(p))`` over the earlier-committed operations ``p`` that share a
    robot with ``op``'s involved set (0 if none): operations on disjoint robots run in parallel,
    one that touches a robot waits for the last one that touched it. The longest chain is
    ``rounds.max()``.

    Parameters
    ----------
    involved : iterable of iterables of int
        Each committed operation's involved robots (``Operation.involved`` on the tree it was
        applied to), in commit order. Operations committed in the same tick lock disjoint
        robots, so their relative order does not change the result.
    last : dict, optional
        Robot -> round of the last earlier operation that touched it, to continue a sequence
        whose start was already counted (updated in place); default empty.

    Returns
    -------
    (M,) int64 ndarray

    Raises
    ------
    ValueError
        If an involved set is empty or holds a negative robot.
    """
    if last is None:
        last = {}  # robot -> round of the last operation that touched it
    out = []
    for k, inv in enumerate(involved):
        robots = [int(r) for r in inv]
        if not robots:
            raise ValueError(f"operation {k} has an empty involved set")
        if min(robots) < 0:
            raise ValueError(f"operation {k} involves a negative robot id {min(robots)}")
        # The last op on each robot has the largest round among those on it (rounds grow
        # along every robot's history), so the max over last rounds is the max over all.
        r = 1 + max(last.get(x, 0) for x in robots)
        for x in robots:
            last[x] = r
        out.append(r)
    return np.asarray(out, dtype=np.int64)


# ---------------------------------------------------------------------------- graphs
def link_losses(positions: Any, edges: Any, R_range: float) -> int:
    """Number of tree edges longer than ``R_range`` (a lost link)."""
    pos = _points(positions)
    R = _positive("R_range", R_range)
    e = np.asarray(edges, dtype=np.intp).reshape(-1, 2)
    if e.size and (e.min() < 0 or e.max() >= len(pos)):
        raise ValueError(f"edges refer to robots outside 0..{len(pos) - 1}")
    d = np.hypot(*(pos[e[:, 0]] - pos[e[:, 1]]).T) if len(e) else np.zeros(0)
    return int(np.count_nonzero(d > R))


def disk_graph_adjacency(positions: Any, R_range: float) -> sp.csr_array:
    """Unit-weight adjacency of the disk graph: an edge for each pair at most ``R_range`` apart."""
    pos = _points(positions)
    R = _positive("R_range", R_range)
    n = len(pos)
    pairs = cKDTree(pos).query_pairs(R, output_type="ndarray") if n else np.zeros((0, 2), int)
    rows = np.r_[pairs[:, 0], pairs[:, 1]]
    cols = np.r_[pairs[:, 1], pairs[:, 0]]
    return sp.csr_array((np.ones(len(rows)), (rows, cols)), shape=(n, n))


def disk_graph_lambda2(positions: Any, R_range: float) -> float:
    """λ2 of the unit-weight ``R_range`` disk graph (0 when it is disconnected).

    Raises
    ------
    ValueError
        With fewer than 2 robots.
    """
    adj = disk_graph_adjacency(positions, R_range)
    if adj.shape[0] < 2:
        raise ValueError("λ2 needs at least 2 robots")
    return float(algebraic_connectivity_of(adj))


def disk_graph_connected(positions: Any, R_range: float) -> bool:
    """Whether the ``R_range`` disk graph is connected."""
    adj = disk_graph_adjacency(positions, R_range)
    return bool(csgraph.connected_components(adj, directed=False, return_labels=False) == 1)


def degree_counts(tree: Tree) -> tuple[int, int, int, int]:
    """``(deg == 1, deg == 2, deg >= 2, deg >= 3)`` robot counts of ``tree``."""
    d = tree.degrees()
    return (
        int(np.count_nonzero(d == 1)),
        int(np.count_nonzero(d == 2)),
        int(np.count_nonzero(d >= 2)),
        int(np.count_nonzero(d >= 3)),
    )


# ---------------------------------------------------------------------------- the record
@dataclass
class EpisodeRecord:
    """One episode's measurements.

    Attributes
    ----------
    meta : dict
        What was run: ``policy``, ``centralised``, ``n``, ``seed``, ``target`` (kind or
        ``"none"``), ``distances``, ``R_range``, ``R_mission``, ``R_transfer``,
        ``step_duration``, ``max_steps``, and the :class:`ArrangementCriteria` fields.
    series : dict of str -> ndarray
        :data:`SERIES`, one entry per sample.
    measures : dict of str -> float or int
        Scalars (NaN where undefined); see :meth:`EpisodeRecorder.finish`.
    op_rounds : (M,) int64 ndarray
        Round of each committed operation, in commit order.
    initial_positions, final_positions : (N, 2) float64 ndarray
    initial_edges, final_edges : (N - 1, 2) int64 ndarray
    trajectory : (T, N, 2) float32 ndarray or None
        Positions at every sample, when recorded.
    """

    meta: dict[str, Any]
    series: dict[str, np.ndarray]
    measures: dict[str, float]
    op_rounds: np.ndarray
    initial_positions: np.ndarray
    final_positions: np.ndarray
    initial_edges: np.ndarray
    final_edges: np.ndarray
    trajectory: np.ndarray | None = None

    def row(self) -> dict[str, Any]:
        """``meta`` and ``measures`` as one flat CSV row (meta first)."""
        return {**self.meta, **self.measures}


@dataclass
class EpisodeRecorder:
    """Accumulates one sample per env step and derives the measurements.

    Parameters
    ----------
    target : Target or None
        ``None`` for policies that pursue no topology (success and times are NaN).
    R_range : float
        Communication range (link losses, disk graph).
    r_sense : float
        Sensing radius of the coverage disks.
    step_duration : float
        Seconds per env step (the settle window is counted in steps).
    criteria : ArrangementCriteria
    record_trajectory : bool
        Keep every sample's positions (``float32``) for trajectory plots.
    sample_geometry : bool
        Compute the swarm-geometry series (:data:`GEOMETRY_SERIES`: λ2 of the disk graph, its
        connectivity, coverage and hull area) at every sample (default). ``False`` computes
        them at the first and the last sample only (NaN between; ``min_lambda2_graph`` and
        ``disconnected_samples`` are then NaN) and never detects arrangement or rest, which
        need them: for long runs at large N, where they cost most of a step (the dense λ2 of
        the disk graph is O(N³)).
    """

    target: Target | None
    R_range: float
    r_sense: float
    step_duration: float
    criteria: ArrangementCriteria = field(default_factory=ArrangementCriteria)
    record_trajectory: bool = False
    sample_geometry: bool = True

    def __post_init__(self) -> None:
        _positive("R_range", self.R_range)
        _positive("r_sense", self.r_sense)
        self._window = self.criteria.window_steps(self.step_duration)
        self._rows: dict[str, list[float]] = {k: [] for k in SERIES}
        self._rounds = np.zeros(0, np.int64)
        self._last_round: dict[int, int] = {}
        self._traj: list[np.ndarray] = []
        self._first_positions: np.ndarray | None = None
        self._first_tree: Tree | None = None
        self._last_positions: np.ndarray | None = None
        self._last_tree: Tree | None = None
        self.topology_index: int | None = None
        self.arrangement_index: int | None = None
        self.rest_index: int | None = None
        self._recent: deque[np.ndarray] = deque(maxlen=self._window + 1)
        self._committed_at_topology: int | None = None
        self._extra_losses = 0

    @property
    def n_samples(self) -> int:
        """Samples taken so far."""
        return len(self._rows["time"])

    @property
    def finished(self) -> bool:
        """ "Topology transformed", "arrangement finished" and "formation at rest" were seen."""
        return self.arrangement_index is not None and self.rest_index is not None

    def add_commits(self, involved: Iterable[Iterable[int]]) -> None:
        """Append the involved sets of operations committed since the last sample, in order."""
        new = [frozenset(int(x) for x in inv) for inv in involved]
        if new:
            self._rounds = np.concatenate([self._rounds, operation_rounds(new, self._last_round)])

    def add_violation(self) -> None:
        """Count a connectivity violation the world raised between samples as one link loss."""
        self._extra_losses += 1

    def record(
        self,
        *,
        time: float,
        step: int,
        tree: Tree,
        positions: Any,
        counters: Mapping[str, int],
        n_pending: int,
    ) -> None:
        """Take one sample (after ``reset`` or a step).

        ``counters`` holds the cumulative ``started, committed, aborted, rejected, illegal``.
        """
        pos = _points(positions, tree.n)
        rows = self._rows
        if self._first_positions is None:
            self._first_positions = pos.copy()
            self._first_tree = tree
        self._last_positions = pos.copy()
        self._last_tree = tree
        if self.record_trajectory:
            self._traj.append(pos.astype(np.float32))
        self._recent.append(pos.copy())
        d1, d2, d2p, d3p = degree_counts(tree)
        geometry = (
            self._geometry(pos)
            if self.sample_geometry or self.n_samples == 0
            else dict.fromkeys(GEOMETRY_SERIES, math.nan)
        )
        values: dict[str, float] = {
            "time": float(time),
            "step": int(step),
            "lambda2_tree": float(algebraic_connectivity(tree)),
            **geometry,
            "deg1": d1,
            "deg2": d2,
            "deg_ge2": d2p,
            "deg_ge3": d3p,
            "max_degree": int(tree.degrees().max()),
            "n_pending": int(n_pending),
            "rounds": int(self._rounds.max()) if self._rounds.size else 0,
            "link_losses": link_losses(pos, tree.edge_array(), self.R_range),
        }
        for k in ("started", "committed", "aborted", "rejected", "illegal"):
            values[k] = int(counters[k])
        idx = self.n_samples
        reached = self.target is not None and self.target.reached(tree)
        values["target_reached"] = int(reached)
        err = self.target.formation_error(tree, pos) if reached else math.nan
        values["formation_error"] = err
        for k in SERIES:
            rows[k].append(values[k])

        if reached and self.topology_index is None:
            self.topology_index = idx
            self._committed_at_topology = len(self._rounds)
        if not self.sample_geometry:
            return
        if (
            reached
            and self.arrangement_index is None
            and self.topology_index is not None
            and err <= self.target.tolerance(self.criteria)
            and settled(rows["lambda2_graph"], self._window, self.criteria.settle_eps)
        ):
            self.arrangement_index = idx
        if (
            reached
            and self.rest_index is None
            and len(self._recent) == self._window + 1
            and settled(rows["lambda2_graph"], self._window, self.criteria.settle_eps)
        ):
            moved = max(float(np.max(np.hypot(*(pos - p).T))) for p in self._recent)
            if moved <= self.criteria.rest_tol_rel * self.R_range:
                self.rest_index = idx

    def _geometry(self, pos: np.ndarray) -> dict[str, float]:
        lam_g = disk_graph_lambda2(pos, self.R_range)
        return {
            "lambda2_graph": lam_g,
            # λ2 > 0 iff connected (decided by a graph search inside algebraic_connectivity_of)
            "disk_connected": int(lam_g > 0.0),
            "coverage": float(coverage_area(pos, self.r_sense)),
            "hull_area": float(convex_hull_area(pos)),
        }

    def finish(self, meta: Mapping[str, Any]) -> EpisodeRecord:
        """The :class:`EpisodeRecord` of the samples so far.

        ``measures``: ``success`` (topology reached with no link loss; NaN without a target),
        ``arranged``, ``topology_time`` / ``_step`` / ``_rounds``, ``arrangement_time`` /
        ``_step``, ``rest_time`` (the secondary "formation at rest", see the module notes),
        ``final_formation_error`` and ``rest_formation_error``, ``ops_started`` ..
        ``ops_illegal`` (totals), ``ops_committed_to_topology``,
        ``lower_bound``, ``ops_ratio`` (committed to topology / lower bound), ``rounds_total``,
        initial and final ``lambda2_tree``, ``lambda2_graph``, ``coverage``, ``hull_area``,
        ``min_lambda2_tree``, ``min_lambda2_graph``, ``link_losses``,
        ``disconnected_samples``, ``steps``, ``sim_time``.
        """
        if self.n_samples == 0:
            raise ValueError("no samples were recorded")
        s = {k: np.asarray(v, dtype=np.float64) for k, v in self._rows.items()}
        if not self.sample_geometry and self.n_samples > 1:
            assert self._last_positions is not None
            for k, v in self._geometry(self._last_positions).items():
                s[k][-1] = v
        nan = math.nan
        m: dict[str, float] = {}
        has_target = self.target is not None
        ti, ai = self.topology_index, self.arrangement_index
        losses = int(s["link_losses"].sum()) + self._extra_losses
        m["success"] = float(ti is not None and losses == 0) if has_target else nan
        m["arranged"] = float(ai is not None and losses == 0) if has_target else nan
        m["topology_time"] = float(s["time"][ti]) if ti is not None else nan
        m["topology_step"] = int(s["step"][ti]) if ti is not None else nan
        if ti is not None:
            k = self._committed_at_topology or 0
            m["topology_rounds"] = int(self._rounds[:k].max()) if k else 0
        else:
            m["topology_rounds"] = nan
        m["arrangement_time"] = float(s["time"][ai]) if ai is not None else nan
        m["arrangement_step"] = int(s["step"][ai]) if ai is not None else nan
        ri = self.rest_index
        m["rest_time"] = float(s["time"][ri]) if ri is not None else nan
        fe = s["formation_error"]
        m["final_formation_error"] = float(fe[-1])
        m["rest_formation_error"] = float(fe[ri]) if ri is not None else nan
        for k in ("started", "committed", "aborted", "rejected", "illegal"):
            m[f"ops_{k}"] = int(s[k][-1])
        m["ops_committed_to_topology"] = (
            self._committed_at_topology if self._committed_at_topology is not None else nan
        )
        assert self._first_tree is not None
        bound = self.target.lower_bound(self._first_tree) if has_target else None
        m["lower_bound"] = bound if bound is not None else nan
        # A bound of 0 (the initial tree is already the target) leaves the ratio undefined.
        m["ops_ratio"] = m["ops_committed_to_topology"] / bound if bound and ti is not None else nan
        m["rounds_total"] = int(self._rounds.max()) if self._rounds.size else 0
        for k in ("lambda2_tree", "lambda2_graph", "coverage", "hull_area"):
            m[f"initial_{k}"] = float(s[k][0])
            m[f"final_{k}"] = float(s[k][-1])
        m["min_lambda2_tree"] = float(s["lambda2_tree"].min())
        m["link_losses"] = losses
        if self.sample_geometry:
            m["min_lambda2_graph"] = float(s["lambda2_graph"].min())
            m["disconnected_samples"] = int(np.count_nonzero(s["disk_connected"] == 0))
        else:
            m["min_lambda2_graph"] = m["disconnected_samples"] = nan
        m["steps"] = int(s["step"][-1])
        m["sim_time"] = float(s["time"][-1])
        assert self._last_tree is not None and self._last_positions is not None
        assert self._first_positions is not None
        return EpisodeRecord(
            meta=dict(meta),
            series=s,
            measures=m,
            op_rounds=self._rounds.copy(),
            initial_positions=self._first_positions,
            final_positions=self._last_positions,
            initial_edges=np.asarray(self._first_tree.edge_array(), dtype=np.int64),
            final_edges=np.asarray(self._last_tree.edge_array(), dtype=np.int64),
            trajectory=np.stack(self._traj) if self._traj else None,
        )
