"""SEG-Y (revisions 0, 1 and 2.0): an own reader and writer of the standard's fixed
headers; no segyio.

Layout (SEG Technical Standards Committee, SEG-Y rev 1 / rev 2.0):

- a 3,200-byte textual file header (40 lines of 80 characters, EBCDIC or ASCII);
- a 400-byte binary file header, big-endian (a rev 2 file may be little-endian, which its
  byte-order constant 0x01020304 at bytes 3297-3300 shows). Fields used (1-based file
  bytes): 3217-3218 sample interval (us), 3221-3222 samples per trace, 3225-3226 data sample
  format code, 3255-3256 measurement system (1 m, 2 ft), 3269-3272 extended samples per
  trace (rev 2), 3273-3280 extended sample interval (IEEE double, us; rev 2),
  3501 / 3502 revision, 3503-3504 fixed-length-trace flag, 3505-3506 number of extended
  textual headers, 3513-3520 number of traces and 3521-3528 offset of the first trace (rev 2);
- optional 3,200-byte extended textual headers;
- the traces: each a 240-byte trace header and its samples. Trace-header fields used
  (1-based bytes within the trace header): 1-4 trace sequence number, 71-72 coordinate
  scalar, 73-80 source x/y, 81-88 group x/y, 89-90 coordinate units, 109-110 delay
  recording time (ms), 115-116 samples in this trace, 117-118 sample interval (us),
  181-188 CDP x/y, 215-216 time scalar.

Sample formats: 1 IBM float, 2 int32, 3 int16, 5 IEEE float32, 6 IEEE float64, 7 int24,
8 int8, 9 int64, 10 uint32, 11 uint16, 12 uint64, 15 uint24, 16 uint8 (4, fixed point with
gain, is refused). Traces must share one length (the fixed-length layout every GPR export
uses); the per-trace headers are read as strided numpy views, not trace by trace.

GPR notes: a sample interval below 1 us does not fit the 2-byte field; the writer puts the
exact value in rev 2's extended sample interval (and the reader prefers it). Files that
scale the 2-byte field instead (e.g. ps written as us) come back with that scale: see
``metadata["sample_interval_source"]``. SEG-Y has no field for the antenna frequency or the
time-zero sample: the writer records them in the textual header as ``ACGPR KEY=VALUE``
(read back by this reader); otherwise frequency is taken from a textual-header line that
names an ANTENNA with a MHz/GHz value, and time zero from the delay recording time.
"""

from __future__ import annotations

import re
import struct
from pathlib import Path

import numpy as np

from .base import (FieldBScan, FieldFormatError, atomic_write_bytes, file_size, frequency_from_text, jsonable, nbytes,
                   parse_guard, read_head)

__all__ = ["read_segy", "write_segy", "write_field_segy", "sniff_segy", "ibm_to_float32", "float_to_ibm",
           "SAMPLE_FORMATS", "TEXT_BYTES", "BINARY_BYTES", "TRACE_HEADER_BYTES"]

TEXT_BYTES, BINARY_BYTES, TRACE_HEADER_BYTES = 3200, 400, 240
FILE_HEADER_BYTES = TEXT_BYTES + BINARY_BYTES
_BYTE_ORDER_CONSTANT = 0x01020304

# code -> (name, numpy type char without byte order or special marker, bytes per sample)
SAMPLE_FORMATS = {1: ("IBM float32", "ibm", 4), 2: ("int32", "i4", 4), 3: ("int16", "i2", 2),
                  5: ("IEEE float32", "f4", 4), 6: ("IEEE float64", "f8", 8), 7: ("int24", "i3", 3),
                  8: ("int8", "i1", 1), 9: ("int64", "i8", 8), 10: ("uint32", "u4", 4), 11: ("uint16", "u2", 2),
                  12: ("uint64", "u8", 8), 15: ("uint24", "u3", 3), 16: ("uint8", "u1", 1)}
_KNOWN_CODES = set(SAMPLE_FORMATS) | {4}

