"""Where shards are computed: in this process, in a local process pool, or as Ray tasks.

Every executor takes a picklable function ``fn(task) -> result`` and an iterable of tasks,
and yields ``(task, result)`` as each finishes (in completion order). Results travel back to
the driver, which alone writes files, so workers need no shared file system (Ray) and the
shard index has a single writer per run process.

Threads: the FDTD engine parallelises the traces of a B-scan with OpenMP (and PyTorch
threads); with ``workers`` processes each gets ``cores // workers`` threads so the machine
is not oversubscribed.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any, Callable, Iterable, Iterator

from ..config import ConfigError

EXECUTORS = ("local", "ray")


def available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def threads_per_worker(workers: int) -> int:
    return max(1, available_cores() // max(1, workers))


def set_threads(threads: int) -> None:
    """Limit this process's compute threads: torch's, the native FDTD kernel's, and (through the
    environment) those of libraries whose thread pools start later."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = str(threads)
    import torch

    from pipelines.physics.solver_native import set_native_threads

    torch.set_num_threads(threads)
    set_native_threads(threads)  # the environment is read once, when OpenMP starts: say it to the kernel


def run_in_process(fn: Callable[[Any], Any], tasks: Iterable[Any]) -> Iterator[tuple[Any, Any]]:
    for task in tasks:
        yield task, fn(task)


def run_local_pool(fn: Callable[[Any], Any], tasks: Iterable[Any], workers: int) -> Iterator[tuple[Any, Any]]:
    """A pool of ``workers`` fresh (spawned) processes, one shard per task."""
    threads = threads_per_worker(workers)
    ctx = mp.get_context("spawn")  # no fork of a process that has started OpenMP threads
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=set_threads,
                               initargs=(threads,))
    try:
        pending = {pool.submit(fn, task): task for task in tasks}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                task = pending.pop(fut)
                yield task, fut.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _import_ray():
    try:
        import ray
    except ImportError:
        raise ConfigError('--executor ray needs Ray, an optional extra: pip install "acgpr[ray]"') from None
    return ray


def run_ray(fn: Callable[[Any], Any], tasks: Iterable[Any], workers: int, gpus_per_task: float = 0.0,
            address: str | None = None) -> Iterator[tuple[Any, Any]]:
    """One Ray task per shard. Joins the cluster at ``address`` (or ``$RAY_ADDRESS``) when
    given, else starts a local Ray instance with ``workers`` CPUs; each task reserves
    ``cores // workers`` CPUs (and ``gpus_per_task`` GPUs)."""
    ray = _import_ray()
    address = address or os.environ.get("RAY_ADDRESS")
    started = False
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=available_cores(), log_to_driver=False, include_dashboard=False)
        started = True
    threads = threads_per_worker(workers)

    def task_fn(task):
        set_threads(threads)
        return fn(task)

    remote = ray.remote(num_cpus=threads, num_gpus=gpus_per_task, max_retries=2)(task_fn)
    try:
        refs = {remote.remote(task): task for task in tasks}
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            for ref in done:
                task = refs.pop(ref)
                yield task, ray.get(ref)
    finally:
        for ref in list(refs) if "refs" in locals() else []:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()


def run_tasks(fn: Callable[[Any], Any], tasks: list[Any], executor: str = "local", workers: int = 1,
              device: str = "cpu") -> Iterator[tuple[Any, Any]]:
    """Dispatch to the chosen executor; ``local`` with one worker runs in this process."""
    if executor not in EXECUTORS:
        raise ConfigError(f"unknown executor '{executor}' (known: {', '.join(EXECUTORS)})")
    if workers < 1:
        raise ConfigError(f"--workers must be at least 1 (got {workers})")
    if executor == "ray":
        return run_ray(fn, tasks, workers, gpus_per_task=(1.0 / workers if device != "cpu" else 0.0))
    if workers == 1 or len(tasks) <= 1:
        return run_in_process(fn, tasks)
    return run_local_pool(fn, tasks, min(workers, len(tasks)))
