"""Field-format readers (pipelines.formats) and `acgpr convert`: the two real survey lines in
../shared/datasets/field, synthetic files of every format written here by small independent
helpers (struct, not the library's writers), round trips through the writers, one test per
kind of bad input, and the CLI through its console entry point."""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest

from pipelines.artefacts import ArtefactError
from pipelines.formats import (FieldBScan, FieldFormatError, detect_format, read_dt1, read_dzt,
                               read_field_file, read_field_npz, read_segy, write_field_npz, write_segy)
from pipelines.formats.segy import float_to_ibm, ibm_to_float32

FIELD = Path(__file__).resolve().parents[2] / "shared" / "datasets" / "field"
REAL_DZT = FIELD / "gssi" / "FILE____032.DZT"
REAL_DT1 = FIELD / "sensors-software" / "XLINE00.DT1"
ACGPR = shutil.which("acgpr")
RNG = np.random.default_rng(14)


# --- independent writers of each format (from the vendors' descriptions) ---------------------

def dzt_header(nsamp, bits, nchan, rh_data=1024, range_ns=20.0, sps=64.0, spm=40.0, antname="1600MHz",
               position=0.0) -> bytearray:
    h = bytearray(1024)
    struct.pack_into("<HHHHH", h, 0, 0x00FF, rh_data, nsamp, bits, {8: 0x80, 16: 0x8000, 32: 0}[bits])
    struct.pack_into("<fffff", h, 10, sps, spm, 1.0, position, range_ns)
    struct.pack_into("<I", h, 32, (1 << 25 | 3 << 21 | 14 << 16 | 9 << 11 | 30 << 5 | 5))  # 1981-03-14 09:30:10
    struct.pack_into("<H", h, 52, nchan)
    struct.pack_into("<f", h, 54, 9.0)
    h[98:98 + len(antname)] = antname.encode()
    h[113] = (8 << 3) | 1                        # SIR 4000, no GPS
    h[114:122] = b"SYNTH001"
    return h


def write_dzt(path: Path, raw: np.ndarray, bits: int, rh_data=1024, extra_blocks=0, antnames=None, **kw) -> Path:
    """raw: unsigned (8/16) or signed (32) samples, shape (n_scans, nchan, nsamp)."""
    n, nchan, nsamp = raw.shape
    antnames = antnames or ["1600MHz"] * nchan
    blob = b"".join(bytes(dzt_header(nsamp, bits, nchan, rh_data, antname=antnames[c], **kw)) for c in range(nchan))
    blob += bytes(RNG.integers(0, 256, 1024 * extra_blocks, dtype=np.uint8))
    dtype = {8: "u1", 16: "<u2", 32: "<i4"}[bits]
    path.write_bytes(blob + raw.astype(dtype).tobytes())
    return path


def write_dt1(path: Path, data: np.ndarray, step=0.05, unit="m", freq=250.0, window=50.0, tz=12.5, hd=True,
              n_traces_hd=None, npts_hd=None, pts_field=None) -> Path:
    n, npts = data.shape
    bpp = data.dtype.itemsize
    out = bytearray()
    for k in range(n):
        w = [0.0] * 25
        w[0], w[1], w[2], w[5], w[7], w[23] = k + 1, k * step, pts_field or npts, bpp, 4, 3600.0 + k
        out += struct.pack("<25f", *w) + b"\0" * 28 + data[k].astype("<" + data.dtype.str[1:]).tobytes()
    path.write_bytes(bytes(out))
    if hd:
        lines = ["1234", "Synthetic pulseEKKO line", "2026-01-02",
                 f"NUMBER OF TRACES   = {n_traces_hd or n}", f"NUMBER OF PTS/TRC  = {npts_hd or npts}",
                 f"TIMEZERO AT POINT  = {tz}", f"TOTAL TIME WINDOW  = {window}", f"STEP SIZE USED     = {step}",
                 f"POSITION UNITS     = {unit}", f"NOMINAL FREQUENCY  = {freq}", "ANTENNA SEPARATION = 0.38"]
        path.with_suffix(".HD").write_bytes("\r\n".join(lines).encode() + b"\r\n")
    return path