# binary file header: (name, offset within the 400 bytes, struct format)
_BINARY = (("job_id", 0, "i"), ("line_number", 4, "i"), ("reel_number", 8, "i"), ("traces_per_ensemble", 12, "h"),
           ("aux_traces_per_ensemble", 14, "h"), ("sample_interval_us", 16, "H"),
           ("sample_interval_original_us", 18, "H"), ("samples_per_trace", 20, "H"),
           ("samples_per_trace_original", 22, "H"), ("format_code", 24, "h"), ("ensemble_fold", 26, "h"),
           ("trace_sorting", 28, "h"), ("vertical_sum", 30, "h"), ("correlated", 48, "h"),
           ("binary_gain_recovered", 50, "h"), ("amplitude_recovery", 52, "h"), ("measurement_system", 54, "h"),
           ("impulse_polarity", 56, "h"), ("vibratory_polarity", 58, "h"))
_BINARY_REV1 = (("revision_major", 300, "B"), ("revision_minor", 301, "B"), ("fixed_length_traces", 302, "h"),
                ("n_extended_text_headers", 304, "h"))
_BINARY_REV2 = (("ext_samples_per_trace", 68, "i"), ("ext_sample_interval_us", 72, "d"),
                ("max_additional_trace_headers", 306, "i"), ("time_basis", 310, "h"),
                ("n_traces_in_file", 312, "Q"), ("first_trace_offset", 320, "Q"), ("n_trailer_records", 328, "i"))

_ACGPR_RE = re.compile(r"ACGPR ([A-Z_]+)=(\S+)")
_MEASUREMENT = {1: ("m", 1.0), 2: ("ft", 0.3048)}


# --- sample conversions --------------------------------------------------------------------

def ibm_to_float32(words: np.ndarray) -> np.ndarray:
    """IBM System/360 single-precision floats (as uint32 words, any byte order view) ->
    float32, vectorised: value = (-1)^sign x 0.fraction(24 bits) x 16^(exponent - 64).
    Values beyond float32's range become +-inf."""
    u = np.asarray(words).astype(np.uint32)
    mant = (u & np.uint32(0x00FFFFFF)).astype(np.float32)
    expo = ((u >> np.uint32(24)) & np.uint32(0x7F)).astype(np.int32)
    with np.errstate(over="ignore", under="ignore"):
        out = np.ldexp(mant, 4 * (expo - 64) - 24)
    np.negative(out, out=out, where=(u >> np.uint32(31)).astype(bool))
    return out


def float_to_ibm(values: np.ndarray) -> np.ndarray:
    """Finite floats -> IBM single-precision words (uint32, native order), rounded to
    nearest; magnitudes below IBM's range become 0, above it the largest IBM float."""
    x = np.asarray(values, dtype=np.float64)
    sign = np.signbit(x) & (x != 0)
    f, p = np.frexp(np.abs(x))                       # |x| = f * 2^p, f in [0.5, 1)
    e16 = (p.astype(np.int64) + 3) // 4              # 16^e16 > |x| >= 16^(e16 - 1)
    mant = np.rint(np.ldexp(f, (p - 4 * e16 + 24).astype(np.int32))).astype(np.int64)
    carry = mant >= (1 << 24)
    mant = np.where(carry, mant >> 4, mant)
    e16 = np.where(carry, e16 + 1, e16)
    biased = e16 + 64
    mant = np.where(biased < 0, 0, mant)
    biased = np.where(biased < 0, 0, biased)
    big = biased > 127
    mant = np.where(big, 0xFFFFFF, mant)
    biased = np.where(big, 127, biased)
    biased = np.where(mant == 0, 0, biased)
    words = (sign.astype(np.uint64) << 31) | (biased.astype(np.uint64) << 24) | mant.astype(np.uint64)
    return words.astype(np.uint32)


# --- headers -----------------------------------------------------------------------------------

def _text_score(s: str) -> int:
    return sum(1 for c in s if " " <= c <= "~" or c == "\0")


def _decode_text(block: bytes) -> tuple[str, str]:
    """(encoding, text) of a textual header: EBCDIC (cp037) or ASCII, whichever reads as text."""
    ebcdic = block.decode("cp037")
    ascii_ = block.decode("latin-1")
    return ("ebcdic", ebcdic) if _text_score(ebcdic) > _text_score(ascii_) else ("ascii", ascii_)


def _endian(binary: bytes) -> str:
    (const,) = struct.unpack_from(">I", binary, 96)
    if const == _BYTE_ORDER_CONSTANT:
        return ">"
    if const == 0x04030201:
        return "<"
    if struct.unpack_from(">h", binary, 24)[0] in _KNOWN_CODES:
        return ">"
    if struct.unpack_from("<h", binary, 24)[0] in _KNOWN_CODES:
        return "<"
    return ">"


