"""Simulated lines as other radars record them: the measurement of issue #31 item 3 (docs/results.md
section 5, "Other instruments"). Pure functions of (arrays, rng).

With no labelled files of other radars at hand, a line is simulated once (a concrete slab with one
row of rebar, :func:`rebar_row_spec`) and then *recorded* by an :class:`Instrument`: what differs
between a 1 GHz Sensors & Software unit, a 1.6 GHz MALA and a 2.6 GHz GSSI besides the antenna's
centre frequency is the time window, the samples per trace, the trace spacing, where time zero
sits in the record (the pre-trigger), the antenna's ringing after the direct wave, the display
gain, the noise and the integer samples the file stores. :func:`record_line` applies them:

1. the record's times ``tau = k * dt`` (``dt = time_window / n_samples``) hold the simulation at
   ``t = tau - pretrigger`` (zero before the pulse leaves), by cubic interpolation in time;
2. traces every ``trace_spacing`` metres along the line, by cubic interpolation between the
   simulated (Nyquist-spaced) traces;
3. ringing: ``A * peak * exp(-s / decay) * sin(2 pi f_r s)`` on every trace, ``s`` the time after
   the direct wave's peak (horizontal bands, the same in every trace);
4. gain ``10 ** (G / 20 * tau / time_window)`` (``G`` dB over the window), white noise at a
   fraction of the 99th percentile of |echo| below the direct wave;
5. int16 samples, the largest at 30,000 (GSSI and Sensors & Software store 16-bit words).

The truth comes along: each rebar's hyperbola box and apex in the recorded file's (trace, sample)
indices. Units: metres, seconds, Hz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipelines.scenes.walls import WallObject, WallSpec, WallTruth

__all__ = ["Instrument", "INSTRUMENTS", "RecordedLine", "rebar_row_spec", "record_line", "slab_config",
           "recorded_row", "instrument_examples", "save_examples", "load_examples"]


@dataclass(frozen=True)
class Instrument:
    """How one radar records a line (module doc). ``frequency`` Hz; ``time_window`` s;
    ``n_samples`` per trace; ``trace_spacing`` m; (min, max) ranges drawn per line:
    ``pretrigger`` s of record before the pulse leaves, ``ringing`` amplitude relative to the
    direct wave's peak, ``ringing_decay`` in periods of ``frequency``, ``gain_db`` over the
    window, ``noise`` relative to the echoes' 99th percentile."""

    name: str
    frequency: float
    time_window: float
    n_samples: int
    trace_spacing: float
    pretrigger: tuple[float, float] = (0.3e-9, 1.5e-9)
    ringing: tuple[float, float] = (0.0, 0.25)
    ringing_decay: tuple[float, float] = (1.5, 4.0)
    gain_db: tuple[float, float] = (0.0, 24.0)
    noise: tuple[float, float] = (0.0, 0.05)

    def __post_init__(self):
        if not (self.frequency > 0 and self.time_window > 0 and self.n_samples >= 16 and self.trace_spacing > 0):
            raise ValueError(f"instrument {self.name!r}: frequency, time window, samples (>= 16) and trace spacing "
                             "must be positive")


#: Profiles spanning what 1-2.6 GHz concrete-scanning units record (windows, sampling and
#: spacing of the kind their manuals list; not any one model's exact settings).
INSTRUMENTS: tuple[Instrument, ...] = (
    Instrument("1.0 GHz, 5 mm, 16 ns / 320 samples", 1.0e9, 16e-9, 320, 0.005),
    Instrument("1.6 GHz, 2.5 mm, 12 ns / 512 samples", 1.6e9, 12e-9, 512, 0.0025),
    Instrument("1.6 GHz, 10 mm, 10 ns / 256 samples", 1.6e9, 10e-9, 256, 0.010),
    Instrument("2.3 GHz, 4 mm, 7 ns / 336 samples", 2.3e9, 7e-9, 336, 0.004),
    Instrument("2.6 GHz, 2 mm, 8 ns / 1024 samples", 2.6e9, 8e-9, 1024, 0.002),
)


def slab_config(instrument: Instrument, base=None):
    """The :class:`pipelines.config.WallConfig` of an instrument's simulation: its centre frequency,
    a simulated window covering its record (pre-trigger included), 4 stored samples a recorded one."""
    from dataclasses import replace

    from pipelines.config import WallConfig

    cfg = base if base is not None else WallConfig()
    return replace(cfg, frequency=instrument.frequency, time_window=instrument.time_window,
                   n_samples=4 * instrument.n_samples)