def write_redefined_dt1(path: Path, data: np.ndarray, elevation: np.ndarray, channel: int, latitude: float,
                        window=20.0) -> Path:
    """A DT1 + HD as Conquest-era units write them: the .HD redefines trace-header words 3
    (elevation, a float: word 3 no longer holds the number of points), 6 (a 32-bit integer
    channel: word 6 no longer holds the bytes per point) and 9-10 (an 8-byte latitude)."""
    n, npts = data.shape
    out = bytearray()
    for k in range(n):
        head = bytearray(struct.pack("<25f", *([0.0] * 25)) + b"\0" * 28)
        struct.pack_into("<ff", head, 0, k + 1, 0.1 * k)          # words 1-2: trace number, position
        struct.pack_into("<f", head, 8, float(elevation[k]))       # word 3: elevation (redefined)
        struct.pack_into("<i", head, 20, channel)                  # word 6: channel, int32 (redefined)
        struct.pack_into("<d", head, 32, latitude + 1e-6 * k)      # words 9-10: latitude, double (redefined)
        out += head + data[k].astype("<" + data.dtype.str[1:]).tobytes()
    path.write_bytes(bytes(out))
    lines = ["1234", "Data Collected with Conquest (synthetic)", "2026-03-04",
             f"NUMBER OF TRACES   = {n}", f"NUMBER OF PTS/TRC  = {npts}", "TIMEZERO AT POINT  = 4",
             f"TOTAL TIME WINDOW  = {window}", "STEP SIZE USED     = 0.1", "POSITION UNITS     = m",
             "NOMINAL FREQUENCY  = 1000", "TRACEHEADERDEF_3 = Elevation", "TRACEHEADERDEF_6 = Channel (int32)",
             "TRACEHEADERDEF_9 = GPS Latitude (double)"]
    path.with_suffix(".HD").write_bytes("\r\n".join(lines).encode() + b"\r\n")
    return path


def write_mala(path: Path, data: np.ndarray, fs_mhz=2000.0, dx=0.02, last=None, antennas="500 MHz shielded") -> Path:
    path.write_bytes(data.astype("<i2" if path.suffix == ".rd3" else "<i4").tobytes())
    n, ns = data.shape
    rad = {"SAMPLES": ns, "FREQUENCY": fs_mhz, "FREQUENCY STEPS": 20, "SIGNAL POSITION": 12.0,
           "DISTANCE INTERVAL": dx, "ANTENNAS": antennas, "TIMEWINDOW": ns / fs_mhz * 1e3, "STACKS": 16,
           "LAST TRACE": n if last is None else last}
    path.with_suffix(".rad").write_text("".join(f"{k}:{v}\r\n" for k, v in rad.items()))
    return path


def ibm_word(v: float) -> int:
    """IBM single-precision word of v, one value at a time (an independent encoder)."""
    if v == 0:
        return 0
    sign, a, e = (0x80000000 if v < 0 else 0), abs(v), 64
    while a >= 1:
        a, e = a / 16, e + 1
    while a < 1 / 16:
        a, e = a * 16, e - 1
    return sign | e << 24 | int(round(a * 2 ** 24))


def write_segy_by_hand(path: Path, values: np.ndarray, code: int, dt_us=4, scalar=-1000, step_mm=50,
                       ascii_text=False, e=">") -> Path:
    n, ns = values.shape
    text = "".join(f"C{k + 1:2d} SYNTHETIC SEG-Y LINE {k}".ljust(80) for k in range(40))
    out = bytearray(text.encode("ascii" if ascii_text else "cp037"))
    bh = bytearray(400)
    struct.pack_into(e + "hhHHHHh", bh, 12, 1, 0, dt_us, dt_us, ns, ns, code)
    struct.pack_into(e + "h", bh, 54, 1)
    bh[300:302] = b"\x01\x00"
    out += bh
    for k in range(n):
        th = bytearray(240)
        struct.pack_into(e + "ii", th, 0, k + 1, k + 1)
        struct.pack_into(e + "h", th, 70, scalar)
        struct.pack_into(e + "i", th, 80, k * step_mm)
        struct.pack_into(e + "HH", th, 114, ns, dt_us)
        out += th
        if code == 1:
            out += struct.pack(f"{e}{ns}I", *[ibm_word(float(v)) for v in values[k]])
        else:
            out += struct.pack(f"{e}{ns}f", *values[k])
    path.write_bytes(bytes(out))
    return path