def _binary_header(binary: bytes, e: str) -> dict:
    h = {name: struct.unpack_from(e + fmt, binary, off)[0] for name, off, fmt in _BINARY + _BINARY_REV1}
    if h["revision_major"] >= 2:
        h.update({name: struct.unpack_from(e + fmt, binary, off)[0] for name, off, fmt in _BINARY_REV2})
    return h


def sniff_segy(head: bytes, size: int) -> bool:
    """Whether ``head`` (at least 3,600 bytes) starts like SEG-Y: a textual header that
    reads as EBCDIC or ASCII text and a binary header with a known sample format code."""
    if len(head) < FILE_HEADER_BYTES:
        return False
    _, text = _decode_text(head[:TEXT_BYTES])
    if _text_score(text) < 0.9 * TEXT_BYTES:
        return False
    binary = head[TEXT_BYTES:FILE_HEADER_BYTES]
    e = _endian(binary)
    (code,) = struct.unpack_from(e + "h", binary, 24)
    return code in _KNOWN_CODES


def _column(raw: np.ndarray, off: int, fmt: str, e: str) -> np.ndarray:
    """One trace-header field of every trace as a 1-D array (a strided view, then a copy)."""
    dt = np.dtype(e + fmt)
    return raw[:, off:off + dt.itemsize].view(dt)[:, 0].astype(np.int64 if dt.kind in "iu" else np.float64)


def _samples(raw: np.ndarray, code: int, e: str, ns: int) -> np.ndarray:
    """The sample part of every trace (uint8 rows) -> float32 (n_traces, ns)."""
    _, kind, size = SAMPLE_FORMATS[code]
    if kind == "ibm":
        return ibm_to_float32(raw.view(e + "u4"))
    if kind in ("i3", "u3"):
        b = raw.reshape(raw.shape[0], ns, 3).astype(np.int32)
        hi, lo = (0, 2) if e == ">" else (2, 0)
        v = b[..., hi] << 16 | b[..., 1] << 8 | b[..., lo]
        if kind == "i3":
            v = np.where(v >= 1 << 23, v - (1 << 24), v)
        return v.astype(np.float32)
    return raw.view(e + kind).astype(np.float32)


# --- reader ----------------------------------------------------------------------------------

def read_segy(path: str | Path, channel: int = 0) -> FieldBScan:
    """Read a SEG-Y file (rev 0, 1 or 2.0; module doc for the fields used).

    Returns a :class:`FieldBScan`: traces float32 (n_traces, samples per trace); dt from
    the extended sample interval (rev 2) or the binary header's (or first trace header's)
    sample interval, in us; trace_spacing in metres from the trace coordinates (median
    distance between neighbouring group, source or CDP positions, scaled by the coordinate
    scalar, in the binary header's measurement system) or None; frequency and time_zero as
    in the module doc. Raises FieldFormatError naming the file and the field for a
    truncated file, a sample count or trace length that contradicts the data size, an
    unknown sample format code, or traces of different lengths.
    """
    path = Path(path)
    with parse_guard(path, "SEG-Y"):
        return _read(path, channel)


