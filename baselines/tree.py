"""TreePolicy: a decentralised executor that builds any target tree.

What each robot knows and uses
------------------------------
* **The target, once.** Before the episode every robot is told the same rooted target tree
  (a one-time broadcast: a :class:`~swarm_env.topology.tree.Tree` or Prüfer sequence plus the
  root; default root: the target's centre, lowest label on ties). From it a robot reads target
  parents ``par*``, depths and target paths (:class:`TargetRouting`); it is static knowledge,
  not a view of the current tree.
* **Its own label** (``robot_i`` is ``i``) **and its own memory** (whether it is *settled*,
  below; a back-off counter).
* **Its 2-hop observation**, as the env gives it (degrees, locks, relative positions, mask).
* **The one extra piece of communication: a 1-hop beacon.** Observations carry no ids, so a
  robot cannot tell which robot sits in which neighbour slot. Every step every robot
  broadcasts a beacon ``(label, settled, attached, kin, stacked)`` -- ``attached``: it is
  unsettled and has a settled neighbour; ``kin``: for a settled robot, the labels of its target
  neighbours that are now its tree neighbours (what it heard last step); ``stacked``: the
  labels it moved by rule S that have not yet left it and come back -- and hears the beacons
  of the robots within ``R_range`` with their relative positions (a range-and-bearing sensor, as
  ARGoS's ``range_and_bearing`` device gives real robots). It matches each visible slot to the
  beacon heard at that slot's observed relative position (:func:`match_slots`). So a robot
  knows label and beacon of each *visible tree neighbour*, and of 2-hop robots only what the
  observation shows. The flags and ``kin`` are last step's (one step stale); the label match
  is this step's.

  :class:`BeaconChannel` simulates the sensor and is the only place the policy touches the env:
  it reads the world positions (``env.positions``) and ``R_range``, i.e. what the sensor would
  measure. The slot-to-beacon match uses the *observation's* relative positions; the env's
  tree, slots, locks and pending operations are never read. The Policy protocol alone
  (observations only) cannot do it: a robot hidden behind a hub's ``K`` slots is absent from
  the hub's observation, so an echo of relative positions between observations would leave
  that link unlabelled, while a radio beacon is heard regardless of slot visibility.

The rule
--------
A **target edge** is an edge of the target tree. **Settled**: the root from the start; any
other robot ``x`` the step it sees ``par*(x)`` in a slot with ``settled`` in its beacon, for
good. A **piece** is a component of the current tree's target edges; its **top** is its robot
of least target depth (``par*(top)`` is not a neighbour); the settled robots ``S`` are the
root's piece. A neighbour is *wrong* when the edge to it is not a target edge. ``T(x, j, y)``
moves neighbour ``x`` of ``j`` (with its branch) onto neighbour ``y`` of ``j``: ``LT`` for a
leaf, ``SLT`` otherwise. Every rule below is such a transfer, and it removes a non-target edge
``(x, j)``. A free robot ``j`` requests the first of these that the mask allows:

* **A. Hand-over** (any robot): two neighbours ``x, y`` with ``par*(x) = y``: ``T(x, j, y)``
  if ``(x, j)`` is not a target edge, else ``T(y, j, x)`` (then ``(y, j)`` is not: a target
  triangle is impossible). One more target edge.
* **B. Route** (settled ``j``): a wrong neighbour ``w`` goes one hop along the target path from
  ``j`` toward ``w``: ``T(w, j, h)``, ``h`` the next robot on it, when ``h`` is a visible
  neighbour (``par*(j)``, or a settled target child of ``j``). Otherwise ``w`` *waits* at ``j``.
* **S. Stack** (settled ``j`` with nothing to route and ``deg(j) >= K`` or hidden neighbours): a
  waiting neighbour, leaves first, is moved onto another waiting one (one waiting for the same
  child first), which makes room for peels and brings hidden neighbours into view.
* **E. Lift** (unsettled ``j`` whose ``par*(j)`` is a neighbour): each wrong neighbour is handed
  to ``par*(j)``: wrong edges climb to the tops of pieces.
* **P. Pull** (an unsettled top ``j`` with no settled neighbour but an ``attached`` one ``t``
  with ``deg(t) < K``): each other wrong neighbour is handed to ``t``, one hop toward ``S``.
* **C. Peel** (an unsettled top ``j`` beside a settled ``u`` that is a target ancestor of
  ``j``): a wrong neighbour ``x`` is handed to ``u`` if ``u`` can route it at once (the next hop
  from ``u`` toward ``x`` is ``par*(u)`` or in ``u``'s ``kin``), or if ``x`` is a branch,
  ``deg(u) < K`` and ``x`` is not in ``u``'s ``stacked``. Other wrong neighbours wait with ``j``.
* Otherwise nothing: a robot whose every edge is a target edge never acts, so the target,
  once reached, is left alone (tested).

Robots everywhere act at once: hand-overs and lifts build pieces all over the swarm from the
first step, and pieces travel whole (``SLT``), so a piece settles in one cascade when its top
reaches its target parent.

Why it reaches the target
-------------------------
*Safety.* No rule removes a target edge, so the number ``Φ`` of target edges never falls, a
settled robot stays settled, and a settled robot really is joined to the root by target edges.
Two adjacent settled robots are target-adjacent (another edge would close a cycle through
``S``), so the wrong neighbours of a settled robot are unsettled. The env's locks keep an
accepted request the same operation until it commits (its robots cannot change links
meanwhile), so the conditions checked at the request still hold at the commit; an abort
changes nothing.

*Progress (rules A, B, C, E).* Give each non-target edge ``(a, b)`` the weight ``dist*(a, b)``
(target distance) when an endpoint is settled, else ``depth*(a) + depth*(b) >= dist*(a, b)``,
and let ``M`` be the sum (``M = 0`` exactly at the target). Each commit lowers ``M``: A removes
a non-target edge; B replaces ``(w, j)`` by ``(w, h)`` with ``h`` one hop nearer ``w``; E
replaces ``(x, j)`` by ``(x, par*(j))``, one less in depth, or, for a settled ``x``, one hop
nearer ``x`` (``par*(j)`` lies on the target path from ``x`` to ``j``: ``x`` is not below the
unsettled ``j``); C replaces ``(x, j)`` by ``(x, u)`` with ``dist*(u, x) <= depth*(u) +
depth*(x) < depth*(j) + depth*(x)``; settling only turns weights into smaller ones.

*Liveness (rules A, B, C, E, with every robot visible).* Suppose none applies and the tree is
not the target. With no lift, every wrong edge joins two tops or a top and a settled robot.
A top ``w`` beside a settled ``u`` that is not its target ancestor is routed up by B, so each
such ``w`` waits at a target ancestor ``u`` and (no peel) has no other wrong neighbour: the
pieces beside ``S`` are the only unsettled ones. Let ``x`` be an unsettled robot of least
target depth: ``par*(x)`` is settled, ``x`` is the top of its piece, beside a settled target
ancestor ``u``, waiting for ``u``'s child ``c`` on the path to ``x``. If ``c != x``, ``c`` is an
ancestor of the settled ``par*(x)``, so settled and adjacent to ``u``: B routes ``x``. So
``c = x``, ``u = par*(x)``, and ``x`` is settled: a contradiction. (C peels only what ``u`` can
route or branches while ``u`` has room; the argument needs the unrestricted peel, and P and S
below make up for the restriction.) Requests are refused only while robots are locked, and
every lock ends (commit or abort) within ``op_timeout``; after its own operation aborts a robot
waits a random ``1..backoff`` steps (its own seeded generator), which breaks lock-step repeats.

*What is measured, not proved.* A hub with more than ``K`` neighbours sees only ``K``
(internal ones first); the unrestricted peel piles waiting robots on the settled part until
the root hides the very robots it could route. The capacity rules trade the
proof for that: P lowers the total distance to ``S`` but can raise ``M``; S raises ``M`` to
lower a hub's degree; the restricted C keeps waiting leaves off the settled part. They can
cycle: S may stack a waiting *branch* on a neighbour that peels it straight back (stacking made
room). That cycle ended 5 of 20 uniform-initial pairs at N = 120 (``docs/baselines.md``), so
a stacking hub announces what it stacked (beacon ``stacked``) and C hands such a branch back
only when ``u`` can route it at once; the stack is no longer undone. (Stacking only leaves
instead deadlocks full hubs whose waiting neighbours are all branches.)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from baselines.base import DecentralisedPolicy, Observation
from swarm_env.topology.prufer import tree_from_prufer
from swarm_env.topology.tree import Tree

__all__ = ["BeaconChannel", "TargetRouting", "TreePolicy", "match_all", "match_slots"]

#: Largest mismatch (units of R_range) between a slot's observed relative position and the
#: sensed one of the beacon it is matched to: the observation is rounded once to float32
#: (relative error 6e-8 on values <= 1), robots never come closer than their collision distance.
_MATCH_TOL = 1e-5


def resolve_rooted_target(target: Any, root: int | None) -> tuple[Tree, int]:
    """``(tree, root)`` of a target given as a Tree or a Prüfer sequence; ``root`` defaults to
    the centre of the tree (lowest label on ties)."""
    if isinstance(target, Tree):
        tree = target
    elif isinstance(target, Sequence | np.ndarray) and not isinstance(target, str):
        tree = tree_from_prufer(list(target))
    else:
        raise TypeError(f"target must be a Tree or a Prüfer sequence, got {type(target).__name__}")
    if root is None:
        return tree, centre(tree)
    if isinstance(root, bool) or not isinstance(root, int | np.integer) or not 0 <= root < tree.n:
        raise ValueError(f"root = {root!r} is invalid: must be a robot label in 0..{tree.n - 1}")
    return tree, int(root)


def centre(tree: Tree) -> int:
    """A centre of ``tree`` (a robot of least eccentricity; the lower label of two)."""
    n = tree.n
    deg = [tree.degree(i) for i in range(n)]
    layer = [i for i in range(n) if deg[i] <= 1]
    left = n
    while left > 2:
        left -= len(layer)
        nxt = []
        for u in layer:
            for w in tree.neighbors(u):
                deg[w] -= 1
                if deg[w] == 1:
                    nxt.append(w)
        layer = nxt
    return min(layer)


class TargetRouting:
    """The rooted target as every robot holds it: parents, depths and next hops.

    Attributes
    ----------
    tree : Tree
    root : int
    parent : list[int]
        ``parent[root] == -1``.
    """

    def __init__(self, tree: Tree, root: int) -> None:
        n = tree.n
        self.tree, self.root, self.n = tree, root, n
        parent = [-1] * n
        depth = [0] * n
        order = [root]
        seen = [False] * n
        seen[root] = True
        for u in order:
            for w in tree.neighbors(u):
                if not seen[w]:
                    seen[w] = True
                    parent[w] = u
                    depth[w] = depth[u] + 1
                    order.append(w)
        self.parent, self.depth = parent, depth

    def is_ancestor(self, u: int, z: int) -> bool:
        """Whether ``u`` is a proper target ancestor of ``z``."""
        x = z
        while self.depth[x] > self.depth[u]:
            x = self.parent[x]
        return x == u and u != z

    def next_hop(self, u: int, z: int) -> int:
        """The robot after ``u`` on the target path from ``u`` to ``z != u``."""
        du = self.depth[u]
        x = z
        while self.depth[x] > du + 1:
            x = self.parent[x]
        if self.depth[x] == du + 1 and self.parent[x] == u:
            return x
        return self.parent[u]


class BeaconChannel:
    """The 1-hop beacon (module docstring): who hears whom, at which relative position.

    Built from an env, it reads only ``env.positions`` (each call) and ``env.config.R_range``:
    the physics of a range-and-bearing sensor, not the tree.
    """

    def __init__(self, env: Any) -> None:
        base = getattr(env, "unwrapped", env)
        self._env = base
        self.R_range = float(base.config.R_range)

    def heard(self) -> tuple[np.ndarray, np.ndarray]:
        """``(rel, in_range)``: ``rel[j, k] = (p_k - p_j) / R_range`` and whether ``j`` hears
        ``k`` (within ``R_range``, ``k != j``)."""
        p = np.asarray(self._env.positions, dtype=np.float64)
        rel = (p[None, :, :] - p[:, None, :]) / self.R_range
        dist = np.hypot(rel[..., 0], rel[..., 1])
        in_range = dist <= 1.0 + 1e-9
        np.fill_diagonal(in_range, False)
        return rel, in_range


def match_slots(
    present: np.ndarray, rel_obs: np.ndarray, rel_heard: np.ndarray, heard: np.ndarray
) -> np.ndarray:
    """Sender of the beacon heard at each visible slot's observed relative position.

    ``present (K,)`` and ``rel_obs (K, 2)`` come from one robot's observation; ``rel_heard
    (N, 2)`` and ``heard (N,)`` are what that robot's sensor measures. Returns ``(K,)`` labels,
    ``-1`` for an empty slot or where no single beacon lies within ``_MATCH_TOL``.
    """
    return match_all(present[None], rel_obs[None], rel_heard[None], heard[None])[0]


def match_all(
    present: np.ndarray, rel_obs: np.ndarray, rel_heard: np.ndarray, heard: np.ndarray
) -> np.ndarray:
    """:func:`match_slots` of many robots: ``present (M, K)``, ``rel_obs (M, K, 2)``,
    ``rel_heard (M, N, 2)``, ``heard (M, N)`` -> ``(M, K)`` labels (one vectorised pass over
    the heard pairs; ``tests/baselines/test_tree_policy.py`` holds the per-slot loop it is
    checked against)."""
    present, heard = np.asarray(present, bool), np.asarray(heard, bool)
    rows, cols = np.nonzero(heard)  # every (robot, beacon it hears) pair
    err = np.abs(rel_heard[rows, cols][:, None, :] - rel_obs[rows]).max(axis=2)  # (pairs, K)
    close = (err <= _MATCH_TOL) & present[rows]
    count = np.zeros(present.shape, np.int64)
    np.add.at(count, rows, close)
    label = np.full(present.shape, -1, np.int64)
    pair, slot = np.nonzero(close)
    label[rows[pair], slot] = cols[pair]
    return np.where(count == 1, label, -1)


class TreePolicy(DecentralisedPolicy):
    """Decentralised construction of a rooted target tree (see the module).

    Parameters
    ----------
    max_neighbors : int
        ``K`` of the env.
    target : Tree or Prüfer sequence
        The target tree, broadcast once to every robot.
    root : int, optional
        The target's root (default: its centre).
    channel : BeaconChannel
        The simulated 1-hop beacon (:meth:`for_env` builds it from the env).
    layout : ObservationLayout, optional
    backoff : int
        After its own operation aborts, a robot waits a random ``1..backoff`` steps; ``>= 0``.
    stack_hold : int
        Steps a robot moved by rule S stays in its hub's ``stacked`` beacon after it left the
        hub (``>= 0``; module docstring). Chosen on development pairs (seeds 20000-20015,
        N = 120, uniform initial trees): 0 / 20 / 40 reached 14 / 14 / 15 of 16.
    """

    name = "tree"

    def __init__(
        self,
        max_neighbors: int,
        target: Any,
        channel: BeaconChannel,
        root: int | None = None,
        backoff: int = 6,
        stack_hold: int = 40,
        **kwargs: Any,
    ) -> None:
        super().__init__(max_neighbors, **kwargs)
        if isinstance(stack_hold, bool) or not isinstance(stack_hold, int) or stack_hold < 0:
            raise ValueError(f"stack_hold must be an integer >= 0, got {stack_hold!r}")
        self.stack_hold = stack_hold
        if isinstance(backoff, bool) or not isinstance(backoff, int) or backoff < 0:
            raise ValueError(f"backoff must be an integer >= 0, got {backoff!r}")
        if not hasattr(channel, "heard"):
            raise TypeError(f"channel must be a BeaconChannel, got {type(channel).__name__}")
        tree, root = resolve_rooted_target(target, root)
        self.target = tree
        self.routing = TargetRouting(tree, root)
        self.channel = channel
        self.backoff = backoff

    @classmethod
    def for_env(cls, env: Any, **kwargs: Any) -> TreePolicy:
        """The policy for ``env``: its ``K`` and layout, and a :class:`BeaconChannel` on it
        (the only use of the env; ``target=`` is required)."""
        if "target" not in kwargs:
            raise TypeError("TreePolicy.for_env needs target= (a Tree or a Prüfer sequence)")
        kwargs.setdefault("channel", BeaconChannel(env))
        policy = super().for_env(env, **kwargs)
        n = len(getattr(env, "possible_agents", ()))
        if n != policy.target.n:
            raise ValueError(f"the target has {policy.target.n} nodes but the env has {n} robots")
        return policy

    def __repr__(self) -> str:
        return f"TreePolicy(max_neighbors={self.K}, n={self.target.n}, root={self.routing.root})"

    def new_memory(self, agent: str) -> dict[str, Any]:
        label = _label(agent)
        if not 0 <= label < self.target.n:
            raise ValueError(
                f"agent {agent!r} has label {label}, outside the target's 0..{self.target.n - 1}"
            )
        return {
            "label": label,
            "settled": label == self.routing.root,
            "rng": self.robot_rng(agent),
            "wait": 0,
            "asked": False,
            "mine": False,
            "nbrs": frozenset(),
            "kin": frozenset(),
            "attached": False,
            "stacked": {},
        }

    # ------------------------------------------------------------------ the step
    def act(self, observations: Mapping[str, Observation]) -> dict[str, int]:
        """Deliver this step's beacons to every robot's memory, then run :meth:`act_one`."""
        rel, in_range = self.channel.heard()
        mems = {a: self.memory(a) for a in observations}
        n = self.target.n
        bits = np.zeros(n, bool)
        attached = np.zeros(n, bool)
        kin: list[frozenset[int]] = [frozenset()] * n
        stacked: list[frozenset[int]] = [frozenset()] * n
        for m in self._memory.values():
            bits[m["label"]] = m["settled"]
            attached[m["label"]] = m["attached"]
            kin[m["label"]] = m["kin"]
            stacked[m["label"]] = frozenset(m["stacked"])
        lay = self.layout
        agents = list(observations)
        own = np.array([mems[a]["label"] for a in agents], np.int64)
        vecs = np.stack([np.asarray(observations[a]["observation"]) for a in agents])
        present = lay.get(vecs, "nbr_present") > 0.5
        rel_obs = lay.get(vecs, "nbr_rel_pos").astype(np.float64)
        all_labels = match_all(present, rel_obs, rel[own], in_range[own])
        for i, a in enumerate(agents):
            labels = all_labels[i]
            safe = np.maximum(labels, 0)
            mems[a]["inbox"] = (
                labels,
                np.where(labels >= 0, bits[safe], False),
                [kin[x] if x >= 0 else frozenset() for x in labels.tolist()],
                np.where(labels >= 0, attached[safe], False),
                [stacked[x] if x >= 0 else frozenset() for x in labels.tolist()],
            )
        return self.act_each(observations, mems)

    def act_one(self, observation: Observation, memory: dict[str, Any]) -> int:
        v = self.view(observation)
        labels, bits, kin, attached, stacked = memory["inbox"]
        me = memory["label"]
        par = self.routing.parent
        if not memory["settled"]:
            memory["settled"] = bool(np.any((labels == par[me]) & bits))
        memory["attached"] = not memory["settled"] and bool(np.any(bits))
        if memory["settled"]:
            # Relayed in the next beacon: my target neighbours in my slots (all settled).
            memory["kin"] = frozenset(
                x for x in labels.tolist() if x >= 0 and (x == par[me] or par[x] == me)
            )
        # Back-off after an abort: locked after a request means accepted; freed with the same
        # degree and neighbours means it aborted (a commit changes the initiator's neighbours).
        nbrs = frozenset(labels.tolist())
        # A robot I stacked stays announced while it is mine and for ``stack_hold`` steps after
        # it left me (-1: not left yet), and no longer once it is back.
        for x, away in list(memory["stacked"].items()):
            if x not in nbrs:
                memory["stacked"][x] = away = away + 1 if away >= 0 else 0
                if away >= self.stack_hold:
                    del memory["stacked"][x]
            elif away >= 0:
                del memory["stacked"][x]
        if v.locked:
            memory["mine"] = memory["mine"] or memory["asked"]
        else:
            if memory["mine"] and memory["nbrs"] == nbrs and self.backoff:
                memory["wait"] = int(memory["rng"].integers(1, self.backoff + 1))
            memory["mine"] = False
        memory["asked"] = False
        memory["nbrs"] = nbrs
        if v.locked:
            return 0
        if memory["wait"] > 0:
            memory["wait"] -= 1
            return 0
        stacks: dict[int, int] = {}
        for action in self._candidates(
            v, me, labels, bits, kin, attached, stacked, memory["settled"], stacks
        ):
            if v.mask[action]:
                memory["asked"] = True
                if action in stacks:
                    memory["stacked"].setdefault(stacks[action], -1)
                return action
        return 0

    def _transfer(self, v: Any, s: int, t: int) -> int:
        """``T(slot s, me, slot t)``: ``LT`` for a leaf, ``SLT`` for a branch."""
        return self.codec.encode("LT" if v.nbr_degree[s] == 1 else "SLT", s, t)

    def _candidates(
        self,
        v: Any,
        me: int,
        labels: np.ndarray,
        bits: np.ndarray,
        kin: list[frozenset[int]],
        attached: np.ndarray,
        stacked: list[frozenset[int]],
        settled: bool,
        stacks: dict[int, int],
    ) -> list[int]:
        """The actions robot ``me`` would take, best first (rules A, B, S, E, P, C, module);
        ``stacks`` receives ``action -> label`` of the robot each rule-S action moves."""
        par = self.routing.parent
        seen = [(s, int(x)) for s, x in enumerate(labels.tolist()) if x >= 0]
        where = {x: s for s, x in seen}
        out: list[int] = []
        # A. hand-over: two neighbours x, y with par*(x) = y are joined, over a non-target edge.
        for s, x in seen:
            t = where.get(par[x])
            if t is None:
                continue
            y = par[x]
            if par[me] != x:
                out.append(self._transfer(v, s, t))  # (x, me) is not a target edge
            elif par[y] != me and par[me] != y:
                out.append(self._transfer(v, t, s))  # move y onto x instead
        if out:
            return out

        def target_edge(x: int) -> bool:
            return par[x] == me or par[me] == x

        wrong = [(s, x) for s, x in seen if not target_edge(x)]
        if settled:
            # B. route a wrong neighbour (with its branch) one hop toward its target place.
            waiting: dict[int, list[int]] = {}
            for s, w in wrong:
                h = self.routing.next_hop(me, w)
                t = where.get(h)
                if t is not None:
                    out.append(self._transfer(v, s, t))
                else:
                    waiting.setdefault(h, []).append(s)
            if (v.hidden or v.degree >= self.K) and not out:
                # S. a full hub (no room to be peeled into, or neighbours hidden) stacks a
                # waiting robot, leaves first, on another one (waiting for the same child
                # first), to make room and bring hidden neighbours into view.
                flat = [s for group in waiting.values() for s in group]
                movers = sorted(flat, key=lambda s: int(v.nbr_degree[s]))
                for s in movers:
                    group = next(g for g in waiting.values() if s in g)
                    same = [t for t in group if t != s]
                    other = [t for t in flat if t != s and t not in group]
                    for t in same + other:
                        a = self._transfer(v, s, t)
                        stacks.setdefault(a, int(labels[s]))
                        out.append(a)
            return out
        up = where.get(par[me]) if par[me] >= 0 else None
        if up is not None:
            # E. lift: hand every non-target neighbour to my target parent.
            return [self._transfer(v, s, up) for s, _x in wrong]
        if not bits.any():
            # P. pull: a piece top beside an attached robot (a neighbour of a settled one) hands
            # it its other non-target neighbours, toward the settled part.
            for t in np.flatnonzero(attached).tolist():
                if v.nbr_degree[t] >= self.K:
                    return out  # t is full: pulling more onto it would hide its neighbours
                return [self._transfer(v, s, t) for s, _x in wrong if s != t]
            return out
        # C. peel: a piece top beside a settled target ancestor u hands it the neighbours u can
        # route at once, and branches while u has room, except those u stacked on a waiting
        # robot (u's beacon says which): handing one back would undo the stack; waiting leaves
        # stay with me.
        for t in np.flatnonzero(bits).tolist():
            u = int(labels[t])
            if not self.routing.is_ancestor(u, me):
                continue
            room = int(v.nbr_degree[t]) < self.K
            for s, x in wrong:
                if x == u:
                    continue
                h = self.routing.next_hop(u, x)
                routable = h == par[u] or h in kin[t]
                if routable or (room and v.nbr_degree[s] >= 2 and x not in stacked[t]):
                    out.append(self._transfer(v, s, t))
            return out
        return out


def _label(agent: str) -> int:
    prefix, _, index = agent.rpartition("_")
    if prefix != "robot" or not index.isdigit():
        raise ValueError(f"agent name {agent!r} is not of the form 'robot_<label>'")
    return int(index)
