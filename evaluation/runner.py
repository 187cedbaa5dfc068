"""Run one episode of a policy in the swarm env and measure it (an :class:`EpisodeRecord`).

Contract
--------
* :func:`run_policy` ``(env, policy, target, ...)`` resets ``env`` and ``policy`` with one seed,
  steps until the measurements are complete or ``max_steps`` env steps have passed, and returns
  the :class:`~evaluation.metrics.EpisodeRecord`. One sample is taken after ``reset`` and one
  after every step.
* :func:`run_episode` ``(spec)`` builds the env and the policy named by an
  :class:`EpisodeSpec` (policy name, swarm size, seed, distance preset, ...) and calls
  :func:`run_policy`. Specs are plain frozen values, so they pickle for worker processes.
  :func:`check_spec` ``(spec)`` raises what :func:`run_episode` would raise before its first
  step (unknown policy, bad value, invalid env config, negative seed, a learned policy's
  observation options not matched), without building an env: the benchmark checks every
  policy × size up front with it.
* Policies are looked up by name: :data:`POLICIES` maps a name to a :class:`PolicyEntry`
  (which target it pursues and how to build it); :data:`PREFIX_HANDLERS` maps a prefix such as
  ``"ppo"`` to a function of the rest of the string (``"ppo:PATH"`` -> handler(``"PATH"``)).
  ``ppo:PATH`` loads a MaskablePPO model saved by ``python -m training.train``
  (:class:`training.policy.PPOPolicy`; torch is imported only then) when the name is resolved
  (a missing or unreadable file, or an empty ``PATH``, raises ``ValueError`` naming it); its
  target is the one it was trained for (star / path / none for coverage). ``ppo-sampled:PATH``
  is the same model with each action drawn from its distribution, seeded per episode (a
  diagnostic: the benchmark's learned-policy protocol is ``ppo:``, deterministic);
  ``ppo-unwait:PATH`` is ``ppo:`` with a seeded way out of team-wide waits
  (:class:`training.policy.UnwaitPPOPolicy`), and ``ppo-unwait-backoff:PATH`` adds each
  robot's random back-off after its own operation aborted.
  ``ppo:`` never unpickles the zip (``docs/training.md``, "Loading models safely");
  ``ppo-unsafe:PATH`` is the opt-in that does, for trusted files. A learned policy's
  ``requires`` are every recorded option that changes observations, actions or dynamics,
  defaults included (``n_robots`` never), and a model of another env version is refused. Other
  prefixes can be added with :func:`register_prefix`. :func:`resolve_policy` raises
  ``KeyError`` naming the known names.

When does an episode stop, and how does the env's termination fit in
--------------------------------------------------------------------
The env terminates when its objective's target is met and nothing is pending (after which
``env.step`` may not be called). "Arrangement finished" comes *after* the topology, once the
robots have moved into formation, so the episode must outlive that termination:

* The env is built with the options of the target's task goal (``Goal.options``) --
  ``lambda2``/``"max"`` for a star, ``lambda2``/``"min"`` (``lambda2_tol = 1e-9``) for a path --
  so a policy (a learned one included) sees the task features it was trained on. A given tree
  or no target uses ``coverage``, which never terminates, so those episodes run to
  ``max_steps`` unless the arrangement completes first.
* After the env terminates, stepping continues as **no-op steps on the env's world**: with no
  operation pending and every robot requesting a no-op, an env step is exactly
  ``ticks_per_step`` world ticks with no attraction (the scheduler has nothing to commit or
  abort, the tree is fixed); :func:`settle_step` does exactly that through ``env.world``
  (``tests/evaluation/test_evaluation.py`` checks it against stepping a non-terminating env
  with no-ops).
* The loop ends when both "arrangement finished" and "formation at rest" have been seen (for
  a policy with a target), or after ``max_steps`` steps. ``max_steps`` must not exceed the
  env's own ``max_steps``, so the env never truncates an episode the runner would continue.
* A :class:`~swarm_env.world.safety.ConnectivityViolation` raised by the world (a link loss) is
  counted as one link loss and ends the episode; it is a bug upstream and must never happen.

Operation rounds are derived from ``env.last_commits`` (the operations committed during the
step, in commit order): replaying them on the tree before the step gives each operation's
``involved`` set on the tree it was applied to, and the replay must end at ``env.tree``
(checked; a mismatch raises ``RuntimeError``).
"""

