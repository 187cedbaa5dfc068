"""Benchmark episodes as Ray tasks (``python -m evaluation.benchmark ... --ray [ADDRESS]``).

Contract
--------
* :func:`run_on_ray` runs each :class:`~evaluation.runner.EpisodeSpec` as one Ray task (one
  CPU) of the same job function as the process pool, so a spec gives the same
  :class:`~evaluation.metrics.EpisodeRecord` on either path (the ``wall_time`` column aside).
  ``on_done`` is called in this process, in finish order, as each task's result arrives: the
  benchmark journals the row then.
* ``address`` ``""`` (``--ray`` alone) starts a private local Ray instance with ``num_cpus``
  CPUs and stops it at the end; any other value is passed to ``ray.init(address=...)``
  (``"127.0.0.1:6379"``, ``"auto"``, ``"ray://HOST:10001"``) to use a running cluster, which
  is left running. When Ray is already initialised in this process it is used as it is.
* ``max_in_flight`` (``--workers`` given with ``--ray``) caps the tasks submitted at once;
  ``None`` submits every episode and lets Ray's scheduler place them on the cluster's CPUs.
* Each task gets one BLAS / OpenMP / numba thread (the job's ``runtime_env``), as the pool's
  workers do, unless the variables are set in this process.
* A task whose worker died (a Ray error, not an exception inside the episode, which the job
  function returns as text) becomes that episode's error row; the sweep goes on.
* On ``KeyboardInterrupt`` (the benchmark turns SIGTERM into one) or any other exception, the
  unfinished tasks are cancelled (``force=True``: their workers are killed) before it propagates.
* Ray is imported only here, only when called: the main venv has no Ray (``.venv-ray`` has it;
  ``scripts/setup_ray.sh``). Without Ray the call raises ``ValueError`` saying so.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Callable, Iterable
from typing import Any

__all__ = ["THREAD_VARS", "import_ray", "run_on_ray"]

#: One thread per task for each of these (unless set in the driver's environment).
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


def import_ray() -> Any:
    """The ``ray`` module, or ``ValueError`` telling how to get it."""
    try:
        import ray
    except ImportError as e:
        raise ValueError(
            f"--ray needs Ray, which this Python ({sys.executable}) cannot import ({e}): "
            "create .venv-ray with 'bash scripts/setup_ray.sh' and run the command with "
            ".venv-ray/bin/python"
        ) from None
    return ray


def init_ray(address: str, num_cpus: int | None = None) -> bool:
    """Initialise Ray for ``address`` (see the module doc); True if this call started it (the
    caller then shuts it down)."""
    ray = import_ray()
    if ray.is_initialized():
        return False
    env_vars = {v: os.environ.get(v, "1") for v in THREAD_VARS}
    kwargs: dict[str, Any] = {
        "runtime_env": {"env_vars": env_vars},
        "include_dashboard": False,
        "configure_logging": False,
    }
    # Ray's core installs its own SIGTERM handler (a stack dump, then abort): put the caller's
    # back, so that SIGTERM still stops the sweep like Ctrl-C and keeps the finished rows.
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    if address:
        ray.init(address=address, **kwargs)
    else:
        # "local" forces a new private instance even if a cluster runs on this machine.
        ray.init(address="local", num_cpus=num_cpus or os.cpu_count() or 1, **kwargs)
    if threading.current_thread() is threading.main_thread():
        for sig, handler in handlers.items():
            if handler is not None:
                signal.signal(sig, handler)
    return True


def run_on_ray(
    specs: Iterable[Any],
    job: Callable[[Any], tuple[Any, Any, str]],
    on_done: Callable[[Any, Any, str], None],
    *,
    address: str = "",
    num_cpus: int | None = None,
    max_in_flight: int | None = None,
) -> None:
    """Run ``job(spec)`` for every spec as a Ray task and pass each result to ``on_done``.

    ``job`` returns ``(spec, record or None, traceback text)`` (the benchmark's ``_job``); it
    must be importable by module path on every node (the project installed there).
    """
    ray = import_ray()
    if max_in_flight is not None and max_in_flight < 1:
        raise ValueError(f"max_in_flight must be >= 1, got {max_in_flight}")
    started = init_ray(address, num_cpus)
    task = ray.remote(num_cpus=1, max_retries=0)(job)
    queue = iter(specs)
    pending: dict[Any, Any] = {}

    def submit() -> None:
        for spec in queue:
            pending[task.remote(spec)] = spec
            if max_in_flight is not None and len(pending) >= max_in_flight:
                return

    try:
        submit()
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                spec = pending.pop(ref)
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayError as e:  # the worker died: not the episode's fault
                    result = (spec, None, f"Ray task failed: {type(e).__name__}: {e}")
                on_done(*result)
            submit()
    except BaseException:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()
