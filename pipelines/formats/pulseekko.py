"""Sensors & Software pulseEKKO ``.DT1`` data with its ``.HD`` text header, read from the
vendor's file-format notes.

- ``.HD``: text, one ``KEY = VALUE`` per line after a file tag (``1234``), a description and
  a date. Keys used: ``NUMBER OF TRACES``, ``NUMBER OF PTS/TRC``, ``TOTAL TIME WINDOW`` (ns),
  ``TIMEZERO AT POINT``, ``STEP SIZE USED``, ``POSITION UNITS``, ``NOMINAL FREQUENCY`` (MHz),
  ``STARTING POSITION``, ``FINAL POSITION``, ``ANTENNA SEPARATION``; every pair is kept in
  the metadata.
- ``.DT1``: the traces one after another, each a 128-byte header (25 little-endian 4-byte
  floats, then a 28-byte comment) and its points: 2 bytes per point (16-bit signed) or
  4 (32-bit float), as the header's word 6 says. Header words (1-based) read here: 1 trace
  number, 2 position, 3 number of points, 4 topography, 6 bytes per point, 8 stacks,
  21 time-zero adjustment, 22 zero flag, 24 time of day (s), 25 comment flag.
- Redefined words: an .HD may give trace-header words new meanings (``TRACEHEADERDEF_n = ...``
  lines, Conquest and newer pulseEKKO units; :mod:`.pulseekko_words` for the rule). Then, as the
  vendor's software reads such files, the .HD and the file size decide: NUMBER OF TRACES and
  NUMBER OF PTS/TRC from the .HD, and the record size from the file (file bytes = traces x
  (128 + points x sample bytes), sample bytes 2 or 4); a redefined word is neither checked nor
  used in its classic meaning and is read as its definition says (``metadata["trace_header_words"]``).

dt = TOTAL TIME WINDOW / NUMBER OF PTS/TRC; trace spacing = STEP SIZE USED in POSITION
UNITS, converted to metres; frequency = NOMINAL FREQUENCY; time_zero = TIMEZERO AT POINT
as the .HD gives it.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from .base import (FieldBScan, FieldFormatError, file_size, jsonable, length_to_m, nbytes, parse_guard)
from .pulseekko_words import WordDefinition, defined_word_values, is_redefined, parse_word_definitions

__all__ = ["read_dt1", "sniff_dt1", "parse_hd", "find_hd", "TRACE_HEADER_BYTES"]

TRACE_HEADER_BYTES = 128
_POINT_TYPES = {2: np.dtype("<i2"), 4: np.dtype("<f4")}
_KEY_RE = re.compile(r"^\s*([^=]*?)\s*=\s*(.*?)\s*$")


def sniff_dt1(head: bytes, size: int) -> bool:
    """Whether ``head`` starts like a DT1 trace: an integral trace number, an integral
    number of points and 2 or 4 bytes per point as little-endian floats."""
    if len(head) < 24:
        return False
    w = np.frombuffer(head[:24], dtype="<f4").astype(np.float64)
    if not np.all(np.isfinite(w)):
        return False
    trace_no, npts, bpp = w[0], w[2], w[5]
    return (trace_no >= 0 and trace_no == round(trace_no) and 1 <= npts <= 1e6 and npts == round(npts)
            and bpp in (2.0, 4.0))


def find_hd(dt1: Path) -> Path | None:
    """The .HD beside ``dt1`` (same stem, suffix in any case), or None."""
    for suffix in (".HD", ".hd", ".Hd", ".hD"):
        cand = dt1.with_suffix(suffix)
        if cand.is_file():
            return cand
    try:
        for cand in dt1.parent.iterdir():
            if cand.stem == dt1.stem and cand.suffix.lower() == ".hd" and cand.is_file():
                return cand
    except OSError:
        pass
    return None


def parse_hd(text: str) -> tuple[dict[str, str], list[str]]:
    """(KEY -> VALUE, the other non-empty lines) of a .HD text; keys as written, upper case."""
    pairs: dict[str, str] = {}
    other: list[str] = []
    for line in text.splitlines():
        if not line.strip():
            continue
        m = _KEY_RE.match(line)
        if m and m.group(1):
            pairs[m.group(1).upper()] = m.group(2)
        else:
            other.append(line.strip())
    return pairs, other


def _number(hd: Path, pairs: dict[str, str], key: str, required: bool = True) -> float | None:
    if key not in pairs:
        if required:
            raise FieldFormatError(f"{hd}: header field '{key}' is missing (the .HD must give NUMBER OF TRACES, "
                                   f"NUMBER OF PTS/TRC and TOTAL TIME WINDOW)")
        return None
    m = re.match(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?", pairs[key])
    if not m:
        raise FieldFormatError(f"{hd}: header field '{key}' = '{pairs[key]}' is not a number")
    return float(m.group(0))


def read_dt1(path: str | Path, channel: int = 0) -> FieldBScan:
    """Read a pulseEKKO .DT1 file and the .HD beside it (module doc for the layout).

    Returns a :class:`FieldBScan`: traces float32 (NUMBER OF TRACES, NUMBER OF PTS/TRC) as
    recorded; dt = TOTAL TIME WINDOW / NUMBER OF PTS/TRC; trace_spacing = STEP SIZE USED in
    metres (spacing_unit = POSITION UNITS as written, e.g. "ft"); frequency = NOMINAL
    FREQUENCY; time_zero = TIMEZERO AT POINT. Raises FieldFormatError when the .HD is
    missing, a required key is absent, the .DT1 is shorter or longer than the .HD promises,
    the trace headers contradict the .HD, or the bytes per point are neither 2 nor 4. Words the
    .HD redefines (``TRACEHEADERDEF_n``) are not checked against their classic meaning; with word
    6 redefined, the file size gives the bytes per point (module doc).
    """
    path = Path(path)
    with parse_guard(path, "pulseEKKO DT1"):
        return _read(path, channel)


def _read(path: Path, channel: int) -> FieldBScan:
    """Parse a .DT1 and its .HD (:func:`read_dt1`'s work, inside its parse guard)."""
    if channel != 0:
        raise FieldFormatError(f"{path}: channel {channel} was asked for, but a pulseEKKO .DT1 holds one channel (0)")
    hd, pairs, other, n_traces, npts, window = _read_hd(path)
    defs = parse_word_definitions(pairs, hd.name)
    size = file_size(path)
    if is_redefined(defs, 6):
        bpp = _bytes_per_point_from_size(path, hd, size, n_traces, npts)
    else:
        bpp = _bytes_per_point(path, hd, size, n_traces)
    dtype = _POINT_TYPES[int(bpp)]
    trace_bytes = TRACE_HEADER_BYTES + npts * dtype.itemsize
    _check_file_size(path, hd, size, n_traces, npts, bpp, trace_bytes)

    raw = np.fromfile(path, dtype=np.uint8).reshape(n_traces, trace_bytes)
    words = raw[:, :100].view("<f4")          # (n_traces, 25) strided view of the trace headers
    _check_trace_headers(path, hd, words, npts, bpp, defs)
    traces = raw[:, TRACE_HEADER_BYTES:].view(dtype).astype(np.float32)
    if dtype.kind == "f" and not np.all(np.isfinite(traces)):
        said = "the file size says" if is_redefined(defs, 6) else "trace header word 6 (bytes per point) = 4 says"
        raise FieldFormatError(f"{path}: {said} 32-bit floats, but the points hold NaN or infinite values: not that "
                               f"sample format")

    step = _number(hd, pairs, "STEP SIZE USED", required=False)
    unit_text = pairs.get("POSITION UNITS", "m").strip() or "m"
    unit = length_to_m(unit_text)
    if step is not None and step != 0 and unit is None:
        raise FieldFormatError(f"{hd}: header field 'POSITION UNITS' = '{unit_text}' is not a length unit "
                               f"(m, ft, in, cm)")
    spacing = abs(step) * unit[0] if step and unit else None
    freq_mhz = _number(hd, pairs, "NOMINAL FREQUENCY", required=False)
    tz = _number(hd, pairs, "TIMEZERO AT POINT", required=False)

    meta = {
        "hd_file": hd.name,
        "hd": pairs,
        "hd_lines": other,
        "file_tag": other[0] if other else None,
        "date": next((ln for ln in other if re.fullmatch(r"\d{4}-\d{2}-\d{2}|\d{1,2}/\d{1,2}/\d{4}", ln)), None),
        "n_traces": n_traces,
        "n_points": npts,
        "bytes_per_point": int(bpp),
        "bytes_per_point_source": "the file size (word 6 is redefined)" if is_redefined(defs, 6) else
                                  "trace header word 6",
        "sample_type": "int16" if bpp == 2 else "float32",
        "time_window_ns": window,
        "step_size": step,
        "position_units": unit_text,
        **_trace_header_summary(raw, words, defs),
        "time_zero_source": "TIMEZERO AT POINT" if tz is not None else "none in the .HD",
    }
    return FieldBScan(traces=traces, dt=(window / npts) * 1e-9, trace_spacing=spacing,
                      spacing_unit=unit[1] if spacing and unit else None,
                      frequency=freq_mhz * 1e6 if freq_mhz and freq_mhz > 0 else None,
                      time_zero=float(tz) if tz is not None else 0.0, format="dt1", path=str(path), channel=0,
                      metadata=jsonable(meta))


def _read_hd(path: Path) -> tuple[Path, dict[str, str], list[str], int, int, float]:
    """(the .HD beside ``path``, its key = value pairs, its other lines, NUMBER OF TRACES,
    NUMBER OF PTS/TRC, TOTAL TIME WINDOW in ns), each checked; a FieldFormatError otherwise."""
    hd = find_hd(path)
    if hd is None:
        raise FieldFormatError(f"{path}: its header file {path.stem}.HD is missing: pulseEKKO keeps NUMBER OF TRACES, "
                               f"NUMBER OF PTS/TRC and TOTAL TIME WINDOW in the .HD beside the .DT1")
    text = hd.read_bytes().decode("latin-1")
    pairs, other = parse_hd(text)
    n_traces = _number(hd, pairs, "NUMBER OF TRACES")
    npts = _number(hd, pairs, "NUMBER OF PTS/TRC")
    window = _number(hd, pairs, "TOTAL TIME WINDOW")
    for key, v in (("NUMBER OF TRACES", n_traces), ("NUMBER OF PTS/TRC", npts)):
        if v != int(v) or v < 1:
            raise FieldFormatError(f"{hd}: header field '{key}' = {pairs[key]} is not a positive whole number")
    if not window > 0:
        raise FieldFormatError(f"{hd}: header field 'TOTAL TIME WINDOW' = {pairs['TOTAL TIME WINDOW']} ns is not a "
                               f"time window")
    return hd, pairs, other, int(n_traces), int(npts), window


def _bytes_per_point(path: Path, hd: Path, size: int, n_traces: int) -> float:
    """Word 6 of the first trace header (2.0 or 4.0, else a FieldFormatError)."""
    if size < TRACE_HEADER_BYTES:
        raise FieldFormatError(f"{path}: the file holds {nbytes(size)} bytes, fewer than one {TRACE_HEADER_BYTES}-byte "
                               f"trace header, but {hd.name}'s NUMBER OF TRACES promises {n_traces} traces: it is "
                               f"truncated")
    first = np.fromfile(path, dtype="<f4", count=TRACE_HEADER_BYTES // 4 - 7)
    bpp = float(first[5])
    if bpp not in (2.0, 4.0):
        raise FieldFormatError(f"{path}: trace header word 6 (bytes per point) = {bpp:g} is not a pulseEKKO sample "
                               f"format (2: 16-bit integers, 4: 32-bit floats)")
    return bpp


def _bytes_per_point_from_size(path: Path, hd: Path, size: int, n_traces: int, npts: int) -> float:
    """Bytes per point (2.0 or 4.0) that make the .DT1's ``size`` (bytes) exactly ``n_traces``
    records of a 128-byte header and ``npts`` points (word 6 being redefined, the file size
    decides); a FieldFormatError naming the file and the numbers when neither does."""
    records = {b: TRACE_HEADER_BYTES + npts * b for b in (2, 4)}
    for b, rec in records.items():
        if size == n_traces * rec:
            return float(b)
    per = f"{size / n_traces:,.2f}" if size % n_traces else nbytes(size // n_traces)
    raise FieldFormatError(
        f"{path}: the file holds {nbytes(size)} bytes ({per} per trace), but {hd.name}'s NUMBER OF TRACES = {n_traces} "
        f"and NUMBER OF PTS/TRC = {npts} make {nbytes(n_traces * records[2])} bytes with 2-byte points (records of "
        f"{TRACE_HEADER_BYTES} + {npts} x 2 = {nbytes(records[2])}) or {nbytes(n_traces * records[4])} with 4-byte "
        f"points ({nbytes(records[4])}); trace header word 6 is redefined (TRACEHEADERDEF_6), so only the file "
        f"size can give the sample size, and it is not a whole number of such records")


def _check_file_size(path: Path, hd: Path, size: int, n_traces: int, npts: int, bpp: float,
                     trace_bytes: int) -> None:
    """A FieldFormatError unless the .DT1's ``size`` (bytes) is the .HD's n_traces x trace_bytes."""
    expected = n_traces * trace_bytes
    if size == expected:
        return
    whole, rest = divmod(size, trace_bytes)
    promise = (f"{hd.name}'s NUMBER OF TRACES = {n_traces} and NUMBER OF PTS/TRC = {npts} ({int(bpp)}-byte points) "
               f"promise {nbytes(expected)} bytes ({n_traces} traces of {nbytes(trace_bytes)})")
    if size < expected:
        raise FieldFormatError(f"{path}: the file holds {nbytes(size)} bytes, but {promise}: it is truncated "
                               f"({whole} whole traces)")
    if rest:
        raise FieldFormatError(f"{path}: the file holds {nbytes(size)} bytes, but {promise}; it is not a whole "
                               f"number of such traces either")
    raise FieldFormatError(f"{path}: the file holds {whole} traces ({nbytes(size)} bytes), but {promise}: the "
                           f"header contradicts the data")


def _check_trace_headers(path: Path, hd: Path, words: np.ndarray, npts: int, bpp: float,
                         defs: dict[int, WordDefinition]) -> None:
    """A FieldFormatError naming the first trace whose header (``words``: (n_traces, 25)
    float32) disagrees with the .HD's point count (word 3) or trace 1's bytes per point (word 6);
    a word the .HD redefines (``defs``) is not checked."""
    pts_field = words[:, 2]
    bad = np.flatnonzero(pts_field != npts) if not is_redefined(defs, 3) else np.zeros(0, dtype=np.intp)
    if bad.size:
        k = int(bad[0])
        raise FieldFormatError(f"{path}: trace header word 3 (number of points) of trace {k + 1} says "
                               f"{float(pts_field[k]):g}, but {hd.name}'s NUMBER OF PTS/TRC says {npts}")
    bad = np.flatnonzero(words[:, 5] != bpp) if not is_redefined(defs, 6) else np.zeros(0, dtype=np.intp)
    if bad.size:
        k = int(bad[0])
        raise FieldFormatError(f"{path}: trace header word 6 (bytes per point) of trace {k + 1} says "
                               f"{float(words[k, 5]):g}, trace 1's says {bpp:g}: traces of different sizes")


def _trace_header_summary(raw: np.ndarray, words: np.ndarray, defs: dict[int, WordDefinition]) -> dict:
    """Metadata from the trace headers (``raw``: uint8 (n_traces, trace bytes); ``words``:
    their first 25 float32 words): first/last trace numbers, positions, times of day, stacks,
    zero flags, the first time-zero adjustment and the distinct comments (of up to 1,000 traces),
    each only where its word keeps its classic meaning; the words the .HD redefines (``defs``)
    under their own names, read as their definitions say."""
    first_last = lambda k: [float(words[0, k]), float(words[-1, k])]  # noqa: E731
    classic = {
        "trace_numbers_first_last": ((1,), lambda: first_last(0)),
        "positions_first_last": ((2,), lambda: first_last(1)),
        "stacks": ((8,), lambda: float(words[0, 7])),
        "time_of_day_first_last_s": ((24,), lambda: first_last(23)),
        "zero_flag_traces": ((22,), lambda: int(np.count_nonzero(words[:, 21]))),
        "time_zero_adjustment_first": ((21,), lambda: float(words[0, 20])),
        "comments": ((25, 26, 27, 28, 29, 30, 31, 32), lambda: sorted({bytes(raw[k, 100:128]).split(b"\0", 1)[0].decode("latin-1").strip()
                                         for k in np.flatnonzero(words[:, 24])[:1000]} - {""})),
    }
    out = {key: get() for key, (used, get) in classic.items() if not any(is_redefined(defs, w) for w in used)}
    if defs:
        out["trace_header_definitions"] = {str(d.word): d.name for d in defs.values()}
        out["trace_header_words"] = defined_word_values(raw[:, :TRACE_HEADER_BYTES], defs)
    return out