def assert_names(exc: pytest.ExceptionInfo, path: Path, *needles: str) -> None:
    msg = str(exc.value)
    assert isinstance(exc.value, ArtefactError) and "\n" not in msg
    assert str(path) in msg or path.name in msg, msg
    for n in needles:
        assert n in msg, f"{n!r} not in {msg!r}"


# --- the real survey lines ----------------------------------------------------------------

@pytest.mark.skipif(not REAL_DZT.exists(), reason="no ../shared/datasets/field (a user's clone)")
def test_real_dzt_matches_its_readme_facts():
    b = read_field_file(REAL_DZT)
    assert b.format == "dzt" and b.traces.shape == (1040, 512) and b.traces.dtype == np.float32
    m = b.metadata
    assert m["rh_nchan"] == 1 and m["rh_nsamp"] == 512 and m["rh_bits"] == 16
    assert m["rhf_range"] == 48.0 and b.time_window == pytest.approx(48e-9)
    assert m["rhf_sps"] == 100.0 and m["rhf_spm"] == 50.0 and b.trace_spacing == pytest.approx(0.02)
    assert b.spacing_unit == "m" and b.frequency == 400e6 and m["rh_antname"] == "400MHz"
    assert m["data_offset"] == 1024 and m["rh_system_name"] == "SIR 3000" and m["scan_header_samples"] == 2
    assert abs(float(np.median(b.traces[:, 2:]))) < 50                # unsigned offset removed: centred on 0
    json.dumps(m, allow_nan=False)


@pytest.mark.skipif(not REAL_DT1.exists(), reason="no ../shared/datasets/field (a user's clone)")
def test_real_dt1_matches_its_readme_facts():
    b = read_field_file(REAL_DT1)
    assert b.format == "dt1" and b.traces.shape == (531, 1500)
    assert b.time_window == pytest.approx(1200e-9) and b.dt == pytest.approx(0.8e-9)
    assert b.frequency == 50e6 and b.time_zero == pytest.approx(3.18)
    assert b.spacing_unit == "ft" and b.trace_spacing == pytest.approx(2 * 0.3048)
    assert b.metadata["bytes_per_point"] == 2 and b.metadata["positions_first_last"] == [0.0, 1060.0]
    same = read_field_file(REAL_DT1.with_suffix(".HD"))       # the header names the pair too
    np.testing.assert_array_equal(same.traces, b.traces)


# --- synthetic files read back exactly ---------------------------------------------------------

@pytest.mark.parametrize("bits", [8, 16, 32])
def test_dzt_sample_formats_read_exactly(tmp_path, bits):
    hi = {8: 256, 16: 65536, 32: 2 ** 31}[bits]
    raw = RNG.integers(0 if bits < 32 else -hi, hi, size=(7, 1, 64), dtype=np.int64)
    if bits == 32:
        raw = RNG.integers(-2 ** 23, 2 ** 23, size=(7, 1, 64))   # exact in float32
    b = read_dzt(write_dzt(tmp_path / f"s{bits}.DZT", raw, bits))
    offset = {8: 128, 16: 32768, 32: 0}[bits]
    np.testing.assert_array_equal(b.traces, (raw[:, 0, :] - offset).astype(np.float32))
    assert b.dt == pytest.approx(20e-9 / 64) and b.trace_spacing == pytest.approx(1 / 40) and b.frequency == 1.6e9
    assert b.metadata["sample_bits"] == bits and b.metadata["rhb_cdt"] == "1981-03-14T09:30:10"
    assert b.metadata["rh_system_name"] == "SIR 4000"


