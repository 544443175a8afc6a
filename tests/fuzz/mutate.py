"""Seeded mutators for fuzzing acgpr's readers: tokens and lines of text, bytes, TOML values.

Pure functions: each takes its input and a :class:`random.Random` and returns a new value;
the same input and generator state give the same output. :func:`case_rng` makes the
generator of one case from the run's seed, the case kind and its index, so that any case
can be replayed alone (``case_rng(seed, "in", 1234)``).

Mutations (each operator picks one or more at random):

* tokens of a command line replaced by :data:`SPECIAL_TOKENS` (nan, inf, 1e308, -1, empty, ...),
  scaled by a large or small factor, negated, deleted or repeated;
* lines deleted, repeated, cut at a random character or swapped;
* bytes flipped, overwritten, inserted, deleted, repeated, zeroed or the file truncated;
* TOML values (any leaf of the parsed document) replaced by :data:`SPECIAL_VALUES`, keys deleted
  or added, array entries repeated or removed; :func:`dump_toml` writes the document back.
"""

from __future__ import annotations

import json
import math
import random
import re
from typing import Any, Callable, Sequence

SPECIAL_TOKENS: tuple[str, ...] = (
    "nan", "NaN", "inf", "-inf", "Infinity", "1e308", "-1e308", "1e999", "-1", "0", "-0", "", "1e-308",
    "5e-324", "1e-30", "1e9", "1e12", "2.5", "0.5", "1", "2", "99999999999999999999", "-99999999999999999999",
    "18446744073709551616", "1_000", "0x10", "x", "y", "n", "#", ":", "pec", "free_space", "?", "é", "\t",
)

SPECIAL_VALUES: tuple[Any, ...] = (
    math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -1, 0, -0.0, 1, 2, 0.5, 1e9, 1e-30,
    10**30, -(10**30), 10**400, 2**63 - 1, -(2**63), "", "x", "pec", "1e308", True, False, [], [1], [math.nan, 1.0],
    ["a", "b"], {}, {"k": 1},
)

_NUMBER = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def case_rng(seed: int, kind: str, index: int) -> random.Random:
    """The generator of case ``index`` of ``kind`` in a run seeded ``seed``."""
    return random.Random(f"acgpr-fuzz:{seed}:{kind}:{index}")


# --------------------------------------------------------------------------- text


def mutate_token(token: str, rng: random.Random) -> str:
    """A replacement for one token: special, scaled, negated or garbled."""
    r = rng.random()
    if r < 0.55 or not _NUMBER.match(token):
        if r >= 0.9 and token:
            pos = rng.randrange(len(token))
            return token[:pos] + rng.choice("0123456789.-e+x ") + token[pos + 1:]
        return rng.choice(SPECIAL_TOKENS)
    v = float(token)
    factor = rng.choice((1e3, 1e6, 1e9, 1e15, 1e100, 1e300, 1e-3, 1e-9, 1e-300, -1.0, 10.0, 0.1, 0.0))
    out = v * factor
    if math.isinf(out) or math.isnan(out):
        return repr(out)
    return f"{out:.6g}" if rng.random() < 0.7 else str(int(out)) if abs(out) < 1e20 else repr(out)


def _command_lines(lines: Sequence[str]) -> list[int]:
    return [k for k, ln in enumerate(lines) if ln.startswith("#") and not ln.startswith("##")]


def mutate_tokens(text: str, rng: random.Random) -> str:
    """Replace, delete or repeat one value token of one command line (or of any line)."""
    lines = text.splitlines()
    if not lines:
        return rng.choice(SPECIAL_TOKENS)
    cmds = _command_lines(lines) or list(range(len(lines)))
    k = rng.choice(cmds)
    head, sep, rest = lines[k].partition(":") if ":" in lines[k] else ("", "", lines[k])
    if "=" in lines[k] and not sep:  # TOML: key = value
        head, sep, rest = lines[k].partition("=")
    tokens = re.split(r"(\s+|,|\[|\])", rest)
    slots = [i for i, t in enumerate(tokens) if t and not t.isspace() and t not in ",[]"]
    if not slots:
        tokens.append(rng.choice(SPECIAL_TOKENS))
    else:
        i = rng.choice(slots)
        op = rng.random()
        if op < 0.8:
            tokens[i] = mutate_token(tokens[i], rng)
        elif op < 0.9:
            tokens[i] = ""
        else:
            tokens[i] = tokens[i] + " " + tokens[i]
    lines[k] = head + sep + "".join(tokens)
    return "\n".join(lines) + "\n"


