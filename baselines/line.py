"""LinePolicy: decentralised path formation by leaf transfers and super leaf transfers.

Words
-----
A robot's *inner* neighbours are its non-leaf neighbours; ``b`` is their number. The inner robots
form a tree ``T_1`` (the tree without its leaves) in which a robot has degree ``b``. Reaching a
path needs ``excess_degree(T_0)`` transfers onto leaves (``T_0`` the tree), and the inner tree
must become a path too, which needs ``excess_degree(T_1)`` moves that only inner robots can make,
and so on down the peeling: :func:`peel_bound` is that sum, a lower bound on the operations
(``tests/baselines/test_line_rule.py`` checks that no legal operation lowers it by more than one). A
robot with ``b >= 3`` has a *deficit* of ``b - 2`` units that its own leaves cannot absorb; a
robot with ``b <= 1`` (all neighbours but one are leaves) has a *spare* leaf.

Rule (robot ``j``, from its own observation and its own memory)
---------------------------------------------------------------
Only a *branching* robot (``deg(j) >= 3``, free) acts; it moves one neighbour's branch to
another neighbour, ``LT(l, k)`` when the moved neighbour ``l`` is a leaf, ``SLT(l, k)``
otherwise, and only when the action mask allows it. Branches are ranked by how deep they visibly
are (a non-leaf with another inner neighbour, then a non-leaf whose only inner neighbour is
``j``, then a leaf), then by the shortest move:

0. **Export.** If ``b >= 3`` and a free neighbour ``k`` has a spare leaf (``k``'s other
   neighbours are all leaves, seen in ``j``'s 2-hop slots), ``j`` hands one of its non-leaf
   branches to ``k``: one unit of deficit ends there, ``k`` now has two inner neighbours and
   enough leaves for its own excess.
1. **Progress.** Else, if ``j`` has a leaf neighbour ``t``, it moves another neighbour onto
   ``t`` (the deepest branch: a non-leaf keeps ``j``'s other leaves and subdivides an inner edge
   instead of growing a new inner leaf). A robot with a spare leaf whose inner neighbour has a
   deficit waits instead, so that the spare leaf stays next to it. If no transfer is allowed
   now (a robot locked), ``j`` waits: it never pushes while a leaf is beside it.
2. **Push.** Otherwise (no leaf neighbour, ``b = deg(j) >= 3``) ``j`` hands a branch to a
   neighbour ``k``, which becomes the branching robot instead of ``j``: ``k`` with the fewest
   inner neighbours first, then ``k`` next to a leaf, then ``k`` of lowest degree, then ``k``
   most nearly opposite to the neighbour the branching came from (below), and never that
   neighbour itself; the deepest branch, then by preference the one the branching came with.

**Memory** (a robot's own, keyed by its agent name; DESIGN's "local information"): the robot
remembers its previous observation. When its degree has grown by one since then, it received a
branch: matching its current neighbours to its previous ones by position (one step moves every
robot by at most ``v_max * step`` metres) leaves one unmatched neighbour, the branch root ``l``
that arrived; the previous neighbour whose 2-hop list held a robot where ``l`` is now is the
*sender*, and the robot avoids handing a branch back to it. The avoided neighbour is tracked
from step to step by nearest position and forgotten when the robot's degree falls or drops to
2. No ids are used.

Why it forms a path
-------------------
Write ``E = Σ max(0, deg - 2) = #leaves - 2`` (the excess degree; 0 exactly on a path).

* ``E`` **never grows, and drops by exactly one per rule-1 commit.** Every request moves one
  edge ``(l, j) -> (l, k)`` with ``deg(j) >= 3``: ``j`` loses one (its excess drops by one),
  ``k`` gains one (its excess grows by one unless ``k`` was a leaf), nothing else changes
  degree. The initiator, ``l`` and ``k`` are locked until the commit, so the request is still
  this move when it commits. Hence commits of rule 1 number exactly ``E_0`` at the end, and
  rules 0 and 2 are the inner tree's share (``committed = excess_degree + exports + pushes``).
* **Liveness.** While ``E > 0`` some robot is branching. One with a leaf neighbour transfers
  as soon as the robots are free, unless it has a spare leaf and waits for a neighbour with a
  deficit; that neighbour does not wait (it has ``b >= 3``): it exports or transfers onto its
  own leaves or pushes, and its deficit only falls, so the wait ends. A branching robot with no
  leaf neighbour has ``b >= 3`` and exports or pushes (it has at least two neighbours besides
  the avoided one). Requests are refused only while robots are locked, and locks end (commit
  or abort) within ``op_timeout``.
* **Termination.** An export or a push moves one unit of deficit one edge along the inner tree,
  onto a robot that is not its sender; the edge it travelled is not changed by the move, and
  the robot it left keeps its other inner neighbours. An export ends the unit (the receiver had
  a spare leaf); a push passes it on, so a unit performs a non-backtracking walk, which on the
  part of the tree it crosses reaches a robot with a spare leaf within a diameter of steps.
  (With many units walking at once the tree under a walk can change; the walk is then over a
  changing tree, which the argument does not cover; ``benchmarks/bench_rules.py`` measures it.
  A path is reached on every tree tried.)
* **Aborts.** An operation whose robots cannot close in before ``op_timeout`` aborts, and the
  same choice would request it again forever. A robot counts its requests that were accepted
  and then aborted in a row (:func:`_aborts`: from its own lock state and degree) and, after
  ``c`` of them, takes the candidate ``c`` places down its ranking (cyclically); a commit resets
  the count. (The count cannot tell its own abort from being moved as the branch of a
  neighbour's operation while its own request was refused; that only shifts its next choice.)
* At a path no robot is branching, nothing is requested, and the ``lambda2``/``min``
  objective terminates the episode.

What it costs: the exports are the inner tree's transfers onto its own leaves; the pushes of
rule 2 are blind (a robot sees two hops, and the nearest spare leaf may be further), which is
where the rule spends more than :func:`peel_bound`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from baselines.base import DecentralisedPolicy, LocalView, Observation
from swarm_env.topology.bounds import peel_bound

__all__ = ["LinePolicy", "peel_bound"]


class LinePolicy(DecentralisedPolicy):
    """Decentralised path formation: shed branches onto leaves, export excess to spare leaves.

    Parameters
    ----------
    max_neighbors : int
        ``K`` of the env.
    layout : ObservationLayout, optional
        The env's observation layout (``env.layout``).

    Examples
    --------
    >>> from swarm_env.topology_v2 import parallel_env
    >>> env = parallel_env(n_robots=10, target="min", max_steps=800)
    >>> obs, _ = env.reset(seed=2)
    >>> policy = LinePolicy.for_env(env)
    >>> policy.reset()
    >>> while env.agents:
    ...     obs, *_ = env.step(policy.act(obs))
    >>> int(env.tree.degrees().max())
    2
    """

    name = "line"

    # ------------------------------------------------------------------ per robot
    def act_one(self, observation: Observation, memory: dict[str, Any]) -> int:
        v = self.view(observation)
        avoid = self._update_memory(v, memory)
        retry = _aborts(v, memory)
        if v.locked or v.degree < 3:
            return 0
        action = self._choose(v, avoid, retry)
        if action:
            memory["request"] = {"deg": v.degree, "locked": False}
        return action

    def _choose(self, v: LocalView, avoid: int | None, retry: int) -> int:
        leaves = v.present & (v.nbr_degree == 1)
        b = _inner(v)  # non-leaf neighbours: a branching robot's deficit is b - 2
        action = None
        if b >= 3:
            action = self._export(v, retry)
        if action is None and (leaves.any() or v.hidden):
            if b <= 1 and self._deficit_neighbour(v):
                return 0  # keep the spare leaf beside the neighbour that needs it
            action = self._progress(v, retry)
            if action is None:
                return 0  # wait for the leaf (or the branch) to be free
        if action is None and b >= 3 and not leaves.any() and not v.hidden:
            action = self._push(v, avoid, retry)
        return 0 if action is None else action

    # ------------------------------------------------------------------ memory
    def _update_memory(self, v: LocalView, memory: dict[str, Any]) -> int | None:
        """Refresh the robot's memory; return the slot of the neighbour to avoid (or None)."""
        slots = np.flatnonzero(v.present)
        cur = v.rel[slots]
        prev = memory.get("prev")
        avoid_pos: np.ndarray | None = memory.get("avoid")
        if prev is None or v.degree <= 2 or v.degree < prev["deg"]:
            avoid_pos = None
        elif v.degree == prev["deg"] + 1 and v.hidden == 0 and len(cur) == len(prev["rel"]) + 1:
            avoid_pos = _sender_position(prev, cur)
        elif avoid_pos is not None and len(cur):
            avoid_pos = cur[int(np.argmin(np.hypot(*(cur - avoid_pos).T)))]
        memory["prev"] = {
            "deg": v.degree,
            "rel": cur,
            "hop2": [v.hop2_rel[s][v.hop2_present[s]] for s in slots],
        }
        memory["avoid"] = avoid_pos
        if avoid_pos is None or not len(cur):
            return None
        return int(slots[int(np.argmin(np.hypot(*(cur - avoid_pos).T)))])

    # ------------------------------------------------------------------ rules
    def _progress(self, v: LocalView, retry: int = 0) -> int | None:
        """Rule 1: move a neighbour (the deepest branch) onto a leaf neighbour."""
        free = v.present & ~v.nbr_locked
        targets = np.flatnonzero(free & (v.nbr_degree == 1))
        if len(targets) == 0:
            return None
        cands: list[tuple[tuple[float, ...], int]] = []
        for t in targets:
            for ell in np.flatnonzero(free):
                if ell == t:
                    continue
                kind = "LT" if v.nbr_degree[ell] == 1 else "SLT"
                action = self.codec.encode(kind, int(ell), int(t))
                if not v.mask[action]:
                    continue
                # Deepest first: a non-leaf keeps j's other leaves (a leaf onto a leaf spends
                # two) and subdivides an inner edge, where a leaf would grow the inner tree a new
                # leaf at j; a robot with another inner neighbour subdivides deeper still.
                key = (-_depth(v, int(ell)), float(np.hypot(*(v.rel[ell] - v.rel[t]))))
                cands.append((key, action))
        return _pick(cands, retry)

    def _export(self, v: LocalView, retry: int = 0) -> int | None:
        """Rule 0: hand a non-leaf branch (one unit of deficit) to a neighbour with a spare leaf."""
        free = v.present & ~v.nbr_locked
        cands: list[tuple[tuple[float, ...], int]] = []
        for k in np.flatnonzero(free & (v.nbr_degree >= 2)):
            if _inner_of(v, int(k)) != 1:
                continue
            for ell in np.flatnonzero(free & (v.nbr_degree >= 2)):
                if ell == k:
                    continue
                action = self.codec.encode("SLT", int(ell), int(k))
                if not v.mask[action]:
                    continue
                key = (-_depth(v, int(ell)), float(np.hypot(*(v.rel[ell] - v.rel[k]))))
                cands.append((key, action))
        return _pick(cands, retry)

    def _deficit_neighbour(self, v: LocalView) -> bool:
        """Whether a non-leaf neighbour has three or more non-leaf neighbours (a deficit)."""
        inner = np.flatnonzero(v.present & (v.nbr_degree >= 2))
        return any(_inner_of(v, int(m)) >= 3 for m in inner)

    def _push(self, v: LocalView, avoid: int | None, retry: int = 0) -> int | None:
        """Rule 2: hand a branch to the inner neighbour best placed to pass it to a spare leaf."""
        free = v.present & ~v.nbr_locked
        away = None
        if avoid is not None:
            a = v.rel[avoid]
            away = a / max(float(np.hypot(*a)), 1e-12)
        cands: list[tuple[tuple[float, ...], int]] = []
        for k in np.flatnonzero(free):
            if k == avoid:
                continue
            hop_leaf = bool(np.any(v.hop2_present[k] & (v.hop2_degree[k] == 1)))
            rk = v.rel[k]
            toward = 0.0 if away is None else float(rk @ away) / max(float(np.hypot(*rk)), 1e-12)
            k_key = (
                float(_inner_of(v, int(k))),
                0.0 if hop_leaf else 1.0,
                float(v.nbr_degree[k]),
                toward,
            )
            for ell in np.flatnonzero(free):
                if ell == k:
                    continue
                kind = "LT" if v.nbr_degree[ell] == 1 else "SLT"
                action = self.codec.encode(kind, int(ell), int(k))
                if not v.mask[action]:
                    continue
                key = (
                    *k_key,
                    -float(_depth(v, int(ell))),
                    0.0 if ell == avoid else 1.0,
                    float(np.hypot(*(v.rel[ell] - rk))),
                )
                cands.append((key, action))
        return _pick(cands, retry)