def _read(path: Path, channel: int) -> FieldBScan:
    """Parse a SEG-Y file (:func:`read_segy`'s work, inside its parse guard)."""
    if channel != 0:
        raise FieldFormatError(f"{path}: channel {channel} was asked for, but a SEG-Y file is read as one channel (0)")
    size = file_size(path)
    head = read_head(path, FILE_HEADER_BYTES)
    if size < FILE_HEADER_BYTES:
        raise FieldFormatError(f"{path}: the file holds {nbytes(size)} bytes, fewer than the "
                               f"{nbytes(FILE_HEADER_BYTES)} bytes of SEG-Y's textual and binary file headers: it is "
                               f"truncated")
    encoding, text = _decode_text(head[:TEXT_BYTES])
    binary = head[TEXT_BYTES:]
    e = _endian(binary)
    h = _binary_header(binary, e)
    rev = h["revision_major"]
    code = _sample_format_code(path, h)
    name, _, bps = SAMPLE_FORMATS[code]

    first, ext_text = _extended_text_headers(path, h, rev)
    first, end = _trace_part(path, h, rev, first, size)
    ns, ns_source, ns_trace = _samples_per_trace(path, h, rev, first, e)
    n_traces, trace_bytes = _trace_count(path, h, rev, ns, ns_source, ns_trace, code, first, end)

    raw = np.fromfile(path, dtype=np.uint8, count=n_traces * trace_bytes, offset=first).reshape(n_traces, trace_bytes)
    _check_trace_lengths(path, raw, e, ns, ns_source)
    traces = _samples(raw[:, TRACE_HEADER_BYTES:], code, e, ns)
    if code in (1, 5, 6) and not np.all(np.isfinite(traces)):
        raise FieldFormatError(f"{path}: binary header field 'data sample format code' (bytes 3225-3226) = {code} "
                               f"({name}), but the samples decode to NaN or infinite values: not that format")

    keys = dict(_ACGPR_RE.findall(text.upper()))
    dt_us, dt_source = _sample_interval_us(path, raw, e, h, rev)
    dt = dt_us * 1e-6
    if "DT_S" in keys and abs(float(keys["DT_S"]) - dt) <= 1e-6 * dt:  # our own file: the exact value
        dt = float(keys["DT_S"])
    spacing, spacing_unit, spacing_source = _spacing(raw, e, h, keys)
    freq, freq_source = _frequency(text, keys)
    time_zero, tz_source = _time_zero(raw, e, rev, keys, dt)

    meta = {
        "text_encoding": encoding,
        "text_header": _lines(text),
        "extended_text_headers": [_lines(t) for t in ext_text],
        "byte_order": "big-endian" if e == ">" else "little-endian",
        "binary_header": h,
        "revision": f"{rev}.{h['revision_minor']}",
        "sample_format": name,
        "n_traces": n_traces,
        "samples_per_trace": ns,
        "first_trace_offset": first,
        "sample_interval_us": dt_us,
        "sample_interval_source": dt_source,
        "trace_sequence_first_last": [int(v) for v in _column(raw, 0, "i4", e)[[0, -1]]],
        "coordinate_scalar": int(_column(raw[:1], 70, "i2", e)[0]),
        "coordinate_units": int(_column(raw[:1], 88, "i2", e)[0]),
        "spacing_source": spacing_source,
        "frequency_source": freq_source,
        "time_zero_source": tz_source,
    }
    return FieldBScan(traces=traces, dt=dt, trace_spacing=spacing, spacing_unit=spacing_unit, frequency=freq,
                      time_zero=time_zero, format="segy", path=str(path), channel=0, metadata=jsonable(meta))


def _sample_format_code(path: Path, h: dict) -> int:
    """The binary header's data sample format code; a FieldFormatError unless this reader reads it."""
    code = h["format_code"]
    if code not in SAMPLE_FORMATS:
        known = ", ".join(f"{k} {v[0]}" for k, v in SAMPLE_FORMATS.items())
        what = "fixed point with gain, an obsolete format this reader does not read" if code == 4 else \
            "not a SEG-Y sample format"
        raise FieldFormatError(f"{path}: binary header field 'data sample format code' (bytes 3225-3226) = {code}: "
                               f"{what} (known: {known})")
    return code


def _extended_text_headers(path: Path, h: dict, rev: int) -> tuple[int, list[str]]:
    """(byte offset just past the extended textual headers, their decoded texts): a fixed
    number of them, or (count -1) as many as end with an ((SEG: EndText)) stanza."""
    first = FILE_HEADER_BYTES
    ext_text: list[str] = []
    n_ext = h["n_extended_text_headers"] if rev >= 1 else 0
    if n_ext > 0:
        first += TEXT_BYTES * n_ext
        ext_raw = read_head(path, first)[FILE_HEADER_BYTES:]
        ext_text = [_decode_text(ext_raw[k:k + TEXT_BYTES])[1] for k in range(0, len(ext_raw), TEXT_BYTES)]
    elif n_ext == -1:  # a variable number, ended by an ((SEG: EndText)) stanza
        while True:
            block = read_head(path, first + TEXT_BYTES)[first:]
            if len(block) < TEXT_BYTES:
                raise FieldFormatError(f"{path}: binary header field 'number of extended textual headers' "
                                       f"(bytes 3505-3506) = -1, but no ((SEG: EndText)) stanza ends them")
            first += TEXT_BYTES
            ext_text.append(_decode_text(block)[1])
            if "((SEG: ENDTEXT))" in ext_text[-1].upper():
                break
    return first, ext_text


