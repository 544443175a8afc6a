"""acgpr vs gprMax 4.0.1 on the 60-trace cylinder_Bscan_2D model, in one run.

    python benchmarks/bench_vs_gprmax.py [--traces 60] [--skip-cli]

Prints, side by side: gprMax's wall time (its Python API, in this process, and its command
line), acgpr's (native CPU kernel and PyTorch CPU backend, in-process, and `acgpr simulate`),
the speed-up ratios, the start-up time of `acgpr --help`, and the largest difference between the two engines' traces relative to
the B-scan's peak. Needs `pip install -e ".[gprmax]"`.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "examples" / "cylinder_Bscan_2D.in"


def run_gprmax_api(workdir: Path, n: int) -> tuple[float, np.ndarray]:
    import gprMax
    import h5py

    model = workdir / MODEL.name
    shutil.copy(MODEL, model)
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        gprMax.run(inputfile=str(model), n=n)
    seconds = time.perf_counter() - t0
    traces = []
    for k in range(1, n + 1):
        with h5py.File(workdir / f"{model.stem}{k}.h5") as f:
            traces.append(f["rxs/rx1/Ez"][:])
    return seconds, np.stack(traces)


def run_acgpr(n: int, backend: str) -> tuple[float, np.ndarray]:
    from pipelines.physics.model_io import read_model
    from pipelines.physics.simulate import simulate

    simulate(read_model(MODEL), n_traces=1, backend=backend)  # builds the kernel once
    t0 = time.perf_counter()
    res = simulate(read_model(MODEL), n_traces=n, backend=backend)
    return time.perf_counter() - t0, res.traces


def wall(cmd: list[str], cwd: Path) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=cwd, check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--traces", type=int, default=60)
    ap.add_argument("--skip-cli", action="store_true", help="skip the command-line timings")
    args = ap.parse_args()
    n = args.traces
    print(f"model: {MODEL.name}, {n} traces, OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}, "
          f"{os.cpu_count()} CPUs")
    with tempfile.TemporaryDirectory() as tmp:
        t_gpr, ref = run_gprmax_api(Path(tmp), n)
        rows = [("gprMax 4.0.1 (Python API)", t_gpr, None)]
        for backend in ("native", "torch"):
            t, ours = run_acgpr(n, backend)
            rows.append((f"acgpr ({backend} backend)", t, np.abs(ours - ref).max() / np.abs(ref).max()))
        if not args.skip_cli:
            shutil.copy(MODEL, Path(tmp) / "cli.in")
            t_gcli = wall([sys.executable, "-m", "gprMax", "cli.in", "-n", str(n)], Path(tmp))
            acgpr = shutil.which("acgpr") or "acgpr"
            t_acli = sorted(wall([acgpr, "simulate", "cli.in", "-n", str(n), "--out", "cli.npz"], Path(tmp))
                            for _ in range(3))[1]  # the median of 3: a short run on a shared machine
            rows += [("gprMax command line (wall)", t_gcli, None),
                     ("acgpr simulate command line (wall, median of 3)", t_acli, None)]
            t_help = sorted(wall([acgpr, "--help"], Path(tmp)) for _ in range(5))[2]
    print(f"{'engine':<50}{'seconds':>9}{'speed-up vs gprMax API':>24}{'max|diff|/peak':>16}")
    for name, t, diff in rows:
        ratio = t_gpr / t
        d = "" if diff is None else f"{diff:.2e}"
        print(f"{name:<50}{t:>9.3f}{ratio:>23.1f}x{d:>16}")
    if not args.skip_cli:
        print(f"command line to command line: {t_gcli / t_acli:.1f}x; `acgpr --help` {t_help:.2f} s (median of 5)")


if __name__ == "__main__":
    main()
