"""The one place that fills the cores: stages declare independent tasks, a :class:`Scheduler`
runs them on a pool of spawned worker processes.

A :class:`Task` is a picklable top-level function and its arguments, a key that names it and a
priority (lower first; tasks of one priority in the order given). The scheduler keeps at most
:attr:`Scheduler.limit` tasks in flight, so a stage that runs in the main process (the
one-thread classifier) can leave its core to it: ``acgpr run`` makes the evaluate stage's sweep
datasets on the spare core while the classifier trains (limit = cores - 1), then queues the
training runs ahead of the points not yet started (limit = ``evaluate.workers``). A task's result
must not depend on which process runs it or what ran there before: every task here seeds itself
(docs/design.md section 2). Workers are started with "spawn" (torch and OpenMP do not survive a
fork reliably) when the first task is submitted, so a run whose work is all cached starts none.
"""

from __future__ import annotations

import heapq
import itertools
import multiprocessing as mp
import threading
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable

__all__ = ["Task", "Scheduler", "run_tasks"]


@dataclass(frozen=True)
class Task:
    """``fn(*args)`` in a worker process: ``key`` names it (unique in a scheduler), ``priority``
    orders the queue (lower first)."""

    key: str
    fn: Callable[..., Any]
    args: tuple = ()
    priority: int = 0


@dataclass
class Scheduler:
    """A pool of ``processes`` spawned workers fed from one priority queue, at most
    :attr:`limit` tasks in flight (module doc). Use as a context manager, or :meth:`close`."""

    processes: int
    limit: int = 0
    _queue: list = field(default_factory=list, init=False, repr=False)
    _order: Any = field(default_factory=itertools.count, init=False, repr=False)
    _futures: dict[str, Future] = field(default_factory=dict, init=False, repr=False)
    _started: set[str] = field(default_factory=set, init=False, repr=False)
    _lock: Any = field(default_factory=threading.RLock, init=False, repr=False)
    _pool: ProcessPoolExecutor | None = field(default=None, init=False, repr=False)

    def __post_init__(self):
        if self.processes < 1:
            raise ValueError(f"a scheduler needs at least one process (got {self.processes})")
        self.limit = self.processes if self.limit <= 0 else min(self.limit, self.processes)

    # --- feeding ---------------------------------------------------------------------------

    def submit(self, tasks: Iterable[Task]) -> list[Future]:
        """Queue ``tasks``; one future per task (it resolves when the task has run)."""
        out = []
        with self._lock:
            for t in tasks:
                if t.key in self._futures:
                    raise ValueError(f"task {t.key!r} was submitted twice")
                fut: Future = Future()
                self._futures[t.key] = fut
                heapq.heappush(self._queue, (t.priority, next(self._order), t))
                out.append(fut)
            self._pump()
        return out

    def set_limit(self, limit: int) -> None:
        """At most ``limit`` tasks in flight from now on (0 .. processes; 0 holds the queue);
        the tasks running go on."""
        with self._lock:
            self.limit = max(0, min(int(limit), self.processes))
            self._pump()

    def _in_flight(self) -> int:
        return sum(1 for k in self._started if not self._futures[k].done())

    def _pump(self) -> None:
        with self._lock:
            while self._queue and self._in_flight() < self.limit:
                _, _, task = heapq.heappop(self._queue)
                if self._futures[task.key].cancelled():
                    continue
                if self._pool is None:
                    self._pool = ProcessPoolExecutor(max_workers=self.processes, mp_context=mp.get_context("spawn"))
                self._started.add(task.key)
                inner = self._pool.submit(task.fn, *task.args)
                inner.add_done_callback(lambda f, key=task.key: self._finish(key, f))

    def _finish(self, key: str, inner: Future) -> None:
        outer = self._futures[key]
        exc = inner.exception()
        if exc is not None:
            outer.set_exception(exc)
        else:
            outer.set_result(inner.result())
        self._pump()

    # --- reading ---------------------------------------------------------------------------

    def collect(self, keys: Iterable[str]) -> tuple[dict[str, Any], dict[str, str]]:
        """Wait for those of ``keys`` that were submitted: (key -> result, key -> error line) of
        the ones that ran; a task that failed does not raise here."""
        results, errors = {}, {}
        for k in keys:
            fut = self._futures.get(k)
            if fut is None or fut.cancelled():
                continue
            exc = fut.exception()
            if exc is None:
                results[k] = fut.result()
            else:
                errors[k] = f"{type(exc).__name__}: {exc}"
        return results, errors

    def pending(self, keys: Iterable[str]) -> list[str]:
        """Those of ``keys`` not started yet."""
        with self._lock:
            return [k for k in keys if k in self._futures and k not in self._started]

    def withdraw(self, keys: Iterable[str]) -> list[str]:
        """Take the not-started ones of ``keys`` off the queue (their futures are cancelled);
        the keys withdrawn, in the order given."""
        with self._lock:
            out = [k for k in keys if k in self._futures and k not in self._started and self._futures[k].cancel()]
            return out

    def close(self) -> None:
        """Cancel what has not started, wait for what runs, stop the workers."""
        with self._lock:
            for _, _, t in self._queue:
                self._futures[t.key].cancel()
            self._queue.clear()
        if self._pool is not None:
            self._pool.shutdown(wait=True)

    def __enter__(self) -> "Scheduler":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def run_tasks(tasks: list[Task], processes: int, scheduler: Scheduler | None = None) -> list[Any]:
    """Each task's result, in the order given: in this process when ``processes`` is 1 (no
    worker started), else on ``scheduler`` (or a scheduler of its own for this call)."""
    if processes <= 1 and scheduler is None:
        return [t.fn(*t.args) for t in tasks]
    if scheduler is not None:
        return [f.result() for f in scheduler.submit(tasks)]
    with Scheduler(processes) as own:
        return [f.result() for f in own.submit(tasks)]