def _trace_part(path: Path, h: dict, rev: int, first: int, size: int) -> tuple[int, int]:
    """(first, end) byte offsets of the traces: rev 2's first-trace offset where set, and the
    file's end less rev 2's trailer records."""
    if rev >= 2 and h.get("first_trace_offset"):
        first = int(h["first_trace_offset"])
        if not FILE_HEADER_BYTES <= first <= size:
            raise FieldFormatError(f"{path}: binary header field 'byte offset of first trace' (bytes 3521-3528) = "
                                   f"{nbytes(first)} lies outside the file ({nbytes(size)} bytes)")
    end = size - (TEXT_BYTES * h["n_trailer_records"] if rev >= 2 and h.get("n_trailer_records", 0) > 0 else 0)
    return first, end


def _samples_per_trace(path: Path, h: dict, rev: int, first: int, e: str) -> tuple[int, str, int]:
    """(samples per trace, the field it came from, the first trace header's own count or 0)."""
    ns = h["samples_per_trace"]
    ns_source = "binary header bytes 3221-3222"
    if rev >= 2 and h.get("ext_samples_per_trace", 0) > 0:
        ns, ns_source = h["ext_samples_per_trace"], "binary header bytes 3269-3272 (extended)"
    first_th = read_head(path, first + TRACE_HEADER_BYTES)[first:]
    ns_trace = struct.unpack_from(e + "H", first_th, 114)[0] if len(first_th) >= 116 else 0
    if ns == 0:
        ns, ns_source = ns_trace, "first trace header bytes 115-116"
    if ns == 0:
        raise FieldFormatError(f"{path}: binary header field 'samples per data trace' (bytes 3221-3222) and the first "
                               f"trace header's 'number of samples' (bytes 115-116) are both 0")
    return ns, ns_source, ns_trace


def _trace_count(path: Path, h: dict, rev: int, ns: int, ns_source: str, ns_trace: int, code: int, first: int,
                 end: int) -> tuple[int, int]:
    """(number of traces, bytes per trace incl. its header) of the bytes first..end; a
    FieldFormatError where they are not a whole number of traces or contradict rev 2's count."""
    name, _, bps = SAMPLE_FORMATS[code]
    trace_bytes = TRACE_HEADER_BYTES + ns * bps
    data_bytes = end - first
    n_traces, rest = divmod(data_bytes, trace_bytes)
    promise = (f"binary header field 'samples per data trace' = {ns} ({ns_source}) and sample format code {code} "
               f"({name}, {bps} bytes) give traces of {nbytes(trace_bytes)} bytes")
    if rest or n_traces == 0:
        if ns_trace and ns_trace != ns:
            raise FieldFormatError(f"{path}: trace header field 'number of samples in this trace' (bytes 115-116) of "
                                   f"trace 1 = {ns_trace} contradicts {promise.split(' and ')[0]}; traces of different "
                                   f"lengths are not read")
        raise FieldFormatError(f"{path}: {promise}, but the trace part (from byte {nbytes(first)}) holds "
                               f"{nbytes(data_bytes)} bytes, not a whole number of traces ({n_traces} whole, "
                               f"{nbytes(rest)} bytes over): the file is truncated or its header is wrong")
    if rev >= 2 and h.get("n_traces_in_file") and h["n_traces_in_file"] != n_traces:
        raise FieldFormatError(f"{path}: binary header field 'number of traces in this file' (bytes 3513-3520) = "
                               f"{h['n_traces_in_file']}, but the file holds {n_traces} traces of "
                               f"{nbytes(trace_bytes)} bytes")
    return n_traces, trace_bytes


def _check_trace_lengths(path: Path, raw: np.ndarray, e: str, ns: int, ns_source: str) -> None:
    """A FieldFormatError naming the first trace whose own sample count (non-zero) is not ``ns``."""
    ns_col = _column(raw, 114, "u2", e)
    bad = np.flatnonzero((ns_col != 0) & (ns_col != ns))
    if bad.size:
        k = int(bad[0])
        raise FieldFormatError(f"{path}: trace header field 'number of samples in this trace' (bytes 115-116) of trace "
                               f"{k + 1} = {int(ns_col[k])}, but {ns_source} says {ns}; traces of different lengths "
                               f"are not read")