from __future__ import annotations

import dataclasses
import math
import time as _time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from evaluation.metrics import ArrangementCriteria, EpisodeRecord, EpisodeRecorder, Target
from swarm_env.env.parallel_env import SwarmEnv
from swarm_env.tasks import goals
from swarm_env.topology.prufer import tree_from_prufer
from swarm_env.topology.tree import Tree
from swarm_env.topology_v2 import parallel_env
from swarm_env.world.safety import ConnectivityViolation
from training.signals import raise_pending

__all__ = [
    "DISTANCES",
    "PLANNER_TARGETS",
    "POLICIES",
    "PREFIX_HANDLERS",
    "EpisodeSpec",
    "Policy",
    "check_requires",
    "check_spec",
    "PolicyContext",
    "STOP_AT",
    "PolicyEntry",
    "default_max_steps",
    "distances_for",
    "preset_options",
    "env_options_for",
    "random_target_tree",
    "uniform_initial_tree",
    "register_prefix",
    "resolve_policy",
    "run_episode",
    "run_policy",
    "settle_step",
]

DISTANCES: tuple[str, ...] = ("default", "paper")
PLANNER_TARGETS: tuple[str, ...] = ("star", "path", "random")
_COUNTERS = ("started", "committed", "aborted", "rejected", "illegal")


class Policy(Protocol):
    """The protocol every policy implements (``baselines``)."""

    name: str
    centralised: bool

    def reset(self, seed: int | None = None) -> None: ...

    def act(self, observations: Mapping[str, Any]) -> Mapping[str, int]: ...


@dataclass(frozen=True)
class PolicyContext:
    """What a policy factory gets, after ``env.reset``.

    Attributes
    ----------
    env : SwarmEnv
        The reset env (a centralised policy may read ``env.tree`` etc.; decentralised ones
        must use only the observations).
    target : Target or None
        What the episode measures against (the planner's goal for a given tree).
    seed : int
    arg : str
        The part after ``prefix:`` for prefix-handled names, else ``""``.
    options : mapping
        Extra options of the benchmark (e.g. ``planner_target``).
    """

    env: SwarmEnv
    target: Target | None
    seed: int
    arg: str = ""
    options: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class PolicyEntry:
    """How to build a named policy and which target it pursues.

    Attributes
    ----------
    target_kind : callable
        ``options -> "star" | "path" | "tree" | None``, decided before the env is built (it
        picks the env's objective).
    make : callable
        ``PolicyContext -> Policy``, called after ``env.reset``.
    requires : mapping
        Env config values the policy needs (a learned policy: every recorded option that
        changes its observations, actions or dynamics, :func:`training.policy.match_options`);
        an episode whose env differs raises ``ValueError`` naming them and the ``--env`` flags
        that match, rather than feeding the policy observations it never saw.
    """

    target_kind: Callable[[Mapping[str, Any]], str | None]
    make: Callable[[PolicyContext], Policy]
    requires: Mapping[str, Any] = field(default_factory=dict)


def _baseline(module: str, cls_name: str) -> Callable[[PolicyContext], Policy]:
    """Factory of a decentralised baseline: ``baselines.<module>.<cls_name>.for_env(env)``
    (which reads only the env's space facts, ``K`` and the observation layout)."""

    def make(ctx: PolicyContext) -> Policy:
        import importlib

        cls = getattr(importlib.import_module(f"baselines.{module}"), cls_name)
        return cls.for_env(ctx.env)

    return make


def _planner_kind(options: Mapping[str, Any]) -> str:
    t = options.get("planner_target", "star")
    if t not in PLANNER_TARGETS:
        raise ValueError(f"planner_target = {t!r} is invalid: must be one of {PLANNER_TARGETS}")
    return "tree" if t == "random" else t


def _make_planner(ctx: PolicyContext) -> Policy:
    from baselines.planner import PlannerPolicy

    assert ctx.target is not None
    # A given tree is the labelled goal; "star" / "path" the planner resolves itself (the star
    # centred on the initial tree's highest-degree robot, the path Tree.path(N)).
    goal = ctx.target.tree if ctx.target.tree is not None else ctx.target.kind
    return PlannerPolicy(ctx.env, goal)


