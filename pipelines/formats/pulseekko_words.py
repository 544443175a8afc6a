"""The words of a pulseEKKO ``.DT1`` trace header: the classic meaning of each, and the
redefinitions an ``.HD`` may carry (``TRACEHEADERDEF_n = ...`` lines, as Conquest and newer
pulseEKKO units write them). Pure functions of the .HD's pairs and the trace bytes.

The trace header is 128 bytes: 32 four-byte words, numbered 1-32 as the vendor's table numbers
them; words 1-25 are little-endian 32-bit floats, words 26-32 the 28-byte comment. Classic
meaning (the vendor's pulseEKKO file-format appendix): 1 trace number, 2 position, 3 number of
points, 4 topography, 6 bytes per point, 7 time window, 8 stacks, 9-10 / 11-12 / 13-14 GPS x /
y / z (8-byte doubles), 15-17 receiver x, y, z, 18-20 transmitter x, y, z, 21 time-zero
adjustment, 22 zero flag, 24 time of day (s past midnight), 25 comment flag.

A redefinition ``TRACEHEADERDEF_n = TEXT`` gives word n a new meaning; acgpr's rule (no public
description of the line's syntax was found, so this is the project's reading, stated here and
in docs/field_formats.md): n is the 1-based word number above (1-32); TEXT is the field's name
as the file writes it; the bytes are read as a little-endian 32-bit float, the header's own word
type, unless TEXT names another type: ``int``/``int32``/``long``/``integer`` (signed 32-bit),
``uint``/``uint32``/``dword`` (unsigned 32-bit), ``double``/``float64``/``real*8`` (an 8-byte
float over words n and n+1). A redefined word no longer means what the classic table says,
so the reader neither checks nor uses it as such (e.g. word 3 no longer has to equal the .HD's
NUMBER OF PTS/TRC; word 6 no longer says the sample size, which the file size then decides).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from .base import FieldFormatError

__all__ = ["WordDefinition", "CLASSIC_WORDS", "HEADER_WORDS", "parse_word_definitions", "is_redefined",
           "defined_word_values"]

#: 4-byte words in the 128-byte trace header.
HEADER_WORDS = 32
CLASSIC_WORDS: dict[int, str] = {
    1: "trace number", 2: "position", 3: "number of points", 4: "topography", 6: "bytes per point",
    7: "time window", 8: "stacks", 9: "GPS x", 11: "GPS y", 13: "GPS z", 15: "receiver x", 16: "receiver y",
    17: "receiver z", 18: "transmitter x", 19: "transmitter y", 20: "transmitter z", 21: "time-zero adjustment",
    22: "zero flag", 24: "time of day", 25: "comment flag", 26: "comment"}

_KEY_RE = re.compile(r"^TRACE\s*HEADER\s*DEF[_\s]*(\d+)$")
# (pattern on the definition text, numpy type, words taken); the first match wins, float32 by default
_TYPES = ((re.compile(r"\b(double|float64|real\*8)\b", re.I), "<f8", 2),
          (re.compile(r"\b(uint|uint32|dword|unsigned)\b", re.I), "<u4", 1),
          (re.compile(r"\b(int|int32|long|integer|integer\*4)\b", re.I), "<i4", 1))


@dataclass(frozen=True)
class WordDefinition:
    """Word ``word`` (1-based) redefined by the .HD as ``name``, read as numpy type ``dtype``
    ("<f4", "<i4", "<u4" or "<f8") over ``n_words`` words (1, or 2 for an 8-byte double)."""

    word: int
    name: str
    dtype: str
    n_words: int

    @property
    def words(self) -> range:
        """The 1-based words this definition covers."""
        return range(self.word, self.word + self.n_words)


def parse_word_definitions(pairs: dict[str, str], hd_name: str) -> dict[int, WordDefinition]:
    """The ``TRACEHEADERDEF_n`` redefinitions among an .HD's KEY -> VALUE ``pairs`` (keys upper
    case), by word number; FieldFormatError naming ``hd_name`` for a word outside 1-32, an empty
    name, or two definitions over one word."""
    defs: dict[int, WordDefinition] = {}
    for key, value in pairs.items():
        m = _KEY_RE.match(key.strip())
        if not m:
            continue
        word, name = int(m.group(1)), value.strip()
        dtype, n_words = next(((t, n) for rx, t, n in _TYPES if rx.search(name)), ("<f4", 1))
        if not 1 <= word <= HEADER_WORDS - n_words + 1 or not name:
            raise FieldFormatError(f"{hd_name}: header field '{key}' = '{value}' does not define a trace-header "
                                   f"word (words 1-{HEADER_WORDS} of the 128-byte header, with a name)")
        d = WordDefinition(word, name, dtype, n_words)
        clash = [w for w in d.words if any(w in o.words for o in defs.values())]
        if clash:
            raise FieldFormatError(f"{hd_name}: header field '{key}' redefines trace-header word {clash[0]}, "
                                   f"which another TRACEHEADERDEF line already defines")
        defs[word] = d
    return dict(sorted(defs.items()))


def is_redefined(defs: dict[int, WordDefinition], word: int) -> bool:
    """Whether 1-based ``word`` is covered by one of the redefinitions ``defs``."""
    return any(word in d.words for d in defs.values())


def defined_word_values(headers: np.ndarray, defs: dict[int, WordDefinition]) -> dict[str, list]:
    """{name: [first trace's value, last trace's value]} of each redefined word, read as its
    definition says from ``headers``: uint8 (n_traces, 128), the trace headers."""
    out: dict[str, list] = {}
    for d in defs.values():
        start = 4 * (d.word - 1)
        col = np.ascontiguousarray(headers[:, start:start + 4 * d.n_words]).view(d.dtype)[:, 0]
        vals = [col[0].item(), col[-1].item()]
        out[d.name] = [int(v) if d.dtype[1] in "iu" else float(v) for v in vals]
    return out