def rebar_row_spec(frequency: float, rng: np.random.Generator, n_bars: int = 14, scene_id: int = 0,
                   end_gap: tuple[float, float] = (0.02, 0.06)) -> WallSpec:
    """A lab slab's line across one row of ``n_bars`` rebar: bare concrete (eps_r 5.5-9, 0.005-0.03
    S/m, 0.15-0.25 m thick), bars of 10-16 mm at a pitch of 0.1-0.2 m under 20-60 mm of cover, the
    first and last bar ``end_gap`` metres inside the line's ends (their hyperbolas cut by the ends),
    traces at a quarter wavelength in the concrete (``frequency`` Hz)."""
    from pipelines.physics.constants import C0

    eps = float(rng.uniform(5.5, 9.0))
    pitch, diameter, cover = float(rng.uniform(0.1, 0.2)), float(rng.uniform(0.010, 0.016)), float(rng.uniform(0.02, 0.06))
    gap0, gap1 = float(rng.uniform(*end_gap)), float(rng.uniform(*end_gap))
    length = gap0 + (n_bars - 1) * pitch + gap1
    spacing = C0 / (4.0 * frequency * math.sqrt(eps))
    n = max(2, int(math.ceil(length / spacing - 1e-9)) + 1)
    bars = tuple(WallObject("rebar", gap0 + k * pitch, cover, diameter) for k in range(n_bars))
    return WallSpec(scene_id=scene_id, seed=int(rng.integers(2**31)), split="test", wall="concrete",
                    thickness=float(rng.uniform(0.15, 0.25)), wall_eps=eps, wall_sigma=float(rng.uniform(0.005, 0.03)),
                    plaster_thickness=0.002, plaster_eps=eps, tile_thickness=0.0, tile_eps=eps, mortar_spacing=0.0,
                    mortar_eps=eps, antenna_gap=float(rng.uniform(0.002, 0.006)), line_length=length,
                    trace_spacing=length / (n - 1), objects=bars)


@dataclass(frozen=True)
class RecordedLine:
    """One line as an instrument recorded it: ``traces`` int16 (n_traces, n_samples), ``dt`` s,
    ``trace_spacing`` m, ``frequency`` Hz, ``time_zero`` (the sample where the pulse leaves),
    ``boxes`` (N, 4) float (trace0, sample0, trace1, sample1) of the labelled hyperbolas,
    ``apexes`` (N, 2) (trace, sample), ``classes`` (N,) int (0 steel), and the draws made."""

    traces: np.ndarray
    dt: float
    trace_spacing: float
    frequency: float
    time_zero: float
    boxes: np.ndarray
    apexes: np.ndarray
    classes: np.ndarray
    draws: dict


def record_line(traces: np.ndarray, dt: float, spacing: float, truth: list[WallTruth], instrument: Instrument,
                rng: np.random.Generator) -> RecordedLine:
    """``traces`` float (n_traces, n_samples) simulated every ``dt`` s from the pulse's start at
    ``spacing`` m, as ``instrument`` records it (module doc), with ``truth`` in its indices."""
    from scipy.interpolate import CubicSpline

    sim = np.asarray(traces, dtype=np.float64)
    n_sim, ns_sim = sim.shape
    length = (n_sim - 1) * spacing
    ins = instrument
    pre = float(rng.uniform(*ins.pretrigger))
    dt_i = ins.time_window / ins.n_samples
    tau = np.arange(ins.n_samples) * dt_i
    t_sim = np.arange(ns_sim) * dt
    inside = (tau - pre >= 0) & (tau - pre <= t_sim[-1])
    rec = np.zeros((n_sim, ins.n_samples))
    rec[:, inside] = CubicSpline(t_sim, sim, axis=1)(tau[inside] - pre)
    n_tr = int(math.floor(length / ins.trace_spacing + 1e-9)) + 1
    x = np.arange(n_tr) * ins.trace_spacing
    rec = CubicSpline(np.arange(n_sim) * spacing, rec, axis=0)(x)
    # ringing after the direct wave's peak, the same in every trace
    direct = int(np.argmax(np.abs(rec).mean(axis=0)))
    peak = float(np.abs(rec[:, direct]).mean())
    ring_a, decay = float(rng.uniform(*ins.ringing)), float(rng.uniform(*ins.ringing_decay)) / ins.frequency
    f_r = float(rng.uniform(0.7, 1.0)) * ins.frequency
    s = np.clip(tau - tau[direct], 0.0, None)
    ring = ring_a * peak * np.exp(-s / decay) * np.sin(2 * np.pi * f_r * s) * (s > 0)
    gain_db = float(rng.uniform(*ins.gain_db))
    rec = (rec + ring[None, :]) * (10.0 ** (gain_db / 20.0 * tau / ins.time_window))[None, :]
    below = min(direct + int(round(1.5 / ins.frequency / dt_i)), ins.n_samples - 1)
    echo = float(np.percentile(np.abs(rec[:, below:]), 99.0)) or 1.0
    noise = float(rng.uniform(*ins.noise))
    rec = rec + noise * echo * rng.standard_normal(rec.shape)
    stored = np.rint(rec * (30_000.0 / (np.abs(rec).max() or 1.0))).astype(np.int16)
    boxes, apexes = [], []
    for tr in truth:
        boxes.append([tr.x0 / ins.trace_spacing, (tr.t0 + pre) / dt_i, tr.x1 / ins.trace_spacing,
                      (tr.t1 + pre) / dt_i])
        apexes.append([tr.x / ins.trace_spacing, (tr.apex_time + pre) / dt_i])
    b = np.array(boxes, dtype=np.float64).reshape(-1, 4)
    b[:, [0, 2]] = np.clip(b[:, [0, 2]], 0, n_tr - 1)
    b[:, [1, 3]] = np.clip(b[:, [1, 3]], 0, ins.n_samples)
    return RecordedLine(stored, dt_i, ins.trace_spacing, ins.frequency, pre / dt_i, b,
                        np.array(apexes, dtype=np.float64).reshape(-1, 2),
                        np.array([tr.label for tr in truth], dtype=np.int64),
                        {"pretrigger_s": pre, "ringing": ring_a, "ringing_decay_s": decay, "gain_db": gain_db,
                         "noise": noise})


