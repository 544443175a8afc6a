"""One clear line for a user mistake, never a traceback."""

from __future__ import annotations

import functools
import sys
import warnings

import typer

from pipelines.artefacts import ArtefactError
from pipelines.config import ConfigError
from pipelines.physics.model import ModelError

USER_ERRORS = (ConfigError, ModelError, ArtefactError, FileNotFoundError, IsADirectoryError, PermissionError)


def user_errors(fn):
    """Turn the errors a user can cause into ``error: <message>`` on stderr and exit code 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except USER_ERRORS as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(2) from None
        except OSError as exc:  # full disk, read-only directory, ...
            name = f" '{exc.filename}'" if getattr(exc, "filename", None) else ""
            typer.echo(f"error: cannot write or read{name}: {exc.strerror or exc}", err=True)
            raise typer.Exit(2) from None

    return wrapper


def show_warnings_plainly() -> None:
    """Print warnings as ``warning: <message>`` without source lines."""

    def fmt(message, category, filename, lineno, line=None):
        return f"warning: {message}\n"

    warnings.formatwarning = fmt
    warnings.simplefilter("default")
    sys.stderr.reconfigure(line_buffering=True)  # type: ignore[attr-defined]
