"""Readers of field GPR files in the vendors' formats, beside the B-scan loaders of
:mod:`pipelines.readers.bscan`:

- GSSI ``.DZT`` (:mod:`.dzt`): 8/16/32-bit samples, one or more channels, extended headers;
- Sensors & Software pulseEKKO ``.DT1`` + ``.HD`` (:mod:`.pulseekko`);
- MALA ``.rd3`` / ``.rd7`` + ``.rad`` (:mod:`.mala`);
- SEG-Y rev 0/1/2 (:mod:`.segy`, which also writes it);
- acgpr's own .npz of a field B-scan (:mod:`.npz`, reader and writer).

:func:`read_field_file` is the entry point: it recognises the format by content (magic
bytes and header structure), using the extension only as a hint, and returns a
:class:`FieldBScan` (traces float32 (n_traces, n_samples), dt in s, trace spacing in m,
antenna frequency in Hz, time zero in samples, the header fields as metadata). Every
problem with a file raises :class:`FieldFormatError` (an ArtefactError: the CLI prints it
as one line) naming the file and the header field.
"""

from __future__ import annotations

import dataclasses
import struct
from pathlib import Path

from .base import FieldBScan, FieldFormatError, file_size, read_head
from .dzt import read_dzt, sniff_dzt
from .mala import find_mala_data, find_rad, read_mala
from .npz import read_field_npz, write_field_npz
from .pulseekko import read_dt1, sniff_dt1
from .segy import read_segy, sniff_segy, write_field_segy, write_segy

__all__ = ["read_field_file", "detect_format", "FieldBScan", "FieldFormatError", "FORMAT_NAMES", "FIELD_SUFFIXES",
           "read_dzt", "read_dt1", "read_mala", "read_segy", "write_segy", "write_field_segy", "read_field_npz",
           "write_field_npz"]

FORMAT_NAMES = {"dzt": "GSSI DZT", "dt1": "pulseEKKO DT1", "rd3": "MALA rd3", "rd7": "MALA rd7", "segy": "SEG-Y",
                "npz": "acgpr field .npz"}
_HINTS = {".dzt": "dzt", ".dt1": "dt1", ".rd3": "rd3", ".rd7": "rd7", ".sgy": "segy", ".segy": "segy", ".seg": "segy",
          ".npz": "npz"}
FIELD_SUFFIXES = tuple(_HINTS) + (".hd", ".rad")
_READERS = {"dzt": read_dzt, "dt1": read_dt1, "rd3": read_mala, "rd7": read_mala, "segy": read_segy,
            "npz": read_field_npz}
_SNIFFERS = (("segy", sniff_segy), ("dzt", sniff_dzt), ("dt1", sniff_dt1))
_SIGNATURES = ((b"\x89PNG\r\n\x1a\n", "a PNG image"), (b"\xff\xd8\xff", "a JPEG image"), (b"GIF87a", "a GIF image"),
               (b"GIF89a", "a GIF image"), (b"II*\x00", "a TIFF image"), (b"MM\x00*", "a TIFF image"),
               (b"%PDF", "a PDF document"), (b"\x89HDF\r\n\x1a\n", "an HDF5 file (a gprMax output? `acgpr detect` "
                                                              "reads those)"),
               (b"\x1f\x8b", "a gzip archive"), (b"7z\xbc\xaf\x27\x1c", "a 7-zip archive"))
_KNOWN = ".DZT, .DT1 (+ .HD), .rd3/.rd7 (+ .rad), .sgy/.segy, acgpr .npz"


def _foreign(head: bytes, size: int) -> str | None:
    """What a file is when its first bytes are a well-known non-GPR signature, else None;
    "zip" for a zip archive (an .npz)."""
    if head.startswith(b"PK\x03\x04") or head.startswith(b"PK\x05\x06"):
        return "zip"
    for magic, what in _SIGNATURES:
        if head.startswith(magic):
            return what
    if head.startswith(b"BM") and len(head) >= 6 and struct.unpack_from("<I", head, 2)[0] == size:
        return "a BMP image"
    return None