def _make_tree(ctx: PolicyContext) -> Policy:
    from baselines.tree import TreePolicy

    assert ctx.target is not None and ctx.target.tree is not None
    # The same labelled goal as the planner's random target on this seed.
    return TreePolicy.for_env(ctx.env, target=ctx.target.tree)


def _make_star_winner(ctx: PolicyContext) -> Policy:
    from baselines.star import StarPolicy

    return StarPolicy.for_env(ctx.env, peel=False)


#: When an episode may stop early (see :func:`run_policy`).
STOP_AT = ("arrangement", "topology", "cap")

#: Built-in policies by name (the baselines of ``baselines/``).
POLICIES: dict[str, PolicyEntry] = {
    "star": PolicyEntry(lambda o: "star", _baseline("star", "StarPolicy")),
    # The star rule before peeling (StarPolicy(peel=False)): what the learned star policies'
    # published comparisons were measured against.
    "star-winner": PolicyEntry(lambda o: "star", _make_star_winner),
    # The decentralised executor, toward the planner's random target of the seed.
    "tree": PolicyEntry(lambda o: "tree", _make_tree),
    "line": PolicyEntry(lambda o: "path", _baseline("line", "LinePolicy")),
    "planner": PolicyEntry(_planner_kind, _make_planner),
    "random": PolicyEntry(lambda o: None, _baseline("simple", "RandomPolicy")),
    "noop": PolicyEntry(lambda o: None, _baseline("simple", "NoOpPolicy")),
}


def _ppo_entry(path: str, *, trust_pickles: bool = False) -> PolicyEntry:
    """``ppo:PATH``: a learned policy; its target is read from the model's record.

    The model is loaded here -- without unpickling, unless ``trust_pickles``
    (``ppo-unsafe:PATH``) -- so a missing, truncated, damaged or refused file, or one trained
    in another env version, raises ``ValueError`` naming the path when the name is resolved
    (the benchmark: before any episode runs). ``requires`` holds the recorded options an
    episode's env must match (:func:`training.policy.match_options`)."""
    prefix = "ppo-unsafe" if trust_pickles else "ppo"
    if not path:
        raise ValueError(
            f"policy '{prefix}:' names no model: give '{prefix}:PATH' (a .zip of training.train)"
        )
    # Imported here so that evaluation without learned policies never loads torch.
    from training.policy import (
        check_env_version,
        load_cached,
        match_options,
        model_record,
        target_kind_of_env,
    )

    try:
        record = model_record(path)
        check_env_version(f"{prefix}:{path}", record)
        kind = target_kind_of_env(record["env"])
        requires = match_options(record["env"])
        load_cached(path, trust_pickles=trust_pickles)
    except FileNotFoundError:
        raise ValueError(f"policy '{prefix}:{path}': no model file at {path!r}") from None
    except ValueError as e:
        raise ValueError(f"policy '{prefix}:{path}': {e}") from None
    return PolicyEntry(
        lambda o, k=kind: k,
        lambda ctx: load_cached(path, trust_pickles=trust_pickles),
        requires=requires,
    )


def _ppo_unsafe_entry(path: str) -> PolicyEntry:
    """``ppo-unsafe:PATH``: ``ppo:PATH`` loaded with ``MaskablePPO.load``, which unpickles the
    zip and so runs any code in it: the explicit opt-in for a trusted file."""
    return _ppo_entry(path, trust_pickles=True)


def _ppo_sampled_entry(path: str) -> PolicyEntry:
    """``ppo-sampled:PATH``: the same model, actions drawn from its distribution, seeded per
    episode (a diagnostic; :class:`training.policy.SampledPPOPolicy`)."""
    from training.policy import SampledPPOPolicy, load_cached

    entry = _ppo_entry(path)
    return dataclasses.replace(entry, make=lambda ctx: SampledPPOPolicy(load_cached(path)))