def test_dzt_two_channels_are_deinterleaved(tmp_path):
    raw = RNG.integers(0, 65536, size=(9, 2, 32))
    p = write_dzt(tmp_path / "two.DZT", raw, 16, antnames=["400MHz", "2GHz"])
    for ch, freq in ((0, 400e6), (1, 2e9)):
        b = read_field_file(p, channel=ch)
        np.testing.assert_array_equal(b.traces, raw[:, ch, :] - 32768.0)
        assert b.channel == ch and b.frequency == freq and b.metadata["n_channels"] == 2
    with pytest.raises(FieldFormatError) as exc:
        read_field_file(p, channel=2)
    assert_names(exc, p, "rh_nchan = 2", "channel 2")


def test_dzt_extended_header_is_skipped(tmp_path):
    raw = RNG.integers(0, 256, size=(5, 1, 40))
    b = read_dzt(write_dzt(tmp_path / "ext.DZT", raw, 8, rh_data=3, extra_blocks=2))
    np.testing.assert_array_equal(b.traces, raw[:, 0, :] - 128.0)
    assert b.metadata["data_offset"] == 3072 and b.metadata["extended_header_bytes"] == 2048


@pytest.mark.parametrize("dtype", [np.int16, np.float32])
def test_dt1_with_hd_reads_exactly(tmp_path, dtype):
    data = RNG.integers(-30000, 30000, size=(6, 50)).astype(dtype)
    if dtype is np.float32:
        data = data / np.float32(7)
    b = read_dt1(write_dt1(tmp_path / "LINE1.DT1", data, step=0.5, unit="ft"))
    np.testing.assert_array_equal(b.traces, data.astype(np.float32))
    assert b.dt == pytest.approx(1e-9) and b.frequency == 250e6 and b.time_zero == 12.5
    assert b.trace_spacing == pytest.approx(0.1524) and b.spacing_unit == "ft" and b.metadata["date"] == "2026-01-02"


@pytest.mark.parametrize("dtype", [np.int16, np.float32])
def test_dt1_whose_hd_redefines_header_words_is_read_by_hd_and_file_size(tmp_path, dtype):
    data = RNG.integers(-3000, 3000, size=(4, 37)).astype(dtype)
    elevation = np.array([101.5, 101.25, 100.75, 100.5])
    p = write_redefined_dt1(tmp_path / "CONQ1.DT1", data, elevation, channel=7, latitude=45.123456789)
    b = read_field_file(p)
    np.testing.assert_array_equal(b.traces, data.astype(np.float32))
    m = b.metadata
    assert b.format == "dt1" and b.traces.shape == (4, 37) and b.dt == pytest.approx(20e-9 / 37)
    assert m["bytes_per_point"] == data.dtype.itemsize and "file size" in m["bytes_per_point_source"]
    assert m["trace_header_definitions"] == {"3": "Elevation", "6": "Channel (int32)", "9": "GPS Latitude (double)"}
    words = m["trace_header_words"]
    assert words["Elevation"] == [101.5, 100.5] and words["Channel (int32)"] == [7, 7]
    assert words["GPS Latitude (double)"] == pytest.approx([45.123456789, 45.123459789], abs=1e-12)
    assert m["trace_numbers_first_last"] == [1.0, 4.0]        # classic words keep their meaning
    json.dumps(m, allow_nan=False)


