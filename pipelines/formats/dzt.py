"""GSSI SIR / RADAN ``.DZT`` files, read from GSSI's published header description (the
"RADAN file format" appendix of the SIR-series manuals).

Layout, all little-endian:

- one 1,024-byte header per channel (``MINHEADSIZE``). Field offsets of the header used
  here: 0 rh_tag, 2 rh_data, 4 rh_nsamp (samples per scan), 6 rh_bits (8, 16 or 32),
  8 rh_zero, 10 rhf_sps (scans/s), 14 rhf_spm (scans/m), 18 rhf_mpm (m/mark),
  22 rhf_position (ns), 26 rhf_range (ns), 30 rh_npass, 32 rhb_cdt and 36 rhb_mdt (dates:
  bit fields sec/2:5 min:6 hour:5 day:5 month:4 year-1980:7, low bits first), 40 rh_rgain,
  42 rh_nrgain, 44 rh_text, 46 rh_ntext, 48 rh_proc, 50 rh_nproc, 52 rh_nchan, 54 rhf_epsr,
  58 rhf_top, 62 rhf_depth, 66 rh_coordX[2], 74 rhf_servo_level, 81 rh_accomp, 82 rh_sconfig,
  84 rh_spp, 86 rh_linenum, 88 rh_coordY[2], 96 rh_lineorder:4/rh_slicetype:4, 97 rh_dtype,
  98 rh_antname[14], 112 rh_pass0TX:4/rh_pass1TX:4, 113 rh_version:3/rh_system:5,
  114 rh_name[12], 126 rh_chksum; 128 on: a variable area (text, processing history).
- the data start at ``1024 * rh_data`` when rh_data < 1024 (a header longer than one block
  per channel: the "extended header"), else at ``1024 * rh_nchan``;
- then the scans, channels interleaved (scan 0 of channel 0, scan 0 of channel 1, ...),
  each rh_nsamp samples of rh_bits bits: 8- and 16-bit samples are unsigned with the zero
  at 0x80 / 0x8000 (removed here), 32-bit samples are signed.

Time: dt = rhf_range / rh_nsamp (ns). Spacing: 1 / rhf_spm metres (None when rhf_spm is 0,
a time-triggered survey). Frequency: from rh_antname ("400MHz", or a GSSI model number).
Time zero: the header has no time-zero sample, so time_zero is 0 (rhf_position is kept in
the metadata). On many systems the first two samples of every scan are not radar data but
the system's scan header (a scan counter and the marks); they are kept as recorded, and
``metadata["scan_header_samples"]`` is 2 where sample 0 counts the scans.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from .base import (FieldBScan, FieldFormatError, file_size, frequency_from_text, jsonable, nbytes, parse_guard,
                   read_head)

__all__ = ["read_dzt", "sniff_dzt", "parse_dzt_header", "HEADER_BLOCK"]

HEADER_BLOCK = 1024
_DTYPES = {8: np.dtype("u1"), 16: np.dtype("<u2"), 32: np.dtype("<i4")}
_ZERO = {8: 128.0, 16: 32768.0, 32: 0.0}

# (name, byte offset, struct format) of the fixed part of a channel header
_FIELDS = (
    ("rh_tag", 0, "H"), ("rh_data", 2, "H"), ("rh_nsamp", 4, "H"), ("rh_bits", 6, "H"), ("rh_zero", 8, "h"),
    ("rhf_sps", 10, "f"), ("rhf_spm", 14, "f"), ("rhf_mpm", 18, "f"), ("rhf_position", 22, "f"),
    ("rhf_range", 26, "f"), ("rh_npass", 30, "H"), ("rh_rgain", 40, "H"), ("rh_nrgain", 42, "H"),
    ("rh_text", 44, "H"), ("rh_ntext", 46, "H"), ("rh_proc", 48, "H"), ("rh_nproc", 50, "H"),
    ("rh_nchan", 52, "H"), ("rhf_epsr", 54, "f"), ("rhf_top", 58, "f"), ("rhf_depth", 62, "f"),
    ("rhf_servo_level", 74, "f"), ("rh_accomp", 81, "B"), ("rh_sconfig", 82, "h"), ("rh_spp", 84, "h"),
    ("rh_linenum", 86, "h"), ("rh_chksum", 126, "H"),
)
# control units (rh_system)
_SYSTEMS = {2: "SIR 2000", 3: "SIR 3000", 4: "TerraVision", 6: "SIR 20", 7: "StructureScan Mini", 8: "SIR 4000",
            9: "SIR 30", 12: "UtilityScan DF"}
# GSSI antenna model numbers that do not spell out their frequency (MHz)
_ANTENNA_MODELS = {"3101": 900.0, "3102": 500.0, "5103": 400.0, "5106": 200.0, "3207": 100.0, "62000": 2000.0,
                   "42000": 2000.0}


def _cstr(b: bytes) -> str:
    return b.split(b"\0", 1)[0].decode("latin-1").strip()


def _date(v: int) -> str | None:
    """rhb_cdt / rhb_mdt bit fields -> ISO 8601 text, None for an unset or impossible date."""
    sec, minute, hour = (v & 31) * 2, (v >> 5) & 63, (v >> 11) & 31
    day, month, year = (v >> 16) & 31, (v >> 21) & 15, 1980 + ((v >> 25) & 127)
    if not (1 <= month <= 12 and 1 <= day <= 31 and hour < 24 and minute < 60 and sec < 60):
        return None
    return f"{year:04d}-{month:02d}-{day:02d}T{hour:02d}:{minute:02d}:{sec:02d}"


def parse_dzt_header(block: bytes) -> dict:
    """The fields of one 1,024-byte (or at least 128-byte) DZT channel header, by GSSI's
    names, as plain values (dates as ISO text, names as str)."""
    h: dict = {}
    for name, off, fmt in _FIELDS:
        (h[name],) = struct.unpack_from("<" + fmt, block, off)
    for name, off in (("rhb_cdt", 32), ("rhb_mdt", 36)):
        (v,) = struct.unpack_from("<I", block, off)
        h[name] = _date(v)
    h["rh_coordX"] = list(struct.unpack_from("<2f", block, 66))
    h["rh_coordY"] = list(struct.unpack_from("<2f", block, 88))
    h["rh_lineorder"], h["rh_slicetype"] = block[96] & 0x0F, block[96] >> 4
    h["rh_dtype"] = block[97]
    h["rh_antname"] = _cstr(block[98:112])
    h["rh_pass0TX"], h["rh_pass1TX"] = block[112] & 0x0F, block[112] >> 4
    h["rh_version"], h["rh_system"] = block[113] & 0x07, block[113] >> 3
    h["rh_name"] = _cstr(block[114:126])
    return h


def sniff_dzt(head: bytes, size: int) -> bool:
    """Whether ``head`` (the file's first bytes) looks like a DZT header: plausible sample
    count, bits, channels, range and rates. Says nothing about the data part (the reader
    checks it, with a precise error)."""
    if len(head) < 128:
        return False
    try:
        h = parse_dzt_header(head[:128])
    except struct.error:
        return False
    rates_ok = all(np.isfinite(h[k]) and 0 <= h[k] < 1e7 for k in ("rhf_sps", "rhf_spm", "rhf_mpm"))
    name_ok = all(c == 0 or 32 <= c < 127 for c in head[98:112])
    return (h["rh_bits"] in _DTYPES and 2 <= h["rh_nsamp"] and 1 <= h["rh_nchan"] <= 16 and h["rh_data"] >= 1
            and bool(np.isfinite(h["rhf_range"])) and 0 < h["rhf_range"] <= 1e6 and rates_ok and name_ok)


def _frequency(antname: str) -> tuple[float | None, str]:
    f = frequency_from_text(antname)
    if f is not None:
        return f, f"rh_antname '{antname}'"
    digits = "".join(ch for ch in antname if ch.isdigit())
    model = antname.strip().split()[0] if antname.strip() else ""
    for key in (model.rstrip("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz"), digits):
        if key in _ANTENNA_MODELS:
            return _ANTENNA_MODELS[key] * 1e6, f"GSSI antenna model {key} (rh_antname '{antname}')"
    if len(digits) == 5 and digits.startswith("5") and int(digits[1:]) > 0:  # 50270, 50400, 51600, ...
        return float(int(digits) - 50000) * 1e6, f"GSSI antenna model {digits} (rh_antname '{antname}')"
    return None, f"rh_antname '{antname}' names no frequency"


def read_dzt(path: str | Path, channel: int = 0) -> FieldBScan:
    """Read channel ``channel`` (0-based) of a GSSI .DZT file (module doc for the layout).

    Returns a :class:`FieldBScan`: traces float32 (n_scans, rh_nsamp) with the unsigned
    offset of 8/16-bit data removed; dt = rhf_range / rh_nsamp; trace_spacing 1 / rhf_spm m
    or None; frequency from the antenna name or None; time_zero 0.0. Raises
    FieldFormatError naming the file and the header field for a truncated or
    self-contradicting file, an unknown rh_bits, or a channel the file lacks.
    """
    path = Path(path)
    with parse_guard(path, "GSSI DZT"):
        return _read(path, channel)


def _read(path: Path, channel: int) -> FieldBScan:
    """Parse a DZT file (:func:`read_dzt`'s work, inside its parse guard)."""
    size = file_size(path)
    head = read_head(path, HEADER_BLOCK)
    if size < HEADER_BLOCK:
        raise FieldFormatError(f"{path}: the file holds {nbytes(size)} bytes, fewer than the "
                               f"{nbytes(HEADER_BLOCK)}-byte DZT header: it is truncated")
    h0 = parse_dzt_header(head)
    nsamp, bits, nchan = h0["rh_nsamp"], h0["rh_bits"], h0["rh_nchan"]
    offset = _data_offset(path, h0, channel, size)
    h = _channel_header(path, h0, channel)
    rng = float(h["rhf_range"])
    if not (np.isfinite(rng) and rng > 0):
        raise FieldFormatError(f"{path}: header field rhf_range = {rng} ns is not a time window: the sample interval "
                               f"is unknown")
    sel = _channel_samples(path, h0, channel, offset, size)
    n_scans = sel.shape[0]
    traces = np.empty((n_scans, nsamp), dtype=np.float32)
    if _ZERO[bits]:
        np.subtract(sel, np.float32(_ZERO[bits]), out=traces)
    else:
        np.copyto(traces, sel, casting="unsafe")

    counter = sel[:, 0].astype(np.int64)
    scan_header = 2 if n_scans >= 3 and nsamp > 2 and bool(np.all(np.diff(counter) % (1 << bits) == 1)) else 0

    spm = float(h["rhf_spm"])
    spacing = 1.0 / spm if np.isfinite(spm) and spm > 0 else None
    freq, freq_source = _frequency(h["rh_antname"])

    meta = dict(h)
    meta.update({
        "rh_system_name": _SYSTEMS.get(h["rh_system"]),
        "data_offset": offset,
        "extended_header_bytes": offset - HEADER_BLOCK * nchan,
        "n_channels": nchan,
        "antenna_names": _antenna_names(path, h0),
        "n_scans": n_scans,
        "sample_bits": bits,
        "binary_offset_removed": _ZERO[bits],
        "scan_header_samples": scan_header,
        "frequency_source": freq_source,
        "spacing_source": "1 / rhf_spm" if spacing else "rhf_spm = 0: no distance per scan (time-triggered survey)",
        "time_zero_source": "none in the DZT header (rhf_position is kept as recorded)",
        "text": _area(head, h0["rh_text"], h0["rh_ntext"]).decode("latin-1").strip("\0 ").strip(),
        "processing_history_hex": _area(head, h0["rh_proc"], h0["rh_nproc"]).hex(),
    })
    return FieldBScan(traces=traces, dt=(rng / nsamp) * 1e-9, trace_spacing=spacing,
                      spacing_unit="m" if spacing else None, frequency=freq, time_zero=0.0, format="dzt",
                      path=str(path), channel=channel, metadata=jsonable(meta))


def _data_offset(path: Path, h0: dict, channel: int, size: int) -> int:
    """The byte offset of the scans, after checking the first header's sample format, sizes,
    channel count (``channel`` must be one of them) and rh_data against the file's ``size``."""
    nsamp, bits, nchan, rh_data = h0["rh_nsamp"], h0["rh_bits"], h0["rh_nchan"], h0["rh_data"]
    if bits not in _DTYPES:
        raise FieldFormatError(f"{path}: header field rh_bits = {bits} is not a DZT sample format "
                               f"(8-bit or 16-bit unsigned, or 32-bit signed samples)")
    if nsamp < 1:
        raise FieldFormatError(f"{path}: header field rh_nsamp = {nsamp}: a scan has no samples")
    if nchan < 1:
        raise FieldFormatError(f"{path}: header field rh_nchan = {nchan}: the file has no channels")
    if not 0 <= channel < nchan:
        raise FieldFormatError(f"{path}: channel {channel} was asked for, but header field rh_nchan = {nchan} says "
                               f"the file holds channel{'s 0 to ' + str(nchan - 1) if nchan > 1 else ' 0 only'}")
    if rh_data < 1:
        raise FieldFormatError(f"{path}: header field rh_data = 0 gives no offset to the data")
    offset = HEADER_BLOCK * rh_data if rh_data < HEADER_BLOCK else HEADER_BLOCK * nchan
    if offset < HEADER_BLOCK * nchan:
        raise FieldFormatError(f"{path}: header field rh_data = {rh_data} puts the data at byte {nbytes(offset)}, "
                               f"inside the {nchan} channel headers (rh_nchan = {nchan}, "
                               f"{nbytes(HEADER_BLOCK)} bytes each)")
    if offset > size:
        raise FieldFormatError(f"{path}: header field rh_data = {rh_data} puts the data at byte {nbytes(offset)}, "
                               f"but the file holds only {nbytes(size)} bytes: it is truncated")
    return offset


def _channel_header(path: Path, h0: dict, channel: int) -> dict:
    """The channel's own header (one block per channel), or the first where that block is empty."""
    if channel == 0:
        return h0
    nsamp, bits = h0["rh_nsamp"], h0["rh_bits"]
    block = read_head(path, HEADER_BLOCK * (channel + 1))[HEADER_BLOCK * channel:]
    hc = parse_dzt_header(block)
    if not (hc["rh_nsamp"] or hc["rh_bits"]):
        return h0
    if (hc["rh_nsamp"], hc["rh_bits"]) != (nsamp, bits):
        raise FieldFormatError(f"{path}: channel {channel}'s header says rh_nsamp = {hc['rh_nsamp']}, "
                               f"rh_bits = {hc['rh_bits']}, channel 0's rh_nsamp = {nsamp}, rh_bits = {bits}: "
                               f"interleaved scans of different sizes are not a DZT layout")
    return hc


def _channel_samples(path: Path, h0: dict, channel: int, offset: int, size: int) -> np.ndarray:
    """The raw samples of ``channel``, (n_scans, rh_nsamp) in the file's dtype, de-interleaved
    from the scans that start at byte ``offset`` (a whole number of them, or a FieldFormatError)."""
    nsamp, bits, nchan, rh_data = h0["rh_nsamp"], h0["rh_bits"], h0["rh_nchan"], h0["rh_data"]
    dtype = _DTYPES[bits]
    scan_bytes = nsamp * dtype.itemsize * nchan
    data_bytes = size - offset
    n_scans, rest = divmod(data_bytes, scan_bytes)
    if rest or n_scans == 0:
        raise FieldFormatError(
            f"{path}: header fields rh_nsamp = {nsamp}, rh_bits = {bits} and rh_nchan = {nchan} give scans of "
            f"{nbytes(scan_bytes)} bytes, but the data part (from byte {nbytes(offset)}, rh_data = {rh_data}) holds "
            f"{nbytes(data_bytes)} bytes, not a whole number of scans ({n_scans} whole, {nbytes(rest)} bytes over): "
            f"the file is truncated or its header is wrong")
    raw = np.fromfile(path, dtype=dtype, count=n_scans * nchan * nsamp, offset=offset)
    if raw.size != n_scans * nchan * nsamp:
        raise FieldFormatError(f"{path}: the data part ended early ({nbytes(raw.size * dtype.itemsize)} of "
                               f"{nbytes(data_bytes)} bytes read)")
    return raw.reshape(n_scans, nchan, nsamp)[:, channel, :]


def _antenna_names(path: Path, h0: dict) -> list[str]:
    """rh_antname of every channel's header (the first from ``h0``, the others read from ``path``)."""
    return [parse_dzt_header(read_head(path, HEADER_BLOCK * (k + 1))[HEADER_BLOCK * k:])["rh_antname"]
            if k else h0["rh_antname"] for k in range(h0["rh_nchan"])]


def _area(head: bytes, offset: int, n: int) -> bytes:
    if not n or offset >= len(head):
        return b""
    return head[offset:offset + n]
