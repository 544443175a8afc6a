"""B-scans exported as pictures (pipelines.readers.picture, pipelines.readers.radargram) and
``acgpr detect`` on them: a gray RGBA screenshot-like export rendered here (a synthetic B-scan
with three hyperbolas in a frame with a title, a time axis with tick marks and labels, a
distance axis, margins and a status bar) is read as gray, its radargram's rectangle recovered,
and the hyperbolas found with boxes in the picture's own pixels; a colour-mapped picture is
read as its luminance with a warning; a broken picture gives one error naming it."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from cli import run_cli
from pipelines.artefacts import ArtefactError
from pipelines.detector.exports import ExportLayout, render_export
from pipelines.readers.picture import LUMINANCE, read_picture, to_gray
from pipelines.readers.radargram import (DECORATION, RADARGRAM, SILENT, RadargramRule, Rect, classify_lines,
                                         find_radargram, longest_group)

PGPR_FIXTURE = Path(__file__).parent / "data" / "pgpr" / "IECAS_0090.png"
APEXES = ((150, 55), (380, 60), (590, 52))     # (column, row) of each hyperbola's apex in the radargram


def ricker(t: np.ndarray, f: float) -> np.ndarray:
    """A Ricker wavelet of peak frequency ``f`` (cycles per row) at offsets ``t`` (rows)."""
    a = (np.pi * f * t) ** 2
    return (1 - 2 * a) * np.exp(-a)


def synthetic_bscan(rows: int = 256, cols: int = 720, seed: int = 0) -> np.ndarray:
    """uint8 (rows, cols), P-GPR-like: mid-gray 135, a direct wave (saturated) near row 14, a
    hyperbola t(x) = sqrt(t0^2 + (x - x0)^2) rows at each of APEXES, white noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(rows, dtype=float)[:, None]
    x = np.arange(cols, dtype=float)[None, :]
    amp = 0.9 * ricker(t - 14, 0.05) * np.ones((1, cols))
    for x0, t0 in APEXES:
        amp = amp + 0.8 * np.exp(-((x - x0) / 70.0) ** 2) * ricker(t - np.sqrt(t0 ** 2 + (x - x0) ** 2), 0.05)
    amp = amp + 0.03 * rng.standard_normal(amp.shape)
    return np.clip(np.rint(135 + 127 * amp / 0.35), 0, 255).astype(np.uint8)


def export_frame(bscan: np.ndarray, **layout):
    """The B-scan as vendor software shows it (:func:`pipelines.detector.exports.render_export`)."""
    return render_export(bscan, ExportLayout(**layout))


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    """(path of the gray RGBA export PNG, its radargram box, the B-scan drawn into it)."""
    bscan = synthetic_bscan()
    rgba, box = export_frame(bscan)
    path = tmp_path_factory.mktemp("export") / "LINE07-screenshot.png"
    assert cv2.imwrite(str(path), rgba)
    return path, box, bscan


def test_gray_rgba_export_is_read_as_gray_and_its_radargram_found(export):
    path, box, bscan = export
    pic = read_picture(path)
    assert pic.channels == 4 and not pic.colour and pic.warnings == () and pic.gray.dtype == np.uint8
    rect = find_radargram(pic.gray)
    assert np.abs(np.subtract(rect.box, box)).max() <= 2, (rect.box, box)
    x0, y0, x1, y1 = box
    np.testing.assert_array_equal(pic.gray[y0:y1, x0:x1], bscan)


def test_radargram_rule_on_other_frames():
    bscan = synthetic_bscan(rows=300, cols=500, seed=2)
    for kw in ({"top": 10, "left": 60, "right": 5, "bottom": 60}, {"paper": 40}, {"top": 0, "bar": 30}):
        rgba, box = export_frame(bscan, **kw)
        gray = rgba[..., 0].copy()
        assert np.abs(np.subtract(find_radargram(gray).box, box)).max() <= 2, kw
    gray[box[1]:box[3], box[0] + 200] = 0            # a marker line drawn across the radargram: bridged
    assert np.abs(np.subtract(find_radargram(gray).box, box)).max() <= 2
    # a JPEG's 8 x 8 blocks smear the radargram's edge into the columns of its block: a few pixels
    ok, jpeg = cv2.imencode(".jpg", export_frame(bscan)[0][..., :3], [cv2.IMWRITE_JPEG_QUALITY, 85])
    gray, _ = to_gray(cv2.imdecode(jpeg, cv2.IMREAD_UNCHANGED))
    assert np.abs(np.subtract(find_radargram(gray).box, export_frame(bscan)[1])).max() <= 4
    flat = np.full((40, 60), 200, np.uint8)          # nothing to crop to: the whole picture
    assert find_radargram(flat) == Rect(0, 40, 0, 60)


