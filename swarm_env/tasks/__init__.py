"""Tasks of the environment, one file each, registered by name (``SwarmConfig.objective``).

:mod:`~swarm_env.tasks.base` holds the :class:`Task` interface and the registry; each other
module is one task (:mod:`~swarm_env.tasks.lambda2`, :mod:`~swarm_env.tasks.coverage`,
:mod:`~swarm_env.tasks.coverage_floor`, :mod:`~swarm_env.tasks.switching`,
:mod:`~swarm_env.tasks.lambda2_goal`). A new task is a new module here plus its import below.
"""

# isort: skip_file
from swarm_env.tasks.base import TASK_DIM, TASK_FEATURES, Goal, Preset, Task, TaskState
from swarm_env.tasks.base import get_task, goals, make_task, register, task_names
from swarm_env.tasks import lambda2, coverage  # noqa: F401  (registers them, in this order)
from swarm_env.tasks import coverage_floor, switching, lambda2_goal  # noqa: F401

__all__ = ["TASK_DIM", "TASK_FEATURES", "Goal", "Preset", "Task", "TaskState", "get_task"]
__all__ += ["goals", "make_task", "register", "task_names"]
