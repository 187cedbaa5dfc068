"""Kinematics and the low-level controller of the swarm; knows nothing of RL.

* :class:`WorldParams` -- distances, speeds, gains (validated).
* :class:`World` -- positions and tree edges; ``advance`` runs ticks (controller -> safety
  filter -> integrate -> check) in one compiled call, ``tick(attract_pairs)`` one ``dt``.
* :func:`safety_filter` -- the local velocity filter that keeps every tree edge within range.
* :class:`ConnectivityViolation` -- raised if a tree edge ever exceeds ``R_range`` (a bug).
* Placement: :func:`random_connected_positions`, :func:`random_spanning_tree`,
  :func:`realise_tree`.
"""

from swarm_env.world.params import WorldParams
from swarm_env.world.placement import (
    random_connected_positions,
    random_spanning_tree,
    realise_tree,
)
from swarm_env.world.safety import ConnectivityViolation, safety_filter
from swarm_env.world.world import World

__all__ = [
    "ConnectivityViolation",
    "World",
    "WorldParams",
    "random_connected_positions",
    "random_spanning_tree",
    "realise_tree",
    "safety_filter",
]