def _ppo_unwait_entry(path: str) -> PolicyEntry:
    """``ppo-unwait:PATH``: the deterministic policy with a seeded way out of team-wide waits
    (:class:`training.policy.UnwaitPPOPolicy`)."""
    from training.policy import UnwaitPPOPolicy, load_cached

    entry = _ppo_entry(path)
    return dataclasses.replace(entry, make=lambda ctx: UnwaitPPOPolicy(load_cached(path)))


def _ppo_unwait_backoff_entry(path: str) -> PolicyEntry:
    """``ppo-unwait-backoff:PATH``: ``ppo-unwait:PATH`` whose robots also back off for a random
    1..10 steps after their own operation aborted (:class:`training.policy.UnwaitPPOPolicy`,
    ``backoff=10``)."""
    from training.policy import UnwaitPPOPolicy, load_cached

    entry = _ppo_entry(path)
    return dataclasses.replace(
        entry, make=lambda ctx: UnwaitPPOPolicy(load_cached(path), backoff=10)
    )


#: Handlers of ``prefix:arg`` names: ``prefix -> (arg -> PolicyEntry)``.
PREFIX_HANDLERS: dict[str, Callable[[str], PolicyEntry]] = {
    "ppo": _ppo_entry,
    "ppo-unsafe": _ppo_unsafe_entry,
    "ppo-sampled": _ppo_sampled_entry,
    "ppo-unwait": _ppo_unwait_entry,
    "ppo-unwait-backoff": _ppo_unwait_backoff_entry,
}


def register_prefix(prefix: str, handler: Callable[[str], PolicyEntry]) -> None:
    """Register the handler of names ``"prefix:ARG"`` (e.g. ``"ppo"`` for learned policies)."""
    if not prefix or ":" in prefix:
        raise ValueError(f"prefix must be a non-empty string without ':', got {prefix!r}")
    PREFIX_HANDLERS[prefix] = handler


def resolve_policy(name: str) -> tuple[PolicyEntry, str]:
    """The entry of a policy name and the argument after its prefix (``""`` for plain names).

    Raises
    ------
    KeyError
        If the name (or its prefix) is unknown; the message lists the known ones.
    """
    if not isinstance(name, str):
        raise TypeError(f"policy name must be a string, got {type(name).__name__}")
    if name in POLICIES:
        return POLICIES[name], ""
    prefix, sep, arg = name.partition(":")
    if sep and prefix in PREFIX_HANDLERS:
        return PREFIX_HANDLERS[prefix](arg), arg
    raise KeyError(
        f"unknown policy {name!r}; known: {sorted(POLICIES)} and prefixes "
        f"{sorted(PREFIX_HANDLERS)} as 'prefix:ARG'"
    )


# ---------------------------------------------------------------------------- env setup
def distances_for(n: int, preset: str) -> dict[str, float]:
    """``R_range``, ``R_mission``, ``R_transfer`` of a preset: ``"default"`` (the 15-robot
    2.5 / 1.5 / 1.0 m at every size) or ``"paper"`` (:func:`swarm_env.registry.paper_distances`,
    scaled by ``max(n, 15) / 15``)."""
    if preset == "default":
        return {"R_range": 2.5, "R_mission": 1.5, "R_transfer": 1.0}
    if preset == "paper":
        from swarm_env.registry import paper_distances

        return dict(paper_distances(n))
    raise ValueError(f"distances = {preset!r} is invalid: must be one of {DISTANCES}")


def preset_options(n: int, preset: str) -> dict[str, Any]:
    """Env options of a distance preset besides the distances: ``{}`` for ``"default"``; for
    ``"paper"`` the scaled ``op_timeout`` and the fixed robot size (``world_options``) of
    :func:`swarm_env.registry.paper_preset`."""
    if preset == "paper":
        from swarm_env.registry import paper_preset

        p = paper_preset(n)
        return {"op_timeout": p["op_timeout"], "world_options": p["world_options"]}
    distances_for(n, preset)  # validates the name
    return {}


def env_options_for(target_kind: str | None) -> dict[str, Any]:
    """The env options of a target kind: its task goal's (module docstring), else coverage."""
    if target_kind in ("tree", None):
        return {"objective": "coverage", "target": "max"}
    try:
        return dict(goals()[target_kind].options)
    except (KeyError, TypeError):
        raise ValueError(f"unknown target kind {target_kind!r}") from None


