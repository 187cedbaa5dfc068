"""Adapters between swarmtopo's environment and researcher MARL libraries.

Contract
--------
* One small module per library: :mod:`integrations.torchrl`, :mod:`integrations.tianshou`,
  :mod:`integrations.agilerl`, :mod:`integrations.benchmarl`. Each is the glue a user would
  otherwise write: it builds the env through the library with the action masks where the
  library looks for them, and a masked policy that never picks a masked-out action.
* Each module imports its library at module top, so ``import integrations.<lib>`` fails with
  ``ModuleNotFoundError`` naming the library when it is not installed. Importing this package
  imports none of them.
* Every library is an optional extra of the distribution (``pip install -e ".[torchrl]"``, ...;
  ``scripts/setup_integrations.sh`` builds the venvs, ``docs/integrations.md`` says which
  library lives in which venv and why).
* The dependency points one way: ``swarm_env`` never imports ``integrations`` (nor any of these
  libraries); the adapters use only the env's public API (``swarm_env.topology_v2.parallel_env``,
  ``swarm_env.topology_v2.env``, the observation dict ``{"observation", "action_mask"}``, the
  ``ops_illegal`` infos).
"""

__all__: list[str] = []