def mutate_lines(text: str, rng: random.Random) -> str:
    """Delete, repeat, cut or swap lines."""
    lines = text.splitlines()
    if not lines:
        return text
    k = rng.randrange(len(lines))
    op = rng.choice(("delete", "repeat", "cut", "swap", "blank"))
    if op == "delete":
        del lines[k]
    elif op == "repeat":
        lines.insert(k, lines[k])
    elif op == "cut":
        lines[k] = lines[k][:rng.randrange(len(lines[k]) + 1)]
    elif op == "swap":
        j = rng.randrange(len(lines))
        lines[k], lines[j] = lines[j], lines[k]
    else:
        lines[k] = ""
    return "\n".join(lines) + "\n"


def mutate_text(text: str, rng: random.Random, max_ops: int = 3) -> str:
    """1..max_ops mutations, token mutations three times as likely as line mutations."""
    for _ in range(rng.randint(1, max_ops)):
        text = mutate_tokens(text, rng) if rng.random() < 0.75 else mutate_lines(text, rng)
    return text


# --------------------------------------------------------------------------- bytes


def mutate_bytes(data: bytes, rng: random.Random, max_ops: int = 4) -> bytes:
    """1..max_ops byte mutations (flip, set, insert, delete, repeat, zero a range, truncate)."""
    b = bytearray(data)
    for _ in range(rng.randint(1, max_ops)):
        if not b:
            b.extend(rng.randbytes(rng.randint(1, 16)))
            continue
        k = rng.randrange(len(b))
        span = min(len(b) - k, rng.choice((1, 2, 4, 8, 64, 512)))
        op = rng.choice(("flip", "set", "insert", "delete", "repeat", "zero", "truncate", "head"))
        if op == "flip":
            b[k] ^= 1 << rng.randrange(8)
        elif op == "set":
            b[k:k + span] = rng.randbytes(span)
        elif op == "insert":
            b[k:k] = rng.randbytes(span)
        elif op == "delete":
            del b[k:k + span]
        elif op == "repeat":
            b[k:k] = b[k:k + span]
        elif op == "zero":
            b[k:k + span] = bytes(span)
        elif op == "truncate":
            del b[k:]
        else:  # the headers matter most: hit the first 64 bytes
            k = rng.randrange(min(64, len(b)))
            b[k] = rng.randrange(256)
    return bytes(b)


# --------------------------------------------------------------------------- TOML documents


def _leaves(doc: Any, path: tuple = ()) -> list[tuple]:
    out = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.append(path + (k,))
            out.extend(_leaves(v, path + (k,)))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out.append(path + (i,))
            out.extend(_leaves(v, path + (i,)))
    return out


def _parent(doc: Any, path: tuple) -> Any:
    for p in path[:-1]:
        doc = doc[p]
    return doc


def special_value(rng: random.Random) -> Any:
    """One of :data:`SPECIAL_VALUES`, a fresh copy (the tuple's lists and dicts are shared: a
    document that nests into one would change every later case and can come to hold itself)."""
    return _copy(rng.choice(SPECIAL_VALUES))


def _copy(doc: Any) -> Any:
    if isinstance(doc, dict):
        return {k: _copy(v) for k, v in doc.items()}
    if isinstance(doc, list):
        return [_copy(v) for v in doc]
    return doc