def default_max_steps(n: int) -> int:
    """The default episode cap for ``n`` robots: ``400 + 20 n`` steps (0.5 s each by default)."""
    return 400 + 20 * int(n)


def _prufer_tree(n: int, seed: int, stream: int) -> Tree:
    """A uniformly random labelled tree on ``n`` nodes (a uniform Prüfer sequence) from the
    generator seeded by ``(seed, n, stream)``."""
    if n <= 2:
        return Tree.path(n)
    rng = np.random.default_rng([int(seed), int(n), stream])
    return tree_from_prufer(rng.integers(0, n, size=n - 2).tolist(), n)


def random_target_tree(n: int, seed: int) -> Tree:
    """A uniformly random labelled tree on ``n`` nodes (a uniform Prüfer sequence), seeded."""
    return _prufer_tree(n, seed, 0x7A5)


def uniform_initial_tree(n: int, seed: int) -> Tree:
    """A uniformly random labelled tree on ``n`` nodes to start from, seeded from ``(seed, n)``
    on a stream of its own: unrelated to the env's draws and to :func:`random_target_tree` for
    the same seed, so a target is not the start."""
    return _prufer_tree(n, seed, 0x11E)


# ---------------------------------------------------------------------------- the loop
def settle_step(env: SwarmEnv) -> None:
    """One no-op env step on the world of a terminated env: ``ticks_per_step`` free ticks.

    Raises
    ------
    RuntimeError
        If an operation is still pending (then a no-op step is not just world ticks).
    """
    if env.pending:
        raise RuntimeError("settle_step needs an env with no pending operation")
    world = env.world
    for _ in range(env.config.ticks_per_step):
        world.tick(None)


def _commit_involved(before: Tree, env: SwarmEnv) -> list[frozenset[int]]:
    tree = before
    out = []
    for op in env.last_commits:
        out.append(op.involved(tree))
        tree = op.apply(tree)
    if tree != env.tree:
        raise RuntimeError(
            "replaying env.last_commits on the tree before the step does not give env.tree"
        )
    return out