def recorded_row(instrument: Instrument, rng: np.random.Generator, n_bars: int = 14, scene_id: int = 0,
                 simulate=None) -> tuple[RecordedLine, WallSpec, dict]:
    """A row of ``n_bars`` rebar (:func:`rebar_row_spec`) simulated at ``instrument``'s frequency
    (``simulate(spec, cfg)``, default :func:`pipelines.generate.walls.simulate_wall`) and recorded
    by it (:func:`record_line`): (the recorded line, the scene, the simulation's dict)."""
    from pipelines.generate.walls import simulate_wall

    spec = rebar_row_spec(instrument.frequency, rng, n_bars=n_bars, scene_id=scene_id)
    cfg = slab_config(instrument)
    sim = (simulate or simulate_wall)(spec, cfg)
    rec = record_line(sim["traces"], cfg.time_window / cfg.n_samples, spec.trace_spacing, sim["truth"], instrument,
                      rng)
    return rec, spec, sim


def instrument_examples(n_lines: int, seed: int, instruments: tuple[Instrument, ...] = INSTRUMENTS,
                        n_bars: tuple[int, int] = (4, 9), log=None) -> list:
    """``n_lines`` labelled detector images of simulated rebar rows, line k recorded by
    ``instruments[k % len]`` (:func:`record_line`) and read the way ``acgpr detect`` reads a field
    file (:func:`pipelines.detector.geometry.bscan_image`, the direct wave on P-GPR's row), the
    labels mapped into its pixels: training lines for other instruments (``n_bars`` bars a row,
    drawn per line; seeds of their own, apart from the benchmark's). Returns
    :class:`pipelines.detector.pgpr.PgprImage` objects (device "SIM")."""
    from .geometry import bscan_image
    from .layout import TRAINED_DIRECT_WAVE_ROW
    from .pgpr import PgprImage

    out = []
    for k in range(n_lines):
        ins = instruments[k % len(instruments)]
        rng = np.random.default_rng([seed, 7919, k])
        rec = recorded_row(ins, rng, n_bars=int(rng.integers(n_bars[0], n_bars[1] + 1)), scene_id=k)[0]
        img, mapping = bscan_image(rec.traces, rec.dt, rec.trace_spacing, rec.frequency, TRAINED_DIRECT_WAVE_ROW)
        boxes = mapping.to_image(rec.boxes)
        boxes[:, [0, 2]] = np.clip(boxes[:, [0, 2]], 0, img.shape[1])
        boxes[:, [1, 3]] = np.clip(boxes[:, [1, 3]], 0, img.shape[0])
        keep = (boxes[:, 2] - boxes[:, 0] > 1) & (boxes[:, 3] - boxes[:, 1] > 1)
        out.append(PgprImage(img, boxes[keep], rec.classes[keep], f"sim_{k:04d}", "SIM"))
        if log:
            log(f"instrument line {k + 1}/{n_lines}: {ins.name}, {int(keep.sum())} bars, image {img.shape}")
    return out


def save_examples(path, examples) -> None:
    """Labelled images (``image``, ``boxes``, ``classes``, ``name``) as one npz (no pickle)."""
    from pathlib import Path

    widths = np.array([e.image.shape[1] for e in examples], dtype=np.int64)
    counts = np.array([len(e.boxes) for e in examples], dtype=np.int64)
    np.savez_compressed(Path(path), images=np.concatenate([e.image for e in examples], axis=1), widths=widths,
                        boxes=np.concatenate([np.asarray(e.boxes, np.float64).reshape(-1, 4) for e in examples]),
                        classes=np.concatenate([np.asarray(e.classes, np.int64) for e in examples]), counts=counts,
                        names=np.array([e.name for e in examples]))


def load_examples(path) -> list:
    """The images :func:`save_examples` wrote."""
    from .pgpr import PgprImage

    z = np.load(path, allow_pickle=False)
    cols, rows = np.concatenate([[0], np.cumsum(z["widths"])]), np.concatenate([[0], np.cumsum(z["counts"])])
    return [PgprImage(np.ascontiguousarray(z["images"][:, cols[i]:cols[i + 1]]), z["boxes"][rows[i]:rows[i + 1]],
                      z["classes"][rows[i]:rows[i + 1]], str(z["names"][i]), "SIM") for i in range(len(z["widths"]))]
