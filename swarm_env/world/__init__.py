"""Kinematics and the low-level controller of the swarm (:class:`World`, :class:`WorldParams`,
the :func:`safety_filter`, the placement functions); knows nothing of RL."""

from swarm_env.world.params import WorldParams
from swarm_env.world.placement import random_connected_positions, random_spanning_tree, realise_tree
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
