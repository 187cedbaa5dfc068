"""The PettingZoo parallel environment :class:`SwarmEnv` and its factory :func:`parallel_env`.

Over 450 lines because the class docstring is the env's whole user contract (spaces, actions,
rewards, episode end, arguments, infos) and the class is PettingZoo's API in one place.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from swarm_env._checks import as_int
from swarm_env.env.actions import ActionCodec
from swarm_env.env.config import MAX_SUPPORTED_ROBOTS, SwarmConfig
from swarm_env.env.observations import ObservationLayout, TreeArrays, neighbor_slots
from swarm_env.env.scheduler import Scheduler
from swarm_env.tasks import TASK_DIM, TaskState, make_task
from swarm_env.tasks.coverage import convex_hull_area, coverage_area
from swarm_env.topology.operations import Operation
from swarm_env.topology.spectral import algebraic_connectivity, algebraic_connectivity_of
from swarm_env.topology.tree import Tree
from swarm_env.world.params import WorldParams
from swarm_env.world.placement import (
    random_connected_positions,
    random_spanning_tree,
    realise_tree,
)
from swarm_env.world.world import World

__all__ = ["ResetArrays", "StepArrays", "SwarmEnv", "observe_swarm"]

_RESET_OPTIONS = ("initial_tree", "positions")
_INT_TYPES = (int, np.integer)  # the types an action dict's values take the fast path with
_COUNTERS = ("started", "committed", "aborted", "rejected", "illegal")
#: Info metrics beyond ``lambda2_tree`` (``info_metrics="full"``, or a task's ``metrics``).
_METRICS: dict[str, Callable[[np.ndarray, SwarmConfig], float]] = {
    "lambda2_graph": lambda pos, cfg: _disk_graph_lambda2(pos, cfg.R_range),
    "coverage": lambda pos, cfg: coverage_area(pos, cfg.r_sense),
    "hull_area": lambda pos, cfg: convex_hull_area(pos),
}


class StepArrays(NamedTuple):
    """What :meth:`SwarmEnv.step_arrays` returns; row ``i`` is robot ``robot_i``.

    ``observations`` ``(N, D)`` float32 is the env's own array (``step``'s dict entries are
    views of it; the next step replaces it, never writes into it); ``action_masks`` ``(N, A)``
    int8 and ``accepted`` ``(N,)`` bool are copies; ``info`` holds the infos every robot shares
    (all keys but ``accepted``): ``infos["robot_i"] == dict(info, accepted=bool(accepted[i]))``
    (:meth:`SwarmEnv.robot_infos`).
    """

    observations: np.ndarray
    action_masks: np.ndarray
    reward: float
    terminated: bool
    truncated: bool
    info: dict[str, Any]
    accepted: np.ndarray


class ResetArrays(NamedTuple):
    """What :meth:`SwarmEnv.reset_arrays` returns, as :class:`StepArrays` (no one accepted)."""

    observations: np.ndarray
    action_masks: np.ndarray
    info: dict[str, Any]


class SwarmEnv(ParallelEnv):
    """Connectivity-aware topology control of a robot swarm, as a PettingZoo ``ParallelEnv``.

    ## Description

    ``N`` robots move in the plane, linked by a **spanning tree** of communication links that
    never breaks: every tree edge is at most ``R_range`` long at every tick (a safety filter in
    the world, checked every tick). The tree changes only through the four local operations of
    Khateri, Soma et al. (leafization L, leaf transfer LT, super leafization SL, super leaf
    transfer SLT), which together reach every labelled tree. Each robot sees its 2-hop
    neighbourhood and requests operations it initiates; accepted ones lock their robots, draw
    them together until the new links are in range, then switch the links in one tick.

    ## Action Space

    ``Discrete(1 + K + 3 K (K - 1))`` per robot (``K = max_neighbors``; 177 for ``K = 8``):
    no-op ``0``; ``L(k)`` ``1 + k``; ``LT(l, k)`` ``1 + K + p(l, k)``; ``SL(m, k)``
    ``1 + K + P + p(m, k)``; ``SLT(l, k)`` ``1 + K + 2P + p(l, k)``, with ``P = K (K - 1)``,
    ``p(a, b) = a (K - 1) + (b if b < a else b - 1)`` and ``k``, ``l``, ``m`` neighbour slots
    of the initiator (:mod:`swarm_env.env.actions`, ``docs/spaces.md``). The observation's
    ``action_mask`` (``int8``) is 1 exactly for the actions that would be accepted if they
    were the step's only request.

    ## Observation Space

    ``Dict({"observation": Box(float32, (D,)), "action_mask": Box(0, 1, (A,), int8)})`` with
    ``D = 4 + 6 K + 5 K (K - 1) + T`` (``T = 4`` task features; 336 for ``K = 8``): own
    degree, lock, leaf flag and hidden-neighbour count; per neighbour slot presence, relative
    position / ``R_range``, degree, lock, leaf; per 2-hop slot presence, relative position,
    degree, lock; the task. No ids, no global quantities. Slots are ordered counter-clockwise
    by bearing from ``+x``; :mod:`swarm_env.env.observations` and ``docs/spaces.md`` give the
    layout, ``env.layout`` decodes it by name; ``state()`` is the global state.

    ## Rewards

    One team reward, the same for every robot, per step (``docs/rewards.md``)::

        potential_scale * (Φ_after - Φ_before)
        - op_cost * started - reject_cost * rejected - illegal_cost * illegal - abort_cost * aborted

    where Φ is the task's potential (:mod:`swarm_env.tasks`) and the counts are team totals.

    ## Starting State

    Random (default): robots placed one by one within ``R_mission`` of an earlier robot with no
    collisions, and a uniformly random spanning tree of the ``R_range`` disk graph. An explicit
    ``initial_tree`` is realised by a seeded placement; explicit ``positions`` are used as given.
    ``reset(options={"initial_tree": ..., "positions": ...})`` overrides both for one episode;
    ``options`` must be a mapping or ``None`` (else ``TypeError``); other names in it are
    ignored. Everything random is drawn from ``env.np_random``, seeded by ``reset(seed=...)``:
    a non-negative integer or ``None`` (a bool or another type: ``TypeError``; a negative one:
    ``ValueError``). Refused arguments raise and change nothing; a reset that fails past them
    (an ``initial_tree`` that cannot be placed) still ends the old episode: ``agents`` is empty
    and ``step``, ``state``, ``render`` raise ``RuntimeError`` until a reset succeeds.

    ## Episode End

    Termination: the task's target is met (``task.done``) and no operation is pending; all
    robots terminate together. Truncation: ``max_steps`` (alias ``max_cycles``) steps without
    termination. After either, ``env.agents`` is empty; call ``reset``.

    ## Arguments

    ``parallel_env(**options)`` or ``SwarmEnv(config=None, **options)``: every option is a field of
    :class:`~swarm_env.env.config.SwarmConfig` (defaults: 15 robots, ``R_range = 2.5``,
    ``R_mission = 1.5``, ``R_transfer = 1.0`` m, ``dt = 0.1`` s, 5 ticks per step, ``K = 8``,
    ``op_timeout = 10`` s, 500 steps, objective ``"lambda2"`` with target ``"max"``). An unknown
    option raises ``TypeError``; a bad value ``ValueError`` naming the field and the rule.
    ``max_cycles`` is an alias of ``max_steps`` (both with different values: ``ValueError``).

    Illegal (masked-out) actions: ``illegal_action="noop"`` ignores them, counts them in
    ``infos`` and charges ``illegal_cost``; ``"raise"`` raises ``ValueError`` naming robot,
    action and reason. Unknown agent names, non-integer (bools, floats, sequences and arrays
    of more than one value included: ``TypeError`` naming the robot) or out-of-range actions
    always raise. Numpy integers and 0-d integer arrays count as integers. Agents missing from
    the action dict do nothing.

    ``infos[agent]``: ``lambda2_tree``, ``lambda2_graph``, ``coverage``, ``hull_area`` (the
    latter three only with ``info_metrics="full"`` or when the task needs them,
    ``Task.metrics``; absent, never NaN, otherwise), ``potential``, ``ops_<c>`` and
    ``ops_<c>_total`` for ``c`` in started, committed, aborted, rejected, illegal (this step /
    cumulative), ``n_pending``, ``degree_histogram`` (``h[d]`` robots of degree ``d``, length
    ``N``, read-only), ``time`` (s), ``step``, and ``accepted`` (this robot's request was
    accepted this step). ``step_arrays`` / ``reset_arrays`` are the same calls with arrays in
    robot order and one shared info dict (:class:`StepArrays`, :class:`ResetArrays`).

    Versions: ``docs/CHANGELOG.md``.

    ## Example

    >>> from swarm_env.topology_v2 import parallel_env
    >>> env = parallel_env(n_robots=15, target="max")
    >>> obs, infos = env.reset(seed=42)
    >>> len(env.agents), obs["robot_0"]["action_mask"].dtype
    (15, dtype('int8'))
    >>> obs, rewards, terminations, truncations, infos = env.step({a: 0 for a in env.agents})
    """

    metadata = {
        "name": "swarm_topology_v2",
        "is_parallelizable": True,
        "render_modes": ["human", "rgb_array"],
        "render_fps": 2,  # one frame per env step at the default 5 ticks of 0.1 s
    }

    def __init__(self, config: SwarmConfig | None = None, **options: Any) -> None:
        if config is None:
            config = SwarmConfig(**_options(options))
        elif not isinstance(config, SwarmConfig):
            raise TypeError(f"config must be a SwarmConfig, got {type(config).__name__}")
        elif options:
            config = dataclasses.replace(config, **_options(options))
        self.config = config
        self.render_mode = config.render_mode
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / config.step_duration}
        N, K = config.n_robots, config.max_neighbors
        self.n = N
        self.K = K
        self.possible_agents = [f"robot_{i}" for i in range(N)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}

        self.codec = ActionCodec(K)
        self.layout = ObservationLayout(K, TASK_DIM, config.degree_encoding)
        self.task = make_task(config)
        self._task = task = np.asarray(self.task.task_features(), dtype=np.float32)
        if task.shape != (TASK_DIM,) or not set(self.task.metrics) <= _METRICS.keys():
            raise ValueError(
                f"task {self.task.name!r} has features of shape {task.shape} (must be "
                f"({TASK_DIM},)) or metrics {self.task.metrics} not among {tuple(_METRICS)}"
            )
        task_low = np.minimum(task, 0).astype(np.float32)
        task_high = np.maximum(task, 1).astype(np.float32)
        self._task_bounds = (task_low, task_high)
        # Bounds for the largest supported swarm, so that the spaces do not depend on N (up to
        # it): one model trains, resumes and fine-tunes at any N.
        low, high = self.layout.bounds(max(N, MAX_SUPPORTED_ROBOTS), task_low, task_high)
        A = self.codec.n_actions
        self.observation_spaces = {
            a: spaces.Dict(
                {
                    "observation": spaces.Box(low, high, dtype=np.float32),
                    "action_mask": spaces.Box(0, 1, (A,), dtype=np.int8),
                }
            )
            for a in self.possible_agents
        }
        self.action_spaces = {a: spaces.Discrete(A) for a in self.possible_agents}
        self.state_space = self._make_state_space(task_low, task_high)

        self.world_params = config.world_params()
        self._scheduler = Scheduler(
            N, config.timeout_ticks, self.world_params.R_range - self.world_params.commit_margin
        )
        self._np_random: np.random.Generator | None = None
        self._np_random_seed: int | None = None
        self._world: World | None = None
        self._reset_error: str | None = None  # why the last reset failed; None if it did not
        self._viewer: Any = None

    # ------------------------------------------------------------------ PettingZoo API
    def observation_space(self, agent: str) -> spaces.Dict:
        try:
            return self.observation_spaces[agent]
        except KeyError:
            raise KeyError(self._unknown(agent)) from None

    def action_space(self, agent: str) -> spaces.Discrete:
        try:
            return self.action_spaces[agent]
        except KeyError:
            raise KeyError(self._unknown(agent)) from None

    def _unknown(self, agent: Any) -> str:
        return f"unknown agent {agent!r}; agents are robot_0 .. robot_{self.n - 1}"

    @property
    def np_random(self) -> np.random.Generator:
        """The env's random generator (seeded by ``reset(seed=...)``; lazily if never seeded)."""
        if self._np_random is None:
            self._np_random, self._np_random_seed = seeding.np_random()
        return self._np_random

    @np_random.setter
    def np_random(self, value: np.random.Generator) -> None:
        self._np_random = value

    def reset(
        self, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, dict[str, Any]]]:
        """Start an episode; ``options`` may set ``initial_tree`` and ``positions`` for it
        (class docstring, Starting State)."""
        self._reset(seed, options)
        return self._obs_dict(), self._infos()

    def reset_arrays(
        self, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> ResetArrays:
        """:meth:`reset` (the same draws, state and rendering) returning :class:`ResetArrays`."""
        self._reset(seed, options)
        return ResetArrays(self._obs, self._mask.copy(), self._shared_info())

    def _reset(self, seed: int | None, options: Mapping[str, Any] | None) -> None:
        """The reset of :meth:`reset` and :meth:`reset_arrays` (arguments checked first)."""
        if seed is not None:
            seed = as_int(seed, "seed must be a non-negative integer or None")
            if seed < 0:
                raise ValueError(f"seed must be a non-negative integer or None, got {seed}")
        cfg = self._episode_config(options)
        self.agents = []
        self._world = None
        self._reset_error = "the reset was interrupted"
        try:
            self._build_episode(seed, cfg)
        except Exception as e:
            self._world = None
            self._reset_error = f"{type(e).__name__}: {e}"
            raise
        self._reset_error = None
        self.agents = self.possible_agents[:]
        if self.render_mode == "human":
            self.render()

    def _episode_config(self, options: Mapping[str, Any] | None) -> SwarmConfig:
        """``self.config`` with the recognised reset options (others are ignored silently:
        PettingZoo's own tests pass ``options={"options": 1}``)."""
        if options is None:
            return self.config
        if not isinstance(options, Mapping):
            raise TypeError(
                f"options must be a mapping of reset option names ({', '.join(_RESET_OPTIONS)}) "
                f"to values, or None; got {type(options).__name__} {options!r:.60}"
            )
        over = {k: options[k] for k in _RESET_OPTIONS if k in options}
        return dataclasses.replace(self.config, **over) if over else self.config

    def _build_episode(self, seed: int | None, cfg: SwarmConfig) -> None:
        """Seed, draw the initial state and set every per-episode field."""
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seed)
        rng = self.np_random
        tree, positions = self._initial_state(cfg, rng, self.world_params)

        self._scheduler.reset(tree)
        self._world = World(self.world_params, positions, self._scheduler.edges)
        self._steps = 0
        self._totals = dict.fromkeys(_COUNTERS, 0)
        self._counts = dict.fromkeys(_COUNTERS, 0)
        self._last_commits: tuple[Operation, ...] = ()
        self._last_aborts: tuple[Operation, ...] = ()
        self._accepted = np.zeros(self.n, bool)
        self.task.reset(rng, tree)
        self._set_tree()
        self._observe()
        self._potential = self.task.potential(self._task_state())

    def step(
        self, actions: Mapping[str, Any]
    ) -> tuple[
        dict[str, dict[str, np.ndarray]],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Advance one step (``ticks_per_step`` ticks); see the class docstring."""
        self._check_running("step")
        reward, terminated, truncated = self._advance(self._parse_actions(actions))
        agents = self.possible_agents
        return (
            self._obs_dict(),
            dict.fromkeys(agents, reward),
            dict.fromkeys(agents, terminated),
            dict.fromkeys(agents, truncated),
            self._infos(),
        )

    def step_arrays(self, actions: np.ndarray) -> StepArrays:
        """``step({f"robot_{i}": actions[i] for i in range(N)})`` for an ``(N,)`` integer array
        (the same validation, draws, counters and rendering), returning :class:`StepArrays`.

        Raises ``ValueError`` for a shape other than ``(N,)`` or a value outside ``0 .. A - 1``,
        ``TypeError`` for a non-integer dtype (bools included), ``RuntimeError`` outside an
        episode, and as :meth:`step` for illegal actions.
        """
        self._check_running("step_arrays")
        a = np.asarray(actions)
        if a.shape != (self.n,):
            raise ValueError(
                f"actions must have shape ({self.n},) (one per robot, in robot order), "
                f"got {a.shape}"
            )
        if a.dtype.kind not in "iu":
            raise TypeError(f"actions must be an integer array, got dtype {a.dtype}")
        self._check_range(a, self.possible_agents)
        # astype copies: the step overwrites illegal actions and must not write into the input.
        reward, terminated, truncated = self._advance(a.astype(np.int64))
        return StepArrays(
            self._obs,
            self._mask.copy(),
            reward,
            terminated,
            truncated,
            self._shared_info(),
            self._accepted.copy(),
        )

    @staticmethod
    def robot_infos(info: Mapping[str, Any], accepted: np.ndarray) -> list[dict[str, Any]]:
        """One info dict per robot, in robot order (as :meth:`step` builds ``infos``); the dicts
        are distinct, their values (``degree_histogram``) shared."""
        # Copies of two templates: cheaper than building each robot's dict from ``info``.
        yes, no = dict(info, accepted=True), dict(info, accepted=False)
        return [(yes if acc else no).copy() for acc in accepted.tolist()]

    def _check_running(self, name: str) -> None:
        self._check_world(name)
        if not self.agents:
            raise RuntimeError(f"{name}() called after the episode ended; call reset() first")

    def _advance(self, act: np.ndarray) -> tuple[float, bool, bool]:
        """The step of :meth:`step` and :meth:`step_arrays` for valid ``(N,)`` int64 actions
        ``act`` (overwritten); returns ``(reward, terminated, truncated)``."""
        cfg = self.config
        codec = self.codec
        if self.task.begin_step(self._steps + 1):
            # The task changed (e.g. a switched target): the change itself earns no reward.
            self._potential = self.task.potential(self._task_state())

        # Illegal (masked-out) requests: refused before scheduling.
        legal = self._mask[np.arange(self.n), act] != 0
        n_illegal = self.n - int(np.count_nonzero(legal))
        if n_illegal:
            if cfg.illegal_action == "raise":
                j = int(np.argmin(legal))
                raise ValueError(self._illegal_message(j, int(act[j])))
            act[~legal] = 0

        # Requests in a seeded random order; the scheduler accepts those whose robots are free.
        req = np.flatnonzero(act)
        req = req[self.np_random.permutation(len(req))]
        codes, x, y = _request_args(req, act, self._slots, codec.kind, codec.first, codec.second)
        sched = self._scheduler
        accepted = sched.submit(req, codes, x, y)
        n_started = int(np.count_nonzero(accepted))
        self._accepted = np.zeros(self.n, bool)
        self._accepted[req[accepted]] = True

        commits, aborts = sched.run(self._world, cfg.ticks_per_step)
        if commits:
            self._set_tree()
        self._last_commits = tuple(commits)
        self._last_aborts = tuple(aborts)
        self._steps += 1

        counts = self._counts
        counts["started"] = n_started
        counts["committed"] = len(commits)
        counts["aborted"] = len(aborts)
        counts["rejected"] = len(req) - n_started
        counts["illegal"] = n_illegal
        for k in _COUNTERS:
            self._totals[k] += counts[k]

        self._observe()
        state = self._task_state()
        phi = self.task.potential(state)
        reward = cfg.potential_scale * (phi - self._potential) - (
            cfg.op_cost * n_started
            + cfg.reject_cost * counts["rejected"]
            + cfg.illegal_cost * n_illegal
            + cfg.abort_cost * len(aborts)
        )
        self._potential = phi
        terminated = bool(self.task.done(state)) and not sched.pending
        truncated = not terminated and self._steps >= cfg.max_steps
        if terminated or truncated:
            self.agents = []
        # Rendering reads the state only, so it may come before the caller packages the result.
        if self.render_mode == "human":
            self.render()
        return float(reward), terminated, truncated

    def state(self) -> np.ndarray:
        """Global state for centralised critics (float32; layout in ``docs/spaces.md``).

        ``[(positions - centroid) / R_range (2N, x y interleaved), degree / K (N), locked (N),
        sorted tree edge list / (N - 1) (2(N - 1)), λ2 of the tree, step / max_steps, task (T)]``.
        """
        self._check_world("state")
        pos = self._positions
        parts = [
            ((pos - pos.mean(axis=0)) / self.config.R_range).ravel(),
            self._scheduler.arrays.degrees / self.K,
            self._scheduler.locked,
            self._scheduler.tree.edge_array().ravel() / (self.n - 1),
            [self._lambda2, self._steps / self.config.max_steps],
            self._task,
        ]
        return np.concatenate(parts).astype(np.float32)

    def _make_state_space(self, task_low: np.ndarray, task_high: np.ndarray) -> spaces.Box:
        N, K = self.n, self.K
        lows = [np.full(2 * N, -(N - 1.0)), np.zeros(N), np.zeros(N), np.zeros(2 * (N - 1))]
        highs = [np.full(2 * N, N - 1.0), np.full(N, (N - 1) / K), np.ones(N), np.ones(2 * (N - 1))]
        lows += [np.zeros(2), task_low]
        highs += [np.array([2.0, 1.0]), task_high]
        return spaces.Box(
            np.concatenate(lows).astype(np.float32),
            np.concatenate(highs).astype(np.float32),
            dtype=np.float32,
        )

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """``"rgb_array"``: an ``uint8`` ``H x W x 3`` frame; ``"human"``: draw in a window.

        The mode is ``render_mode``, fixed at construction; ``mode`` (gym's old argument) must
        be ``None`` or equal to it, else ``ValueError`` naming both.
        """
        if mode is not None and mode != self.render_mode:
            raise ValueError(
                f"render(mode={mode!r}) differs from the env's render_mode={self.render_mode!r}; "
                "the mode is fixed at construction: build the env with "
                f"render_mode={mode!r}"
            )
        if self.render_mode is None:
            warnings.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' or 'human'",
                stacklevel=2,
            )
            return None
        self._check_world("render")
        from swarm_env.env.render import HumanViewer, render_frame

        if self.render_mode == "rgb_array":
            return render_frame(self)
        if self._viewer is None:
            self._viewer = HumanViewer()
        self._viewer.show(render_frame(self))
        return None

    def close(self) -> None:
        """Release the render window, if any."""
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    # ------------------------------------------------------------------ introspection
    @property
    def tree(self) -> Tree:
        """The current communication tree."""
        self._check_world(None)
        return self._scheduler.tree

    @property
    def positions(self) -> np.ndarray:
        """Copy of the ``(N, 2)`` robot positions (m)."""
        self._check_world(None)
        return self._positions.copy()

    @property
    def locked(self) -> np.ndarray:
        """Copy of the ``(N,)`` bool array of robots locked by pending operations."""
        self._check_world(None)
        return self._scheduler.locked.copy()

    @property
    def pending(self) -> tuple[Operation, ...]:
        """The pending operations, oldest first."""
        self._check_world(None)
        return tuple(self._scheduler.pending)

    @property
    def slots(self) -> np.ndarray:
        """Copy of the ``(N, K)`` neighbour-slot array (sentinel ``N`` for empty slots)."""
        self._check_world(None)
        return self._slots.copy()

    @property
    def last_commits(self) -> tuple[Operation, ...]:
        """Operations committed during the last step, in commit order."""
        self._check_world(None)
        return self._last_commits

    @property
    def last_aborts(self) -> tuple[Operation, ...]:
        """Operations aborted during the last step."""
        self._check_world(None)
        return self._last_aborts

    @property
    def time(self) -> float:
        """Simulated time (s) since reset."""
        self._check_world(None)
        return self._world.time

    @property
    def world(self) -> World:
        """The kinematic world (for tools and tests; mutate it at your own risk)."""
        self._check_world(None)
        return self._world

    def _check_world(self, name: str | None) -> None:
        """``RuntimeError`` without episode state; ``name``: the method refused (``None``: a
        property)."""
        if self._world is not None:
            return
        if self._reset_error is not None:
            what = f"{name}() called" if name else "the episode state was read"
            raise RuntimeError(
                f"{what} after a failed reset() ({self._reset_error}); the previous episode "
                "was ended, call reset() again"
            )
        if name:
            raise RuntimeError(f"{name}() called before reset()")
        raise RuntimeError("the environment has not been reset yet")

    # ------------------------------------------------------------------ internals
    @staticmethod
    def _initial_state(
        cfg: SwarmConfig, rng: np.random.Generator, params: WorldParams
    ) -> tuple[Tree, np.ndarray]:
        """The episode's tree and positions; ``params`` is ``cfg.world_params()``."""
        n, spec, pos = cfg.n_robots, cfg.initial_tree, cfg.positions
        if isinstance(spec, Tree):
            tree: Tree | None = spec
        else:  # "random": drawn below
            tree = Tree.path(n) if spec == "path" else Tree.star(n) if spec == "star" else None
        if pos is None:
            if tree is None:
                pos = random_connected_positions(n, rng, params)
                tree = random_spanning_tree(pos, cfg.R_range, rng)
            else:
                pos = realise_tree(tree, rng, params)
        elif tree is None:
            tree = random_spanning_tree(pos, cfg.R_range, rng)
        return tree, np.array(pos, dtype=np.float64)

    def _set_tree(self) -> None:
        """Refresh what the env derives from the scheduler's tree alone."""
        arrays = self._scheduler.arrays
        self._lambda2 = float(algebraic_connectivity(arrays))
        hist = np.bincount(arrays.degrees, minlength=self.n)
        hist.setflags(write=False)
        self._degree_hist = hist

    def _observe(self) -> None:
        """Recompute the positions snapshot, slots, masks and observations after a change."""
        self._positions = np.array(self._world.positions)
        self._metrics: dict[str, float] = {}  # metrics of these positions, once computed
        if self.task.dynamic:
            self._task = self._dynamic_features()
        self._slots, self._mask, self._obs = observe_swarm(
            self.codec,
            self.layout,
            self._scheduler.arrays,
            self._positions,
            self._scheduler.locked,
            self._task,
            self.config.R_range,
            visibility=self.config.slot_visibility,
        )

    def _dynamic_features(self) -> np.ndarray:
        f = np.asarray(self.task.observe(self._task_state()), dtype=np.float32)
        lo, hi = self._task_bounds
        if f.shape != lo.shape or not (np.all(f >= lo) and np.all(f <= hi)):
            raise ValueError(
                f"task {self.task.name!r} observed features {f.tolist()} outside the bounds "
                f"[{lo.tolist()}, {hi.tolist()}] of its observation space"
            )
        return f

    def _obs_dict(self) -> dict[str, dict[str, np.ndarray]]:
        # The returned masks are a copy: a caller writing into them cannot change legality.
        masks = self._mask.copy()
        return {
            a: {"observation": o, "action_mask": m}
            for a, o, m in zip(self.possible_agents, list(self._obs), list(masks), strict=True)
        }

    def _task_state(self) -> TaskState:
        return TaskState(
            tree=self._scheduler.tree,
            positions=self._positions,
            lambda2=self._lambda2,
            n_pending=len(self._scheduler.pending),
            n=self.n,
            metrics={k: self._metric(k) for k in self.task.metrics},
        )

    def _metric(self, name: str) -> float:
        """Info metric ``name`` of these positions, once per observation (reward and infos)."""
        if name not in self._metrics:
            self._metrics[name] = _METRICS[name](self._positions, self.config)
        return self._metrics[name]

    def _infos(self) -> dict[str, dict[str, Any]]:
        infos = self.robot_infos(self._shared_info(), self._accepted)
        return dict(zip(self.possible_agents, infos, strict=True))

    def _shared_info(self) -> dict[str, Any]:
        """The infos every robot shares (all keys but ``accepted``), fresh each call."""
        shared: dict[str, Any] = {"lambda2_tree": self._lambda2}
        # Metrics not computed are left out, not NaN: NaN != NaN breaks every equality check
        # on infos (PettingZoo's seed tests among them).
        full = self.config.info_metrics == "full"
        shared.update((k, self._metric(k)) for k in _METRICS if full or k in self.task.metrics)
        shared["potential"] = self._potential
        for k in _COUNTERS:
            shared[f"ops_{k}"], shared[f"ops_{k}_total"] = self._counts[k], self._totals[k]
        shared.update(n_pending=len(self._scheduler.pending), degree_histogram=self._degree_hist)
        shared.update(time=self._world.time, step=self._steps)
        return shared

    def _parse_actions(self, actions: Mapping[str, Any]) -> np.ndarray:
        """Actions as an ``(N,)`` int64 array (missing agents: no-op); raise on bad input."""
        act = np.zeros(self.n, np.int64)
        if not isinstance(actions, Mapping):
            raise TypeError(f"actions must be a dict agent -> int, got {type(actions).__name__}")
        if not actions:
            return act
        names = list(actions)
        if names == self.possible_agents:
            idx: Any = slice(None)
        else:
            index = self._index
            try:
                idx = [index[a] for a in names]
            except (KeyError, TypeError):
                bad = next(a for a in names if not isinstance(a, str) or a not in index)
                raise ValueError(self._unknown(bad)) from None
        values = list(actions.values())
        # All plain integers (no bool, which numpy reads as 0 / 1): one array call. Anything
        # else is read one by one, which names the offending robot.
        vals = None
        if all(t is not bool and issubclass(t, _INT_TYPES) for t in set(map(type, values))):
            vals = np.asarray(values)
            if vals.dtype.kind not in "iu":  # e.g. ints beyond int64
                vals = None
        if vals is None:
            vals = np.empty(len(names), np.int64)
            for i, (name, v) in enumerate(zip(names, values, strict=True)):
                try:
                    vals[i] = self.codec.check_index(v)
                except (TypeError, ValueError) as e:
                    raise type(e)(f"{name}: {e}") from None
        self._check_range(vals, names)
        act[idx] = vals
        return act

    def _check_range(self, vals: np.ndarray, names: list[str]) -> None:
        """Raise ``ValueError`` naming the first robot whose integer action is out of range."""
        bad = (vals < 0) | (vals >= self.codec.n_actions)
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(
                f"{names[i]}: action {int(vals[i])} is out of range 0..{self.codec.n_actions - 1}"
            )

    def _illegal_message(self, j: int, action: int) -> str:
        reason = self.codec.refusal_reason(
            action, j, self._slots[j], self._scheduler.tree, self._scheduler.locked
        )
        return (
            f"robot_{j}: illegal action {action} = {self.codec.describe(action)}: "
            f"{reason or 'masked out'}"
        )


def observe_swarm(
    codec: ActionCodec,
    layout: ObservationLayout,
    arrays: TreeArrays,
    positions: np.ndarray,
    locked: np.ndarray,
    task: np.ndarray,
    R_range: float,
    visibility: str = "internal_first",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(slots (N, K), masks (N, A) int8, observations (N, D) float32)`` of every robot: a
    pure function of the local state (``visibility``: the config's ``slot_visibility``)."""
    n = len(positions)
    slots, back = neighbor_slots(arrays, positions, codec.K, visibility)
    n_locked = np.bincount(arrays.src[locked[arrays.dst]], minlength=n)
    masks = codec.masks(slots, arrays.degrees, locked, n_locked)
    obs = layout.build(positions, slots, back, arrays.degrees, locked, task, R_range)
    return slots, masks, obs


def _request_args(
    req: np.ndarray,
    act: np.ndarray,
    slots: np.ndarray,
    kind: np.ndarray,
    first: np.ndarray,
    second: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(codes, x, y)`` of the requests ``req`` for :meth:`Scheduler.submit`: each action's
    kind and the robots in its first and second slot (L has none: ``y`` is the sentinel ``N``,
    which submit ignores)."""
    a = act[req]
    s2 = second[a]
    y = np.where(s2 >= 0, slots[req, s2], slots.shape[0])
    return kind[a].astype(np.int64), slots[req, first[a]], y


def _disk_graph_lambda2(positions: np.ndarray, radius: float) -> float:
    """λ2 of the unit-weight disk graph (all pairs within ``radius``)."""
    n = len(positions)
    if n <= 300:
        d = positions[:, None, :] - positions[None, :, :]
        adj = (np.einsum("ijk,ijk->ij", d, d) <= radius * radius).astype(np.float64)
        np.fill_diagonal(adj, 0.0)
        return float(algebraic_connectivity_of(adj))
    import scipy.sparse as sp
    from scipy.spatial import cKDTree

    pairs = cKDTree(positions).query_pairs(radius, output_type="ndarray")
    w = sp.coo_array(
        (
            np.ones(2 * len(pairs)),
            (np.r_[pairs[:, 0], pairs[:, 1]], np.r_[pairs[:, 1], pairs[:, 0]]),
        ),
        shape=(n, n),
    ).tocsr()
    return float(algebraic_connectivity_of(w))


def _options(options: Mapping[str, Any]) -> dict[str, Any]:
    """``options`` with the alias ``max_cycles`` read as ``max_steps``; ``TypeError`` on an
    unknown name, ``ValueError`` if both are given and differ."""
    out = dict(options)
    if "max_cycles" in out:
        cycles = out.pop("max_cycles")
        if "max_steps" in out and out["max_steps"] != cycles:
            raise ValueError(
                f"max_cycles = {cycles!r} and max_steps = {out['max_steps']!r} disagree: "
                "max_cycles is another name for max_steps; give one of them"
            )
        out["max_steps"] = cycles
    names = {f.name for f in dataclasses.fields(SwarmConfig)}
    unknown = sorted(set(out) - names)
    if unknown:
        raise TypeError(
            f"unknown SwarmConfig option(s) {unknown}; valid options are {sorted(names)}"
        )
    return out