def _aborts(v: LocalView, memory: dict[str, Any]) -> int:
    """How many of this robot's requests in a row were accepted and then aborted.

    A request is remembered with the robot's degree. When the robot is next seen free, a lower
    degree is a commit (only its own operations lower it; the count restarts); the same degree
    after it was seen locked in between is an abort (the count grows); otherwise the request was
    refused, which says nothing about the operation, and is forgotten.
    """
    req = memory.get("request")
    count = int(memory.get("aborts", 0))
    if req is not None:
        if v.locked:
            req["locked"] = True
        else:
            if v.degree < req["deg"]:  # only the robot's own commits lower its degree
                count = 0
            elif req["locked"] and v.degree == req["deg"]:
                count += 1
            memory["request"] = None
    memory["aborts"] = count
    return count


def _pick(cands: list[tuple[tuple[float, ...], int]], retry: int) -> int | None:
    """The best candidate by key (the first listed among equals); after ``retry`` aborts in a
    row, the one ``retry`` places further down, cyclically, so that an operation that cannot
    complete (robots that cannot close in before ``op_timeout``) is not requested forever."""
    if not cands:
        return None
    ranked = sorted(cands, key=lambda c: c[0])
    return ranked[retry % len(ranked)][1]


def _inner(v: LocalView) -> int:
    """The robot's non-leaf neighbours (hidden ones are leaves: slots show non-leaves first)."""
    return int(np.count_nonzero(v.present & (v.nbr_degree >= 2)))


