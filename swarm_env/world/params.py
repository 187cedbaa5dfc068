"""Physical and control parameters of the kinematic world.

Contract
--------
* :class:`WorldParams` is a frozen, validated value: every field is a finite positive number and
  the geometric rules below hold, or construction raises ``ValueError`` naming the field and the
  rule it breaks. Nothing is clamped.
* Defaults are the paper's 15-robot setting (``R_range = 2.5``, ``R_mission = 1.5``,
  ``R_transfer = 1.0`` metres) with ARGoS's 10 ticks/s. :meth:`WorldParams.from_ranges` builds a
  parameter set for other ranges, scaling the collision, repulsion, skin and margin lengths with
  them.

Geometric rules (each checked in ``__post_init__``)
--------------------------------------------------
* ``R_mission < R_range`` -- idle links have slack below the communication range.
* ``R_transfer < R_range / 2`` -- two robots both within ``R_transfer`` of an initiator are within
  ``R_range`` of each other, so an operation's new links can exist.
* ``commit_margin < R_range - 2 * R_transfer`` -- the env commits an operation when its new links
  are within ``R_range - commit_margin``; robots drawn to ``R_transfer`` must be able to meet that.
* ``r_collision < R_transfer``.
* ``r_repulsion > r_collision + 2 * v_max * dt`` -- any pair that could come closer than
  ``r_collision`` within one tick is already inside the repulsion radius, so the world's collision
  guard (see :mod:`swarm_env.world.safety`) sees every pair that matters.
* ``r_repulsion < attract_ratio * R_transfer`` -- an attracted robot can reach its target distance
  from the anchor without being repelled by it.
* ``k_repulsion > v_max`` -- near ``r_collision`` repulsion outweighs the rest of the command.
* ``0 < attract_ratio < 1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

__all__ = ["WorldParams"]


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
        Collision distance (m): robot centres closer than this count as a collision. The default
        0.25 m is ``0.25 * R_transfer`` (a Khepera IV is 0.14 m across).
    r_repulsion : float
        Radius (m) of the short-range repulsion between any two robots (default 0.4 m, ``1.6 *
        r_collision``; the v0 env used 0.5 m: too wide to fit 119 leaves within ``R_range`` of
        one hub at the 15-robot distances).
    commit_margin : float
        Margin (m) used by the environment: an operation's new links must be within
        ``R_range - commit_margin`` before it commits (default ``0.05 * R_range``).
    pair_skin : float
        Skin (m) of the Verlet candidate-pair list for repulsion: pairs within ``r_repulsion +
        pair_skin`` are listed and the list is rebuilt before any robot can have moved
        ``pair_skin / 2`` since (default 0.5 m).
    k_spring : float
        Gain (1/s) of the spring on each tree edge's length: each endpoint moves at
        ``k_spring * (distance - target)`` along the edge.
    k_bearing : float
        Gain (1/s) of the bearing spreading: a neighbour ``p`` of robot ``i`` moves tangentially
        around ``i`` at ``k_bearing * angle_error * |p - i|``.
    k_repulsion : float
        Repulsion speed (m/s) at distance ``r_collision``; it falls linearly to zero at
        ``r_repulsion`` (and keeps growing below ``r_collision``).
    k_attract : float
        Gain (1/s) of the attraction of a robot toward its anchor.
    attract_ratio : float
        An attracted robot is drawn to ``attract_ratio * R_transfer`` from its anchor
        (dimensionless, in ``(0, 1)``), so that it ends strictly within ``R_transfer``.

    Raises
    ------
    ValueError
        If a field is not a finite positive number or a geometric rule of the module docstring
        fails; the message names the field and the rule.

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
    r_repulsion: float = 0.4  # m, repulsion radius (1.6 * r_collision; 0.5 in the v0 env)
    commit_margin: float = 0.125  # m, commit when new links <= R_range - margin (0.05 * R_range)
    pair_skin: float = 0.5  # m, Verlet skin of the repulsion candidate list
    k_spring: float = 1.0  # 1/s, edge-length spring gain
    k_bearing: float = 1.0  # 1/s, bearing-spreading gain
    k_repulsion: float = 1.0  # m/s, repulsion speed at r_collision (2 * v_max)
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
        rules = [
            (
                "R_mission",
                self.R_mission < self.R_range,
                f"R_mission must be < R_range ({self.R_range})",
            ),
            (
                "R_transfer",
                self.R_transfer < self.R_range / 2,
                f"R_transfer must be < R_range / 2 ({self.R_range / 2})",
            ),
            (
                "commit_margin",
                self.commit_margin < self.R_range - 2 * self.R_transfer,
                f"commit_margin must be < R_range - 2 * R_transfer "
                f"({self.R_range - 2 * self.R_transfer}) so that operations can commit",
            ),
            (
                "r_collision",
                self.r_collision < self.R_transfer,
                f"r_collision must be < R_transfer ({self.R_transfer})",
            ),
            (
                "r_repulsion",
                self.r_repulsion > self.r_collision + 2 * self.v_max * self.dt,
                f"r_repulsion must be > r_collision + 2 * v_max * dt "
                f"({self.r_collision + 2 * self.v_max * self.dt}) so that the collision guard "
                "sees every pair that can collide within one tick",
            ),
            (
                "k_repulsion",
                self.k_repulsion > self.v_max,
                f"k_repulsion must be > v_max ({self.v_max}) so that repulsion can outweigh "
                "the rest of the command before two robots collide",
            ),
            (
                "attract_ratio",
                self.attract_ratio < 1,
                "attract_ratio must be < 1 (attracted robots end strictly within R_transfer)",
            ),
            (
                "r_repulsion",
                self.r_repulsion < self.attract_ratio * self.R_transfer,
                f"r_repulsion must be < attract_ratio * R_transfer "
                f"({self.attract_ratio * self.R_transfer}) so that the anchor does not repel "
                "a robot drawn toward it",
            ),
        ]
        for name, ok, rule in rules:
            if not ok:
                raise ValueError(f"{name} = {getattr(self, name)!r} is invalid: {rule}")

    @property
    def attract_target(self) -> float:
        """Distance (m) from its anchor to which an attracted robot is drawn."""
        return self.attract_ratio * self.R_transfer

    @classmethod
    def from_ranges(
        cls, R_range: float, R_mission: float, R_transfer: float, **overrides: Any
    ) -> WorldParams:
        """Parameters for other ranges, with the derived lengths scaled as in the defaults.

        ``r_collision = 0.25 * R_transfer``, ``r_repulsion = 0.4 * R_transfer``, ``pair_skin = 0.5 *
        R_transfer`` and
        ``commit_margin = 0.05 * R_range`` unless given in ``overrides``; every other field keeps
        its default unless overridden.
        """
        derived: dict[str, Any] = {
            "r_collision": 0.25 * R_transfer,
            "r_repulsion": 0.4 * R_transfer,
            "pair_skin": 0.5 * R_transfer,
            "commit_margin": 0.05 * R_range,
        }
        derived.update(overrides)
        return cls(R_range=R_range, R_mission=R_mission, R_transfer=R_transfer, **derived)