def test_a_status_bars_text_across_a_narrow_radargram_is_not_radargram():
    # anti-aliased text over more than half of a narrow radargram's width takes many grays in a
    # few rows: short runs, read as decoration, not bridged onto the radargram
    bscan = synthetic_bscan(rows=256, cols=307, seed=5)
    rgba, box = export_frame(bscan, top=11, left=10, right=26, bottom=22, bar=22, paper=40, bar_gray=190)
    assert np.abs(np.subtract(find_radargram(rgba[..., 0].copy()).box, box)).max() <= 2
    codes = np.array([2] * 50 + [0] * 10 + [2] + [0] * 3 + [2, 2] + [0] * 2)
    assert longest_group(codes, 15) == (0, 66) and longest_group(codes, 15, min_run=3) == (0, 50)


def test_radargram_rule_pieces():
    lines = np.array([[9] * 10, [5, 5, 5, 5, 5, 5, 1, 2, 3, 4], list(range(10)), [130] * 10], np.uint8)
    codes, median = classify_lines(lines, RadargramRule(silence=100))
    assert list(codes) == [SILENT, SILENT, RADARGRAM, DECORATION] and median == 4.5
    codes = np.array([0, 2, 2, 0, 0, 2, 1, 0, 0, 0, 0, 0, 2, 0])
    assert longest_group(codes, 2) == (1, 7) and longest_group(codes, 5) == (1, 13)
    assert longest_group(np.array([0, 1, 1, 0]), 3) is None


@pytest.mark.skipif(not PGPR_FIXTURE.exists(), reason="no P-GPR fixture")
def test_a_pgpr_image_is_all_radargram():
    pic = read_picture(PGPR_FIXTURE)
    assert find_radargram(pic.gray) == Rect(0, pic.gray.shape[0], 0, pic.gray.shape[1])


def test_acgpr_detect_on_the_export_finds_the_hyperbolas_in_picture_pixels(export, tmp_path):
    path, box, _ = export
    r = run_cli("detect", str(path), "--json", "-o", str(tmp_path / "o.png"))
    assert r.returncode == 0, r.stderr
    (res,) = json.loads(r.stdout)["results"]
    assert res["kind"] == "image" and res["warnings"] == [] and res["shape"] == [824, 370]
    assert np.abs(np.subtract(res["radargram"], box)).max() <= 2 and res["image_shape"] == [256, 720]
    boxes = res["boxes"]
    for b in boxes:                                  # the detector's crop pixels + the crop's corner
        assert b["trace0"] == pytest.approx(b["x0"] + res["radargram"][0])
        assert b["sample1"] == pytest.approx(b["y1"] + res["radargram"][1])
    for x0, t0 in APEXES:                            # each apex, in the picture's pixels, inside a box
        col, row = x0 + box[0], t0 + box[1]
        assert any(b["trace0"] <= col <= b["trace1"] and b["sample0"] <= row + 8 and row - 8 <= b["sample1"]
                   for b in boxes), (col, row, boxes)
    text = run_cli("detect", str(path), "--no-overlay")
    assert text.returncode == 0 and f"radargram: columns {box[0]}-{box[2]}, rows {box[1]}-{box[3]}" in text.stdout


def test_a_colour_mapped_picture_is_read_as_luminance_with_a_warning(tmp_path):
    bscan = synthetic_bscan(rows=128, cols=200)
    colour = cv2.applyColorMap(bscan, cv2.COLORMAP_JET)          # B, G, R
    path = tmp_path / "jet.png"
    assert cv2.imwrite(str(path), colour)
    pic = read_picture(path)
    assert pic.colour and pic.channels == 3 and len(pic.warnings) == 1
    assert str(path) in pic.warnings[0] and "luminance 0.299 R + 0.587 G + 0.114 B" in pic.warnings[0]
    b, g, r = (colour[..., k].astype(float) for k in range(3))
    expect = np.rint(LUMINANCE[0] * r + LUMINANCE[1] * g + LUMINANCE[2] * b)
    np.testing.assert_array_equal(pic.gray, expect.astype(np.uint8))
    res = run_cli("detect", str(path), "--no-overlay")
    assert res.returncode == 0 and f"warning: {path}: a colour image" in res.stderr


def test_a_bad_picture_gives_one_error_naming_it(tmp_path):
    ok, png = cv2.imencode(".png", synthetic_bscan(rows=64, cols=64))
    broken = tmp_path / "cut-export.png"
    broken.write_bytes(png.tobytes()[:60])
    with pytest.raises(ArtefactError, match="cut-export.png: not a readable image"):
        read_picture(broken)
    r = run_cli("detect", str(broken), "--no-overlay")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines() == [f"error: {broken}: not a readable image (PNG, JPEG, BMP or TIFF): "
                                             f"empty, truncated or corrupt"]
    text = tmp_path / "notes.jpg"
    text.write_text("a radargram, honest\n")
    with pytest.raises(ArtefactError, match="notes.jpg: not a readable image"):
        read_picture(text)
    with pytest.raises(ValueError, match="2 channels"):
        to_gray(np.zeros((16, 16, 2), np.uint8))