def _sample_interval_us(path: Path, raw: np.ndarray, e: str, h: dict, rev: int) -> tuple[float, str]:
    """(sample interval in us, the field it came from): rev 2's extended interval, else the
    binary header's, else the first trace header's."""
    dt_us, dt_source = 0.0, ""
    if rev >= 2 and h.get("ext_sample_interval_us", 0) > 0 and np.isfinite(h["ext_sample_interval_us"]):
        dt_us, dt_source = float(h["ext_sample_interval_us"]), "binary header bytes 3273-3280 (extended, us)"
    elif h["sample_interval_us"] > 0:
        dt_us, dt_source = float(h["sample_interval_us"]), "binary header bytes 3217-3218 (us)"
    else:
        dt_tr = int(_column(raw[:1], 116, "u2", e)[0])
        if dt_tr > 0:
            dt_us, dt_source = float(dt_tr), "first trace header bytes 117-118 (us)"
    if dt_us <= 0:
        raise FieldFormatError(f"{path}: binary header field 'sample interval' (bytes 3217-3218) and the first trace "
                               f"header's (bytes 117-118) are both 0: the sample interval is unknown")
    return dt_us, dt_source


def _frequency(text: str, keys: dict) -> tuple[float | None, str]:
    """(antenna frequency in Hz or None, where it came from): ACGPR FREQUENCY_HZ, else the
    first textual-header line naming an ANTENNA with a frequency."""
    if "FREQUENCY_HZ" in keys:
        return float(keys["FREQUENCY_HZ"]), "textual header ACGPR FREQUENCY_HZ"
    for line in _lines(text):
        if "ANTENNA" in line.upper() and frequency_from_text(line):
            return frequency_from_text(line), f"textual header line '{line.strip()}'"
    return None, "none in the SEG-Y headers"


def _time_zero(raw: np.ndarray, e: str, rev: int, keys: dict, dt: float) -> tuple[float, str]:
    """(time zero in samples, where it came from): ACGPR TIME_ZERO_SAMPLES, else minus the
    first trace's delay recording time (ms, times its time scalar from rev 1) over ``dt`` (s)."""
    if "TIME_ZERO_SAMPLES" in keys:
        return float(keys["TIME_ZERO_SAMPLES"]), "textual header ACGPR TIME_ZERO_SAMPLES"
    delay = int(_column(raw[:1], 108, "i2", e)[0])
    scalar = int(_column(raw[:1], 214, "i2", e)[0]) if rev >= 1 else 0
    scale = 1.0 if scalar == 0 else (float(scalar) if scalar > 0 else 1.0 / -scalar)
    time_zero = -delay * scale * 1e-3 / dt if delay else 0.0
    tz_source = "trace header delay recording time (bytes 109-110)" if delay else "none (delay recording time 0)"
    return time_zero, tz_source


def _lines(text: str) -> list[str]:
    """A textual header as its 80-character lines, right-stripped, trailing empty lines dropped."""
    lines = [text[k:k + 80].replace("\0", " ").rstrip() for k in range(0, len(text), 80)]
    while lines and not lines[-1]:
        lines.pop()
    return lines


def _spacing(raw: np.ndarray, e: str, h: dict, keys: dict) -> tuple[float | None, str | None, str]:
    if "TRACE_SPACING_M" in keys:
        return float(keys["TRACE_SPACING_M"]), "m", "textual header ACGPR TRACE_SPACING_M"
    if raw.shape[0] < 2:
        return None, None, "one trace: no spacing"
    units = int(_column(raw[:1], 88, "i2", e)[0])
    if units in (2, 3, 4):
        return None, None, f"trace coordinates are geographic (coordinate units = {units}): no spacing in metres"
    scalar = _column(raw, 70, "i2", e).astype(np.float64)
    scale = np.where(scalar > 0, scalar, np.where(scalar < 0, 1.0 / np.where(scalar < 0, -scalar, 1.0), 1.0))
    unit, factor = _MEASUREMENT.get(h["measurement_system"], ("m", 1.0))
    for label, ox, oy in (("group", 80, 84), ("source", 72, 76), ("CDP", 180, 184)):
        x = _column(raw, ox, "i4", e) * scale
        y = _column(raw, oy, "i4", e) * scale
        d = np.hypot(np.diff(x), np.diff(y))
        if np.any(d > 0):
            assumed = "" if h["measurement_system"] in _MEASUREMENT else ", measurement system not set: metres assumed"
            return float(np.median(d)) * factor, unit, f"median distance between {label} coordinates{assumed}"
    return None, None, "trace coordinates all equal: no spacing"


