"""The environment's single, validated configuration value: :class:`SwarmConfig`.

Contract
--------
* Every option of :class:`~swarm_env.env.parallel_env.SwarmEnv` lives here, with a documented
  default. ``SwarmConfig(**options)`` validates everything in ``__post_init__``: a bad value
  raises ``ValueError`` (``TypeError`` for a value of the wrong kind) whose message names the
  field and the rule it breaks. Nothing is clamped or silently repaired.
* The value is frozen. Derived values are resolved once: ``r_sense=None`` becomes
  ``R_mission / 2``; ``initial_tree`` given as a networkx graph or an edge list becomes a
  :class:`~swarm_env.topology.tree.Tree`; ``positions`` becomes a read-only ``(N, 2)`` float64
  array; ``world_options`` a read-only mapping. :meth:`SwarmConfig.world_params` is the
  :class:`~swarm_env.world.params.WorldParams` the world runs with.
* Use :func:`dataclasses.replace` to derive a changed copy (it re-validates). Equality compares
  arrays by value.
"""

from __future__ import annotations

import math
import operator
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from types import MappingProxyType
from typing import Any

import numpy as np

from swarm_env.env.observations import DEGREE_ENCODINGS
from swarm_env.tasks import get_task, task_names
from swarm_env.topology.errors import InvalidTreeError
from swarm_env.topology.tree import Tree
from swarm_env.world.params import COORDINATE_RESOLUTION, DERIVED_LENGTHS, WorldParams

__all__ = ["MAX_SUPPORTED_ROBOTS", "SLOT_VISIBILITY", "SwarmConfig"]

#: Rules choosing the ``K`` visible neighbours of a robot with more than ``K`` (see
#: :mod:`swarm_env.env.observations`); the first is the default (``topology_v2``).
SLOT_VISIBILITY: tuple[str, ...] = ("internal_first", "nearest")
#: Largest ``n_robots`` the project supports: the rules, the benchmarks and the tests run up to
#: it. Above it :class:`SwarmConfig` warns (``UserWarning``) before anything is built.
MAX_SUPPORTED_ROBOTS = 1000
_TREE_NAMES = ("random", "path", "star")
_RENDER_MODES = (None, "human", "rgb_array")


def _int(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool | np.bool_):
        raise TypeError(f"{name} must be an integer, got the bool {value!r}")
    try:
        v = operator.index(value)
    except TypeError:
        raise TypeError(f"{name} must be an integer, got {value!r}") from None
    if v < minimum:
        raise ValueError(f"{name} = {v} is invalid: {name} must be >= {minimum}")
    return v


def _real(name: str, value: Any, *, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.number):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} = {v!r} is invalid: {name} must be finite")
    if positive and v <= 0:
        raise ValueError(f"{name} = {v!r} is invalid: {name} must be > 0")
    if nonneg and v < 0:
        raise ValueError(f"{name} = {v!r} is invalid: {name} must be >= 0")
    return v


def _choice(name: str, value: Any, options: Sequence[Any]) -> Any:
    if value not in options or isinstance(value, bool):
        raise ValueError(f"{name} = {value!r} is invalid: {name} must be one of {tuple(options)}")
    return value


