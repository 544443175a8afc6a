"""``--set section.field=value`` and TOML overrides, type-checked against the sections' fields."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

from .agents import MOVED_AGENT_FIELDS
from .errors import ConfigError
from .pipeline import PipelineConfig
from .presets import preset



def _coerce(value: Any, template: Any, where: str, fixed_length: bool = False) -> Any:
    """``value`` (a --set string or a TOML value) as the type of ``template``; ConfigError
    naming ``where`` (the key) once. Numbers must be finite; integers whole."""
    if isinstance(template, bool):
        if isinstance(value, str):
            if value.lower() in ("true", "1", "yes"):
                return True
            if value.lower() in ("false", "0", "no"):
                return False
            raise ConfigError(f"{where}: expected true or false, got '{value}'")
        if isinstance(value, bool) or (isinstance(value, int) and value in (0, 1)):
            return bool(value)
        raise ConfigError(f"{where}: expected true or false, got {value!r}")
    if isinstance(template, tuple):
        items = value
        if isinstance(value, str):
            items = [v.strip() for v in value.strip("()[]").split(",") if v.strip()]
        if not isinstance(items, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        proto = template[0] if template else ""
        out = tuple(_coerce(v, proto, where) for v in items)
        if fixed_length and len(out) != len(template):
            raise ConfigError(f"{where}: expected {len(template)} values, got {len(out)}")
        return out
    if isinstance(template, (int, float)):
        kind = "an integer" if isinstance(template, int) else "a finite number"
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise ConfigError(f"{where}: expected {kind}, got {value!r}")
        try:
            if isinstance(template, int):
                if isinstance(value, int):
                    return value
                try:
                    return int(value)  # exact, also for integers beyond float precision
                except ValueError:
                    f = float(value)  # "1e3"
                    if not math.isfinite(f) or f != int(f):
                        raise ValueError from None
                    return int(f)
            f = float(value)
            if not math.isfinite(f):
                raise ValueError
            return f
        except (TypeError, ValueError, OverflowError):
            raise ConfigError(f"{where}: expected {kind}, got {value!r}") from None
    if isinstance(value, (list, tuple, dict, bool)) or value is None:
        raise ConfigError(f"{where}: expected a string, got {value!r}")
    return str(value)


def _override_target(sections: dict[str, Any], key: str) -> tuple[str, tuple[str, ...], Any, bool]:
    """(section, field path, template value, fixed length) of an override key such as
    ``generate.n_traces``, ``n_traces`` (a field of generate) or ``agent.dqn.epsilon.end`` (a
    field of a config embedded in a section); ConfigError if unknown."""
    if not isinstance(key, str):
        raise ConfigError(f"config keys must be strings (got {key!r})")
    parts = key.split(".")
    if len(parts) == 1:
        parts = ["generate", *parts]
    parts = _sectioned(sections, parts)
    section, path = parts[0], tuple(parts[1:])
    if section not in sections:
        raise ConfigError(f"unknown config section '{section}' in '{key}' (known: {', '.join(sections)})")
    current, where = sections[section], f"[{section}]"
    for i, name in enumerate(path):
        known = {f.name for f in fields(current)}
        if name not in known:
            tables = [f.name for f in fields(current) if dataclasses.is_dataclass(getattr(current, f.name))
                      and name in {g.name for g in fields(getattr(current, f.name))}]
            hint = f"; did you mean {'.'.join([section, *path[:i], tables[0], name])}?" if tables else ""
            if section == "agent" and i == 0 and name in MOVED_AGENT_FIELDS:
                hint = f"; it moved to {MOVED_AGENT_FIELDS[name]}"
            raise ConfigError(f"unknown field '{name}' of {where} in '{key}' (known: {', '.join(sorted(known))}){hint}")
        value = getattr(current, name)
        if i < len(path) - 1:
            if not dataclasses.is_dataclass(value):
                raise ConfigError(f"'{key}': {where}.{name} is a value, not a table of fields")
            current, where = value, f"{where}.{name}"
    name = path[-1]
    template = getattr(current, name)
    if dataclasses.is_dataclass(template):
        subs = ", ".join(f.name for f in fields(template))
        raise ConfigError(f"'{key}' is a table of fields ({subs}): set one of them, e.g. {key}.{fields(template)[0].name}=...")
    ftype = str(next(f.type for f in fields(current) if f.name == name))
    fixed = ftype.startswith("tuple[") and "..." not in ftype  # tuple[float, float] vs tuple[str, ...]
    if template == () and ftype.startswith("tuple["):  # an empty default still says its element type
        template = ({"float": 0.0, "int": 0}.get(ftype[6:].split(",")[0].strip(), ""),)
    return section, path, template, fixed


def _sectioned(sections: dict[str, Any], parts: list[str]) -> list[str]:
    """``parts`` of a key with its section first: a table embedded in ``[generate]`` named
    alone (``scenes.materials``, a ``[scenes]`` TOML table) is ``generate``'s."""
    gen = sections.get("generate")
    if (parts[0] not in sections and dataclasses.is_dataclass(gen)
            and dataclasses.is_dataclass(getattr(gen, parts[0], None))):
        return ["generate", *parts]
    return parts


