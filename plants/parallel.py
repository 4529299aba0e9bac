"""Independent tasks on every core, or on a Ray cluster: the one mechanism behind batched
rollouts, experiments' grids and ``plantlab sweep``.

:func:`run_tasks` calls a picklable ``function(argument)`` for each argument and yields
``(index, Outcome)`` as each finishes (in completion order), so a caller can commit every
result the moment it exists. A task that raises is an outcome with its error, not the end
of the batch. Backends:

``processes`` (default)
    A process pool on this machine (``fork`` where available); ``workers=1`` runs in
    this process, in order.
``ray``
    Ray tasks (``pip install -e ".[ray]"``): on a local Ray started with ``workers``
    CPUs, or on the cluster at ``address`` (``"auto"`` or ``"ray://head:10001"``; the
    cluster's CPUs then set the parallelism), where every node must have plantlab
    installed.

Stopping early (a ``break``, Ctrl-C, an error in the caller) cancels the queued tasks and
ends the running ones; worker processes die with the driver.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import dataclasses
import multiprocessing
import os
import signal
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from plantlab.plants.errors import PlantError
from plantlab.plants.progress import progress as progress_bar

BACKENDS = ("processes", "ray")


@dataclasses.dataclass(frozen=True)
class Outcome:
    """What one task gave: its ``value``, or the ``error`` it raised (``"Type: message"``;
    ``value`` is then ``None``), and its wall time (s) where it ran."""

    value: Any
    error: str | None
    wall_s: float


def _call(function: Callable[[Any], Any], argument: Any) -> Outcome:
    """``function(argument)`` with its error and wall time caught (runs in the worker)."""
    start = time.perf_counter()
    try:
        value, error = function(argument), None
    except Exception as exc:  # a task's failure is its result, not the batch's end
        value, error = None, f"{type(exc).__name__}: {exc}"
        if not isinstance(exc, PlantError | ValueError | ArithmeticError):
            error += "\n" + traceback.format_exc(limit=-3)
    return Outcome(value, error, time.perf_counter() - start)


def default_workers() -> int:
    """Every core of this machine."""
    return os.cpu_count() or 1


def run_tasks(function: Callable[[Any], Any], arguments: Sequence[Any],
              backend: str = "processes", workers: int | None = None,
              address: str | None = None, progress: bool = True, desc: str = "tasks"
              ) -> Iterator[tuple[int, Outcome]]:
    """Run ``function(argument)`` for every argument; yield ``(index, Outcome)`` as each
    task finishes (module docstring). ``function`` and the arguments must pickle (a
    module-level function, a :func:`functools.partial` of one).

    Raises
    ------
    PlantError
        For an unknown backend, fewer than one worker, or Ray not installed.
    """
    if backend not in BACKENDS:
        raise PlantError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    workers = default_workers() if workers is None else int(workers)
    if workers < 1:
        raise PlantError(f"workers must be >= 1, got {workers}")
    bar = progress_bar(total=len(arguments), enabled=progress, desc=desc, unit="task")
    if backend == "ray":
        finished = _ray(function, arguments, workers, address)
    elif workers == 1 or len(arguments) <= 1:
        finished = ((i, _call(function, a)) for i, a in enumerate(arguments))
    else:
        finished = _processes(function, arguments, workers)
    try:
        for index, outcome in finished:
            bar.update()
            yield index, outcome
    finally:
        finished.close()  # now, not when garbage collected: cancels and ends the workers
        bar.close()


def run_in_order(function: Callable[[Any], Any], arguments: Sequence[Any],
                 workers: int | None = None, progress: bool = True, desc: str = "tasks",
                 backend: str = "processes") -> list[Any]:
    """The values of :func:`run_tasks`, in argument order (an experiment's grid).

    Raises
    ------
    PlantError
        On the first task that raised, naming its argument and its error.
    """
    values: list[Any] = [None] * len(arguments)
    for i, outcome in run_tasks(function, arguments, backend, workers, None, progress, desc):
        if outcome.error is not None:
            raise PlantError(f"{desc}: task {i} ({arguments[i]!r:.200}) failed: {outcome.error}")
        values[i] = outcome.value
    return values


def _die_with_parent() -> None:
    """Worker initialiser: end this worker when the driver dies (Linux ``prctl``), so a
    driver killed by SIGKILL leaves no worker finishing tasks nobody will commit."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):  # not Linux: workers end with the pool instead
        pass


_PR_SET_PDEATHSIG = 1


def _processes(function: Callable[[Any], Any], arguments: Sequence[Any], workers: int
               ) -> Iterator[tuple[int, Outcome]]:
    """A process pool; stopping early (a break, Ctrl-C, an error) cancels the queued tasks
    and ends the running ones. A worker that dies (a crash, the OOM killer) is an error
    outcome for every task not finished by then."""
    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    pool = ProcessPoolExecutor(max_workers=min(workers, len(arguments)),
                               mp_context=multiprocessing.get_context(method),
                               initializer=_die_with_parent)
    futures = {pool.submit(_call, function, a): i for i, a in enumerate(arguments)}
    finished = set()
    try:
        for future in as_completed(futures):
            try:
                outcome = future.result()
            except BrokenProcessPool as exc:
                break_error = f"worker process died ({exc}); rerun to retry this task"
                for index in futures.values():
                    if index not in finished:
                        finished.add(index)
                        yield index, Outcome(None, break_error, 0.0)
                return
            finished.add(futures[future])
            yield futures[future], outcome
    finally:
        for process in list(getattr(pool, "_processes", {}).values()):
            if process.is_alive():
                process.kill()  # SIGKILL: a handler inherited by fork (Ray's) cannot hold it
        pool.shutdown(wait=False, cancel_futures=True)


def start_ray(workers: int, address: str | None = None) -> None:
    """Connect to the Ray cluster at ``address``, or start a local Ray of ``workers``
    CPUs (once per process).

    Raises
    ------
    PlantError
        If Ray is not installed.
    """
    try:
        import ray
    except ImportError as exc:
        raise PlantError('the ray backend needs Ray: pip install -e ".[ray]"') from exc
    if not ray.is_initialized():
        options: dict[str, Any] = {"address": address} if address else {"num_cpus": workers}
        ray.init(**options, include_dashboard=False, configure_logging=False)


def _ray(function: Callable[[Any], Any], arguments: Sequence[Any], workers: int,
         address: str | None) -> Iterator[tuple[int, Outcome]]:
    """Ray tasks (one CPU each; Ray retries a task whose worker died, then it is an error
    outcome); stopping early cancels the rest."""
    start_ray(workers, address)
    import ray

    remote = ray.remote(_call)
    pending = {remote.remote(function, a): i for i, a in enumerate(arguments)}
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                index = pending.pop(ref)
                try:
                    outcome = ray.get(ref)
                except ray.exceptions.RayError as exc:
                    outcome = Outcome(None, f"Ray task failed: {type(exc).__name__}: "
                                      f"{str(exc).splitlines()[0] if str(exc) else ''}", 0.0)
                yield index, outcome
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