def test_dt1_redefined_but_inconsistent_in_size_is_refused_with_the_numbers(tmp_path):
    data = RNG.integers(-99, 99, size=(3, 20)).astype(np.int16)
    p = write_redefined_dt1(tmp_path / "CONQ2.DT1", data, np.zeros(3), channel=1, latitude=0.0)
    p.write_bytes(p.read_bytes()[:-6])                           # 498 bytes: 3 x 168 = 504 or 3 x 208 = 624
    with pytest.raises(FieldFormatError) as exc:
        read_field_file(p)
    assert_names(exc, p, "498 bytes", "166 per trace", "NUMBER OF TRACES = 3", "NUMBER OF PTS/TRC = 20", "504",
                 "624", "128 + 20 x 2 = 168", "TRACEHEADERDEF_6", "not a whole number")
    hd = p.with_suffix(".HD")
    hd.write_bytes(hd.read_bytes() + b"TRACEHEADERDEF_40 = Odometer\r\n")
    with pytest.raises(FieldFormatError) as exc:
        read_field_file(p)
    assert_names(exc, hd, "TRACEHEADERDEF_40", "words 1-32")


@pytest.mark.parametrize("suffix", [".rd3", ".rd7"])
def test_mala_with_rad_reads_exactly(tmp_path, suffix):
    hi = 30000 if suffix == ".rd3" else 2 ** 23
    data = RNG.integers(-hi, hi, size=(8, 24))
    p = write_mala(tmp_path / f"DAT_0001{suffix}", data)
    for path in (p, p.with_suffix(".rad")):
        b = read_field_file(path)
        np.testing.assert_array_equal(b.traces, data.astype(np.float32))
        assert b.format == suffix[1:] and b.dt == pytest.approx(0.5e-9) and b.trace_spacing == 0.02
        assert b.frequency == 500e6 and b.metadata["rad"]["SIGNAL POSITION"] == "12.0"


@pytest.mark.parametrize("code,ascii_text,e", [(1, False, ">"), (5, False, ">"), (5, True, ">"), (5, True, "<")])
def test_segy_ibm_and_ieee_read_exactly(tmp_path, code, ascii_text, e):
    values = (RNG.integers(-4096, 4096, size=(5, 30)) / 16.0).astype(np.float32)   # exact in IBM and IEEE
    values[0, :4] = [-118.625, 0.15625, 1.0, 0.0]
    p = write_segy_by_hand(tmp_path / "line.sgy", values, code, ascii_text=ascii_text, e=e)
    b = read_field_file(p)
    np.testing.assert_array_equal(b.traces, values)
    assert b.format == "segy" and b.dt == pytest.approx(4e-6) and b.trace_spacing == pytest.approx(0.05)
    assert b.metadata["text_encoding"] == ("ascii" if ascii_text else "ebcdic")
    assert b.metadata["byte_order"] == ("big-endian" if e == ">" else "little-endian")
    assert b.metadata["text_header"][0].startswith("C 1 SYNTHETIC SEG-Y LINE 0")


def test_ibm_conversions_agree_with_an_independent_encoder():
    assert ibm_word(-118.625) == 0xC276A000
    vals = np.array([-118.625, 0.15625, 1.0, -1.0, 0.0, 1e-5, 3.4e38, 2.0 ** -200], dtype=np.float64)
    words = float_to_ibm(vals)
    assert [int(w) for w in words[:5]] == [ibm_word(v) for v in vals[:5]]
    back = ibm_to_float32(words)
    np.testing.assert_allclose(back[:7], vals[:7].astype(np.float32), rtol=2 ** -20)
    assert back[7] == 0.0                                          # below IBM's range
    x = RNG.normal(0, 1e3, 5000)
    np.testing.assert_allclose(ibm_to_float32(float_to_ibm(x)), x, rtol=2 ** -20)


# --- round trips through the writers ---------------------------------------------------------

def _bscan(n=12, ns=80, **kw) -> FieldBScan:
    t = (RNG.integers(-2000, 2000, size=(n, ns)) / 8.0).astype(np.float32)
    args = dict(traces=t, dt=1.171875e-10, trace_spacing=0.025, spacing_unit="m", frequency=1.6e9, time_zero=7.25,
                format="dzt", path="x.DZT", channel=0, metadata={"rh_nsamp": ns, "rh_antname": "1600MHz"})
    args.update(kw)
    return FieldBScan(**args)


