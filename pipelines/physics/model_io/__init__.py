"""Model files: gprMax ``.in`` (parsed, never executed) and acgpr's native TOML form.

* :func:`read_model` reads a file, choosing the reader by its suffix.
* :func:`parse_gprmax` / :func:`parse_toml` parse text; ``source`` names it in errors.
* :func:`write_toml` writes a model built from boxes and cylinders back as TOML.

Every problem is a :class:`~pipelines.physics.model.ModelError` whose message names the
file, the line (``.in``) or table (TOML), and the offending text. gprMax commands that
only ask for extra outputs (#geometry_view, #snapshot, ...) are skipped with a
:class:`ModelFileWarning` naming their lines.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional, Union

from pipelines.physics.model import Model, ModelError

from .gprmax_in import ModelFileWarning, parse_gprmax

__all__ = ["read_model", "parse_gprmax", "parse_toml", "write_toml", "ModelFileWarning",
           "SUPPORTED_SUFFIXES"]


def __getattr__(name: str):
    # the TOML reader and writer (and tomllib) load when first used: reading a gprMax .in file
    # (`acgpr simulate`) has no use for them
    if name in ("parse_toml", "write_toml"):
        from . import toml_model

        return getattr(toml_model, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _parse_toml(text: str, source: str, max_memory: Optional[int]) -> Model:
    from .toml_model import parse_toml

    return parse_toml(text, source, max_memory)


_READERS = {".in": parse_gprmax, ".toml": _parse_toml}
SUPPORTED_SUFFIXES = tuple(_READERS)


def read_model(path: Union[str, Path], max_memory: Optional[int] = None) -> Model:
    """Read a model file: ``.in`` (gprMax) or ``.toml`` (acgpr).

    max_memory: bytes that realising the file's fractal boxes may use (None: the default
    share of the available memory); a larger one is refused before it is drawn."""
    p = Path(path)
    reader = _READERS.get(p.suffix.lower())
    if reader is None:
        raise ModelError(f"{p}: unsupported model file type '{p.suffix or '(none)'}' "
                         f"(supported: {', '.join(SUPPORTED_SUFFIXES)})")
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ModelError(f"{p}: model file not found") from None
    except UnicodeDecodeError as e:
        raise ModelError(f"{p}: not a UTF-8 text file ({e.reason} at byte {e.start})") from None
    except IsADirectoryError:
        raise ModelError(f"{p}: is a directory, not a model file") from None
    except OSError as e:
        raise ModelError(f"{p}: cannot read model file ({e.strerror or e})") from None
    return reader(text, str(p), max_memory)