# --- writer ----------------------------------------------------------------------------------

def _text_header(lines: list[str]) -> bytes:
    body = [(f"C{k + 1:2d} " + s)[:80].ljust(80) for k, s in enumerate(lines[:40])]
    body += [f"C{k + 1:2d}".ljust(80) for k in range(len(body), 40)]
    return "".join(body).encode("cp037")


def write_segy(path: str | Path, traces: np.ndarray, dt: float, *, trace_spacing: float | None = None,
               frequency: float | None = None, time_zero: float = 0.0, sample_format: int = 5,
               text_lines: tuple[str, ...] | list[str] = ()) -> Path:
    """Write ``traces`` (n_traces, n_samples) as a big-endian SEG-Y rev 2.0 file, atomically.

    dt: sample interval in s (the 2-byte field holds it in whole us where it fits, the
    extended field exactly); trace_spacing (m): group/source/CDP x = k * spacing with
    coordinate scalar -1000 (mm); frequency (Hz) and time_zero (samples) go into the
    textual header as ``ACGPR KEY=VALUE`` lines, together with ``text_lines`` (ASCII,
    up to 80 characters each). sample_format: 5 IEEE float32 (default), 1 IBM float,
    2 int32, 3 int16 or 8 int8 (integers: the values rounded; out of range is an error).
    """
    t = np.asarray(traces)
    if t.ndim != 2 or t.shape[0] < 1 or t.shape[1] < 1:
        raise ValueError(f"traces must be (n_traces, n_samples), got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("traces hold NaN or infinite values; SEG-Y cannot store them")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive sample interval in s, got {dt}")
    n, ns = t.shape
    data = _encode_samples(t, sample_format)
    dt_us = float(dt) * 1e6
    dt_field = int(round(dt_us)) if 1 <= round(dt_us) <= 65535 else 0
    lines = _writer_text_lines(n, ns, dt, time_zero, frequency, trace_spacing, text_lines)
    binary = _writer_binary_header(n, ns, dt_us, dt_field, sample_format)
    rows = _writer_traces(data, dt_field, trace_spacing)
    return atomic_write_bytes(path, _text_header(lines) + binary + rows.tobytes())


#: the writer's sample format code -> numpy type ("ibm": IBM float words)
_WRITER_KINDS = {1: "ibm", 2: ">i4", 3: ">i2", 5: ">f4", 8: "i1"}


def _encode_samples(t: np.ndarray, sample_format: int) -> np.ndarray:
    """``t`` (n_traces, n_samples) as big-endian samples of ``sample_format`` (integers
    rounded; a ValueError for an unwritable format or values out of the integer range)."""
    kinds = _WRITER_KINDS
    if sample_format not in kinds:
        raise ValueError(f"sample_format must be one of {sorted(kinds)} (1 IBM, 2 int32, 3 int16, 5 IEEE, 8 int8)")
    if sample_format == 1:
        return float_to_ibm(t).astype(">u4")
    if sample_format == 5:
        return t.astype(">f4")
    info = np.iinfo(np.dtype(kinds[sample_format]))
    r = np.rint(t.astype(np.float64))
    if r.min() < info.min or r.max() > info.max:
        raise ValueError(f"values {r.min():g}..{r.max():g} do not fit sample format {sample_format} "
                         f"({info.min}..{info.max})")
    return r.astype(kinds[sample_format])


