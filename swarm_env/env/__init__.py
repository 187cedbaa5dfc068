"""The PettingZoo environment: configuration, actions, observations, scheduling, the env class.

* :class:`SwarmEnv` -- the ``ParallelEnv`` (:mod:`.parallel_env`; build it with
  :func:`swarm_env.topology_v2.parallel_env` or ``pettingzoo.make``);
* :class:`SwarmConfig` -- every option, validated (:mod:`.config`);
* :class:`ActionCodec` -- action encoding and the vectorised legality mask (:mod:`.actions`);
* :class:`ObservationLayout` -- named fields of the observation vector (:mod:`.observations`).
"""

from swarm_env.env.actions import ActionCodec
from swarm_env.env.config import SwarmConfig
from swarm_env.env.observations import ObservationLayout
from swarm_env.env.parallel_env import SwarmEnv

__all__ = ["ActionCodec", "ObservationLayout", "SwarmConfig", "SwarmEnv"]
