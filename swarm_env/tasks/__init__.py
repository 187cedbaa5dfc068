"""Tasks of the environment, one file each, registered by name (``SwarmConfig.objective``).

:mod:`~swarm_env.tasks.base` holds the :class:`Task` interface and the registry; every other
module is one task: :mod:`~swarm_env.tasks.lambda2` (target λ2: star, path or a value between;
one file, since its targets share one potential family, feature layout and validation) and
:mod:`~swarm_env.tasks.coverage` (the union-of-disks area, with the geometry that the env's
infos and the evaluation report too). A new task is a new module here plus its import below.
"""

# isort: skip_file
from swarm_env.tasks.base import TASK_DIM, TASK_FEATURES, Goal, Preset, Task, TaskState
from swarm_env.tasks.base import get_task, goals, make_task, register, task_names
from swarm_env.tasks import lambda2, coverage  # noqa: F401  (registers them, in this order)

__all__ = ["TASK_DIM", "TASK_FEATURES", "Goal", "Preset", "Task", "TaskState", "get_task"]
__all__ += ["goals", "make_task", "register", "task_names"]
