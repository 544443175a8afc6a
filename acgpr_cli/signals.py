"""What a command does when it is told to stop (SIGTERM, as a batch system or ``kill`` sends it):
it terminates the worker processes it started (simulation shards, training pools, sweep workers),
which would otherwise compute on as orphans, and exits with status 143 (128 + 15). What was
already written stays: every stage writes its artefacts atomically and resumes from them."""

from __future__ import annotations

import signal

__all__ = ["stop_children_on_sigterm"]


def _stop(signum, frame) -> None:
    import multiprocessing

    for child in multiprocessing.active_children():
        child.terminate()
    for child in multiprocessing.active_children():
        child.join(timeout=5)
    raise SystemExit(128 + signum)


def stop_children_on_sigterm() -> None:
    """Install the SIGTERM handler of the module doc (main thread only; elsewhere a no-op)."""
    try:
        signal.signal(signal.SIGTERM, _stop)
    except ValueError:  # not the main thread (e.g. the CLI run from a test's thread)
        pass