def _depth(v: LocalView, s: int) -> int:
    """How deep neighbour ``s`` sits, as far as the robot sees: 0 a leaf, 1 a robot whose only
    non-leaf neighbour is this one, 2 a robot with another non-leaf neighbour."""
    if v.nbr_degree[s] == 1:
        return 0
    return 1 if _inner_of(v, s) == 1 else 2


def _inner_of(v: LocalView, k: int) -> int:
    """Non-leaf neighbours of neighbour ``k``: the robot itself, the non-leaf 2-hop robots under
    ``k``, and any of ``k``'s neighbours its 2-hop slots do not show (counted as non-leaves, so
    a spare leaf is never assumed)."""
    seen = v.hop2_present[k]
    unseen = int(v.nbr_degree[k]) - 1 - int(np.count_nonzero(seen))
    return 1 + int(np.count_nonzero(seen & (v.hop2_degree[k] >= 2))) + max(unseen, 0)


def _sender_position(prev: dict[str, Any], cur: np.ndarray) -> np.ndarray | None:
    """Current position of the neighbour that handed this robot a branch (see module doc).

    ``prev["rel"]`` are the previous neighbour positions, ``prev["hop2"][m]`` the 2-hop positions
    under previous neighbour ``m``; ``cur`` has exactly one more row than ``prev["rel"]``.
    """
    old = prev["rel"]
    if len(old) == 0:
        return None
    cost = np.hypot(*(cur[:, None, :] - old[None, :, :]).transpose(2, 0, 1))
    rows, cols = linear_sum_assignment(cost)
    new = int(np.setdiff1d(np.arange(len(cur)), rows)[0])
    best_m, best_d = -1, np.inf
    for m, hop in enumerate(prev["hop2"]):
        if len(hop):
            d = float(np.min(np.hypot(*(hop - cur[new]).T)))
            if d < best_d:
                best_m, best_d = m, d
    if best_m < 0:
        return None
    return cur[int(rows[np.flatnonzero(cols == best_m)[0]])]