@pytest.mark.parametrize("code", [5, 1, 3])
def test_segy_round_trip(tmp_path, code):
    src = _bscan()
    traces = np.rint(src.traces) if code == 3 else src.traces
    p = write_segy(tmp_path / "rt.segy", traces, src.dt, trace_spacing=src.trace_spacing, frequency=src.frequency,
                   time_zero=src.time_zero, sample_format=code)
    b = read_segy(p)
    np.testing.assert_array_equal(b.traces, traces)
    assert b.dt == src.dt and b.trace_spacing == src.trace_spacing and b.frequency == src.frequency
    assert b.time_zero == src.time_zero and b.metadata["revision"] == "2.0"
    assert b.metadata["sample_interval_source"].startswith("binary header bytes 3273-3280")
    assert detect_format(p) == "segy"


def test_npz_round_trip(tmp_path):
    raw = RNG.integers(0, 65536, size=(6, 1, 48))
    src = read_dzt(write_dzt(tmp_path / "a.DZT", raw, 16))
    p = write_field_npz(tmp_path / "a.npz", src)
    with np.load(p, allow_pickle=False) as z:
        assert {"traces", "dt", "trace_spacing", "frequency", "time_zero", "format", "metadata"} <= set(z.files)
        assert json.loads(str(z["metadata"]))["rh_nsamp"] == 48
    back = read_field_file(p)
    np.testing.assert_array_equal(back.traces, src.traces)
    for f in ("dt", "trace_spacing", "spacing_unit", "frequency", "time_zero", "format", "channel", "metadata"):
        assert getattr(back, f) == getattr(src, f), f
    none = write_field_npz(tmp_path / "n.npz", _bscan(trace_spacing=None, spacing_unit=None, frequency=None))
    b = read_field_npz(none)
    assert b.trace_spacing is None and b.frequency is None and b.spacing_unit is None


# --- bad input: one clear error naming the file and the field -----------------------------------

def test_truncated_files(tmp_path):
    p = write_dzt(tmp_path / "cut.DZT", RNG.integers(0, 65536, size=(4, 1, 100)), 16)
    p.write_bytes(p.read_bytes()[:-37])
    with pytest.raises(FieldFormatError) as exc:
        read_field_file(p)
    assert_names(exc, p, "rh_nsamp = 100", "truncated")
    p.write_bytes(p.read_bytes()[:700])
    with pytest.raises(FieldFormatError) as exc:
        read_field_file(p)
    assert_names(exc, p, "1,024-byte DZT header")

    q = write_dt1(tmp_path / "cut.DT1", RNG.integers(-99, 99, size=(5, 20)).astype(np.int16))
    q.write_bytes(q.read_bytes()[:-200])
    with pytest.raises(FieldFormatError) as exc:
        read_field_file(q)
    assert_names(exc, q, "NUMBER OF TRACES = 5", "truncated")

    s = write_segy_by_hand(tmp_path / "cut.sgy", np.ones((3, 10), np.float32), 5)
    s.write_bytes(s.read_bytes()[:-5])
    with pytest.raises(FieldFormatError) as exc:
        read_field_file(s)
    assert_names(exc, s, "'samples per data trace' = 10", "truncated")


