"""One clear line for a user mistake, never a traceback.

The error classes are looked up when an error is being shown, not imported with this module:
``pipelines.config`` (for ConfigError) loads every section's settings, a cost ``acgpr simulate``
has no other use for.
"""

from __future__ import annotations

import functools
import sys
import warnings

import typer


def user_error_types() -> tuple[type[Exception], ...]:
    """The errors a user can cause: a bad setting, model or artefact,
    a missing or unreadable file."""
    from pipelines.artefacts import ArtefactError
    from pipelines.config import ConfigError
    from pipelines.physics.model import ModelError

    return (ConfigError, ModelError, ArtefactError, FileNotFoundError, IsADirectoryError, PermissionError)


def config_error(message: str) -> Exception:
    """A ConfigError (a bad option) with ``message``; its class imported only now (module docstring)."""
    from pipelines.config import ConfigError

    return ConfigError(message)


def user_errors(fn):
    """Turn the errors a user can cause into ``error: <message>`` on stderr and exit code 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except Exception as exc:
            if isinstance(exc, user_error_types()):
                typer.echo(f"error: {exc}", err=True)
                raise typer.Exit(2) from None
            if isinstance(exc, OSError):  # full disk, read-only directory, ...
                name = f" '{exc.filename}'" if getattr(exc, "filename", None) else ""
                typer.echo(f"error: cannot write or read{name}: {exc.strerror or exc}", err=True)
                raise typer.Exit(2) from None
            raise

    return wrapper


def show_warnings_plainly() -> None:
    """Print warnings as ``warning: <message>`` without source lines."""

    def fmt(message, category, filename, lineno, line=None):
        return f"warning: {message}\n"

    warnings.formatwarning = fmt
    warnings.simplefilter("default")
    sys.stderr.reconfigure(line_buffering=True)  # type: ignore[attr-defined]
