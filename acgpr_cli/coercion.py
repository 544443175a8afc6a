"""Plain coercion of the command line's str, int, float, bool and Path values, without pydantic.

Typer (0.2x, the version with its own copy of click) turns every parameter's text into its
Python value through a pydantic ``TypeAdapter``: the first command line value imports pydantic
and builds one adapter per parameter, about 0.2 s, more than the 60-trace cylinder B-scan's
kernel. Every parameter of acgpr's commands is a str, int, float, bool flag or Path (or a list
of them) with no constraints, for which that is ``str``, ``int``, ``float`` and ``Path`` of the
text and the flag's own True / False. :func:`plain_coercion` and :func:`plain_param` give such
parameters (``--help`` included: Typer's help flag, whose default is None, would build its
adapter too) a coercion that does exactly that for the values it can read without doubt
(``12``, ``-3``, ``0.5``, ``1e-9``, any path, True, False) and hands anything else
(``+3``, `` 4 ``, ``1_000``, ``abc``, a flag's text from an environment variable) to Typer's
own pydantic coercion, so every value becomes what Typer makes of it and every bad one gets
Typer's own message. Paths go on through Typer's own path checks (``exists``, ``dir_okay``,
...). Parameters of any other kind (choices,
files, ranges, custom parsers) keep Typer's coercion untouched, and with a Typer that has no
such layer (older or newer releases: no ``typer._coercion.RuntimeParam``) this does nothing.
tests/test_cli_imports.py checks that the values come out as Typer's own coercion makes them.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

try:
    from typer._coercion import RuntimeParam, build_runtime_param
    from typer._param_types import coerce_cli_path
except ImportError:  # a Typer without the pydantic layer: nothing to replace
    RuntimeParam = None  # type: ignore[assignment,misc]

_INT = re.compile(r"-?[0-9]{1,18}")
_FLOAT = re.compile(r"-?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?")
_MISS = object()  # "not read here": Typer's own coercion decides


def _leaf(kind: type, value: Any) -> Any:
    """``value`` as ``kind`` where that is beyond doubt, else :data:`_MISS`."""
    if kind is str:
        return value if type(value) is str else _MISS
    if kind is bool:
        return value if type(value) is bool else _MISS
    if kind is int:
        if type(value) is int:
            return value
        return int(value) if type(value) is str and _INT.fullmatch(value) else _MISS
    if kind is float:
        if type(value) in (int, float):
            return float(value)
        return float(value) if type(value) is str and _FLOAT.fullmatch(value) else _MISS
    if kind is Path:
        return Path(value) if type(value) is str else value if isinstance(value, Path) else _MISS
    return _MISS


def _plain_kind(descriptor) -> tuple[type, bool] | None:
    """(leaf type, is a list) of a parameter this module coerces, or None."""
    info = descriptor.parameter_info
    if (descriptor.file_annotation is not None or info.parser is not None
            or getattr(info, "click_type", None) is not None or info.min is not None
            or info.max is not None or descriptor.choices is not None):
        return None
    annotation = descriptor.validation_annotation
    is_list = getattr(annotation, "__origin__", None) is list
    if is_list:
        args = getattr(annotation, "__args__", ())
        if len(args) != 1:
            return None
        annotation = args[0]
    if annotation in (str, int, float, bool) or (annotation is Path and info.path_type is None):
        return annotation, is_list
    return None


if RuntimeParam is not None:
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class PlainRuntimeParam(RuntimeParam):  # type: ignore[misc,valid-type]
        """Typer's runtime coercion for a plain str / int / float / Path parameter (module
        docstring); ``descriptor`` is the parameter's Typer type descriptor."""

        descriptor: Any
        kind: type
        is_list: bool

        def _coerce_value(self, value: Any, param, ctx) -> Any:
            if self.is_list:
                items = value if isinstance(value, (list, tuple)) else [value]
                out = [_leaf(self.kind, item) for item in items]
                if not any(v is _MISS for v in out):
                    return [self._path(v, param, ctx) for v in out] if self.kind is Path else out
            else:
                out = _leaf(self.kind, value)
                if out is not _MISS:
                    return self._path(out, param, ctx) if self.kind is Path else out
            return build_runtime_param(self.descriptor)._coerce_value(value, param=param, ctx=ctx)

        def _path(self, value: Path, param, ctx) -> Any:
            # Typer's own checks (exists, file_okay, dir_okay, readable, resolve_path, dash)
            return coerce_cli_path(value, self.parameter_info, path_type=Path, param=param, ctx=ctx)


def plain_param(param) -> None:
    """Give ``param`` (a click parameter Typer built) the plain coercion of the module
    docstring where it is a plain one; nothing else changes."""
    if RuntimeParam is None:
        return
    descriptor = getattr(param, "type_descriptor", None)
    if descriptor is None or getattr(param, "_runtime_param", _MISS) is not None:
        return  # not a Typer parameter of this layer, or its coercion is built already
    kind = _plain_kind(descriptor)
    if kind is not None:
        param._runtime_param = PlainRuntimeParam(
            annotation=descriptor.annotation, parameter_info=descriptor.parameter_info,
            descriptor=descriptor, kind=kind[0], is_list=kind[1])


def plain_coercion(command) -> None:
    """:func:`plain_param` for each parameter of ``command`` (its help flag is made when first
    asked for: :func:`plain_param` it there, as main.py's command classes do)."""
    for param in command.params:
        plain_param(param)