def _writer_text_lines(n: int, ns: int, dt: float, time_zero: float, frequency: float | None,
                       trace_spacing: float | None, text_lines) -> list[str]:
    """The 40 lines of the textual header: a description, the ACGPR KEY=VALUE lines, the
    caller's ``text_lines`` (ASCII), padding, and rev 2's two closing lines."""
    lines = ["SEG-Y REV 2.0 WRITTEN BY ACGPR (GROUND-PENETRATING RADAR B-SCAN)",
             f"{n} TRACES OF {ns} SAMPLES, SAMPLE INTERVAL {float(dt):.9g} S",
             f"ACGPR DT_S={float(dt)!r}", f"ACGPR TIME_ZERO_SAMPLES={float(time_zero)!r}"]
    if frequency is not None:
        lines.append(f"ACGPR FREQUENCY_HZ={float(frequency)!r}")
    if trace_spacing is not None:
        lines.append(f"ACGPR TRACE_SPACING_M={float(trace_spacing)!r}")
    lines += [str(s).encode("ascii", "replace").decode("ascii") for s in text_lines]
    return lines[:38] + [""] * (38 - len(lines[:38])) + ["SEG-Y_REV2.0", "END TEXTUAL HEADER"]


def _writer_binary_header(n: int, ns: int, dt_us: float, dt_field: int, sample_format: int) -> bytes:
    """The 400-byte big-endian rev 2.0 binary file header of ``n`` traces of ``ns`` samples."""
    b = bytearray(BINARY_BYTES)
    struct.pack_into(">iii", b, 0, 1, 1, 1)
    struct.pack_into(">hhHHHHhhh", b, 12, 1, 0, dt_field, dt_field, ns if ns <= 65535 else 0,
                     ns if ns <= 65535 else 0, sample_format, 1, 1)
    struct.pack_into(">h", b, 54, 1)                      # measurement system: metres
    struct.pack_into(">i", b, 68, ns)
    struct.pack_into(">d", b, 72, dt_us)
    struct.pack_into(">d", b, 80, dt_us)
    struct.pack_into(">i", b, 88, ns)
    struct.pack_into(">I", b, 96, _BYTE_ORDER_CONSTANT)
    struct.pack_into(">BBhh", b, 300, 2, 0, 1, 0)
    struct.pack_into(">QQ", b, 312, n, FILE_HEADER_BYTES)
    return bytes(b)


def _writer_traces(data: np.ndarray, dt_field: int, trace_spacing: float | None) -> np.ndarray:
    """uint8 (n_traces, 240 + bytes of a trace's samples): each trace header and its samples
    (``data``: the encoded samples, (n_traces, n_samples)); positions in mm where spaced."""
    n, ns = data.shape
    bps = data.dtype.itemsize
    rows = np.zeros((n, TRACE_HEADER_BYTES + ns * bps), dtype=np.uint8)
    idx = np.arange(1, n + 1, dtype=np.int64)

    def put(off: int, fmt: str, values) -> None:
        dtype = np.dtype(fmt)
        rows[:, off:off + dtype.itemsize].view(dtype)[:, 0] = values

    put(0, ">i4", idx)
    put(4, ">i4", idx)
    put(8, ">i4", 1)
    put(12, ">i4", idx)
    put(20, ">i4", idx)
    put(28, ">i2", 1)
    if trace_spacing is not None:
        x = np.rint((idx - 1) * float(trace_spacing) * 1000.0)
        if np.abs(x).max() >= 2 ** 31:
            raise ValueError("trace positions in mm do not fit SEG-Y's 32-bit coordinates")
        put(70, ">i2", -1000)
        put(72, ">i4", x.astype(np.int64))
        put(80, ">i4", x.astype(np.int64))
        put(180, ">i4", x.astype(np.int64))
        put(88, ">i2", 1)
    put(114, ">u2", ns if ns <= 65535 else 0)
    put(116, ">u2", dt_field)
    rows[:, TRACE_HEADER_BYTES:] = data.reshape(n, ns).view(np.uint8).reshape(n, ns * bps)
    return rows


def write_field_segy(path: str | Path, bscan: FieldBScan, sample_format: int = 5) -> Path:
    """:func:`write_segy` of a :class:`FieldBScan` (its dt, spacing, frequency, time zero;
    its source format and file named in the textual header)."""
    return write_segy(path, bscan.traces, bscan.dt, trace_spacing=bscan.trace_spacing, frequency=bscan.frequency,
                      time_zero=bscan.time_zero, sample_format=sample_format,
                      text_lines=(f"SOURCE: {bscan.format.upper()} FILE {Path(bscan.path).name}",
                                  f"CHANNEL {bscan.channel}"))
