import atexit
import functools
import os
import shutil
import tempfile
from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"
os.environ.setdefault("OMP_NUM_THREADS", "2")


@pytest.fixture
def data_dir() -> Path:
    return DATA


@functools.lru_cache(maxsize=1)
def smoke_dataset() -> Path:
    """The smoke preset's dataset (run directory with ``scenes/``), made once per test session
    by ``acgpr generate --preset smoke`` into a temporary directory (a clean clone has no data/;
    the stage is deterministic). Read it, never write it: tests that write stage outputs work on
    a copy (:func:`copy_smoke_run`)."""
    from cli import run_cli

    root = Path(tempfile.mkdtemp(prefix="acgpr-smoke-"))
    atexit.register(shutil.rmtree, root, True)
    r = run_cli("generate", "--preset", "smoke", "--data-dir", str(root), "--no-progress")
    assert r.returncode == 0, r.stderr
    return root / "smoke"


def copy_smoke_run(data_dir: Path, run: str = "s") -> Path:
    """A fresh run directory ``data_dir/run`` holding a copy of the session's smoke dataset;
    returns ``data_dir``."""
    shutil.copytree(smoke_dataset() / "scenes", data_dir / run / "scenes")
    return data_dir

