"""The ``acgpr`` command line, run by the tests.

``run_cli(*args)`` invokes the console script's own click group (``acgpr_cli.main:app``, what
the installed ``acgpr`` script calls) in this process: the same parsing, commands, messages and
exit codes, without a new interpreter importing numpy and torch for every call, and counted by
``pytest --cov``. An exception the CLI lets through comes back as a traceback on stderr with
exit code 1, as the script would print it. The process-wide state a command may change (the
warnings display, torch's thread count, the working directory, the environment) is restored
after each call.

``run_script(*args)`` runs the installed script in a subprocess, for what only a real process
shows (the entry point itself, the modules a command imports, signals, parallel processes).
"""

from __future__ import annotations

import os
import subprocess
import sys
import traceback
import warnings
from pathlib import Path

from click.testing import CliRunner


def run_cli(*args: str, env: dict[str, str] | None = None, cwd: str | Path | None = None) -> subprocess.CompletedProcess:
    """``acgpr ARGS`` in this process (module doc); ``env`` adds environment variables for the
    call, ``cwd`` runs it from that directory."""
    from acgpr_cli.main import app

    saved_format, saved_cwd = warnings.formatwarning, os.getcwd()
    torch = sys.modules.get("torch")
    threads = torch.get_num_threads() if torch is not None else None
    try:
        if cwd is not None:
            os.chdir(cwd)
        with warnings.catch_warnings():
            result = CliRunner().invoke(app, list(args), env=env, catch_exceptions=True)
    finally:
        warnings.formatwarning = saved_format
        os.chdir(saved_cwd)
        if threads is not None:
            torch.set_num_threads(threads)
    stderr = result.stderr
    code = result.exit_code
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        exc = result.exception
        stderr += "Traceback (most recent call last):\n" + "".join(
            traceback.format_exception(type(exc), exc, exc.__traceback__)[1:])
        code = 1
    return subprocess.CompletedProcess(["acgpr", *args], code, result.stdout, stderr)


def run_script(*args: str, env: dict[str, str] | None = None, timeout: float = 300,
               cwd: str | Path | None = None) -> subprocess.CompletedProcess:
    """The installed ``acgpr`` console script in a subprocess."""
    return subprocess.run(["acgpr", *args], capture_output=True, text=True, timeout=timeout, cwd=cwd,
                          env={**os.environ, **(env or {})})