def mutate_document(doc: dict, rng: random.Random, max_ops: int = 3,
                    new_keys: Sequence[str] = ("extra", "x0", "name", "seed")) -> dict:
    """A copy of a parsed TOML document with 1..max_ops value, key or entry mutations."""
    doc = _copy(doc)
    for _ in range(rng.randint(1, max_ops)):
        paths = _leaves(doc)
        if not paths:
            doc[rng.choice(new_keys)] = special_value(rng)
            continue
        path = rng.choice(paths)
        parent, key = _parent(doc, path), path[-1]
        op = rng.random()
        if op < 0.6:
            value = parent[key]
            if isinstance(value, (int, float)) and not isinstance(value, bool) and rng.random() < 0.4:
                try:
                    parent[key] = value * rng.choice((1e6, 1e300, -1, 1e-300, 0))
                except OverflowError:
                    parent[key] = math.inf
            else:
                parent[key] = special_value(rng)
        elif op < 0.75:
            del parent[key]
        elif op < 0.85 and isinstance(parent, list):
            parent.insert(key, _copy(parent[key]))
        elif isinstance(parent, dict):
            parent[rng.choice(new_keys)] = special_value(rng)
        else:
            parent.append(special_value(rng))
    return doc


_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: Any) -> str:
    k = str(k)
    return k if _BARE.match(k) else json.dumps(k, ensure_ascii=False)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    return json.dumps(str(v))


def dump_toml(doc: dict) -> str:
    """TOML text of a document of tables, arrays of tables and values (nan/inf included)."""
    lines = []
    tables = []
    for k, v in doc.items():
        if isinstance(v, dict) and v:
            tables.append(("table", k, v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            tables.append(("array", k, v))
        else:
            lines.append(f"{_key(k)} = {_value(v)}")
    for kind, k, v in tables:
        entries = [v] if kind == "table" else v
        for entry in entries:
            lines.append("")
            lines.append(f"[{_key(k)}]" if kind == "table" else f"[[{_key(k)}]]")
            lines.extend(f"{_key(kk)} = {_value(vv)}" for kk, vv in entry.items())
    return "\n".join(lines) + "\n"


def mutate_toml(text: str, rng: random.Random, parse: Callable[[str], dict]) -> str:
    """A mutated TOML text: mostly value/key mutations of the parsed document, written back,
    sometimes token or line mutations of the text itself (which may not be TOML any more)."""
    if rng.random() < 0.7:
        try:
            return dump_toml(mutate_document(parse(text), rng))
        except Exception:  # the seed itself is not TOML: mutate the text
            pass
    return mutate_text(text, rng)


# --------------------------------------------------------------------------- --set lists


def config_sets(keys: Sequence[str], rng: random.Random, max_items: int = 3) -> list[str]:
    """``section.field=value`` strings, most for real keys, values from special and plausible ones."""
    out = []
    for _ in range(rng.randint(1, max_items)):
        key = rng.choice(keys)
        r = rng.random()
        if r < 0.08:
            key = mutate_token(key, rng)
        elif r < 0.12:
            key = key.replace(".", rng.choice(("..", "", ". ", ".x.")), 1)
        value = config_value(rng)
        sep = "=" if rng.random() > 0.03 else rng.choice(("", ":", "=="))
        out.append(f"{key}{sep}{value}")
    return out


def config_value(rng: random.Random) -> str:
    """One --set value: special, numeric, a list, a word."""
    r = rng.random()
    if r < 0.35:
        return rng.choice(SPECIAL_TOKENS)
    if r < 0.55:
        return str(rng.choice((rng.randint(-10, 100), 10**rng.randint(1, 400))))
    if r < 0.7:
        return repr(rng.choice((rng.uniform(-1, 2), float(f"1e{rng.randint(-330, 330)}"))))
    if r < 0.85:
        n = rng.randint(0, 4)
        return rng.choice(("", "(", "[")) + ",".join(config_value(rng) for _ in range(n)) + rng.choice(("", ")", "]"))
    return rng.choice(("true", "false", "yes", "auto", "cuda", "none", "power:2", "exp:x", "ours", "paper",
                       "random", "centre", "decay", "float16", "float64", "é", " ", "a=b"))