def test_headers_that_contradict_the_data_size(tmp_path):
    p = write_dzt(tmp_path / "lie.DZT", RNG.integers(0, 65536, size=(4, 1, 100)), 16)
    blob = bytearray(p.read_bytes())
    struct.pack_into("<H", blob, 4, 512)                                  # rh_nsamp 100 -> 512
    p.write_bytes(bytes(blob))
    with pytest.raises(FieldFormatError) as exc:
        read_field_file(p)
    assert_names(exc, p, "rh_nsamp = 512", "not a whole number of scans")

    q = write_dt1(tmp_path / "more.DT1", RNG.integers(-9, 9, size=(5, 20)).astype(np.int16), n_traces_hd=3)
    with pytest.raises(FieldFormatError) as exc:
        read_field_file(q)
    assert_names(exc, q, "NUMBER OF TRACES = 3", "contradicts")
    r = write_dt1(tmp_path / "pts.DT1", RNG.integers(-9, 9, size=(5, 20)).astype(np.int16), pts_field=24)
    with pytest.raises(FieldFormatError) as exc:
        read_field_file(r)
    assert_names(exc, r, "word 3", "NUMBER OF PTS/TRC says 20")

    m = write_mala(tmp_path / "DAT_0002.rd3", RNG.integers(-9, 9, size=(6, 16)), last=40)
    with pytest.raises(FieldFormatError) as exc:
        read_field_file(m)
    assert_names(exc, m, "LAST TRACE = 40", "truncated")

    s = write_segy_by_hand(tmp_path / "ns.sgy", np.ones((3, 10), np.float32), 5)
    blob = bytearray(s.read_bytes())
    struct.pack_into(">H", blob, 3600 + 2 * 280 + 114, 12)                 # trace 3 claims 12 samples
    s.write_bytes(bytes(blob))
    with pytest.raises(FieldFormatError) as exc:
        read_field_file(s)
    assert_names(exc, s, "bytes 115-116", "trace 3 = 12")


def test_unknown_sample_formats(tmp_path):
    p = write_dzt(tmp_path / "b12.DZT", RNG.integers(0, 255, size=(2, 1, 16)), 8)
    blob = bytearray(p.read_bytes())
    struct.pack_into("<H", blob, 6, 12)
    p.write_bytes(bytes(blob))
    with pytest.raises(FieldFormatError) as exc:
        read_field_file(p)
    assert_names(exc, p, "rh_bits = 12")

    s = write_segy_by_hand(tmp_path / "f99.sgy", np.ones((2, 8), np.float32), 5)
    blob = bytearray(s.read_bytes())
    struct.pack_into(">h", blob, 3224, 99)
    s.write_bytes(bytes(blob))
    with pytest.raises(FieldFormatError) as exc:
        read_field_file(s)
    assert_names(exc, s, "'data sample format code' (bytes 3225-3226) = 99")

    q = write_dt1(tmp_path / "b3.DT1", RNG.integers(-9, 9, size=(2, 12)).astype(np.int16))
    blob = bytearray(q.read_bytes())
    struct.pack_into("<f", blob, 20, 3.0)
    q.write_bytes(bytes(blob))
    with pytest.raises(FieldFormatError) as exc:
        read_field_file(q)
    assert_names(exc, q, "word 6 (bytes per point) = 3")


def test_dt1_without_its_hd(tmp_path):
    p = write_dt1(tmp_path / "ALONE.DT1", RNG.integers(-9, 9, size=(3, 10)).astype(np.int16), hd=False)
    with pytest.raises(FieldFormatError) as exc:
        read_field_file(p)
    assert_names(exc, p, "ALONE.HD is missing", "NUMBER OF TRACES")
    m = tmp_path / "DAT_9.rd3"
    m.write_bytes(b"\0" * 64)
    with pytest.raises(FieldFormatError) as exc:
        read_field_file(m)
    assert_names(exc, m, "DAT_9.rad is missing", "SAMPLES")


def test_extensions_that_lie(tmp_path):
    data = RNG.integers(-99, 99, size=(4, 16)).astype(np.int16)
    dt1 = write_dt1(tmp_path / "L2.DT1", data)
    fake = tmp_path / "L2.DZT"                      # a DT1 renamed .DZT: recognised by content (L2.HD beside it)
    shutil.copy(dt1, fake)
    b = read_field_file(fake)
    assert b.format == "dt1" and "extension_mismatch" in b.metadata
    np.testing.assert_array_equal(b.traces, data)

    dzt = write_dzt(tmp_path / "d.DZT", RNG.integers(0, 65536, size=(3, 1, 20)), 16)
    assert read_field_file(shutil.copy(dzt, tmp_path / "d.sgy")).format == "dzt"

    import cv2
    png = tmp_path / "picture.sgy"                  # a PNG renamed .sgy: refused, saying what it is
    png.write_bytes(cv2.imencode(".png", np.zeros((8, 8), np.uint8))[1].tobytes())
    with pytest.raises(FieldFormatError) as exc:
        read_field_file(png)
    assert_names(exc, png, "PNG image", "SEG-Y", "'.sgy'")

    junk = tmp_path / "noise.bin"
    junk.write_bytes(bytes(RNG.integers(0, 256, 5000, dtype=np.uint8)))
    with pytest.raises(FieldFormatError) as exc:
        read_field_file(junk)
    assert_names(exc, junk, "not a recognised field GPR file")


