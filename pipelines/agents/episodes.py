"""Per-episode bookkeeping shared by every training loop (DQN, tabular Q-learning, random, the
train-agent stage's loops): the episode record's end, the callback hook, the CSV log.

A training loop builds its record (episode, step, return, length, epsilon, loss, ...) when an
episode ends and hands it to :func:`finish_episode`, which copies the wanted fields of the final
``info``, lets the callback add columns or stop training, and keeps the record.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np


class StopTraining(Exception):
    """Raise from an episode callback to end a training loop cleanly (a checkpoint is saved)."""


#: callback(record, final_info, agent) -> extra columns for the record, or None.
EpisodeCallback = Callable[[dict, dict, Any], "dict | None"]


def _parse_cell(v: str) -> Any:
    if v in ("True", "False"):
        return v == "True"
    for conv in (int, float):
        try:
            return conv(v)
        except ValueError:
            pass
    return v


class EpisodeLog:
    """Per-episode CSV log. Columns are fixed by the first record (later unknown keys are
    dropped, missing ones left empty); on resume the rows after the checkpoint are discarded."""

    def __init__(self, path: Path | None):
        self.path = path
        self.fieldnames: list[str] | None = None

    def restore(self, n_episodes: int) -> list[dict]:
        """Keep (and return, parsed) the first ``n_episodes`` rows of an existing log."""
        if self.path is None or not self.path.exists():
            return []
        with open(self.path, newline="") as fh:
            reader = csv.DictReader(fh)
            self.fieldnames = list(reader.fieldnames or [])
            rows = [r for r in reader if r.get("episode") and int(r["episode"]) <= n_episodes]
        self._rewrite(rows)
        return [{k: _parse_cell(v) for k, v in r.items()} for r in rows]

    def _rewrite(self, rows: list[dict]) -> None:
        tmp = self.path.with_name(self.path.name + ".tmp")
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=self.fieldnames, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)
        os.replace(tmp, self.path)

    def append(self, record: dict) -> None:
        if self.path is None:
            return
        new = self.fieldnames is None
        if new:
            self.fieldnames = list(record)
            self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "w" if new else "a", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=self.fieldnames, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow(record)


def finish_episode(record: dict, info: dict, info_keys: Iterable[str], agent: Any,
                   callback: EpisodeCallback | None, history: list[dict], log: EpisodeLog) -> bool:
    """Complete an ended episode's ``record`` and keep it.

    Copies each of ``info_keys`` found in the final ``info`` into the record (numpy scalars as
    Python numbers), adds the columns ``callback(record, info, agent)`` returns, then appends the
    record to ``history`` and ``log``. Returns True when the callback raised
    :class:`StopTraining` (the record is kept; the caller ends its loop)."""
    for k in info_keys:
        if k in info:
            v = info[k]
            record[k] = v.item() if isinstance(v, np.generic) else v
    stop = False
    if callback is not None:
        try:
            extra = callback(record, info, agent)
        except StopTraining:
            extra, stop = None, True
        if extra:
            record.update(extra)
    history.append(record)
    log.append(record)
    return stop


__all__ = ["EpisodeCallback", "EpisodeLog", "StopTraining", "finish_episode"]