def _replace_path(obj: Any, path: tuple[str, ...], value: Any) -> Any:
    """``obj`` (a frozen dataclass) with the field at ``path`` set to ``value``; each level's
    own validation runs."""
    if len(path) == 1:
        return replace(obj, **{path[0]: value})
    return replace(obj, **{path[0]: _replace_path(getattr(obj, path[0]), path[1:], value)})


def apply_overrides(cfg: PipelineConfig, overrides: dict[str, Any]) -> PipelineConfig:
    """Set ``section.field`` (or ``section.table.field``, or a bare field of ``generate``) to
    values, type-checked."""
    sections = {f.name: getattr(cfg, f.name) for f in fields(cfg) if dataclasses.is_dataclass(getattr(cfg, f.name))}
    new_sections = dict(sections)
    for key, value in overrides.items():
        section, path, template, fixed = _override_target(new_sections, key)
        coerced = _coerce(value, template, key, fixed)  # its ConfigError names the key once
        try:
            new_sections[section] = _replace_path(new_sections[section], path, coerced)
        except (ValueError, TypeError, ArithmeticError) as exc:  # a section's own validation
            msg = str(exc)
            head = msg.split(":", 1)[0]
            named = msg.startswith((f"{key}:", f"{key} ", f"{section}.{'.'.join(path)}")) or (
                "." in head and f"{section}.{'.'.join(path)}".endswith(f".{head}"))  # scenes.X of generate.scenes.X
            raise ConfigError(msg if named else f"{key}: {msg}") from None
    return replace(cfg, **new_sections)


def _is_table(sections: dict[str, Any], dotted: str) -> bool:
    """Whether ``dotted`` names a section or a config embedded in one (a TOML table there)."""
    parts = _sectioned(sections, dotted.split("."))
    obj = sections.get(parts[0])
    for name in parts[1:]:
        if not dataclasses.is_dataclass(obj) or name not in {f.name for f in fields(obj)}:
            return False
        obj = getattr(obj, name)
    return dataclasses.is_dataclass(obj)


def _flatten_tables(data: dict[str, Any], sections: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """TOML tables of sections and embedded configs -> dotted override keys (a table anywhere
    else stays a value, for the type check to name)."""
    flat: dict[str, Any] = {}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and _is_table(sections, name):
            flat.update(_flatten_tables(value, sections, f"{name}."))
        else:
            flat[name] = value
    return flat


def load_overrides(path: str | Path) -> dict[str, Any]:
    """Flatten a TOML file of ``[section] field = value`` tables (and ``[section.table]``
    ones for embedded configs) into override keys."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such config file") from None
    except IsADirectoryError:
        raise ConfigError(f"{p}: is a directory, not a config file") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read config file ({exc.strerror or exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML ({exc})") from None
    # keys and types now, so that the error names this file; values are checked again, with
    # the sections' own validation, when the overrides are applied
    defaults = PipelineConfig()
    sections = {f.name: getattr(defaults, f.name) for f in fields(defaults)
                if dataclasses.is_dataclass(getattr(defaults, f.name))}
    flat = _flatten_tables(data, sections)
    for key, value in flat.items():
        try:
            _, _, template, fixed = _override_target(sections, key)
            _coerce(value, template, key, fixed)
        except ConfigError as exc:
            raise ConfigError(f"{exc} (in {p})") from None
    return flat


def config_dict(cfg: Any) -> dict:
    """A JSON-ready dict of a config dataclass (tuples become lists)."""
    return dataclasses.asdict(cfg)


def parse_sets(items: list[str]) -> dict[str, str]:
    """``section.field=value`` strings -> overrides; ConfigError names a malformed one."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set expects section.field=value (got '{item}')")
        out[key.strip()] = value.strip()
    return out


def resolve_config(preset_name: str, config_files: list[str | Path] = (), sets: list[str] = ()) -> PipelineConfig:
    """The preset, then each TOML file's overrides in order, then the ``--set`` overrides."""
    overrides: dict[str, Any] = {}
    for path in config_files:
        overrides.update(load_overrides(path))
    overrides.update(parse_sets(list(sets)))
    return apply_overrides(preset(preset_name), overrides)