def test_garbage_and_truncations_never_escape_as_other_errors(tmp_path):
    """Whatever the bytes: a FieldBScan or a FieldFormatError, never struct/numpy errors."""
    good = {".DZT": write_dzt(tmp_path / "g.DZT", RNG.integers(0, 65536, size=(3, 2, 30)), 16).read_bytes(),
            ".DT1": write_dt1(tmp_path / "g.DT1", RNG.integers(-9, 9, size=(3, 30)).astype(np.int16)).read_bytes(),
            ".sgy": write_segy_by_hand(tmp_path / "g.sgy", np.ones((3, 30), np.float32), 1).read_bytes()}
    shutil.copy(tmp_path / "g.HD", tmp_path / "t.HD")
    for suffix, blob in good.items():
        cuts = sorted(set(RNG.integers(0, len(blob), 25).tolist()) | {0, 1, 127, 1023, 1024, 3599, 3600})
        for n in cuts:
            f = tmp_path / f"t{suffix}"
            f.write_bytes(blob[:n])
            try:
                read_field_file(f)
            except FieldFormatError as exc:
                assert "\n" not in str(exc) and "t" + suffix in str(exc)
        for _ in range(15):
            noisy = bytearray(blob)
            for k in RNG.integers(0, len(blob), 8):
                noisy[k] = int(RNG.integers(0, 256))
            f.write_bytes(bytes(noisy))
            try:
                read_field_file(f)
            except FieldFormatError:
                pass


# --- acgpr convert through the console entry point ------------------------------------------

def _acgpr(*args):
    return subprocess.run([ACGPR, *map(str, args)], capture_output=True, text=True, timeout=120)


@pytest.mark.skipif(ACGPR is None, reason="acgpr is not installed (pip install -e .)")
def test_cli_convert_to_npz_png_and_a_bad_file(tmp_path):
    raw = RNG.integers(0, 65536, size=(10, 2, 64))
    src = write_dzt(tmp_path / "cli.DZT", raw, 16, antnames=["400MHz", "900MHz"])
    p = _acgpr("convert", src, tmp_path / "out.npz", "--channel", 1)
    assert p.returncode == 0, p.stderr
    assert "GSSI DZT, channel 1 of 2" in p.stdout and "10 traces x 64 samples" in p.stdout
    with np.load(tmp_path / "out.npz", allow_pickle=False) as z:
        np.testing.assert_array_equal(z["traces"], raw[:, 1, :] - 32768.0)
        assert float(z["frequency"]) == 900e6 and str(z["format"]) == "dzt"
        assert json.loads(str(z["metadata"]))["rh_antname"] == "900MHz"

    p = _acgpr("convert", src, tmp_path / "out.png")
    assert p.returncode == 0, p.stderr
    import cv2
    img = cv2.imread(str(tmp_path / "out.png"), cv2.IMREAD_UNCHANGED)
    from pipelines.detector.inputs import read_for_detector

    assert img.dtype == np.uint8 and img.shape[0] == 256  # P-GPR's rows: what acgpr detect sees
    np.testing.assert_array_equal(img, read_for_detector(src).image)

    bad = tmp_path / "bad.DZT"
    bad.write_bytes(src.read_bytes()[:-11])
    p = _acgpr("convert", bad, tmp_path / "bad.npz")
    assert p.returncode == 2 and "Traceback" not in p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "bad.DZT" in lines[0] and "rh_nsamp" in lines[0]
    assert not (tmp_path / "bad.npz").exists()
