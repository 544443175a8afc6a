"""The engine's output file: an .npz with traces, dt, positions and title."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..artefacts import save_npz
from .simulate import SimulationResult

def write_result(path: str | Path, result: SimulationResult) -> Path:
    """Write ``traces`` (float32, n_traces x iterations, Ez in V/m), ``hx``, ``hy`` (A/m),
    ``dt`` (s), ``src_positions``/``rx_positions`` ((n_traces, 2) m) and ``title``; with
    several receivers per trace also ``n_receivers`` (rows are then trace-major, one per
    receiver of each trace: row = trace * n_receivers + receiver)."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    extra = {"n_receivers": np.int64(result.n_receivers)} if result.n_receivers > 1 else {}
    return save_npz(path, traces=result.traces, hx=result.hx, hy=result.hy,
                    dt=np.float64(result.dt), src_positions=result.src_positions,
                    rx_positions=result.rx_positions, title=np.str_(result.title), **extra)