@dataclass(frozen=True, eq=False)
class SwarmConfig:
    """Configuration of a swarm-topology episode (all lengths in metres, times in seconds).

    Parameters
    ----------
    n_robots : int
        Number of robots ``N >= 2`` (default 15, the paper's smallest swarm). Supported range:
        ``2 <= N <= 1000`` (:data:`MAX_SUPPORTED_ROBOTS`), the sizes the rules, benchmarks and
        tests run at. A larger ``N`` is accepted with a ``UserWarning`` naming ``n_robots`` and
        that range, issued before anything is built: it is untested, and construction, reset and
        step cost grows with ``N`` (``N = 100000`` takes some 25 s and 0.8 GB to construct).
    R_range : float
        Communication range: every tree edge is at most this long at every tick (2.5).
    R_mission : float
        Distance at which idle tree neighbours are held, ``< R_range`` (1.5); without
        ``positions`` also ``> r_repulsion`` (``"random"`` trees) or ``> r_collision`` (other
        trees) so that the starting placement exists (see *Constraints*).
    R_transfer : float
        Distance to which the robots of a pending operation close in on its initiator (1.0),
        ``< (R_range - commit_margin) / 2`` (``0.475 * R_range`` with the derived margin) so
        that the new links are in range with the commit margin to spare.
    v_max : float
        Speed limit (0.5 m/s); ``< k_repulsion`` (1 m/s unless set in ``world_options``).
    dt : float
        Tick length (0.1 s, ARGoS's 10 ticks/s); ``v_max * dt < (r_repulsion - r_collision) /
        2`` (``0.075 * R_transfer`` with the derived lengths).
    ticks_per_step : int
        World ticks per environment step, ``>= 1`` (5, so one step is 0.5 s).
    max_neighbors : int
        ``K >= 2``: neighbour slots a robot observes and addresses; neighbours beyond ``K`` are
        counted, not addressable (8).
    slot_visibility : {"internal_first", "nearest"}
        Which ``K`` neighbours a robot with more than ``K`` sees: ``"internal_first"`` (default,
        ``topology_v2``) the non-leaf ones first, nearest first, then the nearest leaves;
        ``"nearest"`` (the v0 env) the ``K`` nearest. With ``"nearest"`` two adjacent hubs
        can each hide their common link behind ``K`` nearer leaves, so that no robot observes
        it; with ``"internal_first"`` a robot with at most ``K`` non-leaf neighbours sees all of
        them.
    degree_encoding : {"linear", "saturating", "relative"}
        How the observation stores degrees and hidden counts ``d``: ``"linear"`` (default)
        ``d / K``; ``"saturating"`` ``d / (d + K/2)``, bounded below 1, so that hubs of a large
        swarm look like those of a small one (for zero-shot transfer across ``N``);
        ``"relative"`` the robot's own as ``"saturating"`` and every other robot's as
        ``d / (d + own degree)``, scale-free (:mod:`swarm_env.env.observations`).
    op_timeout : float
        A pending operation that has not committed after this long aborts, ``>= dt`` (10 s).
    max_steps : int
        Truncation horizon in environment steps, ``>= 1`` (500).
    objective : {"lambda2", "coverage"} or another registered task name
        Team task (:mod:`swarm_env.tasks`): reach a target λ2 of the tree, or maximise the
        union-of-disks coverage.
    target : {"max", "min"} or float
        Checked by the task (``Task.check_target``). ``"lambda2"``: ``"max"`` (star, λ2 = 1),
        ``"min"`` (path, λ2 = 2(1 - cos(π/N))) or a value in that closed interval (``[2, 2]`` for
        ``N = 2``). ``"coverage"``: only ``"max"``.
    lambda2_tol : float
        Relative tolerance of the λ2 target test used by the ``"lambda2"`` objective's
        termination, ``0 < lambda2_tol < 1``: the target counts as met when
        ``|λ2 - λ2*| <= lambda2_tol * λ2*`` (1e-3). Tree λ2 takes discrete values, so a float
        target needs a tolerance that admits some tree.
    r_sense : float or None
        Sensing radius of the coverage disks; ``None`` means ``R_mission / 2`` (resolved on
        construction).
    initial_tree : {"random", "path", "star"} or Tree
        Starting tree. ``"random"``: a uniformly random spanning tree of the ``R_range`` disk
        graph of the (random or given) positions. ``"path"``/``"star"``: ``Tree.path(N)`` /
        ``Tree.star(N)``. A :class:`Tree` (or a networkx graph / edge list, converted) on
        ``0..N-1``. Without ``positions`` a seeded placement realising the tree is drawn.
    positions : (N, 2) array or None
        Explicit starting positions: finite, every coordinate's magnitude below
        ``world_params().max_coordinate`` (2**28 m, about 2.7e8 m, at the defaults: where float64
        still resolves the dynamics' smallest length, see *Constraints*), no two robots closer
        than the collision distance, every edge of the starting tree within ``R_range`` (for
        ``"random"``: a connected ``R_range`` disk graph). ``None`` (default) draws them at
        reset. ``reset(options={"positions": ...})`` is checked by the same rules.
    illegal_action : {"noop", "raise"}
        A masked-out action is ignored, counted and charged ``illegal_cost`` (``"noop"``,
        default), or raises ``ValueError`` (``"raise"``).
    render_mode : {None, "human", "rgb_array"}
    op_cost, reject_cost, illegal_cost, abort_cost : float
        Non-negative costs per operation started, request rejected, illegal action, and
        operation aborted (0.01, 0.01, 0.1, 0.05), summed over the team and subtracted from the
        shared reward.
    potential_scale : float
        Positive factor on the potential difference in the reward (1.0).
    info_metrics : {"basic", "full"}
        ``"basic"`` (default) keeps the step cheap: ``lambda2_graph`` and ``hull_area`` are left
        out of the infos, ``coverage`` too unless it is the objective (no NaN in the infos).
        ``"full"`` computes them every step (disk-graph λ2 is O(N^3), coverage O(P log P));
        use it for evaluation.
    world_options : mapping or None
        Overrides for the other :class:`~swarm_env.world.params.WorldParams` fields
        (``r_collision``, ``commit_margin``, gains, ...); unset ones are scaled from the ranges
        by :meth:`WorldParams.from_ranges`.

    Constraints
    -----------
    Besides each field's own range, the derived world lengths (``r_collision = 0.25 *
    R_transfer``, ``r_repulsion = 0.4 * R_transfer``, ``commit_margin = 0.05 * R_range``, unless
    set in ``world_options``; ``k_repulsion = 1`` m/s) turn the
    :mod:`~swarm_env.world.params` rules into these, checked on construction, each reported for
    the option set with the derived lengths spelt out:

    * ``R_mission < R_range``;
    * ``R_transfer < (R_range - commit_margin) / 2 = 0.475 * R_range`` (1.1875 at 2.5);
    * ``v_max * dt < (r_repulsion - r_collision) / 2 = 0.075 * R_transfer`` (0.075 at 1; at
      the default ``v_max * dt = 0.05`` this needs ``R_transfer > 2/3``);
    * ``v_max < k_repulsion = 1`` m/s;
    * ``op_timeout >= dt``; a float λ2 ``target`` in ``[2(1 - cos(π/N)), star_lambda2(N)]``
      (the path's λ2 to the star's: 1, or 2 at ``N = 2``);
    * without ``positions``: ``R_mission > r_repulsion = 0.4 * R_transfer`` for
      ``initial_tree="random"`` (the random placement keeps robots ``r_repulsion`` apart
      within ``R_mission`` of each other), ``R_mission > r_collision = 0.25 * R_transfer`` for
      a given tree;
    * with ``positions``: ``|x|, |y| < max_coordinate``, the largest power of two where
      ``np.spacing`` is at most ``2**-20 * min(v_max * dt, commit_margin, r_collision)``
      (:attr:`~swarm_env.world.params.WorldParams.max_coordinate`): a coarser grid rounds the
      robots' moves away (at 1e15 m the spacing, 0.125 m, exceeds a whole tick's move).

    ``StarScaled-v1`` keeps ``r_collision = 0.25`` and ``r_repulsion = 0.4`` m fixed, so there
    ``v_max * dt < 0.075`` m whatever ``N``.

    Raises
    ------
    ValueError, TypeError
        On any invalid field; the message names the field and the rule.

    Warns
    -----
    UserWarning
        If ``n_robots > 1000`` (:data:`MAX_SUPPORTED_ROBOTS`), before anything is built.

    Examples
    --------
    >>> cfg = SwarmConfig(n_robots=30, target="min")
    >>> cfg.n_robots, cfg.r_sense, cfg.world_params().commit_margin
    (30, 0.75, 0.125)
    >>> SwarmConfig(R_transfer=1.2)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: R_transfer = 1.2 is invalid: R_transfer must be < (R_range - commit_margin) / 2 ...
    """

    n_robots: int = 15
    R_range: float = 2.5  # m
    R_mission: float = 1.5  # m
    R_transfer: float = 1.0  # m
    v_max: float = 0.5  # m/s
    dt: float = 0.1  # s per tick
    ticks_per_step: int = 5
    max_neighbors: int = 8
    slot_visibility: str = "internal_first"
    degree_encoding: str = "linear"
    op_timeout: float = 10.0  # s
    max_steps: int = 500
    objective: str = "lambda2"
    target: str | float = "max"
    lambda2_tol: float = 1e-3
    r_sense: float | None = None  # m; None -> R_mission / 2
    initial_tree: str | Tree = "random"
    positions: np.ndarray | None = None
    illegal_action: str = "noop"
    render_mode: str | None = None
    op_cost: float = 0.01
    reject_cost: float = 0.01
    illegal_cost: float = 0.1
    abort_cost: float = 0.05
    potential_scale: float = 1.0
    info_metrics: str = "basic"
    world_options: Mapping[str, float] | None = field(default=None)

    # ------------------------------------------------------------------ validation
    def __post_init__(self) -> None:
        put = object.__setattr__
        put(self, "n_robots", _int("n_robots", self.n_robots, 2))
        if self.n_robots > MAX_SUPPORTED_ROBOTS:
            warnings.warn(
                f"n_robots = {self.n_robots} is outside the supported range 2.."
                f"{MAX_SUPPORTED_ROBOTS}: the environment is built and run, but untested at this "
                "size, and its per-robot spaces, dicts and observations make construction and "
                "every reset and step slow and large (n_robots = 100000 takes some 25 s and "
                "0.8 GB before the first reset)",
                UserWarning,
                stacklevel=3,  # the caller of SwarmConfig(...)
            )
        for name in ("R_range", "R_mission", "R_transfer", "v_max", "dt"):
            put(self, name, _real(name, getattr(self, name), positive=True))
        put(self, "ticks_per_step", _int("ticks_per_step", self.ticks_per_step, 1))
        put(self, "max_neighbors", _int("max_neighbors", self.max_neighbors, 2))
        put(self, "max_steps", _int("max_steps", self.max_steps, 1))
        put(
            self,
            "slot_visibility",
            _choice("slot_visibility", self.slot_visibility, SLOT_VISIBILITY),
        )
        put(
            self,
            "degree_encoding",
            _choice("degree_encoding", self.degree_encoding, DEGREE_ENCODINGS),
        )
        put(self, "op_timeout", _real("op_timeout", self.op_timeout, positive=True))
        if self.op_timeout < self.dt:
            raise ValueError(
                f"op_timeout = {self.op_timeout!r} is invalid: op_timeout must be >= dt "
                f"({self.dt}) so that an operation gets at least one tick"
            )

        # World geometry (R_mission < R_range, R_transfer < R_range / 2, ...) is WorldParams'
        # to check; its messages already name the field and the rule.
        opts = self.world_options
        if opts is None:
            opts = {}
        if not isinstance(opts, Mapping):
            raise TypeError(f"world_options must be a mapping of WorldParams fields, got {opts!r}")
        world_fields = {f.name for f in fields(WorldParams)}
        own = {"R_range", "R_mission", "R_transfer", "v_max", "dt"}
        for key in opts:
            if key in own:
                raise ValueError(
                    f"world_options[{key!r}] is invalid: set {key} as a SwarmConfig field"
                )
            if key not in world_fields:
                raise ValueError(
                    f"world_options[{key!r}] is invalid: not a WorldParams field "
                    f"(valid: {sorted(world_fields - own)})"
                )
        put(self, "world_options", MappingProxyType(dict(opts)))
        params = self.world_params()

        put(self, "objective", _choice("objective", self.objective, task_names()))
        t = self.target if isinstance(self.target, str) else _real("target", self.target)
        put(self, "target", get_task(self.objective).check_target(t, self.n_robots))
        tol = _real("lambda2_tol", self.lambda2_tol, positive=True)
        if tol >= 1:
            raise ValueError(f"lambda2_tol = {tol!r} is invalid: lambda2_tol must be < 1")
        put(self, "lambda2_tol", tol)
        if self.r_sense is None:
            put(self, "r_sense", self.R_mission / 2)
        else:
            put(self, "r_sense", _real("r_sense", self.r_sense, positive=True))

        put(self, "initial_tree", self._check_tree(self.initial_tree))
        if self.positions is not None:
            put(self, "positions", self._check_positions(self.positions, params))
        else:
            self._check_placeable(params)

        put(
            self,
            "illegal_action",
            _choice("illegal_action", self.illegal_action, ("noop", "raise")),
        )
        put(self, "render_mode", _choice("render_mode", self.render_mode, _RENDER_MODES))
        for name in ("op_cost", "reject_cost", "illegal_cost", "abort_cost"):
            put(self, name, _real(name, getattr(self, name), nonneg=True))
        put(self, "potential_scale", _real("potential_scale", self.potential_scale, positive=True))
        put(self, "info_metrics", _choice("info_metrics", self.info_metrics, ("basic", "full")))

    def _check_tree(self, t: Any) -> str | Tree:
        n = self.n_robots
        if isinstance(t, str):
            return _choice("initial_tree", t, _TREE_NAMES)
        if not isinstance(t, Tree):
            try:
                import networkx as nx

                t = Tree.from_networkx(t) if isinstance(t, nx.Graph) else Tree(n, t)
            except InvalidTreeError as e:
                raise ValueError(
                    f"initial_tree is invalid: not a spanning tree of robots 0..{n - 1}: {e}"
                ) from None
            except TypeError:
                raise TypeError(
                    "initial_tree must be 'random', 'path', 'star', a Tree, a networkx graph or "
                    f"an edge list, got {type(t).__name__}"
                ) from None
        if t.n != n:
            raise ValueError(f"initial_tree is invalid: it has {t.n} nodes but n_robots = {n}")
        return t

    def _length(self, name: str, params: WorldParams) -> str:
        """``name = value`` of a world length, saying whether it was derived or set."""
        value = getattr(params, name)
        if name in (self.world_options or {}):
            return f"{name} = {value:.6g} (world_options)"
        factor, base = DERIVED_LENGTHS[name]
        return f"{name} = {factor:g} * {base} = {value:.6g} (derived)"

    def _check_placeable(self, params: WorldParams) -> None:
        """The seeded placement drawn at reset must be possible: its separation < R_mission."""
        if self.initial_tree == "random":
            name, how = "r_repulsion", "the random placement puts every robot within R_mission"
            how += " of an earlier one and at least r_repulsion from all others"
        else:
            name, how = "r_collision", "the placement realising the tree holds every tree edge"
            how += " within R_mission and every pair of robots at least r_collision apart"
        if not getattr(params, name) < self.R_mission:
            tree = self.initial_tree if isinstance(self.initial_tree, str) else "a Tree"
            raise ValueError(
                f"R_mission = {self.R_mission!r} is invalid: with initial_tree = {tree!r} and no "
                f"positions, R_mission must be > {self._length(name, params)}: {how} (raise "
                f"R_mission, lower {name} in world_options, or pass positions)"
            )

    def _check_positions(self, positions: Any, params: WorldParams) -> np.ndarray:
        n = self.n_robots
        try:
            pos = np.array(positions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(
                "positions is invalid: must be an (N, 2) array of real numbers"
            ) from None
        if pos.shape != (n, 2):
            raise ValueError(
                f"positions is invalid: shape must be (n_robots, 2) = ({n}, 2), got {pos.shape}"
            )
        if not np.all(np.isfinite(pos)):
            raise ValueError("positions is invalid: every coordinate must be finite")
        big = float(np.abs(pos).max())
        if big >= params.max_coordinate:
            i = int(np.argmax(np.abs(pos).max(axis=1)))
            raise ValueError(
                f"positions is invalid: robot {i} has a coordinate of magnitude {big:.4g} m, not "
                f"below max_coordinate = {params.max_coordinate:.4g} m: there float64 spacing is "
                f"{np.spacing(big):.3g} m, coarser than {COORDINATE_RESOLUTION:.3g} * "
                f"resolution_length = {COORDINATE_RESOLUTION * params.resolution_length:.3g} m, "
                f"where resolution_length = min(v_max * dt, commit_margin, r_collision) = "
                f"{params.resolution_length:.4g} m is the smallest length the dynamics must "
                "resolve (translate the positions toward the origin)"
            )
        diff = pos[:, None, :] - pos[None, :, :]
        dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
        np.fill_diagonal(dist, np.inf)
        i, j = np.unravel_index(np.argmin(dist), dist.shape)
        if dist[i, j] < params.r_collision:
            raise ValueError(
                f"positions is invalid: robots {min(i, j)} and {max(i, j)} are "
                f"{dist[i, j]:.4g} m apart, closer than the collision distance "
                f"r_collision = {params.r_collision}"
            )
        tree = self.initial_tree
        if tree == "random":
            comp = _component_of_zero(dist <= self.R_range)
            if not comp.all():
                raise ValueError(
                    "positions is invalid: with initial_tree='random' the R_range disk graph must "
                    f"be connected, but robot {int(np.argmin(comp))} cannot reach robot 0"
                )
        else:
            t = tree if isinstance(tree, Tree) else getattr(Tree, tree)(n)
            e = t.edge_array()
            lengths = dist[e[:, 0], e[:, 1]]
            worst = int(np.argmax(lengths))
            if lengths[worst] > self.R_range:
                u, v = e[worst]
                raise ValueError(
                    f"positions is invalid: tree edge ({u}, {v}) is {lengths[worst]:.4g} m "
                    f"long, beyond R_range = {self.R_range}"
                )
        pos.setflags(write=False)
        return pos

    # ------------------------------------------------------------------ derived
    def world_params(self) -> WorldParams:
        """The :class:`WorldParams` of this configuration (ranges scaled, then overrides)."""
        return WorldParams.from_ranges(
            self.R_range,
            self.R_mission,
            self.R_transfer,
            v_max=self.v_max,
            dt=self.dt,
            **dict(self.world_options or {}),
        )

    @property
    def step_duration(self) -> float:
        """Seconds of simulated time per environment step (``ticks_per_step * dt``)."""
        return self.ticks_per_step * self.dt

    @property
    def timeout_ticks(self) -> int:
        """Ticks after which a pending operation aborts: ``op_timeout / dt`` rounded up."""
        # The tolerance keeps e.g. 10.0 / 0.1 = 100.00000000000001 at 100 ticks.
        return max(1, math.ceil(self.op_timeout / self.dt - 1e-9))

    # ------------------------------------------------------------------ value semantics
    def _key(self) -> tuple[Any, ...]:
        out = []
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                v = (v.shape, v.tobytes())
            elif isinstance(v, Mapping):
                v = tuple(sorted(v.items()))
            out.append(v)
        return tuple(out)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SwarmConfig):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __reduce__(self) -> tuple[Any, tuple[dict[str, Any]]]:
        # The read-only mapping cannot be pickled itself; rebuild (and re-validate) from fields.
        kwargs = {f.name: getattr(self, f.name) for f in fields(self)}
        kwargs["world_options"] = dict(self.world_options or {})
        return (_rebuild, (kwargs,))


def _rebuild(kwargs: dict[str, Any]) -> SwarmConfig:
    """Unpickling hook (module level so that pickle can find it)."""
    return SwarmConfig(**kwargs)


def _component_of_zero(adj: np.ndarray) -> np.ndarray:
    """Boolean mask of the nodes reachable from node 0 in the dense adjacency ``adj``."""
    seen = np.zeros(len(adj), bool)
    seen[0] = True
    frontier = seen.copy()
    while frontier.any():
        nxt = adj[frontier].any(axis=0) & ~seen
        seen |= nxt
        frontier = nxt
    return seen
