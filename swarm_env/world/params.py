"""Physical and control parameters of the kinematic world.

:class:`WorldParams` is a frozen, validated value: every field is a finite positive number and
the geometric rules below hold, or construction raises ``ValueError`` naming the field and the
rule it breaks (nothing is clamped). Defaults: the paper's 15-robot setting at 10 ticks/s.

Geometric rules
---------------
* ``R_mission < R_range``; ``r_collision < R_transfer``; ``attract_ratio < 1``.
* ``R_transfer < R_range / 2`` and ``commit_margin < R_range - 2 * R_transfer``: robots drawn to
  ``R_transfer`` of an initiator can meet the commit test (new links ``<= R_range -
  commit_margin``).
* ``r_repulsion > r_collision + 2 * v_max * dt``: a pair that can come closer than
  ``r_collision`` within one tick is inside the collision guard's candidate radius.
* ``k_repulsion > v_max``; ``r_repulsion < attract_ratio * R_transfer``.

:meth:`WorldParams.from_ranges` derives the lengths it is not given (:data:`DERIVED_LENGTHS`) and
reports a broken rule for the option the caller set, with each derived length spelt out as its
formula (docs/architecture.md, world, lists the rules in those terms).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from types import MappingProxyType
from typing import Any

__all__ = ["COORDINATE_RESOLUTION", "DERIVED_LENGTHS", "WorldParams"]


@dataclass(frozen=True, slots=True)
class WorldParams:
    """Parameters of the kinematic world and its low-level controller.

    Parameters
    ----------
    R_range : float
        Communication range (m). Every tree edge is at most this long at every tick.
    R_mission : float
        Distance (m) at which idle tree neighbours are held.
    R_transfer : float
        Distance (m) to which the robots of a pending operation are drawn toward its initiator.
    v_max : float
        Speed limit (m/s) of every robot.
    dt : float
        Duration of one tick (s).
    r_collision : float
        Collision distance (m): robot centres closer than this count as a collision.
    r_repulsion : float
        Radius (m) of the short-range repulsion between any two robots.
    commit_margin : float
        An operation commits once its new links are within ``R_range - commit_margin`` (m).
    pair_skin : float
        Skin (m) of the Verlet list of repulsion candidates (pairs within ``r_repulsion + skin``).
    k_spring : float
        Gain (1/s) of the spring on each tree edge's length (:mod:`swarm_env.world.controller`).
    k_bearing : float
        Gain (1/s) of the bearing spreading (:mod:`swarm_env.world.controller`).
    k_repulsion : float
        Repulsion speed (m/s) at ``r_collision``, falling linearly to zero at ``r_repulsion``.
    k_attract : float
        Gain (1/s) of the attraction of a robot toward its anchor.
    attract_ratio : float
        An attracted robot is drawn to ``attract_ratio * R_transfer`` from its anchor (``< 1``).

    Raises
    ------
    ValueError
        A field not a finite positive number, or a broken rule (module docstring).

    Examples
    --------
    >>> p = WorldParams()
    >>> p.R_range, p.R_mission, p.R_transfer, p.v_max, p.dt
    (2.5, 1.5, 1.0, 0.5, 0.1)
    >>> WorldParams.from_ranges(5.0, 3.0, 2.0).r_collision
    0.5
    """

    R_range: float = 2.5  # m, communication range
    R_mission: float = 1.5  # m, idle tree-neighbour distance
    R_transfer: float = 1.0  # m, distance to the initiator during an operation
    v_max: float = 0.5  # m/s, speed limit
    dt: float = 0.1  # s, tick length (ARGoS: 10 ticks/s)
    r_collision: float = 0.25  # m, collision distance (0.25 * R_transfer)
    r_repulsion: float = 0.4  # m, repulsion radius (0.4 * R_transfer)
    commit_margin: float = 0.125  # m, commit when new links <= R_range - margin (0.05 * R_range)
    pair_skin: float = 0.5  # m, Verlet skin of the repulsion candidate list
    k_spring: float = 1.0  # 1/s, edge-length spring gain
    k_bearing: float = 1.0  # 1/s, bearing-spreading gain
    k_repulsion: float = 1.0  # m/s, repulsion speed at r_collision (2 * default v_max; fixed)
    k_attract: float = 8.0  # 1/s, attraction gain
    attract_ratio: float = 0.8  # 1, attraction target as a fraction of R_transfer

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"{f.name} must be a real number, got {value!r}")
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"{f.name} must be finite and > 0, got {value!r}")
            # Store plain floats so arithmetic and equality do not depend on the input's type.
            object.__setattr__(self, f.name, float(value))
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        changed = frozenset(k for k, v in values.items() if v != _DEFAULTS[k])
        _raise_broken(values, frozenset(), changed)

    @property
    def attract_target(self) -> float:
        """Distance (m) from its anchor to which an attracted robot is drawn."""
        return self.attract_ratio * self.R_transfer

    @property
    def resolution_length(self) -> float:
        """The smallest length (m) the dynamics must resolve: ``min(v_max * dt, commit_margin,
        r_collision)``."""
        return min(self.v_max * self.dt, self.commit_margin, self.r_collision)

    @property
    def max_coordinate(self) -> float:
        """Exclusive bound (m) on ``|x|`` and ``|y|`` of any position: the largest power of two
        below which ``np.spacing(|x|) <= COORDINATE_RESOLUTION * resolution_length``."""
        _, e = math.frexp(COORDINATE_RESOLUTION * self.resolution_length)
        # frexp: s = m * 2**e with 0.5 <= m < 1; spacing(x) = 2**(floor(log2 x) - 52) <= s
        # exactly when floor(log2 x) <= e - 1 + 52, i.e. x < 2**(e + 52).
        return math.ldexp(1.0, e + 52)

    @classmethod
    def from_ranges(
        cls, R_range: float, R_mission: float, R_transfer: float, **overrides: Any
    ) -> WorldParams:
        """Parameters for other ranges: the :data:`DERIVED_LENGTHS` not in ``overrides`` are
        scaled from the ranges, every other field keeps its default unless overridden.

        ``ValueError`` as the constructor, a rule broken through a derived length stated in
        terms of the arguments given (``from_ranges(2.5, 1.5, 1.2)`` names ``R_transfer``).
        """
        values: dict[str, Any] = dict(_DEFAULTS)
        values.update(R_range=R_range, R_mission=R_mission, R_transfer=R_transfer, **overrides)
        derived = frozenset(DERIVED_LENGTHS) - set(overrides)
        for name in derived:
            factor, base = DERIVED_LENGTHS[name]
            values[name] = factor * values[base]
        # Unknown fields, bad kinds and non-positive values are left to the constructor.
        if values.keys() == _DEFAULTS.keys() and all(map(_positive_real, values.values())):
            plain = {k: float(v) for k, v in values.items()}
            _raise_broken(plain, derived, _changed(plain, frozenset(DERIVED_LENGTHS)))
        return cls(**values)


#: How :meth:`WorldParams.from_ranges` derives the lengths it is not given: field -> (factor,
#: base field); the defaults are these factors times the default ranges.
DERIVED_LENGTHS: Mapping[str, tuple[float, str]] = MappingProxyType(
    {
        "r_collision": (0.25, "R_transfer"),
        "r_repulsion": (0.4, "R_transfer"),
        "pair_skin": (0.5, "R_transfer"),
        "commit_margin": (0.05, "R_range"),
    }
)

#: :attr:`WorldParams.max_coordinate`'s bound on float64's spacing, relative to
#: :attr:`WorldParams.resolution_length`.
COORDINATE_RESOLUTION = 2.0**-20

_DEFAULTS: Mapping[str, float] = MappingProxyType(
    {f.name: f.default for f in fields(WorldParams)}  # type: ignore[misc]
)


def _positive_real(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v) and v > 0


def _changed(p: Mapping[str, float], scaled: frozenset[str]) -> frozenset[str]:
    """Fields off their baseline: the derivation for ``scaled`` lengths, else the default."""
    out = set()
    for k, v in p.items():
        if k in scaled:
            factor, base = DERIVED_LENGTHS[k]
            baseline = factor * p[base]
        else:
            baseline = _DEFAULTS[k]
        if v != baseline:
            out.add(k)
    return frozenset(out)


def _g(x: float) -> str:
    return f"{x:.6g}"


def _raise_broken(p: Mapping[str, float], derived: frozenset[str], changed: frozenset[str]) -> None:
    """Raise ``ValueError`` for the first broken rule, stated for the first of its options in
    ``changed`` (fields off their baseline), ``derived`` lengths spelt out as formulas."""

    def d(name: str) -> str:
        if name in derived:
            factor, base = DERIVED_LENGTHS[name]
            return f"{name} = {factor:g} * {base} = {_g(p[name])} (derived)"
        return f"{name} = {_g(p[name])}"

    R, Rm, Rt, v, dt = p["R_range"], p["R_mission"], p["R_transfer"], p["v_max"], p["dt"]
    rc, rr, cm = p["r_collision"], p["r_repulsion"], p["commit_margin"]
    kr, a = p["k_repulsion"], p["attract_ratio"]
    hint = "; derived lengths can be set explicitly (SwarmConfig: world_options)" if derived else ""
    if not Rm < R:
        raise ValueError(f"R_mission = {Rm!r} is invalid: R_mission must be < R_range ({R!r})")

    commit_why = (
        "robots drawn to R_transfer of an initiator can end 2 * R_transfer apart, and an "
        "operation commits only once its new links are within R_range - commit_margin"
    )
    if "commit_margin" in derived:
        if not (Rt < R / 2 and cm < R - 2 * Rt):
            f = DERIVED_LENGTHS["commit_margin"][0]
            if "R_range" in changed and "R_transfer" not in changed:
                raise ValueError(
                    f"R_range = {R!r} is invalid: R_range must be > 2 * R_transfer / {1 - f:g} = "
                    f"{_g(2 * Rt / (1 - f))} (R_transfer = {Rt!r}, {d('commit_margin')}): "
                    f"{commit_why}{hint}"
                )
            raise ValueError(
                f"R_transfer = {Rt!r} is invalid: R_transfer must be < (R_range - commit_margin) "
                f"/ 2 = {(1 - f) / 2:g} * R_range = {_g((R - cm) / 2)} (R_range = {R!r}, "
                f"{d('commit_margin')}): {commit_why}{hint}"
            )
    else:
        if not Rt < R / 2:
            raise ValueError(
                f"R_transfer = {Rt!r} is invalid: R_transfer must be < R_range / 2 ({R / 2!r}): "
                "two robots within R_transfer of an initiator must be within R_range of each other"
            )
        if not cm < R - 2 * Rt:
            raise ValueError(
                f"commit_margin = {cm!r} is invalid: commit_margin must be < R_range - 2 * "
                f"R_transfer ({_g(R - 2 * Rt)}; R_range = {R!r}, R_transfer = {Rt!r}) so that "
                f"operations can commit: {commit_why}"
            )

    if not rc < Rt:
        raise ValueError(
            f"r_collision = {rc!r} is invalid: r_collision must be < R_transfer ({Rt!r})"
        )

    if not rr > rc + 2 * v * dt:
        why = (
            "so that every pair that can come closer than r_collision within one tick (two "
            "robots closing at 2 * v_max) is already inside the repulsion radius, where the "
            "collision guard looks"
        )
        fr = (DERIVED_LENGTHS["r_repulsion"][0] - DERIVED_LENGTHS["r_collision"][0]) / 2
        both = {"r_repulsion", "r_collision"} <= derived
        if changed & {"v_max", "dt"} or not changed & {"r_repulsion", "r_collision", "R_transfer"}:
            scaled = f"{fr:g} * R_transfer = " if both else ""
            bound = f"(r_repulsion - r_collision) / 2 = {scaled}{_g((rr - rc) / 2)}"
            raise ValueError(
                f"v_max * dt = {_g(v * dt)} (v_max = {v!r}, dt = {dt!r}) is invalid: v_max * dt "
                f"must be < {bound} (R_transfer = {Rt!r}, {d('r_repulsion')}, {d('r_collision')}) "
                f"{why}{hint}"
            )
        if "r_repulsion" in changed and "r_repulsion" not in derived:
            raise ValueError(
                f"r_repulsion = {rr!r} is invalid: r_repulsion must be > r_collision + 2 * v_max "
                f"* dt ({_g(rc + 2 * v * dt)}; {d('r_collision')}, v_max = {v!r}, dt = {dt!r}) "
                f"{why}{hint}"
            )
        if "r_collision" in changed and "r_collision" not in derived:
            raise ValueError(
                f"r_collision = {rc!r} is invalid: r_collision must be < r_repulsion - 2 * v_max "
                f"* dt ({_g(rr - 2 * v * dt)}; {d('r_repulsion')}, v_max = {v!r}, dt = {dt!r}) "
                f"{why}{hint}"
            )
        raise ValueError(
            f"R_transfer = {Rt!r} is invalid: R_transfer must be > v_max * dt / {fr:g} = "
            f"{_g(v * dt / fr)} (v_max = {v!r}, dt = {dt!r}, {d('r_repulsion')}, "
            f"{d('r_collision')}) {why}{hint}"
        )

    if not kr > v:
        why = "so that repulsion can outweigh the rest of the command before two robots collide"
        if "k_repulsion" in changed and "v_max" not in changed:
            raise ValueError(
                f"k_repulsion = {kr!r} is invalid: k_repulsion must be > v_max ({v!r}) {why}"
            )
        raise ValueError(
            f"v_max = {v!r} is invalid: v_max must be < k_repulsion ({kr!r}"
            f"{'' if 'k_repulsion' in changed else ', its default'}) {why}"
        )

    if not a < 1:
        raise ValueError(
            f"attract_ratio = {a!r} is invalid: attract_ratio must be < 1 (attracted robots end "
            "strictly within R_transfer)"
        )

    if not rr < a * Rt:
        why = "so that the anchor does not repel a robot drawn toward it"
        if "r_repulsion" in changed and "r_repulsion" not in derived:
            raise ValueError(
                f"r_repulsion = {rr!r} is invalid: r_repulsion must be < attract_ratio * "
                f"R_transfer ({_g(a * Rt)}; attract_ratio = {a!r}, R_transfer = {Rt!r}) {why}"
            )
        if "attract_ratio" in changed:
            raise ValueError(
                f"attract_ratio = {a!r} is invalid: attract_ratio must be > r_repulsion / "
                f"R_transfer ({_g(rr / Rt)}; {d('r_repulsion')}, R_transfer = {Rt!r}) {why}"
            )
        raise ValueError(
            f"R_transfer = {Rt!r} is invalid: R_transfer must be > r_repulsion / attract_ratio "
            f"({_g(rr / a)}; {d('r_repulsion')}, attract_ratio = {a!r}) {why}{hint}"
        )
