"""PlannerPolicy: the paper's Prüfer construction, executed through the env's actions.

**Centralised** (``centralised = True``): it reads the global tree, the locks, the slot array
and the pending operations of the env it was built with -- the one baseline that does.

Contract
--------
* ``PlannerPolicy(env, target)`` with ``target`` a :class:`~swarm_env.topology.tree.Tree`, a
  Prüfer sequence (``len = N - 2``), ``"star"`` (centred on the robot of highest degree of the
  tree met at the first ``act``, lowest index on ties) or ``"path"`` (``Tree.path(N)``). Build
  it any time; the target is resolved at the first ``act`` after ``reset``.
* Each ``act`` issues, for some robots, the action of the next operations of
  ``swarm_env.topology.prufer.plan(current, target)``:

  - **Translation.** An operation becomes one action of its initiator through the current slot
    array (:func:`to_action`): ``Leafization -> L``, ``LeafTransfer -> LT``,
    ``SuperLeafization`` with one kept neighbour ``-> SL``, ``SuperLeafTransfer -> SLT`` (``LT``
    when the moved robot is a leaf). Operations the action space cannot say in one action are
    rewritten first (:func:`decompose`): ``SuperLeafization`` with ``|keep| >= 2`` becomes one
    transfer ``(p, j, k)`` per moved neighbour ``p`` (same tree, tested), and an empty ``keep``
    is a ``Leafization``.
  - **Parallelism.** A window of the next ``window`` operations is scanned in plan order; an
    operation is issued now when its involved robots are free, disjoint from those of every
    earlier operation still waiting in the window (so it commutes with them: disjoint
    operations change disjoint link sets and their preconditions read only their own robots'
    links), every robot it addresses is in its initiator's visible slots, and the mask allows
    it. The plan's final tree is unchanged by this reordering.
  - **Re-planning.** When an issued operation aborts or is refused, or the tree is not the one
    the plan expects, the planner waits for its pending operations to end and plans again from
    the current tree.
  - **Hidden neighbours.** When the next operation names a robot hidden beyond its initiator's
    ``K`` slots, it is rewritten by :func:`detour`: the initiator first parks some visible
    neighbours on another one until it has at most ``K`` neighbours (all visible), the
    operation runs, and the parked robots are moved on to where the operation would have left
    them -- the same tree in the end. If no detour fits for ``patience`` steps, the initiator
    hands one visible neighbour to another (a *visibility repair*) and the planner re-plans.
* ``done`` is ``True`` once the tree equals the target and nothing it issued is pending; from
  then on every action is the no-op.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from baselines.base import Observation
from swarm_env.env.actions import ActionCodec
from swarm_env.topology.errors import InvalidOperationError
from swarm_env.topology.operations import (
    Leafization,
    LeafTransfer,
    Operation,
    SuperLeafization,
    SuperLeafTransfer,
)
from swarm_env.topology.prufer import plan, tree_from_prufer
from swarm_env.topology.tree import Tree

__all__ = ["PlannerPolicy", "decompose", "detour", "resolve_target", "to_action"]


def decompose(op: Operation, tree: Tree) -> list[Operation]:
    """``op`` as operations the action space expresses, with the same effect on ``tree``.

    * ``SuperLeafization(j, k, keep)``: empty ``keep`` -> ``Leafization(j, k)``; one kept
      neighbour -> unchanged (the ``SL`` action); ``|keep| >= 2`` -> one transfer of each moved
      neighbour ``p`` (every ``p`` in ``N_j`` outside ``keep`` and ``k``) from ``j`` to ``k``,
      in increasing ``p``.
    * ``SuperLeafTransfer(l, j, k)`` with ``l`` a leaf -> ``LeafTransfer(l, j, k)``.
    * Anything else -> ``[op]``.

    Every transfer is ``LeafTransfer`` for a leaf and ``SuperLeafTransfer`` otherwise. Raises
    :class:`~swarm_env.topology.errors.InvalidOperationError` if ``op`` is not legal on ``tree``.
    """
    op.check(tree)
    if isinstance(op, SuperLeafization):
        if not op.keep:
            return [Leafization(op.j, op.k)]
        if len(op.keep) == 1:
            return [op]
        keep = set(op.keep)
        moved = [p for p in tree.neighbors(op.j) if p != op.k and p not in keep]
        return [_transfer(tree, p, op.j, op.k) for p in moved]
    if isinstance(op, SuperLeafTransfer):
        return [_transfer(tree, op.l, op.j, op.k)]
    return [op]


def _transfer(tree: Tree, l: int, j: int, k: int) -> Operation:
    # Moving p's branch does not change p's degree, so the leaf test on `tree` stays valid for
    # every transfer of a decomposition.
    return LeafTransfer(l, j, k) if tree.degree(l) == 1 else SuperLeafTransfer(l, j, k)


def to_action(op: Operation, slots_j: np.ndarray, codec: ActionCodec) -> int | None:
    """The action index of ``op`` for its initiator, or ``None`` if a robot is not in a slot.

    ``slots_j`` is the initiator's row of the env's slot array. ``op`` must be expressible in
    one action (the output of :func:`decompose`); a ``SuperLeafTransfer`` is assumed to move a
    non-leaf (``decompose`` turns leaf moves into ``LeafTransfer``).
    """
    where = {int(r): s for s, r in enumerate(slots_j.tolist())}

    def slot(x: int) -> int | None:
        return where.get(x)

    if isinstance(op, Leafization):
        k = slot(op.k)
        return None if k is None else codec.encode("L", k)
    if isinstance(op, LeafTransfer | SuperLeafTransfer):
        a, b = slot(op.l), slot(op.k)
        if a is None or b is None:
            return None
        return codec.encode("LT" if isinstance(op, LeafTransfer) else "SLT", a, b)
    if isinstance(op, SuperLeafization):
        if len(op.keep) != 1:
            raise ValueError(f"{op} keeps {len(op.keep)} neighbours; decompose it first")
        a, b = slot(op.keep[0]), slot(op.k)
        if a is None or b is None:
            return None
        return codec.encode("SL", a, b)
    raise TypeError(f"not an operation: {op!r}")


def detour(op: Operation, tree: Tree, visible: Sequence[int], K: int) -> list[Operation] | None:
    """``op`` rewritten so that its initiator ``j`` needs to address only ``visible`` robots.

    When ``j`` has more than ``K`` neighbours and ``op`` names one outside ``visible`` (``j``'s
    slots), ``j`` first hands some visible neighbours ``v`` it does not name to one visible
    neighbour ``w`` it does not name (``T(v, j, w)``), which lowers its degree toward ``K``
    (with at most ``K`` neighbours every one is visible); then ``op``; then each ``v`` is moved
    on from ``w`` to where ``op`` would have left it: back to ``j`` after a transfer, to ``k``
    after a (super) leafization, which moved ``w`` to ``k`` (``T(v, w, j or k)``). Applied in
    order, the result is ``op.apply(tree)``, every step legal (tested). ``w`` is the named-free
    neighbour of lowest degree and receives at most ``K - deg(w)`` robots, so that it can
    address them again; fewer than ``deg(j) - K`` may move, and another detour can follow.

    Returns ``None`` when nothing needs rewriting (``op`` is addressable) or no detour fits.
    """
    op.check(tree)
    j = op.initiator
    named = set(_addressed(op)) - {j}
    seen = set(visible)
    if named <= seen:
        return None
    need = tree.degree(j) - K
    free = sorted((x for x in seen if x not in named), key=lambda x: (tree.degree(x), x))
    if need <= 0 or len(free) < 2:
        return None
    w = free[0]
    room = K - tree.degree(w)
    # Leaves first: a leaf's move is a quick LT.
    movers = sorted(free[1:], key=lambda x: (tree.degree(x) != 1, x))[: min(need, room)]
    if not movers:
        return None
    back = op.k if isinstance(op, Leafization | SuperLeafization) else j
    return (
        [_transfer(tree, v, j, w) for v in movers]
        + [op]
        + [_transfer(tree, v, w, back) for v in movers]
    )


def resolve_target(target: Any, tree: Tree) -> Tree:
    """The target tree for ``target`` (see the module) given the current ``tree``."""
    n = tree.n
    if isinstance(target, Tree):
        goal = target
    elif isinstance(target, str):
        if target == "star":
            goal = Tree.star(n, center=int(np.argmax(tree.degrees())))
        elif target == "path":
            goal = Tree.path(n)
        else:
            raise ValueError(
                f"target {target!r} is invalid: use 'star', 'path', a Tree or a Prüfer sequence"
            )
    elif isinstance(target, Sequence | np.ndarray):
        goal = tree_from_prufer(list(target))
    else:
        raise TypeError(
            f"target must be 'star', 'path', a Tree or a Prüfer sequence, got "
            f"{type(target).__name__}"
        )
    if goal.n != n:
        raise ValueError(f"target has {goal.n} nodes but the swarm has {n} robots")
    return goal


class PlannerPolicy:
    """Centralised baseline: execute the Prüfer plan toward a target tree (see the module).

    Parameters
    ----------
    env : SwarmEnv
        The env it acts in (read every step: tree, slots, locks, pending operations).
    target : Tree, Prüfer sequence, "star" or "path"
    window : int
        Lookahead of the parallel issue, ``>= 1`` (``1``: strictly one operation at a time).
    patience : int
        Steps to wait on an operation blocked by a hidden neighbour before repairing, ``>= 0``.

    Attributes
    ----------
    replans, detours, repairs : int
        This episode: plans made after the first one, operations rewritten by :func:`detour`,
        and visibility repairs issued (the last resort when no detour fits).
    """

    name = "planner"
    centralised = True

    def __init__(self, env: Any, target: Any = "star", window: int = 16, patience: int = 4):
        if isinstance(window, bool) or not isinstance(window, int) or window < 1:
            raise ValueError(f"window must be an integer >= 1, got {window!r}")
        if isinstance(patience, bool) or not isinstance(patience, int) or patience < 0:
            raise ValueError(f"patience must be an integer >= 0, got {patience!r}")
        if isinstance(target, str) and target not in ("star", "path"):
            raise ValueError(
                f"target {target!r} is invalid: use 'star', 'path', a Tree or a Prüfer sequence"
            )
        self.env = env
        self.target = target
        self.window = window
        self.patience = patience
        self.reset()

    def __repr__(self) -> str:
        return f"PlannerPolicy(target={self.target!r}, window={self.window})"

    def reset(self, seed: int | None = None) -> None:
        """Forget the plan; the next ``act`` resolves the target and plans from the env's tree."""
        self.goal: Tree | None = None
        self._queue: list[Operation] | None = None
        self._inflight: list[Operation] = []
        self._model: Tree | None = None
        self._stale = False
        self._blocked_steps = 0
        self.replans = -1
        self.repairs = 0
        self.detours = 0

    @property
    def done(self) -> bool:
        """The tree is the target and nothing issued is pending."""
        return self.goal is not None and not self._inflight and self.env.tree == self.goal

    # ------------------------------------------------------------------ the step
    def act(self, observations: Mapping[str, Observation]) -> dict[str, int]:
        env = self.env
        actions = {a: 0 for a in observations}
        tree = env.tree
        if self.goal is None:
            self.goal = resolve_target(self.target, tree)
        self._account(tree)
        if not self._inflight and (self._stale or self._queue is None or self._model != tree):
            self._replan(tree)
        if self._queue is None or (not self._queue and not self._inflight):
            return actions

        issued, hidden_head = self._scan(observations, actions)
        if hidden_head and not issued:
            # The head operation names a robot hidden from its initiator: rewrite it with
            # detours that bring the initiator down to K neighbours, then scan again.
            op = self._queue[0]
            j = op.initiator
            visible = [int(r) for r in env.slots[j] if r < tree.n]
            rewritten = detour(op, self._sim(tree), visible, env.K)
            if rewritten is not None:
                self._queue[0:1] = rewritten
                self.detours += 1
                issued, hidden_head = self._scan(observations, actions)
        if issued or self._inflight:
            self._blocked_steps = 0
        elif hidden_head:
            self._blocked_steps += 1
            if self._blocked_steps > self.patience:
                self._repair(self._queue[0], observations, actions)
        return actions

    def _sim(self, tree: Tree) -> Tree:
        """The tree once every pending operation of ours has committed."""
        for op in self._inflight:
            tree = op.apply(tree)
        return tree

    def _scan(
        self, observations: Mapping[str, Observation], actions: dict[str, int]
    ) -> tuple[list[int], bool]:
        """Issue the window's issuable operations into ``actions``.

        Returns the issued window positions (already moved to the in-flight list) and whether
        the head operation was free to run but names a robot hidden from its initiator.
        """
        env = self.env
        agents = env.possible_agents
        slots, locked, codec = env.slots, env.locked, env.codec
        assert self._queue is not None
        sim = self._sim(env.tree)
        blocked = set(np.flatnonzero(locked).tolist())
        issued: list[int] = []
        hidden_head = False
        for idx, op in enumerate(self._queue[: self.window]):
            try:
                inv = op.involved(sim)
                nxt = op.apply(sim)
            except InvalidOperationError:
                # The plan no longer fits the tree (it cannot happen for a correct plan; kept
                # as a safety net): stop here and plan afresh once the pending ones end.
                self._stale = True
                break
            if not (inv & blocked):
                j = op.initiator
                agent = agents[j]
                action = to_action(op, slots[j], codec) if agent in observations else None
                if action is None:
                    hidden_head = hidden_head or idx == 0
                elif observations[agent]["action_mask"][action] and not actions[agent]:
                    actions[agent] = action
                    issued.append(idx)
            blocked |= inv
            sim = nxt
        for idx in reversed(issued):
            self._inflight.append(self._queue.pop(idx))
        return issued, hidden_head

    # ------------------------------------------------------------------ bookkeeping
    def _account(self, tree: Tree) -> None:
        """Settle last step's requests: committed, aborted, pending or refused."""
        env = self.env
        commits = list(env.last_commits)
        aborts = list(env.last_aborts)
        pending = list(env.pending)
        still: list[Operation] = []
        for op in self._inflight:
            if op in commits:
                commits.remove(op)
                model = self._model
                self._model = op.apply(model) if model is not None and _legal(op, model) else None
            elif op in pending:
                pending.remove(op)
                still.append(op)
            else:
                # Aborted or refused: the plan must be made again from the tree as it is.
                if op in aborts:
                    aborts.remove(op)
                self._stale = True
        self._inflight = still
        if self._model is None:
            self._stale = True

    def _replan(self, tree: Tree) -> None:
        assert self.goal is not None
        queue: list[Operation] = []
        t = tree
        for op in plan(tree, self.goal):
            for part in decompose(op, t):
                queue.append(part)
                t = part.apply(t)
        if t != self.goal:  # pragma: no cover - the planner's own guarantee
            raise RuntimeError("the Prüfer plan does not reach its target (a planner bug)")
        self._queue = queue
        self._model = tree
        self._stale = False
        self._blocked_steps = 0
        self.replans += 1

    def _repair(
        self, op: Operation, observations: Mapping[str, Observation], actions: dict[str, int]
    ) -> None:
        """Lower the initiator's degree by one transfer among its visible, unaddressed slots."""
        env = self.env
        j = op.initiator
        agent = env.possible_agents[j]
        if agent not in observations:
            return
        mask = observations[agent]["action_mask"]
        tree = env.tree
        row = env.slots[j]
        args = {x for x in _addressed(op) if x != j}
        visible = [(s, int(r)) for s, r in enumerate(row.tolist()) if r < tree.n and r not in args]
        codec = env.codec
        for s, v in sorted(visible, key=lambda sv: (tree.degree(sv[1]) != 1, sv[1])):
            kind = "LT" if tree.degree(v) == 1 else "SLT"
            for s2, _w in visible:
                if s2 == s:
                    continue
                a = codec.encode(kind, s, s2)
                if mask[a]:
                    actions[agent] = a
                    self.repairs += 1
                    self._stale = True
                    self._inflight.append(
                        ActionCodec.make_operation(codec.kind[a], j, int(row[s]), int(row[s2]))
                    )
                    self._blocked_steps = 0
                    return


def _addressed(op: Operation) -> tuple[int, ...]:
    """The robots an operation's action names (its initiator first)."""
    if isinstance(op, Leafization):
        return (op.j, op.k)
    if isinstance(op, LeafTransfer | SuperLeafTransfer):
        return (op.j, op.l, op.k)
    if isinstance(op, SuperLeafization):
        return (op.j, op.k, *op.keep)
    raise TypeError(f"not an operation: {op!r}")


def _legal(op: Operation, tree: Tree) -> bool:
    try:
        op.check(tree)
    except InvalidOperationError:
        return False
    return True