def run_policy(
    env: SwarmEnv,
    policy: Policy | Callable[[PolicyContext], Policy],
    target: Target | None,
    *,
    seed: int,
    max_steps: int | None = None,
    criteria: ArrangementCriteria | None = None,
    record_trajectory: bool = False,
    meta: Mapping[str, Any] | None = None,
    options: Mapping[str, Any] | None = None,
    stop_at: str = "arrangement",
    sample_geometry: bool = True,
) -> EpisodeRecord:
    """Run one measured episode.

    Parameters
    ----------
    env : SwarmEnv
        Not necessarily reset; it is reset with ``seed``.
    policy : Policy or callable
        A policy, or a factory ``PolicyContext -> Policy`` called after the reset (for
        policies that need the initial tree, such as the planner). Its ``reset(seed)`` is
        called after the env's.
    target : Target or None
    seed : int
    max_steps : int, optional
        Episode cap in env steps, at most (and by default) ``env.config.max_steps``.
    criteria : ArrangementCriteria, optional
    record_trajectory : bool
        Keep every sample's positions in the record.
    meta : mapping, optional
        Extra ``meta`` entries for the record (policy name, ...).
    options : mapping, optional
        Passed to a policy factory as ``PolicyContext.options``.
    stop_at : {"arrangement", "topology"}
        ``"arrangement"`` (default): keep going after the env terminates until the formation
        is arranged and at rest (or the cap). ``"topology"``: stop as soon as the env
        terminates (its target is met and nothing is pending); arrangement measures are then
        missing. ``"cap"``: always run to the cap (e.g. to compare coverage at equal time).
        Episodes without a target always run to the cap.
    sample_geometry : bool
        ``False``: the disk-graph λ2, coverage and hull series are taken at the first and the
        last sample only (``EpisodeRecorder.sample_geometry``), for long runs at large N.
        Needs ``stop_at`` other than ``"arrangement"``.

    Returns
    -------
    EpisodeRecord
        ``meta`` also holds ``n``, ``seed``, ``target``, the distances, ``step_duration``,
        ``max_steps``, ``env_terminated_step`` and ``violation``; ``measures`` also
        ``wall_time`` (seconds).
    """
    if stop_at not in STOP_AT:
        raise ValueError(f"stop_at = {stop_at!r} is invalid: must be one of {STOP_AT}")
    if not sample_geometry and stop_at == "arrangement":
        raise ValueError(
            "sample_geometry = False needs stop_at = 'topology' or 'cap': arrangement is "
            "judged on the disk graph's λ2 at every step"
        )
    cfg = env.config
    cap = cfg.max_steps if max_steps is None else int(max_steps)
    if not 1 <= cap <= cfg.max_steps:
        raise ValueError(
            f"max_steps = {max_steps} is invalid: must be in 1..env.config.max_steps "
            f"({cfg.max_steps}), so that the env never truncates first"
        )
    criteria = ArrangementCriteria() if criteria is None else criteria
    rec = EpisodeRecorder(
        target,
        R_range=cfg.R_range,
        r_sense=float(cfg.r_sense),
        step_duration=cfg.step_duration,
        criteria=criteria,
        record_trajectory=record_trajectory,
        sample_geometry=sample_geometry,
    )
    wall0 = _time.perf_counter()
    obs, infos = env.reset(seed=seed)
    if not (callable(getattr(policy, "act", None)) and callable(getattr(policy, "reset", None))):
        policy = policy(PolicyContext(env, target, seed, options=dict(options or {})))
    policy.reset(seed)
    agent0 = env.possible_agents[0]

    def counters(info: Mapping[str, Any]) -> dict[str, int]:
        return {k: int(info[f"ops_{k}_total"]) for k in _COUNTERS}

    last = counters(infos[agent0])
    rec.record(
        time=env.time, step=0, tree=env.tree, positions=env.positions, counters=last, n_pending=0
    )
    terminated_at: float = math.nan
    violation = False
    step = 0
    while step < cap and not (rec.finished and stop_at == "arrangement"):
        step += 1
        if math.isnan(terminated_at):
            before = env.tree
            actions = policy.act(obs)
            try:
                obs, _, terms, truncs, infos = env.step(actions)
            except ConnectivityViolation:
                rec.add_violation()
                violation = True
                break
            raise_pending()  # a stop deferred out of numba's loader (training.signals)
            rec.add_commits(_commit_involved(before, env))
            last = counters(infos[agent0])
            if any(terms.values()):
                terminated_at = step
                if stop_at == "topology":
                    rec.record(
                        time=env.time,
                        step=step,
                        tree=env.tree,
                        positions=env.positions,
                        counters=last,
                        n_pending=len(env.pending),
                    )
                    break
            elif any(truncs.values()) and step < cap:  # cap <= cfg.max_steps forbids it
                raise RuntimeError(f"the env truncated at step {step} before the cap {cap}")
            positions = env.positions
        else:
            try:
                settle_step(env)
            except ConnectivityViolation:
                rec.add_violation()
                violation = True
                break
            positions = np.array(env.world.positions)
        rec.record(
            time=env.time,
            step=step,
            tree=env.tree,
            positions=positions,
            counters=last,
            n_pending=len(env.pending),
        )
    full_meta = {
        "policy": getattr(policy, "name", type(policy).__name__),
        **dict(meta or {}),
        "policy_name": getattr(policy, "name", type(policy).__name__),
        "centralised": bool(getattr(policy, "centralised", False)),
        "n": cfg.n_robots,
        "seed": int(seed),
        "target": target.kind if target is not None else "none",
        "R_range": cfg.R_range,
        "R_mission": cfg.R_mission,
        "R_transfer": cfg.R_transfer,
        "step_duration": cfg.step_duration,
        "max_steps": cap,
        "env_terminated_step": terminated_at,
        "violation": violation,
        **{f"crit_{f.name}": getattr(criteria, f.name) for f in dataclasses.fields(criteria)},
    }
    record = rec.finish(full_meta)
    record.measures["wall_time"] = _time.perf_counter() - wall0
    return record


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode of the benchmark, as a picklable value.

    Attributes
    ----------
    policy : str
        A name :func:`resolve_policy` knows.
    n : int
        Swarm size.
    seed : int
        Seeds the env (initial positions and tree, request order) and the policy; the same
        seed gives every policy the same initial state.
    distances : {"default", "paper"}
    max_steps : int or None
        ``None``: :func:`default_max_steps` ``(n)``.
    planner_target : {"star", "path", "random"}
        The planner's goal (``"random"``: :func:`random_target_tree` ``(n, seed)``).
    criteria : ArrangementCriteria
    record_trajectory : bool
    env_options : tuple of (str, value)
        Extra :class:`~swarm_env.env.config.SwarmConfig` fields (override everything else).
    stop_at : {"arrangement", "topology"}
        See :func:`run_policy`.
    """

    policy: str
    n: int
    seed: int
    distances: str = "default"
    max_steps: int | None = None
    planner_target: str = "star"
    criteria: ArrangementCriteria = field(default_factory=ArrangementCriteria)
    record_trajectory: bool = False
    env_options: tuple[tuple[str, Any], ...] = ()
    stop_at: str = "arrangement"


def _setup(spec: EpisodeSpec) -> tuple[PolicyEntry, str, dict[str, Any], Target | None, int, dict]:
    """``(entry, arg, options, target, cap, env_kwargs)`` of an episode, without an env."""
    entry, arg = resolve_policy(spec.policy)
    options = {"planner_target": spec.planner_target}
    kind = entry.target_kind(options)
    if kind == "tree":
        target: Target | None = Target("tree", random_target_tree(spec.n, spec.seed))
    elif kind is None:
        target = None
    else:
        target = Target(kind)
    cap = default_max_steps(spec.n) if spec.max_steps is None else spec.max_steps
    # Later entries win: a spec's own env_options override the preset's distances and timing.
    env_kwargs = {
        **distances_for(spec.n, spec.distances),
        **preset_options(spec.n, spec.distances),
        **env_options_for(kind),
        **dict(spec.env_options),
    }
    return entry, arg, options, target, cap, env_kwargs


def check_requires(policy: str, entry: PolicyEntry, config: Any) -> None:
    """``ValueError`` naming each option of ``entry.requires`` (a learned policy's recorded env)
    that the env config ``config`` differs in, and the flags that match; ``policy`` names it."""

    def value(k: str) -> Any:
        v = getattr(config, k)
        return dict(v) if isinstance(v, Mapping) else v

    wrong = {k: (v, value(k)) for k, v in entry.requires.items() if value(k) != v}
    if wrong:
        from training.policy import mismatch_message  # only learned policies require options

        raise ValueError(mismatch_message(policy, wrong))


def check_spec(spec: EpisodeSpec) -> None:
    """Raise what :func:`run_episode` ``(spec)`` would raise before its first step, without
    building the env: ``KeyError`` for an unknown policy, ``ValueError`` for a bad value, an
    env config that is invalid, a negative seed, or one that differs from what a learned
    policy was trained with (see :class:`PolicyEntry`)."""
    from swarm_env.env.config import SwarmConfig

    if isinstance(spec.seed, bool) or not isinstance(spec.seed, int) or spec.seed < 0:
        raise ValueError(f"seed = {spec.seed!r} is invalid: must be an integer >= 0")
    entry, _, _, _, cap, env_kwargs = _setup(spec)
    check_requires(spec.policy, entry, SwarmConfig(n_robots=spec.n, max_steps=cap, **env_kwargs))


def run_episode(spec: EpisodeSpec) -> EpisodeRecord:
    """Build the env and policy of ``spec`` and run :func:`run_policy`."""
    entry, arg, options, target, cap, env_kwargs = _setup(spec)
    env = parallel_env(n_robots=spec.n, max_steps=cap, **env_kwargs)
    try:
        check_requires(spec.policy, entry, env.config)
        return run_policy(
            env,
            lambda ctx: entry.make(dataclasses.replace(ctx, arg=arg)),
            target,
            seed=spec.seed,
            max_steps=cap,
            criteria=spec.criteria,
            record_trajectory=spec.record_trajectory,
            meta={
                "policy": spec.policy,
                "distances": spec.distances,
                "planner_target": spec.planner_target if spec.policy == "planner" else "",
            },
            options=options,
            stop_at=spec.stop_at,
        )
    finally:
        env.close()