def detect_format(path: str | Path) -> str:
    """The format of ``path`` as one of FORMAT_NAMES' keys, recognised by content: GSSI,
    pulseEKKO and SEG-Y headers by their structure, an .npz by its zip signature; MALA data
    (no signature) by its .rd3/.rd7 extension with a .rad beside it. Where the content is
    not recognised, the extension's format is returned (its reader then says what is
    wrong); raises FieldFormatError where the content is a known non-GPR type (an image,
    a PDF, ...) or neither content nor extension names a field format."""
    path = Path(path)
    suffix = path.suffix.lower()
    hint = _HINTS.get(suffix)
    if hint in ("rd3", "rd7") and find_rad(path) is not None:
        return hint
    size = file_size(path)
    head = read_head(path, 4096)
    foreign = _foreign(head, size)
    if foreign == "zip":
        return "npz"
    if foreign:
        said = f"the {FORMAT_NAMES[hint]} file its extension '{path.suffix}' says" if hint else "a field GPR file"
        raise FieldFormatError(f"{path}: the content (file signature) is {foreign}, not {said}; readable: {_KNOWN}")
    matches = [kind for kind, sniff in _SNIFFERS if sniff(head, size)]
    if hint in matches:
        return hint
    if matches:
        return matches[0]
    if hint:
        return hint
    raise FieldFormatError(f"{path}: not a recognised field GPR file: its content matches no GSSI DZT, pulseEKKO DT1 "
                           f"or SEG-Y header, and the extension '{path.suffix or '(none)'}' names none of {_KNOWN}")


def read_field_file(path: str | Path, channel: int = 0) -> FieldBScan:
    """Read one B-scan (channel ``channel``, 0-based; only GSSI files have more than one)
    from a field GPR file of any supported format (module doc).

    ``path`` may also name a companion header (.HD, .rad): the data file beside it is read.
    Where the extension names another format than the content, the content wins and
    ``metadata["extension_mismatch"]`` says so. Raises FieldFormatError (file missing,
    unreadable, unrecognised, truncated, self-contradicting, of an unknown sample format,
    without its companion header, or a channel it lacks).
    """
    p = Path(path)
    if not p.exists():
        raise FieldFormatError(f"{p}: no such file")
    if p.is_dir():
        raise FieldFormatError(f"{p}: is a directory, not a field GPR file ({_KNOWN})")
    if isinstance(channel, bool) or not isinstance(channel, int) or channel < 0:
        raise FieldFormatError(f"{p}: channel must be a whole number >= 0, got {channel!r}")
    suffix = p.suffix.lower()
    if suffix == ".hd":
        data = next((p.with_suffix(s) for s in (".DT1", ".dt1") if p.with_suffix(s).is_file()), None)
        if data is None:
            raise FieldFormatError(f"{p}: a pulseEKKO header; its data file {p.stem}.DT1 is missing beside it")
        p, suffix = data, data.suffix.lower()
    elif suffix == ".rad":
        data = find_mala_data(p)
        if data is None:
            raise FieldFormatError(f"{p}: a MALA header; its data file {p.stem}.rd3 or {p.stem}.rd7 is missing "
                                   f"beside it")
        p, suffix = data, data.suffix.lower()
    kind = detect_format(p)
    bscan = _READERS[kind](p, channel=channel)
    hint = _HINTS.get(suffix)
    if hint and hint != kind and not (kind == "npz" and hint == "npz"):
        note = (f"the extension '{p.suffix}' says {FORMAT_NAMES[hint]}, the content is {FORMAT_NAMES[kind]}: read "
                f"by content")
        bscan = dataclasses.replace(bscan, metadata={**bscan.metadata, "extension_mismatch": note})
    return bscan
