"""The evaluate stage's sweep datasets made in one background process while a one-core stage runs.

``acgpr run`` trains the classifier on one thread (its fastest setting), which leaves the other
core of a 2-core machine idle (docs/experiments.md, "2026-12-22: timings moved out of code
comments"). :class:`BackgroundSweeps` fills it: one
spawned process makes the sweep points' datasets (:func:`.sweep_datasets.sweep_point_task`,
one compute thread) in index order until :meth:`BackgroundSweeps.stop` is called. A point is
claimed under a shared lock before it is started, so after ``stop`` the points it did not claim
can go to other processes (train-agent's pool) while the one it is making is finished beside
them; :meth:`BackgroundSweeps.join` waits for it. A failure is not fatal here: the process stops,
the failed point and every unclaimed one stay unmade, :attr:`BackgroundSweeps.errors` names them,
and the evaluate stage makes what is missing itself (and reports its own error if it fails
again). Each point's dataset is seeded by its index alone, so it is the same whichever process
makes it (docs/design.md section 2).
"""

from __future__ import annotations

import multiprocessing as mp
import queue
from pathlib import Path

from pipelines.config import PipelineConfig

__all__ = ["BackgroundSweeps"]


def _make_points(cfg: PipelineConfig, run_dir: str, indices: list[int], claimed, stop, results) -> None:
    """Worker loop: claim the next unclaimed entry of ``indices`` (``claimed``: how many are
    claimed) unless ``stop`` is set, make its dataset, put its dict (or the error) on ``results``."""
    from pipelines.stages.sweep_datasets import sweep_point_task

    while True:
        with claimed.get_lock():
            if stop.is_set() or claimed.value >= len(indices):
                break
            k = indices[claimed.value]
            claimed.value += 1
        try:
            results.put(("done", k, sweep_point_task(cfg, run_dir, k)))
        except Exception as exc:  # reported by join() in the parent, with the point's index
            results.put(("error", k, f"{type(exc).__name__}: {exc}"))
            return


class BackgroundSweeps:
    """Sweep points ``indices`` (of :func:`.sweeps.sweep_points`) made by one background
    process of ``run_dir``'s run (module doc). Use :meth:`start`, then :meth:`stop` (the
    indices left for others), then :meth:`join` (the dicts of the points it made; failures in
    :attr:`errors`)."""

    def __init__(self, cfg: PipelineConfig, run_dir: str | Path, indices: list[int]):
        self.cfg, self.run_dir, self.indices = cfg, str(run_dir), list(indices)
        ctx = mp.get_context("spawn")  # torch and OpenMP do not survive fork reliably
        self._claimed = ctx.Value("i", 0)
        self._stop = ctx.Event()
        self._results = ctx.Queue()
        self._proc = ctx.Process(target=_make_points, daemon=True,
                                 args=(cfg, self.run_dir, self.indices, self._claimed, self._stop, self._results))
        self.errors: list[str] = []

    def start(self) -> "BackgroundSweeps":
        self._proc.start()
        return self

    @property
    def claimed(self) -> int:
        """How many of :attr:`indices` the process has claimed so far."""
        with self._claimed.get_lock():
            return int(self._claimed.value)

    def stop(self) -> list[int]:
        """Claim no further point; the indices no process has claimed (in order)."""
        self._stop.set()
        with self._claimed.get_lock():
            return self.indices[self._claimed.value:]

    def join(self) -> list[dict]:
        """Wait for the process: for the point in progress after :meth:`stop`, for every point
        without it. The dicts of the points made here, in order; what failed is in
        :attr:`errors` (one line each, naming the point), not raised (module doc)."""
        made = []
        while self._proc.is_alive() or not self._results.empty():
            try:
                kind, k, value = self._results.get(timeout=0.5)
            except queue.Empty:
                continue
            if kind == "error":
                self.errors.append(f"sweep point {k}: {value}")
            else:
                made.append(value)
        self._proc.join()
        if not self.errors and self._proc.exitcode not in (0, None):
            self.errors.append(f"the background sweep process exited with code {self._proc.exitcode}")
        return made
