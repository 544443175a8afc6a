"""The ``acgpr`` command line, run by the tests.

``run_cli(*args)`` invokes the console script's own click group (``acgpr_cli.main:app``, what
the installed ``acgpr`` script calls) in this process, inside Typer's test runner's stream
isolation: the same parsing, commands, messages and
exit codes, without a new interpreter importing numpy and torch for every call, and counted by
``pytest --cov``. An exception the CLI lets through comes back as a traceback on stderr with
exit code 1, as the script would print it. The process-wide state a command may change (the
warnings display, torch's thread count, the working directory, the environment) is restored
after each call.

``run_script(*args)`` runs the installed script in a subprocess, for what only a real process
shows (the entry point itself, the modules a command imports, signals, parallel processes).
``load_benchmark(name)`` imports a script of ``benchmarks/`` as a module, for its functions.
"""

from __future__ import annotations

import os
import subprocess
import sys
import traceback
import warnings
from pathlib import Path

from typer.testing import CliRunner  # Typer carries its own click; no separate click install


def run_cli(*args: str, env: dict[str, str] | None = None, cwd: str | Path | None = None) -> subprocess.CompletedProcess:
    """``acgpr ARGS`` in this process (module doc); ``env`` adds environment variables for the
    call, ``cwd`` runs it from that directory."""
    from acgpr_cli.main import app

    saved_format, saved_cwd = warnings.formatwarning, os.getcwd()
    torch = sys.modules.get("torch")
    threads = torch.get_num_threads() if torch is not None else None
    code, error = 0, None
    try:
        if cwd is not None:
            os.chdir(cwd)
        with warnings.catch_warnings(), CliRunner().isolation(env=env) as streams:
            try:
                app.main(args=list(args), prog_name="acgpr")
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
            except Exception as exc:  # noqa: BLE001 - shown as the script would show it
                code, error = 1, exc
            finally:
                sys.stdout.flush()
                sys.stderr.flush()
                stdout, stderr = (streams[0].getvalue().decode(errors="replace"),
                                  streams[1].getvalue().decode(errors="replace"))
    finally:
        warnings.formatwarning = saved_format
        os.chdir(saved_cwd)
        if threads is not None:
            torch.set_num_threads(threads)
    if error is not None:
        stderr += "Traceback (most recent call last):\n" + "".join(
            traceback.format_exception(type(error), error, error.__traceback__)[1:])
    return subprocess.CompletedProcess(["acgpr", *args], code, stdout, stderr)


def run_script(*args: str, env: dict[str, str] | None = None, timeout: float = 300,
               cwd: str | Path | None = None) -> subprocess.CompletedProcess:
    """The installed ``acgpr`` console script in a subprocess."""
    return subprocess.run(["acgpr", *args], capture_output=True, text=True, timeout=timeout, cwd=cwd,
                          env={**os.environ, **(env or {})})


def load_benchmark(name: str):
    """The module of ``benchmarks/<name>.py`` (its folder on sys.path while it loads, as when run)."""
    import importlib.util

    folder = Path(__file__).resolve().parents[1] / "benchmarks"
    spec = importlib.util.spec_from_file_location(name, folder / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(folder))
    try:
        spec.loader.exec_module(mod)
    finally:
        sys.path.remove(str(folder))
    return mod
