"""The environment's single, validated configuration value: :class:`SwarmConfig`.

Contract
--------
* Every option of :class:`~swarm_env.env.parallel_env.SwarmEnv` lives here, with a documented
  default. ``SwarmConfig(**options)`` validates everything: a bad value raises ``ValueError``
  (``TypeError`` for a value of the wrong kind) naming the field and the rule it breaks;
  nothing is clamped or repaired. ``n_robots`` above :data:`MAX_SUPPORTED_ROBOTS` warns
  (``UserWarning``) before anything is built.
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
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from types import MappingProxyType
from typing import Any

import numpy as np
from scipy.sparse.csgraph import connected_components

from swarm_env._checks import int_at_least
from swarm_env.env.observations import DEGREE_ENCODINGS
from swarm_env.tasks import get_task, task_names
from swarm_env.topology.errors import InvalidTreeError
from swarm_env.topology.tree import Tree
from swarm_env.world.params import COORDINATE_RESOLUTION, DERIVED_LENGTHS, WorldParams

__all__ = ["MAX_SUPPORTED_ROBOTS", "SLOT_VISIBILITY", "SwarmConfig"]

#: Rules choosing the ``K`` visible neighbours of a robot with more than ``K``; the first is
#: the default (:mod:`swarm_env.env.observations`).
SLOT_VISIBILITY: tuple[str, ...] = ("internal_first", "nearest")
#: Largest ``n_robots`` the project supports: the rules, the benchmarks and the tests run up to
#: it. Above it :class:`SwarmConfig` warns (``UserWarning``) before anything is built.
MAX_SUPPORTED_ROBOTS = 1000
_TREE_NAMES = ("random", "path", "star")
_RENDER_MODES = (None, "human", "rgb_array")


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
    """Configuration of a swarm-topology episode (metres, seconds; defaults in brackets).

    Parameters
    ----------
    n_robots : int
        ``N >= 2`` [15]; above :data:`MAX_SUPPORTED_ROBOTS` (1000) accepted with a warning.
    R_range, R_mission, R_transfer : float
        The communication range (every tree edge is at most this long at every tick) [2.5],
        the distance at which idle tree neighbours are held [1.5] and the one to which the
        robots of a pending operation close in on its initiator [1.0].
    v_max, dt : float
        Speed limit [0.5 m/s] and tick length [0.1 s, ARGoS's 10 ticks/s].
    ticks_per_step, max_steps : int
        World ticks per environment step [5] and the truncation horizon in steps [500], ``>= 1``.
    max_neighbors : int
        ``K >= 2`` neighbour slots a robot observes and addresses; more neighbours are counted,
        not addressable [8].
    slot_visibility : {"internal_first", "nearest"}
        Which ``K`` neighbours a robot with more than ``K`` sees: the non-leaf ones first, then
        the nearest leaves [``"internal_first"``], or the ``K`` nearest (``docs/spaces.md``).
    degree_encoding : {"linear", "saturating", "relative"}
        How the observation stores degrees and hidden counts: ``d / K`` [``"linear"``],
        ``d / (d + K/2)``, or the robot's own saturating and others' ``d / (d + own degree)``
        (``docs/spaces.md``).
    op_timeout : float
        A pending operation that has not committed after this long aborts, ``>= dt`` [10 s].
    objective : str
        A registered task (:mod:`swarm_env.tasks`): ``"lambda2"`` [default], ``"coverage"``,
        ``"coverage_floor"``, ``"switch"`` or ``"lambda2_goal"`` (``docs/rewards.md``).
    target : str or float
        Checked by the task [``"max"``]: ``"lambda2"`` takes ``"max"`` (star), ``"min"`` (path)
        or a λ2 in ``[2(1 - cos(π/N)), star_lambda2(N)]``, ``"coverage"`` only ``"max"``,
        ``"coverage_floor"`` the floor c in ``(0, star_lambda2(N)]``, ``"switch"``
        ``"star_path"`` / ``"path_star"`` / ``"random"``, ``"lambda2_goal"`` only ``"random"``.
    lambda2_tol : float
        ``0 < lambda2_tol < 1``: a float λ2 target is met when ``|λ2 - λ2*| <= lambda2_tol *
        λ2*`` [1e-3] (``docs/rewards.md``).
    r_sense : float or None
        Sensing radius of the coverage disks; ``None`` [default] is ``R_mission / 2``.
    initial_tree : {"random", "path", "star"} or Tree
        A uniformly random spanning tree of the positions' ``R_range`` disk graph [``"random"``],
        ``Tree.path(N)``, ``Tree.star(N)`` or a :class:`Tree` (networkx graph, edge list) on
        ``0..N-1``. Without ``positions`` a seeded placement realising it is drawn.
    positions : (N, 2) array or None
        Starting positions (``None`` [default]: drawn at reset), finite, no two closer than
        ``r_collision``, the starting tree's edges within ``R_range`` (``"random"``: a connected
        disk graph); ``reset(options={"positions": ...})`` is checked alike.
    illegal_action : {"noop", "raise"}
        A masked-out action is ignored, counted and charged ``illegal_cost`` [``"noop"``], or
        raises ``ValueError``.
    render_mode : {None, "human", "rgb_array"}
    op_cost, reject_cost, illegal_cost, abort_cost, potential_scale : float
        Non-negative team costs per operation started, request rejected, illegal action and
        operation aborted [0.01, 0.01, 0.1, 0.05], and the positive factor on the potential
        difference [1.0], in the shared reward.
    info_metrics : {"basic", "full"}
        ``"basic"`` [default] leaves ``lambda2_graph``, ``hull_area`` and (unless the task reads
        it) ``coverage`` out of the infos; ``"full"`` computes them every step:
        use it for evaluation.
    world_options : mapping or None
        Overrides of the other :class:`~swarm_env.world.params.WorldParams` fields; unset ones
        are scaled from the ranges by :meth:`WorldParams.from_ranges`.

    Constraints
    -----------
    With the derived lengths ``r_collision = 0.25 R_transfer``, ``r_repulsion = 0.4
    R_transfer``, ``commit_margin = 0.05 R_range`` (unless set in ``world_options``) and
    ``k_repulsion = 1`` m/s, the :mod:`~swarm_env.world.params` rules become (each error names
    the option and spells out the derived lengths):

    * ``R_mission < R_range``; ``R_transfer < (R_range - commit_margin) / 2 = 0.475 R_range``;
    * ``v_max * dt < (r_repulsion - r_collision) / 2 = 0.075 R_transfer``; ``v_max <
      k_repulsion``; ``op_timeout >= dt``;
    * without ``positions``: ``R_mission > r_repulsion`` for ``initial_tree="random"``,
      ``R_mission > r_collision`` for a given tree (so that the seeded placement exists);
    * with ``positions``: ``|x|, |y| <`` :attr:`~swarm_env.world.params.WorldParams.max_coordinate`,
      the largest power of two where float64 resolves ``2**-20 * min(v_max * dt,
      commit_margin, r_collision)``.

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
    def _fix(self, check: Any, *names: str, **rule: Any) -> None:
        for name in names:
            object.__setattr__(self, name, check(name, getattr(self, name), **rule))

    def __post_init__(self) -> None:
        put = object.__setattr__
        self._fix(int_at_least, "n_robots", minimum=2)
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
        self._fix(_real, "R_range", "R_mission", "R_transfer", "v_max", "dt", positive=True)
        self._fix(int_at_least, "ticks_per_step", minimum=1)
        self._fix(int_at_least, "max_neighbors", minimum=2)
        self._fix(int_at_least, "max_steps", minimum=1)
        self._fix(_choice, "slot_visibility", options=SLOT_VISIBILITY)
        self._fix(_choice, "degree_encoding", options=DEGREE_ENCODINGS)
        self._fix(_real, "op_timeout", positive=True)
        if self.op_timeout < self.dt:
            raise ValueError(
                f"op_timeout = {self.op_timeout!r} is invalid: op_timeout must be >= dt "
                f"({self.dt}) so that an operation gets at least one tick"
            )

        # The world geometry (R_mission < R_range, ...) is WorldParams' to check.
        opts = {} if self.world_options is None else self.world_options
        if not isinstance(opts, Mapping):
            raise TypeError(f"world_options must be a mapping of WorldParams fields, got {opts!r}")
        own = {"R_range", "R_mission", "R_transfer", "v_max", "dt"}
        valid = {f.name for f in fields(WorldParams)} - own
        for key in opts:
            if key in own:
                raise ValueError(
                    f"world_options[{key!r}] is invalid: set {key} as a SwarmConfig field"
                )
            if key not in valid:
                raise ValueError(
                    f"world_options[{key!r}] is invalid: not a WorldParams field "
                    f"(valid: {sorted(valid)})"
                )
        put(self, "world_options", MappingProxyType(dict(opts)))
        params = self.world_params()

        self._fix(_choice, "objective", options=task_names())
        t = self.target if isinstance(self.target, str) else _real("target", self.target)
        put(self, "target", get_task(self.objective).check_target(t, self.n_robots))
        self._fix(_real, "lambda2_tol", positive=True)
        if self.lambda2_tol >= 1:
            raise ValueError(
                f"lambda2_tol = {self.lambda2_tol!r} is invalid: lambda2_tol must be < 1"
            )
        if self.r_sense is None:
            put(self, "r_sense", self.R_mission / 2)
        self._fix(_real, "r_sense", positive=True)

        put(self, "initial_tree", self._check_tree(self.initial_tree))
        if self.positions is not None:
            put(self, "positions", self._check_positions(self.positions, params))
        else:
            self._check_placeable(params)

        self._fix(_choice, "illegal_action", options=("noop", "raise"))
        self._fix(_choice, "render_mode", options=_RENDER_MODES)
        self._fix(_real, "op_cost", "reject_cost", "illegal_cost", "abort_cost", nonneg=True)
        self._fix(_real, "potential_scale", positive=True)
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
            _, label = connected_components(dist <= self.R_range, directed=False)
            comp = label == label[0]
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
        ranges = (self.R_range, self.R_mission, self.R_transfer)
        opts = dict(self.world_options or {})
        return WorldParams.from_ranges(*ranges, v_max=self.v_max, dt=self.dt, **opts)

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
        def key(v: Any) -> Any:
            if isinstance(v, np.ndarray):
                return (v.shape, v.tobytes())
            return tuple(sorted(v.items())) if isinstance(v, Mapping) else v

        return tuple(key(getattr(self, f.name)) for f in fields(self))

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


def _rebuild(kwargs: dict[str, Any]) -> SwarmConfig:  # module level, so that pickle finds it
    return SwarmConfig(**kwargs)
